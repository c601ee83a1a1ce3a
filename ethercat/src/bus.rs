//! The bus's terms, without I/O: its bounds and timings, the process-data layout, the
//! modes and options, a fault and its words, the counters a monitor reads, the SYNC0 phase
//! lock's arithmetic, each drive's master-side data, where a naming or a reset stands, the
//! link's counters and the brake feedback. Built without the `master` feature too (the
//! nodes report a bus and parse `--drives` with it).
//! [`crate::master`] brings the bus up with them, [`crate::cycle`] runs it.

// Without the master, its bounds and per-drive data have no user in this crate.
#![cfg_attr(not(feature = "master"), allow(dead_code))]

use std::sync::Arc;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::time::Duration;

/// Most SubDevices on the bus (a six-axis arm needs six; room for I/O terminals).
pub const MAX_SUBDEVICES: usize = 16;
/// Most bytes of process data of the group.
pub const MAX_PDI: usize = 512;
/// Frame slots of the PDU loop (ethercrab's storage; a power of two).
pub const MAX_FRAMES: usize = SLOTS;

/// A frame not answered within this time is lost (never resent: a resent buffer that a
/// late answer has already filled would come back with its working counter counted twice).
pub const PDU_TIMEOUT: Duration = Duration::from_millis(5);
/// Share of the control period a cycle waits for its frame before counting it lost.
pub const CYCLE_WAIT: f64 = 0.8;
/// Cycles in a row whose frame may be lost before the bus is declared down: up to nine
/// are bridged (the drives hold their last target), the tenth stops the robot — at most
/// 10 periods (10 ms at 1 kHz) blind, inside the drives' own 100 ms sync manager watchdog.
pub const MAX_LOST_FRAMES: u32 = 10;
/// Attempts at bringing the bus up (a PDU lost during start-up fails an attempt).
pub const INIT_ATTEMPTS: u32 = 3;
/// How long the drives have to reach OP.
pub const OP_TIMEOUT: Duration = Duration::from_secs(5);
/// The longest one bring-up attempt may take (discovery, the SDOs of every drive, the
/// distributed clocks' static drift compensation, OP): past it, the attempt fails.
pub const ATTEMPT_TIMEOUT: Duration = Duration::from_secs(10);
/// The longest the whole bring-up may take, every attempt included: `zenarm up`,
/// `zenarm controller` and `zenarm drives` end with the cause within it (docs/ethercat.md).
pub const BRINGUP_TIMEOUT: Duration = Duration::from_secs(20);
/// Where in the SYNC0 period the frame should reach the DC reference SubDevice: half way
/// between two SYNC0 pulses (the SYNC0 shift), as far as can be from the pulse at which the
/// drives take their targets.
pub const SYNC0_SHIFT_FRACTION: f64 = 0.5;
/// Share of the measured SYNC0 phase error corrected per cycle (a first-order lock: the
/// error decays by this factor each cycle; small, so that one late wake-up moves the grid
/// little).
pub const PHASE_GAIN: f64 = 1.0 / 16.0;
/// The most the lock moves the next cycle (share of the period): 1 % is 10 µs at 1 kHz,
/// far more than any clock drift (100 ppm is 0.1 µs per cycle).
pub const MAX_TRIM_FRACTION: f64 = 0.01;

/// Cycles each phase of a reset may take (the SubDevices back to OP; the drives' fault
/// bits clear): 200 ms at 1 kHz. The reset runs beside the control cycles, one step a cycle.
pub const RECOVERY_CYCLES: u32 = 200;

/// The RxPDO written to every drive (0x1600): controlword, mode, target position and
/// velocity — 11 bytes.
pub const RX_PDO: [u32; 4] = [0x6040_0010, 0x6060_0008, 0x607A_0020, 0x60FF_0020];
/// The TxPDO written to every drive (0x1A00): statusword, mode display, position and
/// velocity actual, error code, digital inputs — 17 bytes.
pub const TX_PDO: [u32; 6] = [0x6041_0010, 0x6061_0008, 0x6064_0020, 0x606C_0020, 0x603F_0010, 0x60FD_0020];
pub(crate) const OUT_LEN: usize = 11;
pub(crate) const IN_LEN: usize = 17;

/// The operation mode of the drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Cyclic synchronous position (0x6060 = 8).
    Csp,
    /// Cyclic synchronous velocity (0x6060 = 9).
    Csv,
}

impl Mode {
    pub(crate) fn code(self) -> i8 {
        match self {
            Mode::Csp => 8,
            Mode::Csv => 9,
        }
    }
}

/// How to bring the bus up.
#[derive(Debug, Clone)]
pub struct Options {
    /// The network interface.
    pub interface: String,
    /// CSP or CSV.
    pub mode: Mode,
    /// The control period (ns): the SYNC0 period and the process-data cycle.
    pub period_ns: u64,
    /// Drives the robot has (six).
    pub axes: usize,
    /// Encoder increments per motor turn the robot configuration says; a drive reporting
    /// another resolution (0x608F:1) is refused.
    pub increments: u32,
}

