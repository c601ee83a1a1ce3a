//! The planner: a parsed program → segments with geometry → IK along each path (keep
//! configuration) → the check (reach, joint limits, workspace, singularities, speeds) →
//! a time-parameterised list of set-points every `dt` (flange poses for Cartesian
//! segments, joints for joint moves), ready for the remote-IK pipeline.
//!
//! # Velocity along a Cartesian path
//! On geometric samples sₖ (≤ 1 mm and ≤ 1° apart) the speed limit is
//! v̄(sₖ) = min(F, v_max, ω_max/|dθ/ds|, minᵢ 0.95 q̇ᵢ,max/|dqᵢ/ds|, √(a_max κ), √(8 CE/κ)/Δt);
//! a forward pass vₖ₊₁ ≤ √(vₖ² + 2 a_max Δs) and a backward pass from rest give the
//! profile (rest to rest per block; a spline is one block), and within each sample
//! interval the acceleration is constant, so s(t) is exact between samples.

use nalgebra::{Rotation3, Translation3, Vector3};
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, Rejection};
use zenarm_kinematics::rotation::{EulerZyx, euler_zyx_to_rotation, rot_y, rot_z, rotation_to_euler_zyx};
use zenarm_kinematics::singularity::{SingularityKind, SingularityThresholds};
use zenarm_kinematics::{Pose, RobotModel};

use super::gcode::{Block, Boundary, CartWords, Command, Plane, Program};
use super::path::{End, Geometry, Spline, slerp};
use crate::AXES;
use crate::motion::JointMove;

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
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}, column {}: {}", self.line, self.col, self.message)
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
    fn at_rest_of_path(line: usize, kind: SegmentKind, first: usize, len: usize, dt: f64) -> Self {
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

fn rad_of_deg(v: f64) -> f64 {
    v.to_radians()
}

fn abc_rotation(abc: [f64; 3]) -> Rotation3<f64> {
    euler_zyx_to_rotation(EulerZyx { alpha: rad_of_deg(abc[2]), beta: rad_of_deg(abc[1]), gamma: rad_of_deg(abc[0]) })
}

fn rotation_abc(r: &Rotation3<f64>) -> [f64; 3] {
    let e = rotation_to_euler_zyx(r).first;
    [e.gamma.to_degrees(), e.beta.to_degrees(), e.alpha.to_degrees()]
}

/// Interpreter state.
struct St {
    abs: bool,
    plane: Plane,
    frame: Pose,
    tool: Pose,
    feed_mm_s: f64,
    /// TCP pose, base frame.
    tcp: Pose,
    q: [f64; AXES],
    ws: Option<([f64; 3], [f64; 3])>,
    spline: Option<SplineBuild>,
}

struct SplineBuild {
    line: usize,
    col: usize,
    ce_mm: f64,
    start: Boundary,
    points: Vec<Vector3<f64>>,
    feed_mm_s: f64,
}

/// A segment before time parameterisation.
enum Seg {
    Cart {
        line: usize,
        col: usize,
        kind: SegmentKind,
        geo: Geometry,
        r0: Rotation3<f64>,
        r1: Rotation3<f64>,
        feed_mm_s: f64,
        ce_mm: Option<f64>,
        seg: u32,
    },
    Joint {
        line: usize,
        col: usize,
        q1: [f64; AXES],
        fraction: f64,
    },
    JointToPose {
        line: usize,
        col: usize,
        tcp: Pose,
        fraction: f64,
    },
    Dwell {
        line: usize,
        seconds: f64,
    },
}

/// Plans and checks a program. `Err` lists every problem found, each with its line.
pub fn plan(program: &Program, ctx: &Context, ik: &mut dyn PathIk) -> Result<Plan, Vec<Problem>> {
    let model = ctx.model;
    let lim = &ctx.limits;
    let Ok(flange0) = model.fk(&ctx.start) else {
        return Err(vec![Problem {
            line: 1,
            col: 1,
            kind: ProblemKind::Geometry,
            message: "the start joints have no forward kinematics".into(),
        }]);
    };
    let mut st = St {
        abs: true,
        plane: Plane::Xy,
        frame: Pose::identity(),
        tool: Pose::identity(),
        feed_mm_s: 100.0,
        tcp: flange0,
        q: ctx.start,
        ws: None,
        spline: None,
    };
    let mut problems = Vec::new();
    let mut notes = Vec::new();
    let mut samples: Vec<Sample> = Vec::new();
    let mut segments: Vec<SegmentInfo> = Vec::new();
    // Both budgets are checked before a segment allocates anything: a feed of 0.001 mm/min
    // or an hour's dwell is refused by its size, not found out by running out of memory.
    let max_samples = ((lim.max_duration_s / lim.dt).max(0.0) as usize).min(MAX_PLAN_SAMPLES);
    let mut budget = Budget { samples_left: max_samples, path_left: MAX_PATH_SAMPLES, exceeded: false };
    'blocks: for b in &program.blocks {
        for c in &b.commands {
            let segs = match interpret(b, c, &mut st, model, lim) {
                Ok(s) => s,
                Err(p) => {
                    problems.push(p);
                    continue;
                }
            };
            for s in segs {
                let mut out = Out {
                    samples: &mut samples,
                    segments: &mut segments,
                    problems: &mut problems,
                    notes: &mut notes,
                    budget: &mut budget,
                    max_duration_s: lim.max_duration_s.min(max_samples as f64 * lim.dt),
                };
                run_segment(s, &mut st, ctx, ik, &mut out);
                if budget.exceeded {
                    break 'blocks; // reported once, with its line: the rest is not planned
                }
            }
        }
    }
    if !problems.is_empty() {
        problems.sort_by_key(|p| (p.line, p.col));
        return Err(problems);
    }
    Ok(Plan { dt: lim.dt, samples, segments, notes, end_joints: st.q })
}

