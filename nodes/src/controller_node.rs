//! The controller node: the controller core (simulated RX60) in its fixed-rate thread,
//! behind zenoh.
//!
//! - `zenarm/<robot>/state`: [`StateMsg`] at `state_rate_hz`;
//! - `zenarm/<robot>/cmd/<verb>`: [`CommandRequest`] → [`CommandReply`] for `power`, `home`,
//!   `reset`, `mode`, `move_joint`, `move_linear`, `select_solver`, `stop`; `cmd/lease`: [`LeaseRequest`] → [`LeaseReply`];
//! - `zenarm/<robot>/io/safety`: [`SafetyIoMsg`] (the simulated safety I/O's state);
//! - `zenarm/<robot>/stream/joints`: [`JointSetpointMsg`] from the control holder (the
//!   controller's set-point watchdog stops the robot when they stop coming);
//! - `zenarm/<robot>/stream/pose`: [`PoseSetpointMsg`] from the control holder, solved in
//!   batches on the selected kinematics node and fed to the same joint stream;
//! - liveliness token `zenarm/<robot>/alive/controller`.
//!
//! **Single point of control** (ISO 10218-1): motion commands need the lease of the one
//! client holding control; others get "controlled by <holder>". A lease that is not
//! renewed within its time to live stops the robot in a controlled way (category 2,
//! cause `lease-expired`). `stop` is accepted from anyone.
//!
//! The control thread never waits on the network: commands reach it through a channel it
//! polls without blocking, and it hands out its state through a slot it only `try_lock`s.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;
use zenarm_controller::config::ControllerConfig;
use zenarm_controller::controller::Snapshot;
use zenarm_controller::feed::{FeedHold, FeedStep};
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::program::Reach;
use zenarm_controller::rt::{run_fixed_rate, setup_realtime};
use zenarm_controller::safety::{Enabling, Mode, SafetyInputs, StopCause};
use zenarm_controller::sim;
use zenarm_kinematics::Pose;
use zenarm_wire::codec::{Message, decode, encode, encoding_of};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::query::Query;

use crate::NodeError;

/// Longest lease time to live a client may ask for (ms).
pub const MAX_LEASE_TTL_MS: f64 = 5000.0;

mod program;
mod teleop;

/// Messages of the remote-IK pipeline to the control thread.
enum Pipe {
    /// A Cartesian motion starts (its id).
    Start(u64),
    /// One joint set-point, one control period after the previous at full feed.
    Point(u64, [f64; 6]),
    /// The motion's last point was sent: stop on it.
    End(u64),
    /// The producer gave up (no answer in time, or a pose without a solution): once the
    /// points before it are used, stop with this cause.
    Fail(u64, StopCause),
}

/// Joint set-points buffered ahead of the control loop by default: the look-ahead horizon
/// (cycles; 200 ms at 1 kHz). A slower link needs more (`Options::lookahead`, docs/network.md).
pub const LOOKAHEAD: usize = 200;

/// Poses per batch IK request, at least.
pub const BATCH: usize = 50;

/// Poses per batch IK request, at most (batches grow to cover two of the slowest recent
/// round trips).
pub const MAX_BATCH: usize = 2000;

enum Cmd {
    Power(bool),
    Home,
    Reset,
    Mode(Mode),
    MoveJoint(Vec<f64>, f64),
    Stop,
    /// A controlled stop with this cause (lease lapsed, remote IK failed).
    External(StopCause),
    /// Feed hold of the running path: pause (`0`) or resume (`1`).
    Feed(f64),
    /// Decelerate along the path, then end the motion (a controlled stop on the path).
    Abort,
}

struct Request {
    cmd: Cmd,
    reply: oneshot::Sender<Result<(), String>>,
}

#[derive(Default)]
struct Lease {
    holder: Option<(String, u64, Instant, Duration)>,
    next_id: u64,
}

/// The last snapshot, the stop log and the pipeline counters, as the control thread hands
/// them out.
type Published = Option<(Snapshot, Vec<(u64, StopCause)>, PipelineStats)>;

/// What the control thread shares.
struct Shared {
    snapshot: Mutex<Published>,
    inputs: Mutex<SafetyInputs>,
    stop: AtomicBool,
    /// The id of the last Cartesian motion the control loop ended (completed or stopped):
    /// its producer and any older one stop solving and handing over.
    ended: AtomicU64,
    /// How many times the group has halted (a stop began, or power went off). Client
    /// set-points carry the count at their arrival; the control loop drops those that
    /// arrived before the latest halt, so a stop is never followed by motion from
    /// set-points that were already on their way (or queued for IK) when it began.
    halts: AtomicU64,
    /// The round trip of the remote IK's latest batch (µs).
    ik_rtt_us: AtomicU64,
}

fn json<M: Message>() -> Encoding {
    Encoding::from(encoding_of::<M>())
}

async fn answer<M: Message>(q: &Query, m: &M) {
    let key = q.key_expr().clone();
    if let Err(e) = q.reply(key, encode(m)).encoding(json::<M>()).await {
        eprintln!("controller node: reply failed: {e}");
    }
}

/// How a controller node runs.
pub struct Options {
    /// Robot name in the key expressions.
    pub robot: String,
    /// The controller core's configuration.
    pub cfg: ControllerConfig,
    /// State publication rate (Hz, clamped to [0.1, 1000]).
    pub state_rate_hz: f64,
    /// SCHED_FIFO and locked memory for the control thread.
    pub realtime: bool,
    /// Look-ahead of the remote-IK pipeline, in control cycles ([`LOOKAHEAD`] by default):
    /// it must cover the link's worst round trip to the kinematics node.
    pub lookahead: usize,
    /// A second, read-only session on which the state (and the liveliness token) is
    /// published as well, and nothing is accepted: the public endpoint beside an
    /// authenticated one (`config/secure/`, docs/deploy.md).
    pub mirror: Option<Session>,
}

