//! The EtherCAT cycle at 1 kHz with six emulated CiA 402 SubDevices on a veth pair, beside
//! the simulated-drive loop, in one run: wake-up jitter, the cycle's compute time (the
//! controller step and, on EtherCAT, the frame's round trip), the round trip alone, and the
//! process's CPU time per cycle (all its threads: control, sender, receiver).
//!
//! `cargo bench -p zenarm-ethercat --bench ethercat_cycle` (root: it creates two network
//! namespaces and the veth pair, runs the emulator in one and the loops in the other,
//! removes them). `ZENARM_ECAT_BENCH_SECONDS` sets each run's length (default 20);
//! `ZENARM_ECAT_BENCH_RT=1` runs the loop thread with SCHED_FIFO (80) and the link's
//! threads above it (81), as `zenarm up --drives ethercat:…` does without `--no-realtime`,
//! and the emulator — standing in for the SubDevices' hardware — above those (82).
//!
//! Then the link itself, side by side on the same bus: ethercrab's own `tx_rx_task` (a thread
//! of its own woken by epoll, the cycle's future given up after 0.8 of the period) against
//! zenarm's `Link` (the frames sent and received on the cycle's own thread) — one
//! process-data frame per 1 ms on a fixed grid, no controller, the loop sleeping until each
//! deadline (no spin): round trip p50/p99, lost cycles, CPU per cycle of the process.
//!
//! Not criterion: what is measured is each cycle against a fixed grid of deadlines and the
//! tail of the distribution, not the mean of back-to-back iterations.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;

use zenarm_controller::config::ControllerConfig;
use zenarm_controller::drive::{Drive, DriveSet};
use zenarm_controller::group::GroupState;
use zenarm_controller::rt::{LoopStats, run_fixed_rate_trimmed};
use zenarm_controller::safety::SafetyInputs;
use zenarm_controller::sim;
use zenarm_kinematics::model::presets;

const PERIOD_NS: u64 = 1_000_000;
const SPIN_NS: u64 = 400_000;

fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// CPU time (ns) of every thread of this process so far.
fn cpu_ns() -> u64 {
    let mut sum = 0;
    if let Ok(dir) = std::fs::read_dir("/proc/self/task") {
        for t in dir.flatten() {
            if let Ok(s) = std::fs::read_to_string(t.path().join("schedstat")) {
                sum += s.split_whitespace().next().and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
            }
        }
    }
    sum
}

/// Powers the controller on, homes it and lets it hold, then runs the 1 kHz loop — on a
/// bus, phase-locked to its SYNC0 as the controller node runs it, with the phase error of
/// every cycle (µs) in `phases`.
fn run<D: Drive>(
    c: &mut zenarm_controller::controller::Controller<D>,
    seconds: u64,
    lock: Option<&zenarm_ethercat::BusMonitor>,
    phases: &mut Vec<f64>,
) -> (LoopStats, f64) {
    let mut t = 0;
    let step = |c: &mut zenarm_controller::controller::Controller<D>, t: &mut u64| {
        *t += PERIOD_NS;
        c.set_safety_inputs(SafetyInputs::all_clear(), *t);
        c.step(*t);
    };
    c.set_safety_inputs(SafetyInputs::all_clear(), t);
    c.power(true, t).unwrap();
    let mut homed = false;
    for _ in 0..3000 {
        step(c, &mut t);
        std::thread::sleep(std::time::Duration::from_micros(900));
        if c.group_state() == GroupState::Standby && !homed {
            c.home(t).unwrap();
            homed = true;
        }
    }
    assert!(homed && c.group_state() == GroupState::Standby, "not ready: {:?}", c.group_state());
    let stop = AtomicBool::new(false);
    let cpu0 = cpu_ns();
    phases.reserve(seconds as usize * 1000);
    let stats = run_fixed_rate_trimmed(PERIOD_NS, seconds * 1000, SPIN_NS, &stop, |_| {
        step(c, &mut t);
        lock.map_or(0, |m| {
            phases.push(m.report().sync0_phase_us);
            m.take_trim()
        })
    });
    let cpu = (cpu_ns() - cpu0) as f64 / stats.cycles as f64 * 1e-3;
    assert_eq!(c.group_state(), GroupState::Standby, "the loop stopped: {:?}", c.stop_log().last());
    (stats, cpu)
}

