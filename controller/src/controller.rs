//! The controller core: one control cycle per call of [`Controller::step`], driven by
//! the time it is handed (`docs/controller.md`, "The cycle"):
//! 1. read drives (fieldbus exchange, encoders, status);
//! 2. safety supervisor: inputs, watchdogs, limits → stop category and cause;
//! 3. motion source → θ_ref, θ̇_ff (hold, joint move, set-point stream);
//! 4. first-order interpolation θ̇ = k(θ_ref − θ) + θ̇_ff, bounded (thesis eq. 7.1);
//! 5. write drives (cyclic velocity).
//!
//! Nothing in `step` allocates, blocks or reads a clock.
//!
//! Over 500 lines: the control cycle's steps and the commands that change its state share
//! the controller's fields; the drives, safety, motion, feed and group are modules of their own.

use std::collections::VecDeque;

use nalgebra::{Matrix6xX, Vector3};
use zenarm_kinematics::RobotModel;

use crate::AXES;
use crate::config::ControllerConfig;
use crate::drive::{BrakeState, Drive, DriveSet, ResetProgress};
use crate::error::{CommandError, ConfigError};
use crate::group::{AxisState, GroupState};
use crate::motion::{JointMove, SetpointSource};
use crate::safety::{Mode, SafetyInputs, StopCategory, StopCause, input_cause};

/// Cycles over which the TCP speed is measured.
pub const SPEED_WINDOW: usize = 10;

/// Stop causes kept in the log (oldest dropped first).
pub const STOP_LOG_LEN: usize = 64;

/// The longest a reset may wait for drives that clear over fieldbus cycles (ns): an
/// EtherCAT reset takes at most ~0.4 s at 1 kHz (docs/ethercat.md); past this it is refused.
pub const RESET_TIMEOUT_NS: u64 = 2_000_000_000;

/// What [`Controller::reset`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetOutcome {
    /// The stop is cleared.
    Done,
    /// The drives clear over the next cycles; [`Controller::take_reset_result`] gives the
    /// outcome (the stop stays latched meanwhile: nothing can move).
    Pending,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    Hold,
    Homing { until_ns: u64 },
    Joint(JointMove),
    Stream { target: [f64; AXES], ff: [f64; AXES], last_ns: u64, source: SetpointSource },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct ActiveStop {
    cause: StopCause,
    category: StopCategory,
    since_ns: u64,
    power_cut: bool,
    /// It began with the arm holding still in standby: a category 2 stop then keeps the
    /// held position (nothing moved, so nothing is redefined).
    from_rest: bool,
    /// Each joint's deceleration on the ramp (rad/s²): proportional to its speed when the
    /// stop began, so that every joint reaches rest in the same time (see
    /// [`path_synchronous_decelerations`]).
    decel: [f64; AXES],
}

/// The decelerations of a path-synchronous stop ramp. With T = maxᵢ |vᵢ| / aᵢ (the time
/// the slowest-to-stop joint needs at its quick-stop rate aᵢ), joint i decelerates at
/// |vᵢ| / T ≤ aᵢ: every joint reaches rest at T, and v(t) = (1 − t/T) v(0) keeps the
/// direction of the joint velocity, so the arm stops on the tangent of the path it was
/// following in joint space (off the path only by its curvature over the stopping
/// distance). The stop takes the same time T as ramping each joint at its own quick-stop
/// rate, which would turn that direction as the quicker joints stop first. A joint at
/// rest keeps its quick-stop rate (it has nothing to ramp).
pub(crate) fn path_synchronous_decelerations(v: &[f64; AXES], quick_stop: &[f64; AXES]) -> [f64; AXES] {
    let t = v.iter().zip(quick_stop).map(|(v, a)| v.abs() / a).fold(0.0, f64::max);
    let mut out = *quick_stop;
    if t > 0.0 && t.is_finite() {
        for i in 0..AXES {
            if v[i] != 0.0 {
                out[i] = (v[i].abs() / t).min(quick_stop[i]);
            }
        }
    }
    out
}

/// Everything a client may want to know, each cycle. Its one image on the wire is
/// `zenarm_wire::msg::ControllerStateMsg`, made by one conversion in the controller node that
/// names every field of both: a field added here does not compile until it is carried there.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Snapshot {
    /// Time of the cycle (ns).
    pub time_ns: u64,
    /// Group state.
    pub group: GroupState,
    /// Axis states.
    pub axes: [AxisState; AXES],
    /// Operating mode.
    pub mode: Mode,
    /// The safety inputs as last reported.
    pub inputs: SafetyInputs,
    /// All axes homed (positions known).
    pub homed: bool,
    /// Actual joint angles (rad; the homing reference — the start joints — until homed).
    pub joints: [f64; AXES],
    /// Commanded joint velocities (rad/s).
    pub velocities: [f64; AXES],
    /// The reference θ_ref (rad).
    pub reference: [f64; AXES],
    /// Following errors, commanded − actual (rad).
    pub following_error: [f64; AXES],
    /// Power stages on.
    pub powered: [bool; AXES],
    /// Holding brakes.
    pub brakes: [BrakeState; AXES],
    /// TCP position (m, world; zeros until homed).
    pub tcp_m: [f64; 3],
    /// TCP speed over the last [`SPEED_WINDOW`] cycles (m/s).
    pub tcp_speed_m_s: f64,
    /// The stop in progress.
    pub stopping: Option<StopCause>,
    /// The cause that must be reset before motion resumes.
    pub latched: Option<StopCause>,
    /// The safety inputs have not been reported within `safety_io_timeout_ms`.
    pub io_silent: bool,
}

