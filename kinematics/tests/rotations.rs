//! Property tests of thesis section 1.1 against nalgebra and textbook identities,
//! and tests that would catch each wrong formula of the errata.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::f64::consts::{FRAC_PI_2, PI};

use approx::assert_relative_eq;
use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;
use zenarm_kinematics::rotation::*;

const TOL: f64 = 1e-12;

fn angle() -> impl Strategy<Value = f64> {
    -PI..PI
}

fn unit_axis() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-zero", |(x, y, z)| (x * x + y * y + z * z) > 1e-3)
        .prop_map(|(x, y, z)| Unit::new_normalize(Vector3::new(x, y, z)))
}

fn rotation() -> impl Strategy<Value = Rotation3<f64>> {
    (unit_axis(), 0.0..PI).prop_map(|(a, t)| Rotation3::from_axis_angle(&a, t))
}

fn max_diff(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    (a.matrix() - b.matrix()).abs().max()
}

fn orthonormal(r: &Rotation3<f64>) -> f64 {
    (r.matrix() * r.matrix().transpose() - Matrix3::identity()).abs().max()
}

proptest! {
    #[test]
    fn elementary_rotations_match_nalgebra(a in angle()) {
        prop_assert!(max_diff(&rot_x(a), &Rotation3::from_axis_angle(&Vector3::x_axis(), a)) <= TOL);
        prop_assert!(max_diff(&rot_y(a), &Rotation3::from_axis_angle(&Vector3::y_axis(), a)) <= TOL);
        prop_assert!(max_diff(&rot_z(a), &Rotation3::from_axis_angle(&Vector3::z_axis(), a)) <= TOL);
        for r in [rot_x(a), rot_y(a), rot_z(a)] {
            prop_assert!(orthonormal(&r) <= TOL);
            prop_assert!((r.matrix().determinant() - 1.0).abs() <= TOL);
        }
    }

    #[test]
    fn elementary_rotation_identities(a in angle(), b in angle()) {
        // eq. 1.17: R(−φ) = R(φ)ᵀ; eq. 1.18: R(α) R(β) = R(α + β).
        for f in [rot_x, rot_y, rot_z] {
            prop_assert!((f(-a).matrix() - f(a).matrix().transpose()).abs().max() <= TOL);
            prop_assert!(max_diff(&(f(a) * f(b)), &f(a + b)) <= TOL);
        }
    }

    #[test]
    fn euler_zyx_round_trip(al in angle(), be in -FRAC_PI_2 + 1e-3..FRAC_PI_2 - 1e-3, ga in angle()) {
        let r = euler_zyx_to_rotation(EulerZyx { alpha: al, beta: be, gamma: ga });
        prop_assert!(max_diff(&r, &(rot_z(al) * rot_y(be) * rot_x(ga))) <= TOL);
        prop_assert!(orthonormal(&r) <= TOL);
        let b = rotation_to_euler_zyx(&r);
        prop_assert!(!b.singular);
        prop_assert!((b.first.alpha - al).abs() <= 1e-10 && (b.first.beta - be).abs() <= 1e-10 && (b.first.gamma - ga).abs() <= 1e-10);
        prop_assert!(max_diff(&euler_zyx_to_rotation(b.first), &r) <= TOL);
        prop_assert!(max_diff(&euler_zyx_to_rotation(b.second), &r) <= TOL);
        // The second branch has cos β < 0.
        prop_assert!(b.second.beta.cos() < 0.0);
    }

    #[test]
    fn rpy_matches_nalgebra(r in rotation()) {
        let b = rotation_to_rpy(&r);
        let (roll, pitch, yaw) = r.euler_angles();
        prop_assert!((b.first.roll - roll).abs() <= 1e-10 && (b.first.pitch - pitch).abs() <= 1e-10 && (b.first.yaw - yaw).abs() <= 1e-10);
        prop_assert!(max_diff(&rpy_to_rotation(b.first), &Rotation3::from_euler_angles(roll, pitch, yaw)) <= TOL);
        prop_assert!(max_diff(&rpy_to_rotation(b.second), &r) <= TOL);
    }

    #[test]
    fn euler_zyz_round_trip(ph in angle(), th in 1e-3..PI - 1e-3, ps in angle()) {
        let r = euler_zyz_to_rotation(EulerZyz { phi: ph, theta: th, psi: ps });
        prop_assert!(max_diff(&r, &(rot_z(ph) * rot_y(th) * rot_z(ps))) <= TOL);
        let b = rotation_to_euler_zyz(&r);
        prop_assert!((b.first.phi - ph).abs() <= 1e-10 && (b.first.theta - th).abs() <= 1e-10 && (b.first.psi - ps).abs() <= 1e-10);
        prop_assert!(b.second.theta < 0.0);
        prop_assert!(max_diff(&euler_zyz_to_rotation(b.second), &r) <= TOL);
        // Branch 2 is (φ + π, −θ, ψ + π).
        prop_assert!(wrap_angle(b.second.phi - ph - PI).abs() <= 1e-10);
        prop_assert!(wrap_angle(b.second.psi - ps - PI).abs() <= 1e-10);
    }

    #[test]
    fn axis_angle_matches_nalgebra(axis in unit_axis(), th in 1e-6..PI) {
        let r = axis_angle_to_rotation(AxisAngle { axis, angle: th });
        prop_assert!(max_diff(&r, &Rotation3::from_axis_angle(&axis, th)) <= TOL);
        let b = rotation_to_axis_angle(&r);
        prop_assert!((b.first.angle - th).abs() <= 1e-12);
        prop_assert!((b.first.axis.into_inner() - axis.into_inner()).norm() <= 1e-9 || th > PI - 1e-6);
        prop_assert!(max_diff(&axis_angle_to_rotation(b.first), &r) <= TOL);
        prop_assert!(max_diff(&axis_angle_to_rotation(b.second), &r) <= TOL);
        // eq. 1.53: R_{−r}(−ϑ) = R_r(ϑ)
        prop_assert!((b.second.axis.into_inner() + b.first.axis.into_inner()).norm() <= TOL && (b.second.angle + b.first.angle).abs() <= TOL);
        let (na_axis, na_angle) = r.axis_angle().unwrap();
        prop_assert!((na_angle - th).abs() <= 1e-9);
        prop_assert!((na_axis.into_inner() - b.first.axis.into_inner()).norm() <= 1e-7);
    }

    #[test]
    fn quaternion_matches_nalgebra(r in rotation()) {
        let b = rotation_to_quaternion(&r);
        let q = UnitQuaternion::from_rotation_matrix(&r);
        let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
        prop_assert!((b.first.coords - q.coords * sign).norm() <= TOL);
        prop_assert!((b.second.coords + b.first.coords).norm() <= TOL);
        prop_assert!(max_diff(&quaternion_to_rotation(&b.first), &r) <= TOL);
        prop_assert!(max_diff(&quaternion_to_rotation(&b.second), &r) <= TOL);
        prop_assert!(max_diff(&quaternion_to_rotation(&q), &q.to_rotation_matrix()) <= TOL);
    }

    #[test]
    fn quaternion_round_trip_near_half_turn(axis in unit_axis(), eps in 0.0..1e-6f64) {
        // η ≈ 0: the printed eq. 1.60 loses all digits here; Shepperd's method does not.
        let r = Rotation3::from_axis_angle(&axis, PI - eps);
        let q = rotation_to_quaternion(&r).first;
        prop_assert!(max_diff(&quaternion_to_rotation(&q), &r) <= TOL);
        let b = rotation_to_axis_angle(&r);
        prop_assert!(max_diff(&axis_angle_to_rotation(b.first), &r) <= TOL);
    }
}

