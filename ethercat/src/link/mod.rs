//! The MainDevice's frames on the wire, on the thread that asks for them.
//!
//! ethercrab keeps its frames in slots ([`ethercrab::PduStorage`], 16 here) whose state
//! moves None → Created → Sendable → Sending → Sent → RxBusy → RxDone → RxProcessing →
//! None. Three parties move it: the future that asks (alloc, mark sendable, take the
//! answer, and — when it is dropped or times out — back to None unconditionally), the
//! sender (Sendable → Sending, and after its write to Sent, unconditionally) and the
//! receiver (Sent → RxBusy → RxDone). With the sender on a thread of its own, a future
//! given up while its frame is being written (the sender preempted between its claim and
//! its mark) frees the slot, and the sender's mark then makes it Sent again: a slot that
//! nobody owns, and that keeps its PDU index, so that every later frame whose first PDU
//! carries that index is answered into it and lost — a loss rate in whole steps of the
//! frames' index period, then a dead bus (`tests/slot_leak.rs` shows it with ethercrab's
//! own types). This is what a starved process did to the earlier two-thread link.
//!
//! Here there is no other thread: [`Link::run`] polls the future, writes the frames it
//! made sendable, waits (a sleeping `ppoll`, [`socket::RawSocket`]) for answers and hands
//! them to ethercrab — all in order, on one thread. **Every slot returns:** a slot leaves
//! None only inside a poll of a future `run` owns; it is Sending and RxBusy only inside
//! `run`'s own calls, never across a poll; so when `run` gives a future up (its deadline)
//! and drops it, the slot is Sendable, Sent or RxDone, and the drop's release to None is
//! final — nothing else holds it. An answer that comes after its future was given up finds
//! its slot None (or reused for a frame whose first PDU has another index: fewer than 256
//! PDUs are sent before a slot is reused, 16 frames of at most 15 PDUs) and is dropped, and
//! answers left in the socket from earlier frames are discarded before a new run starts.
//! `tests/link.rs` checks it against thousands of frames answered late, early, twice or
//! not at all.

pub mod socket;

use std::future::Future;
use std::io;
use std::pin::pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::task::{Context, Poll, Waker};
use std::time::{Duration, Instant};

use ethercrab::{PduRx, PduTx};

pub use crate::bus::{LinkCounters, SLOTS};

/// The longest a frame on the wire may be (Ethernet II with EtherCAT payload, no VLAN;
/// longer frames are not EtherCAT and are dropped).
pub const MAX_FRAME: usize = 1536;

/// While a future waits for something other than a frame (one of ethercrab's own timers
/// during bring-up), it is polled again at least this often.
const REPOLL: Duration = Duration::from_millis(1);

/// One Ethernet link to the SubDevices: a raw socket ([`socket::RawSocket`]) or, in
/// tests, an emulated line in the same process.
pub trait Wire: Send {
    /// Sends one Ethernet frame.
    fn send(&mut self, frame: &[u8]) -> io::Result<()>;
    /// Receives one frame into `buf`, waiting at most `timeout` for it (zero: only one
    /// already there); `None` when none came.
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<Option<usize>>;
}

/// The MainDevice's end of the wire and of ethercrab's PDU loop.
pub struct Link {
    wire: Box<dyn Wire>,
    tx: PduTx<'static>,
    rx: PduRx<'static>,
    buf: Box<[u8; MAX_FRAME]>,
    /// The counters, shared with readers on other threads.
    pub counters: Arc<LinkCounters>,
}

impl Link {
    /// A link over `wire` for this PDU loop's two ends.
    pub fn new(wire: Box<dyn Wire>, tx: PduTx<'static>, rx: PduRx<'static>) -> Self {
        Self { wire, tx, rx, buf: Box::new([0; MAX_FRAME]), counters: Arc::default() }
    }

    /// Runs `fut` until it is done (`Some`) or `deadline` passes (`None`: the future is
    /// dropped, its frames released), sending its frames and taking their answers on
    /// this thread. Answers left in the socket from earlier runs are discarded first.
    pub fn run<F: Future>(&mut self, fut: F, deadline: Instant) -> Option<F::Output> {
        self.discard_stale();
        let mut fut = pin!(fut);
        let mut cx = Context::from_waker(Waker::noop());
        loop {
            if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
                return Some(v);
            }
            self.send_queued();
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            // One answer (sleeping until it comes), then whatever else is already there.
            let mut wait = (deadline - now).min(REPOLL);
            loop {
                match self.wire.recv(&mut self.buf[..], wait) {
                    Ok(Some(n)) => self.take(n),
                    Ok(None) => break,
                    Err(_) => {
                        // A failing interface: the frame is lost, the deadline ends it.
                        std::thread::sleep(wait);
                        break;
                    }
                }
                wait = Duration::ZERO;
            }
        }
    }

    /// Writes every frame ethercrab has made sendable.
    fn send_queued(&mut self) {
        while let Some(frame) = self.tx.next_sendable_frame() {
            let wire = &mut self.wire;
            let c = &self.counters;
            let sent = frame.send_blocking(|data| match wire.send(data) {
                Ok(()) => Ok(data.len()),
                Err(_) => Err(ethercrab::error::Error::SendFrame),
            });
            if sent.is_ok() {
                c.sent.fetch_add(1, Ordering::Relaxed);
            } else {
                // Back to Sendable (ethercrab releases the claim): tried again next poll.
                c.send_errors.fetch_add(1, Ordering::Relaxed);
                break;
            }
        }
    }

    /// Hands one received frame to ethercrab.
    fn take(&mut self, n: usize) {
        let c = &self.counters;
        let frame = &self.buf[..n.min(MAX_FRAME)];
        match self.rx.receive_frame(frame) {
            Ok(ethercrab::ReceiveAction::Processed) => c.received.fetch_add(1, Ordering::Relaxed),
            _ => c.dropped.fetch_add(1, Ordering::Relaxed),
        };
    }

    /// Drops every frame already waiting: answers to frames given up in an earlier run.
    fn discard_stale(&mut self) {
        while let Ok(Some(_)) = self.wire.recv(&mut self.buf[..], Duration::ZERO) {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}
