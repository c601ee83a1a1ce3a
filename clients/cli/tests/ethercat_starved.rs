//! EtherCAT after the controller's process is starved: `zenarm up --drives ethercat:<veth>`
//! (normal priority — a CPU quota does not throttle SCHED_FIFO threads) against six emulated
//! drives, first capped at 30 % of one CPU for 15 s (its own cgroup; a third of what it uses
//! at rest when that is less — 2 % of the 8 % it used here), then stopped for
//! 200 ms and continued, 20 times. After each, the bus is back in OP after at most one
//! fieldbus stop and a reset (never a restart), the lost cycles settle at rest, and the
//! arm held still throughout. The earlier link died here for good: frame slots leaked one
//! by one (2/16 of the cycles lost, then 16/16). Needs root, `ip` and cgroups; without them
//! it says why it skipped.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::process::Stdio;
use std::time::{Duration, Instant};

#[path = "common/ecat.rs"]
mod ecat;
#[path = "common/netns.rs"]
mod netns;
use ecat::{run, state_has};
use netns::{Pair, zenarm_in as zenarm};

/// CPU time of process `pid` so far (s: user + system, /proc/<pid>/stat).
fn cpu_s(pid: u32) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let f: Vec<&str> = s.rsplit(')').next().unwrap_or_default().split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn state(ns: &str, ep: &str) -> serde_json::Value {
    serde_json::from_str(&state_has(ns, ep, "\"fieldbus\"", 10.0)).unwrap()
}

