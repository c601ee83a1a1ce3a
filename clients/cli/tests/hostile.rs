//! The hostile-input suite (`docs/reliability.md`): `zenarm up` as a process on loopback,
//! and for every queryable and subscriber of `docs/protocol.md`, generated messages —
//! the wire's types with extreme values, NaN as `null`, huge and tiny numbers, wrong
//! types, unknown and foreign fields, positional arrays, empty payloads, 1 MB payloads,
//! random bytes, forged and replayed signatures. Asserted, for each case: a typed answer
//! within a bound with a code the protocol gives that case ([`expected`]) (queries) or a counted drop (publications); the node alive; no motion of
//! the robot its holder keeps at rest; the controller process's peak RSS below
//! [`RSS_BOUND_MB`]; and the holder's own requests still answered within their usual
//! latency while it runs. Seeded; bounded in count and time. `ZENARM_HOSTILE_CASES` sets
//! the number of generated cases per key (CI: the default).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use common::Killed;
use zenarm_client::Control;
use zenarm_wire::codec::encode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

/// The controller process's peak resident memory may not exceed this (MB).
const RSS_BOUND_MB: f64 = 256.0;

/// A query must be answered within this (s), typed.
const ANSWER_BOUND_S: f64 = 3.0;

/// Generated cases per key (beside the fixed ones).
fn cases_per_key() -> usize {
    std::env::var("ZENARM_HOSTILE_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(120)
}

fn vm_hwm_mb(pid: u32) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

/// A random JSON value of some shape.
fn junk(r: &mut fastrand::Rng, depth: u32) -> serde_json::Value {
    use serde_json::json;
    match r.u32(0..12) {
        0 => json!(null),
        1 => json!(r.bool()),
        2 => json!(r.i64(..)),
        3 => json!([1e308, -1e308, 1e-300, 0.0, -0.0][r.usize(0..5)]),
        4 => json!(r.f64() * 1e6 - 5e5),
        5 => json!("x".repeat(r.usize(0..100))),
        6 => json!(""),
        7 if depth < 3 => json!((0..r.usize(0..7)).map(|_| junk(r, depth + 1)).collect::<Vec<_>>()),
        8 if depth < 3 => {
            let mut m = serde_json::Map::new();
            for k in ["v", "lease", "seq", "on", "mode", "target", "pose", "speed_mm_s", "solver", "x"] {
                if r.bool() {
                    m.insert(k.into(), junk(r, depth + 1));
                }
            }
            serde_json::Value::Object(m)
        }
        9 => json!(u64::MAX),
        10 => json!(-1),
        _ => json!(r.f64()),
    }
}

/// How a generated case was made from a valid sample: what its expected answer follows from.
#[derive(Debug, Clone)]
enum Made {
    /// One of [`structural`]'s fixed payloads.
    Structural,
    /// `{}`: every field left out.
    EmptyObject,
    /// The field replaced by an extreme (`fits`: the extreme has the type the valid value has).
    Replaced { field: String, fits: bool },
    /// The field left out.
    Removed { field: String },
    /// A field added (`own`: the sample already had it, so nothing changed).
    Added { own: bool },
    /// The values as a positional array.
    Positional,
    /// `"v": 1`.
    OldVersion,
    /// [`junk`].
    Junk,
    /// The valid sample itself.
    Valid,
}

fn same_type(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value::*;
    matches!(
        (a, b),
        (Null, Null)
            | (Bool(_), Bool(_))
            | (Number(_), Number(_))
            | (String(_), String(_))
            | (Array(_), Array(_))
            | (Object(_), Object(_))
    )
}

/// Every field of `valid` replaced, one at a time, by each extreme; and fields added.
fn mutations(valid: &serde_json::Value) -> Vec<(Made, serde_json::Value)> {
    use serde_json::json;
    let extremes = [
        json!(null),
        json!(1e308),
        json!(-1e308),
        json!(1e-300),
        json!(0),
        json!(-1),
        json!(1e20),
        json!(u64::MAX),
        json!(""),
        json!("x".repeat(100_000)),
        json!([]),
        json!([1, "two", false]),
        json!({}),
        json!(true),
    ];
    let mut out = Vec::new();
    if let serde_json::Value::Object(m) = valid {
        for (k, was) in m {
            for e in &extremes {
                let mut c = m.clone();
                c.insert(k.clone(), e.clone());
                out.push((Made::Replaced { field: k.clone(), fits: same_type(was, e) }, serde_json::Value::Object(c)));
            }
            let mut c = m.clone();
            c.remove(k);
            out.push((Made::Removed { field: k.clone() }, serde_json::Value::Object(c)));
        }
        for foreign in ["on", "target", "speed_fraction", "pose", "solver", "lease", "turbo"] {
            let mut c = m.clone();
            let own = c.contains_key(foreign);
            c.entry(foreign.to_string()).or_insert(json!(1));
            out.push((Made::Added { own }, serde_json::Value::Object(c)));
        }
        // Positional: the same values as an array.
        out.push((Made::Positional, serde_json::Value::Array(m.values().cloned().collect())));
        let mut c = m.clone();
        c.insert("v".into(), json!(1));
        out.push((Made::OldVersion, serde_json::Value::Object(c)));
    }
    out
}

/// The codes a hostile session (no secret of the lease, its tags missing or forged) may get
/// for a case, from docs/protocol.md: decoding first (`too-large`, `malformed`,
/// `wrong-version`, `invalid-value`), then the lease (`no-lease`, `not-holder`,
/// `bad-signature`, `replayed`). A signed verb never gets past the signature — never `ok`,
/// `refused`, `busy` or `internal` — and nothing here may be `busy` or `internal`.
fn expected(key: &str, made: &Made, len: usize) -> &'static [&'static str] {
    use zenarm_wire::limits::{MAX_MESSAGE_BYTES, MAX_REQUEST_BYTES};
    const DECODE: &[&str] = &["malformed", "wrong-version", "invalid-value", "too-large"];
    let kin = key.starts_with("kin/");
    // The size is checked before anything is parsed: a program and a batch may be larger.
    let bound = if key == "cmd/program" || key.ends_with("/ik_batch") { MAX_MESSAGE_BYTES } else { MAX_REQUEST_BYTES };
    if len > bound {
        return &["too-large"];
    }
    let signed = key.starts_with("cmd/") && !matches!(key, "cmd/stop" | "cmd/program" | "cmd/lease");
    // What a sample that decodes gets.
    let decoded: &[&str] = match key {
        "cmd/stop" | "io/sim" => &["ok"],
        "cmd/program" => &["ok"],
        "cmd/lease" => &["not-holder", "bad-signature"],
        _ if kin => &["ok"],
        _ => &["bad-signature"],
    };
    match made {
        Made::Structural | Made::Positional => &["malformed"],
        // A request may leave out `v`; a verb without fields of its own then decodes, and its
        // (missing) lease is not the holder's.
        Made::EmptyObject if matches!(key, "cmd/home" | "cmd/reset" | "cmd/pause" | "cmd/resume" | "cmd/abort") => {
            &["not-holder"]
        }
        Made::EmptyObject if matches!(key, "cmd/stop" | "io/sim") => &["ok"],
        Made::EmptyObject => &["malformed"],
        Made::OldVersion => &["wrong-version"],
        Made::Valid | Made::Added { own: true } => decoded,
        Made::Removed { field } if field == "v" => decoded,
        Made::Added { own: false } => &["malformed"],
        Made::Replaced { field, .. } if field == "v" => &["malformed", "wrong-version"],
        Made::Replaced { field, .. } | Made::Removed { field } if field == "lease" || field == "seq" => {
            if signed {
                &["malformed", "invalid-value", "too-large", "no-lease", "not-holder", "bad-signature"]
            } else {
                &["malformed", "invalid-value", "too-large", "no-lease", "not-holder", "bad-signature", "replayed"]
            }
        }
        Made::Replaced { fits: false, .. } => &["malformed"],
        // A value of the right type: in range (then as valid) or not.
        Made::Replaced { fits: true, .. } | Made::Removed { .. } => match key {
            "cmd/stop" | "io/sim" => &["ok", "malformed", "invalid-value", "too-large"],
            // Without `check_only` a program is a run: the holder's alone.
            "cmd/program" => &["ok", "check-failed", "malformed", "invalid-value", "too-large", "not-holder"],
            "cmd/lease" => &["malformed", "invalid-value", "too-large", "no-lease", "not-holder", "bad-signature"],
            _ if kin => &["ok", "malformed", "invalid-value", "too-large"],
            _ => &["malformed", "invalid-value", "too-large", "bad-signature"],
        },
        Made::Junk => {
            if signed || key == "cmd/lease" {
                &["malformed", "wrong-version", "invalid-value", "too-large", "no-lease", "not-holder", "bad-signature"]
            } else {
                DECODE
            }
        }
    }
}

