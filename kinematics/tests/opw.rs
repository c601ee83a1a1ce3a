//! The OPW arms (KUKA KR 6 R700 sixx, ABB IRB 2400/10, Stäubli TX2-60) and the RX60
//! against rs-opw-kinematics 3 with its own parameter sets: the same forward kinematics,
//! and on random poses the same solution sets (mod 2π, 1e-6 rad), every solution of
//! ours within 1e-10 m / 1e-9 rad by two independent FKs (the model's chain product
//! and the peer's closed-form FK).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use rs_opw_kinematics::glam::{DQuat, DVec3};
use rs_opw_kinematics::kinematic_traits::{Kinematics, Pose as OpwPose};
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
use zenarm_kinematics::model::{RobotModel, presets};
use zenarm_kinematics::rotation::wrap_angle;
use zenarm_kinematics::structure::ArmStructure;
use zenarm_kinematics::transform::{Pose, pose_distance, to_isometry};

/// Poses per robot: the 100 000 (about a second per robot at the test profile's
/// opt-level 2).
const POSES: usize = 100_000;

fn peer_params(name: &str) -> Parameters {
    match name {
        "kr6r700" => Parameters::kuka_kr6_r700_sixx(),
        "irb2400" => Parameters::irb2400_10(),
        "m10ia" => Parameters::fanuc_m10ia(),
        // The peer ships neither: the same numbers as our presets' OPW parameters.
        "tx2-60" => Parameters { b: 0.020, c1: 0.375, c2: 0.290, c3: 0.310, c4: 0.070, ..Parameters::new() },
        "rx60" => Parameters { b: 0.049, c1: 0.341, c2: 0.290, c3: 0.310, c4: 0.0, ..Parameters::new() },
        _ => unreachable!(),
    }
}

const ROBOTS: [&str; 5] = ["kr6r700", "irb2400", "m10ia", "tx2-60", "rx60"];

fn peer_pose(p: &Pose) -> OpwPose {
    let iso = to_isometry(p);
    let (t, q) = (iso.translation.vector, iso.rotation);
    OpwPose::from_parts(DVec3::new(t.x, t.y, t.z), DQuat::from_xyzw(q.i, q.j, q.k, q.w))
}

/// ‖Δp‖ and the rotation angle between our pose and the peer's.
fn pose_gap(a: &Pose, b: &OpwPose) -> (f64, f64) {
    let t = a.translation.vector;
    let dp =
        ((t.x - b.translation.x).powi(2) + (t.y - b.translation.y).powi(2) + (t.z - b.translation.z).powi(2)).sqrt();
    let q = to_isometry(a).rotation;
    let r = b.rotation;
    let dot = (q.w * r.w + q.i * r.x + q.j * r.y + q.k * r.z).abs().min(1.0);
    (dp, 2.0 * dot.acos())
}

fn random_joints(m: &RobotModel, rng: &mut fastrand::Rng) -> [f64; 6] {
    let mut q = [0.0; 6];
    for (v, j) in q.iter_mut().zip(m.joints()) {
        *v = j.limits.min + rng.f64() * j.limits.span();
    }
    q
}

fn same_mod_2pi(a: &[f64], b: &[f64; 6]) -> bool {
    a.iter().zip(b).all(|(x, y)| wrap_angle(x - y).abs() < 1e-6)
}

/// At the wrist singularity (θ5 = 0 mod π) only θ4 ± θ6 is defined and the two solvers
/// split it differently: the same solution if joints 1, 2, 3, 5 agree and so does the
/// defined sum or difference.
fn same_at_singular_wrist(a: &[f64], b: &[f64; 6]) -> bool {
    let singular = b[4].sin().abs() < 1e-6;
    let arm = [0, 1, 2, 4].iter().all(|&i| wrap_angle(a[i] - b[i]).abs() < 1e-6);
    let sum = wrap_angle((a[3] + a[5]) - (b[3] + b[5])).abs() < 1e-6;
    let diff = wrap_angle((a[3] - a[5]) - (b[3] - b[5])).abs() < 1e-6;
    singular && arm && (sum || diff)
}