/// A bus or drive failure, named after the drive (from 1) and its code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusFault {
    /// Process-data frames lost in a row beyond [`MAX_LOST_FRAMES`].
    FramesLost {
        /// How many.
        count: u32,
    },
    /// A SubDevice no longer answers (dropped from the bus).
    Missing {
        /// The drive.
        drive: usize,
    },
    /// A SubDevice left OP; the AL status code says why.
    LeftOp {
        /// The drive.
        drive: usize,
        /// Its AL status code (e.g. 0x001B sync manager watchdog).
        code: u16,
    },
    /// The working counter does not match and no SubDevice could be blamed.
    WorkingCounter {
        /// Received.
        got: u16,
        /// Expected.
        want: u16,
    },
}

impl BusFault {
    /// The drive it names (from 1), if one.
    pub fn drive(&self) -> Option<usize> {
        match *self {
            BusFault::Missing { drive } | BusFault::LeftOp { drive, .. } => Some(drive),
            _ => None,
        }
    }

    /// The code it carries (AL status code, frames lost, working counter received).
    pub fn code(&self) -> u16 {
        match *self {
            BusFault::FramesLost { count } => count.min(u32::from(u16::MAX)) as u16,
            BusFault::Missing { .. } => 0,
            BusFault::LeftOp { code, .. } => code,
            BusFault::WorkingCounter { got, .. } => got,
        }
    }
}

/// What one SubDevice is, as discovered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SubDeviceInfo {
    /// Its configured station address.
    pub address: u16,
    /// Its name (SII).
    pub name: String,
    /// Vendor ID, product code, revision, serial number.
    pub identity: (u32, u32, u32, u32),
    /// Its AL state when read.
    pub state: String,
}

/// Round trips kept in [`CycleStats::round_trips_us`] (the older half dropped when full).
pub const ROUND_TRIPS_KEPT: usize = 4096;

/// Timing of the process-data cycles.
#[derive(Debug, Clone, Default)]
pub struct CycleStats {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose frame was lost.
    pub lost: u64,
    /// Round trip of the last cycle's frame (µs).
    pub last_round_trip_us: f64,
    /// Round trips of the last cycles (µs), newest last, at most [`ROUND_TRIPS_KEPT`].
    pub round_trips_us: Vec<f64>,
}

/// The bus's health as counters the control thread writes and anyone reads without a lock
/// (the state publication: `fieldbus` in `docs/protocol.md`). The control thread never
/// logs or waits for a reader.
#[derive(Debug, Default)]
pub struct BusMonitor {
    pub(crate) cycles: AtomicU64,
    pub(crate) lost: AtomicU64,
    pub(crate) longest_loss: AtomicU64,
    pub(crate) last_round_trip_ns: AtomicU64,
    pub(crate) max_round_trip_ns: AtomicU64,
    pub(crate) link: Arc<LinkCounters>,
    pub(crate) subdevices: AtomicU64,
    pub(crate) sync0_phase_ns: AtomicI64,
    pub(crate) trim_ns: AtomicI64,
    /// CPU time the control thread spent in the link's calls (sending, waiting awake,
    /// receiving; its sleep in `ppoll` not counted).
    pub(crate) link_cpu_ns: AtomicU64,
    /// The longest single cycle's work on the bus (ns).
    pub(crate) max_cycle_ns: AtomicU64,
    /// The cycle (its number) that took it.
    pub(crate) max_cycle_at: AtomicU64,
    /// Cycles whose work on the bus took longer than the period.
    pub(crate) slow_cycles: AtomicU64,
}

/// What [`BusMonitor::report`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BusReport {
    /// SubDevices in OP at start.
    pub subdevices: u64,
    /// Process-data cycles run.
    pub cycles: u64,
    /// Cycles whose frame was not answered within [`CYCLE_WAIT`] of the period.
    pub lost: u64,
    /// The longest run of lost cycles in a row ([`MAX_LOST_FRAMES`] stops the robot).
    pub longest_loss: u64,
    /// Frames the link dropped (late answers, foreign frames on the interface).
    pub frames_dropped: u64,
    /// Round trip of the last cycle's frame (µs).
    pub round_trip_us: f64,
    /// Longest round trip of an answered frame so far (µs).
    pub max_round_trip_us: f64,
    /// Phase error of the answered frames against the SYNC0 shift: when they reached the DC
    /// reference SubDevice minus when they should have (µs, within ± half a period),
    /// averaged with weight [`PHASE_GAIN`] (over the last ~16 cycles: one late frame is
    /// the machine's scheduling, not the lock).
    pub sync0_phase_us: f64,
    /// CPU time of the link's calls so far (µs): sending, receiving and waiting awake.
    pub link_cpu_us: f64,
    /// The longest time one cycle spent on the bus (µs): its frames, and a naming or reset
    /// step beside them.
    pub max_cycle_us: f64,
    /// The cycle (its number since start) that took [`BusReport::max_cycle_us`].
    pub max_cycle_at: u64,
    /// Cycles whose work on the bus took longer than the period.
    pub slow_cycles: u64,
}

