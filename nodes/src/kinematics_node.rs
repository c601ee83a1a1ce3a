//! The kinematics node: the thesis's key idea — kinematics on a separate, possibly remote,
//! PC — as three zenoh queryables and a liveliness token:
//!
//! - `zenarm/<robot>/kin/<solver>/fk`: [`FkRequest`] → [`FkReply`]
//! - `zenarm/<robot>/kin/<solver>/ik`: [`IkRequest`] → [`IkReply`] (all solutions, chosen, status, time)
//! - `zenarm/<robot>/kin/<solver>/ik_batch`: [`IkBatchRequest`] → [`IkBatchReply`], in JSON
//!   or — when the query's encoding asks for it — in the binary layout of
//!   `zenarm_wire::codec::binary` (answered in the layout it was asked in)
//! - liveliness token `zenarm/<robot>/alive/kin-<solver>`
//!
//! Several nodes with different solvers can run at once; a client asks one by name or
//! all of them with `kin/*/ik`. A malformed request gets `reply_err` with an
//! [`ErrorReply`] saying what was wrong; it never stops the node.
//!
//! **Bounded work** (`docs/reliability.md`): every request is bounded by the wire before it
//! is solved (poses per batch, the iterative time budget ≤ 50 ms). FK and a closed-form IK
//! (a few microseconds, [`IkSolver::fixed_cost`]) are answered at once; iterative IK and
//! every batch run off the zenoh event loop on worker threads of the node's own, with at
//! most [`MAX_PENDING`] requests and [`MAX_PENDING_BYTES`] of their payloads in hand (more
//! are answered `busy` at once); a batch stops after [`MAX_BATCH_SOLVE_MS`] and answers the
//! poses solved so far (`partial`).
//!
//! **The controller's pipeline first, then each client in turn.** Batches on the replica's
//! own key (`kin/<solver>/ik_batch/<instance>`, where the controller's pipeline sends them)
//! have a worker of their own at normal priority that nothing else uses; every other
//! request goes to [`client_workers`] threads at a lower priority ([`CLIENT_NICE`]: in
//! `zenarm up` they share the process with the control path and yield to it), taken from
//! the clients' queues in turn — a client is the `client` parameter of the query's selector
//! (`…/ik_batch?client=<id>`, the client library sends its session's id), at most
//! [`MAX_PENDING_PER_CLIENT`] of its requests in hand — so one client's flood costs the
//! others a turn, not their place.

use std::sync::Arc;
use std::time::{Duration, Instant};

use zenarm_wire::limits::MAX_BATCH_SOLVE_MS;

use zenarm_kinematics::RobotModel;
use zenarm_kinematics::ik::{IkSolver, analytic::AnalyticSolver, iterative::IterativeSolver};
use zenarm_wire::codec::binary::{Binary, binary_encoding_of, decode_binary, encode_binary, is_binary};
use zenarm_wire::codec::{DecodeError, Message, decode, encode};
use zenarm_wire::keys::{self, KinService};
use zenarm_wire::msg::*;
use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::query::Query;

use crate::NodeError;

/// The solvers a node can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    /// The closed form (a spherical wrist — RX60 class, OPW arms — or three parallel axes — UR family).
    Analytic,
    /// Damped least squares (any chain).
    Jacobian,
}

impl SolverKind {
    /// Parses `analytic` or `jacobian`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "analytic" => Some(Self::Analytic),
            "jacobian" => Some(Self::Jacobian),
            _ => None,
        }
    }

    /// Builds the solver for `model`.
    pub fn build(self, model: RobotModel) -> Result<Arc<dyn IkSolver>, NodeError> {
        Ok(match self {
            Self::Analytic => Arc::new(AnalyticSolver::new(model).map_err(|e| NodeError::Model(e.to_string()))?),
            Self::Jacobian => Arc::new(IterativeSolver::new(model)),
        })
    }
}

/// Requests in hand (solving or waiting for a worker), at most.
pub const MAX_PENDING: usize = 64;

/// Bytes of the payloads of the requests in hand, at most (32 MiB): a bound on the memory
/// a flood of batches can take (a 10 000-pose batch is about 1 MB).
pub const MAX_PENDING_BYTES: usize = 32 << 20;

/// Requests of one client in hand, at most (the others keep their turns).
pub const MAX_PENDING_PER_CLIENT: usize = 16;

