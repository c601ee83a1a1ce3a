//! Bring-up to OP and the MainDevice's state; the bus's terms are in [`crate::bus`]. The cycle, the
//! naming of a faulted SubDevice and the recovery are in [`crate::cycle`]; every frame goes
//! through [`crate::link::Link`] on the calling thread.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use ethercrab::subdevice_group::{DcConfiguration, HasDc, Op};
use ethercrab::{
    Command, DcSync, DefaultLock, MainDevice, MainDeviceConfig, PduStorage, RegisterAddress, RetryBehaviour,
    SubDeviceGroup, SubDeviceState, Timeouts,
};

use crate::bus::*;
use crate::error::EthercatError;
use crate::link::socket::RawSocket;
use crate::link::{Link, Wire};

const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

pub(crate) type Group = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, DefaultLock, Op, HasDc>;

/// The EtherCAT MainDevice with its drives in OP.
pub struct Master {
    pub(crate) md: &'static MainDevice<'static>,
    pub(crate) group: Group,
    pub(crate) link: Link,
    pub(crate) opts: Options,
    pub(crate) axes: Vec<AxisData>,
    /// Each SubDevice's AL state in the last answered cycle frame.
    pub(crate) states: Vec<SubDeviceState>,
    /// Their configured station addresses, in bus order.
    pub(crate) addresses: Vec<u16>,
    pub(crate) lost_in_row: u32,
    /// The SYNC0 phase error averaged over the last cycles (ns; the lock's gain as weight).
    pub(crate) phase_avg: f64,
    /// The latched bus fault, until a reset clears it ([`Master::request_reset`]).
    pub fault: Option<BusFault>,
    /// A SubDevice seen outside OP whose AL status code is being read.
    pub(crate) naming: Option<Naming>,
    /// Where a reset stands.
    pub(crate) recovery: Recovery,
    pub(crate) stats: CycleStats,
    pub(crate) monitor: Arc<BusMonitor>,
    infos: Vec<SubDeviceInfo>,
}

fn bus_err(what: &str) -> impl Fn(ethercrab::error::Error) -> EthercatError + '_ {
    move |e| EthercatError::Bus(format!("{what}: {e}"))
}

/// Discovery failed: a timeout means nothing answered (no SubDevice, no cable, the wrong
/// interface) — said so, with ethercrab's words.
fn discovery_err(interface: &str, e: ethercrab::error::Error) -> EthercatError {
    match e {
        ethercrab::error::Error::Timeout(_) => EthercatError::Bus(format!(
            "no SubDevice answered on {interface} (discovery: {e}): check the cable, the drives' power and the interface"
        )),
        e => EthercatError::Bus(format!("discovery on {interface}: {e}")),
    }
}

/// A PDU loop of its own for one bring-up attempt (a few KiB, kept for the process's
/// lifetime: ethercrab's MainDevice borrows it for `'static`), on `wire`.
fn main_device(
    wire: Box<dyn Wire>,
    timeouts: Timeouts,
    cfg: MainDeviceConfig,
) -> Result<(Link, &'static MainDevice<'static>), EthercatError> {
    let storage: &'static PduStorage<MAX_FRAMES, MAX_PDU_DATA> = Box::leak(Box::new(PduStorage::new()));
    let (tx, rx, pdu_loop) = storage.try_split().map_err(|_| EthercatError::Bus("PDU storage".into()))?;
    let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, cfg)));
    Ok((Link::new(wire, tx, rx), md))
}

fn open_socket(interface: &str) -> Result<Box<dyn Wire>, EthercatError> {
    let s = RawSocket::open(interface).map_err(|e| EthercatError::Interface {
        interface: interface.into(),
        reason: if e.kind() == std::io::ErrorKind::PermissionDenied {
            format!("{e} (raw sockets need root or CAP_NET_RAW)")
        } else {
            e.to_string()
        },
    })?;
    Ok(Box::new(s))
}

impl Master {
    /// Brings the bus on `opts.interface` up: discovery, PDO mapping, DC, OP — within
    /// [`BRINGUP_TIMEOUT`], or the cause.
    pub fn open(opts: Options) -> Result<Self, EthercatError> {
        let interface = opts.interface.clone();
        Self::open_with(opts, || open_socket(&interface))
    }

    /// [`Master::open`] on wires that `wire` opens, one per attempt (an emulated line in
    /// tests).
    pub fn open_with(
        opts: Options,
        mut wire: impl FnMut() -> Result<Box<dyn Wire>, EthercatError>,
    ) -> Result<Self, EthercatError> {
        let t0 = Instant::now();
        let mut last = None;
        for _ in 0..INIT_ATTEMPTS {
            let left = BRINGUP_TIMEOUT.saturating_sub(t0.elapsed());
            if left.is_zero() {
                break;
            }
            match Self::open_once(&opts, wire()?, left.min(ATTEMPT_TIMEOUT)) {
                Ok(m) => return Ok(m),
                Err(e @ (EthercatError::Interface { .. } | EthercatError::Config(_))) => return Err(e),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| EthercatError::Bus(format!("no answer within {BRINGUP_TIMEOUT:?}"))))
    }