/// The fixed payloads every key gets.
fn structural(r: &mut fastrand::Rng) -> Vec<Vec<u8>> {
    let mut v = vec![
        vec![],
        b"null".to_vec(),
        b"{}".to_vec(),
        b"[]".to_vec(),
        b"\"\"".to_vec(),
        b"{\"v\":".to_vec(),
        "[".repeat(100_000).into_bytes(),
        vec![b' '; 1 << 20],
        vec![0xff; 1 << 20],
        format!("{{\"v\":2,\"x\":\"{}\"}}", "y".repeat(1 << 20)).into_bytes(),
        b"{\"v\":2,\"joints\":[1e400]}".to_vec(),
        b"{\"v\":2,\"a\":NaN}".to_vec(),
    ];
    for _ in 0..6 {
        let n = r.usize(0..300);
        v.push((0..n).map(|_| r.u8(..)).collect());
    }
    v
}

fn valid_samples(lease: &str) -> Vec<(String, serde_json::Value)> {
    use serde_json::json;
    let pose = json!({"position_m": [0.35, 0.05, 0.35], "quaternion_wxyz": [0.0, 0.0, 1.0, 0.0]});
    let q = json!([0.0, 0.5, 1.5, 0.0, 0.8, 0.0]);
    let cmd = |f: serde_json::Value| {
        let mut m = json!({"v": 2, "lease": lease, "seq": 1});
        if let (Some(a), serde_json::Value::Object(b)) = (m.as_object_mut(), f) {
            a.extend(b);
        }
        m
    };
    let mut v = vec![
        ("cmd/lease".into(), json!({"v": 2, "action": "acquire", "client": "hostile", "ttl_ms": 500})),
        ("cmd/lease".into(), json!({"v": 2, "action": "heartbeat", "lease": lease, "seq": 2, "ttl_ms": 500})),
        ("cmd/lease".into(), json!({"v": 2, "action": "release", "lease": lease, "seq": 3})),
        (
            "cmd/program".into(),
            json!({"v": 2, "name": "h.ngc", "text": "G92 X350 Y0 Z350\nG01 X10 F600\n", "check_only": true}),
        ),
        ("cmd/power".into(), cmd(json!({"on": false}))),
        ("cmd/home".into(), cmd(json!({}))),
        ("cmd/reset".into(), cmd(json!({}))),
        ("cmd/mode".into(), cmd(json!({"mode": "auto"}))),
        ("cmd/move_joint".into(), cmd(json!({"target": q, "speed_fraction": 0.5}))),
        ("cmd/move_linear".into(), cmd(json!({"pose": pose, "speed_mm_s": 100}))),
        ("cmd/select_solver".into(), cmd(json!({"solver": "jacobian"}))),
        ("cmd/stop".into(), json!({"v": 2})),
        ("cmd/pause".into(), cmd(json!({}))),
        ("cmd/resume".into(), cmd(json!({}))),
        ("cmd/abort".into(), cmd(json!({}))),
        ("io/sim".into(), json!({"v": 2, "light_curtain_clear": true})),
    ];
    for solver in ["analytic", "jacobian"] {
        v.push((format!("kin/{solver}/fk"), json!({"v": 2, "joints": q})));
        v.push((
            format!("kin/{solver}/ik"),
            json!({"v": 2, "pose": pose, "current": q, "options": {"time_budget_ms": 5, "keep_configuration": true}}),
        ));
        v.push((format!("kin/{solver}/ik_batch"), json!({"v": 2, "poses": [pose, pose], "seed": q, "chain": true})));
    }
    v
}

