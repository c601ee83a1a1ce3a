//! One EtherCAT drive seen through the [`Drive`] trait; the six of a robot share the bus
//! and exchange in one frame ([`Drive::exchange_set`]).

use std::f64::consts::TAU;
use std::sync::{Arc, Mutex, MutexGuard};

use zenarm_controller::drive::{BrakeState, Drive, DriveFault, DriveStatus, ResetProgress};

use crate::bus::{BrakeFeedback, BusFault, DI_BRAKE_ENGAGED, DI_BRAKE_RELEASED, Progress};
use crate::master::Master;

/// Axis `k` of an EtherCAT bus.
pub struct EcAxis {
    bus: Arc<Mutex<Master>>,
    k: usize,
    power: bool,
    velocity: f64,
    status: DriveStatus,
    increments: f64,
    brake: BrakeFeedback,
    /// `drive.brake_release_ms` and `drive.brake_engage_ms` (s), for [`BrakeFeedback::Drive`].
    release_s: f64,
    engage_s: f64,
    /// How long operation has been enabled (positive) or not (negative), s.
    enabled_for_s: f64,
}

impl EcAxis {
    /// The robot's axes on `master`, J1 first (bus order), each with its brake feedback
    /// (`brakes[k]`, or the last given for the rest; [`BrakeFeedback::Drive`] when none)
    /// and the brake's release and engage times (ms) from the drive configuration.
    pub fn axes(
        master: Master,
        increments: u32,
        brakes: &[BrakeFeedback],
        release_ms: f64,
        engage_ms: f64,
    ) -> Vec<EcAxis> {
        let n = master.axes.len();
        let bus = Arc::new(Mutex::new(master));
        (0..n)
            .map(|k| EcAxis {
                bus: bus.clone(),
                k,
                power: false,
                velocity: 0.0,
                status: DriveStatus { powered: false, brake: BrakeState::Engaged, fault: None, encoder: None, code: 0 },
                increments: f64::from(increments),
                brake: brakes.get(k).or(brakes.last()).copied().unwrap_or_default(),
                release_s: release_ms.max(0.0) * 1e-3,
                engage_s: engage_ms.max(0.0) * 1e-3,
                enabled_for_s: -1e9,
            })
            .collect()
    }

    /// The shared bus (for statistics).
    pub fn bus(&self) -> Arc<Mutex<Master>> {
        self.bus.clone()
    }

    fn lock(&self) -> Option<MutexGuard<'_, Master>> {
        self.bus.lock().ok()
    }

    /// This axis's status from the bus's last cycle (`dt`: the cycle's length, s).
    fn read(&mut self, m: &Master, dt: f64) {
        let a = &m.axes[self.k];
        let powered = a.enabled();
        // Time with operation enabled (or not), for a brake the drive controls itself.
        self.enabled_for_s = match (powered, self.enabled_for_s > 0.0) {
            (true, true) => self.enabled_for_s + dt,
            (true, false) => dt,
            (false, false) => self.enabled_for_s - dt,
            (false, true) => -dt,
        };
        let brake =
            brake_state(self.brake, self.enabled_for_s, (self.release_s, self.engage_s), powered, a.digital_inputs);
        let (fault, code) = match m.fault {
            Some(BusFault::FramesLost { count }) => (Some(DriveFault::FramesLost), count.min(0xFFFF) as u16),
            Some(BusFault::WorkingCounter { got, .. }) => (Some(DriveFault::WorkingCounter), got),
            Some(f @ BusFault::Missing { drive }) if drive == self.k + 1 => (Some(DriveFault::Missing), f.code()),
            Some(BusFault::LeftOp { drive, code }) if drive == self.k + 1 => (Some(DriveFault::LeftOp), code),
            _ if a.faulted() => (Some(DriveFault::Drive), a.error_code),
            _ => (None, 0),
        };
        self.status = DriveStatus { powered, brake, fault, encoder: a.valid.then_some(a.position), code };
    }
}

/// The holding brake as an axis's feedback tells it (docs/ethercat.md, "Brake feedback"):
/// `enabled_for_s` is the time with operation enabled (negative: the time since it ended),
/// `(release_s, engage_s)` the brake's configured times, `di` the drive's 0x60FD.
fn brake_state(
    brake: BrakeFeedback,
    enabled_for_s: f64,
    (release_s, engage_s): (f64, f64),
    powered: bool,
    di: u32,
) -> BrakeState {
    match brake {
        // The drive controls its brake: released a release time after operation is
        // enabled, engaged an engage time after it ends.
        BrakeFeedback::Drive => {
            let t = enabled_for_s;
            if t >= release_s {
                BrakeState::Released
            } else if t > 0.0 {
                BrakeState::Releasing
            } else if -t >= engage_s {
                BrakeState::Engaged
            } else {
                BrakeState::Engaging
            }
        }
        BrakeFeedback::StatusBits => {
            if di & DI_BRAKE_RELEASED != 0 {
                BrakeState::Released
            } else if di & DI_BRAKE_ENGAGED != 0 {
                BrakeState::Engaged
            } else if powered {
                BrakeState::Releasing
            } else {
                BrakeState::Engaging
            }
        }
        BrakeFeedback::Input(n) => {
            if n < 32 && di & (1 << n) != 0 {
                BrakeState::Released
            } else if powered {
                BrakeState::Releasing
            } else {
                BrakeState::Engaged
            }
        }
    }
}

