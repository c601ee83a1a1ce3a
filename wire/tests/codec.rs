//! The codec: encode ∘ decode is the identity; every malformed or hostile payload is a
//! typed error, never a panic; messages are objects only, bounded, and no number travels
//! as `null`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use proptest::prelude::*;
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::{DecodeError, EncodeError, MAX_MESSAGE_BYTES, decode, encode};
use zenarm_wire::msg::*;

fn pose() -> impl Strategy<Value = PoseMsg> {
    (prop::array::uniform3(-2.0..2.0f64), prop::array::uniform6(-3.0..3.0f64)).prop_map(|(p, q)| {
        let t = zenarm_kinematics::Pose::new(nalgebra::Vector3::from(p), nalgebra::Vector3::new(q[0], q[1], q[2]));
        PoseMsg::from_pose(&t)
    })
}

const LEASE: &str = "00112233aabbccdd";

proptest! {
    #[test]
    fn ik_request_round_trips(p in pose(), current in prop::collection::vec(-3.0..3.0f64, 6), keep: bool, near: bool) {
        let m = IkRequest { v: VERSION, pose: p, current, options: IkOptionsMsg { keep_configuration: keep, nearest_reachable: near, ..Default::default() } };
        let back: IkRequest = decode(&encode(&m).unwrap()).unwrap();
        prop_assert_eq!(back, m);
    }

    #[test]
    fn pose_messages_round_trip_to_poses(p in pose()) {
        let t = p.to_pose().unwrap();
        let again = PoseMsg::from_pose(&t);
        for i in 0..3 { prop_assert!((again.position_m[i] - p.position_m[i]).abs() < 1e-15); }
        // q and −q are one rotation.
        let dot: f64 = (0..4).map(|i| again.quaternion_wxyz[i] * p.quaternion_wxyz[i]).sum();
        prop_assert!((dot.abs() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn commands_round_trip_through_their_verbs(
        on: bool, seq in 1u64..u64::MAX, target in prop::collection::vec(-3.0..3.0f64, 6),
        fraction in 0.001..1.0f64, p in pose(), speed in 0.1..2000.0f64,
    ) {
        for c in [
            Command::Power { on },
            Command::Home,
            Command::Mode { mode: if on { ModeMsg::T1 } else { ModeMsg::Auto } },
            Command::MoveJoint { target: target.clone(), speed_fraction: Some(fraction) },
            Command::MoveLinear { pose: p, speed_mm_s: speed },
            Command::SelectSolver { solver: "jacobian".into() },
            Command::Abort,
        ] {
            let r = CommandRequest::new(Some(LEASE), Some(seq), c);
            let back = CommandRequest::decode(r.command.verb(), &r.encode().unwrap()).unwrap();
            prop_assert_eq!(back, r);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        let _ = decode::<IkRequest>(&bytes);
        let _ = decode::<FkRequest>(&bytes);
        let _ = decode::<IkBatchRequest>(&bytes);
        let _ = decode::<LeaseRequest>(&bytes);
        let _ = decode::<StateMsg>(&bytes);
        for verb in VERBS {
            let _ = CommandRequest::decode(verb, &bytes);
        }
    }
}

#[test]
fn ik_reply_round_trips_from_a_real_solve() {
    use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
    let s = AnalyticSolver::new(presets::rx60()).unwrap();
    let q = [0.2, 0.3, 1.2, 0.1, 0.6, 0.0];
    let r = s.solve(&s.model().fk(&q).unwrap(), &q, &IkOptions::default());
    let m = IkReply::from_result(&r, 3.5);
    let back: IkReply = decode(&encode(&m).unwrap()).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.solutions.len(), 8);
    assert_eq!(back.status, IkStatusMsg::Exact);
}

#[test]
fn hostile_payloads_are_typed_errors() {
    assert!(matches!(decode::<IkRequest>(b""), Err(DecodeError::Malformed { .. })));
    assert!(matches!(decode::<IkRequest>(b"null"), Err(DecodeError::Malformed { .. })));
    assert!(matches!(decode::<IkRequest>(&[0xff, 0xfe, 0x00]), Err(DecodeError::Malformed { .. })));
    let big = vec![b' '; MAX_MESSAGE_BYTES + 1];
    assert!(matches!(decode::<IkBatchRequest>(&big), Err(DecodeError::TooLarge { .. })));
    // A command is small: its own limit, far below a batch's.
    let big = vec![b' '; zenarm_wire::limits::MAX_REQUEST_BYTES + 1];
    assert!(matches!(decode::<IkRequest>(&big), Err(DecodeError::TooLarge { .. })));
    // NaN has no JSON form: it is not encoded at all (the field is named) …
    let m = FkRequest { v: VERSION, joints: vec![f64::NAN; 6] };
    assert_eq!(encode(&m), Err(EncodeError::NotFinite { path: "joints[0]".into() }));
    // … and a null where a number goes is refused on decode.
    assert!(matches!(decode::<FkRequest>(br#"{"v":2,"joints":[null,0,0,0,0,0]}"#), Err(DecodeError::Malformed { .. })));
    // Nor does an optional number read as "not given": a null speed is refused, not defaulted.
    let e = CommandRequest::decode(
        "move_joint",
        format!(r#"{{"v":2,"lease":"{LEASE}","seq":1,"target":[0,0,0,0,0,0],"speed_fraction":null}}"#).as_bytes(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("null"), "{e}");
    let inf_ttl = LeaseRequest { ttl_ms: Some(f64::INFINITY), ..LeaseRequest::acquire("x", 500.0) };
    assert!(encode(&inf_ttl).is_err());
    assert!(decode::<LeaseRequest>(br#"{"v":2,"action":"acquire","client":"x","ttl_ms":null}"#).is_err());
    let opts = IkOptionsMsg { time_budget_ms: Some(f64::NAN), ..Default::default() };
    assert!(serde_json::from_slice::<IkOptionsMsg>(&serde_json::to_vec(&opts).unwrap()).is_err());
    // Absent, they are left out and come back absent; present, they come back as sent.
    let plain =
        CommandRequest::new(Some(LEASE), Some(3), Command::MoveJoint { target: vec![0.0; 6], speed_fraction: None });
    let text = String::from_utf8(plain.encode().unwrap()).unwrap();
    assert!(!text.contains("speed_fraction"), "{text}");
    assert_eq!(CommandRequest::decode("move_joint", text.as_bytes()).unwrap(), plain);
    assert_eq!(serde_json::from_slice::<IkOptionsMsg>(b"{}").unwrap(), IkOptionsMsg::default());
    // Wrong types and unknown fields name the field.
    let e =
        decode::<IkRequest>(br#"{"v":2,"pose":{"position_m":[0,0,0],"quaternion_wxyz":[1,0,0,0]},"current":"zero"}"#)
            .unwrap_err();
    assert!(e.to_string().contains("sequence") || e.to_string().contains("current"), "{e}");
    let e = decode::<IkRequest>(
        br#"{"v":2,"pose":{"position_m":[0,0,0],"quaternion_wxyz":[1,0,0,0],"euler":[0,0,0]},"current":[]}"#,
    )
    .unwrap_err();
    assert!(e.to_string().contains("euler"), "{e}");
    // Deep nesting is refused by the parser's recursion limit, not a stack overflow.
    let deep = "[".repeat(100_000);
    assert!(decode::<IkRequest>(deep.as_bytes()).is_err());
}

#[test]
fn messages_are_objects_never_positional_arrays() {
    // The issue's `cmd/power [1, L, false]` (power off by position): refused.
    let e = CommandRequest::decode("power", format!(r#"[2, "{LEASE}", 1, false]"#).as_bytes()).unwrap_err();
    assert!(e.to_string().contains("array"), "{e}");
    // Nested: a pose as a pair of arrays.
    let e = decode::<IkRequest>(br#"{"v":2,"pose":[[0.3,0,0.5],[1,0,0,0]],"current":[0,0,0,0,0,0]}"#).unwrap_err();
    assert!(e.to_string().contains("pose"), "{e}");
    let e = decode::<IkBatchRequest>(br#"{"v":2,"poses":[[[0.3,0,0.5],[1,0,0,0]]],"seed":[0,0,0,0,0,0]}"#).unwrap_err();
    assert!(e.to_string().contains("poses[0]"), "{e}");
    // Arrays where the message has arrays are of course fine.
    assert!(decode::<FkRequest>(br#"{"v":2,"joints":[0,0,0,0,0,0]}"#).is_ok());
}

#[test]
fn each_verb_takes_its_own_fields_only() {
    // The issue's `cmd/home {"v":1,"lease":…,"on":true}` was accepted and homed.
    for (verb, body) in [
        ("home", r#""on":true"#),
        ("power", r#""on":true,"mode":"t1""#),
        ("move_joint", r#""target":[0,0,0,0,0,0],"speed_mm_s":10"#),
        (
            "move_linear",
            r#""pose":{"position_m":[0.3,0,0.5],"quaternion_wxyz":[1,0,0,0]},"speed_mm_s":10,"target":[0,0,0,0,0,0]"#,
        ),
        ("stop", r#""solver":"analytic""#),
    ] {
        let text = format!(r#"{{"v":2,"lease":"{LEASE}","seq":1,{body}}}"#);
        let e = CommandRequest::decode(verb, text.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("unknown field"), "{verb}: {e}");
    }
    assert!(matches!(CommandRequest::decode("warp", b"{}"), Err(CommandDecodeError::UnknownVerb(_))));
}

#[test]
fn every_number_that_sizes_work_is_bounded_by_a_named_constant() {
    let at = |verb: &str, body: &str| {
        CommandRequest::decode(verb, format!(r#"{{"v":2,"lease":"{LEASE}","seq":1,{body}}}"#).as_bytes())
    };
    // The issue's 1e-20 speed fraction (which ran at full speed) and 1e-300.
    for f in ["1e-20", "1e-300", "0", "-1", "1.5"] {
        let e = at("move_joint", &format!(r#""target":[0,0,0,0,0,0],"speed_fraction":{f}"#)).unwrap_err();
        assert!(e.to_string().contains("MIN_SPEED_FRACTION"), "{f}: {e}");
    }
    let pose = r#"{"position_m":[0.3,0,0.5],"quaternion_wxyz":[1,0,0,0]}"#;
    for v in ["1e-12", "1e-300", "0", "2001"] {
        let e = at("move_linear", &format!(r#""pose":{pose},"speed_mm_s":{v}"#)).unwrap_err();
        assert!(e.to_string().contains("MIN_SPEED_MM_S"), "{v}: {e}");
    }
    // A coordinate of ±1e308.
    let e = at("move_linear", r#""pose":{"position_m":[1e308,0,0.5],"quaternion_wxyz":[1,0,0,0]},"speed_mm_s":10"#)
        .unwrap_err();
    assert!(e.to_string().contains("MAX_POSITION_M"), "{e}");
    // Batches by their count, typed `too-large`.
    let poses = vec![PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] }; MAX_BATCH + 1];
    let big = IkBatchRequest { v: VERSION, poses, seed: vec![0.0; 6], chain: true, options: IkOptionsMsg::default() };
    let e = decode::<IkBatchRequest>(&encode(&big).unwrap()).unwrap_err();
    assert!(matches!(&e, DecodeError::TooLarge { bound: "MAX_BATCH", .. }), "{e}");
    assert_eq!(ErrorCode::of(&e), ErrorCode::TooLarge);
    // The time budget of an iterative solve.
    let e = decode::<IkRequest>(
        format!(r#"{{"v":2,"pose":{pose},"current":[0,0,0,0,0,0],"options":{{"time_budget_ms":15000}}}}"#).as_bytes(),
    )
    .unwrap_err();
    assert!(matches!(&e, DecodeError::TooLarge { bound: "MAX_TIME_BUDGET_MS", .. }), "{e}");
    // Names: a 1 MB client name (echoed in every state message) is refused.
    let long = "x".repeat(1 << 20);
    let e =
        decode::<LeaseRequest>(format!(r#"{{"v":2,"action":"acquire","client":"{long}"}}"#).as_bytes()).unwrap_err();
    assert!(
        matches!(&e, DecodeError::TooLarge { bound: "MAX_NAME_BYTES", .. })
            || matches!(e, DecodeError::TooLarge { .. }),
        "{e}"
    );
    let name65 = "x".repeat(65);
    let e =
        decode::<LeaseRequest>(format!(r#"{{"v":2,"action":"acquire","client":"{name65}"}}"#).as_bytes()).unwrap_err();
    assert!(matches!(&e, DecodeError::TooLarge { bound: "MAX_NAME_BYTES", .. }), "{e}");
    // Lease ttl.
    let e = decode::<LeaseRequest>(br#"{"v":2,"action":"acquire","client":"x","ttl_ms":1e9}"#).unwrap_err();
    assert!(e.to_string().contains("MAX_LEASE_TTL_MS"), "{e}");
}

#[test]
fn lease_actions_take_their_own_fields() {
    assert!(decode::<LeaseRequest>(br#"{"v":2,"action":"acquire","client":"a"}"#).is_ok());
    // An acquire does not carry a lease id; a heartbeat does, and its seq, but no name.
    assert!(
        decode::<LeaseRequest>(format!(r#"{{"v":2,"action":"acquire","client":"a","lease":"{LEASE}"}}"#).as_bytes())
            .is_err()
    );
    assert!(
        decode::<LeaseRequest>(format!(r#"{{"v":2,"action":"heartbeat","lease":"{LEASE}","seq":1}}"#).as_bytes())
            .is_ok()
    );
    assert!(decode::<LeaseRequest>(format!(r#"{{"v":2,"action":"heartbeat","lease":"{LEASE}"}}"#).as_bytes()).is_err());
    assert!(
        decode::<LeaseRequest>(
            format!(r#"{{"v":2,"action":"heartbeat","lease":"{LEASE}","seq":1,"client":"a"}}"#).as_bytes()
        )
        .is_err()
    );
    // Lease ids are 16 hex digits, never a number.
    assert!(decode::<LeaseRequest>(br#"{"v":2,"action":"release","lease":1,"seq":1}"#).is_err());
    assert!(decode::<LeaseRequest>(br#"{"v":2,"action":"release","lease":"1","seq":1}"#).is_err());
}

#[test]
fn non_unit_quaternions_and_nan_positions_are_refused() {
    let p = PoseMsg { position_m: [0.0, 0.0, f64::INFINITY], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] };
    assert!(p.to_pose().is_err());
    let p = PoseMsg { position_m: [0.0; 3], quaternion_wxyz: [0.0; 4] };
    assert!(p.to_pose().is_err());
    let p = PoseMsg { position_m: [0.0; 3], quaternion_wxyz: [2.0, 0.0, 0.0, 0.0] };
    assert!(p.to_pose().is_err());
}

#[test]
fn an_infinite_distance_is_written_as_a_number() {
    // The issue's `distance_m` of a far pose was written as `null`.
    use zenarm_kinematics::ik::IkStatus;
    let m = IkStatusMsg::from_status(&IkStatus::Unreachable { distance: f64::INFINITY });
    let reply = IkBatchReply {
        v: VERSION,
        solver: "analytic".into(),
        results: vec![IkBatchItem { status: m, joints: None }],
        partial: false,
        time_us: 1.0,
    };
    let text = String::from_utf8(encode(&reply).unwrap()).unwrap();
    assert!(!text.contains("null,") && text.contains("\"distance_m\":1.7976931348623157e+308"), "{text}");
    assert_eq!(decode::<IkBatchReply>(text.as_bytes()).unwrap(), reply);
}

#[test]
fn an_ik_status_is_an_object_with_the_fields_of_its_kind_only() {
    use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
    let s = AnalyticSolver::new(presets::rx60()).unwrap();
    let q = [0.2, 0.3, 1.2, 0.1, 0.6, 0.0];
    let mut m = IkReply::from_result(&s.solve(&s.model().fk(&q).unwrap(), &q, &IkOptions::default()), 3.5);
    // Every kind round-trips.
    for status in [
        IkStatusMsg::Exact,
        IkStatusMsg::Approximate { position_error_m: 1e-4, orientation_error_rad: 2e-4 },
        IkStatusMsg::Unreachable { distance_m: 0.25 },
        IkStatusMsg::NoAdmissible { reason: zenarm_kinematics::ik::Rejection::JointLimits },
        IkStatusMsg::InvalidInput { message: "bad".into() },
    ] {
        m.status = status;
        let back: IkReply = decode(&encode(&m).unwrap()).unwrap();
        assert_eq!(back, m);
    }
    m.status = IkStatusMsg::Exact;
    let text = String::from_utf8(encode(&m).unwrap()).unwrap();
    assert!(text.contains(r#""status":{"kind":"exact"}"#), "{text}");
    // Positional, a field of another kind, a missing field: refused.
    for (bad, says) in [
        (r#""status":["exact"]"#, "status"),
        (r#""status":["approximate",0.1,0.2]"#, "status"),
        (r#""status":{"kind":"exact","distance_m":1.0}"#, "unknown field `distance_m`"),
        (r#""status":{"kind":"unreachable"}"#, "missing field `distance_m`"),
        (r#""status":{"kind":"approximate","position_error_m":null,"orientation_error_rad":0.1}"#, "null"),
    ] {
        let t = text.replace(r#""status":{"kind":"exact"}"#, bad);
        let e = decode::<IkReply>(t.as_bytes()).unwrap_err();
        assert!(e.to_string().contains(says), "{bad}: {e}");
    }
}

/// Issue 27: `null` was taken as "not given" outside the command verbs (IK `options.seed`,
/// `frame`, `weights`; `io/sim`'s `estop_pressed`; `teleop/twist`'s `joints_rad_s`, with
/// which a twist and a linear speed jogged the robot). In a request an optional field is
/// left out; a `null` in its place is malformed, naming the rule. Replies and the state
/// still carry `null` for "none".
#[test]
fn a_request_refuses_null_for_an_optional_field_and_a_reply_keeps_it() {
    let pose = r#"{"position_m": [0.35, 0.05, 0.35], "quaternion_wxyz": [0.0, 0.0, 1.0, 0.0]}"#;
    let ik = |options: &str| {
        format!(r#"{{"v": 2, "pose": {pose}, "current": [0, 0.5, 1.5, 0, 0.8, 0], "options": {options}}}"#)
    };
    assert!(decode::<IkRequest>(ik("{}").as_bytes()).is_ok());
    for o in [r#"{"seed": null}"#, r#"{"frame": null}"#, r#"{"weights": null}"#] {
        let e = decode::<IkRequest>(ik(o).as_bytes()).unwrap_err();
        assert!(
            matches!(&e, DecodeError::Malformed { message, .. } if message.contains("leave the field out")),
            "{o}: {e}"
        );
    }
    let e = decode::<SimIoRequest>(br#"{"v": 2, "estop_pressed": null}"#).unwrap_err();
    assert!(e.to_string().contains("leave the field out"), "{e}");
    assert!(decode::<SimIoRequest>(br#"{"v": 2}"#).is_ok(), "left out: nothing changes");
    // A pendant's hold of the enabling device: bounded, and only with "enabled".
    let io = |body: &str| decode::<SimIoRequest>(body.as_bytes());
    assert_eq!(io(r#"{"v": 2, "enabling": "enabled", "hold_ms": 600}"#).unwrap().hold_ms, Some(600));
    for (body, words) in [
        (r#"{"v": 2, "enabling": "enabled", "hold_ms": 49}"#, "MIN_ENABLING_HOLD_MS"),
        (r#"{"v": 2, "enabling": "enabled", "hold_ms": 5001}"#, "MAX_ENABLING_HOLD_MS"),
        (r#"{"v": 2, "enabling": "released", "hold_ms": 600}"#, "only with"),
        (r#"{"v": 2, "hold_ms": 600}"#, "only with"),
    ] {
        let e = io(body).unwrap_err();
        assert!(
            matches!(&e, DecodeError::Invalid { field, .. } if field == "hold_ms") && e.to_string().contains(words),
            "{body}: {e}"
        );
    }
    assert!(io(r#"{"v": 2, "enabling": "enabled", "hold_ms": 6e9}"#).is_err(), "beyond u32");
    let twist = |jog: &str| {
        format!(
            r#"{{"v": 2, "lease": "{LEASE}", "seq": 1, "linear_m_s": [0.05, 0, 0], "angular_rad_s": [0, 0, 0]{jog}}}"#
        )
    };
    assert!(decode::<TwistMsg>(twist("").as_bytes()).is_ok());
    assert!(decode::<TwistMsg>(twist(r#", "joints_rad_s": null"#).as_bytes()).is_err());
    // A reply's `null` is its "none": the controller's own encoding decodes.
    let r = CommandReply { v: VERSION, ok: true, code: None, message: None };
    let bytes = encode(&r).unwrap();
    assert!(String::from_utf8_lossy(&bytes).contains("null"));
    assert_eq!(decode::<CommandReply>(&bytes).unwrap(), r);
}
