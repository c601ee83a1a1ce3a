//! The closed-form solver for articulated arms with a spherical wrist — the RX60 class
//! (thesis ch. 4 and 8) and the OPW arms, whose axis 2 passes axis 1 at a shoulder
//! radius a1 (KUKA, ABB, Stäubli TX2); `docs/kinematics.md` derives every step.
//!
//! # Method: kinematic decoupling with Paden–Kahan subproblems
//! In the world frame at q = 0 let axis i be (ωᵢ, rᵢ), s the shoulder (where axes 1
//! and 2 cross), p₀ the wrist centre and T₀ the flange. Every serial chain satisfies
//! T(q) = e^{[𝒮₁]q₁} ⋯ e^{[𝒮₆]q₆} T₀ (Brockett's product of exponentials), and the
//! wrist axes all pass through the wrist centre, so:
//! 1. **wrist centre** w = T · w_F from the target (w_F: wrist centre in the flange frame);
//! 2. **θ3** — rotations about axes 1 and 2 keep distances from s, so
//!    ‖e^{[𝒮₃]θ₃}p₀ − s‖ = ‖w − s‖: subproblem 3 (law of cosines), elbow up/down;
//! 3. **θ1, θ2** — e^{[𝒮₁]θ₁}e^{[𝒮₂]θ₂} p₁ = w with p₁ = e^{[𝒮₃]θ₃}p₀: subproblem 2
//!    (two perpendicular axes through s), shoulder front/back; γ² < 0 is the inner
//!    cylinder of thesis fig. 8.1;
//! 4. **wrist** — R_w = (R₁R₂R₃)ᵀ R R₀ᵀ = Rot(ω₄,θ₄)Rot(ω₅,θ₅)Rot(ω₆,θ₆) (thesis eq. 4.43
//!    with the wrist derived from FK, not from the printed eq. 4.46, errata):
//!    |θ5| is the angle between ω₄ and R_w ω₆ (atan2 form, accurate near 0), ±: wrist flip;
//!    θ4 turns Rot(ω₅,θ₅)ω₆ onto R_w ω₆ about ω₄; θ6 turns ω₅ onto (R₄R₅)ᵀR_w ω₅ about ω₆;
//! 5. **wrist singularity** (θ5 = 0): only θ4 + θ6 is defined; it is split so both move
//!    equally from the current joints (the thesis's idea, listing 8.5, indices fixed).
//!
//! DH, modified DH, POE and URDF descriptions all work: nothing depends on frame
//! conventions, joint offsets or axis signs.

use nalgebra::{Matrix3, Vector3};

use super::parallel::ThreeParallel;
use super::subproblems::{Angle, perp, rotate_sc, sp1_angle, sp2_perpendicular, sp3};
use super::{
    Configuration, Elbow, IkOptions, IkResult, IkSolver, IkStatus, Shoulder, Wrist, checked_solutions,
    closed_form_result, validate,
};
use crate::error::{KinematicsError, Result};
use crate::model::RobotModel;
use crate::rotation::{skew, wrap_angle};
use crate::structure::{ArmStructure, STRUCTURE_TOL, axes_at_zero};
use crate::transform::Pose;
use crate::workspace::{Region, Workspace};

/// Below this |sin θ5| the wrist is treated as exactly singular (the split of θ4 + θ6
/// then changes the orientation by at most this angle).
pub const WRIST_SINGULAR_EPS: f64 = 1e-12;

pub use super::subproblems::SP3_CLAMP_EPS;

/// The closed form of an arm with a spherical wrist (RX60 class, OPW arms).
#[derive(Debug, Clone)]
pub(crate) struct SphericalWrist {
    model: RobotModel,
    w: [Vector3<f64>; 6],
    r: [Vector3<f64>; 6],
    shoulder: Vector3<f64>,
    p0: Vector3<f64>,
    r0: Matrix3<f64>,
    wrist_in_flange: Vector3<f64>,
    upper_arm: Vector3<f64>,
    workspace: Workspace,
    k: [Matrix3<f64>; 6],
    k2: [Matrix3<f64>; 6],
    basis: Matrix3<f64>,
    k2b: Matrix3<f64>,
    k22b: Matrix3<f64>,
    s23: f64,
    s6: f64,
    /// Axis 2 passes axis 1 at a distance (an OPW shoulder radius a1): θ1 by subproblem 4.
    offset_path: bool,
    axis1_point: Vector3<f64>,
    n12: Vector3<f64>,
    d_w2: f64,
    /// The flip's FK check is its twin's to the bit (`wrist_flip_is_exact`).
    flips: bool,
}

