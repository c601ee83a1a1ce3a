//! The controller's check of a remote IK solution (FK against the pose asked, joint limits,
//! the joint-speed step) against the 1 ms control period it must fit in, beside the FK it
//! is made of and the closed-form solve that produced the answer.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // bench code

use criterion::{Criterion, criterion_group, criterion_main};
use zenarm_kinematics::ik::analytic::AnalyticSolver;
use zenarm_kinematics::ik::{IkOptions, IkSolver};
use zenarm_kinematics::model::presets;
use zenarm_nodes::controller_node::verify::Verifier;

fn bench(c: &mut Criterion) {
    let m = presets::rx60();
    let v = Verifier::new(m.clone());
    let prev = [0.3, 0.6, 1.4, 0.0, 0.7, 0.0];
    let q = [0.301, 0.6, 1.4, 0.0, 0.7, 0.0];
    let asked = m.fk(&q).unwrap();
    let s = AnalyticSolver::new(m.clone()).unwrap();
    let o = IkOptions { keep_configuration: true, ..Default::default() };
    let mut g = c.benchmark_group("verify");
    g.bench_function("check a solution (zenarm)", |b| b.iter(|| v.check(&asked, &q, &prev, 1e-3).unwrap()));
    g.bench_function("FK alone (zenarm)", |b| b.iter(|| m.fk(&q).unwrap()));
    g.bench_function("closed-form IK that answered it (zenarm)", |b| b.iter(|| s.solve(&asked, &prev, &o)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
