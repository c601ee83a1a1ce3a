//! The state publication: the core's snapshot as the wire's typed [`StateMsg`], with the
//! controller's own words for the safety state (`safety`), its stops and the pipeline.
//!
//! Pure: no zenoh — the core's types in, the wire's out; unit-tested below.

use zenarm_controller::controller::Snapshot;
use zenarm_controller::drive::BrakeState;
use zenarm_controller::group::{AxisState, GroupState};
use zenarm_controller::safety::{Enabling, Mode, SafetyInputs, StopCause};
use zenarm_wire::msg::*;

/// The group state on the wire.
pub(crate) fn group(g: GroupState) -> GroupStateMsg {
    match g {
        GroupState::Disabled => GroupStateMsg::Disabled,
        GroupState::Standby => GroupStateMsg::Standby,
        GroupState::Homing => GroupStateMsg::Homing,
        GroupState::Moving => GroupStateMsg::Moving,
        GroupState::Stopping => GroupStateMsg::Stopping,
        GroupState::ErrorStop => GroupStateMsg::ErrorStop,
    }
}

fn axis(a: AxisState) -> AxisStateMsg {
    match a {
        AxisState::Disabled => AxisStateMsg::Disabled,
        AxisState::Standstill => AxisStateMsg::Standstill,
        AxisState::Homing => AxisStateMsg::Homing,
        AxisState::DiscreteMotion => AxisStateMsg::DiscreteMotion,
        AxisState::ContinuousMotion => AxisStateMsg::ContinuousMotion,
        AxisState::Stopping => AxisStateMsg::Stopping,
        AxisState::ErrorStop => AxisStateMsg::ErrorStop,
    }
}

fn brake(b: BrakeState) -> BrakeMsg {
    match b {
        BrakeState::Engaged => BrakeMsg::Engaged,
        BrakeState::Releasing => BrakeMsg::Releasing,
        BrakeState::Released => BrakeMsg::Released,
        BrakeState::Engaging => BrakeMsg::Engaging,
    }
}

/// The mode on the wire.
pub(crate) fn mode(m: Mode) -> ModeMsg {
    match m {
        Mode::T1 => ModeMsg::T1,
        Mode::Auto => ModeMsg::Auto,
    }
}

/// The enabling device on the wire.
pub(crate) fn enabling(e: Enabling) -> EnablingMsg {
    match e {
        Enabling::Released => EnablingMsg::Released,
        Enabling::Enabled => EnablingMsg::Enabled,
        Enabling::Panic => EnablingMsg::Panic,
    }
}

/// The safety inputs of a message.
pub(crate) fn inputs_of(m: &SafetyIoMsg) -> SafetyInputs {
    SafetyInputs {
        estop_pressed: m.estop_pressed,
        enabling: match m.enabling {
            EnablingMsg::Released => Enabling::Released,
            EnablingMsg::Enabled => Enabling::Enabled,
            EnablingMsg::Panic => Enabling::Panic,
        },
        light_curtain_clear: m.light_curtain_clear,
        door_closed: m.door_closed,
    }
}

fn inputs(i: &SafetyInputs) -> SafetyInputsMsg {
    SafetyInputsMsg {
        estop_pressed: i.estop_pressed,
        enabling: enabling(i.enabling),
        light_curtain_clear: i.light_curtain_clear,
        door_closed: i.door_closed,
    }
}

/// A stop cause on the wire: name, joint or fault, category, words.
pub(crate) fn stop(c: &StopCause) -> StopMsg {
    use zenarm_controller::safety::StopCategory;
    let (joint, fault, check) = match c {
        StopCause::SoftLimit { joint } | StopCause::FollowingError { joint } => (Some(*joint), None, None),
        StopCause::DriveFault { fault, .. } if fault.bus_wide() => (None, Some(fault.name().to_string()), None),
        StopCause::DriveFault { joint, fault, .. } => (Some(*joint), Some(fault.name().to_string()), None),
        StopCause::RejectedSolution { check } => (None, None, Some(check.name().to_string())),
        _ => (None, None, None),
    };
    let code = match c {
        StopCause::DriveFault { code, .. } if *code != 0 => Some(*code),
        _ => None,
    };
    StopMsg {
        cause: c.name().to_string(),
        joint,
        fault,
        code,
        check,
        category: match c.category() {
            StopCategory::Cat0 => 0,
            StopCategory::Cat1 => 1,
            StopCategory::Cat2 => 2,
        },
        words: c.describe(),
    }
}

