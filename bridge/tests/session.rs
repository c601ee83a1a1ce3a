//! The session state machine without sockets: every rule of `session.rs` and
//! `docs/bridge.md`, and a property test over random datagrams.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use proptest::prelude::*;
use zenarm_bridge::frame::*;
use zenarm_bridge::session::*;

const Q: [f64; 6] = [0.1, 0.5, 1.5, -0.2, 0.7, 0.3];

fn cfg() -> SessionConfig {
    let lim = [(-3.0, 3.0), (-2.2, 2.2), (-2.3, 2.3), (-4.7, 4.7), (-2.0, 2.1), (-4.7, 4.7)];
    SessionConfig::for_limits(lim, 2.0)
}

fn client() -> SocketAddr {
    "127.0.0.1:30000".parse().unwrap()
}

fn ready() -> Option<RobotView> {
    Some(RobotView { joints: Q, ready: true })
}

fn echo_of(q: &[f64; 6]) -> [u8; 24] {
    encode_setpoint(&round_to_wire(&joints_to_plc(q)).unwrap())
}

/// A session brought to `Armed`: 11 is answered at once (no control taken), the echo asks
/// for the lease, and the lease's grant answers the echo.
fn armed(t0: Instant) -> Session {
    let mut s = Session::new(cfg());
    assert_eq!(
        s.on_datagram(client(), &encode_start(), ready(), t0).as_slice(),
        [Action::Send(client(), encode_actual(&Q))]
    );
    assert!(matches!(s.phase(), Phase::AwaitEcho { .. }));
    assert_eq!(s.on_datagram(client(), &echo_of(&Q), ready(), t0).as_slice(), [Action::Acquire(client())]);
    assert_eq!(s.on_lease(true, ready(), t0).as_slice(), [Action::Send(client(), encode_actual(&Q))]);
    assert!(matches!(s.phase(), Phase::Armed { .. }));
    s
}

#[test]
fn a_full_session_forwards_converted_setpoints_in_lock_step() {
    let t0 = Instant::now();
    let mut s = armed(t0);
    let target = [0.12, 0.52, 1.48, -0.18, 0.72, 0.28];
    let a = s.on_datagram(client(), &echo_of(&target), ready(), t0 + Duration::from_millis(20));
    assert_eq!(a.len(), 2);
    let Action::Setpoint(q) = a[0] else { panic!("{a:?}") };
    for k in 0..6 {
        // 1 mdeg of rounding at most, after the axis-5 sign and the axis-6 coupling.
        assert!((q[k] - target[k]).abs() <= 1.5e-3f64.to_radians(), "J{}: {} vs {}", k + 1, q[k], target[k]);
    }
    assert_eq!(a[1], Action::Send(client(), encode_actual(&Q)));
    assert!(matches!(s.phase(), Phase::Streaming { .. }));
    assert_eq!(s.counters().sessions, 1);
    assert_eq!(s.counters().setpoints, 1);
}

#[test]
fn the_wire_convention_is_the_listings() {
    // Listing A.1, lines 80–82 and 101–103, by hand: plc5 = −j5, plc6 = j6 − plc5.
    let q = [0.0, 0.0, 0.0, 0.0, 30f64.to_radians(), 10f64.to_radians()];
    let plc = joints_to_plc(&q);
    assert!((plc[4] - -30_000.0).abs() < 1e-9);
    assert!((plc[5] - 40_000.0).abs() < 1e-9);
    let bytes = encode_actual(&q);
    let back = decode_actual(&bytes).unwrap();
    assert_eq!(back[4], -30_000.0);
    assert_eq!(back[5], 40_000.0);
    assert_eq!(&bytes[16..20], &(-30_000.0f32).to_le_bytes(), "little-endian float32");
}

#[test]
fn the_session_starts_only_after_a_matching_echo() {
    let t0 = Instant::now();
    let mut s = Session::new(cfg());
    s.on_datagram(client(), &encode_start(), ready(), t0);
    // An echo 0.5° off on axis 2: refused before any control is taken, nothing executed.
    let mut off = Q;
    off[1] += 0.5f64.to_radians();
    let a = s.on_datagram(client(), &echo_of(&off), ready(), t0);
    assert!(a.is_empty(), "{a:?}");
    assert_eq!(s.phase(), Phase::Idle);
    assert_eq!(s.counters().echo_mismatch, 1);
    // Set-points now belong to no session.
    assert!(s.on_datagram(client(), &echo_of(&Q), ready(), t0).is_empty());
    assert_eq!(s.counters().no_session, 1);
    assert_eq!(s.counters().setpoints, 0);
}

