//! The iterative solver: convergence from near and random seeds, limits, any chain
//! (a URDF arm without a spherical wrist), agreement with the closed form, bad input.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, TargetFrame, iterative::IterativeSolver};
use zenarm_kinematics::model::RobotModel;
use zenarm_kinematics::model::presets;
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
    fn joints(&mut self, m: &RobotModel) -> Vec<f64> {
        m.joints().iter().map(|j| j.limits.min + self.next() * j.limits.span()).collect()
    }
}

fn opts() -> IkOptions {
    IkOptions { position_tolerance: 1e-6, orientation_tolerance: 1e-6, time_budget_s: 0.05, ..Default::default() }
}

#[test]
fn converges_from_nearby_seeds_and_respects_limits() {
    let s = IterativeSolver::new(presets::rx60());
    let m = s.model().clone();
    let mut rng = Rng::new(5);
    for _ in 0..500 {
        let q = rng.joints(&m);
        let seed: Vec<f64> = q.iter().map(|v| v + (rng.next() - 0.5) * 0.02).collect();
        let target = m.fk(&q).unwrap();
        let r = s.solve(&target, &seed, &opts());
        assert_eq!(r.status, IkStatus::Exact, "{q:?}");
        let c = r.chosen_joints().unwrap();
        assert!(m.first_limit_violation(c).is_none());
        // The solver's residual is what FK says.
        let (dp, dr) = pose_distance(&m.fk(c).unwrap(), &target);
        assert!(dp <= 1e-6 && dr <= 1e-6);
    }
}

#[test]
fn converges_from_random_seeds_with_restarts() {
    let s = IterativeSolver::new(presets::puma560());
    let m = s.model().clone();
    let mut rng = Rng::new(9);
    let mut ok = 0;
    for k in 0..300 {
        let q = rng.joints(&m);
        let seed = rng.joints(&m);
        let r = s.solve(&m.fk(&q).unwrap(), &seed, &IkOptions { seed: k + 1, ..opts() });
        if r.status == IkStatus::Exact {
            ok += 1;
        }
    }
    assert!(ok >= 297, "{ok}/300 solved from random seeds");
}

#[test]
fn solves_a_chain_without_a_spherical_wrist() {
    // A 5-joint URDF arm with offsets everywhere: no closed form applies.
    let urdf = r#"<robot name="odd">
      <link name="b"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="l5"/>
      <joint name="j1" type="revolute"><parent link="b"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.05 0.02 0.1" rpy="0.1 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0.01"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
      <joint name="j4" type="prismatic"><parent link="l3"/><child link="l4"/><origin xyz="0.25 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
      <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/><origin xyz="0.05 0 0"/><axis xyz="1 0 0.2"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    </robot>"#;
    let m = RobotModel::from_urdf_str(urdf, None).unwrap();
    let s = IterativeSolver::new(m.clone());
    let mut rng = Rng::new(21);
    for _ in 0..50 {
        let q = rng.joints(&m);
        let target = m.fk(&q).unwrap();
        // 5 joints cannot reach an arbitrary 6-D pose, but this one is reachable by construction.
        let seed: Vec<f64> = q.iter().map(|v| v + 0.05).collect();
        let r = s.solve(&target, &seed, &opts());
        assert_eq!(r.status, IkStatus::Exact);
    }
}

#[test]
fn tcp_targets_and_unreachable_poses() {
    let m = presets::rx60().with_tool(Pose::translation(0.0, 0.0, 0.065));
    let s = IterativeSolver::new(m.clone());
    let q = [0.2, 0.4, 1.0, 0.1, 0.6, 0.3];
    let r = s.solve(&m.fk_tcp(&q).unwrap(), &[0.0; 6], &IkOptions { frame: TargetFrame::Tcp, ..opts() });
    assert_eq!(r.status, IkStatus::Exact);
    let (dp, _) = pose_distance(&m.fk_tcp(r.chosen_joints().unwrap()).unwrap(), &m.fk_tcp(&q).unwrap());
    assert!(dp <= 1e-6);
    // 1 km away: the best attempt, marked approximate with its residual, within the budget.
    let far = Pose::translation(1000.0, 0.0, 0.0);
    let t = std::time::Instant::now();
    let r = s.solve(&far, &[0.0; 6], &IkOptions { time_budget_s: 0.01, ..opts() });
    assert!(t.elapsed().as_secs_f64() < 0.5);
    let IkStatus::Approximate { position_error, .. } = r.status else { panic!("{:?}", r.status) };
    assert!(position_error > 998.0);
}

#[test]
fn bad_input_is_a_typed_status() {
    let s = IterativeSolver::new(presets::rx60());
    let t = s.model().fk(&[0.1; 6]).unwrap();
    assert!(matches!(
        s.solve(&Pose::translation(f64::NAN, 0.0, 0.0), &[0.0; 6], &opts()).status,
        IkStatus::InvalidInput(_)
    ));
    assert!(matches!(s.solve(&t, &[0.0; 2], &opts()).status, IkStatus::InvalidInput(_)));
    assert!(matches!(
        s.solve(&t, &[0.0; 6], &IkOptions { time_budget_s: -1.0, ..opts() }).status,
        IkStatus::InvalidInput(_)
    ));
}
