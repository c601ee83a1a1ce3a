//! Kinematics over zenoh, in one run on loopback (two sessions, TCP): a raw get/reply of
//! a 48-byte payload against an IK request through the kinematics node (overhead ratio at
//! p50), and batch IK throughput (solutions per second).
//!
//! Criterion measures a raw get/reply and an IK request side by side; the table after it
//! gives the interleaved p50 and p99 of each (a latency's tail, which criterion does not
//! report) and the batch throughput. `docs/performance.md` records them.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // bench code

use std::time::{Duration, Instant};

use criterion::Criterion;

use zenarm_kinematics::model::presets;
use zenarm_nodes::kinematics_node::{self, SolverKind};
use zenarm_nodes::net::{NetConfig, free_loopback_port};
use zenarm_wire::codec::binary::{binary_encoding_of, decode_binary, encode_binary, is_binary};
use zenarm_wire::codec::{decode, encode};
use zenarm_wire::keys::{KinService, kin};
use zenarm_wire::msg::*;

const N: usize = 3000;

/// Interleaved rounds of the batch comparison (in-process, JSON, binary): enough that a
/// VM's bursts of stolen time do not decide the median.
const ROUNDS: usize = 21;

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

async fn round_trip(client: &zenoh::Session, key: &str, payload: &[u8]) -> f64 {
    let t0 = Instant::now();
    let replies = client.get(key).payload(payload.to_vec()).timeout(Duration::from_secs(5)).await.unwrap();
    let r = replies.recv_async().await.unwrap();
    let _ = r.result().unwrap().payload().to_bytes();
    t0.elapsed().as_secs_f64() * 1e6
}

fn main() {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(run(&rt));
}

/// Criterion: `n` round trips of each request, timed as one.
fn criterion_part(rt: &tokio::runtime::Runtime, client: &zenoh::Session, ik_key: &str, req: &[u8]) {
    let mut c = Criterion::default().configure_from_args();
    let mut g = c.benchmark_group("zenoh_round_trip_loopback");
    g.sample_size(30);
    for (name, key, payload) in
        [("raw get-reply 48 B", "bench/raw", &[1u8; 48][..]), ("IK through the node", ik_key, req)]
    {
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                // Criterion's loop is synchronous: each sample runs on a thread of its own
                // that blocks on the runtime the sessions live in.
                std::thread::scope(|s| {
                    s.spawn(|| {
                        rt.block_on(async {
                            let t0 = Instant::now();
                            for _ in 0..iters {
                                round_trip(client, key, payload).await;
                            }
                            t0.elapsed()
                        })
                    })
                    .join()
                    .unwrap()
                })
            })
        });
    }
    g.finish();
    c.final_summary();
}

