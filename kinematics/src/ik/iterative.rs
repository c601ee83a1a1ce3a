//! The iterative solver for any chain (name `jacobian`): damped least squares
//! (Levenberg–Marquardt) with joint limits and random restarts within a time budget.
//!
//! # Method
//! With the pose error e = (p* − p, log(R* Rᵀ)) in the world frame (position in m,
//! rotation vector in rad) and the geometric Jacobian J (rows ṗ, ω; Siciliano eq. 3.30),
//! each iteration takes the damped least-squares step
//! ```text
//!   Δq = Jᵀ (J Jᵀ + λ² I₆)⁻¹ e          (Wampler 1986; Nakamura & Hanafusa 1986)
//! ```
//! — a 6 × 6 Cholesky solve whatever the number of joints — and projects q back into
//! the joint limits. λ follows Levenberg–Marquardt: a step that lowers ‖e‖ is kept and λ
//! shrinks (÷ 3); one that does not is undone and λ grows (× 4). When an attempt
//! stalls, it restarts from a random configuration within the limits (seeded by
//! [`IkOptions::seed`](super::IkOptions::seed), so a run can be repeated) until the time
//! budget runs out; the best attempt is returned, `Approximate` when it misses.

use std::time::Instant;

use nalgebra::{Cholesky, Matrix6, Matrix6xX, Vector6};

use super::{
    IkOptions, IkResult, IkSolution, IkSolver, IkStatus, Joints, TargetFrame, choose, nearest_turns, validate,
};
use crate::model::RobotModel;
use crate::rotation::rotation_to_axis_angle;
use crate::transform::Pose;

/// Iterations of one attempt before it counts as stalled.
pub const MAX_ITERATIONS_PER_ATTEMPT: u32 = 60;

/// The iterative solver.
#[derive(Debug, Clone)]
pub struct IterativeSolver {
    model: RobotModel,
}

impl IterativeSolver {
    /// A solver for `model` (any chain).
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::ik::{iterative::IterativeSolver, IkOptions, IkSolver, IkStatus};
    /// use zenarm_kinematics::model::presets;
    /// let solver = IterativeSolver::new(presets::puma560());
    /// let q = [0.3, 0.6, -2.0, 0.2, 0.7, -0.4];
    /// let target = solver.model().fk(&q).unwrap();
    /// let near = [0.25, 0.55, -2.05, 0.25, 0.65, -0.35];
    /// let r = solver.solve(&target, &near, &IkOptions { position_tolerance: 1e-9, ..Default::default() });
    /// assert_eq!(r.status, IkStatus::Exact);
    /// assert!(r.iterations < 20);
    /// ```
    pub fn new(model: RobotModel) -> Self {
        Self { model }
    }
}

/// Pose error e = (p* − p, log(R* Rᵀ)) and its two norms.
fn pose_error(target: &Pose, now: &Pose) -> (Vector6<f64>, f64, f64) {
    let dp = target.translation.vector - now.translation.vector;
    let aa = rotation_to_axis_angle(&(target.rotation * now.rotation.inverse())).first;
    let dw = aa.axis.into_inner() * aa.angle;
    (Vector6::new(dp.x, dp.y, dp.z, dw.x, dw.y, dw.z), dp.norm(), aa.angle.abs())
}

struct Attempt {
    q: Vec<f64>,
    pos: f64,
    rot: f64,
}

