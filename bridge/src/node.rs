//! The bridge as a zenoh node: a UDP socket for legacy clients, and the controller's keys
//! (`state`, `cmd/lease`, `cmd/stop`, `stream/joints`) on zenoh. It performs the
//! [`Session`]'s actions; the protocol logic lives there.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use zenarm_wire::codec::{decode, encode, encoding_of};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session as Zenoh;
use zenoh::bytes::Encoding;

use crate::session::{Action, Actions, Phase, RobotView, Session, SessionConfig};

/// How the bridge runs.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// Robot name in the key expressions.
    pub robot: String,
    /// UDP address to listen on (default `127.0.0.1:25000`; port 0 picks a free one).
    pub listen: SocketAddr,
    /// Send replies to this port of the client's address instead of its source port
    /// (the thesis's client received on 30000).
    pub reply_port: Option<u16>,
    /// The session logic's settings.
    pub session: SessionConfig,
}

/// Errors of the bridge node.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// The socket could not be bound.
    #[error("UDP {0}: {1}")]
    Bind(SocketAddr, std::io::Error),
    /// A non-loopback address without an allowlist.
    #[error(
        "UDP {0} is not a loopback address: give the clients allowed to command the robot (--allow <ip>), or listen on 127.0.0.1"
    )]
    NoAllowlist(SocketAddr),
    /// zenoh refused something.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A robot name that is not a key-expression chunk.
    #[error("invalid robot name `{0}`")]
    Name(String),
}

impl From<zenoh::Error> for BridgeError {
    fn from(e: zenoh::Error) -> Self {
        BridgeError::Zenoh(e.to_string())
    }
}

/// A bound bridge, not yet running.
pub struct Bound {
    socket: UdpSocket,
    cfg: BridgeConfig,
}

/// Binds the UDP socket (checking the allowlist rule).
pub async fn bind(cfg: BridgeConfig) -> Result<Bound, BridgeError> {
    if !keys::valid_name(&cfg.robot) {
        return Err(BridgeError::Name(cfg.robot.clone()));
    }
    if !cfg.listen.ip().is_loopback() && cfg.session.allow.is_empty() {
        return Err(BridgeError::NoAllowlist(cfg.listen));
    }
    let socket = UdpSocket::bind(cfg.listen).await.map_err(|e| BridgeError::Bind(cfg.listen, e))?;
    Ok(Bound { socket, cfg })
}

fn view(m: &StateMsg) -> Option<RobotView> {
    let s = &m.state;
    let j: Vec<f64> = s.get("joints")?.as_array()?.iter().filter_map(|v| v.as_f64()).collect();
    if j.len() != 6 {
        return None;
    }
    let mut joints = [0.0; 6];
    joints.copy_from_slice(&j);
    let powered = s.get("powered")?.as_array()?.iter().all(|v| v.as_bool() == Some(true));
    let homed = s.get("homed")?.as_bool() == Some(true);
    let latched = s.get("latched").is_some_and(|l| !l.is_null());
    let group = s.get("group")?.as_str()?;
    let ready = powered && homed && !latched && matches!(group, "standby" | "moving");
    Some(RobotView { joints, ready })
}

/// The lease heartbeat's task, stopped when this is dropped (session over, lease given back).
struct Heartbeat(tokio::task::JoinHandle<()>);

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.0.abort();
    }
}

#[derive(Clone)]
struct Link {
    z: Zenoh,
    robot: String,
    client_name: String,
    lease: Option<u64>,
    seq: u64,
}

impl Link {
    async fn lease(&self, action: LeaseAction, lease: Option<u64>) -> Option<Result<LeaseReply, CommandReply>> {
        let req = LeaseRequest { v: VERSION, action, client: self.client_name.clone(), lease, ttl_ms: Some(500.0) };
        let replies = self
            .z
            .get(keys::cmd(&self.robot, "lease"))
            .payload(encode(&req))
            .timeout(Duration::from_secs(1))
            .await
            .ok()?;
        let r = replies.recv_async().await.ok()?;
        let bytes = r.result().ok()?.payload().to_bytes().into_owned();
        Some(decode::<LeaseReply>(&bytes).map_err(|_| {
            decode::<CommandReply>(&bytes).unwrap_or_else(|e| CommandReply::err("malformed", e.to_string()))
        }))
    }

    async fn stop(&self) {
        let req = CommandRequest { lease: self.lease, ..Default::default() };
        if let Ok(replies) =
            self.z.get(keys::cmd(&self.robot, "stop")).payload(encode(&req)).timeout(Duration::from_secs(1)).await
        {
            let _ = replies.recv_async().await;
        }
    }

    /// Heartbeats lease `id` at 4× its rate in a task of its own, so that a slow answer of
    /// the controller never holds up the datagrams (the session's watchdog is 80 ms); a
    /// withdrawn lease is reported on `lost`.
    fn heartbeat(&self, id: u64, lost: tokio::sync::mpsc::UnboundedSender<u64>) -> Heartbeat {
        let link = self.clone();
        Heartbeat(tokio::spawn(async move {
            let mut t = tokio::time::interval(Duration::from_millis(125));
            t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            t.tick().await;
            loop {
                t.tick().await;
                if let Some(Err(_)) = link.lease(LeaseAction::Heartbeat, Some(id)).await {
                    let _ = lost.send(id);
                    return;
                }
            }
        }))
    }
}

