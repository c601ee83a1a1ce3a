//! The command line's arguments: every command, its flags and their enumerations.
//!
//! Over 500 lines: every command's arguments in one place, each a few lines of clap
//! attributes with its help text.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use zenarm_kinematics::{RobotModel, model::presets};

use crate::pendant;

/// An IK solver of the library or a kinematics node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum SolverArg {
    /// The closed form (a spherical wrist: RX60 class and OPW arms; or three parallel axes: UR family).
    Analytic,
    /// Damped least squares (any chain).
    Jacobian,
}

impl SolverArg {
    /// The solver's name, as in the key expressions.
    pub fn name(self) -> &'static str {
        match self {
            SolverArg::Analytic => "analytic",
            SolverArg::Jacobian => "jacobian",
        }
    }
}

/// `zenarm ik --solver`: one solver, or both side by side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum IkSolverArg {
    /// The closed form.
    Analytic,
    /// Damped least squares.
    Jacobian,
    /// Both, side by side.
    All,
}

/// An operating mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ModeArg {
    /// Manual reduced speed (enabling device, 250 mm/s).
    T1,
    /// Automatic (door closed, light curtain clear).
    Auto,
}

impl ModeArg {
    /// The mode on the wire.
    pub fn msg(self) -> zenarm_wire::msg::ModeMsg {
        match self {
            ModeArg::T1 => zenarm_wire::msg::ModeMsg::T1,
            ModeArg::Auto => zenarm_wire::msg::ModeMsg::Auto,
        }
    }
}

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum OnOff {
    /// On.
    On,
    /// Off.
    Off,
}

/// A transport of the impairment proxy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ProtocolArg {
    /// TCP (zenoh's default).
    Tcp,
    /// UDP (the legacy protocol, zenoh over UDP).
    Udp,
}

/// A robot name: a key-expression chunk.
fn robot_name(s: &str) -> std::result::Result<String, String> {
    if zenarm_wire::keys::valid_name(s) {
        Ok(s.to_string())
    } else {
        Err(format!("`{s}` is not a robot name: 1 to 64 letters, digits, `-` and `_`"))
    }
}