#[test]
fn gimbal_lock_zyx_is_flagged_and_round_trips() {
    for beta in [FRAC_PI_2, -FRAC_PI_2] {
        for (al, ga) in [(0.3, -0.7), (2.0, 1.0), (-3.0, 0.5)] {
            let r = euler_zyx_to_rotation(EulerZyx { alpha: al, beta, gamma: ga });
            let b = rotation_to_euler_zyx(&r);
            assert!(b.singular);
            assert_eq!(b.first.gamma, 0.0, "convention: γ = 0 at gimbal lock");
            assert!(max_diff(&euler_zyx_to_rotation(b.first), &r) <= TOL, "β = {beta}");
            // Only α − γ (β = π/2) or α + γ (β = −π/2) is defined.
            let expect = if beta > 0.0 { al - ga } else { al + ga };
            assert!(wrap_angle(b.first.alpha - expect).abs() <= 1e-12);
        }
    }
}

#[test]
fn zyz_singular_cases_round_trip() {
    for theta in [0.0, PI] {
        let r = euler_zyz_to_rotation(EulerZyz { phi: 0.4, theta, psi: 1.1 });
        let b = rotation_to_euler_zyz(&r);
        assert!(b.singular);
        assert!(max_diff(&euler_zyz_to_rotation(b.first), &r) <= TOL, "θ = {theta}");
    }
}

