//! Inverse kinematics: one trait, two solvers — thesis chapters 4 and 8.
//!
//! - [`analytic::AnalyticSolver`]: closed form for articulated arms with a spherical
//!   wrist (RX60, Puma 560, and the OPW arms whose axis 2 passes axis 1 at a distance:
//!   KUKA KR 6 R700 sixx, ABB IRB 2400/10, Stäubli TX2-60): kinematic decoupling,
//!   all 8 solutions, border handling, the wrist singularity split continuously;
//! - [`iterative::IterativeSolver`]: damped least squares (Levenberg–Marquardt) for any chain.
//!
//! Both are pure: the answer depends only on the model they were built for and the
//! arguments; they keep no state between calls.

pub mod analytic;
pub mod iterative;
pub(crate) mod parallel;
pub(crate) mod subproblems;

use std::f64::consts::TAU;

use crate::model::RobotModel;
use crate::transform::Pose;

/// Which frame the target pose is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TargetFrame {
    /// The flange (end of the chain).
    #[default]
    Flange,
    /// The tool centre point (flange · tool).
    Tcp,
}

/// Options of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Frame of the target.
    pub frame: TargetFrame,
    /// Per-joint weights of the distance used to choose a solution (default: all 1).
    pub weights: Option<Vec<f64>>,
    /// Only choose a solution with the same shoulder/elbow/wrist configuration as the
    /// current joints (for paths: never flip mid-path).
    pub keep_configuration: bool,
    /// Outside the workspace, answer for the nearest reachable point (status
    /// `Approximate`) instead of `Unreachable`.
    pub nearest_reachable: bool,
    /// Position tolerance for `Exact` (m).
    pub position_tolerance: f64,
    /// Orientation tolerance for `Exact` (rad).
    pub orientation_tolerance: f64,
    /// Time budget of iterative solvers, including restarts (s).
    pub time_budget_s: f64,
    /// Seed of the iterative solver's random restarts (the result is a function of it).
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            frame: TargetFrame::Flange,
            weights: None,
            keep_configuration: false,
            nearest_reachable: false,
            position_tolerance: 1e-9,
            orientation_tolerance: 1e-9,
            time_budget_s: 0.005,
            seed: 1,
        }
    }
}

/// Side of the shoulder: sign of the wrist centre's distance from the plane of axes 1
/// and 2, along ω₂ × ω₁ (on the RX60: `Front` when p_x cos θ1 + p_y sin θ1 > 0, eq. 4.33).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shoulder {
    /// Wrist centre in front of axis 1 ("righty" on the RX60).
    Front,
    /// Wrist centre behind axis 1 ("lefty").
    Back,
}

/// Elbow: sign of (u × f)·ω₃ for upper arm u and forearm f (on the RX60: sin θ3 > 0 is `Up`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Elbow {
    /// Elbow up.
    Up,
    /// Elbow down.
    Down,
}

/// Wrist: sign of (ω₄ × ω₆)·ω₅ (on the RX60: sin θ5 > 0 is `NoFlip`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Wrist {
    /// θ5 > 0.
    NoFlip,
    /// θ5 < 0.
    Flip,
}

/// A named arm configuration (one of 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Configuration {
    /// Shoulder side.
    pub shoulder: Shoulder,
    /// Elbow.
    pub elbow: Elbow,
    /// Wrist.
    pub wrist: Wrist,
}

impl Configuration {
    /// The names of its three parts: shoulder (`front`, `back`), elbow (`up`, `down`),
    /// wrist (`noflip`, `flip`).
    pub fn names(&self) -> [&'static str; 3] {
        [
            match self.shoulder {
                Shoulder::Front => "front",
                Shoulder::Back => "back",
            },
            match self.elbow {
                Elbow::Up => "up",
                Elbow::Down => "down",
            },
            match self.wrist {
                Wrist::NoFlip => "noflip",
                Wrist::Flip => "flip",
            },
        ]
    }

