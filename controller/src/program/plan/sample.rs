//! One segment → IK along it (keep configuration), the check (reach, joint limits,
//! workspace, singularities, speeds), its velocity profile and its set-points. Every
//! segment takes its samples from the plan's budgets before it allocates them.

use nalgebra::{Translation3, Vector3};
use zenarm_kinematics::singularity::{SingularityKind, SingularityThresholds};
use zenarm_kinematics::{Pose, RobotModel};

use super::interpret::{Seg, St, inside, mm};
use super::types::*;
use crate::AXES;
use crate::motion::JointMove;
use crate::program::path::slerp;

/// Most set-points of a plan, whatever the control period: with [`Limits::max_duration_s`]
/// it bounds a plan's memory (a sample is ~140 bytes: 600 000 are ~84 MB).
pub const MAX_PLAN_SAMPLES: usize = 600_000;

/// Most geometric samples of a program's Cartesian paths (each is solved by the IK in the
/// check): 1 000 000 bound the check's work (~2 s of closed-form IK) and memory.
pub const MAX_PATH_SAMPLES: usize = 1_000_000;

/// What a plan may still take.
pub(super) struct Budget {
    pub(super) samples_left: usize,
    pub(super) path_left: usize,
    pub(super) exceeded: bool,
}

/// Everything a segment appends to the plan.
pub(super) struct Out<'a> {
    pub(super) samples: &'a mut Vec<Sample>,
    pub(super) segments: &'a mut Vec<SegmentInfo>,
    pub(super) problems: &'a mut Vec<Problem>,
    pub(super) notes: &'a mut Vec<Problem>,
    pub(super) budget: &'a mut Budget,
    pub(super) max_duration_s: f64,
}

impl Out<'_> {
    fn problem(&mut self, line: usize, col: usize, kind: ProblemKind, message: String) {
        self.problems.push(Problem::new(line, col, kind, message));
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

pub(super) fn run_segment(s: Seg, st: &mut St, ctx: &Context, ik: &mut dyn PathIk, out: &mut Out) {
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
                out.notes.push(Problem::new(
                    line,
                    col,
                    ProblemKind::Speed,
                    format!("slowed to {:.0} mm/s by joint {}'s speed limit", v * 1e3, i + 1),
                ));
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
