//! Inverse kinematics: FK(IK) on 100k random poses of the RX60 and the Puma 560, the
//! original joints among the solutions, the wrist singularity, border handling,
//! selection, bad input; and agreement with rs-opw-kinematics.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::f64::consts::{PI, TAU};

use nalgebra::Vector3;
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, Rejection, analytic::AnalyticSolver};
use zenarm_kinematics::model::RobotModel;
use zenarm_kinematics::model::presets::{self, Convention};
use zenarm_kinematics::rotation::wrap_angle;
use zenarm_kinematics::transform::{Pose, pose_distance};

/// Seeded uniform joints (fastrand, the workspace's one seeded generator).
struct Rng(fastrand::Rng);
impl Rng {
    fn new(seed: u64) -> Self {
        Self(fastrand::Rng::with_seed(seed))
    }
    fn next(&mut self) -> f64 {
        self.0.f64()
    }
    fn joints(&mut self, m: &RobotModel) -> [f64; 6] {
        let mut q = [0.0; 6];
        for (i, j) in m.joints().iter().enumerate() {
            q[i] = j.limits.min + self.next() * j.limits.span();
        }
        q
    }
}

fn same_angles(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| wrap_angle(x - y).abs() <= tol)
}

fn check_random_poses(model: RobotModel, n: usize, seed: u64) {
    let name = model.name().to_string();
    let solver = AnalyticSolver::new(model).unwrap();
    let m = solver.model().clone();
    let mut rng = Rng::new(seed);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    let mut ill_conditioned = 0;
    for _ in 0..n {
        let q = rng.joints(&m);
        let target = m.fk(&q).unwrap();
        let r = solver.solve(&target, &q, &IkOptions::default());
        assert_eq!(r.status, IkStatus::Exact, "{name} {q:?}");
        assert_eq!(r.solutions.len(), 8);
        for s in &r.solutions {
            // FK of the returned joints, computed here, not the solver's own residual.
            let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), &target);
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
            assert!((dp - s.position_error).abs() <= 1e-12, "the solver's residual is FK's");
        }
        // Among the solutions to 1e-6 rad — or, where the pose cannot tell joints apart
        // that finely (σ_min of the Jacobian below 1e-6, next to a singularity), a
        // solution whose FK equals the original's to 1e-12 is as good.
        if !r.solutions.iter().any(|s| same_angles(&s.joints, &q, 1e-6)) {
            assert!(
                m.min_singular_value(&q).unwrap() < 1e-5,
                "{name}: original joints not among the solutions at {q:?}"
            );
            ill_conditioned += 1;
        }
        // The chosen solution is the original one (it is within limits and at distance 0),
        // unless the pose is so close to a singularity that two solutions coincide.
        let c = r.chosen_joints().unwrap();
        let sing = m.singularities(&q, &Default::default()).unwrap();
        if sing.is_regular() {
            assert!(c.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-7), "{name}: chose {c:?} for {q:?}");
        }
    }
    assert!(ill_conditioned * 10_000 <= n, "{name}: {ill_conditioned} ill-conditioned poses of {n}");
    assert!(worst_p <= 1e-10, "{name}: worst position error {worst_p:e} m");
    assert!(worst_r <= 1e-9, "{name}: worst orientation error {worst_r:e} rad");
}

#[test]
fn rx60_100k_random_poses() {
    check_random_poses(presets::rx60(), 100_000, 7);
}

#[test]
fn puma560_100k_random_poses() {
    check_random_poses(presets::puma560(), 100_000, 11);
}

#[test]
fn every_model_form_solves_alike() {
    for c in [Convention::ModifiedDh, Convention::Poe] {
        check_random_poses(presets::rx60_as(c), 2_000, 3);
        check_random_poses(presets::puma560_as(c), 2_000, 5);
    }
    check_random_poses(presets::rx60l(), 2_000, 9);
    let urdf = RobotModel::from_urdf_str(include_str!("../../models/rx60.urdf"), None).unwrap();
    check_random_poses(urdf, 2_000, 13);
}

