//! `kin/<solver>/{fk,ik,ik_batch}`: the kinematics services.

use serde::{Deserialize, Serialize};
use zenarm_kinematics::ik::{IkOptions, IkResult, IkStatus, Rejection, TargetFrame};

use super::{PoseMsg, VERSION, message, number_if_present, v_default};
use crate::codec::{DecodeError, check_joints, check_range};
use crate::limits::{MAX_BATCH, MAX_JOINTS, MAX_MESSAGE_BYTES, MAX_TIME_BUDGET_MS, MAX_TOLERANCE, MAX_WEIGHT};

/// `kin/<solver>/fk` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkRequest {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// Joint values (rad / m).
    pub joints: Vec<f64>,
}

fn check_fk(r: &FkRequest) -> Result<(), DecodeError> {
    check_joints("joints", &r.joints)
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
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<TargetFrame>,
    /// Never change shoulder/elbow/wrist configuration from `current`.
    pub keep_configuration: bool,
    /// Outside the workspace, answer for the nearest reachable point.
    pub nearest_reachable: bool,
    /// Per-joint weights of the selection distance (finite, in [0, 1e6]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<f64>>,
    /// Position tolerance (m), in (0, [`MAX_TOLERANCE`]].
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub position_tolerance_m: Option<f64>,
    /// Orientation tolerance (rad), in (0, [`MAX_TOLERANCE`]].
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub orientation_tolerance_rad: Option<f64>,
    /// Time budget of iterative solvers (ms), in (0, [`MAX_TIME_BUDGET_MS`]].
    #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
    pub time_budget_ms: Option<f64>,
    /// Seed of the iterative solver's restarts.
    #[serde(skip_serializing_if = "Option::is_none")]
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

    /// Checks the bounds: the time budget sizes a solve's work, so a larger one is
    /// `too-large` ([`MAX_TIME_BUDGET_MS`]); tolerances and weights are values.
    ///
    /// # Example
    /// ```
    /// use zenarm_wire::msg::IkOptionsMsg;
    /// assert!(IkOptionsMsg { time_budget_ms: Some(50.0), ..Default::default() }.check().is_ok());
    /// let e = IkOptionsMsg { time_budget_ms: Some(15_000.0), ..Default::default() }.check().unwrap_err();
    /// assert!(e.to_string().contains("MAX_TIME_BUDGET_MS"));
    /// ```
    pub fn check(&self) -> Result<(), DecodeError> {
        if let Some(b) = self.time_budget_ms {
            if b > MAX_TIME_BUDGET_MS {
                return Err(DecodeError::too_large(
                    "options.time_budget_ms",
                    b,
                    MAX_TIME_BUDGET_MS,
                    "MAX_TIME_BUDGET_MS",
                ));
            }
            check_range("options.time_budget_ms", b, 0.0, MAX_TIME_BUDGET_MS, true, "MAX_TIME_BUDGET_MS")?;
        }
        for (f, v) in [
            ("options.position_tolerance_m", self.position_tolerance_m),
            ("options.orientation_tolerance_rad", self.orientation_tolerance_rad),
        ] {
            if let Some(v) = v {
                check_range(f, v, 0.0, MAX_TOLERANCE, true, "MAX_TOLERANCE")?;
            }
        }
        if let Some(w) = &self.weights {
            if w.len() > MAX_JOINTS {
                return Err(DecodeError::too_large("options.weights", w.len(), MAX_JOINTS, "MAX_JOINTS"));
            }
            for (i, x) in w.iter().enumerate() {
                check_range(&format!("options.weights[{i}]"), *x, 0.0, MAX_WEIGHT, false, "MAX_WEIGHT")?;
            }
        }
        Ok(())
    }
}

/// `kin/<solver>/ik` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkRequest {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// Target pose.
    pub pose: PoseMsg,
    /// The current joints (the selection picks the solution nearest them).
    pub current: Vec<f64>,
    /// Options.
    #[serde(default)]
    pub options: IkOptionsMsg,
}

fn check_ik(r: &IkRequest) -> Result<(), DecodeError> {
    r.pose.check("pose")?;
    check_joints("current", &r.current)?;
    r.options.check()
}

/// The outcome of an IK solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "IkStatusRepr")]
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

/// How an [`IkStatusMsg`] is read: as a plain object, so that a positional array is refused
/// here as everywhere on the wire (serde reads an internally tagged enum through a buffer
/// the strict decoder cannot reach), then checked against its kind.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IkStatusRepr {
    kind: IkStatusKind,
    #[serde(default, deserialize_with = "number_if_present")]
    position_error_m: Option<f64>,
    #[serde(default, deserialize_with = "number_if_present")]
    orientation_error_rad: Option<f64>,
    #[serde(default, deserialize_with = "number_if_present")]
    distance_m: Option<f64>,
    #[serde(default)]
    reason: Option<Rejection>,
    #[serde(default)]
    message: Option<String>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "kebab-case")]
enum IkStatusKind {
    Exact,
    Approximate,
    Unreachable,
    NoAdmissible,
    InvalidInput,
}

impl TryFrom<IkStatusRepr> for IkStatusMsg {
    type Error = String;

