//! Forward kinematics against independent references: the thesis's DK listing
//! (Appendix A.3, in its own matrix layout and in millimetres), eq. 3.5, and the
//! agreement of standard DH, modified DH, POE, URDF and TOML models of one arm.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::f64::consts::PI;

use nalgebra::{Matrix4, Vector3};
use proptest::prelude::*;
use zenarm_kinematics::model::presets::{self, Convention};
use zenarm_kinematics::model::{RobotModel, file::ModelFile};
use zenarm_kinematics::transform::{Pose, from_thesis_matrix};
use zenarm_kinematics::{KinematicsError, rotation};

const RX60_URDF: &str = include_str!("../../models/rx60.urdf");
const RX60_TOML: &str = include_str!("../../models/rx60.toml");

fn joints6() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-PI..PI)
}

fn pose_diff(a: &Pose, b: &Pose) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = (a.rotation.matrix() - b.rotation.matrix()).abs().max();
    (dp, dr)
}

/// The listing's `DK(obj, u)`, transcribed matrix by matrix in the thesis layout
/// [[1, 0ᵀ], [t, R]] with the class's parameters in millimetres. Returns B{1..6}.
fn thesis_dk(u: &[f64; 6]) -> Vec<Matrix4<f64>> {
    let (a2, d1, d2, d4) = (290.0, 341.0, 49.0, 310.0);
    let mut b = Vec::new();
    let (c, s) = (u[0].cos(), u[0].sin());
    let b1 = Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, c, -s, 0.0, 0.0, s, c, 0.0, d1, 0.0, 0.0, 1.0);
    b.push(b1);
    let (c, s) = (u[1].cos(), u[1].sin());
    b.push(b[0] * Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, s, c, 0.0, d2, 0.0, 0.0, 1.0, 0.0, c, -s, 0.0));
    let (c, s) = (u[2].cos(), u[2].sin());
    b.push(b[1] * Matrix4::new(1.0, 0.0, 0.0, 0.0, a2, -s, -c, 0.0, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0, 1.0));
    let (c, s) = (u[3].cos(), u[3].sin());
    b.push(b[2] * Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, s, c, 0.0));
    let (c, s) = (u[4].cos(), u[4].sin());
    b.push(b[3] * Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0, 1.0, d4, -s, -c, 0.0));
    let (c, s) = (u[5].cos(), u[5].sin());
    b.push(b[4] * Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, s, c, 0.0));
    b
}

/// Millimetre thesis matrix → pose in metres.
fn thesis_to_pose(m: &Matrix4<f64>) -> Pose {
    let mut a = *m;
    for i in 1..4 {
        a[(i, 0)] /= 1000.0;
    }
    from_thesis_matrix(&a).unwrap()
}

fn all_rx60_models() -> Vec<(String, RobotModel)> {
    vec![
        ("dh".into(), presets::rx60_as(Convention::Dh)),
        ("modified-dh".into(), presets::rx60_as(Convention::ModifiedDh)),
        ("poe".into(), presets::rx60_as(Convention::Poe)),
        ("urdf".into(), RobotModel::from_urdf_str(RX60_URDF, None).unwrap()),
        ("toml".into(), RobotModel::from_toml_str(RX60_TOML).unwrap()),
    ]
}

#[test]
fn zero_pose_is_the_thesis_zero_pose() {
    for (name, m) in all_rx60_models() {
        let t = m.fk(&[0.0; 6]).unwrap();
        assert!((t.translation.vector - Vector3::new(0.0, 0.049, 0.941)).norm() <= 1e-15, "{name}");
        assert!((t.rotation.matrix() - nalgebra::Matrix3::identity()).abs().max() <= 1e-15, "{name}");
    }
}