fn geo_err(b: &Block, msg: impl Into<String>) -> Problem {
    Problem { line: b.line, col: b.col, kind: ProblemKind::Geometry, message: msg.into() }
}

/// The program-frame target of Cartesian words from the current pose.
fn target(st: &St, to: &CartWords) -> (Vector3<f64>, Rotation3<f64>) {
    let cur = st.frame.inverse() * st.tcp;
    let p = cur.translation.vector * 1e3;
    let mut xyz = [p.x, p.y, p.z];
    for i in 0..3 {
        if let Some(v) = to.xyz[i] {
            xyz[i] = if st.abs { v } else { xyz[i] + v };
        }
    }
    let rot = if to.abc.iter().all(Option::is_none) {
        cur.rotation
    } else {
        let mut abc = rotation_abc(&cur.rotation);
        for i in 0..3 {
            if let Some(v) = to.abc[i] {
                abc[i] = if st.abs { v } else { abc[i] + v };
            }
        }
        abc_rotation(abc)
    };
    let base = st.frame * Pose::from_parts(Translation3::new(xyz[0] * 1e-3, xyz[1] * 1e-3, xyz[2] * 1e-3), rot);
    (base.translation.vector, base.rotation)
}

fn interpret(b: &Block, c: &Command, st: &mut St, model: &RobotModel, lim: &Limits) -> Result<Vec<Seg>, Problem> {
    let (line, col) = (b.line, b.col);
    Ok(match c {
        Command::Feed(f) => {
            let v = f / 60.0;
            if v > lim.tcp_speed_max_mm_s {
                return Err(Problem {
                    line,
                    col,
                    kind: ProblemKind::Speed,
                    message: format!(
                        "F{f} ({v:.0} mm/s) is above the robot's TCP speed limit of {:.0} mm/s",
                        lim.tcp_speed_max_mm_s
                    ),
                });
            }
            st.feed_mm_s = v;
            if let Some(s) = &mut st.spline {
                s.feed_mm_s = v;
            }
            vec![]
        }
        Command::Absolute(a) => {
            st.abs = *a;
            vec![]
        }
        Command::SelectPlane(p) => {
            st.plane = *p;
            vec![]
        }
        Command::Frame { xyz, abc } => {
            st.frame =
                Pose::from_parts(Translation3::new(xyz[0] * 1e-3, xyz[1] * 1e-3, xyz[2] * 1e-3), abc_rotation(*abc));
            vec![]
        }
        Command::Tool { d, angles } => {
            let r = rot_z(rad_of_deg(angles[0])) * rot_y(rad_of_deg(angles[1])) * rot_z(rad_of_deg(angles[2]));
            let tool = Pose::from_parts(Translation3::new(d[0] * 1e-3, d[1] * 1e-3, d[2] * 1e-3), r);
            let flange = st.tcp * st.tool.inverse();
            st.tool = tool;
            st.tcp = flange * tool;
            vec![]
        }
        Command::Workspace { a, b } => {
            st.ws = Some((*a, *b));
            vec![]
        }
        Command::Dwell(s) => vec![Seg::Dwell { line, seconds: *s }],
        Command::End => vec![],
        Command::Linear { rapid, to, seg } => {
            let (p1, r1) = target(st, to);
            let (p0, r0) = (st.tcp.translation.vector, st.tcp.rotation);
            let feed = if *rapid { lim.tcp_speed_max_mm_s } else { st.feed_mm_s };
            st.tcp = Pose::from_parts(Translation3::from(p1), r1);
            vec![Seg::Cart {
                line,
                col,
                kind: SegmentKind::Line,
                geo: Geometry::Line { p0, p1 },
                r0,
                r1,
                feed_mm_s: feed,
                ce_mm: None,
                seg: *seg,
            }]
        }
        Command::JointMove { rapid, q } => {
            let mut q1 = st.q;
            for i in 0..AXES {
                if let Some(v) = q[i] {
                    q1[i] = if st.abs { rad_of_deg(v) } else { q1[i] + rad_of_deg(v) };
                }
            }
            if let Some(k) = model.first_limit_violation(&q1) {
                let l = &model.joints()[k].limits;
                return Err(Problem {
                    line,
                    col,
                    kind: ProblemKind::JointLimit,
                    message: format!(
                        "Q{} = {:.2}° is outside joint {}'s range [{:.1}°, {:.1}°]",
                        k + 1,
                        q1[k].to_degrees(),
                        k + 1,
                        l.min.to_degrees(),
                        l.max.to_degrees()
                    ),
                });
            }
            let fraction = if *rapid { 1.0 } else { lim.joint_feed };
            vec![Seg::Joint { line, col, q1, fraction }]
        }
        Command::JointToPose { rapid, to } => {
            let (p1, r1) = target(st, to);
            let fraction = if *rapid { 1.0 } else { lim.joint_feed };
            let tcp = Pose::from_parts(Translation3::from(p1), r1);
            st.tcp = tcp;
            vec![Seg::JointToPose { line, col, tcp, fraction }]
        }
        Command::Arc { clockwise, plane, to, centre, turns_deg } => {
            let (u, v) = match plane {
                Plane::Xy => (0, 1),
                Plane::Zx => (2, 0),
                Plane::Yz => (1, 2),
            };
            let n = 3 - u - v;
            let cur = st.frame.inverse() * st.tcp;
            let s = cur.translation.vector * 1e3;
            let (p1b, r1) = target(st, to);
            let e = (st.frame.inverse() * Pose::from_parts(Translation3::from(p1b), r1)).translation.vector * 1e3;
            let mut cen = s;
            cen[u] += centre[u].unwrap_or(0.0);
            cen[v] += centre[v].unwrap_or(0.0);
            let r0 = ((s[u] - cen[u]).powi(2) + (s[v] - cen[v]).powi(2)).sqrt();
            if r0 < 1e-3 {
                return Err(geo_err(b, "the arc's centre is at its start: the radius is zero"));
            }
            let a0 = (s[v] - cen[v]).atan2(s[u] - cen[u]);
            let sign = if *clockwise { -1.0 } else { 1.0 };
            let (sweep, end) = match turns_deg {
                Some(h) => {
                    let sw = sign * rad_of_deg(*h);
                    let mut end = e;
                    end[u] = cen[u] + r0 * (a0 + sw).cos();
                    end[v] = cen[v] + r0 * (a0 + sw).sin();
                    (sw, end)
                }
                None => {
                    let r1 = ((e[u] - cen[u]).powi(2) + (e[v] - cen[v]).powi(2)).sqrt();
                    if (r1 - r0).abs() > (0.01f64).max(1e-4 * r0) {
                        return Err(geo_err(
                            b,
                            format!(
                                "the end point is not on the arc: {r0:.3} mm from the centre at the start, {r1:.3} mm at the end"
                            ),
                        ));
                    }
                    let a1 = (e[v] - cen[v]).atan2(e[u] - cen[u]);
                    let mut sw = (sign * (a1 - a0)).rem_euclid(std::f64::consts::TAU);
                    if sw < 1e-9 {
                        sw = std::f64::consts::TAU; // end = start: a full circle
                    }
                    (sign * sw, e)
                }
            };
            let mut eu = Vector3::zeros();
            eu[u] = 1.0;
            let mut ev = Vector3::zeros();
            ev[v] = 1.0;
            let rot = st.frame.rotation;
            let h = (end[n] - s[n]) * 1e-3;
            let centre_base = (st.frame * nalgebra::Point3::from(cen * 1e-3)).coords;
            let geo = Geometry::arc(st.tcp.translation.vector, centre_base, rot * eu, rot * ev, sweep, h);
            let r0rot = st.tcp.rotation;
            let end_base = st.frame * nalgebra::Point3::from(end * 1e-3);
            st.tcp = Pose::from_parts(Translation3::from(end_base.coords), r1);
            let kind = if h.abs() > 1e-9 { SegmentKind::Helix } else { SegmentKind::Arc };
            vec![Seg::Cart { line, col, kind, geo, r0: r0rot, r1, feed_mm_s: st.feed_mm_s, ce_mm: None, seg: 1 }]
        }
        Command::ArcVia { to, via } => {
            let cur = st.frame.inverse() * st.tcp;
            let s = cur.translation.vector * 1e3;
            let mut vp = s;
            for i in 0..3 {
                if let Some(x) = via[i] {
                    vp[i] = if st.abs { x } else { s[i] + x };
                }
            }
            let (p1, r1) = target(st, to);
            let vb = (st.frame * nalgebra::Point3::from(vp * 1e-3)).coords;
            let Some(geo) = Geometry::circle_through(st.tcp.translation.vector, vb, p1) else {
                return Err(geo_err(
                    b,
                    "start, via point and end are on one line (or coincide): no circle through them",
                ));
            };
            let r0 = st.tcp.rotation;
            st.tcp = Pose::from_parts(Translation3::from(p1), r1);
            vec![Seg::Cart {
                line,
                col,
                kind: SegmentKind::Arc,
                geo,
                r0,
                r1,
                feed_mm_s: st.feed_mm_s,
                ce_mm: None,
                seg: 1,
            }]
        }
        Command::SplineStart { chord_error_mm, boundary } => {
            st.spline = Some(SplineBuild {
                line,
                col,
                ce_mm: *chord_error_mm,
                start: *boundary,
                points: vec![st.tcp.translation.vector],
                feed_mm_s: st.feed_mm_s,
            });
            vec![]
        }
        Command::SplinePoint { to } => {
            let (p, r) = target(st, to);
            st.tcp = Pose::from_parts(Translation3::from(p), r);
            if let Some(s) = &mut st.spline {
                if s.points.len() >= MAX_SPLINE_POINTS {
                    return Err(Problem {
                        line,
                        col,
                        kind: ProblemKind::TooLong,
                        message: format!(
                            "the spline of line {} has more than {MAX_SPLINE_POINTS} points (MAX_SPLINE_POINTS): split it",
                            s.line
                        ),
                    });
                }
                s.points.push(p);
            }
            vec![]
        }
        Command::SplineEnd { boundary } => {
            let Some(sb) = st.spline.take() else { return Ok(vec![]) };
            let end_of = |bc: &Boundary| match bc {
                Boundary::Natural => End::Natural,
                Boundary::Tangent(t) => {
                    let v = st.frame.rotation * Vector3::new(t[0], t[1], t[2]);
                    End::Tangent(v.normalize())
                }
            };
            let Some(sp) = Spline::fit(&sb.points, end_of(&sb.start), end_of(boundary)) else {
                return Err(Problem {
                    line: sb.line,
                    col: sb.col,
                    kind: ProblemKind::Geometry,
                    message: "the spline needs at least one point other than its start".into(),
                });
            };
            let r = st.tcp.rotation;
            vec![Seg::Cart {
                line: sb.line,
                col: sb.col,
                kind: SegmentKind::Spline,
                geo: Geometry::Spline(sp),
                r0: r,
                r1: r,
                feed_mm_s: sb.feed_mm_s,
                ce_mm: Some(sb.ce_mm),
                seg: 1,
            }]
        }
    })
}

