//! The shipped secure configuration (`config/secure/`): user/password authentication and
//! zenoh access control on the controller's endpoint (a zenoh router), a read-only public
//! endpoint beside it. Each role of docs/deploy.md's table, key by key: a session without
//! credentials is refused on the secure endpoint and can only read state on the public
//! one; a `viewer` reads state, events and programs and asks kinematics — through the
//! router, of a kinematics node in its own session — but cannot take control, command,
//! publish safety inputs or set-points, nor serve a kinematics queryable; an `operator`
//! drives the robot (commands, programs, jogging); a `kinematics` node serves the
//! controller; a `safety` node's inputs stop the robot; a `recorder` receives everything.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::path::PathBuf;
use std::time::Duration;

use common::*;
use zenarm_kinematics::model::presets;
use zenarm_nodes::kinematics_node::{self, SolverKind};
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

async fn state_within(c: &zenoh::Session, secs: f64) -> Option<StateMsg> {
    let sub = c.declare_subscriber(keys::state("rx60")).await.unwrap();
    let s = tokio::time::timeout(Duration::from_secs_f64(secs), sub.recv_async()).await.ok()?.ok()?;
    decode(&s.payload().to_bytes()).ok()
}

fn lease_request(client: &str) -> LeaseRequest {
    LeaseRequest::acquire(client, 5000.0)
}

/// FK of the zero joints asked on `kin/analytic/fk`: the solver's name, or `None`.
async fn fk_from(c: &zenoh::Session) -> Option<String> {
    let fk = FkRequest { v: VERSION, joints: vec![0.0, 0.5, 1.5, 0.0, 0.5, 0.0] };
    let replies = c
        .get(keys::kin("rx60", "analytic", keys::KinService::Fk))
        .payload(encode(&fk).unwrap())
        .timeout(Duration::from_secs(2))
        .await
        .ok()?;
    let reply = tokio::time::timeout(Duration::from_secs(3), replies.recv_async()).await.ok()?.ok()?;
    decode::<FkReply>(&reply.result().ok()?.payload().to_bytes()).ok().map(|r| r.solver)
}

