//! The node's side of every message: the typed verbs (decoded once by the wire), the lease,
//! the streams, and the state publication. Commands for the core go to the control thread
//! in the order they came; what takes longer than a cycle (planning a line or a program,
//! waiting for the core's answer) runs in a task of its own, so the dispatcher never waits.
//!
//! Over 500 lines because it is one dispatcher: each verb's few lines beside the others, so a
//! newcomer adds a verb in one place (the planners and checks it calls live in their own modules).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::group::GroupState;
use zenarm_controller::program::Reach;
use zenarm_controller::safety::Mode;
use zenarm_kinematics::{Pose, RobotModel};
use zenarm_wire::codec::{Message, decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;
use zenoh::query::Query;
use zenoh::sample::Sample;

use super::control_loop::{Answer, Cmd, Pipe, Refused, Request, StreamPoint};
use super::inbox::{Arrived, Counters};
use super::lease::{Channel, Lease, Refuse};
use super::pipeline::{Producer, batch_request, start_path};
use super::shared::{Shared, now_ns};
use super::verify::Verifier;
use super::{SolverName, linear, program, publish, teleop};
use crate::NodeError;

/// A pose of the Cartesian stream: the halt count at its arrival, the arrival, the pose,
/// and whether it is the stream's last.
pub(crate) struct PoseIn {
    pub halts: u64,
    pub at_ns: u64,
    pub pose: Pose,
    pub end: bool,
}

/// Poses of the Cartesian stream queued for IK, at most.
pub const POSE_QUEUE: usize = 256;

/// How long the node waits for the control thread's answer to a command.
pub const CONTROL_ANSWER: Duration = Duration::from_secs(1);
/// How long it waits for a reset's: the drives may take up to the core's
/// `RESET_TIMEOUT_NS` to clear (fieldbus cycles), then the core refuses it.
pub const RESET_ANSWER: Duration =
    Duration::from_nanos(zenarm_controller::controller::RESET_TIMEOUT_NS + 1_000_000_000);

/// What [`Node::new`] is made of.
pub(crate) struct Parts {
    pub model: RobotModel,
    pub replicas: Arc<super::replicas::Replicas>,
    pub session: Session,
    pub robot: String,
    pub cfg: ControllerConfig,
    pub shared: Arc<Shared>,
    pub control: mpsc::SyncSender<Request>,
    pub pipe: mpsc::SyncSender<Pipe>,
    pub stream: mpsc::SyncSender<StreamPoint>,
    pub lookahead: usize,
    pub counters: Arc<Counters>,
    /// The control lease (shared with the inbox, which routes the holder's signed commands
    /// to a queue of their own).
    pub lease: Arc<Mutex<Lease>>,
}

/// Everything the node's tasks share.
pub(crate) struct Node {
    /// The kinematics replicas the pipeline asks (and fails over between).
    pub replicas: Arc<super::replicas::Replicas>,
    pub session: Session,
    pub robot: String,
    pub cfg: ControllerConfig,
    pub shared: Arc<Shared>,
    /// The control thread's command queue.
    control: Mutex<mpsc::SyncSender<Request>>,
    pub pipe: mpsc::SyncSender<Pipe>,
    stream: mpsc::SyncSender<StreamPoint>,
    pub lookahead: usize,
    /// The control period (s).
    pub dt: f64,
    pub model: RobotModel,
    /// The arm's closed-form family, or why it has none ([`closed_form_of`]).
    pub closed_form: Result<&'static str, String>,
    pub verifier: Arc<Verifier>,
    pub solver: SolverName,
    pub lease: Arc<Mutex<Lease>>,
    /// The holder's motion (a line or a program) is being planned.
    pub planning: AtomicBool,
    /// Somebody's `check_only` program is being checked (without control).
    pub checking: AtomicBool,
    motion_id: AtomicU64,
    pose_tx: tokio::sync::mpsc::Sender<PoseIn>,
    pose_rx: Mutex<Option<tokio::sync::mpsc::Receiver<PoseIn>>>,
    pub twist: Mutex<Option<teleop::Twist>>,
    pub running: Mutex<Option<program::Running>>,
    events_key: String,
    counters: Arc<Counters>,
}

fn payload_of(q: &Query) -> Vec<u8> {
    q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default()
}

fn tag_of(q: &Query) -> Option<Vec<u8>> {
    q.attachment().map(|a| a.to_bytes().into_owned())
}

/// Answers `q` with `m` (an encoding failure is answered as an internal error).
pub(crate) async fn reply<M: Message>(q: &Query, m: &M) {
    let bytes = match encode(m) {
        Ok(b) => b,
        Err(e) => {
            let r = CommandReply::err(ReplyCode::Internal, format!("the reply could not be encoded: {e}"));
            match encode(&r) {
                Ok(b) => b,
                Err(_) => return,
            }
        }
    };
    if let Err(e) = q.reply(q.key_expr().clone(), bytes).encoding(zenarm_client::ask::encoding::<M>()).await {
        eprintln!("controller node: reply failed: {e}");
    }
}

/// Where a decoded verb goes: the control thread, the node itself, or a refusal.
#[derive(Debug, PartialEq)]
pub(crate) enum Routed {
    /// A command for the core, in order, on the control thread.
    Core(Cmd),
    /// The solver of the next motion (the node's own state).
    SelectSolver(String),
    /// A line planned by the node, then streamed through the remote-IK pipeline.
    MoveLinear {
        /// Target flange pose, base frame.
        pose: PoseMsg,
        /// Path speed (mm/s), bounded by the wire.
        speed_mm_s: f64,
    },
    /// Refused before it reaches anything.
    Refused(CommandReply),
}

/// The closed-form family of the controller's arm, or why it has none — found once, when
/// the node starts (`select_solver` reports it, it does not rebuild a solver per request).
pub(crate) fn closed_form_of(model: &RobotModel) -> Result<&'static str, String> {
    zenarm_kinematics::ik::analytic::AnalyticSolver::new(model.clone()).map(|s| s.family()).map_err(|e| e.to_string())
}

