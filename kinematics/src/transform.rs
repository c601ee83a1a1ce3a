//! Homogeneous transforms — thesis section 1.2.
//!
//! # Two conventions
//! The thesis (eq. 1.63/1.64) writes the homogeneous transform in the "European"
//! layout, homogeneous coordinate **first**:
//! ```text
//! A = [ 1  0ᵀ ]      acting on  [ 1 ]
//!     [ d  R  ]                 [ p ]
//! ```
//! Most of the literature (and nalgebra, ROS, URDF) uses the "American" layout,
//! homogeneous coordinate **last**:
//! ```text
//! T = [ R  d ]       acting on  [ p ]
//!     [ 0ᵀ 1 ]                  [ 1 ]
//! ```
//! Both describe the same rigid motion p ↦ R p + d and compose the same way
//! (A₀² = A₁A₂). This library stores poses as [`Pose`] (nalgebra's
//! `IsometryMatrix3`: an exact rotation matrix plus a translation, no 4×4 storage)
//! and converts to and from both matrix layouts at the edges.

use nalgebra::{Isometry3, IsometryMatrix3, Matrix3, Matrix4, Translation3, Vector3};

use crate::error::{KinematicsError, Result, ensure_finite};
use crate::rotation::{rotation_from_matrix, rotation_to_quaternion};

/// A rigid transform (pose) in SE(3): rotation matrix R and translation d, metres.
pub type Pose = IsometryMatrix3<f64>;

/// Builds a pose from a rotation matrix and a translation, checking both.
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use zenarm_kinematics::transform::pose_from_parts;
/// assert!(pose_from_parts(&Matrix3::identity(), &Vector3::new(0.0, 0.049, 0.941)).is_ok());
/// assert!(pose_from_parts(&Matrix3::zeros(), &Vector3::zeros()).is_err());
/// ```
pub fn pose_from_parts(r: &Matrix3<f64>, d: &Vector3<f64>) -> Result<Pose> {
    ensure_finite(d.as_slice(), "translation")?;
    let rot = rotation_from_matrix(r)?;
    Ok(Pose::from_parts(Translation3::from(*d), rot))
}

/// The usual ("American") 4×4 matrix of a pose: [[R, d], [0ᵀ, 1]].
///
/// # Example
/// ```
/// use zenarm_kinematics::transform::{to_homogeneous, Pose};
/// let m = to_homogeneous(&Pose::translation(1.0, 2.0, 3.0));
/// assert_eq!(m[(0, 3)], 1.0);
/// assert_eq!(m[(3, 3)], 1.0);
/// ```
pub fn to_homogeneous(p: &Pose) -> Matrix4<f64> {
    p.to_homogeneous()
}

