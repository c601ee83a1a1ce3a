//! Rotations: elementary rotations, Euler angles (ZYX, ZYZ), roll-pitch-yaw,
//! axis-angle (Rodrigues) and unit quaternions — thesis section 1.1.
//!
//! Every representation comes with both directions. Inversions return **both
//! solution branches** (the thesis's two sets of formulas) and say when the
//! representation is singular (gimbal lock, ϑ = 0, ϑ = π), where the angles are
//! not unique and a documented convention picks one.
//!
//! Where the thesis prints a wrong formula (its errata, listed in `docs/kinematics-library.md`) the code
//! follows the corrected one and the tests check the corrected entry:
//! eq. 1.15 (R_y), 1.23 (r12), 1.32 (r21), 1.37/1.38 (ZYZ β < 0 branch),
//! 1.59 (quaternion → matrix), 1.60/1.61 (matrix → quaternion), 1.55/1.56 (singular cases).
//!
//! Over 500 lines: one section per representation of the thesis's 1.1, each with both
//! directions, so the equations read in the thesis's order.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

use crate::error::{KinematicsError, Result, ensure_finite};

/// Below this, `cos β` (Euler), `sin ϑ` (axis-angle) or an axis length counts as zero.
///
/// Chosen so that the singular-case formulas, which are exact at the singularity,
/// lose no more accuracy than the regular formulas lose near it (both ≈ 1e-8 rad).
pub const SINGULAR_EPS: f64 = 1e-10;

/// Largest |R·Rᵀ − I| entry accepted by [`rotation_from_matrix`].
pub const ORTHONORMAL_TOL: f64 = 1e-9;

/// Rotation about x by `angle` (right-handed).
///
/// # Math
/// R_x(φ) = [[1, 0, 0], [0, cos φ, −sin φ], [0, sin φ, cos φ]]   (thesis eq. 1.14)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::rotation::rot_x;
/// let r = rot_x(std::f64::consts::FRAC_PI_2);
/// assert_relative_eq!(r * Vector3::y(), Vector3::z(), epsilon = 1e-15);
/// ```
pub fn rot_x(angle: f64) -> Rotation3<f64> {
    let (s, c) = angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// Rotation about y by `angle` (right-handed).
///
/// # Math
/// R_y(φ) = [[cos φ, 0, sin φ], [0, 1, 0], [−sin φ, 0, cos φ]]
///
/// The thesis prints (eq. 1.15) `[cos, 0, −sin]` in the first row, which is R_y(−φ);
/// this is the corrected matrix (errata).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::rotation::rot_y;
/// // A positive rotation about y turns z towards x.
/// let r = rot_y(std::f64::consts::FRAC_PI_2);
/// assert_relative_eq!(r * Vector3::z(), Vector3::x(), epsilon = 1e-15);
/// ```
pub fn rot_y(angle: f64) -> Rotation3<f64> {
    let (s, c) = angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c))
}

/// Rotation about z by `angle` (right-handed).
///
/// # Math
/// R_z(φ) = [[cos φ, −sin φ, 0], [sin φ, cos φ, 0], [0, 0, 1]]   (thesis eq. 1.13)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::rotation::rot_z;
/// let r = rot_z(std::f64::consts::FRAC_PI_2);
/// assert_relative_eq!(r * Vector3::x(), Vector3::y(), epsilon = 1e-15);
/// ```
pub fn rot_z(angle: f64) -> Rotation3<f64> {
    let (s, c) = angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
}

