//! Helpers of the node tests: nodes on real zenoh sessions, a state watcher, commands under
//! a control lease (the client library's `Control`: signed, with its heartbeat).

#![allow(dead_code)] // each test file uses its own subset

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenarm_client::Control;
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

/// Starts a controller node (optionally with a read-only mirror session) and the simulated
/// safety I/O beside it; send `true` to stop both.
pub fn spawn_controller(session: &zenoh::Session, mirror: Option<zenoh::Session>) -> tokio::sync::watch::Sender<bool> {
    spawn_controller_with(session, mirror, ControllerConfig::default(), controller_node::LOOKAHEAD)
}

/// [`spawn_controller`] with a configuration and a look-ahead.
pub fn spawn_controller_with(
    session: &zenoh::Session,
    mirror: Option<zenoh::Session>,
    cfg: ControllerConfig,
    lookahead: usize,
) -> tokio::sync::watch::Sender<bool> {
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let s = session.clone();
    let io = zenarm_nodes::safety_io::spawn(session, "rx60");
    tokio::spawn(async move {
        let opts = controller_node::Options {
            state_rate_hz: 100.0,
            lookahead,
            mirror,
            ..controller_node::Options::new("rx60", cfg)
        };
        controller_node::run_with(s, opts, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
        drop(io);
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
                h2.lock().unwrap().push(m.state.joints.to_vec());
                let _ = tx.send(Some(m));
            }
        }
    });
    (st, history)
}

/// One query on `cmd/<verb>` with raw bytes and an optional attachment; `None` when nobody
/// answered within `secs`.
pub async fn try_raw(
    c: &zenoh::Session,
    verb: &str,
    bytes: Vec<u8>,
    tag: Option<String>,
    secs: f64,
) -> Option<Vec<u8>> {
    let mut g = c.get(keys::cmd("rx60", verb)).payload(bytes).timeout(Duration::from_secs_f64(secs));
    if let Some(t) = tag {
        g = g.attachment(t.into_bytes());
    }
    let replies = g.await.ok()?;
    let r = replies.recv_async().await.ok()?;
    Some(r.result().ok()?.payload().to_bytes().into_owned())
}

/// One message on `cmd/<verb>`, unsigned; `None` when nobody answered within `secs`.
pub async fn try_cmd(c: &zenoh::Session, verb: &str, req: &impl zenarm_wire::Message, secs: f64) -> Option<Vec<u8>> {
    try_raw(c, verb, encode(req).unwrap(), None, secs).await
}

/// One unsigned message that must be answered.
pub async fn cmd(c: &zenoh::Session, verb: &str, req: &impl zenarm_wire::Message) -> Vec<u8> {
    try_cmd(c, verb, req, 3.0).await.expect("no answer")
}

/// Raw bytes on `cmd/<verb>`, signed with `ctl`'s secret, answered as a [`CommandReply`].
pub async fn signed_raw(c: &zenoh::Session, ctl: &Control, verb: &str, bytes: Vec<u8>) -> CommandReply {
    let tag = ctl.sign(&keys::cmd("rx60", verb), &bytes);
    decode(&try_raw(c, verb, bytes, Some(tag), 3.0).await.expect("no answer")).unwrap()
}

/// A command under `ctl`, answered with a [`CommandReply`] (ok or a refusal).
pub async fn command(ctl: &Control, c: Command) -> CommandReply {
    match ctl.command(c).await {
        Ok(r) => r,
        Err(zenarm_client::Refusal::Refused { code, message }) => {
            CommandReply { v: VERSION, ok: false, code: Some(code), message: Some(message) }
        }
        Err(e) => panic!("no answer: {e}"),
    }
}

/// An unsigned `stop` (anyone may stop the robot).
pub async fn stop(c: &zenoh::Session) -> CommandReply {
    let b = CommandRequest::new(None, None, Command::Stop).encode().unwrap();
    decode(&try_raw(c, "stop", b, None, 3.0).await.expect("no answer")).unwrap()
}

/// Acquires control as `client` (lease time to live 5 s, renewed by the library).
pub async fn acquire(c: &zenoh::Session, client: &str) -> Result<Control, CommandReply> {
    acquire_ttl(c, client, 5000.0).await
}