#[test]
fn a_robot_not_ready_or_a_refused_lease_refuses_the_start() {
    let t0 = Instant::now();
    let mut s = Session::new(cfg());
    let not_ready = Some(RobotView { joints: Q, ready: false });
    assert!(s.on_datagram(client(), &encode_start(), not_ready, t0).is_empty());
    assert!(s.on_datagram(client(), &encode_start(), None, t0).is_empty());
    assert_eq!(s.counters().refused_starts, 2);
    s.on_datagram(client(), &encode_start(), ready(), t0);
    s.on_datagram(client(), &echo_of(&Q), ready(), t0);
    assert!(s.on_lease(false, ready(), t0).is_empty());
    assert_eq!(s.phase(), Phase::Idle);
    assert_eq!(s.counters().refused_starts, 3);
}

#[test]
fn a_second_client_is_refused_and_counted() {
    let t0 = Instant::now();
    let mut s = armed(t0);
    let other: SocketAddr = "127.0.0.2:30000".parse().unwrap();
    let same_ip_other_port: SocketAddr = "127.0.0.1:30001".parse().unwrap();
    for src in [other, same_ip_other_port] {
        assert!(s.on_datagram(src, &encode_start(), ready(), t0).is_empty());
        assert!(s.on_datagram(src, &echo_of(&Q), ready(), t0).is_empty());
    }
    assert_eq!(s.counters().refused_clients, 4);
    assert_eq!(s.counters().setpoints, 0);
    assert_eq!(s.phase().client(), Some(client()));
}

#[test]
fn silent_setpoints_end_the_session_with_a_controlled_stop() {
    let t0 = Instant::now();
    let mut s = armed(t0);
    s.on_datagram(client(), &echo_of(&Q), ready(), t0);
    // 60 ms: well before the controller's own 100 ms set-point watchdog would latch a stop.
    assert_eq!(WATCHDOG, Duration::from_millis(60));
    assert!(s.on_tick(t0 + Duration::from_millis(59)).is_empty());
    assert_eq!(s.on_tick(t0 + Duration::from_millis(61)).as_slice(), [Action::Release { stop: true }]);
    assert_eq!(s.phase(), Phase::Idle);
    assert_eq!(s.counters().watchdog_stops, 1);
}

#[test]
fn half_open_handshakes_time_out() {
    let t0 = Instant::now();
    let mut s = Session::new(cfg());
    s.on_datagram(client(), &encode_start(), ready(), t0);
    // Waiting for the operator's echo holds nothing: the timeout just forgets the client.
    assert!(s.on_tick(t0 + Duration::from_secs(59)).is_empty());
    assert!(s.on_tick(t0 + Duration::from_secs(61)).is_empty());
    assert_eq!(s.phase(), Phase::Idle);
    assert_eq!(s.counters().handshake_timeouts, 1);
    let mut s = armed(t0);
    assert!(s.on_tick(t0 + Duration::from_millis(990)).is_empty());
    assert_eq!(s.on_tick(t0 + Duration::from_millis(1010)).as_slice(), [Action::Release { stop: false }]);
    assert_eq!(s.counters().handshake_timeouts, 1);
}

#[test]
fn a_restart_by_the_same_client_ends_its_old_session_first() {
    let t0 = Instant::now();
    let mut s = armed(t0);
    s.on_datagram(client(), &echo_of(&Q), ready(), t0);
    let a = s.on_datagram(client(), &encode_start(), ready(), t0);
    assert_eq!(a.as_slice(), [Action::Release { stop: true }, Action::Send(client(), encode_actual(&Q))]);
}

#[test]
fn control_is_held_only_for_a_stream() {
    // A handshake alone never takes control (issue: `11` and the echo from any loopback
    // port held control for up to two minutes): the lease is asked for at the echo and
    // given back if no set-point follows within a second.
    let t0 = Instant::now();
    let mut s = Session::new(cfg());
    let a = s.on_datagram(client(), &encode_start(), ready(), t0);
    assert!(a.iter().all(|a| !matches!(a, Action::Acquire(_))), "{a:?}");
    let mut s = armed(t0);
    assert_eq!(ARMED_TIMEOUT, Duration::from_secs(1));
    assert_eq!(s.on_tick(t0 + Duration::from_millis(1001)).as_slice(), [Action::Release { stop: false }]);
    assert_eq!(s.phase(), Phase::Idle);
}

