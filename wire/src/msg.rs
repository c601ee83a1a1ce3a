//! The messages. Every message carries `v` (its version); unknown fields are rejected.
//! Units: metres, radians, seconds unless a field name says otherwise.

use serde::{Deserialize, Serialize};
use zenarm_kinematics::ik::{IkOptions, IkResult, IkStatus, Rejection, TargetFrame};
use zenarm_kinematics::rotation::unit_quaternion;
use zenarm_kinematics::transform::{Pose, from_isometry, to_isometry};

use crate::codec::{DecodeError, Message};

/// The version of every message defined here.
pub const VERSION: u32 = 1;

/// Most poses in one batch request (a larger request is refused, not queued).
pub const MAX_BATCH: usize = 10_000;

fn v1() -> u32 {
    VERSION
}

/// An optional number which, when present, must be a number: `null` is refused. serde_json
/// writes a NaN or an infinity as `null`; read as "not given", a NaN speed would move the
/// robot at the default speed. Fields using it are left out when `None`.
fn number_if_present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    f64::deserialize(d).map(Some)
}

/// A pose: position (m) and unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseMsg {
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation as a unit quaternion, w first.
    pub quaternion_wxyz: [f64; 4],
}

impl PoseMsg {
    /// The message of a pose.
    pub fn from_pose(p: &Pose) -> Self {
        let iso = to_isometry(p);
        let t = iso.translation.vector;
        let q = iso.rotation;
        Self { position_m: [t.x, t.y, t.z], quaternion_wxyz: [q.w, q.i, q.j, q.k] }
    }

    /// The pose, checking that every number is finite and the quaternion has unit norm
    /// (within 1e-6; it is then normalised).
    ///
    /// # Example
    /// ```
    /// use zenarm_wire::msg::PoseMsg;
    /// let ok = PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] };
    /// assert!(ok.to_pose().is_ok());
    /// let bad = PoseMsg { quaternion_wxyz: [0.9, 0.1, 0.0, 0.0], ..ok };
    /// assert!(bad.to_pose().unwrap_err().to_string().contains("unit"));
    /// ```
    pub fn to_pose(&self) -> Result<Pose, DecodeError> {
        if !self.position_m.iter().all(|v| v.is_finite()) {
            return Err(DecodeError::Invalid { field: "position_m".into(), message: "not finite".into() });
        }
        let [w, x, y, z] = self.quaternion_wxyz;
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !n.is_finite() || (n - 1.0).abs() > 1e-6 {
            return Err(DecodeError::Invalid {
                field: "quaternion_wxyz".into(),
                message: format!("must be a unit quaternion (norm {n})"),
            });
        }
        let q = unit_quaternion(w / n, x / n, y / n, z / n)
            .map_err(|e| DecodeError::Invalid { field: "quaternion_wxyz".into(), message: e.to_string() })?;
        let [px, py, pz] = self.position_m;
        Ok(from_isometry(&nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(px, py, pz), q)))
    }
}

/// `kin/<solver>/fk` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkRequest {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// Joint values (rad / m).
    pub joints: Vec<f64>,
}

/// `kin/<solver>/fk` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkReply {
    /// Version.
    pub v: u32,
    /// The node's solver name.
    pub solver: String,
    /// Flange pose.
    pub flange: PoseMsg,
    /// TCP pose (flange · tool).
    pub tcp: PoseMsg,
    /// Time spent computing (µs).
    pub time_us: f64,
}

/// Options of an IK request (every field optional).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkOptionsMsg {
    /// `flange` (default) or `tcp`.
    pub frame: Option<TargetFrame>,
    /// Never change shoulder/elbow/wrist configuration from `current`.
    pub keep_configuration: bool,
    /// Outside the workspace, answer for the nearest reachable point.
    pub nearest_reachable: bool,
    /// Per-joint weights of the selection distance.
    pub weights: Option<Vec<f64>>,
    /// Position tolerance (m).
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub position_tolerance_m: Option<f64>,
    /// Orientation tolerance (rad).
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub orientation_tolerance_rad: Option<f64>,
    /// Time budget of iterative solvers (ms).
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub time_budget_ms: Option<f64>,
    /// Seed of the iterative solver's restarts.
    pub seed: Option<u64>,
}