impl BusMonitor {
    /// The counters now.
    pub fn report(&self) -> BusReport {
        let r = |a: &AtomicU64| a.load(Ordering::Relaxed);
        BusReport {
            subdevices: r(&self.subdevices),
            cycles: r(&self.cycles),
            lost: r(&self.lost),
            longest_loss: r(&self.longest_loss),
            frames_dropped: r(&self.link.dropped),
            round_trip_us: r(&self.last_round_trip_ns) as f64 * 1e-3,
            max_round_trip_us: r(&self.max_round_trip_ns) as f64 * 1e-3,
            sync0_phase_us: self.sync0_phase_ns.load(Ordering::Relaxed) as f64 * 1e-3,
            link_cpu_us: r(&self.link_cpu_ns) as f64 * 1e-3,
            max_cycle_us: r(&self.max_cycle_ns) as f64 * 1e-3,
            max_cycle_at: r(&self.max_cycle_at),
            slow_cycles: r(&self.slow_cycles),
        }
    }

    /// The lock's trim of the next cycle (ns; taken once): the control loop adds it to its
    /// next deadline, so that its frames keep their place in the SYNC0 period.
    pub fn take_trim(&self) -> i64 {
        self.trim_ns.swap(0, Ordering::Relaxed)
    }
}

/// The phase error (ns, wrapped into ± half a period) of a frame that reached the DC
/// reference `offset_ns` into its SYNC0 period, and the trim of the next cycle that
/// corrects [`PHASE_GAIN`] of it, at most [`MAX_TRIM_FRACTION`] of the period.
pub fn sync0_lock(offset_ns: u64, period_ns: u64) -> (i64, i64) {
    let p = period_ns.max(1) as i64;
    let want = (period_ns as f64 * SYNC0_SHIFT_FRACTION) as i64;
    let e = (offset_ns as i64 - want + p / 2).rem_euclid(p) - p / 2;
    let max = (period_ns as f64 * MAX_TRIM_FRACTION) as i64;
    (e, ((-e as f64 * PHASE_GAIN) as i64).clamp(-max, max))
}

/// Reads of a SubDevice's AL status code (one per cycle) before its fault is latched
/// without one: one lost frame must not leave a fault unlatched.
pub const STATUS_ATTEMPTS: u32 = 3;

/// During a reset's wait for OP, a SubDevice still out of it is asked again (AL error
/// acknowledged, OP requested) every this many cycles; in the other cycles its AL status
/// code is read (for the refusal's words).
pub const ACK_EVERY: u32 = 20;

/// One drive's process data and master-side state.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct AxisData {
    /// Power wanted.
    pub power: bool,
    /// Motor velocity command (rad/s).
    pub velocity: f64,
    /// Fault reset wanted (a rising edge of controlword bit 7 is sent).
    pub reset: bool,
    pub(crate) reset_phase: bool,
    pub(crate) target: f64,
    pub(crate) tracking: bool,
    /// Statusword.
    pub statusword: u16,
    /// Error code (0x603F).
    pub error_code: u16,
    /// Digital inputs (0x60FD).
    pub digital_inputs: u32,
    pub(crate) last_raw: Option<i32>,
    /// Unwrapped position actual value (increments).
    pub position: i64,
    /// Inputs received at least once.
    pub valid: bool,
}

impl AxisData {
    /// Operation enabled (statusword xxxx xxxx x01x 0111).
    pub fn enabled(&self) -> bool {
        self.statusword & 0x6F == 0x27
    }

    /// The fault bit.
    pub fn faulted(&self) -> bool {
        self.statusword & 0x08 != 0
    }

    /// The controlword for this cycle, after the CiA 402 device control state machine, with
    /// the power the bus allows (`power`: wanted, and no bus fault in the way).
    pub(crate) fn controlword(&mut self, power: bool) -> u16 {
        if self.faulted() {
            if self.reset {
                // A rising edge of bit 7: 0x00, then 0x80.
                self.reset_phase = !self.reset_phase;
                return if self.reset_phase { 0x0000 } else { 0x0080 };
            }
            return 0x0000;
        }
        self.reset = false;
        if !power {
            return 0x0006; // shutdown: power stage off, ready to switch on
        }
        match self.statusword & 0x6F {
            0x21 => 0x0007,        // ready to switch on → switch on
            0x23 | 0x27 => 0x000F, // switched on → enable operation; keep it
            _ => 0x0006,           // switch-on disabled (or quick stop) → shutdown first
        }
    }
}

