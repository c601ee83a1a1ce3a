//! The legacy session as a state machine without sockets or clocks of its own: datagrams,
//! lease answers and ticks go in, [`Action`]s come out. The glue (`node.rs`) performs them.
//!
//! ```text
//!   Idle ──11──► AwaitEcho ──echo = actual──► Acquiring ──lease granted──► Armed ──set-point──► Streaming
//!    ▲              │ mismatch / timeout        │ refused                   │ 1 s, no set-point   │ silent > watchdog,
//!    │              │                           │                           │                     │ or the robot stopped
//!    └──────────────┴───────────────────────────┴───────────────────────────┴─────────────────────┘ (release; stop if streaming)
//! ```
//! Safety rules (thesis 5.3, 8.1.5; `docs/bridge.md`), each tested in
//! `tests/session.rs`:
//! 1. the session starts only after the client echoes the actual position (within
//!    [`SessionConfig::echo_tolerance_mdeg`]);
//! 2. one client at a time — datagrams of others are refused and counted;
//! 3. control is held only for a stream: the lease is taken when the echo is confirmed and
//!    given back if no set-point follows within [`SessionConfig::armed_timeout`] (1 s) —
//!    a handshake alone never keeps others from control;
//! 4. a set-point stream that falls silent for [`SessionConfig::watchdog`] ends the session
//!    with a controlled stop, before the controller's own watchdog would latch; a handshake
//!    left half-way times out;
//! 5. when the controller stops the robot (any stop, or the lease lost), the session ends
//!    and the bridge stops answering: the lock-step client's read times out — the legacy
//!    protocol has no other word for it — and a new `11` starts over once the robot is reset;
//! 6. malformed datagrams and set-points outside the soft limits are rejected and counted,
//!    never executed (and not answered);
//! 7. a client that sends `11` again restarts its own session (an aborted script rerun);
//! 8. only allowed source addresses are heard (loopback always; others from an allowlist).

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr};
use std::time::{Duration, Instant};

use crate::frame::{FrameError, Inbound, encode_actual, joints_to_plc, plc_to_joints};

/// The bridge's set-point watchdog: 60 ms, so that with its 2 ms tick ([`TICK`]) and the
/// stop's way to the controller (~1 ms on loopback) the bridge stops the robot at most
/// ~63 ms after the last set-point — 37 ms before the controller's own 100 ms set-point
/// watchdog would latch a stop. Three missed set-points of a 50 Hz client.
pub const WATCHDOG: Duration = Duration::from_millis(60);

/// How often the node checks the watchdog and the timeouts.
pub const TICK: Duration = Duration::from_millis(2);

/// How long control is held after the echo without a set-point.
pub const ARMED_TIMEOUT: Duration = Duration::from_secs(1);

/// Settings of the session logic.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// Soft limits of the joints (rad): set-points outside are rejected.
    pub limits: [(f64, f64); 6],
    /// How far the echoed start position may be from the actual one, per axis (mdeg).
    pub echo_tolerance_mdeg: f64,
    /// A streaming session whose set-points stop for this long ends with a controlled stop.
    pub watchdog: Duration,
    /// Longest wait for the lease and for the echo (the operator confirms the position).
    pub handshake_timeout: Duration,
    /// Longest wait between the echo and the first set-point (the operator starts the path).
    pub armed_timeout: Duration,
    /// Source addresses heard besides loopback.
    pub allow: Vec<IpAddr>,
}

impl SessionConfig {
    /// Defaults for a model's joint limits narrowed by `margin_deg` (the controller's soft
    /// limit margin): echo within 100 mdeg, watchdog [`WATCHDOG`], handshake 60 s (an
    /// operator confirms the start position), armed [`ARMED_TIMEOUT`].
    pub fn for_limits(limits: [(f64, f64); 6], margin_deg: f64) -> Self {
        let m = margin_deg.to_radians();
        Self {
            limits: limits.map(|(lo, hi)| (lo + m, hi - m)),
            echo_tolerance_mdeg: 100.0,
            watchdog: WATCHDOG,
            handshake_timeout: Duration::from_secs(60),
            armed_timeout: ARMED_TIMEOUT,
            allow: Vec::new(),
        }
    }
}

/// What the robot looks like to the bridge (from the controller's state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotView {
    /// Actual joints (rad).
    pub joints: [f64; 6],
    /// Powered, homed, no latched stop, standing or moving under a stream: a session may start.
    pub ready: bool,
}

/// What the glue must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send these bytes to the client.
    Send(SocketAddr, [u8; 24]),
    /// Acquire the control lease for this client (then call [`Session::on_lease`]).
    Acquire(SocketAddr),
    /// Publish a joint set-point (rad) on the controller's joint stream.
    Setpoint([f64; 6]),
    /// Give the lease back; `stop` first asks the controller for a controlled stop.
    Release {
        /// Stop the robot first (the session was streaming).
        stop: bool,
    },
}

