//! The control lease (ISO 10218-1, 5.3.5: a single point of control) as a plain type: no
//! zenoh, time and randomness handed in, unit-tested here.
//!
//! Rules (`docs/reliability.md`, "Identity"):
//! - an `acquire` while a lease is held is refused with the holder's name, whatever name it
//!   carries; only a hand-over ticket of the holder takes control from a live lease;
//! - a lease is a public id (64 random bits) and a secret (128 random bits) handed out
//!   once; every later message of the holder is signed with the secret (HMAC-SHA256 over
//!   its key and bytes, [`zenarm_wire::auth`]) and carries a `seq` — commands within a
//!   replay window ([`REPLAY_WINDOW`]), each stream strictly increasing;
//! - a lease lives `ttl` past the arrival of its last heartbeat. Its deadline is shared with
//!   the control thread ([`Deadline`]), which checks it every cycle and makes the stop
//!   `lease-expired` the cycle it passes; a heartbeat that arrives after that is refused;
//! - releasing, expiry and a hand-over are the only ways control changes.
//!
//! Over 500 lines: the type is ~400, the rest its unit tests (every rule of the lease beside it).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use zenarm_wire::auth::{LEASE_ID_BYTES, SECRET_BYTES, Secret, lease_id_hex};
use zenarm_wire::limits::{HAND_OVER_TICKET_MS, MAX_LEASE_TTL_MS, MIN_LEASE_TTL_MS, REPLAY_WINDOW};
use zenarm_wire::msg::{LeaseReply, ReplyCode, VERSION};

/// Default time to live of a lease (ms).
pub const DEFAULT_TTL_MS: f64 = 500.0;

/// A lease's deadline (monotonic ns; 0: none), shared by the lease and the control thread.
#[derive(Debug, Clone, Default)]
pub struct Deadline(Arc<AtomicU64>);

impl Deadline {
    /// The deadline now (0: no lease).
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Acquire)
    }

    /// The control thread's check, every cycle: when the deadline has passed, it is cleared
    /// (exactly once) and `true` returned — the caller stops the robot.
    pub fn lapse(&self, now_ns: u64) -> bool {
        let d = self.get();
        d != 0 && now_ns > d && self.0.compare_exchange(d, 0, Ordering::AcqRel, Ordering::Acquire).is_ok()
    }

    /// Moves the deadline from `from` to `to` unless the control thread lapsed it first.
    fn renew(&self, from: u64, to: u64) -> bool {
        self.0.compare_exchange(from, to, Ordering::AcqRel, Ordering::Acquire).is_ok()
    }
}

/// The streams of a holder; each has its own increasing `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// `stream/joints`.
    Joints = 0,
    /// `stream/pose`.
    Pose = 1,
    /// `teleop/twist`.
    Twist = 2,
}

/// Why a lease request or a signed message is refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refuse {
    /// Someone else holds control (their name).
    NotHolder(String),
    /// Nobody holds control.
    NoLease,
    /// The lease lapsed before this message arrived.
    Expired,
    /// No signature, or not the lease's.
    BadSignature,
    /// A sequence number seen before (or too old for the window).
    Replayed,
    /// The previous lease's expiry is being handled by the control loop (for a cycle).
    Ending,
    /// A bad or expired hand-over ticket.
    BadTicket,
    /// The operating system's random source failed: no id or secret can be drawn.
    NoRandom,
}

impl Refuse {
    /// The reply code and the words.
    pub fn reply(&self) -> (ReplyCode, String) {
        match self {
            Refuse::NotHolder(who) => (ReplyCode::NotHolder, format!("controlled by {who}")),
            Refuse::NoLease => (ReplyCode::NoLease, "acquire control first (cmd/lease)".into()),
            Refuse::Expired => (ReplyCode::NoLease, "the lease expired; acquire again".into()),
            Refuse::BadSignature => (
                ReplyCode::BadSignature,
                "the message is not signed with the lease's secret (attachment: HMAC-SHA256 of key, 0, payload)".into(),
            ),
            Refuse::Replayed => {
                (ReplyCode::Replayed, "this seq was used before: each signed message takes a new one".into())
            }
            Refuse::Ending => (ReplyCode::Busy, "the previous lease is ending: ask again in a moment".into()),
            Refuse::BadTicket => {
                (ReplyCode::NotHolder, "the hand-over ticket is not valid (wrong, used or expired)".into())
            }
            Refuse::NoRandom => (
                ReplyCode::Internal,
                "the controller's random source failed: it hands out no lease (a guessable secret is none)".into(),
            ),
        }
    }
}

