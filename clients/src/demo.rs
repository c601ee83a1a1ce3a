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

/// A lease holder's commands.
pub(crate) struct Client<'a> {
    pub(crate) s: &'a zenoh::Session,
    pub(crate) robot: &'a str,
    pub(crate) lease: u64,
}

impl Client<'_> {
    /// One command; a refusal is an error with the controller's words.
    pub(crate) async fn cmd(&self, verb: &str, req: CommandRequest) -> Result<()> {
        let req = CommandRequest { lease: Some(self.lease), ..req };
        let reply = crate::ask::command(self.s, self.robot, verb, &req).await.map_err(|e| anyhow!("`{verb}`: {e}"))?;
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
    lease_as(s, robot, CLIENT, action, lease).await
}

/// A lease request as `client`.
pub(crate) async fn lease_as(
    s: &zenoh::Session,
    robot: &str,
    client: &str,
    action: LeaseAction,
    lease: Option<u64>,
) -> Result<LeaseReply> {
    let req = LeaseRequest { v: VERSION, action, client: client.into(), lease, ttl_ms: Some(1000.0) };
    crate::ask::query::<LeaseReply>(s, keys::cmd(robot, "lease"), encode(&req), Duration::from_secs(3)).await.map_err(
        |e| match e {
            crate::ask::Refusal::Refused(m) => anyhow!("cannot take control: {m}"),
            silent => anyhow!(silent),
        },
    )
}

/// The newest message of type `T` on a key, as it arrives.
pub(crate) struct Latest<T> {
    pub(crate) rx: tokio::sync::watch::Receiver<Option<T>>,
    task: tokio::task::JoinHandle<()>,
}

impl<T> Drop for Latest<T> {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl<T: zenarm_wire::Message + Send + Sync + 'static> Latest<T> {
    pub(crate) async fn on(s: &zenoh::Session, key: String) -> Result<Self> {
        let sub = s.declare_subscriber(key).await.map_err(|e| anyhow!("zenoh: {e}"))?;
        let (tx, rx) = tokio::sync::watch::channel::<Option<T>>(None);
        let task = tokio::spawn(async move {
            while let Ok(m) = sub.recv_async().await {
                if let Ok(m) = decode::<T>(&m.payload().to_bytes()) {
                    let _ = tx.send(Some(m));
                }
            }
        });
        Ok(Self { rx, task })
    }
}

/// The controller's state, as it arrives.
pub(crate) type Watch = Latest<StateMsg>;

impl Watch {
    pub(crate) async fn new(s: &zenoh::Session, robot: &str) -> Result<Self> {
        Self::on(s, keys::state(robot)).await
    }