    fn try_from(r: IkStatusRepr) -> Result<Self, String> {
        let given = [
            ("position_error_m", r.position_error_m.is_some()),
            ("orientation_error_rad", r.orientation_error_rad.is_some()),
            ("distance_m", r.distance_m.is_some()),
            ("reason", r.reason.is_some()),
            ("message", r.message.is_some()),
        ];
        let (kind, fields): (&str, &[&str]) = match r.kind {
            IkStatusKind::Exact => ("exact", &[]),
            IkStatusKind::Approximate => ("approximate", &["position_error_m", "orientation_error_rad"]),
            IkStatusKind::Unreachable => ("unreachable", &["distance_m"]),
            IkStatusKind::NoAdmissible => ("no-admissible", &["reason"]),
            IkStatusKind::InvalidInput => ("invalid-input", &["message"]),
        };
        for (name, present) in given {
            if present != fields.contains(&name) {
                let what = if present { "unknown field" } else { "missing field" };
                return Err(format!("{what} `{name}` for the status `{kind}`"));
            }
        }
        let f = |v: Option<f64>| v.unwrap_or_default();
        Ok(match r.kind {
            IkStatusKind::Exact => Self::Exact,
            IkStatusKind::Approximate => Self::Approximate {
                position_error_m: f(r.position_error_m),
                orientation_error_rad: f(r.orientation_error_rad),
            },
            IkStatusKind::Unreachable => Self::Unreachable { distance_m: f(r.distance_m) },
            IkStatusKind::NoAdmissible => Self::NoAdmissible { reason: r.reason.unwrap_or(Rejection::JointLimits) },
            IkStatusKind::InvalidInput => Self::InvalidInput { message: r.message.unwrap_or_default() },
        })
    }
}

/// A float for the wire: non-finite values (which JSON cannot carry) become the largest
/// finite one of their sign — "at least this far" for a distance or a residual.
fn finite(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else if x.is_nan() {
        f64::MAX
    } else {
        f64::MAX.copysign(x)
    }
}

impl IkStatusMsg {
    /// The message of a status.
    pub fn from_status(s: &IkStatus) -> Self {
        match s {
            IkStatus::Exact => Self::Exact,
            IkStatus::Approximate { position_error, orientation_error } => Self::Approximate {
                position_error_m: finite(*position_error),
                orientation_error_rad: finite(*orientation_error),
            },
            IkStatus::Unreachable { distance } => Self::Unreachable { distance_m: finite(*distance) },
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
                    position_error_m: finite(s.position_error),
                    orientation_error_rad: finite(s.orientation_error),
                })
                .collect(),
            chosen: r.chosen,
            iterations: r.iterations,
            time_us: finite(time_us),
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
    #[serde(default = "v_default")]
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

fn check_batch(r: &IkBatchRequest) -> Result<(), DecodeError> {
    if r.poses.len() > MAX_BATCH {
        return Err(DecodeError::too_large("poses", r.poses.len(), MAX_BATCH, "MAX_BATCH"));
    }
    check_joints("seed", &r.seed)?;
    for (i, p) in r.poses.iter().enumerate() {
        // The field's name is formatted only for the error (a batch has 10 000 poses).
        if p.check("").is_err() {
            p.check(&format!("poses[{i}]"))?;
        }
    }
    r.options.check()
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
    /// One item per pose, in order — the first poses only when `partial`.
    pub results: Vec<IkBatchItem>,
    /// The batch ran out of its time ([`crate::limits::MAX_BATCH_SOLVE_MS`]) before its
    /// last pose: `results` covers the first poses; ask again for the rest.
    #[serde(default)]
    pub partial: bool,
    /// Total solve time (µs).
    pub time_us: f64,
}

/// What kind of error a reply reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum ErrorCode {
    /// The payload could not be decoded.
    Malformed,
    /// The message version is not supported.
    WrongVersion,
    /// A value is out of range, not finite, or inconsistent.
    InvalidValue,
    /// The request (its payload, a count or a duration in it) exceeds a bound.
    TooLarge,
    /// The node has as many requests as it takes in hand: ask again later.
    Busy,
    /// The node failed to answer (a bug: please report it).
    Internal,
}

impl ErrorCode {
    /// The code as on the wire (`too-large`).
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::Malformed => "malformed",
            ErrorCode::WrongVersion => "wrong-version",
            ErrorCode::InvalidValue => "invalid-value",
            ErrorCode::TooLarge => "too-large",
            ErrorCode::Busy => "busy",
            ErrorCode::Internal => "internal",
        }
    }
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

impl ErrorCode {
    /// The code of a decode error.
    pub fn of(e: &DecodeError) -> Self {
        match e {
            DecodeError::TooLarge { .. } => ErrorCode::TooLarge,
            DecodeError::Malformed { .. } => ErrorCode::Malformed,
            DecodeError::WrongVersion { .. } => ErrorCode::WrongVersion,
            DecodeError::Invalid { .. } => ErrorCode::InvalidValue,
        }
    }
}

impl ErrorReply {
    /// The error reply of a decode error.
    pub fn from_decode(e: &DecodeError) -> Self {
        Self { v: VERSION, code: ErrorCode::of(e), message: e.to_string() }
    }

    /// An error reply with this code.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self { v: VERSION, code, message: message.into() }
    }
}

message!(request FkRequest, crate::limits::MAX_REQUEST_BYTES, check_fk);
message!(FkReply);
message!(request IkRequest, crate::limits::MAX_REQUEST_BYTES, check_ik);
message!(IkReply);
message!(request IkBatchRequest, MAX_MESSAGE_BYTES, check_batch);
message!(IkBatchReply, MAX_MESSAGE_BYTES);
message!(ErrorReply);