/// The publications the controller subscribes to, with a valid sample each.
fn publications(lease: &str) -> Vec<(&'static str, serde_json::Value)> {
    use serde_json::json;
    vec![
        ("stream/joints", json!({"v": 2, "lease": lease, "seq": 1u64 << 40, "joints": [0.0, 0.5, 1.5, 0.0, 0.8, 0.0]})),
        (
            "stream/pose",
            json!({"v": 2, "lease": lease, "seq": 1u64 << 40,
                   "pose": {"position_m": [0.35, 0.05, 0.35], "quaternion_wxyz": [0.0, 0.0, 1.0, 0.0]}}),
        ),
        (
            "teleop/twist",
            json!({"v": 2, "lease": lease, "seq": 1u64 << 40, "linear_m_s": [0.05, 0, 0], "angular_rad_s": [0, 0, 0]}),
        ),
    ]
}

/// What a query got.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Answer {
    /// A typed reply with this code (`ok` for accepted).
    Code(String),
    /// No answer within the bound.
    Silent,
}

async fn ask(s: &zenoh::Session, key: &str, payload: Vec<u8>, tag: Option<Vec<u8>>) -> (Answer, Duration) {
    let t = Instant::now();
    let mut g = s.get(key).payload(payload).timeout(Duration::from_secs_f64(ANSWER_BOUND_S));
    if let Some(a) = tag {
        g = g.attachment(a);
    }
    let Ok(replies) = g.await else { return (Answer::Silent, t.elapsed()) };
    let r = tokio::time::timeout(Duration::from_secs_f64(ANSWER_BOUND_S + 0.5), replies.recv_async()).await;
    let took = t.elapsed();
    let Ok(Ok(r)) = r else { return (Answer::Silent, took) };
    let code = match r.result() {
        Ok(sample) => {
            let b = sample.payload().to_bytes();
            let v: serde_json::Value = serde_json::from_slice(&b).unwrap_or_default();
            if v.get("ok") == Some(&serde_json::Value::Bool(false)) {
                v["code"].as_str().unwrap_or("?").to_string()
            } else {
                "ok".to_string()
            }
        }
        Err(e) => {
            let v: serde_json::Value = serde_json::from_slice(&e.payload().to_bytes()).unwrap_or_default();
            v["code"].as_str().unwrap_or("error-reply").to_string()
        }
    };
    (Answer::Code(code), took)
}

