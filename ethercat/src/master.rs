//! The bus: bring-up to OP, one process-data cycle per control cycle, fault diagnosis and
//! recovery.
//!
//! Over 500 lines: bring-up, the cycle, diagnosis and recovery share the group and the
//! axes' process data; split apart, each would reach into the others' fields. A third of it
//! is the unit tests against the emulated SubDevices.

use std::f64::consts::TAU;
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use ethercrab::subdevice_group::{DcConfiguration, HasDc, Op};
use ethercrab::{
    DcSync, DefaultLock, MainDevice, MainDeviceConfig, PduStorage, RegisterAddress, RetryBehaviour, SubDeviceGroup,
    SubDeviceState, Timeouts,
};

use crate::EthercatError;
use crate::link::Link;

/// Most SubDevices on the bus (a six-axis arm needs six; room for I/O terminals).
pub const MAX_SUBDEVICES: usize = 16;
/// Most bytes of process data of the group.
pub const MAX_PDI: usize = 512;
const MAX_FRAMES: usize = 16;
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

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

/// Cycles a fault reset or an OP recovery may take inside one acknowledge.
pub const RECOVERY_CYCLES: u32 = 200;

/// The RxPDO written to every drive (0x1600): controlword, mode, target position and
/// velocity — 11 bytes.
pub const RX_PDO: [u32; 4] = [0x6040_0010, 0x6060_0008, 0x607A_0020, 0x60FF_0020];
/// The TxPDO written to every drive (0x1A00): statusword, mode display, position and
/// velocity actual, error code, digital inputs — 17 bytes.
pub const TX_PDO: [u32; 6] = [0x6041_0010, 0x6061_0008, 0x6064_0020, 0x606C_0020, 0x603F_0010, 0x60FD_0020];
const OUT_LEN: usize = 11;
const IN_LEN: usize = 17;

/// The operation mode of the drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Cyclic synchronous position (0x6060 = 8).
    Csp,
    /// Cyclic synchronous velocity (0x6060 = 9).
    Csv,
}

impl Mode {
    fn code(self) -> i8 {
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
    /// SCHED_FIFO priority of the link's sender and receiver threads (`None`: normal). Set
    /// it above the control loop's when that loop is real-time: a spinning real-time loop
    /// would otherwise keep the threads that carry its frames off the CPU.
    pub link_priority: Option<i32>,
}

/// The link threads' priority above a real-time control loop at 80.
pub const LINK_PRIORITY: i32 = 81;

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

/// Timing of the process-data cycles.
#[derive(Debug, Clone, Default)]
pub struct CycleStats {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose frame was lost.
    pub lost: u64,
    /// Round trip of the last cycle's frame (µs).
    pub last_round_trip_us: f64,
    /// Round trips of the last cycles (µs), newest last, at most 4096.
    pub round_trips_us: Vec<f64>,
}

/// The bus's health as counters the control thread writes and anyone reads without a lock
/// (the state publication: `fieldbus` in `docs/protocol.md`). The control thread never
/// logs or waits for a reader.
#[derive(Debug, Default)]
pub struct BusMonitor {
    cycles: AtomicU64,
    lost: AtomicU64,
    longest_loss: AtomicU64,
    last_round_trip_ns: AtomicU64,
    max_round_trip_ns: AtomicU64,
    link: Arc<crate::link::LinkCounters>,
    subdevices: AtomicU64,
    sync0_phase_ns: AtomicI64,
    trim_ns: AtomicI64,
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

/// One drive's process data and master-side state.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct AxisData {
    /// Power wanted.
    pub power: bool,
    /// Motor velocity command (rad/s).
    pub velocity: f64,
    /// Fault reset wanted (a rising edge of controlword bit 7 is sent).
    pub reset: bool,
    reset_phase: bool,
    target: f64,
    tracking: bool,
    /// Statusword.
    pub statusword: u16,
    /// Error code (0x603F).
    pub error_code: u16,
    /// Digital inputs (0x60FD).
    pub digital_inputs: u32,
    last_raw: Option<i32>,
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

