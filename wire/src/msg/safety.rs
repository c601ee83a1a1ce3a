//! `io/safety`: the safety inputs, published cyclically by the safety I/O (each message is
//! its heartbeat: silence stops the robot); `io/sim`: the simulated safety I/O's panel.

use serde::{Deserialize, Serialize};

use super::{EnablingMsg, message, v_default};
use crate::codec::DecodeError;
use crate::limits::{MAX_ENABLING_HOLD_MS, MIN_ENABLING_HOLD_MS};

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
    /// With `enabling: "enabled"` only: held for this long (ms, from this request's arrival,
    /// [`MIN_ENABLING_HOLD_MS`]..=[`MAX_ENABLING_HOLD_MS`]) unless renewed — a pendant's
    /// hold, which its page renews while the button is pressed; past it the simulated I/O
    /// releases the device itself, so a pendant that goes away (its process ended, its
    /// network cut) cannot leave the device held. Absent: held until changed (`zenarm io
    /// --enabling enabled`, a standing hold on purpose).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_ms: Option<u32>,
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
        Self {
            v: super::VERSION,
            estop_pressed: None,
            enabling: None,
            hold_ms: None,
            light_curtain_clear: None,
            door_closed: None,
        }
    }
}

message!(request SafetyIoMsg, 1024);
message!(request SimIoRequest, 1024, check_sim_io);

/// `hold_ms` only with `enabling: "enabled"`, within its bounds.
fn check_sim_io(r: &SimIoRequest) -> Result<(), DecodeError> {
    if let Some(ms) = r.hold_ms {
        if r.enabling != Some(EnablingMsg::Enabled) {
            return Err(DecodeError::invalid(
                "hold_ms",
                "holds the enabling device: only with `enabling: \"enabled\"`",
            ));
        }
        if !(MIN_ENABLING_HOLD_MS..=MAX_ENABLING_HOLD_MS).contains(&ms) {
            return Err(DecodeError::invalid(
                "hold_ms",
                format!(
                    "{ms} ms is outside {MIN_ENABLING_HOLD_MS}..={MAX_ENABLING_HOLD_MS} (MIN_ENABLING_HOLD_MS..=MAX_ENABLING_HOLD_MS)"
                ),
            ));
        }
    }
    Ok(())
}
