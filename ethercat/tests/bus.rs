//! The controller core on six emulated CiA 402 drives through the EtherCAT master, on an
//! emulated line in this process (no socket, no root), at 1 kHz on the wall clock: a drive
//! fault, a SubDevice falling back to SAFE-OP and one dropped from the bus — each stop
//! naming its SubDevice and code, the reset refused while the cause lasts (naming the same
//! SubDevice, not drive 1), then done. Across all of it the control cycles never stall: the
//! longest gap between two cycle starts stays within two periods (the naming, the reset and
//! the bus's recovery run one bounded step per cycle, none inside a call).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

#[path = "common/emu_wire.rs"]
mod emu_wire;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use emu_wire::EmuWire;
use zenarm_controller::config::ControllerConfig;
use zenarm_controller::controller::{Controller, ResetOutcome};
use zenarm_controller::drive::{DriveFault, DriveSet};
use zenarm_controller::group::GroupState;
use zenarm_controller::rt::{monotonic_ns, run_fixed_rate_trimmed};
use zenarm_controller::safety::{SafetyInputs, StopCause};
use zenarm_ethercat::{EcAxis, Master, Mode, Options};

const PERIOD_NS: u64 = 1_000_000;

/// One rig at a time: both tests run real-time loops on the wall clock.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Rig {
    c: Controller<EcAxis>,
    wire: EmuWire,
    /// The bus's counters: the SYNC0 lock's trim of each next cycle.
    monitor: std::sync::Arc<zenarm_ethercat::BusMonitor>,
    t: u64,
    last_start: Option<u64>,
    max_gap_ns: u64,
    /// The longest of the commands' own calls (power, home, reset): they run on the control
    /// thread between two cycles, so they count against its period too.
    max_call_ns: u64,
    cycles: u64,
}

impl Rig {
    fn new(count: usize) -> Self {
        let cfg = zenarm_controller::sim::config_for("rx60", ControllerConfig::default());
        let wire = EmuWire::new(count, Duration::from_micros(60));
        let opts = Options {
            interface: "emulated".into(),
            mode: Mode::Csp,
            period_ns: PERIOD_NS,
            axes: 6,
            increments: cfg.drive.encoder_increments,
        };
        let w = wire.clone();
        let m = Master::open_with(opts, move || Ok(w.boxed())).expect("bring-up on the emulated line");
        let monitor = m.monitor();
        let d = &cfg.drive;
        let axes: [EcAxis; 6] =
            EcAxis::axes(m, d.encoder_increments, &[], d.brake_release_ms, d.brake_engage_ms).try_into().ok().unwrap();
        let start = zenarm_kinematics::model::presets::ready("rx60").unwrap();
        let model = zenarm_kinematics::model::presets::rx60();
        let c = Controller::new(model, cfg.clone(), DriveSet::new(axes, &cfg.drive), start).unwrap();
        Self { c, wire, monitor, t: 0, last_start: None, max_gap_ns: 0, max_call_ns: 0, cycles: 0 }
    }

    /// Runs 1 kHz cycles on the wall clock until `done` (checked after each) or `max` cycles.
    fn run_until(&mut self, max: u64, mut done: impl FnMut(&mut Controller<EcAxis>) -> bool) -> bool {
        let stop = AtomicBool::new(false);
        let mut reached = false;
        let (c, t, last, gap, n) =
            (&mut self.c, &mut self.t, &mut self.last_start, &mut self.max_gap_ns, &mut self.cycles);
        let monitor = self.monitor.clone();
        run_fixed_rate_trimmed(PERIOD_NS, max, 50_000, &stop, |_| {
            let now = monotonic_ns();
            if let Some(p) = *last {
                *gap = (*gap).max(now - p);
            }
            *last = Some(now);
            *t += PERIOD_NS;
            *n += 1;
            c.set_safety_inputs(SafetyInputs::all_clear(), *t);
            c.step(*t);
            reached = done(c);
            stop.store(reached, Ordering::Relaxed);
            // Phase-locked to the drives' SYNC0, as the controller node runs the loop.
            monitor.take_trim()
        });
        // The test looks between two runs: the next run's first cycle starts a new gap.
        self.last_start = None;
        reached
    }