    /// The controlword for this cycle, after the CiA 402 device control state machine.
    fn controlword(&mut self) -> u16 {
        if self.faulted() {
            if self.reset {
                // A rising edge of bit 7: 0x00, then 0x80.
                self.reset_phase = !self.reset_phase;
                return if self.reset_phase { 0x0000 } else { 0x0080 };
            }
            return 0x0000;
        }
        self.reset = false;
        if !self.power {
            return 0x0006; // shutdown: power stage off, ready to switch on
        }
        match self.statusword & 0x6F {
            0x21 => 0x0007,        // ready to switch on → switch on
            0x23 | 0x27 => 0x000F, // switched on → enable operation; keep it
            _ => 0x0006,           // switch-on disabled (or quick stop) → shutdown first
        }
    }
}

type Group = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, DefaultLock, Op, HasDc>;

/// The EtherCAT MainDevice with its drives in OP.
pub struct Master {
    md: &'static MainDevice<'static>,
    group: Group,
    _link: Link,
    opts: Options,
    pub(crate) axes: Vec<AxisData>,
    lost_in_row: u32,
    /// The SYNC0 phase error averaged over the last cycles (ns; the lock's gain as weight).
    phase_avg: f64,
    /// The latched bus fault, until [`Master::recover`] clears it.
    pub fault: Option<BusFault>,
    stats: CycleStats,
    monitor: Arc<BusMonitor>,
    infos: Vec<SubDeviceInfo>,
}

fn bus_err(what: &str) -> impl Fn(ethercrab::error::Error) -> EthercatError + '_ {
    move |e| EthercatError::Bus(format!("{what}: {e}"))
}

impl Master {
    /// Brings the bus up: discovery, PDO mapping, DC, OP.
    pub fn open(opts: Options) -> Result<Self, EthercatError> {
        let mut last = None;
        for _ in 0..INIT_ATTEMPTS {
            match Self::open_once(&opts) {
                Ok(m) => return Ok(m),
                Err(e @ (EthercatError::Interface { .. } | EthercatError::Config(_))) => return Err(e),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| EthercatError::Bus("no attempt".into())))
    }

