//! `cmd/<verb>`: the controller's commands. Each verb has its own request type (so a
//! field of another verb is an unknown field, `malformed`), decoded once into the typed
//! [`Command`] by [`CommandRequest::decode`].
//!
//! Every request carries `lease` (the holder's lease id) and `seq` and is signed
//! ([`crate::auth`]) — except `stop`, which anyone may send, signed or not.

use serde::{Deserialize, Serialize};

use super::{PoseMsg, VERSION, message, number_if_present, v_default};
use crate::auth::valid_lease_id;
use crate::codec::{DecodeError, EncodeError, Message, check_joints, check_range, decode, encode};
use crate::keys::valid_name;
use crate::limits::{MAX_SPEED_MM_S, MIN_SPEED_FRACTION, MIN_SPEED_MM_S};

/// The operating mode a client asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ModeMsg {
    /// Manual reduced speed.
    T1,
    /// Automatic.
    Auto,
}

/// A command of `cmd/<verb>`, typed.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Command {
    /// `power {on}`.
    Power {
        /// On or off.
        on: bool,
    },
    /// `home`: homing, or a joint move to the reference position once homed.
    Home,
    /// `reset`: clears a latched stop whose cause is gone.
    Reset,
    /// `mode {mode}`.
    Mode {
        /// `t1` or `auto`.
        mode: ModeMsg,
    },
    /// `move_joint {target, speed_fraction?}`.
    MoveJoint {
        /// Target joints (rad).
        target: Vec<f64>,
        /// Fraction of the joint speeds, in [[`MIN_SPEED_FRACTION`], 1]; default 0.5.
        speed_fraction: Option<f64>,
    },
    /// `move_linear {pose, speed_mm_s}`.
    MoveLinear {
        /// Target flange pose, base frame.
        pose: PoseMsg,
        /// Path speed (mm/s), in [[`MIN_SPEED_MM_S`], [`MAX_SPEED_MM_S`]].
        speed_mm_s: f64,
    },
    /// `select_solver {solver}`.
    SelectSolver {
        /// The kinematics node's solver name.
        solver: String,
    },
    /// `stop`: a controlled stop (anyone).
    Stop,
    /// `pause`: feed hold of the running path.
    Pause,
    /// `resume`.
    Resume,
    /// `abort`: decelerate on the path, then end the motion there.
    Abort,
}

/// The verbs of `cmd/<verb>` (besides `lease` and `program`).
pub const VERBS: [&str; 11] = [
    "power",
    "home",
    "reset",
    "mode",
    "move_joint",
    "move_linear",
    "select_solver",
    "stop",
    "pause",
    "resume",
    "abort",
];

impl Command {
    /// The verb, as in the key `cmd/<verb>`.
    pub fn verb(&self) -> &'static str {
        match self {
            Command::Power { .. } => "power",
            Command::Home => "home",
            Command::Reset => "reset",
            Command::Mode { .. } => "mode",
            Command::MoveJoint { .. } => "move_joint",
            Command::MoveLinear { .. } => "move_linear",
            Command::SelectSolver { .. } => "select_solver",
            Command::Stop => "stop",
            Command::Pause => "pause",
            Command::Resume => "resume",
            Command::Abort => "abort",
        }
    }
}

/// A command with the holder's lease id and sequence number.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandRequest {
    /// The holder's lease id (`None` only for `stop`).
    pub lease: Option<String>,
    /// The signed message's sequence number.
    pub seq: Option<u64>,
    /// What to do.
    pub command: Command,
}

/// Why a `cmd/<verb>` payload is not a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CommandDecodeError {
    /// No such verb.
    #[error("no command `{0}`")]
    UnknownVerb(String),
    /// The payload does not decode as the verb's request.
    #[error(transparent)]
    Decode(#[from] DecodeError),
}

