//! The planner's vocabulary: the robot's limits, what a path asks of IK, the problems a
//! check finds, the samples and segments of a plan, and what planning needs besides the
//! program.

use nalgebra::Vector3;
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, Rejection};
use zenarm_kinematics::singularity::SingularityThresholds;
use zenarm_kinematics::{Pose, RobotModel};

use crate::AXES;

/// The robot's limits a plan respects.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Joint speeds (rad/s).
    pub joint_speed: [f64; AXES],
    /// Joint accelerations (rad/s²).
    pub joint_accel: [f64; AXES],
    /// The TCP speed the robot can do (mm/s): a feed above it is an error; also G00's speed.
    pub tcp_speed_max_mm_s: f64,
    /// A cap on every Cartesian speed, below the robot's (mm/s): the T1 limit, an override.
    pub tcp_speed_cap_mm_s: f64,
    /// Path acceleration, tangential and centripetal (mm/s²).
    pub tcp_accel_mm_s2: f64,
    /// Orientation speed (deg/s).
    pub rot_speed_deg_s: f64,
    /// Joint moves G01 Q… / G101 run at this fraction of the joint speeds; G00 Q… / G100 at 1.
    pub joint_feed: f64,
    /// Set-point period (s).
    pub dt: f64,
    /// Longest program (s).
    pub max_duration_s: f64,
    /// Distances below which a configuration counts as singular.
    pub singularity: SingularityThresholds,
}

impl Limits {
    /// The limits of `model` (speeds from its joint limits), with accelerations `accel`.
    pub fn of(model: &RobotModel, accel: [f64; AXES]) -> Self {
        let mut v = [1.0; AXES];
        for (x, j) in v.iter_mut().zip(model.joints()) {
            *x = j.limits.max_speed;
        }
        Self {
            joint_speed: v,
            joint_accel: accel,
            tcp_speed_max_mm_s: 2000.0,
            tcp_speed_cap_mm_s: 2000.0,
            tcp_accel_mm_s2: 4000.0,
            rot_speed_deg_s: 180.0,
            joint_feed: 0.5,
            dt: 1e-3,
            max_duration_s: 600.0,
            singularity: SingularityThresholds::default(),
        }
    }
}

impl Limits {
    /// The limits a controller with configuration `cfg` allows in a mode: joint speeds
    /// scaled as its interpolation scales them, joint accelerations from `cfg`, and in T1
    /// the TCP speed capped at 96 % of the T1 monitor's limit (a margin for the drives'
    /// overshoot).
    pub fn for_controller(model: &RobotModel, cfg: &crate::config::ControllerConfig, t1: bool) -> Self {
        let mut l = Self::of(model, cfg.acceleration_deg_s2.map(f64::to_radians));
        let scale = if t1 { cfg.t1_speed_scale } else { cfg.auto_speed_scale };
        l.joint_speed = l.joint_speed.map(|v| v * scale);
        l.dt = cfg.period_ns as f64 * 1e-9;
        if t1 {
            l.tcp_speed_cap_mm_s = 0.96 * cfg.t1_tcp_speed_mm_s;
        }
        l
    }
}

/// What the IK said for one pose of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reach {
    /// Solved, configuration kept.
    Solved([f64; AXES]),
    /// Outside the workspace by this distance (m).
    OutOfReach(f64),
    /// Every solution leaves a joint range.
    JointLimits,
    /// Only solutions of another configuration exist: the path crosses a singularity.
    ConfigurationChange,
    /// The solver failed otherwise.
    Failed,
}

impl Reach {
    /// Why a pose with this outcome cannot be moved to, as the end of a sentence whose
    /// subject is the pose ("(602.0, 0.0, 350.0) mm is out of reach (by 0.1 mm)").
    pub fn why(&self) -> String {
        match self {
            Reach::OutOfReach(d) => format!("is out of reach (by {:.1} mm)", d * 1e3),
            Reach::JointLimits => "is reachable only beyond a joint limit".into(),
            Reach::ConfigurationChange => "is reachable only in another arm configuration".into(),
            Reach::Failed | Reach::Solved(_) => "has no IK solution".into(),
        }
    }
}

/// Solves a path: each pose seeded by the previous solution, keeping the configuration.
pub trait PathIk {
    /// Flange poses in order, the joints before the first. Errors are transport errors.
    fn solve_path(&mut self, poses: &[Pose], seed: &[f64; AXES]) -> Result<Vec<Reach>, String>;
}

/// [`PathIk`] with a solver of the kinematics library, in this process.
pub struct LocalIk<'a>(pub &'a dyn IkSolver);

impl PathIk for LocalIk<'_> {
    fn solve_path(&mut self, poses: &[Pose], seed: &[f64; AXES]) -> Result<Vec<Reach>, String> {
        let o = IkOptions { keep_configuration: true, ..Default::default() };
        let mut cur = *seed;
        let mut out = Vec::with_capacity(poses.len());
        for p in poses {
            let r = self.0.solve(p, &cur, &o);
            out.push(match (&r.status, r.chosen_joints()) {
                (IkStatus::Exact, Some(j)) if j.len() == AXES => {
                    cur.copy_from_slice(j);
                    Reach::Solved(cur)
                }
                (IkStatus::Unreachable { distance }, _) => Reach::OutOfReach(*distance),
                (IkStatus::NoAdmissible(Rejection::JointLimits), _) => Reach::JointLimits,
                (IkStatus::NoAdmissible(Rejection::Configuration), _) => Reach::ConfigurationChange,
                _ => Reach::Failed,
            });
        }
        Ok(out)
    }
}

