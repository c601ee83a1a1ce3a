//! The fixed-rate loop: absolute deadlines (no drift), real-time scheduling and memory
//! locking when permitted (with a clear message when not), overrun detection and
//! jitter statistics. Nothing inside the loop allocates or blocks except the sleep
//! until the next deadline.

// The loop talks to the kernel (clock_nanosleep, sched_setscheduler, mlockall) through
// libc; each call is a plain syscall wrapper, commented where it is made.
#![allow(unsafe_code)]

use std::sync::atomic::{AtomicBool, Ordering};

/// A histogram of durations with 1 µs buckets up to `max_us` (longer ones in the last).
#[derive(Debug, Clone)]
pub struct Histogram {
    buckets: Vec<u64>,
    count: u64,
    min_ns: u64,
    max_ns: u64,
}

impl Histogram {
    /// An empty histogram (allocates its buckets once, here).
    pub fn new(max_us: usize) -> Self {
        Self { buckets: vec![0; max_us + 1], count: 0, min_ns: u64::MAX, max_ns: 0 }
    }

    /// Records one duration (no allocation).
    #[inline]
    pub fn record(&mut self, ns: u64) {
        let b = ((ns / 1000) as usize).min(self.buckets.len() - 1);
        self.buckets[b] += 1;
        self.count += 1;
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Smallest sample (ns).
    pub fn min_ns(&self) -> u64 {
        if self.count == 0 { 0 } else { self.min_ns }
    }

    /// Largest sample (ns).
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The p-quantile (0 ≤ p ≤ 1) in µs, at bucket resolution (upper bucket edge).
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::rt::Histogram;
    /// let mut h = Histogram::new(100);
    /// for us in 0..100 { h.record(us * 1000 + 500); }
    /// assert_eq!(h.percentile_us(0.5), 50.0);
    /// assert_eq!(h.percentile_us(0.99), 98.0); // rank round(99 · 0.99) = 98 of 0…99
    /// assert_eq!(h.percentile_us(1.0), 99.0);
    /// ```
    pub fn percentile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((self.count as f64 - 1.0) * p.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0;
        for (b, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen > rank {
                return b as f64;
            }
        }
        (self.buckets.len() - 1) as f64
    }
}

/// What the loop measured.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose work ended after the next deadline.
    pub overruns: u64,
    /// Wake-up lateness: start of the cycle − its deadline.
    pub lateness: Histogram,
    /// Time spent in the cycle's work.
    pub compute: Histogram,
}

/// What real-time set-up could be had.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSetup {
    /// SCHED_FIFO granted, or why not.
    pub fifo: Result<i32, String>,
    /// Memory locked, or why not.
    pub mlock: Result<(), String>,
}

impl RtSetup {
    /// A line for people: what was granted and what that means.
    pub fn describe(&self) -> String {
        let f = match &self.fifo {
            Ok(p) => format!("SCHED_FIFO priority {p}"),
            Err(e) => format!("normal scheduling ({e}; expect more jitter)"),
        };
        let m = match &self.mlock {
            Ok(()) => "memory locked".to_string(),
            Err(e) => format!("memory not locked ({e})"),
        };
        format!("{f}, {m}")
    }
}

/// Asks for SCHED_FIFO at `priority` for the calling thread and locks all memory.
/// Falls back (and says why) when not permitted.
pub fn setup_realtime(priority: i32) -> RtSetup {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: sched_setscheduler reads the sched_param we pass by reference; pid 0 is the
    // calling thread. It has no other effect on memory.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    let fifo =
        if rc == 0 { Ok(priority) } else { Err(format!("SCHED_FIFO refused: {}", std::io::Error::last_os_error())) };
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    let mlock = if rc == 0 { Ok(()) } else { Err(format!("mlockall refused: {}", std::io::Error::last_os_error())) };
    RtSetup { fifo, mlock }
}

/// Sets the calling thread's nice value (Linux: `setpriority` on the thread's own id, which
/// applies to that thread alone). A thread of lower priority yields the cores to the
/// others under load — the kinematics workers beside the control path.
pub fn set_thread_nice(nice: i32) -> Result<(), String> {
    // SAFETY: gettid takes nothing and returns the calling thread's id.
    let tid = unsafe { libc::gettid() };
    // SAFETY: setpriority takes plain integers.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice) };
    if rc == 0 { Ok(()) } else { Err(format!("setpriority refused: {}", std::io::Error::last_os_error())) }
}