fn joints(v: &serde_json::Value) -> Vec<f64> {
    v["state"]["joints"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// The fieldbus stops in the state's stop log (their words).
fn bus_stops(v: &serde_json::Value) -> Vec<String> {
    v["stops"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["cause"]["cause"] == "drive-fault")
        .map(|e| e["cause"]["words"].as_str().unwrap_or_default().to_string())
        .collect()
}

/// Back to standby on the bus: a reset when a stop is latched (asked again while the bus
/// comes back), then power on. Returns how many resets it took.
fn recover(ns: &str, ep: &str) -> usize {
    let t = Instant::now();
    let mut resets = 0;
    loop {
        let v = state(ns, ep);
        match v["state"]["group"].as_str().unwrap() {
            "standby" => return resets,
            "error-stop" => {
                resets += 1;
                let _ = zenarm(ns, &["reset", "--connect", ep]).output();
            }
            "disabled" => {
                let _ = zenarm(ns, &["power", "on", "--connect", ep]).output();
            }
            _ => {}
        }
        assert!(t.elapsed() < Duration::from_secs(30), "the bus did not come back: {}", v["state"]);
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// Lost cycles over `secs` at rest: (lost, cycles).
fn lost_over(ns: &str, ep: &str, secs: f64) -> (u64, u64) {
    let a = state(ns, ep);
    std::thread::sleep(Duration::from_secs_f64(secs));
    let b = state(ns, ep);
    let f = |v: &serde_json::Value, k: &str| v["fieldbus"][k].as_u64().unwrap();
    (f(&b, "lost") - f(&a, "lost"), f(&b, "cycles") - f(&a, "cycles"))
}

/// After a starvation phase: back in OP after at most one fieldbus stop and a reset, the
/// arm where it was, the loss at rest small again.
fn check_after(ns: &str, ep: &str, phase: &str, before: &serde_json::Value) {
    std::thread::sleep(Duration::from_secs(1));
    let resets = recover(ns, ep);
    let after = state(ns, ep);
    let new: Vec<String> = bus_stops(&after).into_iter().skip(bus_stops(before).len()).collect();
    let moved = joints(before).iter().zip(joints(&after)).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let (lost, cycles) = lost_over(ns, ep, 3.0);
    eprintln!(
        "{phase}: {} fieldbus stop(s) {new:?}, {resets} reset(s), arm moved {moved:.2e} rad, then {lost} of {cycles} cycles lost at rest",
        new.len()
    );
    assert!(new.len() <= 1, "{phase}: more than one fieldbus stop: {new:?}");
    assert!(resets <= 2, "{phase}: {resets} resets (one, asked again while the bus came back)");
    assert!(moved < 1e-3, "{phase}: the arm moved {moved} rad without control");
    assert!(cycles > 2000, "{phase}: the bus runs ({cycles} cycles in 3 s)");
    assert!(lost * 100 <= cycles, "{phase}: {lost} of {cycles} cycles lost at rest after it");
}

#[test]
fn the_bus_comes_back_after_the_controller_is_starved_and_stopped() {
    let mut setup = match Pair::create(["esm", "ess"], ["tm", "ts"], None) {
        Ok(p) => p,
        Err(why) => {
            return netns::skip(
                "ethercat_starved",
                &format!("{why} (the EtherCAT link is a veth pair between two namespaces)"),
            );
        }
    };
    let [m, s] = setup.names.clone();
    let [vm, vs] = setup.links.clone();
    ecat::quiet_link(&setup);
    let (drives, emu) = ecat::start(&s, &vs, "--no-brake-bits --realtime 82");
    setup.children.push(emu);
    drives.wait_for("ready 6", 10.0);
    let ep = "tcp/127.0.0.1:7447";
    let spec = format!("ethercat:{vm}");
    let up = zenarm(&m, &["up", "--drives", &spec, "--no-realtime", "--no-pendant", "--no-bridge", "--listen", ep])
        .stdout(Stdio::null())
        .spawn()
        .expect("zenarm up");
    let pid = up.id();
    setup.children.push(up);
    for n in 1..=6 {
        drives.wait_for(&format!("al {n} 0x08 "), 20.0);
    }
    state_has(&m, ep, "\"group\":\"disabled\"", 20.0);
    // `ip netns exec` runs zenarm as its child: the quota and the signals go to zenarm itself.
    let zpid = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .ok()
        .and_then(|c| c.split_whitespace().next().and_then(|p| p.parse::<u32>().ok()))
        .unwrap_or(pid);
    let quota = match ecat::Quota::new(&format!("zarm-starve-{}", std::process::id()), zpid) {
        Ok(q) => q,
        Err(why) => {
            return netns::skip("ethercat_starved", &format!("{why} (the starvation needs a cgroup with a CPU quota)"));
        }
    };
    run(&mut zenarm(&m, &["power", "on", "--connect", ep]));
    state_has(&m, ep, "\"group\":\"standby\"", 10.0);
    run(&mut zenarm(&m, &["home", "--connect", ep]));
    state_has(&m, ep, "\"homed\":true", 10.0);
    state_has(&m, ep, "\"group\":\"standby\"", 10.0);

    // 1. 30 % of one CPU for 15 s — or a third of what the process uses at rest, if that is
    // less: a quota it does not reach would starve nothing.
    let c0 = cpu_s(zpid);
    std::thread::sleep(Duration::from_secs(2));
    let use_percent = (cpu_s(zpid) - c0) / 2.0 * 100.0;
    let cap = ((use_percent / 3.0) as u32).clamp(1, 30);
    eprintln!("zenarm up at rest on EtherCAT: {use_percent:.0} % of one CPU; capped at {cap} % for 15 s");
    let before = state(&m, ep);
    quota.limit(Some(cap)).unwrap();
    std::thread::sleep(Duration::from_secs(15));
    quota.limit(None).unwrap();
    eprintln!("throttled in {} periods of 100 ms", quota.throttled());
    assert!(quota.throttled() > 20, "the quota did not bite");
    check_after(&m, ep, &format!("{cap} % of a CPU for 15 s"), &before);

    // 2. Stopped for 200 ms, 20 times (the drives' watchdog, 100 ms, takes them to SAFE-OP).
    let before = state(&m, ep);
    for _ in 0..20 {
        let _ = std::process::Command::new("kill").args(["-STOP", &zpid.to_string()]).status();
        std::thread::sleep(Duration::from_millis(200));
        let _ = std::process::Command::new("kill").args(["-CONT", &zpid.to_string()]).status();
        std::thread::sleep(Duration::from_millis(300));
    }
    check_after(&m, ep, "stopped 20 × 200 ms", &before);
    drop(quota);
}