impl IterativeSolver {
    /// One damped least-squares descent from `q` (in place); returns its final errors.
    fn descend(
        &self,
        target: &Pose,
        tcp: bool,
        q: &mut [f64],
        j: &mut Matrix6xX<f64>,
        o: &IkOptions,
        iters: &mut u32,
    ) -> (f64, f64) {
        let joints = self.model.joints();
        let clamp = |q: &mut [f64]| {
            for (v, jt) in q.iter_mut().zip(joints) {
                *v = v.clamp(jt.limits.min, jt.limits.max);
            }
        };
        clamp(q);
        let now = self.model.geometric_into(q, tcp, j);
        let (mut e, mut pos, mut rot) = pose_error(target, &now);
        let mut j_trial = j.clone();
        let mut lambda = 1e-3;
        let mut trial = q.to_vec();
        for _ in 0..MAX_ITERATIONS_PER_ATTEMPT {
            if pos <= o.position_tolerance && rot <= o.orientation_tolerance {
                break;
            }
            *iters += 1;
            let a: Matrix6<f64> = &*j * j.transpose() + Matrix6::identity() * (lambda * lambda);
            let Some(ch) = Cholesky::new(a) else {
                lambda *= 4.0;
                continue;
            };
            let y = ch.solve(&e);
            let dq = j.transpose() * y;
            for ((t, v), d) in trial.iter_mut().zip(q.iter()).zip(dq.iter()) {
                *t = v + d;
            }
            clamp(&mut trial);
            // The trial's pose and Jacobian in one walk; kept only if the error drops.
            let cand = self.model.geometric_into(&trial, tcp, &mut j_trial);
            let (e2, p2, r2) = pose_error(target, &cand);
            if p2 + r2 < pos + rot {
                q.copy_from_slice(&trial);
                std::mem::swap(j, &mut j_trial);
                (e, pos, rot) = (e2, p2, r2);
                lambda = (lambda / 3.0).max(1e-9);
            } else {
                lambda *= 4.0;
                if lambda > 1e3 {
                    break; // stalled: a restart is cheaper than more damping
                }
            }
        }
        (pos, rot)
    }
}

impl IkSolver for IterativeSolver {
    fn name(&self) -> &'static str {
        "jacobian"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn solve(&self, target: &Pose, current: &[f64], o: &IkOptions) -> IkResult {
        let start = Instant::now();
        // `validate` maps a TCP target to the flange; here the TCP is solved directly,
        // which is the same for the iteration and keeps the error where the user measures it.
        if let Err(e) = validate(&self.model, target, current, o) {
            return IkResult::invalid(self.name(), e);
        }
        let tcp = o.frame == TargetFrame::Tcp;
        let n = self.model.dof();
        let mut j = Matrix6xX::zeros(n);
        let mut iterations = 0;
        // Restarts from seeded uniform joints: the result is a function of `o.seed`.
        let mut rng = fastrand::Rng::with_seed(o.seed);
        let mut best: Option<Attempt> = None;
        let mut q = current.to_vec();
        loop {
            let (pos, rot) = self.descend(target, tcp, &mut q, &mut j, o, &mut iterations);
            if best.as_ref().is_none_or(|b| pos + rot < b.pos + b.rot) {
                best = Some(Attempt { q: q.clone(), pos, rot });
            }
            let done = pos <= o.position_tolerance && rot <= o.orientation_tolerance;
            if done || start.elapsed().as_secs_f64() >= o.time_budget_s {
                break;
            }
            for (v, jt) in q.iter_mut().zip(self.model.joints()) {
                let (lo, hi) = (jt.limits.min.max(-std::f64::consts::TAU), jt.limits.max.min(std::f64::consts::TAU));
                *v = lo + rng.f64() * (hi - lo);
            }
        }
        let Some(b) = best else { return IkResult::invalid(self.name(), "no attempt was made") };
        let mut qb = b.q;
        let within_limits = nearest_turns(&self.model, &mut qb, current);
        let exact = b.pos <= o.position_tolerance && b.rot <= o.orientation_tolerance;
        let configuration = self.model.configuration(&qb).ok();
        let solutions = vec![IkSolution {
            joints: Joints::from_slice(&qb),
            configuration,
            within_limits,
            position_error: b.pos,
            orientation_error: b.rot,
        }];
        let status = if exact {
            IkStatus::Exact
        } else {
            IkStatus::Approximate { position_error: b.pos, orientation_error: b.rot }
        };
        let current_config = if o.keep_configuration { self.model.configuration(current).ok() } else { None };
        let (chosen, status) = match choose(&solutions, current, current_config, o) {
            Ok(k) => (Some(k), status),
            Err(r) if exact => (None, IkStatus::NoAdmissible(r)),
            Err(_) => (None, status),
        };
        IkResult { solver: self.name(), solutions, chosen, status, iterations }
    }
}