/// Clients kept apart at most; more share one queue (a flood of made-up names cannot
/// grow the table).
pub const MAX_CLIENTS: usize = 64;

/// The nice value of the client workers (Linux: per thread): below the control path's
/// threads, so that in `zenarm up` a flood of batches yields the cores to it.
pub const CLIENT_NICE: i32 = 10;

/// Threads that solve clients' requests: the machine's cores less one (the pipeline's
/// worker), 1 to 8.
pub fn client_workers() -> usize {
    (std::thread::available_parallelism().map_or(2, |n| n.get()).saturating_sub(1)).clamp(1, 8)
}

/// Threads that solve at once: the pipeline's worker and [`client_workers`].
pub fn workers() -> usize {
    client_workers() + 1
}

async fn reply_ok<M: Message>(q: &Query, m: &M) {
    let key = q.key_expr().clone();
    let b = match encode(m) {
        Ok(b) => b,
        Err(e) => return reply_code(q, ErrorReply::new(ErrorCode::Internal, e.to_string())).await,
    };
    if let Err(e) = q.reply(key, b).encoding(zenarm_client::ask::encoding::<M>()).await {
        eprintln!("kinematics node: reply failed: {e}");
    }
}

async fn reply_error(q: &Query, e: &DecodeError) {
    reply_code(q, ErrorReply::from_decode(e)).await;
}

async fn reply_code(q: &Query, m: ErrorReply) {
    let Ok(b) = encode(&m) else { return };
    if let Err(e) = q.reply_err(b).encoding(zenarm_client::ask::encoding::<ErrorReply>()).await {
        eprintln!("kinematics node: error reply failed: {e}");
    }
}

fn payload(q: &Query) -> Vec<u8> {
    q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default()
}

fn check_joints(model: &RobotModel, q: &[f64], field: &str) -> Result<(), DecodeError> {
    if q.len() != model.dof() {
        return Err(DecodeError::Invalid {
            field: field.into(),
            message: format!("needs {} values, got {}", model.dof(), q.len()),
        });
    }
    if !q.iter().all(|v| v.is_finite()) {
        return Err(DecodeError::Invalid { field: field.into(), message: "not finite".into() });
    }
    Ok(())
}

/// Options that depend on the model: one weight per joint, if any.
fn check_options(model: &RobotModel, o: &IkOptionsMsg) -> Result<(), DecodeError> {
    match &o.weights {
        Some(w) if w.len() != model.dof() => Err(DecodeError::Invalid {
            field: "options.weights".into(),
            message: format!("needs {} values, got {}", model.dof(), w.len()),
        }),
        _ => Ok(()),
    }
}

/// Answers one FK request.
pub fn handle_fk(solver: &dyn IkSolver, bytes: &[u8]) -> Result<FkReply, DecodeError> {
    let r: FkRequest = decode(bytes)?;
    let m = solver.model();
    check_joints(m, &r.joints, "joints")?;
    let t0 = Instant::now();
    let flange =
        m.fk(&r.joints).map_err(|e| DecodeError::Invalid { field: "joints".into(), message: e.to_string() })?;
    let tcp = flange * m.tool();
    Ok(FkReply {
        v: VERSION,
        solver: solver.name().into(),
        flange: PoseMsg::from_pose(&flange),
        tcp: PoseMsg::from_pose(&tcp),
        time_us: t0.elapsed().as_secs_f64() * 1e6,
    })
}

/// Answers one IK request.
pub fn handle_ik(solver: &dyn IkSolver, bytes: &[u8]) -> Result<IkReply, DecodeError> {
    let r: IkRequest = decode(bytes)?;
    let target = r.pose.to_pose()?;
    if let Some(w) = &r.options.weights {
        if w.len() != solver.model().dof() {
            return Err(DecodeError::invalid(
                "options.weights",
                format!("needs {} values, got {}", solver.model().dof(), w.len()),
            ));
        }
    }
    check_joints(solver.model(), &r.current, "current")?;
    let o = r.options.to_options();
    let t0 = Instant::now();
    let res = solver.solve(&target, &r.current, &o);
    Ok(IkReply::from_result(&res, t0.elapsed().as_secs_f64() * 1e6))
}