/// The kind of a problem the check found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProblemKind {
    /// Syntax (from the parser).
    Syntax,
    /// Impossible geometry (an arc whose end is not on it, collinear via point, …).
    Geometry,
    /// A point out of reach.
    Unreachable,
    /// A joint limit.
    JointLimit,
    /// Outside the workspace cuboid (WS_MAIN_DEF or the controller's).
    Workspace,
    /// Through or too near a singularity.
    Singularity,
    /// A speed the robot cannot do.
    Speed,
    /// The program is longer than allowed.
    TooLong,
    /// The IK could not be asked.
    Ik,
    /// Nothing to run (no block moves or waits).
    Empty,
}

impl ProblemKind {
    /// Whether the planner, going on after a problem of this kind, starts the next block
    /// from a pose the program did not reach (an unreached end, a move not made) — so the
    /// next blocks' problems may only follow from it. A workspace or speed problem leaves
    /// the arm where the program put it.
    pub fn leaves_pose_in_question(self) -> bool {
        matches!(self, Self::Geometry | Self::Unreachable | Self::JointLimit | Self::Singularity | Self::Ik)
    }
}

/// A problem (or, in [`Plan::notes`], a remark) with its place in the program.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Problem {
    /// Line (from 1).
    pub line: usize,
    /// Column (from 1).
    pub col: usize,
    /// What kind.
    pub kind: ProblemKind,
    /// What and where, in words.
    pub message: String,
    /// The line of an earlier problem this one may only follow from: the block started
    /// from a state that an earlier line left in question (a line that did not parse and
    /// was skipped, or a block with a problem), and no problem-free block has fixed the
    /// whole pose since (an absolute move with all of X Y Z A B C, or Q1 … Q6).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub knock_on_of: Option<usize>,
}

impl Problem {
    /// A problem at `line`, `col`, not (yet) known to follow from another.
    pub fn new(line: usize, col: usize, kind: ProblemKind, message: impl Into<String>) -> Self {
        Self { line, col, kind, message: message.into(), knock_on_of: None }
    }

    /// The parser's error, as a problem of the check.
    pub fn syntax(e: crate::program::ProgramError) -> Self {
        Self::new(e.line, e.col, ProblemKind::Syntax, e.message)
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}, column {}: {}", self.line, self.col, self.message)?;
        if let Some(l) = self.knock_on_of {
            write!(f, " (may only follow from line {l})")?;
        }
        Ok(())
    }
}

/// One set-point of a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A flange pose, to be solved (Cartesian segments).
    Flange(Pose),
    /// Joints (joint moves, dwells).
    Joints([f64; AXES]),
}

/// A set-point with its segment and the ideal TCP position (m, base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Index into [`Plan::segments`].
    pub segment: u32,
    /// The set-point.
    pub target: Target,
    /// Where the TCP should be.
    pub tcp: Vector3<f64>,
}

/// What a segment is, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SegmentKind {
    /// G00/G01 line.
    Line,
    /// G02/G03/G102 arc (h = 0).
    Arc,
    /// G02/G03 with a rise: helix.
    Helix,
    /// G801…G802.
    Spline,
    /// Joint-interpolated move.
    Joint,
    /// G04.
    Dwell,
}

/// One segment of a plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SegmentInfo {
    /// Line of the block (the G801 line for a spline).
    pub line: usize,
    /// Kind.
    pub kind: SegmentKind,
    /// First sample.
    pub first: usize,
    /// Number of samples.
    pub len: usize,
    /// Path length (mm; 0 for joint moves and dwells).
    pub length_mm: f64,
    /// Duration (s).
    pub duration_s: f64,
    /// Highest TCP speed planned (mm/s).
    pub peak_speed_mm_s: f64,
    /// The spline's chord error (mm), for splines.
    pub chord_error_mm: Option<f64>,
}

impl SegmentInfo {
    /// A segment without a Cartesian path (a joint move, a dwell).
    pub(super) fn at_rest_of_path(line: usize, kind: SegmentKind, first: usize, len: usize, dt: f64) -> Self {
        Self {
            line,
            kind,
            first,
            len,
            length_mm: 0.0,
            duration_s: len as f64 * dt,
            peak_speed_mm_s: 0.0,
            chord_error_mm: None,
        }
    }
}

/// A checked, time-parameterised program.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Set-point period (s).
    pub dt: f64,
    /// Every set-point.
    pub samples: Vec<Sample>,
    /// Every segment.
    pub segments: Vec<SegmentInfo>,
    /// Remarks that do not stop the program (a segment slowed by a joint's speed limit).
    pub notes: Vec<Problem>,
    /// The joints at the end.
    pub end_joints: [f64; AXES],
}

impl Plan {
    /// Total duration (s).
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 * self.dt
    }

    /// The segment of sample `i` (clamped).
    pub fn segment_at(&self, i: usize) -> Option<&SegmentInfo> {
        let i = i.min(self.samples.len().saturating_sub(1));
        self.samples.get(i).and_then(|s| self.segments.get(s.segment as usize))
    }
}

pub(super) fn mark_knock_on(found: &mut [Problem], taint: Option<usize>) {
    if let Some(t) = taint {
        for p in found {
            p.knock_on_of.get_or_insert(t);
        }
    }
}

/// What the planner needs besides the program.
pub struct Context<'a> {
    /// The robot.
    pub model: &'a RobotModel,
    /// Joints at the start.
    pub start: [f64; AXES],
    /// Limits.
    pub limits: Limits,
    /// The controller's own workspace cuboid (mm, base), if any.
    pub workspace_mm: Option<([f64; 3], [f64; 3])>,
}
