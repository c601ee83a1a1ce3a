//! The controller core with the injected clock: power-on, homing, motion, the
//! first-order interpolation, the stop behaviours of the safety supervisor, and refusals.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use common::{Rig, cfg};
use zenarm_controller::drive::{BrakeState, DriveFault};
use zenarm_controller::error::CommandError;
use zenarm_controller::group::{AxisState, GroupState};
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::safety::{Enabling, Mode, StopCause};
use zenarm_controller::sim::START_JOINTS;

fn far_target() -> [f64; 6] {
    let mut t = START_JOINTS;
    t[0] = 2.6; // J1 from 0° to ~149°: long enough for full speed
    t
}

#[test]
fn power_on_sequence_then_homing_then_motion() {
    let mut r = Rig::new(cfg());
    assert_eq!(r.snap().group, GroupState::Disabled);
    // Motion before power and homing is refused with what to do.
    let e = r.c.move_joints(&START_JOINTS, 0.5, r.t).unwrap_err();
    assert!(e.to_string().contains("not homed; power on and home first (`zenarm power on`"), "{e}");
    r.c.power(true, r.t).unwrap();
    // The group waits until every axis reports powered with its brake released.
    r.cycle();
    assert_eq!(r.snap().group, GroupState::Disabled);
    let ms = r.run_until(500.0, |s| s.group == GroupState::Standby);
    assert!(r.snap().powered.iter().all(|p| *p) && r.snap().brakes.iter().all(|b| *b == BrakeState::Released));
    assert!(ms >= 50.0, "power-on plus brake release take time ({ms} ms)");
    let e = r.c.move_joints(&START_JOINTS, 0.5, r.t).unwrap_err();
    assert!(e.to_string().contains("zenarm home"), "{e}");
    r.c.home(r.t).unwrap();
    r.cycle();
    assert_eq!(r.snap().axes, [AxisState::Homing; 6]);
    r.run_until(2000.0, |s| s.homed && s.group == GroupState::Standby);
    // Homing finds the reference: the encoders now read the true joint angles.
    let (q, truth) = (r.snap().joints, r.true_joints());
    for k in 0..6 {
        assert!((q[k] - truth[k]).abs() < 1e-4, "J{}: {} vs {}", k + 1, q[k], truth[k]);
    }
    // A synchronised joint move: all joints arrive together, at the target.
    r.c.set_mode(Mode::Auto, r.t).unwrap();
    let target = [0.5, 0.2, 1.2, 0.4, 0.6, -0.3];
    r.c.move_joints(&target, 0.5, r.t).unwrap();
    r.cycle();
    assert_eq!(r.snap().axes, [AxisState::DiscreteMotion; 6]);
    r.run_until(10_000.0, |s| s.group == GroupState::Standby);
    r.run_ms(300.0);
    for k in 0..6 {
        assert!((r.snap().joints[k] - target[k]).abs() < 1e-3, "J{} ended at {}", k + 1, r.snap().joints[k]);
    }
    // `home` again, away from the reference position: a joint move back to it (T1: under
    // the TCP limit), never a redefinition of the encoders' zero here.
    r.c.set_mode(Mode::T1, r.t).unwrap();
    r.c.home(r.t).unwrap();
    r.cycle();
    assert_eq!(r.snap().group, GroupState::Moving);
    let mut last = r.snap().joints;
    let mut fastest = 0.0f64;
    r.run_until(20_000.0, |s| {
        let step = s.joints.iter().zip(&last).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        fastest = fastest.max(s.tcp_speed_m_s);
        assert!(step < 0.01, "a joint jumped by {step} rad");
        last = s.joints;
        s.group == GroupState::Standby
    });
    r.run_ms(300.0);
    let (q, truth) = (r.snap().joints, r.true_joints());
    for k in 0..6 {
        assert!((q[k] - START_JOINTS[k]).abs() < 1e-3, "J{} at {} after going home", k + 1, q[k]);
        assert!((q[k] - truth[k]).abs() < 1e-4, "J{}: the encoders still read the truth", k + 1);
    }
    assert!(r.snap().latched.is_none(), "{:?}", r.snap().latched);
    assert!(fastest <= 0.25, "TCP at {fastest} m/s in T1");
}

