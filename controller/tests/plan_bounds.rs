//! The planner is bounded before it allocates (issue: "a program check exhausts memory"):
//! a feed of 0.05 or 0.001 mm/min over 10 mm, an hour's dwell, a spline of too many points
//! are each refused as `too-long` with their line — under a peak-allocation bound that the
//! old planner (1.8 GB for F0.05) could not meet. A spline of 3 000 points fits in O(n)
//! (the dense n×n solve took 12 s); its second derivatives match a dense LU solve.

#![allow(unsafe_code, clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::program::path::solve_tridiagonal;
use zenarm_controller::program::{Context, Limits, LocalIk, Plan, Problem, ProblemKind, Program, plan};
use zenarm_controller::sim::START_JOINTS;
use zenarm_kinematics::ik::analytic::AnalyticSolver;
use zenarm_kinematics::model::presets;

struct Peak;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// One measurement at a time (the counters are global).
static TURN: Mutex<()> = Mutex::new(());

// SAFETY: forwards to the system allocator unchanged; only counts bytes.
unsafe impl GlobalAlloc for Peak {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let now = NOW.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        NOW.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `alloc` above with this layout.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Peak = Peak;

/// The planner's result, its time and the peak of bytes allocated above the start.
fn measured(text: &str) -> (Result<Plan, Vec<Problem>>, Duration, usize) {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let m = presets::rx60();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let prog = Program::parse(text).unwrap();
    let limits = Limits::of(&m, ControllerConfig::default().acceleration_deg_s2.map(f64::to_radians));
    let ctx = Context { model: &m, start: START_JOINTS, limits, workspace_mm: None };
    let base = NOW.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let t = Instant::now();
    let r = plan(&prog, &ctx, &mut LocalIk(&solver));
    let took = t.elapsed();
    let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
    (r, took, peak)
}

const MB: usize = 1 << 20;

fn too_long_at(r: &Result<Plan, Vec<Problem>>, line: usize) -> String {
    let Err(p) = r else { panic!("the check passed") };
    let t = p.iter().find(|p| p.kind == ProblemKind::TooLong).unwrap_or_else(|| panic!("no too-long: {p:?}"));
    assert_eq!(t.line, line, "{t}");
    t.message.clone()
}

#[test]
fn a_crawling_feed_is_refused_by_its_size_not_by_running_out_of_memory() {
    for feed in ["F0.05", "F0.001"] {
        let (r, took, peak) = measured(&format!("G92 X350 Y0 Z350\nG91\nG01 X10 {feed}\n"));
        let m = too_long_at(&r, 3);
        assert!(m.contains("MAX_MOTION_S"), "{m}");
        assert!(peak < 64 * MB, "{feed}: {} MB allocated at the peak", peak / MB);
        assert!(took < Duration::from_secs(5), "{feed}: {took:?}");
    }
}

#[test]
fn an_hour_of_dwell_is_refused_before_its_samples_exist() {
    let (r, _, peak) = measured("G04 P3600\n");
    too_long_at(&r, 1);
    assert!(peak < 16 * MB, "{} MB", peak / MB);
    // The limit itself: 10 minutes in all, so two dwells of 6 minutes fail on the second.
    let (r, _, _) = measured("G04 P360\nG04 P360\n");
    too_long_at(&r, 2);
}

#[test]
fn a_spline_of_too_many_points_is_refused_on_the_point_past_the_limit() {
    use zenarm_controller::program::plan::MAX_SPLINE_POINTS;
    let mut text = String::from("G92 X350 Y0 Z350\nG801 CE=0.05\n");
    for k in 0..MAX_SPLINE_POINTS + 5 {
        let a = k as f64 * 0.001;
        text.push_str(&format!("G01 X{:.4} Y{:.4}\n", 30.0 * a.cos(), 30.0 * a.sin()));
    }
    text.push_str("G802\n");
    let (r, _, _) = measured(&text);
    // The spline's start counts as its first point: point MAX_SPLINE_POINTS is the limit.
    too_long_at(&r, 2 + MAX_SPLINE_POINTS);
}

#[test]
fn a_spline_of_3000_points_fits_in_linear_time() {
    let mut text = String::from("G92 X350 Y0 Z350\nG801 CE=0.05\n");
    for k in 1..=3000 {
        let a = k as f64 / 3000.0 * std::f64::consts::TAU;
        text.push_str(&format!("G01 X{:.4} Y{:.4} F6000\n", 40.0 * (a.cos() - 1.0), 40.0 * a.sin()));
    }
    text.push_str("G802\n");
    let (r, took, peak) = measured(&text);
    assert!(r.is_ok(), "{:?}", r.err());
    // The dense solve of the old planner took 12 s and 3 × 72 MB here.
    assert!(took < Duration::from_secs(6), "{took:?}");
    assert!(peak < 200 * MB, "{} MB", peak / MB);
}

#[test]
fn the_tridiagonal_solve_matches_a_dense_lu_solve() {
    // Spline-like systems (diagonally dominant) of several sizes, against nalgebra's LU.
    let mut rng = fastrand::Rng::with_seed(7);
    for n in [2usize, 3, 5, 17, 200] {
        let h: Vec<f64> = (0..n).map(|_| 0.001 + rng.f64() * 0.05).collect();
        let (mut sub, mut diag, mut sup) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            if i > 0 {
                sub[i] = h[i - 1];
            }
            if i + 1 < n {
                sup[i] = h[i];
            }
            diag[i] = 2.0 * (sub[i] + sup[i]) + if i == 0 || i + 1 == n { 1.0 } else { 0.0 };
        }
        let rhs: Vec<f64> = (0..n).map(|_| rng.f64() * 10.0 - 5.0).collect();
        let mut dense = nalgebra::DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            dense[(i, i)] = diag[i];
            if i > 0 {
                dense[(i, i - 1)] = sub[i];
            }
            if i + 1 < n {
                dense[(i, i + 1)] = sup[i];
            }
        }
        let want = dense.lu().solve(&nalgebra::DVector::from_vec(rhs.clone())).unwrap();
        let mut x = rhs;
        let mut w = vec![0.0; n];
        solve_tridiagonal(&sub, &diag, &sup, &mut x, &mut w).unwrap();
        for i in 0..n {
            assert!((x[i] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()), "n={n} i={i}: {} vs {}", x[i], want[i]);
        }
    }
    // A vanishing pivot is refused, not divided by.
    let mut x = vec![1.0, 1.0];
    assert!(solve_tridiagonal(&[0.0, 1.0], &[0.0, 1.0], &[1.0, 0.0], &mut x, &mut [0.0; 2]).is_none());
}
