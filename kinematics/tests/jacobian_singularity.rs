//! Jacobians against finite differences of FK; singularity distances against the
//! RX60's closed-form identities; the workspace against FK.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::f64::consts::PI;

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use zenarm_kinematics::model::presets::{self, Convention};
use zenarm_kinematics::rotation::rotation_to_axis_angle;
use zenarm_kinematics::screw::adjoint;
use zenarm_kinematics::singularity::{SingularityKind, SingularityThresholds};
use zenarm_kinematics::structure::ArmStructure;
use zenarm_kinematics::transform::{Pose, inverse};
use zenarm_kinematics::workspace::{Region, Workspace};
use zenarm_kinematics::{RobotModel, model::RobotModel as _M};

const H: f64 = 1e-6;

fn joints6() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-PI..PI)
}

fn models() -> Vec<RobotModel> {
    let base = Pose::new(Vector3::new(0.2, -0.1, 0.3), Vector3::new(0.1, 0.2, -0.3));
    let tool = Pose::new(Vector3::new(0.01, 0.02, 0.065), Vector3::new(0.0, 0.4, 0.0));
    let mut v = Vec::new();
    for c in [Convention::Dh, Convention::ModifiedDh, Convention::Poe] {
        v.push(presets::rx60_as(c).with_base(base).with_tool(tool));
        v.push(presets::puma560_as(c));
    }
    v
}

/// Rotation vector of R: axis · angle.
fn rotvec(r: &nalgebra::Rotation3<f64>) -> Vector3<f64> {
    let a = rotation_to_axis_angle(r).first;
    a.axis.into_inner() * a.angle
}

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn geometric_jacobian_matches_finite_differences(q in joints6()) {
        for m in models() {
            let j = m.jacobian_geometric(&q).unwrap();
            for i in 0..6 {
                let (mut qp, mut qm) = (q, q);
                qp[i] += H;
                qm[i] -= H;
                let (tp, tm) = (m.fk_tcp(&qp).unwrap(), m.fk_tcp(&qm).unwrap());
                let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * H);
                let dw = rotvec(&(tp.rotation * tm.rotation.inverse())) / (2.0 * H);
                let col = j.column(i);
                prop_assert!((col.fixed_rows::<3>(0) - dp).norm() <= 1e-6, "{} linear col {}", m.name(), i);
                prop_assert!((col.fixed_rows::<3>(3) - dw).norm() <= 1e-6, "{} angular col {}", m.name(), i);
            }
        }
    }

    #[test]
    fn space_and_body_jacobians_match_finite_differences(q in joints6()) {
        for m in models() {
            let (js, jb) = (m.jacobian_space(&q).unwrap(), m.jacobian_body(&q).unwrap());
            let t = m.fk_tcp(&q).unwrap();
            for i in 0..6 {
                let (mut qp, mut qm) = (q, q);
                qp[i] += H;
                qm[i] -= H;
                let (tp, tm) = (m.fk_tcp(&qp).unwrap().to_homogeneous(), m.fk_tcp(&qm).unwrap().to_homogeneous());
                let tdot = (tp - tm) / (2.0 * H);
                // [𝒱_s] = Ṫ T⁻¹, [𝒱_b] = T⁻¹ Ṫ  (Lynch & Park eq. 3.70, 3.75)
                let vs = tdot * inverse(&t).to_homogeneous();
                let vb = inverse(&t).to_homogeneous() * tdot;
                let w_s = vee(&vs.fixed_view::<3, 3>(0, 0).into_owned());
                let v_s: Vector3<f64> = vs.fixed_view::<3, 1>(0, 3).into_owned();
                let w_b = vee(&vb.fixed_view::<3, 3>(0, 0).into_owned());
                let v_b: Vector3<f64> = vb.fixed_view::<3, 1>(0, 3).into_owned();
                prop_assert!((js.column(i).fixed_rows::<3>(0) - w_s).norm() <= 1e-6);
                prop_assert!((js.column(i).fixed_rows::<3>(3) - v_s).norm() <= 1e-6);
                prop_assert!((jb.column(i).fixed_rows::<3>(0) - w_b).norm() <= 1e-6);
                prop_assert!((jb.column(i).fixed_rows::<3>(3) - v_b).norm() <= 1e-6);
            }
            prop_assert!((adjoint(&t) * &jb - &js).abs().max() <= 1e-12);
        }
    }

    #[test]
    fn manipulability_is_abs_det_for_six_joints(q in joints6()) {
        let m = presets::rx60();
        let j = m.jacobian_geometric(&q).unwrap();
        let det = nalgebra::Matrix6::from_iterator(j.iter().copied()).determinant().abs();
        prop_assert!((m.manipulability(&q).unwrap() - det).abs() <= 1e-12 * (1.0 + det));
    }

    #[test]
    fn rx60_singularity_distances_are_the_closed_form_ones(q in joints6()) {
        // wrist = |sin θ5|, elbow = |sin θ3| (upper arm along θ2, forearm along θ2+θ3),
        // shoulder = |a2 s2 + d4 s23| (the in-plane reach of eq. 3.5).
        for c in [Convention::Dh, Convention::ModifiedDh, Convention::Poe] {
            let r = presets::rx60_as(c).singularities(&q, &SingularityThresholds::default()).unwrap();
            prop_assert!((r.wrist - q[4].sin().abs()).abs() <= 1e-12);
            prop_assert!((r.elbow - q[2].sin().abs()).abs() <= 1e-12);
            let reach = (0.290 * q[1].sin() + 0.310 * (q[1] + q[2]).sin()).abs();
            prop_assert!((r.shoulder_m - reach).abs() <= 1e-12);
        }
    }

    #[test]
    fn every_fk_wrist_centre_is_in_the_workspace(q in joints6()) {
        for name in ["rx60", "rx60l", "puma560"] {
            let m = presets::by_name(name).unwrap();
            let w = Workspace::of(&m).unwrap();
            let wc = ArmStructure::detect(&m).unwrap().wrist_centre(&m.fk(&q).unwrap());
            let outside = matches!(w.classify(&wc, 1e-9).unwrap(), Region::Outside { .. });
            prop_assert!(!outside, "{}", name);
        }
    }

    #[test]
    fn outside_points_have_the_right_distance(dir in prop::array::uniform3(-1.0..1.0f64), extra in 1e-4..1.0f64) {
        let w = Workspace::of(&presets::rx60()).unwrap();
        let d = Vector3::from(dir);
        prop_assume!(d.norm() > 0.1);
        // A point beyond the outer sphere, radially out from the shoulder…
        let p = w.centre + d.normalize() * (w.outer_radius + extra);
        let rho = (p - w.centre - w.axis * w.axis.dot(&(p - w.centre))).norm();
        // …and whose radial projection onto the sphere is outside the cylinder too
        // (otherwise the nearest reachable point is on the sphere–cylinder rim, farther away).
        prop_assume!(rho * w.outer_radius / (w.outer_radius + extra) > w.cylinder_radius + 1e-3);
        let Region::Outside { distance } = w.classify(&p, 1e-9).unwrap() else { return Err(TestCaseError::fail("not outside")) };
        prop_assert!((distance - extra).abs() <= 1e-12);
        let n = w.nearest_reachable(&p).unwrap();
        prop_assert!(((n - p).norm() - extra).abs() <= 1e-12);
        let outside = matches!(w.classify(&n, 1e-9).unwrap(), Region::Outside { .. });
        prop_assert!(!outside);
    }
}

