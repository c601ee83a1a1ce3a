//! Drives: the `Drive` trait (one servo axis on a fieldbus) and its simulation.
//!
//! A drive takes a cyclic **motor** velocity command (PLCopen `MC_MoveVelocity` /
//! cyclic velocity, thesis 5.4.1), reports its motor encoder in increments, and owns a
//! power stage and a holding brake. [`DriveSet`] turns six of them into joint space:
//! gear ratios, the axis 5 → 6 wrist coupling, encoder scaling and the homing offsets.

use std::f64::consts::TAU;

use crate::AXES;
use crate::config::DriveConfig;

/// State of a holding brake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BrakeState {
    /// Gripping: the joint cannot move.
    Engaged,
    /// Power is on; the brake is lifting.
    Releasing,
    /// Lifted: the drive moves the joint.
    Released,
    /// Power is off; the brake is closing (the joint may still coast).
    Engaging,
}

/// Faults a drive reports (and that tests inject).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveFault {
    /// The power stage tripped.
    Drive,
    /// The encoder signal is lost.
    Encoder,
    /// The brake does not grip.
    Brake,
    /// Fieldbus: process-data frames lost in a row beyond the bound (code: how many).
    FramesLost,
    /// Fieldbus: the drive no longer answers (dropped from the bus).
    Missing,
    /// Fieldbus: the drive's bus interface left its operational state (code: the AL
    /// status code, e.g. 0x001B sync manager watchdog).
    LeftOp,
    /// Fieldbus: the working counter does not match (code: the one received).
    WorkingCounter,
}

impl DriveFault {
    /// The fault in words.
    pub fn describe(self) -> &'static str {
        match self {
            DriveFault::Drive => "drive fault",
            DriveFault::Encoder => "encoder fault",
            DriveFault::Brake => "brake fault",
            DriveFault::FramesLost => "process-data frames lost",
            DriveFault::Missing => "no longer on the fieldbus",
            DriveFault::LeftOp => "left the fieldbus's operational state",
            DriveFault::WorkingCounter => "fieldbus working counter mismatch",
        }
    }

    /// The fault's name on the wire (`drive`, `frames-lost`).
    pub fn name(self) -> &'static str {
        match self {
            DriveFault::Drive => "drive",
            DriveFault::Encoder => "encoder",
            DriveFault::Brake => "brake",
            DriveFault::FramesLost => "frames-lost",
            DriveFault::Missing => "missing",
            DriveFault::LeftOp => "left-op",
            DriveFault::WorkingCounter => "working-counter",
        }
    }

    /// Whether the fault is the fieldbus's rather than one drive's.
    pub fn bus_wide(self) -> bool {
        matches!(self, DriveFault::FramesLost | DriveFault::WorkingCounter)
    }
}

/// What a drive reports each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveStatus {
    /// Power stage on and ready.
    pub powered: bool,
    /// The holding brake.
    pub brake: BrakeState,
    /// An active fault.
    pub fault: Option<DriveFault>,
    /// Motor encoder position in increments (`None` when the encoder has failed).
    pub encoder: Option<i64>,
    /// The code of the active fault: a CiA 402 error code (0x603F), an AL status code, a
    /// count of lost frames; 0 when there is none or the drive gives none.
    pub code: u16,
}

/// How clearing a drive's latched fault stands ([`Drive::acknowledge`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetProgress {
    /// No fault is left.
    Cleared,
    /// Still clearing (a fieldbus drive's reset takes bus cycles); ask again next cycle.
    Pending,
    /// The fault stays: its cause is not gone ([`Drive::status`] says what it is).
    Refused,
}