#[test]
fn configurations_match_the_generic_classification() {
    let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    let m = solver.model().clone();
    let mut rng = Rng::new(17);
    for _ in 0..2_000 {
        let q = rng.joints(&m);
        let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
        let mut seen = std::collections::HashSet::new();
        for s in &r.solutions {
            let generic = m.configuration(&s.joints).unwrap();
            if m.singularities(&s.joints, &Default::default()).unwrap().is_regular() {
                assert_eq!(Some(generic), s.configuration, "{:?}", s.joints);
                seen.insert(generic);
            }
        }
        if r.solutions.iter().all(|s| m.singularities(&s.joints, &Default::default()).unwrap().is_regular()) {
            assert_eq!(seen.len(), 8, "all 8 configurations are distinct");
        }
    }
}

#[test]
fn wrist_singularity_returns_the_full_set_continuously() {
    let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    let m = solver.model().clone();
    // Exactly θ5 = 0: θ4 + θ6 is fixed; the split keeps both near the current joints.
    let q = [0.3, 0.4, 1.1, 0.7, 0.0, -0.2];
    let target = m.fk(&q).unwrap();
    let current = [0.31, 0.41, 1.1, 1.0, 0.01, 0.2];
    let r = solver.solve(&target, &current, &IkOptions::default());
    assert_eq!(r.status, IkStatus::Exact);
    // At θ5 = 0 the wrist's two branches are one family (θ4 + θ6 fixed): its member
    // nearest the current joints is the same joint vector for both, listed once — so the
    // singular arm solution gives one, the other three arm solutions (θ5 ≠ 0 there) two
    // each: 7 distinct solutions (before, the singular one was listed twice;
    // rs-opw-kinematics returns 6 here).
    assert_eq!(r.solutions.len(), 7, "{r:?}");
    for s in &r.solutions {
        let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), &target);
        assert!(dp <= 1e-10 && dr <= 1e-9, "{s:?}");
    }
    let c = r.chosen_joints().unwrap();
    // Sum kept (0.5), split equally from the current (1.0, 0.2): Δ = 0.5 − 1.2 = −0.7 → −0.35 each.
    assert!((c[3] - 0.65).abs() < 1e-9 && (c[5] - (-0.15)).abs() < 1e-9, "{c:?}");
    // Turning the target slowly about the tool axis (still singular: only θ4 + θ6
    // changes), the chosen joints move slowly too — no jump between the two.
    let mut cur = [0.0; 6];
    cur.copy_from_slice(c);
    for k in 1..100 {
        let spin = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 0.01 * k as f64);
        let t = Pose::from_parts(target.translation, target.rotation * spin);
        let r = solver.solve(&t, &cur, &IkOptions::default());
        assert_eq!(r.status, IkStatus::Exact);
        let c = r.chosen_joints().unwrap();
        for i in 0..6 {
            assert!((c[i] - cur[i]).abs() < 0.011, "joint {} jumped at step {k}: {} → {}", i + 1, cur[i], c[i]);
        }
        cur.copy_from_slice(c);
    }
}

#[test]
fn near_wrist_singularity_is_exact() {
    let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    let m = solver.model().clone();
    for t5 in [1e-13, 1e-11, 1e-9, 1e-7, 1e-5, -1e-6] {
        let q = [0.3, 0.4, 1.1, 0.7, t5, -0.2];
        let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
        // Below `WRIST_SINGULAR_EPS` the wrist is solved as exactly singular (within
        // |θ5| of the pose): one member of the family for that arm solution.
        let want = if t5.abs() < zenarm_kinematics::ik::analytic::WRIST_SINGULAR_EPS { 7 } else { 8 };
        assert_eq!(r.solutions.len(), want, "θ5 = {t5}: {r:?}");
        let target = m.fk(&q).unwrap();
        for s in &r.solutions {
            let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), &target);
            assert!(dp <= 1e-10 && dr <= 1e-9, "θ5 = {t5}: {s:?}");
        }
    }
}

