//! The controller node over real zenoh sessions on loopback: power → home → move joint →
//! stop; a second client refused while the first holds control; a lapsed lease stops the
//! robot; malformed and out-of-range commands get typed error replies and change nothing.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_nodes::controller_node;
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

struct Rig {
    client: zenoh::Session,
    state: tokio::sync::watch::Receiver<Option<StateMsg>>,
    stop: tokio::sync::watch::Sender<bool>,
}

async fn start() -> Rig {
    let port = free_loopback_port().unwrap();
    let ep = format!("tcp/127.0.0.1:{port}");
    let node =
        zenoh::open(NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap())
            .await
            .unwrap();
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        controller_node::run(node, "rx60", ControllerConfig::default(), 50.0, false, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
    });
    let client = zenoh::open(NetConfig::connect_to(ep).to_zenoh().unwrap()).await.unwrap();
    let sub = client.declare_subscriber(keys::state("rx60")).await.unwrap();
    let (tx, state) = tokio::sync::watch::channel(None);
    tokio::spawn(async move {
        while let Ok(s) = sub.recv_async().await {
            if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                let _ = tx.send(Some(m));
            }
        }
    });
    let mut r = Rig { client, state, stop };
    r.wait(|_| true, 5.0).await;
    r
}

impl Rig {
    async fn query<M: zenarm_wire::Message, R: zenarm_wire::Message>(
        &self,
        key: &str,
        m: &M,
    ) -> Result<R, CommandReply> {
        let replies = self.client.get(key).payload(encode(m)).timeout(Duration::from_secs(3)).await.unwrap();
        let r = replies.recv_async().await.expect("a reply");
        let bytes = r.result().expect("ok reply").payload().to_bytes().into_owned();
        match decode::<R>(&bytes) {
            Ok(x) => Ok(x),
            Err(_) => Err(decode::<CommandReply>(&bytes).expect("a CommandReply")),
        }
    }

    async fn lease(&self, client: &str, ttl_ms: f64) -> Result<LeaseReply, CommandReply> {
        let req = LeaseRequest {
            v: VERSION,
            action: LeaseAction::Acquire,
            client: client.into(),
            lease: None,
            ttl_ms: Some(ttl_ms),
        };
        self.query(&keys::cmd("rx60", "lease"), &req).await
    }

    async fn heartbeat(&self, client: &str, lease: u64, ttl_ms: f64) {
        let req = LeaseRequest {
            v: VERSION,
            action: LeaseAction::Heartbeat,
            client: client.into(),
            lease: Some(lease),
            ttl_ms: Some(ttl_ms),
        };
        let _: LeaseReply = self.query(&keys::cmd("rx60", "lease"), &req).await.unwrap();
    }

    async fn cmd(&self, verb: &str, req: CommandRequest) -> CommandReply {
        let replies = self
            .client
            .get(keys::cmd("rx60", verb))
            .payload(encode(&req))
            .timeout(Duration::from_secs(3))
            .await
            .unwrap();
        let r = replies.recv_async().await.expect("a reply");
        decode(&r.result().expect("ok reply").payload().to_bytes()).unwrap()
    }

    async fn raw(&self, verb: &str, bytes: &[u8]) -> CommandReply {
        let replies = self
            .client
            .get(keys::cmd("rx60", verb))
            .payload(bytes.to_vec())
            .timeout(Duration::from_secs(3))
            .await
            .unwrap();
        let r = replies.recv_async().await.expect("a reply");
        decode(&r.result().expect("ok reply").payload().to_bytes()).unwrap()
    }