#[test]
fn first_order_step_response_is_eq_7_5() {
    // With the acceleration bound out of the way, a step in θ_ref must follow
    // θ(t) = θ₀ + Δ(1 − e^{−kt}) (thesis eq. 7.5): 63.2 % at t = 1/k.
    let mut c = cfg();
    c.acceleration_deg_s2 = [1e6; 6];
    let k = c.interpolation_gain_per_s;
    let mut r = Rig::new(c);
    r.ready(Mode::Auto);
    let q0 = r.snap().joints;
    let mut target = q0;
    let step = 0.02;
    target[0] += step;
    let t0 = r.t;
    let n = (1e9 / k / r.period as f64).round() as u64; // cycles in 1/k
    for i in 0..2 * n {
        if i % 10 == 0 {
            r.c.stream_setpoint(&target, None, SetpointSource::Client, r.t).unwrap();
        }
        r.cycle();
        if r.t - t0 == n * r.period {
            let frac = (r.snap().joints[0] - q0[0]) / step;
            let ideal = 1.0 - (-1.0f64).exp();
            assert!((frac - ideal).abs() / ideal < 0.02, "63 % point: got {:.4}, ideal {:.4}", frac, ideal);
        }
        if r.t - t0 == 2 * n * r.period {
            let frac = (r.snap().joints[0] - q0[0]) / step;
            let ideal = 1.0 - (-2.0f64).exp();
            assert!((frac - ideal).abs() / ideal < 0.02, "t = 2/k: got {frac:.4}, ideal {ideal:.4}");
        }
    }
}

#[test]
fn emergency_stop_at_full_speed_ramps_then_brakes_within_300_ms() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    // Wait until J1 runs at full speed.
    let vmax = r.c.model().joints()[0].limits.max_speed;
    r.run_until(3000.0, |s| s.velocities[0] >= 0.99 * vmax);
    r.inputs.estop_pressed = true;
    let t_estop = r.t;
    r.trace.clear();
    r.run_ms(1500.0);
    let dt = r.period as f64 * 1e-9;
    let aqs = r.c.config().quick_stop_deg_s2[0].to_radians();
    // A ramp, not a jump: the commanded speed falls by at most a_qs·Δt per cycle.
    for w in r.trace.windows(2) {
        assert!(w[0].velocities[0] - w[1].velocities[0] <= aqs * dt + 1e-9);
        assert!(w[1].velocities[0] <= w[0].velocities[0] + 1e-12, "speed never rises during the stop");
    }
    // Power cut (brakes told to engage) within 300 ms, brakes gripping after their engage time.
    let cut = r.trace.iter().find(|s| s.powered.iter().all(|p| !p)).expect("power cut");
    assert!(
        (cut.time_ns - t_estop) as f64 * 1e-6 <= 300.0 + 1.0,
        "power cut after {} ms",
        (cut.time_ns - t_estop) as f64 * 1e-6
    );
    let engaged = r.trace.iter().find(|s| s.brakes.iter().all(|b| *b == BrakeState::Engaged)).expect("brakes");
    let engage_ms = r.c.config().drive.brake_engage_ms;
    assert!((engaged.time_ns - t_estop) as f64 * 1e-6 <= 300.0 + engage_ms + 2.0);
    // No motion after: the true joints stand still.
    let q1 = r.true_joints();
    r.run_ms(1000.0);
    assert_eq!(q1, r.true_joints());
    assert_eq!(r.snap().latched, Some(StopCause::EmergencyStop));
    assert_eq!(r.snap().group, GroupState::ErrorStop);
    assert_eq!(r.c.stop_log().next().map(|(_, c)| *c), Some(StopCause::EmergencyStop));
}

#[test]
fn no_motion_resumes_without_reset() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(300.0);
    r.inputs.estop_pressed = true;
    r.run_ms(800.0);
    r.inputs.estop_pressed = false;
    r.run_ms(200.0);
    let q = r.true_joints();
    // Releasing the e-stop does not move anything, and nothing can be commanded…
    assert!(r.c.move_joints(&START_JOINTS, 0.5, r.t).is_err());
    assert!(r.c.power(true, r.t).is_err());
    r.run_ms(500.0);
    assert_eq!(q, r.true_joints());
    // …until a reset, which itself does not move (and after a category 1 stop the drives
    // are off: power on again).
    r.c.reset(r.t).unwrap();
    assert_eq!(r.snap().group, GroupState::Disabled);
    r.run_ms(200.0);
    assert_eq!(q, r.true_joints());
    r.c.power(true, r.t).unwrap();
    r.run_until(500.0, |s| s.group == GroupState::Standby);
    r.run_ms(200.0);
    for (a, b) in q.iter().zip(r.true_joints()) {
        assert!((a - b).abs() < 1e-6, "powering on holds the position");
    }
    r.c.move_joints(&START_JOINTS, 0.5, r.t).unwrap();
}

