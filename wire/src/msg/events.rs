//! `events` (every command answered) and `bridge/udp/status` (the legacy bridge).

use serde::{Deserialize, Serialize};

use super::{message, v_default};

/// `zenarm/<robot>/events`: a command the controller answered (for logs and recordings).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EventMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The command's verb (`power`, `move_linear`, `program`, `lease/acquire`, …), or the end
    /// of a program run: `program/done`, `program/aborted`, `program/stopped` (code: the
    /// stop's cause).
    pub verb: String,
    /// Accepted.
    pub ok: bool,
    /// The refusal's code.
    pub code: Option<String>,
    /// The refusal's words.
    pub message: Option<String>,
}

/// `bridge/udp/status` publication: what the legacy UDP bridge has seen (about once a
/// second and whenever a session begins or ends).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BridgeStatusMsg {
    /// Version.
    #[serde(default = "v_default")]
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

message!(EventMsg);
message!(BridgeStatusMsg);
