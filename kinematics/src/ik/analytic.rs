//! The closed-form solver for articulated arms with a spherical wrist (thesis ch. 4
//! and 8; `docs/kinematics.md` derives every step).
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

use super::subproblems::{perp, rotate, sp1, sp2_perpendicular, sp3};
use super::{
    Configuration, Elbow, IkOptions, IkResult, IkSolution, IkSolver, IkStatus, Shoulder, Wrist, choose, nearest_turns,
    validate,
};
use crate::error::{KinematicsError, Result};
use crate::model::RobotModel;
use crate::model::chain::walk;
use crate::rotation::{skew, wrap_angle};
use crate::screw::Twist;
use crate::structure::{ArmStructure, STRUCTURE_TOL, line_of};
use crate::transform::Pose;
use crate::workspace::{Region, Workspace};

/// Below this |sin θ5| the wrist is treated as exactly singular (the split of θ4 + θ6
/// then changes the orientation by at most this angle).
pub const WRIST_SINGULAR_EPS: f64 = 1e-12;

/// The closed-form solver (name `analytic`).
#[derive(Debug, Clone)]
pub struct AnalyticSolver {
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
}

impl AnalyticSolver {
    /// Builds the solver, or says why the arm is not of the class.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::ik::{analytic::AnalyticSolver, IkOptions, IkSolver, IkStatus};
    /// use zenarm_kinematics::model::presets;
    /// let solver = AnalyticSolver::new(presets::rx60()).unwrap();
    /// let q = [0.2, 0.3, 1.2, -0.4, 0.8, 0.1];
    /// let target = solver.model().fk(&q).unwrap();
    /// let r = solver.solve(&target, &q, &IkOptions::default());
    /// assert_eq!(r.status, IkStatus::Exact);
    /// assert_eq!(r.solutions.len(), 8);
    /// let chosen = r.chosen_joints().unwrap();
    /// assert!(chosen.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-9));
    /// ```
    pub fn new(model: RobotModel) -> Result<Self> {
        let arm = ArmStructure::detect(&model)?;
        let mut s = [Twist::new(Vector3::zeros(), Vector3::zeros()); 6];
        let t0 = walk(&model.compiled, model.base(), &[0.0; 6], |_, _| {}, |i, t| s[i] = *t);
        let mut w = [Vector3::zeros(); 6];
        let mut r = [Vector3::zeros(); 6];
        for i in 0..6 {
            let (p, d) = line_of(&s[i]);
            w[i] = d;
            r[i] = p;
        }
        let fail = |m: &str| KinematicsError::Structure { message: m.to_string() };
        if (w[3].dot(&w[5]).abs() - 1.0).abs() > STRUCTURE_TOL {
            return Err(fail("axes 4 and 6 must be parallel at q = 0 (a straight wrist)"));
        }
        if w[4].dot(&w[3]).abs() > STRUCTURE_TOL || w[4].dot(&w[5]).abs() > STRUCTURE_TOL {
            return Err(fail("axis 5 must be perpendicular to axes 4 and 6"));
        }
        let p0 = arm.wrist_centre(&t0);
        let k = w.map(|a| skew(&a));
        Ok(Self {
            k2: k.map(|m| m * m),
            k,
            upper_arm: perp(&(r[2] - arm.shoulder), &w[1]),
            workspace: Workspace::of(&model)?,
            shoulder: arm.shoulder,
            wrist_in_flange: arm.wrist_in_flange,
            r0: *t0.rotation.matrix(),
            p0,
            w,
            r,
            model,
        })
    }

    /// Rot(ωᵢ, θ) by Rodrigues' formula (thesis eq. 1.51) with [ωᵢ]× precomputed.
    #[inline]
    fn rot(&self, i: usize, theta: f64) -> Matrix3<f64> {
        let (s, c) = theta.sin_cos();
        Matrix3::identity() + self.k[i] * s + self.k2[i] * (1.0 - c)
    }

