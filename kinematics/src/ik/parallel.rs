//! Closed form for arms with three parallel axes — the UR family (UR3/5/10/16, the
//! e-series and their clones): axes 2, 3, 4 parallel, axis 1 ⟂ axis 2, axes 5 and 6
//! crossing in one point, no spherical wrist. Up to 8 solutions by subproblem
//! decomposition (the IK-Geo family "three parallel axes", Elias & Wen), each step one
//! Paden–Kahan subproblem on the model's own axes; section 10 of `docs/kinematics.md`.
//!
//! In the world frame at q = 0 let axis i be (ωᵢ, rᵢ), T₀ the flange and R₀ its rotation;
//! T(q) = e^{[𝒮₁]q₁} ⋯ e^{[𝒮₆]q₆} T₀. Rotations about axes parallel to ω₂ keep ω₂ and
//! the ω₂-component of every point, and Rot(ω₂,θ2)Rot(ω₃,θ3)Rot(ω₄,θ4) =
//! Rot(ω₂, θ2 + σ₃θ3 + σ₄θ4) (σᵢ = ω₂·ωᵢ = ±1). So:
//! 1. **θ1 — subproblem 4** on the point c where axes 5 and 6 cross (fixed by joints 5
//!    and 6, so at c_T = T T₀⁻¹ c in the target): ω₂(θ1)·(c_T − r₁) = ω₂·(c − r₁);
//! 2. **θ5 — subproblem 4** on directions: with R_r = Rot(ω₁,θ1)ᵀ R R₀ᵀ = R₂₃₄R₅R₆,
//!    ω₂ᵀ Rot(ω₅,θ5) ω₆ = ω₂ᵀ R_r ω₆;
//!    Near the wrist singularity (θ5 → 0: axis 6 parallel to axes 2–4) the arccos of
//!    subproblem 4 keeps θ5 only to √ε ≈ 1.5e-8 rad; it is taken from the half angle
//!    instead, with 1 − d = e²/(1 + d), e = ‖(R_r ω₆)⊥ω₂‖ ([`sp4_unit`]), to the last digit;
//! 3. **θ6 — subproblem 1**: Rot(ω₆,θ6) R_rᵀω₂ = Rot(ω₅,−θ5) ω₂. As θ5 → 0 both vectors
//!    approach axis 6 and θ6 is fixed by their parts ⟂ ω₆, of length e: an error ε/e. At
//!    θ5 = 0 it is free — four parallel axes, a one-parameter family of solutions — and
//!    near it almost free: moving θ6 by Δ (θ₂₃₄ following in step 4, θ2, θ3 in step 5) keeps
//!    the position exact and turns the flange by at most e·|Δ|. So when the θ6 of this step
//!    (or, at the singularity, the current θ6) leaves the point of step 5 out of the
//!    forearm's reach, θ6 is moved to the nearest one that brings it within reach, as far
//!    as e·|Δ| stays within a quarter of the orientation tolerance (`section 10` of
//!    docs/kinematics.md);
//! 4. **θ2 + σ₃θ3 + σ₄θ4 — subproblem 1** about ω₂: R₂₃₄ = R_r R₆ᵀ R₅ᵀ;
//! 5. **θ3 — subproblem 3, θ2 — subproblem 1**: a point r₄ of axis 4 is moved only by
//!    joints 2 and 3: e^{[𝒮₂]θ2}e^{[𝒮₃]θ3} r₄ = x with
//!    x = e^{−[𝒮₁]θ1} T T₀⁻¹ e^{−[𝒮₆]θ6} e^{−[𝒮₅]θ5} r₄ — a planar two-link arm;
//! 6. θ4 = σ₄(θ₂₃₄ − θ2 − σ₃θ3).

use nalgebra::{Matrix3, Vector3};