fn mm(p: &Vector3<f64>) -> String {
    format!("({:.1}, {:.1}, {:.1}) mm", p.x * 1e3, p.y * 1e3, p.z * 1e3)
}

fn inside(ws: &([f64; 3], [f64; 3]), p: &Vector3<f64>) -> bool {
    (0..3).all(|i| p[i] * 1e3 >= ws.0[i] - 1e-6 && p[i] * 1e3 <= ws.1[i] + 1e-6)
}

/// Most set-points of a plan, whatever the control period: with [`Limits::max_duration_s`]
/// it bounds a plan's memory (a sample is ~140 bytes: 600 000 are ~84 MB).
pub const MAX_PLAN_SAMPLES: usize = 600_000;

/// Most geometric samples of a program's Cartesian paths (each is solved by the IK in the
/// check): 1 000 000 bound the check's work (~2 s of closed-form IK) and memory.
pub const MAX_PATH_SAMPLES: usize = 1_000_000;

/// Most points of one spline (G801 … G802): the fit is O(n), its arc-length table 64 n.
pub const MAX_SPLINE_POINTS: usize = 10_000;

/// What a plan may still take.
struct Budget {
    samples_left: usize,
    path_left: usize,
    exceeded: bool,
}

/// Everything a segment appends to the plan.
struct Out<'a> {
    samples: &'a mut Vec<Sample>,
    segments: &'a mut Vec<SegmentInfo>,
    problems: &'a mut Vec<Problem>,
    notes: &'a mut Vec<Problem>,
    budget: &'a mut Budget,
    max_duration_s: f64,
}