impl IkOptionsMsg {
    /// The library's options.
    pub fn to_options(&self) -> IkOptions {
        let d = IkOptions::default();
        IkOptions {
            frame: self.frame.unwrap_or(d.frame),
            weights: self.weights.clone(),
            keep_configuration: self.keep_configuration,
            nearest_reachable: self.nearest_reachable,
            position_tolerance: self.position_tolerance_m.unwrap_or(d.position_tolerance),
            orientation_tolerance: self.orientation_tolerance_rad.unwrap_or(d.orientation_tolerance),
            time_budget_s: self.time_budget_ms.map_or(d.time_budget_s, |ms| ms * 1e-3),
            seed: self.seed.unwrap_or(d.seed),
        }
    }
}

/// `kin/<solver>/ik` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkRequest {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// Target pose.
    pub pose: PoseMsg,
    /// The current joints (the selection picks the solution nearest them).
    pub current: Vec<f64>,
    /// Options.
    #[serde(default)]
    pub options: IkOptionsMsg,
}

/// The outcome of an IK solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum IkStatusMsg {
    /// Within tolerance.
    Exact,
    /// Misses by these residuals.
    Approximate {
        /// Position residual (m).
        position_error_m: f64,
        /// Orientation residual (rad).
        orientation_error_rad: f64,
    },
    /// Outside the workspace.
    Unreachable {
        /// Distance from the workspace (m).
        distance_m: f64,
    },
    /// Solutions exist but none may be chosen.
    NoAdmissible {
        /// `joint-limits` or `configuration`.
        reason: Rejection,
    },
    /// The request was malformed.
    InvalidInput {
        /// What was wrong.
        message: String,
    },
}

impl IkStatusMsg {
    /// The message of a status.
    pub fn from_status(s: &IkStatus) -> Self {
        match s {
            IkStatus::Exact => Self::Exact,
            IkStatus::Approximate { position_error, orientation_error } => {
                Self::Approximate { position_error_m: *position_error, orientation_error_rad: *orientation_error }
            }
            IkStatus::Unreachable { distance } => Self::Unreachable { distance_m: *distance },
            IkStatus::NoAdmissible(r) => Self::NoAdmissible { reason: *r },
            IkStatus::InvalidInput(m) => Self::InvalidInput { message: m.clone() },
            other => Self::InvalidInput { message: format!("{other:?}") },
        }
    }
}

/// One solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolutionMsg {
    /// Joint values.
    pub joints: Vec<f64>,
    /// Named configuration, e.g. `front/up/noflip`.
    pub configuration: Option<String>,
    /// All joints within limits.
    pub within_limits: bool,
    /// FK position residual (m).
    pub position_error_m: f64,
    /// FK orientation residual (rad).
    pub orientation_error_rad: f64,
}

/// `kin/<solver>/ik` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkReply {
    /// Version.
    pub v: u32,
    /// The node's solver name.
    pub solver: String,
    /// Outcome.
    pub status: IkStatusMsg,
    /// All solutions found.
    pub solutions: Vec<SolutionMsg>,
    /// Index of the chosen one.
    pub chosen: Option<usize>,
    /// Iterations (iterative solvers).
    pub iterations: u32,
    /// Solve time (µs).
    pub time_us: f64,
}

impl IkReply {
    /// The reply of a library result.
    pub fn from_result(r: &IkResult, time_us: f64) -> Self {
        Self {
            v: VERSION,
            solver: r.solver.to_string(),
            status: IkStatusMsg::from_status(&r.status),
            solutions: r
                .solutions
                .iter()
                .map(|s| SolutionMsg {
                    joints: s.joints.to_vec(),
                    configuration: s.configuration.map(|c| c.to_string()),
                    within_limits: s.within_limits,
                    position_error_m: s.position_error,
                    orientation_error_rad: s.orientation_error,
                })
                .collect(),
            chosen: r.chosen,
            iterations: r.iterations,
            time_us,
        }
    }

    /// The chosen joints.
    pub fn chosen_joints(&self) -> Option<&[f64]> {
        self.chosen.and_then(|i| self.solutions.get(i)).map(|s| s.joints.as_slice())
    }
}