async fn run(rt: &tokio::runtime::Runtime) {
    let port = free_loopback_port().unwrap();
    let ep = format!("tcp/127.0.0.1:{port}");
    let node =
        zenoh::open(NetConfig { listen: vec![ep.clone()], connect: vec![], config_file: None }.to_zenoh().unwrap())
            .await
            .unwrap();
    // The raw baseline: a queryable that answers 48 bytes.
    let raw = node.declare_queryable("bench/raw").await.unwrap();
    tokio::spawn(async move {
        while let Ok(q) = raw.recv_async().await {
            let _ = q.reply("bench/raw", vec![7u8; 48]).await;
        }
    });
    let solver = SolverKind::Analytic.build(presets::rx60()).unwrap();
    let n2 = node.clone();
    tokio::spawn(async move {
        kinematics_node::run(n2, "rx60", solver, std::future::pending()).await.unwrap();
    });
    let client = zenoh::open(NetConfig::connect_to(ep).to_zenoh().unwrap()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;

    let m = presets::rx60();
    let q = [0.2, 0.4, 1.2, 0.1, 0.7, -0.2];
    let req = encode(&IkRequest {
        v: VERSION,
        pose: PoseMsg::from_pose(&m.fk(&q).unwrap()),
        current: q.to_vec(),
        options: IkOptionsMsg::default(),
    })
    .unwrap();
    let ik_key = kin("rx60", "analytic", KinService::Ik);
    tokio::task::block_in_place(|| criterion_part(rt, &client, &ik_key, &req));
    let (mut a, mut b) = (Vec::with_capacity(N), Vec::with_capacity(N));
    for _ in 0..200 {
        round_trip(&client, "bench/raw", &[1u8; 48]).await;
        round_trip(&client, &ik_key, &req).await;
    }
    for _ in 0..N {
        a.push(round_trip(&client, "bench/raw", &[1u8; 48]).await);
        b.push(round_trip(&client, &ik_key, &req).await);
    }
    let (a50, a99, b50, b99) = (pct(&mut a, 0.5), pct(&mut a, 0.99), pct(&mut b, 0.5), pct(&mut b, 0.99));
    println!("\nzenoh get/reply on loopback (TCP, two sessions in one process), {N} interleaved round trips each");
    println!("| request | p50 µs | p99 µs | ratio at p50 |");
    println!("|---|---:|---:|---:|");
    println!("| raw get/reply, 48 B | {a50:.0} | {a99:.0} | 1.00 |");
    println!(
        "| IK through the kinematics node (analytic, 8 solutions, {} B request) | {b50:.0} | {b99:.0} | {:.2} |",
        req.len(),
        b50 / a50
    );

    // Batch throughput: a 10 000-pose path in one request, in JSON and in the binary
    // layout, interleaved with the same solves in-process (the ceiling).
    let mut qq = [0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let targets: Vec<zenarm_kinematics::Pose> = (0..MAX_BATCH)
        .map(|_| {
            qq[0] += 0.0002;
            qq[2] -= 0.0001;
            m.fk(&qq).unwrap()
        })
        .collect();
    let seed = [0.0, 0.5, 1.5, 0.0, 0.8, 0.0];
    let request = IkBatchRequest {
        v: VERSION,
        poses: targets.iter().map(PoseMsg::from_pose).collect(),
        seed: seed.to_vec(),
        chain: true,
        options: IkOptionsMsg::default(),
    };
    let key = kin("rx60", "analytic", KinService::IkBatch);
    let bin = zenoh::bytes::Encoding::from(binary_encoding_of::<IkBatchRequest>());
    let in_process = SolverKind::Analytic.build(presets::rx60()).unwrap();
    let o = zenarm_kinematics::ik::IkOptions::default();
    let (mut json_rates, mut bin_rates, mut local_rates) = (Vec::new(), Vec::new(), Vec::new());
    let (mut json_bytes, mut bin_bytes) = (0, 0);
    for _ in 0..ROUNDS {
        // In-process: the same chained solves, the same options, nothing encoded — on a
        // thread of its own, as the node solves on its worker thread.
        let rate = std::thread::scope(|sc| {
            sc.spawn(|| {
                let t0 = Instant::now();
                let mut s = seed.to_vec();
                let mut exact = 0;
                for t in &targets {
                    let r = in_process.solve(t, &s, &o);
                    if let Some(j) = r.chosen_joints() {
                        s = j.to_vec();
                        exact += usize::from(matches!(r.status, zenarm_kinematics::ik::IkStatus::Exact));
                    }
                }
                exact as f64 / t0.elapsed().as_secs_f64()
            })
            .join()
            .unwrap()
        });
        local_rates.push(rate);
        // JSON: encode, network, decode, solve, encode, network, decode.
        let t0 = Instant::now();
        let payload = encode(&request).unwrap();
        json_bytes = payload.len();
        let replies = client.get(&key).payload(payload).timeout(Duration::from_secs(30)).await.unwrap();
        let r = replies.recv_async().await.unwrap();
        let rep: IkBatchReply = decode(&r.result().unwrap().payload().to_bytes()).unwrap();
        let dt = t0.elapsed().as_secs_f64();
        assert!(rep.results.iter().all(|i| i.status == IkStatusMsg::Exact));
        json_rates.push(rep.results.len() as f64 / dt);
        // Binary: the same, in the layout.
        let t0 = Instant::now();
        let payload = encode_binary(&request).unwrap();
        bin_bytes = payload.len();
        let replies =
            client.get(&key).payload(payload).encoding(bin.clone()).timeout(Duration::from_secs(30)).await.unwrap();
        let r = replies.recv_async().await.unwrap();
        let s = r.result().unwrap();
        assert!(is_binary(&s.encoding().to_string()));
        let rep: IkBatchReply = decode_binary(&s.payload().to_bytes()).unwrap();
        let dt = t0.elapsed().as_secs_f64();
        assert!(rep.results.iter().all(|i| i.status == IkStatusMsg::Exact));
        bin_rates.push(rep.results.len() as f64 / dt);
    }
    let (lm, jm, bm) = (pct(&mut local_rates, 0.5), pct(&mut json_rates, 0.5), pct(&mut bin_rates, 0.5));
    println!(
        "\nbatch IK, {MAX_BATCH} chained poses per request, median of {ROUNDS} interleaved rounds (end to end: encode, network, solve, reply, decode)"
    );
    println!("| path | request | solutions/s | ratio to in-process |");
    println!("|---|---:|---:|---:|");
    println!("| in-process (the same solver and solves) | — | {lm:.0} | 1.00 |");
    println!("| through the node, JSON | {} kB | {jm:.0} | {:.2} |", json_bytes / 1024, jm / lm);
    println!("| through the node, binary layout | {} kB | {bm:.0} | {:.2} |", bin_bytes / 1024, bm / lm);

    // The codecs alone on the same request and its reply: JSON, CBOR (ciborium, a
    // well-kept serde format) and the layout — encode + decode of both, median of 7.
    let reply = handle_reply(&in_process, &request);
    let mut times: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    let mut sizes = [0usize; 3];
    for _ in 0..7 {
        let t0 = Instant::now();
        let (a, b) = (encode(&request).unwrap(), encode(&reply).unwrap());
        let _: (IkBatchRequest, IkBatchReply) = (decode(&a).unwrap(), decode(&b).unwrap());
        times[0].push(t0.elapsed().as_secs_f64() * 1e3);
        sizes[0] = a.len() + b.len();
        let t0 = Instant::now();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        ciborium::into_writer(&request, &mut a).unwrap();
        ciborium::into_writer(&reply, &mut b).unwrap();
        let back: IkBatchRequest = ciborium::from_reader(&a[..]).unwrap();
        let back_reply: IkBatchReply = ciborium::from_reader(&b[..]).unwrap();
        times[1].push(t0.elapsed().as_secs_f64() * 1e3);
        sizes[1] = a.len() + b.len();
        assert_eq!(back.poses.len(), MAX_BATCH);
        assert_eq!(back_reply.results.len(), MAX_BATCH);
        let t0 = Instant::now();
        let (a, b) = (encode_binary(&request).unwrap(), encode_binary(&reply).unwrap());
        let _: (IkBatchRequest, IkBatchReply) = (decode_binary(&a).unwrap(), decode_binary(&b).unwrap());
        times[2].push(t0.elapsed().as_secs_f64() * 1e3);
        sizes[2] = a.len() + b.len();
    }
    println!("\ncodecs alone: encode + decode of the {MAX_BATCH}-pose request and its reply, median of 7");
    println!("| codec | bytes (request + reply) | ms | µs per pose |");
    println!("|---|---:|---:|---:|");
    for (k, name) in ["JSON (serde_json, strict)", "CBOR (ciborium)", "binary layout"].iter().enumerate() {
        let t = pct(&mut times[k], 0.5);
        println!("| {name} | {} | {t:.2} | {:.3} |", sizes[k], t * 1e3 / MAX_BATCH as f64);
    }
}

/// The node's answer to `request`, computed here (for the codec comparison).
fn handle_reply(
    solver: &std::sync::Arc<dyn zenarm_kinematics::ik::IkSolver>,
    request: &IkBatchRequest,
) -> IkBatchReply {
    kinematics_node::handle_ik_batch(solver.as_ref(), &encode(request).unwrap()).unwrap()
}
