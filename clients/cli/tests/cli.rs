//! The `zenarm` command line as a user runs it: every README command, and the
//! clearest error of each command.
//!
//! Over 500 lines: one test per README command family, each as a user types it; they share
//! the `zenarm up` fixture.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code: a failed expectation is a failed test

use std::process::{Command, Output};

mod common;
use common::{Killed, python, stderr, stdout, zenarm};

/// Every `cargo run --release -p zenarm -- …` line of the README runs and succeeds.
#[test]
fn readme_commands_run() {
    let readme = include_str!("../../../README.md");
    // The main job is `up --demo`: `up_demo_draws_the_circle_through_remote_ik` runs it.
    assert!(readme.contains("cargo run --release -p zenarm -- up --demo\n"), "the README's main command changed");
    let mut n = 0;
    for line in readme.lines() {
        let Some(rest) = line.trim().strip_prefix("cargo run --release -p zenarm -- ") else { continue };
        let cmd = rest.split('#').next().unwrap_or("").trim();
        let cmd = cmd.split('>').next().unwrap_or("").trim(); // drop a shell redirection
        let mut args: Vec<&str> = cmd.split_whitespace().collect();
        if matches!(
            args.first(),
            Some(
                &"kinematics"
                    | &"up"
                    | &"controller"
                    | &"demo"
                    | &"bridge"
                    | &"netem"
                    | &"status"
                    | &"power"
                    | &"home"
                    | &"mode"
                    | &"reset"
                    | &"estop"
                    | &"move-j"
                    | &"move-l"
                    | &"stop"
                    | &"jog"
                    | &"record"
                    | &"replay"
                    | &"recover"
                    | &"pendant"
                    | &"safety-io"
                    | &"router"
                    | &"cell"
                    | &"io"
                    | &"certs"
            )
        ) || (args.first() == Some(&"run") && !args.contains(&"--offline"))
        {
            // Nodes run until Ctrl-C and demos need them: `kinematics_node_process_answers_over_zenoh`,
            // `up_serves_state_and_kinematics`, `up_demo_draws_the_circle_through_remote_ik` and
            // `secure_deployment_runs_as_separate_processes` run them (`run` without
            // `--offline`: `programs_are_checked_offline_and_run_against_up`; recordings:
            // `recordings_are_read_by_an_independent_reader_survive_sigkill_and_replay`; the pendant:
            // `clients/cli/tests/pendant.rs`; the safety I/O:
            // `a_safety_io_process_is_the_heartbeat_and_its_death_stops_the_robot`; the router
            // and the cell: `clients/cli/tests/replicas.rs`, `clients/cli/tests/cell.rs`; `io`, which
            // needs a running `up`: `robot_commands_drive_the_robot_and_say_what_to_do_next`;
            // `certs`, which writes files: `secure_deployment_over_tls_refuses_a_session_without_the_ca`).
            n += 1;
            continue;
        }
        let sim = args.first() == Some(&"sim");
        if sim {
            args.push("--json"); // the main job: check its result too
        }
        let o = zenarm(&args);
        assert!(o.status.success(), "README command `{cmd}` failed: {}", stderr(&o));
        assert!(!o.stdout.is_empty(), "README command `{cmd}` printed nothing");
        if sim {
            let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("sim --json prints JSON");
            let err = v["radius_error_max_mm"].as_f64().expect("radius error");
            assert!(err <= 0.5, "the thesis circle was drawn with radius error {err} mm");
            assert!(v["samples"].as_u64().expect("samples") > 5_000, "{v}");
        }
        n += 1;
    }
    assert!(n >= 6, "expected the README to show at least 6 zenarm commands, found {n}");
}

