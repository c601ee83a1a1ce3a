//! The application of an emulated SubDevice: a CiA 402 servo drive (IEC 61800-7-201) whose
//! power stage, brake and motor are zenarm's simulated servo ([`SimDrive`]).
//!
//! The drive's state machine follows the CiA 402 device control diagram: switch-on
//! disabled → ready to switch on → switched on → operation enabled, with quick stop and
//! fault / fault reset. In cyclic synchronous position mode (CSP, mode 8) it closes a
//! position loop around the simulated velocity loop; in cyclic synchronous velocity mode
//! (CSV, mode 9) it passes the target velocity on.

use std::f64::consts::TAU;

use zenarm_controller::config::DriveConfig;
use zenarm_controller::drive::{BrakeState, Drive, SimDrive};

/// Mode of operation: cyclic synchronous position (0x6060 = 8).
pub const MODE_CSP: i8 = 8;
/// Mode of operation: cyclic synchronous velocity (0x6060 = 9).
pub const MODE_CSV: i8 = 9;

/// Position loop gain of the emulated drive (1/s): the lag behind a CSP target beyond
/// the feed-forward decays with this rate.
pub const POSITION_GAIN_PER_S: f64 = 200.0;

/// `0x60FD` bit set while the holding brake is lifted (manufacturer-specific bits 16–31;
/// this emulator's choice, documented in docs/ethercat.md).
pub const DI_BRAKE_RELEASED: u32 = 1 << 16;
/// `0x60FD` bit set while the holding brake grips.
pub const DI_BRAKE_ENGAGED: u32 = 1 << 17;

/// The states of the CiA 402 device control state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Initialising after power-up (left by itself).
    NotReadyToSwitchOn,
    /// No high voltage allowed.
    SwitchOnDisabled,
    /// Ready; the power stage is off.
    ReadyToSwitchOn,
    /// The power stage may be switched on.
    SwitchedOn,
    /// The drive follows its set-points.
    OperationEnabled,
    /// Quick stop: decelerating, then switch-on disabled.
    QuickStopActive,
    /// A fault was detected: the power stage is off until a fault reset.
    Fault,
}

/// One emulated CiA 402 drive.
#[derive(Debug, Clone)]
pub struct Cia402 {
    /// The simulated servo behind the drive profile.
    pub sim: SimDrive,
    state: State,
    /// Controlword (0x6040) as last received.
    pub controlword: u16,
    prev_controlword: u16,
    /// Modes of operation (0x6060).
    pub mode: i8,
    /// Target position (0x607A), increments.
    pub target_position: i32,
    /// Target velocity (0x60FF), increments/s.
    pub target_velocity: i32,
    /// Error code (0x603F).
    pub error_code: u16,
    /// An injected fault with its CiA 402 error code (tests): the drive faults while set.
    pub inject: Option<u16>,
    /// Whether 0x60FD reports the brake in bits 16/17 (this emulator's convention; most
    /// real drives report nothing there: `--no-brake-bits`).
    pub brake_bits: bool,
    increments: f64,
    encoder_offset: i64,
    prev_target: Option<f64>,
}

impl Cia402 {
    /// A drive whose motor stands at `motor_angle` (rad) with its encoder counting from
    /// `encoder_offset` there (an incremental encoder powers up anywhere).
    pub fn new(c: &DriveConfig, motor_angle: f64, encoder_offset: i64) -> Self {
        Self {
            sim: SimDrive::new(c, motor_angle, encoder_offset),
            state: State::NotReadyToSwitchOn,
            controlword: 0,
            prev_controlword: 0,
            mode: MODE_CSP,
            target_position: 0,
            target_velocity: 0,
            error_code: 0,
            inject: None,
            brake_bits: true,
            increments: c.encoder_increments as f64,
            encoder_offset,
            prev_target: None,
        }
    }

    /// The state machine's state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Position actual value (0x6064): the encoder in increments, as the 32-bit object wraps.
    pub fn position_actual(&self) -> i32 {
        self.sim.status().encoder.unwrap_or(0) as i32
    }

    /// Velocity actual value (0x606C), increments/s.
    pub fn velocity_actual(&self) -> i32 {
        (self.sim.true_velocity() / TAU * self.increments).round() as i32
    }