/// Which sequence numbers of a holder's commands were seen: the highest, and a bit for each
/// of the [`REPLAY_WINDOW`] below it (RFC 4303, 3.4.3, the IPsec anti-replay window).
#[derive(Debug, Clone, Default)]
struct ReplayWindow {
    max: u64,
    seen: [u64; 4],
}

impl ReplayWindow {
    fn bit(&self, back: u64) -> bool {
        self.seen[(back / 64) as usize] >> (back % 64) & 1 == 1
    }

    fn set(&mut self, back: u64) {
        self.seen[(back / 64) as usize] |= 1 << (back % 64);
    }

    /// Accepts `seq` once; `false` for a number seen before or below the window.
    fn accept(&mut self, seq: u64) -> bool {
        const _: () = assert!(REPLAY_WINDOW == 256);
        if seq == 0 {
            return false;
        }
        if seq > self.max {
            let shift = seq - self.max;
            if shift >= REPLAY_WINDOW {
                self.seen = [0; 4];
            } else {
                // Shift the 256-bit window left by `shift`.
                let mut out = [0u64; 4];
                for i in 0..256u64 {
                    let from = i;
                    let to = i + shift;
                    if to < 256 && self.bit(from) {
                        out[(to / 64) as usize] |= 1 << (to % 64);
                    }
                }
                self.seen = out;
            }
            self.max = seq;
            self.set(0);
            return true;
        }
        let back = self.max - seq;
        if back >= REPLAY_WINDOW || self.bit(back) {
            return false;
        }
        self.set(back);
        true
    }
}

#[derive(Debug, Clone)]
struct Holder {
    id: String,
    secret: Secret,
    name: String,
    ttl_ns: u64,
    /// The deadline this holder last set (the shared one moves only through it).
    deadline_ns: u64,
    commands: ReplayWindow,
    streams: [u64; 3],
}

#[derive(Debug, Clone)]
struct Ticket {
    secret: Secret,
    until_ns: u64,
}

/// The source of the lease's random bytes (the OS's generator; a seeded one in tests):
/// fills the buffer, `false` when it cannot.
pub type RandomSource = Box<dyn FnMut(&mut [u8]) -> bool + Send>;

/// The control lease of one robot.
pub struct Lease {
    holder: Option<Holder>,
    ticket: Option<Ticket>,
    deadline: Deadline,
    random: RandomSource,
}

/// Randomness from the operating system (the default); `false` when it fails — then no
/// lease is handed out (there is no fallback: a secret derived from a clock is a guessable
/// one).
pub fn os_random(buf: &mut [u8]) -> bool {
    getrandom::fill(buf).is_ok()
}

fn ttl_ns(ttl_ms: Option<f64>) -> u64 {
    (ttl_ms.unwrap_or(DEFAULT_TTL_MS).clamp(MIN_LEASE_TTL_MS, MAX_LEASE_TTL_MS) * 1e6) as u64
}

impl Lease {
    /// A lease without a holder whose deadline the control thread watches.
    pub fn new(deadline: Deadline) -> Self {
        Self::with_random(deadline, Box::new(os_random))
    }

    /// [`Lease::new`] with another source of randomness (tests).
    pub fn with_random(deadline: Deadline, random: RandomSource) -> Self {
        Self { holder: None, ticket: None, deadline, random }
    }

    /// The live holder at `now`; a holder whose deadline passed (or was lapsed by the
    /// control thread) is gone.
    fn live(&mut self, now_ns: u64) -> Option<&mut Holder> {
        let shared = self.deadline.get();
        let gone = match &self.holder {
            Some(h) => shared != h.deadline_ns || now_ns > h.deadline_ns,
            None => false,
        };
        if gone {
            self.holder = None;
        }
        self.holder.as_mut()
    }

    /// The holder's name, for the state.
    pub fn holder_name(&mut self, now_ns: u64) -> Option<String> {
        self.live(now_ns).map(|h| h.name.clone())
    }

    /// The holder's lease id.
    pub fn holder_id(&mut self, now_ns: u64) -> Option<String> {
        self.live(now_ns).map(|h| h.id.clone())
    }

    fn reply(h: &Holder, secret: bool) -> LeaseReply {
        LeaseReply {
            v: VERSION,
            lease: h.id.clone(),
            holder: h.name.clone(),
            ttl_ms: h.ttl_ns as f64 * 1e-6,
            secret: secret.then(|| h.secret.to_hex()),
            ticket: None,
        }
    }

