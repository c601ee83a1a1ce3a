//! The MainDevice's frames on the wire: one thread sends what ethercrab queues, one
//! receives and hands frames back. A reply arriving after its PDU timed out (or any frame
//! that is not ours) is counted and dropped — it never ends the link.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Wake, Waker};
use std::thread::Thread;
use std::time::{Duration, Instant};

use ethercrab::{PduRx, PduTx};
use pnet_datalink::{Channel, Config};

use crate::EthercatError;

/// How long an answer whose frame is not yet marked sent is offered again (the sender
/// marks it right after its write returns, unless it is preempted in between); an answer
/// to a frame that timed out is dropped after this.
const ANSWER_WAIT: Duration = crate::master::PDU_TIMEOUT;
/// Answers held for another offer at most (one per frame in flight).
const MAX_PENDING: usize = 16;
/// The receiver busy-polls: pnet polls the socket with a timeout in whole milliseconds,
/// rounded down, so anything under 1 ms is a zero timeout — and a receiver asleep in a
/// 1 ms poll, woken by its answer, missed the cycle's wait ten times in a row on the 2-core
/// test VM (the robot stopped: frames lost), at normal and at real-time priority alike.
/// Busy-polling costs the receiver a core (docs/performance.md); it yields between polls,
/// so that other threads of its priority on its core run. At real-time priority it starves
/// lower-priority threads of its core (the kernel's softirq thread among them): give it a
/// core of its own (docs/ethercat.md).
const RECEIVE_POLL: Duration = Duration::ZERO;

/// Counters of the link.
#[derive(Debug, Default)]
pub(crate) struct LinkCounters {
    /// Frames sent.
    pub sent: AtomicU64,
    /// Frames received and taken.
    pub received: AtomicU64,
    /// Frames received and dropped (late replies, foreign frames).
    pub dropped: AtomicU64,
}

struct Unpark(Mutex<Option<Thread>>);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.wake_by_ref();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        if let Ok(t) = self.0.lock() {
            if let Some(t) = t.as_ref() {
                t.unpark();
            }
        }
    }
}

/// SCHED_FIFO for the calling link thread; says so when refused.
fn realtime(which: &str, priority: i32) {
    let r = zenarm_controller::rt::setup_realtime(priority);
    if r.fifo.is_err() {
        eprintln!("ethercat {which}: {}", r.describe());
    }
}

/// The two threads; they end when `stop` is set (and the handle dropped).
pub(crate) struct Link {
    stop: Arc<AtomicBool>,
    pub counters: Arc<LinkCounters>,
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl Link {
    /// Opens `interface` and starts the threads for this PDU loop.
    pub fn start(
        interface: &str,
        mut tx: PduTx<'static>,
        mut rx: PduRx<'static>,
        priority: Option<i32>,
    ) -> Result<Self, EthercatError> {
        let err = |reason: String| EthercatError::Interface { interface: interface.into(), reason };
        let iface = pnet_datalink::interfaces()
            .into_iter()
            .find(|i| i.name == interface)
            .ok_or_else(|| err("no such interface (`ip link` lists them)".into()))?;
        let cfg = Config { read_timeout: Some(RECEIVE_POLL), ..Config::default() };
        let (mut wire_tx, mut wire_rx) = match pnet_datalink::channel(&iface, cfg) {
            Ok(Channel::Ethernet(t, r)) => (t, r),
            Ok(_) => return Err(err("not an Ethernet interface".into())),
            Err(e) => return Err(err(format!("{e} (raw sockets need root or CAP_NET_RAW)"))),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(LinkCounters::default());
        let (s, c) = (stop.clone(), counters.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("ethercat-tx".into())
            .spawn(move || {
                if let Some(p) = priority {
                    realtime("sender", p);
                }
                let unpark = Arc::new(Unpark(Mutex::new(Some(std::thread::current()))));
                let waker = Waker::from(unpark);
                tx.replace_waker(&waker);
                let _ = ready_tx.send(());
                while !s.load(Ordering::Relaxed) {
                    tx.replace_waker(&waker);
                    while let Some(frame) = tx.next_sendable_frame() {
                        let sent = frame.send_blocking(|data| match wire_tx.send_to(data, None) {
                            Some(Ok(())) => Ok(data.len()),
                            _ => Err(ethercrab::error::Error::SendFrame),
                        });
                        if sent.is_ok() {
                            c.sent.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    std::thread::park_timeout(Duration::from_millis(5));
                }
            })
            .map_err(|e| err(format!("thread: {e}")))?;
        // Frames are queued only once the sender's waker is in place.
        ready_rx.recv_timeout(Duration::from_secs(1)).map_err(|_| err("the sender thread did not start".into()))?;
        let (s, c) = (stop.clone(), counters.clone());
        std::thread::Builder::new()
            .name("ethercat-rx".into())
            .spawn(move || {
                if let Some(p) = priority {
                    realtime("receiver", p);
                }
                // Answers whose frame was not yet marked sent (the sender was preempted
                // between its write and the mark): offered again at every poll until
                // ANSWER_WAIT has passed, without holding up the answers behind them.
                let mut pending: Vec<(Instant, Vec<u8>)> = Vec::new();
                while !s.load(Ordering::Relaxed) {
                    pending.retain(|(t, f)| match rx.receive_frame(f) {
                        Ok(ethercrab::ReceiveAction::Processed) => {
                            c.received.fetch_add(1, Ordering::Relaxed);
                            false
                        }
                        _ if t.elapsed() < ANSWER_WAIT => true,
                        _ => {
                            c.dropped.fetch_add(1, Ordering::Relaxed);
                            false
                        }
                    });
                    let Ok(frame) = wire_rx.next() else {
                        std::thread::yield_now();
                        continue;
                    };
                    // An answer passed the SubDevices: bit 1 of its source address is set.
                    let answer = frame.len() > 14 && frame[12..14] == [0x88, 0xA4] && frame[6] & 0x02 != 0;
                    match rx.receive_frame(frame) {
                        Ok(ethercrab::ReceiveAction::Processed) => {
                            c.received.fetch_add(1, Ordering::Relaxed);
                        }
                        _ if answer && pending.len() < MAX_PENDING => pending.push((Instant::now(), frame.to_vec())),
                        _ => {
                            c.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            })
            .map_err(|e| err(format!("thread: {e}")))?;
        Ok(Self { stop, counters })
    }
}