#[derive(Parser)]
#[command(
    name = "zenarm",
    version,
    about = "zenarm — an open controller for 6-axis arms (simulated Stäubli RX60 by default)",
    after_help = "Exit status (every command): 0 done; 1 the command failed — refused by the controller, \
an unreachable pose, a program's check, a run aborted or stopped, no controller or node answering, a \
file that does not load; 2 the command line is wrong — an unknown command or flag, a value that does not \
parse, the wrong number of values; 74 standard output could not be written (a full disk); 141 standard \
output was closed (a pipe's reader left). docs/protocol.md, \"From the command line\"."
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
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
        #[arg(long, value_enum, default_value_t = IkSolverArg::Analytic)]
        solver: IkSolverArg,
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
    /// Registration from measurements: the tool by pivoting, the robot's base in a cell, a
    /// user frame from three points (docs/calibration.md).
    Register {
        #[command(subcommand)]
        what: RegisterCommand,
    },
    /// List the drives on a fieldbus: `zenarm drives ethercat:<interface>` discovers the
    /// EtherCAT SubDevices (name, identity, state) without configuring them.
    Drives {
        /// `ethercat:<interface>` (raw sockets need root or CAP_NET_RAW).
        spec: zenarm_ethercat::DriveSpec,
        /// Print JSON lines.
        #[arg(long)]
        json: bool,
    },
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
        /// A host name the pendant may be reached by besides its address and the loopback
        /// names (repeat; `name` or `name:port`): requests naming other hosts are refused.
        #[arg(long = "pendant-host")]
        pendant_hosts: Vec<String>,
        /// The directory of the pendant's program view (its `.ngc` files).
        #[arg(long, default_value = pendant::DEFAULT_PROGRAMS_DIR)]
        pendant_programs: std::path::PathBuf,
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
        /// A host name the pendant may be reached by (repeat), as for `up`.
        #[arg(long = "pendant-host")]
        pendant_hosts: Vec<String>,
        /// The directory of the pendant's program view (its `.ngc` files).
        #[arg(long, default_value = pendant::DEFAULT_PROGRAMS_DIR)]
        pendant_programs: std::path::PathBuf,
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
        /// Every robot on the network (each controller's state heard within 0.6 s), once.
        #[arg(long, conflicts_with = "once")]
        all: bool,
    },
    /// Power the drives on or off.
    Power {
        /// on or off.
        #[arg(value_enum)]
        state: OnOff,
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
        #[arg(value_enum)]
        mode: ModeArg,
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Clear a latched stop once its cause is gone.
    Reset {
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Set the simulated safety inputs (the simulated safety I/O's panel, `io/sim`): the
    /// enabling device, the cage door, the light curtain. A real safety I/O has switches.
    Io {
        /// The enabling device: enabled, released or panic.
        #[arg(long, value_enum)]
        enabling: Option<EnablingArg>,
        /// The cage door: closed or open.
        #[arg(long, value_enum)]
        door: Option<DoorArg>,
        /// The light curtain: clear or interrupted.
        #[arg(long, value_enum)]
        curtain: Option<CurtainArg>,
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
        #[arg(long = "as", default_value = "replay", value_parser = robot_name)]
        name: String,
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
        #[arg(long, value_enum, default_value_t = ModeArg::T1, requires = "offline")]
        mode: ModeArg,
        /// With --offline: the IK solver (analytic or jacobian).
        #[arg(long, value_enum, default_value_t = SolverArg::Analytic, requires = "offline")]
        solver: SolverArg,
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
        #[arg(value_enum)]
        protocol: ProtocolArg,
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
    /// Run the simulated safety I/O alone: publishes the safety inputs on
    /// `zenarm/<robot>/io/safety` every 20 ms, changed through `io/sim` (until Ctrl-C).
    SafetyIo {
        #[command(flatten)]
        at: ConnectArgs,
    },
    /// Run a kinematics node: FK, IK and batch IK queryables on zenoh (until Ctrl-C).
    Kinematics {
        #[command(flatten)]
        robot: RobotArgs,
        /// Solver: analytic (closed form) or jacobian (iterative).
        #[arg(long, value_enum, default_value_t = SolverArg::Analytic)]
        solver: SolverArg,
        /// Robot name in the key expressions (default: the --robot preset's name).
        #[arg(long)]
        name: Option<String>,
        /// This replica's instance name among the nodes of its solver (default
        /// `p<pid>-<random>`): its own key and liveliness token (docs/network.md, replicas).
        #[arg(long)]
        instance: Option<String>,
        /// More robots this node serves, as name=preset (repeat): a node may load several
        /// models, each under its own key space (`zenarm/<name>/kin/…`).
        #[arg(long = "also", value_parser = crate::cell::member)]
        also: Vec<crate::cell::Member>,
        /// zenoh endpoints to listen on (default tcp/127.0.0.1:7447; loopback only).
        #[arg(long)]
        listen: Vec<String>,
        /// zenoh endpoints to connect to (e.g. the controller PC: tcp/192.168.0.10:7447).
        #[arg(long)]
        connect: Vec<String>,
        /// A zenoh configuration file instead of --listen/--connect.
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        #[command(flatten)]
        tls: TlsArgs,
    },
    /// Run a cell of several robots in simulation on loopback: a zenoh router, and for each
    /// robot a controller and a kinematics node, each its own process and a client of the
    /// router (docs/deploy.md). `--demo` draws every robot's circle at once and prints the
    /// cell's figures (until Ctrl-C without it).
    Cell {
        /// The router's endpoint (loopback by default).
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        listen: String,
        /// A robot of the cell as name=preset (repeat; default rx60-a=rx60, rx60-b=rx60,
        /// puma-c=puma560).
        #[arg(long = "robot", value_parser = crate::cell::member)]
        robots: Vec<crate::cell::Member>,
        /// Every robot's circle at the same time, the figures, and the end.
        #[arg(long)]
        demo: bool,
        /// The figures as JSON.
        #[arg(long, requires = "demo")]
        json: bool,
        /// The controllers' loops at normal priority (see `zenarm controller --no-realtime`).
        #[arg(long)]
        no_realtime: bool,
        /// One kinematics process serves every robot (it loads every model) instead of one
        /// per robot.
        #[arg(long)]
        shared_kinematics: bool,
    },
    /// Run a zenoh router (zenoh's own router mode, in this process): every node and
    /// client of a deployment connects to it as a zenoh client and it carries their
    /// traffic (docs/deploy.md). Multicast scouting off; loopback unless told (until Ctrl-C).
    Router {
        /// zenoh endpoints to listen on (default tcp/127.0.0.1:7447).
        #[arg(long)]
        listen: Vec<String>,
        /// A zenoh configuration file instead of --listen (e.g. config/router/router.json5).
        #[arg(long, conflicts_with = "listen")]
        zenoh_config: Option<PathBuf>,
        #[command(flatten)]
        tls: TlsArgs,
    },
    /// Write the certificates of a TLS deployment into DIR: a certificate authority of its
    /// own (ca.pem, ca.key), a listener's certificate for the given hosts (server.pem,
    /// server.key) and a client's for mutual TLS (client.pem, client.key) — keys readable by
    /// their owner only. Copy the directory to each machine (docs/deploy.md, "TLS").
    Certs {
        /// The directory (created; existing files are not overwritten).
        dir: PathBuf,
        /// A name or IP address the listeners are reached by (repeat; default 127.0.0.1 and
        /// localhost).
        #[arg(long = "host")]
        hosts: Vec<String>,
        /// Days the certificates are valid.
        #[arg(long, default_value_t = 365)]
        days: u32,
    },
    /// Run the controller on the simulated RX60 in real time through the thesis's circle test.
    Sim {
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
pub(crate) enum DemoCommand {
    /// The thesis's circle test (Appendix A.1) over zenoh: approach by `move_linear`, then
    /// 600 Cartesian set-points every 20 ms on `stream/pose`, IK on the kinematics node.
    Circle {
        #[command(flatten)]
        at: ConnectArgs,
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
        /// The controller (to prepare the robot and measure the circle).
        #[command(flatten)]
        at: ConnectArgs,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
pub(crate) enum BridgeCommand {
    /// The thesis's legacy UDP protocol onto the controller (docs/bridge.md), until Ctrl-C.
    Udp {
        #[command(flatten)]
        udp: UdpArgs,
        #[command(flatten)]
        at: ConnectArgs,
    },
}

/// `zenarm io --enabling`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum EnablingArg {
    /// Middle position: motion allowed in T1.
    Enabled,
    /// Let go.
    Released,
    /// Squeezed through.
    Panic,
}

/// `zenarm io --door`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum DoorArg {
    /// Closed (interlock made).
    Closed,
    /// Open.
    Open,
}

/// `zenarm io --curtain`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum CurtainArg {
    /// Nothing in it.
    Clear,
    /// Interrupted.
    Interrupted,
}

#[derive(Args)]
pub(crate) struct ConnectArgs {
    /// The controller's zenoh endpoint (default tcp/127.0.0.1:7447).
    #[arg(long)]
    pub connect: Option<String>,
    /// A zenoh configuration file (e.g. config/secure/operator.json5).
    #[arg(long, conflicts_with = "connect")]
    pub zenoh_config: Option<PathBuf>,
    /// The robot: its name in the key expressions (`zenarm/<robot>/…`).
    #[arg(long, default_value = "rx60", value_parser = robot_name)]
    pub robot: String,
    #[command(flatten)]
    pub tls: TlsArgs,
}

/// TLS on every zenoh link (docs/deploy.md, "TLS").
#[derive(Args, Clone, Default)]
pub(crate) struct TlsArgs {
    /// The deployment's certificates (`zenarm certs <DIR>` writes them): every `tcp/`
    /// endpoint becomes `tls/` on the same address and port, and each peer's certificate
    /// must chain to the directory's ca.pem.
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
    /// Mutual TLS: listeners accept only clients that present a certificate of the CA;
    /// clients present the directory's client.pem.
    #[arg(long, requires = "tls")]
    pub mtls: bool,
}

impl TlsArgs {
    /// The TLS of these flags, if any.
    pub fn get(&self) -> Option<zenarm_client::net::Tls> {
        self.tls.clone().map(|dir| zenarm_client::net::Tls { dir, mtls: self.mtls })
    }
}

#[derive(Args)]
pub(crate) struct NetemArgs {
    /// Where clients connect (loopback).
    #[arg(long)]
    pub listen: std::net::SocketAddr,
    /// Where traffic goes (loopback).
    #[arg(long)]
    pub upstream: std::net::SocketAddr,
    /// One-way delay (ms).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// Jitter (± ms, uniform).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    /// Loss probability (UDP: dropped; TCP: stalled for --tcp-stall-ms).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    pub loss: f64,
    /// Datagrams or chunks taken by each loss.
    #[arg(long, default_value_t = 1)]
    pub burst: usize,
    /// How long a lost TCP chunk stalls (ms).
    #[arg(value_parser = finite, long, default_value_t = 200.0)]
    pub tcp_stall_ms: f64,
    /// Bandwidth cap (kbit/s).
    #[arg(long)]
    pub bandwidth_kbps: Option<u64>,
    /// Reordering probability (UDP).
    #[arg(value_parser = finite, long, default_value_t = 0.0)]
    pub reorder: f64,
    /// An outage window `start_ms:end_ms` from the start (repeat).
    #[arg(long)]
    pub outage: Vec<String>,
    /// A flapping link `up_ms:down_ms`.
    #[arg(long)]
    pub flap: Option<String>,
    /// Seed of the impairment decisions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Args, Clone)]
pub(crate) struct UdpArgs {
    /// UDP address of the legacy bridge (default 127.0.0.1:25000; port 0 picks a free one).
    /// The legacy protocol has no authentication: under `--zenoh-config` `zenarm up` starts
    /// the bridge only when this is given.
    #[arg(long)]
    pub udp_listen: Option<std::net::SocketAddr>,
    /// A client address allowed besides loopback (repeat; needed to listen on a non-loopback address).
    #[arg(long = "allow")]
    pub allow: Vec<std::net::IpAddr>,
    /// Send replies to this port of the client instead of its source port (the thesis's client: 30000).
    #[arg(long)]
    pub reply_port: Option<u16>,
}

impl UdpArgs {
    pub fn config(&self, robot: &str) -> Result<zenarm_bridge::node::BridgeConfig> {
        let m = presets::rx60();
        let limits: [(f64, f64); 6] = std::array::from_fn(|k| (m.joints()[k].limits.min, m.joints()[k].limits.max));
        let margin = zenarm_controller::config::ControllerConfig::default().soft_limit_margin_deg;
        let mut session = zenarm_bridge::session::SessionConfig::for_limits(limits, margin);
        session.allow = self.allow.clone();
        Ok(zenarm_bridge::node::BridgeConfig {
            robot: robot.into(),
            listen: self
                .udp_listen
                .unwrap_or(std::net::SocketAddr::from(([127, 0, 0, 1], zenarm_bridge::frame::DEFAULT_PORT))),
            reply_port: self.reply_port,
            session,
        })
    }
}

#[derive(Args)]
pub(crate) struct ControllerArgs {
    /// The built-in robot to simulate: rx60 (default), rx60l, puma560, kr6r700, irb2400,
    /// m10ia, tx2-60, ur5e, ur10e (`zenarm robots`).
    #[arg(long, default_value = "rx60")]
    pub robot: String,
    /// The robot's name in the key expressions (`zenarm/<name>/…`; default: the --robot).
    #[arg(long, value_parser = robot_name)]
    pub name: Option<String>,
    /// Do not run the simulated safety I/O (a real safety I/O publishes `io/safety`;
    /// until it does, and whenever it falls silent, the robot may not move).
    #[arg(long)]
    pub no_sim_safety_io: bool,
    /// zenoh endpoints to listen on (default tcp/127.0.0.1:7447).
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to (e.g. a router or the kinematics PC).
    #[arg(long)]
    pub connect: Vec<String>,
    /// A zenoh configuration file instead of --listen/--connect (e.g.
    /// config/secure/controller.json5: authentication and access control).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Also publish the state, read-only, on this unauthenticated endpoint (beside a secure
    /// --zenoh-config), e.g. tcp/127.0.0.1:7446.
    #[arg(long)]
    pub public_listen: Option<String>,
    /// State publication rate (Hz).
    #[arg(value_parser = finite, long, default_value_t = 50.0)]
    pub state_rate_hz: f64,
    /// Look-ahead of the remote-IK pipeline (ms of motion solved ahead; it must cover the
    /// worst round trip to the kinematics node: docs/network.md).
    #[arg(value_parser = finite, long, default_value_t = 200.0)]
    pub lookahead_ms: f64,
    /// Run the control thread at normal priority (no SCHED_FIFO, no locked memory): for
    /// shared machines and tests; the loop's jitter is then the scheduler's.
    #[arg(long)]
    pub no_realtime: bool,
    /// Record into this MCAP file while serving (docs/recording.md), on the controller's
    /// own session: everything published to it too.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// The drives: `sim` (the simulated servos, default) or `ethercat:<interface>[,csv]`,
    /// CiA 402 drives on an EtherCAT bus in CSP (or CSV) mode (docs/ethercat.md).
    #[arg(long, default_value = "sim")]
    pub drives: zenarm_ethercat::DriveSpec,
    #[command(flatten)]
    pub tls: TlsArgs,
}

#[derive(Args)]
pub(crate) struct RobotArgs {
    /// Built-in robot: rx60 (default), rx60l, puma560, kr6r700, irb2400, m10ia, tx2-60, ur5e, ur10e (`zenarm robots`).
    #[arg(long, default_value = "rx60", conflicts_with_all = ["model", "urdf"])]
    pub robot: String,
    /// A TOML model file instead of a built-in robot.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// A URDF file instead of a built-in robot.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// With --urdf: the tip link of the chain (default: the only leaf link).
    #[arg(long, requires = "urdf")]
    pub tip: Option<String>,
}

impl RobotArgs {
    pub fn load(&self) -> Result<RobotModel> {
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
            None => {
                bail!("unknown robot `{}`: choose one of {} (see `zenarm robots`)", self.robot, presets::ALL.join(", "))
            }
        }
    }
}

/// A number on the command line, which must be finite: a NaN or an infinity would reach the
/// controller as JSON `null`, which the wire refuses.
pub(crate) fn finite(s: &str) -> std::result::Result<f64, String> {
    let x: f64 = s.trim().parse().map_err(|e| format!("`{s}` is not a number ({e})"))?;
    if x.is_finite() { Ok(x) } else { Err(format!("`{s}` is not a finite number")) }
}

#[derive(Subcommand)]
pub(crate) enum RegisterCommand {
    /// The tool tip on the flange: joint readings (a CSV, one pose a line, degrees unless
    /// --rad) with the tip held at one fixed point, at least 4 poses tilted about two axes.
    Pivot {
        #[command(flatten)]
        robot: RobotArgs,
        /// The joint readings.
        file: PathBuf,
        /// The readings are in radians.
        #[arg(long)]
        rad: bool,
        /// Write the model with the registered tool to this TOML file.
        #[arg(long)]
        write_model: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The robot's base in a cell: points as the robot reports them and as the cell (a
    /// tracker) measures them, `x y z x' y' z'` (mm) a line, at least 3 not on one line.
    Base {
        #[command(flatten)]
        robot: RobotArgs,
        /// The matched points.
        file: PathBuf,
        /// Write the model with the registered base to this TOML file.
        #[arg(long)]
        write_model: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// A user (work-object) frame from three taught points (mm): its origin, a point on its
    /// x axis, a point in its xy plane.
    Frame {
        /// origin x y z, x-axis point x y z, plane point x y z (mm).
        #[arg(value_parser = finite, allow_negative_numbers = true, num_args = 9, required = true,
              value_names = ["OX", "OY", "OZ", "XX", "XY", "XZ", "PX", "PY", "PZ"])]
        points_mm: Vec<f64>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}
