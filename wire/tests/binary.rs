//! The binary batch layout (`codec::binary`): encode ∘ decode is the identity for every
//! request and reply the JSON codec carries (and JSON and binary decode to the same
//! message); arbitrary and mutated frames are typed errors, never a panic; every count is
//! refused over its bound or over the bytes left, before allocation; the frame ends where
//! its counts say; floats JSON cannot carry are refused both ways.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use proptest::prelude::*;
use zenarm_kinematics::ik::{IkOptions, IkSolver, Rejection, TargetFrame, analytic::AnalyticSolver};
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::binary::{REPLY_MAGIC, REQUEST_MAGIC, decode_binary, encode_binary};
use zenarm_wire::codec::{DecodeError, EncodeError, MAX_MESSAGE_BYTES, decode, encode};
use zenarm_wire::limits::MAX_BATCH;
use zenarm_wire::msg::*;

fn pose() -> impl Strategy<Value = PoseMsg> {
    (prop::array::uniform3(-2.0..2.0f64), prop::array::uniform3(-3.0..3.0f64)).prop_map(|(p, r)| {
        let t = zenarm_kinematics::Pose::new(nalgebra::Vector3::from(p), nalgebra::Vector3::from(r));
        PoseMsg::from_pose(&t)
    })
}

fn options() -> impl Strategy<Value = IkOptionsMsg> {
    (
        prop::option::of(prop::bool::ANY),
        any::<bool>(),
        any::<bool>(),
        prop::option::of(prop::collection::vec(0.0..10.0f64, 6)),
        prop::option::of(1e-9..1e-3f64),
        prop::option::of(1e-9..1e-3f64),
        prop::option::of(0.5..50.0f64),
        prop::option::of(any::<u64>()),
    )
        .prop_map(|(frame, keep, near, weights, pt, ot, budget, seed)| IkOptionsMsg {
            frame: frame.map(|tcp| if tcp { TargetFrame::Tcp } else { TargetFrame::Flange }),
            keep_configuration: keep,
            nearest_reachable: near,
            weights,
            position_tolerance_m: pt,
            orientation_tolerance_rad: ot,
            time_budget_ms: budget,
            seed,
        })
}

fn request() -> impl Strategy<Value = IkBatchRequest> {
    (prop::collection::vec(pose(), 0..40), prop::collection::vec(-3.0..3.0f64, 6), any::<bool>(), options())
        .prop_map(|(poses, seed, chain, options)| IkBatchRequest { v: VERSION, poses, seed, chain, options })
}

fn status() -> impl Strategy<Value = IkStatusMsg> {
    prop_oneof![
        Just(IkStatusMsg::Exact),
        (0.0..1.0f64, 0.0..3.0f64)
            .prop_map(|(p, o)| IkStatusMsg::Approximate { position_error_m: p, orientation_error_rad: o }),
        (0.0..1e300f64).prop_map(|d| IkStatusMsg::Unreachable { distance_m: d }),
        any::<bool>().prop_map(|c| IkStatusMsg::NoAdmissible {
            reason: if c { Rejection::Configuration } else { Rejection::JointLimits }
        }),
        "[a-zé ]{0,40}".prop_map(|m| IkStatusMsg::InvalidInput { message: m }),
    ]
}

fn reply() -> impl Strategy<Value = IkBatchReply> {
    (
        prop::collection::vec((status(), prop::option::of(prop::collection::vec(-7.0..7.0f64, 0..=6))), 0..40),
        any::<bool>(),
        0.0..1e6f64,
        "[a-z-]{1,20}",
    )
        .prop_map(|(items, partial, time_us, solver)| IkBatchReply {
            v: VERSION,
            solver,
            results: items.into_iter().map(|(status, joints)| IkBatchItem { status, joints }).collect(),
            partial,
            time_us,
        })
}

/// A frame changed at one place: a byte set, the frame cut, or bytes added.
fn mutated(frame: &[u8], at: usize, byte: u8, how: u8) -> Vec<u8> {
    let mut f = frame.to_vec();
    if f.is_empty() {
        return f;
    }
    let i = at % f.len();
    match how % 3 {
        0 => f[i] = byte,
        1 => f.truncate(i),
        _ => f.insert(i, byte),
    }
    f
}