    /// Whether the power stage is on and the brake lifted: only then is "operation
    /// enabled" reported (the drive holds "switched on" while its brake lifts).
    fn ready(&self) -> bool {
        let s = self.sim.status();
        s.powered && s.brake == BrakeState::Released
    }

    /// Statusword (0x6041): bits 0–6 after the state, bit 4 voltage enabled, bit 9 remote.
    pub fn statusword(&self) -> u16 {
        let base = match self.state {
            State::NotReadyToSwitchOn => 0x0000,
            State::SwitchOnDisabled => 0x0040,
            State::ReadyToSwitchOn => 0x0021,
            State::SwitchedOn => 0x0033,
            State::OperationEnabled if self.ready() => 0x0037,
            State::OperationEnabled => 0x0033,
            State::QuickStopActive => 0x0017,
            State::Fault => 0x0008,
        };
        base | 0x0200
    }

    /// Modes of operation display (0x6061).
    pub fn mode_display(&self) -> i8 {
        self.mode
    }

    /// Digital inputs (0x60FD): the brake feedback bits.
    pub fn digital_inputs(&self) -> u32 {
        if !self.brake_bits {
            return 0;
        }
        match self.sim.status().brake {
            BrakeState::Released => DI_BRAKE_RELEASED,
            BrakeState::Engaged => DI_BRAKE_ENGAGED,
            _ => 0,
        }
    }

    /// Runs the device control state machine on the controlword (`op`: the SubDevice is in
    /// OP, so its outputs are valid; outside OP the drive is disabled).
    fn device_control(&mut self, op: bool) {
        let cw = if op { self.controlword } else { 0 };
        let reset_edge = cw & 0x80 != 0 && self.prev_controlword & 0x80 == 0;
        self.prev_controlword = cw;
        if let Some(code) = self.inject.or(self.sim.status().fault.map(|_| 0x2310)) {
            if self.state != State::Fault {
                self.error_code = code;
            }
            self.state = State::Fault;
            return;
        }
        // Command bits after CiA 402 table "device control commands".
        let shutdown = cw & 0x87 == 0x06;
        let switch_on = cw & 0x8F == 0x07;
        let enable = cw & 0x8F == 0x0F;
        let disable_voltage = cw & 0x82 == 0x00;
        let quick_stop = cw & 0x86 == 0x02;
        self.state = match self.state {
            State::NotReadyToSwitchOn => State::SwitchOnDisabled,
            State::Fault if reset_edge => {
                self.error_code = 0;
                self.sim.acknowledge();
                State::SwitchOnDisabled
            }
            State::Fault => State::Fault,
            State::SwitchOnDisabled if shutdown => State::ReadyToSwitchOn,
            State::SwitchOnDisabled => State::SwitchOnDisabled,
            State::ReadyToSwitchOn if switch_on => State::SwitchedOn,
            State::ReadyToSwitchOn if enable => State::OperationEnabled,
            State::ReadyToSwitchOn if disable_voltage || quick_stop => State::SwitchOnDisabled,
            State::ReadyToSwitchOn => State::ReadyToSwitchOn,
            State::SwitchedOn if enable => State::OperationEnabled,
            State::SwitchedOn if shutdown => State::ReadyToSwitchOn,
            State::SwitchedOn if disable_voltage || quick_stop => State::SwitchOnDisabled,
            State::SwitchedOn => State::SwitchedOn,
            State::OperationEnabled if enable => State::OperationEnabled,
            State::OperationEnabled if switch_on => State::SwitchedOn,
            State::OperationEnabled if shutdown => State::ReadyToSwitchOn,
            State::OperationEnabled if quick_stop => State::QuickStopActive,
            State::OperationEnabled => State::SwitchOnDisabled,
            State::QuickStopActive if self.sim.true_velocity().abs() < 1e-3 => State::SwitchOnDisabled,
            State::QuickStopActive => State::QuickStopActive,
        };
    }