    /// In an operator's words: `shoulder front, elbow up, wrist not flipped`.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::ik::{Configuration, Elbow, Shoulder, Wrist};
    /// let c = Configuration { shoulder: Shoulder::Back, elbow: Elbow::Down, wrist: Wrist::Flip };
    /// assert_eq!(c.words(), "shoulder back, elbow down, wrist flipped");
    /// assert_eq!(c.to_string(), "back/down/flip");
    /// ```
    pub fn words(&self) -> String {
        let [s, e, _] = self.names();
        let w = if self.wrist == Wrist::Flip { "flipped" } else { "not flipped" };
        format!("shoulder {s}, elbow {e}, wrist {w}")
    }
}

impl std::fmt::Display for Configuration {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [s, e, w] = self.names();
        write!(f, "{s}/{e}/{w}")
    }
}

/// Joint values of one solution: inline for up to 6 joints (no allocation on the hot path).
pub type Joints = smallvec::SmallVec<[f64; 6]>;

/// One IK solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values (rad / m), each moved by whole turns to the one nearest the current
    /// joints that lies within the limits when there is one.
    pub joints: Joints,
    /// The named configuration (closed-form solver).
    pub configuration: Option<Configuration>,
    /// All joints within their limits.
    pub within_limits: bool,
    /// ‖p_FK(q) − p_target‖ (m).
    pub position_error: f64,
    /// Rotation angle between FK(q) and the target (rad).
    pub orientation_error: f64,
}

/// Why no solution was chosen although solutions exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rejection {
    /// Every solution leaves a joint range.
    JointLimits,
    /// No solution within limits has the current configuration (keep-configuration mode).
    Configuration,
}

/// The outcome of a solve.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum IkStatus {
    /// Solutions reach the target within tolerance.
    Exact,
    /// The best answer misses the target (nearest reachable point, or an iterative
    /// solver out of time) by these residuals.
    Approximate {
        /// Position residual (m).
        position_error: f64,
        /// Orientation residual (rad).
        orientation_error: f64,
    },
    /// The target is outside the workspace by `distance` (m); no solution is returned.
    Unreachable {
        /// Distance from the workspace (m).
        distance: f64,
    },
    /// Solutions exist but none may be chosen.
    NoAdmissible(Rejection),
    /// The request itself is malformed.
    InvalidInput(String),
}

/// Everything a solve returns.
#[derive(Debug, Clone, PartialEq)]
pub struct IkResult {
    /// Name of the solver that answered.
    pub solver: &'static str,
    /// All solutions found.
    pub solutions: Vec<IkSolution>,
    /// Index of the chosen one in `solutions`.
    pub chosen: Option<usize>,
    /// Outcome.
    pub status: IkStatus,
    /// Iterations used (iterative solvers; 0 for closed form).
    pub iterations: u32,
}

impl IkResult {
    /// The chosen joints, if any.
    pub fn chosen_joints(&self) -> Option<&[f64]> {
        self.chosen.and_then(|i| self.solutions.get(i)).map(|s| s.joints.as_slice())
    }

    pub(crate) fn invalid(solver: &'static str, why: impl Into<String>) -> Self {
        Self { solver, solutions: vec![], chosen: None, status: IkStatus::InvalidInput(why.into()), iterations: 0 }
    }
}

/// An IK solver for one robot model.
pub trait IkSolver: Send + Sync {
    /// The solver's name (`analytic`, `jacobian`).
    fn name(&self) -> &'static str;
    /// The model it solves for.
    fn model(&self) -> &RobotModel;
    /// Solves for `target`, choosing the solution nearest `current`.
    fn solve(&self, target: &Pose, current: &[f64], options: &IkOptions) -> IkResult;
    /// Whether one solve takes a small, fixed time: a closed form (a few microseconds, no
    /// iterations, no time budget). A node may answer it at once; an iterative solver's
    /// requests it hands to a worker.
    fn fixed_cost(&self) -> bool {
        false
    }
    /// The closed-form family the solver was built for (`spherical wrist`, `three parallel
    /// axes`); `None` for an iterative solver.
    fn closed_form_family(&self) -> Option<&'static str> {
        None
    }
}

