//! The robot commands of the `zenarm` command line: `status`, `power`, `home`, `mode`,
//! `reset`, `estop`, `move-j`, `move-l`, `stop` — each a zenoh client of a running
//! controller (`zenarm up`). A command that moves the robot takes the control lease as
//! `zenarm-cli <pid>`, keeps it while the motion runs (Ctrl-C stops the robot), and gives it back.

use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use zenarm_kinematics::rotation::{RollPitchYaw, rpy_to_rotation};
use zenarm_wire::codec::encode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use crate::demo::{Client, Watch, lease_as, take_control_as};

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
    /// Operating mode `t1` or `auto`.
    Mode(String),
    /// Reset a latched stop.
    Reset,
    /// Press (or release) the simulated emergency stop.
    Estop {
        /// Release it instead.
        release: bool,
    },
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

fn describe(s: &serde_json::Value) -> String {
    let q: Vec<String> = s["joints"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_f64()).map(|v| format!("{:7.2}", v.to_degrees())).collect())
        .unwrap_or_default();
    let tcp: Vec<f64> =
        s["tcp_m"].as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()).unwrap_or_default();
    let latched = match s.get("latched").filter(|l| !l.is_null()) {
        Some(l) => format!("  STOPPED: {} (run `zenarm reset` once it is clear)", l["cause"].as_str().unwrap_or("?")),
        None => String::new(),
    };
    let homed = s["homed"].as_bool().unwrap_or(false);
    // Before homing the encoders are not referenced: the joints are the homing reference
    // the drives assume, and the controller computes no TCP.
    let speed_mm_s = s["tcp_speed_m_s"].as_f64().unwrap_or(0.0) * 1e3;
    let tcp = match tcp.as_slice() {
        [x, y, z] if homed => {
            format!("TCP ({:6.1} {:6.1} {:6.1}) mm  {speed_mm_s:5.1} mm/s", x * 1e3, y * 1e3, z * 1e3)
        }
        _ => "TCP unknown until homed".to_string(),
    };
    format!(
        "{:<10} {:<5} homed {:<5} joints° [{}]  {tcp}{latched}",
        s["group"].as_str().unwrap_or("?"),
        s["mode"].as_str().unwrap_or("?"),
        homed,
        q.join(" "),
    )
}

/// The safety inputs of a controller state as an `io/safety` message, to change one of
/// them and publish (all clear with the enabling device held where the state says nothing).
pub(crate) fn safety_io_of(state: &serde_json::Value) -> SafetyIoMsg {
    let i = &state["inputs"];
    SafetyIoMsg {
        v: VERSION,
        estop_pressed: i["estop_pressed"] == true,
        enabling: i["enabling"].as_str().unwrap_or("enabled").to_string(),
        light_curtain_clear: i["light_curtain_clear"].as_bool().unwrap_or(true),
        door_closed: i["door_closed"].as_bool().unwrap_or(true),
    }
}