impl Out<'_> {
    fn problem(&mut self, line: usize, col: usize, kind: ProblemKind, message: String) {
        self.problems.push(Problem { line, col, kind, message });
    }

    /// Takes `n` set-points (of `seconds`) from the budget, or reports the program too long
    /// at this line (once) and takes nothing.
    fn take_samples(&mut self, n: f64, seconds: f64, line: usize, col: usize) -> bool {
        if n.is_finite() && n >= 0.0 && n <= self.budget.samples_left as f64 {
            self.budget.samples_left -= n as usize;
            return true;
        }
        self.budget.exceeded = true;
        self.problem(
            line,
            col,
            ProblemKind::TooLong,
            format!(
                "this block takes {}: the program would run longer than {:.0} s by here (MAX_MOTION_S, MAX_PLAN_SAMPLES); raise the feed or split the program",
                human_seconds(seconds),
                self.max_duration_s,
            ),
        );
        false
    }

    /// Takes `n` geometric samples from the check's budget, or reports the path too long.
    fn take_path(&mut self, n: usize, line: usize, col: usize) -> bool {
        if n <= self.budget.path_left {
            self.budget.path_left -= n;
            return true;
        }
        self.budget.exceeded = true;
        self.problem(
            line,
            col,
            ProblemKind::TooLong,
            format!("the program's paths are too long to check by here (more than {MAX_PATH_SAMPLES} samples, MAX_PATH_SAMPLES): split it"),
        );
        false
    }
}

