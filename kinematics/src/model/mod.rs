//! Robot models: standard DH, modified DH and product of exponentials, with
//! joint limits, speeds, base and tool frames — thesis chapter 2.
//!
//! A [`RobotModel`] is validated once when it is built ([`RobotModel::new`], a
//! TOML file, a URDF document or a preset) and is immutable afterwards; forward
//! kinematics and Jacobians are methods on it (see [`crate::fk`] and
//! [`crate::jacobian`]).

pub(crate) mod chain;
mod joint;

pub mod file;
pub mod opw;
pub mod presets;
pub mod urdf;

pub use chain::{Chain, DhLink, ModifiedDhLink, PoeChain};
pub use joint::{Joint, JointKind, JointLimits};

use crate::error::{KinematicsError, Result};
use crate::transform::Pose;
use chain::Compiled;

/// A serial robot: kinematic chain, joints, base frame and tool frame.
///
/// Frames: `base` places the chain's frame 0 in the world; the chain ends at the
/// **flange**; `tool` places the tool centre point (TCP) on the flange.
#[derive(Debug, Clone)]
pub struct RobotModel {
    name: String,
    chain: Chain,
    joints: Vec<Joint>,
    base: Pose,
    tool: Pose,
    pub(crate) compiled: Compiled,
}

impl RobotModel {
    /// Builds and validates a model.
    ///
    /// Checks: one joint per chain link, every number finite (limits may be
    /// ±∞ for continuous joints), `min < max`, `max_speed > 0` (+∞ when not given: a URDF
    /// continuous joint without `<limit>`), unit joint axes
    /// for POE chains, and that the joint kinds agree with the chain.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::presets;
    /// let rx60 = presets::rx60();
    /// assert_eq!(rx60.dof(), 6);
    /// assert_eq!(rx60.joints()[4].name, "J5");
    /// ```
    pub fn new(name: impl Into<String>, chain: Chain, joints: Vec<Joint>, base: Pose, tool: Pose) -> Result<Self> {
        let name = name.into();
        let n = chain.len();
        if joints.len() != n {
            return Err(KinematicsError::InvalidModel {
                field: "joints".into(),
                message: format!("the chain has {n} links but {} joints are listed", joints.len()),
            });
        }
        if n == 0 {
            return Err(KinematicsError::InvalidModel { field: "chain".into(), message: "no links".into() });
        }
        for (i, j) in joints.iter().enumerate() {
            let l = &j.limits;
            if l.min.is_nan() || l.max.is_nan() || l.min >= l.max {
                return Err(KinematicsError::InvalidModel {
                    field: format!("joints[{i}] ({}).limits", j.name),
                    message: format!("need min < max, got min = {}, max = {}", l.min, l.max),
                });
            }
            // +∞: not given (a URDF continuous joint may leave out its `<limit>`); the
            // kinematics need no speed, a controller refuses such a model.
            if l.max_speed.is_nan() || l.max_speed <= 0.0 {
                return Err(KinematicsError::InvalidModel {
                    field: format!("joints[{i}] ({}).max_speed", j.name),
                    message: format!("must be > 0, got {}", l.max_speed),
                });
            }
        }
        for (what, p) in [("base", &base), ("tool", &tool)] {
            let ok = p.translation.vector.iter().chain(p.rotation.matrix().iter()).all(|v| v.is_finite());
            if !ok {
                return Err(KinematicsError::InvalidModel { field: what.into(), message: "not finite".into() });
            }
        }
        let compiled = Compiled::new(&chain, &joints)?;
        Ok(Self { name, chain, joints, base, tool, compiled })
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The kinematic chain as it was described.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The joints, base to flange.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Degrees of freedom (number of joints).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The base frame: world ← chain frame 0.
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// The tool frame: flange ← TCP.
    pub fn tool(&self) -> &Pose {
        &self.tool
    }

    /// The same model with another tool frame.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::{model::presets, transform::Pose};
    /// let m = presets::rx60().with_tool(Pose::translation(0.0, 0.0, 0.065));
    /// assert_eq!(m.tool().translation.z, 0.065);
    /// ```
    pub fn with_tool(mut self, tool: Pose) -> Self {
        self.tool = tool;
        self
    }

    /// The same model with another base frame.
    pub fn with_base(mut self, base: Pose) -> Self {
        self.base = base;
        self
    }

    /// Index and name of the first joint outside its limits, if any.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::presets;
    /// let m = presets::rx60();
    /// assert_eq!(m.first_limit_violation(&[0.0; 6]), None);
    /// assert_eq!(m.first_limit_violation(&[0.0, 0.0, 0.0, 0.0, 3.0, 0.0]), Some(4));
    /// ```
    pub fn first_limit_violation(&self, q: &[f64]) -> Option<usize> {
        self.joints.iter().zip(q).position(|(j, &v)| !j.limits.contains(v))
    }

    /// Checks length and finiteness of a joint vector.
    pub(crate) fn check_joints(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.joints.len() {
            return Err(KinematicsError::JointCount { expected: self.joints.len(), got: q.len() });
        }
        crate::error::ensure_finite(q, "joint value")
    }
}