#[test]
fn reset_is_refused_while_the_cause_is_active() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.inputs.estop_pressed = true;
    r.run_ms(800.0);
    assert_eq!(r.c.reset(r.t).unwrap_err(), CommandError::CauseActive(StopCause::EmergencyStop));
    r.inputs.estop_pressed = false;
    r.cycle();
    r.c.reset(r.t).unwrap();
}

#[test]
fn t1_never_exceeds_250_mm_s_at_the_tcp() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::T1);
    // A long move of every joint at full speed fraction: the T1 limiter scales it down.
    let target = [2.0, -0.6, 0.4, 2.5, -1.2, 3.0];
    r.c.move_joints(&target, 1.0, r.t).unwrap();
    // The true TCP speed of the simulated arm, cycle by cycle (no encoder in the way).
    let m = r.c.model().clone();
    let mut prev = m.fk_tcp(&r.true_joints()).unwrap().translation.vector;
    let mut vmax: f64 = 0.0;
    let dt = r.period as f64 * 1e-9;
    loop {
        r.cycle();
        let p = m.fk_tcp(&r.true_joints()).unwrap().translation.vector;
        vmax = vmax.max((p - prev).norm() / dt);
        prev = p;
        if r.snap().group == GroupState::Standby || r.t > 120_000_000_000 {
            break;
        }
    }
    let reported = r.trace.iter().map(|s| s.tcp_speed_m_s).fold(0.0, f64::max);
    assert!(reported <= 0.250, "the controller measured {:.1} mm/s", reported * 1e3);
    assert!(vmax <= 0.250, "TCP reached {:.1} mm/s in T1", vmax * 1e3);
    assert!(vmax > 0.200, "the limiter should not be needlessly slow ({:.1} mm/s)", vmax * 1e3);
    assert!(r.c.stop_log().next().is_none(), "no stop was needed");
}

#[test]
fn door_open_in_auto_is_a_protective_stop_but_not_in_t1() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(200.0);
    r.inputs.door_closed = false;
    r.run_ms(800.0);
    assert_eq!(r.snap().latched, Some(StopCause::DoorOpen));
    assert!(r.snap().velocities.iter().all(|v| *v == 0.0));
    // The same door in T1 (operator inside, reduced speed) does not stop the robot.
    let mut r = Rig::new(cfg());
    r.ready(Mode::T1);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(100.0);
    r.inputs.door_closed = false;
    r.run_ms(200.0);
    assert_eq!(r.snap().group, GroupState::Moving);
    // AUTO cannot even be selected with the door open.
    assert!(matches!(
        r.c.set_mode(Mode::Auto, r.t),
        Err(CommandError::WrongState { .. } | CommandError::ModeRefused { .. })
    ));
}

#[test]
fn light_curtain_stops_in_auto() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(200.0);
    r.inputs.light_curtain_clear = false;
    r.run_ms(800.0);
    assert_eq!(r.snap().latched, Some(StopCause::LightCurtain));
}

#[test]
fn enabling_released_or_panic_stops() {
    for (enabling, cause, powered_after) in
        [(Enabling::Released, StopCause::EnablingReleased, true), (Enabling::Panic, StopCause::EnablingPanic, false)]
    {
        let mut r = Rig::new(cfg());
        r.ready(Mode::T1);
        r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
        r.run_ms(300.0);
        r.inputs.enabling = enabling;
        r.run_ms(1000.0);
        let s = r.snap();
        assert_eq!(s.latched, Some(cause));
        assert!(s.velocities.iter().all(|v| *v == 0.0));
        // Released: a category 2 stop keeps power and holds; panic: category 1 cuts it.
        assert_eq!(s.powered.iter().all(|p| *p), powered_after, "{cause:?}");
        // Motion needs the device held again, then a reset.
        r.inputs.enabling = Enabling::Enabled;
        r.cycle();
        assert!(r.c.move_joints(&START_JOINTS, 0.2, r.t).is_err());
        r.c.reset(r.t).unwrap();
    }
}