/// `kin/<solver>/ik_batch` request: many poses, solved in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkBatchRequest {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// Target poses (at most [`MAX_BATCH`]).
    pub poses: Vec<PoseMsg>,
    /// Joints to start from.
    pub seed: Vec<f64>,
    /// When true (default), each pose is seeded with the previous pose's answer — a path.
    #[serde(default = "yes")]
    pub chain: bool,
    /// Options for every pose.
    #[serde(default)]
    pub options: IkOptionsMsg,
}

fn yes() -> bool {
    true
}

/// One pose of a batch: its status and the chosen joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkBatchItem {
    /// Outcome.
    pub status: IkStatusMsg,
    /// The chosen joints, if any.
    pub joints: Option<Vec<f64>>,
}

/// `kin/<solver>/ik_batch` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkBatchReply {
    /// Version.
    pub v: u32,
    /// The node's solver name.
    pub solver: String,
    /// One item per pose, in order.
    pub results: Vec<IkBatchItem>,
    /// Total solve time (µs).
    pub time_us: f64,
}

/// What kind of error a reply reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorCode {
    /// The payload could not be decoded.
    Malformed,
    /// The message version is not supported.
    WrongVersion,
    /// A value is out of range, not finite, or inconsistent.
    InvalidValue,
    /// The request is too large.
    TooLarge,
}

/// An error reply (sent with zenoh's `reply_err`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorReply {
    /// Version.
    pub v: u32,
    /// Kind of error.
    pub code: ErrorCode,
    /// What was wrong, for people.
    pub message: String,
}

impl ErrorReply {
    /// The error reply of a decode error.
    pub fn from_decode(e: &DecodeError) -> Self {
        let code = match e {
            DecodeError::TooLarge { .. } => ErrorCode::TooLarge,
            DecodeError::Malformed { .. } => ErrorCode::Malformed,
            DecodeError::WrongVersion { .. } => ErrorCode::WrongVersion,
            DecodeError::Invalid { .. } => ErrorCode::InvalidValue,
        };
        Self { v: VERSION, code, message: e.to_string() }
    }
}

macro_rules! message {
    ($($t:ident),*) => {$(
        impl Message for $t {
            const NAME: &'static str = stringify!($t);
            fn version(&self) -> u32 {
                self.v
            }
        }
    )*};
}

message!(FkRequest, FkReply, IkRequest, IkReply, IkBatchRequest, IkBatchReply, ErrorReply);

/// `cmd/lease` request: acquire, renew (heartbeat) or release the single point of control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// `acquire`, `heartbeat` or `release`.
    pub action: LeaseAction,
    /// Who asks (shown to others as "controlled by …").
    pub client: String,
    /// The lease id (heartbeat, release).
    #[serde(default)]
    pub lease: Option<u64>,
    /// How long the lease lives without a heartbeat (ms; default 500, at most 5000).
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub ttl_ms: Option<f64>,
}

/// Lease actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeaseAction {
    /// Take control.
    Acquire,
    /// Keep it.
    Heartbeat,
    /// Give it back.
    Release,
}

/// `cmd/lease` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseReply {
    /// Version.
    pub v: u32,
    /// The lease id to send with commands.
    pub lease: u64,
    /// The holder.
    pub holder: String,
    /// Time to live (ms).
    pub ttl_ms: f64,
}

/// `cmd/<verb>` request. Fields beyond `lease` are those the verb needs:
/// `power {on}`, `home`, `reset`, `mode {mode: "t1"|"auto"}`,
/// `move_joint {target, speed_fraction}`, `stop`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandRequest {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The lease id of the control holder (`stop` is accepted from anyone).
    #[serde(default)]
    pub lease: Option<u64>,
    /// `power`: on or off.
    #[serde(default)]
    pub on: Option<bool>,
    /// `mode`: `t1` or `auto`.
    #[serde(default)]
    pub mode: Option<String>,
    /// `move_joint`: target joints (rad).
    #[serde(default)]
    pub target: Option<Vec<f64>>,
    /// `move_joint`: fraction of the joint speeds, (0, 1].
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub speed_fraction: Option<f64>,
    /// `move_linear`: target flange pose.
    #[serde(default)]
    pub pose: Option<PoseMsg>,
    /// `move_linear`: path speed (mm/s).
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub speed_mm_s: Option<f64>,
    /// `select_solver`: the kinematics node to use (`analytic`, `jacobian`).
    #[serde(default)]
    pub solver: Option<String>,
}

