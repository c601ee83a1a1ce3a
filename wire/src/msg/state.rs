//! `state`: what the controller publishes at its state rate — typed, so every reader (the
//! pendant, the recorder, the demos, the bridge) reads fields, not string keys.

use serde::{Deserialize, Serialize};

use super::{ModeMsg, message, v_default};
use crate::codec::DecodeError;
use crate::limits::MAX_NAME_BYTES;

/// Axes of the arms the controller drives.
pub const AXES: usize = 6;

/// The group's state (PLCopen motion group, thesis 7.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum GroupStateMsg {
    /// Drives off.
    Disabled,
    /// Powered, at rest.
    Standby,
    /// Homing.
    Homing,
    /// Moving.
    Moving,
    /// A path (`move_linear` or a program) held by a feed hold (`pause`): the servos hold
    /// still on the path; `resume` continues it, `abort` or `stop` ends it.
    Paused,
    /// A stop ramp is running.
    Stopping,
    /// A category 0/1 stop ended with the drives off; reset needed.
    ErrorStop,
}

/// An axis's state (PLCopen single axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum AxisStateMsg {
    /// Power stage off.
    Disabled,
    /// Powered, at rest.
    Standstill,
    /// Homing.
    Homing,
    /// A point-to-point move.
    DiscreteMotion,
    /// A set-point stream.
    ContinuousMotion,
    /// Stopping.
    Stopping,
    /// Faulted.
    ErrorStop,
}

/// A holding brake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum BrakeMsg {
    /// Holding.
    Engaged,
    /// Opening.
    Releasing,
    /// Open.
    Released,
    /// Closing.
    Engaging,
}

/// The enabling device (three-position switch).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum EnablingMsg {
    /// Not pressed.
    Released,
    /// Middle position.
    Enabled,
    /// Squeezed through.
    Panic,
}

/// The safety inputs as the controller last saw them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SafetyInputsMsg {
    /// An emergency stop is pressed.
    pub estop_pressed: bool,
    /// The enabling device.
    pub enabling: EnablingMsg,
    /// Light curtain clear.
    pub light_curtain_clear: bool,
    /// Cage door closed.
    pub door_closed: bool,
}

/// A stop cause: its name, the joint or drive it concerns, its category and its words.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StopMsg {
    /// The cause's name: `emergency-stop`, `enabling-released`, `enabling-panic`,
    /// `light-curtain`, `door-open`, `safety-io-silent`, `setpoint-watchdog`,
    /// `ik-pipeline-watchdog`, `soft-limit`, `workspace`, `tcp-speed`, `following-error`,
    /// `drive-fault`, `lease-expired`, `unreachable`, `rejected-solution`, `user-stop`.
    pub cause: String,
    /// The joint (from 1) of `soft-limit`, `following-error`, `drive-fault`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<usize>,
    /// The fault of `drive-fault` (`drive`, `encoder`, `brake`; on a fieldbus
    /// `frames-lost`, `missing`, `left-op`, `working-counter`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
    /// The fault's code, where the drive or bus gives one: a CiA 402 error code (0x603F),
    /// an EtherCAT AL status code, the number of frames lost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<u16>,
    /// The failed check of `rejected-solution` (`pose`, `joint-limit`, `joint-step`, `shape`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check: Option<String>,
    /// Stop category of IEC 60204-1: 0, 1 or 2.
    pub category: u8,
    /// The cause in plain words.
    pub words: String,
}

/// One stop of the controller's log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StopEntry {
    /// When it began (controller time, ns).
    pub time_ns: u64,
    /// Why.
    pub cause: StopMsg,
}

/// An input that forbids motion now, and what clears it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InterlockMsg {
    /// What it is ("cage door open").
    pub what: String,
    /// What clears it ("close the cage door (AUTO)").
    pub next: String,
}

/// The safety state for people, in the controller's own words.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SafetyMsg {
    /// `ok` (motion allowed), `info` (nothing wrong, e.g. drives off), `stopping`,
    /// `stopped` (a latched stop: reset needed) or `input` (an input forbids motion).
    pub level: String,
    /// What it is and what to do (the pendant's words of the command line's names).
    pub text: String,
    /// Each input that forbids motion now.
    pub interlocks: Vec<InterlockMsg>,
    /// The safety inputs have not been heard from within their timeout.
    pub io_silent: bool,
}