    fn open_once(opts: &Options) -> Result<Self, EthercatError> {
        // Each attempt has its own PDU storage for the process's lifetime (a few KiB).
        let storage: &'static PduStorage<MAX_FRAMES, MAX_PDU_DATA> = Box::leak(Box::new(PduStorage::new()));
        let (tx, rx, pdu_loop) = storage.try_split().map_err(|_| EthercatError::Bus("PDU storage".into()))?;
        let link = Link::start(&opts.interface, tx, rx, opts.link_priority)?;
        let timeouts = Timeouts {
            pdu: PDU_TIMEOUT,
            state_transition: OP_TIMEOUT,
            eeprom: Duration::from_millis(50),
            mailbox_response: Duration::from_millis(500),
            ..Timeouts::default()
        };
        let cfg = MainDeviceConfig { dc_static_sync_iterations: 1000, retry_behaviour: RetryBehaviour::None };
        let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, cfg)));
        let period = Duration::from_nanos(opts.period_ns);
        async_io::block_on(async {
            let mut group = md
                .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
                .await
                .map_err(bus_err("discovery"))?;
            if group.len() != opts.axes {
                return Err(EthercatError::Config(format!(
                    "found {} SubDevices on {}, the robot has {} axes",
                    group.len(),
                    opts.interface,
                    opts.axes
                )));
            }
            let mut infos = Vec::new();
            for (k, mut sd) in group.iter_mut(md).enumerate() {
                let drive = k + 1;
                let id = sd.identity();
                infos.push(SubDeviceInfo {
                    address: sd.configured_address(),
                    name: sd.name().to_string(),
                    identity: (id.vendor_id, id.product_id, id.revision, id.serial),
                    state: "PRE-OP".into(),
                });
                let device_type: u32 = sd.sdo_read(0x1000, 0).await.map_err(bus_err("device type (0x1000)"))?;
                if device_type & 0xFFFF != 402 {
                    return Err(EthercatError::Config(format!(
                        "drive {drive} ({}) is not a CiA 402 drive (device type {device_type:#010x})",
                        sd.name()
                    )));
                }
                if let Ok(modes) = sd.sdo_read::<u32>(0x6502, 0).await {
                    let bit = 1u32 << (opts.mode.code() - 1);
                    if modes & bit == 0 {
                        return Err(EthercatError::Config(format!(
                            "drive {drive} does not support {:?} (supported drive modes {modes:#010x})",
                            opts.mode
                        )));
                    }
                }
                if let Ok(inc) = sd.sdo_read::<u32>(0x608F, 1).await {
                    if inc != opts.increments {
                        return Err(EthercatError::Config(format!(
                            "drive {drive}: encoder {inc} increments per turn, the robot configuration says {}",
                            opts.increments
                        )));
                    }
                }
                let w = |what: &'static str| bus_err(what);
                sd.sdo_write(0x1C12, 0, 0u8).await.map_err(w("RxPDO assignment (0x1C12)"))?;
                sd.sdo_write(0x1C13, 0, 0u8).await.map_err(w("TxPDO assignment (0x1C13)"))?;
                sd.sdo_write_array(0x1600, RX_PDO).await.map_err(w("RxPDO mapping (0x1600)"))?;
                sd.sdo_write_array(0x1A00, TX_PDO).await.map_err(w("TxPDO mapping (0x1A00)"))?;
                sd.sdo_write_array(0x1C12, [0x1600u16]).await.map_err(w("RxPDO assignment (0x1C12)"))?;
                sd.sdo_write_array(0x1C13, [0x1A00u16]).await.map_err(w("TxPDO assignment (0x1C13)"))?;
                sd.sdo_write(0x6060, 0, opts.mode.code() as u8).await.map_err(w("mode of operation (0x6060)"))?;
                // Synchronised to SYNC0 at the control period where the drive has the objects.
                for index in [0x1C32u16, 0x1C33] {
                    let _ = sd.sdo_write(index, 1, 2u16).await;
                    let _ = sd.sdo_write(index, 2, opts.period_ns as u32).await;
                }
                sd.set_dc_sync(DcSync::Sync0);
            }
            let group = group.into_pre_op_pdi(md).await.map_err(bus_err("PRE-OP with process data"))?;
            for (k, sd) in group.iter(md).enumerate() {
                let io = sd.io_raw();
                if io.outputs().len() != OUT_LEN || io.inputs().len() != IN_LEN {
                    return Err(EthercatError::Config(format!(
                        "drive {}: process data {} out / {} in bytes, the mapping asks {OUT_LEN} / {IN_LEN}",
                        k + 1,
                        io.outputs().len(),
                        io.inputs().len()
                    )));
                }
            }
            let group = group
                .configure_dc_sync(
                    md,
                    DcConfiguration {
                        start_delay: Duration::from_millis(50),
                        sync0_period: period,
                        sync0_shift: Duration::from_nanos((opts.period_ns as f64 * SYNC0_SHIFT_FRACTION) as u64),
                    },
                )
                .await
                .map_err(bus_err("distributed clocks"))?;
            let group = group.into_safe_op(md).await.map_err(bus_err("SAFE-OP"))?;
            let group = group.request_into_op(md).await.map_err(bus_err("OP"))?;
            let t0 = Instant::now();
            loop {
                // Valid outputs (power off) every cycle until all are in OP.
                for sd in group.iter(md) {
                    let mut o = sd.outputs_raw_mut();
                    o[..2].copy_from_slice(&0x0006u16.to_le_bytes());
                    o[2] = opts.mode.code() as u8;
                }
                if let Ok(r) = group.tx_rx_dc(md).await {
                    if r.all_op() {
                        break;
                    }
                }
                if t0.elapsed() > OP_TIMEOUT {
                    return Err(EthercatError::Bus(format!("the drives did not reach OP within {OP_TIMEOUT:?}")));
                }
                async_io::Timer::after(period).await;
            }
            for i in &mut infos {
                i.state = "OP".into();
            }
            let monitor = Arc::new(BusMonitor {
                link: link.counters.clone(),
                subdevices: AtomicU64::new(infos.len() as u64),
                ..BusMonitor::default()
            });
            Ok(Self {
                md,
                group,
                monitor,
                _link: link,
                opts: opts.clone(),
                axes: vec![AxisData::default(); opts.axes],
                lost_in_row: 0,
                phase_avg: 0.0,
                fault: None,
                stats: CycleStats::default(),
                infos,
            })
        })
    }

    /// The SubDevices found.
    pub fn subdevices(&self) -> &[SubDeviceInfo] {
        &self.infos
    }

    /// Cycle timing so far.
    pub fn stats(&self) -> &CycleStats {
        &self.stats
    }

    /// Frames the link dropped (late replies, foreign frames).
    pub fn frames_dropped(&self) -> u64 {
        self._link.counters.dropped.load(Ordering::Relaxed)
    }

    /// The bus's counters, for a reader on another thread (read without a lock).
    pub fn monitor(&self) -> Arc<BusMonitor> {
        self.monitor.clone()
    }

    /// One process-data cycle of `dt` seconds: outputs from the axes' commands, the frame,
    /// inputs into the axes; a failure latches a [`BusFault`].
    pub fn cycle(&mut self, dt: f64) {
        let k = f64::from(self.opts.increments) / TAU;
        let mode = self.opts.mode;
        for (a, sd) in self.axes.iter_mut().zip(self.group.iter(self.md)) {
            let cw = a.controlword();
            // CSP target: integrates the velocity while enabled, follows the actual otherwise.
            if a.enabled() && a.power && a.tracking {
                a.target += a.velocity * dt * k;
            } else {
                a.target = a.position as f64;
                a.tracking = a.enabled() && a.power;
            }
            let mut o = sd.outputs_raw_mut();
            o[0..2].copy_from_slice(&cw.to_le_bytes());
            o[2] = mode.code() as u8;
            o[3..7].copy_from_slice(&(a.target.round() as i64 as i32).to_le_bytes());
            let v = if a.enabled() && a.power { (a.velocity * k).round() as i32 } else { 0 };
            o[7..11].copy_from_slice(&v.to_le_bytes());
        }
        let t = Instant::now();
        // The cycle waits for its frame at most CYCLE_WAIT of the period: a lost frame
        // costs the control loop that, not a PDU timeout of several periods (which held the
        // robot's set-points still for 5 ms: 0.13 mm on the thesis circle).
        let wait = Duration::from_nanos((self.opts.period_ns as f64 * CYCLE_WAIT) as u64).min(PDU_TIMEOUT);
        let r =
            async_io::block_on(futures_lite::future::or(async { Some(self.group.tx_rx_dc(self.md).await) }, async {
                async_io::Timer::after(wait).await;
                None
            }));
        let r = r.unwrap_or(Err(ethercrab::error::Error::Timeout(ethercrab::error::TimeoutError::Pdu)));
        let rt = t.elapsed().as_secs_f64() * 1e6;
        self.stats.cycles += 1;
        self.stats.last_round_trip_us = rt;
        if self.stats.round_trips_us.len() >= 4096 {
            self.stats.round_trips_us.drain(..2048);
        }
        self.stats.round_trips_us.push(rt);
        let m = &self.monitor;
        m.cycles.store(self.stats.cycles, Ordering::Relaxed);
        match r {
            Ok(resp) => {
                self.lost_in_row = 0;
                let ns = (rt * 1e3) as u64;
                let offset = u64::try_from(resp.extra.cycle_start_offset.as_nanos()).unwrap_or(0);
                let (phase, trim) = sync0_lock(offset, self.opts.period_ns);
                self.phase_avg += (phase as f64 - self.phase_avg) * PHASE_GAIN;
                m.sync0_phase_ns.store(self.phase_avg as i64, Ordering::Relaxed);
                m.trim_ns.store(trim, Ordering::Relaxed);
                m.last_round_trip_ns.store(ns, Ordering::Relaxed);
                m.max_round_trip_ns.fetch_max(ns, Ordering::Relaxed);
                let want = 3 * self.axes.len() as u16;
                let all_op = resp.subdevice_states.len() == self.axes.len()
                    && resp.subdevice_states.iter().all(|s| *s == SubDeviceState::Op);
                if (resp.working_counter != want || !all_op) && self.fault.is_none() {
                    self.fault = Some(self.diagnose(resp.working_counter, want));
                }
                for (a, sd) in self.axes.iter_mut().zip(self.group.iter(self.md)) {
                    let io = sd.io_raw();
                    let i = io.inputs();
                    if i.len() < IN_LEN {
                        continue;
                    }
                    let raw = i32::from_le_bytes([i[3], i[4], i[5], i[6]]);
                    a.statusword = u16::from_le_bytes([i[0], i[1]]);
                    a.error_code = u16::from_le_bytes([i[11], i[12]]);
                    a.digital_inputs = u32::from_le_bytes([i[13], i[14], i[15], i[16]]);
                    a.position = match a.last_raw {
                        Some(p) => a.position + i64::from(raw.wrapping_sub(p)),
                        None => i64::from(raw),
                    };
                    a.last_raw = Some(raw);
                    a.valid = true;
                }
            }
            Err(_) => {
                self.stats.lost += 1;
                self.lost_in_row += 1;
                m.lost.store(self.stats.lost, Ordering::Relaxed);
                m.longest_loss.fetch_max(u64::from(self.lost_in_row), Ordering::Relaxed);
                if self.lost_in_row >= MAX_LOST_FRAMES && self.fault.is_none() {
                    self.fault = Some(BusFault::FramesLost { count: self.lost_in_row });
                }
            }
        }
    }

    /// Names the SubDevice behind a working-counter mismatch or a state other than OP (a
    /// status read lost on the way is asked again: a lost frame must not name a drive).
    fn diagnose(&self, got: u16, want: u16) -> BusFault {
        for (k, sd) in self.group.iter(self.md).enumerate() {
            match status_of(&sd) {
                Ok((SubDeviceState::Op, _)) => {}
                Ok((_, code)) => return BusFault::LeftOp { drive: k + 1, code: u16::from(code) },
                Err(ethercrab::error::Error::SubDevice(code)) => {
                    return BusFault::LeftOp { drive: k + 1, code: u16::from(code) };
                }
                Err(_) => return BusFault::Missing { drive: k + 1 },
            }
        }
        BusFault::WorkingCounter { got, want }
    }

    /// Brings every SubDevice back to OP (error acknowledged) and clears the bus fault;
    /// `Err` names what still fails. Runs cycles (power off) while it waits.
    pub fn recover(&mut self) -> Result<(), BusFault> {
        if self.fault.is_none() {
            return Ok(());
        }
        for a in &mut self.axes {
            a.power = false;
        }
        for (k, sd) in self.group.iter(self.md).enumerate() {
            match status_of(&sd) {
                Ok((SubDeviceState::Op, _)) => {}
                Ok(_) | Err(ethercrab::error::Error::SubDevice(_)) => {
                    // Acknowledge the error and ask for OP again (AL control: OP | ack).
                    let _ = async_io::block_on(sd.register_write(RegisterAddress::AlControl, 0x18u8));
                }
                Err(_) => return Err(BusFault::Missing { drive: k + 1 }),
            }
        }
        self.fault = None;
        self.lost_in_row = 0;
        let dt = self.opts.period_ns as f64 * 1e-9;
        for _ in 0..RECOVERY_CYCLES {
            self.cycle(dt);
            if self.fault.is_some() {
                // Not yet in OP: keep asking while the SubDevices come up.
                self.fault = None;
                std::thread::sleep(Duration::from_nanos(self.opts.period_ns));
                continue;
            }
            return Ok(());
        }
        let f = self.diagnose(0, 3 * self.axes.len() as u16);
        self.fault = Some(f);
        Err(f)
    }

    /// Sends fault resets to the faulted drives for up to [`RECOVERY_CYCLES`] cycles;
    /// `true` when none is faulted any more.
    pub fn reset_drives(&mut self) -> bool {
        let dt = self.opts.period_ns as f64 * 1e-9;
        for _ in 0..RECOVERY_CYCLES {
            if !self.axes.iter().any(AxisData::faulted) {
                return true;
            }
            for a in &mut self.axes {
                a.reset = a.faulted();
            }
            self.cycle(dt);
            if self.fault.is_some() {
                return false;
            }
            std::thread::sleep(Duration::from_nanos(self.opts.period_ns / 2));
        }
        !self.axes.iter().any(AxisData::faulted)
    }

    /// The period the bus runs at (ns).
    pub fn period_ns(&self) -> u64 {
        self.opts.period_ns
    }
}

