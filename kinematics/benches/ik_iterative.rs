//! Iterative IK benchmark: zenarm's damped-least-squares solver against the `k` crate's
//! JacobianIkSolver on the same RX60 poses in one run — from random seeds, and seeded from
//! the previous pose of a path — plus the 6 × 6 damped solve in nalgebra against faer.
//!
//! Criterion measures both solvers along the path and both libraries' 6 × 6 solve; the
//! tables after it give what criterion does not: each solver's success rate, median and
//! p99 per solve, from random seeds and along the path. `docs/performance.md` records them.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use k::InverseKinematicsSolver;
use nalgebra::{Cholesky, Matrix6, Vector6};
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, iterative::IterativeSolver};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::transform::{Pose, pose_distance, to_isometry};

mod common;
use common::{configurations, median};

const N: usize = 10_000;
const TOL: f64 = 1e-6;

fn k_rx60() -> k::SerialChain<f64> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/rx60.urdf");
    let chain = k::Chain::<f64>::from_urdf_file(path).expect("models/rx60.urdf loads in k");
    let end = chain.find("wrist_centre_fixed").expect("end joint").clone();
    k::SerialChain::from_end(&end)
}

fn k_pose(p: &Pose) -> k::Isometry3<f64> {
    let iso = to_isometry(p);
    let (t, q) = (iso.translation.vector, iso.rotation);
    k::Isometry3::from_parts(
        k::Translation3::new(t.x, t.y, t.z),
        k::UnitQuaternion::from_quaternion(k::nalgebra::Quaternion::new(q.w, q.i, q.j, q.k)),
    )
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

struct Stats {
    name: &'static str,
    ok: usize,
    times_us: Vec<f64>,
}

impl Stats {
    fn row(&mut self) -> String {
        let n = self.times_us.len();
        let med = median(&mut self.times_us);
        let p99 = percentile(&mut self.times_us, 0.99);
        format!("| {} | {:.2} % | {:.1} | {:.1} |", self.name, 100.0 * self.ok as f64 / n as f64, med, p99)
    }
}

/// The damped 6×6 system of one step: (J Jᵀ + λ²I) and an error.
fn damped_system(m: &zenarm_kinematics::RobotModel, q: &[f64; 6]) -> (Matrix6<f64>, Vector6<f64>) {
    let j = m.jacobian_geometric(q).unwrap();
    (&j * j.transpose() + Matrix6::identity() * 1e-6, Vector6::new(0.01, -0.02, 0.005, 0.001, 0.002, -0.003))
}

/// Criterion: both solvers along the path (each pose seeded with the path's previous
/// configuration), and the 6×6 damped solve in nalgebra and in faer.
fn criterion_part(
    ours: &IterativeSolver,
    kchain: &k::SerialChain<f64>,
    ksolver: &k::JacobianIkSolver<f64>,
    path: &[[f64; 6]],
    o: &IkOptions,
) {
    let m = presets::rx60();
    let steps: Vec<(Pose, k::Isometry3<f64>, [f64; 6])> = path
        .windows(2)
        .take(1000)
        .map(|w| {
            let t = m.fk(&w[1]).unwrap();
            let kt = k_pose(&t);
            (t, kt, w[0])
        })
        .collect();
    let mut c = Criterion::default().configure_from_args();
    let mut g = c.benchmark_group(format!("iterative_ik_path_{}_poses", steps.len()));
    g.sample_size(10);
    g.bench_function("zenarm jacobian", |b| {
        b.iter(|| steps.iter().filter(|(t, _, q0)| ours.solve(black_box(t), q0, o).status == IkStatus::Exact).count())
    });
    g.bench_function("k JacobianIkSolver", |b| {
        b.iter(|| {
            steps
                .iter()
                .filter(|(_, kt, q0)| {
                    kchain.set_joint_positions_clamped(q0);
                    ksolver.solve(kchain, black_box(kt)).is_ok()
                })
                .count()
        })
    });
    g.finish();
    let (a6, e) = damped_system(&m, &path[1]);
    let fa = faer::Mat::<f64>::from_fn(6, 6, |r, c| a6[(r, c)]);
    let mut g = c.benchmark_group("damped_6x6_cholesky_solve");
    g.bench_function("nalgebra", |b| {
        b.iter(|| Cholesky::new(black_box(a6)).map(|c| c.solve(&black_box(e))).unwrap()[0])
    });
    g.bench_function("faer", |b| {
        b.iter(|| {
            use faer::linalg::solvers::Solve;
            let llt = black_box(&fa).llt(faer::Side::Lower).unwrap();
            let mut rhs = faer::Mat::<f64>::from_fn(6, 1, |r, _| e[r]);
            llt.solve_in_place(&mut rhs);
            rhs[(0, 0)]
        })
    });
    g.finish();
    c.final_summary();
}

fn main() {
    let m = presets::rx60();
    let ours = IterativeSolver::new(m.clone());
    let kchain = k_rx60();
    let ksolver = k::JacobianIkSolver::new(TOL, TOL, 0.5, 100);
    let truth = configurations(N, 0xDEAD_BEEF_1234_5678);
    let seeds = configurations(N, 0x0BAD_CAFE_8765_4321);
    let targets: Vec<Pose> = truth.iter().map(|q| m.fk(q).unwrap()).collect();
    let ok_fk = |q: &[f64], t: &Pose| {
        let (dp, dr) = pose_distance(&m.fk(q).unwrap(), t);
        dp <= TOL * 1.0001 && dr <= TOL * 1.0001
    };

    // 1. Random seeds, 5 ms budget.
    let o =
        IkOptions { position_tolerance: TOL, orientation_tolerance: TOL, time_budget_s: 0.005, ..Default::default() };
    let mut a = Stats { name: "zenarm jacobian (DLS + restarts, 5 ms budget)", ok: 0, times_us: Vec::with_capacity(N) };
    let mut b = Stats { name: "k JacobianIkSolver (100 iterations)", ok: 0, times_us: Vec::with_capacity(N) };
    for i in 0..N {
        let t0 = Instant::now();
        let r = ours.solve(&targets[i], &seeds[i], &IkOptions { seed: i as u64 + 1, ..o.clone() });
        a.times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        if r.status == IkStatus::Exact && r.chosen_joints().is_some_and(|q| ok_fk(q, &targets[i])) {
            a.ok += 1;
        }
        kchain.set_joint_positions_clamped(&seeds[i]);
        let kt = k_pose(&targets[i]);
        let t0 = Instant::now();
        let res = ksolver.solve(&kchain, &kt);
        b.times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        if res.is_ok() && ok_fk(&kchain.joint_positions(), &targets[i]) {
            b.ok += 1;
        }
    }
    println!("\nIterative IK from random seeds, RX60, {N} poses, tolerance {TOL} m / {TOL} rad");
    println!("| solver | success | median µs | p99 µs |");
    println!("|---|---:|---:|---:|");
    println!("{}", a.row());
    println!("{}", b.row());

    // 2. A path: each pose a small step from the previous, seeded with the previous answer.
    let mut q = truth[0];
    let mut path = Vec::with_capacity(N);
    let mut rng = fastrand::Rng::with_seed(99);
    for _ in 0..N {
        for (v, j) in q.iter_mut().zip(m.joints()) {
            *v = (*v + (rng.f64() - 0.5) * 0.004).clamp(j.limits.min + 0.01, j.limits.max - 0.01);
        }
        path.push(q);
    }
    let mut a = Stats { name: "zenarm jacobian", ok: 0, times_us: Vec::with_capacity(N) };
    let mut b = Stats { name: "k JacobianIkSolver", ok: 0, times_us: Vec::with_capacity(N) };
    let (mut prev_a, mut prev_b) = (path[0].to_vec(), path[0].to_vec());
    for q in path.iter().skip(1) {
        let t = m.fk(q).unwrap();
        let t0 = Instant::now();
        let r = ours.solve(&t, &prev_a, &o);
        a.times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        if let Some(c) = r.chosen_joints().filter(|_| r.status == IkStatus::Exact) {
            if ok_fk(c, &t) {
                a.ok += 1;
                prev_a = c.to_vec();
            }
        }
        kchain.set_joint_positions_clamped(&prev_b);
        let kt = k_pose(&t);
        let t0 = Instant::now();
        let res = ksolver.solve(&kchain, &kt);
        b.times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        if res.is_ok() && ok_fk(&kchain.joint_positions(), &t) {
            b.ok += 1;
            prev_b = kchain.joint_positions();
        }
    }
    println!("\nIterative IK along a path (joint steps ≤ 2 mrad), seeded with the previous answer, {} poses", N - 1);
    println!("| solver | success | median µs | p99 µs |");
    println!("|---|---:|---:|---:|");
    println!("{}", a.row());
    println!("{}", b.row());

    criterion_part(&ours, &kchain, &ksolver, &path, &o);

    // 3. The damped 6×6 solve (J Jᵀ + λ²I) y = e: nalgebra against faer.
    let (a6, e) = damped_system(&m, &truth[1]);
    let fa = faer::Mat::<f64>::from_fn(6, 6, |r, c| a6[(r, c)]);
    let rounds = 51;
    let reps = 20_000;
    let (mut tn, mut tf) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let t0 = Instant::now();
        let mut acc = 0.0;
        for _ in 0..reps {
            let y = Cholesky::new(black_box(a6)).map(|c| c.solve(&black_box(e))).unwrap();
            acc += y[0];
        }
        black_box(acc);
        tn.push(t0.elapsed().as_secs_f64() * 1e9 / reps as f64);
        let t0 = Instant::now();
        let mut acc = 0.0;
        for _ in 0..reps {
            use faer::linalg::solvers::Solve;
            let llt = black_box(&fa).llt(faer::Side::Lower).unwrap();
            let mut rhs = faer::Mat::<f64>::from_fn(6, 1, |r, _| e[r]);
            llt.solve_in_place(&mut rhs);
            acc += rhs[(0, 0)];
        }
        black_box(acc);
        tf.push(t0.elapsed().as_secs_f64() * 1e9 / reps as f64);
    }
    let (n_med, f_med) = (median(&mut tn), median(&mut tf));
    println!("\nDamped 6×6 Cholesky solve, median of {rounds} rounds of {reps}");
    println!("| library | median ns | ratio to nalgebra |");
    println!("|---|---:|---:|");
    println!("| nalgebra 0.35 (fixed-size Matrix6) | {n_med:.1} | 1.00 |");
    println!("| faer 0.24 (dynamic Mat) | {f_med:.1} | {:.2} |", f_med / n_med);
}