impl SphericalWrist {
    /// Builds the solver, or says why the arm is not of the class.
    pub(crate) fn new(model: RobotModel) -> Result<Self> {
        let arm = ArmStructure::detect(&model)?;
        let (w, r, t0) = axes_at_zero(&model);
        let fail = |m: &str| KinematicsError::Structure { message: m.to_string() };
        if (w[3].dot(&w[5]).abs() - 1.0).abs() > STRUCTURE_TOL {
            return Err(fail("axes 4 and 6 must be parallel at q = 0 (a straight wrist)"));
        }
        if w[4].dot(&w[3]).abs() > STRUCTURE_TOL || w[4].dot(&w[5]).abs() > STRUCTURE_TOL {
            return Err(fail("axis 5 must be perpendicular to axes 4 and 6"));
        }
        let p0 = arm.wrist_centre(&t0);
        let k = w.map(|a| skew(&a));
        let basis = Matrix3::from_columns(&[w[4].cross(&w[3]), w[4], w[3]]);
        Ok(Self {
            flips: crate::model::chain::wrist_flip_is_exact(&model.compiled),
            k2b: k[1] * basis,
            k22b: k[1] * k[1] * basis,
            basis,
            s23: w[1].dot(&w[2]).signum(),
            s6: w[3].dot(&w[5]).signum(),
            k2: k.map(|m| m * m),
            k,
            upper_arm: perp(&(r[2] - arm.shoulder), &w[1]),
            workspace: Workspace::of(&model)?,
            offset_path: arm.shoulder_radius > 0.0,
            axis1_point: arm.axis1_point,
            n12: w[0].cross(&w[1]),
            d_w2: w[1].dot(&(p0 - arm.axis1_point)),
            shoulder: arm.shoulder,
            wrist_in_flange: arm.wrist_in_flange,
            r0: *t0.rotation.matrix(),
            p0,
            w,
            r,
            model,
        })
    }

    /// Rot(ωᵢ, θ) from (sin θ, cos θ), Rodrigues' formula (thesis eq. 1.51) with [ωᵢ]× precomputed.
    #[inline]
    fn rot(&self, i: usize, (s, c): (f64, f64)) -> Matrix3<f64> {
        Matrix3::identity() + self.k[i] * s + self.k2[i] * (1.0 - c)
    }

    /// Rot(ω₂, θ)·B for the wrist basis B, from (sin θ, cos θ).
    #[inline]
    fn rot2_basis(&self, (s, c): (f64, f64)) -> Matrix3<f64> {
        self.basis + self.k2b * s + self.k22b * (1.0 - c)
    }

    /// The up to 4 arm solutions (θ1, θ2, θ3) that put the wrist centre at `wc`.
    ///
    /// Axis 2 crossing axis 1 (RX60, Puma 560): θ3 by subproblem 3, then (θ1, θ2) by
    /// subproblem 2 on the two perpendicular axes through the shoulder — section 2 of
    /// `docs/kinematics.md`. Axis 2 at a shoulder radius a1 (OPW arms): [`Self::arms_offset`].
    fn arms(&self, wc: &Vector3<f64>, current: &[f64], out: &mut [Arm; 4]) -> usize {
        if self.offset_path {
            return self.arms_offset(wc, current, out);
        }
        let w = &self.w;
        let mut n = 0;
        let delta = (wc - self.shoulder).norm();
        let Some(s3) = sp3(&w[2], &self.r[2], &self.p0, &self.shoulder, delta) else { return 0 };
        let d0 = self.p0 - self.r[2];
        for (t3, sc3) in s3.angles.into_iter().zip(s3.sc) {
            let rd = rotate_sc(&w[2], sc3, &d0);
            let elbow = self.elbow_of(&rd);
            let p1 = self.r[2] + rd;
            let Some(s2) = sp2_perpendicular(&w[0], &w[1], &self.shoulder, &p1, wc) else { continue };
            for (k, (a1, a2)) in s2.pairs.into_iter().enumerate() {
                // Branch 0 has γ ≥ 0, branch 1 γ ≤ 0; Front ⇔ γ < 0.
                let shoulder = if k == 1 { Shoulder::Front } else { Shoulder::Back };
                out[n] = Arm { q: [a1, a2, Angle { theta: t3, sc: sc3 }], shoulder, elbow };
                n += 1;
            }
        }
        n
    }

