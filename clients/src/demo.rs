//! `zenarm demo circle` (and `zenarm up --demo`): the thesis's circle test (Appendix A.1:
//! radius 50 mm about (374, 49, 320) mm, 600 points every 20 ms, orientation held) as a
//! zenoh client of a running controller — with the IK computed remotely, the thesis's key
//! idea: the approach is a `move_linear` solved ahead by the controller's IK pipeline, the
//! circle is streamed as Cartesian set-points on `stream/pose`, solved in batches on the
//! selected kinematics node. The radius error is measured on the controller's published TCP.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use nalgebra::Translation3;
use zenarm_controller::sim;
use zenarm_kinematics::Pose;
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

/// What the circle achieved.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CircleResult {
    /// TCP samples measured on the circle.
    pub samples: usize,
    /// Largest |r − 50 mm| (mm).
    pub radius_error_max_mm: f64,
    /// Mean |r − 50 mm| (mm).
    pub radius_error_mean_mm: f64,
    /// Largest height error (mm).
    pub height_error_max_mm: f64,
    /// Duration of the circle (s).
    pub duration_s: f64,
}

const CENTRE: [f64; 3] = [0.374, 0.049, 0.320];
const RADIUS: f64 = 0.050;
const POINTS: usize = 600;
const CLIENT: &str = "zenarm-demo";

struct Client<'a> {
    s: &'a zenoh::Session,
    robot: &'a str,
    lease: u64,
}

impl Client<'_> {
    async fn cmd(&self, verb: &str, req: CommandRequest) -> Result<()> {
        let req = CommandRequest { lease: Some(self.lease), ..req };
        let replies = self
            .s
            .get(keys::cmd(self.robot, verb))
            .payload(encode(&req))
            .timeout(Duration::from_secs(3))
            .await
            .map_err(|e| anyhow!("zenoh: {e}"))?;
        let r = replies.recv_async().await.map_err(|_| anyhow!("`{verb}`: the controller did not answer"))?;
        let sample = r.result().map_err(|_| anyhow!("`{verb}`: an error reply"))?;
        let reply: CommandReply = decode(&sample.payload().to_bytes())?;
        if reply.ok {
            return Ok(());
        }
        bail!(
            "`{verb}` refused: {} ({})",
            reply.message.unwrap_or_default(),
            reply.code.unwrap_or_else(|| "error".into())
        )
    }
}

async fn lease(s: &zenoh::Session, robot: &str, action: LeaseAction, lease: Option<u64>) -> Result<LeaseReply> {
    let req = LeaseRequest { v: VERSION, action, client: CLIENT.into(), lease, ttl_ms: Some(1000.0) };
    let replies = s
        .get(keys::cmd(robot, "lease"))
        .payload(encode(&req))
        .timeout(Duration::from_secs(3))
        .await
        .map_err(|e| anyhow!("zenoh: {e}"))?;
    let r =
        replies.recv_async().await.map_err(|_| anyhow!("no controller answered on {}", keys::cmd(robot, "lease")))?;
    let bytes = r.result().map_err(|_| anyhow!("lease: an error reply"))?.payload().to_bytes().into_owned();
    match decode::<LeaseReply>(&bytes) {
        Ok(l) => Ok(l),
        Err(_) => {
            let e: CommandReply = decode(&bytes)?;
            bail!("cannot take control: {}", e.message.unwrap_or_default())
        }
    }
}