/// One servo axis behind a fieldbus.
pub trait Drive {
    /// Switches the power stage on or off (off engages the brake).
    fn set_power(&mut self, on: bool);
    /// The cyclic velocity command for this cycle (motor rad/s).
    fn set_velocity(&mut self, motor_rad_s: f64);
    /// The last status.
    fn status(&self) -> DriveStatus;
    /// One fieldbus cycle of `dt_s` seconds (a real drive exchanges its process data here).
    fn exchange(&mut self, dt_s: f64);
    /// Starts clearing a latched fault (its cause must be gone). A drive that clears at
    /// once answers [`ResetProgress::Cleared`] or [`ResetProgress::Refused`]; one that
    /// needs fieldbus cycles answers [`ResetProgress::Pending`], and the controller asks
    /// [`Drive::reset_progress`] every cycle after — never waiting inside a call.
    fn acknowledge(&mut self) -> ResetProgress;
    /// How the clearing begun by [`Drive::acknowledge`] stands now (by default: cleared
    /// when the drive reports no fault).
    fn reset_progress(&self) -> ResetProgress {
        if self.status().fault.is_none() { ResetProgress::Cleared } else { ResetProgress::Refused }
    }
    /// Motor angle (rad) at the homing reference mark, when the drive is on it.
    fn reference_angle(&self) -> Option<f64>;
    /// One fieldbus cycle for all the drives of a set: a bus that carries every drive's
    /// process data in one frame (EtherCAT) exchanges them together here; by default each
    /// drive exchanges on its own.
    fn exchange_set(drives: &mut [Self], dt_s: f64)
    where
        Self: Sized,
    {
        for d in drives {
            d.exchange(dt_s);
        }
    }
}

/// The simulated servo: first-order velocity loop, brake, power stage, encoder, faults.
#[derive(Debug, Clone)]
pub struct SimDrive {
    tau: f64,
    coast_tau: f64,
    release: f64,
    engage: f64,
    power_on: f64,
    increments: f64,
    power_cmd: bool,
    powered: bool,
    power_timer: f64,
    brake: BrakeState,
    brake_timer: f64,
    vel: f64,
    pos: f64,
    cmd: f64,
    encoder_offset: i64,
    /// Injected faults (for tests): drive, encoder, brake.
    pub inject: [bool; 3],
    /// Injected mechanical stall (for tests): the joint does not move although powered,
    /// and the drive reports nothing — only following-error supervision can see it.
    pub stall: bool,
    latched: Option<DriveFault>,
}

impl SimDrive {
    /// A drive with the given parameters; the motor starts at `motor_angle` (rad) and
    /// the encoder counter at an arbitrary offset (an incremental encoder knows nothing
    /// until homed).
    pub fn new(c: &DriveConfig, motor_angle: f64, encoder_offset: i64) -> Self {
        Self {
            tau: c.velocity_time_constant_ms * 1e-3,
            coast_tau: c.coast_time_constant_ms * 1e-3,
            release: c.brake_release_ms * 1e-3,
            engage: c.brake_engage_ms * 1e-3,
            power_on: c.power_on_ms * 1e-3,
            increments: c.encoder_increments as f64,
            power_cmd: false,
            powered: false,
            power_timer: 0.0,
            brake: BrakeState::Engaged,
            brake_timer: 0.0,
            vel: 0.0,
            pos: motor_angle,
            cmd: 0.0,
            encoder_offset,
            inject: [false; 3],
            stall: false,
            latched: None,
        }
    }

    /// The true motor angle (rad): what the simulation knows and a real drive does not.
    pub fn true_angle(&self) -> f64 {
        self.pos
    }

    /// The true motor velocity (rad/s).
    pub fn true_velocity(&self) -> f64 {
        self.vel
    }
}

impl Drive for SimDrive {
    fn set_power(&mut self, on: bool) {
        self.power_cmd = on;
    }

    fn set_velocity(&mut self, motor_rad_s: f64) {
        self.cmd = if motor_rad_s.is_finite() { motor_rad_s } else { 0.0 };
    }

    fn status(&self) -> DriveStatus {
        let fault = self.latched.or(if self.inject[1] {
            Some(DriveFault::Encoder)
        } else if self.inject[2] && self.brake != BrakeState::Released {
            Some(DriveFault::Brake)
        } else {
            None
        });
        let encoder = if self.inject[1] {
            None
        } else {
            Some((self.pos / TAU * self.increments).floor() as i64 + self.encoder_offset)
        };
        DriveStatus { powered: self.powered, brake: self.brake, fault, encoder, code: 0 }
    }

