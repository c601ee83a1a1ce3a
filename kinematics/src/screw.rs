//! Screws and twists: the exponential and logarithm on SE(3), Plücker
//! coordinates, and the screw parameters of a transform — thesis section 1.3.
//!
//! A **twist** 𝒱 = (ω, v) is written angular part first (Lynch & Park,
//! *Modern Robotics*, ch. 3). A **unit screw** has ‖ω‖ = 1 (revolute or helical
//! motion) or ω = 0 and ‖v‖ = 1 (pure translation); e^{[𝒮]θ} moves by θ along it.
//!
//! The thesis describes the same motion by axis direction d, foot point a,
//! angle φ and pitch p "per revolution": t = (φ/2π) p d + (I − R_d(φ)) a
//! (eq. 1.75/1.78). Here the pitch is kept per radian, h = p / 2π, so that
//! v = a × d + h d and t = h φ d + (I − R) a; [`ScrewParameters::lead_per_turn`]
//! gives the thesis's p.

use nalgebra::{Matrix3, Matrix6, Rotation3, Translation3, Unit, Vector3, Vector6};

use crate::error::{KinematicsError, Result, ensure_finite};
use crate::rotation::{SINGULAR_EPS, rotation_to_axis_angle, skew};
use crate::transform::Pose;

/// A twist (or screw axis when normalised): angular part ω, linear part v.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Twist {
    /// Angular velocity ω (rad/s, or the unit axis of a screw).
    pub omega: Vector3<f64>,
    /// Linear velocity v of the point at the frame origin (m/s).
    pub v: Vector3<f64>,
}

impl Twist {
    /// A twist from its parts.
    pub fn new(omega: Vector3<f64>, v: Vector3<f64>) -> Self {
        Self { omega, v }
    }

    /// The screw axis of a revolute joint about unit axis `axis` through `point`.
    ///
    /// # Math
    /// 𝒮 = (ω, −ω × q)   (Lynch & Park eq. 3.70 with h = 0)
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::screw::Twist;
    /// let s = Twist::revolute(Vector3::y(), Vector3::new(0.0, 0.0, 0.341));
    /// // The origin, 341 mm below the axis, moves along −x.
    /// assert_relative_eq!(s.v, Vector3::new(-0.341, 0.0, 0.0));
    /// ```
    pub fn revolute(axis: Vector3<f64>, point: Vector3<f64>) -> Self {
        Self { omega: axis, v: -axis.cross(&point) }
    }

    /// The screw axis of a prismatic joint along unit axis `axis`.
    ///
    /// # Math
    /// 𝒮 = (0, v̂)   (Lynch & Park eq. 3.71)
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::screw::Twist;
    /// assert_eq!(Twist::prismatic(Vector3::z()).omega, Vector3::zeros());
    /// ```
    pub fn prismatic(axis: Vector3<f64>) -> Self {
        Self { omega: Vector3::zeros(), v: axis }
    }

    /// The 6-vector (ω, v).
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(self.omega.x, self.omega.y, self.omega.z, self.v.x, self.v.y, self.v.z)
    }

    /// The twist of a 6-vector (ω, v).
    pub fn from_vector(x: &Vector6<f64>) -> Self {
        Self { omega: Vector3::new(x[0], x[1], x[2]), v: Vector3::new(x[3], x[4], x[5]) }
    }

    /// Scales both parts.
    pub fn scale(&self, s: f64) -> Self {
        Self { omega: self.omega * s, v: self.v * s }
    }
}

/// Adjoint map of a transform, acting on twists (ω, v).
///
/// # Math
/// [Ad_T] = [[R, 0], [[p]×R, R]]   (Lynch & Park eq. 3.83); 𝒱_a = [Ad_T_ab] 𝒱_b.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::screw::{adjoint, Twist};
/// use zenarm_kinematics::transform::Pose;
/// // A rotation about z seen from a frame shifted by 1 m in x has linear velocity −y.
/// let t = Pose::translation(1.0, 0.0, 0.0);
/// let s = Twist::from_vector(&(adjoint(&t) * Twist::new(Vector3::z(), Vector3::zeros()).to_vector()));
/// assert_relative_eq!(s.v, Vector3::new(0.0, -1.0, 0.0));
/// ```
pub fn adjoint(t: &Pose) -> Matrix6<f64> {
    let r = t.rotation.matrix();
    let pr = skew(&t.translation.vector) * r;
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    ad.fixed_view_mut::<3, 3>(3, 0).copy_from(&pr);
    ad
}