proptest! {
    #[test]
    fn rx60_reproduces_the_thesis_dk_listing(q in joints6()) {
        let b = thesis_dk(&q);
        let reference = thesis_to_pose(&b[5]);
        for (name, m) in all_rx60_models() {
            let (dp, dr) = pose_diff(&m.fk(&q).unwrap(), &reference);
            prop_assert!(dp <= 1e-12 && dr <= 1e-12, "{}: {} m, {}", name, dp, dr);
        }
        // The link frames of the POE model are the listing's B{i}.
        let poe = presets::rx60_as(Convention::Poe).link_frames(&q).unwrap();
        // Those of the modified-DH model have the same axes; their origins lie on the
        // same joint axis (the listing puts frame 4 at the elbow, Craig's rule at the wrist).
        let mdh = presets::rx60_as(Convention::ModifiedDh).link_frames(&q).unwrap();
        for i in 0..6 {
            let t = thesis_to_pose(&b[i]);
            let (dp, dr) = pose_diff(&poe[i], &t);
            prop_assert!(dp <= 1e-12 && dr <= 1e-12, "POE frame {}", i + 1);
            let (_, dr) = pose_diff(&mdh[i], &t);
            let off = mdh[i].translation.vector - t.translation.vector;
            let z = t.rotation.matrix().column(2).into_owned();
            prop_assert!(dr <= 1e-12 && (off - z * z.dot(&off)).norm() <= 1e-12, "MDH frame {}", i + 1);
        }
    }

    #[test]
    fn rx60_wrist_position_is_eq_3_5(q in joints6()) {
        let (a2, d1, d2, d4) = (0.290, 0.341, 0.049, 0.310);
        let (c1, s1, c2, s2, c3, s3) = (q[0].cos(), q[0].sin(), q[1].cos(), q[1].sin(), q[2].cos(), q[2].sin());
        let c23 = (q[1] + q[2]).cos();
        let p = Vector3::new(
            d4 * (c1 * c2 * s3 + c1 * c3 * s2) - d2 * s1 + a2 * c1 * s2,
            d4 * (c2 * s1 * s3 + c3 * s1 * s2) + d2 * c1 + a2 * s1 * s2,
            d1 + d4 * c23 + a2 * c2,
        );
        let t = presets::rx60().fk(&q).unwrap();
        prop_assert!((t.translation.vector - p).norm() <= 1e-12);
    }

    #[test]
    fn the_three_conventions_agree_for_every_preset(q in joints6()) {
        for name in presets::NAMES {
            let dh = presets::by_name_as(name, Convention::Dh).unwrap().fk(&q).unwrap();
            for conv in [Convention::ModifiedDh, Convention::Poe] {
                let other = presets::by_name_as(name, conv).unwrap().fk(&q).unwrap();
                let (dp, dr) = pose_diff(&dh, &other);
                prop_assert!(dp <= 1e-12 && dr <= 1e-12, "{} {:?}: {} m", name, conv, dp);
            }
        }
    }

    #[test]
    fn fk_results_are_rotations(q in joints6()) {
        for f in presets::rx60().link_frames(&q).unwrap() {
            let r = f.rotation.matrix();
            prop_assert!((r * r.transpose() - nalgebra::Matrix3::identity()).abs().max() <= 1e-12);
        }
    }

    #[test]
    fn toml_round_trip_keeps_fk(q in joints6()) {
        for conv in [Convention::Dh, Convention::ModifiedDh, Convention::Poe] {
            let m = presets::puma560_as(conv).with_tool(Pose::new(Vector3::new(0.0, 0.01, 0.1), Vector3::new(0.0, 0.3, 0.0)));
            let back = RobotModel::from_toml_str(&m.to_toml_string().unwrap()).unwrap();
            let (dp, dr) = pose_diff(&m.fk_tcp(&q).unwrap(), &back.fk_tcp(&q).unwrap());
            prop_assert!(dp <= 1e-12 && dr <= 1e-12, "{:?}", conv);
        }
    }
}

#[test]
fn urdf_limits_are_the_presets_limits() {
    let u = RobotModel::from_urdf_str(RX60_URDF, None).unwrap();
    for (a, b) in u.joints().iter().zip(presets::rx60().joints()) {
        assert!((a.limits.min - b.limits.min).abs() < 1e-9 && (a.limits.max - b.limits.max).abs() < 1e-9, "{}", a.name);
        assert!((a.limits.max_speed - b.limits.max_speed).abs() < 1e-9);
    }
}

#[test]
fn base_and_tool_frames_compose() {
    let base = Pose::new(Vector3::new(1.0, 2.0, 0.5), Vector3::new(0.0, 0.0, 0.7));
    let tool = Pose::new(Vector3::new(0.0, 0.0, 0.065), Vector3::new(0.1, 0.0, 0.0));
    let m = presets::rx60().with_base(base).with_tool(tool);
    let q = [0.3, -0.2, 0.9, 0.1, 0.4, -0.5];
    let expect = base * presets::rx60().fk(&q).unwrap() * tool;
    let (dp, dr) = pose_diff(&m.fk_tcp(&q).unwrap(), &expect);
    assert!(dp <= 1e-15 && dr <= 1e-15);
}

#[test]
fn bad_joint_input_is_a_typed_error() {
    let m = presets::rx60();
    assert_eq!(m.fk(&[0.0; 5]).unwrap_err(), KinematicsError::JointCount { expected: 6, got: 5 });
    assert!(matches!(m.fk(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), Err(KinematicsError::NotFinite { .. })));
    assert!(matches!(m.jacobian_geometric(&[f64::INFINITY; 6]), Err(KinematicsError::NotFinite { .. })));
    assert!(m.link_frames(&[0.0; 7]).is_err());
}

