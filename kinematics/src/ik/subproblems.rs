//! Paden–Kahan subproblems: the geometric building blocks of the closed-form IK
//! (Murray, Li & Sastry, *A Mathematical Introduction to Robotic Manipulation*, 3.3.2).
//!
//! Each rotates points about an axis ω (unit) through a point r.

use nalgebra::Vector3;

/// The part of `v` perpendicular to unit `w`.
#[inline]
pub(crate) fn perp(v: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    v - w * w.dot(v)
}

/// Rodrigues rotation of vector `v` about unit axis `w` by `theta` (thesis eq. 1.51).
#[cfg(test)]
pub(crate) fn rotate(w: &Vector3<f64>, theta: f64, v: &Vector3<f64>) -> Vector3<f64> {
    rotate_sc(w, theta.sin_cos(), v)
}

/// Rodrigues rotation of vector `v` about unit axis `w` by the angle whose (sin, cos)
/// are given (thesis eq. 1.51).
#[inline]
pub(crate) fn rotate_sc(w: &Vector3<f64>, (s, c): (f64, f64), v: &Vector3<f64>) -> Vector3<f64> {
    v * c + w.cross(v) * s + w * (w.dot(v) * (1.0 - c))
}

/// Subproblem 1: the angle θ about `w` that turns vector `u` onto the direction of `v`
/// (both measured from a point of the axis).
///
/// # Math
/// θ = atan2(ω · (u′ × v′), u′ · v′) with u′, v′ the parts ⟂ ω (Murray et al. eq. 3.35).
/// Least-squares exact when ‖u′‖ ≠ ‖v′‖; returns `None` when u′ or v′ vanishes
/// (the angle is then arbitrary — the singular case).
#[cfg(test)]
pub(crate) fn sp1(w: &Vector3<f64>, u: &Vector3<f64>, v: &Vector3<f64>, eps: f64) -> Option<f64> {
    sp1_angle(w, u, v, eps).map(|a| a.theta)
}

/// An angle with its sine and cosine, as atan2 finds it: θ = atan2(y, x),
/// (sin θ, cos θ) = (y, x)/√(x² + y²) — no trigonometric call needed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Angle {
    pub(crate) theta: f64,
    pub(crate) sc: (f64, f64),
}

impl Angle {
    #[inline]
    pub(crate) fn atan2(y: f64, x: f64) -> Self {
        let n = (x * x + y * y).sqrt();
        if n > 0.0 { Self { theta: crate::atan::atan2(y, x), sc: (y / n, x / n) } } else { Self::ZERO }
    }

    pub(crate) const ZERO: Self = Self { theta: 0.0, sc: (0.0, 1.0) };
}

/// [`sp1`] returning the angle with its sine and cosine.
#[inline]
pub(crate) fn sp1_angle(w: &Vector3<f64>, u: &Vector3<f64>, v: &Vector3<f64>, eps: f64) -> Option<Angle> {
    let (up, vp) = (perp(u, w), perp(v, w));
    if up.norm_squared() < eps * eps || vp.norm_squared() < eps * eps {
        return None;
    }
    Some(Angle::atan2(w.dot(&up.cross(&vp)), up.dot(&vp)))
}

/// How far (in the cosine of subproblem 3) a shoulder branch of an arm may miss the
/// arm's reach and still count as a solution: round-off at the stretched or folded arm,
/// where the clamp is what makes the border reachable at all.
pub const SP3_CLAMP_EPS: f64 = 1e-10;

/// Result of subproblem 3: two angles, and by how much the distance had to be clamped
/// (0 when the distance is reachable).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sp3 {
    pub(crate) angles: [f64; 2],
    /// (sin, cos) of each angle, by the angle-sum formulas (no trigonometric call).
    pub(crate) sc: [(f64, f64); 2],
    pub(crate) clamped: f64,
}

/// (sin, cos) of θ₀ ∓ φ from those of θ₀ and φ.
#[inline]
fn minus_plus((s0, c0): (f64, f64), (sp, cp): (f64, f64)) -> [(f64, f64); 2] {
    [(s0 * cp - c0 * sp, c0 * cp + s0 * sp), (s0 * cp + c0 * sp, c0 * cp - s0 * sp)]
}

