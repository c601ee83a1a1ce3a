//! Errors of the controller core.

use thiserror::Error;

use crate::group::GroupState;
use crate::safety::StopCause;

/// Why a command was refused. A refused command changes nothing.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CommandError {
    /// The group is in a state where the command is not allowed.
    #[error("`{command}` is not allowed while the robot is {state:?}{hint}")]
    WrongState {
        /// The command.
        command: &'static str,
        /// The group state.
        state: GroupState,
        /// What to do next (starts with ": " when present).
        hint: &'static str,
    },
    /// A numeric argument is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which argument.
        what: &'static str,
    },
    /// A joint value lies outside the joint's range.
    #[error("joint {joint} target {value_deg:.3}° is outside its range [{min_deg:.3}°, {max_deg:.3}°]")]
    OutOfRange {
        /// Joint number, from 1.
        joint: usize,
        /// The value (degrees).
        value_deg: f64,
        /// Range start.
        min_deg: f64,
        /// Range end.
        max_deg: f64,
    },
    /// A joint vector has the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    JointCount {
        /// Joints of the robot.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A fraction or factor is outside [`crate::motion::MIN_SPEED_FRACTION`, 1].
    #[error("{what} must be in [0.001, 1] (MIN_SPEED_FRACTION), got {value}")]
    BadFraction {
        /// Which argument.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A motion would take longer than [`crate::motion::MAX_MOTION_S`].
    #[error(
        "the move would take {seconds:.0} s, longer than the limit of {max:.0} s (MAX_MOTION_S): move faster or in steps"
    )]
    TooLong {
        /// Its duration (s).
        seconds: f64,
        /// The limit (s).
        max: f64,
    },
    /// The drives did not clear their faults within [`crate::controller::RESET_TIMEOUT_NS`].
    #[error("cannot reset: the drives did not clear their faults within {seconds:.1} s (RESET_TIMEOUT_NS)")]
    ResetTimeout {
        /// The limit (s).
        seconds: f64,
    },
    /// A stop cause is still active, so the reset cannot clear it.
    #[error("cannot reset: {0} is still active")]
    CauseActive(StopCause),
    /// A safety input forbids the command now (power on with the e-stop pressed, or with
    /// the safety inputs silent).
    #[error("`{command}` is refused: {cause}; clear it first")]
    InputActive {
        /// The command.
        command: &'static str,
        /// What forbids it.
        cause: StopCause,
    },
    /// The mode's conditions are not met (e.g. AUTO with the door open).
    #[error("cannot switch to {mode}: {reason}")]
    ModeRefused {
        /// The mode asked for.
        mode: &'static str,
        /// Why not.
        reason: &'static str,
    },
}

pub use crate::config::ConfigError;