#[test]
fn setpoint_watchdog_stops_within_one_period_of_the_deadline() {
    for (source, cause) in [
        (SetpointSource::Client, StopCause::SetpointWatchdog),
        (SetpointSource::IkPipeline, StopCause::IkPipelineWatchdog),
    ] {
        let mut r = Rig::new(cfg());
        r.ready(Mode::Auto);
        let mut q = r.snap().joints;
        let mut last = 0;
        for i in 0..200 {
            if i % 20 == 0 {
                q[0] += 0.002;
                r.c.stream_setpoint(&q, None, source, r.t).unwrap();
                last = r.t;
            }
            r.cycle();
        }
        // The stream ends at `last`; the stop must start no later than one period past the timeout.
        r.run_ms(300.0);
        let (t_stop, c) = *r.c.stop_log().next().expect("a stop");
        assert_eq!(c, cause);
        let timeout_ns = match source {
            SetpointSource::Client => r.c.config().stream_timeout_ms,
            SetpointSource::IkPipeline => r.c.config().ik_timeout_ms,
        } * 1e6;
        let late = t_stop as f64 - (last as f64 + timeout_ns);
        assert!(late > 0.0 && late <= r.period as f64, "stopped {late} ns after the deadline");
        // A controlled (category 2) stop: power stays on, position held.
        assert!(r.snap().powered.iter().all(|p| *p));
    }
}

#[test]
fn silent_safety_inputs_stop_the_robot() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(100.0);
    r.io_alive = false;
    r.run_ms(600.0);
    assert_eq!(r.snap().latched, Some(StopCause::SafetyIoSilent));
    assert!(r.c.reset(r.t).is_err(), "no reset while the inputs stay silent");
}

#[test]
fn soft_limit_stops_the_joint_before_the_limit_from_full_speed() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    let soft_max = r.c.model().joints()[0].limits.max - r.c.config().soft_limit_margin_deg.to_radians();
    let hard_max = r.c.model().joints()[0].limits.max;
    // Stream a target that runs ahead of the joint at full speed, ending past the soft
    // limit (but inside the hard range, so it is accepted).
    let vmax = r.c.model().joints()[0].limits.max_speed;
    let mut q = r.snap().joints;
    let mut max_seen = f64::MIN;
    for i in 0..4000 {
        if i % 5 == 0 && r.snap().latched.is_none() {
            q[0] = (r.snap().joints[0] + 0.5).min(hard_max - 1e-3);
            let _ = r.c.stream_setpoint(&q, None, SetpointSource::Client, r.t);
        }
        r.cycle();
        max_seen = max_seen.max(r.true_joints()[0]);
    }
    let peak = r.trace.iter().map(|s| s.velocities[0]).fold(0.0, f64::max);
    assert!(peak >= 0.99 * vmax, "the joint reached full speed first ({peak} rad/s)");
    assert!(max_seen < soft_max, "J1 reached {max_seen} rad, soft limit {soft_max}");
    assert_eq!(r.snap().latched, Some(StopCause::SoftLimit { joint: 1 }));
}

#[test]
fn drive_fault_is_a_category_0_stop() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(300.0);
    r.c.drives_mut().drives[2].inject[0] = true;
    r.cycle();
    r.cycle();
    let s = r.snap();
    assert!(s.powered.iter().all(|p| !p), "all drives off at once");
    assert_eq!(s.latched, Some(StopCause::DriveFault { joint: 3, fault: DriveFault::Drive, code: 0 }));
    // No reset while the drive still reports its fault.
    r.run_ms(500.0);
    assert!(r.c.reset(r.t).is_err());
    r.c.drives_mut().drives[2].inject[0] = false;
    r.c.reset(r.t).unwrap();
}

#[test]
fn a_stalled_joint_trips_following_error() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 1.0, r.t).unwrap();
    r.run_ms(100.0);
    r.c.drives_mut().drives[0].stall = true;
    r.run_ms(500.0);
    assert_eq!(r.snap().latched, Some(StopCause::FollowingError { joint: 1 }));
}

#[test]
fn workspace_cuboid_is_supervised() {
    let mut c = cfg();
    // A box around the start pose's TCP, 100 mm each way.
    let m = zenarm_kinematics::model::presets::rx60();
    let p = m.fk_tcp(&START_JOINTS).unwrap().translation.vector * 1e3;
    c.workspace = Some(zenarm_controller::config::Cuboid {
        min_mm: [p.x - 100.0, p.y - 100.0, p.z - 100.0],
        max_mm: [p.x + 100.0, p.y + 100.0, p.z + 100.0],
    });
    let mut r = Rig::new(c);
    r.ready(Mode::Auto);
    r.c.move_joints(&far_target(), 0.3, r.t).unwrap();
    r.run_ms(3000.0);
    assert_eq!(r.snap().latched, Some(StopCause::Workspace));
}