/// Checks the inputs every solver needs; returns the flange target.
pub(crate) fn validate(model: &RobotModel, target: &Pose, current: &[f64], o: &IkOptions) -> Result<Pose, String> {
    let t = target.translation.vector;
    if !(t.iter().all(|v| v.is_finite()) && target.rotation.matrix().iter().all(|v| v.is_finite())) {
        return Err("target pose is not finite".into());
    }
    let r = target.rotation.matrix();
    let ortho = (r * r.transpose() - nalgebra::Matrix3::identity()).abs().max();
    if ortho > 1e-9 || (r.determinant() - 1.0).abs() > 1e-9 {
        return Err(format!("target rotation is not a rotation (max |R·Rᵀ − I| = {ortho:.2e})"));
    }
    if current.len() != model.dof() {
        return Err(format!("expected {} current joint values, got {}", model.dof(), current.len()));
    }
    if !current.iter().all(|v| v.is_finite()) {
        return Err("current joints are not finite".into());
    }
    if let Some(w) = &o.weights {
        if w.len() != model.dof() || !w.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(format!("weights must be {} finite values ≥ 0", model.dof()));
        }
    }
    if !(o.position_tolerance > 0.0 && o.orientation_tolerance > 0.0 && o.time_budget_s >= 0.0) {
        return Err("tolerances must be > 0 and the time budget ≥ 0".into());
    }
    Ok(match o.frame {
        TargetFrame::Flange => *target,
        TargetFrame::Tcp => target * model.tool().inverse(),
    })
}

/// How far past a joint limit a solution may come back and still count as on it (rad or
/// m): the round-off of a solve. A configuration exactly at a limit (J2 = −127.5° on the
/// RX60) comes back a few ulps (~1e-15) past it, and near a singular pose the round-off
/// grows (a Puma 560 pose with J4 at its limit came back 1.7e-12 rad past it); within
/// this margin the value is put on the limit. 1e-9 rad moves a point 1 m away by 1 nm.
pub const LIMIT_ROUNDOFF: f64 = 1e-9;

/// `x` on joint range `l` allowing [`LIMIT_ROUNDOFF`]: the value to use (clamped onto the
/// limit), or `None` when outside.
fn within(l: &crate::model::JointLimits, x: f64) -> Option<f64> {
    (x >= l.min - LIMIT_ROUNDOFF && x <= l.max + LIMIT_ROUNDOFF).then(|| x.clamp(l.min, l.max))
}

/// `x` rounded to the nearest integer, half away from zero, as [`f64::round`] — by a cast,
/// which is one instruction where `round` is a library call on baseline x86-64 (no
/// SSE4.1); the profile of the closed form found it among its costs (`docs/performance.md`).
/// For |x| ≥ 2⁵² (never a number of turns) `x` itself.
#[inline]
fn round_turns(x: f64) -> f64 {
    if x.abs() >= 4_503_599_627_370_496.0 || !x.is_finite() {
        return x;
    }
    let a = x.abs();
    let t = a as i64 as f64; // truncated; a − t is exact below 2⁵²
    let r = if a - t >= 0.5 { t + 1.0 } else { t };
    r.copysign(x)
}