#[test]
fn a_stop_of_the_controller_ends_the_session_and_it_is_no_longer_answered() {
    let t0 = Instant::now();
    let mut s = armed(t0);
    s.on_datagram(client(), &echo_of(&Q), ready(), t0);
    assert!(matches!(s.phase(), Phase::Streaming { .. }));
    // The controller latched a stop (its state is no longer ready): the session ends,
    // giving back control; the next set-point gets no answer and is not forwarded.
    let stopped = Some(RobotView { joints: Q, ready: false });
    assert_eq!(s.on_robot(stopped).as_slice(), [Action::Release { stop: false }]);
    assert_eq!(s.phase(), Phase::Idle);
    assert!(s.on_datagram(client(), &echo_of(&Q), stopped, t0).is_empty());
    assert_eq!(s.counters().controller_stops, 1);
    // The same when a set-point arrives before the state tick saw it.
    let mut s = armed(t0);
    s.on_datagram(client(), &echo_of(&Q), ready(), t0);
    assert_eq!(s.on_datagram(client(), &echo_of(&Q), stopped, t0).as_slice(), [Action::Release { stop: false }]);
    assert_eq!(s.counters().setpoints, 1);
}

#[test]
fn malformed_and_out_of_range_datagrams_are_rejected_and_counted() {
    let t0 = Instant::now();
    let mut s = armed(t0);
    for n in 0..=100usize {
        if n == 4 || n == 24 {
            continue;
        }
        assert!(s.on_datagram(client(), &vec![0xA5; n], ready(), t0).is_empty(), "{n} bytes");
    }
    assert_eq!(s.counters().wrong_size, 99);
    for code in [0, 1, 10, 12, -11, i32::MIN, i32::MAX] {
        assert!(s.on_datagram(client(), &code.to_le_bytes(), ready(), t0).is_empty());
    }
    assert_eq!(s.counters().unknown_code, 7);
    for extreme in [i32::MIN, i32::MAX, 400_000, -400_000] {
        for axis in 0..6 {
            let mut v = round_to_wire(&joints_to_plc(&Q)).unwrap();
            v[axis] = extreme;
            assert!(s.on_datagram(client(), &encode_setpoint(&v), ready(), t0).is_empty(), "axis {axis} = {extreme}");
        }
    }
    assert_eq!(s.counters().out_of_range, 24);
    assert_eq!(s.counters().setpoints, 0);
    assert!(matches!(s.phase(), Phase::Armed { .. }), "the session survives bad datagrams");
}

#[test]
fn only_loopback_and_allowed_addresses_are_heard() {
    let t0 = Instant::now();
    let lan: SocketAddr = "192.168.0.20:30000".parse().unwrap();
    let mut s = Session::new(cfg());
    assert!(s.on_datagram(lan, &encode_start(), ready(), t0).is_empty());
    assert_eq!(s.counters().not_allowed, 1);
    let mut c = cfg();
    c.allow.push(lan.ip());
    let mut s = Session::new(c);
    assert_eq!(s.on_datagram(lan, &encode_start(), ready(), t0).as_slice(), [Action::Send(lan, encode_actual(&Q))]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    /// Random datagrams from random loopback clients, with random ticks: nothing panics,
    /// and a set-point is forwarded only in a session that passed its echo, from its client,
    /// within the soft limits.
    #[test]
    fn random_traffic_never_forwards_what_the_rules_forbid(
        steps in prop::collection::vec((0u8..4, prop::collection::vec(any::<u8>(), 0..40), 0u64..200, any::<bool>()), 1..60)
    ) {
        let c = cfg();
        let mut s = Session::new(c.clone());
        let mut now = Instant::now();
        for (who, bytes, dt, start) in steps {
            now += Duration::from_millis(dt);
            let src: SocketAddr = format!("127.0.0.{}:30000", who + 1).parse().unwrap();
            let before = s.phase();
            let echoed = matches!(before, Phase::Armed { .. } | Phase::Streaming { .. });
            let bytes = if start { encode_start().to_vec() } else { bytes };
            for a in s.on_datagram(src, &bytes, ready(), now) {
                match a {
                    Action::Setpoint(q) => {
                        prop_assert!(echoed, "forwarded before the echo");
                        prop_assert_eq!(before.client(), Some(src));
                        for k in 0..6 {
                            prop_assert!(q[k] >= c.limits[k].0 && q[k] <= c.limits[k].1);
                        }
                    }
                    Action::Acquire(_) => { let _ = s.on_lease(who % 2 == 0, ready(), now); }
                    _ => {}
                }
            }
            let _ = s.on_tick(now);
        }
    }
}
