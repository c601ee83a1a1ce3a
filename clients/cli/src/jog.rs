//! `zenarm jog`: Cartesian jogging through `teleop/twist` (docs/protocol.md).
//!
//! `zenarm jog x+ --seconds 1` moves the flange along +x for a second; `zenarm jog` alone
//! reads the keyboard (w/s ±x, a/d ±y, r/f ±z, j/l ±yaw, i/k ±pitch, u/o ±roll, space
//! stops, q quits). The controller caps the speed (T1: 240 mm/s) and ends the jog with a
//! controlled stop when the twists stop.

use std::io::{IsTerminal, Read};

use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use zenarm_wire::msg::*;

use crate::demo::{first, take_control_as, until};
use zenarm_client::StateWatch;

/// A twist: linear (m/s) and angular (rad/s) velocity.
type Twist = ([f64; 3], [f64; 3]);

/// The twist of an axis name (`x+`, `rz-`, …) at `mm_s` / `deg_s`.
pub fn axis_twist(axis: &str, mm_s: f64, deg_s: f64) -> Result<Twist> {
    let (name, sign) = match axis.strip_suffix('+') {
        Some(n) => (n, 1.0),
        None => match axis.strip_suffix('-') {
            Some(n) => (n, -1.0),
            None => bail!("`{axis}`: an axis is x+, x-, y+, y-, z+, z-, rx+, rx-, ry+, ry-, rz+ or rz-"),
        },
    };
    let (v, w) = (mm_s * 1e-3 * sign, deg_s.to_radians() * sign);
    Ok(match name {
        "x" => ([v, 0.0, 0.0], [0.0; 3]),
        "y" => ([0.0, v, 0.0], [0.0; 3]),
        "z" => ([0.0, 0.0, v], [0.0; 3]),
        "rx" => ([0.0; 3], [w, 0.0, 0.0]),
        "ry" => ([0.0; 3], [0.0, w, 0.0]),
        "rz" => ([0.0; 3], [0.0, 0.0, w]),
        _ => bail!("`{axis}`: an axis is x+, x-, y+, y-, z+, z-, rx+, rx-, ry+, ry-, rz+ or rz-"),
    })
}

fn key_twist(k: u8) -> Option<&'static str> {
    Some(match k {
        b'w' => "x+",
        b's' => "x-",
        b'a' => "y+",
        b'd' => "y-",
        b'r' => "z+",
        b'f' => "z-",
        b'j' => "rz+",
        b'l' => "rz-",
        b'i' => "ry+",
        b'k' => "ry-",
        b'u' => "rx+",
        b'o' => "rx-",
        _ => return None,
    })
}

/// Jogs `robot`: along `axis` for `seconds`, or from the keyboard when `axis` is `None`.
pub async fn run(
    s: &zenoh::Session,
    robot: &str,
    axis: Option<&str>,
    mm_s: f64,
    deg_s: f64,
    seconds: f64,
) -> Result<()> {
    if !(mm_s.is_finite() && mm_s > 0.0 && mm_s <= 1000.0) {
        bail!("--speed-mm-s must be in (0, 1000]");
    }
    if !(deg_s.is_finite() && deg_s > 0.0 && deg_s <= 90.0) {
        bail!("--speed-deg-s must be in (0, 90]");
    }
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 600.0) {
        bail!("--seconds must be in (0, 600]");
    }
    let fixed = axis.map(|a| axis_twist(a, mm_s, deg_s)).transpose()?;
    let w = StateWatch::new(s, robot).await?;
    let first = first(&w).await?;
    if !first.state.homed {
        bail!("the robot is not homed: run `zenarm power on` and `zenarm home` first");
    }
    if let Some(l) = &first.state.latched {
        bail!("the robot has a latched stop ({}): run `zenarm reset` once it is clear", l.cause);
    }
    let client = format!("zenarm-cli {}", std::process::id());
    let c = take_control_as(s, robot, &client).await?;
    let publish = |lin: [f64; 3], ang: [f64; 3]| {
        let c = &c;
        async move { c.put_twist(lin, ang).await.map_err(|e| anyhow!("{e}")) }
    };
    let result: Result<()> = async {
        match fixed {
            Some((lin, ang)) => {
                let end = tokio::time::Instant::now() + Duration::from_secs_f64(seconds);
                let mut tick = tokio::time::interval(Duration::from_millis(20));
                while tokio::time::Instant::now() < end {
                    tokio::select! {
                        _ = tokio::signal::ctrl_c() => break,
                        _ = tick.tick() => publish(lin, ang).await?,
                    }
                }
            }
            None => keyboard(&publish, mm_s, deg_s).await?,
        }
        publish([0.0; 3], [0.0; 3]).await?;
        let m = until(&w, "the jog to end", 3.0, |m| m.state.group != GroupStateMsg::Moving).await?;
        let t = m.state.tcp_m;
        outln!("jogged; flange at ({:.1}, {:.1}, {:.1}) mm", t[0] * 1e3, t[1] * 1e3, t[2] * 1e3);
        Ok(())
    }
    .await;
    let _ = c.release().await;
    result
}

/// The terminal in raw mode (single keys, no echo) while it lives.
struct Raw;

impl Raw {
    fn new() -> Result<Self> {
        crossterm::terminal::enable_raw_mode().map_err(|e| anyhow!("cannot put the terminal into raw mode: {e}"))?;
        Ok(Raw)
    }
}

impl Drop for Raw {
    fn drop(&mut self) {
        let _ = crossterm::terminal::disable_raw_mode();
    }
}

async fn keyboard<F, Fut>(publish: &F, mm_s: f64, deg_s: f64) -> Result<()>
where
    F: Fn([f64; 3], [f64; 3]) -> Fut,
    Fut: std::future::Future<Output = Result<()>>,
{
    if !std::io::stdin().is_terminal() {
        bail!("jogging from the keyboard needs a terminal; give an axis instead, e.g. `zenarm jog x+ --seconds 1`");
    }
    outln!("jog: w/s ±x, a/d ±y, r/f ±z, j/l ±yaw, i/k ±pitch, u/o ±roll (hold the key); space stops, q quits");
    let _raw = Raw::new()?;
    let (ktx, mut krx) = tokio::sync::mpsc::channel::<u8>(16);
    std::thread::spawn(move || {
        let mut b = [0u8; 1];
        while std::io::stdin().read(&mut b).is_ok_and(|n| n == 1) {
            if ktx.blocking_send(b[0]).is_err() {
                break;
            }
        }
    });
    let mut current: Option<(Twist, tokio::time::Instant)> = None;
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    loop {
        tokio::select! {
            k = krx.recv() => match k {
                None | Some(b'q') | Some(3) => break, // q, Ctrl-C (raw mode delivers it as a byte)
                Some(b' ') => current = None,
                Some(k) => if let Some(a) = key_twist(k) {
                    current = Some((axis_twist(a, mm_s, deg_s)?, tokio::time::Instant::now()));
                },
            },
            _ = tick.tick() => {
                // A key held down repeats; without a repeat for 250 ms the jog pauses.
                if let Some((t, at)) = current {
                    if at.elapsed() > Duration::from_millis(250) {
                        current = None;
                    } else {
                        publish(t.0, t.1).await?;
                        continue;
                    }
                }
                publish([0.0; 3], [0.0; 3]).await?;
            }
        }
    }
    Ok(())
}
