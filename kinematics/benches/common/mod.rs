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
