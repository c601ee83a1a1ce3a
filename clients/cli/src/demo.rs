//! `zenarm demo circle` (and `zenarm up --demo`): the thesis's circle test (Appendix A.1:
//! radius 50 mm about (374, 49, 320) mm, 600 points every 20 ms, orientation held) as a
//! zenoh client of a running controller — with the IK computed remotely, the thesis's key
//! idea: the approach is a `move_linear` solved ahead by the controller's IK pipeline, the
//! circle is streamed as Cartesian set-points on `stream/pose`, solved in batches on the
//! selected kinematics node. The radius error is measured on the controller's published TCP.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use nalgebra::Translation3;
use zenarm_client::{Control, StateWatch};
use zenarm_controller::sim;
use zenarm_kinematics::Pose;
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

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
    /// The longest time between two of this client's set-points, or from its last one to
    /// its `stop` (ms; 20 when it kept its pace): a client starved by its own machine shows
    /// here, not in the controller.
    pub max_send_gap_ms: f64,
}

const CENTRE: [f64; 3] = [0.374, 0.049, 0.320];
const RADIUS: f64 = 0.050;
const POINTS: usize = 600;
const CLIENT: &str = "zenarm-demo";

/// The lease time to live of the demos and the command line (ms).
pub(crate) const TTL_MS: f64 = 1000.0;

/// Takes control of `robot` as `client`; a refusal says who holds it.
pub(crate) async fn take_control_as(s: &zenoh::Session, robot: &str, client: &str) -> Result<Control> {
    Control::acquire(s, robot, client, TTL_MS).await.map_err(|e| match e {
        zenarm_client::Refusal::Refused { message, .. } => anyhow!("cannot take control: {message}"),
        silent => anyhow!(silent),
    })
}

/// One command that must be accepted; a refusal is an error with the controller's words.
pub(crate) async fn must(c: &Control, command: Command) -> Result<()> {
    let verb = command.verb();
    let reply = c.command(command).await.map_err(|e| anyhow!("`{verb}`: {e}"))?;
    if reply.ok {
        return Ok(());
    }
    bail!("`{verb}` refused: {} ({})", reply.message.unwrap_or_default(), reply.code.unwrap_or_else(|| "error".into()))
}

/// Waits for `what`; a latched stop or the timeout is an error.
pub(crate) async fn until(w: &StateWatch, what: &str, secs: f64, pred: impl Fn(&StateMsg) -> bool) -> Result<StateMsg> {
    w.until(what, crate::deadline::bounded_secs(secs), pred).await.map_err(|e| anyhow!(e))
}

/// The first state message (5 s at most).
pub(crate) async fn first(w: &StateWatch) -> Result<StateMsg> {
    w.first(Duration::from_secs(5)).await.map_err(|e| anyhow!(e))
}

/// Power on and home if needed, then T1.
async fn prepare(c: &Control, w: &StateWatch, first: &StateMsg, say: &impl Fn(&str)) -> Result<()> {
    if let Some(l) = &first.state.latched {
        bail!("the robot has a latched stop ({}): reset it first", l.words);
    }
    if first.state.group == GroupStateMsg::Disabled {
        // Power on needs the safety inputs (heard within their timeout).
        until(w, "the safety inputs (is the safety I/O running?)", 5.0, |m| !m.safety.io_silent).await?;
        say("power on");
        must(c, Command::Power { on: true }).await?;
        until(w, "standby after power-on", 5.0, |m| m.state.group == GroupStateMsg::Standby).await?;
    }
    if !first.state.homed {
        say("home");
        must(c, Command::Home).await?;
        until(w, "homing", 10.0, |m| m.state.homed && m.state.group == GroupStateMsg::Standby).await?;
    }
    must(c, Command::Mode { mode: ModeMsg::T1 }).await?;
    Ok(())
}

/// The state's TCP is within `tol` (m) of `goal`.
fn tcp_within(m: &StateMsg, goal: &nalgebra::Vector3<f64>, tol: f64) -> bool {
    (nalgebra::Vector3::from(m.state.tcp_m) - goal).norm() < tol
}

/// The circle of the test for an arm: the thesis's about (374, 49, 320) mm on the RX60;
/// on another preset the same circle (radius 50 mm, horizontal, orientation held) through
/// the flange of its ready pose ([`presets::ready`]), so that it lies in that arm's
/// workspace.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Circle {
    centre: [f64; 3],
    hold: nalgebra::Rotation3<f64>,
}

