//! 60 s of Cartesian set-points at 1 kHz through remote IK: six 10-second straight lines
//! streamed by the controller node through the kinematics node (batches ahead of the
//! loop), counting the control cycles that found no set-point ("starved").
//!
//! Not criterion: a soak at the control rate counting starved cycles, not a timing of
//! repeated iterations.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::time::{Duration, Instant};

use zenarm_controller::config::ControllerConfig;
use zenarm_kinematics::model::presets;
use zenarm_nodes::controller_node;
use zenarm_nodes::kinematics_node::{self, SolverKind};
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let seconds_per_line: f64 = std::env::var("ZENARM_LINE_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let port = free_loopback_port().unwrap();
    let ep = format!("tcp/127.0.0.1:{port}");
    let node =
        zenoh::open(NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap())
            .await
            .unwrap();
    let n2 = node.clone();
    tokio::spawn(async move {
        controller_node::run(n2, "rx60", ControllerConfig::default(), 20.0, true, std::future::pending()).await.unwrap()
    });
    let _io = zenarm_nodes::safety_io::spawn(&node, "rx60");
    let n3 = node.clone();
    let solver = SolverKind::Analytic.build(presets::rx60()).unwrap();
    tokio::spawn(async move { kinematics_node::run(n3, "rx60", solver, std::future::pending()).await.unwrap() });
    let client = zenoh::open(NetConfig::connect_to(ep).to_zenoh().unwrap()).await.unwrap();
    let sub = client.declare_subscriber(keys::state("rx60")).await.unwrap();
    let (tx, st) = tokio::sync::watch::channel(None::<StateMsg>);
    tokio::spawn(async move {
        while let Ok(s) = sub.recv_async().await {
            if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                let _ = tx.send(Some(m));
            }
        }
    });
    let wait = |pred: &dyn Fn(&ControllerStateMsg) -> bool, secs: f64| {
        let st = st.clone();
        let end = Instant::now() + Duration::from_secs_f64(secs);
        let mut last = None;
        while Instant::now() < end {
            if let Some(m) = st.borrow().clone() {
                if pred(&m.state) {
                    return Some(m);
                }
                last = Some(m);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("condition not reached: {:?}", last.map(|m| m.state));
    };
    tokio::time::sleep(Duration::from_millis(500)).await;
    let ctl = zenarm_client::Control::acquire(&client, "rx60", "bench", 5000.0).await.unwrap();
    assert!(ctl.command(Command::Power { on: true }).await.unwrap().ok);
    tokio::task::block_in_place(|| wait(&|s| s.group == GroupStateMsg::Standby, 3.0));
    assert!(ctl.command(Command::Home).await.unwrap().ok);
    let s0 = tokio::task::block_in_place(|| wait(&|s| s.homed && s.group == GroupStateMsg::Standby, 5.0)).unwrap();
    let q0 = s0.state.joints;
    let m = presets::rx60();
    let a = m.fk(&q0).unwrap();
    let b = zenarm_kinematics::Pose::from_parts(
        nalgebra::Translation3::from(a.translation.vector + nalgebra::Vector3::new(0.0, 0.1, 0.0)),
        a.rotation,
    );
    let speed = 100.0 / seconds_per_line; // 100 mm per line
    let t0 = Instant::now();
    for i in 0..6 {
        let target = if i % 2 == 0 { b } else { a };
        let r =
            ctl.command(Command::MoveLinear { pose: PoseMsg::from_pose(&target), speed_mm_s: speed }).await.unwrap();
        assert!(r.ok, "{r:?}");
        tokio::task::block_in_place(|| wait(&|s| s.group == GroupStateMsg::Moving, 2.0));
        // The library's heartbeat keeps the lease while the line runs.
        loop {
            tokio::time::sleep(Duration::from_millis(500)).await;
            let s = st.borrow().clone().unwrap();
            assert!(s.state.latched.is_none(), "stopped: {:?}", s.state.latched);
            if s.state.group == GroupStateMsg::Standby {
                break;
            }
        }
    }
    let elapsed = t0.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let s = st.borrow().clone().unwrap();
    let p = s.pipeline.unwrap();
    println!("\nCartesian set-points through remote IK (kinematics node on loopback zenoh), 1 kHz control loop");
    let safety_stops = s.stops.iter().filter(|e| e.cause.cause != "user-stop").count();
    println!("| motions | wall time s | set-points consumed | starved cycles | stops other than the end of a path |");
    println!("|---:|---:|---:|---:|---:|");
    println!("| {} | {elapsed:.1} | {} | {} | {safety_stops} |", p.motions, p.points, p.starved_cycles);
}
