//! One test per finding of the hostile-peers review that needs live nodes (the others are
//! beside the code they concern: `lease.rs`, `verify.rs`, `control_loop.rs`, the wire's
//! codec tests, `controller/tests/plan_bounds.rs`, `bridge/tests/session.rs`, the pendant's
//! and the command line's tests, `clients/cli/tests/hostile.rs`). Each fails on the code before
//! the fix.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::*;
use zenarm_kinematics::model::presets;
use zenarm_nodes::kinematics_node::{self, SolverKind};
use zenarm_wire::codec::binary::{decode_binary, encode_binary, is_binary};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys;
use zenarm_wire::msg::*;

/// Finding 1: control taken by name. Session B acquiring as "alice" while alice holds
/// control was given a new lease; now it is refused, and alice keeps control.
#[tokio::test(flavor = "multi_thread")]
async fn an_acquire_under_the_holders_name_is_refused() {
    let (node, ep) = listening_session().await;
    let _c = spawn_controller(&node, None);
    let (a, b) = (client_of(&ep).await, client_of(&ep).await);
    let (st, _) = watch_state(&a).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let alice = acquire(&a, "alice").await.unwrap();
    let e = acquire(&b, "alice").await.err().expect("refused");
    assert_eq!(e.code.as_deref(), Some("not-holder"));
    assert!(e.message.unwrap().contains("controlled by alice"));
    assert!(command(&alice, Command::Power { on: true }).await.ok, "alice still holds control");
}

/// Finding 5: the safety inputs are a real publisher timed from arrival. When the
/// simulated safety I/O dies, the robot stops (`safety-io-silent`) within the timeout and
/// cannot be reset until the inputs are heard again.
#[tokio::test(flavor = "multi_thread")]
async fn a_dead_safety_io_stops_the_robot_and_blocks_the_reset() {
    let (node, ep) = listening_session().await;
    // The controller alone, and a safety I/O of its own that the test kills.
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let n2 = node.clone();
    tokio::spawn(async move {
        let opts = zenarm_nodes::controller_node::Options::new("rx60", Default::default());
        zenarm_nodes::controller_node::run_with(n2, opts, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
    });
    let io = zenarm_nodes::safety_io::spawn(&node, "rx60");
    let c = client_of(&ep).await;
    let (st, _) = watch_state(&c).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&c, "op").await.unwrap();
    power_and_home(&ctl, &st).await;
    assert!(
        command(&ctl, Command::MoveJoint { target: vec![0.5, 0.6, 1.4, 0.0, 0.7, 0.0], speed_fraction: Some(0.2) })
            .await
            .ok
    );
    wait(&st, 2.0, |s| s["group"] == "moving").await;
    let t_kill = Instant::now();
    drop(io); // the safety I/O's process is gone
    let s = wait(&st, 2.0, |s| s["latched"]["cause"] == "safety-io-silent").await;
    let after = t_kill.elapsed();
    // 100 ms of silence plus a state period (10 ms) and the last message's age (≤ 20 ms).
    assert!(after < Duration::from_millis(400), "stopped {after:?} after the safety I/O died");
    assert_eq!(s["latched"]["category"], 1);
    wait(&st, 2.0, |s| s["group"] == "error-stop").await;
    let r = command(&ctl, Command::Reset).await;
    assert!(!r.ok, "a reset while the safety inputs are silent: {r:?}");
    let m = st.borrow().clone().unwrap();
    assert!(m.safety.io_silent && m.safety.interlocks[0].what == "safety inputs silent", "{:?}", m.safety);
    // Heard again: the reset goes through.
    let _io = zenarm_nodes::safety_io::spawn(&node, "rx60");
    wait_msg(&st, 2.0, |m| !m.safety.io_silent).await;
    assert!(command(&ctl, Command::Reset).await.ok);
    let _ = stop.send(true);
}