fn row(name: &str, s: &LoopStats, cpu_us: f64) -> String {
    format!(
        "| {name} | {} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.1} |",
        s.cycles,
        s.overruns,
        s.lateness.percentile_us(0.5),
        s.lateness.percentile_us(0.99),
        s.lateness.max_ns() as f64 * 1e-3,
        s.compute.percentile_us(0.5),
        s.compute.percentile_us(0.99),
        s.compute.max_ns() as f64 * 1e-3,
        cpu_us
    )
}

/// The emulated drives' clock error (ppm), as a bus's quartz against the PC's.
const CLOCK_PPM: &str = "100";

/// The loops, inside the MainDevice's namespace.
fn master(interface: &str, seconds: u64) {
    // ZENARM_ECAT_BENCH_RT=1: the loop thread with SCHED_FIFO and locked memory, as the
    // 1 kHz loop bench (the link's threads and the emulator stay at normal priority).
    let rt = std::env::var_os("ZENARM_ECAT_BENCH_RT").is_some();
    if rt {
        eprintln!("{}", zenarm_controller::rt::setup_realtime(80).describe());
    }
    let cfg = ControllerConfig::default();
    let mut simc = sim::rx60(cfg.clone(), sim::START_JOINTS).unwrap();
    let (sim_stats, sim_cpu) = run(&mut simc, seconds, None, &mut Vec::new());
    let opts = zenarm_ethercat::Options {
        interface: interface.into(),
        mode: zenarm_ethercat::Mode::Csp,
        period_ns: PERIOD_NS,
        axes: 6,
        increments: cfg.drive.encoder_increments,
    };
    let m = zenarm_ethercat::Master::open(opts).unwrap();
    let monitor = m.monitor();
    let d = &cfg.drive;
    let axes = zenarm_ethercat::EcAxis::axes(m, d.encoder_increments, &[], d.brake_release_ms, d.brake_engage_ms);
    let bus = axes[0].bus();
    let axes: [zenarm_ethercat::EcAxis; 6] = axes.try_into().ok().unwrap();
    let mut ec = zenarm_controller::controller::Controller::new(
        presets::rx60(),
        cfg.clone(),
        DriveSet::new(axes, &cfg.drive),
        sim::START_JOINTS,
    )
    .unwrap();
    let n0 = bus.lock().unwrap().stats().round_trips_us.len();
    let mut phases = Vec::new();
    let (ec_stats, ec_cpu) = run(&mut ec, seconds, Some(&monitor), &mut phases);
    let b = bus.lock().unwrap();
    let mut rt: Vec<f64> = b.stats().round_trips_us.clone();
    let _ = n0;
    rt.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| rt[((rt.len() - 1) as f64 * p) as usize];
    println!("| loop | cycles | overruns | jitter p50 µs | p99 | max | compute p50 µs | p99 | max | CPU µs/cycle |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!("{}", row("simulated drives", &sim_stats, sim_cpu));
    println!("{}", row("EtherCAT, 6 emulated SubDevices", &ec_stats, ec_cpu));
    println!();
    println!(
        "EtherCAT frame round trip (last {} cycles): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; cycles lost {} of {}; EtherCAT/simulated compute p50 ratio {:.0}",
        rt.len(),
        q(0.5),
        q(0.99),
        q(1.0),
        b.stats().lost,
        b.stats().cycles,
        ec_stats.compute.percentile_us(0.5) / sim_stats.compute.percentile_us(0.5).max(1.0)
    );
    // The lock's error after its first second (the pull-in from wherever the first cycle fell).
    let mut e: Vec<f64> = phases.iter().skip(1000).map(|p| p.abs()).collect();
    e.sort_by(|a, b| a.total_cmp(b));
    if !e.is_empty() {
        let q = |p: f64| e[((e.len() - 1) as f64 * p) as usize];
        println!(
            "SYNC0 phase error (locked, averaged over ~16 cycles, after the first second; emulated drives' clock {CLOCK_PPM} ppm fast): |e| p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            q(0.5),
            q(0.99),
            q(1.0)
        );
    }
}

/// One kind of link for the comparison.
#[derive(Clone, Copy, PartialEq)]
enum LinkKind {
    /// ethercrab's `tx_rx_task` on a thread of its own.
    EthercrabTask,
    /// zenarm's `Link`.
    Own,
}

type BenchGroup = ethercrab::SubDeviceGroup<
    16,
    256,
    ethercrab::DefaultLock,
    ethercrab::subdevice_group::Op,
    ethercrab::subdevice_group::HasDc,
>;

/// The emulated drives to OP with their default mapping and SYNC0 at 1 ms.
async fn to_op(md: &'static ethercrab::MainDevice<'static>) -> BenchGroup {
    use ethercrab::subdevice_group::DcConfiguration;
    let mut group = md.init_single_group::<16, 256>(ethercrab::std::ethercat_now).await.unwrap();
    for mut sd in group.iter_mut(md) {
        sd.set_dc_sync(ethercrab::DcSync::Sync0);
    }
    let group = group.into_pre_op_pdi(md).await.unwrap();
    let dc = DcConfiguration {
        start_delay: std::time::Duration::from_millis(50),
        sync0_period: std::time::Duration::from_nanos(PERIOD_NS),
        sync0_shift: std::time::Duration::from_nanos(PERIOD_NS / 2),
    };
    let group = group.configure_dc_sync(md, dc).await.unwrap();
    let group = group.into_safe_op(md).await.unwrap();
    let group = group.request_into_op(md).await.unwrap();
    for _ in 0..5000 {
        if group.tx_rx_dc(md).await.is_ok_and(|r| r.all_op()) {
            return group;
        }
        async_io::Timer::after(std::time::Duration::from_millis(1)).await;
    }
    panic!("not in OP");
}

/// One read of a register, pinned.
type Read = std::pin::Pin<Box<dyn std::future::Future<Output = Result<u16, ethercrab::error::Error>>>>;

/// Frame slots nobody owns: of sixteen reads asked at once (each polled once), those that
/// find no free slot.
fn leaked_slots(md: &'static ethercrab::MainDevice<'static>) -> usize {
    use std::task::{Context, Poll, Waker};
    let mut reads: Vec<Read> =
        (0..16).map(|_| Box::pin(ethercrab::Command::brd(0x0130).receive::<u16>(md)) as Read).collect();
    let mut cx = Context::from_waker(Waker::noop());
    reads.iter_mut().map(|r| r.as_mut().poll(&mut cx)).filter(|p| matches!(p, Poll::Ready(Err(_)))).count()
}

/// `seconds` of 1 kHz process-data cycles through `kind`: (round trips µs sorted, lost, CPU
/// µs/cycle, frame slots leaked at the end).
fn link_run(interface: &str, kind: LinkKind, seconds: u64) -> (Vec<f64>, u64, f64, usize) {
    use std::time::{Duration, Instant};
    let storage: &'static ethercrab::PduStorage<16, { ethercrab::PduStorage::element_size(1100) }> =
        Box::leak(Box::new(ethercrab::PduStorage::new()));
    let (tx, rx, pdu_loop) = storage.try_split().unwrap();
    let timeouts = ethercrab::Timeouts { pdu: Duration::from_millis(5), ..ethercrab::Timeouts::default() };
    let cfg = ethercrab::MainDeviceConfig {
        dc_static_sync_iterations: 1000,
        retry_behaviour: ethercrab::RetryBehaviour::None,
    };
    let md: &'static ethercrab::MainDevice<'static> =
        Box::leak(Box::new(ethercrab::MainDevice::new(pdu_loop, timeouts, cfg)));
    let wait = Duration::from_nanos(PERIOD_NS * 8 / 10);
    // The cycle: ethercrab's way (block on the future, give it up at the deadline) or ours.
    let mut own = None;
    let group = match kind {
        LinkKind::EthercrabTask => {
            let task = ethercrab::std::tx_rx_task(interface, tx, rx).unwrap();
            // Under ZENARM_ECAT_BENCH_RT its thread runs above the loop, as the earlier
            // link's threads did (81 over 80): a fair race.
            let rt = std::env::var_os("ZENARM_ECAT_BENCH_RT").is_some();
            std::thread::spawn(move || {
                if rt {
                    let _ = zenarm_controller::rt::setup_realtime(81);
                }
                async_io::block_on(task)
            });
            async_io::block_on(to_op(md))
        }
        LinkKind::Own => {
            let wire = zenarm_ethercat::link::socket::RawSocket::open(interface).unwrap();
            let mut link = zenarm_ethercat::link::Link::new(Box::new(wire), tx, rx);
            let g = link.run(to_op(md), Instant::now() + Duration::from_secs(20)).unwrap();
            own = Some(link);
            g
        }
    };
    let mut rts = Vec::with_capacity(seconds as usize * 1000);
    let mut lost = 0;
    let stop = AtomicBool::new(false);
    let cpu0 = cpu_ns();
    // No spin before the deadline: the CPU column is the link's and the timer's.
    let stats = run_fixed_rate_trimmed(PERIOD_NS, seconds * 1000, 0, &stop, |_| {
        let t = Instant::now();
        let ok = match own.as_mut() {
            Some(link) => matches!(link.run(group.tx_rx_dc(md), t + wait), Some(Ok(_))),
            None => async_io::block_on(futures_lite::future::or(async { group.tx_rx_dc(md).await.is_ok() }, async {
                async_io::Timer::after(wait).await;
                false
            })),
        };
        if ok {
            rts.push(t.elapsed().as_secs_f64() * 1e6);
        } else {
            lost += 1;
        }
        0
    });
    let cpu = (cpu_ns() - cpu0) as f64 / stats.cycles as f64 * 1e-3;
    rts.sort_by(|a, b| a.total_cmp(b));
    // Any frame still in flight has timed out by now (5 ms).
    std::thread::sleep(Duration::from_millis(20));
    (rts, lost, cpu, leaked_slots(md))
}

/// The two links side by side.
fn compare_links(interface: &str, seconds: u64) {
    println!();
    println!("| link | cycles | lost | round trip p50 µs | p99 | max | CPU µs/cycle | slots leaked (of 16) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (name, kind) in [
        ("ethercrab tx_rx_task (thread of its own, epoll)", LinkKind::EthercrabTask),
        ("zenarm Link (the cycle's thread, ppoll)", LinkKind::Own),
    ] {
        let (rt, lost, cpu, leaked) = link_run(interface, kind, seconds);
        let q = |p: f64| rt.get(((rt.len().max(1) - 1) as f64 * p) as usize).copied().unwrap_or(f64::NAN);
        println!(
            "| {name} | {} | {lost} | {:.0} | {:.0} | {:.0} | {cpu:.1} | {leaked} |",
            rt.len() as u64 + lost,
            q(0.5),
            q(0.99),
            q(1.0)
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--emulator") {
        // The emulator stands in for SubDevice hardware, which never waits for a CPU: under
        // ZENARM_ECAT_BENCH_RT it runs above everything else.
        if std::env::var_os("ZENARM_ECAT_BENCH_RT").is_some() {
            eprintln!("emulator: {}", zenarm_controller::rt::setup_realtime(82).describe());
        }
        let args = vec!["--interface".into(), args[i + 1].clone(), "--clock-ppm".into(), CLOCK_PPM.into()];
        zenarm_ecat_emu::cli::run(args).unwrap();
        return;
    }
    let seconds = std::env::var("ZENARM_ECAT_BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20u64);
    if let Some(i) = args.iter().position(|a| a == "--master") {
        master(&args[i + 1], seconds);
        compare_links(&args[i + 1], seconds);
        return;
    }
    if args.iter().any(|a| a == "--test" || a == "--list") {
        return; // `cargo test --benches`: nothing to test here
    }
    let uid = Command::new("id").arg("-u").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if uid.ok().as_deref() != Some("0") || !ip(&["-V"]) {
        eprintln!("skipped: the EtherCAT bench needs root and `ip` (network namespaces, raw sockets)");
        return;
    }
    let id = std::process::id() % 10_000;
    let (m, s, vm, vs) = (format!("zarm-bm-{id}"), format!("zarm-bs-{id}"), format!("bm{id}"), format!("bs{id}"));
    for st in [
        vec!["netns", "add", &m],
        vec!["netns", "add", &s],
        vec!["link", "add", &vm, "netns", &m, "type", "veth", "peer", "name", &vs, "netns", &s],
        vec!["-n", &m, "link", "set", &vm, "up"],
        vec!["-n", &s, "link", "set", &vs, "up"],
    ] {
        assert!(ip(&st), "ip {}", st.join(" "));
    }
    let exe = std::env::current_exe().unwrap();
    let mut emu = Command::new("ip")
        .args(["netns", "exec", &s])
        .arg(&exe)
        .args(["--emulator", &vs])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let status = Command::new("ip").args(["netns", "exec", &m]).arg(&exe).args(["--master", &vm]).status();
    let _ = emu.kill();
    let _ = emu.wait();
    ip(&["netns", "del", &m]);
    ip(&["netns", "del", &s]);
    assert!(status.is_ok_and(|s| s.success()), "the bench's loops failed");
}
