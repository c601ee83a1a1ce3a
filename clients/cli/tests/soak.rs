//! The soak: `zenarm up` — real-time, as it runs by default — with two normal-priority CPU
//! hogs (`yes`) on the machine's cores, and the thesis circle (`zenarm demo circle`) back to
//! back; every stop counted by cause and told apart: a controller-side stop (its safety I/O
//! silent, its IK pipeline, a rejected solution, the lease of a live holder lapsed) is a
//! defect; a set-point watchdog after the client's own gap between set-points went past
//! the stream's watchdog is the client's starvation (it logs its own gaps) and is reported,
//! not failed. `ZENARM_SOAK_S` sets its length (CI: 180 s; 1800 for the half hour of
//! docs/reliability.md); `ZENARM_SOAK_NO_REALTIME=1` runs `up --no-realtime` instead, a
//! report. Loopback only; bounded in time.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::Killed;

/// Causes that are the controller's own: each is a defect under load.
const CONTROLLER_SIDE: [&str; 4] = ["safety-io-silent", "ik-pipeline-watchdog", "rejected-solution", "lease-expired"];

/// The client set-point stream's watchdog (ms, the default `stream_timeout_ms`).
const STREAM_WATCHDOG_MS: f64 = 100.0;

fn state(ep: &str) -> serde_json::Value {
    let o = common::zenarm(&["status", "--json", "--connect", ep]);
    serde_json::from_slice(&o.stdout).unwrap_or_default()
}

#[test]
fn the_circle_back_to_back_beside_two_cpu_hogs_makes_no_controller_side_stop() {
    let _turn = common::one_controller_at_a_time();
    let secs: u64 = std::env::var("ZENARM_SOAK_S").ok().and_then(|s| s.parse().ok()).unwrap_or(180);
    let realtime = std::env::var_os("ZENARM_SOAK_NO_REALTIME").is_none();
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let ep = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["up", "--no-pendant", "--no-bridge", "--listen", &ep];
    if !realtime {
        args.push("--no-realtime");
    }
    let _up = Killed(
        Command::new(env!("CARGO_BIN_EXE_zenarm")).args(&args).stdout(Stdio::null()).spawn().expect("zenarm up"),
    );
    let t = Instant::now();
    while state(&ep)["state"]["group"].is_null() {
        assert!(t.elapsed() < Duration::from_secs(30), "zenarm up never published its state");
        std::thread::sleep(Duration::from_millis(200));
    }
    let _hogs: Vec<Killed> =
        (0..2).map(|_| Killed(Command::new("yes").stdout(Stdio::null()).spawn().expect("yes"))).collect();
    let (mut circles, mut done) = (0, 0);
    let mut failed: Vec<String> = Vec::new();
    let mut by_cause: BTreeMap<String, usize> = BTreeMap::new();
    let mut controller_side = Vec::new();
    let (mut worst_radius, mut worst_gap) = (0.0f64, 0.0f64);
    let mut seen = state(&ep)["stops"].as_array().map_or(0, Vec::len);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(secs) {
        circles += 1;
        let o = common::zenarm(&["demo", "circle", "--json", "--connect", &ep]);
        let out = common::stdout(&o);
        let err = common::stderr(&o);
        // The client's own longest gap: in its result, or in its error when it stopped.
        let gap = out
            .lines()
            .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .map(|v| {
                worst_radius = worst_radius.max(v["radius_error_max_mm"].as_f64().unwrap_or(0.0));
                v["max_send_gap_ms"].as_f64().unwrap_or(0.0)
            })
            .or_else(|| {
                err.split("longest gap between set-points so far: ")
                    .nth(1)
                    .and_then(|r| r.split(" ms").next())
                    .and_then(|v| v.trim().parse::<f64>().ok())
            })
            .unwrap_or(0.0);
        worst_gap = worst_gap.max(gap);
        if o.status.success() {
            done += 1;
        } else {
            failed.push(format!("circle {circles}: {}", err.trim().lines().last().unwrap_or("(no message)")));
        }
        // Every new stop in the controller's log, by cause.
        let st = state(&ep);
        let stops = st["stops"].as_array().cloned().unwrap_or_default();
        for s in stops.iter().skip(seen) {
            let cause = s["cause"]["cause"].as_str().unwrap_or("?").to_string();
            if cause == "user-stop" {
                continue; // a user's stop is never a defect
            }
            let starved_client = cause == "setpoint-watchdog" && gap >= STREAM_WATCHDOG_MS;
            let key = if starved_client { format!("{cause} (client starved: {gap:.0} ms)") } else { cause.clone() };
            *by_cause.entry(key).or_default() += 1;
            if CONTROLLER_SIDE.contains(&cause.as_str()) || (cause == "setpoint-watchdog" && !starved_client) {
                controller_side.push(format!("circle {circles}: {} ({err})", s["cause"]["words"]));
            }
        }
        seen = stops.len();
        if st["state"]["latched"].is_object() {
            let _ = common::zenarm(&["reset", "--connect", &ep]);
        }
    }
    eprintln!(
        "soak {secs} s, up {}, two CPU hogs: {done} of {circles} circles completed, radius error max {worst_radius:.3} mm, the client's longest gap {worst_gap:.0} ms; stops by cause {by_cause:?}; circles that failed: {failed:#?}",
        if realtime { "real-time" } else { "--no-realtime" }
    );
    assert!(circles >= 3, "the soak ran ({circles} circles)");
    if realtime {
        assert!(controller_side.is_empty(), "controller-side stops under load: {controller_side:#?}");
    }
}