#[test]
fn the_opw_presets_have_the_peers_forward_kinematics() {
    let mut rng = fastrand::Rng::with_seed(3);
    for name in ROBOTS {
        let m = presets::by_name(name).unwrap();
        let peer = OPWKinematics::new(peer_params(name));
        for _ in 0..10_000 {
            let q = random_joints(&m, &mut rng);
            let (dp, dr) = pose_gap(&m.fk(&q).unwrap(), &peer.forward(&q));
            assert!(dp < 1e-12 && dr < 1e-7, "{name} {q:?}: {dp} m, {dr} rad");
        }
    }
}

#[test]
fn the_shoulder_radius_is_found_from_the_geometry() {
    let s = ArmStructure::detect(&presets::kuka_kr6_r700_sixx()).unwrap();
    assert!((s.shoulder_radius - 0.025).abs() < 1e-12, "{}", s.shoulder_radius);
    assert!((s.upper_arm - 0.315).abs() < 1e-12);
    assert!((s.forearm - 0.035f64.hypot(0.365)).abs() < 1e-12, "forearm with the elbow offset");
    let s = ArmStructure::detect(&presets::abb_irb2400_10()).unwrap();
    assert!((s.shoulder_radius - 0.100).abs() < 1e-12);
    assert_eq!(ArmStructure::detect(&presets::rx60()).unwrap().shoulder_radius, 0.0);
}

#[test]
fn closed_form_and_rs_opw_kinematics_find_the_same_solutions() {
    let mut rng = fastrand::Rng::with_seed(11);
    for name in ROBOTS {
        let m = presets::by_name(name).unwrap();
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        let peer = OPWKinematics::new(peer_params(name));
        let (mut ours_total, mut theirs_total, mut missing, mut extra) = (0usize, 0usize, 0usize, 0usize);
        let mut worst = (0.0f64, 0.0f64);
        for _ in 0..POSES {
            let q = random_joints(&m, &mut rng);
            let target = m.fk(&q).unwrap();
            let r = solver.solve(&target, &q, &IkOptions::default());
            // 8 where the shoulder can reach from both sides of axis 1; 4 where a1 puts the
            // wrist centre beyond the arm from the far side.
            assert!(matches!(r.solutions.len(), 4 | 8), "{name} {q:?}: {} solutions", r.solutions.len());
            assert!(r.solutions.iter().any(|s| same_mod_2pi(&s.joints, &q)), "{name}: the generating joints {q:?}");
            for s in &r.solutions {
                let (dp, dr) = pose_distance(&m.fk(&s.joints).unwrap(), &target);
                let mut j = [0.0; 6];
                j.copy_from_slice(&s.joints);
                let (pp, pr) = pose_gap(&target, &peer.forward(&j));
                worst = (worst.0.max(dp).max(pp), worst.1.max(dr));
                // The peer's rotation gap is an acos of a quaternion dot: ~1e-8 resolution.
                assert!(dp <= 1e-10 && dr <= 1e-9 && pp <= 1e-10 && pr <= 1e-7, "{name} {q:?}: {s:?} peer {pp} {pr}");
            }
            let theirs = peer.inverse(&peer_pose(&target));
            ours_total += r.solutions.len();
            theirs_total += theirs.len();
            missing += theirs
                .iter()
                .filter(|t| {
                    !r.solutions.iter().any(|s| same_mod_2pi(&s.joints, t) || same_at_singular_wrist(&s.joints, t))
                })
                .count();
            extra += r
                .solutions
                .iter()
                .filter(|s| !theirs.iter().any(|t| same_mod_2pi(&s.joints, t) || same_at_singular_wrist(&s.joints, t)))
                .filter(|s| s.orientation_error < 1e-9) // every one of ours is exact (checked above)
                .count();
        }
        println!(
            "{name}: {POSES} poses, ours {ours_total}, theirs {theirs_total}, theirs not in ours {missing}, \
             ours not in theirs {extra}, worst residual {:.1e} m {:.1e} rad",
            worst.0, worst.1
        );
        assert_eq!(missing, 0, "{name}: rs-opw-kinematics found solutions we did not");
        // The peer drops solutions it finds ill-conditioned near singular poses; ours are
        // all exact (checked above), so they may only be more.
        assert!(extra <= theirs_total / 1000, "{name}: {extra} solutions the peer does not have");
    }
}