#[test]
fn hostile_peers_get_typed_answers_and_change_nothing() {
    let _turn = common::one_controller_at_a_time();
    let port = zenarm_nodes::net::free_loopback_port().expect("port");
    let ep = format!("tcp/127.0.0.1:{port}");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(["up", "--no-realtime", "--no-pendant", "--no-bridge", "--listen", &ep])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn zenarm up");
    let pid = child.id();
    let _child = Killed(child);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async move {
        let net = zenarm_client::NetConfig::connect_to(ep.clone());
        let mut opened = None;
        for _ in 0..100 {
            if let Ok(s) = net.open().await {
                opened = Some(s);
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let operator = opened.expect("a session");
        let hostile = net.open().await.expect("a second session");
        let w = zenarm_client::StateWatch::new(&operator, "rx60").await.unwrap();
        w.first(Duration::from_secs(20)).await.expect("zenarm up publishes state");
        // The operator holds control with the robot homed at rest.
        let ctl = Control::acquire(&operator, "rx60", "operator", 1000.0).await.expect("control");
        assert!(ctl.command(Command::Power { on: true }).await.unwrap().ok);
        w.until("power", Duration::from_secs(5), |m| m.state.group == GroupStateMsg::Standby).await.unwrap();
        assert!(ctl.command(Command::Home).await.unwrap().ok);
        w.until("homing", Duration::from_secs(10), |m| m.state.homed && m.state.group == GroupStateMsg::Standby)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let q0 = w.latest().unwrap().state.joints;
        let rss0 = vm_hwm_mb(pid);
        // The canary: the operator's FK requests and heartbeats, timed before and during.
        let fk_key = keys::kin("rx60", "analytic", keys::KinService::Fk);
        let fk = encode(&FkRequest { v: VERSION, joints: q0.to_vec() }).unwrap();
        let mut base = Vec::new();
        for _ in 0..50 {
            let (a, t) = ask(&operator, &fk_key, fk.clone(), None).await;
            assert_eq!(a, Answer::Code("ok".into()));
            base.push(t);
        }
        base.sort();
        let (canary_stop, canary_rx) = tokio::sync::watch::channel(false);
        let (op2, fk2, key2) = (operator.clone(), fk.clone(), fk_key.clone());
        let canary = tokio::spawn(async move {
            let mut times = Vec::new();
            let mut failures = 0;
            while !*canary_rx.borrow() && times.len() < 100_000 {
                let (a, t) = ask(&op2, &key2, fk2.clone(), None).await;
                if a != Answer::Code("ok".into()) {
                    failures += 1;
                }
                times.push(t);
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            (times, failures)
        });

        // The cases.
        let mut r = fastrand::Rng::with_seed(14);
        let lease = ctl.lease().to_string();
        let mut answers: BTreeMap<String, BTreeMap<Answer, usize>> = BTreeMap::new();
        let mut worst = Duration::ZERO;
        let mut total = 0usize;
        let mut unexpected: Vec<String> = Vec::new();
        let started = Instant::now();
        let forged = zenarm_wire::auth::Secret::from_bytes([0x42; 16]);
        let n = cases_per_key();
        for (key, valid) in valid_samples(&lease) {
            let full = format!("zenarm/rx60/{key}");
            let mut payloads: Vec<(Made, Vec<u8>)> = structural(&mut r)
                .into_iter()
                .map(|p| (if p == b"{}" { Made::EmptyObject } else { Made::Structural }, p))
                .collect();
            payloads.extend(mutations(&valid).into_iter().map(|(k, m)| (k, serde_json::to_vec(&m).unwrap())));
            for _ in 0..n {
                payloads.push((Made::Junk, serde_json::to_vec(&junk(&mut r, 0)).unwrap()));
            }
            payloads.push((Made::Valid, serde_json::to_vec(&valid).unwrap()));
            for (made, p) in payloads {
                // Unsigned, and signed with a secret that is not the lease's.
                for tag in [None, Some(forged.sign(&full, &p).into_bytes())] {
                    let (a, t) = ask(&hostile, &full, p.clone(), tag).await;
                    let shown = String::from_utf8_lossy(&p[..p.len().min(200)]).into_owned();
                    let Answer::Code(code) = &a else { panic!("{key}: no answer to {shown}") };
                    let allowed = expected(&key, &made, p.len());
                    if !allowed.contains(&code.as_str()) {
                        unexpected.push(format!("{key} {made:?}: `{code}`, expected one of {allowed:?}, to {shown:.120}"));
                    }
                    assert!(t.as_secs_f64() < ANSWER_BOUND_S, "{key}: {t:?}");
                    worst = worst.max(t);
                    *answers.entry(key.clone()).or_default().entry(a).or_default() += 1;
                    total += 1;
                }
            }
            assert!(started.elapsed() < Duration::from_secs(600), "the suite is bounded in time");
        }
        assert!(unexpected.is_empty(), "{} answers not the protocol's:\n{}", unexpected.len(), unexpected.join("\n"));
        // A replay of the holder's own signed command: refused.
        let own = CommandRequest::new(Some(&lease), Some(ctl.next_seq()), Command::Reset).encode().unwrap();
        let tag = ctl.sign(&keys::cmd("rx60", "reset"), &own);
        let (first, _) = ask(&hostile, &keys::cmd("rx60", "reset"), own.clone(), Some(tag.clone().into_bytes())).await;
        let (again, _) = ask(&hostile, &keys::cmd("rx60", "reset"), own, Some(tag.into_bytes())).await;
        assert_ne!(first, Answer::Code("replayed".into()));
        assert_eq!(again, Answer::Code("replayed".into()), "a replayed command");
        // The programs: memory bounded, answered `check-failed` (too long) at once.
        for text in [
            "G92 X350 Y0 Z350\nG91\nG01 X10 F0.05\n".to_string(),
            "G92 X350 Y0 Z350\nG91\nG01 X10 F0.001\n".to_string(),
            "G04 P1000000\n".to_string(),
            {
                let mut t = String::from("G92 X350 Y0 Z350\nG801 CE=0.05\n");
                for k in 0..20_000 {
                    let a = k as f64 * 3e-4;
                    t.push_str(&format!("G01 X{:.3} Y{:.3}\n", 30.0 * a.cos(), 30.0 * a.sin()));
                }
                t.push_str("G802\n");
                t
            },
        ] {
            let req = ProgramRequest { v: VERSION, lease: None, seq: None, name: "big".into(), text, check_only: true };
            let (a, t) = ask(&hostile, &keys::cmd("rx60", "program"), encode(&req).unwrap(), None).await;
            assert_eq!(a, Answer::Code("check-failed".into()), "{t:?}");
            worst = worst.max(t);
            total += 1;
        }
        // Publications: junk, forged and unsigned set-points; each dropped and counted.
        let before = w.latest().unwrap().inbox.unwrap();
        let mut published = 0u64;
        for (key, valid) in publications(&lease) {
            let full = format!("zenarm/rx60/{key}");
            let mut payloads = structural(&mut r);
            payloads.extend(mutations(&valid).into_iter().map(|(_, m)| serde_json::to_vec(&m).unwrap()));
            payloads.push(serde_json::to_vec(&valid).unwrap());
            for p in payloads {
                for tag in [None, Some(forged.sign(&full, &p).into_bytes())] {
                    let mut put = hostile.put(&full, p.clone());
                    if let Some(t) = tag {
                        put = put.attachment(t);
                    }
                    put.await.unwrap();
                    published += 1;
                    total += 1;
                    tokio::time::sleep(Duration::from_millis(2)).await;
                }
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
        let after = w.latest().unwrap();
        let inbox = after.inbox.unwrap();
        let dropped = (inbox.malformed - before.malformed) + (inbox.refused - before.refused) + (inbox.full - before.full);
        // Payloads over zenoh's own limit never arrive; all that arrive are dropped and counted.
        assert!(dropped > 0 && dropped <= published, "{dropped} of {published} counted");
        let _ = canary_stop.send(true);
        let (mut during, failures) = canary.await.unwrap();
        during.sort();
        let p99 = |v: &[Duration]| v[((v.len() - 1) as f64 * 0.99) as usize];
        eprintln!(
            "hostile suite: {total} cases in {:.1} s; answers by key: {answers:?}; worst answer {worst:?}; \
             publications {published}, dropped and counted {dropped}; canary FK p50 {:?} → {:?}, p99 {:?} → {:?} ({} during, {failures} failed); \
             peak RSS {rss0:.0} → {:.0} MB",
            started.elapsed().as_secs_f64(),
            base[base.len() / 2],
            during[during.len() / 2],
            p99(&base),
            p99(&during),
            during.len(),
            vm_hwm_mb(pid),
        );
        assert_eq!(failures, 0, "the operator's requests failed during the suite");
        assert!(p99(&during) < Duration::from_millis(250).max(p99(&base) * 20), "the operator starved: {:?}", p99(&during));
        // Nothing moved; the holder still holds control; the node is alive.
        let s = w.next(Duration::from_secs(2)).await.expect("the controller still publishes");
        assert_eq!(s.holder.as_deref(), Some("operator"), "control was taken");
        assert!(!ctl.is_lost(), "the holder lost control");
        assert_eq!(s.state.group, GroupStateMsg::Standby, "{:?}", s.state);
        let moved = s.state.joints.iter().zip(&q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(moved < 1e-4, "the robot moved by {moved} rad");
        let rss = vm_hwm_mb(pid);
        assert!(rss < RSS_BOUND_MB, "the controller's peak RSS was {rss:.0} MB");
        // The operator still commands, and a malformed safety message fails safe.
        assert!(ctl.command(Command::Mode { mode: ModeMsg::T1 }).await.unwrap().ok);
        hostile.put("zenarm/rx60/io/safety", b"{\"v\":2,\"estop_pressed\":fals".to_vec()).await.unwrap();
        let m = w
            .wait_for(Duration::from_secs(2), |m| m.state.latched.as_ref().is_some_and(|l| l.cause == "emergency-stop"))
            .await
            .expect("a malformed safety message fails safe: an emergency stop");
        assert!(m.inbox.unwrap().safety_malformed >= 1);
        let _ = ctl.release().await;
    });
}
