//! A profiling driver for the closed form (`docs/performance.md`, "Where the time goes"):
//! solves the same poses as the `ik` bench, many times, and nothing else, so that a
//! profiler sees only the solve.
//!
//! `cargo build --release -p zenarm-kinematics --example ik_profile`, then e.g.
//! `valgrind --tool=callgrind target/release/examples/ik_profile rx60 2000 5`
//! (arguments: preset, poses, rounds; defaults rx60, 10 000, 20).

use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
use zenarm_kinematics::model::presets;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("rx60", String::as_str);
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let rounds: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(20);
    let Some(m) = presets::by_name(name) else {
        eprintln!("no preset `{name}` (one of {:?})", presets::ALL);
        std::process::exit(2);
    };
    let solver = match AnalyticSolver::new(m.clone()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: {e}");
            std::process::exit(1);
        }
    };
    let mut rng = fastrand::Rng::with_seed(0x1234_5678_9ABC_DEF1);
    let mut qs = Vec::with_capacity(n);
    let mut targets = Vec::with_capacity(n);
    while targets.len() < n {
        let q: Vec<f64> = m
            .joints()
            .iter()
            .map(|j| j.limits.min.max(-3.2) + rng.f64() * (j.limits.max.min(3.2) - j.limits.min.max(-3.2)))
            .collect();
        if let Ok(t) = m.fk(&q) {
            targets.push(t);
            qs.push(q);
        }
    }
    let o = IkOptions::default();
    let t0 = std::time::Instant::now();
    let mut found = 0usize;
    for _ in 0..rounds {
        for (t, q) in targets.iter().zip(&qs) {
            found += std::hint::black_box(solver.solve(t, q, &o)).solutions.len();
        }
    }
    let per = t0.elapsed().as_secs_f64() / (n * rounds) as f64 * 1e9;
    println!("{name}: {} solves, {found} solutions, {per:.0} ns per solve", n * rounds);
}
