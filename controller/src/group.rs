//! Axis and group states after PLCopen Motion Control (part 1 and 4), with the
//! thesis's power-on sequence (listing 7.1): the group is ready only when every axis
//! reports its controller on; it moves only when every axis is homed (listing 7.2).
//!
//! ```text
//!                 power on, all axes powered            home
//!   Disabled ───────────────────────────────► Standby ───────► Homing
//!      ▲   ◄─────────────── power off ──────── │  ▲  ◄────────── done
//!      │                                move │  │ done / stop ramp ended
//!      │ reset (cat 0/1)                     ▼  │
//!      │                                    Moving ──stop──► Stopping
//!   ErrorStop ◄──────── any safety stop ─────────────────────────┘
//!      └──── reset (cat 2, cause gone) ──► Standby
//! ```

/// State of one axis (PLCopen single-axis states).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AxisState {
    /// Power stage off.
    Disabled,
    /// Powered, holding position.
    Standstill,
    /// Finding its reference.
    Homing,
    /// Moving to a target (joint move).
    DiscreteMotion,
    /// Following a set-point stream.
    ContinuousMotion,
    /// Ramping down.
    Stopping,
    /// Stopped by a fault or a safety stop; needs a reset.
    ErrorStop,
}

/// State of the axis group (PLCopen part 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GroupState {
    /// Drives off (or powering on).
    Disabled,
    /// Powered and holding; ready for commands.
    Standby,
    /// All axes homing.
    Homing,
    /// A joint move or a set-point stream.
    Moving,
    /// A commanded stop ramp.
    Stopping,
    /// Stopped by a safety cause or fault; needs a reset.
    ErrorStop,
}
