//! The bridge as a zenoh node: a UDP socket for legacy clients, and the controller's keys
//! (`state`, `cmd/lease`, `cmd/stop`, `stream/joints`) on zenoh. It performs the
//! [`Session`]'s actions; the protocol logic lives there.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use zenarm_client::Control;
use zenarm_client::ask::encoding;
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session as Zenoh;

use crate::session::{Action, Actions, Phase, RobotView, Session, SessionConfig, TICK};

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

fn view(m: &StateMsg) -> RobotView {
    RobotView { joints: m.state.joints, ready: m.ready() }
}

/// The bridge's hold on the controller: the lease (kept by the client library's heartbeat).
struct Link {
    z: Zenoh,
    robot: String,
    control: Option<Control>,
}

impl Link {
    async fn acquire(&mut self, client: SocketAddr) -> Result<(), String> {
        let name = format!("legacy-udp {client}");
        let c = Control::acquire(&self.z, &self.robot, &name, LEASE_TTL_MS).await.map_err(|e| e.to_string())?;
        self.control = Some(c);
        Ok(())
    }

    /// Gives control back; `stop` asks for a controlled stop first (the session was streaming).
    async fn release(&mut self, stop: bool) {
        if let Some(c) = self.control.take() {
            if stop {
                let _ = c.command(Command::Stop).await;
            }
            let _ = c.release().await;
        }
    }

    /// Resolves when the controller has taken the lease back (never without one).
    async fn lost(&self) {
        match &self.control {
            Some(c) => c.lost().await,
            None => std::future::pending().await,
        }
    }
}

/// The bridge's lease time to live (ms): its heartbeat runs at four times this rate in a
/// task of its own, so a slow answer of the controller never holds up a datagram.
pub const LEASE_TTL_MS: f64 = 500.0;

impl Bound {
    /// The address the socket is bound to.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Runs until `shutdown` resolves; an open session is stopped and released first.
    pub async fn run(self, z: Zenoh, shutdown: impl std::future::Future<Output = ()>) -> Result<(), BridgeError> {
        let Bound { socket, cfg } = self;
        let local = socket.local_addr().ok();
        let listen = local.map(|a| a.to_string()).unwrap_or_default();
        let port = local.map_or(cfg.listen.port(), |a| a.port());
        let robot_view: Arc<Mutex<Option<RobotView>>> = Arc::new(Mutex::new(None));
        let sub = z.declare_subscriber(keys::state(&cfg.robot)).await?;
        let rv = robot_view.clone();
        let watcher = tokio::spawn(async move {
            while let Ok(s) = sub.recv_async().await {
                if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                    if let Ok(mut g) = rv.lock() {
                        *g = Some(view(&m));
                    }
                }
            }
        });
        let _token = z.liveliness().declare_token(keys::alive(&cfg.robot, &keys::bridge_node(port))).await?;
        let mut session = Session::new(cfg.session.clone());
        let mut link = Link { z: z.clone(), robot: cfg.robot.clone(), control: None };
        let status_key = keys::bridge_status(&cfg.robot, port);
        let mut buf = [0u8; 2048];
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut last_status = Instant::now() - Duration::from_secs(10);
        let mut last_phase = session.phase().name();
        let reply_to = |to: SocketAddr| match cfg.reply_port {
            Some(p) => SocketAddr::new(to.ip(), p),
            None => to,
        };
        tokio::pin!(shutdown);
        loop {
            let robot = robot_view.lock().ok().and_then(|g| *g);
            // Datagrams first: after a stall of this task, those that arrived meanwhile are
            // taken before the watchdog looks at the clock.
            let mut actions = tokio::select! {
                biased;
                _ = &mut shutdown => break,
                r = socket.recv_from(&mut buf) => {
                    let Ok((n, src)) = r else { continue };
                    session.on_datagram(src, &buf[..n], robot, Instant::now())
                }
                _ = link.lost() => {
                    eprintln!("bridge: the controller withdrew the lease; session ended");
                    link.control = None;
                    session.on_lease_lost();
                    Actions::new()
                }
                _ = tick.tick() => {
                    let mut a = session.on_robot(robot);
                    a.extend(session.on_tick(Instant::now()));
                    a
                }
            };
            while let Some(a) = (!actions.is_empty()).then(|| actions.remove(0)) {
                match a {
                    Action::Send(to, bytes) => {
                        let _ = socket.send_to(&bytes, reply_to(to)).await;
                    }
                    Action::Acquire(client) => {
                        let granted = match link.acquire(client).await {
                            Ok(()) => true,
                            Err(e) => {
                                eprintln!("bridge: {client} refused: {e}");
                                false
                            }
                        };
                        let robot = robot_view.lock().ok().and_then(|g| *g);
                        actions.extend(session.on_lease(granted, robot, Instant::now()));
                    }
                    Action::Setpoint(q) => {
                        if let Some(c) = &link.control {
                            let _ = c.put_joints(&q).await;
                        }
                    }
                    Action::Release { stop } => link.release(stop).await,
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
                if let Ok(b) = encode(&m) {
                    let _ = z.put(&status_key, b).encoding(encoding::<BridgeStatusMsg>()).await;
                }
            }
        }
        link.release(matches!(session.phase(), Phase::Streaming { .. })).await;
        watcher.abort();
        Ok(())
    }
}
