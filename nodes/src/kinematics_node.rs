//! The kinematics node: the thesis's key idea — kinematics on a separate, possibly remote,
//! PC — as three zenoh queryables and a liveliness token:
//!
//! - `zenarm/<robot>/kin/<solver>/fk`: [`FkRequest`] → [`FkReply`]
//! - `zenarm/<robot>/kin/<solver>/ik`: [`IkRequest`] → [`IkReply`] (all solutions, chosen, status, time)
//! - `zenarm/<robot>/kin/<solver>/ik_batch`: [`IkBatchRequest`] → [`IkBatchReply`]
//! - liveliness token `zenarm/<robot>/alive/kin-<solver>`
//!
//! Several nodes with different solvers can run at once; a client asks one by name or
//! all of them with `kin/*/ik`. A malformed request gets `reply_err` with an
//! [`ErrorReply`] saying what was wrong; it never stops the node.
//!
//! **Bounded work** (`docs/reliability.md`): every request is bounded by the wire before it
//! is solved (poses per batch, the iterative time budget ≤ 50 ms). FK and a closed-form IK
//! (a few microseconds, [`IkSolver::fixed_cost`]) are answered at once; iterative IK and
//! every batch run off the zenoh event loop on at most [`workers`] threads, first come
//! first served, with at most
//! [`MAX_PENDING`] requests in hand (more are answered `busy` at once); a batch stops
//! after [`MAX_BATCH_SOLVE_MS`] and answers the poses solved so far (`partial`). One
//! client cannot hold the node: the longest a request waits is the pending ones' bounded
//! work shared by the workers.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use zenarm_wire::limits::MAX_BATCH_SOLVE_MS;

use zenarm_kinematics::RobotModel;
use zenarm_kinematics::ik::{IkSolver, analytic::AnalyticSolver, iterative::IterativeSolver};
use zenarm_wire::codec::{DecodeError, Message, decode, encode, encoding_of};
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

/// Threads that solve at once: the machine's cores, 1 to 8.
pub fn workers() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 8)
}

fn json_encoding<M: Message>() -> Encoding {
    Encoding::from(encoding_of::<M>())
}

async fn reply_ok<M: Message>(q: &Query, m: &M) {
    let key = q.key_expr().clone();
    let b = match encode(m) {
        Ok(b) => b,
        Err(e) => return reply_code(q, ErrorReply::new(ErrorCode::Internal, e.to_string())).await,
    };
    if let Err(e) = q.reply(key, b).encoding(json_encoding::<M>()).await {
        eprintln!("kinematics node: reply failed: {e}");
    }
}

async fn reply_error(q: &Query, e: &DecodeError) {
    reply_code(q, ErrorReply::from_decode(e)).await;
}

async fn reply_code(q: &Query, m: ErrorReply) {
    let Ok(b) = encode(&m) else { return };
    if let Err(e) = q.reply_err(b).encoding(json_encoding::<ErrorReply>()).await {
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
    let r: IkBatchRequest = decode(bytes)?;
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

/// The requests in hand and the workers: a request waits for a worker in arrival order.
struct Work {
    pending: AtomicUsize,
    workers: tokio::sync::Semaphore,
}

impl Work {
    /// Solves `f` on a worker and answers `q`, unless too many requests are in hand.
    fn take<R: Message + Send + Sync + 'static>(
        self: &Arc<Self>,
        q: Query,
        f: impl FnOnce() -> Result<R, DecodeError> + Send + 'static,
    ) {
        if self.pending.fetch_add(1, Ordering::AcqRel) >= MAX_PENDING {
            self.pending.fetch_sub(1, Ordering::AcqRel);
            tokio::spawn(async move {
                let m = ErrorReply::new(
                    ErrorCode::Busy,
                    format!("the kinematics node has {MAX_PENDING} requests in hand (MAX_PENDING): ask again"),
                );
                reply_code(&q, m).await;
            });
            return;
        }
        let work = self.clone();
        tokio::spawn(async move {
            let out = match work.workers.acquire().await {
                Ok(_permit) => tokio::task::spawn_blocking(f).await,
                Err(_) => return,
            };
            match out {
                Ok(Ok(r)) => reply_ok(&q, &r).await,
                Ok(Err(e)) => reply_error(&q, &e).await,
                Err(e) => {
                    reply_code(&q, ErrorReply::new(ErrorCode::Internal, format!("solver task failed: {e}"))).await
                }
            }
            work.pending.fetch_sub(1, Ordering::AcqRel);
        });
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
    let work = Arc::new(Work { pending: AtomicUsize::new(0), workers: tokio::sync::Semaphore::new(workers()) });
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
                work.take(q, move || handle_ik(s.as_ref(), &bytes));
            }
            q = batch.recv_async() => {
                let Ok(q) = q else { break };
                let (s, bytes) = (solver.clone(), payload(&q));
                work.take(q, move || handle_ik_batch(s.as_ref(), &bytes));
            }
            q = own.recv_async() => {
                let Ok(q) = q else { break };
                let (s, bytes) = (solver.clone(), payload(&q));
                work.take(q, move || handle_ik_batch(s.as_ref(), &bytes));
            }
        }
    }
    Ok(())
}
