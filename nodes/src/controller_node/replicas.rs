//! The kinematics replicas the remote-IK pipeline may ask (issue 18): several kinematics
//! nodes of one solver, each with its instance name and its liveliness token
//! (`alive/kin-<solver>/<instance>`), seen here through a liveliness subscriber.
//!
//! A batch goes to one live replica (round robin over them, so the load is spread batch
//! by batch). When it is not answered within the **hedge delay** — three of the slowest of
//! the last eight round trips plus 5 ms, at least 10 ms and at most a third of the
//! request's budget — or its replica's token disappears, the same batch goes to the next
//! live replica as well, and the first answer wins; a frozen node (`kill -STOP`, a hung
//! process, a cable pulled without a FIN) so costs one hedge delay instead of the robot's
//! motion; the replica that let it go unanswered is then suspect for `SUSPECT_FOR` (2 s),
//! asked only after the others. Requests are idempotent (a chained batch from the same seed), so a late
//! duplicate answer is dropped. Only when no replica answers within the budget (the
//! look-ahead) does the caller see `None` and the robot make its controlled stop.
//!
//! An answer that fails the caller's check (the verification of every solution before it
//! moves the robot, [`super::verify`]) is not taken: its replica is **rejected** — left out
//! for [`SUSPECT_FOR`] — and the batch goes to the next replica at once. A wrong-answering
//! peer so costs one extra round trip every 2 s, not the motion; only when every replica's
//! answer fails does the caller get one that fails, and stop.
//!
//! A request or its answer can also be lost without a trace — a best-effort link (zenoh
//! over UDP) loses datagrams, and the network suite saw, in two of a dozen CI runs, one
//! batch of a healed TCP link go unanswered among batches answered in 1–2 ms. When no replica is
//! left to hedge to, the batch is therefore **asked again** of a live one already asked (the
//! first), one hedge delay later, at most [`MAX_REASKS`] times a batch: a lost message then
//! costs a hedge delay instead of the motion. A re-ask is the same idempotent request; a
//! duplicate answer is dropped. The first send's answer is a round trip even after a re-ask,
//! so that a replica that is slow rather than lossy raises the hedge delay instead of
//! being asked everything twice.
//! Without any replica token (nodes older than replicas) the solver's shared key is asked,
//! as before.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use futures_util::stream::FuturesUnordered;
use zenarm_wire::codec::binary::{binary_encoding_of, decode_binary, encode_binary, is_binary};
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::{IkBatchReply, IkBatchRequest, MAX_REPLICAS_LISTED, ReplicaStat};
use zenoh::Session;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

/// The shortest hedge delay: below it a healthy replica's scheduling jitter would make
/// every batch a duplicate.
pub const MIN_HEDGE: Duration = Duration::from_millis(10);

/// Round trips remembered for the hedge delay.
const RTTS: usize = 8;

/// How long a replica that let a batch go unanswered (another answered it first) is
/// **suspect**: asked only after the others, so that a frozen node — whose token lives on
/// until zenoh's lease on its link runs out, 10 s by default — costs one hedge delay every
/// this long instead of one in every few batches. Its next first answer clears it.
pub const SUSPECT_FOR: Duration = Duration::from_secs(2);

/// A batch is asked again of a replica already asked at most this many times (see the
/// module's words): a link that is down for the whole budget delivers at most this many
/// duplicates when it comes back (the node answers a duplicate of the batch it has just
/// solved from its last answer, `kinematics_node`, without solving it again).
pub const MAX_REASKS: usize = 1;

/// At most this many replicas (of every solver together) are followed: a token is a
/// declaration anyone on the network may make, and each followed replica is kept and may
/// be asked.
pub const MAX_REPLICAS: usize = 64;

