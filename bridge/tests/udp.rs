//! The bridge over real sockets: raw datagrams on loopback against the controller node on
//! zenoh. A full session; hostile traffic (sizes 0–100, wrong codes, int32 extremes, a
//! second client, a bounded flood) with the robot holding still; a far set-point approached
//! within the joint speed limits; a client that vanishes mid-stream stops the robot cleanly
//! and leaves no half-open session.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

#[path = "../../nodes/tests/common/mod.rs"]
mod common;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::*;
use tokio::net::UdpSocket;
use zenarm_bridge::frame::*;
use zenarm_bridge::node::{BridgeConfig, bind};
use zenarm_bridge::session::SessionConfig;
use zenarm_kinematics::model::presets;
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

struct Rig {
    client: zenoh::Session,
    st: StateRx,
    history: std::sync::Arc<std::sync::Mutex<Vec<Vec<f64>>>>,
    bridge: SocketAddr,
    status: tokio::sync::watch::Receiver<Option<BridgeStatusMsg>>,
    _stops: Vec<tokio::sync::watch::Sender<bool>>,
}

/// Controller node and bridge on one zenoh session; the robot powered, homed, in T1, and
/// the preparing client's lease released again.
async fn rig() -> Rig {
    let ep = format!("tcp/127.0.0.1:{}", free_loopback_port().unwrap());
    let node =
        zenoh::open(NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap())
            .await
            .unwrap();
    let cstop = spawn_controller(&node, None);
    let (bridge, bstop) = start_bridge(&node).await;
    let client = zenoh::open(NetConfig::connect_to(ep).to_zenoh().unwrap()).await.unwrap();
    let (st, history) = watch_state(&client).await;
    let sub = client.declare_subscriber(keys::bridge_status_all("rx60")).await.unwrap();
    let (tx, status) = tokio::sync::watch::channel(None);
    tokio::spawn(async move {
        while let Ok(s) = sub.recv_async().await {
            if let Ok(m) = decode::<BridgeStatusMsg>(&s.payload().to_bytes()) {
                let _ = tx.send(Some(m));
            }
        }
    });
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&client, "prep").await.unwrap();
    power_and_home(&ctl, &st).await;
    assert!(command(&ctl, Command::Mode { mode: ModeMsg::T1 }).await.ok);
    ctl.release().await.unwrap();
    Rig { client, st, history, bridge, status, _stops: vec![cstop, bstop] }
}

/// A bridge for the RX60 on `z`, on a free loopback port; send `true` to stop it.
async fn start_bridge(z: &zenoh::Session) -> (SocketAddr, tokio::sync::watch::Sender<bool>) {
    let m = presets::rx60();
    let limits: [(f64, f64); 6] = std::array::from_fn(|k| (m.joints()[k].limits.min, m.joints()[k].limits.max));
    let cfg = BridgeConfig {
        robot: "rx60".into(),
        listen: "127.0.0.1:0".parse().unwrap(),
        reply_port: None,
        session: SessionConfig::for_limits(limits, 2.0),
    };
    let bound = bind(cfg).await.unwrap();
    let addr = bound.local_addr().unwrap();
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let z = z.clone();
    tokio::spawn(async move {
        bound
            .run(z, async move {
                let _ = rx.changed().await;
            })
            .await
            .unwrap();
    });
    (addr, stop)
}

async fn udp() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").await.unwrap()
}

async fn recv(s: &UdpSocket, ms: u64) -> Option<Vec<u8>> {
    let mut b = [0u8; 256];
    let (n, _) = tokio::time::timeout(Duration::from_millis(ms), s.recv_from(&mut b)).await.ok()?.ok()?;
    Some(b[..n].to_vec())
}

/// Handshake: 11, read the actual angles, echo them. Returns the actual joints (rad).
async fn handshake(s: &UdpSocket, to: SocketAddr) -> [f64; 6] {
    s.send_to(&encode_start(), to).await.unwrap();
    let actual = decode_actual(&recv(s, 2000).await.expect("actual angles after 11")).unwrap();
    s.send_to(&encode_setpoint(&round_to_wire(&actual).unwrap()), to).await.unwrap();
    assert!(recv(s, 2000).await.is_some(), "the echo is answered");
    plc_to_joints(&actual)
}

fn setpoint(q: &[f64; 6]) -> [u8; 24] {
    encode_setpoint(&round_to_wire(&joints_to_plc(q)).unwrap())
}