/// Answers one batch request: the poses in order, until [`MAX_BATCH_SOLVE_MS`] has passed
/// (then `partial`, with the poses solved so far — at least one).
pub fn handle_ik_batch(solver: &dyn IkSolver, bytes: &[u8]) -> Result<IkBatchReply, DecodeError> {
    handle_ik_batch_within(solver, bytes, Duration::from_secs_f64(MAX_BATCH_SOLVE_MS * 1e-3))
}

/// [`handle_ik_batch`] with another time limit.
pub fn handle_ik_batch_within(
    solver: &dyn IkSolver,
    bytes: &[u8],
    limit: Duration,
) -> Result<IkBatchReply, DecodeError> {
    solve_batch(solver, decode(bytes)?, limit)
}

/// [`handle_ik_batch`] for a request in the binary layout (`zenarm_wire::codec::binary`);
/// the caller answers in the same layout.
pub fn handle_ik_batch_binary(solver: &dyn IkSolver, bytes: &[u8]) -> Result<IkBatchReply, DecodeError> {
    solve_batch(solver, decode_binary(bytes)?, Duration::from_secs_f64(MAX_BATCH_SOLVE_MS * 1e-3))
}

/// Solves a decoded batch request within `limit` (see [`handle_ik_batch`]).
fn solve_batch(solver: &dyn IkSolver, r: IkBatchRequest, limit: Duration) -> Result<IkBatchReply, DecodeError> {
    check_joints(solver.model(), &r.seed, "seed")?;
    check_options(solver.model(), &r.options)?;
    let targets = r
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.to_pose().map_err(|e| DecodeError::Invalid { field: format!("poses[{i}]"), message: e.to_string() })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let o = r.options.to_options();
    let t0 = Instant::now();
    let mut seed = r.seed.clone();
    let mut results = Vec::with_capacity(targets.len());
    let mut partial = false;
    for t in &targets {
        if !results.is_empty() && t0.elapsed() > limit {
            partial = true;
            break;
        }
        let res = solver.solve(t, &seed, &o);
        let joints = res.chosen_joints().map(<[f64]>::to_vec);
        if r.chain {
            if let Some(j) = &joints {
                seed.clone_from(j);
            }
        }
        results.push(IkBatchItem { status: IkStatusMsg::from_status(&res.status), joints });
    }
    Ok(IkBatchReply {
        v: VERSION,
        solver: solver.name().into(),
        results,
        partial,
        time_us: t0.elapsed().as_secs_f64() * 1e6,
    })
}

/// One request in hand: the query, its payload's size, its client and its work (solve and
/// answer it).
struct Job {
    query: Query,
    bytes: usize,
    client: String,
    run: Box<dyn FnOnce(&Query) + Send>,
}

/// The requests in hand: the pipeline's, and each client's in turn.
#[derive(Default)]
struct Queues {
    pipeline: std::collections::VecDeque<Job>,
    /// Clients with requests waiting, in the order of their turns.
    clients: std::collections::VecDeque<(String, std::collections::VecDeque<Job>)>,
    /// Requests in hand by client (waiting or solving).
    in_hand: std::collections::HashMap<String, usize>,
    pending: usize,
    bytes: usize,
    closed: bool,
}

/// A pipeline batch's request bytes and its encoded answer.
type LastBatch = (Vec<u8>, Vec<u8>);

/// The node's workers and their queues.
struct Work {
    q: std::sync::Mutex<Queues>,
    /// The pipeline's last binary batch and its encoded answer: a re-ask of the same batch
    /// (the controller's, after a lost message: `replicas.rs`) is answered from it, not
    /// solved again — so a slow node asked twice does not solve twice. One entry, at most
    /// a request's and an answer's size.
    last_pipeline: Arc<std::sync::Mutex<Option<LastBatch>>>,
    pipeline_ready: std::sync::Condvar,
    clients_ready: std::sync::Condvar,
}

/// Why a request was not taken.
enum Full {
    /// [`MAX_PENDING`] or [`MAX_PENDING_BYTES`] reached.
    Node,
    /// The client has [`MAX_PENDING_PER_CLIENT`] in hand.
    Client,
}

/// Lowers the calling thread's priority to `nice` (Linux: a thread's own nice value).
fn lower_priority(nice: i32) {
    // A thread's nice value: setpriority(PRIO_PROCESS, 0, …) applies to the calling thread
    // on Linux. Refused (a container without the right) is harmless: it stays at 0.
    let _ = zenarm_controller::rt::set_thread_nice(nice);
}