#[test]
fn axis_angle_singular_cases() {
    // ϑ = 0: axis undefined.
    let b = rotation_to_axis_angle(&Rotation3::identity());
    assert!(b.singular);
    assert_eq!(b.first.angle, 0.0);
    // ϑ = π exactly, for axes where eq. 1.56 divides 0 by 0.
    for axis in [Vector3::x_axis(), Vector3::y_axis(), Unit::new_normalize(Vector3::new(1.0, -1.0, 2.0))] {
        let r = Rotation3::from_axis_angle(&axis, PI);
        let b = rotation_to_axis_angle(&r);
        assert!(!b.singular);
        assert_relative_eq!(b.first.angle.abs(), PI, epsilon = 1e-12);
        assert!(b.first.axis.dot(&axis).abs() > 1.0 - 1e-12);
        assert!(max_diff(&axis_angle_to_rotation(b.first), &r) <= TOL);
    }
    // Tiny angles keep their axis.
    let axis = Unit::new_normalize(Vector3::new(0.2, 0.3, -0.9));
    let b = rotation_to_axis_angle(&Rotation3::from_axis_angle(&axis, 1e-8));
    assert_relative_eq!(b.first.angle, 1e-8, epsilon = 1e-20);
    assert!((b.first.axis.into_inner() - axis.into_inner()).norm() < 1e-7);
}

// ---- The errata: each printed formula disagrees with the independent product, and ours agrees.

#[test]
fn errata_eq_1_15_ry_sign() {
    let a: f64 = 0.7;
    let printed = Matrix3::new(a.cos(), 0.0, -a.sin(), 0.0, 1.0, 0.0, a.sin(), 0.0, a.cos());
    let truth = Rotation3::from_axis_angle(&Vector3::y_axis(), a);
    assert!((printed - truth.matrix()).abs().max() > 0.5, "the printed R_y is R_y(−φ)");
    assert!(max_diff(&rot_y(a), &truth) <= TOL);
    assert!((printed - rot_y(-a).matrix()).abs().max() <= TOL);
}

#[test]
fn errata_eq_1_23_r12() {
    let (al, be, ga): (f64, f64, f64) = (0.3, 0.5, 0.9);
    let (ca, sa, sb, cg, sg) = (al.cos(), al.sin(), be.sin(), ga.cos(), ga.sin());
    let printed_r12 = ca * sb * cg - sa * cg;
    let truth = rot_z(al) * rot_y(be) * rot_x(ga);
    assert!((printed_r12 - truth[(0, 1)]).abs() > 1e-2);
    assert_relative_eq!(
        euler_zyx_to_rotation(EulerZyx { alpha: al, beta: be, gamma: ga })[(0, 1)],
        truth[(0, 1)],
        epsilon = 1e-15
    );
    assert_relative_eq!(truth[(0, 1)], ca * sb * sg - sa * cg, epsilon = 1e-15);
}

