//! `zenarm`: the command line of zenarm.
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`cli`] | every command, its flags and their enumerations (clap) |
//! | [`kin_cmd`] | `fk`, `workspace`, `ik`, `model`, `robots`: the kinematics library, no network |
//! | [`cell`] | `cell`: several robots through one router, with their figures |
//! | [`serve`] | `up`, `controller`, `kinematics`, `safety-io`, `bridge udp`, `pendant`, the demos' entry points |
//! | [`robot`] | `status`, `power`, `home`, `mode`, `reset`, `estop`, `move-j`, `move-l`, `stop` |
//! | [`jog`] | `jog`: twists from an axis or the keyboard |
//! | [`program`] | `run`: G-code programs, checked and run |
//! | [`register`] | `register`: the tool by pivoting, the base in a cell, a user frame |
//! | [`record`] | `record`, `recover`, `replay`: MCAP recordings |
//! | [`demo`] | the thesis's circle over zenoh and as the legacy UDP client |
//! | [`pendant`] | the browser pendant |
//! | [`netem_cmd`] | `netem`: the impairment proxy |
//! | [`sim`] | `sim`: the circle through the controller core alone |
//! | [`out`] | standard output that ends quietly on a closed pipe or a full disk |
//! | [`session`] | a command's zenoh session, from `--connect` or `--zenoh-config` |
//! | [`deadline`] | waits and deadlines bounded whatever number they are given |

#![warn(clippy::print_stdout)]

// Standard output of this crate: `outln!` and `out!` write through `out` — never a panic on
// a closed pipe or a full disk, where std's `println!` would panic (declared before the
// modules, so that they see them; clippy's `print_stdout` keeps `println!` out).
macro_rules! outln {
    () => {
        $crate::out::line(format_args!(""))
    };
    ($($t:tt)*) => {
        $crate::out::line(format_args!($($t)*))
    };
}

macro_rules! out {
    ($($t:tt)*) => {
        $crate::out::text(format_args!($($t)*))
    };
}

mod cell;
mod certs;
mod cli;
mod deadline;
mod demo;
mod jog;
mod kin_cmd;
mod netem_cmd;
mod out;
mod pendant;
mod program;
mod record;
mod register;
mod robot;
mod serve;
mod session;
mod sim;

use anyhow::Result;
use clap::Parser;

use cli::{BridgeCommand, Cli, Command, ConnectArgs, DemoCommand, OnOff};
use session::with_session;

fn robot_command(at: ConnectArgs, cmd: robot::Robot) -> Result<()> {
    let robot = at.robot.clone();
    with_session(at, move |s| async move { robot::run(&s, &robot, cmd).await })
}

