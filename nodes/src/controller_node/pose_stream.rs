//! The Cartesian client stream (`stream/pose`, and the jog loop's poses): the poses that
//! arrived since the last request go to the selected kinematics node as one chained batch
//! (seeded by the last solution, keeping the configuration); each solution is checked
//! ([`super::verify`]) and joins the joint set-point stream.
//!
//! No answer within `timeout` (80 % of the set-point watchdog) stops the robot with cause
//! `ik-pipeline-watchdog`; a pose without a solution with `unreachable`; a solution that
//! fails its check with `rejected-solution`. While the robot moves, the wait ends `timeout`
//! after the last set-point delivered (the control loop's watchdog runs from that one, so
//! the pipeline names the IK's silence before the loop would call it a silent stream), but
//! never sooner than 3/8 of `timeout` after the request (a client that is itself late is
//! the stream's fault, not the IK's).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use zenarm_controller::group::GroupState;
use zenarm_controller::safety::StopCause;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use super::context::{Node, PoseIn};
use super::control_loop::StreamPoint;
use super::pipeline::{BATCH, batch_request};

/// Runs the Cartesian stream until its queue closes.
pub(crate) async fn run(node: Arc<Node>, mut rx: tokio::sync::mpsc::Receiver<PoseIn>) {
    let timeout = Duration::from_secs_f64(node.cfg.stream_timeout_ms * 0.8e-3);
    let stop = |cause: StopCause| node.shared.demand_stop(cause);
    // The last solution delivered and when its pose arrived (monotonic ns).
    let mut last: Option<([f64; 6], u64)> = None;
    let mut delivered: Option<Instant> = None;
    while let Some(first) = rx.recv().await {
        let mut batch = vec![first];
        while batch.len() < BATCH {
            match rx.try_recv() {
                Ok(p) => batch.push(p),
                Err(_) => break,
            }
        }
        // Poses that arrived before the latest stop are not solved: the stop discarded them.
        let halts = node.shared.halts();
        batch.retain(|p| p.halts == halts);
        if batch.is_empty() {
            (last, delivered) = (None, None);
            continue;
        }
        let poses: Vec<PoseMsg> = batch.iter().map(|p| PoseMsg::from_pose(&p.pose)).collect();
        let Some(snap) = node.shared.snapshot() else { continue };
        if !matches!(snap.group, GroupState::Standby | GroupState::Moving) {
            (last, delivered) = (None, None); // stopped or not powered: the set-points would be refused anyway
            continue;
        }
        // Within a running stream, chain from the last solution; otherwise from the joints.
        let (seed, seed_at) = match (snap.group, last) {
            (GroupState::Moving, Some((q, at))) => (q, Some(at)),
            _ => (snap.joints, None),
        };
        let key = keys::kin(&node.robot, &node.solver_name(), keys::KinService::IkBatch);
        let req = batch_request(poses, seed);
        let wait = match (snap.group, delivered) {
            (GroupState::Moving, Some(t)) => {
                (t + timeout).saturating_duration_since(Instant::now()).max(timeout * 3 / 8)
            }
            _ => timeout,
        };
        // Each replica's answer checked as it arrives (the same checks as below): a wrong
        // one rejects its replica and the batch goes to the next (replicas.rs).
        let check = {
            let verifier = node.verifier.clone();
            let asked: Vec<(zenarm_kinematics::Pose, u64)> = batch.iter().map(|p| (p.pose, p.at_ns)).collect();
            let min_dt = node.dt;
            move |r: &IkBatchReply| {
                let (mut prev, mut prev_at) = (seed, seed_at);
                for (item, (pose, at)) in r.results.iter().zip(&asked) {
                    let (IkStatusMsg::Exact, Some(j)) = (&item.status, &item.joints) else { return true };
                    let dt = prev_at.map_or(f64::INFINITY, |t| (at.saturating_sub(t) as f64 * 1e-9).max(min_dt));
                    let want = PoseMsg::from_pose(pose).to_pose().unwrap_or(*pose);
                    match verifier.check(&want, j, &prev, dt) {
                        Ok(q) => (prev, prev_at) = (q, Some(*at)),
                        Err(_) => return false,
                    }
                }
                r.results.len() <= asked.len()
            }
        };
        let asked = Instant::now();
        let Some(reply) = node.replicas.ask_checked(&node.session, &key, &req, wait, &check).await else {
            stop(StopCause::IkPipelineWatchdog);
            (last, delivered) = (None, None);
            continue;
        };
        // The stream's round trips are the IK timing of the state as well.
        node.shared.ik_rtt_us.store(asked.elapsed().as_micros() as u64, std::sync::atomic::Ordering::Relaxed);
        if reply.results.len() > batch.len() {
            stop(StopCause::RejectedSolution { check: zenarm_controller::safety::SolutionCheck::Shape });
            (last, delivered) = (None, None);
            continue;
        }
        let (mut prev, mut prev_at) = (seed, seed_at);
        for (item, p) in reply.results.iter().zip(&batch) {
            let (IkStatusMsg::Exact, Some(j)) = (&item.status, &item.joints) else {
                stop(StopCause::Unreachable);
                (last, delivered) = (None, None);
                break;
            };
            // The step from the previous solution may take the time between the two poses'
            // arrivals (at least one control period). The first pose of a stream, from rest,
            // may be far: the interpolation approaches it at the joints' limits, never as
            // a jump, so only its pose and ranges are checked.
            let dt = match prev_at {
                Some(t) => (p.at_ns.saturating_sub(t) as f64 * 1e-9).max(node.dt),
                None => f64::INFINITY,
            };
            let asked = PoseMsg::from_pose(&p.pose).to_pose().unwrap_or(p.pose);
            match node.verifier.check(&asked, j, &prev, dt) {
                Ok(q) => {
                    if node.stream_sender().try_send(StreamPoint { halts, q, end: p.end }).is_err() {
                        break;
                    }
                    (prev, prev_at) = (q, Some(p.at_ns));
                    last = Some((q, p.at_ns));
                    delivered = Some(Instant::now());
                    if p.end {
                        // Held in standby: what follows is a new stream, from the joints.
                        (last, delivered) = (None, None);
                    }
                }
                Err(check) => {
                    node.shared.rejected.fetch_add(1, Ordering::Relaxed);
                    eprintln!(
                        "controller node: a stream solution of `{}` on {key} failed the {} check: stopping",
                        reply.solver,
                        check.name()
                    );
                    stop(StopCause::RejectedSolution { check });
                    (last, delivered) = (None, None);
                    break;
                }
            }
        }
    }
}
