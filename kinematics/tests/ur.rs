//! The closed form of the three-parallel-axes family (UR5e, UR10e): on random poses the
//! generating joints are always among the solutions and every solution is exact by the
//! model's own FK; the same solution sets as the `ik-geo` crate (IK-Geo's own
//! implementation); and none missing against the iterative (damped least squares) solver
//! started from 100 seeds per pose, whose every converged answer must be one of ours.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, analytic::AnalyticSolver, iterative::IterativeSolver};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::rotation::wrap_angle;
use zenarm_kinematics::transform::pose_distance;

#[path = "../benches/common/mod.rs"]
mod common;
use common::ik_geo_robot;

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

#[test]
fn at_the_wrist_singularity_the_answer_stays_exact_and_keeps_the_current_theta6() {
    // θ5 = 0 makes axis 6 parallel to axes 2, 3, 4: the pose fixes only a one-parameter
    // family of (θ2, θ3, θ4, θ6). The solver keeps the current θ6 and solves the others for
    // it, so a path through the singularity does not jump.
    let m = presets::ur5e();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let q = [0.3, -1.2, 1.1, -0.5, 0.0, 0.7];
    let target = m.fk(&q).unwrap();
    let mut current = q;
    current[5] += 0.2;
    let r = solver.solve(&target, &current, &IkOptions::default());
    assert_eq!(r.status, IkStatus::Exact, "{r:?}");
    for s in &r.solutions {
        let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), &target);
        assert!(dp <= 1e-10 && dr <= 1e-9, "{s:?}");
    }
    let c = r.chosen_joints().unwrap();
    assert!(wrap_angle(c[5] - current[5]).abs() < 1e-9, "θ6 kept: {c:?}");
    // Turning the target about the tool axis moves the joints smoothly, from step to step.
    let mut cur = c.to_vec();
    for k in 1..50 {
        let spin = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.01 * k as f64);
        let t = zenarm_kinematics::Pose::from_parts(target.translation, target.rotation * spin);
        let r = solver.solve(&t, &cur, &IkOptions::default());
        assert_eq!(r.status, IkStatus::Exact);
        let next = r.chosen_joints().unwrap();
        let step = next.iter().zip(&cur).map(|(a, b)| wrap_angle(a - b).abs()).fold(0.0, f64::max);
        assert!(step < 0.05, "step {k}: a jump of {step} rad");
        cur = next.to_vec();
    }
}

#[test]
fn closed_form_and_ik_geo_find_the_same_ur_solutions() {
    use ik_geo::robot::IKSolver;
    use nalgebra_032 as na;
    let mut rng = fastrand::Rng::with_seed(31);
    for name in presets::UR_NAMES {
        let m = presets::by_name(name).unwrap();
        let ours = AnalyticSolver::new(m.clone()).unwrap();
        let (peer, r0) = ik_geo_robot(&m);
        let (mut ours_total, mut theirs_total, mut missing, mut extra) = (0usize, 0usize, 0usize, 0usize);
        for _ in 0..POSES {
            let q = random_q(&mut rng);
            let t = m.fk(&q).unwrap();
            let r = ours.solve(&t, &q, &IkOptions::default());
            let rr = t.rotation.matrix() * r0.transpose();
            let rot = na::Matrix3::from_fn(|i, j| rr[(i, j)]);
            let p = t.translation.vector;
            let theirs: Vec<Vec<f64>> = peer
                .ik(rot, na::Vector3::new(p.x, p.y, p.z))
                .into_iter()
                .filter(|(_, ls)| !ls)
                .map(|(s, _)| s.iter().copied().collect())
                .collect();
            ours_total += r.solutions.len();
            theirs_total += theirs.len();
            missing += theirs.iter().filter(|t| !r.solutions.iter().any(|s| same_mod_2pi(&s.joints, t))).count();
            extra += r.solutions.iter().filter(|s| !theirs.iter().any(|t| same_mod_2pi(&s.joints, t))).count();
        }
        println!(
            "{name}: {POSES} poses, ours {ours_total}, ik-geo {theirs_total}, ik-geo's not in ours {missing}, ours not in ik-geo's {extra}"
        );
        assert_eq!(missing, 0, "{name}: ik-geo found solutions we did not");
        // ik-geo may drop near-singular solutions it solves only in least squares; ours are
        // all exact (checked by FK in the test above), so they may only be a few more.
        assert!(extra <= theirs_total / 1000, "{name}: {extra} solutions ik-geo does not have");
    }
}