macro_rules! verb_request {
    ($(#[$doc:meta])* $name:ident { $($(#[$fm:meta])* $f:ident : $t:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// Version.
            #[serde(default = "v_default")]
            pub v: u32,
            /// The holder's lease id.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub lease: Option<String>,
            /// The signed message's sequence number.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub seq: Option<u64>,
            $($(#[$fm])* pub $f: $t,)*
        }
        message!(request $name, crate::limits::MAX_REQUEST_BYTES, check_envelope_of);
        impl Envelope for $name {
            fn lease(&self) -> Option<&str> {
                self.lease.as_deref()
            }
        }
    };
}

trait Envelope {
    fn lease(&self) -> Option<&str>;
}

fn check_envelope_of<E: Envelope>(e: &E) -> Result<(), DecodeError> {
    if let Some(l) = e.lease() {
        if !valid_lease_id(l) {
            return Err(DecodeError::invalid("lease", "must be 16 lowercase hex digits"));
        }
    }
    Ok(())
}

verb_request!(
    /// `cmd/power`.
    PowerRequest {
        /// On or off.
        on: bool,
    }
);
verb_request!(
    /// `cmd/mode`.
    ModeRequest {
        /// `t1` or `auto`.
        mode: ModeMsg,
    }
);
verb_request!(
    /// `cmd/move_joint`.
    MoveJointRequest {
        /// Target joints (rad).
        target: Vec<f64>,
        /// Fraction of the joint speeds (default 0.5).
        #[serde(default, deserialize_with = "number_if_present", skip_serializing_if = "Option::is_none")]
        speed_fraction: Option<f64>,
    }
);
verb_request!(
    /// `cmd/move_linear`.
    MoveLinearRequest {
        /// Target flange pose, base frame.
        pose: PoseMsg,
        /// Path speed (mm/s).
        speed_mm_s: f64,
    }
);
verb_request!(
    /// `cmd/select_solver`.
    SelectSolverRequest {
        /// The solver name.
        solver: String,
    }
);
verb_request!(
    /// `cmd/home`, `cmd/reset`, `cmd/stop`, `cmd/pause`, `cmd/resume`, `cmd/abort`: no
    /// fields beyond the lease's.
    BareRequest {}
);

impl CommandRequest {
    /// A command with its lease id and sequence number.
    pub fn new(lease: Option<&str>, seq: Option<u64>, command: Command) -> Self {
        Self { lease: lease.map(str::to_string), seq, command }
    }

    /// The payload of `cmd/<verb>` (the verb is [`Command::verb`]).
    ///
    /// # Example
    /// ```
    /// use zenarm_wire::msg::{Command, CommandRequest};
    /// let r = CommandRequest::new(Some("00112233aabbccdd"), Some(7), Command::Power { on: true });
    /// let bytes = r.encode().unwrap();
    /// assert_eq!(CommandRequest::decode("power", &bytes).unwrap(), r);
    /// // A field of another verb is an unknown field.
    /// let e = CommandRequest::decode("home", br#"{"v":2,"lease":"00112233aabbccdd","seq":1,"on":true}"#);
    /// assert!(e.unwrap_err().to_string().contains("unknown field `on`"));
    /// ```
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let (v, lease, seq) = (VERSION, self.lease.clone(), self.seq);
        match &self.command {
            Command::Power { on } => encode(&PowerRequest { v, lease, seq, on: *on }),
            Command::Mode { mode } => encode(&ModeRequest { v, lease, seq, mode: *mode }),
            Command::MoveJoint { target, speed_fraction } => {
                encode(&MoveJointRequest { v, lease, seq, target: target.clone(), speed_fraction: *speed_fraction })
            }
            Command::MoveLinear { pose, speed_mm_s } => {
                encode(&MoveLinearRequest { v, lease, seq, pose: *pose, speed_mm_s: *speed_mm_s })
            }
            Command::SelectSolver { solver } => encode(&SelectSolverRequest { v, lease, seq, solver: solver.clone() }),
            Command::Home | Command::Reset | Command::Stop | Command::Pause | Command::Resume | Command::Abort => {
                encode(&BareRequest { v, lease, seq })
            }
        }
    }

    /// Decodes the payload of `cmd/<verb>` as that verb's request, and checks its bounds.
    pub fn decode(verb: &str, bytes: &[u8]) -> Result<Self, CommandDecodeError> {
        fn env<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
            decode::<M>(bytes)
        }
        let (lease, seq, command) = match verb {
            "power" => {
                let r: PowerRequest = env(bytes)?;
                (r.lease, r.seq, Command::Power { on: r.on })
            }
            "mode" => {
                let r: ModeRequest = env(bytes)?;
                (r.lease, r.seq, Command::Mode { mode: r.mode })
            }
            "move_joint" => {
                let r: MoveJointRequest = env(bytes)?;
                check_joints("target", &r.target)?;
                if let Some(f) = r.speed_fraction {
                    check_range("speed_fraction", f, MIN_SPEED_FRACTION, 1.0, false, "MIN_SPEED_FRACTION..1")?;
                }
                (r.lease, r.seq, Command::MoveJoint { target: r.target, speed_fraction: r.speed_fraction })
            }
            "move_linear" => {
                let r: MoveLinearRequest = env(bytes)?;
                r.pose.check("pose")?;
                check_range(
                    "speed_mm_s",
                    r.speed_mm_s,
                    MIN_SPEED_MM_S,
                    MAX_SPEED_MM_S,
                    false,
                    "MIN_SPEED_MM_S..MAX_SPEED_MM_S",
                )?;
                (r.lease, r.seq, Command::MoveLinear { pose: r.pose, speed_mm_s: r.speed_mm_s })
            }
            "select_solver" => {
                let r: SelectSolverRequest = env(bytes)?;
                if !valid_name(&r.solver) {
                    return Err(DecodeError::invalid(
                        "solver",
                        "a solver name is 1 to 64 letters, digits, `-` and `_`",
                    )
                    .into());
                }
                (r.lease, r.seq, Command::SelectSolver { solver: r.solver })
            }
            "home" | "reset" | "stop" | "pause" | "resume" | "abort" => {
                let r: BareRequest = env(bytes)?;
                let c = match verb {
                    "home" => Command::Home,
                    "reset" => Command::Reset,
                    "stop" => Command::Stop,
                    "pause" => Command::Pause,
                    "resume" => Command::Resume,
                    _ => Command::Abort,
                };
                (r.lease, r.seq, c)
            }
            other => {
                let shown: String = other.chars().take(crate::limits::MAX_NAME_BYTES).collect();
                return Err(CommandDecodeError::UnknownVerb(shown));
            }
        };
        Ok(Self { lease, seq, command })
    }
}

