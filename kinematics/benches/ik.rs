//! Closed-form IK benchmark: zenarm's analytic solver against rs-opw-kinematics on the
//! same 10 000 RX60 poses, in one run; first checks that both find the same solutions.
//!
//! Criterion measures each solver over the whole set; afterwards an interleaved summary
//! (rounds alternating between the two, so machine noise hits both alike) prints the
//! median per pose and the ratio. `docs/performance.md` records the output.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;

use rs_opw_kinematics::glam::{DQuat, DVec3};
use rs_opw_kinematics::kinematic_traits::{Kinematics, Pose as OpwPose};
use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::rotation::wrap_angle;
use zenarm_kinematics::transform::{Pose, to_isometry};

mod common;
use common::{configurations, median, opw_rx60};

const N: usize = 10_000;

fn opw_pose(p: &Pose) -> OpwPose {
    let iso = to_isometry(p);
    let (t, q) = (iso.translation.vector, iso.rotation);
    OpwPose::from_parts(DVec3::new(t.x, t.y, t.z), DQuat::from_xyzw(q.i, q.j, q.k, q.w))
}

/// Criterion: each solver over the whole set of poses.
fn criterion_ik(targets: &[Pose], qs: &[[f64; 6]], opw_targets: &[OpwPose]) {
    let ours = AnalyticSolver::new(presets::rx60()).unwrap();
    let opw = opw_rx60();
    let o = IkOptions::default();
    let mut c = Criterion::default().configure_from_args();
    let mut g = c.benchmark_group(format!("ik_rx60_{N}_poses"));
    g.sample_size(20);
    g.bench_function("zenarm analytic", |b| {
        b.iter(|| targets.iter().zip(qs).map(|(t, q)| ours.solve(black_box(t), q, &o).solutions.len()).sum::<usize>())
    });
    g.bench_function("rs-opw-kinematics", |b| {
        b.iter(|| opw_targets.iter().map(|t| opw.inverse(black_box(t)).len()).sum::<usize>())
    });
    g.finish();
    c.final_summary();
}

fn main() {
    let m = presets::rx60();
    let ours = AnalyticSolver::new(m.clone()).unwrap();
    let opw = opw_rx60();
    let qs = configurations(N, 0x1234_5678_9ABC_DEF1);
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

    criterion_ik(&targets, &qs, &opw_targets);

    let rounds = 31;
    let (a, b) = interleaved(
        rounds,
        || targets.iter().zip(&qs).map(|(t, q)| ours.solve(black_box(t), q, &o).solutions.len()).sum(),
        || opw_targets.iter().map(|t| opw.inverse(black_box(t)).len()).sum(),
    );
    println!("\nClosed-form IK, RX60, {N} poses, all solutions, median of {rounds} interleaved rounds (µs per pose)");
    println!("| solver | median µs/pose | ratio to rs-opw-kinematics |");
    println!("|---|---:|---:|");
    println!("| zenarm analytic (8 solutions, FK-checked, selection) | {a:.3} | {:.2} |", a / b);
    println!("| rs-opw-kinematics `inverse` | {b:.3} | 1.00 |");

    opw_robots(rounds);
    ur_robots(rounds);
}