impl Snapshot {
    /// The safety state in words ([`crate::safety::summary`]).
    pub fn safety_summary(&self) -> crate::safety::SafetySummary {
        crate::safety::summary(
            self.group,
            self.homed,
            self.mode,
            &self.inputs,
            self.io_silent,
            self.stopping,
            self.latched,
        )
    }
}

/// The controller core for one 6-axis arm.
pub struct Controller<D: Drive> {
    model: RobotModel,
    cfg: ControllerConfig,
    drives: DriveSet<D>,
    group: GroupState,
    mode: Mode,
    inputs: SafetyInputs,
    /// When the safety inputs were last reported; `None` before the first report (silent).
    inputs_ns: Option<u64>,
    motion: Motion,
    stop: Option<ActiveStop>,
    latched: Option<StopCause>,
    log: VecDeque<(u64, StopCause)>,
    /// Each drive's fault already reported (its stop begun and logged), until the drive
    /// reports no fault: a fault that persists is one stop, not a new one every cycle
    /// after the last ended (which flooded the stop log in 250 cycles).
    fault_seen: [Option<StopCause>; AXES],
    power_cmd: bool,
    homed: bool,
    reference_joints: [f64; AXES],
    q: [f64; AXES],
    v: [f64; AXES],
    q_cmd: [f64; AXES],
    q_ref: [f64; AXES],
    hold: [f64; AXES],
    soft_min: [f64; AXES],
    soft_max: [f64; AXES],
    vmax: [f64; AXES],
    amax: [f64; AXES],
    aqs: [f64; AXES],
    jac: Matrix6xX<f64>,
    tcp: Vector3<f64>,
    tcp_speed: f64,
    tcp_known: bool,
    tcp_hist: [Vector3<f64>; SPEED_WINDOW],
    tcp_idx: usize,
    now_ns: u64,
    /// A reset waiting for its drives: since when (ns).
    resetting: Option<u64>,
    /// The outcome of the last pending reset, until taken.
    reset_result: Option<Result<(), CommandError>>,
}

fn rad_of_deg(v: f64) -> f64 {
    v.to_radians()
}

