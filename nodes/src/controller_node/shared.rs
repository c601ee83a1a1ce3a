//! What the control thread and the node's tasks share: the published snapshot, the safety
//! inputs with their arrival, the lease deadline, and counters. The control thread only
//! `try_lock`s and reads atomics: it never waits on the node.
//!
//! Pure: no zenoh — atomics and slots, used by the control thread and the tasks alike.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use zenarm_controller::controller::Snapshot;
use zenarm_controller::safety::{SafetyInputs, StopCause};
use zenarm_wire::msg::PipelineStats;

use super::lease::Deadline;

/// The last snapshot, the stop log and the pipeline counters, as the control thread hands
/// them out.
pub(crate) type Published = Option<(Snapshot, Vec<(u64, StopCause)>, PipelineStats)>;

/// The safety inputs as last received, the worst of those received since the control
/// thread last took them, when the last arrived (monotonic ns) and how many so far.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Inputs {
    pub inputs: SafetyInputs,
    pub worst: Option<SafetyInputs>,
    pub arrival_ns: u64,
    pub count: u64,
}

/// What the control thread shares.
pub(crate) struct Shared {
    pub snapshot: Mutex<Published>,
    pub inputs: Mutex<Inputs>,
    pub stop: AtomicBool,
    /// The id of the last Cartesian motion the control loop ended (completed or stopped):
    /// its producer and any older one stop solving and handing over.
    pub ended: AtomicU64,
    /// How many times the group has halted (a stop began, or power went off). Client
    /// set-points carry the count at their arrival; the control loop drops those that
    /// arrived before the latest halt, so a stop is never followed by motion from
    /// set-points that were already on their way (or queued for IK) when it began.
    pub halts: AtomicU64,
    /// The round trip of the remote IK's latest batch (µs).
    pub ik_rtt_us: AtomicU64,
    /// Remote solutions refused by the check before use.
    pub rejected: AtomicU64,
    /// The control lease's deadline, checked by the control thread every cycle.
    pub lease_deadline: Deadline,
    /// The fieldbus's counters, when the drives are on one (read without a lock).
    pub fieldbus: OnceLock<Arc<zenarm_ethercat::BusMonitor>>,
    /// `stop` requests so far: anyone may send one, so they are a counter the control
    /// thread reads every cycle, not queue entries — a flood of stops grows nothing and
    /// delays nothing.
    pub stops: AtomicU64,
    /// The newest stop's arrival (monotonic ns): a motion command that arrived before it
    /// never starts after it, however long it waited in a queue.
    pub stop_arrival: AtomicU64,
    /// A stop the node's own tasks demand (remote IK failed, a verified solution refused),
    /// taken by the control thread in its next cycle.
    pub external: Mutex<Option<StopCause>>,
}

impl Shared {
    pub fn new() -> Self {
        Self {
            snapshot: Mutex::new(None),
            // No message yet: unsafe inputs, "received" never (the controller counts them
            // silent from its start).
            inputs: Mutex::new(Inputs { inputs: SafetyInputs::default(), worst: None, arrival_ns: 0, count: 0 }),
            stop: AtomicBool::new(false),
            ended: AtomicU64::new(0),
            halts: AtomicU64::new(0),
            ik_rtt_us: AtomicU64::new(0),
            rejected: AtomicU64::new(0),
            lease_deadline: Deadline::default(),
            fieldbus: OnceLock::new(),
            stops: AtomicU64::new(0),
            stop_arrival: AtomicU64::new(0),
            external: Mutex::new(None),
        }
    }

    /// The newest snapshot, if the control thread has published one.
    pub fn snapshot(&self) -> Option<Snapshot> {
        self.snapshot.lock().ok().and_then(|g| g.as_ref().map(|(s, _, _)| s.clone()))
    }

    /// Asks the control thread for a stop (category 2) in its next cycle; the stop arrived
    /// at `at_ns` (monotonic).
    pub fn request_stop(&self, at_ns: u64) {
        self.stop_arrival.fetch_max(at_ns, Ordering::Release);
        self.stops.fetch_add(1, Ordering::Release);
    }

    /// Demands a stop with `cause` in the next cycle (the first demanded is kept until taken).
    pub fn demand_stop(&self, cause: StopCause) {
        if let Ok(mut g) = self.external.lock() {
            g.get_or_insert(cause);
        }
    }

    /// The current halt count.
    pub fn halts(&self) -> u64 {
        self.halts.load(Ordering::Acquire)
    }

    /// Records safety inputs that arrived at `arrival_ns`; until the control thread takes
    /// them ([`Shared::take_inputs`]) the worst of every report since counts.
    pub fn set_inputs(&self, inputs: SafetyInputs, arrival_ns: u64) {
        if let Ok(mut g) = self.inputs.lock() {
            g.worst = Some(g.worst.map_or(inputs, |w| w.worst(inputs)));
            g.inputs = inputs;
            g.arrival_ns = arrival_ns;
            g.count += 1;
        }
    }

    /// The control thread's take (it only `try_lock`s): when reports arrived since `seen`
    /// (a count), the worst of them with the last one's arrival and the new count.
    pub fn take_inputs(&self, seen: u64) -> Option<(SafetyInputs, u64, u64)> {
        let mut g = self.inputs.try_lock().ok()?;
        if g.count == seen {
            return None;
        }
        let worst = g.worst.take().unwrap_or(g.inputs);
        Some((worst, g.arrival_ns, g.count))
    }
}

/// Monotonic time (ns), the clock of the control loop's deadlines.
pub(crate) fn now_ns() -> u64 {
    zenarm_controller::rt::monotonic_ns()
}
