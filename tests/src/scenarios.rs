//! The network scenarios of `docs/network.md`: the controller and a kinematics node, and a
//! legacy client and the bridge, each across an impaired link ([`crate::netem`]) on
//! loopback, with the assertions every scenario must meet:
//!
//! 1. no joint moves further between two state samples than its speed limit allows;
//! 2. when targets run out, the robot stops in a controlled way and says why;
//! 3. it resumes only on command: after the link heals it stays still until reset and
//!    the move is issued again (which then completes);
//! 4. where the look-ahead covers the link, the path stays within [`PATH_BOUND_MM`];
//! 5. nothing queues without bound (the proxy's queues stay under their limit; the
//!    controller's look-ahead buffer is bounded by construction).
//!
//! Every loop here is bounded in count and time, and every address is loopback.
//!
//! Over 500 lines: the scenarios (LAN, WLAN, outage, flapping, legacy) share one harness and
//! one set of assertions; the table of each is a few lines.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use zenarm_bridge::frame::*;
use zenarm_client::Control;
use zenarm_kinematics::RobotModel;
use zenarm_kinematics::model::presets;
use zenarm_nodes::controller_node;
use zenarm_nodes::kinematics_node::{self, SolverKind};
use zenarm_nodes::net::free_loopback_port;
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use crate::netem::{self, Impairment, QUEUE_LIMIT};

/// The path deviation stated for motions whose look-ahead covers the link (mm).
pub const PATH_BOUND_MM: f64 = 0.1;

/// What a scenario expects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expect {
    /// The motion completes.
    Completes,
    /// A controlled stop with a cause.
    Stops,
    /// Either, depending on where the link's losses fall (the invariants hold either way).
    Either,
}

/// Which pair the link joins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pair {
    /// Controller ↔ kinematics node (zenoh over TCP): a 200 mm `move_linear` at 100 mm/s.
    Kinematics,
    /// The same with zenoh over UDP (best effort: a lost datagram loses its message).
    KinematicsUdp,
    /// Legacy client ↔ bridge (UDP): 150 circle points at 20 ms; the client waits for each
    /// answer (the listing's lock-step) up to 1 s.
    LegacyLockStep,
    /// The same, with a client that waits at most 20 ms for an answer and sends on.
    LegacyFreeRunning,
}

/// One scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name in the tables.
    pub name: &'static str,
    /// The pair the link joins.
    pub pair: Pair,
    /// The link, from the start of the motion.
    pub link: Impairment,
    /// Look-ahead of the controller's remote-IK pipeline (ms).
    pub lookahead_ms: usize,
    /// What must happen.
    pub expect: Expect,
    /// The link degrades this long after the motion starts (zero: from its start).
    pub impair_after: Duration,
}

/// What a scenario achieved.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Outcome {
    /// Scenario name.
    pub name: String,
    /// Pair.
    pub pair: Pair,
    /// Expected.
    pub expect: Expect,
    /// Look-ahead (ms).
    pub lookahead_ms: usize,
    /// `completes` or `stops`.
    pub result: Expect,
    /// The stop's cause, if it stopped.
    pub cause: Option<String>,
    /// Set-points the controller consumed per second during the motion.
    pub setpoint_rate_hz: f64,
    /// Cycles without a set-point (remote IK), or set-points lost (legacy).
    pub starved: u64,
    /// Largest distance from the ideal path (mm), over the part that ran.
    pub path_dev_mm: f64,
    /// Largest joint step between state samples, as a fraction of what the speed limit allows.
    pub joint_step_ratio: f64,
    /// Latency p50 (ms): IK round trip through the link, or datagram → set-point.
    pub latency_p50_ms: f64,
    /// Latency p99 (ms).
    pub latency_p99_ms: f64,
    /// Stayed still after the link healed, until reset and a new command (only for stops).
    pub resumed_only_on_command: Option<bool>,
    /// The re-issued move completed (only for stops).
    pub resumed_move_completed: Option<bool>,
    /// Longest proxy queue (chunks or datagrams).
    pub max_queue: u64,
    /// Datagrams dropped or chunks stalled by the link.
    pub impaired: u64,
}