/// Subproblem 3: the angles θ about (ω, r) that bring point `p` to distance `delta`
/// from point `q`.
///
/// # Math
/// u = p − r, v = q − r, u′, v′ their parts ⟂ ω, δ′² = δ² − (ω·(p − q))²;
/// θ = θ₀ ± arccos((‖u′‖² + ‖v′‖² − δ′²) / (2‖u′‖‖v′‖)), θ₀ = atan2(ω·(u′ × v′), u′·v′)
/// (Murray et al. eq. 3.41, the law of cosines). When the argument leaves [−1, 1] the
/// distance is out of reach: it is clamped (the nearest reachable distance) and
/// `clamped` says by how much the cosine was moved.
pub(crate) fn sp3(w: &Vector3<f64>, r: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>, delta: f64) -> Option<Sp3> {
    let (u, v) = (p - r, q - r);
    let (up, vp) = (perp(&u, w), perp(&v, w));
    let (nu, nv) = (up.norm(), vp.norm());
    if nu < 1e-15 || nv < 1e-15 {
        return None;
    }
    let h = w.dot(&(p - q));
    let d2 = delta * delta - h * h;
    let a0 = Angle::atan2(w.dot(&up.cross(&vp)), up.dot(&vp));
    let c = (nu * nu + nv * nv - d2) / (2.0 * nu * nv);
    let cc = c.clamp(-1.0, 1.0);
    let phi = cc.acos();
    let sc = minus_plus(a0.sc, ((1.0 - cc * cc).max(0.0).sqrt(), cc));
    Some(Sp3 { angles: [a0.theta - phi, a0.theta + phi], sc, clamped: (c - cc).abs() })
}

/// Result of subproblem 2: up to two (θ1, θ2) pairs, and the clamping of γ².
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sp2 {
    pub(crate) pairs: [(Angle, Angle); 2],
    #[allow(dead_code)] // kept for the border diagnostics of the docs
    pub(crate) clamped: f64,
}

/// Subproblem 2 for perpendicular axes ω1 ⟂ ω2 meeting at `r`: the angles with
/// e^{[ξ₁]θ₁} e^{[ξ₂]θ₂} p = q.
///
/// # Math
/// The intermediate point c = e^{[ξ₂]θ₂}p = e^{−[ξ₁]θ₁}q has c − r = α ω₁ + β ω₂ + γ (ω₁ × ω₂)
/// with α = ω₁·v, β = ω₂·u, γ² = ‖u‖² − α² − β² (Murray et al. eq. 3.38–3.40 with
/// ω₁·ω₂ = 0), u = p − r, v = q − r. γ² < 0 means q is out of reach (on the RX60: inside
/// the inner cylinder); it is clamped to 0 and `clamped` is the (length) deficit.
/// Then θ₂ turns u onto c − r about ω₂ and θ₁ turns c − r onto v about ω₁ (subproblem 1).
pub(crate) fn sp2_perpendicular(
    w1: &Vector3<f64>,
    w2: &Vector3<f64>,
    r: &Vector3<f64>,
    p: &Vector3<f64>,
    q: &Vector3<f64>,
) -> Option<Sp2> {
    let (u, v) = (p - r, q - r);
    let alpha = w1.dot(&v);
    let beta = w2.dot(&u);
    let g2 = u.norm_squared() - alpha * alpha - beta * beta;
    let clamped = if g2 < 0.0 { (-g2).sqrt() } else { 0.0 };
    let gamma = g2.max(0.0).sqrt();
    let n = w1.cross(w2);
    let mut pairs = [(Angle::ZERO, Angle::ZERO); 2];
    for (k, g) in [gamma, -gamma].into_iter().enumerate() {
        let z = w1 * alpha + w2 * beta + n * g;
        // θ2: u → z about ω2; θ1: z → v about ω1. Degenerate (z on an axis) → 0 by convention.
        let t2 = sp1_angle(w2, &u, &z, 1e-15).unwrap_or(Angle::ZERO);
        let t1 = sp1_angle(w1, &z, &v, 1e-15).unwrap_or(Angle::ZERO);
        pairs[k] = (t1, t2);
    }
    Some(Sp2 { pairs, clamped })
}

/// Result of subproblem 4: two angles (equal at the border), whether the equation holds
/// for every θ (degenerate), and whether |D| > ρ had to be clamped, by how much.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sp4 {
    pub(crate) angles: [f64; 2],
    /// (sin, cos) of each angle, by the angle-sum formulas.
    pub(crate) sc: [(f64, f64); 2],
    pub(crate) degenerate: bool,
    pub(crate) clamped: bool,
    pub(crate) deficit: f64,
}

