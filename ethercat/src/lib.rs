//! EtherCAT CiA 402 servo drives behind zenarm's [`Drive`] trait.
//!
//! The MainDevice is [`ethercrab`]'s; this crate brings the drives up (discovery, PDO
//! mapping over CoE SDOs, distributed clocks with SYNC0 at the control period, INIT →
//! PRE-OP → SAFE-OP → OP), runs one process-data cycle per control cycle, drives each
//! axis's CiA 402 state machine from the controller's power and velocity commands, and
//! turns every bus or drive failure into a drive fault the safety supervisor stops on
//! (`docs/ethercat.md`, the fault table).
//!
//! # Process data (per drive, after the PDO mapping written in PRE-OP)
//! | RxPDO 0x1600 (outputs) | TxPDO 0x1A00 (inputs) |
//! |---|---|
//! | 0x6040 controlword u16 | 0x6041 statusword u16 |
//! | 0x6060 modes of operation i8 | 0x6061 modes display i8 |
//! | 0x607A target position i32 | 0x6064 position actual i32 |
//! | 0x60FF target velocity i32 | 0x606C velocity actual i32 |
//! | | 0x603F error code u16 |
//! | | 0x60FD digital inputs u32 |
//!
//! # Math
//! The controller commands a motor velocity φ̇ (rad/s). In CSP the target position in
//! increments integrates it: p⁎ₖ₊₁ = p⁎ₖ + φ̇·T·N/2π (T the cycle, N increments per motor
//! turn), starting from the actual position when the drive enables; in CSV the target
//! velocity is φ̇·N/2π increments/s. The 32-bit position actual value is unwrapped into a
//! 64-bit count: nₖ = nₖ₋₁ + (pₖ − pₖ₋₁ mod 2³²) read as a signed difference.

//! # Layout
//! Everything but `bus` needs the `master` feature (on by default): ethercrab and raw
//! sockets, Linux only. Without it the crate holds the bus's terms alone.
//!
//! | module | what |
//! |---|---|
//! | `link` | the frames on the wire, on the calling thread (no slot of ethercrab's PDU loop can leak) |
//! | `bus` | the bus's terms without I/O: bounds, timings, options, faults, counters, the phase lock, each drive's data |
//! | `master` | bring-up to OP and the MainDevice's state |
//! | `cycle` | one process-data cycle, naming a faulted SubDevice, the reset — one bounded step per cycle |
//! | `axis` | one drive behind the `Drive` trait; brake feedback |

#[cfg(feature = "master")]
mod axis;
mod bus;
#[cfg(feature = "master")]
mod cycle;
mod error;
#[cfg(feature = "master")]
pub mod link;
#[cfg(feature = "master")]
mod master;

#[cfg(feature = "master")]
pub use axis::EcAxis;
pub use bus::{
    ATTEMPT_TIMEOUT, BRINGUP_TIMEOUT, BrakeFeedback, BusFault, BusMonitor, BusReport, CycleStats, DI_BRAKE_ENGAGED,
    DI_BRAKE_RELEASED, LinkCounters, MAX_LOST_FRAMES, MAX_TRIM_FRACTION, Mode, Options, Progress, RECOVERY_CYCLES,
    Recovery, STATUS_ATTEMPTS, SubDeviceInfo,
};
pub use error::EthercatError;
#[cfg(feature = "master")]
pub use link::Wire;
#[cfg(feature = "master")]
pub use master::{Master, scan, scan_on};

/// The `--drives` argument: `sim` (the default) or
/// `ethercat:<interface>[,csp|,csv][,brake=<feedback>[:<feedback>…]]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DriveSpec {
    /// Simulated drives.
    Sim,
    /// EtherCAT drives on this interface, in this mode.
    Ethercat {
        /// The network interface (e.g. `enp3s0`; `ip link` lists them).
        interface: String,
        /// CSP (default) or CSV.
        mode: Mode,
        /// Each drive's brake feedback, J1 first (one for all when one is given; empty:
        /// [`BrakeFeedback::Drive`] for all).
        brakes: Vec<BrakeFeedback>,
    },
}

impl std::str::FromStr for DriveSpec {
    type Err = String;

    /// Parses `sim` or `ethercat:<interface>[,csp|,csv][,brake=<feedback>[:…]]`, the
    /// feedback `drive`, `bits` or `input<n>` ([`BrakeFeedback`]) for all drives or one
    /// per drive, colon-separated.
    ///
    /// # Example
    /// ```
    /// use zenarm_ethercat::{BrakeFeedback, DriveSpec, Mode};
    /// assert_eq!("sim".parse::<DriveSpec>(), Ok(DriveSpec::Sim));
    /// assert_eq!(
    ///     "ethercat:veth0,csv".parse::<DriveSpec>(),
    ///     Ok(DriveSpec::Ethercat { interface: "veth0".into(), mode: Mode::Csv, brakes: vec![] })
    /// );
    /// assert_eq!(
    ///     "ethercat:veth0,brake=bits".parse::<DriveSpec>(),
    ///     Ok(DriveSpec::Ethercat { interface: "veth0".into(), mode: Mode::Csp, brakes: vec![BrakeFeedback::StatusBits] })
    /// );
    /// assert!("ethercat:".parse::<DriveSpec>().is_err());
    /// assert!("ethercat:veth0,brake=drive:bits".parse::<DriveSpec>().is_err()); // one, or one per axis
    /// assert!("canopen:can0".parse::<DriveSpec>().is_err());
    /// ```
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "sim" {
            return Ok(Self::Sim);
        }
        let Some(rest) = s.strip_prefix("ethercat:") else {
            return Err(format!("drives `{s}`: expected `sim` or `ethercat:<interface>[,csv][,brake=…]`"));
        };
        let mut parts = rest.split(',');
        let interface = parts.next().unwrap_or_default();
        let valid = !interface.is_empty()
            && interface.len() < 16
            && interface.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '@'));
        if !valid {
            return Err(format!("drives `{s}`: `{interface}` is not a network interface name"));
        }
        let (mut mode, mut brakes) = (Mode::Csp, Vec::new());
        for p in parts {
            match p {
                "csp" => mode = Mode::Csp,
                "csv" => mode = Mode::Csv,
                _ => match p.strip_prefix("brake=") {
                    Some(list) => {
                        brakes = list
                            .split(':')
                            .map(str::parse::<BrakeFeedback>)
                            .collect::<Result<Vec<_>, _>>()
                            .map_err(|e| format!("drives `{s}`: {e}"))?;
                        if !(brakes.len() == 1 || brakes.len() == 6) {
                            return Err(format!(
                                "drives `{s}`: give one brake feedback for all drives or one per drive (6), not {}",
                                brakes.len()
                            ));
                        }
                    }
                    None => return Err(format!("drives `{s}`: `{p}` is not csp, csv or brake=<feedback>")),
                },
            }
        }
        Ok(Self::Ethercat { interface: interface.into(), mode, brakes })
    }
}