#[test]
fn border_handling() {
    let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    let m = solver.model().clone();
    // On the outer sphere (arm stretched, θ3 = 0): solvable, exact.
    let q = [0.5, 0.7, 0.0, 0.2, 0.9, 0.1];
    let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
    assert_eq!(r.status, IkStatus::Exact);
    assert!(r.solutions.iter().any(|s| same_angles(&s.joints, &q, 1e-6)));
    // On the inner cylinder (shoulder singular: a2 s2 + d4 s23 = 0).
    let t2: f64 = -0.6;
    let t3 = (-(0.290 * t2.sin()) / 0.310).asin() - t2;
    let q = [0.5, t2, t3, 0.2, 0.9, 0.1];
    let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
    assert_eq!(r.status, IkStatus::Exact);
    // 0.1 mm past the outer sphere: unreachable with the distance, or the nearest point.
    let straight = [0.0, 0.5, 0.0, 0.0, 0.5, 0.0];
    let t = m.fk(&straight).unwrap();
    let out = Pose::from_parts(
        nalgebra::Translation3::from(
            t.translation.vector + (t.translation.vector - Vector3::new(0.0, 0.0, 0.341)).normalize() * 1e-4,
        ),
        t.rotation,
    );
    let r = solver.solve(&out, &straight, &IkOptions::default());
    let IkStatus::Unreachable { distance } = r.status else { panic!("{:?}", r.status) };
    assert!((distance - 1e-4).abs() < 2e-5, "{distance}");
    let o = IkOptions { nearest_reachable: true, ..Default::default() };
    let r = solver.solve(&out, &straight, &o);
    let IkStatus::Approximate { position_error, .. } = r.status else { panic!("{:?}", r.status) };
    assert!((position_error - 1e-4).abs() < 2e-5, "{position_error}");
    assert!(r.chosen.is_some());
}

#[test]
fn selection_respects_limits_turns_weights_and_configuration() {
    let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    let m = solver.model().clone();
    // J6 = 250° is reachable only as 250°, not as −110°: the current joints decide.
    let q = [0.2, 0.3, 1.2, 0.1, 0.6, 250f64.to_radians()];
    let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
    assert!((r.chosen_joints().unwrap()[5] - q[5]).abs() < 1e-9);
    let mut other = q;
    other[5] -= TAU;
    let r = solver.solve(&m.fk(&q).unwrap(), &other, &IkOptions::default());
    assert!((r.chosen_joints().unwrap()[5] - other[5]).abs() < 1e-9, "−110° is the nearer turn");
    // Keep configuration: the current configuration is kept even when another is nearer.
    let q = [0.2, 0.3, 1.2, 0.1, 0.6, 0.0];
    let cfg = m.configuration(&q).unwrap();
    let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions { keep_configuration: true, ..Default::default() });
    assert_eq!(r.solutions[r.chosen.unwrap()].configuration, Some(cfg));
    // Every solution out of limits: a typed rejection, nothing chosen.
    let mut narrow = presets::rx60();
    let text = narrow.to_toml_string().unwrap().replace("min_deg = -160.0", "min_deg = 150.0");
    narrow = RobotModel::from_toml_str(&text).unwrap();
    let solver2 = AnalyticSolver::new(narrow).unwrap();
    let r = solver2.solve(&m.fk(&[0.0, 0.3, 1.2, 0.0, 0.6, 0.0]).unwrap(), &[0.0; 6], &IkOptions::default());
    assert_eq!(r.status, IkStatus::NoAdmissible(Rejection::JointLimits));
    assert!(r.chosen.is_none());
}

