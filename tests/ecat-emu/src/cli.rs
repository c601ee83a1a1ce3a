//! The emulator as a program: `zenarm-ecat-emu --interface <if> [--robot rx60] [--drives 6]
//! [--clock-ppm 0] [--no-brake-bits] [--realtime <priority>] [--refuse preop|safeop|op]`:
//! emulated CiA 402 drives
//! answering an EtherCAT MainDevice on a network interface (a veth end in a test's network
//! namespace; never a real plant network). `--clock-ppm` makes the SubDevices' clock run
//! that many millionths fast (negative: slow) against the host's, as a real bus's quartz
//! does against the MainDevice's. `--no-brake-bits` leaves 0x60FD's bits 16/17 clear, as
//! most real drives do. `--realtime` runs the emulator at SCHED_FIFO (it stands for
//! SubDevice hardware, which never waits for a CPU). `--refuse` makes the first SubDevice
//! refuse that state (AL status code 0x001D for SAFE-OP, invalid output configuration;
//! 0x0011 otherwise), for tests of a failed bring-up.
//!
//! Commands on standard input, one per line (drives numbered from 1):
//! `fault <n> <code>` (a CiA 402 error code, hex), `clear <n>`, `safeop <n> <code>` (fall
//! back to SAFE-OP with an AL status code, hex), `drop <n>`, `restore <n>`,
//! `lose <frames>`, `sync0` (each SubDevice's SYNC0 counters: `sync0 <n> <pulses> pulses
//! <fed> fed <near> near`), `quit`. Events on standard output, one per line, times in Unix ns:
//! `ready <drives>`, `al <n> <status> <code> <t>`, `power-cut <n> <t>`, `power-on <n> <t>`,
//! `ok <command>` / `error <words>`.

use std::io::{BufRead, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::esc::Event;
use zenarm_controller::config::ControllerConfig;
use zenarm_controller::sim;
use zenarm_kinematics::model::presets;

/// Most drives one emulator runs (a line of SubDevices; the RX60 has six).
const MAX_DRIVES: usize = 16;
/// The largest clock error `--clock-ppm` emulates (a quartz is within ±100 ppm).
const MAX_CLOCK_PPM: f64 = 1000.0;

fn unix_ns() -> u128 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0)
}