/// Runs the controller node until `shutdown` resolves; `realtime` asks for SCHED_FIFO and
/// locked memory for the control thread. The simulated safety I/O starts
/// all clear with the enabling device held (a simulated pendant); publish on
/// `io/safety` to change it.
pub async fn run(
    session: Session,
    robot: &str,
    cfg: ControllerConfig,
    state_rate_hz: f64,
    realtime: bool,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    let opts = Options { robot: robot.to_string(), cfg, state_rate_hz, realtime, lookahead: LOOKAHEAD, mirror: None };
    run_with(session, opts, shutdown).await
}

/// [`run`] with every option (a read-only mirror session).
pub async fn run_with(
    session: Session,
    opts: Options,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    let Options { robot, cfg, state_rate_hz, realtime, lookahead, mirror } = opts;
    if !(1..=60_000).contains(&lookahead) {
        return Err(NodeError::Model(format!("lookahead must be 1..=60000 cycles, got {lookahead}")));
    }
    let robot = robot.as_str();
    if !keys::valid_name(robot) {
        return Err(NodeError::Name(robot.into()));
    }
    cfg.validate().map_err(|e| NodeError::Model(e.to_string()))?;
    let shared = Arc::new(Shared {
        snapshot: Mutex::new(None),
        inputs: Mutex::new(SafetyInputs::all_clear()),
        stop: AtomicBool::new(false),
        ended: AtomicU64::new(0),
        halts: AtomicU64::new(0),
        ik_rtt_us: AtomicU64::new(0),
    });
    let (tx, rx) = mpsc::channel::<Request>();
    let (pipe_tx, pipe_rx) = mpsc::sync_channel::<Pipe>(lookahead);
    // Client joint set-points: bounded; the control thread takes the newest each cycle.
    // Each carries the halt count at its arrival (see `Shared::halts`).
    let (stream_tx, stream_rx) = mpsc::sync_channel::<(u64, [f64; 6])>(64);
    let period = cfg.period_ns;
    let accel = cfg.acceleration_deg_s2.map(f64::to_radians);
    let plan_cfg = cfg.clone();
    let t1_tcp_mm_s = cfg.t1_tcp_speed_mm_s;
    let cfg_stream_timeout_ms = cfg.stream_timeout_ms;
    let sh = shared.clone();
    let control = std::thread::Builder::new()
        .name("zenarm-control".into())
        .spawn(move || -> Result<(), String> {
            // Real-time scheduling for a production loop; tests run several nodes side by side
            // and leave it off so that no FIFO thread can starve the network tasks.
            let spin = if realtime {
                eprintln!("controller: {}", setup_realtime(80).describe());
                300_000
            } else {
                50_000
            };
            let mut c = sim::rx60(cfg, sim::START_JOINTS).map_err(|e| e.to_string())?;
            let mut inputs = SafetyInputs::all_clear();
            let mut t0 = None;
            let mut n = 0u64;
            let mut active: Option<u64> = None;
            let mut stats = PipelineStats::default();
            let mut halts = 0u64;
            let mut halted = true;
            let mut feed = FeedHold::new(period as f64 * 1e-9, accel);
            let mut aborting = false;
            let mut settle: Option<u64> = None;
            run_fixed_rate(period, u64::MAX, spin, &sh.stop, |deadline| {
                let t = deadline - *t0.get_or_insert(deadline) + period;
                if let Ok(i) = sh.inputs.try_lock() {
                    inputs = *i;
                }
                c.set_safety_inputs(inputs, t);
                for _ in 0..8 {
                    let Ok(r) = rx.try_recv() else { break };
                    let res = match r.cmd {
                        Cmd::Power(on) => c.power(on, t).map_err(|e| e.to_string()),
                        Cmd::Home => c.home(t).map_err(|e| e.to_string()),
                        Cmd::Reset => c.reset(t).map_err(|e| e.to_string()),
                        Cmd::Mode(m) => c.set_mode(m, t).map_err(|e| e.to_string()),
                        Cmd::MoveJoint(q, f) => c.move_joints(&q, f, t).map_err(|e| e.to_string()),
                        Cmd::Stop => c.stop(t).map_err(|e| e.to_string()),
                        Cmd::External(cause) => {
                            c.external_stop(cause, t);
                            Ok(())
                        }
                        Cmd::Feed(rate) if active.is_some() => {
                            feed.set_target(rate);
                            Ok(())
                        }
                        Cmd::Abort if active.is_some() => {
                            feed.set_target(0.0);
                            aborting = true;
                            Ok(())
                        }
                        Cmd::Feed(_) | Cmd::Abort => {
                            Err("no path is running (pause, resume and abort act on move_linear and programs)"
                                .to_string())
                        }
                    };
                    // A halt is counted before the command is answered: a set-point handled
                    // after the answer carries the new count.
                    note_halt(c.group_state(), &mut halted, &mut halts, &sh.halts);
                    let _ = r.reply.send(res);
                }
                use zenarm_controller::group::GroupState as G;
                note_halt(c.group_state(), &mut halted, &mut halts, &sh.halts);
                // The remote-IK pipeline: its set-points through the feed hold while its motion is active.
                if matches!(c.group_state(), G::Stopping | G::ErrorStop | G::Disabled) {
                    if let Some(id) = active.take() {
                        sh.ended.fetch_max(id, Ordering::Relaxed);
                    }
                }
                // The client's joint stream: the newest set-point of this cycle, if any.
                let mut newest = None;
                while let Ok((h, q)) = stream_rx.try_recv() {
                    if h == halts {
                        newest = Some(q);
                    }
                }
                if let Some(q) = newest {
                    let _ = c.stream_setpoint(&q, None, SetpointSource::Client, t);
                }
                if active.is_none() {
                    // Between motions: the next one's start (older ids' leftovers are dropped).
                    while let Ok(m) = pipe_rx.try_recv() {
                        let Pipe::Start(id) = m else { continue };
                        if c.group_state() == G::Standby {
                            active = Some(id);
                            feed.reset();
                            aborting = false;
                            settle = None;
                            stats.motions += 1;
                            stats.motion_id = id;
                            stats.motion_points = 0;
                        } else {
                            sh.ended.fetch_max(id, Ordering::Relaxed); // not started: its producer stops
                        }
                        break;
                    }
                }
                if let Some(id) = active {
                    let mut fail = None;
                    let before = feed.passed();
                    let step = feed.step(|| {
                        loop {
                            match pipe_rx.try_recv() {
                                Ok(Pipe::Point(p, q)) if p == id => return Ok(q),
                                Ok(Pipe::End(p)) if p == id => return Err(true),
                                Ok(Pipe::Fail(p, cause)) if p == id => {
                                    fail = Some(cause);
                                    return Err(false);
                                }
                                Ok(_) => continue, // a stale message of an ended motion
                                Err(_) => return Err(false),
                            }
                        }
                    });
                    stats.points += feed.passed() - before;
                    stats.motion_points = feed.passed();
                    stats.held = feed.held();
                    let mut end = false;
                    if let Some(cause) = fail {
                        // The producer gave up: the points before it were used.
                        c.external_stop(cause, t);
                        end = true;
                    } else {
                        match step {
                            FeedStep::Setpoint(q, ff) => {
                                if c.stream_setpoint(&q, Some(&ff), SetpointSource::IkPipeline, t).is_err() {
                                    end = true;
                                }
                            }
                            // No set-point: the core's IK-pipeline watchdog stops the robot in time.
                            FeedStep::Starved => {
                                if feed.passed() > 0 {
                                    stats.starved_cycles += 1;
                                }
                            }
                            FeedStep::Done => {
                                // In position: hold the last point until the joints have
                                // settled on it (or 300 ms), then end on it (no latch).
                                let q = feed.last().unwrap_or_else(|| c.joints());
                                let until = *settle.get_or_insert(t + 300_000_000);
                                let here = c.joints();
                                let off = q.iter().zip(&here).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                                if off < 2e-5 || t >= until {
                                    let _ = c.stop(t);
                                    end = true;
                                } else if c.stream_setpoint(&q, Some(&[0.0; 6]), SetpointSource::IkPipeline, t).is_err()
                                {
                                    end = true;
                                }
                            }
                        }
                    }
                    if aborting && feed.held() {
                        let _ = c.stop(t); // at rest on the path
                        end = true;
                    }
                    if end {
                        active = None;
                        aborting = false;
                        settle = None;
                        stats.held = false;
                        sh.ended.fetch_max(id, Ordering::Relaxed);
                    }
                }
                c.step(t);
                note_halt(c.group_state(), &mut halted, &mut halts, &sh.halts);
                n += 1;
                if n % 10 == 0 {
                    if let Ok(mut g) = sh.snapshot.try_lock() {
                        // Written in place: after the first time, no allocation in this thread
                        // (the stop log is bounded to STOP_LOG_LEN entries).
                        match g.as_mut() {
                            Some((s, log, p)) => {
                                *s = c.snapshot();
                                log.clear();
                                log.extend(c.stop_log().copied());
                                *p = stats;
                            }
                            None => {
                                let mut log = Vec::with_capacity(zenarm_controller::controller::STOP_LOG_LEN);
                                log.extend(c.stop_log().copied());
                                *g = Some((c.snapshot(), log, stats));
                            }
                        }
                    }
                }
            });
            Ok(())
        })
        .map_err(|e| NodeError::Zenoh(format!("control thread: {e}")))?;

    let cmd_q = session.declare_queryable(format!("{}/{robot}/cmd/*", keys::ROOT)).await?;
    let io_sub = session.declare_subscriber(format!("{}/{robot}/io/safety", keys::ROOT)).await?;
    let joint_sub = session.declare_subscriber(format!("{}/{robot}/stream/joints", keys::ROOT)).await?;
    let pose_sub = session.declare_subscriber(format!("{}/{robot}/stream/pose", keys::ROOT)).await?;
    let mut last_seq: (u64, u64) = (0, 0); // (lease, seq) of the last accepted set-point
    let mut last_pose_seq: (u64, u64) = (0, 0);
    let state_key = keys::state(robot);
    let events_key = keys::events(robot);
    let _token = session.liveliness().declare_token(keys::alive(robot, "controller")).await?;
    let _mirror_token = match &mirror {
        Some(m) => Some(m.liveliness().declare_token(keys::alive(robot, "controller")).await?),
        None => None,
    };
    let lease = Arc::new(Mutex::new(Lease::default()));
    let solver = Arc::new(Mutex::new("analytic".to_string()));
    // The Cartesian client stream: poses → batch IK on the selected node → joint stream.
    let (pose_tx, pose_rx) = tokio::sync::mpsc::channel::<(u64, Pose)>(256);
    let pose_task = tokio::spawn(pose_stream(
        session.clone(),
        robot.to_string(),
        shared.clone(),
        solver.clone(),
        pose_rx,
        stream_tx.clone(),
        tx.clone(),
        Duration::from_secs_f64(cfg_stream_timeout_ms * 0.8e-3),
    ));
    let model = zenarm_kinematics::model::presets::rx60();
    let mut pipeline_id = 0u64;
    let programs = Arc::new(program::ProgramCtx {
        session: session.clone(),
        robot: robot.to_string(),
        model: model.clone(),
        shared: shared.clone(),
        solver: solver.clone(),
        pipe: pipe_tx.clone(),
        lookahead,
        cfg: plan_cfg,
        running: Arc::new(Mutex::new(None)),
        planning: Arc::new(AtomicBool::new(false)),
    });
    let program_task = tokio::spawn(program::publish(programs.clone(), state_rate_hz));
    // Jogging: twists from the control holder, integrated into the Cartesian stream.
    let twist_sub = session.declare_subscriber(keys::teleop_twist(robot)).await?;
    let twist = Arc::new(Mutex::new(None::<teleop::Twist>));
    let mut last_twist_seq: (u64, u64) = (0, 0);
    let jog_solver = zenarm_kinematics::ik::analytic::AnalyticSolver::new(model.clone())
        .map_err(|e| NodeError::Zenoh(format!("jog solver: {e}")))?;
    let teleop_task = tokio::spawn(teleop::run(
        shared.clone(),
        Box::new(jog_solver),
        twist.clone(),
        pose_tx.clone(),
        tx.clone(),
        t1_tcp_mm_s,
    ));
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / state_rate_hz.clamp(0.1, 1000.0)));
    tokio::pin!(shutdown);
    let send = |cmd: Cmd| {
        let (rtx, rrx) = oneshot::channel();
        let ok = tx.send(Request { cmd, reply: rtx }).is_ok();
        async move {
            if !ok {
                return Err("the control thread has stopped".to_string());
            }
            match tokio::time::timeout(Duration::from_secs(1), rrx).await {
                Ok(Ok(r)) => r,
                _ => Err("the control thread did not answer".to_string()),
            }
        }
    };
    loop {
        // In order: the safety inputs and the client streams before commands, so that the
        // set-points a client sent before a command (a stop) are taken before it — zenoh
        // delivers one session's samples and queries in the order they were sent, and an
        // unbiased select could take the stop first and a set-point sent before it after it.
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            _ = tick.tick() => {
                // Lease supervision, then the state publication.
                let expired = {
                    let mut l = lease.lock().map_err(|_| NodeError::Zenoh("lease lock".into()))?;
                    match &l.holder {
                        Some((_, _, last, ttl)) if last.elapsed() > *ttl => { l.holder = None; true }
                        _ => false,
                    }
                };
                if expired {
                    let _ = send(Cmd::External(StopCause::LeaseExpired)).await;
                }
                let snap = shared.snapshot.lock().ok().and_then(|g| g.clone());
                if let Some((s, stops, pipeline)) = snap {
                    let holder = lease.lock().ok().and_then(|l| l.holder.as_ref().map(|h| h.0.clone()));
                    let m = StateMsg {
                        v: VERSION,
                        holder,
                        state: serde_json::to_value(&s).unwrap_or(serde_json::Value::Null),
                        stops: stops.iter().map(|(t, c)| (*t, serde_json::to_value(c).unwrap_or(serde_json::Value::Null))).collect(),
                        pipeline: Some(PipelineStats { ik_rtt_us: shared.ik_rtt_us.load(Ordering::Relaxed), ..pipeline }),
                    };
                    let bytes = encode(&m);
                    if let Some(mirror) = &mirror {
                        let _ = mirror.put(&state_key, bytes.clone()).encoding(json::<StateMsg>()).await;
                    }
                    let _ = session.put(&state_key, bytes).encoding(json::<StateMsg>()).await;
                }
            }
            s = io_sub.recv_async() => {
                let Ok(s) = s else { break };
                if let Ok(m) = decode::<SafetyIoMsg>(&s.payload().to_bytes()) {
                    let enabling = match m.enabling.as_str() { "enabled" => Enabling::Enabled, "panic" => Enabling::Panic, _ => Enabling::Released };
                    if let Ok(mut i) = shared.inputs.lock() {
                        *i = SafetyInputs { estop_pressed: m.estop_pressed, enabling, light_curtain_clear: m.light_curtain_clear, door_closed: m.door_closed };
                    }
                }
            }
            s = joint_sub.recv_async() => {
                let Ok(s) = s else { break };
                let Ok(m) = decode::<JointSetpointMsg>(&s.payload().to_bytes()) else { continue };
                let holder = lease.lock().ok().and_then(|l| l.holder.as_ref().map(|h| h.1));
                // Only the control holder's set-points, in order, of the right length.
                let newer = m.lease != last_seq.0 || m.seq > last_seq.1;
                if holder == Some(m.lease) && newer && m.joints.len() == 6 {
                    last_seq = (m.lease, m.seq);
                    let mut q = [0.0; 6];
                    q.copy_from_slice(&m.joints);
                    let _ = stream_tx.try_send((shared.halts.load(Ordering::Acquire), q));
                }
            }
            s = twist_sub.recv_async() => {
                let Ok(s) = s else { break };
                let Ok(m) = decode::<TwistMsg>(&s.payload().to_bytes()) else { continue };
                let holder = lease.lock().ok().and_then(|l| l.holder.as_ref().map(|h| h.1));
                let newer = m.lease != last_twist_seq.0 || m.seq > last_twist_seq.1;
                let finite = m.linear_m_s.iter().chain(&m.angular_rad_s).all(|v| v.is_finite());
                if holder == Some(m.lease) && newer && finite {
                    last_twist_seq = (m.lease, m.seq);
                    if let Ok(mut g) = twist.lock() {
                        *g = Some(teleop::Twist {
                            linear: nalgebra::Vector3::from(m.linear_m_s),
                            angular: nalgebra::Vector3::from(m.angular_rad_s),
                            at: Instant::now(),
                        });
                    }
                }
            }
            s = pose_sub.recv_async() => {
                let Ok(s) = s else { break };
                let Ok(m) = decode::<PoseSetpointMsg>(&s.payload().to_bytes()) else { continue };
                let holder = lease.lock().ok().and_then(|l| l.holder.as_ref().map(|h| h.1));
                let newer = m.lease != last_pose_seq.0 || m.seq > last_pose_seq.1;
                if holder == Some(m.lease) && newer {
                    if let Ok(p) = m.pose.to_pose() {
                        last_pose_seq = (m.lease, m.seq);
                        let _ = pose_tx.try_send((shared.halts.load(Ordering::Acquire), p));
                    }
                }
            }
            q = cmd_q.recv_async() => {
                let Ok(q) = q else { break };
                let verb = q.key_expr().as_str().rsplit('/').next().unwrap_or("").to_string();
                let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                if verb == "lease" {
                    let reply = handle_lease(&lease, &bytes);
                    match reply {
                        Ok(r) => answer(&q, &r).await,
                        Err(e) => answer(&q, &e).await,
                    }
                    continue;
                }
                if verb == "program" {
                    let req = match program::request(&bytes) {
                        Ok(r) => r,
                        Err(e) => { program::reply(&q, &ProgramReply::err("malformed", e)).await; continue; }
                    };
                    if !req.check_only {
                        if let Some((code, why)) = lease_refusal(&lease, req.lease)? {
                            program::reply(&q, &ProgramReply::err(code, why)).await;
                            continue;
                        }
                    }
                    pipeline_id += 1;
                    tokio::spawn(program::handle(programs.clone(), q, req, pipeline_id));
                    continue;
                }
                let req: CommandRequest = match decode(&bytes) {
                    Ok(r) => r,
                    Err(e) => { answer_cmd(&session, &events_key, &verb, &q, &CommandReply::err("malformed", e.to_string())).await; continue; }
                };
                // Everything but `stop` needs the lease.
                if verb != "stop" {
                    if let Some((code, why)) = lease_refusal(&lease, req.lease)? {
                        answer_cmd(&session, &events_key, &verb, &q, &CommandReply::err(code, why)).await;
                        continue;
                    }
                }
                if verb == "select_solver" {
                    let reply = match &req.solver {
                        Some(s) if keys::valid_name(s) => {
                            let moving = shared.snapshot.lock().ok().and_then(|g| g.as_ref().map(|(s, _, _)| s.group)) == Some(zenarm_controller::group::GroupState::Moving);
                            if moving {
                                CommandReply::err("refused", "switch solvers between motions, not during one")
                            } else {
                                if let Ok(mut g) = solver.lock() { *g = s.clone(); }
                                CommandReply::ok()
                            }
                        }
                        _ => CommandReply::err("malformed", "`select_solver` needs `solver`"),
                    };
                    answer_cmd(&session, &events_key, &verb, &q, &reply).await;
                    continue;
                }
                if verb == "move_linear" {
                    if programs.planning.load(Ordering::Acquire) {
                        answer_cmd(&session, &events_key, &verb, &q, &CommandReply::err("refused", "a program is being planned")).await;
                        continue;
                    }
                    pipeline_id += 1;
                    let reply = start_linear(&session, robot, &model, &shared, &solver, &pipe_tx, pipeline_id, lookahead, &req).await;
                    answer_cmd(&session, &events_key, &verb, &q, &reply).await;
                    continue;
                }
                let cmd = match (verb.as_str(), &req) {
                    ("power", CommandRequest { on: Some(on), .. }) => Cmd::Power(*on),
                    ("home", _) => Cmd::Home,
                    ("reset", _) => Cmd::Reset,
                    ("stop", _) => Cmd::Stop,
                    ("pause", _) => Cmd::Feed(0.0),
                    ("resume", _) => Cmd::Feed(1.0),
                    ("abort", _) => Cmd::Abort,
                    ("mode", CommandRequest { mode: Some(m), .. }) if m == "t1" => Cmd::Mode(Mode::T1),
                    ("mode", CommandRequest { mode: Some(m), .. }) if m == "auto" => Cmd::Mode(Mode::Auto),
                    ("move_joint", CommandRequest { target: Some(t), speed_fraction, .. }) => Cmd::MoveJoint(t.clone(), speed_fraction.unwrap_or(0.5)),
                    ("power" | "mode" | "move_joint", _) => { answer_cmd(&session, &events_key, &verb, &q, &CommandReply::err("malformed", format!("`{verb}` needs its arguments (see docs/protocol.md)"))).await; continue; }
                    _ => { answer_cmd(&session, &events_key, &verb, &q, &CommandReply::err("unknown-verb", format!("no command `{verb}`"))).await; continue; }
                };
                let abort = matches!(cmd, Cmd::Abort);
                match send(cmd).await {
                    Ok(()) => {
                        if abort {
                            program::note_abort(&programs);
                        }
                        answer_cmd(&session, &events_key, &verb, &q, &CommandReply::ok()).await
                    }
                    Err(e) => answer_cmd(&session, &events_key, &verb, &q, &CommandReply::err("refused", e)).await,
                }
            }
        }
    }
    pose_task.abort();
    program_task.abort();
    teleop_task.abort();
    shared.stop.store(true, Ordering::Relaxed);
    let _ = tokio::task::spawn_blocking(move || control.join()).await;
    Ok(())
}