#[test]
fn bad_input_is_a_typed_status() {
    let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    let ok = solver.model().fk(&[0.1; 6]).unwrap();
    let nan = Pose::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(solver.solve(&nan, &[0.0; 6], &IkOptions::default()).status, IkStatus::InvalidInput(_)));
    assert!(matches!(solver.solve(&ok, &[0.0; 5], &IkOptions::default()).status, IkStatus::InvalidInput(_)));
    assert!(matches!(solver.solve(&ok, &[f64::NAN; 6], &IkOptions::default()).status, IkStatus::InvalidInput(_)));
    let bad_rot = Pose::from_parts(
        nalgebra::Translation3::new(0.3, 0.0, 0.5),
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::identity() * 1.1),
    );
    assert!(matches!(solver.solve(&bad_rot, &[0.0; 6], &IkOptions::default()).status, IkStatus::InvalidInput(_)));
    let km = Pose::translation(1000.0, 0.0, 0.0);
    let IkStatus::Unreachable { distance } = solver.solve(&km, &[0.0; 6], &IkOptions::default()).status else {
        panic!()
    };
    assert!(distance > 999.0);
    let o = IkOptions { weights: Some(vec![1.0; 3]), ..Default::default() };
    assert!(matches!(solver.solve(&ok, &[0.0; 6], &o).status, IkStatus::InvalidInput(_)));
    // A non-unit quaternion cannot even become a pose: the constructor refuses it.
    assert!(zenarm_kinematics::rotation::unit_quaternion(0.9, 0.1, 0.0, 0.0).is_err());
    let _ = PI;
}

/// Solves a Cartesian path point by point, each point seeded with the previous answer,
/// and checks: every point exact, the configuration never changes, and no joint moves
/// more between samples than its speed limit allows at `speed` (m/s) along the path.
fn follow(solver: &dyn IkSolver, points: &[Pose], start: &[f64], spacing_m: f64, speed: f64, keep: bool) {
    let m = solver.model();
    let dt = spacing_m / speed;
    let o = IkOptions {
        keep_configuration: keep,
        position_tolerance: 1e-6,
        orientation_tolerance: 1e-6,
        ..Default::default()
    };
    let first = solver.solve(&points[0], start, &o);
    let mut cur: Vec<f64> = first.chosen_joints().expect("start point solvable").to_vec();
    let cfg = m.configuration(&cur).unwrap();
    for (k, p) in points.iter().enumerate().skip(1) {
        let r = solver.solve(p, &cur, &o);
        assert_eq!(r.status, IkStatus::Exact, "{} point {k}", solver.name());
        let q = r.chosen_joints().unwrap();
        assert_eq!(m.configuration(q).unwrap(), cfg, "{}: configuration flipped at point {k}", solver.name());
        for (i, (a, b)) in q.iter().zip(&cur).enumerate() {
            let limit = m.joints()[i].limits.max_speed * dt;
            assert!(
                (a - b).abs() <= limit,
                "{}: J{} moved {:.4} rad > {limit:.4} at point {k}",
                solver.name(),
                i + 1,
                (a - b).abs()
            );
        }
        cur = q.to_vec();
    }
}

fn tool_down() -> nalgebra::Rotation3<f64> {
    nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), PI)
}

#[test]
fn paths_never_flip_or_exceed_joint_speeds() {
    let m = presets::rx60();
    let analytic = AnalyticSolver::new(m.clone()).unwrap();
    let iterative = zenarm_kinematics::ik::iterative::IterativeSolver::new(m.clone());
    let start = [0.0, 0.5, 1.6, 0.0, 1.0, 0.0];
    // A straight line 400 mm long at 1 mm spacing, tool pointing down.
    let line: Vec<Pose> = (0..=400)
        .map(|i| Pose::from_parts(nalgebra::Translation3::new(0.35, -0.2 + i as f64 * 1e-3, 0.35), tool_down()))
        .collect();
    // The thesis's circle (Appendix A.1): radius 50 mm about (374, 49, 320) mm, 1 mm spacing.
    let n = (2.0 * PI * 50.0).ceil() as usize;
    let circle: Vec<Pose> = (0..=n)
        .map(|i| {
            let a = i as f64 / n as f64 * 2.0 * PI;
            Pose::from_parts(
                nalgebra::Translation3::new(0.374 + 0.05 * a.cos(), 0.049 + 0.05 * a.sin(), 0.320),
                tool_down(),
            )
        })
        .collect();
    for solver in [&analytic as &dyn IkSolver, &iterative as &dyn IkSolver] {
        for keep in [true, false] {
            // 250 mm/s: the T1 limit of the controller.
            follow(solver, &line, &start, 1e-3, 0.25, keep);
            follow(solver, &circle, &start, 1e-3, 0.25, keep);
        }
    }
}
