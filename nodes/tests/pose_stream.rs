//! The Cartesian client stream (`stream/pose`): poses from the control holder are solved in
//! batches on the selected kinematics node and followed; an unreachable pose and a lost
//! kinematics node each give a controlled stop with their cause; others' poses are ignored.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::time::Duration;

use common::*;
use nalgebra::{Translation3, Vector3};
use zenarm_kinematics::Pose;
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::encode;
use zenarm_wire::msg::*;

/// A stranger's pose: a lease id of its own (or the holder's), signed with a secret of its own.
async fn send_forged(c: &zenoh::Session, lease: &str, seq: u64, p: &Pose) {
    let m = PoseSetpointMsg { v: VERSION, lease: lease.into(), seq, pose: PoseMsg::from_pose(p), end: false };
    let b = encode(&m).unwrap();
    let tag = zenarm_wire::auth::Secret::from_bytes([3; 16]).sign("zenarm/rx60/stream/pose", &b);
    c.put("zenarm/rx60/stream/pose", b).attachment(tag.into_bytes()).await.unwrap();
}

async fn send_pose(ctl: &zenarm_client::Control, p: &Pose) {
    ctl.put_pose(PoseMsg::from_pose(p)).await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_streamed_circle_is_followed_and_bad_streams_stop_in_a_controlled_way() {
    let (node, ep) = listening_session().await;
    let cstop = spawn_controller(&node, None);
    let kin = spawn_kin(&node);
    let client = client_of(&ep).await;
    let other = client_of(&ep).await;
    let (st, history) = watch_state(&client).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&client, "streamer").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    let m = presets::rx60();
    let start = m.fk(&joints(&s0)).unwrap();

    // A stranger's poses (a wrong lease) are ignored: nothing moves.
    let far =
        Pose::from_parts(Translation3::from(start.translation.vector + Vector3::new(0.0, 0.05, 0.0)), start.rotation);
    for seq in 1..=20 {
        send_forged(&other, if seq % 2 == 0 { ctl.lease() } else { "0123456789abcdef" }, 1 << 40 | seq, &far).await;
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let s = wait(&st, 1.0, |_| true).await;
    assert_eq!(s["group"], "standby", "{s}");
    assert!(joints(&s).iter().zip(joints(&s0)).all(|(a, b)| (a - b).abs() < 1e-9));

    // 1. A 30 mm circle in the x-y plane starting at the current pose, 300 poses at 10 ms.
    let (r, n) = (0.03, 300);
    let centre = start.translation.vector - Vector3::new(r, 0.0, 0.0);
    history.lock().unwrap().clear();
    for i in 0..=n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        let p =
            Pose::from_parts(Translation3::from(centre + Vector3::new(r * a.cos(), r * a.sin(), 0.0)), start.rotation);
        send_pose(&ctl, &p).await;
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let moving = wait(&st, 1.0, |_| true).await;
    assert_eq!(moving["group"], "moving", "{moving}");
    assert!(command(&ctl, Command::Stop).await.ok);
    let done = wait(&st, 3.0, |s| s["group"] == "standby").await;
    assert!(done["latched"].is_null(), "{done}");
    let h = history.lock().unwrap().clone();
    let mut worst: f64 = 0.0;
    let mut reach: f64 = 0.0;
    for q in &h {
        let p = m.fk(q).unwrap().translation.vector - centre;
        worst = worst.max(((p.x * p.x + p.y * p.y).sqrt() - r).abs()).max(p.z.abs());
        reach = reach.max((p - (start.translation.vector - centre)).norm());
    }
    eprintln!("streamed circle: {} states, worst deviation {:.4} mm", h.len(), worst * 1e3);
    assert!(h.len() > 200, "{} states", h.len());
    assert!(worst < 0.5e-3, "the TCP left the circle by {:.3} mm", worst * 1e3);
    assert!(reach > 1.9 * r, "it went round the circle (farthest {:.1} mm from the start)", reach * 1e3);

    // 2. A pose out of reach: a controlled stop, cause `unreachable`; the commanded joints
    // (the interpolation's reference) do not move at all.
    let reference = |s: &serde_json::Value| -> Vec<f64> {
        s["reference"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    let before_state = wait(&st, 1.0, |_| true).await;
    let before = reference(&before_state);
    let out = Pose::from_parts(Translation3::new(2.0, 0.0, 0.5), start.rotation);
    send_pose(&ctl, &out).await;
    let s = wait(&st, 2.0, |s| s["latched"]["cause"] == "unreachable").await;
    assert!(
        reference(&s).iter().zip(&before).all(|(a, b)| (a - b).abs() < 1e-9),
        "the reference moved: {before:?} → {s}\n(before: {before_state})"
    );
    assert!(joints(&s).iter().zip(&before).all(|(a, b)| (a - b).abs() < 1e-3), "{s}");

    // 3. The kinematics node goes away during a stream: cause `ik-pipeline-watchdog`.
    assert!(command(&ctl, Command::Reset).await.ok);
    wait(&st, 2.0, |s| s["group"] == "standby" && s["latched"].is_null()).await;
    let here = m.fk(&before).unwrap();
    for i in 0..400 {
        let p = Pose::from_parts(
            Translation3::from(here.translation.vector + Vector3::new(0.0, 0.0, -0.0002 * i as f64)),
            here.rotation,
        );
        send_pose(&ctl, &p).await;
        if i == 100 {
            let _ = kin.send(true);
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
        if st.borrow().as_ref().is_some_and(|m| m.state.group == GroupStateMsg::ErrorStop) {
            break;
        }
    }
    let s = wait(&st, 2.0, |s| s["latched"]["cause"] == "ik-pipeline-watchdog").await;
    assert_ne!(s["group"], "moving");
    let _ = cstop.send(true);
}

/// A stop discards the poses already on their way: with IK answers 40 ms late (a relay
/// queryable in front of the analytic node), stopping right after the last pose leaves
/// solutions in flight. They must not start the robot again after the stop ramp.
#[tokio::test(flavor = "multi_thread")]
async fn a_stop_is_not_followed_by_motion_from_poses_solved_after_it() {
    let (node, ep) = listening_session().await;
    let cstop = spawn_controller(&node, None);
    let _kin = spawn_kin(&node);
    // The slow solver: forwards each batch to the analytic node and answers 40 ms late.
    let relay = node.declare_queryable("zenarm/rx60/kin/slow/ik_batch").await.unwrap();
    let rs = node.clone();
    tokio::spawn(async move {
        while let Ok(q) = relay.recv_async().await {
            let rs = rs.clone();
            tokio::spawn(async move {
                let body = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                tokio::time::sleep(Duration::from_millis(40)).await;
                // Relayed in the encoding it was asked in (the pipeline asks in the binary layout).
                let enc = q.encoding().cloned().unwrap_or_default();
                let replies = rs.get("zenarm/rx60/kin/analytic/ik_batch").payload(body).encoding(enc).await.unwrap();
                if let Ok(r) = replies.recv_async().await {
                    if let Ok(s) = r.result() {
                        let _ = q
                            .reply(q.key_expr().clone(), s.payload().to_bytes().into_owned())
                            .encoding(s.encoding().clone())
                            .await;
                    }
                }
            });
        }
    });
    let client = client_of(&ep).await;
    let (st, history) = watch_state(&client).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&client, "streamer").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    let r = command(&ctl, Command::SelectSolver { solver: "slow".into() }).await;
    assert!(r.ok, "{r:?}");
    let m = presets::rx60();
    let start = m.fk(&joints(&s0)).unwrap();
    for seq in 1..=30u64 {
        let p = Pose::from_parts(
            Translation3::from(start.translation.vector + Vector3::new(0.0, 0.0, -0.0002 * seq as f64)),
            start.rotation,
        );
        send_pose(&ctl, &p).await;
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // Stop at once: the last batches are still being solved.
    assert!(command(&ctl, Command::Stop).await.ok);
    let stopped = wait(&st, 2.0, |s| s["group"] == "standby").await;
    let t_stop = stopped["time_ns"].as_f64().unwrap();
    let n0 = history.lock().unwrap().len();
    tokio::time::sleep(Duration::from_millis(400)).await;
    let after = wait(&st, 1.0, |_| true).await;
    assert!(after["time_ns"].as_f64().unwrap() > t_stop + 3e8, "{after}");
    assert_eq!(after["group"], "standby", "the robot moved again after the stop: {after}");
    assert!(after["latched"].is_null(), "{after}");
    let h = history.lock().unwrap().clone();
    let q_stop = joints(&stopped);
    let drift = h[n0..].iter().flat_map(|q| q.iter().zip(&q_stop).map(|(a, b)| (a - b).abs())).fold(0.0, f64::max);
    assert!(drift < 1e-4, "joints moved by {drift} rad after the stop");
    let _ = cstop.send(true);
}

/// A stream that ends on a pose saying so is held there in standby — however long the
/// silence after it, no watchdog and no stop — and the next pose starts a new stream.
#[tokio::test(flavor = "multi_thread")]
async fn a_pose_stream_ended_by_its_last_pose_is_held_without_a_stop() {
    let (node, ep) = listening_session().await;
    let cstop = spawn_controller(&node, None);
    let _kin = spawn_kin(&node);
    let client = client_of(&ep).await;
    let (st, _) = watch_state(&client).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&client, "streamer").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    let m = presets::rx60();
    let mut here = m.fk(&joints(&s0)).unwrap();
    for stream in 0..2 {
        // 10 mm down in 50 poses at 10 ms, the last one the end.
        let mut p = here;
        for i in 1..=50 {
            p = Pose::from_parts(
                Translation3::from(here.translation.vector + Vector3::new(0.0, 0.0, -0.0002 * i as f64)),
                here.rotation,
            );
            let msg = PoseMsg::from_pose(&p);
            if i == 50 { ctl.put_last_pose(msg).await } else { ctl.put_pose(msg).await }.unwrap();
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        tokio::time::sleep(Duration::from_millis(400)).await;
        let goal = p.translation.vector;
        let held = wait_msg(&st, 2.0, |s| {
            s.state.group == GroupStateMsg::Standby && (Vector3::from(s.state.tcp_m) - goal).norm() < 0.05e-3
        })
        .await;
        assert!(held.state.latched.is_none(), "stream {stream}: {:?}", held.state.latched);
        assert!(held.stops.is_empty(), "stream {stream}: {:?}", held.stops);
        here = p;
    }
    let _ = cstop.send(true);
}