/// Runs `cmd` against the controller of `robot` reachable from `s`.
pub async fn run(s: &zenoh::Session, robot: &str, cmd: Robot) -> Result<()> {
    let w = Watch::new(s, robot).await?;
    let first = w.first().await?;
    match cmd {
        Robot::Status { once, json } => {
            if json {
                println!("{}", serde_json::to_string(&first)?);
                return Ok(());
            }
            let holder = first.holder.clone().unwrap_or_else(|| "nobody".into());
            println!("zenarm/{robot}: controlled by {holder}");
            if once {
                println!("{}", describe(&first.state));
                return Ok(());
            }
            // Live, updating in place, until Ctrl-C.
            let mut tick = tokio::time::interval(Duration::from_millis(100));
            loop {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => break,
                    _ = tick.tick() => {
                        if let Some(m) = w.rx.borrow().as_ref() {
                            use std::io::Write;
                            print!("\r{}   ", describe(&m.state));
                            let _ = std::io::stdout().flush();
                        }
                    }
                }
            }
            println!();
            Ok(())
        }
        Robot::Stop => {
            let reply = crate::ask::command(s, robot, "stop", &CommandRequest::default())
                .await
                .map_err(|e| anyhow!("`stop`: {e}"))?;
            if !reply.ok {
                // Nothing moving is not an error for the person who wanted it still.
                let group = w.rx.borrow().as_ref().map(|m| m.state["group"].clone());
                if matches!(group.as_ref().and_then(|g| g.as_str()), Some("disabled" | "standby" | "error-stop")) {
                    println!(
                        "nothing is moving ({})",
                        group.and_then(|g| g.as_str().map(str::to_string)).unwrap_or_default()
                    );
                    return Ok(());
                }
                bail!("`stop` refused: {}", reply.message.unwrap_or_default());
            }
            w.wait("the stop", 5.0, |s| s["group"] != "moving" && s["group"] != "stopping").await.ok();
            println!("stopped");
            Ok(())
        }
        Robot::Estop { release } => {
            let io = SafetyIoMsg { estop_pressed: !release, ..safety_io_of(&first.state) };
            s.put(format!("{}/{robot}/io/safety", keys::ROOT), encode(&io)).await.map_err(|e| anyhow!("zenoh: {e}"))?;
            if release {
                w.wait("the emergency stop to be released", 3.0, |s| s["inputs"]["estop_pressed"] == false).await.ok();
                println!("emergency stop released; run `zenarm reset` to clear the stop");
            } else {
                let end = std::time::Instant::now() + Duration::from_secs(3);
                loop {
                    if w.rx.borrow().as_ref().is_some_and(|m| m.state["inputs"]["estop_pressed"] == true) {
                        break;
                    }
                    if std::time::Instant::now() > end {
                        bail!("the controller did not report the emergency stop within 3 s");
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                println!("emergency stop pressed; release it with `zenarm estop --release`, then `zenarm reset`");
            }
            Ok(())
        }
        other => {
            let name = client_name();
            let (l, hb_stop, heartbeat) = take_control_as(s, robot, &name)
                .await
                .map_err(|e| anyhow!("{e} (`zenarm status` shows who; `zenarm stop` works for anyone)"))?;
            let c = Client { s, robot, lease: l.lease };
            let result = command(&c, &w, other).await;
            let _ = hb_stop.send(true);
            let _ = heartbeat.await;
            let _ = lease_as(s, robot, &name, LeaseAction::Release, Some(l.lease)).await;
            result
        }
    }
}

async fn command(c: &Client<'_>, w: &Watch, cmd: Robot) -> Result<()> {
    match cmd {
        Robot::Power(on) => {
            c.cmd("power", CommandRequest { on: Some(on), ..Default::default() }).await?;
            if on {
                w.wait("power-on", 5.0, |s| s["group"] == "standby").await?;
                println!("powered on; next: `zenarm home`");
            } else {
                w.wait("power-off", 5.0, |s| s["group"] == "disabled").await?;
                println!("powered off");
            }
        }
        Robot::Home => {
            c.cmd("home", CommandRequest::default()).await?;
            w.wait("homing", 30.0, |s| s["homed"] == true && s["group"] == "standby").await?;
            println!("homed");
        }
        Robot::Mode(m) => {
            c.cmd("mode", CommandRequest { mode: Some(m.clone()), ..Default::default() }).await?;
            println!("mode {m}");
        }
        Robot::Reset => {
            c.cmd("reset", CommandRequest::default()).await?;
            println!("reset");
        }
        Robot::MoveJ { joints, speed } => {
            if joints.len() != 6 {
                bail!("move-j needs 6 joint angles (degrees), got {}", joints.len());
            }
            let target: Vec<f64> = joints.iter().map(|d| d.to_radians()).collect();
            c.cmd(
                "move_joint",
                CommandRequest { target: Some(target), speed_fraction: Some(speed), ..Default::default() },
            )
            .await?;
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
            c.cmd(
                "move_linear",
                CommandRequest {
                    pose: Some(PoseMsg::from_pose(&p)),
                    speed_mm_s: Some(speed_mm_s),
                    ..Default::default()
                },
            )
            .await?;
            follow(c, w).await?;
        }
        _ => {}
    }
    Ok(())
}

/// Waits for a motion to end, printing progress; Ctrl-C stops the robot.
async fn follow(c: &Client<'_>, w: &Watch) -> Result<()> {
    let _ = w.wait("the motion to start", 2.0, |s| s["group"] == "moving").await;
    let end = std::time::Instant::now() + Duration::from_secs(600);
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {
                c.cmd("stop", CommandRequest::default()).await?;
                bail!("interrupted: the robot was stopped");
            }
            _ = tick.tick() => {
                let Some(m) = w.rx.borrow().clone() else { continue };
                if let Some(l) = m.state.get("latched").filter(|l| !l.is_null()) {
                    bail!("the robot stopped: {} (run `zenarm reset` once it is clear)", l["cause"].as_str().unwrap_or("?"));
                }
                if m.state["group"] == "standby" {
                    // The reference has arrived; let the axes settle onto it (bounded).
                    let settled = w
                        .wait("the axes to settle", 2.0, |s| {
                            s["velocities"].as_array().is_some_and(|v| v.iter().all(|x| x.as_f64().is_some_and(|x| x.abs() < 1e-3)))
                        })
                        .await
                        .unwrap_or(m.state);
                    println!("done: {}", describe(&settled));
                    return Ok(());
                }
                if std::time::Instant::now() > end {
                    bail!("the motion did not end within 10 minutes");
                }
            }
        }
    }
}
