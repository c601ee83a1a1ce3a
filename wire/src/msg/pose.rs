//! Poses on the wire.

use serde::{Deserialize, Serialize};
use zenarm_kinematics::rotation::unit_quaternion;
use zenarm_kinematics::transform::{Pose, from_isometry, to_isometry};

use crate::codec::DecodeError;
use crate::limits::MAX_POSITION_M;

/// A pose: position (m) and unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseMsg {
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation as a unit quaternion, w first.
    pub quaternion_wxyz: [f64; 4],
}

impl PoseMsg {
    /// The message of a pose.
    pub fn from_pose(p: &Pose) -> Self {
        let iso = to_isometry(p);
        let t = iso.translation.vector;
        let q = iso.rotation;
        Self { position_m: [t.x, t.y, t.z], quaternion_wxyz: [q.w, q.i, q.j, q.k] }
    }

    /// Checks the bounds: every coordinate finite and within ±[`MAX_POSITION_M`], the
    /// quaternion of unit norm (within 1e-6).
    pub fn check(&self, field: &str) -> Result<(), DecodeError> {
        if let Some(i) = self.position_m.iter().position(|v| !(v.is_finite() && v.abs() <= MAX_POSITION_M)) {
            return Err(DecodeError::invalid(
                format!("{field}.position_m[{i}]"),
                format!("must be finite and within ±{MAX_POSITION_M} m (MAX_POSITION_M)"),
            ));
        }
        let [w, x, y, z] = self.quaternion_wxyz;
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !n.is_finite() || (n - 1.0).abs() > 1e-6 {
            return Err(DecodeError::invalid(
                format!("{field}.quaternion_wxyz"),
                format!("must be a unit quaternion (norm {n})"),
            ));
        }
        Ok(())
    }

    /// The pose, checking it as [`PoseMsg::check`] does (the quaternion is then normalised).
    ///
    /// # Example
    /// ```
    /// use zenarm_wire::msg::PoseMsg;
    /// let ok = PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] };
    /// assert!(ok.to_pose().is_ok());
    /// let bad = PoseMsg { quaternion_wxyz: [0.9, 0.1, 0.0, 0.0], ..ok };
    /// assert!(bad.to_pose().unwrap_err().to_string().contains("unit"));
    /// let far = PoseMsg { position_m: [1e308, 0.0, 0.0], ..ok };
    /// assert!(far.to_pose().unwrap_err().to_string().contains("MAX_POSITION_M"));
    /// ```
    pub fn to_pose(&self) -> Result<Pose, DecodeError> {
        self.check("pose")?;
        let [w, x, y, z] = self.quaternion_wxyz;
        let n = (w * w + x * x + y * y + z * z).sqrt();
        let q = unit_quaternion(w / n, x / n, y / n, z / n)
            .map_err(|e| DecodeError::invalid("pose.quaternion_wxyz", e.to_string()))?;
        let [px, py, pz] = self.position_m;
        Ok(from_isometry(&nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(px, py, pz), q)))
    }
}