async fn counters(r: &Rig, secs: f64, pred: impl Fn(&BridgeStatusMsg) -> bool) -> BridgeStatusMsg {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        if let Some(m) = r.status.borrow().clone() {
            if pred(&m) {
                return m;
            }
        }
        assert!(Instant::now() < end, "bridge status not reached: {:?}", r.status.borrow());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_full_session_drives_the_robot_and_a_silent_client_stops_it_cleanly() {
    let r = rig().await;
    let c = udp().await;
    let q0 = handshake(&c, r.bridge).await;
    let s = wait(&r.st, 1.0, |_| true).await;
    for (a, b) in q0.iter().zip(joints(&s)) {
        assert!((a - b).abs() < 1e-4, "the handshake's actual angles are the robot's");
    }
    let end = Instant::now() + Duration::from_secs(2);
    while !r.st.borrow().as_ref().unwrap().holder.as_deref().is_some_and(|h| h.starts_with("legacy-udp")) {
        assert!(Instant::now() < end, "the bridge holds the control lease");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // 100 set-points at 20 ms: joint 1 by +0.1 rad.
    let mut q = q0;
    for i in 1..=100 {
        q[0] = q0[0] + 0.1 * i as f64 / 100.0;
        c.send_to(&setpoint(&q), r.bridge).await.unwrap();
        let reply = recv(&c, 1000).await.expect("lock-step reply");
        assert_eq!(reply.len(), 24);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The client ends: the bridge's watchdog stops the robot (no latch) and frees the lease.
    let s = wait(&r.st, 3.0, |s| s["group"] == "standby").await;
    assert!(s["latched"].is_null(), "{s}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s = wait(&r.st, 1.0, |_| true).await;
    assert!((joints(&s)[0] - (q0[0] + 0.1)).abs() < 2e-3, "joint 1 reached its target: {}", joints(&s)[0] - q0[0]);
    assert!(r.st.borrow().as_ref().unwrap().holder.is_none(), "lease released");
    let st = counters(&r, 3.0, |m| m.counters["watchdog_stops"] == 1 && m.phase == "idle").await;
    assert_eq!(st.counters["setpoints"], 100);
    assert_eq!(st.counters["sessions"], 1);
    // No half-open session: a new client starts at once.
    let c2 = udp().await;
    handshake(&c2, r.bridge).await;
    counters(&r, 3.0, |m| m.counters["sessions"] == 2).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn hostile_traffic_is_rejected_and_the_robot_holds_still() {
    let r = rig().await;
    let c = udp().await;
    let q0 = handshake(&c, r.bridge).await;
    let intruder = udp().await;
    r.history.lock().unwrap().clear();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let (mut wrong_size, mut unknown, mut range, mut refused) = (0u64, 0u64, 0u64, 0u64);
    let t0 = Instant::now();
    // Bounded: 40 rounds of 20 ms, each: the session's hold set-point, then garbage.
    for round in 0..40u64 {
        c.send_to(&setpoint(&q0), r.bridge).await.unwrap();
        let _ = recv(&c, 500).await;
        for n in 0..=100usize {
            if n == 4 || n == 24 || (n as u64 + round) % 4 != 0 {
                continue;
            }
            let b: Vec<u8> = (0..n).map(|_| next() as u8).collect();
            c.send_to(&b, r.bridge).await.unwrap();
            wrong_size += 1;
        }
        let code = [0i32, 1, 10, 12, -11, i32::MIN, i32::MAX][round as usize % 7];
        c.send_to(&code.to_le_bytes(), r.bridge).await.unwrap();
        unknown += 1;
        let mut v = round_to_wire(&joints_to_plc(&q0)).unwrap();
        v[round as usize % 6] = if round % 2 == 0 { i32::MAX } else { i32::MIN };
        c.send_to(&encode_setpoint(&v), r.bridge).await.unwrap();
        range += 1;
        intruder.send_to(&encode_start(), r.bridge).await.unwrap();
        intruder.send_to(&setpoint(&[0.5; 6]), r.bridge).await.unwrap();
        refused += 2;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Keep the session alive (hold set-points every 20 ms) until the status shows it all.
    let end = Instant::now() + Duration::from_secs(5);
    let st = loop {
        c.send_to(&setpoint(&q0), r.bridge).await.unwrap();
        let _ = recv(&c, 500).await;
        if let Some(m) = r.status.borrow().clone().filter(|m| m.counters["refused_clients"] >= refused) {
            break m;
        }
        assert!(Instant::now() < end, "bridge status: {:?}", r.status.borrow());
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert_eq!(st.counters["wrong_size"], wrong_size);
    assert_eq!(st.counters["unknown_code"], unknown);
    assert_eq!(st.counters["out_of_range"], range);
    assert_eq!(st.counters["refused_clients"], refused);
    assert_eq!(st.phase, "streaming", "the session survived the bad datagrams");
    // A flood from the intruder, bounded in count (5 000) and time (2 s). The kernel may
    // drop datagrams when the socket buffer fills — the session's too: then the bridge's
    // watchdog ends the session with a controlled stop, which is the specified outcome.
    let flood_end = Instant::now() + Duration::from_secs(2);
    let mut flood = 0u64;
    while flood < 5000 && Instant::now() < flood_end {
        intruder.send_to(&setpoint(&[0.5; 6]), r.bridge).await.unwrap();
        flood += 1;
        if flood % 100 == 0 {
            c.send_to(&setpoint(&q0), r.bridge).await.unwrap();
            tokio::task::yield_now().await;
        }
    }
    eprintln!("hostile: {:.1} s, flood {flood} datagrams", t0.elapsed().as_secs_f64());
    assert!(recv(&intruder, 200).await.is_none(), "the intruder gets no answer");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let after = counters(&r, 3.0, |_| true).await;
    let heard = after.counters["refused_clients"] - refused;
    eprintln!(
        "flood: {heard} of {flood} intruder datagrams reached the bridge and were refused; session {}",
        after.phase
    );
    assert!(heard > 0 && heard <= flood);
    let forwarded = after.counters["setpoints"] - st.counters["setpoints"];
    assert!(forwarded <= flood / 100 + 1, "only the session's own set-points were forwarded: {forwarded}");
    if after.phase == "idle" {
        assert_eq!(after.counters["watchdog_stops"], 1, "a lost session ends by the watchdog");
    }
    // The robot never moved away from the hold position.
    for q in r.history.lock().unwrap().iter() {
        for k in 0..6 {
            assert!((q[k] - q0[k]).abs() < 1e-3, "J{} moved {} rad", k + 1, q[k] - q0[k]);
        }
    }
    let s = wait(&r.st, 1.0, |_| true).await;
    assert!(s["latched"].is_null(), "{s}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_far_setpoint_is_approached_within_the_limits_and_a_vanished_client_stops_the_robot() {
    let r = rig().await;
    let c = udp().await;
    let q0 = handshake(&c, r.bridge).await;
    r.history.lock().unwrap().clear();
    // 30° away on joint 1 at once, then the same set-point every 20 ms for 1 s.
    let mut far = q0;
    far[0] += 30f64.to_radians();
    for _ in 0..50 {
        c.send_to(&setpoint(&far), r.bridge).await.unwrap();
        let _ = recv(&c, 500).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The client vanishes mid-motion (joint 1 cannot cover 30° in 1 s under T1).
    let m = presets::rx60();
    let s = wait(&r.st, 3.0, |s| s["group"] == "standby").await;
    assert!(s["latched"].is_null(), "a clean controlled stop: {s}");
    let h = r.history.lock().unwrap().clone();
    // State every 10 ms: no joint faster than its limit (10 % slack for sampling).
    for w in h.windows(2) {
        for k in 0..6 {
            let v = (w[1][k] - w[0][k]).abs() / 0.010;
            assert!(v <= m.joints()[k].limits.max_speed * 1.1 + 1e-3, "J{} at {v} rad/s", k + 1);
        }
    }
    let reached = joints(&s)[0] - q0[0];
    assert!(reached > 0.01 && reached < 30f64.to_radians(), "stopped on the way: {reached} rad");
    let st = counters(&r, 3.0, |m| m.counters["watchdog_stops"] == 1 && m.phase == "idle").await;
    assert!(st.client.is_none());
    let _ = &r.client;
}

/// A stand-in controller whose lease heartbeats are answered only after `heartbeat_delay`
/// (a loaded or distant controller); the state says "ready at `q`". Returns the number of
/// joint set-points it received.
async fn slow_controller(s: &zenoh::Session, q: [f64; 6], heartbeat_delay: Duration) -> Arc<AtomicUsize> {
    let state = ready_state(q);
    let pub_s = s.clone();
    tokio::spawn(async move {
        for _ in 0..2000 {
            let _ = pub_s.put(keys::state("rx60"), encode(&state).unwrap()).await;
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    });
    let leases = s.declare_queryable(keys::cmd("rx60", "lease")).await.unwrap();
    tokio::spawn(async move {
        while let Ok(q) = leases.recv_async().await {
            tokio::spawn(async move {
                let Some(req) = q.payload().and_then(|p| decode::<LeaseRequest>(&p.to_bytes()).ok()) else { return };
                if req.action == LeaseAction::Heartbeat {
                    tokio::time::sleep(heartbeat_delay).await;
                }
                let reply = LeaseReply {
                    v: VERSION,
                    lease: "0123456789abcdef".into(),
                    holder: req.client.unwrap_or_default(),
                    ttl_ms: 500.0,
                    secret: Some("00112233445566778899aabbccddeeff".into()),
                    ticket: None,
                };
                let _ = q.reply(q.key_expr().clone(), encode(&reply).unwrap()).await;
            });
        }
    });
    let stops = s.declare_queryable(keys::cmd("rx60", "stop")).await.unwrap();
    tokio::spawn(async move {
        while let Ok(q) = stops.recv_async().await {
            let _ = q.reply(q.key_expr().clone(), encode(&CommandReply::ok()).unwrap()).await;
        }
    });
    let received = Arc::new(AtomicUsize::new(0));
    let sub = s.declare_subscriber(keys::stream_joints("rx60")).await.unwrap();
    let n = received.clone();
    tokio::spawn(async move {
        while sub.recv_async().await.is_ok() {
            n.fetch_add(1, Ordering::Relaxed);
        }
    });
    received
}

#[tokio::test(flavor = "multi_thread")]
async fn a_slow_answer_of_the_controller_never_holds_up_the_legacy_stream() {
    // Heartbeats answered after 300 ms, every 125 ms: were they awaited in the datagram loop,
    // the lock-step client would wait longer than the bridge's 60 ms watchdog and its
    // session would end mid-stream.
    let ep = format!("tcp/127.0.0.1:{}", free_loopback_port().unwrap());
    let z = zenoh::open(NetConfig { listen: vec![ep], connect: vec![], config_file: None }.to_zenoh().unwrap())
        .await
        .unwrap();
    let q = zenarm_controller::sim::START_JOINTS;
    let received = slow_controller(&z, q, Duration::from_millis(300)).await;
    let (bridge, _bstop) = start_bridge(&z).await;
    tokio::time::sleep(Duration::from_millis(100)).await; // the first state
    let c = udp().await;
    let actual = handshake(&c, bridge).await;
    // 1.5 s of set-points at 10 ms: a dozen heartbeats fall into it.
    let mut worst = Duration::ZERO;
    let mut answered = 0;
    for _ in 0..150 {
        let t = Instant::now();
        c.send_to(&setpoint(&actual), bridge).await.unwrap();
        if recv(&c, 500).await.is_none() {
            break; // the session ended: nothing more is answered
        }
        answered += 1;
        worst = worst.max(t.elapsed());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(answered, 150, "every set-point answered (worst answer {worst:?})");
    assert!(worst < zenarm_bridge::session::WATCHDOG, "an answer took {worst:?}, longer than the bridge's watchdog");
    let end = Instant::now() + Duration::from_secs(2);
    while received.load(Ordering::Relaxed) < 150 {
        assert!(Instant::now() < end, "{} of 150 set-points reached the controller", received.load(Ordering::Relaxed));
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn two_bridges_of_one_robot_publish_their_status_on_keys_of_their_own() {
    let r = rig().await;
    let (second, _stop) = start_bridge(&r.client).await;
    // Each bridge's status arrives on the key of its port, with its own listen address.
    let sub = r.client.declare_subscriber(keys::bridge_status_all("rx60")).await.unwrap();
    let mut seen = std::collections::BTreeMap::new();
    let until = tokio::time::Instant::now() + Duration::from_secs(5);
    while seen.len() < 2 && tokio::time::Instant::now() < until {
        let Ok(Ok(s)) = tokio::time::timeout_at(until, sub.recv_async()).await else { break };
        let m = decode::<BridgeStatusMsg>(&s.payload().to_bytes()).unwrap();
        seen.insert(s.key_expr().as_str().to_string(), m.listen);
    }
    let want: std::collections::BTreeMap<String, String> =
        [r.bridge, second].iter().map(|a| (keys::bridge_status("rx60", a.port()), a.to_string())).collect();
    assert_eq!(seen, want);
    // And each has its own liveliness token.
    let replies = r.client.liveliness().get(keys::alive_all("rx60")).await.unwrap();
    let mut alive = Vec::new();
    while let Ok(Ok(reply)) = tokio::time::timeout(Duration::from_secs(2), replies.recv_async()).await {
        if let Ok(s) = reply.result() {
            alive.push(s.key_expr().as_str().to_string());
        }
    }
    for a in [r.bridge, second] {
        let token = keys::alive("rx60", &keys::bridge_node(a.port()));
        assert!(alive.contains(&token), "{token} in {alive:?}");
    }
}