#[test]
fn malformed_toml_names_the_field() {
    let unknown = RX60_TOML.replacen("alpha_deg", "alhpa_deg", 1);
    let e = RobotModel::from_toml_str(&unknown).unwrap_err().to_string();
    assert!(e.contains("alhpa_deg") && e.contains("line"), "{e}");

    let syntax = RX60_TOML.replacen("d_m = 0.341", "d_m = 0.341.2", 1);
    assert!(matches!(RobotModel::from_toml_str(&syntax), Err(KinematicsError::ModelFile { .. })));

    let wrong_type = RX60_TOML.replacen("min_deg = -160.0", "min_deg = \"low\"", 1);
    let e = RobotModel::from_toml_str(&wrong_type).unwrap_err().to_string();
    assert!(e.contains("min_deg"), "{e}");

    let mut f = ModelFile::parse(RX60_TOML).unwrap();
    f.joints[2].max_deg = Some(-200.0);
    let e = f.build().unwrap_err();
    assert!(matches!(&e, KinematicsError::InvalidModel { field, .. } if field.starts_with("joints[2]")), "{e}");

    let mut f = ModelFile::parse(RX60_TOML).unwrap();
    f.joints[0].max_speed_deg_s = None;
    let e = f.build().unwrap_err();
    assert!(matches!(&e, KinematicsError::InvalidModel { field, .. } if field == "joints[0].max_speed_deg_s"), "{e}");

    let mut f = ModelFile::parse(RX60_TOML).unwrap();
    f.joints.pop();
    assert!(matches!(f.build(), Err(KinematicsError::InvalidModel { field, .. }) if field == "joints"));

    let mut f = ModelFile::parse(RX60_TOML).unwrap();
    f.chain.links[1].a_m = f64::NAN;
    assert!(matches!(f.build(), Err(KinematicsError::InvalidModel { field, .. }) if field == "chain.links[1]"));
}

#[test]
fn malformed_urdf_is_a_typed_error() {
    for bad in [
        "",
        "<robot",
        "<robot name='r'><link name='a'/></robot>",
        &RX60_URDF.replace("<axis xyz=\"0 1 0\"/>", "<axis xyz=\"0 0 0\"/>"),
        &RX60_URDF.replace("type=\"revolute\"", "type=\"floating\""),
        &RX60_URDF.replace("velocity=", "vlcty="),
    ] {
        match RobotModel::from_urdf_str(bad, None) {
            Err(KinematicsError::Urdf { .. }) => {}
            other => panic!("expected a URDF error, got {other:?}"),
        }
    }
    assert!(RobotModel::from_urdf_str(RX60_URDF, Some("no_such_link")).is_err());
    // A tip in the middle of the chain gives a shorter arm.
    assert_eq!(RobotModel::from_urdf_str(RX60_URDF, Some("link_3")).unwrap().dof(), 3);
}

/// The URDF specification lets a continuous joint leave out `<limit>`: the model loads,
/// the joint's range is unbounded and its speed not given (+∞); FK is the same as with the
/// limit given.
#[test]
fn a_continuous_joint_without_a_limit_is_valid_urdf() {
    let text =
        RX60_URDF.replace(r#"<joint name="J6" type="revolute">"#, r#"<joint name="J6" type="continuous">"#).replace(
            r#"<limit lower="-4.712388980385" upper="4.712388980385" effort="100" velocity="12.217304763960"/>"#,
            "",
        );
    assert_eq!(text.matches("<limit").count() + 1, RX60_URDF.matches("<limit").count(), "the test removed J6's limit");
    let m = RobotModel::from_urdf_str(&text, None).unwrap();
    let j6 = &m.joints()[5];
    assert!(j6.limits.min == f64::NEG_INFINITY && j6.limits.max == f64::INFINITY, "{j6:?}");
    assert_eq!(j6.limits.max_speed, f64::INFINITY);
    let full = RobotModel::from_urdf_str(RX60_URDF, None).unwrap();
    let q = [0.1, 0.2, 0.3, 0.4, 0.5, 7.0];
    let (dp, dr) = zenarm_kinematics::transform::pose_distance(&m.fk(&q).unwrap(), &full.fk(&q).unwrap());
    assert!(dp < 1e-15 && dr < 1e-15);
    // A revolute joint still needs its limit (the specification requires it).
    let revolute = RX60_URDF.replacen(
        r#"<limit lower="-4.712388980385" upper="4.712388980385" effort="100" velocity="12.217304763960"/>"#,
        "",
        1,
    );
    assert!(matches!(RobotModel::from_urdf_str(&revolute, None), Err(KinematicsError::Urdf { .. })));
}

#[test]
fn rpy_of_model_frames_is_urdf_convention() {
    // URDF rpy: R = R_z(y) R_y(p) R_x(r) — check one origin with all three angles.
    let urdf = r#"<robot name="r"><link name="a"/><link name="b"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0 0 0" rpy="0.1 0.2 0.3"/><axis xyz="1 0 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    let m = RobotModel::from_urdf_str(urdf, None).unwrap();
    let expect = rotation::rot_z(0.3) * rotation::rot_y(0.2) * rotation::rot_x(0.1);
    assert!((m.fk(&[0.0]).unwrap().rotation.matrix() - expect.matrix()).abs().max() < 1e-15);
}
