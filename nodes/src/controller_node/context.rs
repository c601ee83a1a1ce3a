//! The controller node's context: what every verb, stream and task of the node shares —
//! the session, the model, the lease, the channels to the control thread, the replicas of
//! the kinematics node, the running program — and the few things done with it everywhere
//! (send a command to the control thread and wait for its answer, reply, publish an event,
//! build the state message). It imports none of the verb modules; they all import it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use nalgebra::Vector3;
use zenarm_controller::config::ControllerConfig;
use zenarm_kinematics::{Pose, RobotModel};
use zenarm_wire::codec::{Message, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;
use zenoh::query::Query;

use super::control_loop::{Answer, Cmd, Pipe, Refused, Request, StreamPoint};
use super::inbox::Counters;
use super::lease::Lease;
use super::pipeline::Producer;
use super::publish;
use super::shared::{Shared, now_ns};
use super::verify::Verifier;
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
    pub(super) stream: mpsc::SyncSender<StreamPoint>,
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
    pub(super) pose_tx: tokio::sync::mpsc::Sender<PoseIn>,
    pose_rx: Mutex<Option<tokio::sync::mpsc::Receiver<PoseIn>>>,
    pub twist: Mutex<Option<Twist>>,
    pub running: Mutex<Option<super::running::Running>>,
    events_key: String,
    pub(super) counters: Arc<Counters>,
}

pub(crate) fn payload_of(q: &Query) -> Vec<u8> {
    q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default()
}

pub(crate) fn tag_of(q: &Query) -> Option<Vec<u8>> {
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

/// The latest twist and when it came (monotonic ns).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Twist {
    pub linear: Vector3<f64>,
    pub angular: Vector3<f64>,
    /// A joint jog's joint velocities (rad/s) instead of a Cartesian twist.
    pub joints: Option<[f64; 6]>,
    pub at_ns: u64,
}

/// The closed-form family of the controller's arm, or why it has none — found once, when
/// the node starts (`select_solver` reports it, it does not rebuild a solver per request).
pub(crate) fn closed_form_of(model: &RobotModel) -> Result<&'static str, String> {
    zenarm_kinematics::ik::analytic::AnalyticSolver::new(model.clone()).map(|s| s.family()).map_err(|e| e.to_string())
}

/// The solver the controller asks (`select_solver`).
pub(crate) type SolverName = Arc<Mutex<String>>;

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
}