/// Subproblem 4: the angles θ with hᵀ Rot(k, θ) p = d (k unit).
///
/// # Math
/// Rodrigues (thesis eq. 1.51): hᵀRp = A cos θ + B sin θ + C with
/// A = hᵀp − (hᵀk)(kᵀp), B = hᵀ(k × p), C = (hᵀk)(kᵀp); so
/// θ = atan2(B, A) ± arccos((d − C)/ρ), ρ = √(A² + B²) (Elias & Wen, IK-Geo, SP4).
/// ρ = 0: every θ solves it (or none) — `degenerate`. |d − C| > ρ: no θ does; the
/// argument is clamped (the nearest θ) and `deficit` is |d − C| − ρ.
pub(crate) fn sp4(h: &Vector3<f64>, k: &Vector3<f64>, p: &Vector3<f64>, d: f64) -> Sp4 {
    let (hk, kp) = (h.dot(k), k.dot(p));
    let a = h.dot(p) - hk * kp;
    let b = h.dot(&k.cross(p));
    let dd = d - hk * kp;
    let rho = a.hypot(b);
    if rho < 1e-12 {
        return Sp4 { angles: [0.0, 0.0], sc: [(0.0, 1.0); 2], degenerate: true, clamped: false, deficit: 0.0 };
    }
    let phi = crate::atan::atan2(b, a);
    let excess = dd.abs() - rho;
    let clamped = excess > 1e-12 * rho.max(1.0);
    let ca = (dd / rho).clamp(-1.0, 1.0);
    let c = ca.acos();
    let sc = minus_plus((b / rho, a / rho), ((1.0 - ca * ca).max(0.0).sqrt(), ca));
    Sp4 { angles: [phi - c, phi + c], sc, degenerate: false, clamped, deficit: excess.max(0.0) }
}