/// What `select_solver` says about `solver`: for `analytic`, the closed-form family
/// detected (`closed form: spherical wrist`, `… three parallel axes`), or why the arm has
/// none (then it is refused: the remote pipeline would get no answers).
pub(crate) fn solver_family(
    closed_form: &Result<&'static str, String>,
    solver: &str,
) -> Result<Option<String>, String> {
    if solver != "analytic" {
        return Ok(None);
    }
    match closed_form {
        Ok(f) => Ok(Some(format!("closed form: {f}"))),
        Err(e) => Err(format!("{e}; select `jacobian`")),
    }
}

/// The default `move_joint` speed fraction when the request names none.
pub(crate) const DEFAULT_SPEED_FRACTION: f64 = 0.5;

/// Routes a typed verb (decoded once by the wire, bounds checked there) to who carries it
/// out. Pure, so the mapping is unit-tested without zenoh.
pub(crate) fn route(c: Command) -> Routed {
    Routed::Core(match c {
        Command::SelectSolver { solver } => return Routed::SelectSolver(solver),
        Command::MoveLinear { pose, speed_mm_s } => return Routed::MoveLinear { pose, speed_mm_s },
        Command::Power { on } => Cmd::Power(on),
        Command::Home => Cmd::Home,
        Command::Reset => Cmd::Reset,
        Command::Mode { mode } => Cmd::Mode(match mode {
            ModeMsg::T1 => Mode::T1,
            ModeMsg::Auto => Mode::Auto,
        }),
        Command::MoveJoint { target, speed_fraction } => match <[f64; 6]>::try_from(target.as_slice()) {
            Ok(t) => Cmd::MoveJoint(t, speed_fraction.unwrap_or(DEFAULT_SPEED_FRACTION)),
            Err(_) => {
                return Routed::Refused(CommandReply::err(
                    ReplyCode::InvalidValue,
                    format!("`target` needs 6 joint values, got {}", target.len()),
                ));
            }
        },
        Command::Stop => Cmd::Stop,
        Command::Pause => Cmd::Feed(0.0),
        Command::Resume => Cmd::Feed(1.0),
        Command::Abort => Cmd::Abort,
        other => {
            return Routed::Refused(CommandReply::err(
                ReplyCode::UnknownVerb,
                format!("no command `{}`", other.verb()),
            ));
        }
    })
}