/// Checks that `m` is a rotation matrix (finite, R·Rᵀ = I within
/// [`ORTHONORMAL_TOL`], det R = +1) and wraps it.
///
/// # Math
/// SO(3) = { R ∈ ℝ³ˣ³ : RᵀR = I, det R = 1 }   (thesis eq. 1.17 and its footnote)
///
/// # Example
/// ```
/// use nalgebra::Matrix3;
/// use zenarm_kinematics::rotation::rotation_from_matrix;
/// assert!(rotation_from_matrix(&Matrix3::identity()).is_ok());
/// // A reflection is orthonormal but not a rotation.
/// assert!(rotation_from_matrix(&Matrix3::from_diagonal_element(-1.0)).is_err());
/// assert!(rotation_from_matrix(&(Matrix3::identity() * 1.01)).is_err());
/// ```
pub fn rotation_from_matrix(m: &Matrix3<f64>) -> Result<Rotation3<f64>> {
    ensure_finite(m.as_slice(), "rotation matrix")?;
    let err = (m * m.transpose() - Matrix3::identity()).abs().max();
    let det = m.determinant();
    if err > ORTHONORMAL_TOL || (det - 1.0).abs() > ORTHONORMAL_TOL * 3.0 {
        return Err(KinematicsError::NotARotation { orthogonality_error: err, determinant: det });
    }
    Ok(Rotation3::from_matrix_unchecked(*m))
}

/// Both solution branches of an angle-set inversion.
///
/// `first` is the branch the thesis lists first (β ∈ [−π/2, π/2] for ZYX,
/// β ∈ [0, π] for ZYZ); `second` is the other one. At a singularity the two
/// angles that become dependent are split by a documented convention and
/// `singular` is `true`: then infinitely many sets exist and both branches are
/// members of that family.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Branches<T> {
    /// The thesis's first branch.
    pub first: T,
    /// The other branch.
    pub second: T,
    /// `true` at a singularity of the representation.
    pub singular: bool,
}

/// Euler angles in Z-Y′-X″ order (moving axes): R = R_z(α) R_y(β) R_x(γ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerZyx {
    /// α: first rotation, about z.
    pub alpha: f64,
    /// β: second rotation, about the new y.
    pub beta: f64,
    /// γ: third rotation, about the newest x.
    pub gamma: f64,
}

/// Rotation matrix of ZYX Euler angles.
///
/// # Math
/// R = R_z(α) R_y(β) R_x(γ)   (thesis eq. 1.22), written out (eq. 1.23, with the
/// errata's correction of r12):
/// ```text
/// [ cα cβ   cα sβ sγ − sα cγ   cα sβ cγ + sα sγ ]
/// [ sα cβ   sα sβ sγ + cα cγ   sα sβ cγ − cα sγ ]
/// [ −sβ     cβ sγ              cβ cγ            ]
/// ```
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::rotation::{euler_zyx_to_rotation, rot_x, rot_y, rot_z, EulerZyx};
/// let e = EulerZyx { alpha: 0.3, beta: -0.2, gamma: 1.1 };
/// let r = euler_zyx_to_rotation(e);
/// assert_relative_eq!(r, rot_z(0.3) * rot_y(-0.2) * rot_x(1.1), epsilon = 1e-15);
/// ```
pub fn euler_zyx_to_rotation(e: EulerZyx) -> Rotation3<f64> {
    let (sa, ca) = e.alpha.sin_cos();
    let (sb, cb) = e.beta.sin_cos();
    let (sg, cg) = e.gamma.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(
        ca * cb,
        ca * sb * sg - sa * cg,
        ca * sb * cg + sa * sg,
        sa * cb,
        sa * sb * sg + ca * cg,
        sa * sb * cg - ca * sg,
        -sb,
        cb * sg,
        cb * cg,
    ))
}