/// Follows a replica's token coming (`put`) or going; a new one beyond [`MAX_REPLICAS`] is
/// ignored (`false`).
fn note_token(live: &mut BTreeMap<String, BTreeSet<String>>, solver: &str, instance: &str, put: bool) -> bool {
    if !put {
        if let Some(set) = live.get_mut(solver) {
            set.remove(instance);
            if set.is_empty() {
                live.remove(solver);
            }
        }
        return true;
    }
    let known = live.get(solver).is_some_and(|s| s.contains(instance));
    if !known && live.values().map(BTreeSet::len).sum::<usize>() >= MAX_REPLICAS {
        return false;
    }
    live.entry(solver.to_string()).or_default().insert(instance.to_string());
    true
}

/// A replica's name among every solver's: `<solver>/<instance>`.
fn id(solver: &str, instance: &str) -> String {
    format!("{solver}/{instance}")
}

/// The live replicas of each solver, and the recent round trips.
pub(crate) struct Replicas {
    robot: String,
    live: Mutex<BTreeMap<String, BTreeSet<String>>>,
    changed: tokio::sync::watch::Sender<u64>,
    next: AtomicUsize,
    rtts: Mutex<([Duration; RTTS], usize)>,
    /// Replicas (`<solver>/<instance>`) suspected since (see [`SUSPECT_FOR`]).
    suspect: Mutex<BTreeMap<String, Instant>>,
    /// Replicas whose answer failed the check, since when: left out for [`SUSPECT_FOR`].
    rejected: Mutex<BTreeMap<String, Instant>>,
    /// Answers that failed the check.
    pub rejections: AtomicUsize,
    /// Batches each replica answered first, by (solver, instance).
    answered: Mutex<BTreeMap<(String, String), u64>>,
    /// Batches answered by a replica other than the first one asked (failovers).
    pub failovers: AtomicUsize,
    /// Batches asked again of a replica already asked (a lost request or answer).
    pub reasks: AtomicUsize,
    /// The longest first-send-to-answer of a failed-over batch (µs).
    pub failover_max_us: AtomicU64,
    /// The same for the latest failed-over batch (µs).
    pub last_failover_us: AtomicU64,
}

impl Replicas {
    /// None live yet, no round trip measured (5 ms assumed).
    fn new(robot: &str) -> Self {
        let (changed, _) = tokio::sync::watch::channel(0);
        Self {
            robot: robot.to_string(),
            live: Mutex::new(BTreeMap::new()),
            changed,
            next: AtomicUsize::new(0),
            rtts: Mutex::new(([Duration::from_millis(5); RTTS], 0)),
            suspect: Mutex::new(BTreeMap::new()),
            rejected: Mutex::new(BTreeMap::new()),
            rejections: AtomicUsize::new(0),
            answered: Mutex::new(BTreeMap::new()),
            failovers: AtomicUsize::new(0),
            reasks: AtomicUsize::new(0),
            failover_max_us: AtomicU64::new(0),
            last_failover_us: AtomicU64::new(0),
        }
    }

    /// Watches the replicas of `robot` on `session` (the tokens already there and those
    /// that come and go).
    pub async fn watch(session: &Session, robot: &str) -> Result<Arc<Self>, zenoh::Error> {
        let me = Arc::new(Self::new(robot));
        let sub = session.liveliness().declare_subscriber(keys::alive_all(robot)).history(true).await?;
        let weak = Arc::downgrade(&me);
        tokio::spawn(async move {
            while let Ok(s) = sub.recv_async().await {
                let Some(me) = weak.upgrade() else { break };
                let Some((solver, instance)) = keys::replica_of(s.key_expr().as_str()) else { continue };
                if let Ok(mut l) = me.live.lock() {
                    note_token(&mut l, solver, instance, s.kind() == SampleKind::Put);
                }
                me.changed.send_modify(|n| *n += 1);
            }
        });
        Ok(me)
    }

    /// The live replicas of `solver`, by name.
    pub fn of(&self, solver: &str) -> Vec<String> {
        self.live
            .lock()
            .map(|l| l.get(solver).map(|s| s.iter().cloned().collect()).unwrap_or_default())
            .unwrap_or_default()
    }

