//! Thesis 6.4: the gear ratio estimated from a known joint rotation and the encoder
//! increments matches the simulated truth.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_controller::config::DriveConfig;
use zenarm_controller::drive::{SimDrive, estimate_gear_ratio};

#[test]
fn estimated_gear_ratios_match_the_simulation() {
    let c = DriveConfig::default();
    for (k, &g) in c.gear_ratios.iter().enumerate() {
        let mut d = SimDrive::new(&c, 0.3, 77 * k as i64);
        // Turn the joint through 180° as in the thesis.
        let est = estimate_gear_ratio(&mut d, g, std::f64::consts::PI, 1.0, c.encoder_increments, 1e-3).unwrap();
        assert!((est - g).abs() / g < 1e-4, "J{}: estimated {est}, true {g}", k + 1);
    }
    // A faulty drive cannot be measured: no answer rather than a wrong one.
    let mut d = SimDrive::new(&c, 0.0, 0);
    d.inject[0] = true;
    assert!(estimate_gear_ratio(&mut d, 30.0, 1.0, 1.0, c.encoder_increments, 1e-3).is_none());
}