/// Reads a usual ("American") 4×4 matrix, checking its structure.
///
/// # Example
/// ```
/// use nalgebra::Matrix4;
/// use zenarm_kinematics::transform::from_homogeneous;
/// assert!(from_homogeneous(&Matrix4::identity()).is_ok());
/// let mut m = Matrix4::identity();
/// m[(3, 0)] = 0.5; // a perspective entry: not a rigid motion
/// assert!(from_homogeneous(&m).is_err());
/// ```
pub fn from_homogeneous(m: &Matrix4<f64>) -> Result<Pose> {
    ensure_finite(m.as_slice(), "homogeneous matrix")?;
    if m[(3, 0)] != 0.0 || m[(3, 1)] != 0.0 || m[(3, 2)] != 0.0 || m[(3, 3)] != 1.0 {
        return Err(KinematicsError::NotATransform { reason: "last row must be [0 0 0 1]" });
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let d: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
    pose_from_parts(&r, &d)
}

/// The thesis's ("European") 4×4 matrix of a pose: [[1, 0ᵀ], [d, R]] (eq. 1.64).
///
/// # Example
/// ```
/// use zenarm_kinematics::transform::{to_thesis_matrix, Pose};
/// let a = to_thesis_matrix(&Pose::translation(0.0, 0.049, 0.941));
/// assert_eq!(a[(0, 0)], 1.0);
/// assert_eq!(a[(2, 0)], 0.049); // translation in the first column
/// ```
pub fn to_thesis_matrix(p: &Pose) -> Matrix4<f64> {
    let mut a = Matrix4::zeros();
    a[(0, 0)] = 1.0;
    a.fixed_view_mut::<3, 1>(1, 0).copy_from(&p.translation.vector);
    a.fixed_view_mut::<3, 3>(1, 1).copy_from(p.rotation.matrix());
    a
}

/// Reads a thesis ("European") 4×4 matrix [[1, 0ᵀ], [d, R]], checking its structure.
///
/// # Example
/// ```
/// use nalgebra::Matrix4;
/// use zenarm_kinematics::transform::{from_thesis_matrix, to_thesis_matrix, Pose};
/// let p = Pose::translation(0.1, 0.2, 0.3);
/// assert_eq!(from_thesis_matrix(&to_thesis_matrix(&p)).unwrap(), p);
/// assert!(from_thesis_matrix(&Matrix4::zeros()).is_err());
/// ```
pub fn from_thesis_matrix(a: &Matrix4<f64>) -> Result<Pose> {
    ensure_finite(a.as_slice(), "homogeneous matrix")?;
    if a[(0, 0)] != 1.0 || a[(0, 1)] != 0.0 || a[(0, 2)] != 0.0 || a[(0, 3)] != 0.0 {
        return Err(KinematicsError::NotATransform { reason: "first row must be [1 0 0 0] (thesis layout)" });
    }
    let d: Vector3<f64> = a.fixed_view::<3, 1>(1, 0).into_owned();
    let r: Matrix3<f64> = a.fixed_view::<3, 3>(1, 1).into_owned();
    pose_from_parts(&r, &d)
}

/// Fast inverse of a rigid transform, using its structure instead of a 4×4 inversion.
///
/// # Math
/// A⁻¹ = [[1, 0ᵀ], [−Rᵀd, Rᵀ]]   (thesis eq. 1.66; A⁻¹ ≠ Aᵀ, eq. 1.65)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::transform::{compose, inverse, Pose};
/// let a = Pose::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
/// assert_relative_eq!(compose(&a, &inverse(&a)), Pose::identity(), epsilon = 1e-15);
/// ```
pub fn inverse(p: &Pose) -> Pose {
    let rt = p.rotation.inverse(); // Rᵀ
    Pose::from_parts(Translation3::from(-(rt * p.translation.vector)), rt)
}

/// Composition of two transforms: first `a`, then `b` expressed in `a`'s frame.
///
/// # Math
/// A₀² = A₁A₂ = [[1, 0ᵀ], [R₁d₂ + d₁, R₁R₂]]   (thesis eq. 1.67/1.68; the thesis
/// prints `R₁p₁ + p₁` for the translation, a typo for R₁p₂ + p₁)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::transform::{compose, Pose};
/// let a = Pose::translation(1.0, 0.0, 0.0);
/// let b = Pose::translation(0.0, 2.0, 0.0);
/// assert_relative_eq!(compose(&a, &b).translation.vector, Vector3::new(1.0, 2.0, 0.0));
/// ```
pub fn compose(a: &Pose, b: &Pose) -> Pose {
    Pose::from_parts(
        Translation3::from(a.rotation * b.translation.vector + a.translation.vector),
        a.rotation * b.rotation,
    )
}

/// The same pose with a unit-quaternion rotation (for messages and peers).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::transform::{to_isometry, Pose};
/// let p = Pose::translation(1.0, 2.0, 3.0);
/// assert_relative_eq!(to_isometry(&p).translation.vector, p.translation.vector);
/// ```
pub fn to_isometry(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(p.translation, rotation_to_quaternion(&p.rotation).first)
}

/// A pose from a unit-quaternion isometry.
///
/// # Example
/// ```
/// use nalgebra::Isometry3;
/// use zenarm_kinematics::transform::from_isometry;
/// assert_eq!(from_isometry(&Isometry3::identity()), zenarm_kinematics::transform::Pose::identity());
/// ```
pub fn from_isometry(p: &Isometry3<f64>) -> Pose {
    Pose::from_parts(p.translation, p.rotation.to_rotation_matrix())
}

/// Position and orientation distance between two poses: (‖d_a − d_b‖ in m, rotation angle of R_aᵀR_b in rad).
///
/// # Example
/// ```
/// use zenarm_kinematics::transform::{pose_distance, Pose};
/// let (dp, dr) = pose_distance(&Pose::identity(), &Pose::translation(0.0, 0.0, 0.1));
/// assert!((dp - 0.1).abs() < 1e-15 && dr == 0.0);
/// ```
pub fn pose_distance(a: &Pose, b: &Pose) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    // Small angles (the usual case: the residual of a solution) from the difference of the
    // matrices: ‖R_a − R_b‖²_F = 6 − 2 tr(R_aᵀR_b) = 4(1 − cos ϑ) = 8 sin²(ϑ/2), so with
    // h = ‖R_a − R_b‖_F/√8, ϑ = 2 asin h = 2(h + h³/6 + 3h⁵/40 + …), the series exact to
    // 5e-20 relative for h < 1e-3 — accurate near 0 (differences of nearly equal entries are
    // exact), and a third of the product R_aᵀR_b's work.
    let h = ((a.rotation.matrix() - b.rotation.matrix()).norm_squared() / 8.0).sqrt();
    if h < 1e-3 {
        let h2 = h * h;
        return (dp, 2.0 * h * (1.0 + h2 * (1.0 / 6.0 + h2 * (3.0 / 40.0))));
    }
    // ϑ = atan2(sin ϑ, cos ϑ) of R_aᵀR_b, sin from its skew part, cos from its trace: accurate
    // at every angle, where arccos of the trace (eq. 1.55) would lose half the digits near 0.
    let m = a.rotation.matrix().transpose() * b.rotation.matrix();
    let s = 0.5 * Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]).norm();
    let c = 0.5 * (m.trace() - 1.0);
    (dp, s.atan2(c))
}

