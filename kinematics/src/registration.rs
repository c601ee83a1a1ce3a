//! Registration: where a tool's tip is on the flange, where the robot stands in a cell,
//! where a work object lies — from measured points, in closed form (the thesis's chapter 10
//! names calibration and registration as its future work).
//!
//! # The tool centre point by pivoting (`pivot`)
//! The tool tip is held at one fixed point **p** (a cone, a divot) in N ≥ 4 flange poses
//! (Rᵢ, **o**ᵢ) of different orientations. With **t** the tip in the flange frame,
//!
//! > Rᵢ **t** + **o**ᵢ = **p**  for every i,  i.e.  [Rᵢ  −I] [**t**; **p**] = −**o**ᵢ,
//!
//! 3N equations in six unknowns, solved in the least-squares sense by the SVD of the stacked
//! 3N × 6 matrix A. Its smallest singular value says how well the poses fix the solution:
//! rotations about one axis only leave the tip's component along that axis free (σ₆ → 0),
//! which is refused rather than "solved" ([`MIN_PIVOT_SPREAD`]). The residual of pose i is
//! ‖Rᵢ **t** + **o**ᵢ − **p**‖.
//!
//! # A frame from matched points (`rigid_fit`)
//! Points **a**ⱼ measured in one frame and the same points **b**ⱼ in another (N ≥ 3, not on
//! one line): the rotation R and translation **t** minimising Σ ‖R **a**ⱼ + **t** − **b**ⱼ‖²
//! are, with the centroids **ā**, **b̄** and H = Σ (**a**ⱼ − **ā**)(**b**ⱼ − **b̄**)ᵀ = U Σ Vᵀ,
//!
//! > R = V diag(1, 1, det(V Uᵀ)) Uᵀ,  **t** = **b̄** − R **ā**
//!
//! (Kabsch 1976; Arun, Huang & Blostein 1987 — the diagonal keeps R a rotation when the
//! points are noisy or planar). Its tests compare it with Horn's quaternion method (1987),
//! a second algorithm for the same optimum.
//!
//! # A user frame from three taught points (`frame_from_points`)
//! An origin **o**, a point **x** on the frame's x axis and a point **q** in its xy plane
//! (y > 0): x̂ = (**x** − **o**)/‖·‖, ẑ = x̂ × (**q** − **o**)/‖·‖, ŷ = ẑ × x̂ — the
//! convention of industrial controllers' work-object frames.

use nalgebra::{Matrix3, Matrix4, Rotation3, Translation3, Vector3};

use crate::error::{KinematicsError, Result};
use crate::transform::Pose;

/// Most measurements a registration takes (poses or points): the stacked matrix of a
/// pivot is 3N × 6; 10 000 bound its work (an SVD of 30 000 × 6) and its memory (1.4 MB).
pub const MAX_REGISTRATION_MEASUREMENTS: usize = 10_000;

/// The smallest singular value of the pivot's stacked matrix, relative to √N, below which
/// the poses do not fix the tip: the orientations must spread about two axes at least. For
/// rotations of ±θ about two axes it is about θ (rad) — 0.05 is about 3°.
pub const MIN_PIVOT_SPREAD: f64 = 0.05;

/// The smallest spread of matched points (the second singular value of their centred
/// cloud, m) below which they lie on one line and leave a rotation about it free.
pub const MIN_POINT_SPREAD_M: f64 = 1e-4;

