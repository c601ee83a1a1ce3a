//! The codec: encode ∘ decode is the identity; every malformed or hostile payload is a
//! typed error, never a panic.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use proptest::prelude::*;
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::{DecodeError, MAX_MESSAGE_BYTES, decode, encode};
use zenarm_wire::msg::*;

fn pose() -> impl Strategy<Value = PoseMsg> {
    (prop::array::uniform3(-2.0..2.0f64), prop::array::uniform6(-3.0..3.0f64)).prop_map(|(p, q)| {
        let t = zenarm_kinematics::Pose::new(nalgebra::Vector3::from(p), nalgebra::Vector3::new(q[0], q[1], q[2]));
        PoseMsg::from_pose(&t)
    })
}

proptest! {
    #[test]
    fn ik_request_round_trips(p in pose(), current in prop::collection::vec(-3.0..3.0f64, 6), keep: bool, near: bool) {
        let m = IkRequest { v: VERSION, pose: p, current, options: IkOptionsMsg { keep_configuration: keep, nearest_reachable: near, ..Default::default() } };
        let back: IkRequest = decode(&encode(&m)).unwrap();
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
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        let _ = decode::<IkRequest>(&bytes);
        let _ = decode::<FkRequest>(&bytes);
        let _ = decode::<IkBatchRequest>(&bytes);
    }
}

#[test]
fn ik_reply_round_trips_from_a_real_solve() {
    use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
    let s = AnalyticSolver::new(presets::rx60()).unwrap();
    let q = [0.2, 0.3, 1.2, 0.1, 0.6, 0.0];
    let r = s.solve(&s.model().fk(&q).unwrap(), &q, &IkOptions::default());
    let m = IkReply::from_result(&r, 3.5);
    let back: IkReply = decode(&encode(&m)).unwrap();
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
    assert!(matches!(decode::<IkRequest>(&big), Err(DecodeError::TooLarge { .. })));
    // NaN has no JSON form: encoded as null, refused on decode.
    let m = FkRequest { v: VERSION, joints: vec![f64::NAN; 6] };
    assert!(matches!(decode::<FkRequest>(&encode(&m)), Err(DecodeError::Malformed { .. })));
    // Nor does an optional number read as "not given": a NaN speed is refused, not defaulted.
    let nan_speed = CommandRequest { speed_fraction: Some(f64::NAN), ..Default::default() };
    let e = decode::<CommandRequest>(&encode(&nan_speed)).unwrap_err();
    assert!(e.to_string().contains("null"), "{e}");
    let inf_ttl = LeaseRequest {
        v: VERSION,
        action: LeaseAction::Acquire,
        client: "x".into(),
        lease: None,
        ttl_ms: Some(f64::INFINITY),
    };
    assert!(decode::<LeaseRequest>(&encode(&inf_ttl)).is_err());
    let opts = IkOptionsMsg { time_budget_ms: Some(f64::NAN), ..Default::default() };
    assert!(serde_json::from_slice::<IkOptionsMsg>(&serde_json::to_vec(&opts).unwrap()).is_err());
    // Absent, they are left out and come back absent; present, they come back as sent.
    let plain = CommandRequest { speed_mm_s: Some(250.0), ..Default::default() };
    let text = String::from_utf8(encode(&plain)).unwrap();
    assert!(!text.contains("speed_fraction") && text.contains("\"speed_mm_s\":250.0"), "{text}");
    assert_eq!(decode::<CommandRequest>(text.as_bytes()).unwrap(), plain);
    assert_eq!(serde_json::from_slice::<IkOptionsMsg>(b"{}").unwrap(), IkOptionsMsg::default());
    // Wrong types and unknown fields name the field.
    let e =
        decode::<IkRequest>(br#"{"v":1,"pose":{"position_m":[0,0,0],"quaternion_wxyz":[1,0,0,0]},"current":"zero"}"#)
            .unwrap_err();
    assert!(e.to_string().contains("sequence") || e.to_string().contains("current"), "{e}");
    let e = decode::<IkRequest>(
        br#"{"v":1,"pose":{"position_m":[0,0,0],"quaternion_wxyz":[1,0,0,0],"euler":[0,0,0]},"current":[]}"#,
    )
    .unwrap_err();
    assert!(e.to_string().contains("euler"), "{e}");
    // Deep nesting is refused by the parser's recursion limit, not a stack overflow.
    let deep = "[".repeat(100_000);
    assert!(decode::<IkRequest>(deep.as_bytes()).is_err());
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
