//! "Nothing in the loop allocates": a counting global allocator watches 10 000 cycles of
//! a streaming T1 motion (supervision, interpolation, Jacobian, FK) and a stop.

#![allow(unsafe_code, clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::alloc::{GlobalAlloc, Layout, System};

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::feed::{FeedHold, FeedStep};
use zenarm_controller::group::GroupState;
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::safety::{Mode, SafetyInputs};
use zenarm_controller::sim;

struct Counting;

thread_local! {
    /// Only the test's own thread is counted (each test's on its own): the harness's
    /// threads (output capture, timers) and the other test allocate whenever they like.
    static WATCHED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static ALLOCS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn allocs() -> usize {
    ALLOCS.with(|a| a.get())
}

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if WATCHED.with(|w| w.get()) {
            ALLOCS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` above with this layout.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_control_cycle_does_not_allocate() {
    let mut c = sim::rx60(ControllerConfig::default(), sim::START_JOINTS).unwrap();
    let p = 1_000_000;
    let mut t = 0;
    c.set_safety_inputs(SafetyInputs::all_clear(), t);
    c.power(true, t).unwrap();
    let mut homing = false;
    while !(c.group_state() == GroupState::Standby && homing && c.snapshot().homed) {
        t += p;
        c.set_safety_inputs(SafetyInputs::all_clear(), t);
        c.step(t);
        if c.group_state() == GroupState::Standby && !homing {
            c.home(t).unwrap();
            homing = true;
        }
    }
    c.set_mode(Mode::T1, t).unwrap();
    let mut q = sim::START_JOINTS;
    WATCHED.with(|w| w.set(true));
    let before = allocs();
    for i in 0..10_000u64 {
        t += p;
        c.set_safety_inputs(SafetyInputs::all_clear(), t);
        if i % 20 == 0 && i < 8_000 {
            q[0] += 0.002;
            c.stream_setpoint(&q, None, SetpointSource::Client, t).unwrap();
        }
        c.step(t); // the stream stops at 8 s: the watchdog stop runs in here too
    }
    let after = allocs();
    WATCHED.with(|w| w.set(false));
    assert_eq!(after - before, 0, "{} allocations in 10 000 cycles", after - before);
    assert!(c.stop_log().count() >= 1, "the watchdog stop happened inside the measured cycles");
}

#[test]
fn the_feed_hold_does_not_allocate_per_cycle_or_per_path() {
    let mut f = FeedHold::new(1e-3, [10.0; 6]);
    let mut k = 0u64;
    let pull = |n: &mut u64| -> Result<[f64; 6], bool> {
        *n += 1;
        if *n % 500 == 0 { Err(true) } else { Ok([*n as f64 * 1e-4, 0.0, 0.0, 0.0, 0.0, 0.0]) }
    };
    let _ = f.step(|| pull(&mut k)); // its buffer exists before the count starts
    WATCHED.with(|w| w.set(true));
    let before = allocs();
    let mut paths = 0;
    for i in 0..5_000 {
        if i % 1000 == 300 {
            f.set_target(0.0); // a pause …
        }
        if i % 1000 == 700 {
            f.set_target(1.0); // … and a resume
        }
        if f.step(|| pull(&mut k)) == FeedStep::Done {
            f.reset(); // the next path
            paths += 1;
        }
    }
    let after = allocs();
    WATCHED.with(|w| w.set(false));
    assert_eq!(after - before, 0, "{} allocations", after - before);
    assert!(paths >= 3, "several paths ended and restarted in the measured cycles ({paths})");
}