fn refusal(e: &Refuse) -> CommandReply {
    let (code, words) = e.reply();
    CommandReply::err(code, words)
}

impl Node {
    pub fn new(p: Parts) -> Result<Arc<Self>, NodeError> {
        let model = p.model;
        let (pose_tx, pose_rx) = tokio::sync::mpsc::channel(POSE_QUEUE);
        let dt = p.cfg.period_ns as f64 * 1e-9;
        Ok(Arc::new(Self {
            replicas: p.replicas,
            events_key: keys::events(&p.robot),
            session: p.session,
            robot: p.robot,
            cfg: p.cfg,
            shared: p.shared,
            control: Mutex::new(p.control),
            pipe: p.pipe,
            stream: p.stream,
            lookahead: p.lookahead,
            dt,
            verifier: Arc::new(Verifier::new(model.clone())),
            closed_form: closed_form_of(&model),
            model,
            solver: Arc::new(Mutex::new("analytic".to_string())),
            lease: p.lease,
            planning: AtomicBool::new(false),
            checking: AtomicBool::new(false),
            motion_id: AtomicU64::new(0),
            pose_tx,
            pose_rx: Mutex::new(Some(pose_rx)),
            twist: Mutex::new(None),
            running: Mutex::new(None),
            counters: p.counters,
        }))
    }

    /// The Cartesian stream's queue (once).
    pub fn take_pose_rx(&self) -> Result<tokio::sync::mpsc::Receiver<PoseIn>, NodeError> {
        self.pose_rx.lock().ok().and_then(|mut g| g.take()).ok_or_else(|| NodeError::Zenoh("pose queue taken".into()))
    }

    /// The joint stream into the control loop (the Cartesian stream's solutions).
    pub fn stream_sender(&self) -> &mpsc::SyncSender<StreamPoint> {
        &self.stream
    }

    /// A joint set-point into the client joint stream (the joint jog's), counted against
    /// the halts as `stream/joints` set-points are; dropped when the stream is full.
    pub fn joint_setpoint_in(&self, halts: u64, q: [f64; 6]) {
        let _ = self.stream.try_send(StreamPoint { halts, q, end: false });
    }

    /// A sender of poses into the Cartesian stream (the jog loop's).
    pub fn pose_sender(&self) -> tokio::sync::mpsc::Sender<PoseIn> {
        self.pose_tx.clone()
    }

    /// The selected solver's name.
    pub fn solver_name(&self) -> String {
        self.solver.lock().map(|s| s.clone()).unwrap_or_else(|_| "analytic".into())
    }

    /// The next motion id (lines and programs share the count).
    pub fn next_motion_id(&self) -> u64 {
        self.motion_id.fetch_add(1, Ordering::AcqRel) + 1
    }

    /// A producer for the pipeline on the selected solver's batch key.
    pub fn producer(&self, key: &str) -> Producer {
        Producer {
            replicas: self.replicas.clone(),
            session: self.session.clone(),
            key: key.to_string(),
            shared: self.shared.clone(),
            pipe: self.pipe.clone(),
            verifier: self.verifier.clone(),
            lookahead: self.lookahead,
            dt: self.dt,
        }
    }