/// A tool tip registered by pivoting.
#[derive(Debug, Clone, PartialEq)]
pub struct Pivot {
    /// The tip in the flange frame (m): the tool's translation.
    pub tool_m: Vector3<f64>,
    /// The fixed point in the frame the flange poses were given in (m).
    pub point_m: Vector3<f64>,
    /// Each pose's residual ‖Rᵢ t + oᵢ − p‖ (m), in the order given.
    pub residuals_m: Vec<f64>,
    /// Root mean square of the residuals (m).
    pub rms_m: f64,
    /// The largest residual (m).
    pub max_m: f64,
    /// The smallest singular value of the stacked matrix over √N (see [`MIN_PIVOT_SPREAD`]).
    pub spread: f64,
    /// The standard deviation of each coordinate of `tool_m` (m), from the residuals:
    /// σ̂² = Σ rᵢ² / (3N − 6), cov = σ̂² V Σ⁻² Vᵀ of the stacked matrix's SVD.
    pub tool_sd_m: Vector3<f64>,
    /// The same for `point_m` (m).
    pub point_sd_m: Vector3<f64>,
}

/// A rigid transform fitted to matched points.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFit {
    /// The transform that takes the first set onto the second: b ≈ T a.
    pub transform: Pose,
    /// Each point's residual ‖T aⱼ − bⱼ‖ (m).
    pub residuals_m: Vec<f64>,
    /// Root mean square of the residuals (m).
    pub rms_m: f64,
    /// The largest residual (m).
    pub max_m: f64,
}

fn refuse(message: impl Into<String>) -> KinematicsError {
    KinematicsError::Registration { message: message.into() }
}

fn count(what: &str, n: usize, min: usize) -> Result<()> {
    if n < min {
        return Err(refuse(format!("{what}: {n} given, at least {min} needed")));
    }
    if n > MAX_REGISTRATION_MEASUREMENTS {
        return Err(refuse(format!(
            "{what}: {n} given, at most {MAX_REGISTRATION_MEASUREMENTS} (MAX_REGISTRATION_MEASUREMENTS)"
        )));
    }
    Ok(())
}

fn finite_pose(p: &Pose) -> bool {
    p.translation.vector.iter().chain(p.rotation.matrix().iter()).all(|v| v.is_finite())
}

