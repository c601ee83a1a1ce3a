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

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use nalgebra::{Rotation3, Translation3, Vector3};
use tokio::sync::oneshot;
use zenarm_controller::group::GroupState;
use zenarm_controller::safety::Mode;
use zenarm_kinematics::Pose;
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus};

use super::{Cmd, Request, Shared};

/// The latest twist and when it came.
#[derive(Debug, Clone, Copy)]
pub(super) struct Twist {
    pub linear: Vector3<f64>,
    pub angular: Vector3<f64>,
    pub at: Instant,
}

const PERIOD: Duration = Duration::from_millis(10);
const SILENCE: Duration = Duration::from_millis(100);
const IDLE: Duration = Duration::from_millis(300);

/// The jog loop; ends when the poses' receiver is gone.
pub(super) async fn run(
    shared: Arc<Shared>,
    solver: Box<dyn IkSolver>,
    twist: Arc<Mutex<Option<Twist>>>,
    poses: tokio::sync::mpsc::Sender<(u64, Pose)>,
    control: mpsc::Sender<Request>,
    t1_cap_mm_s: f64,
) {
    let mut tick = tokio::time::interval(PERIOD);
    let mut jog: Option<(Pose, Instant)> = None; // the commanded flange pose, last motion
    let dt = PERIOD.as_secs_f64();
    loop {
        tick.tick().await;
        let Some((snap, _, _)) = shared.snapshot.lock().ok().and_then(|g| g.clone()) else { continue };
        let now = Instant::now();
        let tw = twist.lock().ok().and_then(|g| *g).filter(|t| now.duration_since(t.at) < SILENCE);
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
        } else if now.duration_since(last) > IDLE {
            let (rtx, _) = oneshot::channel();
            let _ = control.send(Request { cmd: Cmd::Stop, reply: rtx });
            jog = None;
            continue;
        }
        jog = Some((pose, last));
        if poses.send((shared.halts.load(Ordering::Acquire), pose)).await.is_err() {
            break;
        }
    }
}
