//! Programs in the controller node (`docs/programs.md`): `cmd/program` parses a G-code
//! program, plans it and checks every sample through the selected kinematics node, and —
//! only when the check passes — runs it through the remote-IK pipeline; the feed hold
//! (`cmd/pause`, `cmd/resume`, `cmd/abort`) acts on it; `program` reports its progress.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use zenarm_controller::group::GroupState;
use zenarm_controller::program::plan::{SegmentKind, Target};
use zenarm_controller::program::{Context, Limits, PathIk, Plan, Problem, Program, Reach, check};
use zenarm_controller::safety::Mode;
use zenarm_kinematics::Pose;
use zenarm_kinematics::ik::Rejection;
use zenarm_wire::codec::encode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;

use super::context::Node;
use super::pipeline::{PathPoint, PathSource, batch_request, start_path};
use super::running::Running;

/// The IK of the planner's check, asked of a kinematics node (from a blocking thread).
struct RemoteIk {
    replicas: Arc<super::replicas::Replicas>,
    session: Session,
    key: String,
    handle: tokio::runtime::Handle,
    last_rtt: Duration,
}

impl PathIk for RemoteIk {
    fn solve_path(&mut self, poses: &[Pose], seed: &[f64; 6]) -> Result<Vec<Reach>, String> {
        let mut out = Vec::with_capacity(poses.len());
        let mut seed = *seed;
        let mut from = 0;
        while from < poses.len() {
            let chunk = &poses[from..(from + super::pipeline::MAX_BATCH).min(poses.len())];
            let req = batch_request(chunk.iter().map(PoseMsg::from_pose).collect(), seed);
            let t = Instant::now();
            let reply = self
                .handle
                .block_on(self.replicas.ask(&self.session, &self.key, &req, Duration::from_secs(5)))
                .ok_or_else(|| format!("no kinematics node answered on {}", self.key))?;
            self.last_rtt = t.elapsed();
            // A partial reply (the node's time per batch ran out) goes on from where it ended.
            if reply.results.is_empty()
                || reply.results.len() > chunk.len()
                || (!reply.partial && reply.results.len() != chunk.len())
            {
                return Err(format!("the kinematics node answered {} of {} poses", reply.results.len(), chunk.len()));
            }
            for item in &reply.results {
                let r = reach_of(&item.status, item.joints.as_deref());
                if let Reach::Solved(q) = r {
                    seed = q;
                }
                out.push(r);
            }
            from += reply.results.len();
        }
        Ok(out)
    }
}

/// A plan as a path of the pipeline: its samples, read as they are needed.
struct PlanPath {
    plan: Arc<Plan>,
    /// Where each run of poses or joints ends, in order.
    runs: Vec<usize>,
}

impl PlanPath {
    fn new(plan: Arc<Plan>) -> Self {
        let is_pose = |i: usize| matches!(plan.samples[i].target, Target::Flange(_));
        let n = plan.samples.len();
        let runs = (1..=n).filter(|&i| i == n || is_pose(i) != is_pose(i - 1)).collect();
        Self { plan, runs }
    }
}

impl PathSource for PlanPath {
    fn len(&self) -> usize {
        self.plan.samples.len()
    }
    fn point(&self, i: usize) -> PathPoint {
        match self.plan.samples.get(i).map(|s| s.target) {
            Some(Target::Flange(f)) => PathPoint::Pose(PoseMsg::from_pose(&f)),
            Some(Target::Joints(q)) => PathPoint::Joints(q),
            None => PathPoint::Joints(self.plan.end_joints),
        }
    }
    fn run_end(&self, i: usize) -> usize {
        let k = self.runs.partition_point(|&e| e <= i);
        self.runs.get(k).copied().unwrap_or(self.len())
    }
}

