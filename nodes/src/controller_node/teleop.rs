//! Jogging and teleoperation: the control holder publishes twists (`teleop/twist`); the
//! controller integrates them into flange poses every 10 ms and feeds them to its
//! Cartesian stream (solved on the selected kinematics node), so a keyboard, a 3-D mouse,
//! a gamepad or a vision sensor drives the arm without changing the controller.
//!
//! The speed is capped (T1: 96 % of 250 mm/s at the flange; AUTO: 500 mm/s; 1 rad/s
//! turning); a step the arm cannot reach in its configuration is not taken (the arm waits at
//! the edge); the enabling device and every other interlock act through the stream as
//! for any motion. A zero twist for 300 ms, or no twist for 100 ms, ends the jog with a
//! controlled stop (no reset needed). Publish at 20 Hz or more: a twist counts for 100 ms.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Rotation3, Translation3, Vector3};
use zenarm_controller::group::GroupState;
use zenarm_controller::safety::Mode;
use zenarm_kinematics::Pose;
use zenarm_kinematics::ik::analytic::AnalyticSolver;
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus};

use super::commands::{Node, PoseIn};
use super::control_loop::Cmd;
use super::shared::now_ns;

/// The latest twist and when it came (monotonic ns).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Twist {
    pub linear: Vector3<f64>,
    pub angular: Vector3<f64>,
    pub at_ns: u64,
}

const PERIOD: Duration = Duration::from_millis(10);
const SILENCE: Duration = Duration::from_millis(100);
const IDLE: Duration = Duration::from_millis(300);

/// The jog loop; ends when the poses' receiver is gone.
pub(crate) async fn run(node: Arc<Node>) {
    let Ok(solver) = AnalyticSolver::new(node.model.clone()) else {
        eprintln!("controller node: no closed-form solver for the jog loop; jogging is off");
        return;
    };
    let poses = node.pose_sender();
    let t1_cap_mm_s = node.cfg.t1_tcp_speed_mm_s;
    let mut tick = tokio::time::interval(PERIOD);
    let mut jog: Option<(Pose, u64)> = None; // the commanded flange pose, last motion (ns)
    let dt = PERIOD.as_secs_f64();
    let (silence, idle) = (SILENCE.as_nanos() as u64, IDLE.as_nanos() as u64);
    loop {
        tick.tick().await;
        let Some(snap) = node.shared.snapshot() else { continue };
        let now = now_ns();
        let tw = node.twist.lock().ok().and_then(|g| *g).filter(|t| now.saturating_sub(t.at_ns) < silence);
        let moving = tw.is_some_and(|t| t.linear.norm() > 1e-9 || t.angular.norm() > 1e-9);
        match jog {
            None => {
                if moving && snap.group == GroupState::Standby && snap.homed {
                    if let Ok(p) = solver.model().fk(&snap.joints) {
                        jog = Some((p, now));
                    }
                }
            }
            Some(_) if !matches!(snap.group, GroupState::Standby | GroupState::Moving) => {
                jog = None; // stopped by something else: a new jog starts from where it is
                continue;
            }
            Some(_) => {}
        }
        let Some((mut pose, mut last)) = jog else { continue };
        if let (true, Some(t)) = (moving, tw) {
            let cap = if snap.mode == Mode::T1 { 0.96 * t1_cap_mm_s * 1e-3 } else { 0.5 };
            let v = if t.linear.norm() > cap { t.linear * (cap / t.linear.norm()) } else { t.linear };
            let w = if t.angular.norm() > 1.0 { t.angular / t.angular.norm() } else { t.angular };
            let next = Pose::from_parts(
                Translation3::from(pose.translation.vector + v * dt),
                Rotation3::from_scaled_axis(w * dt) * pose.rotation,
            );
            // Only a step the arm can take in its configuration (it waits at the edge).
            let o = IkOptions { keep_configuration: true, ..Default::default() };
            let r = solver.solve(&next, &snap.joints, &o);
            if r.status == IkStatus::Exact {
                pose = next;
            }
            last = now;
        } else if now.saturating_sub(last) > idle {
            node.fire(Cmd::EndStream); // at rest on the held pose: standby, not a stop
            jog = None;
            continue;
        }
        jog = Some((pose, last));
        if poses.send(PoseIn { halts: node.shared.halts(), at_ns: now, pose }).await.is_err() {
            break;
        }
    }
}
