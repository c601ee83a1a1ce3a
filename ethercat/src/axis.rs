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

    /// The holding brake as this axis's feedback tells it.
    fn brake_state(&self, powered: bool, di: u32) -> BrakeState {
        let moving = if powered { BrakeState::Releasing } else { BrakeState::Engaging };
        match self.brake {
            BrakeFeedback::Drive => {
                let t = self.enabled_for_s;
                if t >= self.release_s {
                    BrakeState::Released
                } else if t > 0.0 {
                    BrakeState::Releasing
                } else if -t >= self.engage_s {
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
                } else {
                    moving
                }
            }
            BrakeFeedback::Input(n) => {
                if di & (1 << n) != 0 {
                    BrakeState::Released
                } else if powered {
                    BrakeState::Releasing
                } else {
                    BrakeState::Engaged
                }
            }
        }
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
        let brake = self.brake_state(powered, a.digital_inputs);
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
