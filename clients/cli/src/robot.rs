//! The robot commands of the `zenarm` command line: `status`, `power`, `home`, `mode`,
//! `reset`, `estop`, `move-j`, `move-l`, `stop` — each a zenoh client of a running
//! controller (`zenarm up`). A command that moves the robot takes the control lease as
//! `zenarm-cli <pid>`, keeps it while the motion runs (Ctrl-C stops the robot), and gives it back.

use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use zenarm_client::{Control, StateWatch};
use zenarm_kinematics::rotation::{RollPitchYaw, rpy_to_rotation};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use crate::demo::{first, must, take_control_as, until};

/// This invocation's name as a control holder: `zenarm-cli <pid>` (two terminals are two
/// clients — the second is refused while the first holds control).
fn client_name() -> String {
    format!("zenarm-cli {}", std::process::id())
}

/// A command, as the command line gives it.
pub enum Robot {
    /// Print the state.
    Status {
        /// Once, then exit (instead of live).
        once: bool,
        /// JSON (once).
        json: bool,
    },
    /// Power on or off.
    Power(bool),
    /// Home.
    Home,
    /// Operating mode.
    Mode(ModeMsg),
    /// Reset a latched stop.
    Reset,
    /// Press (or release) the simulated emergency stop.
    Estop {
        /// Release it instead.
        release: bool,
    },
    /// Set simulated safety inputs (what is `None` stays).
    Io(SimIoRequest),
    /// Joint move (degrees) at a fraction of the joint speeds.
    MoveJ {
        /// Target joints (deg).
        joints: Vec<f64>,
        /// Speed fraction (0, 1].
        speed: f64,
    },
    /// Straight-line move of the flange to x y z (mm) roll pitch yaw (deg).
    MoveL {
        /// Target.
        pose: Vec<f64>,
        /// TCP speed (mm/s).
        speed_mm_s: f64,
    },
    /// Controlled stop (anyone may stop the robot).
    Stop,
}

fn describe(m: &StateMsg) -> String {
    let s = &m.state;
    let q: Vec<String> = s.joints.iter().map(|v| format!("{:7.2}", v.to_degrees())).collect();
    let latched = match &s.latched {
        Some(l) => format!("  STOPPED: {} (run `zenarm reset` once it is clear)", l.cause),
        None => String::new(),
    };
    // Before homing the encoders are not referenced: the joints are the homing reference
    // the drives assume, and the controller computes no TCP.
    let speed_mm_s = s.tcp_speed_m_s * 1e3;
    let tcp = if s.homed {
        let [x, y, z] = s.tcp_m;
        format!("TCP ({:6.1} {:6.1} {:6.1}) mm  {speed_mm_s:5.1} mm/s", x * 1e3, y * 1e3, z * 1e3)
    } else {
        "TCP unknown until homed".to_string()
    };
    format!(
        "{:<10} {:<5} homed {:<5} joints° [{}]  {tcp}{latched}",
        group_name(s.group),
        mode_name(s.mode),
        s.homed,
        q.join(" ")
    )
}

/// The fieldbus's health in a line: cycles, lost ones, dropped frames, round trips.
fn fieldbus_line(f: &zenarm_wire::msg::FieldbusStats) -> String {
    format!(
        "fieldbus: EtherCAT, {} SubDevices, {} cycles, {} lost (longest run {}), {} frames dropped, round trip {:.0} µs (longest {:.0} µs), SYNC0 phase {:+.1} µs, link CPU {:.1} µs/cycle, longest cycle on the bus {:.0} µs",
        f.subdevices,
        f.cycles,
        f.lost,
        f.longest_loss,
        f.frames_dropped,
        f.round_trip_us,
        f.max_round_trip_us,
        f.sync0_phase_us,
        f.link_cpu_us / f.cycles.max(1) as f64,
        f.max_cycle_us
    )
}

/// The latest state of every robot, by name (`zenarm/<robot>/state`).
pub(crate) type Seen = std::sync::Arc<std::sync::Mutex<std::collections::BTreeMap<String, StateMsg>>>;

/// Keeps the latest state of every robot on the network reached by `s` in [`Seen`], while
/// the subscriber lives.
pub(crate) async fn watch_states(s: &zenoh::Session) -> Result<(Seen, zenoh::pubsub::Subscriber<()>)> {
    let seen = Seen::default();
    let w = seen.clone();
    let sub = s
        .declare_subscriber(keys::state("*"))
        .callback(move |m| {
            let robot = m.key_expr().as_str().split('/').nth(1).unwrap_or_default().to_string();
            if let (Ok(x), Ok(mut w)) = (zenarm_wire::codec::decode::<StateMsg>(&m.payload().to_bytes()), w.lock()) {
                w.insert(robot, x);
            }
        })
        .await
        .map_err(|e| anyhow!("zenoh: {e}"))?;
    Ok((seen, sub))
}

/// How long `status --all` listens for the robots' state (it is published at 50 Hz).
const ALL_LISTEN: Duration = Duration::from_millis(600);

