//! Latency of the legacy bridge on loopback, in one run: a set-point datagram sent by a
//! legacy client → the `JointSetpointMsg` the bridge publishes, as received by a subscriber
//! in the bridge's own zenoh session (where the controller node sits in `zenarm up`) and in
//! a second session over loopback TCP (a controller in another process). Beside it, the
//! peers the bridge is built from: a raw UDP datagram one way, and a raw zenoh put to a
//! subscriber of the same two kinds. 2 000 set-points at 2 ms per row (bounded: 20 s).
//!
//! Not criterion: the samples are paced at the legacy client's own rhythm (lock-step, 2 ms
//! apart) and the result is the latency's distribution (p50, p90, p99); criterion's
//! back-to-back iterations would measure a flood the protocol never sees.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

#[path = "../../nodes/tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use common::*;
use tokio::net::UdpSocket;
use zenarm_bridge::frame::*;
use zenarm_bridge::node::{BridgeConfig, bind};
use zenarm_bridge::session::SessionConfig;
use zenarm_kinematics::model::presets;
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::keys;

const N: usize = 2000;

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// A subscriber that timestamps each sample on arrival.
async fn stamped(
    s: &zenoh::Session,
    key: &str,
) -> (zenoh::pubsub::Subscriber<()>, tokio::sync::mpsc::UnboundedReceiver<Instant>) {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    let sub = s
        .declare_subscriber(key)
        .callback(move |_| {
            let _ = tx.send(Instant::now());
        })
        .await
        .unwrap();
    (sub, rx)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let ep = format!("tcp/127.0.0.1:{}", free_loopback_port().unwrap());
    let node =
        zenoh::open(NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap())
            .await
            .unwrap();
    let _c = spawn_controller(&node, None);
    let m = presets::rx60();
    let limits: [(f64, f64); 6] = std::array::from_fn(|k| (m.joints()[k].limits.min, m.joints()[k].limits.max));
    let cfg = BridgeConfig {
        robot: "rx60".into(),
        listen: "127.0.0.1:0".parse().unwrap(),
        reply_port: None,
        session: SessionConfig::for_limits(limits, 2.0),
    };
    let bound = bind(cfg).await.unwrap();
    let bridge = bound.local_addr().unwrap();
    let n2 = node.clone();
    tokio::spawn(async move { bound.run(n2, std::future::pending()).await.unwrap() });
    let remote = zenoh::open(NetConfig::connect_to(ep).to_zenoh().unwrap()).await.unwrap();
    let (st, _) = watch_state(&remote).await;
    wait(&st, 5.0, |_| true).await;
    let ctl = acquire(&remote, "prep").await.unwrap();
    let q0 = power_and_home(&ctl, &st).await;
    ctl.release().await.unwrap();
    let q0: [f64; 6] = std::array::from_fn(|k| joints(&q0)[k]);
    let key = keys::stream_joints("rx60");
    let mut rows: Vec<(&str, Vec<f64>)> = Vec::new();

    // 1. Raw UDP one way.
    let (a, b) = (UdpSocket::bind("127.0.0.1:0").await.unwrap(), UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let to = b.local_addr().unwrap();
    let mut buf = [0u8; 64];
    let mut v = Vec::with_capacity(N);
    for _ in 0..N {
        let t0 = Instant::now();
        a.send_to(&[0u8; 24], to).await.unwrap();
        b.recv_from(&mut buf).await.unwrap();
        v.push(t0.elapsed().as_secs_f64() * 1e6);
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    rows.push(("raw UDP datagram, one way", v));

    // 2./3. Raw zenoh put → subscriber, same session and over loopback TCP.
    for (name, sub_session) in [
        ("raw zenoh put → subscriber, same session", &node),
        ("raw zenoh put → subscriber, second session (TCP)", &remote),
    ] {
        let (_sub, mut rx) = stamped(sub_session, "bench/raw").await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut v = Vec::with_capacity(N);
        for _ in 0..N {
            let t0 = Instant::now();
            node.put("bench/raw", vec![0u8; 80]).await.unwrap();
            let t1 = tokio::time::timeout(Duration::from_secs(1), rx.recv()).await.unwrap().unwrap();
            v.push(t1.duration_since(t0).as_secs_f64() * 1e6);
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        rows.push((name, v));
    }

    // 4./5. Through the bridge: datagram → JointSetpointMsg at the subscriber.
    let (_s1, mut local_rx) = stamped(&node, &key).await;
    let (_s2, mut remote_rx) = stamped(&remote, &key).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let c = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    c.send_to(&encode_start(), bridge).await.unwrap();
    let (n, _) = c.recv_from(&mut buf).await.unwrap();
    let actual = decode_actual(&buf[..n]).unwrap();
    c.send_to(&encode_setpoint(&round_to_wire(&actual).unwrap()), bridge).await.unwrap();
    c.recv_from(&mut buf).await.unwrap();
    let (mut local, mut far) = (Vec::with_capacity(N), Vec::with_capacity(N));
    let wire = round_to_wire(&joints_to_plc(&q0)).unwrap();
    let bench_end = Instant::now() + Duration::from_secs(20);
    for _ in 0..N {
        if Instant::now() > bench_end {
            break;
        }
        let t0 = Instant::now();
        c.send_to(&encode_setpoint(&wire), bridge).await.unwrap();
        let t1 = tokio::time::timeout(Duration::from_secs(1), local_rx.recv()).await.unwrap().unwrap();
        let t2 = tokio::time::timeout(Duration::from_secs(1), remote_rx.recv()).await.unwrap().unwrap();
        local.push(t1.duration_since(t0).as_secs_f64() * 1e6);
        far.push(t2.duration_since(t0).as_secs_f64() * 1e6);
        let _ = tokio::time::timeout(Duration::from_secs(1), c.recv_from(&mut buf)).await; // the lock-step reply
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    rows.push(("bridge: datagram → set-point, same session", local));
    rows.push(("bridge: datagram → set-point, second session (TCP)", far));

    println!("\nlegacy UDP bridge latency on loopback ({N} samples per row, 2 ms apart)");
    println!("| path | p50 µs | p90 µs | p99 µs |");
    println!("|---|---:|---:|---:|");
    let mut p50 = Vec::new();
    for (name, mut v) in rows {
        let (a, b, c) = (pct(&mut v, 0.5), pct(&mut v, 0.9), pct(&mut v, 0.99));
        println!("| {name} | {a:.0} | {b:.0} | {c:.0} |");
        p50.push(a);
    }
    println!(
        "\nbridge added at p50 (same session): {:.0} µs over raw UDP + raw zenoh ({:.0} + {:.0} µs); ratio to raw UDP + zenoh {:.2}",
        p50[3] - p50[0] - p50[1],
        p50[0],
        p50[1],
        p50[3] / (p50[0] + p50[1])
    );
    println!(
        "bridge added at p50 (second session): {:.0} µs over raw UDP + raw zenoh ({:.0} + {:.0} µs); ratio {:.2}",
        p50[4] - p50[0] - p50[2],
        p50[0],
        p50[2],
        p50[4] / (p50[0] + p50[2])
    );
}
