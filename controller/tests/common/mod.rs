//! A test rig: the simulated RX60 controller on a manual clock, with the safety I/O
//! heartbeat sent every cycle (unless told to fall silent).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::controller::{Controller, Snapshot};
use zenarm_controller::drive::SimDrive;
use zenarm_controller::group::GroupState;
use zenarm_controller::safety::{Mode, SafetyInputs};
use zenarm_controller::sim;

pub struct Rig {
    pub c: Controller<SimDrive>,
    pub t: u64,
    pub period: u64,
    pub inputs: SafetyInputs,
    pub io_alive: bool,
    /// Every snapshot, one per cycle.
    pub trace: Vec<Snapshot>,
    pub keep_trace: bool,
}

impl Rig {
    pub fn new(cfg: ControllerConfig) -> Self {
        let period = cfg.period_ns;
        let c = sim::rx60(cfg, sim::START_JOINTS).unwrap();
        let mut r = Self {
            c,
            t: 0,
            period,
            inputs: SafetyInputs::all_clear(),
            io_alive: true,
            trace: Vec::new(),
            keep_trace: true,
        };
        r.c.set_safety_inputs(r.inputs, 0);
        r
    }

    pub fn cycle(&mut self) {
        self.t += self.period;
        if self.io_alive {
            self.c.set_safety_inputs(self.inputs, self.t);
        }
        self.c.step(self.t);
        if self.keep_trace {
            self.trace.push(self.c.snapshot());
        }
    }

    pub fn run_ms(&mut self, ms: f64) {
        let n = (ms * 1e6 / self.period as f64).round() as u64;
        for _ in 0..n {
            self.cycle();
        }
    }

    /// Runs until `pred` holds (at most `max_ms`); returns the elapsed ms.
    pub fn run_until(&mut self, max_ms: f64, mut pred: impl FnMut(&Snapshot) -> bool) -> f64 {
        let start = self.t;
        while ((self.t - start) as f64) < max_ms * 1e6 {
            self.cycle();
            if pred(&self.c.snapshot()) {
                return (self.t - start) as f64 * 1e-6;
            }
        }
        panic!("condition not reached within {max_ms} ms; state {:?}", self.c.snapshot());
    }

    /// Power on and home: the robot ends in Standby, homed, holding.
    pub fn ready(&mut self, mode: Mode) {
        self.c.power(true, self.t).unwrap();
        self.run_until(500.0, |s| s.group == GroupState::Standby);
        self.c.home(self.t).unwrap();
        self.run_until(2000.0, |s| s.group == GroupState::Standby && s.homed);
        self.c.set_mode(mode, self.t).unwrap();
        self.trace.clear();
    }

    pub fn snap(&self) -> Snapshot {
        self.c.snapshot()
    }

    /// The true joint angles of the simulation (what the arm really does).
    pub fn true_joints(&self) -> [f64; 6] {
        let d = self.c.drives();
        let g = self.c.config().drive.gear_ratios;
        let kappa = self.c.config().drive.coupling_5_6;
        let mut q = [0.0; 6];
        for k in 0..6 {
            q[k] = d.drives[k].true_angle() / g[k];
        }
        q[5] -= kappa * q[4];
        q
    }

    pub fn true_motor_speeds(&self) -> [f64; 6] {
        let d = self.c.drives();
        std::array::from_fn(|k| d.drives[k].true_velocity())
    }
}

/// A configuration with the default values.
pub fn cfg() -> ControllerConfig {
    ControllerConfig::default()
}