    /// `acquire`: control for `name`, if nobody holds it (or with the holder's ticket).
    pub fn acquire(
        &mut self,
        name: &str,
        ttl_ms: Option<f64>,
        ticket: Option<&str>,
        now_ns: u64,
    ) -> Result<LeaseReply, Refuse> {
        if let Some(h) = self.live(now_ns) {
            let holder = h.name.clone();
            let Some(t) = ticket else { return Err(Refuse::NotHolder(holder)) };
            let valid = match (&self.ticket, Secret::from_hex(t)) {
                (Some(k), Some(given)) => now_ns <= k.until_ns && k.secret == given,
                _ => false,
            };
            if !valid {
                return Err(Refuse::BadTicket);
            }
            self.ticket = None;
            self.holder = None; // handed over: the new holder's deadline replaces the old one
        } else if ticket.is_some() {
            return Err(Refuse::BadTicket);
        } else if self.deadline.get() != 0 && self.holder.is_none() {
            // A lease lapsed and the control thread has not taken its stop yet (≤ 1 cycle).
            return Err(Refuse::Ending);
        }
        let mut id = [0u8; LEASE_ID_BYTES];
        let mut sec = [0u8; SECRET_BYTES];
        if !((self.random)(&mut id) && (self.random)(&mut sec)) {
            return Err(Refuse::NoRandom);
        }
        let ttl = ttl_ns(ttl_ms);
        let h = Holder {
            id: lease_id_hex(id),
            secret: Secret::from_bytes(sec),
            name: name.to_string(),
            ttl_ns: ttl,
            deadline_ns: now_ns + ttl,
            commands: ReplayWindow::default(),
            streams: [0; 3],
        };
        self.deadline.0.store(h.deadline_ns, Ordering::Release);
        let r = Self::reply(&h, true);
        self.holder = Some(h);
        Ok(r)
    }

    /// Checks a signed message of lease `id`: the holder, the signature over `key` and
    /// `payload`, nothing else (the sequence number is the caller's rule).
    fn signed(
        &mut self,
        id: Option<&str>,
        key: &str,
        payload: &[u8],
        tag: Option<&[u8]>,
        now_ns: u64,
    ) -> Result<&mut Holder, Refuse> {
        let had = self.holder.is_some();
        let Some(h) = self.live(now_ns) else { return Err(if had { Refuse::Expired } else { Refuse::NoLease }) };
        if id != Some(h.id.as_str()) {
            return Err(Refuse::NotHolder(h.name.clone()));
        }
        match tag {
            Some(t) if h.secret.verify(key, payload, t) => Ok(h),
            _ => Err(Refuse::BadSignature),
        }
    }

    /// Whether a message is signed by the live holder of lease `id` (its sequence number
    /// not looked at, nothing changed): the inbox's routing of the holder's commands to a
    /// queue of their own. The command's own check ([`Lease::authorize`]) follows.
    pub fn holder_signature(&mut self, id: &str, key: &str, payload: &[u8], tag: &[u8], now_ns: u64) -> bool {
        self.signed(Some(id), key, payload, Some(tag), now_ns).is_ok()
    }

    /// `heartbeat`: the lease lives `ttl` from now (the message's arrival).
    pub fn heartbeat(
        &mut self,
        id: &str,
        seq: u64,
        ttl_ms: Option<f64>,
        (key, payload, tag): (&str, &[u8], Option<&[u8]>),
        now_ns: u64,
    ) -> Result<LeaseReply, Refuse> {
        let deadline = self.deadline.clone();
        let h = self.signed(Some(id), key, payload, tag, now_ns)?;
        if !h.commands.accept(seq) {
            return Err(Refuse::Replayed);
        }
        if ttl_ms.is_some() {
            h.ttl_ns = ttl_ns(ttl_ms);
        }
        let next = now_ns + h.ttl_ns;
        if !deadline.renew(h.deadline_ns, next) {
            self.holder = None;
            return Err(Refuse::Expired);
        }
        h.deadline_ns = next;
        Ok(Self::reply(h, false))
    }