    async fn wait(&mut self, mut pred: impl FnMut(&serde_json::Value) -> bool, secs: f64) -> serde_json::Value {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(m) = self.state.borrow().clone() {
                if pred(&m.state) {
                    return m.state;
                }
            }
            assert!(Instant::now() < end, "state condition not reached; last {:?}", self.state.borrow());
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}

fn with_lease(l: u64) -> CommandRequest {
    CommandRequest { lease: Some(l), ..Default::default() }
}

#[tokio::test(flavor = "multi_thread")]
async fn full_cycle_and_single_point_of_control() {
    let mut r = start().await;
    let a = r.lease("alice", 2000.0).await.unwrap();
    // A second client is refused while alice holds control, and so are its commands.
    let e = r.lease("bob", 2000.0).await.unwrap_err();
    assert!(e.message.as_deref().unwrap_or("").contains("controlled by alice"), "{e:?}");
    let e = r.cmd("power", CommandRequest { on: Some(true), lease: Some(a.lease + 7), ..Default::default() }).await;
    assert_eq!(e.code.as_deref(), Some("not-holder"));
    // Power, home, move, stop.
    assert!(r.cmd("power", CommandRequest { on: Some(true), ..with_lease(a.lease) }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    let e = r
        .cmd(
            "move_joint",
            CommandRequest {
                target: Some(vec![0.3, 0.6, 1.4, 0.0, 0.7, 0.0]),
                speed_fraction: Some(0.5),
                ..with_lease(a.lease)
            },
        )
        .await;
    assert!(!e.ok && e.message.as_deref().unwrap_or("").contains("zenarm home"), "{e:?}");
    assert!(r.cmd("home", with_lease(a.lease)).await.ok);
    r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    let target = [0.3, 0.6, 1.4, 0.0, 0.7, 0.0];
    let ok = r
        .cmd(
            "move_joint",
            CommandRequest { target: Some(target.to_vec()), speed_fraction: Some(0.5), ..with_lease(a.lease) },
        )
        .await;
    assert!(ok.ok, "{ok:?}");
    r.heartbeat("alice", a.lease, 2000.0).await;
    r.wait(|s| s["group"] == "moving", 2.0).await;
    let s = r.wait(|s| s["group"] == "standby", 20.0).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s2 = r.wait(|_| true, 1.0).await;
    for i in 0..6 {
        let q = s2["joints"][i].as_f64().unwrap();
        assert!((q - target[i]).abs() < 2e-3, "J{} at {q}, target {} ({s})", i + 1, target[i]);
    }
    // Anyone may stop.
    assert!(r.cmd("stop", CommandRequest::default()).await.ok);
    let _ = r.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_lapsed_lease_stops_the_robot() {
    let mut r = start().await;
    let a = r.lease("carol", 3000.0).await.unwrap();
    assert!(r.cmd("power", CommandRequest { on: Some(true), ..with_lease(a.lease) }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(r.cmd("home", with_lease(a.lease)).await.ok);
    r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    r.heartbeat("carol", a.lease, 200.0).await;
    assert!(
        r.cmd(
            "move_joint",
            CommandRequest {
                target: Some(vec![2.0, 0.5, 1.5, 0.0, 0.8, 0.0]),
                speed_fraction: Some(0.3),
                ..with_lease(a.lease)
            }
        )
        .await
        .ok
    );
    r.wait(|s| s["group"] == "moving", 2.0).await;
    // No more heartbeats: within the 200 ms lease plus a state period the robot stops.
    r.wait(|s| s["latched"]["cause"] == "lease-expired", 2.0).await;
    let s = r.wait(|s| s["velocities"].as_array().unwrap().iter().all(|v| v.as_f64().unwrap() == 0.0), 2.0).await;
    assert_eq!(s["group"], "error-stop");
    // Control is free again; the next holder must reset before moving.
    let b = r.lease("dave", 1000.0).await.unwrap();
    let e = r
        .cmd(
            "move_joint",
            CommandRequest {
                target: Some(vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0]),
                speed_fraction: Some(0.3),
                ..with_lease(b.lease)
            },
        )
        .await;
    assert!(!e.ok);
    assert!(r.cmd("reset", with_lease(b.lease)).await.ok);
    let _ = r.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn malformed_and_out_of_range_commands_are_refused_and_change_nothing() {
    let mut r = start().await;
    let a = r.lease("erin", 3000.0).await.unwrap();
    assert!(r.cmd("power", CommandRequest { on: Some(true), ..with_lease(a.lease) }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(r.cmd("home", with_lease(a.lease)).await.ok);
    let before = r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    for (verb, bytes, code) in [
        ("power", b"{not json".to_vec(), "malformed"),
        ("power", br#"{"v":1,"on":true,"turbo":1}"#.to_vec(), "malformed"),
        ("warp", encode(&with_lease(a.lease)), "unknown-verb"),
        ("move_joint", format!(r#"{{"v":1,"lease":{},"target":[0,0,0,0,0,null]}}"#, a.lease).into_bytes(), "malformed"),
        // A NaN speed from a Rust client arrives as null: refused, not read as "not given".
        (
            "move_joint",
            encode(&CommandRequest {
                target: Some(vec![0.3, 0.6, 1.4, 0.0, 0.7, 0.0]),
                speed_fraction: Some(f64::NAN),
                ..with_lease(a.lease)
            }),
            "malformed",
        ),
        ("move_joint", encode(&CommandRequest { target: Some(vec![9.0; 6]), ..with_lease(a.lease) }), "refused"),
        ("move_joint", encode(&CommandRequest { target: Some(vec![0.0; 5]), ..with_lease(a.lease) }), "refused"),
        ("mode", encode(&CommandRequest { mode: Some("fast".into()), ..with_lease(a.lease) }), "malformed"),
        ("lease", b"[]".to_vec(), "malformed"),
    ] {
        let e = r.raw(verb, &bytes).await;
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
    let mut r = start().await;
    let a = r.lease("frank", 3000.0).await.unwrap();
    assert!(r.cmd("power", CommandRequest { on: Some(true), ..with_lease(a.lease) }).await.ok);
    r.wait(|s| s["group"] == "standby", 3.0).await;
    assert!(r.cmd("home", with_lease(a.lease)).await.ok);
    let s0 = r.wait(|s| s["homed"] == true && s["group"] == "standby", 5.0).await;
    let q0: Vec<f64> = s0["joints"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let key = "zenarm/rx60/stream/joints";
    // A stranger's set-points are dropped: nothing moves.
    for seq in 1..10 {
        let mut q = q0.clone();
        q[0] += 0.01 * seq as f64;
        let m = JointSetpointMsg { v: VERSION, lease: a.lease + 100, seq, joints: q };
        r.client.put(key, encode(&m)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(r.wait(|_| true, 1.0).await["group"], "standby");
    // The holder's 50 Hz stream moves J1 by 0.2 rad over 1 s…
    for seq in 1..=50u64 {
        let mut q = q0.clone();
        q[0] += 0.004 * seq as f64;
        let m = JointSetpointMsg { v: VERSION, lease: a.lease, seq, joints: q };
        r.client.put(key, encode(&m)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // …and when it falls silent the set-point watchdog stops the robot (category 2).
    let s = r.wait(|s| s["latched"]["cause"] == "setpoint-watchdog", 2.0).await;
    let q1 = s["joints"][0].as_f64().unwrap();
    assert!(q1 - q0[0] > 0.15, "J1 followed the stream ({} rad)", q1 - q0[0]);
    assert!(s["powered"].as_array().unwrap().iter().all(|p| p == true), "power kept");
    let _ = r.stop.send(true);
}