#[test]
fn fk_prints_the_thesis_zero_pose() {
    let o = zenarm(&["fk", "0", "0", "0", "0", "0", "0", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    let p = v["position_mm"].as_array().expect("position");
    let p: Vec<f64> = p.iter().map(|x| x.as_f64().expect("number")).collect();
    assert!((p[0]).abs() < 1e-9 && (p[1] - 49.0).abs() < 1e-9 && (p[2] - 941.0).abs() < 1e-9, "{p:?}");
    let kinds = v["singularities"]["kinds"].as_array().expect("kinds");
    assert_eq!(kinds.len(), 3, "zero pose is wrist, elbow and shoulder singular");
}

#[test]
fn fk_agrees_across_model_sources() {
    let args = ["10", "20", "30", "40", "50", "60", "--json"];
    let pos = |extra: &[&str]| {
        let mut a = vec!["fk"];
        a.extend_from_slice(extra);
        a.extend_from_slice(&args);
        let o = zenarm(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
        v["position_mm"].as_array().expect("position").iter().map(|x| x.as_f64().expect("f64")).collect::<Vec<_>>()
    };
    let preset = pos(&[]);
    for extra in [&["--urdf", "models/rx60.urdf"][..], &["--model", "models/rx60.toml"][..]] {
        let other = pos(extra);
        for (a, b) in preset.iter().zip(&other) {
            assert!((a - b).abs() < 1e-9, "{extra:?}: {preset:?} vs {other:?}");
        }
    }
}

#[test]
fn errors_say_what_is_wrong() {
    let o = zenarm(&["fk", "0", "0", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("has 6 joints but 3 values"), "{}", stderr(&o));

    let o = zenarm(&["fk", "--robot", "ur5", "0", "0", "0", "0", "0", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("unknown robot `ur5`") && stderr(&o).contains("zenarm robots"), "{}", stderr(&o));

    let o = zenarm(&["fk", "0", "0", "0", "0", "0", "NaN"]);
    assert!(!o.status.success(), "NaN must be refused: {}", stdout(&o));

    let o = zenarm(&["fk", "--model", "no/such/file.toml", "0", "0", "0", "0", "0", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no/such/file.toml"), "{}", stderr(&o));

    let o = zenarm(&["workspace", "--robot", "rx60", "1"]);
    assert!(!o.status.success());

    // A NaN or an infinity would reach the controller as JSON null ("not given"): every
    // number is refused where it is typed, naming the argument, before anything is sent
    // (the port below has no controller: the refusal must come first).
    let none = ["--connect", "tcp/127.0.0.1:9"];
    let cases: &[&[&str]] = &[
        &["move-j", "0", "30", "90", "0", "45", "0", "--speed", "nan"],
        &["move-j", "nan", "30", "90", "0", "45", "0"],
        &["move-l", "400", "0", "400", "inf", "0", "0"],
        &["jog", "x+", "--speed-mm-s", "inf"],
        &["record", "/nonexistent/r.mcap", "--seconds", "NaN"],
        &["ik", "400", "0", "400", "0", "0", "0", "--current", "0,nan,0,0,0,0"],
    ];
    for args in cases {
        let args: Vec<&str> = args.iter().chain(if args[0] == "ik" { &[][..] } else { &none[..] }).copied().collect();
        let o = zenarm(&args);
        assert_eq!(o.status.code(), Some(2), "`zenarm {}`: {}", args.join(" "), stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("is not a finite number") && e.contains("invalid value"), "`{}`: {e}", args.join(" "));
    }
    let o = zenarm(&["netem", "tcp", "--listen", "127.0.0.1:0", "--upstream", "127.0.0.1:9", "--delay-ms", "1e300"]);
    assert!(stderr(&o).contains("--delay-ms must be in [0, 3600000] ms"), "{}", stderr(&o));
}

#[test]
fn workspace_classifies_points() {
    let o = zenarm(&["workspace", "374", "49", "320"]);
    assert!(stdout(&o).contains("is inside"), "{}", stdout(&o));
    let o = zenarm(&["workspace", "2000", "0", "341", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    assert_eq!(v["region"], "outside");
    assert!(v["distance_mm"].as_f64().expect("distance") > 1000.0);
    let o = zenarm(&["workspace", "0", "49", "941"]);
    assert!(stdout(&o).contains("outer sphere") && stdout(&o).contains("inner cylinder"), "{}", stdout(&o));
}

#[test]
fn model_round_trips_through_a_file() {
    let o = zenarm(&["model", "--robot", "puma560"]);
    assert!(o.status.success());
    let dir = std::env::temp_dir().join(format!("zenarm-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("puma.toml");
    std::fs::write(&path, &o.stdout).expect("write");
    let a = zenarm(&["fk", "--robot", "puma560", "1", "2", "3", "4", "5", "6", "--json"]);
    let b = zenarm(&["fk", "--model", path.to_str().expect("utf-8 path"), "1", "2", "3", "4", "5", "6", "--json"]);
    let pa: serde_json::Value = serde_json::from_str(&stdout(&a)).expect("JSON");
    let pb: serde_json::Value = serde_json::from_str(&stdout(&b)).expect("JSON");
    for i in 0..3 {
        let (x, y) = (pa["position_mm"][i].as_f64().expect("f64"), pb["position_mm"][i].as_f64().expect("f64"));
        assert!((x - y).abs() < 1e-9);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ik_returns_all_solutions_and_round_trips_fk() {
    let o = zenarm(&["fk", "10", "20", "30", "40", "50", "60", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    let p: Vec<String> = (0..3).map(|i| v["position_mm"][i].as_f64().expect("f64").to_string()).collect();
    let a: Vec<String> = (0..3).map(|i| v["rpy_deg"][i].as_f64().expect("f64").to_string()).collect();
    let args = ["ik", &p[0], &p[1], &p[2], &a[0], &a[1], &a[2], "--current", "10,20,30,40,50,60", "--json"];
    let o = zenarm(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    assert_eq!(r["status"], "exact");
    assert_eq!(r["solutions"].as_array().expect("array").len(), 8);
    let chosen = r["chosen"].as_u64().expect("chosen") as usize;
    let q = r["solutions"][chosen]["joints_deg"].as_array().expect("joints");
    for (got, want) in q.iter().zip([10.0, 20.0, 30.0, 40.0, 50.0, 60.0]) {
        assert!((got.as_f64().expect("f64") - want).abs() < 1e-6, "{q:?}");
    }
    // Far outside: a clear error that says what to try.
    let o = zenarm(&["ik", "2000", "0", "0", "0", "0", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("outside the workspace") && stderr(&o).contains("--nearest"), "{}", stderr(&o));
    let o = zenarm(&["ik", "2000", "0", "0", "0", "0", "0", "--nearest", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("approximate"));
}

/// Negative numbers in exponent form are values, not flags (`-1.5e-05` used to need `--`).
#[test]
fn negative_numbers_in_exponent_form_need_no_double_dash() {
    let plain = zenarm(&["fk", "--rad", "--json", "--", "1e-5", "-1.5e-05", "0", "0", "0", "0"]);
    let bare = zenarm(&["fk", "--rad", "--json", "1e-5", "-1.5e-05", "0", "0", "0", "0"]);
    assert!(bare.status.success(), "{}", stderr(&bare));
    assert_eq!(stdout(&plain), stdout(&bare));
    let o = zenarm(&["ik", "400", "0", "400", "0", "90", "-1.0E-3"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// One exit-code rule for every solver: a pose that is not reached fails.
#[test]
fn an_unreachable_pose_fails_with_either_solver() {
    for solver in ["analytic", "jacobian"] {
        let o = zenarm(&["ik", "--solver", solver, "2000", "0", "0", "0", "0", "0"]);
        assert_eq!(o.status.code(), Some(1), "{solver}: {}{}", stdout(&o), stderr(&o));
        let o = zenarm(&["ik", "--solver", solver, "2000", "0", "0", "0", "0", "0", "--nearest"]);
        if solver == "analytic" {
            assert!(o.status.success(), "{solver} --nearest: {}", stderr(&o));
        }
        let o = zenarm(&["ik", "--solver", solver, "400", "0", "400", "0", "90", "0"]);
        assert!(o.status.success(), "{solver}: {}", stderr(&o));
    }
}

/// A `[tool]` in a model file: `fk` prints the TCP (and the flange), `ik` solves for it.
#[test]
fn a_tool_in_the_model_file_is_printed_and_solved_for() {
    let o = zenarm(&["model"]);
    let text = stdout(&o);
    let (head, tail) = text.split_once("[tool]").expect("a [tool] section");
    let tail = tail.replacen("0.0,\n    0.0,\n    0.0,\n]", "0.0,\n    0.0,\n    0.1,\n]", 1);
    assert_ne!(tail, text.split_once("[tool]").expect("tool").1, "the tool's xyz_m was edited");
    let dir = std::env::temp_dir().join(format!("zenarm-cli-tool-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("rx60-tool.toml");
    std::fs::write(&path, format!("{head}[tool]{tail}")).expect("write");
    let model = path.to_str().expect("utf-8 path");
    let fk = |extra: &[&str]| {
        let mut a = vec!["fk", "--json"];
        a.extend_from_slice(extra);
        a.extend_from_slice(&["0", "0", "0", "0", "0", "0"]);
        let o = zenarm(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str::<serde_json::Value>(&stdout(&o)).expect("JSON")
    };
    let with = fk(&["--model", model]);
    let without = fk(&[]);
    assert_eq!(with["frame"], "tcp");
    assert_eq!(without["frame"], "flange");
    // Upright at zero: the TCP 100 mm above the flange (941 mm), which is still given.
    assert!((with["position_mm"][2].as_f64().expect("z") - 1041.0).abs() < 1e-9, "{with}");
    assert!((with["flange_mm"][2].as_f64().expect("z") - 941.0).abs() < 1e-9, "{with}");
    // ik of the TCP pose gives back joints whose TCP is that pose.
    let q = ["10", "20", "30", "40", "50", "60"];
    let mut a = vec!["fk", "--json", "--model", model];
    a.extend_from_slice(&q);
    let v: serde_json::Value = serde_json::from_str(&stdout(&zenarm(&a))).expect("JSON");
    let num = |k: &str, i: usize| v[k][i].as_f64().expect("f64").to_string();
    let pose = [
        num("position_mm", 0),
        num("position_mm", 1),
        num("position_mm", 2),
        num("rpy_deg", 0),
        num("rpy_deg", 1),
        num("rpy_deg", 2),
    ];
    let mut a = vec!["ik", "--json", "--model", model, "--current", "10,20,30,40,50,60", "--"];
    a.extend(pose.iter().map(String::as_str));
    let o = zenarm(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    let chosen = r["chosen"].as_u64().expect("chosen") as usize;
    for (got, want) in r["solutions"][chosen]["joints_deg"].as_array().expect("joints").iter().zip(q) {
        let want: f64 = want.parse().expect("number");
        assert!((got.as_f64().expect("f64") - want).abs() < 1e-6, "{r}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `zenarm kinematics` as a separate process, asked over zenoh on loopback.
#[test]
fn kinematics_node_process_answers_over_zenoh() {
    use zenarm_wire::codec::{decode, encode};
    use zenarm_wire::keys::{KinService, kin};
    use zenarm_wire::msg::*;
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["kinematics", "--solver", "jacobian", "--listen", &endpoint])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn the node");
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    let result = rt.block_on(async {
        let cfg = zenarm_nodes::net::NetConfig::connect_to(endpoint.clone()).to_zenoh().expect("config");
        // The node needs a moment to listen: retry opening the session.
        let mut session = None;
        for _ in 0..100 {
            if let Ok(s) = zenoh::open(cfg.clone()).await {
                session = Some(s);
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        let s = session.expect("connected to the node");
        let m = zenarm_kinematics::model::presets::rx60();
        let q = vec![0.3, 0.4, 1.1, 0.2, 0.7, -0.1];
        let req = IkRequest {
            v: VERSION,
            pose: PoseMsg::from_pose(&m.fk(&q).expect("fk")),
            current: q.iter().map(|v| v + 0.01).collect(),
            options: IkOptionsMsg::default(),
        };
        for _ in 0..100 {
            let replies = s
                .get(kin("rx60", "jacobian", KinService::Ik))
                .payload(encode(&req).expect("encode"))
                .timeout(std::time::Duration::from_secs(2))
                .await
                .expect("get");
            if let Ok(r) = replies.recv_async().await {
                let bytes = r.result().expect("ok reply").payload().to_bytes().into_owned();
                return decode::<IkReply>(&bytes).expect("an IkReply");
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        panic!("no reply from the node");
    });
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(result.solver, "jacobian");
    assert_eq!(result.status, IkStatusMsg::Exact);
}

/// `zenarm controller --no-sim-safety-io` with `zenarm safety-io` as a process of its own:
/// before it publishes, the inputs count as silent and power on is refused; with it the
/// robot powers on; when it is killed the robot stops (`safety-io-silent`).
#[test]
fn a_safety_io_process_is_the_heartbeat_and_its_death_stops_the_robot() {
    use std::time::Duration;
    use zenarm_wire::msg::*;
    let _turn = common::one_controller_at_a_time();
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let spawn = |args: &[&str]| {
        Killed(
            std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(args)
                .stdout(std::process::Stdio::null())
                .spawn()
                .expect("spawn"),
        )
    };
    let _controller = spawn(&["controller", "--no-sim-safety-io", "--no-realtime", "--listen", &endpoint]);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let cfg = zenarm_nodes::net::NetConfig::connect_to(endpoint.clone()).to_zenoh().expect("config");
        let mut session = None;
        for _ in 0..100 {
            if let Ok(s) = zenoh::open(cfg.clone()).await {
                session = Some(s);
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let s = session.expect("connected to the controller");
        let st = zenarm_client::StateWatch::new(&s, "rx60").await.expect("state");
        let first = st.first(Duration::from_secs(10)).await.expect("a state message");
        assert!(first.safety.io_silent, "no safety I/O runs yet: {:?}", first.safety);
        let ctl = zenarm_client::Control::acquire(&s, "rx60", "test", 1000.0).await.expect("control");
        let r = ctl.command(Command::Power { on: true }).await.expect("an answer");
        assert!(
            !r.ok && r.message.as_deref().unwrap_or("").contains("silent"),
            "power on without safety inputs: {r:?}"
        );

        let mut io = spawn(&["safety-io", "--connect", &endpoint]);
        st.wait_for(Duration::from_secs(10), |m| !m.safety.io_silent).await.expect("the safety I/O heard");
        ctl.must(Command::Power { on: true }).await.expect("power on");
        st.wait_for(Duration::from_secs(5), |m| m.state.group == GroupStateMsg::Standby).await.expect("standby");

        let _ = io.0.kill();
        let _ = io.0.wait();
        let m = st
            .wait_for(Duration::from_secs(3), |m| {
                m.state.latched.as_ref().is_some_and(|l| l.cause == "safety-io-silent")
            })
            .await
            .expect("the robot stopped for the silent safety inputs");
        assert!(m.safety.io_silent, "{:?}", m.safety);
        let r = ctl.command(Command::Reset).await.expect("an answer");
        assert!(!r.ok, "a reset while the safety inputs are silent: {r:?}");
    });
}

/// `zenarm up` as a process: the controller publishes state and both solvers answer.
#[test]
fn up_serves_state_and_kinematics() {
    let _turn = common::one_controller_at_a_time();
    use zenarm_wire::codec::{decode, encode};
    use zenarm_wire::keys::{KinService, kin, state};
    use zenarm_wire::msg::*;
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["up", "--no-realtime", "--no-pendant", "--listen", &endpoint, "--udp-listen", "127.0.0.1:0"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn zenarm up");
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    let (st, solvers) = rt.block_on(async {
        let cfg = zenarm_nodes::net::NetConfig::connect_to(endpoint.clone()).to_zenoh().expect("config");
        let s = zenoh::open(cfg).await.expect("session");
        let sub = s.declare_subscriber(state("rx60")).await.expect("subscriber");
        let st = tokio::time::timeout(std::time::Duration::from_secs(10), async {
            loop {
                if let Ok(m) = sub.recv_async().await {
                    if let Ok(m) = decode::<StateMsg>(&m.payload().to_bytes()) {
                        return m;
                    }
                }
            }
        })
        .await
        .expect("a state message");
        let req = FkRequest { v: VERSION, joints: vec![0.0; 6] };
        let mut names = Vec::new();
        let replies = s
            .get(kin("rx60", "*", KinService::Fk))
            .payload(encode(&req).expect("encode"))
            .target(zenoh::query::QueryTarget::All)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(std::time::Duration::from_secs(3))
            .await
            .expect("get");
        while let Ok(r) = replies.recv_async().await {
            if let Ok(sample) = r.result() {
                names.push(decode::<FkReply>(&sample.payload().to_bytes()).expect("FkReply").solver);
            }
        }
        names.sort();
        (st, names)
    });
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(st.state.group, GroupStateMsg::Disabled);
    assert_eq!(solvers, ["analytic", "jacobian"]);
}

/// `zenarm up` on a free loopback port (killed when dropped), with commands against it.
struct Up {
    _child: Killed,
    ep: String,
}

impl Up {
    /// Starts it with `extra` arguments and waits (bounded) until it answers.
    fn start(extra: &[&str]) -> Self {
        let port = zenarm_nodes::net::free_loopback_port().expect("port");
        let ep = format!("tcp/127.0.0.1:{port}");
        let mut args = vec!["up", "--no-realtime", "--no-pendant", "--listen", &ep];
        args.extend(extra);
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("spawn zenarm up");
        let up = Up { _child: Killed(child), ep };
        assert!((0..50).any(|_| up.z(&["status", "--once"]).status.success()), "zenarm up did not come up");
        up
    }

    /// Ctrl-C (SIGINT) and wait for it to end, at most 10 s; whether it ended by itself.
    fn interrupt(&mut self) -> bool {
        let pid = self._child.0.id().to_string();
        let _ = Command::new("kill").args(["-INT", &pid]).status();
        for _ in 0..100 {
            if let Ok(Some(status)) = self._child.0.try_wait() {
                return status.success();
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        false
    }

    /// `zenarm <args> --connect <its endpoint>`.
    fn z(&self, args: &[&str]) -> Output {
        let mut a = args.to_vec();
        a.extend(["--connect", &self.ep]);
        zenarm(&a)
    }
}

fn radius_error(out: &str) -> f64 {
    let line = out.lines().find(|l| l.contains("radius_error_max_mm")).unwrap_or_else(|| panic!("no result in {out}"));
    let v: serde_json::Value = serde_json::from_str(line).expect("JSON result");
    v["radius_error_max_mm"].as_f64().expect("a number")
}

/// The README's main command: `zenarm up --demo` starts every node and draws the thesis's
/// circle through zenoh with the IK on the kinematics node.
#[test]
fn up_demo_draws_the_circle_through_remote_ik() {
    let _turn = common::one_controller_at_a_time();
    let seen = up_demo_output(&["--udp-listen", "127.0.0.1:0", "--pendant-addr", "127.0.0.1:0"]);
    // Two circles: over zenoh with remote IK, then the legacy UDP client through the bridge.
    let results = circle_errors(&seen);
    assert_eq!(results.len(), 2, "{seen}");
    for err in results {
        assert!(err <= 0.5, "radius error {err} mm");
    }
    // It says where the pendant is, on loopback.
    assert!(seen.lines().any(|l| l.trim_start().starts_with("pendant: http://127.0.0.1:")), "{seen}");
}

/// `zenarm up --demo --no-realtime` on a free loopback port with `extra` arguments: what it
/// prints until it says it is still serving (the process is killed afterwards).
fn up_demo_output(extra: &[&str]) -> String {
    use std::io::{BufRead, BufReader};
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["up", "--demo", "--no-realtime", "--listen", &endpoint];
    args.extend_from_slice(extra);
    let mut child = Killed(
        std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("spawn zenarm up --demo"),
    );
    let out = child.0.stdout.take().expect("stdout");
    let mut seen = String::new();
    for line in BufReader::new(out).lines() {
        let line = line.expect("a line");
        seen.push_str(&line);
        seen.push('\n');
        if line.starts_with("still serving") {
            break;
        }
    }
    seen
}

/// The radius errors (mm) of the `circle done` lines (an unparsable one fails the test).
fn circle_errors(seen: &str) -> Vec<f64> {
    seen.lines()
        .filter(|l| l.starts_with("circle done"))
        .map(|line| {
            line.split("radius error max ")
                .nth(1)
                .and_then(|r| r.split(' ').next())
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("unparsable: {line}"))
        })
        .collect()
}

/// `zenarm up --robot <preset> --demo` drives other arms in simulation: an OPW arm with a
/// shoulder radius (KUKA), a three-parallel-axes arm (UR5e) and the Puma 560 each draw the
/// circle through remote IK within the RX60's bound. (The eight presets besides the RX60 were run by hand:
/// radius error 0.023–0.027 mm; three here to keep CI short.)
#[test]
fn up_drives_other_arms_through_the_circle() {
    for robot in ["kr6r700", "ur5e", "puma560"] {
        let _turn = common::one_controller_at_a_time();
        let seen = up_demo_output(&["--robot", robot, "--no-pendant"]);
        let name = zenarm_kinematics::model::presets::by_name(robot).expect("preset").name().to_string();
        assert!(seen.contains(&format!("simulated {name}")), "{seen}");
        assert!(seen.contains("no legacy UDP bridge"), "the bridge is the RX60's: {seen}");
        let errs = circle_errors(&seen);
        assert_eq!(errs.len(), 1, "{robot}: {seen}");
        assert!(errs[0] <= 0.5, "{robot}: radius error {} mm", errs[0]);
    }
}

/// The secure deployment as three processes: `zenarm controller` under the shipped secure
/// configuration, `zenarm kinematics` authenticated as `kinematics`, and the circle demo as
/// `operator` — plus an unauthenticated demo, which cannot take control.
#[test]
fn secure_deployment_runs_as_separate_processes() {
    let _turn = common::one_controller_at_a_time();
    let dir = std::env::temp_dir().join(format!("zenarm-secure-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let secure = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/secure");
    let (port, public) = (
        zenarm_nodes::net::free_loopback_port().expect("port"),
        zenarm_nodes::net::free_loopback_port().expect("port"),
    );
    let dict = secure.join("users.txt");
    let write = |name: &str| {
        let text = std::fs::read_to_string(secure.join(name)).expect("shipped config");
        let text = text
            .replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{port}"))
            .replace("\"config/secure/users.txt\"", &serde_json::to_string(&dict).expect("path"));
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write config");
        p
    };
    let (ctl, kin, op) = (write("controller.json5"), write("kinematics.json5"), write("operator.json5"));
    let spawn = |args: &[&str]| {
        Killed(
            std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(args)
                .stdout(std::process::Stdio::null())
                .spawn()
                .expect("spawn"),
        )
    };
    let public_ep = format!("tcp/127.0.0.1:{public}");
    let _controller = spawn(&[
        "controller",
        "--no-realtime",
        "--zenoh-config",
        ctl.to_str().expect("utf-8"),
        "--public-listen",
        &public_ep,
    ]);
    std::thread::sleep(std::time::Duration::from_millis(500));
    let _kinematics = spawn(&["kinematics", "--solver", "analytic", "--zenoh-config", kin.to_str().expect("utf-8")]);
    std::thread::sleep(std::time::Duration::from_millis(1000));
    // Without credentials, on the public endpoint: state is there, control is not.
    let o = zenarm(&["demo", "circle", "--connect", &public_ep, "--json"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no controller answered"), "{}", stderr(&o));
    let o = zenarm(&["demo", "circle", "--zenoh-config", op.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = radius_error(&stdout(&o));
    assert!(err <= 0.5, "radius error {err} mm");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 27: the secure deployment over TLS with mutual authentication — `zenarm certs`
/// writes a CA of its own and the certificates; the controller and the kinematics node
/// listen and connect with `--tls <dir> --mtls`; an operator with them draws the circle; a
/// session without the CA (plain TCP, another deployment's CA, or the CA without a client
/// certificate) is refused.
#[test]
fn secure_deployment_over_tls_refuses_a_session_without_the_ca() {
    let _turn = common::one_controller_at_a_time();
    let dir = std::env::temp_dir().join(format!("zenarm-tls-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let certs = dir.join("certs");
    let other = dir.join("other");
    let ca_only = dir.join("ca-only");
    for d in [&certs, &other] {
        let o = zenarm(&["certs", d.to_str().unwrap(), "--host", "127.0.0.1"]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    std::fs::create_dir_all(&ca_only).unwrap();
    std::fs::copy(certs.join("ca.pem"), ca_only.join("ca.pem")).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(certs.join("server.key")).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "a private key readable by others: {mode:o}");
    }
    let secure = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/secure");
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let dict = secure.join("users.txt");
    let write = |name: &str| {
        let text = std::fs::read_to_string(secure.join(name)).expect("shipped config");
        let text = text
            .replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{port}"))
            .replace("\"config/secure/users.txt\"", &serde_json::to_string(&dict).expect("path"));
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write config");
        p.to_str().unwrap().to_string()
    };
    let (ctl, kin, op) = (write("controller.json5"), write("kinematics.json5"), write("operator.json5"));
    let c = certs.to_str().unwrap();
    let spawn = |args: &[&str]| {
        Killed(
            std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(args)
                .stdout(std::process::Stdio::null())
                .spawn()
                .expect("spawn"),
        )
    };
    let _controller = spawn(&["controller", "--no-realtime", "--zenoh-config", &ctl, "--tls", c, "--mtls"]);
    std::thread::sleep(std::time::Duration::from_millis(800));
    let _kinematics = spawn(&["kinematics", "--solver", "analytic", "--zenoh-config", &kin, "--tls", c, "--mtls"]);
    std::thread::sleep(std::time::Duration::from_millis(1200));
    let o = zenarm(&["demo", "circle", "--zenoh-config", &op, "--tls", c, "--mtls", "--json"]);
    assert!(o.status.success(), "over TLS: {}", stderr(&o));
    let err = radius_error(&stdout(&o));
    assert!(err <= 0.5, "radius error {err} mm");
    for (what, extra) in [
        ("plain TCP", vec![]),
        ("another deployment's CA", vec!["--tls", other.to_str().unwrap(), "--mtls"]),
        ("the CA but no client certificate", vec!["--tls", ca_only.to_str().unwrap()]),
    ] {
        let mut args = vec!["status", "--once", "--zenoh-config", op.as_str()];
        args.extend(extra);
        let o = zenarm(&args);
        assert!(!o.status.success(), "{what}: a session was let in: {}", stdout(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue "legacy bridge": the thesis's circle as its UDP client, against `zenarm up`.
#[test]
fn legacy_circle_demo_runs_against_up() {
    let _turn = common::one_controller_at_a_time();
    use std::io::{BufRead, BufReader};
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut child = Killed(
        std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["up", "--no-realtime", "--no-pendant", "--listen", &endpoint, "--udp-listen", "127.0.0.1:0"])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("spawn zenarm up"),
    );
    let out = child.0.stdout.take().expect("stdout");
    let mut lines = BufReader::new(out).lines();
    let mut udp = None;
    for line in lines.by_ref() {
        let line = line.expect("a line");
        if let Some(rest) = line.trim().strip_prefix("legacy UDP bridge on ") {
            udp = rest.split(' ').next().map(str::to_string);
            break;
        }
    }
    // Keep reading what `up` prints after (a closed pipe would end it).
    std::thread::spawn(move || for _ in lines {});
    let udp = udp.expect("zenarm up prints the bridge's address");
    let o = zenarm(&["demo", "legacy-circle", "--udp", &udp, "--connect", &endpoint, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = radius_error(&stdout(&o));
    assert!(err <= 0.5, "radius error {err} mm");
}

/// `zenarm netem`: a TCP echo behind the proxy answers 2 × the one-way delay later; a
/// non-loopback address is refused with a message.
#[test]
fn netem_delays_traffic_and_refuses_other_addresses() {
    use std::io::{Read, Write};
    let echo = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let upstream = echo.local_addr().expect("addr");
    std::thread::spawn(move || {
        if let Ok((mut s, _)) = echo.accept() {
            let mut b = [0u8; 64];
            while let Ok(n) = s.read(&mut b) {
                if n == 0 || s.write_all(&b[..n]).is_err() {
                    break;
                }
            }
        }
    });
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let listen = format!("127.0.0.1:{port}");
    let _proxy = Killed(
        std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["netem", "tcp", "--listen", &listen, "--upstream", &upstream.to_string(), "--delay-ms", "20"])
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("spawn netem"),
    );
    let mut s = None;
    for _ in 0..100 {
        if let Ok(c) = std::net::TcpStream::connect(&listen) {
            s = Some(c);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let mut s = s.expect("connected to the proxy");
    let mut rtts = Vec::new();
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        s.write_all(b"ping").expect("write");
        let mut b = [0u8; 4];
        s.read_exact(&mut b).expect("echo");
        rtts.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    rtts.sort_by(|a, b| a.total_cmp(b));
    assert!(rtts[2] >= 40.0 && rtts[2] < 80.0, "round trip {:.1} ms through a 20 ms link", rtts[2]);
    let o = zenarm(&["netem", "udp", "--listen", "0.0.0.0:7000", "--upstream", "127.0.0.1:7001"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("loopback endpoints only"), "{}", stderr(&o));
}

/// The robot commands against `zenarm up`: each one's happy path and its clearest error.
#[test]
fn robot_commands_drive_the_robot_and_say_what_to_do_next() {
    let _turn = common::one_controller_at_a_time();
    let up = Up::start(&["--udp-listen", "127.0.0.1:0"]);
    let ep = up.ep.clone();
    let z = |args: &[&str]| up.z(args);
    let ok = |args: &[&str]| {
        let o = z(args);
        assert!(o.status.success(), "`zenarm {}` failed: {}", args.join(" "), stderr(&o));
        stdout(&o)
    };
    let state = || -> serde_json::Value { serde_json::from_str(ok(&["status", "--json"]).trim()).expect("JSON state") };
    assert!(ok(&["status", "--once"]).contains("disabled"));
    // Not homed yet: the error says what to do next.
    let o = z(&["move-j", "0", "30", "90", "0", "45", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("power on and home first (`zenarm power on`, then `zenarm home`)"), "{}", stderr(&o));
    assert!(ok(&["status", "--once"]).contains("TCP unknown until homed"));
    assert!(ok(&["power", "on"]).contains("next: `zenarm home`"));
    let o = z(&["move-j", "0", "30", "90", "0", "45", "0"]);
    assert!(stderr(&o).contains("not homed; run `zenarm home`"), "powered, not homed: {}", stderr(&o));
    ok(&["home"]);
    assert!(
        ok(&["status", "--once"]).contains("TCP ( 413.5   49.0  437.1) mm"),
        "the TCP of the start pose once homed"
    );
    ok(&["mode", "t1"]);
    assert!(ok(&["move-j", "10", "30", "90", "0", "45", "0", "--speed", "0.8"]).starts_with("done"));
    let s = state();
    let q1 = s["state"]["joints"][0].as_f64().expect("joint 1").to_degrees();
    assert!((q1 - 10.0).abs() < 0.1, "joint 1 at {q1}°");
    assert!(ok(&["move-l", "400", "0", "350", "180", "0", "0", "--speed-mm-s", "150"]).starts_with("done"));
    let tcp: Vec<f64> = state()["state"]["tcp_m"].as_array().expect("tcp").iter().filter_map(|v| v.as_f64()).collect();
    assert!((tcp[0] - 0.4).abs() < 1e-3 && tcp[1].abs() < 1e-3 && (tcp[2] - 0.35).abs() < 1e-3, "{tcp:?}");
    // Jogging: 50 mm/s for 1 s is 50 mm; asked for 1000 mm/s in T1, the controller caps it
    // at 240 mm/s; into the edge of reach the arm waits there, no stop latched.
    let tcp_now = || -> Vec<f64> {
        state()["state"]["tcp_m"].as_array().expect("tcp").iter().filter_map(|v| v.as_f64()).collect()
    };
    let before = tcp_now();
    assert!(ok(&["jog", "y+", "--speed-mm-s", "50", "--seconds", "1"]).contains("jogged"));
    let after = tcp_now();
    let dy = (after[1] - before[1]) * 1e3;
    assert!((dy - 50.0).abs() < 2.0 && (after[0] - before[0]).abs() < 1e-3, "jogged {dy} mm");
    let t = std::time::Instant::now();
    assert!(ok(&["jog", "z-", "--speed-mm-s", "1000", "--seconds", "0.5"]).contains("jogged"));
    let took = t.elapsed().as_secs_f64();
    let dz = (after[2] - tcp_now()[2]) * 1e3;
    // Not faster than the T1 cap over the time the jog command ran (its 0.5 s, the stop and
    // the process around it): at 1000 mm/s it would have gone 500 mm in the 0.5 s alone.
    assert!(dz > 100.0 && dz <= 250.0 * took + 2.0, "T1 cap: {dz} mm while `jog` ran {took:.2} s");
    assert!(ok(&["jog", "x+", "--speed-mm-s", "240", "--seconds", "3"]).contains("jogged"));
    let s = state();
    assert!(s["state"]["latched"].is_null(), "waits at the edge of reach: {s}");
    let o = z(&["jog", "q+"]);
    assert!(!o.status.success() && stderr(&o).contains("an axis is x+"), "{}", stderr(&o));
    ok(&["move-l", "400", "0", "350", "180", "0", "0", "--speed-mm-s", "150"]);
    // An unreachable target is refused before anything moves.
    let o = z(&["move-l", "2000", "0", "350", "180", "0", "0"]);
    assert!(!o.status.success());
    // Said with the target and by how much: the RX60 reaches less than 1 m from its base.
    let e = stderr(&o);
    let by: f64 = e
        .split_once("the target (2000.0, 0.0, 350.0) mm is out of reach (by ")
        .and_then(|(_, rest)| rest.split_once(" mm)"))
        .and_then(|(n, _)| n.parse().ok())
        .unwrap_or_else(|| panic!("where and by how much: {e}"));
    assert!(by > 1000.0 && by < 2000.0, "{e}");
    // Single point of control: while one invocation moves the robot, another is refused
    // (and told who holds it); `stop` works for anyone.
    let mut mover = Killed(
        std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
            .args(["move-j", "-60", "30", "90", "0", "45", "0", "--speed", "0.05", "--connect", &ep])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn move-j"),
    );
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let o = z(&["power", "off"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("controlled by zenarm-cli"), "{}", stderr(&o));
    assert!(ok(&["stop"]).contains("stopped"));
    let _ = mover.0.wait();
    // Emergency stop: the robot stops, says why, and needs release + reset.
    assert!(ok(&["estop"]).contains("zenarm reset"));
    assert!(ok(&["status", "--once"]).contains("STOPPED: emergency-stop"));
    let o = z(&["reset"]);
    assert!(!o.status.success(), "reset while the e-stop is pressed must be refused");
    ok(&["estop", "--release"]);
    ok(&["reset"]);
    assert!(ok(&["stop"]).contains("nothing is moving"));
    // The simulated panel: in T1 letting go of the enabling device stops the robot, and a
    // reset is refused until it is held again.
    let o = z(&["io"]);
    assert!(!o.status.success() && stderr(&o).contains("say what to set"), "{}", stderr(&o));
    ok(&["power", "on"]);
    assert!(ok(&["io", "--enabling", "released"]).contains("enabling Released, door closed"));
    let st = ok(&["status", "--once"]);
    assert!(st.contains("STOPPED: enabling-released"), "{st}");
    let o = z(&["reset"]);
    assert!(!o.status.success() && stderr(&o).contains("enabling device released is still active"), "{}", stderr(&o));
    ok(&["io", "--enabling", "enabled"]);
    ok(&["reset"]);
    assert!(ok(&["status", "--once"]).contains("standby"));
    assert!(ok(&["move-j", "0", "30", "90", "0", "45", "0", "--speed", "0.8"]).starts_with("done"));
    // No controller: a clear error.
    let other = format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().expect("port"));
    let o = zenarm(&["status", "--once", "--connect", &other]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("is `zenarm up` running"), "{}", stderr(&o));
}

#[test]
fn programs_are_checked_offline_and_run_against_up() {
    let _turn = common::one_controller_at_a_time();
    let dir = std::env::temp_dir().join(format!("zenarm-programs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../programs/thesis-examples.ngc");
    // Offline: the thesis's examples pass; a bad program is refused with file:line:col.
    let o = zenarm(&["run", "--check", "--offline", examples]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("the check passed — 11 segments"), "{}", stdout(&o));
    let bad = dir.join("bad.ngc");
    std::fs::write(&bad, "G92 X350 Y0 Z350\nG01 X0 Y0 Z0 F6000\nG01 X600\nG01 Q3=170\n").expect("write");
    let o = zenarm(&["run", "--check", "--offline", bad.to_str().expect("path")]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("bad.ngc:3:1: unreachable:"), "{e}");
    assert!(e.contains("bad.ngc:4:1: joint-limit:"), "{e}");
    assert!(e.contains("    3 | G01 X600"), "the line is shown: {e}");
    assert!(e.contains("2 problem(s)"), "{e}");
    let typo = dir.join("typo.ngc");
    std::fs::write(&typo, "G01 X10 Y0 Y0\n").expect("write");
    let o = zenarm(&["run", "--check", "--offline", typo.to_str().expect("path")]);
    assert!(stderr(&o).contains("typo.ngc:1:12: syntax: `Y` appears twice"), "{}", stderr(&o));
    // Every problem of a program, like a compiler: a syntax error does not hide the rest.
    let four = concat!(env!("CARGO_MANIFEST_DIR"), "/../../programs/four-problems.ngc");
    let four_found = |o: &std::process::Output| {
        let e = stderr(o);
        for (at, kind) in
            [(":5:32:", "syntax"), (":6:1:", "unreachable"), (":8:1:", "joint-limit"), (":11:1:", "workspace")]
        {
            assert!(e.contains(&format!("four-problems.ngc{at} {kind}:")), "{kind} at {at}: {e}");
        }
        assert!(e.contains("4 problem(s)"), "{e}");
        assert!(!e.contains("may only follow"), "four separate problems: {e}");
    };
    let o = zenarm(&["run", "--check", "--offline", four]);
    assert!(!o.status.success());
    four_found(&o);
    // An empty program is not a pass; a UTF-16 file (with its byte-order mark) is read; a
    // file in another encoding is refused with the place of its first stray byte.
    let empty = dir.join("empty.ngc");
    std::fs::write(&empty, "; nothing here\n").expect("write");
    let o = zenarm(&["run", "--check", "--offline", empty.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("empty.ngc:1:1: empty: the program has nothing to run"), "{}", stderr(&o));
    let utf16 = dir.join("utf16.ngc");
    let text = std::fs::read_to_string(examples).expect("examples");
    let mut bytes = vec![0xFF, 0xFE];
    bytes.extend(text.encode_utf16().flat_map(u16::to_le_bytes));
    std::fs::write(&utf16, bytes).expect("write");
    let o = zenarm(&["run", "--check", "--offline", utf16.to_str().expect("path")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("the check passed — 11 segments"), "{}", stdout(&o));
    let latin1 = dir.join("latin1.ngc");
    std::fs::write(&latin1, b"G90\nG01 X10 ; 10 \xB0C\n").expect("write");
    let o = zenarm(&["run", "--check", "--offline", latin1.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("latin1.ngc:2:14: the file is not UTF-8 text"), "{}", stderr(&o));

    // Against `zenarm up`: the controller checks from the robot's joints, then runs.
    let up = Up::start(&["--no-bridge"]);
    let z = |args: &[&str]| up.z(args);
    let o = z(&["run", bad.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("home the robot first"), "{}", stderr(&o));
    assert!(z(&["power", "on"]).status.success());
    assert!(z(&["home"]).status.success());
    let o = z(&["run", bad.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nothing moved"), "{}", stderr(&o));
    assert!(stderr(&o).contains("bad.ngc:3:1: unreachable:"), "{}", stderr(&o));
    let o = z(&["run", "--check", examples]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = z(&["run", "--check", four]);
    assert!(!o.status.success());
    four_found(&o);
    let square = dir.join("square.ngc");
    std::fs::write(&square, "G92 X350 Y0 Z350\nG101 X0 Y0 Z0\nF9000\nG01 X40\nY40\nX0\nY0\nM30\n").expect("write");
    let o = z(&["run", square.to_str().expect("path")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("square.ngc: done in"), "{out}");
    let dev: f64 = out
        .split("max path deviation ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("a deviation in the report");
    assert!(dev < 0.1, "{dev} mm");
    let o = z(&["run", "--json", square.to_str().expect("path")]);
    let end: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON");
    assert_eq!(end["state"], "done", "{end}");
    assert_eq!(end["segments"], 5);
    // p, r, a on a pipe (not a terminal) are commands too: `a` aborts the run.
    let slow = dir.join("slow.ngc");
    std::fs::write(&slow, "G92 X350 Y0 Z350\nG101 X0 Y0 Z0\nF1500\nG01 X40\nY40\nX0\nY0\nM30\n").expect("write");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["run", slow.to_str().expect("path"), "--connect", &up.ep])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn run");
    {
        use std::io::Write as _;
        let mut stdin = child.stdin.take().expect("stdin");
        stdin.write_all(b"x\na\n").expect("write a");
    }
    let o = child.wait_with_output().expect("run's output");
    // An abort is not the program's end: the exit says so (before: 0).
    assert!(!o.status.success(), "an aborted run exited 0: {}", stdout(&o));
    assert!(stdout(&o).contains("slow.ngc: aborted at line"), "{}", stdout(&o));
    assert!(stderr(&o).contains("`x` is not a command here"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn python_client_and_its_circle_run_against_up() {
    let _turn = common::one_controller_at_a_time();
    let up = Up::start(&["--no-bridge"]);
    let o = python("clients/python/tests/test_client.py", &[&up.ep]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("python client: ok"));
    // The binary batch layout as a second implementation, written from docs/protocol.md
    // alone, reads it: hand-built frames, then every batch both ways against the node.
    let o = python("clients/python/tests/test_binary_batch.py", &[&up.ep]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("binary batch: ok"), "{}", stdout(&o));
    let o = python("clients/python/examples/circle.py", &["--connect", &up.ep, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON result");
    let err = v["radius_error_max_mm"].as_f64().expect("radius error");
    assert!(err < 0.1, "the Python circle's radius error is {err} mm");
    assert_eq!(v["points"], 600);
    // No controller: the error says what to check.
    let other = format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().expect("port"));
    let o = python("clients/python/examples/circle.py", &["--connect", &other]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("is `zenarm up` running?"), "{}", stderr(&o));
}

/// The Python `mcap` reader's view of a recording (`clients/python/tests/read_mcap.py`).
fn read_mcap(path: &std::path::Path) -> serde_json::Value {
    let o = python("clients/python/tests/read_mcap.py", &[path.to_str().expect("path")]);
    assert!(o.status.success(), "the mcap reader failed: {}", stderr(&o));
    serde_json::from_str(stdout(&o).trim()).expect("JSON from read_mcap.py")
}

#[test]
fn recordings_are_read_by_an_independent_reader_survive_sigkill_and_replay() {
    let _turn = common::one_controller_at_a_time();
    let dir = std::env::temp_dir().join(format!("zenarm-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let rec = dir.join("session.mcap");
    // `up --record`: the recorder on the controller's own session sees everything.
    let mut up = Up::start(&["--no-bridge", "--record", rec.to_str().expect("path")]);
    let spawn_record = |file: &std::path::Path, ep: &str, extra: &[&str]| {
        let mut a = vec!["record", file.to_str().expect("path"), "--connect", ep];
        a.extend(extra);
        Killed(
            std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(&a)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .expect("spawn record"),
        )
    };
    // A separate recorder, killed with SIGKILL half-way.
    let cut = dir.join("cut.mcap");
    let mut killed = spawn_record(&cut, &up.ep, &[]);
    for args in [
        &["power", "on"][..],
        &["home"],
        &["move-j", "10", "30", "90", "0", "45", "0"],
        &["estop"],
        &["estop", "--release"],
        &["reset"],
    ] {
        let o = up.z(args);
        assert!(o.status.success(), "`zenarm {}`: {}", args.join(" "), stderr(&o));
    }
    std::thread::sleep(std::time::Duration::from_millis(2000));
    let kill_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock").as_nanos() as f64;
    let _ = Command::new("kill").args(["-9", &killed.0.id().to_string()]).status();
    let _ = killed.0.wait();
    assert!(up.interrupt(), "zenarm up ends on Ctrl-C and finishes its recording");

    let v = read_mcap(&rec);
    let count = |v: &serde_json::Value, topic: &str| v["channels"][topic].as_u64().unwrap_or(0);
    assert!(count(&v, "/zenarm/rx60/state") > 100, "{v}");
    assert_eq!(count(&v, "/tf"), count(&v, "/zenarm/rx60/state"), "a frame set per state: {v}");
    assert!(count(&v, "/zenarm/rx60/events") >= 4, "power, home, move_joint, reset: {v}");
    assert!(count(&v, "/zenarm/rx60/io/safety") >= 2, "the e-stop's safety I/O: {v}");
    let stops = count(&v, "/zenarm/rx60/stops");
    assert!((1..=3).contains(&stops), "the e-stop as one stop event: {v}");
    assert_eq!(v["schemas"]["/tf"], "foxglove.FrameTransforms");
    assert_eq!(v["schemas"]["/zenarm/rx60/state"], "zenarm.StateMsg");
    assert_eq!(v["not_json"], 0);
    assert_eq!(v["has_summary"], true);

    // The killed recording: `recover` keeps all but (at most) its last second.
    let fixed = dir.join("fixed.mcap");
    let o = zenarm(&["recover", cut.to_str().expect("path"), fixed.to_str().expect("path")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let f = read_mcap(&fixed);
    let last = f["last_ns"].as_f64().expect("messages recovered");
    assert!(kill_ns - last < 1.5e9, "lost {:.2} s before the kill", (kill_ns - last) * 1e-9);
    assert!(count(&f, "/zenarm/rx60/state") > 50, "{f}");

    // Replay into a session of this test: the recorded states come back, in order.
    let ep = format!("tcp/127.0.0.1:{}", zenarm_nodes::net::free_loopback_port().expect("port"));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    let got = rt.block_on(async {
        let net = zenarm_nodes::net::NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None };
        let s = zenoh::open(net.to_zenoh().expect("config")).await.expect("session");
        let sub = s.declare_subscriber("zenarm/replay/state").await.expect("subscriber");
        let replay = tokio::task::spawn_blocking({
            let (rec, ep) = (rec.clone(), ep.clone());
            move || zenarm(&["replay", rec.to_str().expect("path"), "--speed", "8", "--connect", &ep])
        });
        let mut times = Vec::new();
        let end = tokio::time::Instant::now() + std::time::Duration::from_secs(30);
        loop {
            tokio::select! {
                m = sub.recv_async() => {
                    let Ok(m) = m else { break };
                    let v: serde_json::Value = serde_json::from_slice(&m.payload().to_bytes()).expect("JSON");
                    times.push(v["state"]["time_ns"].as_u64().unwrap_or(0));
                }
                _ = tokio::time::sleep_until(end) => break,
                _ = tokio::time::sleep(std::time::Duration::from_millis(300)) => {
                    if replay.is_finished() {
                        break; // and nothing arrived for 300 ms
                    }
                }
            }
        }
        let o = replay.await.expect("replay");
        assert!(o.status.success(), "{}", stderr(&o));
        times
    });
    assert!(
        got.len() as f64 >= 0.95 * count(&v, "/zenarm/rx60/state") as f64,
        "{} of {}",
        got.len(),
        count(&v, "/zenarm/rx60/state")
    );
    assert!(got.windows(2).all(|w| w[0] <= w[1]), "in order");
    // Not an MCAP file: a clear error.
    let o = zenarm(&["recover", examples_path(), fixed.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("not an MCAP file"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 17: a recording carries only its own stops (the controller's older history is not
/// replayed into it), a program run leaves its events, and every message of every channel
/// matches its channel's schema (validated by the Python `jsonschema` package), each schema
/// naming its fields.
#[test]
fn a_recording_after_earlier_stops_holds_only_its_own_and_every_message_matches_its_schema() {
    let _turn = common::one_controller_at_a_time();
    let dir = std::env::temp_dir().join(format!("zenarm-rec-own-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let up = Up::start(&["--no-bridge"]);
    let ok = |args: &[&str]| {
        let o = up.z(args);
        assert!(o.status.success(), "`zenarm {}`: {}", args.join(" "), stderr(&o));
    };
    ok(&["power", "on"]);
    ok(&["home"]);
    // Five stops, each reset and the drives powered again.
    let group = || {
        let o = up.z(&["status", "--json", "--once"]);
        let st: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("status JSON");
        st["state"]["group"].as_str().unwrap_or_default().to_string()
    };
    for _ in 0..5 {
        ok(&["estop"]);
        ok(&["estop", "--release"]);
        if group().contains("error") {
            ok(&["reset"]);
        }
        if group() == "disabled" {
            ok(&["power", "on"]);
        }
    }
    let o = up.z(&["status", "--json", "--once"]);
    let st: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("status JSON");
    assert!(st["stops"].as_array().map_or(0, Vec::len) >= 5, "the controller's log has the 5 stops: {st}");
    let record = |file: &std::path::Path, secs: &str| {
        Killed(
            std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(["record", file.to_str().expect("path"), "--seconds", secs, "--connect", &up.ep])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .expect("spawn record"),
        )
    };
    // 10 s with a program run and no stop: no stop message, the run's events.
    let quiet = dir.join("quiet.mcap");
    let mut rec = record(&quiet, "10");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let square = dir.join("square.ngc");
    std::fs::write(&square, "G92 X350 Y0 Z350\nG101 X0 Y0 Z0\nF6000\nG01 X30\nY30\nX0\nY0\nM30\n").expect("write");
    ok(&["run", square.to_str().expect("path")]);
    assert!(rec.0.wait().expect("record ends").success());
    let v = read_mcap(&quiet);
    assert_eq!(
        v["channels"]["/zenarm/rx60/stops"].as_u64().unwrap_or(0),
        0,
        "5 earlier stops, none in these 10 s: {v}"
    );
    // The history is one metadata record instead.
    let before = &v["metadata"]["zenarm.stops_before_recording"];
    let n: usize = before["count"].as_str().and_then(|c| c.parse().ok()).expect("a count");
    assert!(n >= 5, "{before}");
    assert_eq!(before.as_object().map_or(0, |o| o.len()), n + 1, "each earlier stop once: {before}");
    let span = (v["last_ns"].as_f64().unwrap_or(0.0) - v["first_ns"].as_f64().unwrap_or(0.0)) * 1e-9;
    assert!(span > 9.0, "a 10 s recording spans {span:.1} s");
    let verbs: Vec<&str> = v["verbs"].as_array().expect("verbs").iter().filter_map(|x| x.as_str()).collect();
    assert!(verbs.contains(&"program"), "the run's start is an event: {verbs:?}");
    assert!(verbs.contains(&"program/done"), "the run's outcome is an event: {verbs:?}");
    let validated = |v: &serde_json::Value| {
        assert_eq!(v["invalid"], serde_json::json!({}), "every message matches its schema: {}", v["first_error"]);
        let fields = v["schema_fields"].as_object().expect("schemas");
        for (topic, n) in v["channels"].as_object().expect("channels") {
            let f = fields.get(topic).and_then(|f| f.as_array()).map_or(0, Vec::len);
            assert!(f >= 1, "{topic} ({n} messages): its schema names no field (a bare object)");
        }
    };
    validated(&v);
    for topic in ["/zenarm/rx60/state", "/tf", "/zenarm/rx60/events", "/zenarm/rx60/program", "/zenarm/rx60/io/safety"]
    {
        assert!(v["channels"][topic].as_u64().unwrap_or(0) > 0, "{topic} recorded: {v}");
    }
    // A stop while recording: exactly that one.
    let stopped = dir.join("stopped.mcap");
    let mut rec = record(&stopped, "4");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    ok(&["estop"]);
    ok(&["estop", "--release"]);
    assert!(rec.0.wait().expect("record ends").success());
    let v = read_mcap(&stopped);
    assert_eq!(v["channels"]["/zenarm/rx60/stops"], 1, "one stop, once: {v}");
    validated(&v);
    let _ = std::fs::remove_dir_all(&dir);
}

fn examples_path() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../../programs/thesis-examples.ngc")
}

/// Issue "CLI": a full or closed standard output (`> /dev/full`, a pipe whose reader is
/// gone) ends the command quietly with a non-zero status — it panicked with a backtrace,
/// exit 101.
#[test]
fn a_full_or_closed_stdout_ends_quietly_with_a_non_zero_status() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").expect("/dev/full");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["fk", "1", "2", "3", "4", "5", "6"])
        .stdout(full)
        .output()
        .expect("runs");
    assert!(!o.status.success());
    assert_eq!(o.status.code(), Some(74), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked") && stderr(&o).contains("No space left"), "{}", stderr(&o));
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["model", "--robot", "puma560"])
        .stdout(writer)
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(141), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "quietly: {}", stderr(&o));
}

/// The exit-status table of the README: the same mistake, the same status, in every
/// command — a wrong number of values is a usage error (2) whether clap counts them (`ik`)
/// or the robot's model does (`fk`, `--current`); a refusal of the math is 1.
#[test]
fn the_same_mistake_has_the_same_exit_status_in_every_command() {
    let code = |args: &[&str]| zenarm(args).status.code();
    assert_eq!(code(&["fk", "0", "30", "60", "0", "45", "0"]), Some(0));
    assert_eq!(code(&["fk", "0", "30", "60", "0", "45"]), Some(2), "fk with five joints");
    assert_eq!(code(&["ik", "374", "49", "320", "180", "0"]), Some(2), "ik with five pose values");
    assert_eq!(code(&["ik", "374", "49", "320", "180", "0", "0", "--current", "0,30,90"]), Some(2), "--current short");
    assert_eq!(code(&["fk", "--no-such-flag", "0"]), Some(2));
    assert_eq!(code(&["fk", "0", "x", "60", "0", "45", "0"]), Some(2), "a value that does not parse");
    assert_eq!(code(&["ik", "2000", "0", "0", "180", "0", "0"]), Some(1), "an unreachable pose");
    assert_eq!(code(&["ik", "--robot", "ur5e", "--", "2000", "0", "0", "180", "0", "0"]), Some(1));
    // A pose too far for the arithmetic is infinitely far on every arm, not "0.000 mm".
    for robot in ["ur5e", "kr6r700"] {
        let o = zenarm(&["ik", "--robot", robot, "--", "1e300", "0", "0", "180", "0", "0"]);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(err.contains("inf mm"), "{robot}: {err}");
    }
}

#[test]
fn register_finds_the_tool_the_base_and_a_user_frame_and_writes_a_model_fk_loads() {
    use nalgebra::{Point3, Rotation3, Translation3, Vector3};
    use zenarm_kinematics::Pose;
    use zenarm_kinematics::ik::{IkOptions, IkSolver, analytic::AnalyticSolver};
    use zenarm_kinematics::model::presets;
    let dir = std::env::temp_dir().join(format!("zenarm-register-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    // Truth: a tip 20 mm off-axis and 150 mm out, held at one point in front of the RX60.
    let (tip, point) = (Vector3::new(0.02, -0.01, 0.15), Vector3::new(0.45, 0.05, 0.05));
    let m = presets::rx60();
    let ik = AnalyticSolver::new(m.clone()).expect("closed form");
    let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let mut csv = String::from("# q1 … q6 (degrees), the tip on the point\n");
    let mut first = Vec::new();
    for (a, b) in [(0.0, 0.0), (0.4, 0.0), (-0.4, 0.0), (0.0, 0.4), (0.0, -0.4), (0.3, 0.3), (-0.3, 0.2), (0.2, -0.3)] {
        let r = down * Rotation3::from_euler_angles(a, b, 0.3 * a);
        let flange = Pose::from_parts(Translation3::from(point - r * tip), r);
        let sol = ik.solve(&flange, &[0.0, 0.5, 1.5, 0.0, 0.8, 0.0], &IkOptions::default());
        let q = sol.chosen.map(|k| sol.solutions[k].joints.to_vec()).expect("reachable pivot pose");
        if first.is_empty() {
            first = q.clone();
        }
        let deg: Vec<String> = q.iter().map(|v| format!("{:.9}", v.to_degrees())).collect();
        csv.push_str(&deg.join(", "));
        csv.push('\n');
    }
    let file = dir.join("pivot.csv");
    std::fs::write(&file, &csv).expect("write");
    let o = zenarm(&["register", "pivot", file.to_str().expect("path"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON");
    let got = |k: &str, i: usize| v[k][i].as_f64().expect("number") * 1e-3;
    for i in 0..3 {
        assert!((got("tool_mm", i) - tip[i]).abs() < 1e-5, "{v}");
        assert!((got("point_mm", i) - point[i]).abs() < 1e-5, "{v}");
    }
    assert!(v["rms_mm"].as_f64().expect("rms") < 1e-3, "{v}");
    // The model with the tool: its TCP at the first pose is the point.
    let model = dir.join("with-tool.toml");
    let o =
        zenarm(&["register", "pivot", file.to_str().expect("path"), "--write-model", model.to_str().expect("path")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("tool tip on the flange"), "{}", stdout(&o));
    let q: Vec<String> = first.iter().map(|v| format!("{:.9}", v.to_degrees())).collect();
    let mut args = vec!["fk", "--model", model.to_str().expect("path"), "--json"];
    args.extend(q.iter().map(String::as_str));
    let o = zenarm(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let f: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON");
    assert_eq!(f["frame"], "tcp", "{f}");
    for i in 0..3 {
        assert!((f["position_mm"][i].as_f64().expect("mm") * 1e-3 - point[i]).abs() < 1e-5, "{f}");
    }
    // Bad measurements: said where, nothing written.
    std::fs::write(&file, "0 30 60 0 45 0\n0 30 x1 0 45 0\n").expect("write");
    let o = zenarm(&["register", "pivot", file.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("pivot.csv:2:6: `x1` is not a finite number"), "{}", stderr(&o));
    // One measurement past MAX_REGISTRATION_MEASUREMENTS: refused at its line; a file past
    // MAX_MEASUREMENT_FILE_BYTES (4 MiB): refused by its size, before it is parsed.
    std::fs::write(&file, "0 30 60 0 45 0\n".repeat(10_001)).expect("write");
    let o = zenarm(&["register", "pivot", file.to_str().expect("path")]);
    assert!(stderr(&o).contains("pivot.csv:10001: more than 10000 measurements"), "{}", stderr(&o));
    std::fs::write(&file, "#".repeat((4 << 20) + 1)).expect("write");
    let o = zenarm(&["register", "pivot", file.to_str().expect("path")]);
    assert!(stderr(&o).contains("over 4194304 bytes (MAX_MEASUREMENT_FILE_BYTES)"), "{}", stderr(&o));
    std::fs::write(&file, "0 30 60 0 45\n").expect("write");
    let o = zenarm(&["register", "pivot", file.to_str().expect("path")]);
    assert!(stderr(&o).contains("pivot.csv:1: 5 numbers, 6 expected"), "{}", stderr(&o));
    std::fs::write(&file, "0 30 60 0 45 0\n0 30 60 0 45 10\n0 30 60 0 45 20\n0 30 60 0 45 30\n").expect("write");
    let o = zenarm(&["register", "pivot", file.to_str().expect("path")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("do not fix the tip"), "{}", stderr(&o));
    // The base in a cell: eight points the robot reports, measured in the cell frame.
    let cell = Pose::from_parts(Translation3::new(1.2, -0.4, 0.75), Rotation3::from_euler_angles(0.01, -0.02, 1.3));
    let mut pts = String::new();
    for k in 0..8 {
        let a = Vector3::new(0.3 + 0.05 * k as f64, 0.2 * ((k % 3) as f64 - 1.0), 0.1 * (k % 2) as f64 + 0.2);
        let b = (cell * Point3::from(a)).coords;
        pts.push_str(&format!(
            "{} {} {}, {} {} {}\n",
            a.x * 1e3,
            a.y * 1e3,
            a.z * 1e3,
            b.x * 1e3,
            b.y * 1e3,
            b.z * 1e3
        ));
    }
    let pfile = dir.join("base.csv");
    std::fs::write(&pfile, pts).expect("write");
    let o = zenarm(&["register", "base", pfile.to_str().expect("path"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON");
    for (i, want) in cell.translation.vector.iter().enumerate() {
        assert!((v["cell_from_robot"]["position_mm"][i].as_f64().expect("mm") * 1e-3 - want).abs() < 1e-9, "{v}");
    }
    assert!(v["max_mm"].as_f64().expect("max") < 1e-6, "{v}");
    // A user frame: origin, +x, and the xy plane.
    let o = zenarm(&["register", "frame", "500", "0", "100", "600", "0", "100", "500", "-50", "100", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("JSON");
    assert_eq!(v["position_mm"], serde_json::json!([500.0, 0.0, 100.0]), "{v}");
    // The plane point at −y turns the frame over: roll 180°.
    assert!((v["rpy_deg"][0].as_f64().expect("roll").abs() - 180.0).abs() < 1e-9, "{v}");
    let o = zenarm(&["register", "frame", "0", "0", "0", "100", "0", "0", "200", "0", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("lies on the x axis"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