/// What a kinematics node's answer for one pose means for a path through it.
pub(crate) fn reach_of(status: &IkStatusMsg, joints: Option<&[f64]>) -> Reach {
    match (status, joints) {
        (IkStatusMsg::Exact, Some(j)) if j.len() == 6 => {
            let mut q = [0.0; 6];
            q.copy_from_slice(j);
            Reach::Solved(q)
        }
        (IkStatusMsg::Unreachable { distance_m }, _) => Reach::OutOfReach(*distance_m),
        (IkStatusMsg::NoAdmissible { reason: Rejection::JointLimits }, _) => Reach::JointLimits,
        (IkStatusMsg::NoAdmissible { reason: Rejection::Configuration }, _) => Reach::ConfigurationChange,
        _ => Reach::Failed,
    }
}

fn problem_msg(p: &Problem) -> ProblemMsg {
    let kind = serde_json::to_value(p.kind).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
    ProblemMsg { line: p.line, col: p.col, kind, message: p.message.clone(), knock_on_of: p.knock_on_of }
}

fn check_failed(name: &str, problems: &[Problem]) -> ProgramReply {
    let mut r =
        ProgramReply::err(ReplyCode::CheckFailed, format!("{name}: {} problem(s); nothing moved", problems.len()));
    r.problems = problems.iter().map(problem_msg).collect();
    r
}

/// Parses, plans and checks a program; unless `check_only`, starts it.
pub(crate) async fn check_and_start(ctx: &Node, req: &ProgramRequest, (id, at_ns): (u64, u64)) -> ProgramReply {
    let Some(snap) = ctx.shared.snapshot() else {
        return ProgramReply::err(ReplyCode::Refused, "the controller has not started yet");
    };
    if !snap.homed {
        // The syntax needs no robot: its errors are reported before the geometry's refusal.
        let syntax: Vec<Problem> =
            Program::parse_recovering(&req.text).errors.into_iter().map(Problem::syntax).collect();
        if !syntax.is_empty() {
            return check_failed(&req.name, &syntax);
        }
        return ProgramReply::err(
            ReplyCode::Refused,
            "home the robot first: a program is planned from the current joints",
        );
    }
    if !req.check_only && snap.group != GroupState::Standby {
        return ProgramReply::err(
            ReplyCode::Refused,
            format!("a program needs the robot in standby (it is {:?})", snap.group),
        );
    }
    let limits = Limits::for_controller(&ctx.model, &ctx.cfg, snap.mode == Mode::T1);
    let solver = ctx.solver_name();
    let key = keys::kin(&ctx.robot, &solver, keys::KinService::IkBatch);
    let mut ik = RemoteIk {
        replicas: ctx.replicas.clone(),
        session: ctx.session.clone(),
        key: key.clone(),
        handle: tokio::runtime::Handle::current(),
        last_rtt: Duration::from_millis(5),
    };
    let text = req.text.clone();
    let (model, start, workspace) = (ctx.model.clone(), snap.joints, ctx.cfg.workspace.map(|w| (w.min_mm, w.max_mm)));
    let planned = tokio::task::spawn_blocking(move || {
        let c = Context { model: &model, start, limits, workspace_mm: workspace };
        let r = check(&text, &c, &mut ik);
        (r, ik.last_rtt)
    })
    .await;
    let (result, rtt) = match planned {
        Ok(x) => x,
        Err(e) => return ProgramReply::err(ReplyCode::Internal, format!("planning failed: {e}")),
    };
    let p = match result {
        Ok(p) => p,
        Err(problems) => return check_failed(&req.name, &problems),
    };
    let mut r = ProgramReply {
        v: VERSION,
        ok: true,
        code: None,
        message: None,
        problems: vec![],
        notes: p.notes.iter().map(problem_msg).collect(),
        segments: p.segments.len(),
        duration_s: p.duration_s(),
        length_mm: p.segments.iter().fold(0.0, |a, s| a + s.length_mm),
        id: None,
    };
    if req.check_only {
        r.message = Some(format!("{}: the check passed ({} segments, {:.1} s)", req.name, r.segments, r.duration_s));
        return r;
    }
    if p.samples.is_empty() {
        r.message = Some("nothing to do".into());
        return r;
    }
    // The robot may have moved while we planned: the plan starts where it was.
    let now = ctx.shared.snapshot().map(|s| (s.group, s.joints));
    match now {
        Some((GroupState::Standby, q)) if q.iter().zip(&start).all(|(a, b)| (a - b).abs() < 1e-4) => {}
        _ => {
            return ProgramReply::err(
                ReplyCode::Refused,
                "the robot moved while the program was being checked: run it again",
            );
        }
    }
    let flange = p
        .samples
        .iter()
        .map(|s| match (s.target, p.segments.get(s.segment as usize).map(|g| g.kind)) {
            (Target::Flange(f), Some(k)) if k != SegmentKind::Joint && k != SegmentKind::Dwell => {
                Some(f.translation.vector)
            }
            _ => None,
        })
        .collect();
    let plan = Arc::new(p);
    if let Ok(mut g) = ctx.running.lock() {
        *g = Some(Running {
            name: req.name.clone(),
            plan: plan.clone(),
            flange,
            id,
            started_ns: Some(snap.time_ns),
            max_dev_mm: 0.0,
            aborted: false,
            done: None,
        });
    }
    let path: Arc<dyn PathSource> = Arc::new(PlanPath::new(plan));
    if !start_path(ctx.producer(&key), (id, at_ns), path, start, rtt).await {
        return ProgramReply::err(ReplyCode::Refused, "the control thread has stopped");
    }
    r.message = Some(format!("{}: running ({} segments, {:.1} s)", req.name, r.segments, r.duration_s));
    r.id = Some(id);
    r
}