/// Why a request with lease id `given` may not command the robot (code, words), if it may not.
fn lease_refusal(lease: &Mutex<Lease>, given: Option<u64>) -> Result<Option<(&'static str, String)>, NodeError> {
    let l = lease.lock().map_err(|_| NodeError::Zenoh("lease lock".into()))?;
    Ok(match (&l.holder, given) {
        (Some((_, id, _, _)), Some(x)) if *id == x => None,
        (Some((who, _, _, _)), _) => Some(("not-holder", format!("controlled by {who}"))),
        (None, _) => Some(("no-lease", "acquire control first (cmd/lease)".to_string())),
    })
}

fn handle_lease(lease: &Mutex<Lease>, bytes: &[u8]) -> Result<LeaseReply, CommandReply> {
    let r: LeaseRequest = decode(bytes).map_err(|e| CommandReply::err("malformed", e.to_string()))?;
    let ttl_ms = r.ttl_ms.unwrap_or(500.0);
    if !(ttl_ms.is_finite() && ttl_ms > 0.0 && ttl_ms <= MAX_LEASE_TTL_MS) {
        return Err(CommandReply::err("malformed", format!("ttl_ms must be in (0, {MAX_LEASE_TTL_MS}]")));
    }
    let ttl = Duration::from_secs_f64(ttl_ms * 1e-3);
    let mut l = lease.lock().map_err(|_| CommandReply::err("internal", "lease lock"))?;
    match r.action {
        LeaseAction::Acquire => match &l.holder {
            Some((who, _, _, _)) if *who != r.client => {
                Err(CommandReply::err("not-holder", format!("controlled by {who}")))
            }
            _ => {
                l.next_id += 1;
                let id = l.next_id;
                l.holder = Some((r.client.clone(), id, Instant::now(), ttl));
                Ok(LeaseReply { v: VERSION, lease: id, holder: r.client, ttl_ms })
            }
        },
        LeaseAction::Heartbeat => match &mut l.holder {
            Some((who, id, last, t)) if Some(*id) == r.lease => {
                *last = Instant::now();
                *t = ttl;
                Ok(LeaseReply { v: VERSION, lease: *id, holder: who.clone(), ttl_ms })
            }
            Some((who, _, _, _)) => Err(CommandReply::err("not-holder", format!("controlled by {who}"))),
            None => Err(CommandReply::err("no-lease", "the lease expired; acquire again")),
        },
        LeaseAction::Release => match &l.holder {
            Some((who, id, _, _)) if Some(*id) == r.lease => {
                let reply = LeaseReply { v: VERSION, lease: *id, holder: who.clone(), ttl_ms: 0.0 };
                l.holder = None;
                Ok(reply)
            }
            _ => Err(CommandReply::err("not-holder", "not your lease")),
        },
    }
}

