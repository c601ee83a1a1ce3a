//! Jacobians (space, body, geometric), manipulability.
//!
//! Three forms of the same matrix, each a 6×n matrix whose column i is the
//! velocity caused by q̇ᵢ = 1:
//! - **space** J_s: twists (ω, v) in the world frame, v the velocity of the point
//!   at the world origin (Lynch & Park eq. 5.11);
//! - **body** J_b = [Ad_{T⁻¹}] J_s: twists in the TCP frame (eq. 5.18);
//! - **geometric** J: (ṗ, ω) of the TCP in world coordinates, linear part first
//!   (Siciliano et al., *Robotics*, eq. 3.30): the form an engineer reads.

use nalgebra::{Matrix6xX, SVD};

use crate::error::Result;
use crate::model::RobotModel;
use crate::model::chain;
use crate::screw::{Twist, adjoint};
use crate::transform::{Pose, inverse};

impl RobotModel {
    /// Visits the world-frame joint screws and returns the TCP pose.
    fn screws_and_tcp(&self, q: &[f64], mut f: impl FnMut(usize, &Twist)) -> Result<Pose> {
        self.check_joints(q)?;
        let flange = chain::walk(&self.compiled, self.base(), q, |_, _| {}, |i, s| f(i, s));
        Ok(flange * self.tool())
    }

    /// Space Jacobian J_s(q): column i is the unit screw of joint i at q, in the world frame.
    ///
    /// # Math
    /// J_s,i = Ad_{e^{[𝒮₁]q₁}⋯e^{[𝒮ᵢ₋₁]qᵢ₋₁}} 𝒮ᵢ; for a revolute joint about unit ωᵢ
    /// through pᵢ: (ωᵢ, −ωᵢ × pᵢ)   (Lynch & Park eq. 5.11). Rows: (ω, v).
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::model::presets;
    /// let j = presets::rx60().jacobian_space(&[0.0; 6]).unwrap();
    /// // Joint 2 turns about +y through the shoulder, 341 mm above the base.
    /// assert_relative_eq!(j.column(1).fixed_rows::<3>(0).into_owned(), Vector3::y(), epsilon = 1e-15);
    /// assert_relative_eq!(j[(3, 1)], -0.341, epsilon = 1e-15);
    /// ```
    pub fn jacobian_space(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        let mut j = Matrix6xX::zeros(self.dof());
        self.screws_and_tcp(q, |i, s| j.set_column(i, &s.to_vector()))?;
        Ok(j)
    }

    /// Body Jacobian J_b(q): joint screws expressed in the TCP frame.
    ///
    /// # Math
    /// J_b = [Ad_{T_sb⁻¹}] J_s   (Lynch & Park eq. 5.18), T_sb the TCP pose. Rows: (ω, v).
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use zenarm_kinematics::model::presets;
    /// let m = presets::rx60();
    /// let q = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
    /// let (js, jb) = (m.jacobian_space(&q).unwrap(), m.jacobian_body(&q).unwrap());
    /// let t = m.fk_tcp(&q).unwrap();
    /// assert_relative_eq!(zenarm_kinematics::screw::adjoint(&t) * jb, js, epsilon = 1e-12);
    /// ```
    pub fn jacobian_body(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        let mut js = Matrix6xX::zeros(self.dof());
        let tcp = self.screws_and_tcp(q, |i, s| js.set_column(i, &s.to_vector()))?;
        Ok(adjoint(&inverse(&tcp)) * js)
    }

