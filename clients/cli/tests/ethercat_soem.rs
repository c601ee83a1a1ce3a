//! The emulated CiA 402 drives against a second EtherCAT master that this project did not
//! write: SOEM, through `pysoem` from PyPI (installed by `.ci/run`), in a network namespace
//! of its own joined to the drives' by a veth pair. `ethercat_soem.py` beside this file runs
//! the checks: a fresh emulator discovered and its SII read, PDOs mapped over CoE, SDO reads
//! and refused writes with CiA 301's abort codes, DC with SYNC0, SAFE-OP and OP, CiA 402
//! shutdown → switch on → enable through the PDOs, an axis moved in CSP and in CSV, a fault
//! seen, refused while it lasts and reset after, the watchdog's fall to SAFE-OP. It asks this
//! test to pass a command to the emulator (`ask fault 1 7500`) when it needs one. The same
//! checks through ethercrab (zenarm's master) are in `ethercat/tests/` and `ethercat.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

#[path = "common/ecat.rs"]
mod ecat;
#[path = "common/netns.rs"]
mod netns;
use netns::Pair;

#[test]
fn soem_agrees_with_the_emulated_drives() {
    const TEST: &str = "ethercat_soem";
    let mut setup = match Pair::create(["eom", "eos"], ["om", "os"], None) {
        Ok(p) => p,
        Err(why) => return netns::skip(TEST, &format!("{why} (a veth pair between two namespaces)")),
    };
    let has_pysoem = Command::new("python3").args(["-c", "import pysoem"]).status().is_ok_and(|s| s.success());
    if !has_pysoem {
        return netns::skip(
            TEST,
            "pysoem is not installed (pip install -r clients/cli/tests/requirements-ethercat.txt)",
        );
    }
    let [m, s] = setup.names.clone();
    let [vm, vs] = setup.links.clone();
    ecat::quiet_link(&setup);
    let (mut drives, emu) = ecat::start(&s, &vs, "--no-brake-bits --realtime 82");
    setup.children.push(emu);
    drives.wait_for("ready 6", 10.0);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ethercat_soem.py");
    let mut soem = Command::new("ip")
        .args(["netns", "exec", &m, "python3", script, &vm])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut to_soem = soem.stdin.take().unwrap();
    let out = BufReader::new(soem.stdout.take().unwrap());
    let (mut passed, mut failed) = (Vec::new(), Vec::new());
    for line in out.lines().map_while(Result::ok) {
        if let Some(cmd) = line.strip_prefix("ask ") {
            let mark = drives.count();
            drives.send(cmd);
            let answer: Vec<String> = drives.since(mark).into_iter().filter(|l| l.starts_with("sync0 ")).collect();
            let answer = if answer.is_empty() { "ok".to_string() } else { answer.join("; ") };
            writeln!(to_soem, "{answer}").unwrap();
            to_soem.flush().unwrap();
            continue;
        }
        eprintln!("soem: {line}");
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else { continue };
        if let Some(name) = v["check"].as_str() {
            if v["ok"] == true {
                passed.push(name.to_string())
            } else {
                failed.push(format!("{name}: {}", v["detail"]))
            }
        }
    }
    let status = soem.wait().unwrap();
    eprintln!("SOEM against the emulated drives: {} checks passed, {} failed", passed.len(), failed.len());
    assert!(failed.is_empty(), "SOEM disagrees with the emulator: {failed:#?}");
    assert!(passed.len() >= 40, "only {} checks ran", passed.len());
    assert!(status.success(), "the SOEM script failed ({status})");
}
