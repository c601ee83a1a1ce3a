//! What the EtherCAT end-to-end tests share: the emulated drives (`zenarm-ecat-emu`) as this
//! test binary run again inside the drives' namespace, their output lines and commands, the
//! controller's state read through `zenarm status --json`, and a cgroup to starve a process.

#![allow(dead_code)] // each test binary uses part of it

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::netns::zenarm_in as zenarm;

/// Entry point of the emulator when a test binary is run again inside the drives'
/// namespace (by `start`); does nothing when run on its own. The binaries that use this
/// module name it in `start`'s filter (`ecat::ethercat_emulator_helper`).
#[test]
#[ignore = "helper: the emulated drives, started by the EtherCAT tests inside their namespace"]
fn ethercat_emulator_helper() {
    let Ok(iface) = std::env::var("ZENARM_ECAT_EMU_INTERFACE") else { return };
    let mut args = vec!["--interface".to_string(), iface];
    if let Ok(more) = std::env::var("ZENARM_ECAT_EMU_ARGS") {
        args.extend(more.split_whitespace().map(String::from));
    }
    if let Err(e) = zenarm_ecat_emu::cli::run(args) {
        eprintln!("emulator: {e}");
        std::process::exit(1);
    }
    std::process::exit(0);
}

/// The emulator's output lines and its command input.
pub struct Emulator {
    pub lines: Arc<Mutex<Vec<String>>>,
    pub stdin: ChildStdin,
}

/// Starts the emulated drives on `iface` inside namespace `ns` with `args`
/// (`--clock-ppm 200`, `--no-brake-bits`, …); waits for their `ready`.
pub fn start(ns: &str, iface: &str, args: &str) -> (Emulator, Child) {
    let exe = std::env::current_exe().unwrap();
    let mut emu = Command::new("ip")
        .args(["netns", "exec", ns])
        .arg(&exe)
        .args(["ecat::ethercat_emulator_helper", "--exact", "--ignored", "--nocapture", "--test-threads", "1"])
        .env("ZENARM_ECAT_EMU_INTERFACE", iface)
        .env("ZENARM_ECAT_EMU_ARGS", args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("emulator");
    let lines = Arc::new(Mutex::new(Vec::new()));
    let (l, out) = (lines.clone(), emu.stdout.take().unwrap());
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            l.lock().unwrap().push(line);
        }
    });
    let drives = Emulator { lines, stdin: emu.stdin.take().unwrap() };
    drives.wait_for("ready ", 10.0);
    (drives, emu)
}

/// The namespaces' link for EtherCAT only: no IPv6 on it (only EtherCAT frames cross).
pub fn quiet_link(pair: &super::netns::Pair) {
    for (ns, dev) in pair.names.iter().zip(&pair.links) {
        let _ = Command::new("ip")
            .args(["netns", "exec", ns, "sysctl", "-qw", &format!("net.ipv6.conf.{dev}.disable_ipv6=1")])
            .status();
    }
}

pub fn unix_ns() -> u128 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos()
}

impl Emulator {
    pub fn send(&mut self, cmd: &str) {
        writeln!(self.stdin, "{cmd}").unwrap();
        self.stdin.flush().unwrap();
        self.wait_for(&format!("ok {cmd}"), 5.0);
    }

