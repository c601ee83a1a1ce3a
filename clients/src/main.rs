//! `zenarm`: the command line of zenarm.
//!
//! Kinematics questions about a robot model (a preset, a TOML model file or a URDF);
//! the nodes (`up`, `controller`, `kinematics`); the demos (`sim`, `demo circle`).

use std::path::PathBuf;

mod ask;
mod demo;
mod jog;
mod pendant;
mod program;
mod record;
mod robot;
mod sim;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use serde::Serialize;
use zenarm_kinematics::{
    RobotModel,
    model::presets,
    rotation::{rotation_to_quaternion, rotation_to_rpy},
    singularity::SingularityThresholds,
    structure::ArmStructure,
    workspace::{Region, Workspace},
};

#[derive(Parser)]
#[command(
    name = "zenarm",
    version,
    about = "zenarm — an open controller for 6-axis arms (simulated Stäubli RX60 by default)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Forward kinematics: the flange pose of joint angles (degrees unless --rad).
    Fk {
        #[command(flatten)]
        robot: RobotArgs,
        /// Joint values, one per joint (degrees, or radians with --rad).
        #[arg(value_parser = finite, allow_negative_numbers = true, required = true)]
        joints: Vec<f64>,
        /// Joint values are in radians.
        #[arg(long)]
        rad: bool,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Is a wrist-centre position (mm) inside the theoretical workspace (thesis fig. 8.1)?
    Workspace {
        #[command(flatten)]
        robot: RobotArgs,
        /// x y z in millimetres.
        #[arg(value_parser = finite, allow_negative_numbers = true, num_args = 3, required = true, value_names = ["X", "Y", "Z"])]
        point_mm: Vec<f64>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Inverse kinematics (closed form): every joint solution of a flange pose.
    Ik {
        #[command(flatten)]
        robot: RobotArgs,
        /// x y z (mm) and roll pitch yaw (degrees; R = R_z(yaw) R_y(pitch) R_x(roll)).
        #[arg(value_parser = finite, allow_negative_numbers = true, num_args = 6, required = true, value_names = ["X", "Y", "Z", "ROLL", "PITCH", "YAW"])]
        pose: Vec<f64>,
        /// Current joints (degrees), comma-separated; the nearest solution is chosen.
        #[arg(value_parser = finite, long, allow_negative_numbers = true, value_delimiter = ',')]
        current: Option<Vec<f64>>,
        /// Outside the workspace, solve for the nearest reachable point (analytic solver).
        #[arg(long)]
        nearest: bool,
        /// Solver: analytic (closed form), jacobian (iterative), or all (side by side).
        #[arg(long, default_value = "analytic", value_parser = ["analytic", "jacobian", "all"])]
        solver: String,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Print a robot model as a TOML model file.
    Model {
        #[command(flatten)]
        robot: RobotArgs,
    },
    /// List the built-in robots.
    Robots,
    /// Run the whole system in one process: the controller node (simulated RX60) and the
    /// kinematics nodes (analytic and jacobian), listening on loopback (until Ctrl-C).
    Up {
        #[command(flatten)]
        node: ControllerArgs,
        #[command(flatten)]
        udp: UdpArgs,
        /// Do not start the legacy UDP bridge.
        #[arg(long)]
        no_bridge: bool,
        /// The browser pendant's address (docs/pendant.md): default 127.0.0.1:8080; port 0
        /// picks a free one. Under --zenoh-config it starts only when given.
        #[arg(long)]
        pendant_addr: Option<std::net::SocketAddr>,
        /// Do not serve the browser pendant.
        #[arg(long, conflicts_with = "pendant_addr")]
        no_pendant: bool,
        /// Once up, run the thesis's circle test through zenoh as a client (remote IK),
        /// print its radius error, and keep serving.
        #[arg(long)]
        demo: bool,
    },
    /// Serve the browser pendant for a controller running elsewhere (`zenarm up` serves
    /// one itself), until Ctrl-C.
    Pendant {
        /// Where to serve it (port 0 picks a free one).
        #[arg(long, default_value = pendant::DEFAULT_ADDR)]
        pendant_addr: std::net::SocketAddr,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// The controller's state: live, updating in place (Ctrl-C ends), or once.
    Status {
        #[command(flatten)]
        at: ConnectArgs,
        /// Print once and exit.
        #[arg(long)]
        once: bool,
        /// Print the state message as JSON (once).
        #[arg(long)]
        json: bool,
    },
    /// Power the drives on or off.
    Power {
        /// on or off.
        #[arg(value_parser = ["on", "off"])]
        state: String,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Home every axis (needed once after power-on).
    Home {
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Operating mode: t1 (reduced speed, enabling device) or auto.
    Mode {
        /// t1 or auto.
        #[arg(value_parser = ["t1", "auto"])]
        mode: String,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Clear a latched stop once its cause is gone.
    Reset {
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Press the (simulated) emergency stop, or release it.
    Estop {
        /// Release it.
        #[arg(long)]
        release: bool,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Joint move to six angles (degrees), all axes arriving together.
    MoveJ {
        /// q1 … q6 in degrees.
        #[arg(value_parser = finite, allow_negative_numbers = true, num_args = 6, required = true, value_names = ["Q1", "Q2", "Q3", "Q4", "Q5", "Q6"])]
        joints: Vec<f64>,
        /// Fraction of the joint speed limits, (0, 1].
        #[arg(value_parser = finite, long, default_value_t = 0.5)]
        speed: f64,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Straight-line move of the flange to x y z (mm) roll pitch yaw (deg), IK on the kinematics node.
    MoveL {
        /// x y z (mm) and roll pitch yaw (degrees; R = R_z(yaw) R_y(pitch) R_x(roll)).
        #[arg(value_parser = finite, allow_negative_numbers = true, num_args = 6, required = true, value_names = ["X", "Y", "Z", "ROLL", "PITCH", "YAW"])]
        pose: Vec<f64>,
        /// TCP speed (mm/s).
        #[arg(value_parser = finite, long, default_value_t = 100.0)]
        speed_mm_s: f64,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Controlled stop (anyone may stop the robot).
    Stop {
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Cartesian jog of the flange: along an axis (x+, x-, y+, …, rz-) for some seconds, or
    /// from the keyboard without an axis (w/s a/d r/f, j/l i/k u/o; space stops, q quits).
    Jog {
        /// x+, x-, y+, y-, z+, z-, rx+, rx-, ry+, ry-, rz+, rz- (none: the keyboard).
        axis: Option<String>,
        /// Linear speed (mm/s; the controller caps it at 240 in T1).
        #[arg(value_parser = finite, long, default_value_t = 20.0)]
        speed_mm_s: f64,
        /// Turning speed (deg/s).
        #[arg(value_parser = finite, long, default_value_t = 10.0)]
        speed_deg_s: f64,
        /// With an axis: for how long (s).
        #[arg(value_parser = finite, long, default_value_t = 1.0)]
        seconds: f64,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Record the robot into an MCAP file Foxglove opens (docs/recording.md): state, link
    /// frames, stop events, commands, set-points, safety I/O, programs (Ctrl-C ends it).
    Record {
        /// The file to write (.mcap).
        file: PathBuf,
        /// Stop after this many seconds.
        #[arg(value_parser = finite, long)]
        seconds: Option<f64>,
        /// The robot to record (`replay` records a replay).
        #[arg(long, default_value = "rx60")]
        robot: String,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Save the complete part of a recording whose writer was killed into a valid file.
    Recover {
        /// The cut-off recording.
        broken: PathBuf,
        /// The file to write.
        out: PathBuf,
    },
    /// Play a recording's states back on zenarm/<robot>/state (default robot `replay`).
    Replay {
        /// The recording (.mcap).
        file: PathBuf,
        /// The robot name to publish as (`replay` keeps it apart from a live controller).
        #[arg(long, default_value = "replay")]
        robot: String,
        /// Playback speed (1 = as recorded).
        #[arg(value_parser = finite, long, default_value_t = 1.0)]
        speed: f64,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Check a G-code program, or check and run it (docs/programs.md): a progress line;
    /// p, r, a (Enter) pause, resume, abort; Ctrl-C aborts; a report at the end.
    Run {
        /// The program (.ngc).
        file: PathBuf,
        /// Only check it: syntax, reach, joint limits, workspace, singularities, speeds.
        #[arg(long)]
        check: bool,
        /// With --check: plan here with the kinematics library, no controller needed.
        #[arg(long, requires = "check")]
        offline: bool,
        /// With --offline: the joints to start from (degrees; default the simulated RX60's).
        #[arg(value_parser = finite, long, allow_negative_numbers = true, num_args = 6, requires = "offline", value_names = ["Q1", "Q2", "Q3", "Q4", "Q5", "Q6"])]
        joints: Option<Vec<f64>>,
        /// With --offline: the mode whose speed limits apply (t1 or auto).
        #[arg(long, default_value = "t1", value_parser = ["t1", "auto"], requires = "offline")]
        mode: String,
        /// With --offline: the IK solver (analytic or jacobian).
        #[arg(long, default_value = "analytic", requires = "offline")]
        solver: String,
        /// Print JSON (the reply of the check, the final status of a run).
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Client demos against a running controller (`zenarm up`).
    Demo {
        #[command(subcommand)]
        which: DemoCommand,
    },
    /// An impairment proxy between two loopback endpoints (delay, jitter, loss, bandwidth,
    /// reordering, outages, flapping; seeded), for trying a link before using it (Ctrl-C stops).
    Netem {
        /// tcp or udp.
        #[arg(value_parser = ["tcp", "udp"])]
        protocol: String,
        #[command(flatten)]
        link: NetemArgs,
    },
    /// Bridges for clients of the original controller.
    Bridge {
        #[command(subcommand)]
        which: BridgeCommand,
    },
    /// Run the controller node alone (simulated RX60): state, commands, control lease,
    /// set-point streams; kinematics come from `zenarm kinematics` nodes (until Ctrl-C).
    Controller {
        #[command(flatten)]
        node: ControllerArgs,
    },
    /// Run a kinematics node: FK, IK and batch IK queryables on zenoh (until Ctrl-C).
    Kinematics {
        #[command(flatten)]
        robot: RobotArgs,
        /// Solver: analytic (closed form) or jacobian (iterative).
        #[arg(long, default_value = "analytic", value_parser = ["analytic", "jacobian"])]
        solver: String,
        /// Robot name in the key expressions (default: the --robot preset's name).
        #[arg(long)]
        name: Option<String>,
        /// zenoh endpoints to listen on (default tcp/127.0.0.1:7447; loopback only).
        #[arg(long)]
        listen: Vec<String>,
        /// zenoh endpoints to connect to (e.g. the controller PC: tcp/192.168.0.10:7447).
        #[arg(long)]
        connect: Vec<String>,
        /// A zenoh configuration file instead of --listen/--connect.
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
    },
    /// Run the controller on the simulated RX60 in real time through the thesis's circle test.
    Sim {
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum DemoCommand {
    /// The thesis's circle test (Appendix A.1) over zenoh: approach by `move_linear`, then
    /// 600 Cartesian set-points every 20 ms on `stream/pose`, IK on the kinematics node.
    Circle {
        /// The controller's endpoint (default tcp/127.0.0.1:7447).
        #[arg(long)]
        connect: Option<String>,
        /// A zenoh configuration file (e.g. config/secure/operator.json5).
        #[arg(long, conflicts_with = "connect")]
        zenoh_config: Option<PathBuf>,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The thesis's circle test exactly as Appendix A.1 runs it: raw UDP to the legacy
    /// bridge (11, actual angles, echo, 600 set-points at 20 ms, IK on this side).
    LegacyCircle {
        /// The bridge's UDP address.
        #[arg(long, default_value = "127.0.0.1:25000")]
        udp: std::net::SocketAddr,
        /// The controller's zenoh endpoint (to prepare the robot and measure the circle).
        #[arg(long)]
        connect: Option<String>,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BridgeCommand {
    /// The thesis's legacy UDP protocol onto the controller (docs/bridge.md), until Ctrl-C.
    Udp {
        #[command(flatten)]
        udp: UdpArgs,
        /// The controller's zenoh endpoint.
        #[arg(long)]
        connect: Option<String>,
        /// A zenoh configuration file instead of --connect.
        #[arg(long, conflicts_with = "connect")]
        zenoh_config: Option<PathBuf>,
    },
}

#[derive(Args)]
struct ConnectArgs {
    /// The controller's zenoh endpoint (default tcp/127.0.0.1:7447).
    #[arg(long)]
    connect: Option<String>,
    /// A zenoh configuration file (e.g. config/secure/operator.json5).
    #[arg(long, conflicts_with = "connect")]
    zenoh_config: Option<PathBuf>,
}

fn robot_command(at: ConnectArgs, cmd: robot::Robot) -> Result<()> {
    with_session(at, move |s| async move { robot::run(&s, "rx60", cmd).await })
}

/// Runs `f` with a zenoh session to the controller, then closes the session.
fn with_session<F, Fut>(at: ConnectArgs, f: F) -> Result<()>
where
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = Result<()>>,
{
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let net = match at.zenoh_config {
        Some(p) => NetConfig { listen: vec![], connect: vec![], config_file: Some(p) },
        None => NetConfig::connect_to(at.connect.unwrap_or_else(|| DEFAULT_LISTEN.to_string())),
    };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let s = zenoh::open(net.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        let r = f(s.clone()).await;
        let _ = s.close().await;
        r
    })
}

#[derive(Args)]
struct NetemArgs {
    /// Where clients connect (loopback).
    #[arg(long)]
    listen: std::net::SocketAddr,
    /// Where traffic goes (loopback).
    #[arg(long)]
    upstream: std::net::SocketAddr,
    /// One-way delay (ms).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    delay_ms: f64,
    /// Jitter (± ms, uniform).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    jitter_ms: f64,
    /// Loss probability (UDP: dropped; TCP: stalled for --tcp-stall-ms).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    loss: f64,
    /// Datagrams or chunks taken by each loss.
    #[arg(long, default_value_t = 1)]
    burst: usize,
    /// How long a lost TCP chunk stalls (ms).
    #[arg(value_parser = finite, long, default_value_t = 200.0)]
    tcp_stall_ms: f64,
    /// Bandwidth cap (kbit/s).
    #[arg(long)]
    bandwidth_kbps: Option<u64>,
    /// Reordering probability (UDP).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    reorder: f64,
    /// An outage window `start_ms:end_ms` from the start (repeat).
    #[arg(long)]
    outage: Vec<String>,
    /// A flapping link `up_ms:down_ms`.
    #[arg(long)]
    flap: Option<String>,
    /// Seed of the impairment decisions.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// `secs` seconds for a deadline or a wait, where the number may come from a file, a reply or
/// a user: beyond a year (or not finite) it is a year — `Instant + Duration` would panic on
/// an overflow, and `Duration::from_secs_f64` on a NaN.
pub(crate) fn bounded_secs(secs: f64) -> std::time::Duration {
    const YEAR_S: f64 = 365.0 * 86_400.0;
    if secs.is_nan() || secs >= YEAR_S {
        std::time::Duration::from_secs_f64(YEAR_S)
    } else {
        std::time::Duration::from_secs_f64(secs.max(0.0))
    }
}

/// A number on the command line, which must be finite: a NaN or an infinity would reach the
/// controller as JSON `null`, which the wire reads as "not given".
fn finite(s: &str) -> std::result::Result<f64, String> {
    let x: f64 = s.trim().parse().map_err(|e| format!("`{s}` is not a number ({e})"))?;
    if x.is_finite() { Ok(x) } else { Err(format!("`{s}` is not a finite number")) }
}

fn ms_pair(s: &str, what: &str) -> Result<(std::time::Duration, std::time::Duration)> {
    let (a, b) = s.split_once(':').with_context(|| format!("{what} `{s}`: expected `A:B` in milliseconds"))?;
    let p = |v: &str| -> Result<std::time::Duration> {
        let x: f64 = v.trim().parse().with_context(|| format!("{what} `{s}`: `{v}` is not a number"))?;
        if !(x.is_finite() && (0.0..=3_600_000.0).contains(&x)) {
            bail!("{what} `{s}`: `{v}` must be in [0, 3600000] ms");
        }
        Ok(std::time::Duration::from_secs_f64(x * 1e-3))
    };
    Ok((p(a)?, p(b)?))
}

fn netem(protocol: &str, a: &NetemArgs) -> Result<()> {
    use zenarm_tests::netem::{self, Impairment};
    for (what, addr) in [("--listen", a.listen), ("--upstream", a.upstream)] {
        if !addr.ip().is_loopback() {
            bail!("{what} {addr}: the impairment proxy joins loopback endpoints only");
        }
    }
    for (what, v) in [("--delay-ms", a.delay_ms), ("--jitter-ms", a.jitter_ms), ("--tcp-stall-ms", a.tcp_stall_ms)] {
        if !(v.is_finite() && (0.0..=3_600_000.0).contains(&v)) {
            bail!("{what} must be in [0, 3600000] ms, got {v}");
        }
    }
    let imp = Impairment {
        delay: std::time::Duration::from_secs_f64(a.delay_ms * 1e-3),
        jitter: std::time::Duration::from_secs_f64(a.jitter_ms * 1e-3),
        loss: a.loss,
        burst: a.burst,
        tcp_stall: std::time::Duration::from_secs_f64(a.tcp_stall_ms * 1e-3),
        bandwidth_bps: a.bandwidth_kbps.map(|k| k * 1000),
        reorder: a.reorder,
        outages: a.outage.iter().map(|o| ms_pair(o, "--outage")).collect::<Result<_>>()?,
        flap: a.flap.as_deref().map(|f| ms_pair(f, "--flap")).transpose()?,
        seed: a.seed,
    };
    imp.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let proxy = match protocol {
        "udp" => netem::udp(a.listen, a.upstream, imp)?,
        _ => netem::tcp(a.listen, a.upstream, imp)?,
    };
    println!("zenarm netem {protocol}: {} → {} (Ctrl-C stops)", proxy.addr(), a.upstream);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let mut tick = tokio::time::interval(std::time::Duration::from_secs(5));
        loop {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => break,
                _ = tick.tick() => {
                    use std::sync::atomic::Ordering::Relaxed;
                    let s = proxy.stats();
                    println!(
                        "  delivered {}, dropped {}, stalled {}, longest queue {}",
                        s.delivered.load(Relaxed), s.dropped.load(Relaxed), s.stalled.load(Relaxed), s.max_queue.load(Relaxed)
                    );
                }
            }
        }
    });
    Ok(())
}

#[derive(Args, Clone)]
struct UdpArgs {
    /// UDP address of the legacy bridge (default 127.0.0.1:25000; port 0 picks a free one).
    /// The legacy protocol has no authentication: under `--zenoh-config` `zenarm up` starts
    /// the bridge only when this is given.
    #[arg(long)]
    udp_listen: Option<std::net::SocketAddr>,
    /// A client address allowed besides loopback (repeat; needed to listen on a non-loopback address).
    #[arg(long = "allow")]
    allow: Vec<std::net::IpAddr>,
    /// Send replies to this port of the client instead of its source port (the thesis's client: 30000).
    #[arg(long)]
    reply_port: Option<u16>,
}

impl UdpArgs {
    fn config(&self) -> Result<zenarm_bridge::node::BridgeConfig> {
        let m = presets::rx60();
        let limits: [(f64, f64); 6] = std::array::from_fn(|k| (m.joints()[k].limits.min, m.joints()[k].limits.max));
        let margin = zenarm_controller::config::ControllerConfig::default().soft_limit_margin_deg;
        let mut session = zenarm_bridge::session::SessionConfig::for_limits(limits, margin);
        session.allow = self.allow.clone();
        Ok(zenarm_bridge::node::BridgeConfig {
            robot: "rx60".into(),
            listen: self
                .udp_listen
                .unwrap_or(std::net::SocketAddr::from(([127, 0, 0, 1], zenarm_bridge::frame::DEFAULT_PORT))),
            reply_port: self.reply_port,
            session,
        })
    }
}

#[derive(Args)]
struct ControllerArgs {
    /// zenoh endpoints to listen on (default tcp/127.0.0.1:7447).
    #[arg(long)]
    listen: Vec<String>,
    /// zenoh endpoints to connect to (e.g. a router or the kinematics PC).
    #[arg(long)]
    connect: Vec<String>,
    /// A zenoh configuration file instead of --listen/--connect (e.g.
    /// config/secure/controller.json5: authentication and access control).
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Also publish the state, read-only, on this unauthenticated endpoint (beside a secure
    /// --zenoh-config), e.g. tcp/127.0.0.1:7446.
    #[arg(long)]
    public_listen: Option<String>,
    /// State publication rate (Hz).
    #[arg(value_parser = finite, long, default_value_t = 50.0)]
    state_rate_hz: f64,
    /// Look-ahead of the remote-IK pipeline (ms of motion solved ahead; it must cover the
    /// worst round trip to the kinematics node: docs/network.md).
    #[arg(value_parser = finite, long, default_value_t = 200.0)]
    lookahead_ms: f64,
    /// Run the control thread at normal priority (no SCHED_FIFO, no locked memory): for
    /// shared machines and tests; the loop's jitter is then the scheduler's.
    #[arg(long)]
    no_realtime: bool,
    /// Record into this MCAP file while serving (docs/recording.md), on the controller's
    /// own session: everything published to it too.
    #[arg(long)]
    record: Option<PathBuf>,
}

#[derive(Args)]
struct RobotArgs {
    /// Built-in robot: rx60 (default), rx60l, puma560.
    #[arg(long, default_value = "rx60", conflicts_with_all = ["model", "urdf"])]
    robot: String,
    /// A TOML model file instead of a built-in robot.
    #[arg(long)]
    model: Option<PathBuf>,
    /// A URDF file instead of a built-in robot.
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// With --urdf: the tip link of the chain (default: the only leaf link).
    #[arg(long, requires = "urdf")]
    tip: Option<String>,
}

impl RobotArgs {
    fn load(&self) -> Result<RobotModel> {
        if let Some(p) = &self.model {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            return RobotModel::from_toml_str(&text).with_context(|| format!("in model file {}", p.display()));
        }
        if let Some(p) = &self.urdf {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            return RobotModel::from_urdf_str(&text, self.tip.as_deref())
                .with_context(|| format!("in URDF {}", p.display()));
        }
        match presets::by_name(&self.robot) {
            Some(m) => Ok(m),
            None => bail!(
                "unknown robot `{}`: choose one of {} (see `zenarm robots`)",
                self.robot,
                presets::NAMES.join(", ")
            ),
        }
    }
}

#[derive(Serialize)]
struct FkReport {
    robot: String,
    joints_deg: Vec<f64>,
    position_mm: [f64; 3],
    rotation: [[f64; 3]; 3],
    rpy_deg: [f64; 3],
    quaternion_wxyz: [f64; 4],
    wrist_centre_mm: Option<[f64; 3]>,
    singularities: Option<SingularityJson>,
    limit_violation: Option<String>,
}

#[derive(Serialize)]
struct SingularityJson {
    wrist: f64,
    elbow: f64,
    shoulder_mm: f64,
    kinds: Vec<zenarm_kinematics::singularity::SingularityKind>,
}

fn mm(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

fn fk(robot: &RobotArgs, joints: &[f64], rad: bool, json: bool) -> Result<()> {
    let m = robot.load()?;
    if joints.len() != m.dof() {
        bail!("{} has {} joints but {} values were given", m.name(), m.dof(), joints.len());
    }
    let q: Vec<f64> = if rad { joints.to_vec() } else { joints.iter().map(|d| d.to_radians()).collect() };
    let t = m.fk(&q)?;
    let r = t.rotation.matrix();
    let rpy = rotation_to_rpy(&t.rotation).first;
    let quat = rotation_to_quaternion(&t.rotation).first;
    let arm = ArmStructure::detect(&m).ok();
    let sing = if arm.is_some() { m.singularities(&q, &SingularityThresholds::default()).ok() } else { None };
    let report = FkReport {
        robot: m.name().into(),
        joints_deg: q.iter().map(|v| v.to_degrees()).collect(),
        position_mm: mm(&t.translation.vector),
        rotation: [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ],
        rpy_deg: [rpy.roll.to_degrees(), rpy.pitch.to_degrees(), rpy.yaw.to_degrees()],
        quaternion_wxyz: [quat.w, quat.i, quat.j, quat.k],
        wrist_centre_mm: arm.map(|a| mm(&a.wrist_centre(&t))),
        singularities: sing.map(|s| SingularityJson {
            wrist: s.wrist,
            elbow: s.elbow,
            shoulder_mm: s.shoulder_m * 1e3,
            kinds: s.kinds,
        }),
        limit_violation: m.first_limit_violation(&q).map(|i| m.joints()[i].name.clone()),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("{} — flange pose", report.robot);
    println!(
        "  position   x {:9.3}  y {:9.3}  z {:9.3}  mm",
        report.position_mm[0], report.position_mm[1], report.position_mm[2]
    );
    println!("  rpy        r {:9.3}  p {:9.3}  y {:9.3}  deg", report.rpy_deg[0], report.rpy_deg[1], report.rpy_deg[2]);
    let qn = report.quaternion_wxyz;
    println!("  quaternion w {:.6}  x {:.6}  y {:.6}  z {:.6}", qn[0], qn[1], qn[2], qn[3]);
    for row in report.rotation {
        println!("  R          [{:9.6} {:9.6} {:9.6}]", row[0], row[1], row[2]);
    }
    if let Some(w) = report.wrist_centre_mm {
        println!("  wrist centre {:9.3} {:9.3} {:9.3} mm", w[0], w[1], w[2]);
    }
    if let Some(s) = &report.singularities {
        let kinds = if s.kinds.is_empty() { "none".to_string() } else { format!("{:?}", s.kinds) };
        println!("  singular: {kinds} (wrist {:.4}, elbow {:.4}, shoulder {:.1} mm)", s.wrist, s.elbow, s.shoulder_mm);
    }
    if let Some(j) = &report.limit_violation {
        println!("  warning: {j} is outside its limits");
    }
    Ok(())
}

fn workspace(robot: &RobotArgs, p: &[f64], json: bool) -> Result<()> {
    let m = robot.load()?;
    let w = Workspace::of(&m).context("the workspace model needs an RX60-class arm")?;
    let point = nalgebra::Vector3::new(p[0], p[1], p[2]) / 1e3;
    let region = w.classify(&point, 1e-6)?;
    let (name, distance_mm) = match region {
        Region::Inside => ("inside".to_string(), 0.0),
        Region::OnBorder(b) => {
            let mut parts = vec![];
            if b.outer_sphere {
                parts.push("outer sphere");
            }
            if b.inner_sphere {
                parts.push("inner sphere");
            }
            if b.inner_cylinder {
                parts.push("inner cylinder");
            }
            (format!("on the border ({})", parts.join(" and ")), 0.0)
        }
        Region::Outside { distance } => ("outside".to_string(), distance * 1e3),
    };
    if json {
        println!(
            "{}",
            serde_json::json!({ "robot": m.name(), "point_mm": p, "region": name, "distance_mm": distance_mm })
        );
    } else if distance_mm > 0.0 {
        println!(
            "{}: ({}, {}, {}) mm is outside the workspace, {distance_mm:.3} mm from it",
            m.name(),
            p[0],
            p[1],
            p[2]
        );
    } else {
        println!("{}: ({}, {}, {}) mm is {name}", m.name(), p[0], p[1], p[2]);
    }
    Ok(())
}

fn ik(robot: &RobotArgs, pose: &[f64], current: Option<&[f64]>, nearest: bool, which: &str, json: bool) -> Result<()> {
    use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, analytic::AnalyticSolver, iterative::IterativeSolver};
    use zenarm_kinematics::rotation::{RollPitchYaw, rpy_to_rotation};
    let m = robot.load()?;
    let mut solvers: Vec<Box<dyn IkSolver>> = Vec::new();
    if which == "analytic" || which == "all" {
        match AnalyticSolver::new(m.clone()) {
            Ok(s) => solvers.push(Box::new(s)),
            Err(e) if which == "all" => eprintln!("analytic solver skipped: {e}"),
            Err(e) => bail!("the closed-form solver needs an arm with a spherical wrist ({e}); try --solver jacobian"),
        }
    }
    if which == "jacobian" || which == "all" {
        solvers.push(Box::new(IterativeSolver::new(m.clone())));
    }
    let cur: Vec<f64> = match current {
        Some(c) if c.len() == m.dof() => c.iter().map(|d| d.to_radians()).collect(),
        Some(c) => bail!("--current has {} values but {} has {} joints", c.len(), m.name(), m.dof()),
        None => vec![0.0; m.dof()],
    };
    let [x, y, z, r, p, yaw] = [pose[0], pose[1], pose[2], pose[3], pose[4], pose[5]];
    let rot = rpy_to_rotation(RollPitchYaw { roll: r.to_radians(), pitch: p.to_radians(), yaw: yaw.to_radians() });
    let target = zenarm_kinematics::Pose::from_parts(nalgebra::Translation3::new(x / 1e3, y / 1e3, z / 1e3), rot);
    let opts = IkOptions { nearest_reachable: nearest, ..Default::default() };
    let mut reports = Vec::new();
    let mut failure = None;
    for solver in &solvers {
        let start = std::time::Instant::now();
        let res = solver.solve(&target, &cur, &opts);
        let micros = start.elapsed().as_secs_f64() * 1e6;
        let status = match &res.status {
            IkStatus::Exact => "exact".to_string(),
            IkStatus::Approximate { position_error, orientation_error } => format!(
                "approximate (misses by {:.3} mm, {:.4}°)",
                position_error * 1e3,
                orientation_error.to_degrees()
            ),
            IkStatus::Unreachable { distance } => {
                format!("unreachable: {:.3} mm outside the workspace (try --nearest)", distance * 1e3)
            }
            IkStatus::NoAdmissible(r) => format!("no admissible solution ({r:?})"),
            IkStatus::InvalidInput(e) => format!("invalid input: {e}"),
            other => format!("{other:?}"),
        };
        if matches!(res.status, IkStatus::InvalidInput(_) | IkStatus::Unreachable { .. }) {
            failure = Some(status.clone());
        }
        if json {
            let sols: Vec<_> = res
                .solutions
                .iter()
                .map(|s| {
                    serde_json::json!({
                        "joints_deg": s.joints.iter().map(|v| v.to_degrees()).collect::<Vec<_>>(),
                        "configuration": s.configuration.map(|c| c.to_string()),
                        "within_limits": s.within_limits,
                        "position_error_m": s.position_error,
                        "orientation_error_rad": s.orientation_error,
                    })
                })
                .collect();
            reports.push(serde_json::json!({
                "solver": res.solver, "status": status, "chosen": res.chosen, "solutions": sols,
                "iterations": res.iterations, "solve_time_us": micros
            }));
        } else {
            println!(
                "{} — solver {}: {status}, {} solution(s) in {micros:.1} µs{}",
                m.name(),
                res.solver,
                res.solutions.len(),
                if res.iterations > 0 { format!(", {} iterations", res.iterations) } else { String::new() }
            );
            for (i, s) in res.solutions.iter().enumerate() {
                let mark = if res.chosen == Some(i) { "→" } else { " " };
                let q: Vec<String> = s.joints.iter().map(|v| format!("{:8.3}", v.to_degrees())).collect();
                let cfg = s.configuration.map(|c| c.to_string()).unwrap_or_default();
                let lim = if s.within_limits { "" } else { "  (outside limits)" };
                println!("{mark} {cfg:18} {}{lim}", q.join(" "));
            }
        }
    }
    if json {
        let out = if reports.len() == 1 { reports.remove(0) } else { serde_json::Value::Array(reports) };
        println!("{out}");
    }
    if let Some(f) = failure {
        bail!("{f}");
    }
    Ok(())
}

/// `zenarm up` (controller and both kinematics nodes in one process) and `zenarm controller`.
fn serve(
    args: ControllerArgs,
    with_kinematics: bool,
    run_demo: bool,
    bridge: Option<UdpArgs>,
    pendant_at: Option<std::net::SocketAddr>,
) -> Result<()> {
    use zenarm_nodes::kinematics_node::{self, SolverKind};
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let ControllerArgs {
        listen,
        connect,
        zenoh_config,
        public_listen,
        state_rate_hz,
        lookahead_ms,
        no_realtime,
        record: record_to,
    } = args;
    if !(lookahead_ms.is_finite() && (1.0..=60_000.0).contains(&lookahead_ms)) {
        bail!("--lookahead-ms must be in [1, 60000], got {lookahead_ms}");
    }
    if !(state_rate_hz.is_finite() && state_rate_hz > 0.0 && state_rate_hz <= 1000.0) {
        bail!("--state-rate-hz must be in (0, 1000], got {state_rate_hz}");
    }
    if zenoh_config.is_some() && !(listen.is_empty() && connect.is_empty()) {
        bail!("give either --zenoh-config or --listen/--connect, not both");
    }
    let listen = if listen.is_empty() && zenoh_config.is_none() { vec![DEFAULT_LISTEN.to_string()] } else { listen };
    let net = NetConfig { listen: listen.clone(), connect: connect.clone(), config_file: zenoh_config.clone() };
    let public = public_listen.map(|ep| NetConfig { listen: vec![ep], connect: vec![], config_file: None });
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let session = zenoh::open(net.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        let mirror = match &public {
            Some(p) => Some(zenoh::open(p.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh (public): {e}"))?),
            None => None,
        };
        let (stop, rx) = tokio::sync::watch::channel(false);
        let mut tasks = Vec::new();
        if with_kinematics {
            for kind in [SolverKind::Analytic, SolverKind::Jacobian] {
                let solver = kind.build(presets::rx60())?;
                let (s, mut rx) = (session.clone(), rx.clone());
                tasks.push(tokio::spawn(async move {
                    kinematics_node::run(s, "rx60", solver, async move {
                        let _ = rx.changed().await;
                    })
                    .await
                }));
            }
        }
        let mut bridge_addr = None;
        if let Some(b) = &bridge {
            let bound = zenarm_bridge::node::bind(b.config()?).await.map_err(|e| {
                anyhow::anyhow!(
                    "legacy UDP bridge: {e} (choose another with --udp-listen, e.g. 127.0.0.1:0, or --no-bridge)"
                )
            })?;
            bridge_addr = Some(bound.local_addr()?);
            let (s, mut brx) = (session.clone(), rx.clone());
            tasks.push(tokio::spawn(async move {
                bound
                    .run(s, async move {
                        let _ = brx.changed().await;
                    })
                    .await
                    .map_err(|e| zenarm_nodes::NodeError::Zenoh(e.to_string()))
            }));
        }
        let mut pendant_url = None;
        if let Some(addr) = pendant_at {
            let bound = pendant::bind(addr).await?;
            let at = bound.local_addr()?;
            pendant_url = Some(format!("http://{at}/"));
            if !at.ip().is_loopback() {
                println!("  warning: the pendant has no authentication: anyone who reaches {at} can move the robot");
            }
            let (s, mut prx) = (session.clone(), rx.clone());
            tasks.push(tokio::spawn(async move {
                bound
                    .run(s, "rx60", presets::rx60(), async move {
                        let _ = prx.changed().await;
                    })
                    .await
                    .map_err(|e| zenarm_nodes::NodeError::Zenoh(format!("{e:#}")))
            }));
        }
        let (s, mut crx) = (session.clone(), rx.clone());
        let opts = zenarm_nodes::controller_node::Options {
            robot: "rx60".into(),
            cfg: zenarm_controller::config::ControllerConfig::default(),
            state_rate_hz,
            realtime: !no_realtime,
            lookahead: (lookahead_ms.round() as usize).max(1),
            mirror,
        };
        tasks.push(tokio::spawn(async move {
            zenarm_nodes::controller_node::run_with(s, opts, async move {
                let _ = crx.changed().await;
            })
            .await
        }));
        let recorder = record_to.map(|path| {
            let (s, mut rrx) = (session.clone(), rx.clone());
            tokio::spawn(async move {
                record::record(&s, "rx60", &path, None, async move {
                    let _ = rrx.changed().await;
                })
                .await
            })
        });
        if with_kinematics {
            println!("zenarm up: simulated Stäubli RX60 — controller node and kinematics nodes (analytic, jacobian)");
        } else {
            println!("zenarm controller: simulated Stäubli RX60 — start kinematics nodes with `zenarm kinematics`");
        }
        match &zenoh_config {
            Some(p) => println!("  zenoh configuration {}", p.display()),
            None => {
                println!("  zenoh listening on {listen:?}, connecting to {connect:?} (multicast scouting off)");
                if let Some(ep) = listen.first() {
                    println!("  connect with endpoint {ep}");
                }
            }
        }
        if let Some(p) = &public {
            println!("  read-only state, no credentials needed, on {:?}", p.listen);
        }
        if let Some(a) = bridge_addr {
            println!("  legacy UDP bridge on {a} (the thesis's protocol; docs/bridge.md)");
        }
        if let Some(u) = &pendant_url {
            println!("  pendant: {u} (open it in a browser; docs/pendant.md)");
        }
        println!("  state: zenarm/rx60/state, commands: zenarm/rx60/cmd/<verb>, control: zenarm/rx60/cmd/lease,");
        println!("  kinematics: zenarm/rx60/kin/<solver>/{{fk,ik,ik_batch}} (docs/protocol.md); Ctrl-C stops");
        if run_demo {
            // A client session of its own, as any user's, connected over loopback.
            let client = match listen.first() {
                Some(ep) => NetConfig::connect_to(ep.clone()),
                None => bail!("--demo needs a --listen endpoint to connect to"),
            };
            let c = zenoh::open(client.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
            println!("demo: the thesis's circle test over zenoh (IK on the kinematics node)");
            match demo::circle(&c, "rx60", true).await {
                Ok(r) => demo::print(&r, false),
                Err(e) => eprintln!("demo failed: {e:#}"),
            }
            if let Some(a) = bridge_addr {
                println!("demo: the same circle as the thesis's legacy UDP client (Appendix A.1) through the bridge");
                match demo::legacy_circle(&c, "rx60", a, true).await {
                    Ok(r) => demo::print(&r, false),
                    Err(e) => eprintln!("legacy demo failed: {e:#}"),
                }
            }
            let _ = c.close().await;
            println!("still serving; Ctrl-C stops");
        }
        let _ = tokio::signal::ctrl_c().await;
        let _ = stop.send(true);
        if let Some(r) = recorder {
            if let Ok(Err(e)) = r.await {
                eprintln!("recording failed: {e:#}");
            }
        }
        for t in tasks {
            if let Ok(Err(e)) = t.await {
                eprintln!("node ended with: {e}");
            }
        }
        Ok(())
    })
}

fn demo_circle(connect: Option<String>, zenoh_config: Option<PathBuf>, json: bool) -> Result<()> {
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let net = match zenoh_config {
        Some(p) => NetConfig { listen: vec![], connect: vec![], config_file: Some(p) },
        None => NetConfig::connect_to(connect.unwrap_or_else(|| DEFAULT_LISTEN.to_string())),
    };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let s = zenoh::open(net.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        let r = demo::circle(&s, "rx60", !json).await;
        let _ = s.close().await;
        demo::print(&r?, json);
        Ok(())
    })
}

fn legacy_circle(udp: std::net::SocketAddr, connect: Option<String>, json: bool) -> Result<()> {
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let net = NetConfig::connect_to(connect.unwrap_or_else(|| DEFAULT_LISTEN.to_string()));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let s = zenoh::open(net.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        let r = demo::legacy_circle(&s, "rx60", udp, !json).await;
        let _ = s.close().await;
        demo::print(&r?, json);
        Ok(())
    })
}

fn bridge_udp(udp: &UdpArgs, connect: Option<String>, zenoh_config: Option<PathBuf>) -> Result<()> {
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let net = match zenoh_config {
        Some(p) => NetConfig { listen: vec![], connect: vec![], config_file: Some(p) },
        None => NetConfig::connect_to(connect.unwrap_or_else(|| DEFAULT_LISTEN.to_string())),
    };
    let cfg = udp.config()?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let s = zenoh::open(net.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        let bound = zenarm_bridge::node::bind(cfg).await?;
        println!("legacy UDP bridge on {} → zenarm/rx60 (docs/bridge.md); Ctrl-C stops", bound.local_addr()?);
        bound
            .run(s, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await?;
        Ok(())
    })
}

fn kinematics_node(
    robot: &RobotArgs,
    solver: &str,
    name: Option<String>,
    listen: Vec<String>,
    connect: Vec<String>,
    zenoh_config: Option<PathBuf>,
) -> Result<()> {
    use zenarm_nodes::kinematics_node::{self, SolverKind};
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let model = robot.load()?;
    let key_name = name.unwrap_or_else(|| robot.robot.to_ascii_lowercase());
    if !zenarm_wire::keys::valid_name(&key_name) {
        bail!("robot name `{key_name}` is not a key-expression chunk: use letters, digits, - and _ (set --name)");
    }
    let kind = SolverKind::parse(solver).context("unknown solver")?;
    let solver = kind.build(model)?;
    let listen = if listen.is_empty() && zenoh_config.is_none() { vec![DEFAULT_LISTEN.to_string()] } else { listen };
    let net = NetConfig { listen: listen.clone(), connect: connect.clone(), config_file: zenoh_config.clone() };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let session = zenoh::open(net.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        let name = solver.name();
        match &zenoh_config {
            Some(p) => println!("kinematics node `{name}` for {key_name}, zenoh config {}", p.display()),
            None => {
                println!("kinematics node `{name}` for {key_name}: listening on {listen:?}, connecting to {connect:?}")
            }
        }
        println!("  ask zenarm/{key_name}/kin/{name}/ik (or kin/*/ik for every solver); Ctrl-C stops");
        kinematics_node::run(session, &key_name, solver, async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
        Ok(())
    })
}

fn main() -> std::process::ExitCode {
    // Errors in words, with their causes — never a backtrace (whatever RUST_BACKTRACE says).
    match run_cli() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run_cli() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Fk { robot, joints, rad, json } => fk(&robot, &joints, rad, json),
        Command::Workspace { robot, point_mm, json } => workspace(&robot, &point_mm, json),
        Command::Ik { robot, pose, current, nearest, solver, json } => {
            ik(&robot, &pose, current.as_deref(), nearest, &solver, json)
        }
        Command::Model { robot } => {
            print!("{}", robot.load()?.to_toml_string()?);
            Ok(())
        }
        Command::Sim { json } => sim::run(json),
        Command::Up { node, demo, udp, no_bridge, pendant_addr, no_pendant } => {
            // The legacy protocol has no authentication: not beside a secure zenoh
            // configuration unless asked for by address.
            let secure_default = node.zenoh_config.is_some() && udp.udp_listen.is_none();
            if secure_default && !no_bridge {
                println!(
                    "legacy UDP bridge off under --zenoh-config (it has no authentication); --udp-listen starts it"
                );
            }
            // The pendant acts with the controller's own session, past zenoh's access
            // control: likewise only when asked for under a secure configuration.
            let pendant_at = match (pendant_addr, no_pendant) {
                (_, true) => None,
                (Some(a), false) => Some(a),
                (None, false) if node.zenoh_config.is_some() => {
                    println!(
                        "browser pendant off under --zenoh-config (it has no authentication); --pendant-addr starts it"
                    );
                    None
                }
                (None, false) => Some(pendant::DEFAULT_ADDR.parse()?),
            };
            serve(node, true, demo, (!no_bridge && !secure_default).then_some(udp), pendant_at)
        }
        Command::Controller { node } => serve(node, false, false, None, None),
        Command::Pendant { pendant_addr, at } => with_session(at, move |s| async move {
            let bound = pendant::bind(pendant_addr).await?;
            println!("pendant: http://{}/ (Ctrl-C stops)", bound.local_addr()?);
            bound
                .run(s, "rx60", presets::rx60(), async {
                    let _ = tokio::signal::ctrl_c().await;
                })
                .await
        }),
        Command::Netem { protocol, link } => netem(&protocol, &link),
        Command::Status { at, once, json } => robot_command(at, robot::Robot::Status { once, json }),
        Command::Power { state, at } => robot_command(at, robot::Robot::Power(state == "on")),
        Command::Home { at } => robot_command(at, robot::Robot::Home),
        Command::Mode { mode, at } => robot_command(at, robot::Robot::Mode(mode)),
        Command::Reset { at } => robot_command(at, robot::Robot::Reset),
        Command::Estop { release, at } => robot_command(at, robot::Robot::Estop { release }),
        Command::MoveJ { joints, speed, at } => robot_command(at, robot::Robot::MoveJ { joints, speed }),
        Command::MoveL { pose, speed_mm_s, at } => robot_command(at, robot::Robot::MoveL { pose, speed_mm_s }),
        Command::Stop { at } => robot_command(at, robot::Robot::Stop),
        Command::Record { file, seconds, robot, at } => {
            if !zenarm_wire::keys::valid_name(&robot) {
                bail!("--robot: `{robot}` is not a valid name");
            }
            with_session(at, move |s| async move {
                record::record(&s, &robot, &file, seconds, async {
                    let _ = tokio::signal::ctrl_c().await;
                })
                .await
            })
        }
        Command::Recover { broken, out } => record::recover(&broken, &out),
        Command::Jog { axis, speed_mm_s, speed_deg_s, seconds, at } => with_session(at, move |s| async move {
            jog::run(&s, "rx60", axis.as_deref(), speed_mm_s, speed_deg_s, seconds).await
        }),
        Command::Replay { file, robot, speed, at } => {
            if !zenarm_wire::keys::valid_name(&robot) {
                bail!("--robot: `{robot}` is not a valid name");
            }
            with_session(at, move |s| async move { record::replay(&s, &file, &robot, speed).await })
        }
        Command::Run { file, check, offline, joints, mode, solver, json, at } => {
            if offline {
                let q = joints.unwrap_or_else(|| zenarm_controller::sim::START_JOINTS.map(f64::to_degrees).to_vec());
                return program::check_offline(&file, &q, mode == "t1", &solver, json);
            }
            with_session(at, move |s| async move { program::run(&s, "rx60", &file, check, json).await })
        }
        Command::Demo { which: DemoCommand::LegacyCircle { udp, connect, json } } => legacy_circle(udp, connect, json),
        Command::Bridge { which: BridgeCommand::Udp { udp, connect, zenoh_config } } => {
            bridge_udp(&udp, connect, zenoh_config)
        }
        Command::Demo { which: DemoCommand::Circle { connect, zenoh_config, json } } => {
            demo_circle(connect, zenoh_config, json)
        }
        Command::Kinematics { robot, solver, name, listen, connect, zenoh_config } => {
            kinematics_node(&robot, &solver, name, listen, connect, zenoh_config)
        }
        Command::Robots => {
            for n in presets::NAMES {
                if let Some(m) = presets::by_name(n) {
                    println!("{n:8} {}", m.name());
                }
            }
            Ok(())
        }
    }
}