    /// `release`: control given back.
    pub fn release(
        &mut self,
        id: &str,
        seq: u64,
        signed: (&str, &[u8], Option<&[u8]>),
        now_ns: u64,
    ) -> Result<LeaseReply, Refuse> {
        let deadline = self.deadline.clone();
        let h = self.signed(Some(id), signed.0, signed.1, signed.2, now_ns)?;
        if !h.commands.accept(seq) {
            return Err(Refuse::Replayed);
        }
        let mut r = Self::reply(h, false);
        r.ttl_ms = 0.0;
        let _ = deadline.renew(h.deadline_ns, 0);
        self.holder = None;
        self.ticket = None;
        Ok(r)
    }

    /// `hand-over`: a one-time ticket for another client's `acquire`, valid
    /// [`HAND_OVER_TICKET_MS`]; control stays with the holder until it is redeemed.
    pub fn hand_over(
        &mut self,
        id: &str,
        seq: u64,
        signed: (&str, &[u8], Option<&[u8]>),
        now_ns: u64,
    ) -> Result<LeaseReply, Refuse> {
        let h = self.signed(Some(id), signed.0, signed.1, signed.2, now_ns)?;
        if !h.commands.accept(seq) {
            return Err(Refuse::Replayed);
        }
        let r = Self::reply(h, false);
        let mut t = [0u8; SECRET_BYTES];
        if !(self.random)(&mut t) {
            return Err(Refuse::NoRandom);
        }
        let secret = Secret::from_bytes(t);
        let hex = secret.to_hex();
        self.ticket = Some(Ticket { secret, until_ns: now_ns + (HAND_OVER_TICKET_MS * 1e6) as u64 });
        Ok(LeaseReply { ticket: Some(hex), ..r })
    }

    /// A signed command of lease `id` (every `cmd/<verb>` but `stop`, and `cmd/program`):
    /// the holder's, signed, with a `seq` not seen before.
    pub fn authorize(
        &mut self,
        id: Option<&str>,
        seq: Option<u64>,
        signed: (&str, &[u8], Option<&[u8]>),
        now_ns: u64,
    ) -> Result<(), Refuse> {
        let h = self.signed(id, signed.0, signed.1, signed.2, now_ns)?;
        match seq {
            Some(s) if h.commands.accept(s) => Ok(()),
            _ => Err(Refuse::Replayed),
        }
    }

    /// A signed stream message of lease `id` on `ch`: the holder's, signed, its `seq`
    /// above the stream's last.
    pub fn authorize_stream(
        &mut self,
        ch: Channel,
        id: &str,
        seq: u64,
        signed: (&str, &[u8], Option<&[u8]>),
        now_ns: u64,
    ) -> Result<(), Refuse> {
        let h = self.signed(Some(id), signed.0, signed.1, signed.2, now_ns)?;
        let last = &mut h.streams[ch as usize];
        if seq <= *last {
            return Err(Refuse::Replayed);
        }
        *last = seq;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;

    const MS: u64 = 1_000_000;

    /// A lease with a counter for randomness (tests of the rules, not of the OS source).
    fn lease() -> (Lease, Deadline) {
        let d = Deadline::default();
        let mut n = 0u8;
        let l = Lease::with_random(
            d.clone(),
            Box::new(move |b: &mut [u8]| {
                for x in b.iter_mut() {
                    n = n.wrapping_add(37);
                    *x = n;
                }
                true
            }),
        );
        (l, d)
    }

    fn sign<'a>(r: &LeaseReply, key: &'a str, payload: &'a [u8]) -> (String, &'a str, &'a [u8]) {
        let s = Secret::from_hex(r.secret.as_deref().unwrap()).unwrap();
        (s.sign(key, payload), key, payload)
    }

    #[test]
    fn an_acquire_while_held_is_refused_whatever_name_it_carries() {
        let (mut l, _) = lease();
        let a = l.acquire("alice", Some(500.0), None, 0).unwrap();
        assert_eq!(l.acquire("alice", Some(500.0), None, MS), Err(Refuse::NotHolder("alice".into())));
        assert_eq!(l.acquire("bob", Some(500.0), None, MS), Err(Refuse::NotHolder("alice".into())));
        assert_eq!(l.holder_id(MS).as_deref(), Some(a.lease.as_str()));
    }