    pub fn wait_for(&self, what: &str, secs: f64) -> String {
        let t = Instant::now();
        loop {
            // `contains`: the first line shares its start with the test harness's own words.
            if let Some(l) = self.lines.lock().unwrap().iter().find(|l| l.contains(what)) {
                return l.clone();
            }
            assert!(t.elapsed().as_secs_f64() < secs, "no `{what}` from the emulator within {secs} s");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    pub fn count(&self) -> usize {
        self.lines.lock().unwrap().len()
    }

    pub fn since(&self, n: usize) -> Vec<String> {
        self.lines.lock().unwrap()[n..].to_vec()
    }
}

pub fn run(c: &mut Command) -> String {
    let o = c.output().expect("zenarm");
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn radius(o: &std::process::Output) -> f64 {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out.lines().find(|l| l.contains("radius_error_max_mm")).unwrap_or_else(|| panic!("{out}"));
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    v["radius_error_max_mm"].as_f64().unwrap()
}

/// Waits until the controller's state (JSON) contains `what`.
pub fn state_has(ns: &str, ep: &str, what: &str, secs: f64) -> String {
    let t = Instant::now();
    loop {
        let o = zenarm(ns, &["status", "--json", "--connect", ep]).output().expect("status");
        let s = String::from_utf8_lossy(&o.stdout).into_owned();
        if s.contains(what) {
            return s;
        }
        assert!(t.elapsed().as_secs_f64() < secs, "the state never showed `{what}`: {s}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The offset from the controller's clock to Unix time (ns), taken low: a state message
/// was published between the start and the end of a `status --json`, so the start minus
/// its time is at most the true offset (events converted with it come out early, and a
/// delay measured from them long). Of five tries, the one with the shortest window.
pub fn controller_clock(ns: &str, ep: &str) -> (i128, u128) {
    // The best of several queries: the offset is known within the query's time, which on a
    // loaded machine can be half a second; up to 20 tries for one within 50 ms.
    let mut best: Option<(i128, u128)> = None;
    for _ in 0..20 {
        if best.is_some_and(|(_, w)| w < 50_000_000) {
            break;
        }
        let t0 = unix_ns();
        let o = zenarm(ns, &["status", "--json", "--connect", ep]).output().unwrap();
        let t1 = unix_ns();
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let t = i128::from(v["state"]["time_ns"].as_u64().unwrap());
        let w = t1 - t0;
        if best.is_none_or(|(_, bw)| w < bw) {
            best = Some((t0 as i128 - t, w));
        }
    }
    best.unwrap()
}

/// A CPU quota for one process (its own cgroup, v2 `cpu.max` or v1
/// `cpu.cfs_quota_us`), removed when dropped (the process moved back first).
pub struct Quota {
    dir: std::path::PathBuf,
    parent: std::path::PathBuf,
    v2: bool,
    pid: u32,
}

impl Quota {
    /// Puts process `pid` into a new cgroup `name`; `Err` says why not.
    pub fn new(name: &str, pid: u32) -> Result<Self, String> {
        let v2 = std::path::Path::new("/sys/fs/cgroup/cgroup.controllers").exists();
        let parent = std::path::PathBuf::from(if v2 { "/sys/fs/cgroup" } else { "/sys/fs/cgroup/cpu" });
        let dir = parent.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| format!("cgroup {}: {e}", dir.display()))?;
        std::fs::write(dir.join("cgroup.procs"), pid.to_string()).map_err(|e| format!("cgroup.procs: {e}"))?;
        Ok(Self { dir, parent, v2, pid })
    }

    /// At most `percent` of one CPU (`None`: no limit).
    pub fn limit(&self, percent: Option<u32>) -> Result<(), String> {
        let period = 100_000;
        let r = if self.v2 {
            let v = percent.map_or("max 100000".to_string(), |p| format!("{} {period}", p * 1000));
            std::fs::write(self.dir.join("cpu.max"), v)
        } else {
            let v = percent.map_or("-1".to_string(), |p| (p * 1000).to_string());
            std::fs::write(self.dir.join("cpu.cfs_quota_us"), v)
        };
        r.map_err(|e| format!("cpu quota: {e}"))
    }

    /// How many periods the process was throttled in so far.
    pub fn throttled(&self) -> u64 {
        let s = std::fs::read_to_string(self.dir.join("cpu.stat")).unwrap_or_default();
        s.lines().find_map(|l| l.strip_prefix("nr_throttled ")).and_then(|v| v.trim().parse().ok()).unwrap_or(0)
    }
}

impl Drop for Quota {
    fn drop(&mut self) {
        let _ = self.limit(None);
        let _ = std::fs::write(self.parent.join("cgroup.procs"), self.pid.to_string());
        for _ in 0..50 {
            if std::fs::remove_dir(&self.dir).is_ok() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