fn segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let l = ab.norm_squared();
    let t = if l > 0.0 { ((p - a).dot(&ab) / l).clamp(0.0, 1.0) } else { 0.0 };
    (a + ab * t - p).norm()
}

/// The status of the running program from the controller's snapshot; `None` without one.
pub(crate) fn status(ctx: &Node) -> Option<ProgramStatusMsg> {
    let (snap, log, stats) = ctx.shared.snapshot.lock().ok().and_then(|g| g.clone())?;
    let mut g = ctx.running.lock().ok()?;
    let run = g.as_mut()?;
    if let Some(d) = &run.done {
        return Some(d.clone());
    }
    let n = run.plan.samples.len();
    let this = stats.motion_id == run.id;
    let passed = if this { stats.motion_points as usize } else { 0 };
    let started = *run.started_ns.get_or_insert(snap.time_ns);
    let i = passed.saturating_sub(1).min(n.saturating_sub(1));
    let seg = run.plan.segment_at(i);
    // Distance of the flange from the planned path of the current Cartesian segment
    // (from its start point, the previous set-point), around where the plan is.
    if let (true, true, Some(sg)) = (this, passed > 0, seg) {
        if run.flange[i].is_some() {
            if let Ok(f) = ctx.model.fk(&snap.joints) {
                let x = f.translation.vector;
                // Back into the previous segment too: at a junction the flange, a few cycles
                // behind the set-points, is still on the segment before (on the path, not
                // off it).
                let lo = i.saturating_sub(200);
                let hi = (sg.first + sg.len).min(n).min(i + 50);
                let mut best = f64::INFINITY;
                for k in lo..hi.saturating_sub(1) {
                    let a = run.flange[k].or_else(|| match run.plan.samples[k].target {
                        Target::Joints(q) => ctx.model.fk(&q).ok().map(|p| p.translation.vector),
                        Target::Flange(f) => Some(f.translation.vector),
                    });
                    if let (Some(a), Some(b)) = (a, &run.flange[k + 1]) {
                        best = best.min(segment_distance(&x, &a, b));
                    }
                }
                if best.is_finite() {
                    run.max_dev_mm = run.max_dev_mm.max(best * 1e3);
                }
            }
        }
    }
    let ended = ctx.shared.ended.load(Ordering::Relaxed) >= run.id;
    let resting = matches!(snap.group, GroupState::Standby | GroupState::ErrorStop | GroupState::Disabled);
    // Strictly after: the snapshot the program started from may be that of the very cycle
    // in which the previous motion ended (its closing stop has that time).
    let cause = log.iter().find(|(t, _)| *t > started).map(|(_, c)| cause_name(c));
    use ProgramStateMsg as P;
    let state = if !ended {
        if stats.held && this { P::Paused } else { P::Running }
    } else if !resting {
        P::Running // the last stop ramp
    } else if run.aborted {
        P::Aborted
    } else if passed >= n && snap.latched.is_none() {
        P::Done
    } else {
        P::Stopped
    };
    let msg = ProgramStatusMsg {
        v: VERSION,
        id: run.id,
        name: run.name.clone(),
        state,
        line: seg.map_or(0, |s| s.line),
        segment: if n > 0 { run.plan.samples[i].segment as usize + 1 } else { 0 },
        segments: run.plan.segments.len(),
        elapsed_s: passed as f64 * run.plan.dt,
        total_s: run.plan.duration_s(),
        max_path_dev_mm: run.max_dev_mm,
        cause: if state == P::Stopped { cause.or_else(|| snap.latched.map(|c| cause_name(&c))) } else { None },
    };
    if matches!(state, P::Done | P::Aborted | P::Stopped) {
        run.done = Some(msg.clone());
    }
    Some(msg)
}

