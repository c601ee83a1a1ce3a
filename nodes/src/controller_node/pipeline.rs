//! The remote-IK pipeline (the thesis's key idea): a path of flange poses (and joint runs)
//! is solved on the selected kinematics node in chained batches *ahead* of the control loop
//! and handed to it through a bounded buffer — the look-ahead. The loop never waits: if the
//! node stops answering the buffer runs dry and the core's IK-pipeline watchdog makes a
//! controlled stop on the path. Each batch is asked through the live replicas of the
//! solver ([`super::replicas`]): a replica that does not answer within the hedge delay, or
//! loses its token, has its batch sent to the next one, so the look-ahead absorbs a node's
//! death and only the loss of every replica stops the robot. Every solution is checked ([`super::verify`]) before it
//! joins the buffer.

use std::sync::atomic::Ordering;
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use zenarm_controller::safety::StopCause;
use zenarm_kinematics::Pose;
use zenarm_wire::msg::*;
use zenoh::Session;

use super::control_loop::Pipe;
use super::shared::Shared;
use super::verify::Verifier;

/// Prints each batch's size and round trip, and every batch left unanswered, to stderr —
/// as `ZENARM_DEBUG_PIPELINE=1` does (`docs/network.md`); for a test that wants the trace
/// in its report of a failure.
pub fn trace_batches(on: bool) {
    TRACE.store(on, Ordering::Relaxed);
}

static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Poses per batch IK request, at least.
pub const BATCH: usize = 50;

/// Poses per batch IK request, at most (batches grow to cover two of the slowest recent
/// round trips).
pub const MAX_BATCH: usize = 2000;

/// One set-point of a path for the pipeline: a flange pose to solve, or joints as they are.
#[derive(Debug, Clone, Copy)]
pub(crate) enum PathPoint {
    /// Solved by the kinematics node (chained, keep configuration).
    Pose(PoseMsg),
    /// Passed through (joint moves, dwells).
    Joints([f64; 6]),
}

/// A path, one set-point per control period, computed on demand (nothing of the size of
/// the path is allocated for it).
pub(crate) trait PathSource: Send + Sync {
    /// Set-points in all.
    fn len(&self) -> usize;
    /// Set-point `i`.
    fn point(&self, i: usize) -> PathPoint;
    /// The end of the run of set-points of the same kind (poses or joints) that starts at `i`.
    fn run_end(&self, i: usize) -> usize;
}

/// What a path's producer needs.
pub(crate) struct Producer {
    /// The replicas each batch is asked through (failing over between them).
    pub replicas: Arc<super::replicas::Replicas>,
    pub session: Session,
    pub key: String,
    pub shared: Arc<Shared>,
    pub pipe: mpsc::SyncSender<Pipe>,
    pub verifier: Arc<Verifier>,
    /// The look-ahead, in control cycles.
    pub lookahead: usize,
    /// The control period (s).
    pub dt: f64,
}

impl Producer {
    /// How long a request may take: as long as the look-ahead covers, at least 200 ms.
    pub fn timeout(&self) -> Duration {
        Duration::from_secs_f64((self.lookahead as f64 * self.dt).max(0.2))
    }
}

/// Puts one message into the look-ahead buffer: at once while it has room (a solved batch
/// goes in as one burst, so the loop never sees a gap between its points), polling every
/// 0.5 ms while it is full. `false` when the control thread has gone.
pub(crate) async fn hand_over(pipe: &mpsc::SyncSender<Pipe>, mut m: Pipe) -> bool {
    loop {
        match pipe.try_send(m) {
            Ok(()) => return true,
            Err(mpsc::TrySendError::Full(back)) => {
                m = back;
                tokio::time::sleep(Duration::from_micros(500)).await;
            }
            Err(mpsc::TrySendError::Disconnected(_)) => return false,
        }
    }
}

/// A chained, keep-configuration batch request from `seed`.
pub(crate) fn batch_request(poses: Vec<PoseMsg>, seed: [f64; 6]) -> IkBatchRequest {
    IkBatchRequest {
        v: VERSION,
        poses,
        seed: seed.to_vec(),
        chain: true,
        options: IkOptionsMsg { keep_configuration: true, ..Default::default() },
    }
}