    pub(crate) async fn first(&self) -> Result<StateMsg> {
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(m) = self.rx.borrow().clone() {
                return Ok(m);
            }
            if Instant::now() > end {
                bail!("no controller state within 5 s: is `zenarm up` running (or --connect pointing at it)?");
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Waits until `pred` holds; a latched stop on the way is an error.
    pub(crate) async fn wait(
        &self,
        what: &str,
        secs: f64,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> Result<serde_json::Value> {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(m) = self.rx.borrow().as_ref() {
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
}

pub(crate) type Heartbeat = (LeaseReply, tokio::sync::watch::Sender<bool>, tokio::task::JoinHandle<()>);

/// Acquires control and keeps it with a heartbeat at 4× the lease's rate.
async fn take_control(s: &zenoh::Session, robot: &str) -> Result<Heartbeat> {
    take_control_as(s, robot, CLIENT).await
}

/// Acquires control as `client` and keeps it with a heartbeat.
pub(crate) async fn take_control_as(s: &zenoh::Session, robot: &str, client: &str) -> Result<Heartbeat> {
    let l = lease_as(s, robot, client, LeaseAction::Acquire, None).await?;
    let (hb_stop, mut hb_rx) = tokio::sync::watch::channel(false);
    let (hs, hr, hl, hc) = (s.clone(), robot.to_string(), l.lease, client.to_string());
    let heartbeat = tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = hb_rx.changed() => break,
                _ = tokio::time::sleep(Duration::from_millis(250)) => {
                    let _ = lease_as(&hs, &hr, &hc, LeaseAction::Heartbeat, Some(hl)).await;
                }
            }
        }
    });
    Ok((l, hb_stop, heartbeat))
}

/// Power on and home if needed, then T1.
async fn prepare(c: &Client<'_>, w: &Watch, first: &StateMsg, say: &impl Fn(&str)) -> Result<()> {
    if first.state.get("latched").is_some_and(|l| !l.is_null()) {
        bail!("the robot has a latched stop ({}): reset it first", first.state["latched"]);
    }
    if first.state["group"] == "disabled" {
        say("power on");
        c.cmd("power", CommandRequest { on: Some(true), ..Default::default() }).await?;
        w.wait("standby after power-on", 5.0, |s| s["group"] == "standby").await?;
    }
    if first.state["homed"] != true {
        say("home");
        c.cmd("home", CommandRequest::default()).await?;
        w.wait("homing", 10.0, |s| s["homed"] == true && s["group"] == "standby").await?;
    }
    c.cmd("mode", CommandRequest { mode: Some("t1".into()), ..Default::default() }).await?;
    Ok(())
}

/// The state's TCP is within `tol` (m) of `goal`.
fn tcp_within(s: &serde_json::Value, goal: &nalgebra::Vector3<f64>, tol: f64) -> bool {
    let p: Vec<f64> = s["tcp_m"].as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()).unwrap_or_default();
    p.len() == 3 && (nalgebra::Vector3::new(p[0], p[1], p[2]) - goal).norm() < tol
}

/// Runs the circle test against the controller of `robot` reachable from `s`.
pub async fn circle(s: &zenoh::Session, robot: &str, progress: bool) -> Result<CircleResult> {
    let w = Watch::new(s, robot).await?;
    let st = w.rx.clone();
    let wait = |what: &'static str, secs: f64, pred: fn(&serde_json::Value) -> bool| w.wait(what, secs, pred);
    let first = w.first().await?;
    let (l, hb_stop, heartbeat) = take_control(s, robot).await?;
    let c = Client { s, robot, lease: l.lease };
    let result = async {
        let say = |m: &str| {
            if progress {
                println!("  demo: {m}");
            }
        };
        prepare(&c, &w, &first, &say).await?;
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
        // Until the flange is there at rest (the approach may be a few micrometres long,
        // ended before a state shows it moving: a second run starts where the first ended).
        let goal = at(0).translation.vector;
        w.wait("the approach", 30.0, |s| s["group"] == "standby" && tcp_within(s, &goal, 0.5e-3)).await?;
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
            // Measure from 1 s in (the first set-point reached) on, once per state message.
            if let Some(p) = sample_tcp(&st, &mut last_time, i)? {
                if t0.elapsed() > Duration::from_secs(1) {
                    tcp.push(p);
                }
            }
        }
        let duration_s = t0.elapsed().as_secs_f64();
        c.cmd("stop", CommandRequest::default()).await?;
        wait("the stop", 3.0, |s| s["group"] == "standby").await?;
        stats(&tcp, duration_s)
    }
    .await;
    let _ = hb_stop.send(true);
    let _ = heartbeat.await;
    let _ = lease(s, robot, LeaseAction::Release, Some(l.lease)).await;
    result
}

/// The TCP of a state message not seen before; a latched stop is an error (at point `i`).
fn sample_tcp(
    st: &tokio::sync::watch::Receiver<Option<StateMsg>>,
    last_time: &mut f64,
    i: usize,
) -> Result<Option<[f64; 3]>> {
    let Some(m) = st.borrow().clone() else { return Ok(None) };
    if let Some(l) = m.state.get("latched").filter(|l| !l.is_null()) {
        bail!("the robot stopped on the circle at point {i}: {l}");
    }
    let t = m.state["time_ns"].as_f64().unwrap_or(0.0);
    if t == *last_time {
        return Ok(None);
    }
    *last_time = t;
    let p: Vec<f64> =
        m.state["tcp_m"].as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()).unwrap_or_default();
    Ok((p.len() == 3).then(|| [p[0], p[1], p[2]]))
}