/// The controller's snapshot of one cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ControllerStateMsg {
    /// Time of the cycle (ns since the controller started).
    pub time_ns: u64,
    /// Group state.
    pub group: GroupStateMsg,
    /// Axis states.
    pub axes: [AxisStateMsg; AXES],
    /// Operating mode.
    pub mode: ModeMsg,
    /// The safety inputs as last reported.
    pub inputs: SafetyInputsMsg,
    /// All axes homed (positions known).
    pub homed: bool,
    /// Actual joint angles (rad; the homing reference until homed).
    pub joints: [f64; AXES],
    /// Commanded joint velocities (rad/s).
    pub velocities: [f64; AXES],
    /// The reference θ_ref (rad).
    pub reference: [f64; AXES],
    /// Following errors, commanded − actual (rad).
    pub following_error: [f64; AXES],
    /// Power stages on.
    pub powered: [bool; AXES],
    /// Holding brakes.
    pub brakes: [BrakeMsg; AXES],
    /// TCP position (m, base frame; with no tool the flange; zeros until homed).
    pub tcp_m: [f64; 3],
    /// TCP speed (m/s).
    pub tcp_speed_m_s: f64,
    /// The stop in progress.
    pub stopping: Option<StopMsg>,
    /// The cause that must be reset before motion resumes.
    pub latched: Option<StopMsg>,
}

/// `state` publication: the controller's snapshot, who holds control, its stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StateMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The control holder's name, if any (a name for people; never an identity).
    pub holder: Option<String>,
    /// The controller's snapshot.
    pub state: ControllerStateMsg,
    /// The safety state in words.
    pub safety: SafetyMsg,
    /// The stop causes so far, oldest first (at most 64).
    pub stops: Vec<StopEntry>,
    /// Counters of the remote-IK pipeline.
    #[serde(default)]
    pub pipeline: Option<PipelineStats>,
    /// What the controller node dropped or refused of what it was sent.
    #[serde(default)]
    pub inbox: Option<InboxStats>,
    /// The live kinematics replicas the controller asks, with the batches each answered
    /// (at most [`MAX_REPLICAS_LISTED`]).
    #[serde(default)]
    pub replicas: Vec<ReplicaStat>,
    /// The fieldbus's health, when the drives are on one (EtherCAT); absent on the
    /// simulated drives.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fieldbus: Option<FieldbusStats>,
}

/// Counters of the fieldbus since the controller started (`--drives ethercat:…`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FieldbusStats {
    /// The bus: `ethercat`.
    pub kind: FieldbusKind,
    /// SubDevices brought to OP at start.
    pub subdevices: u64,
    /// Process-data cycles run.
    pub cycles: u64,
    /// Cycles whose frame was not answered within 0.8 of the period (the drives kept
    /// their last target); ten in a row stop the robot (`frames-lost`).
    pub lost: u64,
    /// The longest run of lost cycles in a row.
    pub longest_loss: u64,
    /// Frames dropped by the link (late answers, foreign frames on the interface).
    pub frames_dropped: u64,
    /// Round trip of the last cycle's frame (µs).
    pub round_trip_us: f64,
    /// Longest round trip of an answered frame (µs).
    pub max_round_trip_us: f64,
    /// The control loop's phase error against the drives' SYNC0 (µs, within ± half a
    /// period): when the frames reached the DC reference SubDevice minus when they should
    /// have, half way between two SYNC0 pulses, averaged over the last ~16 cycles. The loop
    /// is locked to it.
    pub sync0_phase_us: f64,
    /// CPU time the control thread spent in the link's calls so far (µs): sending,
    /// receiving and waiting awake (its sleep while a frame is on the wire not counted).
    #[serde(default)]
    pub link_cpu_us: f64,
    /// The longest time one control cycle spent on the bus so far (µs): its frame, and a
    /// step of naming a fault or of a reset beside it.
    #[serde(default)]
    pub max_cycle_us: f64,
    /// Cycles whose work on the bus took longer than the control period.
    #[serde(default)]
    pub slow_cycles: u64,
}

