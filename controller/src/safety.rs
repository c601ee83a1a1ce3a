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

    /// The less safe of two reports, input by input: an e-stop pressed in either, the
    /// curtain or the door open in either, the enabling device at its worst (panic, then
    /// released, then enabled). The control cycle evaluates the worst of every report that
    /// arrived since the last cycle, so that a clear report right after an unsafe one
    /// cannot hide it.
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::safety::{Enabling, SafetyInputs};
    /// let clear = SafetyInputs::all_clear();
    /// let pressed = SafetyInputs { estop_pressed: true, ..clear };
    /// assert_eq!(clear.worst(pressed), pressed);
    /// assert_eq!(pressed.worst(clear), pressed); // the order does not matter
    /// let panic = SafetyInputs { enabling: Enabling::Panic, ..clear };
    /// let released = SafetyInputs { enabling: Enabling::Released, ..clear };
    /// assert_eq!(panic.worst(released).enabling, Enabling::Panic);
    /// assert_eq!(clear.worst(clear), clear);
    /// ```
    pub fn worst(self, other: Self) -> Self {
        let rank = |e: Enabling| match e {
            Enabling::Enabled => 0,
            Enabling::Released => 1,
            Enabling::Panic => 2,
        };
        Self {
            estop_pressed: self.estop_pressed || other.estop_pressed,
            enabling: if rank(other.enabling) > rank(self.enabling) { other.enabling } else { self.enabling },
            light_curtain_clear: self.light_curtain_clear && other.light_curtain_clear,
            door_closed: self.door_closed && other.door_closed,
        }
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
        /// Its code (CiA 402 error code, AL status code, frames lost; 0: none given).
        #[serde(default)]
        code: u16,
    },
    /// The control lease of the client driving the robot lapsed (no heartbeat).
    LeaseExpired,
    /// A streamed Cartesian set-point has no IK solution (out of reach or past a limit).
    Unreachable,
    /// A joint solution from the network failed the controller's check before use.
    RejectedSolution {
        /// Which check.
        check: SolutionCheck,
    },
    /// The stop command.
    UserStop,
}

/// The checks every joint solution from the network passes before the controller uses
/// it (`docs/reliability.md`, "Verify before moving").
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolutionCheck {
    /// FK of the solution is not the pose asked (within the solvers' tolerance).
    Pose,
    /// A joint is outside its range.
    JointLimit,
    /// A joint would move further from the previous set-point than its speed allows.
    JointStep,
    /// Not a solution of the robot (wrong joint count, not finite, fewer answers than asked).
    Shape,
}

impl SolutionCheck {
    /// The check's name (`joint-step`).
    pub fn name(self) -> &'static str {
        match self {
            SolutionCheck::Pose => "pose",
            SolutionCheck::JointLimit => "joint-limit",
            SolutionCheck::JointStep => "joint-step",
            SolutionCheck::Shape => "shape",
        }
    }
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
            | RejectedSolution { .. }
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
            DriveFault { fault, code, .. } if fault.bus_wide() => format!("fieldbus: {} ({code})", fault.describe()),
            DriveFault { joint, fault, code: 0 } => format!("drive {joint}: {}", fault.describe()),
            DriveFault { joint, fault, code } => format!("drive {joint}: {} (code {code:#06x})", fault.describe()),
            LeaseExpired => "control lease expired".into(),
            Unreachable => "a streamed pose has no IK solution".into(),
            RejectedSolution { check } => match check {
                SolutionCheck::Pose => "a remote IK solution is not the pose asked".into(),
                SolutionCheck::JointLimit => "a remote IK solution is past a joint limit".into(),
                SolutionCheck::JointStep => "a remote IK solution jumps faster than the joints can move".into(),
                SolutionCheck::Shape => "a remote IK answer is not a solution of this robot".into(),
            },
            UserStop => "stop command".into(),
        }
    }

    /// The cause's name as on the wire (`emergency-stop`, `soft-limit`).
    pub fn name(&self) -> &'static str {
        use StopCause::*;
        match self {
            EmergencyStop => "emergency-stop",
            EnablingReleased => "enabling-released",
            EnablingPanic => "enabling-panic",
            LightCurtain => "light-curtain",
            DoorOpen => "door-open",
            SafetyIoSilent => "safety-io-silent",
            SetpointWatchdog => "setpoint-watchdog",
            IkPipelineWatchdog => "ik-pipeline-watchdog",
            SoftLimit { .. } => "soft-limit",
            Workspace => "workspace",
            TcpSpeed => "tcp-speed",
            FollowingError { .. } => "following-error",
            DriveFault { .. } => "drive-fault",
            LeaseExpired => "lease-expired",
            Unreachable => "unreachable",
            RejectedSolution { .. } => "rejected-solution",
            UserStop => "user-stop",
        }
    }
}

