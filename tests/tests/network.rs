//! The network scenario suite in CI: every scenario of `docs/network.md` runs over the
//! impairment proxy on loopback (bounded: about two minutes) and meets its assertions
//! (`scenarios` module docs); its outcome matches the row of `docs/network.md`, whose
//! tables come from `cargo run --release -p zenarm-tests --bin network-report`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_tests::scenarios::{self, Expect, Pair};

/// The docs' rows: (pair, link name, look-ahead cell, result cell).
fn doc_rows() -> Vec<(Pair, String, String, String)> {
    let doc = include_str!("../../docs/network.md");
    let mut pair = None;
    let mut rows = Vec::new();
    for line in doc.lines() {
        if let Some(h) = line.strip_prefix("### ") {
            pair = if h.starts_with("Controller ↔ kinematics node (zenoh over UDP)") {
                Some(Pair::KinematicsUdp)
            } else if h.starts_with("Controller ↔ kinematics") {
                Some(Pair::Kinematics)
            } else if h.contains("lock-step") {
                Some(Pair::LegacyLockStep)
            } else if h.contains("waits ≤ 20 ms") {
                Some(Pair::LegacyFreeRunning)
            } else {
                None
            };
            continue;
        }
        let (Some(p), Some(rest)) = (pair, line.strip_prefix("| ")) else { continue };
        let cells: Vec<&str> = rest.split(" | ").collect();
        if cells.len() > 3 && cells[0] != "link" && !cells[0].starts_with("---") {
            rows.push((p, cells[0].to_string(), cells[1].to_string(), cells[2].to_string()));
        }
    }
    rows
}

#[test]
fn every_scenario_meets_its_assertions_and_matches_the_docs() {
    // Every batch's round trip and every unanswered one in the report of a failure (the
    // output of a passing test is not shown).
    zenarm_nodes::controller_node::trace_batches(true);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let rows = doc_rows();
    let mut failures = Vec::new();
    let mut outcomes = Vec::new();
    for s in scenarios::suite() {
        let look = if matches!(s.pair, Pair::Kinematics | Pair::KinematicsUdp) {
            format!("{} ms", s.lookahead_ms)
        } else {
            "—".into()
        };
        let Some(row) = rows.iter().find(|r| r.0 == s.pair && r.1 == s.name && r.2 == look) else {
            failures.push(format!("{} ({look}, {:?}): no row in docs/network.md", s.name, s.pair));
            continue;
        };
        let documented = if row.3.starts_with("completes") { Expect::Completes } else { Expect::Stops };
        if s.expect != Expect::Either && documented != s.expect {
            failures.push(format!("{}: docs say {:?}, the suite expects {:?}", s.name, documented, s.expect));
        }
        match rt.block_on(scenarios::run(&s)) {
            Ok(o) => {
                eprintln!(
                    "{} ({look}, {:?}): {:?} {:?}, {:.0} set-points/s, path {:.3} mm, step {:.2}",
                    o.name, o.pair, o.result, o.cause, o.setpoint_rate_hz, o.path_dev_mm, o.joint_step_ratio
                );
                if let Err(e) = o.check() {
                    failures.push(e);
                }
                outcomes.push(o);
            }
            Err(e) => failures.push(format!("{}: {e}", s.name)),
        }
    }
    eprintln!("{}", scenarios::table(&outcomes));
    assert!(failures.is_empty(), "{failures:#?}");
}
