//! Everything the controller node is sent arrives here: zenoh callbacks stamp each message
//! with its arrival (monotonic ns: heartbeats and timeouts run from it) and put it into a
//! bounded queue of its kind. A full queue drops a publication (counted) or answers a
//! query `busy` at once — a flood of one kind cannot delay another, nor the control loop.
//! The holder's signed commands have a queue of their own (the signature checked here, in
//! the callback): nobody's unsigned flood can make the holder's commands `busy`.
//!
//! Three things are served in the callback itself, on zenoh's receiving thread, never
//! waiting behind the node's tasks: the safety inputs, `stop` (a flag the control thread
//! reads every cycle, with the stop's arrival: a motion command that arrived before it
//! never starts after it) and the lease's heartbeat (the lease of a live holder does not
//! lapse because the node's tasks are busy).
//! The safety inputs skip the queues: they are decoded in the callback and handed to the
//! control loop with their arrival; one that does not decode counts as unsafe inputs.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::mpsc;
use zenarm_controller::safety::SafetyInputs;
use zenarm_wire::codec::{Message, decode, encode};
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

/// Answers `q` with `m` from a callback (zenoh's blocking API; the reply is queued to the
/// transport, not waited for on the wire).
fn reply_now<M: Message>(q: &Query, m: &M) {
    if let Ok(b) = encode(m) {
        let _ = q.reply(q.key_expr().clone(), b).encoding(zenarm_client::ask::encoding::<M>()).wait();
    }
}

/// Publishes an event of an answer given in a callback.
fn event_now(session: &Session, key: &str, verb: &str, r: &CommandReply) {
    let ev =
        EventMsg { v: VERSION, verb: verb.to_string(), ok: r.ok, code: r.code.clone(), message: r.message.clone() };
    if let Ok(b) = encode(&ev) {
        let _ = session.put(key, b).encoding(zenarm_client::ask::encoding::<EventMsg>()).wait();
    }
}

/// The answer to a `stop` that arrived at `at_ns`: refused when nothing can move (the
/// group disabled or in an error stop); otherwise the control thread's flag is raised.
pub(crate) fn stop_reply(shared: &Shared, at_ns: u64) -> CommandReply {
    use zenarm_controller::group::GroupState;
    match shared.snapshot().map(|s| s.group) {
        Some(g @ (GroupState::Disabled | GroupState::ErrorStop)) => CommandReply::err(
            ReplyCode::Refused,
            format!("`stop` is not allowed while the robot is {g:?}: nothing is moving"),
        ),
        _ => {
            shared.request_stop(at_ns);
            CommandReply::ok()
        }
    }
}

/// `cmd/stop`, served in the callback.
fn serve_stop(q: &Query, shared: &Shared, at_ns: u64) -> CommandReply {
    let payload = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
    let r = match CommandRequest::decode("stop", &payload) {
        Ok(_) => stop_reply(shared, at_ns),
        Err(CommandDecodeError::Decode(e)) => CommandReply::of_decode(&e),
        Err(e) => CommandReply::err(ReplyCode::Malformed, e.to_string()),
    };
    reply_now(q, &r);
    r
}

/// A lease heartbeat served in the callback; `None` when `q` is another lease action (the
/// node's task serves those).
fn serve_heartbeat(q: &Query, lease: &Mutex<Lease>, at_ns: u64) -> Option<CommandReply> {
    let payload = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
    let r = decode::<LeaseRequest>(&payload).ok()?;
    if r.action != LeaseAction::Heartbeat {
        return None;
    }
    let tag = q.attachment().map(|a| a.to_bytes().into_owned());
    let signed = (q.key_expr().as_str(), &payload[..], tag.as_deref());
    let (id, seq) = (r.lease.as_deref().unwrap_or_default(), r.seq.unwrap_or_default());
    let answer = match lease.lock() {
        Ok(mut l) => l.heartbeat(id, seq, r.ttl_ms, signed, at_ns),
        Err(_) => return Some(CommandReply::err(ReplyCode::Internal, "lease lock")),
    };
    match answer {
        Ok(m) => {
            reply_now(q, &m);
            Some(CommandReply::ok())
        }
        Err(e) => {
            let (code, words) = e.reply();
            let c = CommandReply::err(code, words);
            reply_now(q, &c);
            Some(c)
        }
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
        let (lease_tx, lease_rx) = mpsc::channel(LEASE_QUEUE);
        let (holder_tx, holder) = mpsc::channel(HOLDER_QUEUE);
        let (cmd_tx, commands) = mpsc::channel(COMMAND_QUEUE);
        let c = counters.clone();
        let (sh, events, ev_session) = (shared.clone(), keys::events(robot), session.clone());
        let q = session
            .declare_queryable(format!("{}/{robot}/cmd/*", keys::ROOT))
            .callback(move |q: Query| {
                let at_ns = now_ns();
                let verb = q.key_expr().as_str().rsplit('/').next().unwrap_or("");
                if verb == "stop" {
                    let r = serve_stop(&q, &sh, at_ns);
                    return event_now(&ev_session, &events, "stop", &r);
                }
                if verb == "lease" {
                    if let Some(r) = serve_heartbeat(&q, &lease, at_ns) {
                        if !r.ok {
                            event_now(&ev_session, &events, "lease", &r);
                        }
                        return;
                    }
                }
                let tx = match verb {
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
            rx: Rx { lease: lease_rx, holder, commands, joints, pose, twist },
            counters,
            handles: Handles { _q: q, _subs: vec![j, p, t, io] },
        })
    }
}
