//! `cmd/program` and `program`: G-code programs checked, run and reported
//! (`docs/programs.md`).

use serde::{Deserialize, Serialize};

use super::{ReplyCode, VERSION, message, v_default};
use crate::auth::valid_lease_id;
use crate::codec::{DecodeError, check_name};
use crate::limits::MAX_PROGRAM_BYTES;

/// `cmd/program` request: check a G-code program, or check and run it (`docs/programs.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ProgramRequest {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The holder's lease id (not needed for `check_only`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lease: Option<String>,
    /// The signed message's sequence number (with `lease`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    /// A name for reports (a file name; at most 64 bytes).
    #[serde(default)]
    pub name: String,
    /// The program text (at most [`MAX_PROGRAM_BYTES`]).
    pub text: String,
    /// Only check; nothing moves.
    #[serde(default)]
    pub check_only: bool,
}

/// A problem the check found, or a remark, with its place in the program.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ProblemMsg {
    /// Line (from 1).
    pub line: usize,
    /// Column (from 1).
    pub col: usize,
    /// `syntax`, `geometry`, `unreachable`, `joint-limit`, `workspace`, `singularity`, `speed`, `too-long`, `ik`, `empty`.
    pub kind: String,
    /// What and where, in words.
    pub message: String,
    /// The line of an earlier problem this one may only follow from (a skipped line, or a
    /// block whose end was not reached), when no problem-free block fixed the whole pose
    /// in between.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knock_on_of: Option<usize>,
}

/// `cmd/program` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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
    /// Refused with a code given as its string (a refusal relayed by a client).
    pub fn err_code(code: &str, message: impl Into<String>) -> Self {
        let mut r = Self::err(ReplyCode::Refused, message);
        r.code = Some(code.to_string());
        r
    }

    /// Refused before any check.
    pub fn err(code: ReplyCode, message: impl Into<String>) -> Self {
        Self {
            v: VERSION,
            ok: false,
            code: Some(code.as_str().into()),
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ProgramStatusMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The program's run id (as in its [`ProgramReply`]).
    pub id: u64,
    /// The program's name.
    pub name: String,
    /// Where the run is.
    pub state: ProgramStateMsg,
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

/// Where a program run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ProgramStateMsg {
    /// Moving along its path.
    Running,
    /// Held on its path by a feed hold.
    Paused,
    /// Ended at its last point.
    Done,
    /// Ended by `abort`, at rest on its path.
    Aborted,
    /// Ended by a stop (`cause`).
    Stopped,
}

impl ProgramStateMsg {
    /// The state's name as on the wire (`running`).
    pub fn as_str(self) -> &'static str {
        match self {
            ProgramStateMsg::Running => "running",
            ProgramStateMsg::Paused => "paused",
            ProgramStateMsg::Done => "done",
            ProgramStateMsg::Aborted => "aborted",
            ProgramStateMsg::Stopped => "stopped",
        }
    }
}

impl PartialEq<&str> for ProgramStateMsg {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

fn check_program(r: &ProgramRequest) -> Result<(), DecodeError> {
    check_name("name", &r.name)?;
    if r.text.len() > MAX_PROGRAM_BYTES {
        return Err(DecodeError::too_large("text (bytes)", r.text.len(), MAX_PROGRAM_BYTES, "MAX_PROGRAM_BYTES"));
    }
    if let Some(l) = &r.lease {
        if !valid_lease_id(l) {
            return Err(DecodeError::invalid("lease", "must be 16 lowercase hex digits"));
        }
    }
    Ok(())
}

message!(request ProgramRequest, 2 * MAX_PROGRAM_BYTES + 4096, check_program);
message!(ProgramReply, crate::limits::MAX_MESSAGE_BYTES);
message!(ProgramStatusMsg);