impl Work {
    fn start(client_threads: usize) -> Result<Arc<Self>, NodeError> {
        let w = Arc::new(Self {
            q: std::sync::Mutex::new(Queues::default()),
            last_pipeline: Arc::new(std::sync::Mutex::new(None)),
            pipeline_ready: std::sync::Condvar::new(),
            clients_ready: std::sync::Condvar::new(),
        });
        let spawn = |name: String, pipeline: bool| {
            let w = w.clone();
            std::thread::Builder::new()
                .name(name)
                .spawn(move || {
                    if !pipeline {
                        lower_priority(CLIENT_NICE);
                    }
                    while let Some(job) = w.next(pipeline) {
                        let Job { query, bytes, client, run } = job;
                        run(&query);
                        w.done(bytes, &client);
                    }
                })
                .map(|_| ())
                .map_err(|e| NodeError::Zenoh(format!("kinematics worker: {e}")))
        };
        spawn("zenarm-kin-pipeline".into(), true)?;
        for i in 0..client_threads {
            spawn(format!("zenarm-kin-{i}"), false)?;
        }
        Ok(w)
    }

    /// The next job of a worker (the pipeline's worker takes only the pipeline's); `None`
    /// once closed.
    fn next(&self, pipeline: bool) -> Option<Job> {
        let mut q = self.q.lock().ok()?;
        loop {
            if q.closed {
                return None;
            }
            if pipeline {
                if let Some(j) = q.pipeline.pop_front() {
                    return Some(j);
                }
                q = self.pipeline_ready.wait(q).ok()?;
                continue;
            }
            if let Some((client, mut jobs)) = q.clients.pop_front() {
                let j = jobs.pop_front();
                if !jobs.is_empty() {
                    q.clients.push_back((client, jobs)); // its next request waits for its next turn
                }
                if j.is_some() {
                    return j;
                }
                continue;
            }
            q = self.clients_ready.wait(q).ok()?;
        }
    }

    fn done(&self, bytes: usize, client: &str) {
        if let Ok(mut q) = self.q.lock() {
            q.pending -= 1;
            q.bytes -= bytes;
            if let Some(n) = q.in_hand.get_mut(client) {
                *n -= 1;
                if *n == 0 {
                    q.in_hand.remove(client);
                }
            }
        }
    }

    /// Queues `job` for the pipeline's worker or in its client's turn; when full, gives it
    /// back with why.
    fn push(&self, pipeline: bool, mut job: Job) -> Result<(), Box<(Full, Job)>> {
        let Ok(mut q) = self.q.lock() else { return Err(Box::new((Full::Node, job))) };
        if q.pending >= MAX_PENDING || q.bytes + job.bytes > MAX_PENDING_BYTES {
            return Err(Box::new((Full::Node, job)));
        }
        // More clients than the table keeps share one queue.
        if pipeline {
            job.client = String::new();
        } else if !(q.in_hand.contains_key(&job.client) || q.in_hand.len() < MAX_CLIENTS) {
            job.client = "*".to_string();
        }
        let client = job.client.clone();
        let n = q.in_hand.get(&client).copied().unwrap_or(0);
        if !pipeline && n >= MAX_PENDING_PER_CLIENT {
            return Err(Box::new((Full::Client, job)));
        }
        q.pending += 1;
        q.bytes += job.bytes;
        *q.in_hand.entry(client.clone()).or_default() += 1;
        if pipeline {
            q.pipeline.push_back(job);
            self.pipeline_ready.notify_one();
        } else {
            match q.clients.iter_mut().find(|(c, _)| *c == client) {
                Some((_, jobs)) => jobs.push_back(job),
                None => q.clients.push_back((client, std::collections::VecDeque::from([job]))),
            }
            self.clients_ready.notify_one();
        }
        Ok(())
    }