    /// Geometric Jacobian J(q): TCP linear velocity and angular velocity, world frame.
    ///
    /// # Math
    /// Revolute: Jᵢ = (ωᵢ × (p_e − pᵢ), ωᵢ); prismatic: Jᵢ = (ωᵢ, 0)   (Siciliano
    /// et al. eq. 3.30). Rows: (ṗ, ω) — **linear first**, unlike the twist forms.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use zenarm_kinematics::model::presets;
    /// // Joint 1 at zero moves the wrist centre (0, 49, 941) mm sideways at −49 mm/rad in x.
    /// let j = presets::rx60().jacobian_geometric(&[0.0; 6]).unwrap();
    /// assert_relative_eq!(j[(0, 0)], -0.049, epsilon = 1e-15);
    /// ```
    pub fn jacobian_geometric(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        let mut j = Matrix6xX::zeros(self.dof());
        self.jacobian_geometric_into(q, &mut j)?;
        Ok(j)
    }

    /// Yoshikawa's manipulability w = √det(J Jᵀ) of the geometric Jacobian (0 at a singularity).
    ///
    /// # Math
    /// w(q) = √det(J(q) J(q)ᵀ) = ∏ σᵢ   (Yoshikawa 1985); for a square J, |det J|.
    /// Units mix metres and radians, so compare values of one arm only.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::presets;
    /// let m = presets::rx60();
    /// assert!(m.manipulability(&[0.0; 6]).unwrap() < 1e-12); // zero pose: stretched and wrist-singular
    /// assert!(m.manipulability(&[0.0, 0.3, 1.2, 0.0, 0.8, 0.0]).unwrap() > 1e-3);
    /// ```
    pub fn manipulability(&self, q: &[f64]) -> Result<f64> {
        let j = self.jacobian_geometric(q)?;
        Ok(SVD::new(j, false, false).singular_values.iter().product())
    }

    /// Smallest singular value σ_min of the geometric Jacobian: a distance to the
    /// nearest singularity for any chain (0 at a singularity).
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::presets;
    /// assert!(presets::rx60().min_singular_value(&[0.0; 6]).unwrap() < 1e-12);
    /// ```
    pub fn min_singular_value(&self, q: &[f64]) -> Result<f64> {
        let j = self.jacobian_geometric(q)?;
        let sv = SVD::new(j, false, false).singular_values;
        let n = sv.len().min(6);
        Ok(sv.iter().take(n).copied().fold(f64::INFINITY, f64::min))
    }
}

impl RobotModel {
    /// [`RobotModel::jacobian_geometric`] of the TCP into a preallocated 6 × dof matrix
    /// (no allocation: for control loops); returns the TCP pose.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Matrix6xX;
    /// use zenarm_kinematics::model::presets;
    /// let m = presets::rx60();
    /// let mut j = Matrix6xX::zeros(6);
    /// let q = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
    /// m.jacobian_geometric_into(&q, &mut j).unwrap();
    /// assert_eq!(j, m.jacobian_geometric(&q).unwrap());
    /// assert!(m.jacobian_geometric_into(&q, &mut Matrix6xX::zeros(5)).is_err());
    /// ```
    pub fn jacobian_geometric_into(&self, q: &[f64], j: &mut Matrix6xX<f64>) -> Result<Pose> {
        self.check_joints(q)?;
        if j.ncols() != self.dof() {
            return Err(crate::KinematicsError::JointCount { expected: self.dof(), got: j.ncols() });
        }
        Ok(self.geometric_into(q, true, j))
    }

    /// Fills `j` (6 × dof) with the geometric Jacobian (rows ṗ, ω) of the flange or the
    /// TCP and returns that pose, without allocating. `q` must have been checked.
    pub(crate) fn geometric_into(&self, q: &[f64], tcp: bool, j: &mut Matrix6xX<f64>) -> Pose {
        let flange = chain::walk(&self.compiled, self.base(), q, |_, _| {}, |i, s| j.set_column(i, &s.to_vector()));
        let end = if tcp { flange * self.tool() } else { flange };
        let pe = end.translation.vector;
        for i in 0..j.ncols() {
            let w = nalgebra::Vector3::new(j[(0, i)], j[(1, i)], j[(2, i)]);
            let v = nalgebra::Vector3::new(j[(3, i)], j[(4, i)], j[(5, i)]);
            let ve = v + w.cross(&pe);
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&ve);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
        }
        end
    }
}