/// Moves each joint by whole turns to the value nearest `current` within its limits
/// (joints with a range over ±180°, such as J4 and J6 of the RX60, have two or more
/// candidates), allowing [`LIMIT_ROUNDOFF`] at the limits. Returns whether all joints fit.
pub(crate) fn nearest_turns(model: &RobotModel, q: &mut [f64], current: &[f64]) -> bool {
    let mut ok = true;
    for ((v, c), j) in q.iter_mut().zip(current).zip(model.joints()) {
        if j.kind != crate::model::JointKind::Revolute {
            match within(&j.limits, *v) {
                Some(x) => *v = x,
                None => ok = false,
            }
            continue;
        }
        // The representative nearest to the current value…
        let diff = c - *v;
        if diff.abs() <= std::f64::consts::PI && *v >= j.limits.min && *v <= j.limits.max {
            continue; // …is itself, strictly within limits (the usual case): unchanged.
        }
        let base = if diff.abs() <= std::f64::consts::PI { *v } else { *v + round_turns(diff / TAU) * TAU };
        if let Some(x) = within(&j.limits, base) {
            *v = x; // …is within limits: nothing nearer exists.
            continue;
        }
        // …otherwise the nearest of the other turns that is within limits.
        let mut best: Option<f64> = None;
        for k in -2..=2 {
            if let Some(cand) = within(&j.limits, base + k as f64 * TAU) {
                if best.is_none_or(|b| (cand - c).abs() < (b - c).abs()) {
                    best = Some(cand);
                }
            }
        }
        match best {
            Some(b) => *v = b,
            None => {
                // No turn fits: report the one that violates the range least.
                let outside = |x: f64| (j.limits.min - x).max(x - j.limits.max).max(0.0);
                *v = (-2..=2)
                    .map(|k| base + k as f64 * TAU)
                    .fold(base, |b, x| if outside(x) < outside(b) { x } else { b });
                ok = false;
            }
        }
    }
    ok
}