/// The phase of the session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// No session.
    Idle,
    /// `11` received; the lease is being acquired.
    Acquiring {
        /// The client.
        client: SocketAddr,
        /// Since.
        since: Instant,
    },
    /// The actual angles were sent; waiting for the client's echo of them.
    AwaitEcho {
        /// The client.
        client: SocketAddr,
        /// Since.
        since: Instant,
    },
    /// Echo accepted; waiting for the first set-point.
    Armed {
        /// The client.
        client: SocketAddr,
        /// Since.
        since: Instant,
    },
    /// Set-points flowing.
    Streaming {
        /// The client.
        client: SocketAddr,
        /// The last accepted set-point.
        last: Instant,
    },
}

impl Phase {
    /// The phase's name on the status key.
    pub fn name(&self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Acquiring { .. } => "acquiring",
            Phase::AwaitEcho { .. } => "await-echo",
            Phase::Armed { .. } => "armed",
            Phase::Streaming { .. } => "streaming",
        }
    }

    /// The session's client.
    pub fn client(&self) -> Option<SocketAddr> {
        match *self {
            Phase::Idle => None,
            Phase::Acquiring { client, .. }
            | Phase::AwaitEcho { client, .. }
            | Phase::Armed { client, .. }
            | Phase::Streaming { client, .. } => Some(client),
        }
    }
}

/// Counters, each named as on the status key.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Sessions that reached streaming or armed.
    pub sessions: u64,
    /// Set-points forwarded to the controller.
    pub setpoints: u64,
    /// Datagrams of a wrong size.
    pub wrong_size: u64,
    /// 4-byte datagrams other than 11.
    pub unknown_code: u64,
    /// Set-points outside the soft limits.
    pub out_of_range: u64,
    /// Set-points with no session to belong to.
    pub no_session: u64,
    /// Datagrams from a second client while a session runs.
    pub refused_clients: u64,
    /// Datagrams from addresses not allowed.
    pub not_allowed: u64,
    /// Starts refused: the robot was not ready or the lease was held by someone else.
    pub refused_starts: u64,
    /// Echoes that did not match the actual position.
    pub echo_mismatch: u64,
    /// Sessions ended by the set-point watchdog.
    pub watchdog_stops: u64,
    /// Handshakes abandoned half-way (no echo, or no set-point within 1 s of it).
    pub handshake_timeouts: u64,
    /// Sessions ended because the controller stopped the robot or took control back.
    pub controller_stops: u64,
}