    /// Arm solutions of an OPW arm, whose axis 2 passes axis 1 at the shoulder radius a1
    /// (section 9 of `docs/kinematics.md`):
    /// 1. **θ1 — subproblem 4.** Rotations about axes 2 and 3 (both ∥ ω₂) keep the
    ///    ω₂-component of the wrist centre, so ω₂(θ1)·(w − c₁) = d with
    ///    d = ω₂·(p₀ − c₁), c₁ on axis 1. With ω₂(θ) = ω₂ cos θ + (ω₁ × ω₂) sin θ
    ///    (ω₁ ⟂ ω₂) this is A cos θ + B sin θ = d, A = ω₂·v, B = (ω₁ × ω₂)·v, v = w − c₁:
    ///    θ1 = atan2(B, A) ± arccos(d/ρ), ρ = √(A² + B²) (ρ < |d|: the inner cylinder,
    ///    clamped; ρ = 0: on axis 1, θ1 free — the current one and its opposite).
    ///    Shoulder `Front` ⇔ v·(ω₁ × ω₂(θ1)) = B cos θ1 − A sin θ1 < 0, the measure of
    ///    [`RobotModel::configuration`].
    /// 2. **θ3 — subproblem 3** about axis 3 for the distance ‖w′ − s‖ from the shoulder
    ///    s (a point of axis 2), w′ = Rot(ω₁, −θ1)(w − c₁) + c₁ the wrist centre seen
    ///    before joint 1 turns.
    /// 3. **θ2 — subproblem 1** about axis 2: p₁ − s onto w′ − s, p₁ = e^{[𝒮₃]θ₃}p₀.
    fn arms_offset(&self, wc: &Vector3<f64>, current: &[f64], out: &mut [Arm; 4]) -> usize {
        let w = &self.w;
        let v = wc - self.axis1_point;
        let (a, b) = (w[1].dot(&v), self.n12.dot(&v));
        let rho = a.hypot(b);
        let t1s = if rho < 1e-12 {
            [current[0], current[0] + std::f64::consts::PI]
        } else {
            let phi = crate::atan::atan2(b, a);
            let c = (self.d_w2 / rho).clamp(-1.0, 1.0).acos();
            [phi - c, phi + c]
        };
        let d0 = self.p0 - self.r[2];
        // Each θ1 puts the shoulder on its own side of axis 1, a1 nearer to or farther from
        // the wrist centre: a branch whose distance is beyond the arm (subproblem 3
        // clamped) has no solution — unless neither branch reaches (a target outside the
        // workspace moved to its border: the nearest-reachable answer keeps the clamped one).
        let branch = |t1: f64| {
            let sc1 = t1.sin_cos();
            let wp = rotate_sc(&w[0], (-sc1.0, sc1.1), &v) + self.axis1_point - self.shoulder;
            (t1, sc1, wp, sp3(&w[2], &self.r[2], &self.p0, &self.shoulder, wp.norm()))
        };
        let branches = t1s.map(branch);
        let reach = |b: &Option<super::subproblems::Sp3>| b.is_some_and(|s| s.clamped <= SP3_CLAMP_EPS);
        let any_reaches = branches.iter().any(|b| reach(&b.3));
        let mut n = 0;
        for (t1, sc1, wp, s3) in branches {
            if any_reaches && !reach(&s3) {
                continue;
            }
            let Some(s3) = s3 else { continue };
            let shoulder = if b * sc1.1 - a * sc1.0 < 0.0 { Shoulder::Front } else { Shoulder::Back };
            for (t3, sc3) in s3.angles.into_iter().zip(s3.sc) {
                let rd = rotate_sc(&w[2], sc3, &d0);
                let elbow = self.elbow_of(&rd);
                let p1 = self.r[2] + rd - self.shoulder;
                let a2 = sp1_angle(&w[1], &p1, &wp, 1e-15)
                    .unwrap_or_else(|| Angle { theta: current[1], sc: current[1].sin_cos() });
                out[n] = Arm { q: [Angle { theta: t1, sc: sc1 }, a2, Angle { theta: t3, sc: sc3 }], shoulder, elbow };
                n += 1;
            }
        }
        n
    }

    /// Elbow up ⇔ (u × f)·ω₃ > 0 for the upper arm u and the forearm f = rd ⟂ ω₃.
    #[inline]
    fn elbow_of(&self, rd: &Vector3<f64>) -> Elbow {
        let f = perp(rd, &self.w[2]);
        if self.upper_arm.cross(&f).dot(&self.w[2]) > 0.0 { Elbow::Up } else { Elbow::Down }
    }