#[test]
fn refused_commands_change_nothing() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    let before = r.snap();
    let m = r.c.model().clone();
    let hard = m.joints()[1].limits.max;
    let cases: Vec<(&str, Result<(), CommandError>)> = vec![
        ("NaN target", r.c.move_joints(&[f64::NAN; 6], 0.5, r.t)),
        ("wrong count", r.c.move_joints(&[0.0; 5], 0.5, r.t)),
        ("out of range", r.c.move_joints(&[0.0, hard + 0.1, 0.0, 0.0, 0.0, 0.0], 0.5, r.t)),
        ("beyond soft limit", r.c.move_joints(&[0.0, hard - 0.001, 0.0, 0.0, 0.0, 0.0], 0.5, r.t)),
        ("zero speed", r.c.move_joints(&START_JOINTS, 0.0, r.t)),
        ("NaN speed", r.c.move_joints(&START_JOINTS, f64::NAN, r.t)),
        ("stream NaN", r.c.stream_setpoint(&[f64::INFINITY; 6], None, SetpointSource::Client, r.t)),
        ("stream out of range", r.c.stream_setpoint(&[9.0; 6], None, SetpointSource::Client, r.t)),
        (
            "stream bad feed-forward",
            r.c.stream_setpoint(&START_JOINTS, Some(&[f64::NAN; 6]), SetpointSource::Client, r.t),
        ),
        ("power on twice", r.c.power(true, r.t)),
        ("reset nothing", r.c.reset(r.t).map(|_| ())),
        ("stop standing", r.c.stop(r.t).and(Err(CommandError::NotFinite { what: "placeholder" }))),
    ];
    for (name, res) in &cases {
        assert!(res.is_err(), "{name} was accepted");
    }
    for (i, (name, res)) in cases.iter().enumerate() {
        if i < 9 {
            assert!(
                !matches!(res, Err(CommandError::WrongState { .. })),
                "{name}: expected a value error, got {res:?}"
            );
        }
    }
    let mut after = r.snap();
    after.time_ns = before.time_ns;
    assert_eq!(before, after, "a refused command changed the state");
    r.run_ms(100.0);
    assert_eq!(r.snap().group, GroupState::Standby);
    // In the wrong state: homing while disabled, moving while homing.
    let mut r = Rig::new(cfg());
    assert!(matches!(r.c.home(r.t), Err(CommandError::WrongState { .. })));
    r.c.power(true, r.t).unwrap();
    r.run_until(500.0, |s| s.group == GroupState::Standby);
    r.c.home(r.t).unwrap();
    r.cycle();
    assert!(matches!(r.c.move_joints(&START_JOINTS, 0.5, r.t), Err(CommandError::WrongState { .. })));
    assert!(matches!(r.c.power(false, r.t), Err(CommandError::WrongState { .. })));
}

/// The reported reference θ_ref is where a stop left the arm from the cycle the stop ends,
/// not the motion's last target that the stop never reached (the node's clients compare it
/// across a later stop to see that nothing moved).
#[test]
fn after_a_stop_the_reference_is_where_the_arm_stopped() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    let mut target = r.snap().joints;
    target[0] += 1.5;
    for _ in 0..100 {
        r.c.stream_setpoint(&target, None, SetpointSource::Client, r.t).unwrap();
        r.cycle();
    }
    assert_eq!(r.snap().group, GroupState::Moving);
    r.c.stop(r.t).unwrap();
    // From the cycle the stop ends: the reference is the joints of that cycle, far from
    // the target, and stays there while the axes settle onto it.
    r.run_until(3000.0, |s| s.group == GroupState::Standby);
    let s0 = r.snap();
    assert!(
        s0.reference.iter().zip(&s0.joints).all(|(a, b)| (a - b).abs() < 1e-12),
        "{:?} vs {:?}",
        s0.reference,
        s0.joints
    );
    assert!((s0.reference[0] - target[0]).abs() > 0.1);
    for _ in 0..50 {
        r.cycle();
        let s = r.snap();
        assert_eq!(s.group, GroupState::Standby);
        assert_eq!(s.reference, s0.reference);
        assert!(
            s.reference.iter().zip(&s.joints).all(|(a, b)| (a - b).abs() < 1e-4),
            "{:?} vs {:?}",
            s.reference,
            s.joints
        );
    }
    // A category 2 stop from rest (an unreachable streamed pose) redefines nothing.
    r.c.external_stop(StopCause::Unreachable, r.t);
    r.run_until(1000.0, |s| s.group == GroupState::ErrorStop);
    for _ in 0..20 {
        assert_eq!(r.snap().reference, s0.reference);
        r.cycle();
    }
}

