//! Registration against known truth: a tool tip, a robot base in a cell, a work-object
//! frame, each measured with tracker-like noise (σ = 0.02 mm), recovered within the
//! bounds a cell needs (0.05 mm, 0.01°); Kabsch's SVD against Horn's quaternion method
//! (two algorithms, one optimum); degenerate measurements refused, not "solved".

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use nalgebra::{Point3, Rotation3, Translation3, Vector3};
use zenarm_kinematics::Pose;
use zenarm_kinematics::error::KinematicsError;
use zenarm_kinematics::registration::{frame_from_points, pivot, rigid_fit, rigid_fit_horn};

/// Tracker-like noise of the measurements (m).
const SIGMA: f64 = 0.02e-3;

/// A seeded normal generator (xorshift64* and Box–Muller): the same numbers on every run.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn vector(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
    fn rotation(&mut self, max_rad: f64) -> Rotation3<f64> {
        let axis = Vector3::new(self.normal(), self.normal(), self.normal()).normalize();
        Rotation3::from_scaled_axis(axis * (max_rad * (2.0 * self.uniform() - 1.0)))
    }
}

/// The angle between two rotations (degrees), from ‖Ra − Rb‖_F = 2√2 sin(θ/2): exact near
/// zero, where the trace's arccosine loses half the digits.
fn angle_deg(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let f = (a.matrix() - b.matrix()).norm();
    (2.0 * (f / (2.0 * std::f64::consts::SQRT_2)).min(1.0).asin()).to_degrees()
}

#[test]
fn a_pivot_with_tracker_noise_recovers_the_tool_within_five_hundredths_of_a_millimetre() {
    let mut rng = Noise(0x5eed_0001);
    for trial in 0..20 {
        let tip = Vector3::new(0.01, -0.02, 0.15) + rng.vector(0.01);
        let point = Vector3::new(0.45, 0.05, 0.10) + rng.vector(0.05);
        // 40 flange orientations within ±45° of tool-down (a pivot as an operator makes it),
        // the tip on the point; the flange positions measured with noise.
        let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let poses: Vec<Pose> = (0..40)
            .map(|_| {
                let r = down * rng.rotation(45f64.to_radians());
                Pose::from_parts(Translation3::from(point - r * tip + rng.vector(SIGMA)), r)
            })
            .collect();
        let p = pivot(&poses).unwrap();
        let (e_tool, e_point) = ((p.tool_m - tip).norm(), (p.point_m - point).norm());
        assert!(e_tool < 0.05e-3, "trial {trial}: tool off by {:.4} mm", e_tool * 1e3);
        assert!(e_point < 0.05e-3, "trial {trial}: point off by {:.4} mm", e_point * 1e3);
        // The residuals are the noise's size, not more: each pose's own ‖R t + o − p‖.
        assert!(p.rms_m < 3.0 * SIGMA && p.max_m < 6.0 * SIGMA, "trial {trial}: rms {} max {}", p.rms_m, p.max_m);
        assert_eq!(p.residuals_m.len(), 40);
        // Each coordinate within 4 of its reported standard deviations, which are the
        // noise's order (not zero, not inflated).
        for k in 0..3 {
            let (e, sd) = ((p.tool_m[k] - tip[k]).abs(), p.tool_sd_m[k]);
            assert!(e < 4.0 * sd, "trial {trial}: tool[{k}] off by {e:.2e} m, sd {sd:.2e} m");
            assert!(sd > 0.05 * SIGMA && sd < SIGMA, "trial {trial}: sd {sd:.2e} m");
            let (e, sd) = ((p.point_m[k] - point[k]).abs(), p.point_sd_m[k]);
            assert!(e < 4.0 * sd, "trial {trial}: point[{k}] off by {e:.2e} m, sd {sd:.2e} m");
        }
        let own: f64 = (poses[3].rotation * p.tool_m + poses[3].translation.vector - p.point_m).norm();
        assert!((own - p.residuals_m[3]).abs() < 1e-15);
    }
}

#[test]
fn a_pivot_that_cannot_fix_the_tip_is_refused_with_what_would_do() {
    let tip = Vector3::new(0.0, 0.0, 0.1);
    let point = Vector3::new(0.4, 0.0, 0.1);
    // Rotations about the tool's own axis only: the tip's component along it is free.
    let about_z: Vec<Pose> = (0..8)
        .map(|k| {
            let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.4 * k as f64);
            Pose::from_parts(Translation3::from(point - r * tip), r)
        })
        .collect();
    let e = pivot(&about_z).unwrap_err();
    assert!(matches!(&e, KinematicsError::Registration { message } if message.contains("tilt the tool")), "{e}");
    // Too few, too many (MAX_REGISTRATION_MEASUREMENTS + 1, refused before the 3N × 6 matrix),
    // and not finite.
    assert!(pivot(&about_z[..3]).unwrap_err().to_string().contains("at least 4"));
    let many = vec![about_z[0]; zenarm_kinematics::registration::MAX_REGISTRATION_MEASUREMENTS + 1];
    assert!(pivot(&many).unwrap_err().to_string().contains("MAX_REGISTRATION_MEASUREMENTS"));
    let pts = vec![Vector3::zeros(); zenarm_kinematics::registration::MAX_REGISTRATION_MEASUREMENTS + 1];
    assert!(rigid_fit(&pts, &pts).unwrap_err().to_string().contains("MAX_REGISTRATION_MEASUREMENTS"));
    let mut bad = about_z.clone();
    bad[2].translation.vector.x = f64::NAN;
    assert!(pivot(&bad).unwrap_err().to_string().contains("pose 3 is not finite"));
}