impl Default for CommandRequest {
    fn default() -> Self {
        Self {
            v: VERSION,
            lease: None,
            on: None,
            mode: None,
            target: None,
            speed_fraction: None,
            pose: None,
            speed_mm_s: None,
            solver: None,
        }
    }
}

/// `cmd/<verb>` reply: ok, or an error with a code and a message saying what to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandReply {
    /// Version.
    pub v: u32,
    /// Accepted.
    pub ok: bool,
    /// Error code (`not-holder`, `refused`, `malformed`, `unknown-verb`, …).
    pub code: Option<String>,
    /// For people.
    pub message: Option<String>,
}

impl CommandReply {
    /// Accepted.
    pub fn ok() -> Self {
        Self { v: VERSION, ok: true, code: None, message: None }
    }

    /// Refused.
    pub fn err(code: &str, message: impl Into<String>) -> Self {
        Self { v: VERSION, ok: false, code: Some(code.into()), message: Some(message.into()) }
    }
}

/// `state` publication: the controller's snapshot plus who holds control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateMsg {
    /// Version.
    pub v: u32,
    /// The control holder, if any.
    pub holder: Option<String>,
    /// The controller snapshot (group, axes, mode, joints, velocities, reference,
    /// following errors, power, brakes, TCP, stop causes) as an object.
    pub state: serde_json::Value,
    /// The stop causes so far (time in ns, cause), oldest first.
    pub stops: Vec<(u64, serde_json::Value)>,
    /// Counters of the remote-IK pipeline.
    #[serde(default)]
    pub pipeline: Option<PipelineStats>,
}

/// Counters of the controller's remote-IK pipeline since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineStats {
    /// Cartesian motions started.
    pub motions: u64,
    /// Joint set-points consumed by the control loop.
    pub points: u64,
    /// Cycles of an active motion without a set-point (the look-ahead ran dry).
    pub starved_cycles: u64,
    /// The id of the current (or last) Cartesian motion.
    #[serde(default)]
    pub motion_id: u64,
    /// Set-points of that motion passed so far (its progress).
    #[serde(default)]
    pub motion_points: u64,
    /// That motion is held by a feed hold (`pause`), at rest on its path.
    #[serde(default)]
    pub held: bool,
    /// Round trip of the latest batch of remote IK (µs): the IK timing in recordings.
    #[serde(default)]
    pub ik_rtt_us: u64,
}

/// `io/safety` publication: the safety inputs (each message is also the heartbeat).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyIoMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// An emergency stop is pressed.
    pub estop_pressed: bool,
    /// `released`, `enabled` or `panic`.
    pub enabling: String,
    /// Light curtain clear.
    pub light_curtain_clear: bool,
    /// Cage door closed.
    pub door_closed: bool,
}

message!(LeaseRequest, LeaseReply, CommandRequest, CommandReply, StateMsg, SafetyIoMsg);

/// `stream/joints` publication: one joint set-point from the client holding control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSetpointMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The lease id of the control holder (others' set-points are dropped).
    pub lease: u64,
    /// Sequence number (increasing).
    pub seq: u64,
    /// Joint set-point (rad).
    pub joints: Vec<f64>,
}

/// `stream/pose` publication: one Cartesian (flange) set-point from the client holding
/// control; the controller solves it on the selected kinematics node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSetpointMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The lease id of the control holder (others' set-points are dropped).
    pub lease: u64,
    /// Sequence number (increasing).
    pub seq: u64,
    /// Flange pose in the base frame.
    pub pose: PoseMsg,
}

message!(JointSetpointMsg, PoseSetpointMsg);

/// `bridge/udp/status` publication: what the legacy UDP bridge has seen (about once a
/// second and whenever a session begins or ends).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeStatusMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The address the bridge listens on.
    pub listen: String,
    /// `idle`, `acquiring`, `await-echo`, `armed` or `streaming`.
    pub phase: String,
    /// The client of the current session (`ip:port`), if any.
    pub client: Option<String>,
    /// Counters since the bridge started, by name (`sessions`, `setpoints`, `malformed`, …).
    pub counters: std::collections::BTreeMap<String, u64>,
}

