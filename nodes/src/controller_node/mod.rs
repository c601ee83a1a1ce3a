//! The controller node: the controller core (simulated RX60) in its fixed-rate thread,
//! behind zenoh.
//!
//! - `zenarm/<robot>/state`: [`StateMsg`] at `state_rate_hz`;
//! - `zenarm/<robot>/cmd/<verb>`: one request type per verb → [`CommandReply`];
//!   `cmd/lease`: [`LeaseRequest`] → [`LeaseReply`]; `cmd/program` (`docs/programs.md`);
//! - `zenarm/<robot>/io/safety`: [`SafetyIoMsg`] from the safety I/O, timed from arrival;
//! - `zenarm/<robot>/stream/joints`, `stream/pose`, `teleop/twist`: the control holder's
//!   signed streams;
//! - `zenarm/<robot>/events`, `program`; liveliness token `zenarm/<robot>/alive/controller`.
//!
//! **Single point of control** (ISO 10218-1): motion commands need the lease of the one
//! client holding control, signed with its secret ([`lease`]); `stop` is accepted from
//! anyone. The control thread never waits on the network: commands reach it through a
//! channel it polls without blocking, it hands out its state through a slot it only
//! `try_lock`s, and every input arrives through a bounded queue stamped at its arrival.
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`control_loop`] | the fixed-rate loop: one `cycle` per period |
//! | [`lease`] | the control lease: identity, signatures, expiry (plain type, unit tests) |
//! | [`commands`] | the typed verbs → the control thread, motion tasks and replies |
//! | [`inbox`] | zenoh callbacks → bounded queues with arrival stamps |
//! | [`pipeline`] | remote IK ahead of the loop: batches, look-ahead, hand-over |
//! | [`verify`] | every remote solution checked before use |
//! | [`linear`] | `move_linear`'s line, sampled on demand |
//! | [`pose_stream`] | the holder's Cartesian stream through remote IK |
//! | [`publish`] | the snapshot as the typed `StateMsg` |
//! | [`program`] | `cmd/program`: check and run G-code programs |
//! | [`teleop`] | twists integrated into the Cartesian stream |

mod commands;
mod context;
pub(crate) mod control_loop;
mod inbox;
pub mod lease;
mod linear;
mod pipeline;
mod pose_stream;
mod program;
mod publish;
mod replicas;
mod running;
mod shared;
mod streams;
mod teleop;
pub mod verify;

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::rt::{run_fixed_rate_trimmed, setup_realtime};
use zenarm_controller::sim;
use zenarm_kinematics::model::RobotModel;
use zenarm_wire::codec::encode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;

pub use pipeline::{BATCH, MAX_BATCH, trace_batches};

use crate::NodeError;
use control_loop::ControlLoop;
use shared::Shared;

/// Joint set-points buffered ahead of the control loop by default: the look-ahead horizon
/// (cycles; 200 ms at 1 kHz). A slower link needs more (`Options::lookahead`, docs/network.md).
pub const LOOKAHEAD: usize = 200;

/// Longest lease time to live a client may ask for (ms).
pub const MAX_LEASE_TTL_MS: f64 = zenarm_wire::limits::MAX_LEASE_TTL_MS;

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
    /// The arm (the simulated RX60 by default; any six-axis model).
    pub model: RobotModel,
    /// Where the simulated arm stands at start-up and homes to (rad).
    pub start: [f64; 6],
    /// The drives: simulated (default) or EtherCAT CiA 402 drives on an interface.
    pub drives: zenarm_ethercat::DriveSpec,
    /// Told once the drives are up and the node serves (a failed start ends [`run_with`]
    /// with its cause instead).
    pub ready: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Options {
    /// The defaults for `robot`: the simulated RX60, 50 Hz state, no real-time, the default
    /// look-ahead.
    pub fn new(robot: &str, cfg: ControllerConfig) -> Self {
        Self {
            robot: robot.into(),
            cfg,
            state_rate_hz: 50.0,
            realtime: false,
            lookahead: LOOKAHEAD,
            mirror: None,
            model: zenarm_kinematics::model::presets::rx60(),
            start: sim::START_JOINTS,
            drives: zenarm_ethercat::DriveSpec::Sim,
            ready: None,
        }
    }
}

/// Runs the controller node until `shutdown` resolves; `realtime` asks for SCHED_FIFO and
/// locked memory for the control thread. The safety inputs come from a safety I/O
/// publishing on `io/safety` (`zenarm up` runs a simulated one, [`crate::safety_io`]);
/// until its first message, and whenever it falls silent, motion is not allowed.
pub async fn run(
    session: Session,
    robot: &str,
    cfg: ControllerConfig,
    state_rate_hz: f64,
    realtime: bool,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    let opts = Options { state_rate_hz, realtime, ..Options::new(robot, cfg) };
    run_with(session, opts, shutdown).await
}

