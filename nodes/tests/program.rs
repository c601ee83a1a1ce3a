//! Programs through the controller node and a remote kinematics node (real zenoh sessions
//! on loopback): the check refuses a bad program before anything moves; a line, an arc, a
//! helix and a spline at 250 mm/s stay within 0.1 mm of their geometry (the spline within
//! its CE); pause holds on the path and resume finishes; an abort, an emergency stop and a
//! lost kinematics node each end the program in a controlled way with the line reached.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use nalgebra::Vector3;
use zenarm_controller::program::path::{End, Spline};
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::decode;
use zenarm_wire::msg::*;

struct Rig {
    client: zenoh::Session,
    node: zenoh::Session,
    st: StateRx,
    history: Arc<Mutex<Vec<Vec<f64>>>>,
    prog: Arc<Mutex<Option<ProgramStatusMsg>>>,
    /// The run id of the last program started (statuses of others are ignored).
    id: Arc<Mutex<u64>>,
    control: zenarm_client::Control,
    _ctl: tokio::sync::watch::Sender<bool>,
    kin: Option<tokio::sync::watch::Sender<bool>>,
    /// Last, so that it is given back after the nodes.
    _turn: tokio::sync::MutexGuard<'static, ()>,
}

async fn rig() -> Rig {
    let turn = one_rig_at_a_time().await;
    let (node, ep) = listening_session().await;
    let ctl = spawn_controller(&node, None);
    let kin = spawn_kin(&node);
    let client = client_of(&ep).await;
    let (st, history) = watch_state(&client).await;
    let prog = Arc::new(Mutex::new(None));
    let sub = client.declare_subscriber("zenarm/rx60/program").await.unwrap();
    let p2 = prog.clone();
    tokio::spawn(async move {
        while let Ok(s) = sub.recv_async().await {
            if let Ok(m) = decode::<ProgramStatusMsg>(&s.payload().to_bytes()) {
                *p2.lock().unwrap() = Some(m);
            }
        }
    });
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let control = acquire(&client, "programmer").await.unwrap();
    power_and_home(&control, &st).await;
    let r = command(&control, Command::Mode { mode: ModeMsg::Auto }).await;
    assert!(r.ok, "{r:?}");
    Rig {
        client,
        node,
        st,
        history,
        prog,
        id: Arc::new(Mutex::new(0)),
        control,
        _ctl: ctl,
        kin: Some(kin),
        _turn: turn,
    }
}

impl Rig {
    async fn send(&self, text: &str, check_only: bool) -> ProgramReply {
        *self.prog.lock().unwrap() = None; // only the status of this program counts from now
        let r = match self.control.program("test.ngc", text, check_only, Duration::from_secs(20)).await {
            Ok(r) => r,
            Err(zenarm_client::Refusal::Refused { code, message }) => ProgramReply::err_code(&code, message),
            Err(e) => panic!("no answer: {e}"),
        };
        if let Some(id) = r.id {
            *self.id.lock().unwrap() = id;
        }
        r
    }

    /// Runs a program to its end; the final status.
    async fn run(&self, text: &str) -> ProgramStatusMsg {
        let r = self.send(text, false).await;
        assert!(r.ok, "{r:?}");
        self.until(60.0, |p| matches!(p.state.as_str(), "done" | "aborted" | "stopped")).await
    }

