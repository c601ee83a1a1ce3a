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
//!
//! | module | what |
//! |---|---|
//! | this file | [`check`] and [`plan`]: blocks → segments → set-points, within the budgets |
//! | `types` | the plan's types: the limits, targets, samples, segments, problems, the context |
//! | `interpret` | the interpreter: one G-code command and the modal state → segments with their geometry |
//! | `sample` | one segment → IK along it, the check, its velocity profile and its set-points, each bounded before it allocates |

use zenarm_kinematics::Pose;

use super::gcode::{Block, CartWords, Command, Plane, Program};
mod interpret;
mod sample;
mod types;

pub use interpret::MAX_SPLINE_POINTS;
use interpret::{St, interpret};
use sample::{Budget, Out, run_segment};
pub use sample::{MAX_PATH_SAMPLES, MAX_PLAN_SAMPLES};
pub use types::*;

/// Parses a program's text with recovery ([`Program::parse_recovering`]), plans and checks
/// it: `Err` lists every problem, syntax and geometry alike, in line order. A line that
/// did not parse is skipped for the geometry; the problems that may only follow from it
/// (or from an earlier problem) carry [`Problem::knock_on_of`].
pub fn check(text: &str, ctx: &Context, ik: &mut dyn PathIk) -> Result<Plan, Vec<Problem>> {
    let parsed = Program::parse_recovering(text);
    let skipped: Vec<usize> = parsed.errors.iter().map(|e| e.line).collect();
    let syntax: Vec<Problem> = parsed.errors.into_iter().map(Problem::syntax).collect();
    match (plan_after(&parsed.program, &skipped, ctx, ik), syntax.is_empty()) {
        (Ok(p), true) => Ok(p),
        (Ok(_), false) => Err(syntax),
        (Err(mut problems), _) => {
            problems.extend(syntax);
            problems.sort_by_key(|p| (p.line, p.knock_on_of.is_some(), p.col));
            Err(problems)
        }
    }
}

/// Plans and checks a parsed program. `Err` lists every problem found, each with its line.
pub fn plan(program: &Program, ctx: &Context, ik: &mut dyn PathIk) -> Result<Plan, Vec<Problem>> {
    plan_after(program, &[], ctx, ik)
}

/// Whether a block, once run without a problem, leaves the pose independent of where it
/// started: an absolute Cartesian move with all six coordinates, or all six joints.
fn fixes_pose(b: &Block, abs: bool) -> bool {
    let full = |w: &CartWords| w.xyz.iter().chain(&w.abc).all(Option::is_some);
    abs && b.commands.iter().any(|c| match c {
        Command::Linear { to, .. } | Command::JointToPose { to, .. } => full(to),
        Command::Arc { to, .. } | Command::ArcVia { to, .. } => full(to),
        Command::JointMove { q, .. } => q.iter().all(Option::is_some),
        _ => false,
    })
}

/// [`plan`] of a program whose lines `skipped` did not parse.
fn plan_after(program: &Program, skipped: &[usize], ctx: &Context, ik: &mut dyn PathIk) -> Result<Plan, Vec<Problem>> {
    let model = ctx.model;
    let lim = &ctx.limits;
    let Ok(flange0) = model.fk(&ctx.start) else {
        return Err(vec![Problem::new(1, 1, ProblemKind::Geometry, "the start joints have no forward kinematics")]);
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
    // The line whose problem the current state may carry (see Problem::knock_on_of).
    let mut taint: Option<usize> = None;
    let mut skips = skipped.iter().copied().peekable();
    'blocks: for b in &program.blocks {
        while let Some(l) = skips.next_if(|&l| l < b.line) {
            taint = taint.or(Some(l));
        }
        let before = problems.len();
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
                    mark_knock_on(&mut problems[before..], taint);
                    break 'blocks; // reported once, with its line: the rest is not planned
                }
            }
        }
        let found = problems[before..].iter().any(|p| p.kind.leaves_pose_in_question());
        if taint.is_some() && fixes_pose(b, st.abs) {
            // A target written out in full is the block's own: a joint target outside the
            // limits, or an end out of reach, is a problem wherever the block started.
            let joint_target = b.commands.iter().any(|c| matches!(c, Command::JointMove { .. }));
            let end = ik.solve_path(&[st.tcp * st.tool.inverse()], &st.q).ok();
            let end_out_of_reach = matches!(end.as_deref(), Some([Reach::OutOfReach(_)]));
            for p in &mut problems[before..] {
                let own = (p.kind == ProblemKind::JointLimit && joint_target)
                    || (p.kind == ProblemKind::Unreachable && end_out_of_reach);
                if !own {
                    mark_knock_on(std::slice::from_mut(p), taint);
                }
            }
        } else {
            mark_knock_on(&mut problems[before..], taint);
        }
        if found {
            taint = taint.or(Some(b.line));
        } else if fixes_pose(b, st.abs) {
            taint = None;
        }
    }
    if problems.is_empty() && samples.is_empty() {
        let line = program.blocks.first().map_or(1, |b| b.line);
        problems.push(Problem {
            knock_on_of: skipped.first().copied(),
            ..Problem::new(
                line,
                1,
                ProblemKind::Empty,
                "the program has nothing to run: no block moves the robot or waits",
            )
        });
    }
    if !problems.is_empty() {
        problems.sort_by_key(|p| (p.line, p.knock_on_of.is_some(), p.col));
        return Err(problems);
    }
    Ok(Plan { dt: lim.dt, samples, segments, notes, end_joints: st.q })
}