/// Both ZYX Euler angle sets of a rotation.
///
/// # Math
/// First branch, β ∈ [−π/2, π/2] (thesis eq. 1.25–1.27):
/// β = atan2(−r31, √(r11² + r21²)), α = atan2(r21, r11), γ = atan2(r32, r33).
/// Second branch, β ∈ [π/2, 3π/2] (eq. 1.28–1.30):
/// β = atan2(−r31, −√(r11² + r21²)), α = atan2(−r21, −r11), γ = atan2(−r32, −r33).
///
/// **Gimbal lock** (cos β = 0, i.e. √(r11² + r21²) < [`SINGULAR_EPS`]): only
/// α − γ (β = +π/2) or α + γ (β = −π/2) is defined. Convention: γ = 0, and
/// α = atan2(r23, r22) for β = +π/2, α = atan2(−r12, r22) for β = −π/2.
/// The second branch then equals the first.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::rotation::{euler_zyx_to_rotation, rotation_to_euler_zyx, EulerZyx};
/// let r = euler_zyx_to_rotation(EulerZyx { alpha: 0.5, beta: 0.25, gamma: -1.0 });
/// let b = rotation_to_euler_zyx(&r);
/// assert_relative_eq!(b.first.alpha, 0.5, epsilon = 1e-12);
/// // Both branches describe the same rotation.
/// assert_relative_eq!(euler_zyx_to_rotation(b.second), r, epsilon = 1e-12);
/// ```
pub fn rotation_to_euler_zyx(r: &Rotation3<f64>) -> Branches<EulerZyx> {
    let m = r.matrix();
    let cb = m[(0, 0)].hypot(m[(1, 0)]);
    if cb < SINGULAR_EPS {
        let first = if -m[(2, 0)] > 0.0 {
            // β = +π/2: r22 = cos(α − γ), r23 = sin(α − γ).
            EulerZyx { alpha: m[(1, 2)].atan2(m[(1, 1)]), beta: std::f64::consts::FRAC_PI_2, gamma: 0.0 }
        } else {
            // β = −π/2: r22 = cos(α + γ), r12 = −sin(α + γ).
            EulerZyx { alpha: (-m[(0, 1)]).atan2(m[(1, 1)]), beta: -std::f64::consts::FRAC_PI_2, gamma: 0.0 }
        };
        return Branches { first, second: first, singular: true };
    }
    let first =
        EulerZyx { alpha: m[(1, 0)].atan2(m[(0, 0)]), beta: (-m[(2, 0)]).atan2(cb), gamma: m[(2, 1)].atan2(m[(2, 2)]) };
    let second = EulerZyx {
        alpha: (-m[(1, 0)]).atan2(-m[(0, 0)]),
        beta: (-m[(2, 0)]).atan2(-cb),
        gamma: (-m[(2, 1)]).atan2(-m[(2, 2)]),
    };
    Branches { first, second, singular: false }
}

/// Roll-pitch-yaw angles: rotations about the **fixed** x, y and z axes, in that order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollPitchYaw {
    /// Roll: about fixed x (applied first).
    pub roll: f64,
    /// Pitch: about fixed y.
    pub pitch: f64,
    /// Yaw: about fixed z (applied last).
    pub yaw: f64,
}

/// Rotation matrix of roll-pitch-yaw angles.
///
/// # Math
/// R = R_z(yaw) R_y(pitch) R_x(roll)   (thesis eq. 1.39). Rotating about fixed axes
/// in the order x, y, z gives the same matrix as rotating about moving axes in the
/// order z, y, x, so this is [`euler_zyx_to_rotation`] with α = yaw, β = pitch,
/// γ = roll. It is also nalgebra's `Rotation3::from_euler_angles(roll, pitch, yaw)`.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Rotation3;
/// use zenarm_kinematics::rotation::{rpy_to_rotation, RollPitchYaw};
/// let r = rpy_to_rotation(RollPitchYaw { roll: 0.1, pitch: 0.2, yaw: 0.3 });
/// assert_relative_eq!(r, Rotation3::from_euler_angles(0.1, 0.2, 0.3), epsilon = 1e-15);
/// ```
pub fn rpy_to_rotation(a: RollPitchYaw) -> Rotation3<f64> {
    euler_zyx_to_rotation(EulerZyx { alpha: a.yaw, beta: a.pitch, gamma: a.roll })
}

/// Both roll-pitch-yaw sets of a rotation.
///
/// # Math
/// The inversion of eq. 1.39 is that of ZYX Euler angles (thesis eq. 1.42–1.47):
/// yaw = α, pitch = β, roll = γ of [`rotation_to_euler_zyx`], with the same two
/// branches and the same gimbal-lock convention (roll = 0 when pitch = ±π/2).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::rotation::{rpy_to_rotation, rotation_to_rpy, RollPitchYaw};
/// let a = RollPitchYaw { roll: -0.4, pitch: 1.2, yaw: 2.5 };
/// let b = rotation_to_rpy(&rpy_to_rotation(a));
/// assert_relative_eq!(b.first.yaw, 2.5, epsilon = 1e-12);
/// ```
pub fn rotation_to_rpy(r: &Rotation3<f64>) -> Branches<RollPitchYaw> {
    let e = rotation_to_euler_zyx(r);
    let conv = |e: EulerZyx| RollPitchYaw { roll: e.gamma, pitch: e.beta, yaw: e.alpha };
    Branches { first: conv(e.first), second: conv(e.second), singular: e.singular }
}