use super::subproblems::{Angle, Sp3, perp, rotate_sc, sp1_angle, sp3, sp4, sp4_unit};
use super::{
    Configuration, Elbow, IkOptions, IkResult, IkSolver, IkStatus, Shoulder, Wrist, checked_solutions,
    closed_form_result, validate,
};
use crate::error::{KinematicsError, Result};
use crate::model::RobotModel;
use crate::structure::{STRUCTURE_TOL, axes_at_zero};
use crate::transform::Pose;

/// Below this the vector that fixes θ6 lies on axis 6 (the wrist singularity).
const WRIST_EPS: f64 = 1e-12;

/// The closed form of a three-parallel-axes arm.
#[derive(Debug, Clone)]
pub(crate) struct ThreeParallel {
    model: RobotModel,
    w: [Vector3<f64>; 6],
    r: [Vector3<f64>; 6],
    /// Where axes 5 and 6 cross (world, q = 0), and the same point in the flange frame.
    c56: Vector3<f64>,
    c56_in_flange: Vector3<f64>,
    /// A point of axis 4 (the foot of its common perpendicular with axis 5).
    r4: Vector3<f64>,
    t0_inv: Pose,
    r0: Matrix3<f64>,
    sigma3: f64,
    sigma4: f64,
    upper_arm: Vector3<f64>,
    /// |L₂ ± L₃|: the reach of the planar two-link arm (axes 2, 3 to axis 4).
    reach: (f64, f64),
    /// The distances from the point r₂ of axis 2 that subproblem 3 of step 5 can reach
    /// (least, greatest): √(h² + (‖u′‖ ∓ ‖v′‖)²) with its own u′, v′ (⟂ ω₃) and axial
    /// offset h = ω₃·(r₄ − r₂).
    sp3_reach: (f64, f64),
    /// A unit vector ⟂ ω₂ (ω₁ × ω₂), turned by R₂₃₄ to find θ₂₃₄.
    n12: Vector3<f64>,
    /// [ωᵢ]× and its square, for Rodrigues' formula from (sin, cos).
    k: [Matrix3<f64>; 6],
    k2: [Matrix3<f64>; 6],
}

/// One raw solution: joints, their (sin, cos), the configuration, whether its branch reaches.
type RawSolution = ([f64; 6], [(f64, f64); 6], Configuration, bool);

/// Foot on line (p₂, d₂) of the common perpendicular with line (p₁, d₁), and the distance.
fn foot(p1: &Vector3<f64>, d1: &Vector3<f64>, p2: &Vector3<f64>, d2: &Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
    let b = d1.dot(d2);
    let den = 1.0 - b * b;
    if den < 1e-12 {
        return None; // parallel
    }
    let w = p1 - p2;
    let t2 = (d2.dot(&w) - b * d1.dot(&w)) / den;
    let t1 = (b * d2.dot(&w) - d1.dot(&w)) / den;
    let (x1, x2) = (p1 + d1 * t1, p2 + d2 * t2);
    Some((x2, (x1 - x2).norm()))
}

