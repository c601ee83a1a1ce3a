//! The safety supervisor's vocabulary: inputs, modes, stop categories and stop causes
//! (thesis 6.3 and 7.4; ISO 10218-1, IEC 60204-1). The supervision itself runs inside the
//! control cycle ([`crate::controller::Controller::step`]).

/// The enabling device (three-position switch).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Enabling {
    /// Not pressed.
    Released,
    /// Middle position: motion allowed in T1.
    Enabled,
    /// Squeezed through (panic).
    Panic,
}

/// Operating mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Manual reduced speed: TCP ≤ 250 mm/s, enabling device held.
    T1,
    /// Automatic: cage door closed and light curtain clear.
    Auto,
}

/// The safety inputs, as the safety I/O reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SafetyInputs {
    /// An emergency-stop button is pressed.
    pub estop_pressed: bool,
    /// The enabling device.
    pub enabling: Enabling,
    /// The light curtain is not interrupted.
    pub light_curtain_clear: bool,
    /// The cage door is closed (interlock).
    pub door_closed: bool,
}

impl Default for SafetyInputs {
    /// The safe state: e-stop pressed, enabling released, curtain and door unknown (unsafe).
    fn default() -> Self {
        Self { estop_pressed: true, enabling: Enabling::Released, light_curtain_clear: false, door_closed: false }
    }
}

impl SafetyInputs {
    /// All clear with the enabling device held (a convenient start for tests and the sim).
    pub fn all_clear() -> Self {
        Self { estop_pressed: false, enabling: Enabling::Enabled, light_curtain_clear: true, door_closed: true }
    }
}

/// Stop categories of IEC 60204-1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub enum StopCategory {
    /// Drives off and brakes at once (uncontrolled stop).
    Cat0,
    /// Quick-stop ramp with the drives, then brakes and drives off (≤ brake delay).
    Cat1,
    /// Controlled stop; power stays on and holds the position.
    Cat2,
}

/// Why the robot stopped. Every stop has one, recorded with its time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case", tag = "cause")]
pub enum StopCause {
    /// An emergency-stop button.
    EmergencyStop,
    /// The enabling device was released in T1.
    EnablingReleased,
    /// The enabling device was squeezed through.
    EnablingPanic,
    /// The light curtain was interrupted in AUTO.
    LightCurtain,
    /// The cage door opened in AUTO.
    DoorOpen,
    /// The safety inputs stopped reporting (a silent input is an unsafe input).
    SafetyIoSilent,
    /// The set-point stream of the client holding control fell silent.
    SetpointWatchdog,
    /// The IK pipeline delivered no joint targets in time.
    IkPipelineWatchdog,
    /// A joint would pass its soft limit.
    SoftLimit {
        /// Joint number, from 1.
        joint: usize,
    },
    /// The TCP left the workspace cuboid.
    Workspace,
    /// The TCP moved faster than the mode allows.
    TcpSpeed,
    /// A joint does not follow its command.
    FollowingError {
        /// Joint number, from 1.
        joint: usize,
    },
    /// A drive reported a fault.
    DriveFault {
        /// Joint number, from 1.
        joint: usize,
        /// Which fault.
        fault: crate::drive::DriveFault,
    },
    /// The control lease of the client driving the robot lapsed (no heartbeat).
    LeaseExpired,
    /// A streamed Cartesian set-point has no IK solution (out of reach or past a limit).
    Unreachable,
    /// The stop command.
    UserStop,
}

impl StopCause {
    /// The stop category this cause demands.
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::safety::{StopCategory, StopCause};
    /// assert_eq!(StopCause::EmergencyStop.category(), StopCategory::Cat1);
    /// assert_eq!(StopCause::SetpointWatchdog.category(), StopCategory::Cat2);
    /// ```
    pub fn category(&self) -> StopCategory {
        use StopCause::*;
        match self {
            DriveFault { .. } => StopCategory::Cat0,
            EmergencyStop
            | EnablingPanic
            | LightCurtain
            | DoorOpen
            | SafetyIoSilent
            | TcpSpeed
            | FollowingError { .. } => StopCategory::Cat1,
            EnablingReleased
            | SetpointWatchdog
            | IkPipelineWatchdog
            | SoftLimit { .. }
            | Workspace
            | LeaseExpired
            | Unreachable
            | UserStop => StopCategory::Cat2,
        }
    }

    /// `true` for causes that need an explicit reset before motion resumes (all but the
    /// stop command).
    pub fn latches(&self) -> bool {
        !matches!(self, StopCause::UserStop)
    }

    /// The cause in plain words, for people.
    pub fn describe(&self) -> String {
        use StopCause::*;
        match self {
            EmergencyStop => "emergency stop pressed".into(),
            EnablingReleased => "enabling device released".into(),
            EnablingPanic => "enabling device squeezed (panic)".into(),
            LightCurtain => "light curtain interrupted".into(),
            DoorOpen => "cage door opened".into(),
            SafetyIoSilent => "safety inputs silent".into(),
            SetpointWatchdog => "set-point stream stopped".into(),
            IkPipelineWatchdog => "IK pipeline ran dry".into(),
            SoftLimit { joint } => format!("joint {joint} at its soft limit"),
            Workspace => "TCP left the workspace".into(),
            TcpSpeed => "TCP too fast for the mode".into(),
            FollowingError { joint } => format!("joint {joint} does not follow"),
            DriveFault { joint, fault } => format!("drive {joint}: {fault:?} fault"),
            LeaseExpired => "control lease expired".into(),
            Unreachable => "a streamed pose has no IK solution".into(),
            UserStop => "stop command".into(),
        }
    }
}

impl std::fmt::Display for StopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

/// The input-related causes present right now (none when the inputs allow motion).
pub(crate) fn input_cause(i: &SafetyInputs, mode: Mode) -> Option<StopCause> {
    if i.estop_pressed {
        return Some(StopCause::EmergencyStop);
    }
    if i.enabling == Enabling::Panic {
        return Some(StopCause::EnablingPanic);
    }
    match mode {
        Mode::Auto if !i.door_closed => Some(StopCause::DoorOpen),
        Mode::Auto if !i.light_curtain_clear => Some(StopCause::LightCurtain),
        Mode::T1 if i.enabling != Enabling::Enabled => Some(StopCause::EnablingReleased),
        _ => None,
    }
}