/// Acquires control as `client` with time to live `ttl_ms`.
pub async fn acquire_ttl(c: &zenoh::Session, client: &str, ttl_ms: f64) -> Result<Control, CommandReply> {
    Control::acquire(c, "rx60", client, ttl_ms).await.map_err(|e| match e {
        zenarm_client::Refusal::Refused { code, message } => {
            CommandReply { v: VERSION, ok: false, code: Some(code), message: Some(message) }
        }
        e => panic!("no answer to the lease request: {e}"),
    })
}

/// The state as JSON (the tests' predicates read it by field name, as a Python client would).
pub fn json(m: &StateMsg) -> serde_json::Value {
    serde_json::to_value(&m.state).unwrap()
}

/// Waits until the state satisfies `pred`.
pub async fn wait(st: &StateRx, secs: f64, mut pred: impl FnMut(&serde_json::Value) -> bool) -> serde_json::Value {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        let latest = st.borrow().clone();
        if let Some(m) = latest {
            let s = json(&m);
            if pred(&s) {
                return s;
            }
        }
        assert!(Instant::now() < end, "not reached: {:?}", st.borrow().as_ref().map(json));
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Waits until the whole state message satisfies `pred`.
pub async fn wait_msg(st: &StateRx, secs: f64, mut pred: impl FnMut(&StateMsg) -> bool) -> StateMsg {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        let latest = st.borrow().clone();
        if let Some(m) = latest {
            if pred(&m) {
                return m;
            }
        }
        assert!(Instant::now() < end, "not reached: {:?}", st.borrow().as_ref().map(json));
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// The joints of a state.
pub fn joints(s: &serde_json::Value) -> Vec<f64> {
    s["joints"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
}

/// Power on and home, as the lease holder (once the safety inputs are heard).
pub async fn power_and_home(ctl: &Control, st: &StateRx) -> serde_json::Value {
    let end = Instant::now() + Duration::from_secs(5);
    while st.borrow().as_ref().is_none_or(|m| m.safety.io_silent) {
        assert!(Instant::now() < end, "the safety inputs are silent");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let r = command(ctl, Command::Power { on: true }).await;
    assert!(r.ok, "{r:?}");
    wait(st, 3.0, |s| s["group"] == "standby").await;
    let r = command(ctl, Command::Home).await;
    assert!(r.ok, "{r:?}");
    wait(st, 5.0, |s| s["homed"] == true && s["group"] == "standby").await
}

/// Held by a test whose measurements assume its control loop gets its cycles (path
/// accuracy at 250 mm/s): such tests in one binary take turns instead of sharing the two
/// cores five ways (a node in tests runs at normal priority).
pub async fn one_rig_at_a_time() -> tokio::sync::MutexGuard<'static, ()> {
    static TURN: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    TURN.lock().await
}

/// Changes the simulated safety I/O's inputs (`io/sim`).
pub async fn sim_io(c: &zenoh::Session, r: SimIoRequest) -> SafetyIoMsg {
    let replies =
        c.get(keys::io_sim("rx60")).payload(encode(&r).unwrap()).timeout(Duration::from_secs(3)).await.unwrap();
    let reply = replies.recv_async().await.expect("the simulated safety I/O answers");
    decode(&reply.result().expect("ok").payload().to_bytes()).unwrap()
}

/// A state message of a powered, homed robot at rest at `q` (for stand-in controllers).
pub fn ready_state(q: [f64; 6]) -> StateMsg {
    StateMsg {
        v: VERSION,
        holder: None,
        state: ControllerStateMsg {
            time_ns: 1,
            group: GroupStateMsg::Standby,
            axes: [AxisStateMsg::Standstill; 6],
            mode: ModeMsg::T1,
            inputs: SafetyInputsMsg {
                estop_pressed: false,
                enabling: EnablingMsg::Enabled,
                light_curtain_clear: true,
                door_closed: true,
            },
            homed: true,
            joints: q,
            velocities: [0.0; 6],
            reference: q,
            following_error: [0.0; 6],
            powered: [true; 6],
            brakes: [BrakeMsg::Released; 6],
            tcp_m: [0.0; 3],
            tcp_speed_m_s: 0.0,
            stopping: None,
            latched: None,
        },
        safety: SafetyMsg { level: "ok".into(), text: String::new(), interlocks: vec![], io_silent: false },
        stops: vec![],
        pipeline: None,
        inbox: None,
        replicas: vec![],
        fieldbus: None,
    }
}
