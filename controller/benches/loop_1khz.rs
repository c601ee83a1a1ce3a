//! The fixed-rate loop at 1 kHz with the full controller logic (simulated RX60 streaming a
//! slow motion in T1, so supervision, interpolation, the T1 TCP limiter with its Jacobian
//! and FK all run every cycle), idle and with both cores loaded. Prints wake-up jitter and
//! per-cycle compute time. `ZENARM_LOOP_SECONDS` sets the length of each run (default 60).
//!
//! Not criterion: what is measured is the lateness of each wake-up against a fixed grid of
//! deadlines and its tail (p99.9, max) over a minute, not the mean time of back-to-back
//! iterations that criterion reports; the loop records its own preallocated histograms.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::group::GroupState;
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::rt::{LoopStats, run_fixed_rate, setup_realtime};
use zenarm_controller::safety::{Mode, SafetyInputs};
use zenarm_controller::sim;

const PERIOD_NS: u64 = 1_000_000;
const SPIN_NS: u64 = 400_000;

fn ready_controller() -> zenarm_controller::controller::Controller<zenarm_controller::drive::SimDrive> {
    let mut c = sim::rx60(ControllerConfig::default(), sim::START_JOINTS).unwrap();
    let mut t = 0;
    c.set_safety_inputs(SafetyInputs::all_clear(), t);
    c.power(true, t).unwrap();
    let mut homed = false;
    for _ in 0..5000 {
        t += PERIOD_NS;
        c.set_safety_inputs(SafetyInputs::all_clear(), t);
        c.step(t);
        if c.group_state() == GroupState::Standby && !homed {
            c.home(t).unwrap();
            homed = true;
        }
    }
    c.set_mode(Mode::T1, t).unwrap();
    c
}

fn run(seconds: u64, load: bool) -> (LoopStats, String) {
    let stop_load = Arc::new(AtomicBool::new(false));
    let mut loaders = Vec::new();
    if load {
        for _ in 0..2 {
            let s = stop_load.clone();
            loaders.push(std::thread::spawn(move || {
                // Bounded in time: stops when told, and after the run's length at most.
                let end = Instant::now() + Duration::from_secs(seconds + 30);
                let mut x = 1u64;
                while !s.load(Ordering::Relaxed) && Instant::now() < end {
                    for _ in 0..10_000 {
                        x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                    }
                    std::hint::black_box(x);
                }
            }));
        }
    }
    let stop = AtomicBool::new(false);
    let handle = std::thread::spawn(move || {
        let rt = setup_realtime(80).describe();
        let mut c = ready_controller();
        let t_base = 5000 * PERIOD_NS;
        let start = sim::START_JOINTS;
        let mut first: Option<u64> = None;
        let stats = run_fixed_rate(PERIOD_NS, seconds * 1000, SPIN_NS, &stop, |deadline| {
            let t0 = *first.get_or_insert(deadline);
            let t = t_base + (deadline - t0);
            let tau = (deadline - t0) as f64 * 1e-9;
            c.set_safety_inputs(SafetyInputs::all_clear(), t);
            // A client streaming at 50 Hz (the thesis's rate): a slow sway of every joint.
            if (deadline - t0) % 20_000_000 == 0 {
                let mut q = start;
                for (k, v) in q.iter_mut().enumerate() {
                    *v += 0.3 * (0.5 * tau + k as f64).sin();
                }
                let _ = c.stream_setpoint(&q, None, SetpointSource::Client, t);
            }
            c.step(t);
        });
        let moving = c.group_state() == GroupState::Moving;
        (stats, format!("{rt}; still moving at the end: {moving}"))
    });
    let out = handle.join().unwrap();
    stop_load.store(true, Ordering::Relaxed);
    for l in loaders {
        let _ = l.join();
    }
    out
}

fn main() {
    let seconds: u64 = std::env::var("ZENARM_LOOP_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(60);
    println!(
        "1 kHz control loop, simulated RX60 in T1 streaming, {seconds} s per run, sleep to {} µs before each deadline then spin",
        SPIN_NS / 1000
    );
    println!(
        "| run | cycles | overruns | jitter min µs | p50 | p99 | p99.9 | max | compute median µs | compute p99 | compute max |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut notes = Vec::new();
    for (name, load) in [("idle", false), ("both cores loaded", true)] {
        let (s, note) = run(seconds, load);
        let l = &s.lateness;
        let c = &s.compute;
        println!(
            "| {name} | {} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} |",
            s.cycles,
            s.overruns,
            l.min_ns() as f64 / 1e3,
            l.percentile_us(0.5),
            l.percentile_us(0.99),
            l.percentile_us(0.999),
            l.max_ns() as f64 / 1e3,
            c.percentile_us(0.5),
            c.percentile_us(0.99),
            c.max_ns() as f64 / 1e3,
        );
        notes.push(format!("{name}: {note}"));
    }
    for n in notes {
        println!("{n}");
    }
    println!("(histogram resolution 1 µs: a median of 0 means below 1 µs)");
}
