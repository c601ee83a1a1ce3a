//! EtherCAT drives end to end: six emulated CiA 402 drives (`zenarm-ecat-emu`) in one
//! network namespace, `zenarm up --drives ethercat:<veth>` in another, joined by a veth
//! pair the test creates and removes (no IP address anywhere: EtherCAT frames only).
//! Discovery, the state machine to OP, the thesis circle against the simulated drives'
//! figure of the same run, the e-stop's power cut timed from the frames, and the named
//! stops of an injected drive fault, a dropped SubDevice and a burst of lost frames, each
//! followed by reset and power-on. Needs root and `ip`; without them it says why it skipped.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::process::Stdio;
use std::time::{Duration, Instant};

#[path = "common/ecat.rs"]
mod ecat;
#[path = "common/netns.rs"]
mod netns;
use ecat::{controller_clock, radius, run, state_has};
use netns::{Pair, zenarm_in as zenarm};

/// The emulated drives' clock error (ppm): 200 ppm drift the SYNC0 grid 0.2 µs a cycle
/// against the controller's clock, a whole period in 5 s if the loop were not locked.
const CLOCK_PPM: &str = "200";

#[test]
fn six_emulated_cia402_drives_on_a_veth_link() {
    let mut setup = match Pair::create(["ecm", "ecs"], ["em", "es"], None) {
        Ok(p) => p,
        Err(why) => {
            return netns::skip(
                "ethercat",
                &format!("{why} (the EtherCAT link is a veth pair between two namespaces)"),
            );
        }
    };
    let [m, s] = setup.names.clone();
    let [vm, vs] = setup.links.clone();
    ecat::quiet_link(&setup);
    // The drives: this test binary again, as the emulator, in the drives' namespace — their
    // clock 200 ppm fast, no brake bits in 0x60FD (as most real drives), at real-time
    // priority (they stand for SubDevice hardware, which never waits for a CPU).
    let args = format!("--clock-ppm {CLOCK_PPM} --no-brake-bits --realtime 82");
    let (mut drives, emu) = ecat::start(&s, &vs, &args);
    setup.children.push(emu);
    drives.wait_for("ready 6", 10.0);

    // Discovery: six SubDevices with the emulated drive's identity.
    let spec = format!("ethercat:{vm}");
    let found = run(&mut zenarm(&m, &["drives", &spec, "--json"]));
    let found: Vec<serde_json::Value> = found.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(found.len(), 6, "{found:?}");
    for (k, d) in found.iter().enumerate() {
        assert_eq!(d["position"], k + 1);
        assert_eq!(d["address"], 0x1000 + k);
        assert_eq!(d["vendor_id"], 0x0ECA);
        assert_eq!(d["product_code"], 0x0402);
        assert_eq!(d["serial"], k + 1);
        assert_eq!(d["name"], "zenarm emulated CiA 402 drive");
    }

    // The controller on the EtherCAT drives: every SubDevice reaches OP.
    let ep = "tcp/127.0.0.1:7447";
    let mark = drives.count();
    setup.children.push(
        // Real-time, as `zenarm up` runs by default: the control thread at SCHED_FIFO 80.
        zenarm(&m, &["up", "--drives", &spec, "--no-pendant", "--no-bridge", "--listen", ep])
            .stdout(Stdio::null())
            .spawn()
            .expect("zenarm up"),
    );
    for n in 1..=6 {
        drives.wait_for(&format!("al {n} 0x08 "), 20.0);
    }
    let path: Vec<String> = drives.since(mark).into_iter().filter(|l| l.starts_with("al 1 ")).collect();
    let states: Vec<&str> = path.iter().map(|l| l.split(' ').nth(2).unwrap()).collect();
    // The scan left them in PRE-OP: the bring-up resets them to INIT first (and again if an
    // attempt lost a frame: INIT_ATTEMPTS), then goes up.
    let last_init = states.iter().rposition(|s| *s == "0x01").unwrap_or(0);
    assert_eq!(states[last_init..], ["0x01", "0x02", "0x04", "0x08"], "INIT → PRE-OP → SAFE-OP → OP: {path:?}");
    state_has(&m, ep, "\"group\":\"disabled\"", 20.0);

    // The thesis circle on the EtherCAT drives, against the simulated drives in this run.
    let sim_ep = "tcp/127.0.0.1:7450";
    let mut sim = zenarm(&m, &["up", "--no-realtime", "--no-pendant", "--no-bridge", "--listen", sim_ep])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let sim_err = radius(&zenarm(&m, &["demo", "circle", "--json", "--connect", sim_ep]).output().unwrap());
    let _ = sim.kill();
    let _ = sim.wait();
    let ec_err = radius(&zenarm(&m, &["demo", "circle", "--json", "--connect", ep]).output().unwrap());
    eprintln!("circle radius error max: EtherCAT {ec_err:.4} mm, simulated drives {sim_err:.4} mm");
    assert!(ec_err <= sim_err + 0.05, "EtherCAT {ec_err} mm against simulated {sim_err} mm + 0.05");
    // The state tells the bus's health: six SubDevices, the cycles run, round trips.
    let v: serde_json::Value = serde_json::from_str(&state_has(&m, ep, "\"fieldbus\"", 5.0)).unwrap();
    let f = &v["fieldbus"];
    assert_eq!((f["kind"].as_str(), f["subdevices"].as_u64()), (Some("ethercat"), Some(6)), "{f}");
    assert!(f["cycles"].as_u64().unwrap() > 10_000 && f["round_trip_us"].as_f64().unwrap() > 0.0, "{f}");
    assert!(f["longest_loss"].as_u64().unwrap() < 10, "no stop, so fewer than ten lost in a row: {f}");
    // Phase-locked to SYNC0 against the drives' drifting clock: the frames stay half way
    // between two pulses. Unlocked, 200 ppm would sweep the phase over 0.2 µs × 1 000 a second.
    let mut phases: Vec<f64> = (0..9)
        .map(|_| {
            std::thread::sleep(Duration::from_millis(150));
            let v: serde_json::Value = serde_json::from_str(&state_has(&m, ep, "\"fieldbus\"", 5.0)).unwrap();
            v["fieldbus"]["sync0_phase_us"].as_f64().unwrap()
        })
        .collect();
    eprintln!("SYNC0 phase error (averaged over ~16 cycles), 9 samples over ~3 s: {phases:.1?} µs");
    phases.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    assert!(phases[4].abs() < 50.0, "the loop is not locked to SYNC0 (median |error| {}): {phases:?}", phases[4]);
    let status = run(&mut zenarm(&m, &["status", "--once", "--connect", ep]));
    assert!(status.contains("fieldbus: EtherCAT, 6 SubDevices"), "{status}");
    eprintln!("{}", status.lines().find(|l| l.starts_with("fieldbus")).unwrap_or_default());

    // E-stop on the move: every drive's power cut (its controlword leaving "enable
    // operation" in the frames) within 300 ms of the press.
    let moving = zenarm(&m, &["demo", "circle", "--json", "--connect", ep])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(5));
    let mark = drives.count();
    let (offset, window) = controller_clock(&m, ep);
    run(&mut zenarm(&m, &["estop", "--connect", ep]));
    // When the controller began the stop, on its clock, from its stop log.
    let st: serde_json::Value = serde_json::from_str(&state_has(&m, ep, "emergency-stop", 5.0)).unwrap();
    let began = st["stops"]
        .as_array()
        .unwrap()
        .iter()
        .rev()
        .find(|e| e["cause"]["cause"] == "emergency-stop")
        .map(|e| e["time_ns"].as_u64().unwrap())
        .unwrap();
    let pressed = (i128::from(began) + offset) as u128;
    for n in 1..=6 {
        let t = Instant::now();
        while !drives.since(mark).iter().any(|l| l.starts_with(&format!("power-cut {n} "))) {
            assert!(t.elapsed() < Duration::from_secs(2), "drive {n} kept its power after the e-stop");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let cut = drives
        .since(mark)
        .iter()
        .filter(|l| l.starts_with("power-cut "))
        .map(|l| l.rsplit(' ').next().unwrap().parse::<u128>().unwrap())
        .max()
        .unwrap();
    let ms = cut.saturating_sub(pressed) as f64 * 1e-6;
    eprintln!(
        "e-stop → power cut on all six drives: {ms:.1} ms after the controller took the e-stop (an upper bound: the clocks are matched within {:.1} ms)",
        window as f64 * 1e-6
    );
    assert!(ms <= 300.0, "power cut {ms} ms after the e-stop");
    let _ = moving.wait_with_output();
    run(&mut zenarm(&m, &["estop", "--release", "--connect", ep]));
    run(&mut zenarm(&m, &["reset", "--connect", ep]));

    // Each failure gives its named stop; reset and power-on work again after it.
    let cases: [(&str, &str, &str, &str); 4] = [
        ("fault 3 7500", "clear 3", "drive 3: drive fault (code 0x7500)", "\"fault\":\"drive\""),
        ("safeop 2 1a", "", "drive 2: left the fieldbus's operational state (code 0x001a)", "\"fault\":\"left-op\""),
        ("drop 6", "restore 6", "drive 6: no longer on the fieldbus", "\"fault\":\"missing\""),
        ("lose 30", "", "fieldbus: process-data frames lost", "\"fault\":\"frames-lost\""),
    ];
    for (inject, undo, words, fault) in cases {
        run(&mut zenarm(&m, &["power", "on", "--connect", ep]));
        state_has(&m, ep, "\"group\":\"standby\"", 10.0);
        drives.send(inject);
        let st = state_has(&m, ep, words, 5.0);
        assert!(st.contains(fault), "{st}");
        assert!(st.contains("\"category\":0"), "a drive fault is a stop of category 0: {st}");
        // While the cause persists it stays one stop (the drives keep reporting it).
        std::thread::sleep(Duration::from_millis(1500));
        let v: serde_json::Value = serde_json::from_str(&state_has(&m, ep, words, 5.0)).unwrap();
        let same = |e: &&serde_json::Value| e["cause"]["words"].as_str().is_some_and(|w| w.contains(words));
        let n = v["stops"].as_array().unwrap().iter().filter(same).count();
        assert_eq!(n, 1, "`{inject}`: one stop while it lasts, not one per cycle: {}", v["stops"]);
        assert_eq!(v["state"]["group"], "error-stop", "`{inject}`");
        if inject.starts_with("lose") {
            // The state counts the lost cycles and their longest run (the stop's ten).
            let v: serde_json::Value = serde_json::from_str(&st).unwrap();
            let f = &v["fieldbus"];
            assert!(f["lost"].as_u64().unwrap() >= 10 && f["longest_loss"].as_u64().unwrap() >= 10, "{f}");
        }
        if !undo.is_empty() {
            drives.send(undo);
        }
        // The reset clears the stop once the cause is gone (a restored SubDevice first comes
        // back from SAFE-OP with its watchdog error acknowledged).
        let t = Instant::now();
        loop {
            let o = zenarm(&m, &["reset", "--connect", ep]).output().unwrap();
            if o.status.success() {
                break;
            }
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "reset after `{inject}`: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            std::thread::sleep(Duration::from_millis(300));
        }
        run(&mut zenarm(&m, &["power", "on", "--connect", ep]));
        state_has(&m, ep, "\"group\":\"standby\"", 10.0);
        run(&mut zenarm(&m, &["power", "off", "--connect", ep]));
        state_has(&m, ep, "\"group\":\"disabled\"", 10.0);
    }
}
