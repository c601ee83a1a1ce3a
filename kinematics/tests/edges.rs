//! The closed forms at their edges (issue "closed forms at their edges"): the UR wrist
//! singularity swept in decades of |θ5| from 0 to 1e-3, the nearest-reachable choice on
//! unreachable poses, statuses that mean what they say, and no solution listed twice.
//! Each rule is checked against the model's own FK (an independent computation of the
//! residuals) and against the solutions the answer lists.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_kinematics::RobotModel;
use zenarm_kinematics::ik::{IkOptions, IkResult, IkSolver, IkStatus, analytic::AnalyticSolver};
use zenarm_kinematics::model::presets;
use zenarm_kinematics::transform::pose_distance;

/// Poses per |θ5| level and UR preset (the issue: at least 500).
const SWEEP_POSES: usize = 600;
/// Unreachable poses per arm for the nearest-reachable choice (the issue: 1 000).
const FAR_POSES: usize = 1000;
/// Answers per preset checked for repeated solutions (the issue: 10 000).
const ANSWERS: usize = 10_000;

/// Joints uniformly inside the model's limits (clipped to ±π).
fn q_within(m: &RobotModel, rng: &mut fastrand::Rng) -> [f64; 6] {
    let mut q = [0.0; 6];
    for (v, j) in q.iter_mut().zip(m.joints()) {
        let (lo, hi) = (j.limits.min.max(-std::f64::consts::PI), j.limits.max.min(std::f64::consts::PI));
        *v = lo + rng.f64() * (hi - lo);
    }
    q
}

/// Every listed solution's residual by FK; the chosen one's must match the status.
fn check_status(m: &RobotModel, r: &IkResult, target: &zenarm_kinematics::Pose, o: &IkOptions, what: &str) {
    for s in &r.solutions {
        let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), target);
        assert!((dp - s.position_error).abs() <= 1e-12 + 1e-9 * dp, "{what}: listed position error {s:?} vs FK {dp}");
        assert!(
            (dr - s.orientation_error).abs() <= 1e-12 + 1e-9 * dr,
            "{what}: listed orientation error {s:?} vs FK {dr}"
        );
    }
    match (&r.status, r.chosen) {
        (IkStatus::Exact, Some(k)) => {
            let s = &r.solutions[k];
            assert!(
                s.position_error <= o.position_tolerance && s.orientation_error <= o.orientation_tolerance,
                "{what}: labelled exact, the chosen solution misses by {:e} m, {:e} rad",
                s.position_error,
                s.orientation_error
            );
        }
        (IkStatus::Approximate { position_error, orientation_error }, Some(k)) => {
            let s = &r.solutions[k];
            assert_eq!((*position_error, *orientation_error), (s.position_error, s.orientation_error), "{what}: {r:?}");
        }
        _ => {}
    }
}

/// No joint vector listed twice (within 1e-9 rad in every joint).
fn assert_no_duplicates(r: &IkResult, what: &str) {
    for (i, a) in r.solutions.iter().enumerate() {
        for b in &r.solutions[..i] {
            let same = a.joints.iter().zip(b.joints.iter()).all(|(x, y)| (x - y).abs() <= 1e-9);
            assert!(!same, "{what}: {:?} listed twice in {r:?}", a.joints);
        }
    }
}

/// Finding 1 and 3: for |θ5| = 0, 1e-15, 1e-14, …, 1e-3 and joints inside the limits,
/// the pose FK makes is solved exactly (the chosen solution within 1e-9 by FK), with
/// `current` at random joints, at the generating joints, and at the generating joints
/// with θ6 = 0 (the issue's cases).
#[test]
fn ur_poses_through_the_wrist_singularity_are_solved_exactly() {
    let mut rng = fastrand::Rng::with_seed(29);
    let o = IkOptions::default();
    for name in presets::UR_NAMES {
        let m = presets::by_name(name).unwrap();
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        let mut levels: Vec<f64> = vec![0.0];
        levels.extend((-15..=-3).map(|e| 10f64.powi(e)));
        for t5 in levels {
            let mut inexact = 0;
            for k in 0..SWEEP_POSES {
                let mut q = q_within(&m, &mut rng);
                q[4] = if k % 2 == 0 { t5 } else { -t5 };
                let target = m.fk(&q).unwrap();
                let mut at_zero = q;
                at_zero[5] = 0.0;
                for (label, current) in [("random", q_within(&m, &mut rng)), ("generating", q), ("θ6 = 0", at_zero)] {
                    let r = solver.solve(&target, &current, &o);
                    let what = format!("{name} |θ5| = {t5:e}, current {label}, q = {q:?}");
                    check_status(&m, &r, &target, &o, &what);
                    assert_no_duplicates(&r, &what);
                    if r.status != IkStatus::Exact {
                        inexact += 1;
                        eprintln!("{what}: {:?}", r.status);
                    }
                }
            }
            assert_eq!(inexact, 0, "{name} |θ5| = {t5:e}: {inexact} of {} answers not exact", 3 * SWEEP_POSES);
        }
    }
}