    /// All 8 raw solutions (before turns and limits) for flange rotation `rt` and wrist
    /// centre `wc`, with their configurations; returns how many were written.
    ///
    /// Wrist (section 4 of `docs/kinematics.md`): in the basis B = [ω₅ × ω₄, ω₅, ω₄] the
    /// wrist rotation is R′ = Bᵀ R_w B = R_z(θ4) R_y(θ5) R_z(σ₆θ6) (σ₆ = ω₄·ω₆ = ±1), a ZYZ
    /// Euler matrix: θ5 = atan2(√(r′13² + r′23²), r′33), θ4 = atan2(r′23, r′13), and
    /// σ₆θ6 = atan2(m21, m22) from m = R_z(θ4)ᵀR′ = R_y(θ5)R_z(σ₆θ6), which stays exact
    /// however ill-determined θ4 is near θ5 = 0. The flip is (θ4 + π, −θ5, θ6 + π).
    /// Since ω₂ ∥ ω₃, Rot(ω₂,θ2)Rot(ω₃,θ3) = Rot(ω₂, θ2 + σ₂₃θ3).
    fn raw(&self, rt: &Matrix3<f64>, wc: &Vector3<f64>, current: &[f64], out: &mut [Raw; 8]) -> usize {
        use std::f64::consts::PI;
        let mut arms = [Arm { q: [Angle::ZERO; 3], shoulder: Shoulder::Front, elbow: Elbow::Up }; 4];
        let na = self.arms(wc, current, &mut arms);
        // M = R · R₀ᵀ · B, so that R′ = (R₁₂₃B)ᵀ M.
        let m = rt * self.r0.transpose() * self.basis;
        let mut n = 0;
        for arm in &arms[..na] {
            let (shoulder, elbow) = (arm.shoulder, arm.elbow);
            let [a1, a2, a3] = arm.q;
            let (t1, t2, t3, sc1, sc2, sc3) = (a1.theta, a2.theta, a3.theta, a1.sc, a2.sc, a3.sc);
            // sin, cos of θ2 + σ₂₃θ3 by the angle-sum formulas.
            let (s3s, c3) = (self.s23 * sc3.0, sc3.1);
            let sc23 = (sc2.0 * c3 + sc2.1 * s3s, sc2.1 * c3 - sc2.0 * s3s);
            let rp = (self.rot(0, sc1) * self.rot2_basis(sc23)).transpose() * m;
            let st = (rp[(0, 2)] * rp[(0, 2)] + rp[(1, 2)] * rp[(1, 2)]).sqrt();
            let (noflip, flip) =
                if self.s6 > 0.0 { (Wrist::NoFlip, Wrist::Flip) } else { (Wrist::Flip, Wrist::NoFlip) };
            if st < WRIST_SINGULAR_EPS {
                // Axes 4 and 6 in line: only θ4 + σθ6 is defined; split it from the current joints.
                let (t5, sum, sigma) = if rp[(2, 2)] > 0.0 {
                    (0.0, rp[(1, 0)].atan2(rp[(0, 0)]), self.s6)
                } else {
                    (PI, (-rp[(1, 0)]).atan2(rp[(1, 1)]), -self.s6)
                };
                let e = wrap_angle(sum - (current[3] + sigma * current[5]));
                let (t4, t6) = (current[3] + e / 2.0, current[5] + sigma * e / 2.0);
                let q = [t1, t2, t3, t4, t5, t6];
                let sc = [sc1, sc2, sc3, t4.sin_cos(), t5.sin_cos(), t6.sin_cos()];
                for wrist in [noflip, flip] {
                    out[n] = (q, sc, Configuration { shoulder, elbow, wrist });
                    n += 1;
                }
            } else {
                let a5 = Angle::atan2(st, rp[(2, 2)]);
                let a4 = Angle::atan2(rp[(1, 2)], rp[(0, 2)]);
                let (t5, t4, (s4, c4), (s5, c5)) = (a5.theta, a4.theta, a4.sc, a5.sc);
                let ap = Angle::atan2(c4 * rp[(1, 0)] - s4 * rp[(0, 0)], c4 * rp[(1, 1)] - s4 * rp[(0, 1)]);
                let (psi, (sp, cp)) = (ap.theta, ap.sc);
                let sg = self.s6;
                out[n] = (
                    [t1, t2, t3, t4, t5, sg * psi],
                    [sc1, sc2, sc3, (s4, c4), (s5, c5), (sg * sp, cp)],
                    Configuration { shoulder, elbow, wrist: noflip },
                );
                // The flip (θ4 + π, −θ5, θ6 + π): sin/cos by sin(x + π) = −sin x, cos(x + π) = −cos x.
                out[n + 1] = (
                    [t1, t2, t3, t4 + PI, -t5, sg * (psi + PI)],
                    [sc1, sc2, sc3, (-s4, -c4), (-s5, c5), (-sg * sp, -cp)],
                    Configuration { shoulder, elbow, wrist: flip },
                );
                n += 2;
            }
        }
        n
    }
}

