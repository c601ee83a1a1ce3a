//! The multi-host test: the controller and two kinematics replicas in two network namespaces
//! joined by a veth pair (created and removed here; addresses only inside them), and the
//! thesis's circle drawn with the IK computed across that link, once with both replicas and
//! once while one of them is killed. Needs root and `ip`; without
//! them it says why it skipped.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// Removes the namespaces (and with them the veth pair) and the processes.
struct Hosts {
    names: [String; 2],
    children: Vec<Child>,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        for n in &self.names {
            ip(&["netns", "del", n]);
        }
    }
}

fn in_ns(ns: &str, args: &[&str]) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, env!("CARGO_BIN_EXE_zenarm")]).args(args);
    c
}

#[test]
fn controller_and_kinematics_node_on_two_hosts() {
    let uid = Command::new("id").arg("-u").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string()).ok();
    if uid.as_deref() != Some("0") {
        eprintln!("skipped: network namespaces need root (uid {uid:?})");
        return;
    }
    if !ip(&["-V"]) {
        eprintln!("skipped: `ip` (iproute2) is not installed");
        return;
    }
    let id = std::process::id() % 10_000;
    let (a, b) = (format!("zarm-ctl-{id}"), format!("zarm-kin-{id}"));
    let (va, vb) = (format!("zc{id}"), format!("zk{id}"));
    let mut hosts = Hosts { names: [a.clone(), b.clone()], children: Vec::new() };
    let net = 200 + (id % 50);
    let (addr_a, addr_b) = (format!("10.{net}.77.1"), format!("10.{net}.77.2"));
    let steps: Vec<Vec<String>> = vec![
        vec!["netns".into(), "add".into(), a.clone()],
        vec!["netns".into(), "add".into(), b.clone()],
        vec![
            "link".into(),
            "add".into(),
            va.clone(),
            "netns".into(),
            a.clone(),
            "type".into(),
            "veth".into(),
            "peer".into(),
            "name".into(),
            vb.clone(),
            "netns".into(),
            b.clone(),
        ],
        vec!["-n".into(), a.clone(), "addr".into(), "add".into(), format!("{addr_a}/24"), "dev".into(), va.clone()],
        vec!["-n".into(), b.clone(), "addr".into(), "add".into(), format!("{addr_b}/24"), "dev".into(), vb.clone()],
        vec!["-n".into(), a.clone(), "link".into(), "set".into(), va.clone(), "up".into()],
        vec!["-n".into(), b.clone(), "link".into(), "set".into(), vb.clone(), "up".into()],
        vec!["-n".into(), a.clone(), "link".into(), "set".into(), "lo".into(), "up".into()],
        vec!["-n".into(), b.clone(), "link".into(), "set".into(), "lo".into(), "up".into()],
    ];
    for s in &steps {
        let args: Vec<&str> = s.iter().map(String::as_str).collect();
        if !ip(&args) {
            eprintln!("skipped: `ip {}` failed (no namespace support here)", args.join(" "));
            return;
        }
    }
    let ctl_lan = format!("tcp/{addr_a}:7447");
    hosts.children.push(
        in_ns(&a, &["controller", "--no-realtime", "--listen", "tcp/127.0.0.1:7447", "--listen", &ctl_lan])
            .stdout(Stdio::null())
            .spawn()
            .expect("controller"),
    );
    std::thread::sleep(Duration::from_millis(500));
    // Two replicas of the analytic solver on the kinematics host (issue 18).
    for (instance, port) in [("k1", "7448"), ("k2", "7449")] {
        let listen = format!("tcp/127.0.0.1:{port}");
        hosts.children.push(
            in_ns(&b, &["kinematics", "--solver", "analytic", "--instance", instance, "--connect", &ctl_lan])
                .args(["--listen", &listen])
                .stdout(Stdio::null())
                .spawn()
                .expect("kinematics node"),
        );
    }
    std::thread::sleep(Duration::from_millis(1000));
    let circle = |a: &str| in_ns(a, &["demo", "circle", "--connect", "tcp/127.0.0.1:7447", "--json"]);
    let radius = |o: &std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = String::from_utf8_lossy(&o.stdout);
        let line = out.lines().find(|l| l.contains("radius_error_max_mm")).unwrap_or_else(|| panic!("{out}"));
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        v["radius_error_max_mm"].as_f64().unwrap()
    };
    // The circle, from a client on the controller's host: every IK request crosses the veth.
    let err = radius(&circle(&a).output().expect("demo"));
    eprintln!("two hosts: circle radius error max {err:.3} mm");
    assert!(err <= 0.5, "radius error {err} mm");
    // The same circle while one replica is killed (4 s in, on the circle): the other answers.
    let drawing = circle(&a).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("demo");
    std::thread::sleep(Duration::from_secs(4));
    let _ = hosts.children[1].kill();
    let _ = hosts.children[1].wait();
    let err = radius(&drawing.wait_with_output().expect("demo"));
    eprintln!("two hosts, a replica killed on the circle: radius error max {err:.3} mm");
    assert!(err <= 0.5, "radius error {err} mm with a replica killed");
    // The kinematics nodes really were on the other host: without them the move is refused.
    let _ = hosts.children[2].kill();
    let _ = hosts.children[2].wait();
    std::thread::sleep(Duration::from_millis(500));
    let o = in_ns(&a, &["demo", "circle", "--connect", "tcp/127.0.0.1:7447", "--json"]).output().expect("demo");
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("no kinematics node"), "{e}");
}