    /// Solves `f` on a worker and answers `q` with it, or answers `busy` at once.
    fn take<R: Message + Send + Sync + 'static>(
        &self,
        q: Query,
        pipeline: bool,
        f: impl FnOnce() -> Result<R, DecodeError> + Send + 'static,
    ) {
        self.take_run(
            q,
            pipeline,
            Box::new(move |q: &Query| match f() {
                Ok(r) => reply_ok_wait(q, &r),
                Err(e) => reply_code_wait(q, ErrorReply::from_decode(&e)),
            }),
        );
    }

    /// A batch request: answered in the binary layout when it came in it (its zenoh
    /// encoding, [`is_binary`]), in JSON otherwise.
    fn take_batch(&self, q: Query, pipeline: bool, solver: Arc<dyn IkSolver>) {
        let bytes = payload(&q);
        if !q.encoding().is_some_and(|e| is_binary(&e.to_string())) {
            return self.take(q, pipeline, move || handle_ik_batch(solver.as_ref(), &bytes));
        }
        if !pipeline {
            return self.take_run(
                q,
                pipeline,
                Box::new(move |q: &Query| match handle_ik_batch_binary(solver.as_ref(), &bytes) {
                    Ok(r) => reply_binary_wait(q, &r),
                    Err(e) => reply_code_wait(q, ErrorReply::from_decode(&e)),
                }),
            );
        }
        let last = self.last_pipeline.clone();
        self.take_run(
            q,
            pipeline,
            Box::new(move |q: &Query| {
                let known =
                    last.lock().ok().and_then(|l| l.as_ref().filter(|(r, _)| *r == bytes).map(|(_, a)| a.clone()));
                if let Some(answer) = known {
                    return reply_bytes_wait(q, answer, Encoding::from(binary_encoding_of::<IkBatchReply>()));
                }
                let r = match handle_ik_batch_binary(solver.as_ref(), &bytes) {
                    Ok(r) => r,
                    Err(e) => return reply_code_wait(q, ErrorReply::from_decode(&e)),
                };
                match encode_binary(&r) {
                    Ok(answer) => {
                        if let Ok(mut l) = last.lock() {
                            *l = Some((bytes, answer.clone()));
                        }
                        reply_bytes_wait(q, answer, Encoding::from(binary_encoding_of::<IkBatchReply>()));
                    }
                    Err(e) => reply_code_wait(q, ErrorReply::new(ErrorCode::Internal, e.to_string())),
                }
            }),
        );
    }

    /// Queues `run` (solve and answer `q`), or answers `busy` at once.
    fn take_run(&self, q: Query, pipeline: bool, run: Box<dyn FnOnce(&Query) + Send>) {
        let client = q.parameters().get("client").unwrap_or("").chars().take(64).collect::<String>();
        let bytes = q.payload().map_or(0, |p| p.len());
        match self.push(pipeline, Job { query: q, bytes, client, run }) {
            Ok(()) => {}
            Err(full) => {
                let (why, job) = *full;
                let m = match why {
                    Full::Node => format!(
                        "the kinematics node has {MAX_PENDING} requests or {} MiB in hand (MAX_PENDING, MAX_PENDING_BYTES): ask again",
                        MAX_PENDING_BYTES >> 20
                    ),
                    Full::Client => format!(
                        "this client has {MAX_PENDING_PER_CLIENT} requests in hand (MAX_PENDING_PER_CLIENT): wait for their answers"
                    ),
                };
                reply_code_wait(&job.query, ErrorReply::new(ErrorCode::Busy, m));
            }
        }
    }

    /// Ends the workers (those solving finish their request).
    fn close(&self) {
        if let Ok(mut q) = self.q.lock() {
            q.closed = true;
        }
        self.pipeline_ready.notify_all();
        self.clients_ready.notify_all();
    }
}

/// Answers `q` with `m` from a worker thread (zenoh's blocking API).
fn reply_ok_wait<M: Message>(q: &Query, m: &M) {
    use zenoh::Wait;
    let key = q.key_expr().clone();
    match encode(m) {
        Ok(b) => {
            if let Err(e) = q.reply(key, b).encoding(zenarm_client::ask::encoding::<M>()).wait() {
                eprintln!("kinematics node: reply failed: {e}");
            }
        }
        Err(e) => reply_code_wait(q, ErrorReply::new(ErrorCode::Internal, e.to_string())),
    }
}

