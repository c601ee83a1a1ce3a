//! Forward kinematics: flange, TCP and every link frame — thesis chapter 3.
//!
//! # Math
//! T⁰ₙ = A₁ A₂ ⋯ Aₙ (thesis eq. 3.1) for DH chains; T = e^{[𝒮₁]q₁} ⋯ e^{[𝒮ₙ]qₙ} M
//! for POE chains. In the world: T_world←flange = base · T⁰ₙ, and
//! T_world←tcp = base · T⁰ₙ · tool (the similarity transform of eq. 1.69).

use crate::error::Result;
use crate::model::RobotModel;
use crate::model::chain;
use crate::transform::Pose;

impl RobotModel {
    /// Pose of the flange in the world frame.
    ///
    /// # Math
    /// T = base · A₁(q₁) ⋯ Aₙ(qₙ)   (thesis eq. 3.1)
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::model::presets;
    /// // Thesis eq. 3.5 / Appendix A.3 DK: at zero the RX60 points straight up and
    /// // its wrist centre (the thesis's end-effector frame) is at (0, 49, 941) mm.
    /// let t = presets::rx60().fk(&[0.0; 6]).unwrap();
    /// assert_relative_eq!(t.translation.vector, Vector3::new(0.0, 0.049, 0.941), epsilon = 1e-15);
    /// assert!(presets::rx60().fk(&[0.0; 5]).is_err());
    /// ```
    pub fn fk(&self, q: &[f64]) -> Result<Pose> {
        self.check_joints(q)?;
        Ok(chain::flange(&self.compiled, self.base(), q))
    }

    /// Pose of the tool centre point (TCP) in the world frame: `fk(q) · tool`.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use zenarm_kinematics::{model::presets, transform::Pose};
    /// let m = presets::rx60().with_tool(Pose::translation(0.0, 0.0, 0.1));
    /// assert_relative_eq!(m.fk_tcp(&[0.0; 6]).unwrap().translation.z, 1.041, epsilon = 1e-15);
    /// ```
    pub fn fk_tcp(&self, q: &[f64]) -> Result<Pose> {
        Ok(self.fk(q)? * self.tool())
    }

    /// Frames of every link in the world frame, link 1 to the flange (`dof()` poses).
    ///
    /// # Math
    /// Tᵢ = base · A₁ ⋯ Aᵢ (DH), base · e^{[𝒮₁]q₁} ⋯ e^{[𝒮ᵢ]qᵢ} Mᵢ (POE).
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::model::presets;
    /// let frames = presets::rx60().link_frames(&[0.0; 6]).unwrap();
    /// // Axis 3 (elbow) sits 290 mm above axis 2 (shoulder) at zero.
    /// assert_relative_eq!(frames[2].translation.vector, Vector3::new(0.0, 0.049, 0.631), epsilon = 1e-15);
    /// ```
    pub fn link_frames(&self, q: &[f64]) -> Result<Vec<Pose>> {
        self.check_joints(q)?;
        let mut out = Vec::with_capacity(q.len());
        chain::walk(&self.compiled, self.base(), q, |_, t| out.push(*t), |_, _| {});
        Ok(out)
    }
}