/// Subproblem 4 for unit `h` and `p` near the extremes ±1 of hᵀRot(k, θ)p, where the
/// arccos of [`sp4`] loses half the digits: given also e = ‖y − (hᵀy)h‖ of the unit vector
/// y whose h-component is d (so 1 − d² = e², computed without cancellation).
///
/// # Math
/// With hᵀRot(k,θ)p = C + ρ cos(θ − φ) (as in [`sp4`]) the roots are θ = φ ± δ. Near the
/// top, ρ(1 − cos δ) = C + ρ − d = (1 − d) + (C + ρ − 1) and 1 − d = e²/(1 + d); near the
/// bottom, ρ(1 + cos δ) = d − C + ρ = (1 + d) − (1 + C − ρ) with 1 + d = e²/(1 − d). Then
/// δ = 2 arcsin √(gap / 2ρ) (top) or π − 2 arcsin √(gap / 2ρ) (bottom), precise to the last
/// digit as δ → 0: at the wrist singularity of a three-parallel-axes arm θ5 → 0, and
/// arccos(1 − θ²/2) would give θ only to √ε ≈ 1.5e-8 rad. Away from ±1 it is [`sp4`].
pub(crate) fn sp4_unit(h: &Vector3<f64>, k: &Vector3<f64>, p: &Vector3<f64>, d: f64, e: f64) -> Sp4 {
    let (hk, kp) = (h.dot(k), k.dot(p));
    let a = h.dot(p) - hk * kp;
    let b = h.dot(&k.cross(p));
    let cc = hk * kp;
    let rho = a.hypot(b);
    let (top, bottom) = (cc + rho, cc - rho);
    let near_top = d >= cc && (top - 1.0).abs() < 1e-9;
    let near_bottom = d < cc && (bottom + 1.0).abs() < 1e-9;
    if rho < 1e-12 || !(near_top || near_bottom) {
        return sp4(h, k, p, d);
    }
    let gap = if near_top { e * e / (1.0 + d) + (top - 1.0) } else { e * e / (1.0 - d) - (1.0 + bottom) };
    let clamped = -gap > 1e-12 * rho.max(1.0);
    let s = (gap.max(0.0) / (2.0 * rho)).sqrt().min(1.0);
    let half = s.asin();
    let (sd, cd) = (2.0 * s * (1.0 - s * s).max(0.0).sqrt(), 1.0 - 2.0 * s * s);
    let (delta, sc_delta) =
        if near_top { (2.0 * half, (sd, cd)) } else { (std::f64::consts::PI - 2.0 * half, (sd, -cd)) };
    let phi = crate::atan::atan2(b, a);
    let sc = minus_plus((b / rho, a / rho), sc_delta);
    Sp4 { angles: [phi - delta, phi + delta], sc, degenerate: false, clamped, deficit: (-gap).max(0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Near the extreme (θ → 0 of a perpendicular pair) the precise form recovers the
    /// angle to the last digit, where the arccos of `sp4` is off by up to √ε.
    #[test]
    fn sp4_unit_keeps_every_digit_near_the_extreme() {
        let (h, k, p) = (Vector3::z(), Vector3::x(), Vector3::z());
        for t in [0.0, 1e-15, 1e-12, 1e-9, 3e-8, 1e-6, 1e-3, 0.5, 3.0] {
            for sign in [1.0, -1.0] {
                let y = rotate(&k, sign * t, &p);
                let (d, e) = (h.dot(&y), (y - h * h.dot(&y)).norm());
                let s = sp4_unit(&h, &k, &p, d, e);
                let best =
                    s.angles.iter().map(|a| crate::rotation::wrap_angle(a - sign * t).abs()).fold(f64::MAX, f64::min);
                assert!(best <= 1e-15 + 1e-15 * t, "θ = {}: off by {best}", sign * t);
                for (a, sc) in s.angles.iter().zip(s.sc) {
                    assert!((sc.0 - a.sin()).abs() < 1e-15 && (sc.1 - a.cos()).abs() < 1e-15);
                }
            }
        }
        // The plain form loses digits there (what the precise one is for).
        let y = rotate(&k, 1e-9, &p);
        let plain = sp4(&h, &k, &p, h.dot(&y));
        assert!(plain.angles.iter().map(|a| (a.abs() - 1e-9).abs()).fold(f64::MAX, f64::min) > 1e-10);
        // Near the bottom (θ → π).
        let y = rotate(&k, std::f64::consts::PI - 1e-9, &p);
        let s = sp4_unit(&h, &k, &p, h.dot(&y), (y - h * h.dot(&y)).norm());
        let best = s
            .angles
            .iter()
            .map(|a| crate::rotation::wrap_angle(a - (std::f64::consts::PI - 1e-9)).abs())
            .fold(f64::MAX, f64::min);
        assert!(best < 1e-15, "{best}");
    }

    #[test]
    fn sp1_recovers_a_rotation() {
        let w = Vector3::new(1.0, 2.0, 2.0) / 3.0;
        let u = Vector3::new(0.3, -0.4, 1.0);
        for t in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let v = rotate(&w, t, &u);
            let got = sp1(&w, &u, &v, 1e-12).unwrap();
            assert!(crate::rotation::wrap_angle(got - t).abs() < 1e-12);
        }
        assert!(sp1(&w, &(w * 2.0), &u, 1e-12).is_none());
    }

    #[test]
    fn sp3_reaches_the_distance() {
        let (w, r) = (Vector3::z(), Vector3::new(1.0, 0.0, 0.0));
        let (p, q) = (Vector3::new(2.0, 0.0, 0.5), Vector3::new(-1.0, 0.5, 0.0));
        let s = sp3(&w, &r, &p, &q, 2.0).unwrap();
        assert_eq!(s.clamped, 0.0);
        for (t, sc) in s.angles.into_iter().zip(s.sc) {
            let pt = r + rotate(&w, t, &(p - r));
            assert!(((pt - q).norm() - 2.0).abs() < 1e-12);
            assert!((sc.0 - t.sin()).abs() < 1e-12 && (sc.1 - t.cos()).abs() < 1e-12);
        }
        assert!(sp3(&w, &r, &p, &q, 10.0).unwrap().clamped > 0.0);
    }

    #[test]
    fn sp4_finds_both_angles_and_says_when_none_exists() {
        let (h, k, p) = (Vector3::new(0.3, -0.2, 0.9), Vector3::new(0.0, 0.6, 0.8), Vector3::new(1.0, 0.5, -0.2));
        let t = 0.83;
        let d = h.dot(&rotate(&k, t, &p));
        let s = sp4(&h, &k, &p, d);
        assert!(!s.degenerate && !s.clamped);
        for (a, sc) in s.angles.iter().zip(s.sc) {
            assert!((h.dot(&rotate(&k, *a, &p)) - d).abs() < 1e-12);
            assert!((sc.0 - a.sin()).abs() < 1e-12 && (sc.1 - a.cos()).abs() < 1e-12);
        }
        assert!(s.angles.iter().any(|a| crate::rotation::wrap_angle(a - t).abs() < 1e-12));
        let far = sp4(&h, &k, &p, 10.0);
        assert!(far.clamped && far.deficit > 8.0);
        assert!(sp4(&k, &k, &p, 0.1).degenerate, "h on the axis: hᵀRp does not depend on θ");
    }

    #[test]
    fn sp2_solves_two_rotations() {
        let (w1, w2, r) = (Vector3::z(), Vector3::y(), Vector3::new(0.0, 0.0, 0.3));
        let p = Vector3::new(0.1, 0.05, 0.9);
        let (t1, t2) = (0.7, -0.4);
        let q = r + rotate(&w1, t1, &rotate(&w2, t2, &(p - r)));
        let s = sp2_perpendicular(&w1, &w2, &r, &p, &q).unwrap();
        assert_eq!(s.clamped, 0.0);
        for (a, b) in s.pairs {
            let (a, b) = (a.theta, b.theta);
            let got = r + rotate(&w1, a, &rotate(&w2, b, &(p - r)));
            assert!((got - q).norm() < 1e-12);
        }
    }
}