/// The fieldbus's counters on the wire: the one conversion of the two shapes. Both are
/// named field by field (no `..`), so a field added to either does not compile until this
/// carries it — or says here why the wire leaves it out.
pub(crate) fn fieldbus(r: &zenarm_ethercat::BusReport) -> FieldbusStats {
    let zenarm_ethercat::BusReport {
        subdevices,
        cycles,
        lost,
        longest_loss,
        frames_dropped,
        round_trip_us,
        max_round_trip_us,
        sync0_phase_us,
        link_cpu_us,
        max_cycle_us,
        // The cycle number of the longest cycle: for the controller's own log line, a
        // count the state's reader cannot place in time.
        max_cycle_at: _,
        slow_cycles,
    } = *r;
    FieldbusStats {
        kind: FieldbusKind::Ethercat,
        subdevices,
        cycles,
        lost,
        longest_loss,
        frames_dropped,
        round_trip_us,
        max_round_trip_us,
        sync0_phase_us,
        link_cpu_us,
        max_cycle_us,
        slow_cycles,
    }
}

/// The state message of a snapshot: the one conversion of [`Snapshot`] to
/// [`ControllerStateMsg`]. Both are named field by field (no `..`), so a field added to
/// either does not compile until this carries it.
pub(crate) fn state_msg(
    s: &Snapshot,
    log: &[(u64, StopCause)],
    pipeline: PipelineStats,
    holder: Option<String>,
) -> StateMsg {
    let summary = s.safety_summary();
    let Snapshot {
        time_ns,
        group: core_group,
        axes,
        mode: core_mode,
        inputs: core_inputs,
        homed,
        joints,
        velocities,
        reference,
        following_error,
        powered,
        brakes,
        tcp_m,
        tcp_speed_m_s,
        stopping,
        latched,
        io_silent,
    } = s;
    let mut interlocks: Vec<InterlockMsg> = zenarm_controller::safety::interlocks(core_inputs, *core_mode)
        .map(|i| InterlockMsg { what: i.what.into(), next: i.next.into() })
        .collect();
    if *io_silent {
        interlocks.insert(
            0,
            InterlockMsg {
                what: "safety inputs silent".into(),
                next: "start the safety I/O (its messages stopped)".into(),
            },
        );
    }
    // The TCP is known once the encoders are referenced (the snapshot's zeros before).
    StateMsg {
        v: VERSION,
        holder,
        state: ControllerStateMsg {
            time_ns: *time_ns,
            // A path held by a feed hold is still `Moving` in the core (its motion goes on at
            // feed 0); the wire says `paused`, which is what the person watching needs.
            group: match group(*core_group) {
                GroupStateMsg::Moving if pipeline.held => GroupStateMsg::Paused,
                g => g,
            },
            axes: axes.map(axis),
            mode: mode(*core_mode),
            inputs: inputs(core_inputs),
            homed: *homed,
            joints: *joints,
            velocities: *velocities,
            reference: *reference,
            following_error: *following_error,
            powered: *powered,
            brakes: brakes.map(brake),
            tcp_m: *tcp_m,
            tcp_speed_m_s: *tcp_speed_m_s,
            stopping: stopping.as_ref().map(stop),
            latched: latched.as_ref().map(stop),
        },
        safety: SafetyMsg { level: summary.level.into(), text: summary.text, interlocks, io_silent: *io_silent },
        stops: log.iter().map(|(t, c)| StopEntry { time_ns: *t, cause: stop(c) }).collect(),
        pipeline: Some(pipeline),
        inbox: None,
        replicas: vec![],
        fieldbus: None,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use zenarm_controller::config::ControllerConfig;
    use zenarm_controller::safety::SolutionCheck;
    use zenarm_controller::sim;
    use zenarm_wire::codec::{decode, encode};

    use super::*;

    #[test]
    fn a_snapshot_reads_back_field_for_field_and_in_words() {
        let mut c = sim::rx60(ControllerConfig::default(), sim::START_JOINTS).unwrap();
        let pressed = SafetyInputs { estop_pressed: true, ..SafetyInputs::all_clear() };
        c.set_safety_inputs(pressed, 0);
        c.step(1_000_000);
        let s = c.snapshot();
        let log =
            [(5, StopCause::SoftLimit { joint: 3 }), (9, StopCause::RejectedSolution { check: SolutionCheck::Pose })];
        let m = state_msg(&s, &log, PipelineStats::default(), Some("alice".into()));
        let back: StateMsg = decode(&encode(&m).unwrap()).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.state.group, GroupStateMsg::Disabled);
        assert_eq!(back.state.joints, s.joints);
        assert!(back.state.inputs.estop_pressed);
        assert_eq!(back.safety.interlocks[0].what, "emergency stop pressed");
        assert_eq!(back.safety.text, s.safety_summary().text);
        assert_eq!(back.stops[0].cause.cause, "soft-limit");
        assert_eq!(back.stops[0].cause.joint, Some(3));
        assert_eq!(back.stops[1].cause.check.as_deref(), Some("pose"));
        assert_eq!(back.stops[1].cause.category, 2);
        // The names agree with the core's serde names, which the recorder's history used.
        let serde_name = |c: &StopCause| serde_json::to_value(c).unwrap()["cause"].as_str().unwrap().to_string();
        for (_, c) in &log {
            assert_eq!(stop(c).cause, serde_name(c));
        }
    }
}