    async fn until(&self, secs: f64, pred: impl Fn(&ProgramStatusMsg) -> bool) -> ProgramStatusMsg {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(p) = self.prog.lock().unwrap().clone() {
                if p.id == *self.id.lock().unwrap() && pred(&p) {
                    return p;
                }
            }
            assert!(Instant::now() < end, "program status not reached: {:?}", self.prog.lock().unwrap());
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// Clears the state history and forgets the last program status.
    fn fresh(&self) {
        self.history.lock().unwrap().clear();
        *self.prog.lock().unwrap() = None;
    }

    fn tcps(&self) -> Vec<Vector3<f64>> {
        let m = presets::rx60();
        self.history.lock().unwrap().iter().map(|q| m.fk(q).unwrap().translation.vector * 1e3).collect()
    }

    async fn cmd(&self, verb: &str) -> CommandReply {
        let c = match verb {
            "pause" => Command::Pause,
            "resume" => Command::Resume,
            "abort" => Command::Abort,
            "reset" => Command::Reset,
            "stop" => Command::Stop,
            other => panic!("no verb {other} in these tests"),
        };
        command(&self.control, c).await
    }
}

/// The program frame of the tests: in front of the robot at 300 mm, at the start's orientation.
const FRAME: &str = "G92 X350 Y0 Z350\n";

#[tokio::test(flavor = "multi_thread")]
async fn a_program_that_fails_the_check_is_refused_before_anything_moves() {
    let r = rig().await;
    let before = joints(&wait(&r.st, 1.0, |_| true).await);
    let bad = format!("{FRAME}G101 X0 Y0 Z0\nG01 X50 F6000\nG01 X700\nG01 Q3=170\n");
    let reply = r.send(&bad, false).await;
    assert!(!reply.ok);
    assert_eq!(reply.code.as_deref(), Some("check-failed"));
    let lines: Vec<(usize, &str)> = reply.problems.iter().map(|p| (p.line, p.kind.as_str())).collect();
    assert!(lines.contains(&(4, "unreachable")), "{lines:?}");
    assert!(lines.contains(&(5, "joint-limit")), "{lines:?}");
    let syntax = r.send("G01 X10 R5\n", false).await;
    assert_eq!((syntax.problems[0].line, syntax.problems[0].col, syntax.problems[0].kind.as_str()), (1, 9, "syntax"));
    tokio::time::sleep(Duration::from_millis(300)).await;
    let s = wait(&r.st, 1.0, |_| true).await;
    assert_eq!(s["group"], "standby");
    assert!(joints(&s).iter().zip(&before).all(|(a, b)| (a - b).abs() < 1e-9), "nothing moved");
    // A check alone needs no motion and moves nothing either.
    let ok = r.send(&format!("{FRAME}G101 X0 Y0 Z0\nG01 X50 F6000\n"), true).await;
    assert!(ok.ok && ok.segments == 2, "{ok:?}");
    assert!(r.prog.lock().unwrap().is_none(), "no program ran");
}

fn worst(pts: &[Vector3<f64>], dev: impl Fn(&Vector3<f64>) -> f64) -> f64 {
    pts.iter().map(dev).fold(0.0, f64::max)
}

#[tokio::test(flavor = "multi_thread")]
async fn line_arc_helix_and_spline_at_250_mm_s_stay_on_their_geometry() {
    let r = rig().await;
    let o = Vector3::new(350.0, 0.0, 350.0);
    let mut report = vec![];

    // A 150 mm line.
    assert_eq!(r.run(&format!("{FRAME}G101 X0 Y-75 Z0\n")).await.state, "done");
    r.fresh();
    let end = r.run(&format!("{FRAME}G01 X0 Y75 Z0 F15000\n")).await;
    assert_eq!(end.state, "done", "{end:?}");
    let pts = r.tcps();
    let (a, b) = (o + Vector3::new(0.0, -75.0, 0.0), o + Vector3::new(0.0, 75.0, 0.0));
    let line_dev = worst(&pts, |p| {
        let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
        (a + (b - a) * t - p).norm()
    });
    assert!((pts.last().unwrap() - b).norm() < 0.1, "ends at its end");
    report.push(("line", line_dev, end.max_path_dev_mm, end.elapsed_s));

    // A full circle of radius 60 mm in the x-y plane (G02 with the end at the start).
    assert_eq!(r.run(&format!("{FRAME}G101 X60 Y0 Z0\n")).await.state, "done");
    r.fresh();
    let end = r.run(&format!("{FRAME}G02 X60 Y0 I-60 J0 F15000\n")).await;
    assert_eq!(end.state, "done", "{end:?}");
    let pts = r.tcps();
    let arc_dev = worst(&pts, |p| {
        let d = p - o;
        ((d.x * d.x + d.y * d.y).sqrt() - 60.0).abs().max(d.z.abs())
    });
    report.push(("arc", arc_dev, end.max_path_dev_mm, end.elapsed_s));

    // A helix: radius 50 mm, two turns, 40 mm up.
    assert_eq!(r.run(&format!("{FRAME}G101 X50 Y0 Z-20\n")).await.state, "done");
    r.fresh();
    let end = r.run(&format!("{FRAME}G03 I-50 H720 Z20 F15000\n")).await;
    assert_eq!(end.state, "done", "{end:?}");
    let pts = r.tcps();
    // Radial error, and the height against the unwrapped angle (pitch 20 mm per turn).
    let mut turned = 0.0;
    let mut prev = 0.0f64;
    let mut helix_dev: f64 = 0.0;
    for p in &pts {
        let d = p - o;
        let a = d.y.atan2(d.x);
        let mut da = a - prev;
        da -= std::f64::consts::TAU * (da / std::f64::consts::TAU).round();
        turned += da;
        prev = a;
        let z = -20.0 + 40.0 * turned / (2.0 * std::f64::consts::TAU);
        helix_dev = helix_dev.max(((d.x * d.x + d.y * d.y).sqrt() - 50.0).abs()).max((d.z - z).abs());
    }
    assert!((turned.to_degrees() - 720.0).abs() < 1.0, "turned {}°", turned.to_degrees());
    report.push(("helix", helix_dev, end.max_path_dev_mm, end.elapsed_s));

    // A spline through four points (CE 0.05 mm), natural ends.
    assert_eq!(r.run(&format!("{FRAME}G101 X0 Y0 Z0\n")).await.state, "done");
    r.fresh();
    let end = r.run(&format!("{FRAME}F15000\nG801 CE=0.05\nG01 X40 Y40\nG01 X80 Y40\nG01 X120 Y0\nG802\n")).await;
    assert_eq!(end.state, "done", "{end:?}");
    let pts = r.tcps();
    let knots: Vec<Vector3<f64>> = [(0.0, 0.0), (40.0, 40.0), (80.0, 40.0), (120.0, 0.0)]
        .iter()
        .map(|(x, y)| (o + Vector3::new(*x, *y, 0.0)) * 1e-3)
        .collect();
    let sp = Spline::fit(&knots, End::Natural, End::Natural).unwrap();
    let curve: Vec<Vector3<f64>> = (0..=20_000).map(|k| sp.at_fraction(k as f64 / 20_000.0) * 1e3).collect();
    let spline_dev = worst(&pts, |p| curve.iter().map(|c| (c - p).norm()).fold(f64::INFINITY, f64::min));
    report.push(("spline", spline_dev, end.max_path_dev_mm, end.elapsed_s));

    for (name, dev, own, t) in &report {
        eprintln!("{name:6}: {dev:.4} mm from the geometry (the node reports {own:.4} mm), {t:.2} s");
    }
    for (name, dev, own, _) in &report {
        assert!(*dev < 0.1, "{name}: {dev:.4} mm");
        assert!(*own < 0.1, "{name}: the node reports {own:.4} mm");
    }
    assert!(spline_dev < 0.05, "within its CE of 0.05 mm: {spline_dev:.4} mm");
}

#[tokio::test(flavor = "multi_thread")]
async fn pause_holds_on_the_path_resume_finishes_and_abort_ends_on_the_path() {
    let r = rig().await;
    let o = Vector3::new(350.0, 0.0, 350.0);
    assert_eq!(r.run(&format!("{FRAME}G101 X0 Y-100 Z0\n")).await.state, "done");
    r.fresh();
    let reply = r.send(&format!("{FRAME}G01 X0 Y100 Z0 F6000\nG01 X50\n"), false).await;
    assert!(reply.ok, "{reply:?}");
    r.until(5.0, |p| p.state == "running" && p.elapsed_s > 0.8).await;
    assert!(r.cmd("pause").await.ok);
    let held = r.until(3.0, |p| p.state == "paused").await;
    // At rest — under 5e-5 rad in 300 ms of the controller's time (its time, not the wall's:
    // on a loaded machine the loop may run behind) — within four such windows of the pause
    // (the state seen when "paused" arrives may itself be a little old), and held by the feed
    // hold all along, not stopped.
    let t_paused = wait(&r.st, 1.0, |_| true).await["time_ns"].as_u64().expect("time");
    let mut s1 = wait(&r.st, 5.0, |s| s["time_ns"].as_u64().is_some_and(|t| t >= t_paused + 300_000_000)).await;
    let mut moves = Vec::new();
    for _ in 0..4 {
        let t1 = s1["time_ns"].as_u64().expect("time");
        let s2 = wait(&r.st, 5.0, |s| s["time_ns"].as_u64().is_some_and(|t| t >= t1 + 300_000_000)).await;
        assert_eq!(s2["group"], "paused", "held by the feed hold, not stopped");
        let (q1, q2) = (joints(&s1), joints(&s2));
        moves.push(q1.iter().zip(&q2).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
        if moves.last().is_some_and(|m| *m < 5e-5) {
            break;
        }
        s1 = s2;
    }
    assert!(
        moves.last().is_some_and(|m| *m < 5e-5),
        "at rest while paused (moved {moves:?} rad per 300 ms, the encoder resolution is 1e-5)"
    );
    assert_eq!(held.line, 2);
    // Never off the line while decelerating and holding.
    let (a, b) = (o + Vector3::new(0.0, -100.0, 0.0), o + Vector3::new(0.0, 100.0, 0.0));
    let off = worst(&r.tcps(), |p| {
        let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
        (a + (b - a) * t - p).norm()
    });
    assert!(off < 0.1, "{off} mm off the line");
    assert!(r.cmd("resume").await.ok);
    let end = r.until(10.0, |p| matches!(p.state.as_str(), "done" | "stopped" | "aborted")).await;
    assert_eq!(end.state, "done", "{end:?}");
    let last = r.tcps().last().copied().unwrap();
    assert!((last - (o + Vector3::new(50.0, 100.0, 0.0))).norm() < 0.1, "{last}");

    // Abort: decelerates on the path, ends there, no reset needed; the line is reported.
    r.fresh();
    assert!(r.send(&format!("{FRAME}G01 X50 Y-100 F6000\nG01 X0 Y-100\n"), false).await.ok);
    r.until(5.0, |p| p.state == "running" && p.line == 3).await;
    assert!(r.cmd("abort").await.ok);
    let end = r.until(5.0, |p| p.state != "running").await;
    assert_eq!(end.state, "aborted", "{end:?}");
    assert_eq!(end.line, 3);
    let s = wait(&r.st, 2.0, |s| s["group"] == "standby").await;
    assert!(s["latched"].is_null(), "{s}");
    let p = r.tcps().last().copied().unwrap();
    assert!((p.y + 100.0).abs() < 0.1 && p.x > 350.0 && p.x < 400.0, "stopped on the second line: {p}");
    assert!(!r.cmd("pause").await.ok, "nothing to pause any more");
}

#[tokio::test(flavor = "multi_thread")]
async fn an_emergency_stop_and_a_lost_kinematics_node_stop_the_program_with_the_line() {
    let mut r = rig().await;
    assert_eq!(r.run(&format!("{FRAME}G101 X0 Y-100 Z0\n")).await.state, "done");
    r.fresh();
    assert!(r.send(&format!("{FRAME}G01 X0 Y0 F6000\nG01 X0 Y100\n"), false).await.ok);
    r.until(5.0, |p| p.state == "running" && p.line == 3).await;
    let io = |estop: bool| SimIoRequest { estop_pressed: Some(estop), ..Default::default() };
    sim_io(&r.client, io(true)).await;
    let end = r.until(3.0, |p| p.state != "running").await;
    assert_eq!(end.state, "stopped");
    assert_eq!(end.cause.as_deref(), Some("emergency-stop"), "{end:?}");
    assert_eq!(end.line, 3);
    sim_io(&r.client, io(false)).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(r.cmd("reset").await.ok);
    let r2 = command(&r.control, Command::Power { on: true }).await;
    assert!(r2.ok, "{r2:?}");
    wait(&r.st, 5.0, |s| s["group"] == "standby").await;

    // The kinematics node goes away mid-program: a controlled stop on the path.
    r.fresh();
    let reply = r.send(&format!("{FRAME}G01 X0 Y-100 Z0 F6000\nG01 X0 Y100\n"), false).await;
    assert!(reply.ok, "{reply:?}");
    r.until(5.0, |p| p.state == "running" && p.line == 3).await;
    let _ = r.kin.take().unwrap().send(true);
    let end = r.until(5.0, |p| p.state != "running").await;
    assert_eq!(end.state, "stopped", "{end:?}");
    assert_eq!(end.cause.as_deref(), Some("ik-pipeline-watchdog"), "{end:?}");
    assert_eq!(end.line, 3);
    let s = wait(&r.st, 2.0, |s| s["group"] == "error-stop").await;
    let _ = s;
    // No joint jump: consecutive states at most a joint's speed limit apart.
    let h = r.history.lock().unwrap().clone();
    let m = presets::rx60();
    for w in h.windows(2) {
        for i in 0..6 {
            assert!((w[1][i] - w[0][i]).abs() <= m.joints()[i].limits.max_speed * 0.011, "jump on joint {}", i + 1);
        }
    }
    let _ = &r.node;
}

#[tokio::test(flavor = "multi_thread")]
async fn the_thesis_examples_run_end_to_end_on_their_path() {
    // programs/thesis-examples.ngc: every example of 5.1.1 in one program, joint moves
    // between them; in AUTO at its programmed feeds.
    let r = rig().await;
    let end = r.run(include_str!("../../programs/thesis-examples.ngc")).await;
    eprintln!("{end:?}");
    assert_eq!(end.state, "done", "{end:?}");
    assert_eq!(end.segments, 11);
    assert!(end.max_path_dev_mm < 0.1, "{end:?}");
    // The state stream may lag the program's status by a sample: at rest within 1 s.
    let s = wait(&r.st, 1.0, |s| s["group"] == "standby").await;
    assert!(s["latched"].is_null());
}
