//! One EtherCAT drive seen through the [`Drive`] trait; the six of a robot share the bus
//! and exchange in one frame ([`Drive::exchange_set`]).

use std::f64::consts::TAU;
use std::sync::{Arc, Mutex, MutexGuard};

use zenarm_controller::drive::{BrakeState, Drive, DriveFault, DriveStatus};

use crate::master::{BusFault, Master};

/// Bits of the digital inputs (0x60FD, manufacturer-specific 16–31) that report the
/// holding brake: lifted, gripping (the emulated drive's; docs/ethercat.md).
pub const DI_BRAKE_RELEASED: u32 = 1 << 16;
/// See [`DI_BRAKE_RELEASED`].
pub const DI_BRAKE_ENGAGED: u32 = 1 << 17;

/// Axis `k` of an EtherCAT bus.
pub struct EcAxis {
    bus: Arc<Mutex<Master>>,
    k: usize,
    power: bool,
    velocity: f64,
    status: DriveStatus,
    increments: f64,
}

impl EcAxis {
    /// The robot's axes on `master`, J1 first (bus order).
    pub fn axes(master: Master, increments: u32) -> Vec<EcAxis> {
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

    /// This axis's status from the bus's last cycle.
    fn read(&mut self, m: &Master) {
        let a = &m.axes[self.k];
        let powered = a.enabled();
        let di = a.digital_inputs;
        let brake = if di & DI_BRAKE_RELEASED != 0 {
            BrakeState::Released
        } else if di & DI_BRAKE_ENGAGED != 0 {
            BrakeState::Engaged
        } else if powered {
            BrakeState::Releasing
        } else {
            BrakeState::Engaging
        };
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
        let healthy = m.fault.is_none();
        for d in drives.iter() {
            let a = &mut m.axes[d.k];
            // A bus fault cuts the power of every drive until it is reset.
            a.power = d.power && healthy;
            a.velocity = d.velocity;
        }
        m.cycle(dt_s);
        for d in drives.iter_mut() {
            d.read(&m);
        }
    }

    fn acknowledge(&mut self) -> bool {
        let bus = self.bus.clone();
        let Ok(mut m) = bus.lock() else { return false };
        if m.recover().is_err() {
            self.read(&m);
            return false;
        }
        let ok = m.reset_drives();
        self.read(&m);
        ok && self.status.fault.is_none()
    }

    fn reference_angle(&self) -> Option<f64> {
        let m = self.lock()?;
        let a = &m.axes[self.k];
        a.valid.then(|| a.position as f64 * TAU / self.increments)
    }
}
