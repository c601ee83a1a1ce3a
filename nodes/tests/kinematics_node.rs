//! The kinematics node over real zenoh sessions on loopback (free ports, multicast
//! scouting off): FK, IK, batch IK, asking one solver by name or all at once, the
//! liveliness tokens, and malformed requests answered with typed errors.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::time::Duration;

use zenarm_kinematics::model::presets;
use zenarm_nodes::kinematics_node::{self, SolverKind};
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys::{self, KinService};
use zenarm_wire::msg::*;
use zenoh::query::{ConsolidationMode, QueryTarget};

struct Net {
    client: zenoh::Session,
    stop: tokio::sync::watch::Sender<bool>,
}

async fn start() -> Net {
    let port = free_loopback_port().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let node_cfg = NetConfig { listen: vec![endpoint.clone()], connect: vec![], config_file: None };
    let node = zenoh::open(node_cfg.to_zenoh().unwrap()).await.unwrap();
    let (stop, rx) = tokio::sync::watch::channel(false);
    for kind in [SolverKind::Analytic, SolverKind::Jacobian] {
        let s = node.clone();
        let mut rx = rx.clone();
        let solver = kind.build(presets::rx60()).unwrap();
        tokio::spawn(async move {
            kinematics_node::run(s, "rx60", solver, async move {
                let _ = rx.changed().await;
            })
            .await
            .unwrap();
        });
    }
    let client = zenoh::open(NetConfig::connect_to(endpoint).to_zenoh().unwrap()).await.unwrap();
    // Wait until both nodes are visible.
    for _ in 0..100 {
        let replies = client.liveliness().get(keys::alive_all("rx60")).await.unwrap();
        let mut n = 0;
        while let Ok(r) = replies.recv_async().await {
            if r.result().is_ok() {
                n += 1;
            }
        }
        if n == 2 {
            return Net { client, stop };
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("kinematics nodes did not come up");
}

async fn ask(client: &zenoh::Session, key: &str, payload: Vec<u8>) -> Vec<Result<Vec<u8>, Vec<u8>>> {
    let replies = client
        .get(key)
        .payload(payload)
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .await
        .unwrap();
    let mut out = Vec::new();
    while let Ok(r) = replies.recv_async().await {
        out.push(match r.result() {
            Ok(s) => Ok(s.payload().to_bytes().into_owned()),
            Err(e) => Err(e.payload().to_bytes().into_owned()),
        });
    }
    out
}

#[tokio::test(flavor = "multi_thread")]
async fn remote_fk_and_ik_answer_like_the_library() {
    let net = start().await;
    let m = presets::rx60();
    let q = vec![0.2, 0.3, 1.2, -0.4, 0.8, 0.1];
    // FK.
    let out = ask(
        &net.client,
        &keys::kin("rx60", "analytic", KinService::Fk),
        encode(&FkRequest { v: VERSION, joints: q.clone() }).unwrap(),
    )
    .await;
    assert_eq!(out.len(), 1);
    let fk: FkReply = decode(out[0].as_ref().unwrap()).unwrap();
    let local = m.fk(&q).unwrap().translation.vector;
    for i in 0..3 {
        assert!((fk.flange.position_m[i] - local[i]).abs() < 1e-15);
    }
    // IK of that pose, from the closed-form node by name.
    let req = IkRequest { v: VERSION, pose: fk.flange, current: q.clone(), options: IkOptionsMsg::default() };
    let out = ask(&net.client, &keys::kin("rx60", "analytic", KinService::Ik), encode(&req).unwrap()).await;
    let r: IkReply = decode(out[0].as_ref().unwrap()).unwrap();
    assert_eq!((r.solver.as_str(), &r.status, r.solutions.len()), ("analytic", &IkStatusMsg::Exact, 8));
    for (a, b) in r.chosen_joints().unwrap().iter().zip(&q) {
        assert!((a - b).abs() < 1e-9);
    }
    assert!(r.time_us > 0.0);
    // All solvers at once, side by side.
    let out = ask(&net.client, &keys::kin("rx60", "*", KinService::Ik), encode(&req).unwrap()).await;
    let mut names: Vec<String> = out.iter().map(|o| decode::<IkReply>(o.as_ref().unwrap()).unwrap().solver).collect();
    names.sort();
    assert_eq!(names, ["analytic", "jacobian"]);
    let _ = net.stop.send(true);
}

/// Per-client fairness (issue 27): requests wait in their client's turn (`?client=`, the
/// client library's session id), so one client's flood of batches cannot hold up another
/// client's request behind it. Sixteen 5 000-pose batches of the iterative solver from one
/// client, then one small batch from another while most of the flood still waits: it is
/// answered after at most two more of the flood's per worker (the one solving, and one
/// whose turn came first) — in first-come order it would wait for all queued before it.
#[tokio::test(flavor = "multi_thread")]
async fn one_clients_flood_of_batches_does_not_hold_up_another_clients_request() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let net = start().await;
    let m = presets::rx60();
    let seed = vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let batch = |n: usize| {
        let poses = (0..n)
            .map(|i| PoseMsg::from_pose(&m.fk(&[0.1 + i as f64 * 1e-5, 0.5, 1.5, 0.0, 0.8, 0.0]).unwrap()))
            .collect();
        encode(&IkBatchRequest {
            v: VERSION,
            poses,
            seed: seed.clone(),
            chain: false,
            options: IkOptionsMsg::default(),
        })
        .unwrap()
    };
    let key = keys::kin("rx60", "jacobian", KinService::IkBatch);
    let flooded = Arc::new(AtomicUsize::new(0));
    let ask_as = |client: &'static str, body: Vec<u8>, count: Option<Arc<AtomicUsize>>| {
        let (c, key) = (net.client.clone(), format!("{key}?client={client}"));
        tokio::spawn(async move {
            let replies = c.get(key).payload(body).timeout(Duration::from_secs(60)).await.unwrap();
            let r = replies.recv_async().await.expect("an answer");
            let ok = r.result().is_ok_and(|s| decode::<IkBatchReply>(&s.payload().to_bytes()).is_ok());
            assert!(ok, "{client}: not a batch answer");
            if let Some(n) = count {
                n.fetch_add(1, Ordering::SeqCst);
            }
        })
    };
    let big = batch(5000);
    let flood: Vec<_> = (0..16).map(|_| ask_as("flood", big.clone(), Some(flooded.clone()))).collect();
    // Asked once the flood's first answer came: its sixteen were sent together before it.
    let t = std::time::Instant::now();
    while flooded.load(Ordering::SeqCst) == 0 {
        assert!(t.elapsed() < Duration::from_secs(30), "the flood is never answered");
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let at_send = flooded.load(Ordering::SeqCst);
    ask_as("other", batch(1), None).await.unwrap();
    let at_answer = flooded.load(Ordering::SeqCst);
    for f in flood {
        f.await.unwrap();
    }
    eprintln!("the other client's batch, sent after {at_send} of the flood's 16 answers, came after {at_answer}");
    let ahead_bound = 2 * kinematics_node::client_workers();
    assert!(
        16 - at_send > ahead_bound + 2,
        "too little of the flood left when the other client asked ({at_send} of 16 answered): no test"
    );
    // Each worker may finish the flood's batch it was solving and then one more whose turn
    // came before the other client's request was queued.
    let ahead = 2 * kinematics_node::client_workers();
    assert!(
        at_answer - at_send <= ahead,
        "held up behind {} of the flood's batches (bound {ahead})",
        at_answer - at_send
    );
    let _ = net.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn batch_ik_solves_a_path() {
    let net = start().await;
    let m = presets::rx60();
    let mut q = vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let mut poses = Vec::new();
    for _ in 0..500 {
        q[0] += 0.002;
        q[1] += 0.001;
        poses.push(PoseMsg::from_pose(&m.fk(&q).unwrap()));
    }
    let req = IkBatchRequest {
        v: VERSION,
        poses,
        seed: vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0],
        chain: true,
        options: IkOptionsMsg::default(),
    };
    for solver in ["analytic", "jacobian"] {
        let out = ask(&net.client, &keys::kin("rx60", solver, KinService::IkBatch), encode(&req).unwrap()).await;
        let r: IkBatchReply = decode(out[0].as_ref().unwrap()).unwrap();
        assert_eq!(r.results.len(), 500);
        assert!(r.results.iter().all(|i| i.status == IkStatusMsg::Exact && i.joints.is_some()), "{solver}");
        let last = r.results[499].joints.as_ref().unwrap();
        for (a, b) in last.iter().zip(&q) {
            assert!((a - b).abs() < 1e-6, "{solver}: {last:?} vs {q:?}");
        }
    }
    let _ = net.stop.send(true);
}

#[tokio::test(flavor = "multi_thread")]
async fn malformed_requests_get_typed_error_replies_and_the_node_keeps_serving() {
    let net = start().await;
    let key = keys::kin("rx60", "analytic", KinService::Ik);
    let pose = r#"{"position_m":[0.3,0.0,0.5],"quaternion_wxyz":[1,0,0,0]}"#;
    let cases: Vec<(Vec<u8>, ErrorCode)> = vec![
        (b"".to_vec(), ErrorCode::Malformed),
        (b"\xff\xfe".to_vec(), ErrorCode::Malformed),
        (b"{\"v\":2,\"pose\":".to_vec(), ErrorCode::Malformed),
        (format!(r#"{{"v":9,"pose":{pose},"current":[0,0,0,0,0,0]}}"#).into_bytes(), ErrorCode::WrongVersion),
        (format!(r#"{{"v":2,"pose":{pose},"current":[0,0,0]}}"#).into_bytes(), ErrorCode::InvalidValue),
        (format!(r#"{{"v":2,"pose":{pose},"current":[0,0,0,0,0,null]}}"#).into_bytes(), ErrorCode::Malformed),
        (
            br#"{"v":2,"pose":{"position_m":[0,0,0],"quaternion_wxyz":[0.5,0,0,0]},"current":[0,0,0,0,0,0]}"#.to_vec(),
            ErrorCode::InvalidValue,
        ),
        (format!(r#"{{"v":2,"pose":{pose},"current":[0,0,0,0,0,0],"turbo":true}}"#).into_bytes(), ErrorCode::Malformed),
        // Positional: a message read as an array is refused, at the top and inside.
        (format!(r#"[2, {pose}, [0,0,0,0,0,0]]"#).into_bytes(), ErrorCode::Malformed),
        (br#"{"v":2,"pose":[[0.3,0,0.5],[1,0,0,0]],"current":[0,0,0,0,0,0]}"#.to_vec(), ErrorCode::Malformed),
        // A budget that would hold the node: refused by its size.
        (
            format!(r#"{{"v":2,"pose":{pose},"current":[0,0,0,0,0,0],"options":{{"time_budget_ms":15000}}}}"#)
                .into_bytes(),
            ErrorCode::TooLarge,
        ),
    ];
    for (payload, code) in cases {
        let out = ask(&net.client, &key, payload.clone()).await;
        assert_eq!(out.len(), 1, "{:?}", String::from_utf8_lossy(&payload));
        let e: ErrorReply = decode(out[0].as_ref().expect_err("an error reply")).unwrap();
        assert_eq!(e.code, code, "{}: {}", String::from_utf8_lossy(&payload), e.message);
    }
    // A pose 50 m away is a valid request with an `unreachable` answer (beyond 100 m a
    // coordinate is out of the wire's range).
    let far = IkRequest {
        v: VERSION,
        pose: PoseMsg { position_m: [50.0, 0.0, 0.0], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] },
        current: vec![0.0; 6],
        options: IkOptionsMsg::default(),
    };
    let out = ask(&net.client, &key, encode(&far).unwrap()).await;
    let r: IkReply = decode(out[0].as_ref().unwrap()).unwrap();
    assert!(matches!(r.status, IkStatusMsg::Unreachable { distance_m } if distance_m > 49.0));
    // An oversized batch is refused by its size, not queued.
    let big = IkBatchRequest {
        v: VERSION,
        poses: vec![PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] }; MAX_BATCH + 1],
        seed: vec![0.0; 6],
        chain: true,
        options: IkOptionsMsg::default(),
    };
    let out = ask(&net.client, &keys::kin("rx60", "analytic", KinService::IkBatch), encode(&big).unwrap()).await;
    let e: ErrorReply = decode(out[0].as_ref().expect_err("refused")).unwrap();
    assert_eq!(e.code, ErrorCode::TooLarge);
    assert!(e.message.contains("MAX_BATCH"), "{}", e.message);
    let _ = net.stop.send(true);
}

/// The binary batch (issue 29): a request in the binary layout, marked by its zenoh
/// encoding, is answered in that layout and encoding, with the same results as the same
/// request in JSON (answered in JSON: JSON clients keep working); a binary request that
/// does not decode gets the typed JSON error, and the node keeps serving.
#[tokio::test(flavor = "multi_thread")]
async fn a_binary_batch_is_answered_in_binary_with_the_answers_of_its_json() {
    use zenarm_wire::codec::binary::{binary_encoding_of, decode_binary, encode_binary, is_binary};
    let net = start().await;
    let m = presets::rx60();
    let mut q = vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let mut poses = Vec::new();
    for _ in 0..300 {
        q[0] += 0.002;
        q[2] -= 0.001;
        poses.push(PoseMsg::from_pose(&m.fk(&q).unwrap()));
    }
    // One pose far out of reach, answered for its nearest reachable point.
    poses.push(PoseMsg { position_m: [3.0, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] });
    let req = IkBatchRequest {
        v: VERSION,
        poses,
        seed: vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0],
        chain: true,
        options: IkOptionsMsg { nearest_reachable: true, ..Default::default() },
    };
    let key = keys::kin("rx60", "analytic", KinService::IkBatch);
    let bin = zenoh::bytes::Encoding::from(binary_encoding_of::<IkBatchRequest>());
    let ask_as = |payload: Vec<u8>, enc: Option<zenoh::bytes::Encoding>| {
        let (client, key) = (net.client.clone(), key.clone());
        async move {
            let mut g = client.get(&key).payload(payload).timeout(Duration::from_secs(5));
            if let Some(e) = enc {
                g = g.encoding(e);
            }
            let r = g.await.unwrap().recv_async().await.unwrap();
            match r.result() {
                Ok(s) => Ok((s.encoding().to_string(), s.payload().to_bytes().into_owned())),
                Err(e) => Err((e.encoding().to_string(), e.payload().to_bytes().into_owned())),
            }
        }
    };
    let (enc, bytes) = ask_as(encode_binary(&req).unwrap(), Some(bin.clone())).await.unwrap();
    assert!(is_binary(&enc), "answered as {enc}");
    let b: IkBatchReply = decode_binary(&bytes).unwrap();
    let (enc, bytes) = ask_as(encode(&req).unwrap(), None).await.unwrap();
    assert!(enc.starts_with("application/json"), "answered as {enc}");
    let j: IkBatchReply = decode(&bytes).unwrap();
    assert_eq!(b.results, j.results);
    assert_eq!(b.results.len(), 301);
    assert!(b.results[..300].iter().all(|i| i.status == IkStatusMsg::Exact));
    assert!(matches!(b.results[300].status, IkStatusMsg::Approximate { .. }), "{:?}", b.results[300]);
    // JSON bytes sent as binary, a cut frame, a NaN: typed errors in JSON.
    let mut cut = encode_binary(&req).unwrap();
    cut.truncate(cut.len() - 3);
    let mut nan = encode_binary(&req).unwrap();
    nan[16 + 48..16 + 56].copy_from_slice(&f64::NAN.to_le_bytes());
    for (payload, code) in
        [(encode(&req).unwrap(), ErrorCode::Malformed), (cut, ErrorCode::Malformed), (nan, ErrorCode::InvalidValue)]
    {
        let (enc, bytes) = ask_as(payload, Some(bin.clone())).await.expect_err("an error reply");
        assert!(enc.starts_with("application/json"), "{enc}");
        let e: ErrorReply = decode(&bytes).unwrap();
        assert_eq!(e.code, code, "{}", e.message);
    }
    // Still serving.
    let (_, bytes) = ask_as(encode_binary(&req).unwrap(), Some(bin)).await.unwrap();
    assert_eq!(decode_binary::<IkBatchReply>(&bytes).unwrap().results.len(), 301);
    let _ = net.stop.send(true);
}

/// A kinematics node as the replica `instance` of its solver on a free loopback port, and
/// a client connected to it once the replica's token is seen; send `true` to stop it.
async fn replica(
    solver: std::sync::Arc<dyn zenarm_kinematics::ik::IkSolver>,
    instance: &'static str,
) -> (zenoh::Session, tokio::sync::watch::Sender<bool>) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().unwrap());
    let node = zenoh::open(
        NetConfig { listen: vec![endpoint.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap(),
    )
    .await
    .unwrap();
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let token = keys::kin_alive("rx60", solver.name(), instance);
    tokio::spawn(async move {
        kinematics_node::run_as(node, "rx60", solver, instance, async move {
            let _ = rx.changed().await;
        })
        .await
        .unwrap();
    });
    let client = zenoh::open(NetConfig::connect_to(endpoint).to_zenoh().unwrap()).await.unwrap();
    for _ in 0..100 {
        let replies = client.liveliness().get(&token).await.unwrap();
        if replies.recv_async().await.is_ok_and(|r| r.result().is_ok()) {
            return (client, stop);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("the replica {instance} did not come up");
}

/// One binary batch request to `key`: the reply (binary, its bytes) or the error reply;
/// panics on silence.
async fn ask_binary(client: &zenoh::Session, key: &str, payload: Vec<u8>) -> Result<Vec<u8>, ErrorReply> {
    use zenarm_wire::codec::binary::{binary_encoding_of, is_binary};
    let bin = zenoh::bytes::Encoding::from(binary_encoding_of::<IkBatchRequest>());
    let replies = client.get(key).payload(payload).encoding(bin).timeout(Duration::from_secs(5)).await.unwrap();
    let r = replies.recv_async().await.unwrap_or_else(|_| panic!("no answer on {key}"));
    match r.result() {
        Ok(s) => {
            assert!(is_binary(&s.encoding().to_string()), "a reply in {}", s.encoding());
            Ok(s.payload().to_bytes().into_owned())
        }
        Err(e) => Err(decode::<ErrorReply>(&e.payload().to_bytes()).unwrap()),
    }
}

/// A solver that counts its solves (the one it wraps does the work).
struct Counting(std::sync::Arc<dyn zenarm_kinematics::ik::IkSolver>, std::sync::atomic::AtomicUsize);

impl zenarm_kinematics::ik::IkSolver for Counting {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn model(&self) -> &zenarm_kinematics::RobotModel {
        self.0.model()
    }
    fn solve(
        &self,
        target: &zenarm_kinematics::Pose,
        current: &[f64],
        options: &zenarm_kinematics::ik::IkOptions,
    ) -> zenarm_kinematics::ik::IkResult {
        self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.0.solve(target, current, options)
    }
}

/// The controller asks a batch again when its answer is late (`replicas.rs`, the re-ask):
/// the replica answers a repeat of the pipeline's last batch from its last answer, the same
/// bytes, without solving it again — a slow node asked twice does not do the work twice.
/// Only the last batch is kept: another one in between is solved as before.
#[tokio::test(flavor = "multi_thread")]
async fn a_repeated_pipeline_batch_is_answered_again_without_a_second_solve() {
    use std::sync::atomic::Ordering;
    use zenarm_wire::codec::binary::{decode_binary, encode_binary};
    let counting = std::sync::Arc::new(Counting(
        SolverKind::Analytic.build(presets::rx60()).unwrap(),
        std::sync::atomic::AtomicUsize::new(0),
    ));
    let (client, stop) = replica(counting.clone(), "r1").await;
    let m = presets::rx60();
    let batch = |from: f64| {
        let mut q = vec![from, 0.5, 1.5, 0.0, 0.8, 0.0];
        let poses = (0..40)
            .map(|_| {
                q[0] += 0.002;
                PoseMsg::from_pose(&m.fk(&q).unwrap())
            })
            .collect();
        let seed = vec![from, 0.5, 1.5, 0.0, 0.8, 0.0];
        IkBatchRequest {
            v: VERSION,
            poses,
            seed,
            chain: true,
            options: IkOptionsMsg { keep_configuration: true, ..Default::default() },
        }
    };
    let key = keys::kin_replica("rx60", "analytic", "r1");
    let ask = |req: &IkBatchRequest| {
        let (client, key, payload) = (client.clone(), key.clone(), encode_binary(req).unwrap());
        async move { ask_binary(&client, &key, payload).await.unwrap() }
    };
    let (a, b) = (batch(0.0), batch(0.3));
    let solves = || counting.1.load(Ordering::Relaxed);
    let first = ask(&a).await;
    assert_eq!(solves(), 40);
    // The same bytes, its solve time too (a solve again would have its own).
    assert!(ask(&a).await == first, "a repeat is answered with the same bytes");
    assert_eq!(solves(), 40, "a repeat of the last batch is not solved again");
    let results = |bytes: &[u8]| decode_binary::<IkBatchReply>(bytes).unwrap().results;
    let other = ask(&b).await;
    assert_ne!(results(&other), results(&first));
    assert_eq!(solves(), 80);
    assert_eq!(results(&ask(&a).await), results(&first), "solved again, the same solutions");
    assert_eq!(solves(), 120, "only the last batch is kept");
    let _ = stop.send(true);
}

/// The binary batch from a careless or hostile peer, through zenoh (the codec alone is
/// fuzzed in `wire/tests/binary.rs`): 1 200 frames made from a valid one — a byte
/// overwritten, the frame cut, a byte inserted, counts and lengths set to their extremes —
/// to the solver's shared key and to a replica's own key (the pipeline's worker). Every
/// one is answered within 5 s: a typed error (JSON, a code of the protocol) or a reply
/// that decodes (a mutation can leave a valid frame); never `internal`, never silence;
/// and the node answers a valid batch exactly as before, on both keys. Bounded: 1 200
/// requests, one at a time, 120 s at most.
#[tokio::test(flavor = "multi_thread")]
async fn fuzzed_binary_batches_get_typed_answers_and_the_node_keeps_serving() {
    use zenarm_wire::codec::binary::{decode_binary, encode_binary};
    let (client, stop) = replica(SolverKind::Analytic.build(presets::rx60()).unwrap(), "f1").await;
    let m = presets::rx60();
    let mut q = vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let poses = (0..20)
        .map(|_| {
            q[0] += 0.003;
            PoseMsg::from_pose(&m.fk(&q).unwrap())
        })
        .collect();
    let req = IkBatchRequest {
        v: VERSION,
        poses,
        seed: vec![0.0, 0.5, 1.5, 0.0, 0.8, 0.0],
        chain: true,
        options: IkOptionsMsg { keep_configuration: true, ..Default::default() },
    };
    let valid = encode_binary(&req).unwrap();
    let keys = [keys::kin("rx60", "analytic", KinService::IkBatch), keys::kin_replica("rx60", "analytic", "f1")];
    let ask = |key: String, payload: Vec<u8>| {
        let client = client.clone();
        async move { ask_binary(&client, &key, payload).await.map_err(|e| e.code) }
    };
    let reference = decode_binary::<IkBatchReply>(&ask(keys[0].clone(), valid.clone()).await.unwrap()).unwrap();
    let mut rng = fastrand::Rng::with_seed(29);
    let started = std::time::Instant::now();
    let (mut errors, mut replies) = (std::collections::BTreeMap::new(), 0usize);
    for i in 0..1200 {
        let mut f = valid.clone();
        match i % 5 {
            0 => {
                let k = rng.usize(0..f.len());
                f[k] = rng.u8(..);
            }
            1 => f.truncate(rng.usize(0..f.len())),
            2 => f.insert(rng.usize(0..f.len()), rng.u8(..)),
            3 => {
                // A count or length field (the header's first 16 bytes) at an extreme.
                let k = 4 * rng.usize(1..4);
                f[k..k + 4].copy_from_slice(&[u32::MAX, 0, 1 << 31, 7][rng.usize(0..4)].to_le_bytes());
            }
            _ => {
                let k = rng.usize(0..f.len());
                f.truncate(k);
                f.extend((0..rng.usize(0..64)).map(|_| rng.u8(..)));
            }
        }
        match ask(keys[i % 2].clone(), f).await {
            Ok(bytes) => {
                decode_binary::<IkBatchReply>(&bytes).unwrap();
                replies += 1;
            }
            Err(code) => {
                assert_ne!(code, ErrorCode::Internal, "frame {i}");
                *errors.entry(code.as_str()).or_insert(0usize) += 1;
            }
        }
        assert!(started.elapsed() < Duration::from_secs(120), "bounded in time");
    }
    eprintln!("1 200 fuzzed binary batches: {replies} valid replies, errors {errors:?}");
    assert!(errors.values().sum::<usize>() > 600, "the mutations were mostly refused: {errors:?}");
    for key in &keys {
        let after = decode_binary::<IkBatchReply>(&ask(key.clone(), valid.clone()).await.unwrap()).unwrap();
        assert_eq!(after.results, reference.results, "{key}: still serving, the same answers");
    }
    let _ = stop.send(true);
}
