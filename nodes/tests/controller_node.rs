//! The controller node over real zenoh sessions on loopback: power → home → move joint →
//! stop; a second client refused while the first holds control; a lapsed lease stops the
//! robot; malformed and out-of-range commands get typed error replies and change nothing.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::time::Duration;

use common::*;
use zenarm_wire::codec::encode;
use zenarm_wire::msg::*;

struct Rig {
    client: zenoh::Session,
    state: StateRx,
    stop: tokio::sync::watch::Sender<bool>,
}

async fn start() -> Rig {
    let (node, ep) = listening_session().await;
    let stop = spawn_controller(&node, None);
    let client = client_of(&ep).await;
    let (state, _) = watch_state(&client).await;
    wait_msg(&state, 5.0, |m| !m.safety.io_silent).await;
    Rig { client, state, stop }
}

impl Rig {
    async fn wait(&self, pred: impl FnMut(&serde_json::Value) -> bool, secs: f64) -> serde_json::Value {
        wait(&self.state, secs, pred).await
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn full_cycle_and_single_point_of_control() {
    let r = start().await;
    let a = acquire_ttl(&r.client, "alice", 2000.0).await.unwrap();
    // A second client is refused while alice holds control, and so are its commands.
    let e = acquire_ttl(&r.client, "bob", 2000.0).await.err().unwrap();
    assert!(e.message.as_deref().unwrap_or("").contains("controlled by alice"), "{e:?}");
    let forged = CommandRequest::new(Some("0123456789abcdef"), Some(1), Command::Power { on: true });
    let e = signed_raw(&r.client, &a, "power", forged.encode().unwrap()).await;
    assert_eq!(e.code.as_deref(), Some("not-holder"));
    // Power, home, move, stop.
    assert!(command(&a, Command::Power { on: true }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    let e =
        command(&a, Command::MoveJoint { target: vec![0.3, 0.6, 1.4, 0.0, 0.7, 0.0], speed_fraction: Some(0.5) }).await;
    assert!(!e.ok && e.message.as_deref().unwrap_or("").contains("zenarm home"), "{e:?}");
    assert!(command(&a, Command::Home).await.ok);
    r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    let target = [0.3, 0.6, 1.4, 0.0, 0.7, 0.0];
    let ok = command(&a, Command::MoveJoint { target: target.to_vec(), speed_fraction: Some(0.5) }).await;
    assert!(ok.ok, "{ok:?}");
    r.wait(|s| s["group"] == "moving", 2.0).await;
    let s = r.wait(|s| s["group"] == "standby", 20.0).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s2 = r.wait(|_| true, 1.0).await;
    for i in 0..6 {
        let q = s2["joints"][i].as_f64().unwrap();
        assert!((q - target[i]).abs() < 2e-3, "J{} at {q}, target {} ({s})", i + 1, target[i]);
    }
    // Anyone may stop.
    assert!(stop(&r.client).await.ok);
    let _ = r.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_lapsed_lease_stops_the_robot() {
    let r = start().await;
    let a = acquire_ttl(&r.client, "carol", 200.0).await.unwrap();
    assert!(command(&a, Command::Power { on: true }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(command(&a, Command::Home).await.ok);
    r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    assert!(
        command(&a, Command::MoveJoint { target: vec![2.0, 0.5, 1.5, 0.0, 0.8, 0.0], speed_fraction: Some(0.3) })
            .await
            .ok
    );
    r.wait(|s| s["group"] == "moving", 2.0).await;
    // No more heartbeats (the holder is gone): within the 200 ms lease the robot stops.
    drop(a);
    r.wait(|s| s["latched"]["cause"] == "lease-expired", 2.0).await;
    let s = r.wait(|s| s["velocities"].as_array().unwrap().iter().all(|v| v.as_f64().unwrap() == 0.0), 2.0).await;
    assert_eq!(s["group"], "error-stop");
    // Control is free again; the next holder must reset before moving.
    let b = acquire_ttl(&r.client, "dave", 1000.0).await.unwrap();
    let e =
        command(&b, Command::MoveJoint { target: vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0], speed_fraction: Some(0.3) }).await;
    assert!(!e.ok);
    assert!(command(&b, Command::Reset).await.ok);
    let _ = r.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn malformed_and_out_of_range_commands_are_refused_and_change_nothing() {
    let r = start().await;
    let a = acquire_ttl(&r.client, "erin", 3000.0).await.unwrap();
    assert!(command(&a, Command::Power { on: true }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(command(&a, Command::Home).await.ok);
    let before = r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    let signed = |c: Command| CommandRequest::new(Some(a.lease()), Some(a.next_seq()), c).encode().unwrap();
    let lease = a.lease().to_string();
    for (verb, bytes, code) in [
        ("power", b"{not json".to_vec(), "malformed"),
        (
            "power",
            format!(r#"{{"v":2,"lease":"{lease}","seq":{},"on":true,"turbo":1}}"#, a.next_seq()).into_bytes(),
            "malformed",
        ),
        ("warp", signed(Command::Home), "unknown-verb"),
        (
            "move_joint",
            format!(r#"{{"v":2,"lease":"{lease}","seq":{},"target":[0,0,0,0,0,null]}}"#, a.next_seq()).into_bytes(),
            "malformed",
        ),
        // A NaN speed from a Rust client cannot be encoded; written by hand it is null: refused.
        (
            "move_joint",
            format!(
                r#"{{"v":2,"lease":"{lease}","seq":{},"target":[0.3,0.6,1.4,0,0.7,0],"speed_fraction":null}}"#,
                a.next_seq()
            )
            .into_bytes(),
            "malformed",
        ),
        ("move_joint", signed(Command::MoveJoint { target: vec![9.0; 6], speed_fraction: None }), "refused"),
        ("move_joint", signed(Command::MoveJoint { target: vec![0.0; 5], speed_fraction: None }), "invalid-value"),
        (
            "mode",
            format!(r#"{{"v":2,"lease":"{lease}","seq":{},"mode":"fast"}}"#, a.next_seq()).into_bytes(),
            "malformed",
        ),
        ("lease", b"[]".to_vec(), "malformed"),
    ] {
        let e = signed_raw(&r.client, &a, verb, bytes.clone()).await;
        assert!(!e.ok);
        assert_eq!(e.code.as_deref(), Some(code), "{verb} {}: {e:?}", String::from_utf8_lossy(&bytes));
        assert!(e.message.as_deref().is_some_and(|m| !m.is_empty()));
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let after = r.wait(|_| true, 1.0).await;
    assert_eq!(after["group"], "standby");
    assert_eq!(after["joints"], before["joints"], "a refused command moved the robot");
    let _ = r.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn joint_stream_from_the_holder_moves_and_its_silence_stops() {
    let r = start().await;
    let a = acquire_ttl(&r.client, "frank", 3000.0).await.unwrap();
    assert!(command(&a, Command::Power { on: true }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(command(&a, Command::Home).await.ok);
    let s0 = r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    let q0 = joints(&s0);
    let key = "zenarm/rx60/stream/joints";
    // A stranger's set-points are dropped, however they are labelled: nothing moves.
    for seq in 1..10 {
        let mut q = q0.clone();
        q[0] += 0.01 * seq as f64;
        for lease in ["0123456789abcdef", a.lease()] {
            let m = JointSetpointMsg { v: VERSION, lease: lease.into(), seq, joints: q.clone(), end: false };
            r.client.put(key, encode(&m).unwrap()).await.unwrap(); // no signature
            let forged = zenarm_wire::auth::Secret::from_bytes([7; 16]).sign(key, &encode(&m).unwrap());
            r.client.put(key, encode(&m).unwrap()).attachment(forged.into_bytes()).await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(r.wait(|_| true, 1.0).await["group"], "standby");
    // The holder's 50 Hz stream moves J1 by 0.2 rad over 1 s…
    for k in 1..=50u64 {
        let mut q = q0.clone();
        q[0] += 0.004 * k as f64;
        a.put_joints(&q).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // …and when it falls silent the set-point watchdog stops the robot (category 2).
    let s = r.wait(|s| s["latched"]["cause"] == "setpoint-watchdog", 2.0).await;
    let q1 = s["joints"][0].as_f64().unwrap();
    assert!(q1 - q0[0] > 0.15, "J1 followed the stream ({} rad)", q1 - q0[0]);
    assert!(s["powered"].as_array().unwrap().iter().all(|p| p == true), "power kept");
    let _ = r.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_joint_stream_ended_by_its_last_set_point_is_held_without_a_stop() {
    let r = start().await;
    let a = acquire_ttl(&r.client, "erin", 3000.0).await.unwrap();
    assert!(command(&a, Command::Power { on: true }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(command(&a, Command::Home).await.ok);
    let s0 = r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    let q0 = joints(&s0);
    // Two streams, each 0.1 rad of J2 at 50 Hz ending on a set-point that says so, each
    // followed by silence of four watchdogs: held in standby, nothing latched or logged.
    let mut last = q0.clone();
    for stream in 0..2 {
        for k in 1..=25u64 {
            let mut q = last.clone();
            q[1] += 0.004;
            if k == 25 {
                a.put_last_joints(&q).await.unwrap();
            } else {
                a.put_joints(&q).await.unwrap();
            }
            last = q;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        tokio::time::sleep(Duration::from_millis(400)).await;
        // The held reference is the last set-point; the joints settle on it.
        let m = wait_msg(&r.state, 2.0, |m| {
            json(m)["group"] == "standby"
                && (m.state.reference[1] - last[1]).abs() < 1e-9
                && (m.state.joints[1] - last[1]).abs() < 1e-4
        })
        .await;
        assert!(m.state.latched.is_none(), "stream {stream}: {:?}", m.state.latched);
        assert!(m.stops.is_empty(), "stream {stream}: {:?}", m.stops);
    }
    let _ = r.stop.send(true);
}
