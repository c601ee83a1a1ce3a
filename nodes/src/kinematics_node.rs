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

use std::sync::Arc;
use std::time::Instant;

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
    /// The closed form (articulated arms with a spherical wrist).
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

fn json_encoding<M: Message>() -> Encoding {
    Encoding::from(encoding_of::<M>())
}

async fn reply_ok<M: Message>(q: &Query, m: &M) {
    let key = q.key_expr().clone();
    if let Err(e) = q.reply(key, encode(m)).encoding(json_encoding::<M>()).await {
        eprintln!("kinematics node: reply failed: {e}");
    }
}

async fn reply_error(q: &Query, e: &DecodeError) {
    let m = ErrorReply::from_decode(e);
    if let Err(e) = q.reply_err(encode(&m)).encoding(json_encoding::<ErrorReply>()).await {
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
    check_joints(solver.model(), &r.current, "current")?;
    let o = r.options.to_options();
    let t0 = Instant::now();
    let res = solver.solve(&target, &r.current, &o);
    Ok(IkReply::from_result(&res, t0.elapsed().as_secs_f64() * 1e6))
}

/// Answers one batch request.
pub fn handle_ik_batch(solver: &dyn IkSolver, bytes: &[u8]) -> Result<IkBatchReply, DecodeError> {
    let r: IkBatchRequest = decode(bytes)?;
    if r.poses.len() > MAX_BATCH {
        return Err(DecodeError::Invalid {
            field: "poses".into(),
            message: format!("at most {MAX_BATCH} poses per request, got {}", r.poses.len()),
        });
    }
    check_joints(solver.model(), &r.seed, "seed")?;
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
    for t in &targets {
        let res = solver.solve(t, &seed, &o);
        let joints = res.chosen_joints().map(<[f64]>::to_vec);
        if r.chain {
            if let Some(j) = &joints {
                seed.clone_from(j);
            }
        }
        results.push(IkBatchItem { status: IkStatusMsg::from_status(&res.status), joints });
    }
    Ok(IkBatchReply { v: VERSION, solver: solver.name().into(), results, time_us: t0.elapsed().as_secs_f64() * 1e6 })
}

/// Runs a kinematics node on `session` until `shutdown` resolves.
pub async fn run(
    session: Session,
    robot: &str,
    solver: Arc<dyn IkSolver>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    if !keys::valid_name(robot) {
        return Err(NodeError::Name(robot.into()));
    }
    let name = solver.name();
    let fk = session.declare_queryable(keys::kin(robot, name, KinService::Fk)).await?;
    let ik = session.declare_queryable(keys::kin(robot, name, KinService::Ik)).await?;
    let batch = session.declare_queryable(keys::kin(robot, name, KinService::IkBatch)).await?;
    let _token = session.liveliness().declare_token(keys::alive(robot, &format!("kin-{name}"))).await?;
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = fk.recv_async() => {
                let Ok(q) = q else { break };
                match handle_fk(solver.as_ref(), &payload(&q)) {
                    Ok(r) => reply_ok(&q, &r).await,
                    Err(e) => reply_error(&q, &e).await,
                }
            }
            q = ik.recv_async() => {
                let Ok(q) = q else { break };
                match handle_ik(solver.as_ref(), &payload(&q)) {
                    Ok(r) => reply_ok(&q, &r).await,
                    Err(e) => reply_error(&q, &e).await,
                }
            }
            q = batch.recv_async() => {
                let Ok(q) = q else { break };
                // A batch may take milliseconds: solve it off the async threads.
                let s = solver.clone();
                let bytes = payload(&q);
                let out = tokio::task::spawn_blocking(move || handle_ik_batch(s.as_ref(), &bytes)).await;
                match out {
                    Ok(Ok(r)) => reply_ok(&q, &r).await,
                    Ok(Err(e)) => reply_error(&q, &e).await,
                    Err(e) => reply_error(&q, &DecodeError::Invalid { field: "request".into(), message: format!("solver task failed: {e}") }).await,
                }
            }
        }
    }
    Ok(())
}
