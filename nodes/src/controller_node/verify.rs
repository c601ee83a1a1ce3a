//! Verify before moving: every joint solution that reaches the controller from the network
//! (remote IK batches, the Cartesian stream) is checked before it is used — its shape, the
//! joint ranges, FK of the solution against the pose that was asked, and the step from the
//! previous set-point against the joint speeds. A kinematics node that answers wrong (a bug,
//! a stale model, a hostile replier) stops the robot in a controlled way on its path
//! instead of moving it (`rejected-solution`, naming the check and the node).
//!
//! Pure: no zenoh — a solution and the pose asked in, a verdict out; unit-tested below.

use zenarm_controller::AXES;
use zenarm_controller::safety::SolutionCheck;
use zenarm_kinematics::ik::IkOptions;
use zenarm_kinematics::{Pose, RobotModel};

/// The solutions may differ from the pose by this many times the solvers' own tolerance
/// (1e-9 m, 1e-9 rad by default): the same FK, recomputed, rounds the same way; the
/// factor leaves room for a node that computes in another order.
pub const TOLERANCE_FACTOR: f64 = 4.0;

/// A solution may step this many times further than the joint speeds allow in the time
/// between two set-points: a planned path stays under 0.95 of them; a configuration flip
/// (a valid solution of the pose, in another branch) jumps far beyond.
pub const STEP_FACTOR: f64 = 2.0;

/// Joint ranges are checked with this tolerance (rad): a solution exactly at a limit may
/// come back a few ulps past it.
pub const LIMIT_TOLERANCE: f64 = 1e-9;

/// The checks, for one robot.
#[derive(Debug, Clone)]
pub struct Verifier {
    model: RobotModel,
    vmax: [f64; AXES],
    position_tolerance: f64,
    orientation_tolerance: f64,
}

impl Verifier {
    /// The checks for `model` (its joint ranges and speeds).
    pub fn new(model: RobotModel) -> Self {
        let mut vmax = [0.0; AXES];
        for (v, j) in vmax.iter_mut().zip(model.joints()) {
            *v = j.limits.max_speed;
        }
        let o = IkOptions::default();
        Self {
            model,
            vmax,
            position_tolerance: o.position_tolerance * TOLERANCE_FACTOR,
            orientation_tolerance: o.orientation_tolerance * TOLERANCE_FACTOR,
        }
    }

    /// Checks `joints`, the answer for the flange pose `asked`, `dt_s` after the set-point
    /// `prev` (none: the first of a path, from the arm's joints).
    ///
    /// # Math
    /// ‖p(FK(q)) − p*‖ ≤ ε_p, ∠(R(FK(q))ᵀR*) ≤ ε_R (the angle by `transform::pose_distance`),
    /// qᵢ ∈ [qᵢ,min − δ, qᵢ,max + δ] and
    /// |qᵢ − qᵢ,prev| ≤ k·q̇ᵢ,max·Δt + δ for every joint i.
    pub fn check(
        &self,
        asked: &Pose,
        joints: &[f64],
        prev: &[f64; AXES],
        dt_s: f64,
    ) -> Result<[f64; AXES], SolutionCheck> {
        if joints.len() != AXES || !joints.iter().all(|v| v.is_finite()) {
            return Err(SolutionCheck::Shape);
        }
        let mut q = [0.0; AXES];
        q.copy_from_slice(joints);
        for (v, j) in q.iter().zip(self.model.joints()) {
            if *v < j.limits.min - LIMIT_TOLERANCE || *v > j.limits.max + LIMIT_TOLERANCE {
                return Err(SolutionCheck::JointLimit);
            }
        }
        let Ok(f) = self.model.fk(&q) else { return Err(SolutionCheck::Shape) };
        // The residual as the solvers measure it (atan2 of the skew part and the trace:
        // accurate near 0, where the arccos of the trace loses half the digits).
        let (dp, dr) = zenarm_kinematics::transform::pose_distance(&f, asked);
        if !(dp <= self.position_tolerance && dr <= self.orientation_tolerance) {
            return Err(SolutionCheck::Pose);
        }
        for i in 0..AXES {
            if (q[i] - prev[i]).abs() > STEP_FACTOR * self.vmax[i] * dt_s + LIMIT_TOLERANCE {
                return Err(SolutionCheck::JointStep);
            }
        }
        Ok(q)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use zenarm_kinematics::ik::analytic::AnalyticSolver;
    use zenarm_kinematics::ik::{IkOptions, IkSolver};
    use zenarm_kinematics::model::presets;

    use super::*;

    #[test]
    fn a_true_solution_passes_and_each_kind_of_wrong_answer_is_named() {
        let m = presets::rx60();
        let v = Verifier::new(m.clone());
        let q0 = [0.3, 0.6, 1.4, 0.0, 0.7, 0.0];
        let q1 = [0.301, 0.6, 1.4, 0.0, 0.7, 0.0];
        let asked = m.fk(&q1).unwrap();
        // The closed-form solver's answer for the pose: passes, 1 ms after q0.
        let s = AnalyticSolver::new(m.clone()).unwrap();
        let r = s.solve(&asked, &q0, &IkOptions { keep_configuration: true, ..Default::default() });
        let q = r.chosen_joints().unwrap();
        assert!(v.check(&asked, q, &q0, 1e-3).is_ok());
        // The hostile replier of the issue: the current joints + 0.15 rad on J1.
        let mut off = q1;
        off[0] += 0.15;
        assert_eq!(v.check(&asked, &off, &q0, 1e-3), Err(SolutionCheck::Pose));
        // Another configuration: FK is right, the step is not.
        let flip = r.solutions.iter().find(|x| (x.joints[0] - q[0]).abs() > 1.0).unwrap();
        assert_eq!(
            v.check(&asked, &flip.joints, &q0, 1e-3).err().unwrap(),
            if flip.within_limits { SolutionCheck::JointStep } else { SolutionCheck::JointLimit }
        );
        // Shape and range.
        assert_eq!(v.check(&asked, &q[..5], &q0, 1e-3), Err(SolutionCheck::Shape));
        assert_eq!(v.check(&asked, &[f64::NAN; 6], &q0, 1e-3), Err(SolutionCheck::Shape));
        let mut past = q1;
        past[2] = 3.0; // J3's range is ±134.5°
        assert_eq!(v.check(&asked, &past, &q0, 1e-3), Err(SolutionCheck::JointLimit));
        // A true solution too far for the time given: a step, not a pose problem.
        assert_eq!(v.check(&asked, q, &[0.0, 0.6, 1.4, 0.0, 0.7, 0.0], 1e-3), Err(SolutionCheck::JointStep));
        assert!(v.check(&asked, q, &[0.0, 0.6, 1.4, 0.0, 0.7, 0.0], 1.0).is_ok());
    }
}
