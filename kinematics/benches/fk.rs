//! FK benchmark: zenarm (standard DH, modified DH, POE) against rs-opw-kinematics
//! and the `k` crate on the same 10 000 RX60 configurations, in one run.
//!
//! Criterion measures each variant over the whole set; afterwards an interleaved
//! summary (rounds alternating between the implementations, so that machine noise
//! hits all alike) prints the median time per pose and the ratio zenarm / peer.
//! `docs/performance.md` records the output.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group};
use rs_opw_kinematics::kinematic_traits::Kinematics;
use zenarm_kinematics::model::presets::{self, Convention};
use zenarm_kinematics::transform::to_isometry;

mod common;
use common::{configurations, median, opw_rx60};

const N: usize = 10_000;

fn k_rx60() -> k::SerialChain<f64> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/rx60.urdf");
    let chain = k::Chain::<f64>::from_urdf_file(path).expect("models/rx60.urdf loads in k");
    let end = chain.find("wrist_centre_fixed").expect("end joint").clone();
    k::SerialChain::from_end(&end)
}

/// Checks that the three implementations compute the same poses before timing them.
fn check_agreement(qs: &[[f64; 6]]) {
    let (ours, opw, karm) = (presets::rx60(), opw_rx60(), k_rx60());
    for q in qs.iter().take(1000) {
        let a = ours.fk(q).expect("valid joints").translation.vector;
        let b = opw.forward(q).translation;
        karm.set_joint_positions_unchecked(q);
        let c = karm.end_transform().translation.vector;
        assert!((a.x - b.x).abs() + (a.y - b.y).abs() + (a.z - b.z).abs() < 1e-9, "rs-opw disagrees at {q:?}");
        assert!((a.x - c.x).abs() + (a.y - c.y).abs() + (a.z - c.z).abs() < 1e-9, "k disagrees at {q:?}");
    }
}

type Variant = (&'static str, Box<dyn Fn(&[f64; 6]) -> f64>);

fn variants() -> Vec<Variant> {
    let (dh, mdh, poe) =
        (presets::rx60_as(Convention::Dh), presets::rx60_as(Convention::ModifiedDh), presets::rx60_as(Convention::Poe));
    let dh2 = dh.clone();
    let opw = opw_rx60();
    let karm = k_rx60();
    vec![
        (
            "zenarm DH",
            Box::new(move |q: &[f64; 6]| dh.fk(q).map(|t| t.translation.x + t.rotation[(1, 1)]).unwrap_or(0.0)),
        ),
        (
            "zenarm modified DH",
            Box::new(move |q: &[f64; 6]| mdh.fk(q).map(|t| t.translation.x + t.rotation[(1, 1)]).unwrap_or(0.0)),
        ),
        (
            "zenarm POE",
            Box::new(move |q: &[f64; 6]| poe.fk(q).map(|t| t.translation.x + t.rotation[(1, 1)]).unwrap_or(0.0)),
        ),
        (
            "zenarm DH + quaternion",
            Box::new(move |q: &[f64; 6]| {
                dh2.fk(q).map(|t| t.translation.x + to_isometry(&t).rotation.w).unwrap_or(0.0)
            }),
        ),
        (
            "rs-opw-kinematics",
            Box::new(move |q: &[f64; 6]| {
                let t = opw.forward(q);
                t.translation.x + t.rotation.w
            }),
        ),
        (
            "k",
            Box::new(move |q: &[f64; 6]| {
                karm.set_joint_positions_unchecked(q);
                let t = karm.end_transform();
                t.translation.x + t.rotation.w
            }),
        ),
    ]
}

fn bench_fk(c: &mut Criterion) {
    let qs = configurations(N, 0x9E37_79B9_7F4A_7C15);
    check_agreement(&qs);
    let mut g = c.benchmark_group("fk_rx60_10k");
    for (name, f) in variants() {
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for q in &qs {
                    acc += f(black_box(q));
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

/// Interleaved rounds: each round times every variant once over the 10k set.
fn summary() {
    let qs = configurations(N, 0x9E37_79B9_7F4A_7C15);
    let vs = variants();
    let rounds = 101;
    let mut t = vec![Vec::with_capacity(rounds); vs.len()];
    for _ in 0..rounds {
        for (i, (_, f)) in vs.iter().enumerate() {
            let start = Instant::now();
            let mut acc = 0.0;
            for q in &qs {
                acc += f(black_box(q));
            }
            black_box(acc);
            t[i].push(start.elapsed().as_secs_f64() * 1e9 / N as f64);
        }
    }
    let med: Vec<f64> = t.iter_mut().map(|v| median(v)).collect();
    let idx = |n: &str| vs.iter().position(|(name, _)| *name == n).unwrap_or(0);
    let (opw, kk) = (med[idx("rs-opw-kinematics")], med[idx("k")]);
    println!("\nFK, RX60, {N} configurations, median of {rounds} interleaved rounds (ns per pose)");
    println!("| implementation | median ns/pose | ratio to rs-opw-kinematics | ratio to k |");
    println!("|---|---:|---:|---:|");
    for ((name, _), m) in vs.iter().zip(&med) {
        println!("| {name} | {m:.1} | {:.2} | {:.2} |", m / opw, m / kk);
    }
}

criterion_group!(benches, bench_fk);

fn main() {
    benches();
    criterion::Criterion::default().configure_from_args().final_summary();
    summary();
}