proptest! {
    #[test]
    fn requests_round_trip_and_decode_as_their_json_does(m in request()) {
        let b = encode_binary(&m).unwrap();
        let back: IkBatchRequest = decode_binary(&b).unwrap();
        prop_assert_eq!(&back, &m);
        let j: IkBatchRequest = decode(&encode(&m).unwrap()).unwrap();
        prop_assert_eq!(j, back);
        // The bulk is 56 bytes a pose; JSON's text several times that.
        prop_assert!(b.len() <= 16 + 8 * 16 + 8 * 4 + 16 + 1 + 56 * m.poses.len());
    }

    #[test]
    fn replies_round_trip_and_decode_as_their_json_does(m in reply()) {
        let back: IkBatchReply = decode_binary(&encode_binary(&m).unwrap()).unwrap();
        prop_assert_eq!(&back, &m);
        let j: IkBatchReply = decode(&encode(&m).unwrap()).unwrap();
        prop_assert_eq!(j, back);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode_binary::<IkBatchRequest>(&bytes);
        let _ = decode_binary::<IkBatchReply>(&bytes);
    }

    /// The fuzz of the layout: a valid frame with one byte set, cut, or grown, anywhere —
    /// decoded without a panic to a typed error or to a message that passes its bounds
    /// (and then encodes back to a frame that decodes to it again).
    #[test]
    fn mutated_frames_are_typed_errors_or_valid_messages(
        req in request(), rep in reply(), at in any::<usize>(), byte in any::<u8>(), how in any::<u8>(),
    ) {
        let f = mutated(&encode_binary(&req).unwrap(), at, byte, how);
        if let Ok(m) = decode_binary::<IkBatchRequest>(&f) {
            let again: IkBatchRequest = decode_binary(&encode_binary(&m).unwrap()).unwrap();
            prop_assert_eq!(again, m);
        }
        let f = mutated(&encode_binary(&rep).unwrap(), at, byte, how);
        if let Ok(m) = decode_binary::<IkBatchReply>(&f) {
            let again: IkBatchReply = decode_binary(&encode_binary(&m).unwrap()).unwrap();
            prop_assert_eq!(again, m);
        }
    }
}

fn header(magic: [u8; 4], v: u32, n: u32) -> Vec<u8> {
    let mut b = magic.to_vec();
    b.extend_from_slice(&v.to_le_bytes());
    b.extend_from_slice(&n.to_le_bytes());
    b
}

#[test]
fn a_real_batch_round_trips_with_every_status_of_the_solver() {
    let s = AnalyticSolver::new(presets::rx60()).unwrap();
    let m = s.model().clone();
    let o = IkOptions { nearest_reachable: true, ..IkOptions::default() };
    let mut results = Vec::new();
    for (i, q) in [[0.2, 0.3, 1.2, 0.1, 0.6, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]].iter().enumerate() {
        let mut target = m.fk(q).unwrap();
        if i == 1 {
            target.translation.vector.x += 5.0; // far outside: approximate (nearest reachable)
        }
        let r = s.solve(&target, q, &o);
        results.push(IkBatchItem {
            status: IkStatusMsg::from_status(&r.status),
            joints: r.chosen_joints().map(<[f64]>::to_vec),
        });
    }
    let reply = IkBatchReply { v: VERSION, solver: "analytic".into(), results, partial: false, time_us: 3.5 };
    assert!(matches!(reply.results[1].status, IkStatusMsg::Approximate { .. }), "{:?}", reply.results[1]);
    let back: IkBatchReply = decode_binary(&encode_binary(&reply).unwrap()).unwrap();
    assert_eq!(back, reply);
}

#[test]
fn counts_are_refused_over_their_bound_or_the_bytes_left_before_allocation() {
    // Over MAX_BATCH: too large, by name.
    let mut b = header(REQUEST_MAGIC, VERSION, MAX_BATCH as u32 + 1);
    b.extend_from_slice(&[1, 0, 0, 0]);
    let e = decode_binary::<IkBatchRequest>(&b).unwrap_err();
    assert!(matches!(&e, DecodeError::TooLarge { bound: "MAX_BATCH", .. }), "{e}");
    assert!(e.to_string().contains("refused at byte 16"), "{e}"); // after the 16-byte header
    // Within the bound but more than the bytes left: malformed, saying where.
    let mut b = header(REQUEST_MAGIC, VERSION, 1000);
    b.extend_from_slice(&[1, 0, 0, 0]);
    b.extend_from_slice(&[0u8; 56]);
    let e = decode_binary::<IkBatchRequest>(&b).unwrap_err();
    assert!(matches!(&e, DecodeError::Malformed { .. }) && e.to_string().contains("1000 poses"), "{e}");
    // A reply claiming 4 billion results in 24 bytes.
    let mut b = header(REPLY_MAGIC, VERSION, u32::MAX);
    b.extend_from_slice(&[0, 0, 0, 0]);
    b.extend_from_slice(&1.0f64.to_le_bytes());
    assert!(matches!(decode_binary::<IkBatchReply>(&b), Err(DecodeError::TooLarge { bound: "MAX_BATCH", .. })));
    // Joints over MAX_JOINTS.
    let mut b = header(REQUEST_MAGIC, VERSION, 0);
    b.extend_from_slice(&[1, 0, 0, 200]);
    b.extend_from_slice(&vec![0u8; 200 * 8]);
    assert!(matches!(decode_binary::<IkBatchRequest>(&b), Err(DecodeError::TooLarge { bound: "MAX_JOINTS", .. })));
    // The payload itself over MAX_MESSAGE_BYTES.
    let big = vec![0u8; MAX_MESSAGE_BYTES + 1];
    assert!(matches!(decode_binary::<IkBatchRequest>(&big), Err(DecodeError::TooLarge { .. })));
}

