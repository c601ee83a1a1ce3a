//! Issue 18: a cell of three robots (two RX60s and a Puma 560) through one zenoh router,
//! every controller and kinematics node its own process; `zenarm status --all` lists them
//! and `zenarm cell --demo` draws their circles at the same time.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{stderr, stdout};

/// `zenarm cell` ended as an operator ends it (SIGTERM: its processes with it).
struct Cell(Option<std::process::Child>);

impl Drop for Cell {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = Command::new("kill").args(["-TERM", &c.id().to_string()]).status();
            let end = Instant::now() + Duration::from_secs(10);
            while Instant::now() < end && c.try_wait().ok().flatten().is_none() {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn zenarm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_zenarm")).args(args).output().expect("zenarm runs")
}

/// The shipped client configuration pointed at `ep`, written for the test.
fn client_config(ep: &str, tag: &str) -> String {
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/router/client.json5");
    let text = std::fs::read_to_string(shipped).expect("config/router/client.json5");
    let dir = std::env::temp_dir().join(format!("zenarm-cell-test-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("client.json5");
    std::fs::write(&p, text.replace("tcp/127.0.0.1:7447", ep)).expect("write");
    p.display().to_string()
}

fn free_ep() -> String {
    format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().expect("port"))
}

#[test]
fn status_all_lists_every_robot_of_a_cell_with_its_replica() {
    let _turn = common::one_controller_at_a_time();
    let ep = free_ep();
    let cell = Cell(Some(
        Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["cell", "--no-realtime", "--listen", &ep])
            .stdout(Stdio::null())
            .spawn()
            .expect("zenarm cell"),
    ));
    let cfg = client_config(&ep, "status");
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        let o = zenarm(&["status", "--all", "--json", "--zenoh-config", &cfg]);
        if o.status.success() {
            let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON");
            let ready = ["rx60-a", "rx60-b", "puma-c"]
                .iter()
                .all(|r| v[r]["pipeline"]["replicas"].as_u64().is_some_and(|n| n >= 1));
            if ready {
                // Each robot in its own key space: the Puma's joints are its own ready pose,
                // not an RX60's.
                assert_ne!(v["puma-c"]["state"]["joints"], v["rx60-a"]["state"]["joints"]);
                let text = zenarm(&["status", "--all", "--zenoh-config", &cfg]);
                let t = stdout(&text);
                for r in ["zenarm/puma-c:", "zenarm/rx60-a:", "zenarm/rx60-b:"] {
                    assert!(t.contains(r), "{r} missing from {t}");
                }
                assert!(t.contains("1 kinematics replica"), "{t}");
                // SIGTERM ends the cell and every process of it.
                drop(cell);
                let o = zenarm(&["status", "--all", "--zenoh-config", &cfg]);
                assert!(!o.status.success(), "a robot is still there: {}", stdout(&o));
                return;
            }
        }
        assert!(Instant::now() < end, "the cell never showed its three robots: {} {}", stdout(&o), stderr(&o));
        std::thread::sleep(Duration::from_millis(300));
    }
}

#[test]
fn three_robots_draw_their_circles_at_the_same_time_through_one_router() {
    let _turn = common::one_controller_at_a_time();
    let ep = free_ep();
    let o = zenarm(&["cell", "--no-realtime", "--listen", &ep, "--demo", "--json"]);
    assert!(o.status.success(), "zenarm cell --demo: {}\n{}", stderr(&o), stdout(&o));
    let out = stdout(&o);
    let line = out.lines().find(|l| l.contains("router_cpu_share")).unwrap_or_else(|| panic!("{out}"));
    let v: serde_json::Value = serde_json::from_str(line).expect("figures");
    eprintln!("cell: {v}");
    let robots = v["robots"].as_array().expect("robots");
    assert_eq!(robots.len(), 3);
    for r in robots {
        let name = r["robot"].as_str().unwrap();
        assert_eq!(r["starved_cycles"].as_u64(), Some(0), "{name}: starved");
        let err = r["circle"]["radius_error_max_mm"].as_f64().unwrap();
        assert!(err <= 0.5, "{name}: radius error {err} mm");
        assert!(r["circle"]["samples"].as_u64().unwrap() > 300, "{name}: {r}");
        let (p50, p99) = (r["ik_rtt_p50_us"].as_u64().unwrap(), r["ik_rtt_p99_us"].as_u64().unwrap());
        assert!(r["ik_rtt_samples"].as_u64().unwrap() > 50, "{name}: the stream's round trips were sampled");
        assert!(p50 > 0 && p50 <= p99, "{name}: p50 {p50} µs, p99 {p99} µs");
    }
    let share = v["router_cpu_share"].as_f64().unwrap();
    assert!(share > 0.0 && share < 2.0, "the router's CPU share {share}");
    // Both circles of the RX60s are the same (same preset, same circle), the Puma's its own.
    assert_eq!(robots[0]["preset"], "rx60");
    assert_eq!(robots[2]["preset"], "puma560");
}