/// Plans a straight line from the current flange pose to `req.pose` at `req.speed_mm_s`
/// (trapezoidal, 1 m/s², orientation by slerp), samples it once per control period, and
/// streams it through the selected kinematics node in batches ahead of the control loop
/// (at most [`LOOKAHEAD`] set-points buffered). If the node stops answering, the buffer
/// runs dry and the controller's IK-pipeline watchdog makes a controlled stop on the path.
#[allow(clippy::too_many_arguments)]
async fn start_linear(
    session: &Session,
    robot: &str,
    model: &zenarm_kinematics::RobotModel,
    shared: &Arc<Shared>,
    solver: &Arc<Mutex<String>>,
    pipe: &mpsc::SyncSender<Pipe>,
    id: u64,
    lookahead: usize,
    req: &CommandRequest,
) -> CommandReply {
    use zenarm_controller::group::GroupState;
    let (Some(target), Some(speed)) = (req.pose, req.speed_mm_s) else {
        return CommandReply::err("malformed", "`move_linear` needs `pose` and `speed_mm_s`");
    };
    let target = match target.to_pose() {
        Ok(t) => t,
        Err(e) => return CommandReply::err("malformed", e.to_string()),
    };
    if !(speed.is_finite() && speed > 0.0 && speed <= 2000.0) {
        return CommandReply::err("malformed", "speed_mm_s must be in (0, 2000]");
    }
    let Some((snap, _, _)) = shared.snapshot.lock().ok().and_then(|g| g.clone()) else {
        return CommandReply::err("refused", "the controller has not started yet");
    };
    if !snap.homed || snap.group != GroupState::Standby {
        return CommandReply::err(
            "refused",
            format!("`move linear` needs a homed robot in standby (it is {:?})", snap.group),
        );
    }
    let Ok(start) = model.fk(&snap.joints) else { return CommandReply::err("refused", "current joints") };
    let solver_name = solver.lock().map(|s| s.clone()).unwrap_or_else(|_| "analytic".into());
    // Trapezoidal path parameter s ∈ [0, 1] over the line's length.
    let dp = target.translation.vector - start.translation.vector;
    let len = dp.norm();
    let (v, a) = (speed * 1e-3, 1.0);
    let (ta, tc) = if v * v / a >= len { ((len / a).sqrt(), 0.0) } else { (v / a, (len - v * v / a) / v) };
    let vp = if tc == 0.0 { a * ta } else { v };
    let total = 2.0 * ta + tc;
    let dt = 1e-3;
    let steps = ((total / dt).ceil() as usize).max(1);
    let q0 = zenarm_kinematics::transform::to_isometry(&start).rotation;
    let q1 = zenarm_kinematics::transform::to_isometry(&target).rotation;
    let at = move |i: usize| {
        let t = (i as f64 * dt).min(total);
        let d = if t < ta {
            0.5 * a * t * t
        } else if t < ta + tc {
            0.5 * vp * ta + vp * (t - ta)
        } else {
            let r = total - t;
            len - 0.5 * a * r * r
        };
        let s = if len > 0.0 { (d / len).clamp(0.0, 1.0) } else { 1.0 };
        let rot = q0.slerp(&q1, s);
        let iso = nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(start.translation.vector + dp * s), rot);
        PoseMsg::from_pose(&zenarm_kinematics::transform::from_isometry(&iso))
    };
    let key = keys::kin(robot, &solver_name, keys::KinService::IkBatch);
    // The whole path must be reachable before anything moves: ask for its end first.
    let end_req = IkBatchRequest {
        v: VERSION,
        poses: vec![at(steps)],
        seed: snap.joints.to_vec(),
        chain: true,
        options: IkOptionsMsg::default(),
    };
    // A request may take as long as the look-ahead covers (at least 200 ms).
    let timeout = Duration::from_secs_f64((lookahead as f64 * 1e-3).max(0.2));
    let asked = Instant::now();
    let reply = batch_within(session, &key, &end_req, timeout).await;
    let rtt0 = asked.elapsed();
    let Some(reply) = reply else {
        return CommandReply::err("refused", format!("no kinematics node `{solver_name}` answered"));
    };
    let reach = reply.results.first().map_or(Reach::Failed, |i| program::reach_of(&i.status, i.joints.as_deref()));
    if !matches!(reach, Reach::Solved(_)) {
        let p = target.translation.vector * 1e3;
        let hint = if reach == Reach::ConfigurationChange {
            ": a straight line cannot get there (use move_joint)"
        } else {
            ""
        };
        return CommandReply::err(
            "refused",
            format!("the target ({:.1}, {:.1}, {:.1}) mm {}{hint}", p.x, p.y, p.z, reach.why()),
        );
    }
    let targets: Vec<PathPoint> = (1..=steps).map(|i| PathPoint::Pose(at(i))).collect();
    if !start_path(session, &key, shared, pipe, id, lookahead, Arc::new(targets), snap.joints, rtt0).await {
        return CommandReply::err("refused", "the control thread has stopped");
    }
    CommandReply::ok()
}