/// The kind of fieldbus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FieldbusKind {
    /// EtherCAT with CiA 402 drives.
    Ethercat,
}

/// At most this many kinematics replicas are listed in a state message.
pub const MAX_REPLICAS_LISTED: usize = 32;

/// One live kinematics replica, as the controller sees it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplicaStat {
    /// Its solver.
    pub solver: String,
    /// Its instance name.
    pub instance: String,
    /// Batches it answered first (the answers the controller used) since start.
    pub answered: u64,
    /// It let a batch go unanswered within the last 2 s and is asked after the others.
    pub suspect: bool,
}

/// What the controller node dropped or refused since start: publications are never
/// answered, so their refusals are counted here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InboxStats {
    /// Messages that did not decode (any key).
    pub malformed: u64,
    /// Stream messages not of the holder, unsigned, or out of order.
    pub refused: u64,
    /// Messages dropped because their queue was full (a flood).
    pub full: u64,
    /// Queries answered `busy` because their queue was full.
    pub busy: u64,
    /// Safety-I/O messages that did not decode (each counted as unsafe inputs).
    pub safety_malformed: u64,
}

fn check_state(m: &StateMsg) -> Result<(), DecodeError> {
    if let Some(h) = &m.holder {
        if h.len() > MAX_NAME_BYTES {
            return Err(DecodeError::too_large("holder", h.len(), MAX_NAME_BYTES, "MAX_NAME_BYTES"));
        }
    }
    if m.replicas.len() > MAX_REPLICAS_LISTED {
        return Err(DecodeError::too_large("replicas", m.replicas.len(), MAX_REPLICAS_LISTED, "MAX_REPLICAS_LISTED"));
    }
    for r in &m.replicas {
        for (what, name) in [("replicas.solver", &r.solver), ("replicas.instance", &r.instance)] {
            if name.len() > MAX_NAME_BYTES {
                return Err(DecodeError::too_large(what, name.len(), MAX_NAME_BYTES, "MAX_NAME_BYTES"));
            }
        }
    }
    Ok(())
}

impl StateMsg {
    /// Powered, homed, no stop latched, at rest or moving: the robot takes motion.
    pub fn ready(&self) -> bool {
        let s = &self.state;
        s.powered.iter().all(|p| *p)
            && s.homed
            && s.latched.is_none()
            && matches!(s.group, GroupStateMsg::Standby | GroupStateMsg::Moving)
    }
}

/// Counters of the controller's remote-IK pipeline since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PipelineStats {
    /// Cartesian motions started.
    pub motions: u64,
    /// Joint set-points consumed by the control loop.
    pub points: u64,
    /// Cycles of an active motion without a set-point (the look-ahead ran dry).
    pub starved_cycles: u64,
    /// The id of the current (or last) Cartesian motion.
    #[serde(default)]
    pub motion_id: u64,
    /// Set-points of that motion passed so far (its progress).
    #[serde(default)]
    pub motion_points: u64,
    /// That motion is held by a feed hold (`pause`), at rest on its path.
    #[serde(default)]
    pub held: bool,
    /// Round trip of the latest batch of remote IK (µs): the IK timing in recordings.
    #[serde(default)]
    pub ik_rtt_us: u64,
    /// Remote solutions refused by the controller's check (FK against the pose asked,
    /// joint limits, joint-speed step) since start.
    #[serde(default)]
    pub rejected: u64,
    /// Batches answered by another kinematics replica than the first one asked (the first
    /// froze, died or failed) since start.
    #[serde(default)]
    pub failovers: u64,
    /// The longest time from a failed-over batch's first send to the answer used (µs):
    /// an upper bound of a node's death to the first batch answered by another.
    #[serde(default)]
    pub failover_max_us: u64,
    /// The same for the latest failed-over batch (µs).
    #[serde(default)]
    pub last_failover_us: u64,
    /// Batches asked again of a replica already asked, with no other to hedge to (a
    /// request or answer lost on the way) since start.
    #[serde(default)]
    pub reasks: u64,
    /// Live kinematics replicas of the selected solver.
    #[serde(default)]
    pub replicas: u64,
}

message!(StateMsg, crate::limits::MAX_REQUEST_BYTES, check_state);