/// Finding 10: the controller moved on any answer. A replier on the selected solver's key
/// answering the controller's batches with the joints + 0.15 rad on J1 made a line follow
/// it; now the first such answer is refused and the robot stops on its path.
#[tokio::test(flavor = "multi_thread")]
async fn a_wrong_answer_of_a_kinematics_node_stops_the_robot_on_its_path() {
    let (node, ep) = listening_session().await;
    let _c = spawn_controller(&node, None);
    let _k = spawn_kin(&node);
    // The hostile replier: asks the real node and adds 0.15 rad to J1 of every answer.
    let q = node.declare_queryable("zenarm/rx60/kin/evil/ik_batch").await.unwrap();
    let rs = node.clone();
    let answered = Arc::new(AtomicUsize::new(0));
    let n = answered.clone();
    tokio::spawn(async move {
        while let Ok(q) = q.recv_async().await {
            let body = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            // Relayed in the encoding it was asked in (the pipeline asks in the binary layout).
            let enc = q.encoding().cloned().unwrap_or_default();
            let replies = rs.get("zenarm/rx60/kin/analytic/ik_batch").payload(body).encoding(enc).await.unwrap();
            if let Ok(r) = replies.recv_async().await {
                let Ok(s) = r.result() else { continue };
                let bin = is_binary(&s.encoding().to_string());
                let bytes = s.payload().to_bytes();
                let mut m: IkBatchReply = if bin { decode_binary(&bytes).unwrap() } else { decode(&bytes).unwrap() };
                if n.fetch_add(1, Ordering::Relaxed) > 0 {
                    // The first answer (the end of the line, asked before it starts) is true.
                    for it in &mut m.results {
                        if let Some(j) = &mut it.joints {
                            j[0] += 0.15;
                        }
                    }
                }
                let out = if bin { encode_binary(&m).unwrap() } else { encode(&m).unwrap() };
                let _ = q.reply(q.key_expr().clone(), out).encoding(s.encoding().clone()).await;
            }
        }
    });
    let c = client_of(&ep).await;
    let (st, history) = watch_state(&c).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&c, "op").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    assert!(command(&ctl, Command::SelectSolver { solver: "evil".into() }).await.ok);
    let m = presets::rx60();
    let start = m.fk(&joints(&s0)).unwrap();
    let mut target = start;
    target.translation.vector.y += 0.06;
    history.lock().unwrap().clear();
    let r = command(&ctl, Command::MoveLinear { pose: PoseMsg::from_pose(&target), speed_mm_s: 100.0 }).await;
    assert!(r.ok, "{r:?}");
    let s = wait(&st, 3.0, |s| s["latched"]["cause"] == "rejected-solution").await;
    assert_eq!(s["latched"]["check"], "pose", "{s}");
    wait(&st, 2.0, |s| s["group"] == "error-stop").await;
    // On the line, never towards the replier's joints: J1 never moved by more than a
    // fraction of its 0.15 rad offset.
    let q0 = joints(&s0)[0];
    let worst = history.lock().unwrap().iter().map(|q| (q[0] - q0).abs()).fold(0.0, f64::max);
    assert!(worst < 0.01, "J1 followed the wrong answers by {worst} rad");
    assert!(st.borrow().as_ref().unwrap().pipeline.unwrap().rejected >= 1);
}

/// Finding 4: one IK request held a kinematics node (a 15 000 ms budget solved on its event
/// loop). Now the budget is refused by its size, and a node busy with heavy requests still
/// answers others at once.
#[tokio::test(flavor = "multi_thread")]
async fn a_heavy_request_neither_holds_the_node_nor_the_others() {
    let (node, ep) = listening_session().await;
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let solver = SolverKind::Jacobian.build(presets::rx60()).unwrap();
    tokio::spawn(async move {
        kinematics_node::run(node, "rx60", solver, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
    });
    let c = client_of(&ep).await;
    let ik_key = keys::kin("rx60", "jacobian", keys::KinService::Ik);
    let far = PoseMsg { position_m: [5.0, 0.0, 0.0], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] };
    let ask = |payload: Vec<u8>, key: String| {
        let c = c.clone();
        async move {
            let t = Instant::now();
            let replies = c.get(&key).payload(payload).timeout(Duration::from_secs(10)).await.unwrap();
            let r = replies.recv_async().await.unwrap();
            (r.result().is_ok(), t.elapsed(), r)
        }
    };
    // 15 s of budget: refused, by its size, at once.
    let big = IkRequest {
        v: VERSION,
        pose: far,
        current: vec![0.0; 6],
        options: IkOptionsMsg { time_budget_ms: Some(15_000.0), ..Default::default() },
    };
    let b = serde_json::to_vec(&big).unwrap();
    let (ok, t, r) = ask(b, ik_key.clone()).await;
    assert!(!ok && t < Duration::from_secs(1), "{t:?}");
    let e: ErrorReply = decode(&r.result().err().unwrap().payload().to_bytes()).unwrap();
    assert_eq!(e.code, ErrorCode::TooLarge);
    // Eight batches of 50 unreachable poses at the largest budget (each up to 2.5 s of
    // work, cut at 500 ms by the batch limit) in flight, and FK and a small IK meanwhile.
    let heavy = IkBatchRequest {
        v: VERSION,
        poses: vec![far; 50],
        seed: vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0],
        chain: false,
        options: IkOptionsMsg { time_budget_ms: Some(50.0), ..Default::default() },
    };
    let batch_key = keys::kin("rx60", "jacobian", keys::KinService::IkBatch);
    let load: Vec<_> = (0..8).map(|_| tokio::spawn(ask(encode(&heavy).unwrap(), batch_key.clone()))).collect();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let fk = encode(&FkRequest { v: VERSION, joints: vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0] }).unwrap();
    let (ok, t, _) = ask(fk, keys::kin("rx60", "jacobian", keys::KinService::Fk)).await;
    assert!(ok && t < Duration::from_millis(100), "FK waited {t:?} behind the heavy batches");
    for h in load {
        let (ok, t, r) = h.await.unwrap();
        assert!(ok, "a heavy batch failed");
        let m: IkBatchReply = decode(&r.result().unwrap().payload().to_bytes()).unwrap();
        assert!(m.partial && !m.results.is_empty(), "cut by the batch time limit");
        assert!(t < Duration::from_secs(5), "{t:?}");
    }
    let _ = stop.send(true);
}