/// `zenarm status --all`: one line per robot whose controller publishes its state on the
/// network reached by `s` (every `zenarm/*/state` heard within [`ALL_LISTEN`]), with its
/// holder and its kinematics replicas; as a JSON object by robot with `json`.
pub async fn status_all(s: &zenoh::Session, json: bool) -> Result<()> {
    let (seen, _sub) = watch_states(s).await?;
    tokio::time::sleep(ALL_LISTEN).await;
    let seen = seen.lock().map_err(|_| anyhow!("state lock"))?.clone();
    if json {
        outln!("{}", serde_json::to_string(&seen)?);
        return Ok(());
    }
    if seen.is_empty() {
        bail!("no controller's state heard within {} ms (is a controller running there?)", ALL_LISTEN.as_millis());
    }
    for (robot, m) in &seen {
        let holder = m.holder.clone().unwrap_or_else(|| "nobody".into());
        let replicas = m.pipeline.map_or(0, |p| p.replicas);
        outln!("zenarm/{robot}: controlled by {holder}, {replicas} kinematics replica(s)\n  {}", describe(m));
        for r in &m.replicas {
            let suspect = if r.suspect { " (suspect: let a batch go unanswered)" } else { "" };
            outln!("  kin-{}/{}: {} batches answered{suspect}", r.solver, r.instance, r.answered);
        }
    }
    Ok(())
}

/// The group state's name, as on the wire.
pub(crate) fn group_name(g: GroupStateMsg) -> &'static str {
    match g {
        GroupStateMsg::Disabled => "disabled",
        GroupStateMsg::Standby => "standby",
        GroupStateMsg::Homing => "homing",
        GroupStateMsg::Moving => "moving",
        GroupStateMsg::Paused => "paused",
        GroupStateMsg::Stopping => "stopping",
        GroupStateMsg::ErrorStop => "error-stop",
    }
}

/// The mode's name, as on the wire.
pub(crate) fn mode_name(m: ModeMsg) -> &'static str {
    match m {
        ModeMsg::T1 => "t1",
        ModeMsg::Auto => "auto",
    }
}

/// Changes the simulated safety I/O's inputs (`io/sim`); its answer is the new inputs. A
/// real safety I/O has no such key: its inputs are switches.
pub(crate) async fn sim_io(s: &zenoh::Session, robot: &str, r: &SimIoRequest) -> Result<SafetyIoMsg> {
    zenarm_client::ask::ask(s, &keys::io_sim(robot), r, Duration::from_secs(2)).await.map_err(|e| match e {
        zenarm_client::Refusal::Silent(_) => anyhow!(
            "no simulated safety I/O answered on {} (`zenarm up` runs one): with a real safety I/O, use its switches",
            keys::io_sim(robot)
        ),
        refused => anyhow!(refused),
    })
}

/// Runs `cmd` against the controller of `robot` reachable from `s`.
pub async fn run(s: &zenoh::Session, robot: &str, cmd: Robot) -> Result<()> {
    let w = StateWatch::new(s, robot).await?;
    let first = first(&w).await?;
    match cmd {
        Robot::Status { once, json } => {
            if json {
                outln!("{}", serde_json::to_string(&first)?);
                return Ok(());
            }
            let holder = first.holder.clone().unwrap_or_else(|| "nobody".into());
            outln!("zenarm/{robot}: controlled by {holder}");
            if let Some(f) = &first.fieldbus {
                outln!("{}", fieldbus_line(f));
            }
            if once {
                outln!("{}", describe(&first));
                return Ok(());
            }
            // Live, updating in place, until Ctrl-C.
            let mut tick = tokio::time::interval(Duration::from_millis(100));
            loop {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => break,
                    _ = tick.tick() => {
                        if let Some(m) = w.latest() {
                            use std::io::Write;
                            out!("\r{}   ", describe(&m));
                            let _ = std::io::stdout().flush();
                        }
                    }
                }
            }
            outln!();
            Ok(())
        }
        Robot::Stop => {
            let req = CommandRequest::new(None, None, Command::Stop);
            let payload = req.encode()?;
            let reply: CommandReply = zenarm_client::ask::query(
                s,
                &keys::cmd(robot, "stop"),
                payload,
                None,
                zenarm_client::ask::COMMAND_TIMEOUT,
            )
            .await
            .or_else(|e| match e {
                zenarm_client::Refusal::Refused { code, message } => {
                    Ok(CommandReply { v: VERSION, ok: false, code: Some(code), message: Some(message) })
                }
                silent => Err(anyhow!("`stop`: {silent}")),
            })?;
            if !reply.ok {
                // Nothing moving is not an error for the person who wanted it still.
                let group = w.latest().map(|m| m.state.group);
                if let Some(g @ (GroupStateMsg::Disabled | GroupStateMsg::Standby | GroupStateMsg::ErrorStop)) = group {
                    outln!("nothing is moving ({})", group_name(g));
                    return Ok(());
                }
                bail!("`stop` refused: {}", reply.message.unwrap_or_default());
            }
            until(&w, "the stop", 5.0, |m| {
                !matches!(m.state.group, GroupStateMsg::Moving | GroupStateMsg::Paused | GroupStateMsg::Stopping)
            })
            .await
            .ok();
            outln!("stopped");
            Ok(())
        }
        Robot::Io(r) => {
            let m = sim_io(s, robot, &r).await?;
            outln!(
                "simulated inputs: enabling {:?}, door {}, light curtain {}",
                m.enabling,
                if m.door_closed { "closed" } else { "open" },
                if m.light_curtain_clear { "clear" } else { "interrupted" }
            );
            Ok(())
        }
        Robot::Estop { release } => {
            sim_io(s, robot, &SimIoRequest { estop_pressed: Some(!release), ..Default::default() }).await?;
            if release {
                until(&w, "the emergency stop to be released", 3.0, |m| !m.state.inputs.estop_pressed).await.ok();
                outln!("emergency stop released; run `zenarm reset` to clear the stop");
            } else {
                w.wait_for(Duration::from_secs(3), |m| m.state.inputs.estop_pressed)
                    .await
                    .ok_or_else(|| anyhow!("the controller did not report the emergency stop within 3 s"))?;
                outln!("emergency stop pressed; release it with `zenarm estop --release`, then `zenarm reset`");
            }
            Ok(())
        }
        other => {
            let name = client_name();
            let c = take_control_as(s, robot, &name)
                .await
                .map_err(|e| anyhow!("{e} (`zenarm status` shows who; `zenarm stop` works for anyone)"))?;
            let result = command(&c, &w, other).await;
            let _ = c.release().await;
            result
        }
    }
}

