//! The shipped secure configuration (`config/secure/`): user/password authentication and
//! zenoh access control on the controller's endpoint, a read-only public endpoint beside it.
//! A session without credentials is refused on the secure endpoint and can only read state
//! on the public one; a `viewer` reads state and asks kinematics but cannot take control or
//! command; an `operator` drives the robot.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::path::PathBuf;
use std::time::Duration;

use common::*;
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

fn secure_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/secure")
}

/// The shipped controller configuration, on `port`, its dictionary found from here.
fn controller_config(port: u16) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(secure_dir().join("controller.json5")).unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    let dict = secure_dir().join("users.txt");
    c.insert_json5("transport/auth/usrpwd/dictionary_file", &serde_json::to_string(&dict).unwrap()).unwrap();
    c
}

/// The shipped client configuration of `user`, pointed at `port`.
fn client_config(user: &str, port: u16) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(secure_dir().join(format!("{user}.json5"))).unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    c
}

async fn peers(s: &zenoh::Session) -> usize {
    s.info().peers_zid().await.count()
}

async fn state_within(c: &zenoh::Session, secs: f64) -> Option<StateMsg> {
    let sub = c.declare_subscriber(keys::state("rx60")).await.unwrap();
    let s = tokio::time::timeout(Duration::from_secs_f64(secs), sub.recv_async()).await.ok()?.ok()?;
    decode(&s.payload().to_bytes()).ok()
}

fn lease_request(client: &str) -> LeaseRequest {
    LeaseRequest { v: VERSION, action: LeaseAction::Acquire, client: client.into(), lease: None, ttl_ms: Some(5000.0) }
}

#[tokio::test(flavor = "multi_thread")]
async fn without_credentials_state_is_readable_but_control_is_not() {
    let (port, public_port) = (free_loopback_port().unwrap(), free_loopback_port().unwrap());
    let node = zenoh::open(controller_config(port)).await.unwrap();
    let public_ep = format!("tcp/127.0.0.1:{public_port}");
    let mirror = zenoh::open(
        NetConfig { listen: vec![public_ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap(),
    )
    .await
    .unwrap();
    let cstop = spawn_controller(&node, Some(mirror));
    let _kin = spawn_kin(&node);

    // The operator drives: lease, power on.
    let operator = zenoh::open(client_config("operator", port)).await.unwrap();
    let (st, _) = watch_state(&operator).await;
    wait(&st, 5.0, |_| true).await;
    let lease = acquire(&operator, "operator").await.expect("the operator acquires control").lease;
    let _alive = keep_alive(&operator, "operator", lease);
    let r = command(&operator, "power", lease, CommandRequest { on: Some(true), ..Default::default() }).await;
    assert!(r.ok, "{r:?}");
    wait(&st, 3.0, |s| s["group"] == "standby").await;

    // 1. No credentials on the secure endpoint: the transport is refused.
    let anonymous =
        zenoh::open(NetConfig::connect_to(format!("tcp/127.0.0.1:{port}")).to_zenoh().unwrap()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(peers(&anonymous).await, 0, "an unauthenticated session was let in");
    assert!(state_within(&anonymous, 1.0).await.is_none());
    assert!(try_cmd(&anonymous, "lease", &lease_request("anonymous"), 1.0).await.is_none());

    // 2. A wrong password is refused the same way.
    let mut wrong = client_config("operator", port);
    wrong.insert_json5("transport/auth/usrpwd/password", "\"guess\"").unwrap();
    let intruder = zenoh::open(wrong).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(peers(&intruder).await, 0, "a wrong password was let in");
    assert!(try_cmd(&intruder, "lease", &lease_request("intruder"), 1.0).await.is_none());

    // 3. No credentials on the public endpoint: state yes, control and commands no.
    let public = zenoh::open(NetConfig::connect_to(public_ep).to_zenoh().unwrap()).await.unwrap();
    let s = state_within(&public, 3.0).await.expect("the public endpoint publishes state");
    assert_eq!(s.holder.as_deref(), Some("operator"));
    assert!(try_cmd(&public, "lease", &lease_request("anonymous"), 1.0).await.is_none());
    let power_off = CommandRequest { on: Some(false), lease: Some(lease), ..Default::default() };
    assert!(try_cmd(&public, "power", &power_off, 1.0).await.is_none());
    let estop = SafetyIoMsg {
        v: VERSION,
        estop_pressed: true,
        enabling: "enabled".into(),
        light_curtain_clear: true,
        door_closed: true,
    };
    public.put("zenarm/rx60/io/safety", encode(&estop)).await.unwrap();

    // 4. A viewer: state and kinematics yes; control, commands, safety I/O and set-points no.
    let viewer = zenoh::open(client_config("viewer", port)).await.unwrap();
    assert!(state_within(&viewer, 3.0).await.is_some(), "a viewer reads state");
    let fk = FkRequest { v: VERSION, joints: vec![0.0, 0.5, 1.5, 0.0, 0.5, 0.0] };
    let replies = viewer.get(keys::kin("rx60", "analytic", keys::KinService::Fk)).payload(encode(&fk)).await.unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(3), replies.recv_async()).await.unwrap().unwrap();
    let fk_reply: FkReply = decode(&reply.result().unwrap().payload().to_bytes()).unwrap();
    assert_eq!(fk_reply.solver, "analytic");
    assert!(try_cmd(&viewer, "lease", &lease_request("viewer"), 1.0).await.is_none());
    assert!(try_cmd(&viewer, "power", &power_off, 1.0).await.is_none());
    assert!(try_cmd(&viewer, "stop", &CommandRequest::default(), 1.0).await.is_none());
    viewer.put("zenarm/rx60/io/safety", encode(&estop)).await.unwrap();
    let joints = JointSetpointMsg { v: VERSION, lease, seq: 1, joints: vec![0.1; 6] };
    viewer.put("zenarm/rx60/stream/joints", encode(&joints)).await.unwrap();

    // Nothing of the above reached the controller: still powered, standby, no stop, operator holds.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s = wait(&st, 1.0, |_| true).await;
    assert_eq!(s["group"], "standby", "{s}");
    assert!(s["latched"].is_null(), "{s}");
    assert_eq!(s["inputs"]["estop_pressed"], false, "{s}");
    let m = st.borrow().clone().unwrap();
    assert_eq!(m.holder.as_deref(), Some("operator"));
    assert!(m.stops.is_empty(), "{:?}", m.stops);

    // 5. The operator's commands still work.
    let r = command(&operator, "power", lease, CommandRequest { on: Some(false), ..Default::default() }).await;
    assert!(r.ok, "{r:?}");
    wait(&st, 3.0, |s| s["group"] == "disabled").await;
    let _ = cstop.send(true);
}