fn human_seconds(s: f64) -> String {
    if !s.is_finite() {
        "forever".into()
    } else if s >= 3600.0 {
        format!("{:.1} h", s / 3600.0)
    } else {
        format!("{s:.1} s")
    }
}

fn reach_problem(
    model: &RobotModel,
    r: Reach,
    at: &Vector3<f64>,
    last: &[f64; AXES],
    th: &SingularityThresholds,
) -> (ProblemKind, String) {
    match r {
        Reach::OutOfReach(_) => (ProblemKind::Unreachable, format!("{} {}", mm(at), r.why())),
        Reach::JointLimits => (ProblemKind::JointLimit, format!("{} {}", mm(at), r.why())),
        Reach::ConfigurationChange => {
            let kind = model.singularities(last, th).ok().map(|r| {
                let m = [
                    (r.wrist / th.wrist, "wrist"),
                    (r.elbow / th.elbow, "elbow"),
                    (r.shoulder_m / th.shoulder_m, "shoulder"),
                ];
                m.iter().copied().fold((f64::INFINITY, "a"), |a, b| if b.0 < a.0 { b } else { a }).1
            });
            (
                ProblemKind::Singularity,
                format!(
                    "the path crosses a {} singularity near {}: the arm would have to change its configuration",
                    kind.unwrap_or("a"),
                    mm(at)
                ),
            )
        }
        Reach::Failed | Reach::Solved(_) => (ProblemKind::Ik, format!("no IK solution at {}", mm(at))),
    }
}