impl ThreeParallel {
    /// Builds the solver, or says which property of the family the arm lacks.
    pub(crate) fn new(model: RobotModel) -> Result<Self> {
        let fail = |m: &str| KinematicsError::Structure { message: m.to_string() };
        if model.dof() != 6 || model.joints().iter().any(|j| j.kind != crate::model::JointKind::Revolute) {
            return Err(fail("needs six revolute joints"));
        }
        let (w, r, t0) = axes_at_zero(&model);
        let par = |a: &Vector3<f64>, b: &Vector3<f64>| a.cross(b).norm() <= STRUCTURE_TOL;
        if !(par(&w[1], &w[2]) && par(&w[1], &w[3])) {
            return Err(fail("axes 2, 3 and 4 are not parallel"));
        }
        if w[0].dot(&w[1]).abs() > STRUCTURE_TOL {
            return Err(fail("axis 2 is not perpendicular to axis 1"));
        }
        if par(&w[3], &w[4]) || par(&w[4], &w[5]) {
            return Err(fail("axis 5 is parallel to axis 4 or 6"));
        }
        let (c56, miss) = foot(&r[4], &w[4], &r[5], &w[5]).ok_or_else(|| fail("axes 5 and 6 are parallel"))?;
        if miss > STRUCTURE_TOL {
            return Err(fail("axes 5 and 6 do not cross"));
        }
        let (r4, _) = foot(&r[4], &w[4], &r[3], &w[3]).ok_or_else(|| fail("axes 4 and 5 are parallel"))?;
        let l2 = perp(&(r[2] - r[1]), &w[1]);
        let l3 = perp(&(r4 - r[2]), &w[2]).norm();
        if l2.norm() < STRUCTURE_TOL || l3 < STRUCTURE_TOL {
            return Err(fail("axes 2, 3 and 4 must be apart (an upper arm and a forearm)"));
        }
        let k = w.map(|a| crate::rotation::skew(&a));
        Ok(Self {
            n12: w[0].cross(&w[1]).normalize(),
            k2: k.map(|m| m * m),
            k,
            c56_in_flange: t0.inverse_transform_point(&c56.into()).coords,
            t0_inv: t0.inverse(),
            r0: *t0.rotation.matrix(),
            sigma3: w[1].dot(&w[2]).signum(),
            sigma4: w[1].dot(&w[3]).signum(),
            reach: (l2.norm() + l3, (l2.norm() - l3).abs()),
            sp3_reach: {
                let nu = perp(&(r4 - r[2]), &w[2]).norm();
                let nv = perp(&(r[1] - r[2]), &w[2]).norm();
                let h = w[2].dot(&(r4 - r[1]));
                ((h * h + (nu - nv) * (nu - nv)).sqrt(), (h * h + (nu + nv) * (nu + nv)).sqrt())
            },
            upper_arm: l2,
            c56,
            r4,
            w,
            r,
            model,
        })
    }

    /// The configuration of joints `q`, by the signs that name the solutions in [`Self::raw`].
    fn configuration_of(&self, q: &[f64]) -> Option<Configuration> {
        let w = &self.w;
        let t = self.model.fk(q).ok()?;
        let v = t.transform_point(&self.c56_in_flange.into()).coords - self.r[0];
        let shoulder = if v.dot(&w[0].cross(&rotate_sc(&w[0], q[0].sin_cos(), &w[1]))) < 0.0 {
            Shoulder::Front
        } else {
            Shoulder::Back
        };
        let f = perp(&rotate_sc(&w[2], q[2].sin_cos(), &(self.r4 - self.r[2])), &w[2]);
        let elbow = if self.upper_arm.cross(&f).dot(&w[2]) > 0.0 { Elbow::Up } else { Elbow::Down };
        let wrist = if w[1].cross(&rotate_sc(&w[4], q[4].sin_cos(), &w[5])).dot(&w[4]) > 0.0 {
            Wrist::NoFlip
        } else {
            Wrist::Flip
        };
        Some(Configuration { shoulder, elbow, wrist })
    }

    /// Rot(ωᵢ, θ) from (sin θ, cos θ) (Rodrigues, thesis eq. 1.51).
    #[inline]
    fn rot(&self, i: usize, (s, c): (f64, f64)) -> Matrix3<f64> {
        Matrix3::identity() + self.k[i] * s + self.k2[i] * (1.0 - c)
    }

    /// Rotation of point `x` about axis i by the angle with (sin, cos) `sc`.
    #[inline]
    fn turn(&self, i: usize, sc: (f64, f64), x: &Vector3<f64>) -> Vector3<f64> {
        self.r[i] + rotate_sc(&self.w[i], sc, &(x - self.r[i]))
    }

