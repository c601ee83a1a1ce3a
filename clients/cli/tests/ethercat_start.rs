//! A failed EtherCAT start tells: `zenarm up`, `zenarm controller` and `zenarm drives`
//! against an empty link, a bus with five drives for a six-axis arm, and a SubDevice that
//! refuses SAFE-OP each end within the bring-up timeout with the cause and a non-zero exit
//! (before, `up` printed its banner and ran on, the cause seen only after Ctrl-C, exit 0).
//! Needs root and `ip`; without them it says why it skipped.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::io::Read;
use std::process::Stdio;
use std::time::{Duration, Instant};

#[path = "common/ecat.rs"]
mod ecat;
#[path = "common/netns.rs"]
mod netns;
use netns::{Pair, zenarm_in as zenarm};

/// Runs `zenarm <args>` in `ns` until it ends (at most the bring-up timeout and 10 s):
/// its exit success, stderr, and how long it took.
fn ends(ns: &str, args: &[&str]) -> (bool, String, Duration) {
    let t = Instant::now();
    let mut c = zenarm(ns, args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("zenarm");
    let limit = zenarm_ethercat::BRINGUP_TIMEOUT + Duration::from_secs(10);
    let status = loop {
        if let Some(s) = c.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > limit {
            let _ = c.kill();
            let _ = c.wait();
            panic!("`zenarm {}` still runs after {limit:?}", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    // Within the bring-up's own bound (every attempt included), plus the process's start
    // and end.
    let bound = zenarm_ethercat::BRINGUP_TIMEOUT + Duration::from_secs(5);
    assert!(t.elapsed() <= bound, "`zenarm {}` ended after {:?} (bound {bound:?})", args.join(" "), t.elapsed());
    (status.success(), err, t.elapsed())
}

#[test]
fn a_failed_bring_up_ends_up_controller_and_drives_with_its_cause() {
    let mut setup = match Pair::create(["efm", "efs"], ["fm", "fs"], None) {
        Ok(p) => p,
        Err(why) => {
            return netns::skip(
                "ethercat_start",
                &format!("{why} (the EtherCAT link is a veth pair between two namespaces)"),
            );
        }
    };
    let [m, s] = setup.names.clone();
    let [vm, vs] = setup.links.clone();
    ecat::quiet_link(&setup);
    let spec = format!("ethercat:{vm}");
    let up = ["up", "--drives", &spec, "--no-pendant", "--no-bridge", "--no-realtime"];
    let controller = ["controller", "--drives", &spec, "--no-realtime"];
    let drives = ["drives", &spec];

    // Nothing on the link.
    for args in [&up[..], &controller[..], &drives[..]] {
        let (ok, err, took) = ends(&m, args);
        eprintln!("empty link, `zenarm {}`: {:.1} s: {}", args[0], took.as_secs_f64(), err.trim());
        assert!(!ok, "`zenarm {}` succeeded on an empty link", args[0]);
        assert!(err.contains("no SubDevice answered"), "{err}");
    }

    // Five drives for a six-axis arm; then a SubDevice that refuses SAFE-OP.
    for (emu_args, cause) in
        [("--drives 5", "found 5 SubDevices"), ("--refuse safeop", "drive 1 refused SAFE-OP: AL status code 0x001d")]
    {
        let (drives, mut emu) = ecat::start(&s, &vs, emu_args);
        drives.wait_for("ready ", 10.0);
        for args in [&up[..], &controller[..]] {
            let (ok, err, took) = ends(&m, args);
            eprintln!("emulator {emu_args}, `zenarm {}`: {:.1} s: {}", args[0], took.as_secs_f64(), err.trim());
            assert!(!ok, "`zenarm {}` succeeded with {emu_args}", args[0]);
            assert!(err.contains(cause), "{err}");
        }
        let _ = emu.kill();
        let _ = emu.wait();
    }
    setup.children.clear();
}