    #[test]
    fn ids_and_secrets_are_drawn_not_counted() {
        let (mut l, _) = lease();
        let a = l.acquire("a", None, None, 0).unwrap();
        let (tag, k, p) = sign(&a, "zenarm/rx60/cmd/lease", b"x");
        l.release(&a.lease, 1, (k, p, Some(tag.as_bytes())), MS).unwrap();
        let b = l.acquire("b", None, None, 2 * MS).unwrap();
        assert_eq!(a.lease.len(), 16);
        assert_eq!(a.secret.as_ref().unwrap().len(), 32);
        assert_ne!(a.lease, b.lease);
        assert_ne!(a.secret, b.secret);
        // The OS source: two secrets differ (a check that cannot pass by counting).
        let (mut x, mut y) = ([0u8; 16], [0u8; 16]);
        assert!(os_random(&mut x) && os_random(&mut y));
        assert_ne!(x, y);
    }

    #[test]
    fn a_failed_random_source_hands_out_no_lease() {
        // Before: a clock-seeded xorshift secret — guessable from the acquire's time.
        let d = Deadline::default();
        let mut l = Lease::with_random(d.clone(), Box::new(|_: &mut [u8]| false));
        assert_eq!(l.acquire("alice", None, None, 0), Err(Refuse::NoRandom));
        assert_eq!(d.get(), 0, "no deadline set: nobody holds control");
        assert_eq!(l.holder_name(0), None);
    }

    #[test]
    fn every_signed_message_needs_the_secret_and_a_fresh_seq() {
        let (mut l, _) = lease();
        let a = l.acquire("a", Some(1000.0), None, 0).unwrap();
        let key = "zenarm/rx60/cmd/home";
        let (tag, k, p) = sign(&a, key, b"{\"v\":2}");
        let ok = (k, p, Some(tag.as_bytes()));
        assert_eq!(l.authorize(Some(&a.lease), Some(5), ok, MS), Ok(()));
        assert_eq!(l.authorize(Some(&a.lease), Some(5), ok, MS), Err(Refuse::Replayed));
        // Within the window, out of order: each once.
        assert_eq!(l.authorize(Some(&a.lease), Some(3), ok, MS), Ok(()));
        assert_eq!(l.authorize(Some(&a.lease), Some(3), ok, MS), Err(Refuse::Replayed));
        assert_eq!(l.authorize(Some(&a.lease), Some(300), ok, MS), Ok(()));
        assert_eq!(l.authorize(Some(&a.lease), Some(4), ok, MS), Err(Refuse::Replayed), "below the window");
        // No tag, a tag of other bytes, of another key, or of another secret.
        assert_eq!(l.authorize(Some(&a.lease), Some(301), (key, p, None), MS), Err(Refuse::BadSignature));
        assert_eq!(
            l.authorize(Some(&a.lease), Some(301), (key, b"{}", Some(tag.as_bytes())), MS),
            Err(Refuse::BadSignature)
        );
        assert_eq!(
            l.authorize(Some(&a.lease), Some(301), ("zenarm/rx60/cmd/power", p, Some(tag.as_bytes())), MS),
            Err(Refuse::BadSignature)
        );
        let other = Secret::from_bytes([9; 16]).sign(key, p);
        assert_eq!(
            l.authorize(Some(&a.lease), Some(301), (key, p, Some(other.as_bytes())), MS),
            Err(Refuse::BadSignature)
        );
        // Another lease id.
        assert_eq!(l.authorize(Some("0000000000000000"), Some(302), ok, MS), Err(Refuse::NotHolder("a".into())));
    }

    #[test]
    fn streams_must_increase_each_on_its_own() {
        let (mut l, _) = lease();
        let a = l.acquire("a", Some(1000.0), None, 0).unwrap();
        let (tag, k, p) = sign(&a, "zenarm/rx60/stream/joints", b"j");
        let s = (k, p, Some(tag.as_bytes()));
        assert_eq!(l.authorize_stream(Channel::Joints, &a.lease, 10, s, MS), Ok(()));
        assert_eq!(l.authorize_stream(Channel::Joints, &a.lease, 10, s, MS), Err(Refuse::Replayed));
        assert_eq!(l.authorize_stream(Channel::Joints, &a.lease, 9, s, MS), Err(Refuse::Replayed));
        assert_eq!(l.authorize_stream(Channel::Pose, &a.lease, 2, s, MS), Ok(()), "another stream's count");
    }