message!(BridgeStatusMsg);

/// `cmd/program` request: check a G-code program, or check and run it (`docs/programs.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgramRequest {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The lease id of the control holder (not needed for `check_only`).
    #[serde(default)]
    pub lease: Option<u64>,
    /// A name for reports (a file name).
    #[serde(default)]
    pub name: String,
    /// The program text.
    pub text: String,
    /// Only check; nothing moves.
    #[serde(default)]
    pub check_only: bool,
}

/// A problem the check found, or a remark, with its place in the program.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemMsg {
    /// Line (from 1).
    pub line: usize,
    /// Column (from 1).
    pub col: usize,
    /// `syntax`, `geometry`, `unreachable`, `joint-limit`, `workspace`, `singularity`, `speed`, `too-long`, `ik`.
    pub kind: String,
    /// What and where, in words.
    pub message: String,
}

/// `cmd/program` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgramReply {
    /// Version.
    pub v: u32,
    /// Checked (and, unless `check_only`, started).
    pub ok: bool,
    /// Error code (`check-failed`, `not-holder`, `refused`, `malformed`, …).
    pub code: Option<String>,
    /// For people.
    pub message: Option<String>,
    /// Every problem found (empty when ok).
    pub problems: Vec<ProblemMsg>,
    /// Remarks that do not stop the program.
    pub notes: Vec<ProblemMsg>,
    /// Segments planned.
    pub segments: usize,
    /// Planned duration (s).
    pub duration_s: f64,
    /// Cartesian path length (mm).
    pub length_mm: f64,
    /// The run id its status carries on `program` (when started).
    pub id: Option<u64>,
}

impl ProgramReply {
    /// Refused before any check.
    pub fn err(code: &str, message: impl Into<String>) -> Self {
        Self {
            v: VERSION,
            ok: false,
            code: Some(code.into()),
            message: Some(message.into()),
            problems: vec![],
            notes: vec![],
            segments: 0,
            duration_s: 0.0,
            length_mm: 0.0,
            id: None,
        }
    }
}

/// `zenarm/<robot>/program`: the running (or last) program, at the state rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgramStatusMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The program's run id (as in its [`ProgramReply`]).
    pub id: u64,
    /// The program's name.
    pub name: String,
    /// `running`, `paused`, `done`, `aborted` or `stopped`.
    pub state: String,
    /// The line being executed (or where it ended).
    pub line: usize,
    /// The segment being executed (from 1).
    pub segment: usize,
    /// Segments in all.
    pub segments: usize,
    /// Time into the program (s, planned time of the set-point reached).
    pub elapsed_s: f64,
    /// Planned duration (s).
    pub total_s: f64,
    /// Largest distance of the TCP from the planned path so far (mm, sampled at the state rate).
    pub max_path_dev_mm: f64,
    /// Why it stopped (the stop cause), for `stopped`.
    pub cause: Option<String>,
}

message!(ProgramRequest, ProgramReply, ProgramStatusMsg);

/// `zenarm/<robot>/events`: a command the controller answered (for logs and recordings).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The command's verb (`power`, `move_linear`, …).
    pub verb: String,
    /// Accepted.
    pub ok: bool,
    /// The refusal's code.
    pub code: Option<String>,
    /// The refusal's words.
    pub message: Option<String>,
}

message!(EventMsg);

/// `zenarm/<robot>/teleop/twist`: a Cartesian velocity of the flange (base frame) from the
/// control holder, for jogging and teleoperation (keyboard, 3-D mouse, gamepad, vision).
/// Publish at 20 Hz or more while moving (a twist counts for 100 ms); silence for 100 ms
/// and then 300 ms without motion, or a zero twist for 300 ms, ends the jog with a
/// controlled stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwistMsg {
    /// Version.
    #[serde(default = "v1")]
    pub v: u32,
    /// The control holder's lease id.
    pub lease: u64,
    /// Increasing per sender.
    pub seq: u64,
    /// Linear velocity (m/s), base frame.
    pub linear_m_s: [f64; 3],
    /// Angular velocity (rad/s), base frame, about the flange.
    pub angular_rad_s: [f64; 3],
}

message!(TwistMsg);
