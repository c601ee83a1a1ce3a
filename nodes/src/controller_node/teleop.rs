//! Jogging and teleoperation: the control holder publishes twists (`teleop/twist`); the
//! controller integrates them into flange poses every 10 ms and feeds them to its
//! Cartesian stream (solved on the selected kinematics node), so a keyboard, a 3-D mouse,
//! a gamepad or a vision sensor drives the arm without changing the controller.
//!
//! The speed is capped (T1: 96 % of 250 mm/s at the flange; AUTO: 500 mm/s; 1 rad/s
//! turning); a step the arm cannot reach in its configuration is not taken (the arm waits at
//! the edge); the enabling device and every other interlock act through the stream as
//! for any motion. A twist with `joints_rad_s` is a joint jog: the joints are integrated
//! here (each at most half its speed limit, kept inside its range, and in T1 the whole
//! step slowed until the TCP moves at most 96 % of 250 mm/s) and fed to the joint stream.
//! A zero twist for 300 ms, or no twist for 100 ms, ends the jog on the pose it reached:
//! back to standby, not a stop. Publish at 20 Hz or more: a twist counts for 100 ms.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Rotation3, Translation3};
use zenarm_controller::group::GroupState;
use zenarm_controller::safety::Mode;
use zenarm_kinematics::Pose;
use zenarm_kinematics::ik::analytic::AnalyticSolver;
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus};

use super::context::{Node, PoseIn, Twist};
use super::control_loop::Cmd;
use super::shared::now_ns;

impl Twist {
    fn moving(&self) -> bool {
        self.linear.norm() > 1e-9
            || self.angular.norm() > 1e-9
            || self.joints.is_some_and(|q| q.iter().any(|v| v.abs() > 1e-9))
    }
}

const PERIOD: Duration = Duration::from_millis(10);
const SILENCE: Duration = Duration::from_millis(100);
const IDLE: Duration = Duration::from_millis(300);

/// A joint jog stays this far inside each joint's range (rad): the soft limit is never
/// reached by jogging, so no limit stop is needed to end one.
const JOINT_JOG_MARGIN: f64 = 0.01;

/// A joint jog's speed per joint, as a share of the joint's speed limit.
const JOINT_JOG_SHARE: f64 = 0.5;

/// What the jog commands: a flange pose (Cartesian) or joints, and when it last moved (ns).
#[derive(Debug, Clone, Copy)]
enum Jog {
    Cartesian(Pose, u64),
    Joints([f64; 6], u64),
}

