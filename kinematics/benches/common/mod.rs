//! Shared by the benchmarks: the test set and the peer's RX60 parameters.
//! (Each bench uses a part of it.)
#![allow(dead_code)]

use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use zenarm_kinematics::model::presets;

/// `n` deterministic RX60 configurations, uniform within the joint ranges (seeded fastrand).
pub fn configurations(n: usize, seed: u64) -> Vec<[f64; 6]> {
    let m = presets::rx60();
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut next = move || rng.f64();
    (0..n)
        .map(|_| {
            let mut q = [0.0; 6];
            for (i, j) in m.joints().iter().enumerate() {
                q[i] = j.limits.min + next() * j.limits.span();
            }
            q
        })
        .collect()
}

/// The RX60 in rs-opw-kinematics' OPW parameters (metres; signs checked against our FK).
pub fn opw_rx60() -> OPWKinematics {
    OPWKinematics::new(Parameters {
        a1: 0.0,
        a2: 0.0,
        b: 0.049,
        c1: 0.341,
        c2: 0.290,
        c3: 0.310,
        c4: 0.0,
        offsets: [0.0; 6],
        sign_corrections: [1; 6],
        dof: 6,
    })
}

/// Median of a sample (sorts it).
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The arm as ik-geo takes it: axis directions h₁…h₆ and the offsets p₀₁ … p₆T between
/// a point of each axis at q = 0 (ik-geo's end frame has the base's orientation: the
/// target is given it as R R₀ᵀ).
pub fn ik_geo_robot(m: &zenarm_kinematics::model::RobotModel) -> (ik_geo::robot::Robot, nalgebra::Matrix3<f64>) {
    use nalgebra_032 as na;
    let mut h = na::Matrix3x6::<f64>::zeros();
    let mut p = na::SMatrix::<f64, 3, 7>::zeros();
    // The screw axes at q = 0 are the space Jacobian's columns (ω, v), v = −ω × p. Each
    // axis's point is taken as IK-Geo's setups take it: where it meets the previous axis,
    // or (parallel axes) the point nearest the previous one.
    let j = m.jacobian_space(&[0.0; 6]).unwrap();
    let flange = m.fk(&[0.0; 6]).unwrap();
    let mut last = nalgebra::Vector3::zeros();
    let mut last_dir: Option<nalgebra::Vector3<f64>> = None;
    for i in 0..6 {
        let (dir, v) = (j.fixed_view::<3, 1>(0, i).into_owned(), j.fixed_view::<3, 1>(3, i).into_owned());
        let on_axis = dir.cross(&v);
        let point = match last_dir {
            // The foot on this axis of the common perpendicular with the previous one.
            Some(d1) if d1.cross(&dir).norm() > 1e-9 => {
                let (b, w) = (d1.dot(&dir), last - on_axis);
                on_axis + dir * ((dir.dot(&w) - b * d1.dot(&w)) / (1.0 - b * b))
            }
            _ => on_axis + dir * dir.dot(&(last - on_axis)),
        };
        last_dir = Some(dir);
        for k in 0..3 {
            h[(k, i)] = dir[k];
            p[(k, i)] = point[k] - last[k];
        }
        last = point;
    }
    let end = flange.translation.vector;
    for k in 0..3 {
        p[(k, 6)] = end[k] - last[k];
    }
    (ik_geo::robot::three_parallel_two_intersecting(h, p), *flange.rotation.matrix())
}