/// [`run`] with every option (a read-only mirror session).
pub async fn run_with(
    session: Session,
    opts: Options,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    let Options { robot, cfg, state_rate_hz, realtime, lookahead, mirror, model, start, drives, ready } = opts;
    if !(1..=60_000).contains(&lookahead) {
        return Err(NodeError::Model(format!("lookahead must be 1..=60000 cycles, got {lookahead}")));
    }
    if !keys::valid_name(&robot) {
        return Err(NodeError::Name(robot));
    }
    cfg.validate().map_err(|e| NodeError::Model(e.to_string()))?;
    let shared = Arc::new(Shared::new());
    let (tx, rx) = mpsc::sync_channel::<control_loop::Request>(control_loop::CONTROL_QUEUE);
    let (pipe_tx, pipe_rx) = mpsc::sync_channel::<control_loop::Pipe>(lookahead);
    // Client joint set-points: bounded; the control thread takes the newest each cycle.
    // Each carries the halt count at its arrival (see `Shared::halts`).
    let (stream_tx, stream_rx) = mpsc::sync_channel::<control_loop::StreamPoint>(64);
    let period = cfg.period_ns;
    let channels = (shared.clone(), rx, pipe_rx, stream_rx);
    let control = match drives {
        zenarm_ethercat::DriveSpec::Sim => {
            let core = sim::arm(model.clone(), cfg.clone(), start).map_err(|e| NodeError::Model(e.to_string()))?;
            spawn_control(core, channels, period, realtime, None)?
        }
        #[cfg(not(feature = "ethercat"))]
        zenarm_ethercat::DriveSpec::Ethercat { .. } => {
            return Err(NodeError::Drives(
                "this build has no EtherCAT master: build zenarm with the `ethercat` feature (on by default)".into(),
            ));
        }
        #[cfg(feature = "ethercat")]
        zenarm_ethercat::DriveSpec::Ethercat { interface, mode, brakes } => {
            // The bring-up waits for the bus (at most BRINGUP_TIMEOUT): off the async workers.
            let (m, c) = (model.clone(), cfg.clone());
            let (core, monitor) =
                tokio::task::spawn_blocking(move || ethercat_core(&m, &c, start, &interface, mode, &brakes))
                    .await
                    .map_err(|e| NodeError::Drives(format!("bring-up: {e}")))??;
            let _ = shared.fieldbus.set(monitor.clone());
            // The loop phase-locked to the drives' SYNC0 by the bus's trim.
            spawn_control(core, channels, period, realtime, Some(monitor))?
        }
    };

    let lease = Arc::new(Mutex::new(lease::Lease::new(shared.lease_deadline.clone())));
    let inbox = inbox::Inbox::declare(&session, &robot, shared.clone(), lease.clone()).await?;
    let _token = session.liveliness().declare_token(keys::alive(&robot, "controller")).await?;
    let _mirror_token = match &mirror {
        Some(m) => Some(m.liveliness().declare_token(keys::alive(&robot, "controller")).await?),
        None => None,
    };
    let replicas = replicas::Replicas::watch(&session, &robot).await?;
    let node = context::Node::new(context::Parts {
        model,
        replicas,
        session: session.clone(),
        robot: robot.clone(),
        cfg,
        shared: shared.clone(),
        control: tx,
        pipe: pipe_tx,
        stream: stream_tx,
        lookahead,
        counters: inbox.counters.clone(),
        lease,
    })?;
    let pose_task = tokio::spawn(pose_stream::run(node.clone(), node.take_pose_rx()?));
    if let Some(r) = ready {
        let _ = r.send(());
    }
    let program_task = tokio::spawn(program::publish(node.clone(), state_rate_hz));
    let teleop_task = tokio::spawn(teleop::run(node.clone()));
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / state_rate_hz.clamp(0.1, 1000.0)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let state_key = keys::state(&robot);
    let mut rx = inbox.rx;
    // Lost fieldbus cycles and a new longest cycle on the bus are logged here, at most once a
    // second, never by the control thread.
    let mut logged_lost = (0u64, std::time::Instant::now());
    let mut logged_slow = 0u64;
    tokio::pin!(shutdown);
    loop {
        // In order: stops, then the client streams, then commands — so that the set-points
        // a client sent before a command are taken before it (zenoh delivers one session's
        // samples and queries in the order they were sent; an unbiased select could take a
        // stop first and a set-point sent before it after it) and no flood of commands can
        // hold up a stop.
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            Some(s) = rx.joints.recv() => node.joint_setpoint(s),
            Some(s) = rx.pose.recv() => node.pose_setpoint(s),
            Some(s) = rx.twist.recv() => node.twist(s),
            Some(q) = rx.holder.recv() => node.command(q).await,
            Some(q) = rx.lease.recv() => node.lease(q).await,
            Some(q) = rx.commands.recv() => node.command(q).await,
            _ = tick.tick() => {
                if let Some(m) = node.state_msg() {
                    if let Some(f) = &m.fieldbus {
                        if f.lost > logged_lost.0 && logged_lost.1.elapsed() >= Duration::from_secs(1) {
                            eprintln!(
                                "controller: {} of {} fieldbus cycles lost so far (longest run {}, {} frames dropped)",
                                f.lost, f.cycles, f.longest_loss, f.frames_dropped
                            );
                            logged_lost = (f.lost, std::time::Instant::now());
                        }
                        if f.slow_cycles > logged_slow && logged_lost.1.elapsed() >= Duration::from_secs(1) {
                            let r = shared.fieldbus.get().map(|b| b.report()).unwrap_or_default();
                            eprintln!(
                                "controller: {} fieldbus cycles took longer than the period so far (longest {:.0} µs, cycle {})",
                                f.slow_cycles, r.max_cycle_us, r.max_cycle_at
                            );
                            logged_slow = f.slow_cycles;
                            logged_lost.1 = std::time::Instant::now();
                        }
                    }
                    if let Ok(bytes) = encode(&m) {
                        let enc = zenarm_client::ask::encoding::<StateMsg>();
                        if let Some(mirror) = &mirror {
                            let _ = mirror.put(&state_key, bytes.clone()).encoding(enc.clone()).await;
                        }
                        let _ = session.put(&state_key, bytes).encoding(enc).await;
                    }
                }
            }
            else => break,
        }
    }
    pose_task.abort();
    program_task.abort();
    teleop_task.abort();
    drop(inbox.handles);
    shared.stop.store(true, Ordering::Relaxed);
    let _ = tokio::task::spawn_blocking(move || control.join()).await;
    Ok(())
}