/// One set-point of a path for the pipeline: a flange pose to solve, or joints as they are.
#[derive(Debug, Clone)]
enum PathPoint {
    /// Solved by the kinematics node (chained, keep configuration).
    Pose(PoseMsg),
    /// Passed through (joint moves, dwells).
    Joints([f64; 6]),
}

/// Starts a path in the control loop and its producer: runs of poses go to the kinematics
/// node at `key` in chained batches, one request in flight while the previous batch is
/// handed over; runs of joints are handed over as they are (and the first batch of the run
/// of poses after them is asked for meanwhile, seeded by their last joints). `false` when
/// the control thread has gone.
#[allow(clippy::too_many_arguments)]
async fn start_path(
    session: &Session,
    key: &str,
    shared: &Arc<Shared>,
    pipe: &mpsc::SyncSender<Pipe>,
    id: u64,
    lookahead: usize,
    targets: Arc<Vec<PathPoint>>,
    seed0: [f64; 6],
    rtt0: Duration,
) -> bool {
    if !hand_over(pipe, Pipe::Start(id)).await {
        return false;
    }
    let (session, pipe, shared, key) = (session.clone(), pipe.clone(), shared.clone(), key.to_string());
    let dt = 1e-3;
    // A request may take as long as the look-ahead covers (at least 200 ms).
    let timeout = Duration::from_secs_f64((lookahead as f64 * 1e-3).max(0.2));
    tokio::spawn(async move {
        let len = targets.len();
        // The end of the run of the same kind that starts at `from`.
        let run_end = |from: usize| {
            let pose = matches!(targets.get(from), Some(PathPoint::Pose(_)));
            (from..len).find(|&i| matches!(targets[i], PathPoint::Pose(_)) != pose).unwrap_or(len)
        };
        let request = |from: usize, n: usize, seed: [f64; 6]| {
            let end = (from + n).min(run_end(from));
            let poses = targets[from..end]
                .iter()
                .filter_map(|p| match p {
                    PathPoint::Pose(m) => Some(*m),
                    PathPoint::Joints(_) => None,
                })
                .collect();
            let req = IkBatchRequest {
                v: VERSION,
                poses,
                seed: seed.to_vec(),
                chain: true,
                options: IkOptionsMsg { keep_configuration: true, ..Default::default() },
            };
            let (session, key) = (session.clone(), key.clone());
            let sent = Instant::now();
            tokio::spawn(async move { (batch_within(&session, &key, &req, timeout).await, sent.elapsed()) })
        };
        let debug = std::env::var_os("ZENARM_DEBUG_PIPELINE").is_some(); // once per motion
        // A batch covers half the look-ahead, or two of the slowest recent round trips if
        // that is more, so that the loop does not run dry while the next one is on its
        // way; the look-ahead is the user's statement of the link's worst round trip
        // (docs/network.md). The slowest of the last eight round trips sizes the next batch
        // (a jittery link's next answer may well be slower than its last).
        let size = |slowest: Duration| {
            ((slowest.as_secs_f64() / dt * 2.0).ceil() as usize).max(lookahead / 2).clamp(BATCH, MAX_BATCH)
        };
        let mut rtts = [rtt0; 8];
        let mut k = 0usize;
        let mut last = seed0;
        let mut inflight = None;
        let mut from = 0usize;
        let fail = |cause| {
            let pipe = pipe.clone();
            async move {
                let _ = hand_over(&pipe, Pipe::Fail(id, cause)).await;
            }
        };
        while from < len {
            if shared.ended.load(Ordering::Relaxed) >= id {
                return; // the motion ended (stopped): nothing more to solve for it
            }
            let end = run_end(from);
            if let PathPoint::Joints(_) = targets[from] {
                if let (Some(PathPoint::Joints(q)), true) = (targets.get(end - 1), end < len) {
                    inflight = Some((end, request(end, size(rtt0), *q)));
                }
                for p in &targets[from..end] {
                    if let PathPoint::Joints(q) = p {
                        if shared.ended.load(Ordering::Relaxed) >= id || !hand_over(&pipe, Pipe::Point(id, *q)).await {
                            return;
                        }
                        last = *q;
                    }
                }
                from = end;
                continue;
            }
            let (at, handle) = match inflight.take() {
                Some((at, h)) if at == from => (at, h),
                _ => {
                    let slowest = rtts.iter().max().copied().unwrap_or(rtt0);
                    (from, request(from, size(slowest), last))
                }
            };
            let Ok((Some(r), rtt)) = handle.await else {
                fail(StopCause::IkPipelineWatchdog).await;
                return;
            };
            if shared.ended.load(Ordering::Relaxed) >= id {
                return;
            }
            rtts[k % rtts.len()] = rtt;
            k += 1;
            shared.ik_rtt_us.store(rtt.as_micros() as u64, Ordering::Relaxed);
            let slowest = rtts.iter().max().copied().unwrap_or(rtt);
            if debug {
                eprintln!("pipeline: batch at {at}: {} poses in {:.1} ms", r.results.len(), rtt.as_secs_f64() * 1e3);
            }
            if r.results.is_empty() {
                fail(StopCause::IkPipelineWatchdog).await;
                return;
            }
            let next = at + r.results.len();
            let tail = r.results.last().and_then(|i| i.joints.as_ref()).filter(|j| j.len() == 6);
            if next < len && matches!(targets[next], PathPoint::Pose(_)) {
                let Some(j) = tail else {
                    fail(StopCause::Unreachable).await;
                    return;
                };
                let mut seed = [0.0; 6];
                seed.copy_from_slice(j);
                inflight = Some((next, request(next, size(slowest), seed)));
            }
            for item in &r.results {
                let (IkStatusMsg::Exact, Some(j)) = (&item.status, &item.joints) else {
                    fail(StopCause::Unreachable).await;
                    return;
                };
                if j.len() != 6 {
                    fail(StopCause::Unreachable).await;
                    return;
                }
                let mut q = [0.0; 6];
                q.copy_from_slice(j);
                if shared.ended.load(Ordering::Relaxed) >= id || !hand_over(&pipe, Pipe::Point(id, q)).await {
                    return;
                }
                last = q;
            }
            from = next;
        }
        let _ = hand_over(&pipe, Pipe::End(id)).await;
    });
    true
}