    /// The raw solutions for the flange target; the flag says whether some branch reached
    /// the target (else all are the clamped nearest ones), the distance estimates how far
    /// the arm falls short when none does.
    ///
    /// `wrist_budget`: the flange's turn (rad) that moving θ6 near the wrist singularity may
    /// cost (step 3).
    fn raw(&self, flange: &Pose, current: &[f64], wrist_budget: f64, all: &mut [RawSolution; 8]) -> (usize, bool, f64) {
        let w = &self.w;
        // R R₀ᵀ and T T₀⁻¹, once per solve.
        let rt0 = flange.rotation.matrix() * self.r0.transpose();
        let tt0 = flange * self.t0_inv;
        let ct = flange.transform_point(&self.c56_in_flange.into()).coords;
        let v = ct - self.r[0];
        // 1. θ1: (Rot(ω₁,θ1)ω₂)·v = ω₂·(c − r₁), i.e. vᵀ Rot(ω₁, θ1) ω₂ = d.
        let d1 = w[1].dot(&(self.c56 - self.r[0]));
        let s1 = sp4(&v, &w[0], &w[1], d1);
        let t1s = if s1.degenerate {
            let sc = current[0].sin_cos();
            [(current[0], sc), (current[0] + std::f64::consts::PI, (-sc.0, -sc.1))]
        } else {
            [(s1.angles[0], s1.sc[0]), (s1.angles[1], s1.sc[1])]
        };
        let mut best_short = f64::INFINITY;
        let mut any = false;
        let mut n = 0;
        for (t1, sc1) in t1s {
            let shoulder =
                if v.dot(&w[0].cross(&rotate_sc(&w[0], sc1, &w[1]))) < 0.0 { Shoulder::Front } else { Shoulder::Back };
            // 2. θ5 from R_r = Rot(ω₁,θ1)ᵀ R R₀ᵀ.
            let rr = self.rot(0, sc1).transpose() * rt0;
            let y = rr * w[5];
            let d5 = w[1].dot(&y);
            let e5 = (y - w[1] * d5).norm();
            let u = rr.transpose() * w[1];
            let s5 = sp4_unit(&w[1], &w[4], &w[5], d5, e5);
            let t5s = if s5.degenerate {
                [(current[4], current[4].sin_cos()); 2]
            } else {
                [(s5.angles[0], s5.sc[0]), (s5.angles[1], s5.sc[1])]
            };
            for (k5, (t5, sc5)) in t5s.into_iter().enumerate() {
                if s5.degenerate && k5 == 1 {
                    continue;
                }
                let wrist = if w[1].cross(&rotate_sc(&w[4], sc5, &w[5])).dot(&w[4]) > 0.0 {
                    Wrist::NoFlip
                } else {
                    Wrist::Flip
                };
                // 3. θ6: Rot(ω₆,θ6) R_rᵀω₂ = Rot(ω₅,−θ5) ω₂.
                let target6 = rotate_sc(&w[4], (-sc5.0, sc5.1), &w[1]);
                let a6 = sp1_angle(&w[5], &u, &target6, WRIST_EPS)
                    .unwrap_or_else(|| Angle { theta: current[5], sc: current[5].sin_cos() });
                let mut b = self.branch(&tt0, &rr, sc1, sc5, a6);
                let within = |b: &Branch| b.s3.is_some_and(|s3| s3.clamped <= super::subproblems::SP3_CLAMP_EPS);
                if !within(&b) && !s1.clamped {
                    // Near the wrist singularity: the nearest θ6 that reaches, within the
                    // orientation budget e·|Δ| (step 3 above).
                    let limit =
                        if e5 > 0.0 { (wrist_budget / e5).min(std::f64::consts::PI) } else { std::f64::consts::PI };
                    // A turn of θ6 by at most `limit` moves the point of step 5 by at most
                    // `limit`·(its distance from axis 6), and its distance δ from r₂ by no
                    // more: a branch whose δ misses subproblem 3's reach by more cannot
                    // reach — no search (the usual unreachable branch, far from the
                    // singularity; the search is for the few within a few nm of reach).
                    let lever = (self.turn(4, (-sc5.0, sc5.1), &self.r4) - self.r[5]).norm();
                    let delta = (b.x4 - self.r[1]).norm();
                    let short = (delta - self.sp3_reach.1).max(self.sp3_reach.0 - delta).max(0.0);
                    let hopeless = short > limit * lever + 1e-12;
                    if let Some(t6) =
                        (!hopeless).then(|| self.reaching_theta6(&tt0, &rr, sc1, sc5, a6.theta, limit)).flatten()
                    {
                        b = self.branch(&tt0, &rr, sc1, sc5, Angle { theta: t6, sc: t6.sin_cos() });
                    }
                }
                let Branch { sum, x4, s3, a6 } = b;
                let Some(s3) = s3 else { continue };
                let reaches = s3.clamped <= super::subproblems::SP3_CLAMP_EPS && !s1.clamped;
                if !reaches {
                    let planar = perp(&(x4 - self.r[1]), &w[1]).norm();
                    let short = (planar - self.reach.0).max(self.reach.1 - planar).max(0.0) + s1.deficit;
                    best_short = best_short.min(short);
                }
                any |= reaches;
                for (t3, sc3) in s3.angles.into_iter().zip(s3.sc) {
                    let rd = rotate_sc(&w[2], sc3, &(self.r4 - self.r[2]));
                    let f = perp(&rd, &w[2]);
                    let elbow = if self.upper_arm.cross(&f).dot(&w[2]) > 0.0 { Elbow::Up } else { Elbow::Down };
                    let p1 = self.r[2] + rd - self.r[1];
                    let a2 = sp1_angle(&w[1], &p1, &(x4 - self.r[1]), 1e-15)
                        .unwrap_or_else(|| Angle { theta: current[1], sc: current[1].sin_cos() });
                    let t4 = self.sigma4 * (sum.theta - a2.theta - self.sigma3 * t3);
                    // (sin, cos) of θ4 = σ₄(θ₂₃₄ − θ2 − σ₃θ3) by the angle-difference formulas.
                    let diff = |(sa, ca): (f64, f64), (sb, cb): (f64, f64)| (sa * cb - ca * sb, ca * cb + sa * sb);
                    let x = diff(diff(sum.sc, a2.sc), (self.sigma3 * sc3.0, sc3.1));
                    let sc4 = (self.sigma4 * x.0, x.1);
                    if n < all.len() {
                        all[n] = (
                            [t1, a2.theta, t3, t4, t5, a6.theta],
                            [sc1, a2.sc, sc3, sc4, sc5, a6.sc],
                            Configuration { shoulder, elbow, wrist },
                            reaches,
                        );
                        n += 1;
                    }
                }
            }
        }
        (n, any, if any { 0.0 } else { best_short })
    }
}

