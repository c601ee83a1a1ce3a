//! Everything the controller node is sent arrives here: zenoh callbacks stamp each message
//! with its arrival (monotonic ns: heartbeats and timeouts run from it) and put it into a
//! bounded queue of its kind. A full queue drops a publication (counted) or answers a
//! query `busy` at once — a flood of one kind cannot delay another, nor the control loop.
//! The holder's signed commands have a queue of their own (the signature checked here, in
//! the callback): nobody's unsigned flood can make the holder's commands `busy`.
//! The safety inputs skip the queues: they are decoded in the callback and handed to the
//! control loop with their arrival; one that does not decode counts as unsafe inputs.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::mpsc;
use zenarm_controller::safety::SafetyInputs;
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::Session;
use zenoh::Wait;
use zenoh::query::Query;
use zenoh::sample::Sample;

use super::lease::Lease;
use super::publish::inputs_of;
use super::shared::{Shared, now_ns};
use crate::NodeError;

/// Queued commands (besides `stop` and `lease`) not signed by the holder, at most.
pub const COMMAND_QUEUE: usize = 64;

/// Queued commands signed by the lease's holder, at most.
pub const HOLDER_QUEUE: usize = 64;

/// Queued `stop` commands, at most.
pub const STOP_QUEUE: usize = 16;

/// Queued lease requests, at most.
pub const LEASE_QUEUE: usize = 64;

/// Queued stream messages of each stream, at most (5 s of a 50 Hz stream).
pub const STREAM_QUEUE: usize = 256;

/// A message and when it arrived (monotonic ns).
pub(crate) struct Arrived<T> {
    pub at_ns: u64,
    pub item: T,
}

/// The queues.
pub(crate) struct Rx {
    pub stop: mpsc::Receiver<Arrived<Query>>,
    pub lease: mpsc::Receiver<Arrived<Query>>,
    pub holder: mpsc::Receiver<Arrived<Query>>,
    pub commands: mpsc::Receiver<Arrived<Query>>,
    pub joints: mpsc::Receiver<Arrived<Sample>>,
    pub pose: mpsc::Receiver<Arrived<Sample>>,
    pub twist: mpsc::Receiver<Arrived<Sample>>,
}

/// What was dropped or refused, by reason.
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub malformed: AtomicU64,
    pub refused: AtomicU64,
    pub full: AtomicU64,
    pub busy: AtomicU64,
    pub safety_malformed: AtomicU64,
}

impl Counters {
    pub fn snapshot(&self) -> InboxStats {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        InboxStats {
            malformed: l(&self.malformed),
            refused: l(&self.refused),
            full: l(&self.full),
            busy: l(&self.busy),
            safety_malformed: l(&self.safety_malformed),
        }
    }
}

/// The declared subscribers and queryable (undeclared when dropped).
pub(crate) struct Handles {
    _q: zenoh::query::Queryable<()>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// The inbox of one controller node.
pub(crate) struct Inbox {
    pub rx: Rx,
    pub counters: Arc<Counters>,
    pub handles: Handles,
}

fn busy(q: &Query, counters: &Counters) {
    counters.busy.fetch_add(1, Ordering::Relaxed);
    let r = CommandReply::err(ReplyCode::Busy, "the controller has too many requests in hand: ask again");
    if let Ok(b) = encode(&r) {
        let _ = q.reply(q.key_expr().clone(), b).encoding(zenarm_client::ask::encoding::<CommandReply>()).wait();
    }
}

/// Whether command query `q` is signed by the holder of the control lease: its `lease`
/// field the live holder's and its attachment the HMAC of key and payload with the lease's
/// secret. A payload over the request bound is nobody's (it is refused later).
fn holder_signed(q: &Query, lease: &Mutex<Lease>, at_ns: u64) -> bool {
    let (Some(tag), Some(payload)) = (q.attachment(), q.payload()) else { return false };
    let payload = payload.to_bytes();
    if payload.len() > zenarm_wire::limits::MAX_PROGRAM_BYTES {
        return false;
    }
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(&payload) else { return false };
    let Some(id) = v.get("lease").and_then(serde_json::Value::as_str) else { return false };
    let Ok(mut l) = lease.lock() else { return false };
    l.holder_signature(id, q.key_expr().as_str(), &payload, &tag.to_bytes(), at_ns)
}

impl Inbox {
    /// Declares the controller's queryable and subscribers on `session`; `lease` routes the
    /// holder's signed commands to their own queue.
    pub async fn declare(
        session: &Session,
        robot: &str,
        shared: Arc<Shared>,
        lease: Arc<Mutex<Lease>>,
    ) -> Result<Self, NodeError> {
        let counters = Arc::new(Counters::default());
        let (stop_tx, stop) = mpsc::channel(STOP_QUEUE);
        let (lease_tx, lease_rx) = mpsc::channel(LEASE_QUEUE);
        let (holder_tx, holder) = mpsc::channel(HOLDER_QUEUE);
        let (cmd_tx, commands) = mpsc::channel(COMMAND_QUEUE);
        let c = counters.clone();
        let q = session
            .declare_queryable(format!("{}/{robot}/cmd/*", keys::ROOT))
            .callback(move |q: Query| {
                let at_ns = now_ns();
                let verb = q.key_expr().as_str().rsplit('/').next().unwrap_or("");
                let tx = match verb {
                    "stop" => &stop_tx,
                    "lease" => &lease_tx,
                    _ if holder_signed(&q, &lease, at_ns) => &holder_tx,
                    _ => &cmd_tx,
                };
                if let Err(mpsc::error::TrySendError::Full(Arrived { item, .. })) =
                    tx.try_send(Arrived { at_ns, item: q })
                {
                    busy(&item, &c);
                }
            })
            .await?;
        let stream = |key: String| {
            let (tx, rx) = mpsc::channel::<Arrived<Sample>>(STREAM_QUEUE);
            let c = counters.clone();
            let sub = session.declare_subscriber(key).callback(move |s: Sample| {
                if tx.try_send(Arrived { at_ns: now_ns(), item: s }).is_err() {
                    c.full.fetch_add(1, Ordering::Relaxed);
                }
            });
            (sub, rx)
        };
        let (j, joints) = stream(keys::stream_joints(robot));
        let (p, pose) = stream(keys::stream_pose(robot));
        let (t, twist) = stream(keys::teleop_twist(robot));
        let (j, p, t) = (j.await?, p.await?, t.await?);
        let c = counters.clone();
        let io = session
            .declare_subscriber(keys::io_safety(robot))
            .callback(move |s: Sample| {
                let at = now_ns();
                match decode::<SafetyIoMsg>(&s.payload().to_bytes()) {
                    Ok(m) => shared.set_inputs(inputs_of(&m), at),
                    Err(_) => {
                        // Fail safe: an unreadable safety message is an unsafe one.
                        c.safety_malformed.fetch_add(1, Ordering::Relaxed);
                        shared.set_inputs(SafetyInputs::default(), at);
                    }
                }
            })
            .await?;
        Ok(Self {
            rx: Rx { stop, lease: lease_rx, holder, commands, joints, pose, twist },
            counters,
            handles: Handles { _q: q, _subs: vec![j, p, t, io] },
        })
    }
}