/// One arm solution: (θ1, θ2, θ3) with sines and cosines, and its shoulder and elbow.
#[derive(Debug, Clone, Copy)]
struct Arm {
    q: [Angle; 3],
    shoulder: Shoulder,
    elbow: Elbow,
}

/// The closed-form solver (name `analytic`): the family is found from the model's axes —
/// a spherical wrist (the RX60 class and the OPW arms, [`SphericalWrist`]) or three
/// parallel axes (the UR family, [`ThreeParallel`]).
#[derive(Debug, Clone)]
pub struct AnalyticSolver(Family);

#[derive(Debug, Clone)]
enum Family {
    Spherical(Box<SphericalWrist>),
    Parallel(Box<ThreeParallel>),
}

impl AnalyticSolver {
    /// Builds the solver for the family the arm belongs to, or says why it belongs to none.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::ik::{analytic::AnalyticSolver, IkOptions, IkSolver, IkStatus};
    /// use zenarm_kinematics::model::presets;
    /// let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    /// assert_eq!(solver.family(), "spherical wrist");
    /// let q = [0.2, 0.3, 1.2, -0.4, 0.8, 0.1];
    /// let target = solver.model().fk(&q).unwrap();
    /// let r = solver.solve(&target, &q, &IkOptions::default());
    /// assert_eq!(r.status, IkStatus::Exact);
    /// assert_eq!(r.solutions.len(), 8);
    /// let chosen = r.chosen_joints().unwrap();
    /// assert!(chosen.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-9));
    /// ```
    pub fn new(model: RobotModel) -> Result<Self> {
        let spherical = match SphericalWrist::new(model.clone()) {
            Ok(s) => return Ok(Self(Family::Spherical(Box::new(s)))),
            Err(e) => e,
        };
        match ThreeParallel::new(model) {
            Ok(p) => Ok(Self(Family::Parallel(Box::new(p)))),
            Err(parallel) => Err(KinematicsError::Structure {
                message: format!(
                    "no closed-form family fits: not a spherical wrist ({}); not three parallel axes ({})",
                    structure_reason(&spherical),
                    structure_reason(&parallel)
                ),
            }),
        }
    }

    /// The family detected: `spherical wrist` (RX60 class, OPW arms) or
    /// `three parallel axes` (UR family).
    pub fn family(&self) -> &'static str {
        match &self.0 {
            Family::Spherical(_) => "spherical wrist",
            Family::Parallel(_) => "three parallel axes",
        }
    }

    fn inner(&self) -> &dyn IkSolver {
        match &self.0 {
            Family::Spherical(s) => s.as_ref(),
            Family::Parallel(p) => p.as_ref(),
        }
    }
}

fn structure_reason(e: &KinematicsError) -> String {
    match e {
        KinematicsError::Structure { message } => message.clone(),
        other => other.to_string(),
    }
}

impl IkSolver for AnalyticSolver {
    fn name(&self) -> &'static str {
        "analytic"
    }

    fn fixed_cost(&self) -> bool {
        true
    }

    fn model(&self) -> &RobotModel {
        self.inner().model()
    }

    fn solve(&self, target: &Pose, current: &[f64], o: &IkOptions) -> IkResult {
        self.inner().solve(target, current, o)
    }

    fn closed_form_family(&self) -> Option<&'static str> {
        Some(self.family())
    }
}

/// One raw solution and its configuration.
type Raw = ([f64; 6], [(f64, f64); 6], Configuration);