    #[test]
    fn a_lease_lapses_at_its_deadline_and_a_late_heartbeat_is_refused() {
        let (mut l, d) = lease();
        let a = l.acquire("a", Some(100.0), None, 0).unwrap();
        assert_eq!(d.get(), 100 * MS);
        let (tag, k, p) = sign(&a, "zenarm/rx60/cmd/lease", b"hb");
        let hb = (k, p, Some(tag.as_bytes()));
        // Renewed from the heartbeat's arrival.
        l.heartbeat(&a.lease, 1, None, hb, 60 * MS).unwrap();
        assert_eq!(d.get(), 160 * MS);
        // The control thread's check: not yet, then exactly once.
        assert!(!d.lapse(160 * MS));
        assert!(d.lapse(160 * MS + 1));
        assert!(!d.lapse(170 * MS));
        assert_eq!(l.heartbeat(&a.lease, 2, None, hb, 161 * MS), Err(Refuse::Expired));
        assert_eq!(l.holder_name(161 * MS), None);
        // Control is free again.
        assert!(l.acquire("b", None, None, 162 * MS).is_ok());
    }

    #[test]
    fn a_heartbeat_racing_the_control_thread_either_renews_or_is_refused() {
        let (mut l, d) = lease();
        let a = l.acquire("a", Some(100.0), None, 0).unwrap();
        let (tag, k, p) = sign(&a, "zenarm/rx60/cmd/lease", b"hb");
        // The control thread lapses it (at 101 ms); the heartbeat handled afterwards but
        // stamped at 99 ms (arrival) may not resurrect it.
        assert!(d.lapse(101 * MS));
        assert_eq!(l.heartbeat(&a.lease, 1, None, (k, p, Some(tag.as_bytes())), 99 * MS), Err(Refuse::Expired));
        assert_eq!(d.get(), 0);
    }

    #[test]
    fn an_expiry_not_yet_stopped_on_holds_a_new_acquire_for_a_cycle() {
        let (mut l, d) = lease();
        l.acquire("a", Some(100.0), None, 0).unwrap();
        // The holder's time is up, but the control thread has not taken its stop yet.
        assert_eq!(l.acquire("b", None, None, 101 * MS), Err(Refuse::Ending));
        assert!(d.lapse(101 * MS));
        assert!(l.acquire("b", None, None, 102 * MS).is_ok());
    }

    #[test]
    fn a_hand_over_ticket_moves_control_once_and_only_in_time() {
        let (mut l, _) = lease();
        let a = l.acquire("pendant", Some(5000.0), None, 0).unwrap();
        let (tag, k, p) = sign(&a, "zenarm/rx60/cmd/lease", b"ho");
        let t = l.hand_over(&a.lease, 1, (k, p, Some(tag.as_bytes())), MS).unwrap().ticket.unwrap();
        assert_eq!(l.acquire("cli", None, Some("00112233445566778899aabbccddeeff"), 2 * MS), Err(Refuse::BadTicket));
        let b = l.acquire("cli", Some(5000.0), Some(&t), 2 * MS).unwrap();
        assert_eq!(b.holder, "cli");
        assert_eq!(l.acquire("other", None, Some(&t), 3 * MS), Err(Refuse::BadTicket), "used");
        // The old lease's messages are refused.
        assert_eq!(
            l.authorize(Some(&a.lease), Some(9), (k, p, Some(tag.as_bytes())), 3 * MS),
            Err(Refuse::NotHolder("cli".into()))
        );
        // A ticket past its time (the lease itself kept alive meanwhile).
        let (tag, k, p) = sign(&b, "zenarm/rx60/cmd/lease", b"ho");
        let t = l.hand_over(&b.lease, 1, (k, p, Some(tag.as_bytes())), 4 * MS).unwrap().ticket.unwrap();
        let late = 4 * MS + (HAND_OVER_TICKET_MS * 1e6) as u64 + 1;
        l.heartbeat(&b.lease, 2, None, (k, p, Some(tag.as_bytes())), 4_900 * MS).unwrap();
        l.heartbeat(&b.lease, 3, None, (k, p, Some(tag.as_bytes())), 9_800 * MS).unwrap();
        assert_eq!(l.acquire("late", None, Some(&t), late), Err(Refuse::BadTicket));
    }

    #[test]
    fn the_replay_window_accepts_each_number_once() {
        let mut w = ReplayWindow::default();
        assert!(!w.accept(0));
        for s in [1, 2, 3, 10, 7] {
            assert!(w.accept(s), "{s}");
        }
        for s in [1, 2, 3, 10, 7] {
            assert!(!w.accept(s), "{s} again");
        }
        assert!(w.accept(265));
        assert!(w.accept(10 + 1), "11 is still within 256 of 265");
        assert!(!w.accept(9), "9 is below the window");
    }
}
