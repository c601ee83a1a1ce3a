//! A category 2 stop in the middle of a straight line: how far the tool leaves the line
//! while the joints ramp down (docs/controller.md, "Stops"). The line is the one
//! `move_linear` streams — one closed-form IK set-point per period along a straight line at
//! a constant speed — and the stop is the operator's (`user-stop`).
//!
//! The stop ramp decelerates every joint in proportion to its speed so that all reach zero
//! together (a path-synchronous ramp): the joints keep the direction they had, and the
//! tool leaves the line only by the line's curvature in joint space over the stopping
//! distance (second order in that distance). Ramping each joint at its own quick-stop rate
//! instead turns the joint direction as the quicker joints stop first.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use common::{Rig, cfg};
use nalgebra::Vector3;
use zenarm_controller::group::GroupState;
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::safety::Mode;
use zenarm_kinematics::Pose;
use zenarm_kinematics::ik::analytic::AnalyticSolver;
use zenarm_kinematics::ik::{IkOptions, IkSolver};

/// Distance of `p` from the line through `a` along the unit vector `u` (m).
fn off_line(p: &Vector3<f64>, a: &Vector3<f64>, u: &Vector3<f64>) -> f64 {
    let d = p - a;
    (d - u * d.dot(u)).norm()
}

/// Streams a line along `dir` at `speed` (m/s), stops after `stop_after_s`, and returns
/// (the largest distance from the line before the stop; after it; of the commanded
/// position during the stop; the stopping distance along the line) in m.
fn stop_on_line(dir: Vector3<f64>, speed: f64, stop_after_s: f64) -> (f64, f64, f64, f64) {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    let model = r.c.model().clone();
    let ik = AnalyticSolver::new(model.clone()).unwrap();
    let q0 = r.snap().joints;
    let start: Pose = model.fk(&q0).unwrap();
    let a = start.translation.vector;
    let u = dir.normalize();
    let dt = r.period as f64 * 1e-9;
    let opts = IkOptions { keep_configuration: true, ..IkOptions::default() };
    let mut q = q0.to_vec();
    let mut before: f64 = 0.0;
    let n = (stop_after_s / dt).round() as usize;
    for k in 1..=n {
        let mut target = start;
        target.translation.vector = a + u * (speed * dt * k as f64);
        let res = ik.solve(&target, &q, &opts);
        q = res.chosen_joints().expect("the line is reachable").to_vec();
        r.c.stream_setpoint(&q, None, SetpointSource::IkPipeline, r.t).unwrap();
        r.cycle();
        let p = model.fk(&r.snap().joints).unwrap().translation.vector;
        before = before.max(off_line(&p, &a, &u));
    }
    assert_eq!(r.snap().group, GroupState::Moving);
    let at_stop = model.fk(&r.snap().joints).unwrap().translation.vector;
    r.c.stop(r.t).unwrap();
    let mut after: f64 = 0.0;
    let mut commanded: f64 = 0.0;
    let mut cycles = 0;
    loop {
        r.cycle();
        let sn = r.snap();
        let p = model.fk(&sn.joints).unwrap().translation.vector;
        after = after.max(off_line(&p, &a, &u));
        let cmd: Vec<f64> = sn.joints.iter().zip(&sn.following_error).map(|(q, e)| q + e).collect();
        commanded = commanded.max(off_line(&model.fk(&cmd).unwrap().translation.vector, &a, &u));
        cycles += 1;
        if r.snap().group == GroupState::Standby || cycles > 5000 {
            break;
        }
    }
    assert_eq!(r.snap().group, GroupState::Standby, "the stop ended");
    // The axes settle onto the reference where the stop left them: watch that too.
    for _ in 0..300 {
        r.cycle();
        let p = model.fk(&r.snap().joints).unwrap().translation.vector;
        after = after.max(off_line(&p, &a, &u));
    }
    let end = model.fk(&r.snap().joints).unwrap().translation.vector;
    (before, after, commanded, (end - at_stop).dot(&u))
}

/// At 100 mm/s, in six directions, the stop adds at most 2 µm to the tool's distance from
/// the line while it moved (the first-order interpolation's own, 0.03–0.05 mm here: it
/// follows the line's curve in joint space with its lag); it also stops ahead along the
/// line, not backwards. Ramping each joint at its own rate left the line by up to 0.34 mm.
#[test]
fn a_category_2_stop_at_100_mm_s_stays_on_the_line() {
    let mut worst: f64 = 0.0;
    for dir in [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(-1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(1.0, 1.0, -1.0),
    ] {
        let (before, after, commanded, ahead) = stop_on_line(dir, 0.1, 0.8);
        eprintln!(
            "line {dir:?} at 100 mm/s: {:.4} mm off it while moving, {:.4} mm during and after the stop \
             (commanded {:.4} mm), stopped {:.2} mm ahead",
            before * 1e3,
            after * 1e3,
            commanded * 1e3,
            ahead * 1e3
        );
        assert!(ahead > 0.0, "the stop went backwards along the line: {ahead}");
        worst = worst.max(after - before);
    }
    assert!(worst < 2e-6, "a category 2 stop left the line by {:.4} mm more than the motion did", worst * 1e3);
}
