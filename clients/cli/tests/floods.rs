//! Floods against `zenarm up` (a process on loopback), each with its expected outcome
//! (docs/reliability.md, "Isolation"):
//!
//! - 200 TCP connections held open to the zenoh port without a handshake (reopened as the
//!   listener closes them): a new session still reaches `stop` within 1 s (before: 11–12 s,
//!   zenoh's 100 pending places each held 10 s);
//! - an unsigned flood of commands from another session: the holder's 200 signed commands
//!   meanwhile get no `busy` (before: 1–2 of every ~200);
//! - one unsafe safety message (`{"estop_pressed": true}`, unreadable, so unsafe) from a
//!   second publisher, 100 times: 100 stops (before: 3–4 of 100 missed, overwritten by the
//!   simulated safety I/O's next clear report in the same cycle).
//!
//! Bounded in count and time; loopback only.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::Killed;
use zenarm_client::{Control, NetConfig, StateWatch};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

/// `zenarm up` on a free loopback port; its endpoint.
fn up() -> (Killed, String) {
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let ep = format!("tcp/127.0.0.1:{port}");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["up", "--no-realtime", "--no-pendant", "--no-bridge", "--listen", &ep])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn zenarm up");
    (Killed(child), ep)
}

async fn session(ep: &str) -> zenoh::Session {
    let net = NetConfig::connect_to(ep.to_string());
    for _ in 0..100 {
        if let Ok(s) = net.open().await {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("no session to {ep}");
}

/// Back to standby under `ctl` after a stop: reset once the ramp has ended, power on,
/// until standby with nothing latched (at most 10 s).
async fn back_to_standby(ctl: &Control, w: &StateWatch) {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(10) {
        let Some(m) = w.latest() else { continue };
        match (m.state.group, m.state.latched.is_some(), m.state.stopping.is_some()) {
            (GroupStateMsg::Standby, false, false) => return,
            (_, _, true) => {}
            (_, true, false) => {
                let _ = ctl.command(Command::Reset).await;
            }
            (GroupStateMsg::Disabled, false, false) => {
                let _ = ctl.command(Command::Power { on: true }).await;
            }
            _ => {}
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("not back to standby: {:?}", w.latest().map(|m| m.state));
}

/// Sixteen tasks of `hostile` asking unsigned `cmd/<verb>` again as soon as answered (8 in
/// flight each), until the flag is set or `limit` passes: the flag, the count asked, the tasks.
#[allow(clippy::type_complexity)]
fn unsigned_flood(
    hostile: &zenoh::Session,
    verb: &'static str,
    limit: Duration,
) -> (Arc<AtomicBool>, Arc<AtomicU64>, Vec<tokio::task::JoinHandle<()>>) {
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let mut flood = Vec::new();
    for _ in 0..16 {
        let (s, stop, sent) = (hostile.clone(), stop.clone(), sent.clone());
        flood.push(tokio::spawn(async move {
            let key = keys::cmd("rx60", verb);
            let t0 = Instant::now();
            while !stop.load(Ordering::Relaxed) && t0.elapsed() < limit {
                let asks: Vec<_> = (0..8)
                    .map(|_| s.get(&key).payload(br#"{"v":2}"#.to_vec()).timeout(Duration::from_secs(2)).into_future())
                    .collect();
                for a in asks {
                    if let Ok(replies) = a.await {
                        while replies.recv_async().await.is_ok() {}
                    }
                    sent.fetch_add(1, Ordering::Relaxed);
                }
            }
        }));
    }
    (stop, sent, flood)
}

/// The peak resident memory of process `pid` (MB, its VmHWM; 0 when unreadable).
fn peak_rss_mb(pid: u32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(0.0)
        / 1024.0
}

/// Power on and home under `ctl`; standby.
async fn ready(ctl: &Control, w: &StateWatch) {
    assert!(ctl.command(Command::Power { on: true }).await.unwrap().ok);
    w.until("power", Duration::from_secs(5), |m| m.state.group == GroupStateMsg::Standby).await.unwrap();
    assert!(ctl.command(Command::Home).await.unwrap().ok);
    w.until("homing", Duration::from_secs(10), |m| m.state.homed && m.state.group == GroupStateMsg::Standby)
        .await
        .unwrap();
}

#[test]
fn a_new_session_reaches_stop_within_1_s_through_200_half_open_connections() {
    let _turn = common::one_controller_at_a_time();
    let (_child, ep) = up();
    let addr: std::net::SocketAddr = ep.trim_start_matches("tcp/").parse().unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async move {
        let operator = session(&ep).await;
        let w = StateWatch::new(&operator, "rx60").await.unwrap();
        w.first(Duration::from_secs(20)).await.expect("state");
        let ctl = Control::acquire(&operator, "rx60", "operator", 1000.0).await.expect("control");
        ready(&ctl, &w).await;
        // A long joint move the stop must end.
        let far = vec![0.3, 0.6, 1.4, 0.0, 0.7, 0.0];
        assert!(ctl.command(Command::MoveJoint { target: far, speed_fraction: Some(0.02) }).await.unwrap().ok);
        w.until("moving", Duration::from_secs(5), |m| m.state.group == GroupStateMsg::Moving).await.unwrap();

        // 200 connections held open without a word, each reopened when the listener closes it.
        let stop = Arc::new(AtomicBool::new(false));
        let opened = Arc::new(AtomicU64::new(0));
        let mut holders = Vec::new();
        for _ in 0..4 {
            let (stop, opened) = (stop.clone(), opened.clone());
            holders.push(std::thread::spawn(move || {
                let mut conns: Vec<Option<TcpStream>> = (0..50).map(|_| None).collect();
                let t0 = Instant::now();
                while !stop.load(Ordering::Relaxed) && t0.elapsed() < Duration::from_secs(60) {
                    for c in conns.iter_mut() {
                        let closed = match c {
                            Some(s) => {
                                let mut b = [0u8; 64];
                                s.set_nonblocking(true).ok();
                                matches!(std::io::Read::read(s, &mut b), Ok(0))
                                    || matches!(std::io::Read::read(s, &mut b), Err(e) if e.kind() != std::io::ErrorKind::WouldBlock)
                            }
                            None => true,
                        };
                        if closed {
                            *c = TcpStream::connect_timeout(&addr, Duration::from_millis(200)).ok();
                            opened.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }));
        }
        // Let them fill every place zenoh keeps for handshakes (its default 100 would be full).
        tokio::time::sleep(Duration::from_secs(3)).await;

        let t = Instant::now();
        let newcomer = NetConfig::connect_to(ep.clone()).open().await.expect("a new session opens");
        let stop_key = keys::cmd("rx60", "stop");
        let r: Result<CommandReply, _> =
            zenarm_client::ask::query(&newcomer, &stop_key, br#"{"v":2}"#.to_vec(), None, Duration::from_secs(5)).await;
        let took = t.elapsed();
        stop.store(true, Ordering::Relaxed);
        for h in holders {
            let _ = h.join();
        }
        eprintln!(
            "a new session's stop answered {:.0} ms after it began opening, {} half-open connections opened meanwhile",
            took.as_secs_f64() * 1e3,
            opened.load(Ordering::Relaxed)
        );
        let r = r.expect("stop answered");
        assert!(r.ok, "{r:?}");
        assert!(took < Duration::from_secs(1), "stop took {took:?} through the half-open connections");
        w.until("stopped", Duration::from_secs(5), |m| m.state.group == GroupStateMsg::Standby).await.unwrap();
        assert!(opened.load(Ordering::Relaxed) >= 200, "the flood held its connections");
    });
}

#[test]
fn the_holders_commands_are_never_busy_under_an_unsigned_flood() {
    let _turn = common::one_controller_at_a_time();
    let (_child, ep) = up();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async move {
        let operator = session(&ep).await;
        let hostile = session(&ep).await;
        let w = StateWatch::new(&operator, "rx60").await.unwrap();
        w.first(Duration::from_secs(20)).await.expect("state");
        let ctl = Control::acquire(&operator, "rx60", "operator", 1000.0).await.expect("control");
        // The flood: unsigned `home`, 16 tasks each asking again as soon as it is answered —
        // more in hand at once than the commands' queue holds (64), so that the queue is full.
        let (stop, sent, flood) = unsigned_flood(&hostile, "home", Duration::from_secs(60));
        tokio::time::sleep(Duration::from_millis(500)).await;
        let mut busy = 0;
        let mut refused = Vec::new();
        for i in 0..200 {
            let mode = if i % 2 == 0 { ModeMsg::T1 } else { ModeMsg::Auto };
            match ctl.command(Command::Mode { mode }).await {
                Ok(r) if r.ok => {}
                Ok(r) if r.code.as_deref() == Some("busy") => busy += 1,
                Ok(r) => refused.push(format!("{r:?}")),
                Err(e) if e.code() == Some("busy") => busy += 1,
                Err(e) => refused.push(format!("{e}")),
            }
        }
        stop.store(true, Ordering::Relaxed);
        for f in flood {
            let _ = f.await;
        }
        let flooded = sent.load(Ordering::Relaxed);
        let inbox = w.latest().and_then(|m| m.inbox).unwrap_or_default();
        eprintln!(
            "200 signed commands of the holder under {flooded} unsigned ones: {busy} busy, {} refused otherwise; inbox {inbox:?}",
            refused.len()
        );
        assert!(flooded > 500, "the flood ran ({flooded})");
        assert_eq!(busy, 0, "the holder's commands waited behind the flood");
        assert!(refused.is_empty(), "{refused:?}");
    });
}

/// A flood of `stop` (issue 26: anyone may send stop, so nobody may make it cost): 16 tasks
/// of a second session asking `cmd/stop` again as soon as answered, 5 s. A stop is a flag
/// the control thread reads every cycle, never a queued command: the controller's memory
/// stays within its bound, the state keeps coming at its rate, the holder's heartbeat keeps
/// its lease, and after the flood its commands are answered at once.
#[test]
fn a_flood_of_stops_costs_nobody_their_lease_their_state_or_the_memory() {
    let _turn = common::one_controller_at_a_time();
    let (child, ep) = up();
    let pid = child.0.id();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async move {
        let operator = session(&ep).await;
        let hostile = session(&ep).await;
        let w = StateWatch::new(&operator, "rx60").await.unwrap();
        w.first(Duration::from_secs(20)).await.expect("state");
        let ctl = Control::acquire(&operator, "rx60", "operator", 1000.0).await.expect("control");
        ready(&ctl, &w).await;
        let stops_before = w.latest().map_or(0, |m| m.stops.len());
        let (stop, sent, flood) = unsigned_flood(&hostile, "stop", Duration::from_secs(30));
        // Meanwhile: the state's age sampled every 10 ms.
        let t0 = Instant::now();
        let mut oldest = Duration::ZERO;
        while t0.elapsed() < Duration::from_secs(5) {
            if let Some((_, age)) = w.latest_with_age() {
                oldest = oldest.max(age);
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        stop.store(true, Ordering::Relaxed);
        for f in flood {
            let _ = f.await;
        }
        let flooded = sent.load(Ordering::Relaxed);
        let asked = Instant::now();
        let r = ctl.command(Command::Mode { mode: ModeMsg::T1 }).await;
        let answered = asked.elapsed();
        let m = w.latest().unwrap();
        let rss = peak_rss_mb(pid);
        let lapsed: Vec<String> =
            m.stops.iter().skip(stops_before).filter(|s| s.cause.cause == "lease-expired").map(|s| s.cause.words.clone()).collect();
        eprintln!(
            "{flooded} stops in 5 s: the state at most {:.0} ms old, holder {:?}, its command answered in {:.1} ms, peak RSS {rss:.0} MB",
            oldest.as_secs_f64() * 1e3,
            m.holder,
            answered.as_secs_f64() * 1e3
        );
        assert!(flooded > 1000, "the flood ran ({flooded})");
        assert!(lapsed.is_empty() && !ctl.is_lost() && m.holder.as_deref() == Some("operator"), "the lease lapsed: {lapsed:?}");
        assert!(oldest < Duration::from_millis(250), "the state went {oldest:?} without a message");
        assert!(r.as_ref().is_ok_and(|r| r.ok), "the holder's command after the flood: {r:?}");
        assert!(answered < Duration::from_millis(500), "answered after {answered:?}");
        assert!(rss > 0.0 && rss <= 256.0, "peak RSS {rss:.0} MB (bound 256 MB)");
    });
}

#[test]
fn one_unsafe_safety_message_stops_the_robot_100_times_of_100() {
    let _turn = common::one_controller_at_a_time();
    let (_child, ep) = up();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async move {
        let operator = session(&ep).await;
        let rogue = session(&ep).await;
        let w = StateWatch::new(&operator, "rx60").await.unwrap();
        w.first(Duration::from_secs(20)).await.expect("state");
        let ctl = Control::acquire(&operator, "rx60", "operator", 1000.0).await.expect("control");
        let key = keys::io_safety("rx60");
        // Three kinds, in turn: unreadable (no `v`, fields missing), `null`, and a valid
        // message that reports the e-stop pressed — each one alone, between the simulated
        // I/O's clear reports, must stop the robot.
        let pressed = zenarm_wire::codec::encode(&SafetyIoMsg {
            estop_pressed: true,
            ..zenarm_nodes::safety_io::all_clear()
        })
        .unwrap();
        let kinds: [Vec<u8>; 3] = [br#"{"estop_pressed": true}"#.to_vec(), b"null".to_vec(), pressed];
        let mut stopped = [0usize; 3];
        for i in 0..100 {
            back_to_standby(&ctl, &w).await;
            let before = w.latest().map_or(0, |m| m.stops.len());
            rogue.put(&key, kinds[i % 3].clone()).await.unwrap();
            let t = Instant::now();
            let mut saw = false;
            while !saw && t.elapsed() < Duration::from_secs(2) {
                saw = w.latest().is_some_and(|m| m.stops.len() > before || m.state.latched.is_some());
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            stopped[i % 3] += usize::from(saw);
        }
        eprintln!(
            "one unsafe message from a second publisher: {} stops of 100 (unreadable {} of 34, null {} of 33, e-stop pressed {} of 33)",
            stopped.iter().sum::<usize>(),
            stopped[0],
            stopped[1],
            stopped[2]
        );
        assert_eq!(stopped, [34, 33, 33]);
    });
}

/// The IK flood of one process: 10 000-pose batches on both solvers' shared keys, four in
/// flight, for `ZENARM_IK_FLOOD_S` seconds; prints what it was answered.
#[test]
#[ignore = "helper: a flood of IK batches, started as processes of its own by the IK flood test"]
fn ik_flood_helper() {
    let Ok(ep) = std::env::var("ZENARM_IK_FLOOD_EP") else { return };
    let secs: u64 = std::env::var("ZENARM_IK_FLOOD_S").ok().and_then(|s| s.parse().ok()).unwrap_or(10);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async move {
        let s = session(&ep).await;
        let poses: Vec<serde_json::Value> = (0..10_000)
            .map(|i| {
                let d = f64::from(i % 100) * 1e-3;
                serde_json::json!({"position_m": [0.30 + d, 0.05, 0.35], "quaternion_wxyz": [0.0, 0.0, 1.0, 0.0]})
            })
            .collect();
        let body = serde_json::to_vec(&serde_json::json!({
            "v": 2, "poses": poses, "seed": [0.0, 0.5, 1.5, 0.0, 0.8, 0.0], "chain": true
        }))
        .unwrap();
        let (mut sent, mut answered, mut busy) = (0u64, 0u64, 0u64);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(secs) {
            let mut asks = Vec::new();
            for k in 0..4 {
                let solver = if (sent + k) % 2 == 0 { "analytic" } else { "jacobian" };
                let key = format!("zenarm/rx60/kin/{solver}/ik_batch");
                asks.push(s.get(key).payload(body.clone()).timeout(Duration::from_secs(5)).into_future());
            }
            for a in asks {
                sent += 1;
                let Ok(replies) = a.await else { continue };
                while let Ok(r) = replies.recv_async().await {
                    match r.result() {
                        Ok(_) => answered += 1,
                        Err(e) if String::from_utf8_lossy(&e.payload().to_bytes()).contains("busy") => busy += 1,
                        Err(_) => {}
                    }
                }
            }
        }
        println!("flood: {sent} sent, {answered} answered, {busy} busy in {secs} s");
    });
}

#[test]
fn the_holders_lines_complete_under_three_processes_of_ik_batch_floods() {
    let _turn = common::one_controller_at_a_time();
    let (child, ep) = up();
    let pid = child.0.id();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async move {
        let operator = session(&ep).await;
        let w = StateWatch::new(&operator, "rx60").await.unwrap();
        w.first(Duration::from_secs(20)).await.expect("state");
        let ctl = Control::acquire(&operator, "rx60", "operator", 1000.0).await.expect("control");
        ready(&ctl, &w).await;
        let q = w.latest().unwrap().state.joints;
        let fk: FkReply = zenarm_client::ask::ask(
            &operator,
            &keys::kin("rx60", "analytic", keys::KinService::Fk),
            &FkRequest { v: VERSION, joints: q.to_vec() },
            Duration::from_secs(3),
        )
        .await
        .unwrap();
        let at = |dx: f64| PoseMsg { position_m: [fk.tcp.position_m[0] + dx, fk.tcp.position_m[1], fk.tcp.position_m[2]], ..fk.tcp };
        // Three flood processes at nice 19, 25 s each.
        let exe = std::env::current_exe().unwrap();
        let floods: Vec<_> = (0..3)
            .map(|_| {
                std::process::Command::new("nice")
                    .args(["-n", "19"])
                    .arg(&exe)
                    .args(["ik_flood_helper", "--exact", "--ignored", "--nocapture", "--test-threads", "1"])
                    .env("ZENARM_IK_FLOOD_EP", &ep)
                    .env("ZENARM_IK_FLOOD_S", "25")
                    .stdout(std::process::Stdio::piped())
                    .spawn()
                    .expect("flood process")
            })
            .collect();
        tokio::time::sleep(Duration::from_secs(3)).await;
        let stops_before = w.latest().map_or(0, |m| m.stops.len());
        let mut done = 0;
        let t0 = Instant::now();
        for i in 0..8 {
            let pose = at(if i % 2 == 0 { 0.06 } else { -0.06 });
            let r = ctl.command(Command::MoveLinear { pose, speed_mm_s: 100.0 }).await;
            assert!(r.as_ref().is_ok_and(|r| r.ok), "line {i} refused: {r:?}");
            w.until("moving", Duration::from_secs(5), |m| m.state.group == GroupStateMsg::Moving).await.ok();
            let end = w
                .until("the line's end", Duration::from_secs(10), |m| m.state.group != GroupStateMsg::Moving)
                .await;
            let m = w.latest().unwrap();
            assert!(end.is_ok() && m.state.group == GroupStateMsg::Standby, "line {i} ended in {:?}: {:?}", m.state.group, m.stops.last());
            done += 1;
        }
        let took = t0.elapsed();
        let stops: Vec<String> =
            w.latest().unwrap().stops.iter().skip(stops_before).map(|s| s.cause.words.clone()).collect();
        let rss = peak_rss_mb(pid);
        let mut said = Vec::new();
        for f in floods {
            let o = f.wait_with_output().unwrap();
            said.push(String::from_utf8_lossy(&o.stdout).lines().filter_map(|l| l.split("flood: ").nth(1)).collect::<String>());
        }
        eprintln!(
            "{done} of 8 lines of 120 mm at 100 mm/s in {:.1} s under three IK floods ({said:?}); stops {stops:?}; zenarm up peak RSS {rss:.0} MB",
            took.as_secs_f64()
        );
        assert_eq!(done, 8);
        assert!(stops.is_empty(), "{stops:?}");
        assert!(rss <= 256.0, "peak RSS {rss:.0} MB over the 256 MB bound");
        assert!(said.iter().all(|s| s.contains("answered")), "the floods ran: {said:?}");
    });
}