#[cfg(test)]
mod tests {
    use nalgebra::Rotation3;

    use super::*;

    /// The angle of R_aᵀR_b against the angle it was built with, R_b = R_a Rot(n, ϑ), at
    /// every decade from 1e-14 to π (both of `pose_distance`'s formulas and their border,
    /// h = 1e-3 at ϑ ≈ 2e-3): within 1e-12 relative, or 2e-15 rad where the rounding of
    /// the matrices' entries (1e-16 each) is more than that.
    #[test]
    fn the_angle_is_the_one_built_at_every_decade() {
        let mut rng = fastrand::Rng::with_seed(5);
        for e in -14..=0 {
            for _ in 0..200 {
                let theta = (10f64.powi(e) * (1.0 + 2.0 * rng.f64())).min(std::f64::consts::PI);
                let unit = |rng: &mut fastrand::Rng| {
                    nalgebra::Unit::new_normalize(Vector3::new(rng.f64() - 0.5, rng.f64() - 0.5, rng.f64() - 0.5))
                };
                let ra = Rotation3::from_axis_angle(&unit(&mut rng), rng.f64() * 3.0);
                let rb = ra * Rotation3::from_axis_angle(&unit(&mut rng), theta);
                let (a, b) =
                    (Pose::from_parts(Translation3::identity(), ra), Pose::from_parts(Translation3::identity(), rb));
                let (_, got) = pose_distance(&a, &b);
                let err = (got - theta).abs();
                assert!(err <= 1e-12 * theta || err <= 2e-15, "ϑ = {theta:e}: got {got:e}");
            }
        }
    }
}