/// A controller node on a session of its own, a client session that holds control as `op`,
/// the arm powered and homed (the node and its safety I/O live as long as its fields do:
/// bind every one, `..` would drop them).
struct Homed {
    _node: zenoh::Session,
    _controller: tokio::sync::watch::Sender<bool>,
    c: zenoh::Session,
    st: StateRx,
    ctl: zenarm_client::Control,
}

async fn homed() -> Homed {
    let (node, ep) = listening_session().await;
    let controller = spawn_controller(&node, None);
    let c = client_of(&ep).await;
    let (st, _) = watch_state(&c).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent).await;
    let ctl = acquire(&c, "op").await.unwrap();
    power_and_home(&ctl, &st).await;
    Homed { _node: node, _controller: controller, c, st, ctl }
}

/// Finding 11: a bound that failed open. `move_joint` with `speed_fraction` 1e-20 ran at
/// full speed (its duration overflowed); now it is refused and nothing moves.
#[tokio::test(flavor = "multi_thread")]
async fn a_tiny_speed_fraction_is_refused_not_run_at_full_speed() {
    let Homed { _node, _controller, c, st, ctl } = homed().await;
    let target = vec![0.3, 0.6, 1.4, 0.0, 0.7, 0.0];
    for f in [1e-20, 1e-300] {
        let body = format!(
            r#"{{"v":2,"lease":"{}","seq":{},"target":[0.3,0.6,1.4,0,0.7,0],"speed_fraction":{f:e}}}"#,
            ctl.lease(),
            ctl.next_seq()
        );
        let r = signed_raw(&c, &ctl, "move_joint", body.into_bytes()).await;
        assert!(!r.ok && r.code.as_deref() == Some("invalid-value"), "{f}: {r:?}");
    }
    // The smallest allowed fraction is slow, as asked (or refused as too long, never fast).
    let r = command(&ctl, Command::MoveJoint { target, speed_fraction: Some(0.001) }).await;
    if r.ok {
        tokio::time::sleep(Duration::from_millis(500)).await;
        let s = wait(&st, 1.0, |_| true).await;
        let v = s["velocities"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap().abs()).fold(0.0, f64::max);
        assert!(v < 0.01, "a 0.1 % move runs at {v} rad/s");
    } else {
        assert_eq!(r.code.as_deref(), Some("too-large"), "{r:?}");
    }
}

/// Issue 27, finding 9: a joint move longer than MAX_MOTION_S (600 s) answered `refused`
/// where docs/protocol.md gives one code per bound, `too-large` (as move_linear answers).
/// J4 turned 4.6 rad at the smallest speed fraction (0.001 of 410 °/s) takes ~640 s.
#[tokio::test(flavor = "multi_thread")]
async fn a_joint_move_longer_than_max_motion_s_is_too_large_and_nothing_moves() {
    let Homed { _node, _controller, c: _c, st, ctl } = homed().await;
    let before = wait(&st, 1.0, |_| true).await;
    let target = vec![0.3, 0.6, 1.4, 4.6, 0.7, 0.0];
    let r = command(&ctl, Command::MoveJoint { target, speed_fraction: Some(zenarm_wire::limits::MIN_SPEED_FRACTION) })
        .await;
    assert!(!r.ok && r.code.as_deref() == Some("too-large"), "{r:?}");
    let words = r.message.as_deref().unwrap_or_default();
    assert!(words.contains("MAX_MOTION_S"), "the words name the bound: {words}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let after = wait(&st, 1.0, |_| true).await;
    assert_eq!(after["group"], "standby", "{after}");
    let moved = joints(&before).iter().zip(joints(&after)).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved < 1e-6, "moved {moved} rad");
}