#[test]
fn a_configuration_exactly_at_a_joint_limit_is_admissible() {
    // Every preset, each joint in turn put exactly on its lower or upper limit: the
    // solution that regenerates the configuration comes back a few ulps past the limit
    // by round-off; it must still be admissible (and chosen, being the nearest).
    let mut rng = fastrand::Rng::with_seed(5);
    for name in presets::ALL {
        let m = presets::by_name(name).unwrap();
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        for k in 0..120 {
            let mut q = random_joints(&m, &mut rng);
            let j = k % 6;
            let l = m.joints()[j].limits;
            q[j] = if k % 12 < 6 { l.min } else { l.max };
            let r = solver.solve(&m.fk(&q).unwrap(), &q, &IkOptions::default());
            let chosen = r.chosen_joints().unwrap_or_else(|| panic!("{name} {q:?}: {:?}", r.status));
            assert!(same_mod_2pi(chosen, &q), "{name} {q:?}: chose {chosen:?}");
            assert!(m.first_limit_violation(chosen).is_none(), "{name}: {chosen:?} reported outside");
        }
    }
}

#[test]
fn every_preset_has_a_ready_pose_about_which_the_circle_is_reachable() {
    use zenarm_kinematics::ik::IkStatus;
    for name in presets::ALL {
        let m = presets::by_name(name).unwrap();
        let q0 = presets::ready(name).unwrap_or_else(|| panic!("{name}: no ready pose"));
        assert_eq!(m.first_limit_violation(&q0), None, "{name}");
        assert!(m.min_singular_value(&q0).unwrap() > 0.05, "{name}: near a singularity");
        let solver = AnalyticSolver::new(m.clone()).unwrap();
        let start = m.fk(&q0).unwrap();
        let mut q = q0.to_vec();
        let o = IkOptions { keep_configuration: true, ..IkOptions::default() };
        // The thesis's circle (radius 50 mm, 600 points, orientation held) about the flange.
        for i in 0..=600 {
            let a = i as f64 / 600.0 * std::f64::consts::TAU;
            let c = start.translation.vector + nalgebra::Vector3::new(0.05 * (a.cos() - 1.0), 0.05 * a.sin(), 0.0);
            let t = Pose::from_parts(nalgebra::Translation3::from(c), start.rotation);
            let r = solver.solve(&t, &q, &o);
            assert_eq!(r.status, IkStatus::Exact, "{name} point {i}");
            let next = r.chosen_joints().unwrap_or_else(|| panic!("{name} point {i}: none admissible"));
            let step = next.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(step < 0.1, "{name} point {i}: a jump of {step} rad");
            q = next.to_vec();
        }
    }
}

#[test]
fn a_preset_written_to_a_model_file_and_read_back_gets_the_same_closed_form() {
    // A user's own arm arrives as a TOML (or URDF) file: the family is found from the
    // file's axes, not from the preset's name, and the answers are the same.
    use zenarm_kinematics::model::RobotModel;
    let mut rng = fastrand::Rng::with_seed(9);
    for name in presets::ALL {
        let m = presets::by_name(name).unwrap();
        let text = m.to_toml_string().unwrap();
        let back = <RobotModel>::from_toml_str(&text).unwrap();
        let (a, b) = (AnalyticSolver::new(m.clone()).unwrap(), AnalyticSolver::new(back).unwrap());
        assert_eq!(a.family(), b.family(), "{name}");
        for _ in 0..200 {
            let q = random_joints(&m, &mut rng);
            let t = m.fk(&q).unwrap();
            let (ra, rb) = (a.solve(&t, &q, &IkOptions::default()), b.solve(&t, &q, &IkOptions::default()));
            assert_eq!(ra.solutions.len(), rb.solutions.len(), "{name}");
            for (x, y) in ra.solutions.iter().zip(&rb.solutions) {
                assert!(same_mod_2pi(&x.joints, &y.joints.as_slice().try_into().unwrap()), "{name}");
            }
        }
    }
}
