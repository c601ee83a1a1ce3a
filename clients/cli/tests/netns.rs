//! The multi-host test: the controller and two kinematics replicas in two network namespaces
//! joined by a veth pair (created and removed here; addresses only inside them), and the
//! thesis's circle drawn with the IK computed across that link, once with both replicas and
//! once while one of them is killed. Needs root and `ip`; without
//! them it says why it skipped.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::process::Stdio;
use std::time::Duration;

#[path = "common/netns.rs"]
mod netns;
use netns::{Pair, zenarm_in as in_ns};

#[test]
fn controller_and_kinematics_node_on_two_hosts() {
    let net = 200 + std::process::id() % 50;
    let (addr_a, addr_b) = (format!("10.{net}.77.1"), format!("10.{net}.77.2"));
    let mut hosts = match Pair::create(["ctl", "kin"], ["zc", "zk"], Some([&addr_a, &addr_b])) {
        Ok(p) => p,
        Err(why) => return netns::skip("netns", &why),
    };
    let [a, b] = hosts.names.clone();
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