/// [`reply_ok_wait`] in the binary layout.
fn reply_binary_wait<M: Binary>(q: &Query, m: &M) {
    use zenoh::Wait;
    let key = q.key_expr().clone();
    match encode_binary(m) {
        Ok(b) => {
            if let Err(e) = q.reply(key, b).encoding(Encoding::from(binary_encoding_of::<M>())).wait() {
                eprintln!("kinematics node: reply failed: {e}");
            }
        }
        Err(e) => reply_code_wait(q, ErrorReply::new(ErrorCode::Internal, e.to_string())),
    }
}

/// [`reply_ok_wait`] with an answer already encoded.
fn reply_bytes_wait(q: &Query, bytes: Vec<u8>, encoding: Encoding) {
    use zenoh::Wait;
    if let Err(e) = q.reply(q.key_expr().clone(), bytes).encoding(encoding).wait() {
        eprintln!("kinematics node: reply failed: {e}");
    }
}

/// [`reply_ok_wait`] for an error.
fn reply_code_wait(q: &Query, m: ErrorReply) {
    use zenoh::Wait;
    let Ok(b) = encode(&m) else { return };
    if let Err(e) = q.reply_err(b).encoding(zenarm_client::ask::encoding::<ErrorReply>()).wait() {
        eprintln!("kinematics node: error reply failed: {e}");
    }
}

/// An instance name of this process: `p<pid>-<4 random hex digits>` (unique among the
/// replicas of a solver unless one is given).
pub fn default_instance() -> String {
    let mut b = [0u8; 2];
    let r = getrandom::fill(&mut b).map(|()| u16::from_le_bytes(b)).unwrap_or(0);
    format!("p{}-{r:04x}", std::process::id())
}

/// Runs a kinematics node on `session` until `shutdown` resolves, as the replica
/// [`default_instance`].
pub async fn run(
    session: Session,
    robot: &str,
    solver: Arc<dyn IkSolver>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    run_as(session, robot, solver, &default_instance(), shutdown).await
}

/// Runs a kinematics node as the replica `instance` of its solver: the solver's shared
/// services (`kin/<solver>/{fk,ik,ik_batch}`, which zenoh routes to one of the replicas),
/// its own batch service (`kin/<solver>/ik_batch/<instance>`, where the controller's
/// pipeline sends a batch to the replica it chose) and its liveliness token
/// (`alive/kin-<solver>/<instance>`), until `shutdown` resolves.
pub async fn run_as(
    session: Session,
    robot: &str,
    solver: Arc<dyn IkSolver>,
    instance: &str,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    if !keys::valid_name(robot) {
        return Err(NodeError::Name(robot.into()));
    }
    if !keys::valid_name(instance) {
        return Err(NodeError::Name(instance.into()));
    }
    let name = solver.name();
    let fk = session.declare_queryable(keys::kin(robot, name, KinService::Fk)).await?;
    let ik = session.declare_queryable(keys::kin(robot, name, KinService::Ik)).await?;
    let batch = session.declare_queryable(keys::kin(robot, name, KinService::IkBatch)).await?;
    let own = session.declare_queryable(keys::kin_replica(robot, name, instance)).await?;
    let _token = session.liveliness().declare_token(keys::kin_alive(robot, name, instance)).await?;
    let work = Work::start(client_workers())?;
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = fk.recv_async() => {
                let Ok(q) = q else { break };
                // FK is a few hundred nanoseconds: answered here.
                match handle_fk(solver.as_ref(), &payload(&q)) {
                    Ok(r) => reply_ok(&q, &r).await,
                    Err(e) => reply_error(&q, &e).await,
                }
            }
            q = ik.recv_async() => {
                let Ok(q) = q else { break };
                if solver.fixed_cost() {
                    // A closed form is a few microseconds: answered here, as FK is (a hop
                    // to a worker thread cost more than the solve).
                    match handle_ik(solver.as_ref(), &payload(&q)) {
                        Ok(r) => reply_ok(&q, &r).await,
                        Err(e) => reply_error(&q, &e).await,
                    }
                    continue;
                }
                let (s, bytes) = (solver.clone(), payload(&q));
                work.take(q, false, move || handle_ik(s.as_ref(), &bytes));
            }
            q = batch.recv_async() => {
                let Ok(q) = q else { break };
                work.take_batch(q, false, solver.clone());
            }
            q = own.recv_async() => {
                let Ok(q) = q else { break };
                // The replica's own key: the controller's pipeline.
                work.take_batch(q, true, solver.clone());
            }
        }
    }
    work.close();
    Ok(())
}