    fn cycles(&mut self, n: u64) {
        self.run_until(n, |_| false);
    }

    /// A command's call on the controller, timed into [`Rig::max_call_ns`].
    fn call<R>(&mut self, f: impl FnOnce(&mut Controller<EcAxis>, u64) -> R) -> R {
        let (t, start) = (self.t, monotonic_ns());
        let r = f(&mut self.c, t);
        self.max_call_ns = self.max_call_ns.max(monotonic_ns() - start);
        r
    }

    fn standby(&mut self) {
        let t = self.t;
        self.c.set_safety_inputs(SafetyInputs::all_clear(), t);
        self.call(|c, t| c.power(true, t)).unwrap();
        assert!(self.run_until(3000, |c| c.group_state() == GroupState::Standby), "{:?}", self.c.group_state());
    }

    fn latest_stop(&self) -> StopCause {
        self.c.stop_log().last().expect("a stop").1
    }

    /// A reset, waited for over the cycles it takes: its outcome.
    fn reset(&mut self) -> Result<(), String> {
        match self.call(|c, t| c.reset(t)) {
            Ok(ResetOutcome::Done) => Ok(()),
            Ok(ResetOutcome::Pending) => {
                let mut out = None;
                assert!(
                    self.run_until(3000, |c| {
                        out = c.take_reset_result();
                        out.is_some()
                    }),
                    "the reset never ended"
                );
                out.unwrap().map_err(|e| e.to_string())
            }
            Err(e) => Err(e.to_string()),
        }
    }
}

#[test]
fn faults_are_named_resets_refused_then_done_and_the_cycles_never_stall() {
    // Real-time when permitted (as `zenarm up` runs it): the gap measured is the code's,
    // not the scheduler's.
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let rt = zenarm_controller::rt::setup_realtime(80);
    eprintln!("test loop: {}", rt.describe());
    let mut r = Rig::new(6);
    r.standby();
    r.call(|c, t| c.home(t)).unwrap();
    assert!(r.run_until(5000, |c| c.group_state() == GroupState::Standby));
    (r.max_gap_ns, r.max_call_ns) = (0, 0);

    // 1. A drive fault on drive 3: its stop names drive 3 and the drive's code.
    r.wire.line().bus.escs[2].drive.inject = Some(0x7500);
    assert!(r.run_until(200, |c| c.group_state() == GroupState::ErrorStop));
    assert_eq!(r.latest_stop(), StopCause::DriveFault { joint: 3, fault: DriveFault::Drive, code: 0x7500 });
    // Refused while it lasts — naming drive 3.
    let e = r.reset().unwrap_err();
    assert!(e.contains("drive 3: drive fault (code 0x7500)"), "{e}");
    r.wire.line().bus.escs[2].drive.inject = None;
    r.reset().unwrap();
    r.standby();

    // 2. Drive 2 falls back to SAFE-OP (0x001A): named with its AL status code.
    r.wire.line().bus.escs[1].fall_to_safeop(0x001A);
    assert!(r.run_until(200, |c| c.group_state() == GroupState::ErrorStop));
    assert_eq!(r.latest_stop(), StopCause::DriveFault { joint: 2, fault: DriveFault::LeftOp, code: 0x001A });
    r.reset().unwrap();
    r.standby();

    // 3. Drive 6 dropped from the bus: missing; the reset fails on it (not on drive 1).
    r.wire.line().bus.escs[5].present = false;
    let stopped = r.run_until(1500, |c| c.group_state() == GroupState::ErrorStop);
    assert!(stopped, "{:?} {:?} {:?}", r.c.group_state(), r.c.stop_log().last(), r.c.snapshot().powered);
    assert_eq!(r.latest_stop(), StopCause::DriveFault { joint: 6, fault: DriveFault::Missing, code: 0 });
    let e = r.reset().unwrap_err();
    assert!(e.contains("drive 6: no longer on the fieldbus"), "{e}");
    r.wire.line().bus.escs[5].present = true;
    // Back on the bus it fell to SAFE-OP by its watchdog (its process data stopped): the
    // reset acknowledges that and brings it to OP.
    r.cycles(150);
    r.reset().unwrap();
    r.standby();
    r.cycles(100);
    assert_eq!(r.c.group_state(), GroupState::Standby);

    let gap_ms = r.max_gap_ns as f64 * 1e-6;
    let call_ms = r.max_call_ns as f64 * 1e-6;
    eprintln!(
        "{} cycles through three faults, their naming and five resets: longest gap {gap_ms:.4} ms, longest command call {call_ms:.3} ms",
        r.cycles
    );
    // Two periods of the loop's grid — which the SYNC0 lock moves by at most
    // MAX_TRIM_FRACTION a cycle — between two cycle starts: at most one cycle missed.
    let two_periods_ms = 2.0 * PERIOD_NS as f64 * 1e-6 * (1.0 + zenarm_ethercat::MAX_TRIM_FRACTION);
    assert!(gap_ms <= two_periods_ms, "a control cycle stalled: {gap_ms:.4} ms between two cycle starts");
    // A command (power, a refused or a pending reset) returns within a period: its work
    // is advanced by the cycles, not done inside the call.
    // (Wall time: asserted where the test loop runs real-time, as the control thread does.)
    if rt.fifo.is_ok() {
        assert!(call_ms <= 1.0, "a command's call held the control thread for {call_ms:.3} ms");
    }
}