impl Circle {
    /// The circle for preset `name` (an unknown name: the RX60's).
    pub(crate) fn for_preset(name: &str) -> Result<Self> {
        use zenarm_kinematics::model::presets;
        match (presets::by_name(name), presets::ready(name)) {
            (Some(m), Some(q)) if !matches!(name, "rx60") => {
                let t = m.fk(&q).context("fk")?;
                let p = t.translation.vector;
                Ok(Self { centre: [p.x - RADIUS, p.y, p.z], hold: t.rotation })
            }
            // The orientation held: the thesis's start posture's.
            _ => Ok(Self { centre: CENTRE, hold: presets::rx60().fk(&sim::START_JOINTS).context("fk")?.rotation }),
        }
    }
}

/// Runs the circle test against the controller of `robot` reachable from `s` (the arm
/// is the preset of that name, else the RX60).
pub async fn circle(s: &zenoh::Session, robot: &str, progress: bool) -> Result<CircleResult> {
    circle_for(s, robot, Circle::for_preset(robot)?, progress).await
}

/// [`circle`] on a given circle.
pub(crate) async fn circle_for(
    s: &zenoh::Session,
    robot: &str,
    circle: Circle,
    progress: bool,
) -> Result<CircleResult> {
    let Circle { centre: cen, hold } = circle;
    let w = StateWatch::new(s, robot).await?;
    let first = first(&w).await?;
    let c = take_control_as(s, robot, CLIENT).await?;
    let result = async {
        let say = |m: &str| {
            if progress {
                outln!("  demo: {m}");
            }
        };
        prepare(&c, &w, &first, &say).await?;
        let at = |i: usize| {
            let a = i as f64 / POINTS as f64 * std::f64::consts::TAU;
            Pose::from_parts(Translation3::new(cen[0] + RADIUS * a.cos(), cen[1] + RADIUS * a.sin(), cen[2]), hold)
        };
        say("approach the circle (move_linear through the remote IK pipeline)");
        must(&c, Command::MoveLinear { pose: PoseMsg::from_pose(&at(0)), speed_mm_s: 100.0 }).await?;
        // Until the flange is there at rest (the approach may be a few micrometres long,
        // ended before a state shows it moving: a second run starts where the first ended).
        let goal = at(0).translation.vector;
        until(&w, "the approach", 30.0, |m| m.state.group == GroupStateMsg::Standby && tcp_within(m, &goal, 0.5e-3))
            .await?;
        tokio::time::sleep(Duration::from_millis(300)).await;
        say("600 Cartesian set-points every 20 ms on stream/pose (IK on the kinematics node)");
        let mut tcp = Vec::with_capacity(2000);
        let t0 = Instant::now();
        let mut last_time = 0;
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
        // This client's own pace: the longest gap between two of its set-points.
        let (mut sent_at, mut max_gap): (Option<Instant>, Duration) = (None, Duration::ZERO);
        for i in 0..=POINTS {
            tick.tick().await;
            let pose = PoseMsg::from_pose(&at(i % POINTS));
            // The last pose ends the stream: held in standby, no stop to send in time.
            if i == POINTS { c.put_last_pose(pose).await } else { c.put_pose(pose).await }
                .map_err(|e| anyhow!("{e}"))?;
            let now = Instant::now();
            if let Some(t) = sent_at {
                max_gap = max_gap.max(now - t);
            }
            sent_at = Some(now);
            // Measure from 1 s in (the first set-point reached) on, once per state message.
            match sample_tcp(&w, &mut last_time, i) {
                Ok(Some(p)) if t0.elapsed() > Duration::from_secs(1) => tcp.push(p),
                Ok(_) => {}
                Err(e) => bail!(
                    "{e} (this client's longest gap between set-points so far: {:.0} ms)",
                    max_gap.as_secs_f64() * 1e3
                ),
            }
        }
        let duration_s = t0.elapsed().as_secs_f64();
        // The last pose said so: the controller holds it, back in standby by itself.
        let asked = Instant::now();
        if let Err(e) = until(&w, "the end of the stream", 3.0, |m| m.state.group == GroupStateMsg::Standby).await {
            bail!(
                "{e} (this client's longest gap between set-points: {:.0} ms; from its last pose to a standby \
                 arm: {:.0} ms)",
                max_gap.as_secs_f64() * 1e3,
                asked.elapsed().as_secs_f64() * 1e3
            );
        }
        let mut r = stats(&tcp, duration_s, cen)?;
        r.max_send_gap_ms = max_gap.as_secs_f64() * 1e3;
        Ok(r)
    }
    .await;
    let _ = c.release().await;
    result
}