/// The issue's example: FK of (−27, 11.9, 10.9, −63.2, 0, 53.5)° on the UR5e, solved.
#[test]
fn the_issues_ur5e_pose_at_the_singularity_is_exact() {
    let m = presets::ur5e();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let q: Vec<f64> = [-27.0f64, 11.9, 10.9, -63.2, 0.0, 53.5].iter().map(|d| d.to_radians()).collect();
    let target = m.fk(&q).unwrap();
    let o = IkOptions::default();
    for current in [vec![0.0; 6], q.clone(), { q.iter().take(5).copied().chain([0.0]).collect::<Vec<_>>() }] {
        let r = solver.solve(&target, &current, &o);
        assert_eq!(r.status, IkStatus::Exact, "from {current:?}: {r:?}");
        check_status(&m, &r, &target, &o, "the issue's pose");
    }
}

/// Finding 2: with `nearest_reachable`, on poses beyond reach, the chosen solution is the
/// one of least position error among those listed within limits, and the status says
/// what that one misses by.
#[test]
fn nearest_reachable_chooses_the_solution_that_misses_least() {
    let mut rng = fastrand::Rng::with_seed(30);
    let o = IkOptions { nearest_reachable: true, ..IkOptions::default() };
    for name in presets::UR_NAMES.iter().chain(presets::OPW_NAMES.iter()).chain(presets::NAMES.iter()) {
        let m = presets::by_name(name).unwrap();
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        let mut answered = 0;
        for _ in 0..FAR_POSES {
            // A pose of the arm, its position pushed 1.5 to 3 times as far from the base.
            let q = q_within(&m, &mut rng);
            let mut target = m.fk(&q).unwrap();
            target.translation.vector *= 1.5 + 1.5 * rng.f64();
            let r = solver.solve(&target, &q_within(&m, &mut rng), &o);
            let what = format!("{name}: {target:?}");
            check_status(&m, &r, &target, &o, &what);
            assert_no_duplicates(&r, &what);
            let Some(k) = r.chosen else { continue };
            answered += 1;
            let least =
                r.solutions.iter().filter(|s| s.within_limits).map(|s| s.position_error).fold(f64::INFINITY, f64::min);
            assert!(
                r.solutions[k].position_error <= least + 1e-12,
                "{what}: chose one missing by {} m where another listed misses by {least} m",
                r.solutions[k].position_error
            );
        }
        // The others have no admissible solution (a joint out of its range at the border of
        // the workspace: the IRB 2400's narrow ranges leave most of them so).
        eprintln!("{name}: {answered} of {FAR_POSES} unreachable poses answered nearest");
        assert!(answered >= FAR_POSES / 20, "{name}: {answered} of {FAR_POSES} answered: too few to check the choice");
    }
}

/// Finding 4: over 10 000 answers per preset — reachable poses, their wrist near
/// singular (θ5 ≤ 1e-8 for a tenth of them), and unreachable ones answered nearest — no
/// solution is listed twice, and every status matches its chosen solution.
#[test]
fn no_answer_lists_a_solution_twice() {
    let mut rng = fastrand::Rng::with_seed(31);
    for name in presets::UR_NAMES.iter().chain(presets::OPW_NAMES.iter()).chain(presets::NAMES.iter()) {
        let m = presets::by_name(name).unwrap();
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        for k in 0..ANSWERS {
            let mut q = q_within(&m, &mut rng);
            if k % 10 == 0 {
                q[4] = 1e-8 * rng.f64();
            }
            let mut target = m.fk(&q).unwrap();
            let o = if k % 3 == 0 {
                target.translation.vector *= 1.5 + rng.f64();
                IkOptions { nearest_reachable: true, ..IkOptions::default() }
            } else {
                IkOptions::default()
            };
            let r = solver.solve(&target, &q_within(&m, &mut rng), &o);
            let what = format!("{name}: {q:?}");
            assert_no_duplicates(&r, &what);
            check_status(&m, &r, &target, &o, &what);
        }
    }
}