    fn open_once(opts: &Options, wire: Box<dyn Wire>, budget: Duration) -> Result<Self, EthercatError> {
        let timeouts = Timeouts {
            pdu: PDU_TIMEOUT,
            state_transition: OP_TIMEOUT,
            eeprom: Duration::from_millis(50),
            mailbox_response: Duration::from_millis(500),
            ..Timeouts::default()
        };
        let cfg = MainDeviceConfig { dc_static_sync_iterations: 1000, retry_behaviour: RetryBehaviour::None };
        let (mut link, md) = main_device(wire, timeouts, cfg)?;
        let deadline = Instant::now() + budget;
        let up = link
            .run(bring_up(md, opts), deadline)
            .ok_or_else(|| EthercatError::Bus(format!("bring-up did not finish within {budget:?}")))?;
        let (group, mut infos) = up?;
        for i in &mut infos {
            i.state = "OP".into();
        }
        let monitor = Arc::new(BusMonitor {
            link: link.counters.clone(),
            subdevices: AtomicU64::new(infos.len() as u64),
            ..BusMonitor::default()
        });
        let n = group.len();
        let addresses = group.iter(md).map(|sd| sd.configured_address()).collect();
        Ok(Self {
            md,
            group,
            monitor,
            link,
            opts: opts.clone(),
            axes: vec![AxisData::default(); opts.axes],
            states: vec![SubDeviceState::Op; n],
            addresses,
            lost_in_row: 0,
            phase_avg: 0.0,
            fault: None,
            naming: None,
            recovery: Recovery::Idle,
            // Allocated once here: the cycle never grows it.
            stats: CycleStats { round_trips_us: Vec::with_capacity(ROUND_TRIPS_KEPT), ..CycleStats::default() },
            infos,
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
        self.link.counters.dropped.load(Ordering::Relaxed)
    }

    /// The bus's counters, for a reader on another thread (read without a lock).
    pub fn monitor(&self) -> Arc<BusMonitor> {
        self.monitor.clone()
    }

    /// The period the bus runs at (ns).
    pub fn period_ns(&self) -> u64 {
        self.opts.period_ns
    }
}

/// Discovery to OP on `md`: the group and what was found.
async fn bring_up(
    md: &'static MainDevice<'static>,
    opts: &Options,
) -> Result<(Group, Vec<SubDeviceInfo>), EthercatError> {
    let period = Duration::from_nanos(opts.period_ns);
    let mut group = md
        .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
        .await
        .map_err(|e| discovery_err(&opts.interface, e))?;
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
    let addresses: Vec<u16> = infos.iter().map(|i| i.address).collect();
    let group = match group.into_safe_op(md).await {
        Ok(g) => g,
        Err(e) => return Err(refusal(md, &addresses, "SAFE-OP", e).await),
    };
    let group = match group.request_into_op(md).await {
        Ok(g) => g,
        Err(e) => return Err(refusal(md, &addresses, "OP", e).await),
    };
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
            let states: Vec<String> = match group.tx_rx_dc(md).await {
                Ok(r) => r.subdevice_states.iter().map(|s| format!("{s}")).collect(),
                Err(e) => vec![format!("unknown ({e})")],
            };
            return Err(EthercatError::Bus(format!(
                "the drives did not reach OP within {OP_TIMEOUT:?} (states: {})",
                states.join(", ")
            )));
        }
        async_io::Timer::after(period).await;
    }
    Ok((group, infos))
}

/// Why the SubDevices did not reach `state`: the first that reports an AL error, with its
/// AL status code (a refusal — not tried again, as a configuration error is not), or the
/// MainDevice's error `e` when none does.
async fn refusal(md: &MainDevice<'_>, addresses: &[u16], state: &str, e: ethercrab::error::Error) -> EthercatError {
    use ethercrab::EtherCrabWireRead;
    for (k, a) in addresses.iter().enumerate() {
        let Ok(status) = Command::fprd(*a, RegisterAddress::AlStatus.into()).receive::<u16>(md).await else {
            continue;
        };
        if status & 0x10 == 0 {
            continue;
        }
        let code = Command::fprd(*a, RegisterAddress::AlStatusCode.into()).receive::<u16>(md).await.unwrap_or(0);
        // ethercrab's words for the code begin with the code itself ("0x001d: Invalid …").
        let words = ethercrab::AlStatusCode::unpack_from_slice(&code.to_le_bytes())
            .map(|c| c.to_string())
            .unwrap_or_else(|_| format!("{code:#06x}"));
        return EthercatError::Config(format!(
            "drive {} refused {state}: AL status code {words}; it stays in state {:#04x}",
            k + 1,
            status & 0x0F
        ));
    }
    EthercatError::Bus(format!("{state}: {e}"))
}

/// Discovers the SubDevices on `interface` without configuring them for a robot
/// (`zenarm drives`): name, identity, state — within [`BRINGUP_TIMEOUT`], or the cause.
pub fn scan(interface: &str) -> Result<Vec<SubDeviceInfo>, EthercatError> {
    scan_on(open_socket(interface)?, interface)
}

/// [`scan`] on a wire of the caller's (`name`: what to call it in errors).
pub fn scan_on(wire: Box<dyn Wire>, name: &str) -> Result<Vec<SubDeviceInfo>, EthercatError> {
    let timeouts = Timeouts { pdu: Duration::from_millis(20), ..Timeouts::default() };
    let cfg = MainDeviceConfig { dc_static_sync_iterations: 100, retry_behaviour: RetryBehaviour::Count(3) };
    let (mut link, md) = main_device(wire, timeouts, cfg)?;
    let found = async {
        let group = md
            .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
            .await
            .map_err(|e| discovery_err(name, e))?;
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
    };
    link.run(found, Instant::now() + BRINGUP_TIMEOUT)
        .unwrap_or_else(|| Err(EthercatError::Bus(format!("discovery did not finish within {BRINGUP_TIMEOUT:?}"))))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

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