    fn exchange(&mut self, dt: f64) {
        if self.inject[0] {
            self.latched = Some(DriveFault::Drive);
        }
        // Power stage: a drive fault trips it.
        if self.power_cmd && self.latched.is_none() {
            self.power_timer += dt;
            self.powered = self.power_timer >= self.power_on;
        } else {
            self.power_timer = 0.0;
            self.powered = false;
        }
        // Holding brake: released only while powered; engaged when not.
        match (self.powered, self.brake) {
            (true, BrakeState::Engaged | BrakeState::Engaging) => {
                self.brake = BrakeState::Releasing;
                self.brake_timer = 0.0;
            }
            (true, BrakeState::Releasing) => {
                self.brake_timer += dt;
                if self.brake_timer >= self.release {
                    self.brake = BrakeState::Released;
                }
            }
            (false, BrakeState::Released | BrakeState::Releasing) => {
                self.brake = BrakeState::Engaging;
                self.brake_timer = 0.0;
            }
            (false, BrakeState::Engaging) => {
                self.brake_timer += dt;
                // A faulty brake never grips.
                if self.brake_timer >= self.engage && !self.inject[2] {
                    self.brake = BrakeState::Engaged;
                }
            }
            _ => {}
        }
        // Motion: the velocity loop while powered and released; held while the brake lifts;
        // stopped by a gripping brake; coasting otherwise.
        self.vel = match (self.powered, self.brake) {
            _ if self.stall => 0.0,
            (true, BrakeState::Released) => self.vel + (self.cmd - self.vel) * (1.0 - (-dt / self.tau).exp()),
            (true, _) => 0.0,
            (false, BrakeState::Engaged) => 0.0,
            (false, _) => self.vel * (-dt / self.coast_tau).exp(),
        };
        self.pos += self.vel * dt;
    }

    fn acknowledge(&mut self) -> ResetProgress {
        if !self.inject[0] {
            self.latched = None;
        }
        if self.latched.is_none() && !self.inject[1] && !self.inject[2] {
            ResetProgress::Cleared
        } else {
            ResetProgress::Refused
        }
    }

    fn reference_angle(&self) -> Option<f64> {
        Some(self.pos)
    }
}

/// Six drives seen in joint space.
///
/// # Math
/// Motor angle φ, joint angle θ, gear ratio gₖ (motor revolutions per joint revolution,
/// thesis eq. 6.4), wrist coupling κ: θₖ = φₖ/gₖ for k = 1…5 and θ₆ = φ₆/g₆ − κθ₅, so
/// φ̇ₖ = gₖθ̇ₖ and φ̇₆ = g₆(θ̇₆ + κθ̇₅). Encoder: φ = 2π·n/N for n increments of N per turn.
#[derive(Debug, Clone)]
pub struct DriveSet<D: Drive> {
    /// The drives, J1…J6.
    pub drives: [D; AXES],
    gear: [f64; AXES],
    kappa: f64,
    increments: f64,
    /// Motor angle of increment 0, per drive, found by homing (`None`: not homed).
    zero: [Option<f64>; AXES],
}

impl<D: Drive> DriveSet<D> {
    /// Wraps six drives.
    pub fn new(drives: [D; AXES], c: &DriveConfig) -> Self {
        Self {
            drives,
            gear: c.gear_ratios,
            kappa: c.coupling_5_6,
            increments: c.encoder_increments as f64,
            zero: [None; AXES],
        }
    }

    /// Motor angle of drive `k` from its encoder relative to the homing zero.
    fn motor_angle(&self, k: usize) -> Option<f64> {
        let n = self.drives[k].status().encoder?;
        let z = self.zero[k]?;
        Some(n as f64 * TAU / self.increments - z)
    }

    /// Joint angles (rad) from the encoders; `None` for an unhomed axis or a failed encoder.
    pub fn joint_angles(&self) -> [Option<f64>; AXES] {
        let mut t = [None; AXES];
        for (k, slot) in t.iter_mut().enumerate() {
            *slot = self.motor_angle(k).map(|phi| phi / self.gear[k]);
        }
        // Undo the wrist coupling: θ₆ = φ₆/g₆ − κθ₅.
        t[5] = match (t[5], t[4]) {
            (Some(a), Some(b)) => Some(a - self.kappa * b),
            _ => None,
        };
        t
    }

    /// Sends joint velocities (rad/s) as motor velocity commands.
    pub fn set_joint_velocities(&mut self, v: &[f64; AXES]) {
        for k in 0..5 {
            self.drives[k].set_velocity(self.gear[k] * v[k]);
        }
        self.drives[5].set_velocity(self.gear[5] * (v[5] + self.kappa * v[4]));
    }

