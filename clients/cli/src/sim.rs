//! `zenarm sim`: the controller core running the simulated RX60 in real time at 1 kHz,
//! driven through the thesis's circle test (Appendix A.1: radius 50 mm about
//! (374, 49, 320) mm, 600 points streamed every 20 ms, orientation held), with IK
//! computed on the client side — the whole loop except the network.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use nalgebra::Translation3;
use zenarm_controller::config::ControllerConfig;
use zenarm_controller::controller::Snapshot;
use zenarm_controller::group::GroupState;
use zenarm_controller::motion::SetpointSource;
use zenarm_controller::rt::{run_fixed_rate, setup_realtime};
use zenarm_controller::safety::{Mode, SafetyInputs};
use zenarm_controller::sim;
use zenarm_kinematics::Pose;
use zenarm_kinematics::ik::{IkOptions, IkSolver, IkStatus, analytic::AnalyticSolver};

const PERIOD_NS: u64 = 1_000_000;

/// The circle's joint set-points, solved point by point from the start joints.
fn circle_setpoints(points: usize) -> Result<(Vec<[f64; 6]>, Pose)> {
    let solver = AnalyticSolver::new(zenarm_kinematics::model::presets::rx60())?;
    let hold = solver.model().fk(&sim::START_JOINTS)?.rotation;
    let (c, r) = ([0.374, 0.049, 0.320], 0.050);
    let o = IkOptions { keep_configuration: true, ..Default::default() };
    let mut cur = sim::START_JOINTS.to_vec();
    let mut out = Vec::with_capacity(points);
    for i in 0..points {
        let a = i as f64 / points as f64 * std::f64::consts::TAU;
        let p = Pose::from_parts(Translation3::new(c[0] + r * a.cos(), c[1] + r * a.sin(), c[2]), hold);
        let res = solver.solve(&p, &cur, &o);
        let (IkStatus::Exact, Some(q)) = (&res.status, res.chosen_joints()) else {
            bail!("circle point {i} has no IK solution ({:?})", res.status);
        };
        cur = q.to_vec();
        let mut a6 = [0.0; 6];
        a6.copy_from_slice(q);
        out.push(a6);
    }
    let centre = Pose::from_parts(Translation3::new(c[0], c[1], c[2]), hold);
    Ok((out, centre))
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Phase {
    PowerOn,
    Homing,
    Approach,
    Circle,
    Done,
}

/// Runs the demo; prints progress; returns the achieved radius error (mm).
pub fn run(json: bool) -> Result<()> {
    let points = 600;
    let (setpoints, centre) = circle_setpoints(points).context("planning the thesis circle")?;
    let shared: Arc<Mutex<(Snapshot, Phase)>> =
        Arc::new(Mutex::new((sim::rx60(ControllerConfig::default(), sim::START_JOINTS)?.snapshot(), Phase::PowerOn)));
    let out = shared.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_loop = stop.clone();
    let worker = std::thread::spawn(move || -> Result<(String, Vec<[f64; 3]>)> {
        let rt = setup_realtime(80).describe();
        let mut c = sim::rx60(ControllerConfig::default(), sim::START_JOINTS)?;
        let mut phase = Phase::PowerOn;
        let mut t0 = None;
        let mut k = 0usize;
        let mut circle_start = 0u64;
        let mut tcp = Vec::with_capacity(20_000);
        let mut failure = None;
        run_fixed_rate(PERIOD_NS, 60_000, 400_000, &stop_loop, |deadline| {
            let t = deadline - *t0.get_or_insert(deadline) + PERIOD_NS;
            c.set_safety_inputs(SafetyInputs::all_clear(), t);
            let s = c.group_state();
            let r = match phase {
                Phase::PowerOn if t == PERIOD_NS => c.power(true, t).map(|_| ()),
                Phase::PowerOn if s == GroupState::Standby => c.home(t).map(|_| phase = Phase::Homing),
                Phase::Homing if s == GroupState::Standby => c.set_mode(Mode::T1, t).and_then(|_| {
                    phase = Phase::Approach;
                    c.move_joints(&setpoints[0], 0.5, t)
                }),
                Phase::Approach if s == GroupState::Standby => {
                    phase = Phase::Circle;
                    circle_start = t;
                    Ok(())
                }
                Phase::Circle if (t - circle_start) % 20_000_000 == 0 => {
                    if k < setpoints.len() {
                        k += 1;
                        c.stream_setpoint(&setpoints[k - 1], None, SetpointSource::Client, t)
                    } else {
                        phase = Phase::Done;
                        c.stop(t)
                    }
                }
                Phase::Done if s == GroupState::Standby => {
                    stop_loop.store(true, std::sync::atomic::Ordering::Relaxed);
                    Ok(())
                }
                _ => Ok(()),
            };
            if let Err(e) = r {
                failure.get_or_insert(e.to_string());
                stop_loop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            c.step(t);
            let snap = c.snapshot();
            // Record the TCP from 1 s into the circle (after the first set-point has been
            // reached) to its end.
            if phase == Phase::Circle && t > circle_start + 1_000_000_000 && tcp.len() < tcp.capacity() {
                tcp.push(snap.tcp_m);
            }
            if let Some(l) = snap.latched {
                failure.get_or_insert(format!("the robot stopped: {l}"));
                stop_loop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            if t % 10_000_000 == 0 {
                if let Ok(mut g) = out.try_lock() {
                    *g = (snap, phase);
                }
            }
        });
        if let Some(f) = failure {
            bail!(f);
        }
        Ok((rt, tcp))
    });
    if !json {
        outln!("zenarm sim: simulated Stäubli RX60, controller at 1 kHz, the thesis's circle test (T1)");
    }
    while !worker.is_finished() {
        std::thread::sleep(Duration::from_millis(200));
        if json {
            continue;
        }
        if let Ok(g) = shared.lock() {
            let (s, p) = &*g;
            let q: Vec<String> = s.joints.iter().map(|v| format!("{:7.2}", v.to_degrees())).collect();
            out!(
                "\r{:<9} {:<9} joints° [{}]  TCP ({:6.1} {:6.1} {:6.1}) mm  {:5.1} mm/s   ",
                format!("{p:?}"),
                format!("{:?}", s.group),
                q.join(" "),
                s.tcp_m[0] * 1e3,
                s.tcp_m[1] * 1e3,
                s.tcp_m[2] * 1e3,
                s.tcp_speed_m_s * 1e3
            );
            use std::io::Write;
            let _ = std::io::stdout().flush();
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (rt, tcp) = worker.join().map_err(|_| anyhow::anyhow!("the controller thread panicked"))??;
    let c = centre.translation.vector;
    let (mut worst, mut sum, mut worst_z) = (0.0f64, 0.0, 0.0f64);
    for p in &tcp {
        let rr = ((p[0] - c.x).powi(2) + (p[1] - c.y).powi(2)).sqrt();
        let e = (rr - 0.050).abs();
        worst = worst.max(e);
        sum += e;
        worst_z = worst_z.max((p[2] - c.z).abs());
    }
    let mean = sum / tcp.len().max(1) as f64;
    if json {
        outln!(
            "{}",
            serde_json::json!({ "samples": tcp.len(), "radius_error_max_mm": worst * 1e3,
                "radius_error_mean_mm": mean * 1e3, "height_error_max_mm": worst_z * 1e3, "realtime": rt })
        );
    } else {
        outln!(
            "\ncircle done: {} TCP samples, radius error max {:.3} mm, mean {:.3} mm, height error max {:.3} mm",
            tcp.len(),
            worst * 1e3,
            mean * 1e3,
            worst_z * 1e3
        );
        outln!("loop: {rt}");
    }
    Ok(())
}