/// Euler angles in Z-Y′-Z″ order (moving axes): R = R_z(φ) R_y(θ) R_z(ψ).
///
/// The thesis (eq. 1.31) writes the same product as R_z(γ) R_y(β) R_z(α), so
/// φ ↔ γ, θ ↔ β, ψ ↔ α. A ZYZ spherical wrist has θ4 = φ, θ5 = θ, θ6 = ψ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerZyz {
    /// φ: first rotation, about z.
    pub phi: f64,
    /// θ: second rotation, about the new y.
    pub theta: f64,
    /// ψ: third rotation, about the newest z.
    pub psi: f64,
}

/// Rotation matrix of ZYZ Euler angles.
///
/// # Math
/// R = R_z(φ) R_y(θ) R_z(ψ)   (thesis eq. 1.31), written out (eq. 1.32 with the
/// errata's correction of r21):
/// ```text
/// [ cφ cθ cψ − sφ sψ   −cφ cθ sψ − sφ cψ   cφ sθ ]
/// [ sφ cθ cψ + cφ sψ   −sφ cθ sψ + cφ cψ   sφ sθ ]
/// [ −sθ cψ              sθ sψ               cθ    ]
/// ```
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::rotation::{euler_zyz_to_rotation, rot_y, rot_z, EulerZyz};
/// let r = euler_zyz_to_rotation(EulerZyz { phi: 0.3, theta: 0.7, psi: -1.2 });
/// assert_relative_eq!(r, rot_z(0.3) * rot_y(0.7) * rot_z(-1.2), epsilon = 1e-15);
/// ```
pub fn euler_zyz_to_rotation(e: EulerZyz) -> Rotation3<f64> {
    let (sf, cf) = e.phi.sin_cos();
    let (st, ct) = e.theta.sin_cos();
    let (sp, cp) = e.psi.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(
        cf * ct * cp - sf * sp,
        -cf * ct * sp - sf * cp,
        cf * st,
        sf * ct * cp + cf * sp,
        -sf * ct * sp + cf * cp,
        sf * st,
        -st * cp,
        st * sp,
        ct,
    ))
}

/// Both ZYZ Euler angle sets of a rotation.
///
/// # Math
/// First branch, θ ∈ [0, π] (thesis eq. 1.33–1.35):
/// θ = atan2(√(r13² + r23²), r33), φ = atan2(r23, r13), ψ = atan2(r32, −r31).
/// Second branch, θ ∈ [−π, 0] (eq. 1.36–1.38 as corrected by the errata):
/// θ = atan2(−√(r13² + r23²), r33), φ = atan2(−r23, −r13), ψ = atan2(−r32, r31).
///
/// **Singular** when sin θ = 0 (√(r13² + r23²) < [`SINGULAR_EPS`]): for θ = 0 only
/// φ + ψ = atan2(r21, r11) is defined, for θ = π only φ − ψ = atan2(−r21, r22).
/// Convention: ψ = 0. (The IK splits the sum continuously from the current joints
/// instead; see the solver.)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::rotation::{euler_zyz_to_rotation, rotation_to_euler_zyz, EulerZyz};
/// let r = euler_zyz_to_rotation(EulerZyz { phi: 0.3, theta: 0.7, psi: -1.2 });
/// let b = rotation_to_euler_zyz(&r);
/// assert_relative_eq!(b.first.psi, -1.2, epsilon = 1e-12);
/// assert!(b.second.theta < 0.0);
/// assert_relative_eq!(euler_zyz_to_rotation(b.second), r, epsilon = 1e-12);
/// ```
pub fn rotation_to_euler_zyz(r: &Rotation3<f64>) -> Branches<EulerZyz> {
    let m = r.matrix();
    let st = m[(0, 2)].hypot(m[(1, 2)]);
    if st < SINGULAR_EPS {
        let first = if m[(2, 2)] > 0.0 {
            EulerZyz { phi: m[(1, 0)].atan2(m[(0, 0)]), theta: 0.0, psi: 0.0 }
        } else {
            EulerZyz { phi: (-m[(1, 0)]).atan2(m[(1, 1)]), theta: std::f64::consts::PI, psi: 0.0 }
        };
        return Branches { first, second: first, singular: true };
    }
    let first =
        EulerZyz { phi: m[(1, 2)].atan2(m[(0, 2)]), theta: st.atan2(m[(2, 2)]), psi: m[(2, 1)].atan2(-m[(2, 0)]) };
    let second = EulerZyz {
        phi: (-m[(1, 2)]).atan2(-m[(0, 2)]),
        theta: (-st).atan2(m[(2, 2)]),
        psi: (-m[(2, 1)]).atan2(m[(2, 0)]),
    };
    Branches { first, second, singular: false }
}