    fn is_live(&self, solver: &str, instance: &str) -> bool {
        self.live.lock().is_ok_and(|l| l.get(solver).is_some_and(|s| s.contains(instance)))
    }

    /// The hedge delay for a request of `budget` (see the module's words).
    pub fn hedge(&self, budget: Duration) -> Duration {
        let slowest = self.rtts.lock().map(|r| r.0.iter().max().copied().unwrap_or_default()).unwrap_or_default();
        (slowest * 3 + Duration::from_millis(5)).max(MIN_HEDGE).min(budget / 3)
    }

    /// The live replicas of every solver with the batches each answered (the first
    /// [`MAX_REPLICAS_LISTED`]).
    pub fn stats(&self) -> Vec<ReplicaStat> {
        let live = self.live.lock().map(|l| l.clone()).unwrap_or_default();
        let answered = self.answered.lock().map(|a| a.clone()).unwrap_or_default();
        let now = Instant::now();
        let suspect = self.suspect.lock().map(|s| s.clone()).unwrap_or_default();
        live.iter()
            .flat_map(|(solver, set)| set.iter().map(move |i| (solver, i)))
            .take(MAX_REPLICAS_LISTED)
            .map(|(solver, i)| ReplicaStat {
                solver: solver.clone(),
                instance: i.clone(),
                answered: answered.get(&(solver.clone(), i.clone())).copied().unwrap_or(0),
                suspect: suspect.get(&id(solver, i)).is_some_and(|t| now.duration_since(*t) < SUSPECT_FOR),
            })
            .collect()
    }

    /// `order` with the replicas suspected within [`SUSPECT_FOR`] of `now` moved to its
    /// end (in their order), the others as they were; the rejected ones left out, unless
    /// every one is.
    fn trusted_first(&self, solver: &str, order: Vec<String>, now: Instant) -> Vec<String> {
        let rejected: BTreeSet<String> = match self.rejected.lock() {
            Ok(mut r) => {
                r.retain(|_, t| now.duration_since(*t) < SUSPECT_FOR);
                r.keys().cloned().collect()
            }
            Err(_) => BTreeSet::new(),
        };
        let kept: Vec<String> = order.iter().filter(|r| !rejected.contains(&id(solver, r))).cloned().collect();
        let order = if kept.is_empty() { order } else { kept };
        let Ok(mut sus) = self.suspect.lock() else { return order };
        sus.retain(|_, t| now.duration_since(*t) < SUSPECT_FOR);
        let (bad, mut good): (Vec<String>, Vec<String>) =
            order.into_iter().partition(|r| sus.contains_key(&id(solver, r)));
        good.extend(bad);
        good
    }