/// Runs the circle test against the controller of `robot` reachable from `s`.
pub async fn circle(s: &zenoh::Session, robot: &str, progress: bool) -> Result<CircleResult> {
    let sub = s.declare_subscriber(keys::state(robot)).await.map_err(|e| anyhow!("zenoh: {e}"))?;
    let (tx, st) = tokio::sync::watch::channel::<Option<StateMsg>>(None);
    let watcher = tokio::spawn(async move {
        while let Ok(m) = sub.recv_async().await {
            if let Ok(m) = decode::<StateMsg>(&m.payload().to_bytes()) {
                let _ = tx.send(Some(m));
            }
        }
    });
    let wait = |what: &'static str, secs: f64, pred: fn(&serde_json::Value) -> bool| {
        let st = st.clone();
        async move {
            let end = Instant::now() + Duration::from_secs_f64(secs);
            loop {
                if let Some(m) = st.borrow().as_ref() {
                    if let Some(l) = m.state.get("latched").filter(|l| !l.is_null()) {
                        bail!("the robot stopped while waiting for {what}: {l}");
                    }
                    if pred(&m.state) {
                        return Ok(m.state.clone());
                    }
                }
                if Instant::now() > end {
                    bail!("timed out waiting for {what}");
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
    };
    let first = {
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(m) = st.borrow().clone() {
                break m;
            }
            if Instant::now() > end {
                bail!("no state from zenarm/{robot}/state within 10 s: is `zenarm up` running?");
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    if first.state.get("latched").is_some_and(|l| !l.is_null()) {
        bail!("the robot has a latched stop ({}): run `reset` first", first.state["latched"]);
    }
    let l = lease(s, robot, LeaseAction::Acquire, None).await?;
    let c = Client { s, robot, lease: l.lease };
    // Heartbeat at 4× the lease's rate.
    let (hb_stop, mut hb_rx) = tokio::sync::watch::channel(false);
    let (hs, hr, hl) = (s.clone(), robot.to_string(), l.lease);
    let heartbeat = tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = hb_rx.changed() => break,
                _ = tokio::time::sleep(Duration::from_millis(250)) => {
                    let _ = lease(&hs, &hr, LeaseAction::Heartbeat, Some(hl)).await;
                }
            }
        }
    });
    let result = async {
        let say = |m: &str| {
            if progress {
                println!("  demo: {m}");
            }
        };
        if first.state["group"] == "disabled" {
            say("power on");
            c.cmd("power", CommandRequest { on: Some(true), ..Default::default() }).await?;
            wait("standby after power-on", 5.0, |s| s["group"] == "standby").await?;
        }
        if first.state["homed"] != true {
            say("home");
            c.cmd("home", CommandRequest::default()).await?;
            wait("homing", 10.0, |s| s["homed"] == true && s["group"] == "standby").await?;
        }
        c.cmd("mode", CommandRequest { mode: Some("t1".into()), ..Default::default() }).await?;
        // The orientation held: the thesis's start posture's.
        let model = zenarm_kinematics::model::presets::rx60();
        let hold = model.fk(&sim::START_JOINTS).context("fk")?.rotation;
        let at = |i: usize| {
            let a = i as f64 / POINTS as f64 * std::f64::consts::TAU;
            Pose::from_parts(
                Translation3::new(CENTRE[0] + RADIUS * a.cos(), CENTRE[1] + RADIUS * a.sin(), CENTRE[2]),
                hold,
            )
        };
        say("approach the circle (move_linear through the remote IK pipeline)");
        c.cmd(
            "move_linear",
            CommandRequest { pose: Some(PoseMsg::from_pose(&at(0))), speed_mm_s: Some(100.0), ..Default::default() },
        )
        .await?;
        wait("the approach to start", 2.0, |s| s["group"] == "moving").await?;
        wait("the approach to end", 30.0, |s| s["group"] == "standby").await?;
        tokio::time::sleep(Duration::from_millis(300)).await;
        say("600 Cartesian set-points every 20 ms on stream/pose (IK on the kinematics node)");
        let mut tcp = Vec::with_capacity(2000);
        let t0 = Instant::now();
        let mut last_time = 0.0;
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
        let key = format!("{}/{robot}/stream/pose", keys::ROOT);
        for i in 0..=POINTS {
            tick.tick().await;
            let m = PoseSetpointMsg {
                v: VERSION,
                lease: l.lease,
                seq: i as u64 + 1,
                pose: PoseMsg::from_pose(&at(i % POINTS)),
            };
            s.put(&key, encode(&m)).await.map_err(|e| anyhow!("zenoh: {e}"))?;
            if let Some(m) = st.borrow().as_ref() {
                if let Some(l) = m.state.get("latched").filter(|l| !l.is_null()) {
                    bail!("the robot stopped on the circle at point {i}: {l}");
                }
                let t = m.state["time_ns"].as_f64().unwrap_or(0.0);
                // Measure from 1 s in (the first set-point reached) on, once per state message.
                if t0.elapsed() > Duration::from_secs(1) && t != last_time {
                    last_time = t;
                    if let Some(p) = m.state["tcp_m"].as_array() {
                        let p: Vec<f64> = p.iter().filter_map(|v| v.as_f64()).collect();
                        if p.len() == 3 {
                            tcp.push([p[0], p[1], p[2]]);
                        }
                    }
                }
            }
        }
        let duration_s = t0.elapsed().as_secs_f64();
        c.cmd("stop", CommandRequest::default()).await?;
        wait("the stop", 3.0, |s| s["group"] == "standby").await?;
        let (mut worst, mut sum, mut worst_z) = (0.0f64, 0.0, 0.0f64);
        for p in &tcp {
            let e = (((p[0] - CENTRE[0]).powi(2) + (p[1] - CENTRE[1]).powi(2)).sqrt() - RADIUS).abs();
            worst = worst.max(e);
            sum += e;
            worst_z = worst_z.max((p[2] - CENTRE[2]).abs());
        }
        if tcp.is_empty() {
            bail!("no TCP samples were published during the circle");
        }
        Ok(CircleResult {
            samples: tcp.len(),
            radius_error_max_mm: worst * 1e3,
            radius_error_mean_mm: sum / tcp.len() as f64 * 1e3,
            height_error_max_mm: worst_z * 1e3,
            duration_s,
        })
    }
    .await;
    let _ = hb_stop.send(true);
    let _ = heartbeat.await;
    let _ = lease(s, robot, LeaseAction::Release, Some(l.lease)).await;
    watcher.abort();
    result
}

/// Prints a result.
pub fn print(r: &CircleResult, json: bool) {
    if json {
        println!("{}", serde_json::to_string(r).unwrap_or_default());
    } else {
        println!(
            "circle done: {} TCP samples in {:.1} s, radius error max {:.3} mm, mean {:.3} mm, height error max {:.3} mm",
            r.samples, r.duration_s, r.radius_error_max_mm, r.radius_error_mean_mm, r.height_error_max_mm
        );
    }
}