/// The TCP of a state message not seen before; a latched stop is an error (at point `i`).
fn sample_tcp(w: &StateWatch, last_time: &mut u64, i: usize) -> Result<Option<[f64; 3]>> {
    let Some(m) = w.latest() else { return Ok(None) };
    if let Some(l) = &m.state.latched {
        bail!("the robot stopped on the circle at point {i}: {}", l.words);
    }
    if m.state.time_ns == *last_time {
        return Ok(None);
    }
    *last_time = m.state.time_ns;
    Ok(Some(m.state.tcp_m))
}

/// Radius and height errors of TCP samples against the circle about `centre`.
fn stats(tcp: &[[f64; 3]], duration_s: f64, centre: [f64; 3]) -> Result<CircleResult> {
    let c = centre;
    if tcp.is_empty() {
        bail!("no TCP samples were published during the circle");
    }
    let (mut worst, mut sum, mut worst_z) = (0.0f64, 0.0, 0.0f64);
    for p in tcp {
        let e = (((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() - RADIUS).abs();
        worst = worst.max(e);
        sum += e;
        worst_z = worst_z.max((p[2] - c[2]).abs());
    }
    Ok(CircleResult {
        samples: tcp.len(),
        radius_error_max_mm: worst * 1e3,
        radius_error_mean_mm: sum / tcp.len() as f64 * 1e3,
        height_error_max_mm: worst_z * 1e3,
        duration_s,
        max_send_gap_ms: 0.0,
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
            outln!("  demo: {m}");
        }
    };
    let solver = AnalyticSolver::new(zenarm_kinematics::model::presets::rx60())?;
    let w = StateWatch::new(s, robot).await?;
    let bridge = Latest::<BridgeStatusMsg>::on(s, keys::bridge_status(robot, udp.port())).await?;
    let first = first(&w).await?;
    // The listing's path: linspace(0, 2π, 600) about (374, 49, 320) mm, r = 50 mm.
    let point = |i: usize| {
        let a = i as f64 / (POINTS - 1) as f64 * std::f64::consts::TAU;
        Translation3::new(CENTRE[0] + RADIUS * a.cos(), CENTRE[1] + RADIUS * a.sin(), CENTRE[2])
    };
    {
        let c = take_control_as(s, robot, CLIENT).await?;
        let prep = async {
            prepare(&c, &w, &first, &say).await?;
            let now = until(&w, "the state", 1.0, |_| true).await?;
            let q = now.state.joints;
            let hold = solver.model().fk(&sim::START_JOINTS)?.rotation;
            let start = Pose::from_parts(point(0), hold);
            let r = solver.solve(&start, &q, &IkOptions { keep_configuration: true, ..Default::default() });
            let Some(target) = r.chosen_joints() else { bail!("the circle's start is not reachable: {:?}", r.status) };
            say("move to the circle's start (move_joint, as the operator would)");
            must(&c, Command::MoveJoint { target: target.to_vec(), speed_fraction: Some(0.3) }).await?;
            // Until the joints are there at rest (after the zenoh circle the arm is already
            // at this start: the move is then too short for a state to show it moving).
            until(&w, "the move to the circle's start", 30.0, |m| {
                m.state.group == GroupStateMsg::Standby
                    && m.state.joints.iter().zip(target).all(|(v, t)| (v - t).abs() < 1e-3)
            })
            .await?;
            tokio::time::sleep(Duration::from_millis(300)).await;
            Ok(())
        }
        .await;
        let _ = c.release().await;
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
            let seen = w.latest().map(|m| {
                format!(
                    "group {:?}, latched {}, holder {}",
                    m.state.group,
                    m.state.latched.map_or("none".into(), |l| l.words),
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
    let mut last_time = 0;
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
        if let Some(p) = sample_tcp(&w, &mut last_time, i)? {
            if t0.elapsed() > Duration::from_millis(200) {
                tcp.push(p);
            }
        }
        tick.tick().await;
    }
    let duration_s = t0.elapsed().as_secs_f64();
    say("the client ends (as the listing: fclose); the bridge's watchdog stops the robot");
    let end = until(&w, "the stop after the client ended", 3.0, |m| m.state.group == GroupStateMsg::Standby).await?;
    if let Some(l) = end.state.latched {
        bail!("the robot did not stop cleanly: {}", l.words);
    }
    stats(&tcp, duration_s, CENTRE)
}

/// Prints a result.
pub fn print(r: &CircleResult, json: bool) {
    if json {
        outln!("{}", serde_json::to_string(r).unwrap_or_default());
    } else {
        outln!(
            "circle done: {} TCP samples in {:.1} s, radius error max {:.3} mm, mean {:.3} mm, height error max {:.3} mm",
            r.samples,
            r.duration_s,
            r.radius_error_max_mm,
            r.radius_error_mean_mm,
            r.height_error_max_mm
        );
    }
}