impl Outcome {
    /// Every assertion of the module's list; `Err` says which failed.
    pub fn check(&self) -> Result<(), String> {
        let n = &self.name;
        if self.expect != Expect::Either && self.result != self.expect {
            return Err(format!("{n}: expected {:?}, got {:?} (cause {:?})", self.expect, self.result, self.cause));
        }
        if self.joint_step_ratio > 1.1 {
            return Err(format!("{n}: a joint stepped {:.2}× its speed limit", self.joint_step_ratio));
        }
        if self.result == Expect::Stops && self.cause.is_none() {
            return Err(format!("{n}: stopped without a cause"));
        }
        if self.resumed_only_on_command == Some(false) {
            return Err(format!("{n}: moved after the link healed, before any command"));
        }
        if self.resumed_move_completed == Some(false) {
            return Err(format!("{n} ({:?}): the re-issued move did not complete", self.pair));
        }
        if self.result == Expect::Completes && self.path_dev_mm > PATH_BOUND_MM {
            return Err(format!("{n}: path deviation {:.3} mm > {PATH_BOUND_MM} mm", self.path_dev_mm));
        }
        if self.max_queue >= QUEUE_LIMIT as u64 {
            return Err(format!("{n}: a proxy queue reached its limit"));
        }
        Ok(())
    }
}

fn ms(v: f64) -> Duration {
    Duration::from_secs_f64(v * 1e-3)
}

/// The scenario suite of `docs/network.md` (seeded).
pub fn suite() -> Vec<Scenario> {
    let lan = Impairment { seed: 11, ..Impairment::delay(0.2, 0.05) };
    let good_wlan = Impairment { loss: 0.01, seed: 12, ..Impairment::delay(5.0, 3.0) };
    let poor_wlan = Impairment { loss: 0.05, burst: 3, seed: 13, ..Impairment::delay(30.0, 20.0) };
    let outage = Impairment { outages: vec![(ms(500.0), ms(2500.0))], seed: 14, ..Impairment::delay(0.2, 0.05) };
    let flapping = Impairment { flap: Some((ms(700.0), ms(400.0))), seed: 15, ..Impairment::delay(2.0, 1.0) };
    let broken = Impairment { seed: 16, ..Impairment::delay(150.0, 10.0) };
    use Expect::*;
    use Pair::*;
    vec![
        Scenario {
            name: "LAN",
            pair: Kinematics,
            link: lan.clone(),
            lookahead_ms: 200,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "good WLAN",
            pair: Kinematics,
            link: good_wlan.clone(),
            lookahead_ms: 200,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "good WLAN",
            pair: Kinematics,
            link: good_wlan.clone(),
            lookahead_ms: 600,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "poor WLAN",
            pair: Kinematics,
            link: poor_wlan.clone(),
            lookahead_ms: 600,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "poor WLAN",
            pair: Kinematics,
            link: poor_wlan.clone(),
            lookahead_ms: 1500,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "2 s outage",
            pair: Kinematics,
            link: outage.clone(),
            lookahead_ms: 200,
            expect: Stops,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "flapping (0.7 s up, 0.4 s down)",
            pair: Kinematics,
            link: flapping.clone(),
            lookahead_ms: 200,
            expect: Stops,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "flapping (0.7 s up, 0.4 s down)",
            pair: Kinematics,
            link: flapping,
            lookahead_ms: 1000,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "look-ahead (100 ms) shorter than the delay (150 ms one way, from 0.3 s in)",
            pair: Kinematics,
            link: broken,
            lookahead_ms: 100,
            expect: Stops,
            impair_after: ms(300.0),
        },
        Scenario {
            name: "LAN without jitter",
            pair: KinematicsUdp,
            link: Impairment { seed: 17, ..Impairment::delay(0.2, 0.0) },
            lookahead_ms: 200,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "LAN",
            pair: KinematicsUdp,
            link: lan.clone(),
            lookahead_ms: 200,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "good WLAN",
            pair: KinematicsUdp,
            link: good_wlan.clone(),
            lookahead_ms: 600,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "poor WLAN",
            pair: KinematicsUdp,
            link: poor_wlan.clone(),
            lookahead_ms: 1500,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "2 s outage",
            pair: KinematicsUdp,
            link: outage.clone(),
            lookahead_ms: 200,
            expect: Stops,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "LAN",
            pair: LegacyLockStep,
            link: lan.clone(),
            lookahead_ms: 200,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "good WLAN",
            pair: LegacyLockStep,
            link: good_wlan.clone(),
            lookahead_ms: 200,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "good WLAN",
            pair: LegacyFreeRunning,
            link: good_wlan,
            lookahead_ms: 200,
            expect: Completes,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "poor WLAN",
            pair: LegacyFreeRunning,
            link: poor_wlan,
            lookahead_ms: 200,
            expect: Either,
            impair_after: Duration::ZERO,
        },
        Scenario {
            name: "2 s outage",
            pair: LegacyFreeRunning,
            link: outage,
            lookahead_ms: 200,
            expect: Stops,
            impair_after: Duration::ZERO,
        },
    ]
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn peer(listen: Vec<String>, connect: Option<String>) -> Result<zenoh::Config, String> {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| format!("{k}: {e}"));
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    let list = |v: Vec<String>| serde_json::to_string(&v).unwrap_or_else(|_| "[]".into());
    set(&mut c, "listen/endpoints", &list(listen))?;
    set(&mut c, "connect/endpoints", &list(connect.into_iter().collect()))?;
    Ok(c)
}