/// Runs the emulator with command-line `args` (without the program name) until `quit`.
pub fn run(args: Vec<String>) -> Result<(), String> {
    let mut args = args.into_iter();
    let (mut iface, mut robot, mut count, mut ppm) = (None, "rx60".to_string(), 6usize, 0.0f64);
    let (mut brake_bits, mut priority, mut refuse) = (true, None, None);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--interface" => iface = Some(val()?),
            "--robot" => robot = val()?,
            "--drives" => count = val()?.parse().map_err(|e| format!("--drives: {e}"))?,
            "--clock-ppm" => ppm = val()?.parse().map_err(|e| format!("--clock-ppm: {e}"))?,
            "--no-brake-bits" => brake_bits = false,
            "--refuse" => {
                refuse = Some(match val()?.as_str() {
                    "preop" => (2, crate::esc::AL_INVALID_STATE_CHANGE),
                    "safeop" => (4, crate::esc::AL_INVALID_OUTPUTS),
                    "op" => (8, crate::esc::AL_INVALID_STATE_CHANGE),
                    other => return Err(format!("--refuse {other}: expected preop, safeop or op")),
                })
            }
            "--realtime" => {
                let p: i32 = val()?.parse().map_err(|e| format!("--realtime: {e}"))?;
                if !(1..=99).contains(&p) {
                    return Err("--realtime takes a SCHED_FIFO priority 1..=99".into());
                }
                priority = Some(p);
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    let iface = iface.ok_or("--interface is required")?;
    if !(1..=MAX_DRIVES).contains(&count) {
        return Err(format!("--drives must be 1..={MAX_DRIVES}"));
    }
    if !(-MAX_CLOCK_PPM..=MAX_CLOCK_PPM).contains(&ppm) {
        return Err(format!("--clock-ppm must be within ±{MAX_CLOCK_PPM}"));
    }
    let rate = 1.0 + ppm * 1e-6;
    // The motors stand where the simulated arm starts (its homing reference).
    let cfg = sim::config_for(&robot, ControllerConfig::default());
    let start = presets::ready(&robot).ok_or_else(|| format!("unknown robot {robot}"))?;
    let d = &cfg.drive;
    let mut motor = [0.0; 6];
    for k in 0..5 {
        motor[k] = d.gear_ratios[k] * start[k];
    }
    motor[5] = d.gear_ratios[5] * (start[5] + d.coupling_5_6 * start[4]);
    let mut bus = crate::drives(count, d, &motor);
    for e in &mut bus.escs {
        e.drive.brake_bits = brake_bits;
    }
    if let Some(e) = bus.escs.first_mut() {
        e.refuse = refuse;
    }
    if let Some(p) = priority {
        let r = zenarm_controller::rt::setup_realtime(p);
        if let Err(e) = &r.fifo {
            eprintln!("emulator: {e}");
        }
    }
    let mut link = crate::link::Link::open(&iface, Duration::from_millis(5)).map_err(|e| format!("{iface}: {e}"))?;
    let (cmd_tx, cmd_rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(Result::ok) {
            if cmd_tx.send(line).is_err() {
                break;
            }
        }
    });
    let out = std::io::stdout();
    let say = |s: String| {
        let mut o = out.lock();
        let _ = writeln!(o, "{s}");
        let _ = o.flush();
    };
    say(format!("ready {count}"));
    let t0 = Instant::now();
    let mut lose = 0u64;
    loop {
        while let Ok(line) = cmd_rx.try_recv() {
            let w: Vec<&str> = line.split_whitespace().collect();
            let drive = |i: usize| {
                w.get(i).and_then(|s| s.parse::<usize>().ok()).filter(|n| (1..=count).contains(n)).map(|n| n - 1)
            };
            let reply = match (w.first().copied(), drive(1)) {
                (Some("quit"), _) => return Ok(()),
                (Some("fault"), Some(n)) => {
                    match w.get(2).and_then(|c| u16::from_str_radix(c.trim_start_matches("0x"), 16).ok()) {
                        Some(code) => {
                            bus.escs[n].drive.inject = Some(code);
                            Ok(())
                        }
                        None => Err("fault <n> <hex code>"),
                    }
                }
                (Some("clear"), Some(n)) => {
                    bus.escs[n].drive.inject = None;
                    Ok(())
                }
                (Some("safeop"), Some(n)) => {
                    match w.get(2).and_then(|c| u16::from_str_radix(c.trim_start_matches("0x"), 16).ok()) {
                        Some(code) => {
                            bus.escs[n].fall_to_safeop(code);
                            Ok(())
                        }
                        None => Err("safeop <n> <hex AL status code>"),
                    }
                }
                (Some("drop"), Some(n)) => {
                    bus.escs[n].present = false;
                    Ok(())
                }
                (Some("restore"), Some(n)) => {
                    bus.escs[n].present = true;
                    Ok(())
                }
                (Some("sync0"), _) => {
                    for (n, e) in bus.escs.iter().enumerate() {
                        let st = e.sync0;
                        say(format!("sync0 {} {} pulses {} fed {} near", n + 1, st.pulses, st.fresh, st.near));
                    }
                    Ok(())
                }
                (Some("lose"), _) => match w.get(1).and_then(|s| s.parse::<u64>().ok()) {
                    Some(k) if k <= 100_000 => {
                        lose = k;
                        Ok(())
                    }
                    _ => Err("lose <frames> (at most 100000)"),
                },
                _ => Err(
                    "commands: fault <n> <code>, clear <n>, safeop <n> <code>, drop <n>, restore <n>, lose <frames>, sync0, quit",
                ),
            };
            say(match reply {
                Ok(()) => format!("ok {line}"),
                Err(e) => format!("error {e}"),
            });
        }
        let Some(mut frame) = link.recv().map_err(|e| format!("receive: {e}"))? else { continue };
        // Only frames from the MainDevice: a frame that passed a SubDevice has bit 1 of its
        // source address set.
        if frame.len() < 14 || frame[6] & 0x02 != 0 {
            continue;
        }
        // The SubDevices' own time: the host's, off by the clock error.
        let t = (t0.elapsed().as_nanos() as f64 * rate) as u64;
        if bus.process(&mut frame, t).is_err() {
            continue;
        }
        for (n, e) in bus.take_events() {
            let now = unix_ns();
            say(match e {
                Event::Al(status, code) => format!("al {} {status:#04x} {code:#06x} {now}", n + 1),
                Event::PowerCut => format!("power-cut {} {now}", n + 1),
                Event::PowerOn => format!("power-on {} {now}", n + 1),
            });
        }
        if lose > 0 {
            lose -= 1;
            continue;
        }
        link.send(&frame).map_err(|e| format!("send: {e}"))?;
    }
}