/// After the MainDevice's distributed-clock set-up (propagation delays from the port
/// times, offsets, 1000 drift-compensation writes), every SubDevice's system time agrees
/// with the reference's: its time difference register (0x092C, sign and magnitude) within
/// ±100 ns (before: −1 000 … −5 000 ns, the hop delay added to the port times but not to
/// the system time's reads). Then the loop, phase-locked to SYNC0, delivers every cycle's outputs between
/// two of the drives' own pulses, at most one in a thousand within 100 µs before the pulse
/// that takes them (none on a quiet machine; a VM's stolen time makes the rare late one).
#[test]
fn the_clocks_agree_along_the_line_and_frames_reach_the_drives_between_pulses() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _ = zenarm_controller::rt::setup_realtime(80);
    let mut r = Rig::new(6);
    // The reference (drive 1) is the one the others compare with: the drift compensation's
    // writes (FRMW) reach only them.
    for (k, e) in r.wire.line().bus.escs.iter().enumerate().skip(1) {
        let b = e.peek(0x092C, 4);
        let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let ns = i64::from(v & 0x7FFF_FFFF) * if v & 0x8000_0000 != 0 { -1 } else { 1 };
        eprintln!("drive {}: system time difference {ns} ns", k + 1);
        assert!(ns.abs() <= 100, "drive {}: 0x092C = {ns} ns", k + 1);
    }
    r.standby();
    // Locked in (the lock's error decays by 1/16 a cycle), then counted afresh.
    r.cycles(1000);
    let before: Vec<_> = r.wire.line().bus.escs.iter().map(|e| e.sync0).collect();
    r.cycles(3000);
    for (k, (e, b)) in r.wire.line().bus.escs.iter().zip(before).enumerate() {
        let (pulses, fresh, near) = (e.sync0.pulses - b.pulses, e.sync0.fresh - b.fresh, e.sync0.near - b.near);
        eprintln!(
            "drive {}: {pulses} pulses, {fresh} with new outputs, {near} within 100 µs, shortest margin {:.0} µs",
            k + 1,
            e.sync0.min_margin_ns as f64 * 1e-3
        );
        assert!(pulses >= 2900 && fresh * 100 >= pulses * 99, "drive {}: {fresh} of {pulses} pulses fed", k + 1);
        // The lock places each frame half a period before the pulse; on a VM a SCHED_FIFO
        // thread can still lose half a millisecond to the hypervisor now and then (CI saw 2
        // of 3 000 frames arrive 38 µs before their pulse — in time, but late): at most one
        // in a thousand within 100 µs, and 99 % of the pulses fed (above).
        assert!(near * 1000 <= pulses, "drive {}: {near} of {pulses} outputs within 100 µs of their pulse", k + 1);
    }
}