#[test]
fn a_frame_ends_where_its_counts_say_and_starts_with_its_magic() {
    let r = IkBatchRequest {
        v: VERSION,
        poses: vec![PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] }],
        seed: vec![0.0; 6],
        chain: true,
        options: IkOptionsMsg::default(),
    };
    let mut b = encode_binary(&r).unwrap();
    b.push(0);
    let e = decode_binary::<IkBatchRequest>(&b).unwrap_err();
    assert!(e.to_string().contains("1 bytes after the end"), "{e}");
    b.pop();
    b.pop();
    assert!(matches!(decode_binary::<IkBatchRequest>(&b), Err(DecodeError::Malformed { .. })));
    // A JSON payload, or a reply where a request belongs: not this layout.
    let e = decode_binary::<IkBatchRequest>(&encode(&r).unwrap()).unwrap_err();
    assert!(e.to_string().contains("not a binary IkBatchRequest"), "{e}");
    let reply = IkBatchReply { v: VERSION, solver: "x".into(), results: vec![], partial: false, time_us: 0.0 };
    assert!(decode_binary::<IkBatchRequest>(&encode_binary(&reply).unwrap()).is_err());
    // Another version: refused as such.
    let mut other = r.clone();
    other.v = 9;
    let e = decode_binary::<IkBatchRequest>(&encode_binary(&other).unwrap()).unwrap_err();
    assert!(matches!(e, DecodeError::WrongVersion { got: 9, .. }), "{e}");
}

#[test]
fn non_finite_numbers_are_refused_both_ways_naming_the_field() {
    let mut r = IkBatchRequest {
        v: VERSION,
        poses: vec![PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] }; 3],
        seed: vec![0.0; 6],
        chain: true,
        options: IkOptionsMsg::default(),
    };
    r.poses[2].position_m[1] = f64::NAN;
    let e = encode_binary(&r).unwrap_err();
    assert_eq!(e, EncodeError::NotFinite { path: "poses[2].position_m[1]".into() });
    // Written by hand into a valid frame: refused on decode, by name.
    r.poses[2].position_m[1] = 0.0;
    let mut b = encode_binary(&r).unwrap();
    let at = 16 + 6 * 8 + 2 * 56 + 8; // poses[2].position_m[1]
    b[at..at + 8].copy_from_slice(&f64::INFINITY.to_le_bytes());
    let e = decode_binary::<IkBatchRequest>(&b).unwrap_err();
    assert!(matches!(&e, DecodeError::Invalid { field, .. } if field == "poses[2].position_m[1]"), "{e}");
    // The message's own bounds after the layout: a non-unit quaternion, as in JSON.
    r.poses[0].quaternion_wxyz = [2.0, 0.0, 0.0, 0.0];
    let e = decode_binary::<IkBatchRequest>(&encode_binary(&r).unwrap()).unwrap_err();
    assert_eq!(e, decode::<IkBatchRequest>(&encode(&r).unwrap()).unwrap_err());
}

#[test]
fn the_binary_batch_is_less_than_half_its_json() {
    let m = presets::rx60();
    let mut q = [0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let poses: Vec<PoseMsg> = (0..1000)
        .map(|_| {
            q[0] += 0.0002;
            PoseMsg::from_pose(&m.fk(&q).unwrap())
        })
        .collect();
    let r = IkBatchRequest { v: VERSION, poses, seed: q.to_vec(), chain: true, options: IkOptionsMsg::default() };
    let (bin, json) = (encode_binary(&r).unwrap().len(), encode(&r).unwrap().len());
    assert_eq!(bin, 16 + 48 + 56 * 1000);
    assert!(json > 2 * bin, "JSON {json} B, binary {bin} B");
}