/// The UR presets against ik-geo (three parallel axes, two intersecting), interleaved.
fn ur_robots(rounds: usize) {
    use ik_geo::robot::IKSolver;
    use nalgebra_032 as na;
    println!("\nClosed-form IK on the UR presets, {N} poses each, median of {rounds} interleaved rounds (µs per pose)");
    println!("| robot | zenarm µs/pose | ik-geo µs/pose | ratio |");
    println!("|---|---:|---:|---:|");
    let o = IkOptions::default();
    for name in presets::UR_NAMES {
        let m = presets::by_name(name).unwrap();
        let ours = AnalyticSolver::new(m.clone()).unwrap();
        let (peer, r0) = common::ik_geo_robot(&m);
        let mut rng = fastrand::Rng::with_seed(0x0F0F);
        let qs: Vec<[f64; 6]> =
            (0..N).map(|_| std::array::from_fn(|_| (rng.f64() * 2.0 - 1.0) * std::f64::consts::PI)).collect();
        let targets: Vec<Pose> = qs.iter().map(|q| m.fk(q).unwrap()).collect();
        let peer_targets: Vec<(na::Matrix3<f64>, na::Vector3<f64>)> = targets
            .iter()
            .map(|t| {
                let rr = t.rotation.matrix() * r0.transpose();
                let p = t.translation.vector;
                (na::Matrix3::from_fn(|i, j| rr[(i, j)]), na::Vector3::new(p.x, p.y, p.z))
            })
            .collect();
        let (a, b) = interleaved(
            rounds,
            || targets.iter().zip(&qs).map(|(t, q)| ours.solve(black_box(t), q, &o).solutions.len()).sum(),
            || peer_targets.iter().map(|(r, p)| peer.ik(black_box(*r), black_box(*p)).len()).sum(),
        );
        println!("| {} | {a:.3} | {b:.3} | {:.2} |", m.name(), a / b);
    }
}

/// The OPW presets against rs-opw-kinematics with its own parameter sets for the same
/// robots (the TX2-60, which it does not ship, with ours): interleaved rounds as above.
fn opw_robots(rounds: usize) {
    use rs_opw_kinematics::kinematics_impl::OPWKinematics;
    use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
    let robots = [
        ("kr6r700", Parameters::kuka_kr6_r700_sixx()),
        ("irb2400", Parameters::irb2400_10()),
        ("m10ia", Parameters::fanuc_m10ia()),
        ("tx2-60", Parameters { b: 0.020, c1: 0.375, c2: 0.290, c3: 0.310, c4: 0.070, ..Parameters::new() }),
    ];
    println!(
        "\nClosed-form IK on the OPW presets, {N} poses each, median of {rounds} interleaved rounds (µs per pose)"
    );
    println!("| robot | zenarm µs/pose | rs-opw-kinematics µs/pose | ratio |");
    println!("|---|---:|---:|---:|");
    let o = IkOptions::default();
    for (name, params) in robots {
        let m = presets::by_name(name).unwrap();
        let ours = AnalyticSolver::new(m.clone()).unwrap();
        let peer = OPWKinematics::new(params);
        let mut rng = fastrand::Rng::with_seed(0x0F0E);
        let qs: Vec<[f64; 6]> = (0..N)
            .map(|_| {
                let mut q = [0.0; 6];
                for (v, j) in q.iter_mut().zip(m.joints()) {
                    *v = j.limits.min + rng.f64() * j.limits.span();
                }
                q
            })
            .collect();
        let targets: Vec<Pose> = qs.iter().map(|q| m.fk(q).unwrap()).collect();
        let peer_targets: Vec<OpwPose> = targets.iter().map(opw_pose).collect();
        let (a, b) = interleaved(
            rounds,
            || targets.iter().zip(&qs).map(|(t, q)| ours.solve(black_box(t), q, &o).solutions.len()).sum(),
            || peer_targets.iter().map(|t| peer.inverse(black_box(t)).len()).sum(),
        );
        println!("| {} | {a:.3} | {b:.3} | {:.2} |", m.name(), a / b);
    }
}

/// Medians (µs per pose, over N poses) of `rounds` alternating timings of `ours` and
/// `theirs`, so that machine noise hits both alike; each returns a count, kept from the
/// optimizer by `black_box`.
fn interleaved(rounds: usize, mut ours: impl FnMut() -> usize, mut theirs: impl FnMut() -> usize) -> (f64, f64) {
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let start = Instant::now();
        black_box(ours());
        ta.push(start.elapsed().as_secs_f64() * 1e6 / N as f64);
        let start = Instant::now();
        black_box(theirs());
        tb.push(start.elapsed().as_secs_f64() * 1e6 / N as f64);
    }
    (median(&mut ta), median(&mut tb))
}