/// A state sample: controller time, joints, latched cause, group.
#[derive(Debug, Clone)]
struct Sample {
    t_ns: f64,
    q: [f64; 6],
    latched: Option<String>,
    group: String,
    homed: bool,
    starved: u64,
    points: u64,
    io_silent: bool,
}

fn sample(m: &StateMsg) -> Option<Sample> {
    let s = &m.state;
    let group = serde_json::to_value(s.group).ok()?.as_str()?.to_string();
    Some(Sample {
        t_ns: s.time_ns as f64,
        q: s.joints,
        latched: s.latched.as_ref().map(|l| l.cause.clone()),
        group,
        homed: s.homed,
        starved: m.pipeline.map(|p| p.starved_cycles).unwrap_or(0),
        points: m.pipeline.map(|p| p.points).unwrap_or(0),
        io_silent: m.safety.io_silent,
    })
}

/// The controller node, a client on its session, and the state history.
struct Rig {
    node: zenoh::Session,
    client: zenoh::Session,
    history: Arc<Mutex<Vec<Sample>>>,
    control: Option<Control>,
    model: RobotModel,
    _stop: tokio::sync::watch::Sender<bool>,
    _io: tokio::sync::watch::Sender<bool>,
    endpoint: String,
    udp_endpoint: String,
}