#[test]
fn stretched_arm_lies_on_the_outer_sphere() {
    let m = presets::rx60();
    let w = Workspace::of(&m).unwrap();
    let s = ArmStructure::detect(&m).unwrap();
    for q in [[0.3, 0.5, 0.0, 0.0, 0.4, 0.0], [-1.0, -1.2, 0.0, 1.0, 0.2, 0.0]] {
        let wc = s.wrist_centre(&m.fk(&q).unwrap());
        let Region::OnBorder(b) = w.classify(&wc, 1e-9).unwrap() else { panic!("{q:?}") };
        assert!(b.outer_sphere && !b.inner_cylinder);
        let r = m.singularities(&q, &SingularityThresholds::default()).unwrap();
        assert!(r.kinds.contains(&SingularityKind::Elbow));
    }
    // Inside the forbidden cylinder: outside, at the right distance.
    let p = Vector3::new(0.0, 0.02, 0.5);
    let Region::Outside { distance } = w.classify(&p, 1e-9).unwrap() else { panic!() };
    assert!((distance - (0.049 - 0.02)).abs() < 1e-12);
}

#[test]
fn structure_detection_refuses_other_arms() {
    let urdf = r#"<robot name="planar"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    let m = <_M>::from_urdf_str(urdf, None).unwrap();
    assert!(ArmStructure::detect(&m).is_err());
    assert!(m.singularities(&[0.0, 0.0], &SingularityThresholds::default()).is_err());
    // The generic measure still works.
    assert!(m.min_singular_value(&[0.0, 0.5]).unwrap() > 0.0);
}

#[test]
fn outside_above_the_cylinder_is_farther_than_radially() {
    // The case proptest found: nearly straight up, 0.89 m past the sphere. The radial
    // projection lies inside the forbidden cylinder, so the nearest point is on the rim.
    let w = Workspace::of(&presets::rx60()).unwrap();
    let d = Vector3::new(0.0, -0.04227909758687567, 0.926589209465648).normalize();
    let extra = 0.8948089940890317;
    let p = w.centre + d * (w.outer_radius + extra);
    let Region::Outside { distance } = w.classify(&p, 1e-9).unwrap() else { panic!() };
    assert!(distance > extra);
    let n = w.nearest_reachable(&p).unwrap();
    assert!(((n - p).norm() - distance).abs() < 1e-12);
    let rho = (n - w.centre - w.axis * w.axis.dot(&(n - w.centre))).norm();
    assert!((rho - w.cylinder_radius).abs() < 1e-12 && ((n - w.centre).norm() - w.outer_radius).abs() < 1e-12);
}
