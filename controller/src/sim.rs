//! A ready simulated Stäubli RX60 — the default robot of zenarm — or any other arm.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_6};

use zenarm_kinematics::model::presets;

use crate::AXES;
use crate::config::ControllerConfig;
use crate::controller::Controller;
use crate::drive::{DriveSet, SimDrive};
use crate::error::ConfigError;

/// The joint angles at which the simulated RX60 starts and homes (rad): a relaxed,
/// non-singular pose (J2 30°, J3 90°, J5 45°).
pub const START_JOINTS: [f64; AXES] = [0.0, FRAC_PI_6, FRAC_PI_2, 0.0, FRAC_PI_4, 0.0];

/// A controller for a simulated RX60 standing at `start` (its homing reference).
///
/// # Example
/// ```
/// use zenarm_controller::{config::ControllerConfig, sim};
/// let c = sim::rx60(ControllerConfig::default(), sim::START_JOINTS).unwrap();
/// assert_eq!(c.group_state(), zenarm_controller::group::GroupState::Disabled);
/// ```
pub fn rx60(cfg: ControllerConfig, start: [f64; AXES]) -> Result<Controller<SimDrive>, ConfigError> {
    arm(presets::rx60(), cfg, start)
}

/// A controller for any six-axis model on simulated drives, standing at `start` (its
/// homing reference). The drives take the configuration's gears and 5→6 coupling: set
/// `cfg.drive.coupling_5_6` to 0 for an arm without the RX60's wrist coupling
/// ([`config_for`] does).
///
/// # Example
/// ```
/// use zenarm_controller::{config::ControllerConfig, sim};
/// use zenarm_kinematics::model::presets;
/// let cfg = sim::config_for("ur5e", ControllerConfig::default());
/// let c = sim::arm(presets::ur5e(), cfg, presets::ready("ur5e").unwrap()).unwrap();
/// assert_eq!(c.group_state(), zenarm_controller::group::GroupState::Disabled);
/// ```
pub fn arm(
    model: zenarm_kinematics::model::RobotModel,
    cfg: ControllerConfig,
    start: [f64; AXES],
) -> Result<Controller<SimDrive>, ConfigError> {
    cfg.validate()?;
    let d = &cfg.drive;
    let g = d.gear_ratios;
    let mut motor = [0.0; AXES];
    for k in 0..5 {
        motor[k] = g[k] * start[k];
    }
    motor[5] = g[5] * (start[5] + d.coupling_5_6 * start[4]);
    // Incremental encoders power up at an arbitrary count: homing must find the zero.
    let drives = std::array::from_fn(|k| SimDrive::new(d, motor[k], 100_003 * (k as i64 + 1)));
    let set = DriveSet::new(drives, d);
    Controller::new(model, cfg, set, start)
}

/// The configuration `cfg` adapted to preset `name`: the RX60 family keeps the wrist's
/// 5→6 coupling (κ = 1), every other arm has none (κ = 0).
pub fn config_for(name: &str, mut cfg: ControllerConfig) -> ControllerConfig {
    if !matches!(name.to_ascii_lowercase().as_str(), "rx60" | "rx60l") {
        cfg.drive.coupling_5_6 = 0.0;
    }
    cfg
}