/// Closed-form solutions as returned: each checked with the model's own FK (the chain
/// product, independent of the subproblem algebra) from the sines and cosines the solve
/// already has, then moved by whole turns into the limits ([`nearest_turns`]). Links
/// `0..shared` of the check are evaluated once for consecutive solutions whose first
/// `shared` joints are the same (the wrist pair of one arm solution; the branches of one θ1).
/// With `flips` (the model's [`crate::model::chain::wrist_flip_is_exact`]) a solution whose
/// sines and cosines are its predecessor's with joints 4–6 flipped — (−s₄, −c₄),
/// (−s₅, c₅), (−s₆, −c₆), the first three the same to the bit — takes its predecessor's
/// residuals: its chain product is the same to the bit.
pub(crate) fn checked_solutions(
    model: &RobotModel,
    flange: &Pose,
    current: &[f64],
    shared: usize,
    flips: bool,
    raw: impl Iterator<Item = ([f64; 6], [(f64, f64); 6], Configuration)>,
) -> Vec<IkSolution> {
    use crate::model::chain::{Partial, advance_sc, finish_partial, start_at};
    let c = &model.compiled;
    let mut prefix: Option<([f64; 6], Partial)> = None;
    let mut out = Vec::with_capacity(8);
    // The previous solution's sines and cosines and residuals.
    type Twin = ([(f64, f64); 6], (f64, f64));
    let mut twin: Option<Twin> = None;
    let bits = |(s, c): (f64, f64)| (s.to_bits(), c.to_bits());
    let flip_of = |a: &[(f64, f64); 6], b: &[(f64, f64); 6]| {
        (0..3).all(|i| bits(a[i]) == bits(b[i]))
            && bits(b[3]) == bits((-a[3].0, -a[3].1))
            && bits(b[4]) == bits((-a[4].0, a[4].1))
            && bits(b[5]) == bits((-a[5].0, -a[5].1))
    };
    for (mut q, sc, configuration) in raw {
        let shared_residuals = twin.filter(|(t, _)| flips && flip_of(t, &sc)).map(|(_, r)| r);
        let (position_error, orientation_error) = if let Some(r) = shared_residuals {
            r
        } else if q.iter().all(|v| v.is_finite()) {
            if prefix.as_ref().is_none_or(|(k, _)| k[..shared] != q[..shared]) {
                let mut p = start_at(model.base());
                advance_sc(c, &mut p, &q, &sc, 0..shared);
                prefix = Some((q, p));
            }
            match &prefix {
                Some((_, p)) => {
                    let mut w = p.clone();
                    advance_sc(c, &mut w, &q, &sc, shared..6);
                    crate::transform::pose_distance(&finish_partial(c, w), flange)
                }
                None => (f64::INFINITY, f64::INFINITY),
            }
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        // A flip's twin is the solution before it; a flip is nobody's twin.
        if flips {
            twin = if shared_residuals.is_some() { None } else { Some((sc, (position_error, orientation_error))) };
        }
        let within_limits = nearest_turns(model, &mut q, current);
        out.push(IkSolution {
            joints: Joints::from_slice(&q),
            configuration: Some(configuration),
            within_limits,
            position_error,
            orientation_error,
        });
    }
    out
}

/// Joint vectors closer than this (rad, in every joint) are the same solution: a branch
/// that two routes of a closed form reach (both roots of a subproblem at its border, both
/// wrist branches at θ5 = 0, the clamped branches of an unreachable target).
pub const SAME_SOLUTION_RAD: f64 = 1e-9;

/// Drops every solution that repeats an earlier one (within [`SAME_SOLUTION_RAD`] in each
/// joint), keeping the first.
pub(crate) fn dedup_solutions(solutions: &mut Vec<IkSolution>) {
    let mut k = 0;
    while k < solutions.len() {
        let dup = solutions[..k].iter().any(|s| {
            s.joints.len() == solutions[k].joints.len()
                && s.joints.iter().zip(solutions[k].joints.iter()).all(|(a, b)| (a - b).abs() <= SAME_SOLUTION_RAD)
        });
        if dup {
            solutions.remove(k);
        } else {
            k += 1;
        }
    }
}

/// The result of a closed-form solve from its checked solutions, repeated ones dropped.
/// The status is the **chosen** solution's: `Exact` when its residuals are within the
/// tolerances (and the target was not moved to the workspace's border), else
/// `Approximate` with its residuals. Reachable target: the chosen one by [`choose`] among
/// the solutions within tolerance (a branch that missed, near a singularity, is listed
/// with its residuals but chosen only when no branch is within tolerance), `NoAdmissible`
/// when some are within tolerance but none may be chosen. Target moved to the border
/// (`approximate`, `nearest_reachable`): the admissible solution with the least position
/// error, then orientation error, then joint distance — the status then says what that
/// one misses by.
pub(crate) fn closed_form_result(
    solver: &'static str,
    mut solutions: Vec<IkSolution>,
    approximate: bool,
    current: &[f64],
    current_config: Option<Configuration>,
    o: &IkOptions,
) -> IkResult {
    dedup_solutions(&mut solutions);
    if solutions.is_empty() {
        return IkResult {
            solver,
            solutions,
            chosen: None,
            status: IkStatus::Unreachable { distance: 0.0 },
            iterations: 0,
        };
    }
    let exact =
        |s: &IkSolution| s.position_error <= o.position_tolerance && s.orientation_error <= o.orientation_tolerance;
    let approximate_of = |s: &IkSolution| IkStatus::Approximate {
        position_error: s.position_error,
        orientation_error: s.orientation_error,
    };
    // Reachable with a branch within tolerance: choose among the exact ones only.
    if !approximate && solutions.iter().any(exact) {
        return match choose_among(&solutions, current, current_config, o, exact) {
            Ok(k) => IkResult { solver, solutions, chosen: Some(k), status: IkStatus::Exact, iterations: 0 },
            Err(rej) => {
                IkResult { solver, solutions, chosen: None, status: IkStatus::NoAdmissible(rej), iterations: 0 }
            }
        };
    }
    // Moved to the border (`nearest_reachable`), or no branch within tolerance: the one
    // that misses least, with its residuals.
    let (chosen, status) = match choose_least_error(&solutions, current, current_config, o) {
        Ok(k) => (Some(k), approximate_of(&solutions[k])),
        Err(_) => (None, least_error(solutions.iter())),
    };
    IkResult { solver, solutions, chosen, status, iterations: 0 }
}

/// `Approximate` with the least position error of `solutions` (then orientation).
fn least_error<'a>(solutions: impl Iterator<Item = &'a IkSolution>) -> IkStatus {
    let mut best = (f64::INFINITY, f64::INFINITY);
    for s in solutions {
        if (s.position_error, s.orientation_error) < best {
            best = (s.position_error, s.orientation_error);
        }
    }
    IkStatus::Approximate { position_error: best.0, orientation_error: best.1 }
}

