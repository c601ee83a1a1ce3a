//! Controller configuration: serde structs, unknown fields rejected, validated once.
//!
//! Defaults are for the simulated RX60. Values marked *assumed* are not from the
//! manufacturer: the thesis and `rx60.md` do not give them.

use serde::{Deserialize, Serialize};

use thiserror::Error;

use crate::AXES;

/// A configuration error names the field.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The TOML text does not parse (the message names the field and position).
    #[error("controller config: {0}")]
    Parse(String),
    /// A field has a value that cannot work.
    #[error("controller config: `{field}`: {message}")]
    Invalid {
        /// The field path.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// An axis-aligned box in the world frame (mm), the thesis's `WS_MAIN_DEF`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cuboid {
    /// Lower corner (mm).
    pub min_mm: [f64; 3],
    /// Upper corner (mm).
    pub max_mm: [f64; 3],
}

impl Cuboid {
    /// `true` when the point (m) is inside or on the box.
    pub fn contains_m(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|i| p[i] * 1e3 >= self.min_mm[i] && p[i] * 1e3 <= self.max_mm[i])
    }
}

/// The simulated drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveConfig {
    /// Time constant of the drives' velocity loop (ms).
    pub velocity_time_constant_ms: f64,
    /// Motor revolutions per joint revolution, J1…J6. Default: derived from the manual's
    /// joint resolution (`rx60.md`) with an *assumed* 16 384-increment encoder:
    /// gear = 360° / (16 384 · resolution).
    pub gear_ratios: [f64; AXES],
    /// Encoder increments per motor revolution (*assumed*).
    pub encoder_increments: u32,
    /// Wrist coupling: joint 6 turns by −κ·Δθ5 when axis 5 moves with motor 6 still
    /// (κ = 1 on the RX60, from the legacy protocol's `j6 = plc6 − j5`).
    pub coupling_5_6: f64,
    /// Time to release the holding brakes after power-on (ms, *assumed*).
    pub brake_release_ms: f64,
    /// Time for the brakes to grip once engaged (ms, *assumed*).
    pub brake_engage_ms: f64,
    /// Time from power-on command to powered status (ms, *assumed*).
    pub power_on_ms: f64,
    /// Time constant of an unbraked, unpowered joint coasting down (ms, *assumed*).
    pub coast_time_constant_ms: f64,
    /// Duration of the simulated homing (ms).
    pub homing_ms: f64,
}

impl Default for DriveConfig {
    fn default() -> Self {
        let res_mdeg = [0.724, 0.724, 0.806, 1.177, 1.953, 2.747];
        Self {
            velocity_time_constant_ms: 1.0,
            gear_ratios: res_mdeg.map(|r| 360.0 / (16384.0 * r * 1e-3)),
            encoder_increments: 16384,
            coupling_5_6: 1.0,
            brake_release_ms: 50.0,
            brake_engage_ms: 20.0,
            power_on_ms: 20.0,
            coast_time_constant_ms: 200.0,
            homing_ms: 500.0,
        }
    }
}

/// Everything the controller core needs besides the robot model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Control period (ns); 1 kHz by default.
    pub period_ns: u64,
    /// Gain k of the first-order interpolation θ̇ = k(θ_ref − θ) (1/s, thesis eq. 7.1).
    pub interpolation_gain_per_s: f64,
    /// Acceleration limits of the interpolation, J1…J6 (°/s², *assumed*).
    pub acceleration_deg_s2: [f64; AXES],
    /// Quick-stop deceleration of a category 1 or 2 stop, J1…J6 (°/s², *assumed*).
    pub quick_stop_deg_s2: [f64; AXES],
    /// Speed scale in AUTO, (0, 1] of the joint speed limits.
    pub auto_speed_scale: f64,
    /// Speed scale in T1, (0, 1] of the joint speed limits (the TCP limit applies on top).
    pub t1_speed_scale: f64,
    /// TCP speed limit in T1 (mm/s), ISO 10218-1: 250.
    pub t1_tcp_speed_mm_s: f64,
    /// Category 1 stops engage the brakes and cut power this long after the stop at the
    /// latest (ms); the thesis's switch-off delay is 300 ms.
    pub brake_delay_ms: f64,
    /// Soft limits lie this far inside each joint's range (°).
    pub soft_limit_margin_deg: f64,
    /// Largest following error (commanded − actual joint angle) before a stop (°).
    pub following_error_deg: f64,
    /// A set-point stream that falls silent this long stops the robot (ms).
    pub stream_timeout_ms: f64,
    /// An IK pipeline that delivers no joint targets this long stops the robot (ms).
    pub ik_timeout_ms: f64,
    /// Safety inputs that are not refreshed this long count as unsafe (ms).
    pub safety_io_timeout_ms: f64,
    /// The workspace cuboid the TCP must stay in (none: not supervised).
    pub workspace: Option<Cuboid>,
    /// The simulated drives.
    pub drive: DriveConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            period_ns: 1_000_000,
            interpolation_gain_per_s: 20.0,
            acceleration_deg_s2: [1200.0, 1200.0, 1400.0, 1800.0, 1800.0, 3000.0],
            quick_stop_deg_s2: [2400.0, 2400.0, 2800.0, 3600.0, 3600.0, 6000.0],
            auto_speed_scale: 1.0,
            t1_speed_scale: 0.25,
            t1_tcp_speed_mm_s: 250.0,
            brake_delay_ms: 300.0,
            soft_limit_margin_deg: 2.0,
            following_error_deg: 5.0,
            stream_timeout_ms: 100.0,
            ik_timeout_ms: 100.0,
            safety_io_timeout_ms: 100.0,
            workspace: None,
            drive: DriveConfig::default(),
        }
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Invalid { field: field.into(), message: format!("must be finite and > 0, got {v}") })
    }
}