#[test]
fn errata_eq_1_32_r21() {
    let (g, b, a): (f64, f64, f64) = (0.4, 0.8, 1.3); // R = R_z(γ) R_y(β) R_z(α)
    let printed_r21 = g.sin() * b.cos() * a.cos() - g.cos() * a.sin();
    let truth = rot_z(g) * rot_y(b) * rot_z(a);
    assert!((printed_r21 - truth[(1, 0)]).abs() > 1e-2);
    assert_relative_eq!(
        euler_zyz_to_rotation(EulerZyz { phi: g, theta: b, psi: a })[(1, 0)],
        truth[(1, 0)],
        epsilon = 1e-15
    );
}

#[test]
fn errata_eq_1_37_1_38_zyz_negative_branch() {
    let r = euler_zyz_to_rotation(EulerZyz { phi: 0.4, theta: -0.8, psi: 1.3 });
    let m = r.matrix();
    let st = -(m[(0, 2)].hypot(m[(1, 2)]));
    // Printed: α = atan2(−r32, −r31), γ = atan2(−r23, r13).
    let printed = EulerZyz {
        phi: (-m[(1, 2)]).atan2(m[(0, 2)]),
        theta: st.atan2(m[(2, 2)]),
        psi: (-m[(2, 1)]).atan2(-m[(2, 0)]),
    };
    assert!(max_diff(&euler_zyz_to_rotation(printed), &r) > 1e-2);
    let ours = rotation_to_euler_zyz(&r).second;
    assert!(max_diff(&euler_zyz_to_rotation(ours), &r) <= TOL);
}

#[test]
fn errata_eq_1_59_quaternion_matrix_is_not_symmetric() {
    let q = UnitQuaternion::from_axis_angle(&Unit::new_normalize(Vector3::new(1.0, 2.0, 3.0)), 0.9);
    let (h, x, y, z) = (q.w, q.i, q.j, q.k);
    // Printed (symmetric): r12 = r21 = 2(εxεy − ηεz), r13 = r31 = 2(εxεz − ηεy), r23 = r32 = 2(εyεz − ηεx).
    let printed = Matrix3::new(
        2.0 * (h * h + x * x) - 1.0,
        2.0 * (x * y - h * z),
        2.0 * (x * z - h * y),
        2.0 * (x * y - h * z),
        2.0 * (h * h + y * y) - 1.0,
        2.0 * (y * z - h * x),
        2.0 * (x * z - h * y),
        2.0 * (y * z - h * x),
        2.0 * (h * h + z * z) - 1.0,
    );
    assert!((printed - q.to_rotation_matrix().matrix()).abs().max() > 0.1);
    assert!(max_diff(&quaternion_to_rotation(&q), &q.to_rotation_matrix()) <= TOL);
}

#[test]
fn errata_eq_1_60_diagonal_not_squared() {
    let r: Rotation3<f64> = Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(1.0, 0.5, -0.3)), 1.1);
    let m = r.matrix();
    let printed_eta = 0.5 * (m[(0, 0)].powi(2) + m[(1, 1)].powi(2) + m[(2, 2)].powi(2) + 1.0).sqrt();
    let truth = UnitQuaternion::from_rotation_matrix(&r).w.abs();
    assert!((printed_eta - truth).abs() > 1e-2);
    assert_relative_eq!(rotation_to_quaternion(&r).first.w, truth, epsilon = 1e-15);
}

#[test]
fn invalid_rotations_are_rejected() {
    assert!(rotation_from_matrix(&Matrix3::from_element(f64::NAN)).is_err());
    assert!(rotation_from_matrix(&Matrix3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)).is_err());
    assert!(rotation_from_matrix(&Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0)).is_err());
    assert!(unit_quaternion(0.5, 0.5, 0.5, 0.4).is_err());
    assert!(unit_quaternion(f64::NAN, 0.0, 0.0, 0.0).is_err());
    assert!(axis_angle(Vector3::new(f64::INFINITY, 0.0, 0.0), 1.0).is_err());
}