/// The admissible solution (within limits; of the same configuration with
/// `keep_configuration`) with the least position error, then orientation error, then
/// weighted joint distance to `current`. Errors within 1e-12 of each other count as equal.
pub(crate) fn choose_least_error(
    solutions: &[IkSolution],
    current: &[f64],
    current_config: Option<Configuration>,
    o: &IkOptions,
) -> Result<usize, Rejection> {
    let mut best: Option<(usize, f64, f64, f64)> = None;
    visit_admissible(
        solutions,
        current,
        current_config,
        o,
        |_| true,
        |k, s, d| {
            let better = match best {
                None => true,
                Some((_, bp, bo, bd)) => {
                    if (s.position_error - bp).abs() > 1e-12 {
                        s.position_error < bp
                    } else if (s.orientation_error - bo).abs() > 1e-12 {
                        s.orientation_error < bo
                    } else {
                        d < bd
                    }
                }
            };
            if better {
                best = Some((k, s.position_error, s.orientation_error, d));
            }
        },
    )?;
    best.map(|(k, ..)| k).ok_or(Rejection::Configuration)
}

/// Chooses among solutions: within limits, same configuration when asked, nearest in
/// the weighted joint distance Σ wᵢ (qᵢ − cᵢ)² (thesis listing 8.4, appendix version).
pub(crate) fn choose(
    solutions: &[IkSolution],
    current: &[f64],
    current_config: Option<Configuration>,
    o: &IkOptions,
) -> Result<usize, Rejection> {
    choose_among(solutions, current, current_config, o, |_| true)
}

/// [`choose`] among the solutions that `candidate` accepts (the others are not looked at).
pub(crate) fn choose_among(
    solutions: &[IkSolution],
    current: &[f64],
    current_config: Option<Configuration>,
    o: &IkOptions,
    candidate: impl Fn(&IkSolution) -> bool,
) -> Result<usize, Rejection> {
    let mut best: Option<(usize, f64)> = None;
    visit_admissible(solutions, current, current_config, o, candidate, |k, _, d| {
        if best.is_none_or(|(_, bd)| d < bd) {
            best = Some((k, d));
        }
    })?;
    best.map(|(k, _)| k).ok_or(Rejection::Configuration)
}

/// Calls `visit(index, solution, distance)` for every admissible solution — within limits,
/// accepted by `candidate`, of the current configuration with `keep_configuration` — with
/// its weighted joint distance Σ wᵢ (qᵢ − cᵢ)² to `current` (a weight not given counts 1).
/// None admissible: why (`JointLimits` when none is within limits, else `Configuration`).
fn visit_admissible(
    solutions: &[IkSolution],
    current: &[f64],
    current_config: Option<Configuration>,
    o: &IkOptions,
    candidate: impl Fn(&IkSolution) -> bool,
    mut visit: impl FnMut(usize, &IkSolution, f64),
) -> Result<(), Rejection> {
    let w = |i: usize| o.weights.as_ref().and_then(|w| w.get(i).copied()).unwrap_or(1.0);
    let (mut any_in_limits, mut any) = (false, false);
    for (k, s) in solutions.iter().enumerate() {
        if !s.within_limits || !candidate(s) {
            continue;
        }
        any_in_limits = true;
        if o.keep_configuration {
            if let (Some(a), Some(b)) = (current_config, s.configuration) {
                if a != b {
                    continue;
                }
            }
        }
        any = true;
        let d: f64 = s.joints.iter().zip(current).enumerate().map(|(i, (q, c))| w(i) * (q - c) * (q - c)).sum();
        visit(k, s, d);
    }
    match (any, any_in_limits) {
        (true, _) => Ok(()),
        (false, true) => Err(Rejection::Configuration),
        (false, false) => Err(Rejection::JointLimits),
    }
}

