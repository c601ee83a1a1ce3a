//! The closed form of the three-parallel-axes family (UR5e, UR10e): on random poses the
//! generating joints are always among the solutions and every solution is exact by the
//! model's own FK; and none is missing against an independent solver — the iterative
//! (damped least squares) one started from 100 seeds per pose, whose every converged
//! answer must be one of ours. (The `ik-geo` crate would be the natural peer, but it
//! builds the NLopt C library and a third nalgebra; the issue allows this fallback.)

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, analytic::AnalyticSolver, iterative::IterativeSolver};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::rotation::wrap_angle;
use zenarm_kinematics::transform::pose_distance;

/// Poses per robot for the exactness check (the 100 000).
const POSES: usize = 100_000;
/// Poses per robot for the check against the iterative solver, and seeds per pose.
const SEEDED_POSES: usize = 60;
const SEEDS: usize = 100;

fn random_q(rng: &mut fastrand::Rng) -> [f64; 6] {
    let mut q = [0.0; 6];
    for v in &mut q {
        *v = (rng.f64() * 2.0 - 1.0) * std::f64::consts::PI;
    }
    q
}

fn same_mod_2pi(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| wrap_angle(x - y).abs() < 1e-6)
}

#[test]
fn every_solution_is_exact_and_the_generating_joints_are_among_them() {
    let mut rng = fastrand::Rng::with_seed(21);
    for name in presets::UR_NAMES {
        let m = presets::by_name(name).unwrap();
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        assert_eq!(solver.family(), "three parallel axes");
        let (mut total, mut worst) = (0usize, (0.0f64, 0.0f64));
        for _ in 0..POSES {
            let q = random_q(&mut rng);
            let target = m.fk(&q).unwrap();
            let r = solver.solve(&target, &q, &IkOptions::default());
            assert_eq!(r.status, IkStatus::Exact, "{name} {q:?}");
            assert!(r.solutions.iter().any(|s| same_mod_2pi(&s.joints, &q)), "{name}: {q:?} not among {r:?}");
            for s in &r.solutions {
                let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), &target);
                worst = (worst.0.max(dp), worst.1.max(dr));
                assert!(dp <= 1e-10 && dr <= 1e-9, "{name} {q:?}: {s:?}");
            }
            let c = r.chosen_joints().unwrap();
            assert!(same_mod_2pi(c, &q), "{name}: the nearest to the generating joints is chosen");
            total += r.solutions.len();
        }
        println!("{name}: {POSES} poses, {total} solutions, worst residual {:.1e} m {:.1e} rad", worst.0, worst.1);
        // 8 where every branch reaches; where the far shoulder side puts the wrist point beyond
        // the two-link arm, 4 (the seeded test below checks the counts against the iterative solver).
        assert!((POSES * 4..=POSES * 8).contains(&total), "{name}: {total}");
    }
}

#[test]
fn no_solution_of_the_iterative_solver_from_100_seeds_is_missing() {
    let mut rng = fastrand::Rng::with_seed(8);
    for name in presets::UR_NAMES {
        let m = presets::by_name(name).unwrap();
        let closed = AnalyticSolver::new(m.clone()).unwrap();
        let iterative = IterativeSolver::new(m.clone());
        let (mut found, mut missing, mut distinct, mut ours_total) = (0usize, 0usize, 0usize, 0usize);
        for _ in 0..SEEDED_POSES {
            let q = random_q(&mut rng);
            let target = m.fk(&q).unwrap();
            let ours = closed.solve(&target, &q, &IkOptions::default());
            ours_total += ours.solutions.len();
            let mut seen: Vec<Vec<f64>> = Vec::new();
            for seed in 0..SEEDS {
                let start = random_q(&mut rng);
                let o = IkOptions { seed: seed as u64, time_budget_s: 0.05, ..IkOptions::default() };
                let r = iterative.solve(&target, &start, &o);
                let Some(j) = r.chosen_joints() else { continue };
                if r.status != IkStatus::Exact {
                    continue;
                }
                found += 1;
                if !ours.solutions.iter().any(|s| same_mod_2pi(&s.joints, j)) {
                    missing += 1;
                    println!("{name}: iterative found {j:?}, not among {:?}", ours.solutions);
                }
                if !seen.iter().any(|x| same_mod_2pi(x, j)) {
                    seen.push(j.to_vec());
                }
            }
            distinct += seen.len();
        }
        println!(
            "{name}: {SEEDED_POSES} poses × {SEEDS} seeds: {found} converged, {distinct} distinct; closed form {ours_total}; \
             missing from the closed form {missing}"
        );
        // Both ways: the seeds find (nearly) every closed-form solution, so no branch of ours is
        // spurious either (each is FK-exact by the test above).
        assert!(distinct * 100 >= ours_total * 95, "{name}: the seeds found {distinct} of {ours_total}");
        assert!(found > SEEDED_POSES * SEEDS / 2, "{name}: the iterative solver converged too rarely to compare");
        assert_eq!(missing, 0, "{name}");
    }
}

#[test]
fn keep_configuration_stays_on_the_current_branch() {
    let m = presets::ur5e();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let mut rng = fastrand::Rng::with_seed(4);
    for _ in 0..2_000 {
        let q = random_q(&mut rng);
        let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
        let mine = r.solutions.iter().find(|s| same_mod_2pi(&s.joints, &q)).unwrap().configuration;
        // A nearby target solved with keep_configuration keeps the branch of q.
        let mut q2 = q;
        q2[0] += 0.01;
        q2[2] += 0.01;
        let o = IkOptions { keep_configuration: true, ..IkOptions::default() };
        let r2 = solver.solve(&m.fk(&q2).unwrap(), &q, &o);
        if let Some(k) = r2.chosen {
            assert_eq!(r2.solutions[k].configuration, mine, "{q:?}");
        }
    }
}

#[test]
fn an_unreachable_pose_is_refused_with_a_distance_or_answered_nearest() {
    let m = presets::ur5e();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let far = zenarm_kinematics::Pose::from_parts(
        nalgebra::Translation3::new(2.0, 0.0, 0.3),
        nalgebra::Rotation3::identity(),
    );
    let r = solver.solve(&far, &[0.0; 6], &IkOptions::default());
    let IkStatus::Unreachable { distance } = r.status else { panic!("{r:?}") };
    // The arm reaches ≈ 0.85 m from axis 2 in its plane: 2 m away is > 1 m short.
    assert!(distance > 0.9 && distance < 1.3, "{distance}");
    let o = IkOptions { nearest_reachable: true, ..IkOptions::default() };
    let r = solver.solve(&far, &[0.0; 6], &o);
    assert!(matches!(r.status, IkStatus::Approximate { .. }), "{r:?}");
    assert!(r.chosen.is_some());
}