impl<D: Drive> Controller<D> {
    /// A controller for `model` with drives `drives`. `reference_joints` are the joint
    /// angles at the homing reference marks (the simulated arm starts there).
    pub fn new(
        model: RobotModel,
        cfg: ControllerConfig,
        drives: DriveSet<D>,
        reference_joints: [f64; AXES],
    ) -> Result<Self, ConfigError> {
        cfg.validate()?;
        if model.dof() != AXES {
            return Err(ConfigError::Invalid {
                field: "model".into(),
                message: format!("the controller drives {AXES} axes; the model has {}", model.dof()),
            });
        }
        let margin = rad_of_deg(cfg.soft_limit_margin_deg);
        let mut soft_min = [0.0; AXES];
        let mut soft_max = [0.0; AXES];
        let mut vmax = [0.0; AXES];
        for (i, j) in model.joints().iter().enumerate() {
            soft_min[i] = j.limits.min + margin;
            soft_max[i] = j.limits.max - margin;
            vmax[i] = j.limits.max_speed;
            if !vmax[i].is_finite() {
                return Err(ConfigError::Invalid {
                    field: "model".into(),
                    message: format!(
                        "joint {} (`{}`) has no speed limit (a URDF continuous joint without `<limit>`): \
                         give its `<limit velocity>` in the URDF or its `max_speed_deg_s` in a model file",
                        i + 1,
                        j.name
                    ),
                });
            }
            if soft_min[i] >= soft_max[i] {
                return Err(ConfigError::Invalid {
                    field: "soft_limit_margin_deg".into(),
                    message: format!("leaves no range for joint {}", i + 1),
                });
            }
        }
        Ok(Self {
            amax: cfg.acceleration_deg_s2.map(rad_of_deg),
            aqs: cfg.quick_stop_deg_s2.map(rad_of_deg),
            jac: Matrix6xX::zeros(AXES),
            model,
            cfg,
            drives,
            group: GroupState::Disabled,
            mode: Mode::T1,
            inputs: SafetyInputs::default(),
            inputs_ns: None,
            motion: Motion::Hold,
            stop: None,
            latched: None,
            log: VecDeque::with_capacity(STOP_LOG_LEN),
            fault_seen: [None; AXES],
            power_cmd: false,
            homed: false,
            reference_joints,
            q: reference_joints,
            v: [0.0; AXES],
            q_cmd: reference_joints,
            q_ref: reference_joints,
            hold: reference_joints,
            soft_min,
            soft_max,
            vmax,
            tcp: Vector3::zeros(),
            tcp_speed: 0.0,
            tcp_known: false,
            tcp_hist: [Vector3::zeros(); SPEED_WINDOW],
            tcp_idx: 0,
            now_ns: 0,
            resetting: None,
            reset_result: None,
        })
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The drives (tests inject faults through this).
    pub fn drives_mut(&mut self) -> &mut DriveSet<D> {
        &mut self.drives
    }

    /// The drives.
    pub fn drives(&self) -> &DriveSet<D> {
        &self.drives
    }

    /// The measured joints of the last cycle (rad).
    pub fn joints(&self) -> [f64; AXES] {
        self.q
    }

    /// The group state.
    pub fn group_state(&self) -> GroupState {
        self.group
    }

    /// Every stop cause with its time (ns), oldest first.
    pub fn stop_log(&self) -> impl Iterator<Item = &(u64, StopCause)> {
        self.log.iter()
    }

    // ---------------------------------------------------------------- commands

    fn refuse(&self, command: &'static str, hint: &'static str) -> CommandError {
        CommandError::WrongState { command, state: self.group, hint }
    }

    fn check_no_stop(&self, command: &'static str) -> Result<(), CommandError> {
        if self.stop.is_some() {
            return Err(self.refuse(command, ": the robot is stopping"));
        }
        if self.latched.is_some() {
            return Err(self.refuse(command, ": a stop is latched; reset first"));
        }
        Ok(())
    }

    /// Reports the safety inputs (the safety I/O's cyclic message; also its heartbeat).
    pub fn set_safety_inputs(&mut self, inputs: SafetyInputs, now_ns: u64) {
        self.inputs = inputs;
        self.inputs_ns = Some(now_ns);
    }

    /// Powers the drives on (starting the power-on sequence) or off.
    pub fn power(&mut self, on: bool, now_ns: u64) -> Result<(), CommandError> {
        if on {
            if self.group != GroupState::Disabled {
                return Err(self.refuse("power on", ": already powered"));
            }
            self.check_no_stop("power on")?;
            if let Some(c) = self.input_cause(now_ns) {
                return Err(CommandError::InputActive { command: "power on", cause: c });
            }
            self.power_cmd = true;
        } else {
            if matches!(self.group, GroupState::Moving | GroupState::Homing | GroupState::Stopping) {
                return Err(self.refuse("power off", ": stop the robot first"));
            }
            self.power_cmd = false;
            self.group = GroupState::Disabled;
        }
        for d in self.drives.drives.iter_mut() {
            d.set_power(on);
        }
        Ok(())
    }

    /// Starts homing all axes.
    pub fn home(&mut self, now_ns: u64) -> Result<(), CommandError> {
        self.check_no_stop("home")?;
        if self.group != GroupState::Standby {
            return Err(self.refuse("home", ": power on first (`zenarm power on`)"));
        }
        if self.homed {
            // Already referenced: homing again here would redefine the encoders' zero at a
            // position that is not the reference one. Going home is a joint move to it.
            let target = self.reference_joints;
            return self.move_joints(&target, 0.5, now_ns);
        }
        self.motion = Motion::Homing { until_ns: now_ns + (self.cfg.drive.homing_ms * 1e6) as u64 };
        self.group = GroupState::Homing;
        Ok(())
    }

    fn check_joints(&self, q: &[f64], soft: bool) -> Result<[f64; AXES], CommandError> {
        if q.len() != AXES {
            return Err(CommandError::JointCount { expected: AXES, got: q.len() });
        }
        let mut out = [0.0; AXES];
        for (i, (&v, j)) in q.iter().zip(self.model.joints()).enumerate() {
            if !v.is_finite() {
                return Err(CommandError::NotFinite { what: "joint target" });
            }
            let (lo, hi) = if soft { (self.soft_min[i], self.soft_max[i]) } else { (j.limits.min, j.limits.max) };
            if v < lo || v > hi {
                return Err(CommandError::OutOfRange {
                    joint: i + 1,
                    value_deg: v.to_degrees(),
                    min_deg: lo.to_degrees(),
                    max_deg: hi.to_degrees(),
                });
            }
            out[i] = v;
        }
        Ok(out)
    }

    fn check_can_move(&self, command: &'static str) -> Result<(), CommandError> {
        self.check_no_stop(command)?;
        if !self.homed {
            // The next step: a robot without power is powered on before it can home.
            let hint = if self.group == GroupState::Disabled {
                ": not homed; power on and home first (`zenarm power on`, then `zenarm home`)"
            } else {
                ": not homed; run `zenarm home`"
            };
            return Err(self.refuse(command, hint));
        }
        if self.mode == Mode::T1 && self.inputs.enabling != crate::safety::Enabling::Enabled {
            return Err(self.refuse(command, ": T1 needs the enabling device held"));
        }
        Ok(())
    }

    /// A synchronised joint move to `target` (rad) at `speed_fraction` of the joint speeds.
    /// Targets must lie within the soft limits.
    pub fn move_joints(&mut self, target: &[f64], speed_fraction: f64, now_ns: u64) -> Result<(), CommandError> {
        let t = self.check_joints(target, true)?;
        if !(crate::motion::MIN_SPEED_FRACTION..=1.0).contains(&speed_fraction) {
            return Err(CommandError::BadFraction { what: "speed fraction", value: speed_fraction });
        }
        self.check_can_move("move joints")?;
        if self.group != GroupState::Standby {
            return Err(self.refuse("move joints", ": wait until the robot is in standby"));
        }
        let scale = self.speed_scale() * speed_fraction;
        let v = self.vmax.map(|v| v * scale);
        // In T1 the whole move is slowed so that the TCP stays under the limiter's speed
        // (otherwise the limiter would hold the joints back and the reference run ahead).
        let cap = if self.mode == Mode::T1 { self.cfg.t1_tcp_speed_mm_s * 1e-3 * 0.96 } else { f64::INFINITY };
        let model = &self.model;
        let tcp = |q: &[f64; AXES]| model.fk_tcp(q).map(|p| p.translation.vector).unwrap_or_default();
        let m = JointMove::plan_capped(self.q, t, v, self.amax, now_ns, cap, tcp);
        if !(0.0..=crate::motion::MAX_MOTION_S).contains(&m.duration()) {
            return Err(CommandError::TooLong { seconds: m.duration(), max: crate::motion::MAX_MOTION_S });
        }
        self.motion = Motion::Joint(m);
        self.group = GroupState::Moving;
        Ok(())
    }

    /// One set-point of a stream (rad), with an optional feed-forward velocity. The first
    /// set-point starts continuous motion; the stream must keep coming (watchdog). A
    /// set-point far away is approached at the interpolation's limits, never as a jump.
    pub fn stream_setpoint(
        &mut self,
        target: &[f64],
        feed_forward: Option<&[f64]>,
        source: SetpointSource,
        now_ns: u64,
    ) -> Result<(), CommandError> {
        let t = self.check_joints(target, false)?;
        let mut ff = [0.0; AXES];
        if let Some(f) = feed_forward {
            if f.len() != AXES {
                return Err(CommandError::JointCount { expected: AXES, got: f.len() });
            }
            if !f.iter().all(|v| v.is_finite()) {
                return Err(CommandError::NotFinite { what: "feed-forward velocity" });
            }
            ff.copy_from_slice(f);
        }
        self.check_can_move("stream set-point")?;
        match (self.group, &self.motion) {
            (GroupState::Standby, _) => {}
            (GroupState::Moving, Motion::Stream { source: s, .. }) if *s == source => {}
            _ => return Err(self.refuse("stream set-point", ": another motion is running")),
        }
        self.motion = Motion::Stream { target: t, ff, last_ns: now_ns, source };
        self.group = GroupState::Moving;
        Ok(())
    }

    /// The end of a stream whose last set-point has been reached: that set-point becomes
    /// the held pose and the group returns to standby, as at the end of a joint move. Not a
    /// stop — nothing is logged; the interpolation (eq. 7.1, with its speed and acceleration
    /// bounds) settles the last micro-metres. Refused unless a stream of `source` runs.
    pub fn finish_stream(&mut self, source: SetpointSource) -> Result<(), CommandError> {
        match (self.group, &self.motion) {
            (GroupState::Moving, Motion::Stream { source: s, target, .. }) if *s == source => {
                self.hold = *target;
                self.motion = Motion::Hold;
                self.group = GroupState::Standby;
                Ok(())
            }
            _ => Err(self.refuse("finish stream", ": no stream of this source is running")),
        }
    }

    /// A controlled stop (category 2, no reset needed afterwards).
    pub fn stop(&mut self, now_ns: u64) -> Result<(), CommandError> {
        match self.group {
            GroupState::Moving | GroupState::Homing => {
                self.begin_stop(StopCause::UserStop, now_ns);
                Ok(())
            }
            GroupState::Stopping | GroupState::Standby => Ok(()),
            _ => Err(self.refuse("stop", ": nothing is moving")),
        }
    }

    /// A stop demanded from outside the cycle's own supervision (e.g. the node's control
    /// lease lapsed). Ignored while nothing is powered.
    pub fn external_stop(&mut self, cause: StopCause, now_ns: u64) {
        if !matches!(self.group, GroupState::Disabled | GroupState::ErrorStop) {
            self.begin_stop(cause, now_ns);
        }
    }

    /// Clears a latched stop once its cause is gone; motion never resumes by itself. Drives
    /// that clear over fieldbus cycles make it [`ResetOutcome::Pending`]: the step advances
    /// it each cycle (never waiting inside a call) and [`Controller::take_reset_result`]
    /// gives the outcome, the refusal naming the drive whose fault stays.
    pub fn reset(&mut self, now_ns: u64) -> Result<ResetOutcome, CommandError> {
        if self.resetting.is_some() {
            return Err(self.refuse("reset", ": a reset is in progress"));
        }
        if self.stop.is_some() {
            return Err(self.refuse("reset", ": wait until the stop ramp has ended"));
        }
        if self.latched.is_none() {
            return Err(self.refuse("reset", ": nothing to reset"));
        }
        if let Some(c) = self.input_cause(now_ns) {
            return Err(CommandError::CauseActive(c));
        }
        let mut pending = false;
        for k in 0..AXES {
            match self.drives.drives[k].acknowledge() {
                ResetProgress::Refused => return Err(self.refusal(k)),
                ResetProgress::Pending => pending = true,
                ResetProgress::Cleared => {}
            }
        }
        if pending {
            self.resetting = Some(now_ns);
            self.reset_result = None;
            return Ok(ResetOutcome::Pending);
        }
        self.complete_reset();
        Ok(ResetOutcome::Done)
    }

    /// The outcome of the last [`ResetOutcome::Pending`] reset, once it is known (taken once).
    pub fn take_reset_result(&mut self) -> Option<Result<(), CommandError>> {
        self.reset_result.take()
    }

    /// A reset is waiting for its drives.
    pub fn reset_pending(&self) -> bool {
        self.resetting.is_some()
    }

    /// The refusal of a reset on drive `k` (from 0): its fault and code as it reports them.
    fn refusal(&self, k: usize) -> CommandError {
        let s = self.drives.drives[k].status();
        CommandError::CauseActive(StopCause::DriveFault {
            joint: k + 1,
            fault: s.fault.unwrap_or(crate::drive::DriveFault::Drive),
            code: s.code,
        })
    }

    /// One cycle of a pending reset: refused as soon as a drive refuses, done when every
    /// drive has cleared (and no safety input forbids it now), refused after
    /// [`RESET_TIMEOUT_NS`].
    fn advance_reset(&mut self, now_ns: u64) {
        let Some(since) = self.resetting else { return };
        let mut pending = false;
        for k in 0..AXES {
            match self.drives.drives[k].reset_progress() {
                ResetProgress::Refused => {
                    self.resetting = None;
                    self.reset_result = Some(Err(self.refusal(k)));
                    return;
                }
                ResetProgress::Pending => pending = true,
                ResetProgress::Cleared => {}
            }
        }
        if pending {
            if now_ns.saturating_sub(since) > RESET_TIMEOUT_NS {
                self.resetting = None;
                self.reset_result = Some(Err(CommandError::ResetTimeout { seconds: RESET_TIMEOUT_NS as f64 * 1e-9 }));
            }
            return;
        }
        self.resetting = None;
        self.reset_result = Some(match self.input_cause(now_ns) {
            Some(c) => Err(CommandError::CauseActive(c)),
            None => {
                self.complete_reset();
                Ok(())
            }
        });
    }

    fn complete_reset(&mut self) {
        self.latched = None;
        self.motion = Motion::Hold;
        self.hold = self.q;
        self.q_ref = self.q;
        self.q_cmd = self.q;
        self.group = if self.all_powered() { GroupState::Standby } else { GroupState::Disabled };
        if self.group == GroupState::Disabled {
            self.power_cmd = false;
            for d in self.drives.drives.iter_mut() {
                d.set_power(false);
            }
        }
    }

    /// Switches the operating mode (only while nothing moves).
    pub fn set_mode(&mut self, mode: Mode, now_ns: u64) -> Result<(), CommandError> {
        if matches!(self.group, GroupState::Moving | GroupState::Homing | GroupState::Stopping) {
            return Err(self.refuse("mode", ": stop the robot first"));
        }
        if mode == Mode::Auto {
            if self.io_silent(now_ns) {
                return Err(CommandError::ModeRefused { mode: "AUTO", reason: "the safety inputs are silent" });
            }
            if !self.inputs.door_closed {
                return Err(CommandError::ModeRefused { mode: "AUTO", reason: "the cage door is open" });
            }
            if !self.inputs.light_curtain_clear {
                return Err(CommandError::ModeRefused { mode: "AUTO", reason: "the light curtain is interrupted" });
            }
        }
        self.mode = mode;
        Ok(())
    }

    // ---------------------------------------------------------------- the cycle

    fn io_timeout_ns(&self) -> u64 {
        (self.cfg.safety_io_timeout_ms * 1e6) as u64
    }

    /// The safety inputs were never reported, or not within their timeout.
    fn io_silent(&self, now_ns: u64) -> bool {
        self.inputs_ns.is_none_or(|t| now_ns.saturating_sub(t) > self.io_timeout_ns())
    }

    fn input_cause(&self, now_ns: u64) -> Option<StopCause> {
        if self.io_silent(now_ns) {
            return Some(StopCause::SafetyIoSilent);
        }
        input_cause(&self.inputs, self.mode)
    }

    fn speed_scale(&self) -> f64 {
        match self.mode {
            Mode::T1 => self.cfg.t1_speed_scale,
            Mode::Auto => self.cfg.auto_speed_scale,
        }
    }

    fn all_powered(&self) -> bool {
        self.drives.drives.iter().all(|d| {
            let s = d.status();
            s.powered && s.brake == BrakeState::Released
        })
    }

    fn begin_stop(&mut self, cause: StopCause, now_ns: u64) {
        if self.stop.is_some_and(|s| s.cause == cause) {
            return; // the same cause again while its stop runs: one event, not one per cycle
        }
        if self.log.len() == STOP_LOG_LEN {
            self.log.pop_front();
        }
        self.log.push_back((now_ns, cause));
        let category = cause.category();
        if let Some(s) = &self.stop {
            if s.category <= category {
                return; // a stop at least as strict is already running
            }
        }
        if cause.latches() && self.latched.is_none() {
            self.latched = Some(cause);
        }
        let from_rest = self.group == GroupState::Standby && matches!(self.motion, Motion::Hold);
        let decel = path_synchronous_decelerations(&self.v, &self.aqs);
        self.stop = Some(ActiveStop { cause, category, since_ns: now_ns, power_cut: false, from_rest, decel });
        self.motion = Motion::Hold;
        self.group = GroupState::Stopping;
        if category == StopCategory::Cat0 {
            self.cut_power();
        }
    }

    fn cut_power(&mut self) {
        self.power_cmd = false;
        self.v = [0.0; AXES];
        for d in self.drives.drives.iter_mut() {
            d.set_power(false);
            d.set_velocity(0.0);
        }
        if let Some(s) = &mut self.stop {
            s.power_cut = true;
        }
    }

    /// Supervision: the first cause found this cycle, if any.
    fn supervise(&self, now_ns: u64) -> Option<StopCause> {
        for (k, d) in self.drives.drives.iter().enumerate() {
            let s = d.status();
            if let Some(fault) = s.fault {
                let cause = StopCause::DriveFault { joint: k + 1, fault, code: s.code };
                if self.fault_seen[k] != Some(cause) && (self.power_cmd || self.group != GroupState::Disabled) {
                    return Some(cause);
                }
            }
        }
        if matches!(self.group, GroupState::Disabled | GroupState::ErrorStop) {
            return None;
        }
        if let Some(c) = self.input_cause(now_ns) {
            return Some(c);
        }
        match self.motion {
            Motion::Stream { last_ns, source, target, .. } => {
                let limit = match source {
                    SetpointSource::Client => self.cfg.stream_timeout_ms,
                    SetpointSource::IkPipeline => self.cfg.ik_timeout_ms,
                };
                if now_ns.saturating_sub(last_ns) as f64 > limit * 1e6 {
                    return Some(match source {
                        SetpointSource::Client => StopCause::SetpointWatchdog,
                        SetpointSource::IkPipeline => StopCause::IkPipelineWatchdog,
                    });
                }
                for i in 0..AXES {
                    if target[i] > self.soft_max[i] || target[i] < self.soft_min[i] {
                        // Stop now: the braking curve of the interpolation guarantees the
                        // joint still comes to rest inside the soft limit.
                        return Some(StopCause::SoftLimit { joint: i + 1 });
                    }
                }
            }
            Motion::Joint(_) | Motion::Hold | Motion::Homing { .. } => {}
        }
        if self.homed {
            for i in 0..AXES {
                // Past the soft limit by more than the encoder resolution: should never happen.
                if self.q[i] > self.soft_max[i] + 1e-4 || self.q[i] < self.soft_min[i] - 1e-4 {
                    return Some(StopCause::SoftLimit { joint: i + 1 });
                }
                if (self.q_cmd[i] - self.q[i]).abs() > rad_of_deg(self.cfg.following_error_deg) {
                    return Some(StopCause::FollowingError { joint: i + 1 });
                }
            }
            if let Some(w) = &self.cfg.workspace {
                if !w.contains_m(&[self.tcp.x, self.tcp.y, self.tcp.z]) {
                    return Some(StopCause::Workspace);
                }
            }
            if self.mode == Mode::T1 && self.tcp_speed > self.cfg.t1_tcp_speed_mm_s * 1e-3 * 1.05 {
                return Some(StopCause::TcpSpeed);
            }
        }
        None
    }

    /// The reference and feed-forward of this cycle; advances homing and joint moves.
    fn reference(&mut self, now_ns: u64) -> ([f64; AXES], [f64; AXES]) {
        match self.motion {
            Motion::Hold => (self.hold, [0.0; AXES]),
            Motion::Homing { until_ns } => {
                if now_ns >= until_ns {
                    let mut ok = true;
                    for k in 0..AXES {
                        ok &= self.drives.home(k, self.reference_joints[k]);
                    }
                    self.homed = ok && self.drives.homed();
                    if let Some(q) = self.read_joints() {
                        self.q = q;
                        self.q_cmd = q;
                        self.hold = q;
                    }
                    self.motion = Motion::Hold;
                    self.group = GroupState::Standby;
                }
                (self.hold, [0.0; AXES])
            }
            Motion::Joint(m) => {
                if now_ns >= m.duration_ns() {
                    self.hold = m.target();
                    self.motion = Motion::Hold;
                    self.group = GroupState::Standby;
                    (self.hold, [0.0; AXES])
                } else {
                    m.sample(now_ns)
                }
            }
            Motion::Stream { target, ff, .. } => (target, ff),
        }
    }

    fn read_joints(&self) -> Option<[f64; AXES]> {
        let a = self.drives.joint_angles();
        let mut q = [0.0; AXES];
        for (x, v) in q.iter_mut().zip(a) {
            *x = v?;
        }
        Some(q)
    }

    /// First-order interpolation with its bounds (thesis eq. 7.1, step 4 of the cycle).
    ///
    /// # Math
    /// θ̇ = k(θ_ref − θ) + θ̇_ff, then |θ̇| ≤ v_max·scale, |θ̇ − θ̇_prev| ≤ a_max·Δt, and towards a
    /// soft limit |θ̇| ≤ √(2 a_qs d) (d the distance left), so that a quick stop from any
    /// commanded speed ends before the limit. In T1 the whole vector is scaled so that
    /// ‖J_v θ̇‖ ≤ 250 mm/s at the TCP.
    fn interpolate(&mut self, q_ref: &[f64; AXES], ff: &[f64; AXES], dt: f64) {
        let k = self.cfg.interpolation_gain_per_s;
        let scale = self.speed_scale();
        let mut v = [0.0; AXES];
        for i in 0..AXES {
            let vmax = self.vmax[i] * scale;
            let mut x = (k * (q_ref[i] - self.q[i]) + ff[i]).clamp(-vmax, vmax);
            let dv = self.amax[i] * dt;
            x = x.clamp(self.v[i] - dv, self.v[i] + dv);
            let up = (2.0 * self.aqs[i] * (self.soft_max[i] - self.q[i]).max(0.0)).sqrt();
            let down = (2.0 * self.aqs[i] * (self.q[i] - self.soft_min[i]).max(0.0)).sqrt();
            v[i] = x.clamp(-down, up);
        }
        if self.mode == Mode::T1 && self.model.jacobian_geometric_into(&self.q, &mut self.jac).is_ok() {
            let mut lin = Vector3::zeros();
            for i in 0..AXES {
                lin += Vector3::new(self.jac[(0, i)], self.jac[(1, i)], self.jac[(2, i)]) * v[i];
            }
            // Keep a margin under the limit for the drives' velocity-loop overshoot.
            let limit = self.cfg.t1_tcp_speed_mm_s * 1e-3 * 0.98;
            let speed = lin.norm();
            if speed > limit {
                let s = limit / speed;
                v.iter_mut().for_each(|x| *x *= s);
            }
        }
        self.v = v;
    }

    /// The stop ramp: every joint decelerates at its rate of the ramp (at most its
    /// quick-stop rate; [`path_synchronous_decelerations`]).
    fn ramp_down(&mut self, decel: &[f64; AXES], dt: f64) -> bool {
        let mut stopped = true;
        for i in 0..AXES {
            let dv = decel[i] * dt;
            let v = self.v[i];
            self.v[i] = if v > dv {
                v - dv
            } else if v < -dv {
                v + dv
            } else {
                0.0
            };
            stopped &= self.v[i] == 0.0;
        }
        stopped
    }

    /// One control cycle at time `now_ns` (call it every `period_ns`).
    pub fn step(&mut self, now_ns: u64) {
        let dt = self.cfg.period_ns as f64 * 1e-9;
        self.now_ns = now_ns;
        // 1. Read drives (and advance a reset that waits for them).
        D::exchange_set(&mut self.drives.drives, dt);
        self.advance_reset(now_ns);
        if self.homed {
            match self.read_joints() {
                Some(q) => {
                    self.q = q;
                    if let Ok(t) = self.model.fk_tcp(&self.q) {
                        self.tcp = t.translation.vector;
                        // TCP speed over the last SPEED_WINDOW cycles: one cycle's difference
                        // would be mostly encoder quantisation (1e-5 rad ≈ 7 mm/s at 1 kHz).
                        if !self.tcp_known {
                            self.tcp_hist = [self.tcp; SPEED_WINDOW];
                            self.tcp_known = true;
                        }
                        let oldest = self.tcp_hist[self.tcp_idx];
                        self.tcp_hist[self.tcp_idx] = self.tcp;
                        self.tcp_idx = (self.tcp_idx + 1) % SPEED_WINDOW;
                        self.tcp_speed = (self.tcp - oldest).norm() / (dt * SPEED_WINDOW as f64);
                    }
                }
                None => {
                    // An encoder failed: the drive fault stops us below.
                    self.homed = false;
                    self.tcp_known = false;
                }
            }
        }
        if self.group == GroupState::Disabled && self.power_cmd && self.all_powered() {
            self.group = GroupState::Standby;
            self.hold = self.q;
            self.q_ref = self.q;
            self.q_cmd = self.q;
            self.v = [0.0; AXES];
        }
        // 2. Supervise.
        for (k, d) in self.drives.drives.iter().enumerate() {
            if d.status().fault.is_none() {
                self.fault_seen[k] = None;
            }
        }
        if let Some(c) = self.supervise(now_ns) {
            if let StopCause::DriveFault { joint, fault, .. } = c {
                // A bus-wide fault is reported by every drive: one stop for all of them.
                for (k, d) in self.drives.drives.iter().enumerate() {
                    let s = d.status();
                    if k + 1 == joint || (fault.bus_wide() && s.fault == Some(fault)) {
                        self.fault_seen[k] = Some(StopCause::DriveFault { joint: k + 1, fault, code: s.code });
                    }
                }
            }
            self.begin_stop(c, now_ns);
        }
        // 3.–4. Reference and interpolation, or the stop ramp.
        if let Some(s) = self.stop {
            let stopped = self.ramp_down(&s.decel, dt);
            let since = now_ns.saturating_sub(s.since_ns) as f64 * 1e-9;
            match s.category {
                StopCategory::Cat0 => {}
                StopCategory::Cat1 => {
                    if !s.power_cut && (stopped || since >= self.cfg.brake_delay_ms * 1e-3) {
                        self.cut_power();
                    }
                }
                StopCategory::Cat2 => {}
            }
            let done = match s.category {
                StopCategory::Cat2 => stopped,
                _ => self.drives.drives.iter().all(|d| d.status().brake == BrakeState::Engaged) || since > 1.0,
            };
            if done {
                self.stop = None;
                if !(s.from_rest && s.category == StopCategory::Cat2) {
                    self.hold = self.q;
                }
                // The reference is where the stop left the arm, from this cycle on (not the
                // motion's last target, which the stop never reached).
                self.q_ref = self.hold;
                self.motion = Motion::Hold;
                self.group = if self.latched.is_some() {
                    GroupState::ErrorStop
                } else if self.all_powered() {
                    GroupState::Standby
                } else {
                    GroupState::Disabled
                };
            }
        } else if matches!(self.group, GroupState::Standby | GroupState::Moving | GroupState::Homing) && self.homed {
            let (r, ff) = self.reference(now_ns);
            self.q_ref = r;
            self.interpolate(&r, &ff, dt);
        } else if self.group == GroupState::Homing {
            let _ = self.reference(now_ns);
            self.v = [0.0; AXES];
        } else {
            self.v = [0.0; AXES];
        }
        // 5. Write drives.
        let powered = self.power_cmd;
        if powered {
            self.drives.set_joint_velocities(&self.v);
            for i in 0..AXES {
                self.q_cmd[i] += self.v[i] * dt;
            }
        } else {
            self.v = [0.0; AXES];
            self.drives.set_joint_velocities(&self.v);
            self.q_cmd = self.q;
        }
    }

    /// The state of the last cycle.
    pub fn snapshot(&self) -> Snapshot {
        let mut powered = [false; AXES];
        let mut brakes = [BrakeState::Engaged; AXES];
        let mut axes = [AxisState::Disabled; AXES];
        let mut fe = [0.0; AXES];
        for (k, d) in self.drives.drives.iter().enumerate() {
            let s = d.status();
            powered[k] = s.powered;
            brakes[k] = s.brake;
            fe[k] = self.q_cmd[k] - self.q[k];
            axes[k] = if s.fault.is_some() || self.group == GroupState::ErrorStop {
                AxisState::ErrorStop
            } else if !s.powered {
                AxisState::Disabled
            } else {
                match (self.group, &self.motion) {
                    (GroupState::Homing, _) => AxisState::Homing,
                    (GroupState::Stopping, _) => AxisState::Stopping,
                    (GroupState::Moving, Motion::Joint(_)) => AxisState::DiscreteMotion,
                    (GroupState::Moving, Motion::Stream { .. }) => AxisState::ContinuousMotion,
                    _ => AxisState::Standstill,
                }
            };
        }
        Snapshot {
            time_ns: self.now_ns,
            group: self.group,
            axes,
            mode: self.mode,
            inputs: self.inputs,
            homed: self.homed,
            joints: self.q,
            velocities: self.v,
            reference: self.q_ref,
            following_error: fe,
            powered,
            brakes,
            tcp_m: [self.tcp.x, self.tcp.y, self.tcp.z],
            tcp_speed_m_s: self.tcp_speed,
            stopping: self.stop.map(|s| s.cause),
            latched: self.latched,
            io_silent: self.io_silent(self.now_ns),
        }
    }
}