type Channels = (
    Arc<Shared>,
    mpsc::Receiver<control_loop::Request>,
    mpsc::Receiver<control_loop::Pipe>,
    mpsc::Receiver<control_loop::StreamPoint>,
);

/// Starts the fixed-rate control thread around `core`; with a fieldbus's `lock`, its grid
/// follows the bus's trim (the distributed clock's SYNC0 phase).
fn spawn_control<D: zenarm_controller::drive::Drive + Send + 'static>(
    core: zenarm_controller::controller::Controller<D>,
    (sh, rx, pipe_rx, stream_rx): Channels,
    period: u64,
    realtime: bool,
    lock: Option<Arc<zenarm_ethercat::BusMonitor>>,
) -> Result<std::thread::JoinHandle<()>, NodeError> {
    std::thread::Builder::new()
        .name("zenarm-control".into())
        .spawn(move || {
            // Real-time scheduling for a production loop; tests run several nodes side by side
            // and leave it off so that no FIFO thread can starve the network tasks.
            let spin = if realtime {
                eprintln!("controller: {}", setup_realtime(80).describe());
                300_000
            } else {
                50_000
            };
            let mut lp = ControlLoop::new(core, sh.clone(), rx, pipe_rx, stream_rx);
            let mut t0 = None;
            run_fixed_rate_trimmed(period, u64::MAX, spin, &sh.stop, |deadline| {
                let t = deadline - *t0.get_or_insert(deadline) + period;
                lp.cycle(t, deadline);
                lock.as_ref().map_or(0, |m| m.take_trim())
            });
        })
        .map_err(|e| NodeError::Zenoh(format!("control thread: {e}")))
}

#[cfg(feature = "ethercat")]
/// A controller core on EtherCAT CiA 402 drives: the bus brought to OP on `interface`,
/// the configuration's gears, encoder resolution and 5→6 coupling, each drive's brake
/// feedback (`brakes`, [`zenarm_ethercat::BrakeFeedback`]); the arm stands at `start`, its
/// homing reference. The frames go out and come back on the control thread itself. With
/// the core, the bus's counters (for the state's `fieldbus`).
pub fn ethercat_core(
    model: &RobotModel,
    cfg: &ControllerConfig,
    start: [f64; 6],
    interface: &str,
    mode: zenarm_ethercat::Mode,
    brakes: &[zenarm_ethercat::BrakeFeedback],
) -> Result<
    (zenarm_controller::controller::Controller<zenarm_ethercat::EcAxis>, Arc<zenarm_ethercat::BusMonitor>),
    NodeError,
> {
    let opts = zenarm_ethercat::Options {
        interface: interface.into(),
        mode,
        period_ns: cfg.period_ns,
        axes: 6,
        increments: cfg.drive.encoder_increments,
    };
    let master = zenarm_ethercat::Master::open(opts).map_err(|e| NodeError::Drives(e.to_string()))?;
    let monitor = master.monitor();
    let d = &cfg.drive;
    let axes: [zenarm_ethercat::EcAxis; 6] =
        zenarm_ethercat::EcAxis::axes(master, d.encoder_increments, brakes, d.brake_release_ms, d.brake_engage_ms)
            .try_into()
            .map_err(|_| NodeError::Drives("the bus did not give six axes".into()))?;
    let set = zenarm_controller::drive::DriveSet::new(axes, &cfg.drive);
    let core = zenarm_controller::controller::Controller::new(model.clone(), cfg.clone(), set, start)
        .map_err(|e| NodeError::Model(e.to_string()))?;
    Ok((core, monitor))
}