/// Steps 4 and 5 of one branch for a given θ6: θ₂₃₄, the point of axis 4 that joints 2
/// and 3 must reach, and subproblem 3 for θ3 (none when its geometry degenerates).
struct Branch {
    sum: Angle,
    x4: Vector3<f64>,
    s3: Option<Sp3>,
    a6: Angle,
}

impl ThreeParallel {
    fn branch(&self, tt0: &Pose, rr: &Matrix3<f64>, sc1: (f64, f64), sc5: (f64, f64), a6: Angle) -> Branch {
        let w = &self.w;
        // 4. θ2 + σ₃θ3 + σ₄θ4 about ω₂: R₂₃₄ = R_r R₆ᵀ R₅ᵀ, applied to u₂ only — two
        //    vector rotations and one product instead of two matrix products.
        let u2 = self.n12;
        let r5u = rotate_sc(&w[4], (-sc5.0, sc5.1), &u2);
        let r234u = rr * rotate_sc(&w[5], (-a6.sc.0, a6.sc.1), &r5u);
        let sum = sp1_angle(&w[1], &u2, &r234u, 1e-15).unwrap_or(Angle::ZERO);
        // 5. The point of axis 4 moved by joints 2 and 3 only.
        let x1 = self.turn(4, (-sc5.0, sc5.1), &self.r4);
        let x2 = self.turn(5, (-a6.sc.0, a6.sc.1), &x1);
        let x3 = tt0.transform_point(&x2.into()).coords;
        let x4 = self.turn(0, (-sc1.0, sc1.1), &x3);
        let delta = (x4 - self.r[1]).norm();
        let s3 = sp3(&w[2], &self.r[2], &self.r4, &self.r[1], delta);
        Branch { sum, x4, s3, a6 }
    }