/// Skew-symmetric matrix [v]× with [v]× u = v × u.
///
/// # Math
/// [v]× = [[0, −v_z, v_y], [v_z, 0, −v_x], [−v_y, v_x, 0]]   (Lynch & Park eq. 3.30)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::rotation::skew;
/// let (a, b) = (Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.0, 0.5, 2.0));
/// assert_relative_eq!(skew(&a) * b, a.cross(&b));
/// ```
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// An axis-angle pair: rotation by `angle` about the unit vector `axis`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisAngle {
    /// The rotation axis r (unit length).
    pub axis: Unit<Vector3<f64>>,
    /// The rotation angle ϑ (radians, right-handed about `axis`).
    pub angle: f64,
}

/// Rotation matrix of an axis-angle pair (Rodrigues' formula).
///
/// # Math
/// R_r(ϑ) = I + sin ϑ [r]× + (1 − cos ϑ) [r]×²   (thesis eq. 1.51, entries eq. 1.52)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::{Rotation3, Unit, Vector3};
/// use zenarm_kinematics::rotation::{axis_angle_to_rotation, AxisAngle};
/// let axis = Unit::new_normalize(Vector3::new(1.0, 2.0, -0.5));
/// let r = axis_angle_to_rotation(AxisAngle { axis, angle: 0.8 });
/// assert_relative_eq!(r, Rotation3::from_axis_angle(&axis, 0.8), epsilon = 1e-15);
/// ```
pub fn axis_angle_to_rotation(a: AxisAngle) -> Rotation3<f64> {
    let k = skew(&a.axis);
    let (s, c) = a.angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::identity() + k * s + k * k * (1.0 - c))
}

/// Builds an axis-angle pair from any non-zero axis vector (normalised here).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use zenarm_kinematics::rotation::axis_angle;
/// assert!(axis_angle(Vector3::new(0.0, 0.0, 2.0), 1.0).is_ok());
/// assert!(axis_angle(Vector3::zeros(), 1.0).is_err());
/// assert!(axis_angle(Vector3::x(), f64::NAN).is_err());
/// ```
pub fn axis_angle(axis: Vector3<f64>, angle: f64) -> Result<AxisAngle> {
    ensure_finite(axis.as_slice(), "axis")?;
    ensure_finite(&[angle], "angle")?;
    let n = axis.norm();
    if n < SINGULAR_EPS {
        return Err(KinematicsError::ZeroVector { what: "rotation axis" });
    }
    Ok(AxisAngle { axis: Unit::new_unchecked(axis / n), angle })
}