impl ControllerConfig {
    /// Parses and validates a TOML document (missing fields take their defaults).
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::config::ControllerConfig;
    /// let c = ControllerConfig::from_toml_str("period_ns = 2000000").unwrap();
    /// assert_eq!(c.period_ns, 2_000_000);
    /// let e = ControllerConfig::from_toml_str("perod_ns = 1").unwrap_err().to_string();
    /// assert!(e.contains("perod_ns"));
    /// let e = ControllerConfig::from_toml_str("brake_delay_ms = -1.0").unwrap_err().to_string();
    /// assert!(e.contains("brake_delay_ms"));
    /// ```
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every value once.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(100_000..=100_000_000).contains(&self.period_ns) {
            return Err(ConfigError::Invalid {
                field: "period_ns".into(),
                message: format!("must be between 0.1 ms and 100 ms, got {} ns", self.period_ns),
            });
        }
        positive("interpolation_gain_per_s", self.interpolation_gain_per_s)?;
        for i in 0..AXES {
            positive(&format!("acceleration_deg_s2[{i}]"), self.acceleration_deg_s2[i])?;
            positive(&format!("quick_stop_deg_s2[{i}]"), self.quick_stop_deg_s2[i])?;
            positive(&format!("drive.gear_ratios[{i}]"), self.drive.gear_ratios[i])?;
        }
        for (f, v) in [("auto_speed_scale", self.auto_speed_scale), ("t1_speed_scale", self.t1_speed_scale)] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(ConfigError::Invalid { field: f.into(), message: format!("must be in (0, 1], got {v}") });
            }
        }
        positive("t1_tcp_speed_mm_s", self.t1_tcp_speed_mm_s)?;
        if self.t1_tcp_speed_mm_s > 250.0 {
            return Err(ConfigError::Invalid {
                field: "t1_tcp_speed_mm_s".into(),
                message: "ISO 10218-1 allows at most 250 mm/s in T1".into(),
            });
        }
        positive("brake_delay_ms", self.brake_delay_ms)?;
        positive("soft_limit_margin_deg", self.soft_limit_margin_deg)?;
        positive("following_error_deg", self.following_error_deg)?;
        positive("stream_timeout_ms", self.stream_timeout_ms)?;
        positive("ik_timeout_ms", self.ik_timeout_ms)?;
        positive("safety_io_timeout_ms", self.safety_io_timeout_ms)?;
        let d = &self.drive;
        positive("drive.velocity_time_constant_ms", d.velocity_time_constant_ms)?;
        positive("drive.brake_release_ms", d.brake_release_ms)?;
        positive("drive.brake_engage_ms", d.brake_engage_ms)?;
        positive("drive.power_on_ms", d.power_on_ms)?;
        positive("drive.coast_time_constant_ms", d.coast_time_constant_ms)?;
        positive("drive.homing_ms", d.homing_ms)?;
        if d.encoder_increments == 0 {
            return Err(ConfigError::Invalid {
                field: "drive.encoder_increments".into(),
                message: "must be > 0".into(),
            });
        }
        if !d.coupling_5_6.is_finite() {
            return Err(ConfigError::Invalid { field: "drive.coupling_5_6".into(), message: "not finite".into() });
        }
        if let Some(w) = &self.workspace {
            if (0..3).any(|i| !(w.min_mm[i].is_finite() && w.max_mm[i].is_finite() && w.min_mm[i] < w.max_mm[i])) {
                return Err(ConfigError::Invalid {
                    field: "workspace".into(),
                    message: "needs finite min_mm < max_mm on every axis".into(),
                });
            }
        }
        Ok(())
    }
}