/// Answers a command and publishes it as an event (`events`): what was asked, and the answer.
async fn answer_cmd(session: &Session, events_key: &str, verb: &str, q: &Query, r: &CommandReply) {
    answer(q, r).await;
    let ev =
        EventMsg { v: VERSION, verb: verb.to_string(), ok: r.ok, code: r.code.clone(), message: r.message.clone() };
    let _ = session.put(events_key, encode(&ev)).encoding(json::<EventMsg>()).await;
}

/// Counts a halt when the group has just entered a stop, error stop or power-off.
fn note_halt(g: zenarm_controller::group::GroupState, halted: &mut bool, halts: &mut u64, shared: &AtomicU64) {
    use zenarm_controller::group::GroupState as G;
    let now = matches!(g, G::Stopping | G::ErrorStop | G::Disabled);
    if now && !*halted {
        *halts += 1;
        shared.store(*halts, Ordering::Release);
    }
    *halted = now;
}

/// Puts one message into the look-ahead buffer: at once while it has room (a solved batch
/// goes in as one burst, so the loop never sees a gap between its points), polling every
/// 0.5 ms while it is full. `false` when the control thread has gone.
async fn hand_over(pipe: &mpsc::SyncSender<Pipe>, mut m: Pipe) -> bool {
    loop {
        match pipe.try_send(m) {
            Ok(()) => return true,
            Err(mpsc::TrySendError::Full(back)) => {
                m = back;
                tokio::time::sleep(Duration::from_micros(500)).await;
            }
            Err(mpsc::TrySendError::Disconnected(_)) => return false,
        }
    }
}