#[cfg(test)]
mod tests {
    use super::{LIMIT_ROUNDOFF, TAU, nearest_turns, round_turns, within};
    use crate::model::{JointLimits, presets};

    /// The rule of [`nearest_turns`] written the long way: every turn within two of the
    /// representative nearest `c`, the nearest of those within limits, else the one that
    /// violates the range least.
    fn reference(l: &JointLimits, v: f64, c: f64) -> (f64, bool) {
        let diff = c - v;
        let base = if diff.abs() <= std::f64::consts::PI { v } else { v + (diff / TAU).round() * TAU };
        let mut best: Option<f64> = None;
        for k in -3..=3 {
            if let Some(x) = within(l, base + k as f64 * TAU) {
                if best.is_none_or(|b| (x - c).abs() < (b - c).abs()) {
                    best = Some(x);
                }
            }
        }
        match best {
            Some(b) => (b, true),
            None => {
                let outside = |x: f64| (l.min - x).max(x - l.max).max(0.0);
                (
                    (-2..=2)
                        .map(|k| base + k as f64 * TAU)
                        .fold(base, |b, x| if outside(x) < outside(b) { x } else { b }),
                    false,
                )
            }
        }
    }

    #[test]
    fn nearest_turns_is_its_rule_written_the_long_way() {
        let mut rng = fastrand::Rng::with_seed(11);
        for name in presets::ALL {
            let m = presets::by_name(name).unwrap();
            for _ in 0..20_000 {
                let mut q: Vec<f64> = (0..6).map(|_| (rng.f64() - 0.5) * 4.0 * std::f64::consts::PI).collect();
                let c: Vec<f64> =
                    m.joints().iter().map(|j| j.limits.min + rng.f64() * (j.limits.max - j.limits.min)).collect();
                // Now and then exactly on a limit, or a round-off past it.
                if rng.f64() < 0.1 {
                    let j = rng.usize(0..6);
                    q[j] = m.joints()[j].limits.max + LIMIT_ROUNDOFF * (rng.f64() - 0.5);
                }
                let before = q.clone();
                let ok = nearest_turns(&m, &mut q, &c);
                let mut all = true;
                for i in 0..6 {
                    let (want, fits) = reference(&m.joints()[i].limits, before[i], c[i]);
                    all &= fits;
                    assert!(
                        (q[i] - want).abs() < 1e-12,
                        "{name} J{}: {} from {} (current {}): {} vs {want}",
                        i + 1,
                        q[i],
                        before[i],
                        c[i],
                        q[i]
                    );
                }
                assert_eq!(ok, all, "{name}: {before:?}");
            }
        }
    }

    #[test]
    fn round_turns_is_f64_round() {
        let mut rng = fastrand::Rng::with_seed(7);
        let edges =
            [0.0, -0.0, 0.5, -0.5, 1.5, -2.5, 0.49999999999999994, -0.49999999999999994, 2.0f64.powi(52), 1e300];
        for x in edges.into_iter().chain((0..100_000).map(|_| (rng.f64() - 0.5) * 20.0)) {
            let (a, b) = (round_turns(x), x.round());
            assert!(a == b && a.is_sign_negative() == b.is_sign_negative(), "{x}: {a} vs {b}");
        }
        assert!(round_turns(f64::NAN).is_nan());
    }
}