    /// One drive cycle of `dt` seconds (its SYNC0 period under distributed clocks).
    pub fn step(&mut self, dt: f64, op: bool) {
        self.device_control(op);
        let enabled = self.state == State::OperationEnabled;
        self.sim.set_power(enabled || self.state == State::QuickStopActive);
        let k = TAU / self.increments;
        let v = if enabled && self.ready() {
            match self.mode {
                MODE_CSV => f64::from(self.target_velocity) * k,
                _ => {
                    // CSP: feed-forward of the target's rate plus a proportional position loop
                    // on the drive's own encoder (unwrapping the 32-bit target near ours).
                    let actual = self.sim.status().encoder.unwrap_or(0);
                    let delta = self.target_position.wrapping_sub(actual as i32);
                    let target = (actual + i64::from(delta) - self.encoder_offset) as f64 * k;
                    let measured = (actual - self.encoder_offset) as f64 * k;
                    let ff = self.prev_target.map_or(0.0, |p| (target - p) / dt);
                    self.prev_target = Some(target);
                    ff + POSITION_GAIN_PER_S * (target - measured)
                }
            }
        } else {
            self.prev_target = None;
            0.0
        };
        self.sim.set_velocity(v);
        self.sim.exchange(dt);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn enable(d: &mut Cia402) {
        for cw in [0x06, 0x07, 0x0F] {
            d.controlword = cw;
            d.step(1e-3, true);
        }
        for _ in 0..200 {
            d.step(1e-3, true);
        }
    }

    #[test]
    fn the_state_machine_reaches_operation_enabled_and_follows_a_csp_target() {
        let mut d = Cia402::new(&DriveConfig::default(), 1.0, 5000);
        d.step(1e-3, true);
        assert_eq!(d.statusword() & 0x4F, 0x40, "switch-on disabled");
        d.target_position = d.position_actual();
        enable(&mut d);
        assert_eq!(d.statusword() & 0x6F, 0x27, "operation enabled: {:#06x}", d.statusword());
        // A ramp of 1000 increments per ms for 100 ms: the drive follows within one cycle's
        // step (it reaches each target within its SYNC0 period).
        let start = d.position_actual();
        for i in 1..=100 {
            d.target_position = start + 1000 * i;
            d.step(1e-3, true);
        }
        let lag = d.target_position - d.position_actual();
        assert!(lag.abs() <= 1100, "lag {lag} increments");
        // Disable voltage: the power stage goes off.
        d.controlword = 0x00;
        d.step(1e-3, true);
        assert_eq!(d.statusword() & 0x4F, 0x40);
    }

    #[test]
    fn a_fault_holds_until_its_cause_is_gone_and_a_reset_edge_comes() {
        let mut d = Cia402::new(&DriveConfig::default(), 0.0, 0);
        d.target_position = d.position_actual();
        enable(&mut d);
        d.inject = Some(0x7500);
        d.step(1e-3, true);
        assert_eq!(d.statusword() & 0x4F, 0x08);
        assert_eq!(d.error_code, 0x7500);
        d.controlword = 0x80;
        d.step(1e-3, true);
        assert_eq!(d.state(), State::Fault, "the cause is still there");
        d.inject = None;
        d.controlword = 0x00;
        d.step(1e-3, true);
        d.controlword = 0x80;
        d.step(1e-3, true);
        assert_eq!(d.state(), State::SwitchOnDisabled);
        assert_eq!(d.error_code, 0);
    }

    #[test]
    fn in_csv_the_drive_runs_at_its_target_velocity() {
        let mut d = Cia402::new(&DriveConfig::default(), 0.0, 0);
        d.mode = MODE_CSV;
        d.step(1e-3, true);
        enable(&mut d);
        assert_eq!(d.statusword() & 0x6F, 0x27);
        // 16384 increments/s: one motor turn per second.
        d.target_velocity = 16384;
        for _ in 0..100 {
            d.step(1e-3, true);
        }
        let v = d.velocity_actual();
        assert!((v - 16384).abs() < 50, "velocity actual {v}");
        let p0 = d.position_actual();
        for _ in 0..500 {
            d.step(1e-3, true);
        }
        let moved = d.position_actual() - p0;
        assert!((moved - 8192).abs() < 100, "half a turn in 0.5 s: {moved}");
    }

    #[test]
    fn leaving_op_disables_the_drive() {
        let mut d = Cia402::new(&DriveConfig::default(), 0.0, 0);
        d.target_position = d.position_actual();
        enable(&mut d);
        d.step(1e-3, false);
        assert_eq!(d.state(), State::SwitchOnDisabled);
    }
}
