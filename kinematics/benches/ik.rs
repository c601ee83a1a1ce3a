//! Closed-form IK benchmark: zenarm's analytic solver against rs-opw-kinematics on the
//! same 10 000 RX60 poses, in one run; first checks that both find the same solutions.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::hint::black_box;
use std::time::Instant;

use rs_opw_kinematics::glam::{DQuat, DVec3};
use rs_opw_kinematics::kinematic_traits::{Kinematics, Pose as OpwPose};
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::rotation::wrap_angle;
use zenarm_kinematics::transform::{Pose, to_isometry};

const N: usize = 10_000;

fn configurations() -> Vec<[f64; 6]> {
    let m = presets::rx60();
    let mut s: u64 = 0x1234_5678_9ABC_DEF1;
    let mut next = move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..N)
        .map(|_| {
            let mut q = [0.0; 6];
            for (i, j) in m.joints().iter().enumerate() {
                q[i] = j.limits.min + next() * j.limits.span();
            }
            q
        })
        .collect()
}

fn opw_pose(p: &Pose) -> OpwPose {
    let iso = to_isometry(p);
    let (t, q) = (iso.translation.vector, iso.rotation);
    OpwPose::from_parts(DVec3::new(t.x, t.y, t.z), DQuat::from_xyzw(q.i, q.j, q.k, q.w))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let m = presets::rx60();
    let ours = AnalyticSolver::new(m.clone()).unwrap();
    let opw = OPWKinematics::new(Parameters {
        a1: 0.0,
        a2: 0.0,
        b: 0.049,
        c1: 0.341,
        c2: 0.290,
        c3: 0.310,
        c4: 0.0,
        offsets: [0.0; 6],
        sign_corrections: [1; 6],
        dof: 6,
    });
    let qs = configurations();
    let targets: Vec<Pose> = qs.iter().map(|q| m.fk(q).unwrap()).collect();
    let opw_targets: Vec<OpwPose> = targets.iter().map(opw_pose).collect();
    let o = IkOptions::default();

    // Agreement: every rs-opw solution is one of ours (mod 2π), and ours are all exact.
    let (mut theirs_total, mut ours_total, mut missing) = (0usize, 0usize, 0usize);
    for (i, (t, q)) in targets.iter().zip(&qs).enumerate() {
        let r = ours.solve(t, q, &o);
        ours_total += r.solutions.len();
        let sols = opw.inverse(&opw_targets[i]);
        theirs_total += sols.len();
        for s in &sols {
            let found = r.solutions.iter().any(|x| x.joints.iter().zip(s).all(|(a, b)| wrap_angle(a - b).abs() < 1e-6));
            if !found {
                missing += 1;
            }
        }
    }
    println!(
        "agreement over {N} poses: zenarm {ours_total} solutions, rs-opw-kinematics {theirs_total}; rs-opw solutions not found by zenarm: {missing}"
    );

    let rounds = 31;
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let start = Instant::now();
        let mut acc = 0usize;
        for (t, q) in targets.iter().zip(&qs) {
            acc += ours.solve(black_box(t), q, &o).solutions.len();
        }
        black_box(acc);
        ta.push(start.elapsed().as_secs_f64() * 1e6 / N as f64);
        let start = Instant::now();
        let mut acc = 0usize;
        for t in &opw_targets {
            acc += opw.inverse(black_box(t)).len();
        }
        black_box(acc);
        tb.push(start.elapsed().as_secs_f64() * 1e6 / N as f64);
    }
    let (a, b) = (median(&mut ta), median(&mut tb));
    println!("\nClosed-form IK, RX60, {N} poses, all solutions, median of {rounds} interleaved rounds (µs per pose)");
    println!("| solver | median µs/pose | ratio to rs-opw-kinematics |");
    println!("|---|---:|---:|");
    println!("| zenarm analytic (8 solutions, FK-checked, selection) | {a:.3} | {:.2} |", a / b);
    println!("| rs-opw-kinematics `inverse` | {b:.3} | 1.00 |");
}