/// Applies the adjoint map without building the 6×6 matrix.
///
/// # Math
/// Ad_T(ω, v) = (Rω, p × Rω + Rv)   (Lynch & Park eq. 3.83)
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::screw::{adjoint, adjoint_apply, Twist};
/// use zenarm_kinematics::transform::Pose;
/// let t = Pose::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.3, -0.2, 0.1));
/// let s = Twist::new(Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.5, 0.0, 0.2));
/// assert_relative_eq!(adjoint_apply(&t, &s).to_vector(), adjoint(&t) * s.to_vector(), epsilon = 1e-15);
/// ```
pub fn adjoint_apply(t: &Pose, s: &Twist) -> Twist {
    let rw = t.rotation * s.omega;
    Twist { omega: rw, v: t.translation.vector.cross(&rw) + t.rotation * s.v }
}

/// Matrix exponential of a screw axis times a distance: e^{[𝒮]θ} ∈ SE(3).
///
/// # Math
/// For ‖ω‖ = 1: R = e^{[ω]θ} (Rodrigues, thesis eq. 1.51) and
/// p = (Iθ + (1 − cos θ)[ω] + (θ − sin θ)[ω]²) v   (Lynch & Park eq. 3.88).
/// For ω = 0: R = I, p = v θ. `screw` must be a unit screw (‖ω‖ = 1, or ω = 0 and
/// ‖v‖ = 1); the result for other twists is e^{[𝒱]} with 𝒱 = 𝒮θ either way when
/// ω is unit or zero.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::screw::{exp6, Twist};
/// // Half a turn about the z axis through (1, 0, 0) takes the origin to (2, 0, 0).
/// let s = Twist::revolute(Vector3::z(), Vector3::new(1.0, 0.0, 0.0));
/// let t = exp6(&s, std::f64::consts::PI);
/// assert_relative_eq!(t.translation.vector, Vector3::new(2.0, 0.0, 0.0), epsilon = 1e-15);
/// ```
pub fn exp6(screw: &Twist, theta: f64) -> Pose {
    let w = &screw.omega;
    if w.norm_squared() < SINGULAR_EPS * SINGULAR_EPS {
        return Pose::from_parts(Translation3::from(screw.v * theta), Rotation3::identity());
    }
    let k = skew(w);
    let k2 = k * k;
    let (s, c) = theta.sin_cos();
    let r = Matrix3::identity() + k * s + k2 * (1.0 - c);
    let g = Matrix3::identity() * theta + k * (1.0 - c) + k2 * (theta - s);
    Pose::from_parts(Translation3::from(g * screw.v), Rotation3::from_matrix_unchecked(r))
}

/// Matrix logarithm on SE(3): the unit screw 𝒮 and distance θ with e^{[𝒮]θ} = T.
///
/// # Math
/// Lynch & Park algorithm 3.3.3.2: if R = I, then ω = 0, v = p/‖p‖, θ = ‖p‖;
/// otherwise (ω, θ) from the rotation's axis-angle, θ ∈ (0, π], and
/// v = G⁻¹(θ) p with G⁻¹(θ) = I/θ − [ω]/2 + (1/θ − ½cot(θ/2)) [ω]²   (eq. 3.92).
/// Returns `None` for the identity (no unique screw).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::screw::{exp6, log6, Twist};
/// let s = Twist::new(Vector3::x(), Vector3::new(0.0, 0.2, 0.1));
/// let (s2, th) = log6(&exp6(&s, 1.3)).unwrap();
/// assert_relative_eq!(th, 1.3, epsilon = 1e-12);
/// assert_relative_eq!(s2.to_vector(), s.to_vector(), epsilon = 1e-12);
/// ```
pub fn log6(t: &Pose) -> Option<(Twist, f64)> {
    let aa = rotation_to_axis_angle(&t.rotation);
    let p = t.translation.vector;
    if aa.singular {
        let n = p.norm();
        if n < SINGULAR_EPS {
            return None;
        }
        return Some((Twist::prismatic(p / n), n));
    }
    let (w, th) = (aa.first.axis.into_inner(), aa.first.angle);
    let k = skew(&w);
    let g_inv = Matrix3::identity() / th - k * 0.5 + k * k * (1.0 / th - 0.5 / (th * 0.5).tan());
    Some((Twist::new(w, g_inv * p), th))
}

/// A line in Plücker coordinates [d, q]: unit direction d and moment q = a × d,
/// for any point a on the line (thesis eq. 1.76).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PluckerLine {
    /// Unit direction d.
    pub direction: Unit<Vector3<f64>>,
    /// Moment q = a × d (independent of which point a of the line is used).
    pub moment: Vector3<f64>,
}

