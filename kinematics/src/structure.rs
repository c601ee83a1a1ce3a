//! The structure of an articulated arm with a spherical wrist — the class of the
//! RX60 and the Puma 560 (thesis section 3.1) and of the OPW arms (Brandstötter,
//! Angerer & Hofbaur 2014: KUKA, ABB, Fanuc, Stäubli TX2) — found from the model's
//! geometry.
//!
//! Axis 1 vertical-ish, axis 2 ⟂ axis 1 (crossing it, or at a shoulder radius a1 from
//! it along their common perpendicular), axis 3 ∥ axis 2 (the elbow), axes 4, 5, 6
//! meeting in one point (the wrist centre).
//! Everything is measured at q = 0 in the world frame, so DH, POE and URDF
//! descriptions of one arm give the same numbers.

use nalgebra::{Matrix3, Vector3};

use crate::error::{KinematicsError, Result};
use crate::model::RobotModel;
use crate::model::chain::walk;
use crate::screw::Twist;
use crate::transform::Pose;

/// Geometric tolerance of the structure checks (m, and rad for directions).
pub const STRUCTURE_TOL: f64 = 1e-9;

/// Lengths of an articulated arm with spherical wrist (m), measured at q = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStructure {
    /// The shoulder point: the foot on axis 2 of the common perpendicular of axes 1
    /// and 2 — where axis 2 crosses axis 1 when it does (world frame, q = 0).
    pub shoulder: Vector3<f64>,
    /// The foot of that perpendicular on axis 1 (the shoulder itself when a1 = 0).
    pub axis1_point: Vector3<f64>,
    /// Shoulder radius a1: the distance between axes 1 and 2 (0 on the RX60 and the
    /// Puma 560; 25 mm on a KUKA KR6 R700 sixx).
    pub shoulder_radius: f64,
    /// Axis 1 direction (world).
    pub axis1: Vector3<f64>,
    /// Upper arm: distance between the parallel axes 2 and 3.
    pub upper_arm: f64,
    /// Forearm: distance from axis 3 to the wrist centre, measured ⟂ axis 3.
    pub forearm: f64,
    /// Shoulder offset b: the wrist centre's offset from the shoulder along axis 2
    /// (constant for every q; 49 mm on the RX60).
    pub offset: f64,
    /// Wrist centre in the flange frame (constant).
    pub wrist_in_flange: Vector3<f64>,
}

/// Point nearest to a set of lines (least squares): Σ (I − dᵢdᵢᵀ)(x − pᵢ) = 0.
fn nearest_point(lines: &[(Vector3<f64>, Vector3<f64>)]) -> Option<(Vector3<f64>, f64)> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (p, d) in lines {
        let m = Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * p;
    }
    let x = a.lu().solve(&b)?;
    let worst = lines.iter().map(|(p, d)| ((x - p) - d * d.dot(&(x - p))).norm()).fold(0.0, f64::max);
    Some((x, worst))
}

/// Axis direction and the point nearest the origin of a revolute screw.
pub(crate) fn line_of(s: &Twist) -> (Vector3<f64>, Vector3<f64>) {
    (s.omega.cross(&s.v), s.omega)
}

/// The six joint axes of a six-joint model at q = 0 in the world frame — directions ωᵢ and
/// the point rᵢ of each nearest the origin — and the flange pose there: what the closed
/// forms are built from.
pub(crate) fn axes_at_zero(model: &RobotModel) -> ([Vector3<f64>; 6], [Vector3<f64>; 6], Pose) {
    let mut s = [Twist::new(Vector3::zeros(), Vector3::zeros()); 6];
    let t0 = walk(
        &model.compiled,
        model.base(),
        &[0.0; 6],
        |_, _| {},
        |i, t| {
            if let Some(x) = s.get_mut(i) {
                *x = *t;
            }
        },
    );
    let (mut w, mut r) = ([Vector3::zeros(); 6], [Vector3::zeros(); 6]);
    for i in 0..6 {
        (r[i], w[i]) = line_of(&s[i]);
    }
    (w, r, t0)
}

impl ArmStructure {
    /// Finds the structure of `model`, or says which property is missing.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use zenarm_kinematics::{model::presets, structure::ArmStructure};
    /// let s = ArmStructure::detect(&presets::rx60()).unwrap();
    /// assert_relative_eq!(s.upper_arm, 0.290, epsilon = 1e-12);
    /// assert_relative_eq!(s.forearm, 0.310, epsilon = 1e-12);
    /// assert_relative_eq!(s.offset, 0.049, epsilon = 1e-12);
    /// ```
    pub fn detect(model: &RobotModel) -> Result<Self> {
        let fail = |m: &str| KinematicsError::Structure { message: m.to_string() };
        if model.dof() != 6 || model.joints().iter().any(|j| j.kind != crate::model::JointKind::Revolute) {
            return Err(fail("needs six revolute joints"));
        }
        let q = [0.0; 6];
        let mut s = [Twist::new(Vector3::zeros(), Vector3::zeros()); 6];
        let flange = walk(&model.compiled, model.base(), &q, |_, _| {}, |i, t| s[i] = *t);
        let l: Vec<_> = s.iter().map(line_of).collect();
        let (w1, w2, w3) = (l[0].1, l[1].1, l[2].1);
        if w1.dot(&w2).abs() > STRUCTURE_TOL {
            return Err(fail("axis 2 is not perpendicular to axis 1"));
        }
        if w2.cross(&w3).norm() > STRUCTURE_TOL {
            return Err(fail("axis 3 is not parallel to axis 2"));
        }
        // The common perpendicular of two perpendicular lines (p₁, ω₁), (p₂, ω₂): its feet are
        // p₁ + ω₁ ω₁·(p₂ − p₁) and p₂ + ω₂ ω₂·(p₁ − p₂); a1 is their distance.
        let (p1, p2) = (l[0].0, l[1].0);
        let axis1_point = p1 + w1 * w1.dot(&(p2 - p1));
        let shoulder = p2 + w2 * w2.dot(&(p1 - p2));
        let shoulder_radius = (shoulder - axis1_point).norm();
        let (wc, miss) = nearest_point(&l[3..6]).ok_or_else(|| fail("wrist axes are parallel"))?;
        if miss > STRUCTURE_TOL {
            return Err(fail("axes 4, 5, 6 do not meet in one point (no spherical wrist)"));
        }
        let perp = |v: Vector3<f64>, w: &Vector3<f64>| v - w * w.dot(&v);
        let upper = perp(l[2].0 - shoulder, &w2);
        let fore = perp(wc - l[2].0, &w3);
        Ok(Self {
            shoulder,
            axis1_point,
            shoulder_radius: if shoulder_radius > STRUCTURE_TOL { shoulder_radius } else { 0.0 },
            axis1: w1,
            upper_arm: upper.norm(),
            forearm: fore.norm(),
            offset: (wc - shoulder).dot(&w2).abs(),
            wrist_in_flange: flange.inverse_transform_point(&wc.into()).coords,
        })
    }

    /// The wrist centre of a flange pose.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::{model::presets, structure::ArmStructure};
    /// let m = presets::rx60();
    /// let s = ArmStructure::detect(&m).unwrap();
    /// let wc = s.wrist_centre(&m.fk(&[0.0; 6]).unwrap());
    /// assert_relative_eq!(wc, Vector3::new(0.0, 0.049, 0.941), epsilon = 1e-12);
    /// ```
    pub fn wrist_centre(&self, flange: &Pose) -> Vector3<f64> {
        flange.transform_point(&self.wrist_in_flange.into()).coords
    }
}
