//! Helpers of the node tests: nodes on real zenoh sessions, a state watcher, commands.

#![allow(dead_code)] // each test file uses its own subset

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_kinematics::model::presets;
use zenarm_nodes::controller_node;
use zenarm_nodes::kinematics_node::{self, SolverKind};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

/// The newest state message.
pub type StateRx = tokio::sync::watch::Receiver<Option<StateMsg>>;

/// A session listening on a free loopback port (for the nodes) and its endpoint.
pub async fn listening_session() -> (zenoh::Session, String) {
    let ep = format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().unwrap());
    let net = zenarm_nodes::net::NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None };
    (zenoh::open(net.to_zenoh().unwrap()).await.unwrap(), ep)
}

/// A client session connected to `ep`.
pub async fn client_of(ep: &str) -> zenoh::Session {
    zenoh::open(zenarm_nodes::net::NetConfig::connect_to(ep.to_string()).to_zenoh().unwrap()).await.unwrap()
}

/// Starts a controller node (optionally with a read-only mirror session); send `true` to stop it.
pub fn spawn_controller(session: &zenoh::Session, mirror: Option<zenoh::Session>) -> tokio::sync::watch::Sender<bool> {
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let s = session.clone();
    tokio::spawn(async move {
        let opts = controller_node::Options {
            robot: "rx60".into(),
            cfg: ControllerConfig::default(),
            state_rate_hz: 100.0,
            realtime: false,
            lookahead: controller_node::LOOKAHEAD,
            mirror,
        };
        controller_node::run_with(s, opts, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
    });
    stop
}

/// Starts an analytic kinematics node for the RX60; send `true` to stop it.
pub fn spawn_kin(session: &zenoh::Session) -> tokio::sync::watch::Sender<bool> {
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let s = session.clone();
    let solver = SolverKind::Analytic.build(presets::rx60()).unwrap();
    tokio::spawn(async move {
        kinematics_node::run(s, "rx60", solver, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
    });
    stop
}

/// Subscribes to the state: the newest message, and every joint vector received.
pub async fn watch_state(client: &zenoh::Session) -> (StateRx, Arc<Mutex<Vec<Vec<f64>>>>) {
    let sub = client.declare_subscriber(keys::state("rx60")).await.unwrap();
    let (tx, st) = tokio::sync::watch::channel(None);
    let history = Arc::new(Mutex::new(Vec::<Vec<f64>>::new()));
    let h2 = history.clone();
    tokio::spawn(async move {
        while let Ok(s) = sub.recv_async().await {
            if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                h2.lock().unwrap().push(joints(&m.state));
                let _ = tx.send(Some(m));
            }
        }
    });
    (st, history)
}

/// One command; `None` when nobody answered within `secs`.
pub async fn try_cmd(c: &zenoh::Session, verb: &str, req: &impl zenarm_wire::Message, secs: f64) -> Option<Vec<u8>> {
    let replies =
        c.get(keys::cmd("rx60", verb)).payload(encode(req)).timeout(Duration::from_secs_f64(secs)).await.ok()?;
    let r = replies.recv_async().await.ok()?;
    Some(r.result().ok()?.payload().to_bytes().into_owned())
}

/// One command that must be answered.
pub async fn cmd(c: &zenoh::Session, verb: &str, req: &impl zenarm_wire::Message) -> Vec<u8> {
    try_cmd(c, verb, req, 3.0).await.expect("no answer")
}

/// A command answered with a [`CommandReply`].
pub async fn command(c: &zenoh::Session, verb: &str, lease: u64, req: CommandRequest) -> CommandReply {
    decode(&cmd(c, verb, &CommandRequest { lease: Some(lease), ..req }).await).unwrap()
}

/// Acquires control as `client`.
pub async fn acquire(c: &zenoh::Session, client: &str) -> Result<LeaseReply, CommandReply> {
    let req = LeaseRequest {
        v: VERSION,
        action: LeaseAction::Acquire,
        client: client.into(),
        lease: None,
        ttl_ms: Some(5000.0),
    };
    let b = cmd(c, "lease", &req).await;
    decode::<LeaseReply>(&b).map_err(|_| decode::<CommandReply>(&b).unwrap())
}

/// Waits until the state satisfies `pred`.
pub async fn wait(st: &StateRx, secs: f64, mut pred: impl FnMut(&serde_json::Value) -> bool) -> serde_json::Value {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        if let Some(m) = st.borrow().clone() {
            if pred(&m.state) {
                return m.state;
            }
        }
        assert!(Instant::now() < end, "not reached: {:?}", st.borrow().as_ref().map(|m| &m.state));
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// The joints of a state.
pub fn joints(s: &serde_json::Value) -> Vec<f64> {
    s["joints"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
}

/// Power on and home, as the lease holder.
pub async fn power_and_home(c: &zenoh::Session, st: &StateRx, lease: u64) -> serde_json::Value {
    let r = command(c, "power", lease, CommandRequest { on: Some(true), ..Default::default() }).await;
    assert!(r.ok, "{r:?}");
    wait(st, 3.0, |s| s["group"] == "standby").await;
    let r = command(c, "home", lease, CommandRequest::default()).await;
    assert!(r.ok, "{r:?}");
    wait(st, 5.0, |s| s["homed"] == true && s["group"] == "standby").await
}

/// Renews the lease every 200 ms until the returned sender is dropped or sent `true`.
pub fn keep_alive(c: &zenoh::Session, client: &str, lease: u64) -> tokio::sync::watch::Sender<bool> {
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let (c, client) = (c.clone(), client.to_string());
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = rx.changed() => break,
                _ = tokio::time::sleep(Duration::from_millis(200)) => {
                    let req = LeaseRequest { v: VERSION, action: LeaseAction::Heartbeat, client: client.clone(), lease: Some(lease), ttl_ms: Some(5000.0) };
                    let _ = try_cmd(&c, "lease", &req, 1.0).await;
                }
            }
        }
    });
    stop
}

/// Held by a test whose measurements assume its control loop gets its cycles (path
/// accuracy at 250 mm/s): such tests in one binary take turns instead of sharing the two
/// cores five ways (a node in tests runs at normal priority).
pub async fn one_rig_at_a_time() -> tokio::sync::MutexGuard<'static, ()> {
    static TURN: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    TURN.lock().await
}
