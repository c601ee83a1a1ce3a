//! The joints of a model: their kind (revolute, prismatic), position and speed limits.

/// The kind of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointKind {
    /// Rotation about an axis; the joint variable is an angle in radians.
    Revolute,
    /// Translation along an axis; the joint variable is a length in metres.
    Prismatic,
}

/// Position and speed limits of one joint, in SI units (rad or m, rad/s or m/s).
///
/// A continuous joint (URDF `continuous`) has infinite position limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position.
    pub min: f64,
    /// Highest position.
    pub max: f64,
    /// Largest speed (magnitude).
    pub max_speed: f64,
}

impl JointLimits {
    /// `true` when `min ≤ q ≤ max` (both ends included).
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::JointLimits;
    /// let l = JointLimits { min: -1.0, max: 1.0, max_speed: 2.0 };
    /// assert!(l.contains(1.0) && l.contains(-1.0));
    /// assert!(!l.contains(1.0 + 1e-12) && !l.contains(f64::NAN));
    /// ```
    pub fn contains(&self, q: f64) -> bool {
        q >= self.min && q <= self.max
    }

    /// Width of the range, max − min.
    pub fn span(&self) -> f64 {
        self.max - self.min
    }
}

/// One joint of a model: its name, kind and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name (e.g. `J1`).
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Position and speed limits.
    pub limits: JointLimits,
}
