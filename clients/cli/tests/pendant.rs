//! The browser pendant served by `zenarm up`: its HTTP API (bad requests change nothing),
//! a replay shown in it, and the page itself in a real headless Chromium
//! (`pendant_browser.py`, Selenium; `.ci/run` installs Debian's chromium and
//! chromium-driver and the Python packages).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{Killed, python, stderr, stdout, zenarm};

/// `zenarm up` with the pendant on a free port: its zenoh endpoint and the pendant's address.
struct Up {
    _child: Killed,
    ep: String,
    http: SocketAddr,
}

impl Up {
    fn start() -> Self {
        let ep = format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().expect("port"));
        let programs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../programs");
        let args = ["up", "--no-realtime", "--no-bridge", "--listen", &ep, "--pendant-addr", "127.0.0.1:0"];
        Self::serve(&[&args[..], &["--pendant-programs", programs]].concat(), ep.clone())
    }

    /// `zenarm <args>`, a process that serves a pendant on a free port and reaches the robot
    /// at `ep`, once its page shows a state.
    fn serve(args: &[&str], ep: String) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn zenarm up");
        let out = child.stdout.take().expect("stdout");
        let mut lines = BufReader::new(out).lines();
        let mut http = None;
        let mut seen = String::new();
        for line in lines.by_ref() {
            let line = line.expect("a line");
            seen.push_str(&line);
            seen.push('\n');
            if let Some(rest) = line.trim_start().strip_prefix("pendant: http://") {
                http = rest.split('/').next().and_then(|a| a.parse().ok());
            }
            if line.contains("Ctrl-C stops") {
                break;
            }
        }
        // Keep reading, so that the child never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        let up = Up { _child: Killed(child), ep, http: http.unwrap_or_else(|| panic!("no pendant address in {seen}")) };
        let start = Instant::now();
        while up.get("/api/view").0 != 200 {
            assert!(start.elapsed() < Duration::from_secs(10), "the pendant shows no state");
            std::thread::sleep(Duration::from_millis(50));
        }
        up
    }

    fn z(&self, args: &[&str]) -> std::process::Output {
        let mut a = args.to_vec();
        a.extend(["--connect", &self.ep]);
        zenarm(&a)
    }

    /// One HTTP/1.1 request; status and body.
    fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: &str) -> (u16, String) {
        self.request_as(&self.http.to_string(), method, path, headers, body)
    }

    /// One HTTP/1.1 request naming `host`; status and body.
    fn request_as(&self, host: &str, method: &str, path: &str, headers: &[(&str, &str)], body: &str) -> (u16, String) {
        let mut s = TcpStream::connect_timeout(&self.http, Duration::from_secs(2)).expect("connect to the pendant");
        s.set_read_timeout(Some(Duration::from_secs(10))).expect("timeout");
        let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n");
        for (k, v) in headers {
            req.push_str(&format!("{k}: {v}\r\n"));
        }
        req.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
        s.write_all(req.as_bytes()).expect("send");
        let mut resp = String::new();
        s.read_to_string(&mut resp).expect("a response");
        let status = resp.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
        let body = resp.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
        (status, body)
    }

    fn get(&self, path: &str) -> (u16, String) {
        self.request("GET", path, &[], "")
    }

    fn post(&self, path: &str, body: &str) -> (u16, serde_json::Value) {
        let (st, b) = self.request("POST", path, &[("Content-Type", "application/json")], body);
        (st, serde_json::from_str(&b).unwrap_or_else(|_| panic!("not JSON from {path}: {b}")))
    }

    fn view(&self, robot: &str) -> serde_json::Value {
        let (st, b) = self.get(&format!("/api/view?robot={robot}"));
        assert_eq!(st, 200, "{b}");
        serde_json::from_str(&b).expect("a view")
    }
}

