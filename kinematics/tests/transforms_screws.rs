//! Property tests of thesis sections 1.2 (transforms) and 1.3 (screws).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::f64::consts::PI;

use nalgebra::{Matrix4, Rotation3, Translation3, Unit, Vector3};
use proptest::prelude::*;
use zenarm_kinematics::rotation::skew;
use zenarm_kinematics::screw::*;
use zenarm_kinematics::transform::*;

const TOL: f64 = 1e-12;

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn unit_axis() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    vec3(1.0).prop_filter("non-zero", |v| v.norm() > 0.05).prop_map(Unit::new_normalize)
}

fn pose() -> impl Strategy<Value = Pose> {
    (vec3(2.0), unit_axis(), 0.0..PI)
        .prop_map(|(t, a, th)| Pose::from_parts(Translation3::from(t), Rotation3::from_axis_angle(&a, th)))
}

fn pose_diff(a: &Pose, b: &Pose) -> f64 {
    (a.to_homogeneous() - b.to_homogeneous()).abs().max()
}

/// The 4×4 matrix [𝒮]θ of se(3) (Lynch & Park eq. 3.85), for nalgebra's matrix exponential.
fn se3(s: &Twist, th: f64) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(skew(&s.omega) * th));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(s.v * th));
    m
}

proptest! {
    #[test]
    fn both_layouts_round_trip_and_compose_alike(a in pose(), b in pose()) {
        prop_assert!(pose_diff(&from_thesis_matrix(&to_thesis_matrix(&a)).unwrap(), &a) <= TOL);
        prop_assert!(pose_diff(&from_homogeneous(&to_homogeneous(&a)).unwrap(), &a) <= TOL);
        // The thesis's A₀² = A₁A₂ (eq. 1.67) in its own layout equals the usual product.
        let thesis = to_thesis_matrix(&a) * to_thesis_matrix(&b);
        prop_assert!((thesis - to_thesis_matrix(&compose(&a, &b))).abs().max() <= 1e-12);
        prop_assert!(pose_diff(&compose(&a, &b), &(a * b)) <= TOL);
    }

    #[test]
    fn fast_inverse_matches_general_inverse(a in pose()) {
        // eq. 1.66 against a general 4×4 inversion.
        let general = to_homogeneous(&a).try_inverse().unwrap();
        prop_assert!((to_homogeneous(&inverse(&a)) - general).abs().max() <= 1e-12);
        prop_assert!(pose_diff(&compose(&a, &inverse(&a)), &Pose::identity()) <= TOL);
        // eq. 1.65: the inverse is not the transpose (unless there is no translation).
        if a.translation.vector.norm() > 1e-3 {
            prop_assert!((to_homogeneous(&a).transpose() - general).abs().max() > 1e-6);
        }
    }

    #[test]
    fn exp6_matches_matrix_exponential(axis in unit_axis(), point in vec3(1.0), pitch in -0.5..0.5f64, th in -3.0..3.0f64) {
        let mut s = Twist::revolute(axis.into_inner(), point);
        s.v += axis.into_inner() * pitch;
        let reference = se3(&s, th).exp();
        prop_assert!((to_homogeneous(&exp6(&s, th)) - reference).abs().max() <= 1e-11);
    }

    #[test]
    fn prismatic_exp6_is_a_translation(axis in unit_axis(), d in -2.0..2.0f64) {
        let t = exp6(&Twist::prismatic(axis.into_inner()), d);
        prop_assert!((t.translation.vector - axis.into_inner() * d).norm() <= TOL);
        prop_assert!((se3(&Twist::prismatic(axis.into_inner()), d).exp() - to_homogeneous(&t)).abs().max() <= TOL);
    }

    #[test]
    fn log6_inverts_exp6(t in pose()) {
        let (s, th) = log6(&t).unwrap();
        prop_assert!(pose_diff(&exp6(&s, th), &t) <= 1e-11);
        prop_assert!((s.omega.norm() - 1.0).abs() <= TOL || s.omega.norm() == 0.0);
    }

    #[test]
    fn screw_parameters_recovered(axis in unit_axis(), point in vec3(1.0), pitch in -0.5..0.5f64, th in 1e-3..PI - 1e-3) {
        let d = axis.into_inner();
        let foot = point - d * d.dot(&point);
        let mut s = Twist::revolute(d, point);
        s.v += d * pitch;
        let t = exp6(&s, th);
        let ScrewMotion::Screw(p) = screw_parameters(&t) else { return Err(TestCaseError::fail("not a screw")) };
        prop_assert!((p.angle - th).abs() <= 1e-11);
        prop_assert!((p.axis.direction.into_inner() - d).norm() <= 1e-11);
        prop_assert!((p.pitch - pitch).abs() <= 1e-10);
        prop_assert!((p.foot_point - foot).norm() <= 1e-10);
        prop_assert!(p.foot_point.dot(&d).abs() <= 1e-10);
        // eq. 1.75 / 1.78: t = h φ d + (I − R) a, with the thesis's p = 2π h.
        let rebuilt = d * (p.lead_per_turn() * th / (2.0 * PI)) + (nalgebra::Matrix3::identity() - t.rotation.matrix()) * p.foot_point;
        prop_assert!((rebuilt - t.translation.vector).norm() <= 1e-11);
        // Plücker coordinates (eq. 1.76): q = a × d, whichever axis point a is used.
        let q_other = (p.foot_point + d * 0.7).cross(&d);
        prop_assert!((p.axis.moment - q_other).norm() <= 1e-11);
    }

    #[test]
    fn adjoint_maps_twists_between_frames(t in pose(), w in vec3(1.0), v in vec3(1.0)) {
        // 𝒱_a = Ad_T 𝒱_b: the velocity field of a twist, evaluated at a point, agrees in both frames.
        let sb = Twist::new(w, v);
        let sa = adjoint_apply(&t, &sb);
        let pb = Vector3::new(0.3, -0.2, 0.5);
        let pa = t.transform_point(&pb.into()).coords;
        let vel_b = sb.v + sb.omega.cross(&pb);
        let vel_a = sa.v + sa.omega.cross(&pa);
        prop_assert!((vel_a - t.rotation * vel_b).norm() <= 1e-12);
    }
}

#[test]
fn pure_translation_and_identity_screws() {
    assert_eq!(screw_parameters(&Pose::identity()), ScrewMotion::Identity);
    let ScrewMotion::Translation { direction, distance } = screw_parameters(&Pose::translation(0.0, 3.0, 4.0)) else {
        panic!("expected a translation")
    };
    assert!((distance - 5.0).abs() < TOL && (direction.into_inner() - Vector3::new(0.0, 0.6, 0.8)).norm() < TOL);
    assert!(log6(&Pose::identity()).is_none());
}

#[test]
fn malformed_matrices_are_rejected() {
    let mut m = Matrix4::identity();
    m[(0, 1)] = 0.3; // not orthonormal
    assert!(from_homogeneous(&m).is_err());
    assert!(from_homogeneous(&Matrix4::from_element(f64::NAN)).is_err());
    let mut a = to_thesis_matrix(&Pose::identity());
    a[(0, 2)] = 1.0;
    assert!(from_thesis_matrix(&a).is_err());
    assert!(PluckerLine::through(Vector3::zeros(), Vector3::zeros()).is_err());
}