impl IkSolver for SphericalWrist {
    fn name(&self) -> &'static str {
        "analytic"
    }

    fn fixed_cost(&self) -> bool {
        true // eqs. of docs/kinematics.md: at most 8 closed-form solutions, ~2 µs
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn solve(&self, target: &Pose, current: &[f64], o: &IkOptions) -> IkResult {
        let flange = match validate(&self.model, target, current, o) {
            Ok(f) => f,
            Err(e) => return IkResult::invalid(self.name(), e),
        };
        let mut wc = flange.transform_point(&self.wrist_in_flange.into()).coords;
        let mut approximate = false;
        match self.workspace.classify(&wc, o.position_tolerance) {
            Ok(Region::Outside { distance }) => {
                if !o.nearest_reachable {
                    return IkResult {
                        solver: self.name(),
                        solutions: vec![],
                        chosen: None,
                        status: IkStatus::Unreachable { distance },
                        iterations: 0,
                    };
                }
                match self.workspace.nearest_reachable(&wc) {
                    Ok(n) => wc = n,
                    Err(e) => return IkResult::invalid(self.name(), e.to_string()),
                }
                approximate = true;
            }
            Ok(_) => {}
            Err(e) => return IkResult::invalid(self.name(), e.to_string()),
        }
        let blank = Configuration { shoulder: Shoulder::Front, elbow: Elbow::Up, wrist: Wrist::NoFlip };
        let mut raw = [([0.0; 6], [(0.0, 1.0); 6], blank); 8];
        let n = self.raw(flange.rotation.matrix(), &wc, current, &mut raw);
        // The two wrist solutions of one arm solution share links 1–3 of the check.
        let solutions = checked_solutions(&self.model, &flange, current, 3, self.flips, raw[..n].iter().copied());
        let current_config = if o.keep_configuration { self.model.configuration(current).ok() } else { None };
        closed_form_result(self.name(), solutions, approximate, current, current_config, o)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::model::presets;

    /// The flip's residuals taken from its twin (`SphericalWrist::flips`) are those the full
    /// FK check computes, to the bit: every spherical-wrist preset, 2 000 poses each, the
    /// same solver with the sharing off as the reference. Near-singular wrists included
    /// (θ5 down to 1e-9) and poses out of reach (approximate answers).
    #[test]
    fn a_flips_shared_residuals_are_its_own() {
        let mut rng = fastrand::Rng::with_seed(13);
        for name in ["rx60", "rx60l", "puma560", "kr6r700", "irb2400", "m10ia", "tx2-60"] {
            let m = presets::by_name(name).unwrap();
            let sharing = SphericalWrist::new(m.clone()).unwrap();
            assert!(sharing.flips, "{name}: the flip's check is not its twin's");
            let full = SphericalWrist { flips: false, ..sharing.clone() };
            let o = IkOptions { nearest_reachable: true, ..IkOptions::default() };
            for i in 0..2000 {
                let mut q: Vec<f64> =
                    m.joints().iter().map(|j| j.limits.min + rng.f64() * (j.limits.max - j.limits.min)).collect();
                if i % 4 == 0 {
                    q[4] = 10f64.powi(-(i % 9) - 1);
                }
                let mut t = m.fk(&q).unwrap();
                if i % 5 == 0 {
                    t.translation.vector *= 3.0;
                }
                let (a, b) = (sharing.solve(&t, &q, &o), full.solve(&t, &q, &o));
                assert_eq!(a.solutions.len(), b.solutions.len(), "{name}");
                for (x, y) in a.solutions.iter().zip(&b.solutions) {
                    assert_eq!(x.position_error.to_bits(), y.position_error.to_bits(), "{name} {q:?}");
                    assert_eq!(x.orientation_error.to_bits(), y.orientation_error.to_bits(), "{name} {q:?}");
                }
                assert_eq!(a.status, b.status);
            }
        }
    }

    /// A wrist whose links 4–5 put a length on a flipped axis (here a = 1 cm on link 4: no
    /// longer spherical, the closed form refuses it, but the property is the chain's) is not
    /// sign-symmetric: no sharing.
    #[test]
    fn a_wrist_with_a_length_between_its_axes_shares_nothing() {
        use crate::model::chain::{Chain, wrist_flip_is_exact};
        let m = presets::rx60();
        let Chain::Dh(mut links) = m.chain().clone() else { panic!("the RX60 preset is DH") };
        assert!(wrist_flip_is_exact(&m.compiled));
        links[3].a = 0.01;
        let bent =
            RobotModel::new("bent", Chain::Dh(links.clone()), m.joints().to_vec(), *m.base(), *m.tool()).unwrap();
        assert!(!wrist_flip_is_exact(&bent.compiled));
        assert!(!wrist_flip_is_exact(&presets::ur5e().compiled), "the UR wrist is no flip pair");
    }
}