impl Counters {
    /// By name.
    pub fn to_map(&self) -> BTreeMap<String, u64> {
        [
            ("sessions", self.sessions),
            ("setpoints", self.setpoints),
            ("wrong_size", self.wrong_size),
            ("unknown_code", self.unknown_code),
            ("out_of_range", self.out_of_range),
            ("no_session", self.no_session),
            ("refused_clients", self.refused_clients),
            ("not_allowed", self.not_allowed),
            ("refused_starts", self.refused_starts),
            ("echo_mismatch", self.echo_mismatch),
            ("watchdog_stops", self.watchdog_stops),
            ("handshake_timeouts", self.handshake_timeouts),
            ("controller_stops", self.controller_stops),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// Every datagram rejected for its content (size, code, range).
    pub fn malformed(&self) -> u64 {
        self.wrong_size + self.unknown_code + self.out_of_range
    }
}

/// At most two actions per event.
pub type Actions = smallvec::SmallVec<[Action; 2]>;

/// The session logic.
#[derive(Debug, Clone)]
pub struct Session {
    cfg: SessionConfig,
    phase: Phase,
    counters: Counters,
}

impl Session {
    /// A bridge with no session.
    pub fn new(cfg: SessionConfig) -> Self {
        Self { cfg, phase: Phase::Idle, counters: Counters::default() }
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    fn allowed(&self, ip: IpAddr) -> bool {
        ip.is_loopback() || self.cfg.allow.contains(&ip)
    }

    fn end(&mut self, stop: bool) -> Action {
        self.phase = Phase::Idle;
        Action::Release { stop }
    }

    /// One datagram from `src`; `robot` is the latest state (`None` before any).
    pub fn on_datagram(&mut self, src: SocketAddr, bytes: &[u8], robot: Option<RobotView>, now: Instant) -> Actions {
        let mut out = Actions::new();
        if !self.allowed(src.ip()) {
            self.counters.not_allowed += 1;
            return out;
        }
        if let Some(c) = self.phase.client() {
            if c != src {
                self.counters.refused_clients += 1;
                return out;
            }
        }
        let frame = match Inbound::parse(bytes) {
            Ok(f) => f,
            Err(FrameError::WrongSize(_)) => {
                self.counters.wrong_size += 1;
                return out;
            }
            Err(FrameError::UnknownCode(_)) => {
                self.counters.unknown_code += 1;
                return out;
            }
        };
        match (frame, self.phase) {
            (Inbound::Start, phase) => {
                // A (re)start by this client: end what it had, then begin anew.
                if phase != Phase::Idle {
                    let streaming = matches!(phase, Phase::Streaming { .. });
                    let held = matches!(phase, Phase::Acquiring { .. } | Phase::Armed { .. } | Phase::Streaming { .. });
                    let a = self.end(streaming);
                    if held {
                        out.push(a);
                    }
                }
                match robot {
                    Some(r) if r.ready => {
                        // No control is taken yet: only the echo of this position will ask for it.
                        self.phase = Phase::AwaitEcho { client: src, since: now };
                        out.push(Action::Send(src, encode_actual(&r.joints)));
                    }
                    _ => self.counters.refused_starts += 1,
                }
            }
            (Inbound::Setpoint(_), Phase::Idle) => self.counters.no_session += 1,
            // The echo's answer comes with the lease; more set-points meanwhile are early.
            (Inbound::Setpoint(_), Phase::Acquiring { .. }) => self.counters.no_session += 1,
            (Inbound::Setpoint(v), Phase::AwaitEcho { client, .. }) => {
                let Some(r) = robot else {
                    self.counters.echo_mismatch += 1;
                    self.phase = Phase::Idle;
                    return out;
                };
                let actual = joints_to_plc(&r.joints);
                let matches = v.iter().zip(&actual).all(|(e, a)| (*e as f64 - a).abs() <= self.cfg.echo_tolerance_mdeg);
                if matches && r.ready {
                    self.phase = Phase::Acquiring { client, since: now };
                    out.push(Action::Acquire(client));
                } else {
                    self.counters.echo_mismatch += 1;
                    self.phase = Phase::Idle;
                }
            }
            (Inbound::Setpoint(v), Phase::Armed { client, .. } | Phase::Streaming { client, .. }) => {
                let q = plc_to_joints(&v.map(|x| x as f64));
                let inside = q.iter().zip(&self.cfg.limits).all(|(x, (lo, hi))| x.is_finite() && x >= lo && x <= hi);
                if !inside {
                    self.counters.out_of_range += 1;
                    return out;
                }
                if let Some(r) = robot {
                    if !r.ready {
                        // The controller stopped the robot: the session is over, unanswered.
                        self.counters.controller_stops += 1;
                        out.push(self.end(false));
                        return out;
                    }
                }
                self.phase = Phase::Streaming { client, last: now };
                self.counters.setpoints += 1;
                out.push(Action::Setpoint(q));
                if let Some(r) = robot {
                    out.push(Action::Send(client, encode_actual(&r.joints)));
                }
            }
        }
        out
    }

    /// The lease answer for an [`Action::Acquire`]: granted or not, and the robot now. The
    /// echo is answered once control is held.
    pub fn on_lease(&mut self, granted: bool, robot: Option<RobotView>, now: Instant) -> Actions {
        let mut out = Actions::new();
        let Phase::Acquiring { client, .. } = self.phase else {
            // The session moved on while the lease was asked for: give back what was granted.
            if granted {
                out.push(Action::Release { stop: false });
            }
            return out;
        };
        match robot {
            Some(r) if granted && r.ready => {
                self.phase = Phase::Armed { client, since: now };
                self.counters.sessions += 1;
                out.push(Action::Send(client, encode_actual(&r.joints)));
            }
            _ => {
                self.counters.refused_starts += 1;
                self.phase = Phase::Idle;
                if granted {
                    out.push(Action::Release { stop: false });
                }
            }
        }
        out
    }

    /// A new state of the robot: a session that holds control ends when the controller has
    /// stopped the robot (a stop ramp, a latched stop, power off).
    pub fn on_robot(&mut self, robot: Option<RobotView>) -> Actions {
        let mut out = Actions::new();
        if let (Phase::Armed { .. } | Phase::Streaming { .. }, Some(r)) = (self.phase, robot) {
            if !r.ready {
                self.counters.controller_stops += 1;
                out.push(self.end(false));
            }
        }
        out
    }

    /// Time passes: the watchdog and the handshake timeouts.
    pub fn on_tick(&mut self, now: Instant) -> Actions {
        let mut out = Actions::new();
        match self.phase {
            Phase::Streaming { last, .. } if now.duration_since(last) > self.cfg.watchdog => {
                self.counters.watchdog_stops += 1;
                out.push(self.end(true));
            }
            Phase::AwaitEcho { since, .. } if now.duration_since(since) > self.cfg.handshake_timeout => {
                // Nothing is held while the operator confirms: no action but forgetting it.
                self.counters.handshake_timeouts += 1;
                self.phase = Phase::Idle;
            }
            Phase::Acquiring { since, .. } if now.duration_since(since) > self.cfg.handshake_timeout => {
                self.counters.handshake_timeouts += 1;
                out.push(self.end(false));
            }
            Phase::Armed { since, .. } if now.duration_since(since) > self.cfg.armed_timeout => {
                self.counters.handshake_timeouts += 1;
                out.push(self.end(false));
            }
            _ => {}
        }
        out
    }

    /// The controller took the lease away (expired, or handed over): the session ends
    /// without further action.
    pub fn on_lease_lost(&mut self) {
        if self.phase != Phase::Idle {
            self.counters.controller_stops += 1;
        }
        self.phase = Phase::Idle;
    }
}