fn progress(p: Progress) -> ResetProgress {
    match p {
        Progress::Cleared => ResetProgress::Cleared,
        Progress::Pending => ResetProgress::Pending,
        Progress::Refused => ResetProgress::Refused,
    }
}

impl Drive for EcAxis {
    fn set_power(&mut self, on: bool) {
        self.power = on;
    }

    fn set_velocity(&mut self, motor_rad_s: f64) {
        self.velocity = if motor_rad_s.is_finite() { motor_rad_s } else { 0.0 };
    }

    fn status(&self) -> DriveStatus {
        self.status
    }

    fn exchange(&mut self, dt_s: f64) {
        Self::exchange_set(std::slice::from_mut(self), dt_s);
    }

    fn exchange_set(drives: &mut [Self], dt_s: f64) {
        let Some(first) = drives.first() else { return };
        let bus = first.bus.clone();
        let Ok(mut m) = bus.lock() else { return };
        for d in drives.iter() {
            let a = &mut m.axes[d.k];
            a.power = d.power;
            a.velocity = d.velocity;
        }
        m.cycle(dt_s);
        for d in drives.iter_mut() {
            d.read(&m, dt_s);
        }
    }

    /// Starts the bus's reset (once for all axes: the first call starts it, the others
    /// find it running) — it runs one step per cycle in [`Master::cycle`].
    fn acknowledge(&mut self) -> ResetProgress {
        let bus = self.bus.clone();
        let Ok(mut m) = bus.lock() else { return ResetProgress::Refused };
        m.request_reset();
        progress(m.reset_progress(self.k))
    }

    fn reset_progress(&self) -> ResetProgress {
        match self.lock() {
            Some(m) => progress(m.reset_progress(self.k)),
            None => ResetProgress::Refused,
        }
    }

    fn reference_angle(&self) -> Option<f64> {
        let m = self.lock()?;
        let a = &m.axes[self.k];
        a.valid.then(|| a.position as f64 * TAU / self.increments)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TIMES: (f64, f64) = (0.2, 0.1);

    /// `drive` (the default): a drive that reports nothing of its brake is released once
    /// operation has been enabled for the release time — so power-on works without the
    /// 0x60FD bits — and engaged an engage time after it ends.
    #[test]
    fn a_drive_controlled_brake_follows_the_enabled_time() {
        let b = |t: f64, powered: bool| brake_state(BrakeFeedback::Drive, t, TIMES, powered, 0);
        assert_eq!(b(0.05, true), BrakeState::Releasing);
        assert_eq!(b(0.2, true), BrakeState::Released);
        assert_eq!(b(-0.05, false), BrakeState::Engaging);
        assert_eq!(b(-0.1, false), BrakeState::Engaged);
        // The drive's bits are not read in this mode.
        assert_eq!(brake_state(BrakeFeedback::Drive, 0.05, TIMES, true, DI_BRAKE_RELEASED), BrakeState::Releasing);
    }

    /// `bits`: the drive's 0x60FD bits 16 (released) and 17 (engaged) decide; with neither
    /// the brake is moving the way the power says — never taken as released.
    #[test]
    fn status_bits_decide_and_their_absence_is_never_released() {
        let b = |powered: bool, di: u32| brake_state(BrakeFeedback::StatusBits, 10.0, TIMES, powered, di);
        assert_eq!(b(true, DI_BRAKE_RELEASED), BrakeState::Released);
        assert_eq!(b(false, DI_BRAKE_ENGAGED), BrakeState::Engaged);
        assert_eq!(b(true, 0), BrakeState::Releasing, "enabled for 10 s, no bit: still not released");
        assert_eq!(b(false, 0), BrakeState::Engaging);
        assert_eq!(b(true, DI_BRAKE_RELEASED | DI_BRAKE_ENGAGED), BrakeState::Released);
    }

    /// `input<n>`: one digital input of 0x60FD (a brake relay's contact) says released;
    /// other bits, the status bits included, do not.
    #[test]
    fn a_digital_input_says_released_and_nothing_else_does() {
        let b = |powered: bool, di: u32| brake_state(BrakeFeedback::Input(20), 10.0, TIMES, powered, di);
        assert_eq!(b(true, 1 << 20), BrakeState::Released);
        assert_eq!(b(true, DI_BRAKE_RELEASED | (1 << 21)), BrakeState::Releasing);
        assert_eq!(b(false, 0), BrakeState::Engaged);
        assert_eq!(b(false, 1 << 20), BrakeState::Released, "the contact says released, powered or not");
    }
}