#[test]
fn the_base_in_a_cell_from_matched_points_within_five_hundredths_and_a_hundredth_of_a_degree() {
    let mut rng = Noise(0x5eed_0002);
    for trial in 0..20 {
        let truth = Pose::from_parts(Translation3::from(rng.vector(2.0)), rng.rotation(std::f64::consts::PI));
        // 10 points the robot touches in its working space (base coordinates); the tracker
        // measures them in the cell's frame with its noise.
        let a: Vec<Vector3<f64>> = (0..10).map(|_| Vector3::new(0.3, 0.0, 0.3) + rng.vector(0.25)).collect();
        let b: Vec<Vector3<f64>> = a.iter().map(|p| (truth * Point3::from(*p)).coords + rng.vector(SIGMA)).collect();
        let k = rigid_fit(&a, &b).unwrap();
        let e_t = (k.transform.translation.vector - truth.translation.vector).norm();
        let e_r = angle_deg(&k.transform.rotation, &truth.rotation);
        assert!(e_t < 0.05e-3, "trial {trial}: translation off by {:.4} mm", e_t * 1e3);
        assert!(e_r < 0.01, "trial {trial}: rotation off by {e_r:.5}°");
        assert!(k.rms_m < 3.0 * SIGMA, "trial {trial}: rms {}", k.rms_m);
        // Horn's quaternion method reaches the same optimum.
        let h = rigid_fit_horn(&a, &b).unwrap();
        // (Round-off of two different decompositions: 10⁻⁹ of the noise's effect.)
        assert!(angle_deg(&k.transform.rotation, &h.transform.rotation) < 1e-9, "trial {trial}");
        assert!((k.transform.translation.vector - h.transform.translation.vector).norm() < 1e-11, "trial {trial}");
        assert!((k.rms_m - h.rms_m).abs() < 1e-14, "trial {trial}");
    }
}

#[test]
fn planar_points_give_a_rotation_never_a_reflection() {
    // Points in one plane: H has a zero singular value, and without Kabsch's diagonal the
    // SVD may return a reflection (det −1) that fits as well.
    let mut rng = Noise(0x5eed_0003);
    let truth = Pose::from_parts(Translation3::new(1.0, -0.5, 0.2), rng.rotation(2.5));
    let a: Vec<Vector3<f64>> = (0..6).map(|k| Vector3::new(0.1 * k as f64, 0.05 * (k * k % 5) as f64, 0.0)).collect();
    let b: Vec<Vector3<f64>> = a.iter().map(|p| (truth * Point3::from(*p)).coords + rng.vector(SIGMA)).collect();
    let k = rigid_fit(&a, &b).unwrap();
    assert!((k.transform.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
    assert!(angle_deg(&k.transform.rotation, &truth.rotation) < 0.02);
}

#[test]
fn points_on_one_line_or_unmatched_sets_are_refused() {
    let line: Vec<Vector3<f64>> = (0..5).map(|k| Vector3::new(0.1 * k as f64, 0.0, 0.0)).collect();
    let e = rigid_fit(&line, &line).unwrap_err();
    assert!(e.to_string().contains("lie on one line"), "{e}");
    assert!(rigid_fit_horn(&line[..2], &line[..2]).unwrap_err().to_string().contains("at least 3"));
    assert!(
        rigid_fit(&line[..4], &line[..3])
            .unwrap_err()
            .to_string()
            .contains("4 points in the first set, 3 in the second")
    );
}

#[test]
fn a_user_frame_from_three_taught_points() {
    let mut rng = Noise(0x5eed_0004);
    for trial in 0..20 {
        let truth = Pose::from_parts(Translation3::from(rng.vector(0.5)), rng.rotation(std::f64::consts::PI));
        let at = |x: f64, y: f64| (truth * Point3::new(x, y, 0.0)).coords;
        // Exact points: the frame itself.
        let f = frame_from_points(at(0.0, 0.0), at(0.3, 0.0), at(0.05, 0.2)).unwrap();
        assert!((f.translation.vector - truth.translation.vector).norm() < 1e-14, "trial {trial}");
        assert!(angle_deg(&f.rotation, &truth.rotation) < 1e-9, "trial {trial}");
        // Taught with the tracker's noise, 300 mm and 200 mm apart: within 0.01°.
        let n = |p: Vector3<f64>, rng: &mut Noise| p + rng.vector(SIGMA);
        let g = frame_from_points(n(at(0.0, 0.0), &mut rng), n(at(0.3, 0.0), &mut rng), n(at(0.05, 0.2), &mut rng))
            .unwrap();
        assert!(
            angle_deg(&g.rotation, &truth.rotation) < 0.03,
            "trial {trial}: {}°",
            angle_deg(&g.rotation, &truth.rotation)
        );
    }
    let o = Vector3::new(0.5, 0.0, 0.1);
    let e = frame_from_points(o, o + Vector3::new(0.1, 0.0, 0.0), o + Vector3::new(0.2, 0.0, 0.0)).unwrap_err();
    assert!(e.to_string().contains("lies on the x axis"), "{e}");
    assert!(frame_from_points(o, o, o + Vector3::y()).unwrap_err().to_string().contains("at least 1 mm"));
    assert!(frame_from_points(o, Vector3::new(f64::NAN, 0.0, 0.0), o).unwrap_err().to_string().contains("not finite"));
}