fn main() -> std::process::ExitCode {
    // Errors in words, with their causes — never a backtrace (whatever RUST_BACKTRACE says).
    match run_cli() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:#}");
            if e.downcast_ref::<out::Usage>().is_some() {
                std::process::ExitCode::from(out::USAGE_STATUS)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}

/// clap takes `-1.5` as a value but not `-1.5e-05` (it reads a flag `-1`): an argument
/// that is a negative number in exponent form is rewritten in plain decimals — the same
/// f64 (Rust prints the shortest decimal that parses back to it), so nothing changes but
/// that `zenarm fk --rad 1e-5 -1.5e-05 0 0 0 0` works without `--`.
fn negative_numbers_plain(args: impl Iterator<Item = std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    args.map(|a| match a.to_str() {
        Some(t) if t.starts_with('-') && t.contains(['e', 'E']) => match t.parse::<f64>() {
            Ok(v) if v.is_finite() => format!("{v}").into(),
            _ => a,
        },
        _ => a,
    })
    .collect()
}

fn run_cli() -> Result<()> {
    let cli = Cli::parse_from(negative_numbers_plain(std::env::args_os()));
    match cli.command {
        Command::Fk { robot, joints, rad, json } => kin_cmd::fk(&robot, &joints, rad, json),
        Command::Workspace { robot, point_mm, json } => kin_cmd::workspace(&robot, &point_mm, json),
        Command::Ik { robot, pose, current, nearest, solver, json } => {
            kin_cmd::ik(&robot, &pose, current.as_deref(), nearest, solver, json)
        }
        Command::Model { robot } => kin_cmd::model(&robot),
        Command::Robots => kin_cmd::robots(),
        Command::Register { what } => match what {
            cli::RegisterCommand::Pivot { robot, file, rad, write_model, json } => {
                register::pivot_cmd(&robot, &file, rad, write_model.as_ref(), json)
            }
            cli::RegisterCommand::Base { robot, file, write_model, json } => {
                register::base_cmd(&robot, &file, write_model.as_ref(), json)
            }
            cli::RegisterCommand::Frame { points_mm, json } => register::frame_cmd(&points_mm, json),
        },
        Command::Drives { spec, json } => kin_cmd::drives(&spec, json),
        Command::Sim { json } => sim::run(json),
        Command::Router { listen, zenoh_config, tls } => serve::router(listen, zenoh_config, tls.get()),
        Command::Certs { dir, hosts, days } => certs::write(&dir, &hosts, days),
        Command::Cell { listen, robots, demo, json, no_realtime, shared_kinematics } => {
            let robots = if robots.is_empty() {
                cell::DEFAULT_ROBOTS.iter().map(|r| cell::member(r)).collect::<Result<Vec<_>>>()?
            } else {
                robots
            };
            cell::run(&listen, &robots, cell::Options { demo, json, no_realtime, shared_kinematics })
        }
        Command::Up { node, demo, udp, no_bridge, pendant_addr, no_pendant, pendant_hosts, pendant_programs } => {
            // The legacy protocol has no authentication: not beside a secure zenoh
            // configuration unless asked for by address.
            let secure_default = node.zenoh_config.is_some() && udp.udp_listen.is_none();
            if secure_default && !no_bridge {
                outln!("legacy UDP bridge off under --zenoh-config (it has no authentication); --udp-listen starts it");
            }
            // The pendant acts with the controller's own session, past zenoh's access
            // control: likewise only when asked for under a secure configuration.
            let pendant_at = match (pendant_addr, no_pendant) {
                (_, true) => None,
                (Some(a), false) => Some(a),
                (None, false) if node.zenoh_config.is_some() => {
                    outln!(
                        "browser pendant off under --zenoh-config (it has no authentication); --pendant-addr starts it"
                    );
                    None
                }
                (None, false) => Some(pendant::DEFAULT_ADDR.parse()?),
            };
            let bridge = (!no_bridge && !secure_default).then_some(udp);
            serve::serve(node, true, demo, bridge, pendant_at.map(|a| (a, pendant_hosts, pendant_programs)))
        }
        Command::Controller { node } => serve::serve(node, false, false, None, None),
        Command::Pendant { pendant_addr, pendant_hosts, pendant_programs, at } => {
            serve::pendant(pendant_addr, pendant_hosts, pendant_programs, at)
        }
        Command::SafetyIo { at } => serve::safety_io(at),
        Command::Netem { protocol, link } => netem_cmd::netem(protocol, &link),
        Command::Status { at, json, all: true, .. } => {
            with_session(at, move |s| async move { robot::status_all(&s, json).await })
        }
        Command::Status { at, once, json, all: false } => robot_command(at, robot::Robot::Status { once, json }),
        Command::Power { state, at } => robot_command(at, robot::Robot::Power(state == OnOff::On)),
        Command::Home { at } => robot_command(at, robot::Robot::Home),
        Command::Mode { mode, at } => robot_command(at, robot::Robot::Mode(mode.msg())),
        Command::Reset { at } => robot_command(at, robot::Robot::Reset),
        Command::Estop { release, at } => robot_command(at, robot::Robot::Estop { release }),
        Command::Io { enabling, door, curtain, at } => {
            use cli::{CurtainArg, DoorArg, EnablingArg};
            use zenarm_wire::msg::{EnablingMsg, SimIoRequest};
            if enabling.is_none() && door.is_none() && curtain.is_none() {
                anyhow::bail!("say what to set: --enabling, --door or --curtain");
            }
            let r = SimIoRequest {
                enabling: enabling.map(|e| match e {
                    EnablingArg::Enabled => EnablingMsg::Enabled,
                    EnablingArg::Released => EnablingMsg::Released,
                    EnablingArg::Panic => EnablingMsg::Panic,
                }),
                door_closed: door.map(|d| d == DoorArg::Closed),
                light_curtain_clear: curtain.map(|c| c == CurtainArg::Clear),
                ..Default::default()
            };
            robot_command(at, robot::Robot::Io(r))
        }
        Command::MoveJ { joints, speed, at } => robot_command(at, robot::Robot::MoveJ { joints, speed }),
        Command::MoveL { pose, speed_mm_s, at } => robot_command(at, robot::Robot::MoveL { pose, speed_mm_s }),
        Command::Stop { at } => robot_command(at, robot::Robot::Stop),
        Command::Record { file, seconds, at } => {
            let robot = at.robot.clone();
            with_session(at, move |s| async move {
                record::record(&s, &robot, &file, seconds, async {
                    let _ = tokio::signal::ctrl_c().await;
                })
                .await
            })
        }
        Command::Recover { broken, out } => record::recover(&broken, &out),
        Command::Jog { axis, speed_mm_s, speed_deg_s, seconds, at } => {
            let robot = at.robot.clone();
            with_session(at, move |s| async move {
                jog::run(&s, &robot, axis.as_deref(), speed_mm_s, speed_deg_s, seconds).await
            })
        }
        Command::Replay { file, name, speed, at } => {
            with_session(at, move |s| async move { record::replay(&s, &file, &name, speed).await })
        }
        Command::Run { file, check, offline, joints, mode, solver, json, at } => {
            if offline {
                let q = joints.unwrap_or_else(|| zenarm_controller::sim::START_JOINTS.map(f64::to_degrees).to_vec());
                return program::check_offline(&file, &q, mode == cli::ModeArg::T1, solver.name(), json);
            }
            let robot = at.robot.clone();
            with_session(at, move |s| async move { program::run(&s, &robot, &file, check, json).await })
        }
        Command::Demo { which: DemoCommand::Circle { at, json } } => serve::demo_circle(at, json),
        Command::Demo { which: DemoCommand::LegacyCircle { udp, at, json } } => serve::legacy_circle(udp, at, json),
        Command::Bridge { which: BridgeCommand::Udp { udp, at } } => serve::bridge_udp(&udp, at),
        Command::Kinematics { robot, solver, name, instance, also, listen, connect, zenoh_config, tls } => {
            let at = serve::Endpoints { listen, connect, zenoh_config, tls: tls.get() };
            serve::kinematics_node(&robot, solver, name, instance, &also, at)
        }
    }
}