    fn reject(&self, solver: &str, who: &str, now: Instant) {
        self.rejections.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut r) = self.rejected.lock() {
            r.insert(id(solver, who), now);
        }
        self.suspect(solver, who, now);
    }

    fn suspect(&self, solver: &str, who: &str, now: Instant) {
        if let Ok(mut s) = self.suspect.lock() {
            s.insert(id(solver, who), now);
        }
    }

    fn trust(&self, solver: &str, who: &str) {
        if let Ok(mut s) = self.suspect.lock() {
            s.remove(&id(solver, who));
        }
    }

    fn note_rtt(&self, rtt: Duration) {
        if let Ok(mut r) = self.rtts.lock() {
            let k = r.1 % RTTS;
            r.0[k] = rtt;
            r.1 += 1;
        }
    }

    /// Asks the batch IK at `key` (`zenarm/<robot>/kin/<solver>/ik_batch`) through the live
    /// replicas of its solver within `budget`: the first answer, or `None`.
    pub async fn ask(
        &self,
        session: &Session,
        key: &str,
        req: &IkBatchRequest,
        budget: Duration,
    ) -> Option<IkBatchReply> {
        self.ask_checked(session, key, req, budget, &|_| true).await
    }

    /// [`Replicas::ask`], taking only an answer that passes `check` (the caller's
    /// verification of its solutions): a failing one rejects its replica and the batch goes
    /// to the next at once; when every replica's fails, the last failing answer.
    pub async fn ask_checked(
        &self,
        session: &Session,
        key: &str,
        req: &IkBatchRequest,
        budget: Duration,
        check: &(dyn Fn(&IkBatchReply) -> bool + Sync),
    ) -> Option<IkBatchReply> {
        let solver = keys::solver_of(key)?.to_string();
        let mut order = self.of(&solver);
        if order.is_empty() {
            return batch_within(session, key, req, budget).await;
        }
        let n = order.len();
        order.rotate_left(self.next.fetch_add(1, Ordering::Relaxed) % n);
        let start = Instant::now();
        order = self.trusted_first(&solver, order, start);
        let payload = encode_binary(req).ok()?;
        let until = start + budget;
        let hedge = self.hedge(budget);
        let mut changed = self.changed.subscribe();
        let mut pending = FuturesUnordered::new();
        let mut asked: Vec<String> = Vec::new();
        let congestion = if n > 1 { CongestionControl::Drop } else { CongestionControl::Block };
        // Each send is numbered: only the first send's answer is a round trip.
        let sends = AtomicUsize::new(0);
        let launch = |instance: &str, pending: &mut FuturesUnordered<_>| {
            let nth = sends.fetch_add(1, Ordering::Relaxed);
            let (session, key, payload) =
                (session.clone(), keys::kin_replica(&self.robot, &solver, instance), payload.clone());
            let left = until.saturating_duration_since(Instant::now());
            let who = instance.to_string();
            pending.push(async move {
                // With another replica to hedge to, dropped rather than queued when the link
                // to a frozen one is congested; the only replica's request waits in the queue
                // as zenoh's requests do (Block), so a link that flaps within the look-ahead
                // still delivers it.
                let replies = session
                    .get(&key)
                    .payload(payload)
                    .encoding(batch_encoding())
                    .congestion_control(congestion)
                    .timeout(left)
                    .await
                    .ok();
                let reply = match replies {
                    Some(r) => tokio::time::timeout(left, r.recv_async()).await.ok().and_then(|r| r.ok()),
                    None => None,
                };
                let decoded = reply.as_ref().and_then(batch_reply);
                (who, nth, decoded)
            });
        };
        launch(&order[0], &mut pending);
        asked.push(order[0].clone());
        // Every live replica asked: nothing to hedge to until a new one appears.
        let mut exhausted = false;
        // The last answer that failed the check (returned when no replica does better).
        let mut failed: Option<IkBatchReply> = None;
        // Times this batch was asked again of a replica already asked.
        let mut reasks = 0usize;
        loop {
            // With nobody new to ask, the next hedge re-asks one asked already (a lost
            // message), while re-asks are left and one of them is live.
            let can_reask = reasks < MAX_REASKS && asked.iter().any(|a| self.is_live(&solver, a));
            let next_at = if exhausted && !can_reask { until } else { (start + hedge * asked.len() as u32).min(until) };
            tokio::select! {
                Some((who, nth, r)) = pending.next() => {
                    if let Some(r) = r.filter(|r| {
                        let ok = check(r);
                        if !ok {
                            self.reject(&solver, &who, Instant::now());
                            failed = Some(r.clone());
                        }
                        ok
                    }) {
                        let took = start.elapsed();
                        self.trust(&solver, &who);
                        if let Ok(mut a) = self.answered.lock() {
                            *a.entry((solver.clone(), who.clone())).or_default() += 1;
                        }
                        // Those asked before it that have not answered are suspect.
                        for a in asked.iter().take_while(|a| a.as_str() != who.as_str()) {
                            self.suspect(&solver, a, Instant::now());
                        }
                        if nth == 0 {
                            // Only the first send's answer is a round trip; a failed-over
                            // or re-asked batch's includes the wait for the one that did not
                            // answer (a slow replica whose first answer wins after a re-ask
                            // is so still measured, and its hedge delay grows with it).
                            self.note_rtt(took);
                        }
                        if who != asked[0] {
                            self.failovers.fetch_add(1, Ordering::Relaxed);
                            let us = took.as_micros() as u64;
                            self.failover_max_us.fetch_max(us, Ordering::Relaxed);
                            self.last_failover_us.store(us, Ordering::Relaxed);
                        }
                        return Some(r);
                    }
                    // That replica could not answer (gone, refused) or its answer failed the
                    // check: the next one now. With none left, wait within the budget for
                    // one to appear — or, after a failing answer, give that one back.
                    exhausted = !self.ask_next(&order, &mut asked, &solver, &mut pending, &launch);
                    if exhausted && pending.is_empty() && failed.is_some() {
                        return failed;
                    }
                }
                _ = tokio::time::sleep_until(next_at.into()) => {
                    if Instant::now() >= until {
                        return failed;
                    }
                    exhausted = !self.ask_next(&order, &mut asked, &solver, &mut pending, &launch);
                    if exhausted && can_reask {
                        if let Some(again) = asked.iter().find(|a| self.is_live(&solver, a)).cloned() {
                            launch(&again, &mut pending);
                            asked.push(again); // the next hedge one delay later
                            reasks += 1;
                            self.reasks.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                Ok(()) = changed.changed() => {
                    // A replica came or went. One that appeared is asked when the batch has
                    // nobody left to wait for (every replica asked is gone or has failed);
                    // otherwise it is in the order for the next hedge.
                    order = self.of(&solver);
                    let waiting = asked.iter().any(|a| self.is_live(&solver, a)) && !pending.is_empty();
                    if !waiting || exhausted {
                        exhausted = !self.ask_next(&order, &mut asked, &solver, &mut pending, &launch);
                    }
                }
            }
        }
    }

    /// Sends the batch to the first live replica of `order` not asked yet; `false` when none.
    fn ask_next<F, P>(
        &self,
        order: &[String],
        asked: &mut Vec<String>,
        solver: &str,
        pending: &mut FuturesUnordered<P>,
        launch: &F,
    ) -> bool
    where
        F: Fn(&str, &mut FuturesUnordered<P>),
    {
        let Some(next) = order.iter().find(|r| !asked.contains(r) && self.is_live(solver, r)) else { return false };
        launch(next, pending);
        asked.push(next.clone());
        true
    }
}

/// One batch request, answered within `timeout`: the reply, or `None`.
async fn batch_within(session: &Session, key: &str, req: &IkBatchRequest, timeout: Duration) -> Option<IkBatchReply> {
    let payload = encode_binary(req).ok()?;
    let replies = session.get(key).payload(payload).encoding(batch_encoding()).timeout(timeout).await.ok()?;
    let r = tokio::time::timeout(timeout, replies.recv_async()).await.ok()?.ok()?;
    batch_reply(&r)
}

/// The encoding the pipeline asks its batches in: the binary layout
/// (`zenarm_wire::codec::binary`; the node answers in it, and JSON only for errors),
/// built once.
fn batch_encoding() -> zenoh::bytes::Encoding {
    static ENCODING: std::sync::LazyLock<zenoh::bytes::Encoding> =
        std::sync::LazyLock::new(|| zenoh::bytes::Encoding::from(binary_encoding_of::<IkBatchRequest>()));
    ENCODING.clone()
}

/// A batch reply in whichever encoding it came (binary, or JSON from a node that answers
/// in JSON); `None` for an error reply or one that does not decode.
fn batch_reply(r: &zenoh::query::Reply) -> Option<IkBatchReply> {
    let s = r.result().ok()?;
    let bytes = s.payload().to_bytes();
    if is_binary(&s.encoding().to_string()) { decode_binary(&bytes).ok() } else { decode(&bytes).ok() }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn replicas() -> Replicas {
        Replicas::new("rx60")
    }

    #[test]
    fn the_hedge_delay_follows_the_slowest_recent_round_trip_within_its_bounds() {
        let r = replicas();
        let budget = Duration::from_millis(200);
        // Five 5 ms round trips: 3 × 5 + 5 = 20 ms.
        assert_eq!(r.hedge(budget), Duration::from_millis(20));
        // Fast round trips: never below MIN_HEDGE.
        for _ in 0..RTTS {
            r.note_rtt(Duration::from_micros(200));
        }
        assert_eq!(r.hedge(budget), MIN_HEDGE);
        // One slow round trip among the last eight sizes it; a third of the budget caps it.
        r.note_rtt(Duration::from_millis(15));
        assert_eq!(r.hedge(budget), Duration::from_millis(50));
        r.note_rtt(Duration::from_millis(100));
        assert_eq!(r.hedge(budget), budget / 3);
        // Eight fast ones later the slow one is forgotten.
        for _ in 0..RTTS {
            r.note_rtt(Duration::from_millis(1));
        }
        assert_eq!(r.hedge(budget), MIN_HEDGE);
    }

    #[test]
    fn a_suspect_replica_is_asked_last_until_it_answers_or_its_suspicion_lapses() {
        let r = replicas();
        let t = Instant::now();
        let order = || vec!["a".to_string(), "b".to_string(), "c".to_string()];
        assert_eq!(r.trusted_first("analytic", order(), t), order());
        r.suspect("analytic", "a", t);
        assert_eq!(r.trusted_first("analytic", order(), t), ["b", "c", "a"]);
        assert_eq!(r.trusted_first("analytic", order(), t + SUSPECT_FOR / 2), ["b", "c", "a"]);
        // Lapsed: asked in its turn again (a probe; frozen still, it is suspected anew).
        assert_eq!(r.trusted_first("analytic", order(), t + SUSPECT_FOR), order());
        r.suspect("analytic", "b", t);
        r.trust("analytic", "b");
        assert_eq!(r.trusted_first("analytic", order(), t), order());
        // A suspect of one solver is not one of another of the same instance name.
        r.suspect("jacobian", "a", t);
        assert_eq!(r.trusted_first("analytic", order(), t), order());
    }

    #[test]
    fn the_stats_list_the_live_replicas_with_their_answers_and_suspicion() {
        let r = replicas();
        r.live.lock().unwrap().entry("analytic".into()).or_default().extend(["a".to_string(), "b".to_string()]);
        r.answered.lock().unwrap().insert(("analytic".into(), "a".into()), 7);
        r.suspect("analytic", "b", Instant::now());
        let s = r.stats();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].instance.as_str(), s[0].answered, s[0].suspect), ("a", 7, false));
        assert_eq!((s[1].instance.as_str(), s[1].answered, s[1].suspect), ("b", 0, true));
    }

    #[test]
    fn at_most_max_replicas_tokens_are_followed_and_a_gone_one_frees_its_place() {
        let mut live = BTreeMap::new();
        for i in 0..MAX_REPLICAS {
            assert!(note_token(&mut live, if i % 2 == 0 { "analytic" } else { "x" }, &format!("r{i}"), true));
        }
        // A flood of tokens beyond the bound is not followed, of any solver.
        assert!(!note_token(&mut live, "analytic", "one-too-many", true));
        assert!(!note_token(&mut live, "new-solver", "a", true));
        assert_eq!(live.values().map(BTreeSet::len).sum::<usize>(), MAX_REPLICAS);
        // A known one again is no new one; a gone one frees its place.
        assert!(note_token(&mut live, "analytic", "r0", true));
        assert!(note_token(&mut live, "analytic", "r0", false));
        assert!(note_token(&mut live, "analytic", "one-too-many", true));
    }
}