/// Radius and height errors of TCP samples against the thesis's circle.
fn stats(tcp: &[[f64; 3]], duration_s: f64) -> Result<CircleResult> {
    if tcp.is_empty() {
        bail!("no TCP samples were published during the circle");
    }
    let (mut worst, mut sum, mut worst_z) = (0.0f64, 0.0, 0.0f64);
    for p in tcp {
        let e = (((p[0] - CENTRE[0]).powi(2) + (p[1] - CENTRE[1]).powi(2)).sqrt() - RADIUS).abs();
        worst = worst.max(e);
        sum += e;
        worst_z = worst_z.max((p[2] - CENTRE[2]).abs());
    }
    Ok(CircleResult {
        samples: tcp.len(),
        radius_error_max_mm: worst * 1e3,
        radius_error_mean_mm: sum / tcp.len() as f64 * 1e3,
        height_error_max_mm: worst_z * 1e3,
        duration_s,
    })
}

/// `zenarm demo legacy-circle`: Appendix A.1 as the thesis ran it, over raw UDP through the
/// bridge at `udp` — handshake (11, read the actual angles, echo them), then 600 points of
/// the circle at 20 ms, each solved on the client side by the kinematics library from the
/// actual angles just read, holding the orientation of the start; then the client simply
/// ends, as the listing does, and the bridge's watchdog stops the robot. zenoh is used only
/// to prepare the robot (power, home, T1, move to the circle's start — what the operator
/// did at the pendant) and to measure the circle on the controller's published state.
pub async fn legacy_circle(
    s: &zenoh::Session,
    robot: &str,
    udp: std::net::SocketAddr,
    progress: bool,
) -> Result<CircleResult> {
    use zenarm_bridge::frame::{
        decode_actual, encode_setpoint, encode_start, joints_to_plc, plc_to_joints, round_to_wire,
    };
    use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, analytic::AnalyticSolver};
    let say = |m: &str| {
        if progress {
            println!("  demo: {m}");
        }
    };
    let solver = AnalyticSolver::new(zenarm_kinematics::model::presets::rx60())?;
    let w = Watch::new(s, robot).await?;
    let bridge = Latest::<BridgeStatusMsg>::on(s, keys::bridge_status(robot)).await?;
    let first = w.first().await?;
    // The listing's path: linspace(0, 2π, 600) about (374, 49, 320) mm, r = 50 mm.
    let point = |i: usize| {
        let a = i as f64 / (POINTS - 1) as f64 * std::f64::consts::TAU;
        Translation3::new(CENTRE[0] + RADIUS * a.cos(), CENTRE[1] + RADIUS * a.sin(), CENTRE[2])
    };
    {
        let (l, hb_stop, heartbeat) = take_control(s, robot).await?;
        let c = Client { s, robot, lease: l.lease };
        let prep = async {
            prepare(&c, &w, &first, &say).await?;
            let now = w.wait("the state", 1.0, |_| true).await?;
            let q: Vec<f64> =
                now["joints"].as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()).unwrap_or_default();
            let hold = solver.model().fk(&sim::START_JOINTS)?.rotation;
            let start = Pose::from_parts(point(0), hold);
            let r = solver.solve(&start, &q, &IkOptions { keep_configuration: true, ..Default::default() });
            let Some(target) = r.chosen_joints() else { bail!("the circle's start is not reachable: {:?}", r.status) };
            say("move to the circle's start (move_joint, as the operator would)");
            c.cmd(
                "move_joint",
                CommandRequest { target: Some(target.to_vec()), speed_fraction: Some(0.3), ..Default::default() },
            )
            .await?;
            // Until the joints are there at rest (after the zenoh circle the arm is already
            // at this start: the move is then too short for a state to show it moving).
            w.wait("the move to the circle's start", 30.0, |s| {
                s["group"] == "standby"
                    && s["joints"].as_array().is_some_and(|a| {
                        a.len() == 6
                            && a.iter().zip(target).all(|(v, t)| v.as_f64().is_some_and(|v| (v - t).abs() < 1e-3))
                    })
            })
            .await?;
            tokio::time::sleep(Duration::from_millis(300)).await;
            Ok(())
        }
        .await;
        let _ = hb_stop.send(true);
        let _ = heartbeat.await;
        let _ = lease(s, robot, LeaseAction::Release, Some(l.lease)).await;
        prep?;
    }
    // From here on, only what a legacy client does.
    let sock = tokio::net::UdpSocket::bind(if udp.is_ipv4() { "127.0.0.1:0" } else { "[::1]:0" }).await?;
    let mut buf = [0u8; 64];
    let mut read = async |what: &str| -> Result<[f64; 6]> {
        let (n, _) = tokio::time::timeout(Duration::from_secs(2), sock.recv_from(&mut buf)).await.map_err(|_| {
            anyhow!("no {what} from the bridge at {udp} within 2 s (is `zenarm up` running, the robot ready?)")
        })??;
        decode_actual(&buf[..n]).ok_or_else(|| anyhow!("a {n}-byte answer is not six float32"))
    };
    say(&format!("UDP handshake with the bridge at {udp}: 11, actual angles, echo"));
    sock.send_to(&encode_start(), udp).await?;
    let actual = match read("actual angles").await {
        Ok(a) => a,
        Err(e) => {
            // The protocol has no refusal: say what the controller showed (the bridge answers
            // only a ready robot whose control it could take).
            let seen = w.rx.borrow().as_ref().map(|m| {
                format!(
                    "group {}, latched {}, holder {}",
                    m.state["group"],
                    m.state["latched"],
                    m.holder.as_deref().unwrap_or("nobody")
                )
            });
            bail!("{e}; the controller showed: {}", seen.unwrap_or_else(|| "no state".into()));
        }
    };
    let echo = round_to_wire(&actual).ok_or_else(|| anyhow!("actual angles out of int32 range"))?;
    sock.send_to(&encode_setpoint(&echo), udp).await?;
    let hold = solver.model().fk(&plc_to_joints(&actual))?.rotation;
    say("600 set-points every 20 ms, IK on the client from the actual angles");
    let o = IkOptions { keep_configuration: true, ..Default::default() };
    let mut tcp = Vec::with_capacity(2000);
    let mut last_time = 0.0;
    let t0 = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    for i in 0..POINTS {
        let actual = match read("actual angles").await {
            Ok(a) => plc_to_joints(&a),
            Err(e) => {
                // Mid-stream the bridge answers every accepted set-point; say why it did not.
                let seen = bridge.rx.borrow().as_ref().map(|b| {
                    let counts: Vec<String> =
                        b.counters.iter().filter(|(_, n)| **n > 0).map(|(k, n)| format!("{k} {n}")).collect();
                    format!("phase {}, counters: {}", b.phase, counts.join(", "))
                });
                bail!(
                    "{e} after set-point {i} of {POINTS}; the bridge showed: {}",
                    seen.unwrap_or_else(|| "no status".into())
                );
            }
        };
        let r = solver.solve(&Pose::from_parts(point(i), hold), &actual, &o);
        let (IkStatus::Exact, Some(q)) = (&r.status, r.chosen_joints()) else {
            bail!("circle point {i} has no IK solution ({:?})", r.status);
        };
        let mut q6 = [0.0; 6];
        q6.copy_from_slice(q);
        let wire = round_to_wire(&joints_to_plc(&q6)).ok_or_else(|| anyhow!("set-point out of int32 range"))?;
        sock.send_to(&encode_setpoint(&wire), udp).await?;
        if let Some(p) = sample_tcp(&w.rx, &mut last_time, i)? {
            if t0.elapsed() > Duration::from_millis(200) {
                tcp.push(p);
            }
        }
        tick.tick().await;
    }
    let duration_s = t0.elapsed().as_secs_f64();
    say("the client ends (as the listing: fclose); the bridge's watchdog stops the robot");
    let end = w.wait("the stop after the client ended", 3.0, |s| s["group"] == "standby").await?;
    if !end["latched"].is_null() {
        bail!("the robot did not stop cleanly: {}", end["latched"]);
    }
    stats(&tcp, duration_s)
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