/// Both axis-angle pairs of a rotation.
///
/// # Math
/// ϑ = arccos((r11 + r22 + r33 − 1)/2) ∈ [0, π] (thesis eq. 1.55) and
/// r = (r32 − r23, r13 − r31, r21 − r12)ᵀ / (2 sin ϑ) (eq. 1.56). The second branch
/// is (−r, −ϑ), the same rotation by eq. 1.53.
///
/// The printed formulas fail at both ends (errata): at ϑ = 0 the axis is undefined,
/// at ϑ = π eq. 1.56 divides 0 by 0 and arccos loses half the digits near both.
/// This function therefore goes through the quaternion ([`rotation_to_quaternion`],
/// Shepperd's method): ϑ = 2·atan2(‖ε‖, η), r = ε/‖ε‖, accurate to rounding for
/// every angle. At ϑ = 0 (‖ε‖ < [`SINGULAR_EPS`]) the axis is arbitrary:
/// convention r = z, `singular = true`. At ϑ = π the two branches (r, π) and (−r, −π)
/// are both valid and equal up to the sign of r; `singular` stays `false`.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::{Rotation3, Unit, Vector3};
/// use zenarm_kinematics::rotation::rotation_to_axis_angle;
/// let axis = Unit::new_normalize(Vector3::new(0.0, 1.0, 1.0));
/// let b = rotation_to_axis_angle(&Rotation3::from_axis_angle(&axis, 3.0));
/// assert_relative_eq!(b.first.angle, 3.0, epsilon = 1e-12);
/// assert_relative_eq!(b.second.angle, -3.0, epsilon = 1e-12);
/// assert_relative_eq!(b.first.axis.into_inner(), axis.into_inner(), epsilon = 1e-12);
/// // ϑ = 0: the axis is not defined.
/// assert!(rotation_to_axis_angle(&Rotation3::identity()).singular);
/// ```
pub fn rotation_to_axis_angle(r: &Rotation3<f64>) -> Branches<AxisAngle> {
    let q = rotation_to_quaternion(r).first;
    let (eta, eps) = (q.w, q.imag());
    let n = eps.norm();
    if n < SINGULAR_EPS {
        let first = AxisAngle { axis: Vector3::z_axis(), angle: 0.0 };
        return Branches { first, second: first, singular: true };
    }
    let axis = Unit::new_unchecked(eps / n);
    let angle = 2.0 * n.atan2(eta);
    Branches { first: AxisAngle { axis, angle }, second: AxisAngle { axis: -axis, angle: -angle }, singular: false }
}

/// Builds a unit quaternion η + ε from its four components, checking the norm.
///
/// # Math
/// η² + εx² + εy² + εz² = 1   (thesis, section 1.1.5)
///
/// # Example
/// ```
/// use zenarm_kinematics::rotation::unit_quaternion;
/// assert!(unit_quaternion(1.0, 0.0, 0.0, 0.0).is_ok());
/// assert!(unit_quaternion(1.0, 1.0, 0.0, 0.0).is_err());
/// ```
pub fn unit_quaternion(eta: f64, ex: f64, ey: f64, ez: f64) -> Result<UnitQuaternion<f64>> {
    ensure_finite(&[eta, ex, ey, ez], "quaternion")?;
    let norm = (eta * eta + ex * ex + ey * ey + ez * ez).sqrt();
    if (norm - 1.0).abs() > 1e-9 {
        return Err(KinematicsError::NotUnitQuaternion { norm });
    }
    Ok(UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(eta, ex, ey, ez)))
}

/// Rotation matrix of a unit quaternion.
///
/// # Math
/// With q = η + ε (thesis eq. 1.57/1.58: η = cos ϑ/2, ε = sin ϑ/2 · r), the matrix
/// of eq. 1.59 as corrected by the errata (the printed one is symmetric):
/// ```text
/// [ 2(η² + εx²) − 1    2(εxεy − ηεz)      2(εxεz + ηεy)   ]
/// [ 2(εxεy + ηεz)      2(η² + εy²) − 1    2(εyεz − ηεx)   ]
/// [ 2(εxεz − ηεy)      2(εyεz + ηεx)      2(η² + εz²) − 1 ]
/// ```
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::{UnitQuaternion, Vector3};
/// use zenarm_kinematics::rotation::quaternion_to_rotation;
/// let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.4);
/// assert_relative_eq!(quaternion_to_rotation(&q), q.to_rotation_matrix(), epsilon = 1e-15);
/// ```
pub fn quaternion_to_rotation(q: &UnitQuaternion<f64>) -> Rotation3<f64> {
    let (h, x, y, z) = (q.w, q.i, q.j, q.k);
    Rotation3::from_matrix_unchecked(Matrix3::new(
        2.0 * (h * h + x * x) - 1.0,
        2.0 * (x * y - h * z),
        2.0 * (x * z + h * y),
        2.0 * (x * y + h * z),
        2.0 * (h * h + y * y) - 1.0,
        2.0 * (y * z - h * x),
        2.0 * (x * z - h * y),
        2.0 * (y * z + h * x),
        2.0 * (h * h + z * z) - 1.0,
    ))
}