/// Starts a path in the control loop and its producer: runs of poses go to the kinematics
/// node at `key` in chained batches, one request in flight while the previous batch is
/// handed over; runs of joints are handed over as they are (and the first batch of the run
/// of poses after them is asked for meanwhile, seeded by their last joints). `false` when
/// the control thread has gone.
pub(crate) async fn start_path(
    p: Producer,
    (id, at_ns): (u64, u64),
    targets: Arc<dyn PathSource>,
    seed0: [f64; 6],
    rtt0: Duration,
) -> bool {
    if !hand_over(&p.pipe, Pipe::Start(id, at_ns)).await {
        return false;
    }
    tokio::spawn(produce(p, id, targets, seed0, rtt0));
    true
}

async fn produce(p: Producer, id: u64, targets: Arc<dyn PathSource>, seed0: [f64; 6], rtt0: Duration) {
    let len = targets.len();
    let timeout = p.timeout();
    let dt = p.dt;
    let request = |from: usize, n: usize, seed: [f64; 6]| {
        let end = (from + n).min(targets.run_end(from));
        let poses: Vec<PoseMsg> = (from..end)
            .filter_map(|i| match targets.point(i) {
                PathPoint::Pose(m) => Some(m),
                PathPoint::Joints(_) => None,
            })
            .collect();
        let req = batch_request(poses, seed);
        let (session, key, replicas) = (p.session.clone(), p.key.clone(), p.replicas.clone());
        // The verification of every solution, run on each replica's answer: one that fails
        // rejects its replica and the batch goes to the next (replicas.rs).
        let check = solutions_pass(p.verifier.clone(), req.poses.clone(), seed, dt);
        let sent = Instant::now();
        tokio::spawn(async move {
            (replicas.ask_checked(&session, &key, &req, timeout, &check).await, req.poses, sent.elapsed())
        })
    };
    let debug = TRACE.load(Ordering::Relaxed) || std::env::var_os("ZENARM_DEBUG_PIPELINE").is_some(); // once per motion
    // A batch covers half the look-ahead, or two of the slowest recent round trips if that
    // is more, so that the loop does not run dry while the next one is on its way; the
    // look-ahead is the user's statement of the link's worst round trip (docs/network.md).
    // The slowest of the last eight round trips sizes the next batch (a jittery link's next
    // answer may well be slower than its last).
    let lookahead = p.lookahead;
    let size = |slowest: Duration| {
        ((slowest.as_secs_f64() / dt * 2.0).ceil() as usize).max(lookahead / 2).clamp(BATCH, MAX_BATCH)
    };
    let mut rtts = [rtt0; 8];
    let mut k = 0usize;
    let mut last = seed0;
    let mut inflight = None;
    let mut from = 0usize;
    let fail = |cause| {
        let pipe = p.pipe.clone();
        async move {
            let _ = hand_over(&pipe, Pipe::Fail(id, cause)).await;
        }
    };
    let ended = || p.shared.ended.load(Ordering::Relaxed) >= id;
    while from < len {
        if ended() {
            return; // the motion ended (stopped): nothing more to solve for it
        }
        let end = targets.run_end(from);
        if let PathPoint::Joints(_) = targets.point(from) {
            if let (PathPoint::Joints(q), true) = (targets.point(end - 1), end < len) {
                inflight = Some((end, request(end, size(rtt0), q)));
            }
            for i in from..end {
                if let PathPoint::Joints(q) = targets.point(i) {
                    if ended() || !hand_over(&p.pipe, Pipe::Point(id, q)).await {
                        return;
                    }
                    last = q;
                }
            }
            from = end;
            continue;
        }
        let (at, handle) = match inflight.take() {
            Some((at, h)) if at == from => (at, h),
            _ => {
                let slowest = rtts.iter().max().copied().unwrap_or(rtt0);
                (from, request(from, size(slowest), last))
            }
        };
        let (r, asked, rtt) = match handle.await {
            Ok((Some(r), asked, rtt)) => (r, asked, rtt),
            other => {
                if debug {
                    let (n, took) = other.as_ref().map_or((0, Duration::ZERO), |(_, a, t)| (a.len(), *t));
                    eprintln!(
                        "pipeline: batch at {at}: {n} poses unanswered after {:.1} ms (budget {:.0} ms, {} failovers, {} re-asks, {} rejections so far)",
                        took.as_secs_f64() * 1e3,
                        timeout.as_secs_f64() * 1e3,
                        p.replicas.failovers.load(Ordering::Relaxed),
                        p.replicas.reasks.load(Ordering::Relaxed),
                        p.replicas.rejections.load(Ordering::Relaxed),
                    );
                }
                fail(StopCause::IkPipelineWatchdog).await;
                return;
            }
        };
        if ended() {
            return;
        }
        rtts[k % rtts.len()] = rtt;
        k += 1;
        p.shared.ik_rtt_us.store(rtt.as_micros() as u64, Ordering::Relaxed);
        let slowest = rtts.iter().max().copied().unwrap_or(rtt);
        if debug {
            eprintln!("pipeline: batch at {at}: {} poses in {:.1} ms", r.results.len(), rtt.as_secs_f64() * 1e3);
        }
        // A reply may be partial (the node's time per batch ran out); more answers than
        // poses asked is not a reply to this request.
        if r.results.is_empty() || r.results.len() > asked.len() {
            fail(if r.results.is_empty() {
                StopCause::IkPipelineWatchdog
            } else {
                StopCause::RejectedSolution { check: zenarm_controller::safety::SolutionCheck::Shape }
            })
            .await;
            return;
        }
        let next = at + r.results.len();
        let tail = r.results.last().and_then(|i| i.joints.as_ref()).filter(|j| j.len() == 6);
        if next < len && matches!(targets.point(next), PathPoint::Pose(_)) {
            let Some(j) = tail else {
                fail(StopCause::Unreachable).await;
                return;
            };
            let mut seed = [0.0; 6];
            seed.copy_from_slice(j);
            inflight = Some((next, request(next, size(slowest), seed)));
        }
        for (item, pose) in r.results.iter().zip(&asked) {
            let (IkStatusMsg::Exact, Some(j)) = (&item.status, &item.joints) else {
                fail(StopCause::Unreachable).await;
                return;
            };
            let q = match pose
                .to_pose()
                .map_err(|_| zenarm_controller::safety::SolutionCheck::Shape)
                .and_then(|asked| p.verifier.check(&asked, j, &last, dt))
            {
                Ok(q) => q,
                Err(check) => {
                    p.shared.rejected.fetch_add(1, Ordering::Relaxed);
                    eprintln!(
                        "controller node: a solution of `{}` on {} failed the {} check: stopping on the path",
                        r.solver,
                        p.key,
                        check.name()
                    );
                    fail(StopCause::RejectedSolution { check }).await;
                    return;
                }
            };
            if ended() || !hand_over(&p.pipe, Pipe::Point(id, q)).await {
                return;
            }
            last = q;
        }
        from = next;
    }
    let _ = hand_over(&p.pipe, Pipe::End(id)).await;
}