async fn batch_within(session: &Session, key: &str, req: &IkBatchRequest, timeout: Duration) -> Option<IkBatchReply> {
    let replies = session.get(key).payload(encode(req)).timeout(timeout).await.ok()?;
    let r = tokio::time::timeout(timeout, replies.recv_async()).await.ok()?.ok()?;
    decode(&r.result().ok()?.payload().to_bytes()).ok()
}

/// The Cartesian client stream (`stream/pose`): the poses that arrived since the last
/// request go to the selected kinematics node as one chained batch (seeded by the last
/// solution, keeping the configuration), and each solution joins the joint set-point
/// stream. No answer within `timeout` (80 % of the set-point watchdog) stops the robot
/// with cause `ik-pipeline-watchdog`; a pose without a solution with cause `unreachable`.
/// While the robot moves, the wait ends `timeout` after the last set-point delivered (the
/// control loop's watchdog runs from that one, so the pipeline names the IK's silence
/// before the loop would call it a silent stream), but never sooner than 3/8 of `timeout`
/// after the request (a client that is itself late is the stream's fault, not the IK's).
#[allow(clippy::too_many_arguments)]
async fn pose_stream(
    session: Session,
    robot: String,
    shared: Arc<Shared>,
    solver: Arc<Mutex<String>>,
    mut rx: tokio::sync::mpsc::Receiver<(u64, Pose)>,
    joints: mpsc::SyncSender<(u64, [f64; 6])>,
    control: mpsc::Sender<Request>,
    timeout: Duration,
) {
    use zenarm_controller::group::GroupState;
    let stop = |cause: StopCause| {
        let (rtx, _) = oneshot::channel();
        let _ = control.send(Request { cmd: Cmd::External(cause), reply: rtx });
    };
    let mut last: Option<[f64; 6]> = None;
    let mut delivered: Option<Instant> = None;
    while let Some(first) = rx.recv().await {
        let mut batch = vec![first];
        while batch.len() < BATCH {
            match rx.try_recv() {
                Ok(p) => batch.push(p),
                Err(_) => break,
            }
        }
        // Poses that arrived before the latest stop are not solved: the stop discarded them.
        let halts = shared.halts.load(Ordering::Acquire);
        batch.retain(|(h, _)| *h == halts);
        if batch.is_empty() {
            (last, delivered) = (None, None);
            continue;
        }
        let poses: Vec<PoseMsg> = batch.iter().map(|(_, p)| PoseMsg::from_pose(p)).collect();
        let Some((snap, _, _)) = shared.snapshot.lock().ok().and_then(|g| g.clone()) else { continue };
        if !matches!(snap.group, GroupState::Standby | GroupState::Moving) {
            (last, delivered) = (None, None); // stopped or not powered: the set-points would be refused anyway
            continue;
        }
        // Within a running stream, chain from the last solution; otherwise from the joints.
        let seed = match (snap.group, last) {
            (GroupState::Moving, Some(q)) => q,
            _ => snap.joints,
        };
        let name = solver.lock().map(|s| s.clone()).unwrap_or_else(|_| "analytic".into());
        let key = keys::kin(&robot, &name, keys::KinService::IkBatch);
        let req = IkBatchRequest {
            v: VERSION,
            poses,
            seed: seed.to_vec(),
            chain: true,
            options: IkOptionsMsg { keep_configuration: true, ..Default::default() },
        };
        let wait = match (snap.group, delivered) {
            (GroupState::Moving, Some(t)) => {
                (t + timeout).saturating_duration_since(Instant::now()).max(timeout * 3 / 8)
            }
            _ => timeout,
        };
        let Some(reply) = batch_within(&session, &key, &req, wait).await else {
            stop(StopCause::IkPipelineWatchdog);
            (last, delivered) = (None, None);
            continue;
        };
        for item in &reply.results {
            match (&item.status, &item.joints) {
                (IkStatusMsg::Exact, Some(j)) if j.len() == 6 => {
                    let mut q = [0.0; 6];
                    q.copy_from_slice(j);
                    let _ = joints.try_send((halts, q));
                    last = Some(q);
                    delivered = Some(Instant::now());
                }
                _ => {
                    stop(StopCause::Unreachable);
                    (last, delivered) = (None, None);
                    break;
                }
            }
        }
    }
}