/// Publishes the program's status at `rate_hz` until the session closes, and each run's
/// outcome once as an event (`program/done`, `program/aborted`, `program/stopped`).
pub(crate) async fn publish(ctx: Arc<Node>, rate_hz: f64) {
    let key = keys::program(&ctx.robot);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz.clamp(1.0, 1000.0)));
    let mut told: Option<u64> = None;
    loop {
        tick.tick().await;
        if let Some(m) = status(&ctx) {
            if told != Some(m.id) {
                if let Some((verb, ok, code, words)) = outcome(&m) {
                    told = Some(m.id);
                    ctx.event(verb, ok, code, Some(words)).await;
                }
            }
            let Ok(b) = encode(&m) else { continue };
            if ctx.session.put(&key, b).encoding(zenarm_client::ask::encoding::<ProgramStatusMsg>()).await.is_err() {
                break;
            }
        }
    }
}

/// The event of a run that has ended: its verb, whether it went as asked, the stop's
/// cause, and a report in words; `None` while it runs.
fn outcome(m: &ProgramStatusMsg) -> Option<(&'static str, bool, Option<String>, String)> {
    let at = format!("line {} (segment {}/{}) after {:.2} s", m.line, m.segment, m.segments, m.elapsed_s);
    match m.state {
        ProgramStateMsg::Running | ProgramStateMsg::Paused => None,
        ProgramStateMsg::Done => Some((
            "program/done",
            true,
            None,
            format!("{}: done in {:.2} s, max path deviation {:.3} mm", m.name, m.elapsed_s, m.max_path_dev_mm),
        )),
        ProgramStateMsg::Aborted => Some(("program/aborted", true, None, format!("{}: aborted at {at}", m.name))),
        ProgramStateMsg::Stopped => {
            let cause = m.cause.clone().unwrap_or_else(|| "stop".into());
            Some(("program/stopped", false, Some(cause.clone()), format!("{}: stopped at {at}: {cause}", m.name)))
        }
    }
}

/// An abort was accepted: the running program ends as `aborted`.
pub(crate) fn note_abort(ctx: &Node) {
    if let Ok(mut g) = ctx.running.lock() {
        if let Some(r) = g.as_mut() {
            if r.done.is_none() {
                r.aborted = true;
            }
        }
    }
}

/// The cause's name as in `state.latched.cause` (`emergency-stop`, `ik-pipeline-watchdog`).
fn cause_name(c: &zenarm_controller::safety::StopCause) -> String {
    c.name().to_string()
}