/// Status reads of one SubDevice before it is taken as gone from the bus: one lost frame
/// (on a loaded machine, one in a hundred) must not name the wrong drive missing.
pub const STATUS_ATTEMPTS: u32 = 3;

/// A SubDevice's AL state and status code, asked up to [`STATUS_ATTEMPTS`] times while the
/// read itself fails (an AL error of the SubDevice is an answer, not a failure).
fn status_of<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
) -> Result<(SubDeviceState, ethercrab::AlStatusCode), ethercrab::error::Error> {
    let mut last = Err(ethercrab::error::Error::Internal);
    for _ in 0..STATUS_ATTEMPTS {
        last = async_io::block_on(sd.status());
        if matches!(last, Ok(_) | Err(ethercrab::error::Error::SubDevice(_))) {
            break;
        }
    }
    last
}

/// Discovers the SubDevices on `interface` without configuring them for a robot
/// (`zenarm drives scan`): name, identity, state.
pub fn scan(interface: &str) -> Result<Vec<SubDeviceInfo>, EthercatError> {
    let storage: &'static PduStorage<MAX_FRAMES, MAX_PDU_DATA> = Box::leak(Box::new(PduStorage::new()));
    let (tx, rx, pdu_loop) = storage.try_split().map_err(|_| EthercatError::Bus("PDU storage".into()))?;
    let _link = Link::start(interface, tx, rx, None)?;
    let timeouts = Timeouts { pdu: Duration::from_millis(20), ..Timeouts::default() };
    let cfg = MainDeviceConfig { dc_static_sync_iterations: 100, retry_behaviour: RetryBehaviour::Count(3) };
    let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, cfg)));
    async_io::block_on(async {
        let group = md
            .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
            .await
            .map_err(bus_err("discovery"))?;
        let mut v = Vec::new();
        for sd in group.iter(md) {
            let id = sd.identity();
            let state = match sd.status().await {
                Ok((s, _)) => format!("{s}"),
                Err(e) => format!("unknown ({e})"),
            };
            v.push(SubDeviceInfo {
                address: sd.configured_address(),
                name: sd.name().to_string(),
                identity: (id.vendor_id, id.product_id, id.revision, id.serial),
                state,
            });
        }
        Ok(v)
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use zenarm_controller::config::DriveConfig;
    use zenarm_ecat_emu::cia402::{Cia402, State};

    /// The MainDevice's side of the state machine against the emulated drive's: one cycle
    /// of controlword out, statusword back.
    fn cycle(a: &mut AxisData, d: &mut Cia402) {
        d.controlword = a.controlword();
        d.step(1e-3, true);
        a.statusword = d.statusword();
    }

    #[test]
    fn the_controlword_sequence_enables_disables_and_resets_a_cia402_drive() {
        let mut d = Cia402::new(&DriveConfig::default(), 0.0, 0);
        let mut a = AxisData::default();
        d.step(1e-3, true);
        a.statusword = d.statusword();
        a.power = true;
        for _ in 0..200 {
            cycle(&mut a, &mut d);
        }
        assert_eq!(d.state(), State::OperationEnabled);
        assert!(a.enabled(), "statusword {:#06x}", a.statusword);
        a.power = false;
        cycle(&mut a, &mut d);
        assert_eq!(d.state(), State::ReadyToSwitchOn, "power off: shutdown, not a fault");
        assert!(!a.enabled());
        // A fault holds; the reset edge clears it once the cause is gone, then power again.
        d.inject = Some(0x2310);
        a.power = true;
        cycle(&mut a, &mut d);
        assert!(a.faulted());
        d.inject = None;
        for _ in 0..3 {
            cycle(&mut a, &mut d);
        }
        assert!(a.faulted(), "no reset asked: the fault stays");
        a.reset = true;
        for _ in 0..4 {
            cycle(&mut a, &mut d);
        }
        assert!(!a.faulted(), "statusword {:#06x}", a.statusword);
        for _ in 0..200 {
            cycle(&mut a, &mut d);
        }
        assert!(a.enabled());
    }

    #[test]
    fn the_sync0_lock_wraps_its_error_and_corrects_a_share_of_it() {
        let p: u64 = 1_000_000;
        // On the shift: nothing to do.
        assert_eq!(sync0_lock(500_000, p), (0, 0));
        // 40 µs late: the next cycle 1/16 of it earlier.
        assert_eq!(sync0_lock(540_000, p), (40_000, -2_500));
        // 40 µs early: later.
        assert_eq!(sync0_lock(460_000, p), (-40_000, 2_500));
        // Just after the pulse is half a period early, not half late; the trim is capped.
        assert_eq!(sync0_lock(10_000, p), (-490_000, 10_000));
        assert_eq!(sync0_lock(990_000, p), (490_000, -10_000));
        // A drift of 100 ppm (0.1 µs a cycle) is followed: the error stays where the trim
        // equals the drift, 16 × 0.1 µs = 1.6 µs.
        let (mut offset, mut e) = (500_000i64, 0);
        for _ in 0..2000 {
            let (err, trim) = sync0_lock(offset.rem_euclid(p as i64) as u64, p);
            e = err;
            offset += 100 + trim;
        }
        assert!((1_500..=1_700).contains(&e), "steady error {e} ns");
    }

    #[test]
    fn bus_faults_name_their_drive_and_code() {
        assert_eq!(BusFault::LeftOp { drive: 2, code: 0x1B }.drive(), Some(2));
        assert_eq!(BusFault::LeftOp { drive: 2, code: 0x1B }.code(), 0x1B);
        assert_eq!(BusFault::FramesLost { count: 3 }.drive(), None);
        assert_eq!(BusFault::FramesLost { count: 70_000 }.code(), u16::MAX);
        assert_eq!(BusFault::Missing { drive: 6 }.drive(), Some(6));
    }
}