impl PluckerLine {
    /// The line through `point` with direction `direction` (normalised here).
    ///
    /// # Math
    /// q = a × d   (thesis eq. 1.76)
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::screw::PluckerLine;
    /// let a = PluckerLine::through(Vector3::new(1.0, 0.0, 0.0), Vector3::z()).unwrap();
    /// let b = PluckerLine::through(Vector3::new(1.0, 0.0, 5.0), Vector3::z()).unwrap();
    /// assert_relative_eq!(a.moment, b.moment); // the moment does not depend on the point
    /// ```
    pub fn through(point: Vector3<f64>, direction: Vector3<f64>) -> Result<Self> {
        ensure_finite(point.as_slice(), "point")?;
        ensure_finite(direction.as_slice(), "direction")?;
        let n = direction.norm();
        if n < SINGULAR_EPS {
            return Err(KinematicsError::ZeroVector { what: "line direction" });
        }
        let d = Unit::new_unchecked(direction / n);
        Ok(Self { direction: d, moment: point.cross(&d) })
    }

    /// The point of the line closest to the origin (the foot point, a ⟂ d).
    ///
    /// # Math
    /// a = d × q   (for unit d and q = a × d with a·d = 0)
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::screw::PluckerLine;
    /// let l = PluckerLine::through(Vector3::new(1.0, 2.0, 7.0), Vector3::z()).unwrap();
    /// assert_relative_eq!(l.foot_point(), Vector3::new(1.0, 2.0, 0.0), epsilon = 1e-15);
    /// ```
    pub fn foot_point(&self) -> Vector3<f64> {
        self.direction.cross(&self.moment)
    }
}

/// What a rigid transform is, seen as a screw motion (Chasles' theorem).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScrewMotion {
    /// The identity: no motion, no axis.
    Identity,
    /// A pure translation by `distance` along `direction` (infinite pitch).
    Translation {
        /// Unit direction.
        direction: Unit<Vector3<f64>>,
        /// Distance in metres.
        distance: f64,
    },
    /// Rotation by `angle` about a fixed axis combined with a slide along it.
    Screw(ScrewParameters),
}

/// The screw parameters of a transform: axis, angle, pitch and foot point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScrewParameters {
    /// The axis as a line (direction d, moment q = a × d).
    pub axis: PluckerLine,
    /// Rotation angle φ ∈ (0, π] about d.
    pub angle: f64,
    /// Pitch h: translation along d per radian of rotation (m/rad).
    pub pitch: f64,
    /// The foot point a: the point of the axis nearest the origin (a·d = 0).
    pub foot_point: Vector3<f64>,
}

impl ScrewParameters {
    /// The thesis's pitch p: translation per full turn, p = 2π h (eq. 1.70/1.72).
    pub fn lead_per_turn(&self) -> f64 {
        self.pitch * std::f64::consts::TAU
    }
}

/// Recovers the screw parameters of a transform (the inversion of a screw).
///
/// # Math
/// Thesis section 1.3.2: d and φ from the rotation's axis-angle (eq. 1.55/1.56,
/// robust form); from t = h φ d + (I − R) a (eq. 1.78) and a·d = 0, projecting on
/// d gives d·t = h φ, so h = (d·t)/φ (eq. 1.82 with p = 2πh). The remaining part
/// t⊥ = t − (d·t) d satisfies (I − R) a = t⊥, which is solved for a ⟂ d:
/// a = ½ (t⊥ + cot(φ/2) · d × t⊥).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use zenarm_kinematics::screw::{exp6, screw_parameters, ScrewMotion, Twist};
/// // A screw about the vertical line through (1, 0, 0), pitch 0.1 m/rad, angle 0.5 rad.
/// let mut s = Twist::revolute(Vector3::z(), Vector3::new(1.0, 0.0, 0.0));
/// s.v += Vector3::z() * 0.1;
/// let ScrewMotion::Screw(p) = screw_parameters(&exp6(&s, 0.5)) else { panic!() };
/// assert_relative_eq!(p.angle, 0.5, epsilon = 1e-12);
/// assert_relative_eq!(p.pitch, 0.1, epsilon = 1e-12);
/// assert_relative_eq!(p.foot_point, Vector3::new(1.0, 0.0, 0.0), epsilon = 1e-12);
/// ```
pub fn screw_parameters(t: &Pose) -> ScrewMotion {
    let aa = rotation_to_axis_angle(&t.rotation);
    let tv = t.translation.vector;
    if aa.singular {
        let n = tv.norm();
        if n < SINGULAR_EPS {
            return ScrewMotion::Identity;
        }
        return ScrewMotion::Translation { direction: Unit::new_unchecked(tv / n), distance: n };
    }
    let (d, phi) = (aa.first.axis, aa.first.angle);
    let along = d.dot(&tv);
    let t_perp = tv - d.into_inner() * along;
    let a = (t_perp + d.cross(&t_perp) / (phi * 0.5).tan()) * 0.5;
    ScrewMotion::Screw(ScrewParameters {
        axis: PluckerLine { direction: d, moment: a.cross(&d) },
        angle: phi,
        pitch: along / phi,
        foot_point: a,
    })
}
