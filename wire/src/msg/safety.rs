//! `io/safety`: the safety inputs, published cyclically by the safety I/O (each message is
//! its heartbeat: silence stops the robot); `io/sim`: the simulated safety I/O's panel.

use serde::{Deserialize, Serialize};

use super::{EnablingMsg, message, v_default};

/// `io/safety` publication: the safety inputs. Publish every 20 ms (at least every
/// `safety_io_timeout_ms`, 100 ms by default): the controller times each from its arrival,
/// and silence is the stop `safety-io-silent`. A payload that does not decode counts as
/// unsafe (as if the emergency stop were pressed).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SafetyIoMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// An emergency stop is pressed.
    pub estop_pressed: bool,
    /// `released`, `enabled` or `panic`.
    pub enabling: EnablingMsg,
    /// Light curtain clear.
    pub light_curtain_clear: bool,
    /// Cage door closed.
    pub door_closed: bool,
}

/// `io/sim` query to the simulated safety I/O (`zenarm up`, `zenarm safety-io`): change
/// some of its inputs (fields not given keep their value). A real safety I/O has no
/// such key: its inputs are switches.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimIoRequest {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// Press (true) or release (false) the emergency stop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estop_pressed: Option<bool>,
    /// The enabling device.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabling: Option<EnablingMsg>,
    /// The light curtain.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub light_curtain_clear: Option<bool>,
    /// The cage door.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub door_closed: Option<bool>,
}

impl Default for SimIoRequest {
    /// Changes nothing (the current version).
    fn default() -> Self {
        Self { v: super::VERSION, estop_pressed: None, enabling: None, light_curtain_clear: None, door_closed: None }
    }
}

message!(request SafetyIoMsg, 1024);
message!(request SimIoRequest, 1024);