/// Both unit quaternions of a rotation (q and −q), by Shepperd's method.
///
/// # Math
/// η = ½·√(r11 + r22 + r33 + 1), εx = ½·sgn(r32 − r23)·√(r11 − r22 − r33 + 1), …
/// (thesis eq. 1.60/1.61 as corrected by the errata: the diagonal entries, not their
/// squares). Taking all four square roots loses accuracy when one is small, so
/// Shepperd's method (Shepperd 1978) takes the root of the **largest** of
/// 4η², 4εx², 4εy², 4εz² and gets the others from the off-diagonal sums and
/// differences, e.g. for η: εx = (r32 − r23)/(4η). `first` has η ≥ 0; `second` is −q.
/// `singular` is never set (every rotation has exactly two quaternions).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::{Rotation3, UnitQuaternion, Vector3};
/// use zenarm_kinematics::rotation::rotation_to_quaternion;
/// let r = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
/// let b = rotation_to_quaternion(&r);
/// assert_relative_eq!(b.first.i.abs(), 1.0, epsilon = 1e-15);
/// assert_relative_eq!(b.second.coords, -b.first.coords);
/// ```
pub fn rotation_to_quaternion(r: &Rotation3<f64>) -> Branches<UnitQuaternion<f64>> {
    let m = r.matrix();
    let (r11, r22, r33) = (m[(0, 0)], m[(1, 1)], m[(2, 2)]);
    let t = [r11 + r22 + r33, r11 - r22 - r33, r22 - r33 - r11, r33 - r11 - r22];
    let mut k = 0;
    for i in 1..4 {
        if t[i] > t[k] {
            k = i;
        }
    }
    let s = 0.5 * (t[k] + 1.0).max(0.0).sqrt(); // the largest component
    let f = 0.25 / s;
    let (h, x, y, z) = match k {
        0 => (s, (m[(2, 1)] - m[(1, 2)]) * f, (m[(0, 2)] - m[(2, 0)]) * f, (m[(1, 0)] - m[(0, 1)]) * f),
        1 => ((m[(2, 1)] - m[(1, 2)]) * f, s, (m[(0, 1)] + m[(1, 0)]) * f, (m[(0, 2)] + m[(2, 0)]) * f),
        2 => ((m[(0, 2)] - m[(2, 0)]) * f, (m[(0, 1)] + m[(1, 0)]) * f, s, (m[(1, 2)] + m[(2, 1)]) * f),
        _ => ((m[(1, 0)] - m[(0, 1)]) * f, (m[(0, 2)] + m[(2, 0)]) * f, (m[(1, 2)] + m[(2, 1)]) * f, s),
    };
    let sign = if h < 0.0 { -1.0 } else { 1.0 };
    let q = nalgebra::Quaternion::new(h * sign, x * sign, y * sign, z * sign);
    // Renormalise away the rounding of the input matrix (it is a unit quaternion up to ~1e-16).
    let first = UnitQuaternion::new_normalize(q);
    let second = UnitQuaternion::new_unchecked(-first.into_inner());
    Branches { first, second, singular: false }
}

/// Wraps an angle into (−π, π].
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use zenarm_kinematics::rotation::wrap_angle;
/// assert_relative_eq!(wrap_angle(3.0 * std::f64::consts::PI), std::f64::consts::PI);
/// assert_relative_eq!(wrap_angle(-0.5), -0.5);
/// ```
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}