/// The codes of a refusal (`CommandReply.code`, and the refusals of `cmd/lease` and
/// `cmd/program`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum ReplyCode {
    /// The payload is not the verb's message (syntax, an unknown field, a positional array).
    Malformed,
    /// A message version this controller does not speak.
    WrongVersion,
    /// A value out of its documented range.
    InvalidValue,
    /// A size, count or duration beyond its documented bound.
    TooLarge,
    /// No such verb.
    UnknownVerb,
    /// Nobody holds control: acquire it first.
    NoLease,
    /// Someone else holds control (or the lease given is not the current one).
    NotHolder,
    /// The signature is missing or wrong for the lease.
    BadSignature,
    /// The sequence number was used before (a replayed message).
    Replayed,
    /// The controller refused (its reason in words).
    Refused,
    /// A program's check found problems.
    CheckFailed,
    /// Too many requests in hand: ask again.
    Busy,
    /// The controller failed to answer (a bug: please report it).
    Internal,
}

impl ReplyCode {
    /// The code as on the wire (`not-holder`).
    pub fn as_str(self) -> &'static str {
        match self {
            ReplyCode::Malformed => "malformed",
            ReplyCode::WrongVersion => "wrong-version",
            ReplyCode::InvalidValue => "invalid-value",
            ReplyCode::TooLarge => "too-large",
            ReplyCode::UnknownVerb => "unknown-verb",
            ReplyCode::NoLease => "no-lease",
            ReplyCode::NotHolder => "not-holder",
            ReplyCode::BadSignature => "bad-signature",
            ReplyCode::Replayed => "replayed",
            ReplyCode::Refused => "refused",
            ReplyCode::CheckFailed => "check-failed",
            ReplyCode::Busy => "busy",
            ReplyCode::Internal => "internal",
        }
    }

    /// The code of a decode error.
    pub fn of(e: &DecodeError) -> Self {
        match e {
            DecodeError::TooLarge { .. } => ReplyCode::TooLarge,
            DecodeError::Malformed { .. } => ReplyCode::Malformed,
            DecodeError::WrongVersion { .. } => ReplyCode::WrongVersion,
            DecodeError::Invalid { .. } => ReplyCode::InvalidValue,
        }
    }
}

/// `cmd/<verb>` reply: ok, or an error with a code and a message saying what to do.
/// Command refusals are ordinary replies with `ok: false` (the kinematics services answer
/// errors with zenoh error replies instead; `docs/protocol.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CommandReply {
    /// Version.
    pub v: u32,
    /// Accepted.
    pub ok: bool,
    /// Error code ([`ReplyCode`], as its kebab-case string).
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
    pub fn err(code: ReplyCode, message: impl Into<String>) -> Self {
        Self { v: VERSION, ok: false, code: Some(code.as_str().into()), message: Some(message.into()) }
    }

    /// The refusal of a decode error.
    pub fn of_decode(e: &DecodeError) -> Self {
        Self::err(ReplyCode::of(e), e.to_string())
    }
}

message!(CommandReply);