fn run_segment(s: Seg, st: &mut St, ctx: &Context, ik: &mut dyn PathIk, out: &mut Out) {
    let (model, lim) = (ctx.model, &ctx.limits);
    let dt = lim.dt;
    let tool_inv = st.tool.inverse();
    let spaces: Vec<([f64; 3], [f64; 3], &str)> = st
        .ws
        .iter()
        .map(|w| (w.0, w.1, "WS_MAIN_DEF"))
        .chain(ctx.workspace_mm.iter().map(|w| (w.0, w.1, "the controller's workspace")))
        .collect();
    match s {
        Seg::Dwell { line, seconds } => {
            if !out.take_samples((seconds / dt).round(), seconds, line, 1) {
                return;
            }
            let n = (seconds / dt).round() as usize;
            let tcp = model.fk(&st.q).map(|p| (p * st.tool).translation.vector).unwrap_or_default();
            let seg = out.segments.len() as u32;
            let first = out.samples.len();
            out.samples.extend((0..n).map(|_| Sample { segment: seg, target: Target::Joints(st.q), tcp }));
            out.segments.push(SegmentInfo::at_rest_of_path(line, SegmentKind::Dwell, first, n, dt));
        }
        Seg::JointToPose { line, col, tcp, fraction } => {
            let flange = tcp * tool_inv;
            match ik.solve_path(&[flange], &st.q) {
                Ok(r) => match r.first() {
                    Some(Reach::Solved(q1)) => {
                        run_segment(Seg::Joint { line, col, q1: *q1, fraction }, st, ctx, ik, out)
                    }
                    Some(x) => {
                        let (k, m) = reach_problem(model, *x, &tcp.translation.vector, &st.q, &lim.singularity);
                        out.problem(line, col, k, m);
                    }
                    None => out.problem(line, col, ProblemKind::Ik, "the IK gave no answer".into()),
                },
                Err(e) => out.problem(line, col, ProblemKind::Ik, format!("the IK could not be asked: {e}")),
            }
        }
        Seg::Joint { line, col, q1, fraction } => {
            let q0 = st.q;
            // Synchronised trapezoid, slowed as a whole until the TCP stays under the cap (T1).
            let tcp_of = |q: &[f64; AXES]| model.fk(q).map(|p| (p * st.tool).translation.vector).unwrap_or_default();
            let v = lim.joint_speed.map(|v| v * fraction);
            let m = JointMove::plan_capped(q0, q1, v, lim.joint_accel, 0, lim.tcp_speed_cap_mm_s * 1e-3, tcp_of);
            if !out.take_samples((m.duration() / dt).ceil().max(1.0), m.duration(), line, col) {
                return;
            }
            let n = (m.duration() / dt).ceil().max(1.0) as usize;
            let planned: Vec<[f64; AXES]> =
                (1..=n).map(|k| if k == n { q1 } else { m.sample((k as f64 * dt * 1e9) as u64).0 }).collect();
            let seg = out.segments.len() as u32;
            let first = out.samples.len();
            let mut reported = false;
            for q in &planned {
                let tcp = tcp_of(q);
                if !reported {
                    if let Some(w) = spaces.iter().find(|w| !inside(&(w.0, w.1), &tcp)) {
                        out.problem(
                            line,
                            col,
                            ProblemKind::Workspace,
                            format!("the joint move leaves {} at {}", w.2, mm(&tcp)),
                        );
                        reported = true;
                    }
                }
                out.samples.push(Sample { segment: seg, target: Target::Joints(*q), tcp });
            }
            let n = planned.len();
            out.segments.push(SegmentInfo::at_rest_of_path(line, SegmentKind::Joint, first, n, dt));
            st.q = q1;
        }
        Seg::Cart { line, col, kind, geo, r0, r1, feed_mm_s, ce_mm, seg } => {
            let len = geo.length();
            let theta = (r0.transpose() * r1).angle();
            if len < 1e-7 && theta < 1e-7 {
                return;
            }
            // The path parameter σ: the length, or for a pure reorientation the angle on a
            // 100 mm lever.
            const LEVER: f64 = 0.1;
            let sigma = if len >= 1e-7 { len } else { theta * LEVER };
            let n = ((len / 1e-3).ceil().max((theta / 1f64.to_radians()).ceil()).max(8.0) as usize
                * seg.max(1) as usize)
                .min(200_000);
            if !out.take_path(n + 1, line, col) {
                return;
            }
            let pose_at = |f: f64| Pose::from_parts(Translation3::from(geo.at(f)), slerp(&r0, &r1, f));
            let tcps: Vec<Pose> = (0..=n).map(|k| pose_at(k as f64 / n as f64)).collect();
            let flanges: Vec<Pose> = tcps[1..].iter().map(|p| p * tool_inv).collect();
            let reach = match ik.solve_path(&flanges, &st.q) {
                Ok(r) if r.len() == flanges.len() => r,
                Ok(_) => {
                    out.problem(line, col, ProblemKind::Ik, "the IK answered for fewer poses than asked".into());
                    return;
                }
                Err(e) => {
                    out.problem(line, col, ProblemKind::Ik, format!("the IK could not be asked: {e}"));
                    return;
                }
            };
            let mut qs = vec![st.q];
            for (k, r) in reach.iter().enumerate() {
                match r {
                    Reach::Solved(q) => qs.push(*q),
                    x => {
                        let (kind, m) = reach_problem(
                            model,
                            *x,
                            &tcps[k + 1].translation.vector,
                            &qs[qs.len() - 1],
                            &lim.singularity,
                        );
                        out.problem(line, col, kind, m);
                        // Carry on from the block's end as if it had been reached.
                        if let Some(Reach::Solved(q)) = reach.iter().rev().find(|r| matches!(r, Reach::Solved(_))) {
                            st.q = *q;
                        }
                        return;
                    }
                }
            }
            // Workspace and singularities on the geometric samples.
            let mut bad = false;
            for (k, p) in tcps.iter().enumerate() {
                let x = p.translation.vector;
                if let Some(w) = spaces.iter().find(|w| !inside(&(w.0, w.1), &x)) {
                    out.problem(line, col, ProblemKind::Workspace, format!("the path leaves {} at {}", w.2, mm(&x)));
                    bad = true;
                    break;
                }
                if let Ok(r) = model.singularities(&qs[k], &lim.singularity) {
                    if let Some(kind) = r.kinds.first() {
                        let name = match kind {
                            SingularityKind::Wrist => "wrist",
                            SingularityKind::Elbow => "elbow",
                            SingularityKind::Shoulder => "shoulder",
                        };
                        // The start may sit on one (e.g. after homing): only the path's own points count.
                        if k > 0 {
                            out.problem(
                                line,
                                col,
                                ProblemKind::Singularity,
                                format!("the path passes through a {name} singularity at {}", mm(&x)),
                            );
                            bad = true;
                            break;
                        }
                    }
                }
            }
            if bad {
                st.q = qs[qs.len() - 1];
                return;
            }
            // Speed limits per interval.
            let ds = sigma / n as f64;
            let cap = feed_mm_s.min(lim.tcp_speed_cap_mm_s) * 1e-3;
            let base = if len >= 1e-7 { cap } else { f64::INFINITY };
            let w_max = lim.rot_speed_deg_s.to_radians();
            let a_max = lim.tcp_accel_mm_s2 * 1e-3;
            let mut vlim = vec![0.0; n];
            let mut joint_bound: Option<(usize, f64)> = None;
            for k in 0..n {
                let mut v = base;
                if theta > 0.0 {
                    v = v.min(w_max * sigma / theta);
                }
                for i in 0..AXES {
                    let dq = (qs[k + 1][i] - qs[k][i]).abs();
                    if dq > 1e-12 {
                        let vj = 0.95 * lim.joint_speed[i] * ds / dq;
                        if vj < v {
                            v = vj;
                            if vj < cap && joint_bound.is_none_or(|(_, b)| vj < b) {
                                joint_bound = Some((i, vj));
                            }
                        }
                    }
                }
                let kappa = geo.curvature((k as f64 + 0.5) / n as f64);
                if kappa > 1e-9 {
                    v = v.min((a_max / kappa).sqrt());
                    if let Some(ce) = ce_mm {
                        v = v.min((8.0 * ce * 1e-3 / kappa).sqrt() / dt);
                    }
                }
                vlim[k] = v;
            }
            if let Some((i, v)) = joint_bound {
                if v < 1e-3 {
                    out.problem(
                        line,
                        col,
                        ProblemKind::Singularity,
                        format!(
                            "joint {} would need the TCP below 1 mm/s here (near a singularity): move around it",
                            i + 1
                        ),
                    );
                    st.q = qs[n];
                    return;
                }
                out.notes.push(Problem {
                    line,
                    col,
                    kind: ProblemKind::Speed,
                    message: format!("slowed to {:.0} mm/s by joint {}'s speed limit", v * 1e3, i + 1),
                });
            }
            // Forward and backward passes (rest to rest).
            let mut v = vec![0.0; n + 1];
            for k in 0..n {
                v[k + 1] = vlim[k].min((v[k] * v[k] + 2.0 * a_max * ds).sqrt());
                if k + 1 < n {
                    v[k + 1] = v[k + 1].min(vlim[k + 1]);
                }
            }
            v[n] = 0.0;
            for k in (0..n).rev() {
                v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * a_max * ds).sqrt());
            }
            // Times of the nodes, then samples every dt with constant acceleration per interval.
            let mut t = vec![0.0; n + 1];
            for k in 0..n {
                let sum = v[k] + v[k + 1];
                t[k + 1] = t[k] + if sum > 1e-12 { 2.0 * ds / sum } else { (2.0 * ds / a_max).sqrt() };
            }
            let total = t[n];
            if !out.take_samples((total / dt).ceil().max(1.0), total, line, col) {
                st.q = qs[n];
                return;
            }
            let steps = (total / dt).ceil().max(1.0) as usize;
            let segi = out.segments.len() as u32;
            let first = out.samples.len();
            let mut k = 0;
            let mut peak: f64 = 0.0;
            for j in 1..=steps {
                let tj = (j as f64 * dt).min(total);
                while k + 1 < n && t[k + 1] < tj {
                    k += 1;
                }
                let tau = tj - t[k];
                let h = t[k + 1] - t[k];
                let acc = if h > 0.0 { (v[k + 1] - v[k]) / h } else { 0.0 };
                let sk = (k as f64 * ds + v[k] * tau + 0.5 * acc * tau * tau).clamp(k as f64 * ds, (k + 1) as f64 * ds);
                let f = if j == steps { 1.0 } else { sk / sigma };
                peak = peak.max(v[k] + acc * tau);
                let p = pose_at(f);
                out.samples.push(Sample {
                    segment: segi,
                    target: Target::Flange(p * tool_inv),
                    tcp: p.translation.vector,
                });
            }
            let peak_mm_s = if len >= 1e-7 { peak * 1e3 } else { 0.0 };
            out.segments.push(SegmentInfo {
                line,
                kind,
                first,
                len: steps,
                length_mm: len * 1e3,
                duration_s: steps as f64 * dt,
                peak_speed_mm_s: peak_mm_s,
                chord_error_mm: ce_mm,
            });
            st.q = qs[n];
        }
    }
}