async fn command(c: &Control, w: &StateWatch, cmd: Robot) -> Result<()> {
    use GroupStateMsg as G;
    match cmd {
        Robot::Power(on) => {
            if on {
                // Power on needs the safety inputs heard (a controller just started may not
                // have had their first message yet).
                let _ = w.wait_for(Duration::from_secs(2), |m| !m.safety.io_silent).await;
            }
            must(c, Command::Power { on }).await?;
            if on {
                until(w, "power-on", 5.0, |m| m.state.group == G::Standby).await?;
                outln!("powered on; next: `zenarm home`");
            } else {
                until(w, "power-off", 5.0, |m| m.state.group == G::Disabled).await?;
                outln!("powered off");
            }
        }
        Robot::Home => {
            must(c, Command::Home).await?;
            until(w, "homing", 30.0, |m| m.state.homed && m.state.group == G::Standby).await?;
            outln!("homed");
        }
        Robot::Mode(m) => {
            must(c, Command::Mode { mode: m }).await?;
            outln!("mode {}", mode_name(m));
        }
        Robot::Reset => {
            must(c, Command::Reset).await?;
            outln!("reset");
        }
        Robot::MoveJ { joints, speed } => {
            if joints.len() != 6 {
                bail!("move-j needs 6 joint angles (degrees), got {}", joints.len());
            }
            let target: Vec<f64> = joints.iter().map(|d| d.to_radians()).collect();
            must(c, Command::MoveJoint { target, speed_fraction: Some(speed) }).await?;
            follow(c, w).await?;
        }
        Robot::MoveL { pose, speed_mm_s } => {
            if pose.len() != 6 {
                bail!("move-l needs x y z (mm) roll pitch yaw (deg), got {} numbers", pose.len());
            }
            let r = rpy_to_rotation(RollPitchYaw {
                roll: pose[3].to_radians(),
                pitch: pose[4].to_radians(),
                yaw: pose[5].to_radians(),
            });
            let p = zenarm_kinematics::Pose::from_parts(
                nalgebra::Translation3::new(pose[0] * 1e-3, pose[1] * 1e-3, pose[2] * 1e-3),
                r,
            );
            must(c, Command::MoveLinear { pose: PoseMsg::from_pose(&p), speed_mm_s }).await?;
            follow(c, w).await?;
        }
        _ => {}
    }
    Ok(())
}

/// Waits for a motion to end, printing progress; Ctrl-C stops the robot.
async fn follow(c: &Control, w: &StateWatch) -> Result<()> {
    let _ = w.wait_for(Duration::from_secs(2), |m| m.state.group == GroupStateMsg::Moving).await;
    let end = std::time::Instant::now() + Duration::from_secs(600);
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {
                must(c, Command::Stop).await?;
                bail!("interrupted: the robot was stopped");
            }
            _ = tick.tick() => {
                let Some(m) = w.latest() else { continue };
                if let Some(l) = &m.state.latched {
                    bail!("the robot stopped: {} (run `zenarm reset` once it is clear)", l.cause);
                }
                if m.state.group == GroupStateMsg::Standby {
                    // The reference has arrived; let the axes settle onto it (bounded).
                    let settled = w
                        .wait_for(Duration::from_secs(2), |m| m.state.velocities.iter().all(|x| x.abs() < 1e-3))
                        .await
                        .unwrap_or(m);
                    outln!("done: {}", describe(&settled));
                    return Ok(());
                }
                if std::time::Instant::now() > end {
                    bail!("the motion did not end within 10 minutes");
                }
            }
        }
    }
}
