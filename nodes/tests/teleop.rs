//! Jogging through `teleop/twist`: only the holder's twists move the arm, along the twist;
//! silence ends the jog with a controlled stop (no latch); releasing the enabling device in
//! T1 stops it with its cause.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::time::Duration;

use common::*;
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::encode;
use zenarm_wire::msg::*;

async fn twists(c: &zenarm_client::Control, lin: [f64; 3], ms: u64) {
    for _ in 0..ms / 20 {
        c.put_twist(lin, [0.0; 3]).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A stranger's twists: the holder's lease id, a secret of its own.
async fn forged_twists(c: &zenoh::Session, lease: &str, lin: [f64; 3], ms: u64) {
    for seq in 0..ms / 20 {
        let m = TwistMsg {
            v: VERSION,
            lease: lease.into(),
            seq: (1 << 50) + seq,
            linear_m_s: lin,
            angular_rad_s: [0.0; 3],
            joints_rad_s: None,
        };
        let b = encode(&m).unwrap();
        let tag = zenarm_wire::auth::Secret::from_bytes([5; 16]).sign("zenarm/rx60/teleop/twist", &b);
        c.put("zenarm/rx60/teleop/twist", b).attachment(tag.into_bytes()).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn tcp(s: &serde_json::Value) -> nalgebra::Vector3<f64> {
    presets::rx60().fk(&joints(s)).unwrap().translation.vector
}

#[tokio::test(flavor = "multi_thread")]
async fn twists_jog_the_arm_and_silence_or_the_enabling_device_stop_it() {
    let (node, ep) = listening_session().await;
    let _ctl = spawn_controller(&node, None);
    let _kin = spawn_kin(&node);
    let client = client_of(&ep).await;
    let other = client_of(&ep).await;
    let (st, _) = watch_state(&client).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = std::sync::Arc::new(acquire(&client, "jogger").await.unwrap());
    let s0 = power_and_home(&ctl, &st).await;
    let p0 = tcp(&s0);
    // A stranger's twists (the holder's lease id, a forged signature) move nothing.
    forged_twists(&other, ctl.lease(), [0.05, 0.0, 0.0], 500).await;
    let s = wait(&st, 1.0, |_| true).await;
    assert_eq!(s["group"], "standby");
    assert!((tcp(&s) - p0).norm() < 1e-6);
    // 50 mm/s along +y for about 1 s, then a zero twist: v × the time it was published,
    // then a controlled stop, no latch.
    let t = std::time::Instant::now();
    twists(&ctl, [0.0, 0.05, 0.0], 1000).await;
    let secs = t.elapsed().as_secs_f64();
    twists(&ctl, [0.0; 3], 100).await;
    let s = wait(&st, 2.0, |s| s["group"] == "standby").await;
    assert!(s["latched"].is_null(), "{s}");
    let d = tcp(&s) - p0;
    assert!((d.y - 0.05 * secs).abs() < 0.004 && d.x.abs() < 1e-4 && d.z.abs() < 1e-4, "{d} in {secs} s");
    // Enabling device released mid-jog (T1): the arm stops, the cause says why.
    let c2 = ctl.clone();
    let jog = tokio::spawn(async move { twists(&c2, [0.0, -0.05, 0.0], 1500).await });
    wait(&st, 2.0, |s| s["group"] == "moving").await;
    sim_io(&client, SimIoRequest { enabling: Some(EnablingMsg::Released), ..Default::default() }).await;
    let s = wait(&st, 2.0, |s| s["latched"]["cause"] == "enabling-released").await;
    let _ = jog.await;
    let q1 = joints(&s);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let q2 = joints(&wait(&st, 1.0, |_| true).await);
    assert!(q1.iter().zip(&q2).all(|(a, b)| (a - b).abs() < 1e-4), "still after the stop");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_joint_jog_moves_only_its_joint_and_ends_in_standby_without_a_stop() {
    let (node, ep) = listening_session().await;
    let _ctl = spawn_controller(&node, None);
    let _kin = spawn_kin(&node);
    let client = client_of(&ep).await;
    let (st, _) = watch_state(&client).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&client, "jogger").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    let q0 = joints(&s0);
    let stops0 = wait_msg(&st, 1.0, |_| true).await.stops.len();
    // Joint 2 at 10 °/s for about 1 s, then zeros.
    let v = 10f64.to_radians();
    let t = std::time::Instant::now();
    for _ in 0..50 {
        ctl.put_joint_jog([0.0, v, 0.0, 0.0, 0.0, 0.0]).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let secs = t.elapsed().as_secs_f64();
    for _ in 0..5 {
        ctl.put_joint_jog([0.0; 6]).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let s = wait(&st, 2.0, |s| s["group"] == "standby").await;
    let q = joints(&s);
    let moved: Vec<f64> = q.iter().zip(&q0).map(|(a, b)| (a - b).to_degrees()).collect();
    assert!((moved[1] - 10.0 * secs).abs() < 1.0, "joint 2 moved {:.2}° in {secs:.2} s", moved[1]);
    for (k, m) in moved.iter().enumerate().filter(|(k, _)| *k != 1) {
        assert!(m.abs() < 1e-3, "joint {} moved {m}°", k + 1);
    }
    // The jog ended on its pose: no stop logged, nothing latched.
    let m = wait_msg(&st, 1.0, |_| true).await;
    assert!(m.state.latched.is_none(), "{:?}", m.state.latched);
    assert_eq!(m.stops.len(), stops0, "a released jog is not a stop: {:?}", m.stops);
    // A joint jog with a Cartesian part is refused by the decoder (nothing moves).
    let bad = TwistMsg {
        v: VERSION,
        lease: ctl.lease().into(),
        seq: 1 << 40,
        linear_m_s: [0.05, 0.0, 0.0],
        angular_rad_s: [0.0; 3],
        joints_rad_s: Some([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]),
    };
    let e = zenarm_wire::codec::decode::<TwistMsg>(&encode(&bad).unwrap()).unwrap_err();
    assert!(e.to_string().contains("no Cartesian part"), "{e}");
}