/// The check of a batch's answer before it is taken: every exact solution passes the
/// verification ([`super::verify`]) against the one before it (the first against `seed`),
/// each step allowed `dt` — what the producer checks again before it moves the robot. A
/// pose without a solution is not the replica's fault (the caller stops `unreachable`).
pub(crate) fn solutions_pass(
    verifier: Arc<super::verify::Verifier>,
    poses: Vec<PoseMsg>,
    seed: [f64; 6],
    dt: f64,
) -> impl Fn(&IkBatchReply) -> bool + Send + Sync + 'static {
    move |r: &IkBatchReply| {
        if r.results.len() > poses.len() {
            return false;
        }
        let mut prev = seed;
        for (item, pose) in r.results.iter().zip(&poses) {
            let (IkStatusMsg::Exact, Some(j)) = (&item.status, &item.joints) else { return true };
            let Ok(asked) = pose.to_pose() else { return false };
            match verifier.check(&asked, j, &prev, dt) {
                Ok(q) => prev = q,
                Err(_) => return false,
            }
        }
        true
    }
}

/// A path of flange poses only, as a closure of the index.
pub(crate) struct PosePath<F: Fn(usize) -> Pose + Send + Sync> {
    pub len: usize,
    pub at: F,
}

impl<F: Fn(usize) -> Pose + Send + Sync> PathSource for PosePath<F> {
    fn len(&self) -> usize {
        self.len
    }
    fn point(&self, i: usize) -> PathPoint {
        PathPoint::Pose(PoseMsg::from_pose(&(self.at)(i)))
    }
    fn run_end(&self, _: usize) -> usize {
        self.len
    }
}
