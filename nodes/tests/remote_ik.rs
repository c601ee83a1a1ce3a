//! Cartesian motion through the remote kinematics node: a straight line streamed ahead of
//! the control loop; the kinematics node killed mid-path gives a controlled stop with the
//! cause reported and no joint jump; motion resumes after a new node appears and the user
//! re-issues the move.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::time::Duration;

use common::{
    acquire, client_of, command, joints, listening_session, spawn_controller, spawn_kin, wait, wait_msg, watch_state,
};
use zenarm_kinematics::model::presets;
use zenarm_wire::msg::*;

#[tokio::test(flavor = "multi_thread")]
async fn linear_moves_through_the_remote_node_and_a_lost_node_stops_the_robot() {
    let (node, ep) = listening_session().await;
    let cstop = spawn_controller(&node, None);
    let kin = spawn_kin(&node);
    let client = client_of(&ep).await;
    let (st, history) = watch_state(&client).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&client, "t").await.unwrap();
    assert!(command(&ctl, Command::Power { on: true }).await.ok);
    wait(&st, 3.0, |s| s["group"] == "standby").await;
    assert!(command(&ctl, Command::Home).await.ok);
    let s0 = wait(&st, 5.0, |s| s["homed"] == true && s["group"] == "standby").await;

    // 1. A 100 mm line at 100 mm/s, tool orientation held.
    let m = presets::rx60();
    let start = m.fk(&joints(&s0)).unwrap();
    let target = zenarm_kinematics::Pose::from_parts(
        nalgebra::Translation3::from(start.translation.vector + nalgebra::Vector3::new(0.0, 0.1, 0.0)),
        start.rotation,
    );
    let r = command(&ctl, Command::MoveLinear { pose: PoseMsg::from_pose(&target), speed_mm_s: 100.0 }).await;
    assert!(r.ok, "{r:?}");
    wait(&st, 2.0, |s| s["group"] == "moving").await;
    let s1 = wait(&st, 10.0, |s| s["group"] == "standby").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s1b = wait(&st, 1.0, |_| true).await;
    assert!(s1["latched"].is_null(), "{s1}");
    let reached = m.fk(&joints(&s1b)).unwrap().translation.vector;
    assert!(
        (reached - target.translation.vector).norm() < 1e-3,
        "ended {:.2} mm from the target",
        (reached - target.translation.vector).norm() * 1e3
    );

    // 2. A long line; the kinematics node goes away mid-path.
    let back = zenarm_kinematics::Pose::from_parts(
        nalgebra::Translation3::from(target.translation.vector - nalgebra::Vector3::new(0.0, 0.25, 0.0)),
        target.rotation,
    );
    history.lock().unwrap().clear();
    let r = command(&ctl, Command::MoveLinear { pose: PoseMsg::from_pose(&back), speed_mm_s: 100.0 }).await;
    assert!(r.ok, "{r:?}");
    wait(&st, 2.0, |s| s["group"] == "moving").await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let killed = std::time::Instant::now();
    let _ = kin.send(true);
    wait(&st, 3.0, |s| s["latched"]["cause"] == "ik-pipeline-watchdog").await;
    // docs/protocol.md: the stop begins after the look-ahead (200 ms) and the core's IK
    // watchdog (100 ms), seen here at the next state message (measured ~390 ms; bound 600).
    let began = killed.elapsed();
    eprintln!("the kinematics node died; the stop began {} ms later", began.as_millis());
    assert!(began < Duration::from_millis(600), "the stop began {began:?} after the node died");
    let s2 = wait(&st, 3.0, |s| s["velocities"].as_array().unwrap().iter().all(|v| v.as_f64().unwrap() == 0.0)).await;
    assert_eq!(s2["group"], "error-stop");
    // No joint jump: between state samples (10 ms) no joint moved more than its speed allows.
    let h = history.lock().unwrap().clone();
    for w in h.windows(2) {
        for (k, (a, b)) in w[0].iter().zip(&w[1]).enumerate() {
            let vmax = m.joints()[k].limits.max_speed;
            assert!((a - b).abs() <= vmax * 0.011 * 1.5, "J{} jumped {} rad", k + 1, (a - b).abs());
        }
    }
    let stopped_at = joints(&s2);
    let d = (m.fk(&stopped_at).unwrap().translation.vector - back.translation.vector).norm();
    assert!(d > 0.01, "it stopped on the path, short of the end ({d} m left)");
    // 3. A new node appears; after a reset the user re-issues the move and it completes.
    let _kin2 = spawn_kin(&node);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(command(&ctl, Command::Reset).await.ok);
    wait(&st, 2.0, |s| s["group"] == "standby").await;
    let r = command(&ctl, Command::MoveLinear { pose: PoseMsg::from_pose(&back), speed_mm_s: 150.0 }).await;
    assert!(r.ok, "{r:?}");
    wait(&st, 2.0, |s| s["group"] == "moving").await;
    wait(&st, 10.0, |s| s["group"] == "standby").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s3 = wait(&st, 1.0, |_| true).await;
    let reached = m.fk(&joints(&s3)).unwrap().translation.vector;
    assert!((reached - back.translation.vector).norm() < 1e-3);
    let _ = cstop.send(true);
}