/// The page and its assets are served from the binary; the API refuses what is wrong with
/// a clear message and the robot does not move; a command it accepts acts.
#[test]
fn the_pendant_api_refuses_bad_requests_and_changes_nothing() {
    let up = Up::start();
    let (st, page) = up.get("/");
    assert_eq!(st, 200);
    assert!(page.contains("<title>zenarm pendant</title>") && page.contains("/pendant.js"));
    assert!(!page.contains("http://") && !page.contains("https://"), "no CDN: everything is served locally");
    let (st, js) = up.get("/pendant.js");
    assert_eq!(st, 200);
    assert!(js.contains("EventSource") && js.contains("/api/cmd/"));
    assert_eq!(up.get("/pendant.css").0, 200);
    assert_eq!(up.get("/nothing-here").0, 404);

    // The view: the arm from forward kinematics, the safety state in words.
    let v = up.view("rx60");
    assert_eq!(v["live"], true);
    assert_eq!(v["links_mm"].as_array().expect("links").len(), 8);
    assert_eq!(v["group"], "disabled");
    assert_eq!(v["safety"]["text"], "Safe: drives off. Press Power on.");

    // Power on, home: accepted, and the pendant holds control.
    let (st, r) = up.post("/api/cmd/power", r#"{"on": true}"#);
    assert_eq!((st, r["ok"].clone()), (200, true.into()), "{r}");
    let end = Instant::now() + Duration::from_secs(5);
    while up.view("rx60")["group"] != "standby" {
        assert!(Instant::now() < end, "no standby after power-on");
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = up.z(&["home"]);
    assert!(!o.status.success(), "the command line is refused while the pendant holds control");
    assert!(stderr(&o).contains("pendant"), "{}", stderr(&o));
    let (st, r) = up.post("/api/cmd/home", "{}");
    assert_eq!(st, 200, "{r}");
    let end = Instant::now() + Duration::from_secs(30);
    while !(up.view("rx60")["homed"] == true && up.view("rx60")["group"] == "standby") {
        assert!(Instant::now() < end, "not homed");
        std::thread::sleep(Duration::from_millis(50));
    }
    let before = up.view("rx60");
    assert_eq!(before["holder"], "pendant");

    // Each bad request: its status and words, and nothing moves.
    let cases: &[(&str, &str, u16, &str)] = &[
        ("/api/cmd/fly", "{}", 404, "no command `fly`"),
        ("/api/cmd/power", "{}", 400, "power needs"),
        ("/api/cmd/power", r#"{"on": "yes"}"#, 400, "malformed request"),
        ("/api/cmd/mode", r#"{"mode": "t2"}"#, 400, "mode needs"),
        ("/api/cmd/home", r#"{"speed": 2}"#, 400, "unknown field `speed`"),
        ("/api/cmd/home", r#"{"on": true}"#, 400, "takes no such field"),
        ("/api/jog", r#"{"linear_mm_s": [1e9, 0, 0]}"#, 400, "at most 250 mm/s"),
        ("/api/jog", r#"{"linear_mm_s": [NaN, 0, 0]}"#, 400, "malformed request"),
        ("/api/jog", r#"{"linear_mm_s": [1, 0]}"#, 400, "malformed request"),
        ("/api/jog", "[", 400, "malformed request"),
        ("/api/io", r#"{"enabling": "maybe"}"#, 400, "enabling is"),
        ("/api/estop", "{}", 400, "missing field `pressed`"),
        ("/api/cmd/home?robot=a/b", "{}", 400, "not a robot name"),
        ("/api/cmd/power?robot=ghost", r#"{"on": true}"#, 504, "no controller answered"),
        ("/api/release?robot=rx60&as=admin", "{}", 400, "unknown field `as`"),
        ("/api/release", r#"{"force": true}"#, 400, "unknown field `force`"),
        // Joint jogs, frames, the enabling device, programs.
        ("/api/jog", r#"{"joints_deg_s": [1e9, 0, 0, 0, 0, 0]}"#, 400, "at most 250 mm/s and 45 °/s"),
        ("/api/jog", r#"{"joints_deg_s": [1, 0, 0, 0, 0]}"#, 400, "malformed request"),
        ("/api/jog", r#"{"joints_deg_s": [5, 0, 0, 0, 0, 0], "linear_mm_s": [5, 0, 0]}"#, 400, "not both"),
        ("/api/jog", r#"{"linear_mm_s": [5, 0, 0], "frame": "world"}"#, 400, "`base` or `tool`"),
        // T1 without the page's enabling device held: refused, nothing moves.
        ("/api/jog", r#"{"joints_deg_s": [5, 0, 0, 0, 0, 0]}"#, 409, "hold the enabling device"),
        ("/api/jog", r#"{"linear_mm_s": [5, 0, 0], "frame": "tool"}"#, 409, "hold the enabling device"),
        ("/api/enable", r#"{"held": 1}"#, 400, "malformed request"),
        ("/api/enable", r#"{"held": true, "for_ms": 1e9}"#, 400, "unknown field `for_ms`"),
        ("/api/program", r#"{"name": "a.ngc"}"#, 400, "missing field `text`"),
        ("/api/program", r#"{"name": "", "text": "G90"}"#, 400, "1 to 64 bytes"),
        ("/api/cmd/pause", "{}", 409, "no path is running"),
    ];
    for (path, body, status, words) in cases {
        let (st, r) = up.post(path, body);
        assert_eq!(st, *status, "{path} {body}: {r}");
        assert_eq!(r["ok"], false);
        assert!(r["message"].as_str().expect("message").contains(words), "{path} {body}: {r}");
    }
    // Programs: only plain `.ngc` names of the directory are read.
    for (name, status) in [("..%2FCargo.toml", 400), ("..%2Fprograms%2Ffour-problems.ngc", 400), ("missing.ngc", 404)] {
        assert_eq!(up.get(&format!("/api/program?name={name}")).0, status, "{name}");
    }
    let (st, list) = up.get("/api/programs");
    assert_eq!(st, 200);
    assert!(list.contains("four-problems.ngc") && list.contains("thesis-examples.ngc"), "{list}");
    let (st, p) = up.get("/api/program?name=four-problems.ngc");
    assert!(st == 200 && p.contains("WS_MAIN_DEF"), "{p}");
    // A check through the page: every problem with its line, nothing moves.
    let text = serde_json::to_string(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../programs/four-problems.ngc"))
            .expect("program"),
    )
    .expect("json");
    let (st, r) =
        up.post("/api/program", &format!(r#"{{"name": "four-problems.ngc", "text": {text}, "check_only": true}}"#));
    assert_eq!(st, 409, "{r}");
    let lines: Vec<u64> =
        r["problems"].as_array().expect("problems").iter().filter_map(|p| p["line"].as_u64()).collect();
    assert_eq!(lines, [5, 6, 8, 11], "{r}");
    // DNS rebinding (issue): a page whose own name resolves to 127.0.0.1, so that its Host and
    // its Origin agree, reaches nothing — neither AUTO nor releasing the e-stop, nor a view.
    let evil = format!("evil.example:{}", up.http.port());
    let origin = format!("http://{evil}");
    for (path, body) in [("/api/cmd/mode", r#"{"mode": "auto"}"#), ("/api/estop", r#"{"pressed": false}"#)] {
        let h = [("Content-Type", "application/json"), ("Origin", origin.as_str())];
        let (st, b) = up.request_as(&evil, "POST", path, &h, body);
        assert_eq!(st, 403, "{path}: {b}");
    }
    assert_eq!(up.request_as(&evil, "GET", "/api/view", &[], "").0, 403);
    // The loopback names on the pendant's port are the pendant's own.
    let local = format!("localhost:{}", up.http.port());
    assert_eq!(up.request_as(&local, "GET", "/api/view", &[], "").0, 200);
    assert_eq!(up.view("rx60")["mode"], "t1", "the mode did not change");
    // A body beyond the pendant's 64 KiB is not read at all (here an e-stop press with padding).
    let big = format!(r#"{{"pressed": true, "pad": "{}"}}"#, "x".repeat(100_000));
    let (st, r) = up.post("/api/estop", &big);
    assert_eq!((st, r["ok"].clone()), (400, false.into()), "{r}");
    assert!(r["message"].as_str().expect("message").contains("at most 65536 bytes"), "{r}");
    std::thread::sleep(Duration::from_millis(300));
    let v = up.view("rx60");
    assert_eq!((v["inputs"]["estop_pressed"].clone(), v["group"].clone()), (false.into(), "standby".into()), "{v}");
    // Not JSON, or from another site's page: refused before anything is read.
    let (st, b) = up.request("POST", "/api/cmd/power", &[("Content-Type", "text/plain")], r#"{"on": false}"#);
    assert_eq!(st, 400, "{b}");
    assert!(b.contains("must be JSON"), "{b}");
    let (st, b) = up.request(
        "POST",
        "/api/estop",
        &[("Content-Type", "application/json"), ("Origin", "http://evil.example")],
        r#"{"pressed": true}"#,
    );
    assert_eq!(st, 403, "{b}");
    std::thread::sleep(Duration::from_millis(300));
    let after = up.view("rx60");
    for k in ["group", "mode", "homed", "inputs", "joints_deg"] {
        assert_eq!(before[k], after[k], "{k} changed after refused requests");
    }
    assert!(after["safety"]["level"] == "ok", "{}", after["safety"]);

    // The emergency stop from the API acts, and the words say so; release and reset.
    let (st, _) = up.post("/api/estop", r#"{"pressed": true}"#);
    assert_eq!(st, 200);
    let end = Instant::now() + Duration::from_secs(5);
    while up.view("rx60")["safety"]["level"] != "stopped" {
        assert!(Instant::now() < end, "no stop: {}", up.view("rx60")["safety"]);
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(up.view("rx60")["safety"]["text"].as_str().expect("text").contains("emergency stop pressed"));
    assert_eq!(up.post("/api/estop", r#"{"pressed": false}"#).0, 200);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(up.post("/api/cmd/reset", "{}").0, 200);
    // Released on request: the command line may take control again.
    let (st, r) = up.post("/api/release", "{}");
    assert_eq!(st, 200, "{r}");
    let o = up.z(&["mode", "t1"]);
    assert!(o.status.success(), "{}", stderr(&o));

    // The enabling device held by a page that then goes silent (closed, frozen, cut off)
    // is let go by the server within ENABLE_HOLD (600 ms), as a hand would.
    let enabling = || up.view("rx60")["inputs"]["enabling"].as_str().unwrap_or_default().to_string();
    let (st, r) = up.post("/api/enable", r#"{"held": true}"#);
    assert_eq!(st, 200, "{r}");
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(enabling(), "enabled");
    let held_at = Instant::now();
    let end = held_at + Duration::from_secs(3);
    while enabling() != "released" {
        assert!(Instant::now() < end, "the silent page's enabling device is never released");
        std::thread::sleep(Duration::from_millis(20));
    }
    let after = held_at.elapsed();
    assert!(
        after >= Duration::from_millis(300),
        "released after {after:?}: the hold lasts 600 ms after the last repeat"
    );
    // Repeated, it stays held.
    for _ in 0..8 {
        assert_eq!(up.post("/api/enable", r#"{"held": true}"#).0, 200);
        std::thread::sleep(Duration::from_millis(150));
    }
    assert_eq!(enabling(), "enabled", "repeated every 150 ms, the device stays held");
    assert_eq!(up.post("/api/enable", r#"{"held": false}"#).0, 200);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(enabling(), "released");
}

/// The enabling device belongs to the pendant's session (issue 27): a pendant that runs as
/// a process of its own holds the simulated device only as long as it renews the hold
/// (`hold_ms`); killed (SIGKILL: no release sent), the simulated I/O lets go of the device
/// itself within the hold's 600 ms. Before, the device stayed held for every client.
#[test]
fn a_pendant_that_goes_away_lets_go_of_its_enabling_device() {
    let ep = format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().expect("port"));
    let _up = Killed(
        Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["up", "--no-realtime", "--no-bridge", "--no-pendant", "--listen", &ep])
            .stdout(Stdio::null())
            .spawn()
            .expect("zenarm up"),
    );
    let enabling = || {
        let o = zenarm(&["status", "--json", "--connect", &ep]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
        v["state"]["inputs"]["enabling"].as_str().unwrap_or_default().to_string()
    };
    let t = Instant::now();
    while enabling() != "enabled" {
        assert!(t.elapsed() < Duration::from_secs(20), "no state with the simulated device held");
        std::thread::sleep(Duration::from_millis(100));
    }
    // Released on purpose from the command line: what the pendant's hold changes is seen.
    let o = zenarm(&["io", "--enabling", "released", "--connect", &ep]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(enabling(), "released");
    let pendant = Up::serve(&["pendant", "--pendant-addr", "127.0.0.1:0", "--connect", &ep], ep.clone());
    // Held as a page holds it (repeated), until the state shows it held; one more repeat,
    // then the kill at once — so the pendant server's own deadman (600 ms after the last
    // repeat) never runs, and only the simulated I/O's hold can let go of the device.
    let t = Instant::now();
    loop {
        let (st, r) = pendant.post("/api/enable", r#"{"held": true}"#);
        assert_eq!(st, 200, "{r}");
        if enabling() == "enabled" {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(10), "never held from the pendant");
    }
    assert_eq!(pendant.post("/api/enable", r#"{"held": true}"#).0, 200);
    let last = Instant::now();
    drop(pendant); // SIGKILL: the pendant sends nothing more
    while enabling() != "released" {
        assert!(last.elapsed() < Duration::from_secs(3), "the killed pendant's device stays held");
        std::thread::sleep(Duration::from_millis(20));
    }
    let after = last.elapsed();
    eprintln!("the killed pendant's enabling device let go {:.0} ms after its last repeat", after.as_secs_f64() * 1e3);
    // The hold runs 600 ms from its arrival at the simulated I/O, which the repeat's answer
    // followed by its round trip (well under 150 ms).
    assert!(after >= Duration::from_millis(450), "let go {after:?} after the last repeat: the hold is 600 ms");
}

/// `zenarm replay` into a running `zenarm up`: the pendant shows the recording as robot
/// `replay`, beside the live robot, which it leaves alone.
#[test]
fn a_replay_shows_in_the_pendant() {
    let up = Up::start();
    let dir = std::env::temp_dir().join(format!("zenarm-pendant-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let rec = dir.join("moves.mcap");
    let recorder = Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["record", rec.to_str().expect("path"), "--seconds", "6", "--connect", &up.ep])
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn record");
    for args in [&["power", "on"][..], &["home"], &["move-j", "20", "10", "100", "0", "40", "0", "--speed", "0.5"]] {
        let o = up.z(args);
        assert!(o.status.success(), "`zenarm {}`: {}", args.join(" "), stderr(&o));
    }
    let o = recorder.wait_with_output().expect("record ends after --seconds");
    assert!(o.status.success());
    let live = up.view("rx60");
    let replay = Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["replay", rec.to_str().expect("path"), "--connect", &up.ep])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn replay");
    let _replay = Killed(replay);
    let end = Instant::now() + Duration::from_secs(15);
    let mut seen = Vec::new();
    while Instant::now() < end && seen.len() < 20 {
        let (st, b) = up.get("/api/view?robot=replay");
        if st == 200 {
            let v: serde_json::Value = serde_json::from_str(&b).expect("view");
            if v["live"] == true && !seen.contains(&v["joints_deg"]) {
                assert_eq!(v["links_mm"].as_array().expect("links").len(), 8);
                seen.push(v["joints_deg"].clone());
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(seen.len() >= 5, "the replayed motion shows in the pendant: {} distinct poses", seen.len());
    let (_, robots) = up.get("/api/robots");
    assert!(robots.contains("\"replay\"") && robots.contains("\"rx60\""), "{robots}");
    // The live robot stayed where it was.
    let now = up.view("rx60")["joints_deg"].clone();
    for j in 0..6 {
        let (a, b) = (now[j].as_f64().expect("deg"), live["joints_deg"][j].as_f64().expect("deg"));
        assert!((a - b).abs() < 0.01, "joint {}: {b} → {a}°", j + 1);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The page in a real headless Chromium (`pendant_browser.py` says each check): the e-stop
/// and banner on screen at 390, 820 and 1280 px, power and home (asking on a homed arm),
/// joint and Cartesian jogs with the enabling device held (touch, Shift) and its release
/// stopping a jog, a program loaded, checked, run, paused and resumed, the e-stop stopping
/// a moving robot, screenshots not blank.
#[test]
fn the_pendant_works_in_a_real_browser() {
    for tool in ["/usr/bin/chromium", "/usr/bin/chromedriver"] {
        assert!(
            std::path::Path::new(tool).exists(),
            "{tool} is missing: install Debian's chromium and chromium-driver (as .ci/run does)"
        );
    }
    let up = Up::start();
    let shot = std::env::temp_dir().join(format!("zenarm-pendant-{}.png", std::process::id()));
    let url = format!("http://{}/", up.http);
    let o = python(
        "clients/cli/tests/pendant_browser.py",
        &[&url, env!("CARGO_BIN_EXE_zenarm"), &up.ep, shot.to_str().expect("path")],
    );
    println!("{}", stdout(&o));
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("pendant: all checks passed"));
    let png = std::fs::read(&shot).expect("the screenshot");
    assert!(png.starts_with(b"\x89PNG") && png.len() > 20_000, "{} bytes", png.len());
    let _ = std::fs::remove_file(&shot);
    // The screenshots at each width and the documentation's, saved beside it.
    let stem = shot.with_extension("");
    for suffix in ["390", "390-scrolled", "820", "820-scrolled", "1280", "1280-scrolled", "desktop", "phone"] {
        let p = std::path::PathBuf::from(format!("{}-{suffix}.png", stem.display()));
        assert!(p.exists(), "{} was saved", p.display());
        let _ = std::fs::remove_file(p);
    }
}

/// `zenarm pendant` serves the pendant of a controller running elsewhere; an address in
/// use is a clear error.
#[test]
fn a_pendant_of_its_own_serves_a_remote_controller() {
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let ep = format!("tcp/127.0.0.1:{port}");
    let up = Killed(
        Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["up", "--no-realtime", "--no-bridge", "--no-pendant", "--listen", &ep])
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn zenarm up"),
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["pendant", "--connect", &ep, "--pendant-addr", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn zenarm pendant");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("a line").expect("text");
    let _pendant = Killed(child);
    let addr: SocketAddr = first
        .strip_prefix("pendant: http://")
        .and_then(|r| r.split('/').next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("no address in {first}"));
    let fake = Up { _child: up, ep: ep.clone(), http: addr };
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        let (st, b) = fake.get("/api/view");
        if st == 200 && b.contains("\"live\":true") {
            break;
        }
        assert!(Instant::now() < end, "no live view through `zenarm pendant`: {st} {b}");
        std::thread::sleep(Duration::from_millis(100));
    }
    // Its address taken: the error says what to do.
    let o = zenarm(&["pendant", "--connect", &ep, "--pendant-addr", &addr.to_string()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--pendant-addr"), "{}", stderr(&o));
}