    /// The θ6 nearest `from` (within ±`limit`) for which the point of step 5 is within the
    /// forearm's reach: a scan outward in steps of 1°, then bisection to 1e-13 rad of the
    /// border, and half a step inside it where that still reaches. `None` if no θ6 does.
    fn reaching_theta6(
        &self,
        tt0: &Pose,
        rr: &Matrix3<f64>,
        sc1: (f64, f64),
        sc5: (f64, f64),
        from: f64,
        limit: f64,
    ) -> Option<f64> {
        let reaches = |t: f64| {
            self.branch(tt0, rr, sc1, sc5, Angle { theta: t, sc: t.sin_cos() })
                .s3
                .is_some_and(|s| s.clamped <= super::subproblems::SP3_CLAMP_EPS)
        };
        let step = 1f64.to_radians();
        let n = (limit / step).ceil() as usize;
        for k in 1..=n {
            let off = (k as f64 * step).min(limit);
            let prev = ((k - 1) as f64 * step).min(limit);
            for sign in [1.0, -1.0] {
                let t = from + sign * off;
                if !reaches(t) {
                    continue;
                }
                // Bisect between the last angle out of reach and this one.
                let (mut out, mut inside) = (from + sign * prev, t);
                for _ in 0..60 {
                    let mid = 0.5 * (out + inside);
                    if reaches(mid) {
                        inside = mid;
                    } else {
                        out = mid;
                    }
                    if (inside - out).abs() < 1e-13 {
                        break;
                    }
                }
                let deeper = inside + sign * (0.5 * step).min(limit - (inside - from).abs()).max(0.0);
                return Some(if reaches(deeper) { deeper } else { inside });
            }
        }
        None
    }
}

impl IkSolver for ThreeParallel {
    fn name(&self) -> &'static str {
        "analytic"
    }

    fn fixed_cost(&self) -> bool {
        true
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn solve(&self, target: &Pose, current: &[f64], o: &IkOptions) -> IkResult {
        let flange = match validate(&self.model, target, current, o) {
            Ok(f) => f,
            Err(e) => return IkResult::invalid(self.name(), e),
        };
        let blank = Configuration { shoulder: Shoulder::Front, elbow: Elbow::Up, wrist: Wrist::NoFlip };
        let mut raw = [([0.0; 6], [(0.0, 1.0); 6], blank, false); 8];
        let (n, reaches, short) = self.raw(&flange, current, 0.25 * o.orientation_tolerance, &mut raw);
        if !reaches && !o.nearest_reachable {
            return IkResult {
                solver: self.name(),
                solutions: vec![],
                chosen: None,
                // At least this far; a target too far for the arithmetic is infinitely far,
                // as the spherical-wrist closed form says it.
                status: IkStatus::Unreachable { distance: if short.is_nan() { f64::INFINITY } else { short } },
                iterations: 0,
            };
        }
        // Where some branch reaches, the clamped ones are not solutions; the solutions of
        // one θ1 (they come in a row) share link 1 of the check.
        let kept = raw[..n].iter().filter(|r| r.3 || !reaches).map(|&(q, sc, c, _)| (q, sc, c));
        let solutions = checked_solutions(&self.model, &flange, current, 1, false, kept);
        // The generic configuration measure needs a spherical wrist: on this family the
        // current joints are named by the same three signs as the solutions.
        let current_config = if o.keep_configuration { self.configuration_of(current) } else { None };
        closed_form_result(self.name(), solutions, !reaches, current, current_config, o)
    }
}