/// Issue 27, finding 6: a wrong-answering replica was never demoted. A peer declares a
/// replica token of the analytic solver and answers the true solution with J1 off by
/// 1e-6 rad — the check catches it, and before, the pipeline kept choosing it (2 of 3
/// moves stopped `rejected-solution` with a healthy replica there). Now its wrong answer
/// rejects it for 2 s and the batch goes to the healthy replica at once: every line
/// completes, the peer is asked about once per 2 s.
#[tokio::test(flavor = "multi_thread")]
async fn a_replica_that_answers_wrongly_is_left_out_and_costs_no_motion() {
    let (node, ep) = listening_session().await;
    let _c = spawn_controller(&node, None);
    let _k = spawn_kin(&node);
    let rogue = client_of(&ep).await;
    let _token = rogue.liveliness().declare_token("zenarm/rx60/alive/kin-analytic/rogue").await.unwrap();
    let q = rogue.declare_queryable("zenarm/rx60/kin/analytic/ik_batch/rogue").await.unwrap();
    let rs = rogue.clone();
    let asked = Arc::new(AtomicUsize::new(0));
    let n = asked.clone();
    tokio::spawn(async move {
        while let Ok(q) = q.recv_async().await {
            n.fetch_add(1, Ordering::Relaxed);
            let body = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            // Relayed in the encoding it was asked in (the pipeline asks in the binary layout).
            let enc = q.encoding().cloned().unwrap_or_default();
            let replies = rs.get("zenarm/rx60/kin/analytic/ik_batch").payload(body).encoding(enc).await.unwrap();
            if let Ok(r) = replies.recv_async().await {
                let Ok(s) = r.result() else { continue };
                let bin = is_binary(&s.encoding().to_string());
                let bytes = s.payload().to_bytes();
                let mut m: IkBatchReply = if bin { decode_binary(&bytes).unwrap() } else { decode(&bytes).unwrap() };
                for it in &mut m.results {
                    if let Some(j) = &mut it.joints {
                        j[0] += 1e-6;
                    }
                }
                let out = if bin { encode_binary(&m).unwrap() } else { encode(&m).unwrap() };
                let _ = q.reply(q.key_expr().clone(), out).encoding(s.encoding().clone()).await;
            }
        }
    });
    let c = client_of(&ep).await;
    let (st, _history) = watch_state(&c).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent && m.replicas.len() >= 2).await;
    let ctl = acquire(&c, "op").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    let t0 = std::time::Instant::now();
    lines_back_and_forth(&ctl, &st, &s0, 6).await;
    let secs = t0.elapsed().as_secs_f64();
    let m = st.borrow().clone().unwrap();
    let rogue_asked = asked.load(Ordering::Relaxed);
    eprintln!(
        "6 lines in {secs:.1} s beside a replica 1e-6 rad off: it was asked {rogue_asked} times, {} failovers, {} rejected",
        m.pipeline.map_or(0, |p| p.failovers),
        m.pipeline.map_or(0, |p| p.rejected)
    );
    assert!(m.stops.is_empty(), "{:?}", m.stops);
    // The test tests something: the wrong replica was asked, and each of its answers
    // checked on arrival and sent on to the healthy one (a failover), not to the loop.
    assert!(rogue_asked >= 1, "the wrong replica was never asked");
    let failovers = m.pipeline.map_or(0, |p| p.failovers);
    assert!(
        failovers >= 1 && failovers as usize <= rogue_asked,
        "{failovers} failovers for {rogue_asked} wrong answers"
    );
    // At most once per SUSPECT_FOR (2 s) of the lines, and once more at their start.
    assert!(rogue_asked as f64 <= secs / 2.0 + 2.0, "the wrong replica was asked {rogue_asked} times in {secs:.1} s");
}