fn stats(residuals: &[f64]) -> (f64, f64) {
    let n = residuals.len().max(1) as f64;
    let rms = (residuals.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    (rms, residuals.iter().copied().fold(0.0, f64::max))
}

/// The tool tip and the fixed point from flange poses that hold the tip at one point
/// (module docs, "The tool centre point by pivoting").
///
/// # Example
/// ```
/// use nalgebra::{Translation3, UnitQuaternion, Vector3};
/// use zenarm_kinematics::registration::pivot;
/// use zenarm_kinematics::Pose;
/// let (tip, point) = (Vector3::new(0.0, 0.01, 0.12), Vector3::new(0.4, 0.1, 0.2));
/// let poses: Vec<Pose> = [(0.3, 0.0), (-0.3, 0.0), (0.0, 0.3), (0.0, -0.3), (0.2, 0.2)]
///     .iter()
///     .map(|&(a, b)| {
///         let r = UnitQuaternion::from_euler_angles(a, b, 0.0).to_rotation_matrix();
///         Pose::from_parts(Translation3::from(point - r * tip), r)
///     })
///     .collect();
/// let p = pivot(&poses).unwrap();
/// assert!((p.tool_m - tip).norm() < 1e-12 && (p.point_m - point).norm() < 1e-12);
/// ```
pub fn pivot(flange: &[Pose]) -> Result<Pivot> {
    count("pivot poses", flange.len(), 4)?;
    if let Some(i) = flange.iter().position(|p| !finite_pose(p)) {
        return Err(refuse(format!("pivot pose {} is not finite", i + 1)));
    }
    let n = flange.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(3 * n, 6);
    let mut b = nalgebra::DVector::<f64>::zeros(3 * n);
    for (i, p) in flange.iter().enumerate() {
        let r = p.rotation.matrix();
        for row in 0..3 {
            for col in 0..3 {
                a[(3 * i + row, col)] = r[(row, col)];
            }
            a[(3 * i + row, 3 + row)] = -1.0;
            b[3 * i + row] = -p.translation.vector[row];
        }
    }
    let svd = a.svd(true, true);
    let spread = svd.singular_values.min() / (n as f64).sqrt();
    if spread.is_nan() || spread < MIN_PIVOT_SPREAD {
        return Err(refuse(format!(
            "the {n} pivot poses do not fix the tip (spread {spread:.4} < {MIN_PIVOT_SPREAD}, MIN_PIVOT_SPREAD): \
             tilt the tool about two different axes by at least a few degrees each"
        )));
    }
    let x = svd.solve(&b, 0.0).map_err(|e| refuse(format!("pivot: {e}")))?;
    let tool_m = Vector3::new(x[0], x[1], x[2]);
    let point_m = Vector3::new(x[3], x[4], x[5]);
    let residuals_m: Vec<f64> =
        flange.iter().map(|p| (p.rotation * tool_m + p.translation.vector - point_m).norm()).collect();
    let (rms_m, max_m) = stats(&residuals_m);
    // Uncertainty: the residuals' variance per equation, through (AᵀA)⁻¹ = V Σ⁻² Vᵀ.
    let var = residuals_m.iter().map(|r| r * r).sum::<f64>() / (3 * n - 6).max(1) as f64;
    let sd = |k: usize| match &svd.v_t {
        Some(v_t) => (var * (0..6).map(|j| (v_t[(j, k)] / svd.singular_values[j]).powi(2)).sum::<f64>()).sqrt(),
        None => f64::INFINITY,
    };
    let tool_sd_m = Vector3::new(sd(0), sd(1), sd(2));
    let point_sd_m = Vector3::new(sd(3), sd(4), sd(5));
    Ok(Pivot { tool_m, point_m, residuals_m, rms_m, max_m, spread, tool_sd_m, point_sd_m })
}

fn check_points(what: &str, a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Result<()> {
    if a.len() != b.len() {
        return Err(refuse(format!("{what}: {} points in the first set, {} in the second", a.len(), b.len())));
    }
    count(what, a.len(), 3)?;
    for (set, pts) in [("first", a), ("second", b)] {
        if let Some(i) = pts.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(refuse(format!("{what}: point {} of the {set} set is not finite", i + 1)));
        }
    }
    Ok(())
}

fn centroid(p: &[Vector3<f64>]) -> Vector3<f64> {
    p.iter().sum::<Vector3<f64>>() / p.len() as f64
}

fn fit_of(a: &[Vector3<f64>], b: &[Vector3<f64>], r: Rotation3<f64>) -> RigidFit {
    let t = centroid(b) - r * centroid(a);
    let transform = Pose::from_parts(Translation3::from(t), r);
    let residuals_m: Vec<f64> =
        a.iter().zip(b).map(|(p, q)| (transform * nalgebra::Point3::from(*p) - q).coords.norm()).collect();
    let (rms_m, max_m) = stats(&residuals_m);
    RigidFit { transform, residuals_m, rms_m, max_m }
}

/// The rigid transform T with b ≈ T a, by Kabsch's SVD (module docs, "A frame from matched
/// points"): e.g. the robot's base in a cell frame from points the robot touched (its
/// base coordinates) and a tracker measured (the cell's).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use zenarm_kinematics::registration::rigid_fit;
/// let a = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0)];
/// let b: Vec<_> = a.iter().map(|p| Vector3::new(-p.y, p.x, p.z) + Vector3::new(2.0, 0.0, 0.5)).collect();
/// let f = rigid_fit(&a, &b).unwrap();
/// assert!(f.max_m < 1e-12);
/// ```
pub fn rigid_fit(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Result<RigidFit> {
    check_points("matched points", a, b)?;
    let (ca, cb) = (centroid(a), centroid(b));
    let mut h = Matrix3::zeros();
    let mut cloud = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (p - ca) * (q - cb).transpose();
        cloud += (p - ca) * (p - ca).transpose();
    }
    // The cloud's second principal spread: zero when the points lie on one line.
    let mut spread: Vec<f64> = cloud.symmetric_eigenvalues().iter().map(|v| v.max(0.0).sqrt()).collect();
    spread.sort_by(f64::total_cmp);
    let second = spread[1] / (a.len() as f64).sqrt();
    if second.is_nan() || second < MIN_POINT_SPREAD_M {
        return Err(refuse(format!(
            "the {} points lie on one line (spread {:.2e} m < {MIN_POINT_SPREAD_M} m, MIN_POINT_SPREAD_M): \
             add a point off that line",
            a.len(),
            second
        )));
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(refuse("matched points: the SVD did not converge"));
    };
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    Ok(fit_of(a, b, Rotation3::from_matrix_unchecked(r)))
}

/// The same optimum by Horn's quaternion method: the unit quaternion maximising
/// Σ (R aⱼ)·bⱼ is the eigenvector of the largest eigenvalue of Horn's symmetric 4 × 4 N.
/// A second algorithm for [`rigid_fit`]'s tests.
pub fn rigid_fit_horn(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Result<RigidFit> {
    check_points("matched points", a, b)?;
    let (ca, cb) = (centroid(a), centroid(b));
    let mut s = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        s += (p - ca) * (q - cb).transpose();
    }
    let (sxx, sxy, sxz) = (s[(0, 0)], s[(0, 1)], s[(0, 2)]);
    let (syx, syy, syz) = (s[(1, 0)], s[(1, 1)], s[(1, 2)]);
    let (szx, szy, szz) = (s[(2, 0)], s[(2, 1)], s[(2, 2)]);
    #[rustfmt::skip]
    let n = Matrix4::new(
        sxx + syy + szz, syz - szy,        szx - sxz,        sxy - syx,
        syz - szy,       sxx - syy - szz,  sxy + syx,        szx + sxz,
        szx - sxz,       sxy + syx,        -sxx + syy - szz, syz + szy,
        sxy - syx,       szx + sxz,        syz + szy,        -sxx - syy + szz,
    );
    let e = n.symmetric_eigen();
    let k = e.eigenvalues.imax();
    let q = e.eigenvectors.column(k);
    let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    Ok(fit_of(a, b, uq.to_rotation_matrix()))
}

/// A work-object (user) frame from three taught points: its origin, a point on its x axis,
/// a point in its xy plane on the side of +y (module docs). Refused when the points are
/// closer than 1 mm or on one line.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use zenarm_kinematics::registration::frame_from_points;
/// let f = frame_from_points(Vector3::new(0.5, 0.0, 0.1), Vector3::new(0.6, 0.0, 0.1), Vector3::new(0.5, 0.2, 0.1)).unwrap();
/// assert!((f.translation.vector - Vector3::new(0.5, 0.0, 0.1)).norm() < 1e-15);
/// assert!((f.rotation.matrix() - nalgebra::Matrix3::identity()).norm() < 1e-15);
/// ```
pub fn frame_from_points(origin: Vector3<f64>, on_x: Vector3<f64>, in_xy: Vector3<f64>) -> Result<Pose> {
    if !origin.iter().chain(on_x.iter()).chain(in_xy.iter()).all(|v| v.is_finite()) {
        return Err(refuse("frame points: not finite"));
    }
    let ex = on_x - origin;
    let exy = in_xy - origin;
    if ex.norm() < 1e-3 || exy.norm() < 1e-3 {
        return Err(refuse("frame points: the x-axis point and the plane point must be at least 1 mm from the origin"));
    }
    let x = ex.normalize();
    let z = x.cross(&exy);
    // sin of the angle between the two directions: below 1e-3 (0.06°) they are one line.
    if z.norm() / exy.norm() < 1e-3 {
        return Err(refuse("frame points: the plane point lies on the x axis; teach one off it"));
    }
    let z = z.normalize();
    let y = z.cross(&x);
    let r = Matrix3::from_columns(&[x, y, z]);
    Ok(Pose::from_parts(Translation3::from(origin), Rotation3::from_matrix_unchecked(r)))
}