    /// Sends a command that arrived at `at_ns` to the control thread (in order); its answer
    /// arrives on the receiver. `None` when the control thread's queue is full
    /// ([`super::control_loop::CONTROL_QUEUE`]): the command is not sent (answer `busy`).
    pub fn send(&self, cmd: Cmd, at_ns: u64) -> Option<tokio::sync::oneshot::Receiver<Answer>> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let c = self.control.lock().ok()?;
        c.try_send(Request { cmd, at_ns, reply: tx }).ok()?;
        Some(rx)
    }

    /// Sends a command nobody waits for (dropped when the queue is full).
    pub fn fire(&self, cmd: Cmd) {
        let _ = self.send(cmd, super::shared::now_ns());
    }

    /// Waits for the control thread's answer at most `wait`.
    pub async fn answer_within(rx: tokio::sync::oneshot::Receiver<Answer>, wait: Duration) -> Answer {
        match tokio::time::timeout(wait, rx).await {
            Ok(Ok(r)) => r,
            Ok(Err(_)) => Err(Refused { code: ReplyCode::Internal, message: "the control thread has stopped".into() }),
            Err(_) => Err(Refused { code: ReplyCode::Internal, message: "the control thread did not answer".into() }),
        }
    }

    /// Answers a command and publishes it as an event (`events`): what was asked, and the answer.
    pub async fn answer(&self, verb: &str, q: &Query, r: &CommandReply) {
        reply(q, r).await;
        self.event(verb, r.ok, r.code.clone(), r.message.clone()).await;
    }

    /// Publishes an event.
    pub async fn event(&self, verb: &str, ok: bool, code: Option<String>, message: Option<String>) {
        let ev = EventMsg { v: VERSION, verb: verb.to_string(), ok, code, message };
        if let Ok(b) = encode(&ev) {
            let _ = self.session.put(&self.events_key, b).encoding(zenarm_client::ask::encoding::<EventMsg>()).await;
        }
    }

    /// The state message now.
    pub fn state_msg(&self) -> Option<StateMsg> {
        let (s, stops, pipeline) = self.shared.snapshot.lock().ok()?.clone()?;
        let holder = self.lease.lock().ok()?.holder_name(now_ns());
        let pipeline = PipelineStats {
            ik_rtt_us: self.shared.ik_rtt_us.load(Ordering::Relaxed),
            rejected: self.shared.rejected.load(Ordering::Relaxed),
            failovers: self.replicas.failovers.load(Ordering::Relaxed) as u64,
            reasks: self.replicas.reasks.load(Ordering::Relaxed) as u64,
            failover_max_us: self.replicas.failover_max_us.load(Ordering::Relaxed),
            last_failover_us: self.replicas.last_failover_us.load(Ordering::Relaxed),
            replicas: self.replicas.of(&self.solver_name()).len() as u64,
            ..pipeline
        };
        let mut m = publish::state_msg(&s, &stops, pipeline, holder);
        m.inbox = Some(self.counters.snapshot());
        m.replicas = self.replicas.stats();
        m.fieldbus = self.shared.fieldbus.get().map(|b| publish::fieldbus(&b.report()));
        Some(m)
    }

    /// `cmd/lease`.
    pub async fn lease(self: &Arc<Self>, a: Arrived<Query>) {
        let q = a.item;
        let key = q.key_expr().as_str().to_string();
        let bytes = payload_of(&q);
        let tag = tag_of(&q);
        let r = match decode::<LeaseRequest>(&bytes) {
            Err(e) => Err(CommandReply::of_decode(&e)),
            Ok(r) => {
                let signed = (key.as_str(), &bytes[..], tag.as_deref());
                let (id, seq) = (r.lease.as_deref().unwrap_or_default(), r.seq.unwrap_or_default());
                match self.lease.lock() {
                    Err(_) => Err(CommandReply::err(ReplyCode::Internal, "lease lock")),
                    Ok(mut l) => match r.action {
                        LeaseAction::Acquire => {
                            l.acquire(r.client.as_deref().unwrap_or_default(), r.ttl_ms, r.ticket.as_deref(), a.at_ns)
                        }
                        LeaseAction::Heartbeat => l.heartbeat(id, seq, r.ttl_ms, signed, a.at_ns),
                        LeaseAction::Release => l.release(id, seq, signed, a.at_ns),
                        LeaseAction::HandOver => l.hand_over(id, seq, signed, a.at_ns),
                    }
                    .map_err(|e| refusal(&e)),
                }
                .map(|reply| (r.action, reply))
            }
        };
        match r {
            Ok((action, m)) => {
                reply(&q, &m).await;
                if action != LeaseAction::Heartbeat {
                    self.event(&format!("lease/{}", action.as_str()), true, None, Some(m.holder.clone())).await;
                }
            }
            Err(e) => self.answer("lease", &q, &e).await,
        }
    }

    /// `cmd/<verb>`.
    pub async fn command(self: &Arc<Self>, a: Arrived<Query>) {
        let q = a.item;
        let key = q.key_expr().as_str().to_string();
        let verb: String = key.rsplit('/').next().unwrap_or("").chars().take(64).collect();
        let bytes = payload_of(&q);
        let tag = tag_of(&q);
        if verb == "program" {
            return self.program(q, &key, &bytes, tag.as_deref(), a.at_ns).await;
        }
        let req = match CommandRequest::decode(&verb, &bytes) {
            Ok(r) => r,
            Err(CommandDecodeError::UnknownVerb(v)) => {
                return self
                    .answer(&verb, &q, &CommandReply::err(ReplyCode::UnknownVerb, format!("no command `{v}`")))
                    .await;
            }
            Err(CommandDecodeError::Decode(e)) => return self.answer(&verb, &q, &CommandReply::of_decode(&e)).await,
            Err(e) => return self.answer(&verb, &q, &CommandReply::err(ReplyCode::Malformed, e.to_string())).await,
        };
        // Everything but `stop` needs the holder's signed lease.
        if req.command != Command::Stop {
            let auth = match self.lease.lock() {
                Ok(mut l) => l.authorize(req.lease.as_deref(), req.seq, (&key, &bytes, tag.as_deref()), a.at_ns),
                Err(_) => Err(Refuse::NoLease),
            };
            if let Err(e) = auth {
                return self.answer(&verb, &q, &refusal(&e)).await;
            }
        }
        let cmd = match route(req.command) {
            Routed::SelectSolver(solver) => {
                let moving = self.shared.snapshot().map(|s| s.group) == Some(GroupState::Moving);
                let r = if moving {
                    CommandReply::err(ReplyCode::Refused, "switch solvers between motions, not during one")
                } else {
                    match solver_family(&self.closed_form, &solver) {
                        Ok(family) => {
                            if let Ok(mut g) = self.solver.lock() {
                                *g = solver;
                            }
                            CommandReply { message: family, ..CommandReply::ok() }
                        }
                        Err(why) => CommandReply::err(ReplyCode::Refused, why),
                    }
                };
                return self.answer(&verb, &q, &r).await;
            }
            Routed::MoveLinear { pose, speed_mm_s } => {
                if self.planning.swap(true, Ordering::AcqRel) {
                    let r = CommandReply::err(ReplyCode::Refused, "a program or a line is being planned");
                    return self.answer(&verb, &q, &r).await;
                }
                let node = self.clone();
                tokio::spawn(async move {
                    let r = node.start_linear(pose, speed_mm_s, a.at_ns).await;
                    node.planning.store(false, Ordering::Release);
                    node.answer("move_linear", &q, &r).await;
                });
                return;
            }
            Routed::Refused(r) => return self.answer(&verb, &q, &r).await,
            Routed::Core(cmd) => cmd,
        };
        if cmd == Cmd::Stop {
            // Stops are served by the inbox's callback (`inbox::serve_stop`); one that came
            // this way is served the same way.
            let r = super::inbox::stop_reply(&self.shared, a.at_ns);
            return self.answer(&verb, &q, &r).await;
        }
        let abort = cmd == Cmd::Abort;
        let wait = if cmd == Cmd::Reset { RESET_ANSWER } else { CONTROL_ANSWER };
        // Sent now, in order; answered when the control thread has taken it.
        let Some(rx) = self.send(cmd, a.at_ns) else {
            self.counters.busy.fetch_add(1, Ordering::Relaxed);
            let r = CommandReply::err(ReplyCode::Busy, "the control thread has too many commands queued: ask again");
            return self.answer(&verb, &q, &r).await;
        };
        let node = self.clone();
        tokio::spawn(async move {
            let r = match Node::answer_within(rx, wait).await {
                Ok(()) => {
                    if abort {
                        program::note_abort(&node);
                    }
                    CommandReply::ok()
                }
                Err(e) => CommandReply::err(e.code, e.message),
            };
            node.answer(&verb, &q, &r).await;
        });
    }

    /// `cmd/program`: a check (anyone) or a check and a run (the holder).
    async fn program(self: &Arc<Self>, q: Query, key: &str, bytes: &[u8], tag: Option<&[u8]>, at_ns: u64) {
        let req = match decode::<ProgramRequest>(bytes) {
            Ok(r) => r,
            Err(e) => {
                let r = ProgramReply::err(ReplyCode::of(&e), e.to_string());
                reply(&q, &r).await;
                return self.event("program", false, r.code, r.message).await;
            }
        };
        // The holder's requests (signed) plan in the motion slot; an unsigned check in a
        // slot of its own, so that nobody's checks can keep the holder from moving.
        let signed = req.lease.is_some();
        if !req.check_only || signed {
            let auth = match self.lease.lock() {
                Ok(mut l) => l.authorize(req.lease.as_deref(), req.seq, (key, bytes, tag), at_ns),
                Err(_) => Err(Refuse::NoLease),
            };
            if let Err(e) = auth {
                let (code, words) = e.reply();
                let r = ProgramReply::err(code, words);
                reply(&q, &r).await;
                return self.event("program", false, r.code, r.message).await;
            }
        }
        let slot = if signed { &self.planning } else { &self.checking };
        if slot.swap(true, Ordering::AcqRel) {
            let r = ProgramReply::err(ReplyCode::Busy, "another program or line is being planned: ask again");
            reply(&q, &r).await;
            return self.event("program", false, r.code, r.message).await;
        }
        let id = self.next_motion_id();
        let node = self.clone();
        tokio::spawn(async move {
            let r = program::check_and_start(&node, &req, (id, at_ns)).await;
            let slot = if signed { &node.planning } else { &node.checking };
            slot.store(false, Ordering::Release);
            reply(&q, &r).await;
            node.event("program", r.ok, r.code.clone(), r.message.clone()).await;
        });
    }

    /// Plans a straight line to `pose` at `speed_mm_s` and streams it through the selected
    /// kinematics node (at most the look-ahead buffered). The whole line must be reachable
    /// before anything moves: its end is asked for first.
    async fn start_linear(&self, pose: PoseMsg, speed_mm_s: f64, at_ns: u64) -> CommandReply {
        let target = match pose.to_pose() {
            Ok(t) => t,
            Err(e) => return CommandReply::of_decode(&e),
        };
        let Some(snap) = self.shared.snapshot() else {
            return CommandReply::err(ReplyCode::Refused, "the controller has not started yet");
        };
        if let Err(r) = linear::startable(snap.homed, snap.group) {
            return r;
        }
        // In T1 the interpolation holds the TCP under the limit: a faster line would lag
        // behind its own path. Refused, with the speed that runs.
        let t1_cap = 0.96 * self.cfg.t1_tcp_speed_mm_s;
        if snap.mode == Mode::T1 && speed_mm_s > t1_cap {
            return CommandReply::err(
                ReplyCode::InvalidValue,
                format!(
                    "in T1 a line runs at most {t1_cap:.0} mm/s (96 % of the T1 limit of {:.0} mm/s); switch to AUTO for faster lines",
                    self.cfg.t1_tcp_speed_mm_s
                ),
            );
        }
        let Ok(start) = self.model.fk(&snap.joints) else {
            return CommandReply::err(ReplyCode::Refused, "the current joints have no forward kinematics");
        };
        let line = match linear::Line::plan(&start, &target, speed_mm_s, self.dt) {
            Ok(l) => l,
            Err(e) => return linear::line_refusal(e),
        };
        let solver = self.solver_name();
        let key = keys::kin(&self.robot, &solver, keys::KinService::IkBatch);
        let end = batch_request(vec![PoseMsg::from_pose(&line.at(line.steps))], snap.joints);
        let producer = self.producer(&key);
        let asked = Instant::now();
        let reply = self.replicas.ask(&self.session, &key, &end, producer.timeout()).await;
        let rtt0 = asked.elapsed();
        let Some(reply) = reply else {
            return CommandReply::err(ReplyCode::Refused, format!("no kinematics node `{solver}` answered"));
        };
        let reach = reply.results.first().map_or(Reach::Failed, |i| program::reach_of(&i.status, i.joints.as_deref()));
        if !matches!(reach, Reach::Solved(_)) {
            return linear::refusal(&target, reach);
        }
        let id = self.next_motion_id();
        if !start_path(producer, (id, at_ns), linear::path(line), snap.joints, rtt0).await {
            return CommandReply::err(ReplyCode::Refused, "the control thread has stopped");
        }
        CommandReply::ok()
    }

    fn stream_auth(&self, ch: Channel, lease: &str, seq: u64, s: &Sample, bytes: &[u8], at_ns: u64) -> bool {
        let tag = s.attachment().map(|a| a.to_bytes().into_owned());
        let ok = match self.lease.lock() {
            Ok(mut l) => {
                l.authorize_stream(ch, lease, seq, (s.key_expr().as_str(), bytes, tag.as_deref()), at_ns).is_ok()
            }
            Err(_) => false,
        };
        if !ok {
            self.counters.refused.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    fn malformed(&self) {
        self.counters.malformed.fetch_add(1, Ordering::Relaxed);
    }

    /// `stream/joints`: the holder's set-points, in order, of the right length.
    pub fn joint_setpoint(&self, a: Arrived<Sample>) {
        let s = a.item;
        let bytes = s.payload().to_bytes();
        let Ok(m) = decode::<JointSetpointMsg>(&bytes) else { return self.malformed() };
        if !self.stream_auth(Channel::Joints, &m.lease, m.seq, &s, &bytes, a.at_ns) {
            return;
        }
        let Ok(q) = <[f64; 6]>::try_from(m.joints.as_slice()) else { return self.malformed() };
        if self.stream.try_send(StreamPoint { halts: self.shared.halts(), q, end: m.end }).is_err() {
            self.counters.full.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// `stream/pose`: the holder's flange poses, to the Cartesian stream's IK.
    pub fn pose_setpoint(&self, a: Arrived<Sample>) {
        let s = a.item;
        let bytes = s.payload().to_bytes();
        let Ok(m) = decode::<PoseSetpointMsg>(&bytes) else { return self.malformed() };
        if !self.stream_auth(Channel::Pose, &m.lease, m.seq, &s, &bytes, a.at_ns) {
            return;
        }
        let Ok(pose) = m.pose.to_pose() else { return self.malformed() };
        if self.pose_tx.try_send(PoseIn { halts: self.shared.halts(), at_ns: a.at_ns, pose, end: m.end }).is_err() {
            self.counters.full.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// `teleop/twist`: the holder's twist, for the jog loop.
    pub fn twist(&self, a: Arrived<Sample>) {
        let s = a.item;
        let bytes = s.payload().to_bytes();
        let Ok(m) = decode::<TwistMsg>(&bytes) else { return self.malformed() };
        if !self.stream_auth(Channel::Twist, &m.lease, m.seq, &s, &bytes, a.at_ns) {
            return;
        }
        if let Ok(mut g) = self.twist.lock() {
            *g = Some(teleop::Twist {
                linear: nalgebra::Vector3::from(m.linear_m_s),
                angular: nalgebra::Vector3::from(m.angular_rad_s),
                joints: m.joints_rad_s,
                at_ns: a.at_ns,
            });
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code
mod tests {
    use super::*;

    /// The bytes a client sends for `verb`, decoded as the node decodes them, then routed.
    fn routed(verb: &str, json: &str) -> Result<Routed, CommandDecodeError> {
        CommandRequest::decode(verb, json.as_bytes()).map(|r| route(r.command))
    }

    #[test]
    fn select_solver_names_the_closed_form_family_or_says_why_there_is_none() {
        use zenarm_kinematics::model::presets;
        let f = |m: &RobotModel, s: &str| solver_family(&closed_form_of(m), s);
        assert_eq!(f(&presets::rx60(), "analytic"), Ok(Some("closed form: spherical wrist".into())));
        assert_eq!(f(&presets::ur5e(), "analytic"), Ok(Some("closed form: three parallel axes".into())));
        assert_eq!(f(&presets::ur5e(), "jacobian"), Ok(None));
        // A chain of neither family: refused with both reasons.
        let chain = zenarm_kinematics::model::Chain::Dh(
            (0..6)
                .map(|i| zenarm_kinematics::model::DhLink { d: 0.1, a: 0.2, alpha: 0.3 * i as f64, theta_offset: 0.0 })
                .collect(),
        );
        let joints = presets::rx60().joints().to_vec();
        let odd = RobotModel::new("odd", chain, joints, Default::default(), Default::default()).unwrap();
        let e = f(&odd, "analytic").unwrap_err();
        assert!(
            e.contains("not a spherical wrist") && e.contains("not three parallel axes") && e.contains("jacobian"),
            "{e}"
        );
    }

    #[test]
    fn every_verb_decodes_to_its_own_command_and_goes_where_it_belongs() {
        let l = r#""v":2,"lease":"00112233aabbccdd","seq":1"#;
        let cases: [(&str, String, Cmd); 9] = [
            ("power", format!(r#"{{{l},"on":true}}"#), Cmd::Power(true)),
            ("power", format!(r#"{{{l},"on":false}}"#), Cmd::Power(false)),
            ("home", format!("{{{l}}}"), Cmd::Home),
            ("reset", format!("{{{l}}}"), Cmd::Reset),
            ("mode", format!(r#"{{{l},"mode":"t1"}}"#), Cmd::Mode(Mode::T1)),
            ("stop", r#"{"v":2}"#.to_string(), Cmd::Stop),
            ("pause", format!("{{{l}}}"), Cmd::Feed(0.0)),
            ("resume", format!("{{{l}}}"), Cmd::Feed(1.0)),
            ("abort", format!("{{{l}}}"), Cmd::Abort),
        ];
        for (verb, json, want) in cases {
            assert_eq!(routed(verb, &json).unwrap(), Routed::Core(want), "{verb} {json}");
        }
        let mj = format!(r#"{{{l},"target":[0.1,0.2,0.3,0.4,0.5,0.6]}}"#);
        assert_eq!(
            routed("move_joint", &mj).unwrap(),
            Routed::Core(Cmd::MoveJoint([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], DEFAULT_SPEED_FRACTION))
        );
        let ss = format!(r#"{{{l},"solver":"jacobian"}}"#);
        assert_eq!(routed("select_solver", &ss).unwrap(), Routed::SelectSolver("jacobian".into()));
        let ml = format!(
            r#"{{{l},"pose":{{"position_m":[0.3,0.0,0.4],"quaternion_wxyz":[0.0,1.0,0.0,0.0]}},"speed_mm_s":100.0}}"#
        );
        assert!(
            matches!(routed("move_linear", &ml).unwrap(), Routed::MoveLinear { speed_mm_s, .. } if speed_mm_s == 100.0)
        );
    }

    #[test]
    fn a_field_of_another_verb_or_a_short_target_never_reaches_the_core() {
        let l = r#""v":2,"lease":"00112233aabbccdd","seq":1"#;
        // The issue's `cmd/home {"on": true}` homed; now it is malformed.
        assert!(routed("home", &format!(r#"{{{l},"on":true}}"#)).is_err());
        assert!(routed("power", &format!(r#"{{{l},"mode":"t1"}}"#)).is_err());
        assert!(matches!(routed("launch", "{}"), Err(CommandDecodeError::UnknownVerb(_))));
        let five = format!(r#"{{{l},"target":[0.1,0.2,0.3,0.4,0.5]}}"#);
        match routed("move_joint", &five) {
            Ok(Routed::Refused(r)) => assert_eq!(r.code.as_deref(), Some("invalid-value"), "{r:?}"),
            Err(_) => {} // refused by the wire already: also never reaches the core
            other => panic!("a 5-joint target reached {other:?}"),
        }
    }
}