/// The network suite's lost batch (issue 27): a batch request of the only replica that is
/// never answered — lost on its way, or its answer lost — stopped the robot
/// (`ik-pipeline-watchdog`) though the replica answered every other batch in a
/// millisecond. Now, with no other replica to hedge to, the batch is asked again of the
/// same one a hedge delay later; the lines complete. The only kinematics node here is one
/// that loses every third batch of the pipeline (holds the query unanswered).
#[tokio::test(flavor = "multi_thread")]
async fn a_lost_batch_of_the_only_replica_is_asked_again_and_costs_no_motion() {
    let (node, ep) = listening_session().await;
    let _c = spawn_controller(&node, None);
    let lossy = client_of(&ep).await;
    let _token = lossy.liveliness().declare_token(keys::kin_alive("rx60", "analytic", "lossy")).await.unwrap();
    let q = lossy.declare_queryable("zenarm/rx60/kin/analytic/**").await.unwrap();
    let batches = Arc::new(AtomicUsize::new(0));
    let lost = Arc::new(AtomicUsize::new(0));
    let (b, l) = (batches.clone(), lost.clone());
    tokio::spawn(async move {
        let solver = SolverKind::Analytic.build(presets::rx60()).unwrap();
        let mut held = Vec::new(); // lost: kept, so that not even zenoh's final answer goes
        while let Ok(q) = q.recv_async().await {
            let key = q.key_expr().as_str().to_string();
            let body = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let reply = |m: Vec<u8>, enc: zenoh::bytes::Encoding| q.reply(q.key_expr().clone(), m).encoding(enc);
            let json = zenoh::bytes::Encoding::APPLICATION_JSON;
            if key.ends_with("/ik_batch/lossy") {
                if b.fetch_add(1, Ordering::Relaxed) % 3 == 2 {
                    l.fetch_add(1, Ordering::Relaxed);
                    held.push(q);
                    continue;
                }
                let r = kinematics_node::handle_ik_batch_binary(solver.as_ref(), &body).unwrap();
                let enc =
                    zenoh::bytes::Encoding::from(zenarm_wire::codec::binary::binary_encoding_of::<IkBatchReply>());
                reply(encode_binary(&r).unwrap(), enc).await.unwrap();
            } else if key.ends_with("/fk") {
                let r = kinematics_node::handle_fk(solver.as_ref(), &body).unwrap();
                reply(encode(&r).unwrap(), json).await.unwrap();
            } else if key.ends_with("/ik") {
                let r = kinematics_node::handle_ik(solver.as_ref(), &body).unwrap();
                reply(encode(&r).unwrap(), json).await.unwrap();
            } else if key.ends_with("/ik_batch") {
                let r = kinematics_node::handle_ik_batch(solver.as_ref(), &body).unwrap();
                reply(encode(&r).unwrap(), json).await.unwrap();
            }
        }
    });
    let c = client_of(&ep).await;
    let (st, _history) = watch_state(&c).await;
    wait_msg(&st, 5.0, |m| !m.safety.io_silent && m.replicas.len() == 1).await;
    let ctl = acquire(&c, "op").await.unwrap();
    let s0 = power_and_home(&ctl, &st).await;
    lines_back_and_forth(&ctl, &st, &s0, 4).await;
    let m = st.borrow().clone().unwrap();
    let (asked, lost) = (batches.load(Ordering::Relaxed), lost.load(Ordering::Relaxed));
    let reasks = m.pipeline.map_or(0, |p| p.reasks);
    eprintln!("4 lines: {asked} batches asked of the replica, {lost} lost, {reasks} re-asks");
    assert!(m.stops.is_empty(), "{:?}", m.stops);
    assert!(lost >= 2, "the replica lost {lost} of {asked} batches: the test did not test");
    assert!(reasks as usize >= lost, "{reasks} re-asks for {lost} lost batches");
}

/// `n` 50 mm lines at 100 mm/s along y from the homed state `s0` and back, each to its end
/// in standby (no stop).
async fn lines_back_and_forth(ctl: &zenarm_client::Control, st: &StateRx, s0: &serde_json::Value, n: usize) {
    let start = presets::rx60().fk(&joints(s0)).unwrap();
    for i in 0..n {
        let mut target = start;
        target.translation.vector.y += if i % 2 == 0 { 0.05 } else { 0.0 };
        let r = command(ctl, Command::MoveLinear { pose: PoseMsg::from_pose(&target), speed_mm_s: 100.0 }).await;
        assert!(r.ok, "line {i}: {r:?}");
        wait(st, 2.0, |s| s["group"] == "moving" || s["latched"].is_object()).await;
        let s = wait(st, 5.0, |s| s["group"] != "moving").await;
        assert_eq!(s["group"], "standby", "line {i} ended with {}", s["latched"]);
    }
}