impl std::fmt::Display for StopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

/// One input that forbids motion now: what it is, and what clears it (words for people,
/// shown by the pendant and the command line as the controller's own).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interlock {
    /// What it is ("cage door open").
    pub what: &'static str,
    /// What clears it ("close the cage door (AUTO)").
    pub next: &'static str,
}

/// Every input that forbids motion in `mode` now, in the order of [`input_cause`]'s checks.
///
/// # Example
/// ```
/// use zenarm_controller::safety::{interlocks, Mode, SafetyInputs};
/// let open = SafetyInputs { door_closed: false, ..SafetyInputs::all_clear() };
/// assert_eq!(interlocks(&open, Mode::Auto).map(|i| i.what).collect::<Vec<_>>(), ["cage door open"]);
/// assert_eq!(interlocks(&open, Mode::T1).count(), 0); // the door guards AUTO only
/// ```
pub fn interlocks(i: &SafetyInputs, mode: Mode) -> impl Iterator<Item = Interlock> {
    let all = [
        (i.estop_pressed, "emergency stop pressed", "release the emergency stop"),
        (i.enabling == Enabling::Panic, "enabling device squeezed (panic)", "let go of the enabling device"),
        (
            mode == Mode::T1 && i.enabling == Enabling::Released,
            "enabling device released",
            "hold the enabling device (T1)",
        ),
        (mode == Mode::Auto && !i.door_closed, "cage door open", "close the cage door (AUTO)"),
        (mode == Mode::Auto && !i.light_curtain_clear, "light curtain interrupted", "clear the light curtain (AUTO)"),
    ];
    all.into_iter().filter(|(on, _, _)| *on).map(|(_, what, next)| Interlock { what, next })
}

/// The safety state for people: a level and a sentence of what it is and what to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SafetySummary {
    /// `ok` (motion allowed), `info` (nothing wrong, e.g. drives off), `stopping`,
    /// `stopped` (a latched stop: reset needed) or `input` (an input forbids motion).
    pub level: &'static str,
    /// What it is and what to do, naming the pendant's buttons.
    pub text: String,
}

/// The safety state of a snapshot in words: which cause stopped the robot, which input
/// forbids motion, and the next step.
///
/// # Example
/// ```
/// use zenarm_controller::safety::{summary, Mode, SafetyInputs, StopCause};
/// use zenarm_controller::group::GroupState;
/// let pressed = SafetyInputs { estop_pressed: true, ..SafetyInputs::all_clear() };
/// let s = summary(GroupState::ErrorStop, true, Mode::T1, &pressed, false, None, Some(StopCause::EmergencyStop));
/// assert_eq!(s.text, "Stopped: emergency stop pressed. Release the emergency stop, then press Reset.");
/// ```
pub fn summary(
    group: crate::group::GroupState,
    homed: bool,
    mode: Mode,
    inputs: &SafetyInputs,
    io_silent: bool,
    stopping: Option<StopCause>,
    latched: Option<StopCause>,
) -> SafetySummary {
    let mut blocked: Vec<Interlock> = interlocks(inputs, mode).collect();
    if io_silent {
        blocked
            .insert(0, Interlock { what: "safety inputs silent", next: "start the safety I/O (its messages stopped)" });
    }
    let todo = || blocked.iter().map(|b| b.next).collect::<Vec<_>>().join(" and ");
    let s = |level, text| SafetySummary { level, text };
    if let Some(c) = stopping {
        return s("stopping", format!("Stopping: {c}."));
    }
    if let Some(c) = latched {
        return s(
            "stopped",
            if blocked.is_empty() {
                format!("Stopped: {c}. The inputs are clear: press Reset.")
            } else {
                let mut t = todo();
                t[..1].make_ascii_uppercase();
                format!("Stopped: {c}. {t}, then press Reset.")
            },
        );
    }
    if !blocked.is_empty() {
        let what = blocked.iter().map(|b| b.what).collect::<Vec<_>>().join("; ");
        return s("input", format!("Motion not allowed: {what}. To move: {}.", todo()));
    }
    match group {
        crate::group::GroupState::Disabled => s("info", "Safe: drives off. Press Power on.".into()),
        _ if !homed => s("info", "Safety inputs clear. Not homed: press Home.".into()),
        _ => s("ok", "Safety inputs clear: the robot may move.".into()),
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