/// Raises the threads of this process whose names begin with one of `prefixes` to
/// SCHED_FIFO `priority` (Linux: /proc/self/task/<tid>/comm): how many were raised, or why
/// none could be. A thread's name is what it was spawned with (zenoh names its runtimes'
/// threads `rx-0`, `tx-0`, `acc-0`, …).
pub fn raise_threads(prefixes: &[&str], priority: i32) -> Result<usize, String> {
    let dir = std::fs::read_dir("/proc/self/task").map_err(|e| format!("/proc/self/task: {e}"))?;
    let mut raised = 0;
    let mut refused = None;
    for t in dir.flatten() {
        let Some(tid) = t.file_name().to_str().and_then(|s| s.parse::<libc::pid_t>().ok()) else { continue };
        let name = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !prefixes.iter().any(|p| name.trim().starts_with(p)) {
            continue;
        }
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: sched_setscheduler reads the sched_param we pass by reference; `tid` is a
        // thread of this process (from /proc/self/task). It has no other effect on memory.
        let rc = unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            raised += 1;
        } else {
            refused = Some(std::io::Error::last_os_error().to_string());
        }
    }
    match (raised, refused) {
        (0, Some(e)) => Err(format!("SCHED_FIFO refused: {e}")),
        (n, _) => Ok(n),
    }
}

/// CLOCK_MONOTONIC in ns.
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the struct we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns`.
#[inline]
fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: clock_nanosleep reads the timespec we pass; the remainder pointer may be
    // null with TIMER_ABSTIME. EINTR only makes us wake early, which the spin absorbs.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
}

/// Runs `cycle(deadline_ns)` every `period_ns` on absolute deadlines until `stop` is set
/// or `max_cycles` have run. It sleeps to `spin_ns` before each deadline, then spins to
/// it (the hypervisor's timer slack is larger than a control period's patience). An
/// overrun skips the missed deadlines instead of bunching cycles (no catch-up burst).
pub fn run_fixed_rate(
    period_ns: u64,
    max_cycles: u64,
    spin_ns: u64,
    stop: &AtomicBool,
    mut cycle: impl FnMut(u64),
) -> LoopStats {
    run_fixed_rate_trimmed(period_ns, max_cycles, spin_ns, stop, |d| {
        cycle(d);
        0
    })
}

/// The most one cycle may move the grid of [`run_fixed_rate_trimmed`], whatever its caller
/// asks: a tenth of the period (a fieldbus's lock asks far less: `zenarm_ethercat`'s
/// `MAX_TRIM_FRACTION`).
pub const MAX_GRID_TRIM_FRACTION: f64 = 0.1;

/// [`run_fixed_rate`] whose grid a cycle may move: `cycle` returns a trim (ns, at most
/// [`MAX_GRID_TRIM_FRACTION`] of the period either way) added to the next deadline — a
/// fieldbus's distributed clock phase-locks the loop with it.
pub fn run_fixed_rate_trimmed(
    period_ns: u64,
    max_cycles: u64,
    spin_ns: u64,
    stop: &AtomicBool,
    mut cycle: impl FnMut(u64) -> i64,
) -> LoopStats {
    let max_trim = (period_ns as f64 * MAX_GRID_TRIM_FRACTION) as i64;
    let mut stats =
        LoopStats { cycles: 0, overruns: 0, lateness: Histogram::new(20_000), compute: Histogram::new(20_000) };
    let mut deadline = monotonic_ns() + period_ns;
    while stats.cycles < max_cycles && !stop.load(Ordering::Relaxed) {
        if spin_ns < period_ns {
            sleep_until(deadline.saturating_sub(spin_ns));
        }
        let mut now = monotonic_ns();
        while now < deadline {
            std::hint::spin_loop();
            now = monotonic_ns();
        }
        stats.lateness.record(now - deadline);
        let trim = cycle(deadline).clamp(-max_trim, max_trim);
        let end = monotonic_ns();
        stats.compute.record(end - now);
        stats.cycles += 1;
        deadline = deadline.saturating_add_signed(trim) + period_ns;
        if end > deadline {
            stats.overruns += 1;
            // Skip to the next deadline still ahead: the grid stays fixed (no drift).
            let behind = (end - deadline) / period_ns + 1;
            deadline += behind * period_ns;
        }
    }
    stats
}