/// A SubDevice seen outside OP in the cycle frame, whose AL status code is being read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Naming {
    /// Its place on the bus (from 0).
    pub index: usize,
    /// Reads asked so far.
    pub attempts: u32,
}

/// Where a reset stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// None asked, or the last one done.
    Idle,
    /// AL errors acknowledged and OP requested, one SubDevice per cycle, from `next`.
    Acknowledge {
        /// The next SubDevice to look at.
        next: usize,
    },
    /// Process data (power off) until every SubDevice reports OP.
    WaitOp {
        /// Cycles so far (at most [`RECOVERY_CYCLES`]).
        cycles: u32,
        /// The AL status code last read of the first SubDevice not in OP.
        code: u16,
    },
    /// Fault-reset edges to every faulted drive until none is.
    ResetDrives {
        /// Cycles so far (at most [`RECOVERY_CYCLES`]).
        cycles: u32,
    },
    /// The last reset failed: the bus fault it left (`None`: the bus is up, a drive's
    /// fault persists).
    Failed(Option<BusFault>),
}

impl Recovery {
    /// A reset is in progress.
    pub fn running(&self) -> bool {
        matches!(self, Recovery::Acknowledge { .. } | Recovery::WaitOp { .. } | Recovery::ResetDrives { .. })
    }
}

/// How a reset stands for one drive ([`Master::reset_progress`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// Nothing of it is in the way any more.
    Cleared,
    /// Still running.
    Pending,
    /// Failed on this drive (its status says why).
    Refused,
}

/// Frame slots of the PDU loop the link serves (ethercrab's `PduStorage`, a power of two).
pub const SLOTS: usize = 16;

/// Counters of the link.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Frames sent.
    pub sent: AtomicU64,
    /// Frames received and taken.
    pub received: AtomicU64,
    /// Frames received and dropped: late answers (their frame given up), answers left from
    /// an earlier run, foreign frames.
    pub dropped: AtomicU64,
    /// Sends the interface refused (the frame stays sendable and is tried again).
    pub send_errors: AtomicU64,
}

/// Bits of the digital inputs (0x60FD, manufacturer-specific 16–31) that report the
/// holding brake on drives that use this convention (the emulated drive's): lifted,
/// gripping ([`BrakeFeedback::StatusBits`]).
pub const DI_BRAKE_RELEASED: u32 = 1 << 16;
/// See [`DI_BRAKE_RELEASED`].
pub const DI_BRAKE_ENGAGED: u32 = 1 << 17;

/// Where the controller learns that a drive's holding brake is lifted (docs/ethercat.md,
/// "Brakes"). CiA 402 has no standard object for it: most drives control their brake
/// themselves and report nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BrakeFeedback {
    /// The drive controls its brake (the CiA 402 default): lifted once operation has been
    /// enabled for the configured release time (`drive.brake_release_ms`), closed
    /// `drive.brake_engage_ms` after operation is disabled. Nothing is measured: the time
    /// is the drive's data sheet's.
    #[default]
    Drive,
    /// The drive reports it in 0x60FD bits 16 (lifted) and 17 (gripping),
    /// ([`DI_BRAKE_RELEASED`], [`DI_BRAKE_ENGAGED`]); without either bit it is moving.
    StatusBits,
    /// A feedback contact on the drive's digital input `n` (0x60FD bit `n`, 16–31): set
    /// when the brake is lifted.
    Input(u8),
}

impl std::str::FromStr for BrakeFeedback {
    type Err = String;

    /// `drive`, `bits` or `input<n>` (16 ≤ n ≤ 31).
    ///
    /// # Example
    /// ```
    /// use zenarm_ethercat::BrakeFeedback;
    /// assert_eq!("drive".parse::<BrakeFeedback>(), Ok(BrakeFeedback::Drive));
    /// assert_eq!("bits".parse::<BrakeFeedback>(), Ok(BrakeFeedback::StatusBits));
    /// assert_eq!("input20".parse::<BrakeFeedback>(), Ok(BrakeFeedback::Input(20)));
    /// assert!("input3".parse::<BrakeFeedback>().is_err()); // bits 0–15 are CiA 402's own
    /// ```
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "drive" => Ok(Self::Drive),
            "bits" => Ok(Self::StatusBits),
            _ => match s.strip_prefix("input").and_then(|n| n.parse::<u8>().ok()) {
                Some(n) if (16..=31).contains(&n) => Ok(Self::Input(n)),
                _ => Err(format!(
                    "brake feedback `{s}`: expected `drive`, `bits` or `input<n>` with 16 ≤ n ≤ 31 (0x60FD's manufacturer bits)"
                )),
            },
        }
    }
}