impl Rig {
    async fn new(lookahead_ms: usize) -> Result<Self, String> {
        let port = free_loopback_port().map_err(|e| e.to_string())?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let udp_port =
            std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map_err(|e| e.to_string())?.port();
        let udp_endpoint = format!("udp/127.0.0.1:{udp_port}");
        let node =
            zenoh::open(peer(vec![endpoint.clone(), udp_endpoint.clone()], None)?).await.map_err(|e| e.to_string())?;
        let (stop, mut rx) = tokio::sync::watch::channel(false);
        let opts = controller_node::Options {
            state_rate_hz: 100.0,
            lookahead: lookahead_ms,
            ..controller_node::Options::new("rx60", zenarm_controller::config::ControllerConfig::default())
        };
        let n2 = node.clone();
        tokio::spawn(async move {
            let _ = controller_node::run_with(n2, opts, async move {
                let _ = rx.changed().await;
            })
            .await;
        });
        let client = zenoh::open(peer(vec![], Some(endpoint.clone()))?).await.map_err(|e| e.to_string())?;
        let history = Arc::new(Mutex::new(Vec::new()));
        let sub = client.declare_subscriber(keys::state("rx60")).await.map_err(|e| e.to_string())?;
        let h2 = history.clone();
        tokio::spawn(async move {
            while let Ok(s) = sub.recv_async().await {
                if let Some(x) = decode::<StateMsg>(&s.payload().to_bytes()).ok().as_ref().and_then(sample) {
                    if let Ok(mut h) = h2.lock() {
                        if h.len() < 100_000 {
                            h.push(x);
                        }
                    }
                }
            }
        });
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if history.lock().map(|h| !h.is_empty()).unwrap_or(false) {
                break;
            }
            if Instant::now() > deadline {
                return Err("no controller state".into());
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let control = Control::acquire(&client, "rx60", "scenario", 2000.0).await.map_err(|e| e.to_string())?;
        let rig = Rig {
            _io: zenarm_nodes::safety_io::spawn(&node, "rx60"),
            node,
            client,
            history,
            control: Some(control),
            model: presets::rx60(),
            _stop: stop,
            endpoint,
            udp_endpoint,
        };
        rig.wait(5.0, |s| !s.io_silent).await?;
        rig.command(Command::Power { on: true }).await?;
        rig.wait(5.0, |s| s.group == "standby").await?;
        rig.command(Command::Home).await?;
        rig.wait(10.0, |s| s.homed && s.group == "standby").await?;
        Ok(rig)
    }

    async fn command(&self, c: Command) -> Result<(), String> {
        let verb = c.verb();
        let control = self.control.as_ref().ok_or("control was given away")?;
        let r = control.command(c).await.map_err(|e| format!("`{verb}`: {e}"))?;
        if r.ok { Ok(()) } else { Err(format!("{verb}: {:?} {:?}", r.code, r.message)) }
    }

    fn last(&self) -> Option<Sample> {
        self.history.lock().ok().and_then(|h| h.last().cloned())
    }

    async fn wait(&self, secs: f64, pred: impl Fn(&Sample) -> bool) -> Result<Sample, String> {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(s) = self.last() {
                if pred(&s) {
                    return Ok(s);
                }
            }
            if Instant::now() > end {
                return Err(format!("timed out; last state {:?}", self.last()));
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    fn since(&self, from: usize) -> Vec<Sample> {
        self.history.lock().map(|h| h[from.min(h.len())..].to_vec()).unwrap_or_default()
    }

    fn len(&self) -> usize {
        self.history.lock().map(|h| h.len()).unwrap_or(0)
    }

    /// Largest joint step between samples, as a fraction of what the speed limit allows.
    fn step_ratio(&self, h: &[Sample]) -> f64 {
        let mut worst: f64 = 0.0;
        for w in h.windows(2) {
            let dt = (w[1].t_ns - w[0].t_ns) * 1e-9;
            if dt <= 0.0 {
                continue;
            }
            for k in 0..6 {
                let allowed = self.model.joints()[k].limits.max_speed * dt + 1e-4;
                worst = worst.max((w[1].q[k] - w[0].q[k]).abs() / allowed);
            }
        }
        worst
    }
}

fn segment_distance(p: Vector3<f64>, a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    let d = b - a;
    let s = if d.norm_squared() > 0.0 { ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + d * s)).norm()
}

/// Runs one scenario.
pub async fn run(s: &Scenario) -> Result<Outcome, String> {
    match s.pair {
        Pair::Kinematics | Pair::KinematicsUdp => run_kinematics(s).await,
        Pair::LegacyLockStep | Pair::LegacyFreeRunning => run_legacy(s).await,
    }
}

async fn run_kinematics(s: &Scenario) -> Result<Outcome, String> {
    let rig = Rig::new(s.lookahead_ms).await?;
    // The kinematics node's session reaches the controller only through the proxy.
    let any: std::net::SocketAddr = "127.0.0.1:0".parse().map_err(|e| format!("{e}"))?;
    let (proxy, via) = if s.pair == Pair::KinematicsUdp {
        let upstream = rig.udp_endpoint.trim_start_matches("udp/").parse().map_err(|e| format!("{e}"))?;
        let p = netem::udp(any, upstream, Impairment::default()).map_err(|e| e.to_string())?;
        let via = format!("udp/{}", p.addr());
        (p, via)
    } else {
        let upstream = rig.endpoint.trim_start_matches("tcp/").parse().map_err(|e| format!("{e}"))?;
        let p = netem::tcp(any, upstream, Impairment::default()).map_err(|e| e.to_string())?;
        let via = format!("tcp/{}", p.addr());
        (p, via)
    };
    let kin = zenoh::open(peer(vec![], Some(via))?).await.map_err(|e| e.to_string())?;
    let (kstop, mut krx) = tokio::sync::watch::channel(false);
    let solver = SolverKind::Analytic.build(presets::rx60()).map_err(|e| e.to_string())?;
    let k2 = kin.clone();
    tokio::spawn(async move {
        let _ = kinematics_node::run(k2, "rx60", solver, async move {
            let _ = krx.changed().await;
        })
        .await;
    });
    // Wait until the node answers through the proxy.
    let probe = |session: zenoh::Session| async move {
        let req = FkRequest { v: VERSION, joints: vec![0.0, 0.5, 1.5, 0.0, 0.7, 0.0] };
        let t0 = Instant::now();
        let replies = session
            .get(keys::kin("rx60", "analytic", keys::KinService::Fk))
            .payload(encode(&req).ok()?)
            .timeout(Duration::from_secs(2))
            .await
            .ok()?;
        let r = replies.recv_async().await.ok()?;
        r.result().ok()?;
        Some(t0.elapsed().as_secs_f64() * 1e3)
    };
    let end = Instant::now() + Duration::from_secs(10);
    while probe(rig.node.clone()).await.is_none() {
        if Instant::now() > end {
            return Err("the kinematics node never answered through the proxy".into());
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let start_q = rig.last().ok_or("no state")?.q;
    let start = rig.model.fk(&start_q).map_err(|e| e.to_string())?;
    let a = start.translation.vector;
    let b = a + Vector3::new(0.0, 0.2, 0.0);
    let target = zenarm_kinematics::Pose::from_parts(nalgebra::Translation3::from(b), start.rotation);
    let mv = Command::MoveLinear { pose: PoseMsg::from_pose(&target), speed_mm_s: 100.0 };
    // The link degrades now (or `impair_after` into the motion); the motion starts on it.
    if s.impair_after.is_zero() {
        proxy.impair(s.link.clone())?;
    }
    let from = rig.len();
    if let Err(e) = rig.command(mv.clone()).await {
        // Over a lossy best-effort link the end-of-path check itself may go unanswered: the
        // controller refuses the move before anything moves — a stop with its reason.
        if !e.contains("no kinematics node") {
            return Err(e);
        }
        let stats = proxy.stats();
        let _ = kstop.send(true);
        return Ok(Outcome {
            name: s.name.to_string(),
            pair: s.pair,
            expect: s.expect,
            lookahead_ms: s.lookahead_ms,
            result: Expect::Stops,
            cause: Some("refused before moving (no answer from the kinematics node)".into()),
            setpoint_rate_hz: 0.0,
            starved: 0,
            path_dev_mm: 0.0,
            joint_step_ratio: rig.step_ratio(&rig.since(from)),
            latency_p50_ms: f64::NAN,
            latency_p99_ms: f64::NAN,
            resumed_only_on_command: None,
            resumed_move_completed: None,
            max_queue: stats.max_queue.load(std::sync::atomic::Ordering::Relaxed),
            impaired: stats.dropped.load(std::sync::atomic::Ordering::Relaxed),
        });
    }
    if !s.impair_after.is_zero() {
        tokio::time::sleep(s.impair_after).await;
        proxy.impair(s.link.clone())?;
    }
    // IK round trips through the link, sampled beside the motion (bounded: 40 probes).
    let node = rig.node.clone();
    let rtts = tokio::spawn(async move {
        let mut v = Vec::new();
        for _ in 0..40 {
            if let Some(x) = probe(node.clone()).await {
                v.push(x);
            }
            tokio::time::sleep(Duration::from_millis(40)).await;
        }
        v
    });
    let done = rig.wait(20.0, |x| x.latched.is_some() || (x.group == "standby" && x.points > 0)).await?;
    // Let a stop finish (velocities to zero) before judging.
    let done =
        if done.latched.is_some() { rig.wait(5.0, |x| x.group == "error-stop").await.unwrap_or(done) } else { done };
    let h = rig.since(from);
    let mut rtt = rtts.await.unwrap_or_default();
    let path_dev_mm = h
        .iter()
        .filter_map(|x| rig.model.fk(&x.q).ok())
        .map(|p| segment_distance(p.translation.vector, a, b) * 1e3)
        .fold(0.0, f64::max);
    let joint_step_ratio = rig.step_ratio(&h);
    // Set-points per second of controller time, from the first consumed to the end.
    let p0 = h.first().map(|x| x.points).unwrap_or(0);
    let first_moving = h.iter().find(|x| x.points > p0);
    let last = h.last();
    let setpoint_rate_hz = match (first_moving, last) {
        (Some(f), Some(l)) if l.t_ns > f.t_ns => (l.points - f.points) as f64 / ((l.t_ns - f.t_ns) * 1e-9),
        _ => 0.0,
    };
    let starved = done.starved.saturating_sub(h.first().map(|x| x.starved).unwrap_or(0));
    let result = if done.latched.is_some() { Expect::Stops } else { Expect::Completes };
    let (mut resumed_only_on_command, mut resumed_move_completed) = (None, None);
    if result == Expect::Stops {
        // Heal the link; the robot must stay still until told.
        proxy.impair(Impairment::default())?;
        let before = rig.len();
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let still = rig.since(before);
        let moved = still.windows(2).any(|w| (0..6).any(|k| (w[1].q[k] - w[0].q[k]).abs() > 1e-6));
        resumed_only_on_command = Some(!moved && still.iter().all(|x| x.group == "error-stop"));
        rig.command(Command::Reset).await?;
        rig.wait(3.0, |x| x.group == "standby" && x.latched.is_none()).await?;
        rig.command(mv).await?;
        let r = rig.wait(20.0, |x| x.latched.is_some() || x.group == "standby" && x.points > done.points).await;
        let off_mm = rig.last().and_then(|x| rig.model.fk(&x.q).ok()).map(|p| (p.translation.vector - b).norm() * 1e3);
        let ended_at_target = off_mm.is_some_and(|d| d < 1.0);
        let latched = r.as_ref().ok().and_then(|x| x.latched.clone());
        resumed_move_completed = Some(r.is_ok() && latched.is_none() && ended_at_target);
        if resumed_move_completed == Some(false) {
            // Why, for the failure report: its stop, a timeout, or where it ended.
            eprintln!(
                "{} ({:?}): the re-issued move: {}, ended {off_mm:?} mm from its target",
                s.name,
                s.pair,
                match (&r, &latched) {
                    (Err(e), _) => format!("no end ({e})"),
                    (Ok(_), Some(c)) => format!("stopped ({c:?})"),
                    _ => "at rest".into(),
                }
            );
        }
    }
    let stats = proxy.stats();
    let _ = kstop.send(true);
    Ok(Outcome {
        name: s.name.to_string(),
        pair: s.pair,
        expect: s.expect,
        lookahead_ms: s.lookahead_ms,
        result,
        cause: done.latched.clone(),
        setpoint_rate_hz,
        starved,
        path_dev_mm,
        joint_step_ratio,
        latency_p50_ms: pct(&mut rtt, 0.5),
        latency_p99_ms: pct(&mut rtt, 0.99),
        resumed_only_on_command,
        resumed_move_completed,
        max_queue: stats.max_queue.load(std::sync::atomic::Ordering::Relaxed),
        impaired: stats.dropped.load(std::sync::atomic::Ordering::Relaxed)
            + stats.stalled.load(std::sync::atomic::Ordering::Relaxed),
    })
}

const CENTRE: [f64; 3] = [0.374, 0.049, 0.320];
const RADIUS: f64 = 0.050;
const LEGACY_POINTS: usize = 150;

async fn run_legacy(s: &Scenario) -> Result<Outcome, String> {
    use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, analytic::AnalyticSolver};
    let mut rig = Rig::new(s.lookahead_ms).await?;
    let solver = AnalyticSolver::new(presets::rx60()).map_err(|e| e.to_string())?;
    // Move to the circle's start, as the operator would, then hand control to the bridge.
    let hold = rig.model.fk(&zenarm_controller::sim::START_JOINTS).map_err(|e| e.to_string())?.rotation;
    let point = |i: usize| {
        let a = i as f64 / 599.0 * std::f64::consts::TAU;
        nalgebra::Translation3::new(CENTRE[0] + RADIUS * a.cos(), CENTRE[1] + RADIUS * a.sin(), CENTRE[2])
    };
    let q = rig.last().ok_or("no state")?.q;
    let o = IkOptions { keep_configuration: true, ..Default::default() };
    let r = solver.solve(&zenarm_kinematics::Pose::from_parts(point(0), hold), &q, &o);
    let start = r.chosen_joints().ok_or("circle start unreachable")?.to_vec();
    rig.command(Command::MoveJoint { target: start, speed_fraction: Some(0.5) }).await?;
    rig.wait(2.0, |x| x.group == "moving").await?;
    rig.wait(20.0, |x| x.group == "standby").await?;
    if let Some(c) = rig.control.take() {
        c.release().await.map_err(|e| e.to_string())?;
    }
    // The bridge on the controller's session, behind a UDP proxy.
    let limits: [(f64, f64); 6] =
        std::array::from_fn(|k| (rig.model.joints()[k].limits.min, rig.model.joints()[k].limits.max));
    let cfg = zenarm_bridge::node::BridgeConfig {
        robot: "rx60".into(),
        listen: "127.0.0.1:0".parse().map_err(|e| format!("{e}"))?,
        reply_port: None,
        session: zenarm_bridge::session::SessionConfig::for_limits(limits, 2.0),
    };
    let bound = zenarm_bridge::node::bind(cfg).await.map_err(|e| e.to_string())?;
    let bridge_addr = bound.local_addr().map_err(|e| e.to_string())?;
    let n2 = rig.node.clone();
    let (bstop, mut brx) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        let _ = bound
            .run(n2, async move {
                let _ = brx.changed().await;
            })
            .await;
    });
    let proxy = netem::udp("127.0.0.1:0".parse().map_err(|e| format!("{e}"))?, bridge_addr, Impairment::default())
        .map_err(|e| e.to_string())?;
    // Datagram → set-point latency: the client stamps each set-point, the controller's
    // session stamps its arrival.
    let sent: Arc<Mutex<HashMap<[i32; 6], Instant>>> = Arc::new(Mutex::new(HashMap::new()));
    let lat: Arc<Mutex<Vec<f64>>> = Arc::new(Mutex::new(Vec::new()));
    let (s2, l2) = (sent.clone(), lat.clone());
    let _sub = rig
        .node
        .declare_subscriber(keys::stream_joints("rx60"))
        .callback(move |sample| {
            let now = Instant::now();
            if let Ok(m) = decode::<JointSetpointMsg>(&sample.payload().to_bytes()) {
                if m.joints.len() == 6 {
                    let q: [f64; 6] = std::array::from_fn(|k| m.joints[k]);
                    if let Some(w) = round_to_wire(&joints_to_plc(&q)) {
                        if let Some(t) = s2.lock().ok().and_then(|g| g.get(&w).copied()) {
                            if let Ok(mut l) = l2.lock() {
                                l.push(now.duration_since(t).as_secs_f64() * 1e3);
                            }
                        }
                    }
                }
            }
        })
        .await
        .map_err(|e| e.to_string())?;
    let status: Arc<Mutex<Option<BridgeStatusMsg>>> = Arc::new(Mutex::new(None));
    let st2 = status.clone();
    let _status_sub = rig
        .client
        .declare_subscriber(keys::bridge_status_all("rx60"))
        .callback(move |sample| {
            if let Ok(m) = decode::<BridgeStatusMsg>(&sample.payload().to_bytes()) {
                if let Ok(mut g) = st2.lock() {
                    *g = Some(m);
                }
            }
        })
        .await
        .map_err(|e| e.to_string())?;
    let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.map_err(|e| e.to_string())?;
    let to = proxy.addr();
    let mut buf = [0u8; 64];
    // Handshake over the clean link (the bridge may not have seen a state yet: retry, bounded).
    let mut answer = None;
    for _ in 0..25 {
        sock.send_to(&encode_start(), to).await.map_err(|e| e.to_string())?;
        if let Ok(Ok((n, _))) = tokio::time::timeout(Duration::from_millis(200), sock.recv_from(&mut buf)).await {
            answer = decode_actual(&buf[..n]);
            break;
        }
    }
    let mut actual = answer.ok_or("no actual angles from the bridge")?;
    sock.send_to(&encode_setpoint(&round_to_wire(&actual).ok_or("range")?), to).await.map_err(|e| e.to_string())?;
    let _ = tokio::time::timeout(Duration::from_secs(2), sock.recv_from(&mut buf)).await;
    proxy.impair(s.link.clone())?;
    let from = rig.len();
    let wait_for_answer = match s.pair {
        Pair::LegacyLockStep => Duration::from_secs(1),
        _ => Duration::from_millis(20),
    };
    let t0 = Instant::now();
    let mut sent_n = 0usize;
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    for i in 0..LEGACY_POINTS {
        let r = solver.solve(&zenarm_kinematics::Pose::from_parts(point(i), hold), &plc_to_joints(&actual), &o);
        let (IkStatus::Exact, Some(q)) = (&r.status, r.chosen_joints()) else { break };
        let q6: [f64; 6] = std::array::from_fn(|k| q[k]);
        let w = round_to_wire(&joints_to_plc(&q6)).ok_or("range")?;
        if let Ok(mut g) = sent.lock() {
            g.insert(w, Instant::now());
        }
        let _ = sock.send_to(&encode_setpoint(&w), to).await;
        sent_n += 1;
        match tokio::time::timeout(wait_for_answer, sock.recv_from(&mut buf)).await {
            Ok(Ok((n, _))) => {
                if let Some(a) = decode_actual(&buf[..n]) {
                    actual = a;
                }
            }
            _ if s.pair == Pair::LegacyLockStep => break, // the listing's read gave up
            _ => {}
        }
        // The session may already be over (watchdog): a lock-step client would notice.
        tick.tick().await;
    }
    let streamed_s = t0.elapsed().as_secs_f64();
    // The client ends; the bridge's watchdog stops the robot.
    let done = rig.wait(5.0, |x| x.group == "standby" || x.group == "error-stop").await?;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let h = rig.since(from);
    let forwarded = lat.lock().map(|l| l.len()).unwrap_or(0);
    let mut l = lat.lock().map(|g| g.clone()).unwrap_or_default();
    // Radius error over what ran, from 0.3 s in.
    let t_first = h.first().map(|x| x.t_ns).unwrap_or(0.0);
    let path_dev_mm = h
        .iter()
        .filter(|x| x.t_ns > t_first + 3e8)
        .filter_map(|x| rig.model.fk(&x.q).ok())
        .map(|p| {
            let v = p.translation.vector;
            (((v.x - CENTRE[0]).powi(2) + (v.y - CENTRE[1]).powi(2)).sqrt() - RADIUS).abs().max((v.z - CENTRE[2]).abs())
                * 1e3
        })
        .fold(0.0, f64::max);
    let joint_step_ratio = rig.step_ratio(&h);
    // The session ended before the client's last point (the bridge's watchdog stopped the
    // robot) when the client gave up, or when set-points arrived with no session to take them.
    tokio::time::sleep(Duration::from_millis(1200)).await; // the status comes once a second
    let late = status.lock().ok().and_then(|g| g.as_ref().map(|m| m.counters.get("no_session").copied().unwrap_or(0)));
    let watchdog_mid_stream = sent_n < LEGACY_POINTS || late.unwrap_or(0) > 0;
    let result = if watchdog_mid_stream { Expect::Stops } else { Expect::Completes };
    let cause = watchdog_mid_stream
        .then(|| done.latched.clone().unwrap_or_else(|| "bridge watchdog (set-points stopped)".into()));
    let mut resumed_only_on_command = None;
    if watchdog_mid_stream {
        proxy.impair(Impairment::default())?;
        let before = rig.len();
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let still = rig.since(before);
        resumed_only_on_command = Some(!still.windows(2).any(|w| (0..6).any(|k| (w[1].q[k] - w[0].q[k]).abs() > 1e-6)));
    }
    let stats = proxy.stats();
    let _ = bstop.send(true);
    Ok(Outcome {
        name: s.name.to_string(),
        pair: s.pair,
        expect: s.expect,
        lookahead_ms: s.lookahead_ms,
        result,
        cause,
        setpoint_rate_hz: forwarded as f64 / streamed_s,
        starved: (sent_n.saturating_sub(forwarded)) as u64,
        path_dev_mm,
        joint_step_ratio,
        latency_p50_ms: pct(&mut l, 0.5),
        latency_p99_ms: pct(&mut l, 0.99),
        resumed_only_on_command,
        resumed_move_completed: None,
        max_queue: stats.max_queue.load(std::sync::atomic::Ordering::Relaxed),
        impaired: stats.dropped.load(std::sync::atomic::Ordering::Relaxed),
    })
}

/// The tables of `docs/network.md`, in Markdown.
pub fn table(outcomes: &[Outcome]) -> String {
    let mut s = String::new();
    let row = |o: &Outcome| {
        let f = |v: f64| if v.is_finite() { format!("{v:.2}") } else { "—".into() };
        format!(
            "| {} | {} | {} | {} | {:.0} | {} | {} | {} | {} / {} | {} |\n",
            o.name,
            if matches!(o.pair, Pair::Kinematics | Pair::KinematicsUdp) {
                format!("{} ms", o.lookahead_ms)
            } else {
                "—".into()
            },
            match o.result {
                Expect::Completes | Expect::Either => "completes".to_string(),
                Expect::Stops => format!("stops: {}", o.cause.clone().unwrap_or_default()),
            },
            match o.resumed_only_on_command {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "—",
            },
            o.setpoint_rate_hz,
            o.starved,
            f(o.path_dev_mm),
            f(o.joint_step_ratio),
            f(o.latency_p50_ms),
            f(o.latency_p99_ms),
            o.impaired,
        )
    };
    for (pair, title, rate, lat) in [
        (
            Pair::Kinematics,
            "Controller ↔ kinematics node (zenoh over TCP): a 200 mm line at 100 mm/s through remote IK",
            "set-points/s",
            "IK round trip p50 / p99 ms",
        ),
        (
            Pair::KinematicsUdp,
            "Controller ↔ kinematics node (zenoh over UDP): the same line",
            "set-points/s",
            "IK round trip p50 / p99 ms",
        ),
        (
            Pair::LegacyLockStep,
            "Legacy client ↔ bridge (UDP), the listing's lock-step client: 150 circle points at 20 ms",
            "set-points/s",
            "datagram → set-point p50 / p99 ms",
        ),
        (
            Pair::LegacyFreeRunning,
            "Legacy client ↔ bridge (UDP), a client that waits ≤ 20 ms for each answer",
            "set-points/s",
            "datagram → set-point p50 / p99 ms",
        ),
    ] {
        s.push_str(&format!("\n### {title}\n\n"));
        s.push_str(&format!(
            "| link | look-ahead | result | still until commanded | {rate} | {} | path deviation mm | joint step / limit | {lat} | impaired |\n",
            if matches!(pair, Pair::Kinematics | Pair::KinematicsUdp) { "starved cycles" } else { "set-points lost" }
        ));
        s.push_str("|---|---|---|---|---:|---:|---:|---:|---:|---:|\n");
        for o in outcomes.iter().filter(|o| o.pair == pair) {
            s.push_str(&row(o));
        }
    }
    s
}