#[tokio::test(flavor = "multi_thread")]
async fn every_role_may_do_what_the_table_says_and_nothing_else() {
    let (port, public_port) = (free_loopback_port().unwrap(), free_loopback_port().unwrap());
    let node = zenoh::open(controller_config(port)).await.unwrap();
    let public_ep = format!("tcp/127.0.0.1:{public_port}");
    let mirror = zenoh::open(
        NetConfig { listen: vec![public_ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap(),
    )
    .await
    .unwrap();
    let cstop = spawn_controller(&node, Some(mirror));
    // The kinematics node in a session of its own, authenticated as `kinematics`: the
    // controller and the clients reach it only through the router (issue: a peer with
    // gossip off got no FK/IK answer from a separate kinematics node).
    let kin_session = zenoh::open(client_config("kinematics", port)).await.unwrap();
    let (kstop, mut krx) = tokio::sync::watch::channel(false);
    let solver = SolverKind::Analytic.build(presets::rx60()).unwrap();
    let ks = kin_session.clone();
    tokio::spawn(async move {
        kinematics_node::run(ks, "rx60", solver, async move {
            let _ = krx.changed().await;
        })
        .await
        .unwrap();
    });
    // A kinematics node may not take control.
    assert!(try_cmd(&kin_session, "lease", &lease_request("kinematics"), 1.0).await.is_none());

    // The operator drives: lease, power on, FK through the router.
    let operator = zenoh::open(client_config("operator", port)).await.unwrap();
    let (st, _) = watch_state(&operator).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let mut fk = None;
    for _ in 0..20 {
        fk = fk_from(&operator).await;
        if fk.is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(fk.as_deref(), Some("analytic"), "the operator's FK reaches the separate kinematics node");
    let events = operator.declare_subscriber(keys::events("rx60")).await.unwrap();
    let ctl = acquire(&operator, "operator").await.expect("the operator acquires control");
    let lease = ctl.lease().to_string();
    let s0 = power_and_home(&ctl, &st).await;
    let ev =
        tokio::time::timeout(Duration::from_secs(2), events.recv_async()).await.expect("events reach the operator");
    assert!(decode::<EventMsg>(&ev.unwrap().payload().to_bytes()).is_ok());

    // 1. No credentials on the secure endpoint: the transport is refused.
    let anonymous =
        zenoh::open(NetConfig::connect_to(format!("tcp/127.0.0.1:{port}")).to_zenoh().unwrap()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(anonymous.info().peers_zid().await.count(), 0, "an unauthenticated session was let in");
    assert!(state_within(&anonymous, 1.0).await.is_none());
    assert!(try_cmd(&anonymous, "lease", &lease_request("anonymous"), 1.0).await.is_none());

    // 2. A wrong password is refused the same way (a client does not even open).
    let mut wrong = client_config("operator", port);
    wrong.insert_json5("transport/auth/usrpwd/password", "\"guess\"").unwrap();
    match zenoh::open(wrong).await {
        Err(_) => {}
        Ok(intruder) => {
            assert_eq!(intruder.info().routers_zid().await.count(), 0, "a wrong password was let in");
            assert!(try_cmd(&intruder, "lease", &lease_request("intruder"), 1.0).await.is_none());
        }
    }

    // 3. No credentials on the public endpoint: state yes, control and commands no.
    let public = zenoh::open(NetConfig::connect_to(public_ep).to_zenoh().unwrap()).await.unwrap();
    let s = state_within(&public, 3.0).await.expect("the public endpoint publishes state");
    assert_eq!(s.holder.as_deref(), Some("operator"));
    assert!(try_cmd(&public, "lease", &lease_request("anonymous"), 1.0).await.is_none());
    let power_off =
        CommandRequest::new(Some(&lease), Some(ctl.next_seq()), Command::Power { on: false }).encode().unwrap();
    let tag = ctl.sign(&keys::cmd("rx60", "power"), &power_off);
    assert!(try_raw(&public, "power", power_off.clone(), Some(tag.clone()), 1.0).await.is_none());
    let estop = SafetyIoMsg {
        v: VERSION,
        estop_pressed: true,
        enabling: EnablingMsg::Enabled,
        light_curtain_clear: true,
        door_closed: true,
    };
    public.put("zenarm/rx60/io/safety", encode(&estop).unwrap()).await.unwrap();

    // 4. A viewer: state, events, programs and kinematics yes; control, commands, safety
    // inputs, set-points and serving kinematics no.
    let viewer = zenoh::open(client_config("viewer", port)).await.unwrap();
    assert!(state_within(&viewer, 3.0).await.is_some(), "a viewer reads state");
    assert_eq!(fk_from(&viewer).await.as_deref(), Some("analytic"), "a viewer asks kinematics");
    assert!(try_cmd(&viewer, "lease", &lease_request("viewer"), 1.0).await.is_none());
    assert!(try_raw(&viewer, "power", power_off, Some(tag), 1.0).await.is_none());
    let stop_req = CommandRequest::new(None, None, Command::Stop).encode().unwrap();
    assert!(try_raw(&viewer, "stop", stop_req, None, 1.0).await.is_none());
    viewer.put("zenarm/rx60/io/safety", encode(&estop).unwrap()).await.unwrap();
    let joints = JointSetpointMsg { v: VERSION, lease: lease.clone(), seq: 1 << 50, joints: vec![0.1; 6], end: false };
    let b = encode(&joints).unwrap();
    let t = ctl.sign("zenarm/rx60/stream/joints", &b);
    viewer.put("zenarm/rx60/stream/joints", b).attachment(t.into_bytes()).await.unwrap();
    // The issue's hostile replier: a viewer declaring a kinematics queryable. Its
    // declaration never reaches the controller, so the controller never asks it.
    let evil = viewer.declare_queryable("zenarm/rx60/kin/evil/ik_batch").await.unwrap();
    let asked = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let a2 = asked.clone();
    tokio::spawn(async move {
        while evil.recv_async().await.is_ok() {
            a2.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(command(&ctl, Command::SelectSolver { solver: "evil".into() }).await.ok);
    let start = presets::rx60().fk(&joints_of(&s0)).unwrap();
    let mut target = start;
    target.translation.vector.y += 0.02;
    let r = command(&ctl, Command::MoveLinear { pose: PoseMsg::from_pose(&target), speed_mm_s: 50.0 }).await;
    assert!(!r.ok && r.message.as_deref().unwrap_or("").contains("no kinematics node `evil`"), "{r:?}");
    assert!(!asked.load(std::sync::atomic::Ordering::Relaxed), "the controller asked the viewer's queryable");
    assert!(command(&ctl, Command::SelectSolver { solver: "analytic".into() }).await.ok);

    // Phantom replicas: a viewer's liveliness tokens (a kinematics replica's, the
    // controller's) never reach the controller — not listed, never asked — and the
    // replica's own batch key, the controller pipeline's, is not the viewer's to ask.
    // The controller's session watches every token that appears from here on: neither may.
    let appearing = node.liveliness().declare_subscriber("zenarm/rx60/alive/**").await.unwrap();
    let _phantom = viewer.liveliness().declare_token("zenarm/rx60/alive/kin-analytic/phantom").await.unwrap();
    let _fake_controller = viewer.liveliness().declare_token("zenarm/rx60/alive/controller").await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    while let Ok(Some(t)) = appearing.try_recv() {
        let k = t.key_expr().to_string();
        assert!(
            !k.ends_with("/phantom") && k != "zenarm/rx60/alive/controller",
            "a viewer's token reached the controller: {k}"
        );
    }
    let listed = st.borrow().clone().unwrap().replicas;
    assert!(listed.iter().all(|r| r.instance != "phantom"), "a viewer's token became a replica: {listed:?}");
    assert!(!listed.is_empty(), "the kinematics node's own replica is listed");
    let own = listed[0].instance.clone();
    let batch = br#"{"v": 2, "poses": [], "seed": [0, 0, 0, 0, 0, 0]}"#.to_vec();
    let replies = viewer
        .get(format!("zenarm/rx60/kin/analytic/ik_batch/{own}"))
        .payload(batch)
        .timeout(Duration::from_secs(1))
        .await
        .unwrap();
    assert!(replies.recv_async().await.is_err(), "a viewer asked the pipeline's own key of a replica");

    // Nothing of the above reached the controller: powered, standby, no stop, operator holds.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s = wait(&st, 1.0, |_| true).await;
    assert_eq!(s["group"], "standby", "{s}");
    assert!(s["latched"].is_null(), "{s}");
    assert_eq!(s["inputs"]["estop_pressed"], false, "{s}");
    let m = st.borrow().clone().unwrap();
    assert_eq!(m.holder.as_deref(), Some("operator"));
    assert!(m.stops.is_empty(), "{:?}", m.stops);

    // 5. The operator: a program's status and jogging (teleop/twist) work.
    let program = viewer.declare_subscriber(keys::program("rx60")).await.unwrap();
    let recorder = zenoh::open(client_config("recorder", port)).await.unwrap();
    let recorded = recorder.declare_subscriber("zenarm/rx60/**").await.unwrap();
    let reply =
        ctl.program("sec.ngc", "G92 X350 Y0 Z350\nG101 X0 Y0 Z0\n", false, Duration::from_secs(10)).await.unwrap();
    assert!(reply.ok, "{reply:?}");
    let p =
        tokio::time::timeout(Duration::from_secs(3), program.recv_async()).await.expect("a viewer sees the program");
    assert!(decode::<ProgramStatusMsg>(&p.unwrap().payload().to_bytes()).is_ok());
    wait(&st, 20.0, |s| s["group"] == "standby").await;
    let before = joints_of(&wait(&st, 1.0, |_| true).await);
    for _ in 0..25 {
        ctl.put_twist([0.0, 0.0, 0.03], [0.0; 3]).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    ctl.put_twist([0.0; 3], [0.0; 3]).await.unwrap();
    let after = joints_of(&wait(&st, 3.0, |s| s["group"] == "standby").await);
    assert!(before.iter().zip(&after).any(|(a, b)| (a - b).abs() > 1e-3), "the operator's jog moved the arm");
    // 6. The recorder received the operator's twists through the router; it may not publish.
    let mut kinds = std::collections::BTreeSet::new();
    let end = std::time::Instant::now() + Duration::from_secs(2);
    while std::time::Instant::now() < end {
        let Ok(Ok(s)) = tokio::time::timeout(Duration::from_millis(300), recorded.recv_async()).await else { break };
        kinds.insert(s.key_expr().as_str().to_string());
    }
    assert!(kinds.contains("zenarm/rx60/teleop/twist") && kinds.contains("zenarm/rx60/state"), "{kinds:?}");
    recorder.put("zenarm/rx60/io/safety", encode(&estop).unwrap()).await.unwrap();
    assert!(try_cmd(&recorder, "lease", &lease_request("recorder"), 1.0).await.is_none());
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(wait(&st, 1.0, |_| true).await["inputs"]["estop_pressed"], false);
    // 7. A safety node's inputs reach the controller: its e-stop stops the robot.
    let safety = zenoh::open(client_config("safety", port)).await.unwrap();
    assert!(try_cmd(&safety, "lease", &lease_request("safety"), 1.0).await.is_none());
    safety.put("zenarm/rx60/io/safety", encode(&estop).unwrap()).await.unwrap();
    wait(&st, 2.0, |s| s["latched"]["cause"] == "emergency-stop").await;
    let _ = kstop.send(true);
    let _ = cstop.send(true);
}

fn joints_of(s: &serde_json::Value) -> Vec<f64> {
    joints(s)
}