    /// Homes drive `k` at its reference mark so that the joint reads `joint_angle` there
    /// (the B&R "direct" homing the thesis used). Axis 6 needs axis 5 homed first.
    pub fn home(&mut self, k: usize, joint_angle: f64) -> bool {
        let Some(n) = self.drives[k].status().encoder else { return false };
        let raw = n as f64 * TAU / self.increments;
        let motor = if k == 5 {
            let Some(t5) = self.joint_angles()[4] else { return false };
            self.gear[5] * (joint_angle + self.kappa * t5)
        } else {
            self.gear[k] * joint_angle
        };
        self.zero[k] = Some(raw - motor);
        true
    }

    /// Whether every axis is homed.
    pub fn homed(&self) -> bool {
        self.zero.iter().all(Option::is_some)
    }

    /// Forgets the homing (e.g. after an encoder fault).
    pub fn unhome(&mut self, k: usize) {
        self.zero[k] = None;
    }

    /// The gear ratios in use.
    pub fn gear_ratios(&self) -> [f64; AXES] {
        self.gear
    }
}

/// Gear ratio from a measurement, thesis section 6.4.
///
/// # Math
/// i = θ_out / (c θ′_in) (eq. 6.1–6.3) with θ_out the measured joint rotation (rad), θ′_in
/// the encoder increments it took and c = 2π/N the conversion factor; the drives want
/// motor revolutions per joint revolution, 1/i (eq. 6.4).
///
/// # Example
/// ```
/// use zenarm_controller::drive::gear_ratio_from_measurement;
/// // Half a joint turn took 8 motor turns of a 16384-increment encoder: ratio 16.
/// let g = gear_ratio_from_measurement(std::f64::consts::PI, 8 * 16384, 16384).unwrap();
/// assert!((g - 16.0).abs() < 1e-12);
/// assert!(gear_ratio_from_measurement(0.0, 100, 16384).is_none());
/// ```
pub fn gear_ratio_from_measurement(joint_rotation_rad: f64, increments: i64, per_rev: u32) -> Option<f64> {
    if !joint_rotation_rad.is_finite() || joint_rotation_rad.abs() < 1e-9 || increments == 0 || per_rev == 0 {
        return None;
    }
    let c = TAU / per_rev as f64;
    let i = joint_rotation_rad / (c * increments as f64);
    Some(1.0 / i)
}

/// Runs the thesis's gear-ratio estimation on one simulated drive: powers it, turns the
/// joint through `joint_rotation_rad` (the "known or easily measurable angle", here read
/// from the simulation as an external measurement would be) at `joint_speed` rad/s, and
/// computes the ratio from the encoder increments. `true_ratio` is the simulated gear.
/// Returns `None` if the drive cannot move (fault) within the time allowed.
pub fn estimate_gear_ratio(
    drive: &mut SimDrive,
    true_ratio: f64,
    joint_rotation_rad: f64,
    joint_speed: f64,
    per_rev: u32,
    dt: f64,
) -> Option<f64> {
    drive.set_power(true);
    let mut t = 0.0;
    while drive.status().brake != BrakeState::Released {
        drive.exchange(dt);
        t += dt;
        if t > 5.0 {
            return None;
        }
    }
    let n0 = drive.status().encoder?;
    let start = drive.true_angle() / true_ratio;
    // Turn until the (externally measured) joint angle has moved by the known angle,
    // slowing down near the mark, then let the velocity loop settle.
    let mut moved = 0.0;
    while (moved - joint_rotation_rad).abs() > 1e-7 {
        let rest = joint_rotation_rad - moved;
        let v = (rest * 20.0).clamp(-joint_speed, joint_speed);
        drive.set_velocity(v * true_ratio);
        drive.exchange(dt);
        moved = drive.true_angle() / true_ratio - start;
        t += dt;
        if t > 60.0 {
            return None;
        }
    }
    drive.set_velocity(0.0);
    for _ in 0..200 {
        drive.exchange(dt);
    }
    let measured = drive.true_angle() / true_ratio - start;
    let n1 = drive.status().encoder?;
    gear_ratio_from_measurement(measured, n1 - n0, per_rev)
}
