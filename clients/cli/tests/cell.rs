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
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/router/client.json5");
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

/// One HTTP GET on loopback: status and body.
fn get(at: std::net::SocketAddr, path: &str) -> Option<(u16, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect_timeout(&at, Duration::from_secs(2)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: {at}\r\nConnection: close\r\n\r\n").as_bytes()).ok()?;
    let mut r = String::new();
    s.read_to_string(&mut r).ok()?;
    let status = r.split(' ').nth(1).and_then(|c| c.parse().ok())?;
    Some((status, r.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default()))
}

/// A pendant on the cell's router offers every robot in its menu and draws the Puma.
fn pendant_menu_lists_the_cell(cfg: &str) {
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let at: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let _pendant = common::Killed(
        Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["pendant", "--pendant-addr", &at.to_string(), "--robot", "rx60-a", "--zenoh-config", cfg])
            .stdout(Stdio::null())
            .spawn()
            .expect("zenarm pendant"),
    );
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        if let Some((200, b)) = get(at, "/api/robots") {
            let v: serde_json::Value = serde_json::from_str(&b).expect("JSON");
            if v["robots"] == serde_json::json!(["puma-c", "rx60-a", "rx60-b"]) {
                break;
            }
        }
        assert!(Instant::now() < end, "the pendant's menu never listed the cell: {:?}", get(at, "/api/robots"));
        std::thread::sleep(Duration::from_millis(200));
    }
    let (st, b) = get(at, "/api/view?robot=puma-c").expect("view");
    assert_eq!(st, 200, "{b}");
    let v: serde_json::Value = serde_json::from_str(&b).expect("a view");
    assert_eq!(v["live"], true, "{v}");
}

/// With `--shared-kinematics` one kinematics process loads the three models (`--also`) and
/// serves each robot under its own key space.
#[test]
fn status_all_lists_every_robot_of_a_cell_with_its_replica() {
    let _turn = common::one_controller_at_a_time();
    let ep = free_ep();
    let cell = Cell(Some(
        Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["cell", "--no-realtime", "--shared-kinematics", "--listen", &ep])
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
                pendant_menu_lists_the_cell(&cfg);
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

/// `zenarm cell --demo` with `robots` (name=preset; none: the default cell): every robot's
/// circle completes with no starved cycle, within 0.5 mm, its round trips sampled; the
/// figures.
fn cell_demo(robots: &[&str]) -> Vec<serde_json::Value> {
    let ep = free_ep();
    let mut args = vec!["cell", "--no-realtime", "--listen", &ep, "--demo", "--json"];
    for r in robots {
        args.extend(["--robot", r]);
    }
    let o = zenarm(&args);
    assert!(o.status.success(), "zenarm cell --demo: {}\n{}", stderr(&o), stdout(&o));
    let out = stdout(&o);
    let line = out.lines().find(|l| l.contains("router_cpu_share")).unwrap_or_else(|| panic!("{out}"));
    let v: serde_json::Value = serde_json::from_str(line).expect("figures");
    eprintln!("cell: {v}");
    let robots = v["robots"].as_array().expect("robots").clone();
    for r in &robots {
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
    robots
}

/// The CI size: one robot (the Puma, whose circle is its own) through the router, with the
/// cell's figures.
#[test]
fn a_cell_draws_its_circle_through_the_router_with_its_figures() {
    let _turn = common::one_controller_at_a_time();
    let robots = cell_demo(&["puma-c=puma560"]);
    assert_eq!(robots.len(), 1);
    assert_eq!(robots[0]["preset"], "puma560");
}

/// The figures of docs/network.md: three robots at once — seven processes and three 1 kHz
/// loops at normal priority on the CI's two cores, where one run saw the Puma's stream run
/// dry (`ik-pipeline-watchdog`); run with
/// `cargo test -p zenarm --test cell -- --ignored --nocapture`.
#[test]
#[ignore = "report: three robots' circles at once (docs/network.md, a cell)"]
fn three_robots_draw_their_circles_at_the_same_time_through_one_router() {
    let _turn = common::one_controller_at_a_time();
    let robots = cell_demo(&[]);
    assert_eq!(robots.len(), 3);
    assert_eq!(robots[0]["preset"], "rx60");
    assert_eq!(robots[2]["preset"], "puma560");
}

/// The Python `mcap` reader's view of a recording (`clients/python/tests/read_mcap.py`).
fn read_mcap(path: &std::path::Path) -> serde_json::Value {
    let o = common::python("clients/python/tests/read_mcap.py", &[path.to_str().expect("path")]);
    assert!(o.status.success(), "the mcap reader failed: {}", stderr(&o));
    serde_json::from_str(stdout(&o).trim()).expect("JSON from read_mcap.py")
}

/// Through the router a recorder sees what other clients publish: the safety inputs of a
/// separate safety I/O process and a jog client's twists, besides the controller's state.
#[test]
fn a_recorder_on_the_router_sees_every_clients_publications() {
    let _turn = common::one_controller_at_a_time();
    let ep = free_ep();
    let cfg = client_config(&ep, "record");
    let spawn = |args: &[&str]| {
        common::Killed(
            Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(args)
                .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn"),
        )
    };
    let _router = spawn(&["router", "--listen", &ep]);
    std::thread::sleep(Duration::from_millis(300));
    let _controller = spawn(&["controller", "--no-realtime", "--no-sim-safety-io", "--zenoh-config", &cfg]);
    let _safety = spawn(&["safety-io", "--zenoh-config", &cfg]);
    let _kin = spawn(&["kinematics", "--solver", "analytic", "--zenoh-config", &cfg]);
    let z = |args: &[&str]| {
        let mut a = args.to_vec();
        a.extend(["--zenoh-config", &cfg]);
        common::zenarm(&a)
    };
    let end = Instant::now() + Duration::from_secs(20);
    while !z(&["power", "on"]).status.success() {
        assert!(Instant::now() < end, "the controller never took power on");
        std::thread::sleep(Duration::from_millis(300));
    }
    let o = z(&["home"]);
    assert!(o.status.success(), "home: {}", stderr(&o));
    let dir = std::env::temp_dir().join(format!("zenarm-cell-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("router.mcap");
    let rec = {
        let (file, cfg) = (file.display().to_string(), cfg.clone());
        std::thread::spawn(move || common::zenarm(&["record", &file, "--seconds", "4", "--zenoh-config", &cfg]))
    };
    std::thread::sleep(Duration::from_millis(1000));
    let o = z(&["jog", "y+", "--speed-mm-s", "20", "--seconds", "1"]);
    assert!(o.status.success(), "jog: {}", stderr(&o));
    let o = rec.join().expect("record");
    assert!(o.status.success(), "record: {}", stderr(&o));
    let v = read_mcap(&file);
    let count = |suffix: &str| {
        v["channels"]
            .as_object()
            .expect("channels")
            .iter()
            .filter(|(k, _)| k.ends_with(suffix))
            .map(|(_, n)| n.as_u64().unwrap_or(0))
            .sum::<u64>()
    };
    eprintln!("recorded through the router: {}", v["channels"]);
    assert!(count("/state") > 50, "the controller's state: {}", v["channels"]);
    assert!(count("io/safety") > 50, "the safety I/O process's inputs (every 20 ms): {}", v["channels"]);
    assert!(count("teleop/twist") > 5, "the jog client's twists: {}", v["channels"]);
    let _ = std::fs::remove_dir_all(&dir);
}