/// A stream that ends where it was sent ends in standby on its last set-point, with no stop
/// logged (a finished path or a released jog is not a stop); only the stream's own source
/// may finish it, and nothing else can be finished.
#[test]
fn a_finished_stream_ends_in_standby_on_its_last_setpoint_without_a_stop() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    assert!(r.c.finish_stream(SetpointSource::Client).is_err(), "nothing streams yet");
    let mut q = r.snap().joints;
    for _ in 0..100 {
        q[1] += 0.0002;
        r.c.stream_setpoint(&q, None, SetpointSource::Client, r.t).unwrap();
        r.cycle();
    }
    assert_eq!(r.snap().group, GroupState::Moving);
    assert!(r.c.finish_stream(SetpointSource::IkPipeline).is_err(), "another source's stream");
    r.c.finish_stream(SetpointSource::Client).unwrap();
    assert_eq!(r.snap().group, GroupState::Standby);
    r.run_ms(500.0); // long past both watchdogs
    let s = r.snap();
    assert_eq!(s.group, GroupState::Standby);
    assert!(r.c.stop_log().next().is_none(), "no stop logged: {:?}", r.c.stop_log().collect::<Vec<_>>());
    assert!(s.latched.is_none());
    // Held on the last set-point (the interpolation settled the last micro-metres).
    assert!((s.joints[1] - q[1]).abs() < 1e-4, "{} vs {}", s.joints[1], q[1]);
}

#[test]
fn a_fault_that_persists_is_one_stop_not_one_per_cycle() {
    let mut r = Rig::new(cfg());
    r.ready(Mode::Auto);
    let before = r.c.stop_log().count();
    r.c.drives_mut().drives[2].inject[0] = true;
    // Three seconds of a drive that keeps its fault: one stop, then error-stop throughout
    // (the stop's end must not begin another for the same fault).
    r.run_ms(200.0);
    for _ in 0..2800 {
        r.cycle();
        assert_eq!(r.snap().group, GroupState::ErrorStop);
    }
    let log: Vec<_> = r.c.stop_log().skip(before).map(|(_, c)| *c).collect();
    assert_eq!(log, [StopCause::DriveFault { joint: 3, fault: DriveFault::Drive, code: 0 }]);
    // A second drive faulting meanwhile is its own stop, once.
    r.c.drives_mut().drives[4].inject[0] = true;
    r.run_ms(500.0);
    assert_eq!(r.c.stop_log().skip(before).count(), 2);
    // Cleared and reset, the same fault again is a new stop.
    r.c.drives_mut().drives[2].inject[0] = false;
    r.c.drives_mut().drives[4].inject[0] = false;
    r.run_ms(10.0);
    r.c.reset(r.t).unwrap();
    r.c.power(true, r.t).unwrap();
    r.run_until(1000.0, |s| s.group == GroupState::Standby);
    r.c.drives_mut().drives[2].inject[0] = true;
    r.run_ms(500.0);
    assert_eq!(r.c.stop_log().skip(before).count(), 3);
    assert_eq!(r.snap().group, GroupState::ErrorStop);
}

/// A model whose joint has no speed limit (a URDF continuous joint without `<limit>`,
/// valid for the kinematics) is refused by the controller, naming the joint.
#[test]
fn a_joint_without_a_speed_limit_is_refused_by_the_controller() {
    let urdf = include_str!("../../models/rx60.urdf")
        .replace(r#"<joint name="J6" type="revolute">"#, r#"<joint name="J6" type="continuous">"#)
        .replace(
            r#"<limit lower="-4.712388980385" upper="4.712388980385" effort="100" velocity="12.217304763960"/>"#,
            "",
        );
    let model = zenarm_kinematics::RobotModel::from_urdf_str(&urdf, None).unwrap();
    let Err(e) = zenarm_controller::sim::arm(model, cfg(), START_JOINTS) else {
        panic!("a joint without a speed limit was driven")
    };
    let words = e.to_string();
    assert!(words.contains("joint 6 (`J6`) has no speed limit"), "{words}");
}