    /// All 8 raw solutions (before turns and limits) for flange rotation `rt` and wrist
    /// centre `wc`, with their configurations.
    fn raw(&self, rt: &Matrix3<f64>, wc: &Vector3<f64>, current: &[f64]) -> Vec<([f64; 6], Configuration)> {
        let w = &self.w;
        let mut out = Vec::with_capacity(8);
        let delta = (wc - self.shoulder).norm();
        let Some(s3) = sp3(&w[2], &self.r[2], &self.p0, &self.shoulder, delta) else { return out };
        for t3 in s3.angles {
            let f = perp(&rotate(&w[2], t3, &(self.p0 - self.r[2])), &w[2]);
            let elbow = if self.upper_arm.cross(&f).dot(&w[2]) > 0.0 { Elbow::Up } else { Elbow::Down };
            let p1 = self.r[2] + rotate(&w[2], t3, &(self.p0 - self.r[2]));
            let Some(s2) = sp2_perpendicular(&w[0], &w[1], &self.shoulder, &p1, wc) else { continue };
            for (k, (t1, t2)) in s2.pairs.into_iter().enumerate() {
                // Branch 0 has γ ≥ 0, branch 1 γ ≤ 0; Front ⇔ γ < 0.
                let shoulder = if k == 1 { Shoulder::Front } else { Shoulder::Back };
                let r123 = self.rot(0, t1) * self.rot(1, t2) * self.rot(2, t3);
                let rw = r123.transpose() * rt * self.r0.transpose();
                let wv = rw * w[5];
                let beta = w[3].cross(&wv).norm().atan2(w[3].dot(&wv) * w[3].dot(&w[5]).signum());
                for t5 in [beta, -beta] {
                    let v1 = rotate(&w[4], t5, &w[5]);
                    let wrist = if w[3].cross(&v1).dot(&w[4]) > 0.0 { Wrist::NoFlip } else { Wrist::Flip };
                    let (t4, t6) = match sp1(&w[3], &v1, &wv, WRIST_SINGULAR_EPS) {
                        Some(t4) => {
                            let r6 = (self.rot(3, t4) * self.rot(4, t5)).transpose() * rw;
                            (t4, sp1(&w[5], &w[4], &(r6 * w[4]), 1e-15).unwrap_or(0.0))
                        }
                        None => {
                            // Rot(ω₅,θ₅)ω₆ = σω₄: R_w = Rot(ω₄, θ4 + σθ6)·Rot(ω₅,θ₅).
                            let sigma = w[3].dot(&v1).signum();
                            let m = rw * self.rot(4, t5).transpose();
                            let sum = sp1(&w[3], &w[4], &(m * w[4]), 1e-15).unwrap_or(0.0);
                            let e = wrap_angle(sum - (current[3] + sigma * current[5]));
                            (current[3] + e / 2.0, current[5] + sigma * e / 2.0)
                        }
                    };
                    out.push(([t1, t2, t3, t4, t5, t6], Configuration { shoulder, elbow, wrist }));
                }
            }
        }
        out
    }
}

impl IkSolver for AnalyticSolver {
    fn name(&self) -> &'static str {
        "analytic"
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
        let mut solutions = Vec::with_capacity(8);
        for (mut q, configuration) in self.raw(flange.rotation.matrix(), &wc, current) {
            let within_limits = nearest_turns(&self.model, &mut q, current);
            let (position_error, orientation_error) = match self.model.fk(&q) {
                Ok(t) => residual(&t, &flange),
                Err(_) => (f64::INFINITY, f64::INFINITY),
            };
            solutions.push(IkSolution {
                joints: q.to_vec(),
                configuration: Some(configuration),
                within_limits,
                position_error,
                orientation_error,
            });
        }
        let best = solutions.iter().map(|s| s.position_error).fold(f64::INFINITY, f64::min);
        let best_rot = solutions.iter().map(|s| s.orientation_error).fold(f64::INFINITY, f64::min);
        let status = if solutions.is_empty() {
            IkStatus::Unreachable { distance: 0.0 }
        } else if approximate || best > o.position_tolerance || best_rot > o.orientation_tolerance {
            IkStatus::Approximate { position_error: best, orientation_error: best_rot }
        } else {
            IkStatus::Exact
        };
        let current_config = if o.keep_configuration { self.model.configuration(current).ok() } else { None };
        let (chosen, status) = match choose(&solutions, current, current_config, o) {
            Ok(k) => (Some(k), status),
            Err(rej) if matches!(status, IkStatus::Exact) => (None, IkStatus::NoAdmissible(rej)),
            Err(_) => (None, status),
        };
        IkResult { solver: self.name(), solutions, chosen, status, iterations: 0 }
    }
}

/// Position and orientation residual of `a` against `b`: ‖p_a − p_b‖ and the angle of
/// R_aᵀR_b as atan2(sin, cos) with sin from the skew part (accurate near 0, unlike arccos
/// of the trace, eq. 1.55).
#[inline]
fn residual(a: &Pose, b: &Pose) -> (f64, f64) {
    let m = a.rotation.matrix().transpose() * b.rotation.matrix();
    let s = 0.5 * Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]).norm();
    let c = 0.5 * (m.trace() - 1.0);
    ((a.translation.vector - b.translation.vector).norm(), s.atan2(c))
}