impl Bound {
    /// The address the socket is bound to.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Runs until `shutdown` resolves; an open session is stopped and released first.
    pub async fn run(self, z: Zenoh, shutdown: impl std::future::Future<Output = ()>) -> Result<(), BridgeError> {
        let Bound { socket, cfg } = self;
        let listen = socket.local_addr().map(|a| a.to_string()).unwrap_or_default();
        let robot_view: Arc<Mutex<Option<RobotView>>> = Arc::new(Mutex::new(None));
        let sub = z.declare_subscriber(keys::state(&cfg.robot)).await?;
        let rv = robot_view.clone();
        let watcher = tokio::spawn(async move {
            while let Ok(s) = sub.recv_async().await {
                if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                    if let Ok(mut g) = rv.lock() {
                        *g = view(&m);
                    }
                }
            }
        });
        let _token = z.liveliness().declare_token(keys::alive(&cfg.robot, "bridge-udp")).await?;
        let mut session = Session::new(cfg.session.clone());
        let mut link = Link { z: z.clone(), robot: cfg.robot.clone(), client_name: String::new(), lease: None, seq: 0 };
        let joints_key = keys::stream_joints(&cfg.robot);
        let status_key = keys::bridge_status(&cfg.robot);
        let mut buf = [0u8; 2048];
        let mut tick = tokio::time::interval(Duration::from_millis(5));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let (lost_tx, mut lost_rx) = tokio::sync::mpsc::unbounded_channel::<u64>();
        let mut heartbeat: Option<Heartbeat> = None;
        let mut last_status = Instant::now() - Duration::from_secs(10);
        let mut last_phase = session.phase().name();
        tokio::pin!(shutdown);
        loop {
            // Datagrams first: after a stall of this task, those that arrived meanwhile are
            // taken before the watchdog looks at the clock.
            let actions = tokio::select! {
                biased;
                _ = &mut shutdown => break,
                r = socket.recv_from(&mut buf) => {
                    let Ok((n, src)) = r else { continue };
                    let robot = robot_view.lock().ok().and_then(|g| *g);
                    session.on_datagram(src, &buf[..n], robot, Instant::now())
                }
                Some(id) = lost_rx.recv() => {
                    if link.lease == Some(id) {
                        eprintln!("bridge: the controller withdrew the lease; session ended");
                        link.lease = None;
                        heartbeat = None;
                        session.on_lease_lost();
                    }
                    Actions::new()
                }
                _ = tick.tick() => session.on_tick(Instant::now()),
            };
            for a in actions {
                match a {
                    Action::Send(to, bytes) => {
                        let to = match cfg.reply_port {
                            Some(p) => SocketAddr::new(to.ip(), p),
                            None => to,
                        };
                        let _ = socket.send_to(&bytes, to).await;
                    }
                    Action::Acquire(client) => {
                        link.client_name = format!("legacy-udp {client}");
                        let granted = match link.lease(LeaseAction::Acquire, None).await {
                            Some(Ok(l)) => {
                                link.lease = Some(l.lease);
                                heartbeat = Some(link.heartbeat(l.lease, lost_tx.clone()));
                                true
                            }
                            Some(Err(e)) => {
                                eprintln!("bridge: {client} refused: {}", e.message.unwrap_or_default());
                                false
                            }
                            None => {
                                eprintln!("bridge: {client} refused: no controller answered");
                                false
                            }
                        };
                        let robot = robot_view.lock().ok().and_then(|g| *g);
                        for b in session.on_lease(granted, robot, Instant::now()) {
                            match b {
                                Action::Send(to, bytes) => {
                                    let to = match cfg.reply_port {
                                        Some(p) => SocketAddr::new(to.ip(), p),
                                        None => to,
                                    };
                                    let _ = socket.send_to(&bytes, to).await;
                                }
                                Action::Release { .. } => {
                                    heartbeat = None;
                                    let _ = link.lease(LeaseAction::Release, link.lease).await;
                                    link.lease = None;
                                }
                                _ => {}
                            }
                        }
                    }
                    Action::Setpoint(q) => {
                        let Some(lease) = link.lease else { continue };
                        link.seq += 1;
                        let m = JointSetpointMsg { v: VERSION, lease, seq: link.seq, joints: q.to_vec() };
                        let _ = z
                            .put(&joints_key, encode(&m))
                            .encoding(Encoding::from(encoding_of::<JointSetpointMsg>()))
                            .await;
                    }
                    Action::Release { stop } => {
                        heartbeat = None;
                        if stop {
                            link.stop().await;
                        }
                        if link.lease.is_some() {
                            let _ = link.lease(LeaseAction::Release, link.lease).await;
                            link.lease = None;
                        }
                    }
                }
            }
            let phase = session.phase().name();
            if phase != last_phase || last_status.elapsed() > Duration::from_secs(1) {
                if phase != last_phase {
                    eprintln!("bridge: {last_phase} → {phase}");
                }
                last_phase = phase;
                last_status = Instant::now();
                let m = BridgeStatusMsg {
                    v: VERSION,
                    listen: listen.clone(),
                    phase: phase.into(),
                    client: session.phase().client().map(|c| c.to_string()),
                    counters: session.counters().to_map(),
                };
                let _ = z.put(&status_key, encode(&m)).encoding(Encoding::from(encoding_of::<BridgeStatusMsg>())).await;
            }
        }
        drop(heartbeat);
        if matches!(session.phase(), Phase::Streaming { .. }) {
            link.stop().await;
        }
        if link.lease.is_some() {
            let _ = link.lease(LeaseAction::Release, link.lease).await;
        }
        watcher.abort();
        Ok(())
    }
}