/// The jog loop; ends when the poses' receiver is gone.
pub(crate) async fn run(node: Arc<Node>) {
    let Ok(solver) = AnalyticSolver::new(node.model.clone()) else {
        eprintln!("controller node: no closed-form solver for the jog loop; jogging is off");
        return;
    };
    let poses = node.pose_sender();
    let t1_cap_mm_s = node.cfg.t1_tcp_speed_mm_s;
    let mut tick = tokio::time::interval(PERIOD);
    let mut jog: Option<Jog> = None;
    let dt = PERIOD.as_secs_f64();
    let (silence, idle) = (SILENCE.as_nanos() as u64, IDLE.as_nanos() as u64);
    loop {
        tick.tick().await;
        let Some(snap) = node.shared.snapshot() else { continue };
        let now = now_ns();
        let tw = node.twist.lock().ok().and_then(|g| *g).filter(|t| now.saturating_sub(t.at_ns) < silence);
        let moving = tw.is_some_and(|t| t.moving());
        let wants_joints = tw.is_some_and(|t| t.joints.is_some());
        match jog {
            None => {
                if moving && snap.group == GroupState::Standby && snap.homed {
                    jog = if wants_joints {
                        Some(Jog::Joints(snap.joints, now))
                    } else {
                        solver.model().fk(&snap.joints).ok().map(|p| Jog::Cartesian(p, now))
                    };
                }
            }
            Some(_) if !matches!(snap.group, GroupState::Standby | GroupState::Moving) => {
                jog = None; // stopped by something else: a new jog starts from where it is
                continue;
            }
            // A jog of the other kind ends this one first (it starts after the end).
            Some(Jog::Cartesian(..)) if moving && wants_joints => {
                node.fire(Cmd::EndStream);
                jog = None;
                continue;
            }
            Some(Jog::Joints(..)) if moving && !wants_joints => {
                node.fire(Cmd::EndStream);
                jog = None;
                continue;
            }
            Some(_) => {}
        }
        let t1 = snap.mode == Mode::T1;
        let next = match (jog, tw) {
            (None, _) => continue,
            (Some(Jog::Cartesian(pose, _)), Some(t)) if moving => {
                let cap = if t1 { 0.96 * t1_cap_mm_s * 1e-3 } else { 0.5 };
                let v = if t.linear.norm() > cap { t.linear * (cap / t.linear.norm()) } else { t.linear };
                let w = if t.angular.norm() > 1.0 { t.angular / t.angular.norm() } else { t.angular };
                let next = Pose::from_parts(
                    Translation3::from(pose.translation.vector + v * dt),
                    Rotation3::from_scaled_axis(w * dt) * pose.rotation,
                );
                // Only a step the arm can take in its configuration (it waits at the edge).
                let o = IkOptions { keep_configuration: true, ..Default::default() };
                let r = solver.solve(&next, &snap.joints, &o);
                Jog::Cartesian(if r.status == IkStatus::Exact { next } else { pose }, now)
            }
            (Some(Jog::Joints(q, _)), Some(t)) if moving => {
                let cap = if t1 { Some(0.96 * t1_cap_mm_s * 1e-3) } else { None };
                Jog::Joints(joint_step(solver.model(), &q, &t.joints.unwrap_or_default(), dt, cap), now)
            }
            (Some(j), _) => {
                let last = match j {
                    Jog::Cartesian(_, l) | Jog::Joints(_, l) => l,
                };
                if now.saturating_sub(last) > idle {
                    node.fire(Cmd::EndStream); // at rest on the held pose: standby, not a stop
                    jog = None;
                    continue;
                }
                j
            }
        };
        jog = Some(next);
        let halts = node.shared.halts();
        match next {
            Jog::Cartesian(pose, _) => {
                if poses.send(PoseIn { halts, at_ns: now, pose, end: false }).await.is_err() {
                    break;
                }
            }
            // Straight into the client joint stream: no IK, so a joint jog goes through
            // the wrist singularity as the operator asked.
            Jog::Joints(q, _) => {
                node.joint_setpoint_in(halts, q);
            }
        }
    }
}

/// One step of a joint jog: each joint at most [`JOINT_JOG_SHARE`] of its speed limit,
/// kept [`JOINT_JOG_MARGIN`] inside its range, and the whole step scaled so the TCP moves
/// at most `tcp_cap_m_s` (T1) — measured as the TCP's displacement over the step.
pub(crate) fn joint_step(
    model: &zenarm_kinematics::RobotModel,
    q: &[f64; 6],
    qd: &[f64; 6],
    dt: f64,
    tcp_cap_m_s: Option<f64>,
) -> [f64; 6] {
    let mut v = [0.0; 6];
    for (k, j) in model.joints().iter().enumerate().take(6) {
        let max = JOINT_JOG_SHARE * j.limits.max_speed;
        v[k] = qd[k].clamp(-max, max);
    }
    let step = |s: f64| -> [f64; 6] {
        let mut n = *q;
        for (k, j) in model.joints().iter().enumerate().take(6) {
            let (lo, hi) = (j.limits.min + JOINT_JOG_MARGIN, j.limits.max - JOINT_JOG_MARGIN);
            // Towards the range only: a joint outside it (it may not be after homing) is not pushed further.
            let x = q[k] + v[k] * s * dt;
            n[k] = if x > hi && v[k] > 0.0 {
                q[k].max(hi)
            } else if x < lo && v[k] < 0.0 {
                q[k].min(lo)
            } else {
                x
            };
        }
        n
    };
    let mut next = step(1.0);
    if let (Some(cap), Ok(a), Ok(b)) = (tcp_cap_m_s, model.fk_tcp(q), model.fk_tcp(&next)) {
        let speed = (b.translation.vector - a.translation.vector).norm() / dt;
        if speed > cap {
            next = step(cap / speed);
        }
    }
    next
}
