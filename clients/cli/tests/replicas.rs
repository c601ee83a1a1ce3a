//! Issue 18: remote kinematics that survive the loss of a node. A controller and
//! kinematics replicas as separate processes on loopback; 300 mm lines at 50 mm/s through
//! two replicas while one is frozen (`kill -STOP`), one is killed (`kill -9`), a new one is
//! added mid-line, and at last every one is killed.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

mod common;

use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::Killed;
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::StateMsg;

fn zenarm(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_zenarm")).args(args).output().expect("zenarm runs")
}

/// How the processes meet: peers connected to the controller's endpoint, or zenoh clients
/// of a `zenarm router` (with its configuration file written for the test's port).
enum Net {
    Direct { ep: String },
    Router { client: std::path::PathBuf, _router: Killed },
}

impl Net {
    fn direct() -> Self {
        let port = zenarm_nodes::net::free_loopback_port().expect("port");
        Net::Direct { ep: format!("tcp/127.0.0.1:{port}") }
    }

    fn router() -> Self {
        let port = zenarm_nodes::net::free_loopback_port().expect("port");
        let ep = format!("tcp/127.0.0.1:{port}");
        let router = Killed(
            Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(["router", "--listen", &ep])
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn the router"),
        );
        // The shipped client configuration, pointed at this router's port.
        let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/router/client.json5");
        let text = std::fs::read_to_string(shipped).expect("config/router/client.json5");
        assert!(text.contains("tcp/127.0.0.1:7447"), "the shipped client configuration names the default router");
        let dir = std::env::temp_dir().join(format!("zenarm-replicas-{}-{port}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let client = dir.join("client.json5");
        std::fs::write(&client, text.replace("tcp/127.0.0.1:7447", &ep)).expect("write");
        std::thread::sleep(Duration::from_millis(300));
        Net::Router { client, _router: router }
    }

    /// The arguments of a command line client (and of the controller and the replicas).
    fn client_args(&self) -> Vec<String> {
        match self {
            Net::Direct { ep } => vec!["--connect".into(), ep.clone()],
            Net::Router { client, .. } => vec!["--zenoh-config".into(), client.display().to_string()],
        }
    }

    fn controller(&self) -> Killed {
        let args = match self {
            Net::Direct { ep } => vec!["--listen".into(), ep.clone()],
            Net::Router { .. } => self.client_args(),
        };
        Killed(
            Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(["controller", "--no-realtime"])
                .args(args)
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn the controller"),
        )
    }

    fn replica(&self, instance: &str) -> Killed {
        let mut args = self.client_args();
        if let Net::Direct { .. } = self {
            let port = zenarm_nodes::net::free_loopback_port().expect("port");
            args.extend(["--listen".into(), format!("tcp/127.0.0.1:{port}")]);
        }
        Killed(
            Command::new(env!("CARGO_BIN_EXE_zenarm"))
                .args(["kinematics", "--solver", "analytic", "--instance", instance])
                .args(args)
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn a kinematics replica"),
        )
    }

    async fn session(&self) -> zenoh::Session {
        let cfg = match self {
            Net::Direct { ep } => zenarm_nodes::net::NetConfig::connect_to(ep.clone()).to_zenoh().expect("config"),
            Net::Router { client, .. } => zenoh::Config::from_file(client).expect("client config"),
        };
        zenoh::open(cfg).await.expect("session")
    }

    fn run(&self, args: &[&str]) -> std::process::Output {
        let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        a.extend(self.client_args());
        zenarm(&a)
    }
}

fn signal(p: &Killed, sig: &str) {
    assert!(Command::new("kill").args([sig, &p.0.id().to_string()]).status().expect("kill").success());
}

/// The replicas whose tokens are live.
async fn live(s: &zenoh::Session) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(r) = s.liveliness().get(keys::alive_all("rx60")).timeout(Duration::from_secs(1)).await {
        while let Ok(reply) = r.recv_async().await {
            if let Ok(sample) = reply.result() {
                if let Some((_, i)) = keys::replica_of(sample.key_expr().as_str()) {
                    out.push(i.to_string());
                }
            }
        }
    }
    out.sort();
    out
}

async fn until_live(s: &zenoh::Session, want: &[&str]) {
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        let l = live(s).await;
        if want.iter().all(|w| l.iter().any(|x| x == w)) {
            return;
        }
        assert!(Instant::now() < end, "replicas {want:?} never all live: {l:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Every state message from the subscription's start.
struct States(Arc<Mutex<Vec<StateMsg>>>, #[allow(dead_code)] zenoh::pubsub::Subscriber<()>);

async fn states(s: &zenoh::Session) -> States {
    let v = Arc::new(Mutex::new(Vec::new()));
    let w = v.clone();
    let sub = s
        .declare_subscriber(keys::state("rx60"))
        .callback(move |m| {
            if let Ok(x) = decode::<StateMsg>(&m.payload().to_bytes()) {
                w.lock().unwrap().push(x);
            }
        })
        .await
        .expect("subscriber");
    States(v, sub)
}

/// The largest distance (mm) of the TCP from the segment a–b (mm) over the states.
fn deviation(states: &[StateMsg], a: [f64; 3], b: [f64; 3]) -> f64 {
    let (a, b) = (nalgebra::Vector3::from(a), nalgebra::Vector3::from(b));
    states
        .iter()
        .map(|m| {
            let p = nalgebra::Vector3::from(m.state.tcp_m) * 1e3;
            let ab = b - a;
            let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            (a + ab * t - p).norm()
        })
        .fold(0.0, f64::max)
}

const Y0: f64 = -150.0;
const Y1: f64 = 150.0;
const AT: [f64; 2] = [350.0, 380.0]; // x, z (mm)

fn point(y: f64) -> [f64; 3] {
    [AT[0], y, AT[1]]
}

/// `zenarm move-l` to y at `speed` mm/s, started now; its output when it ends.
fn move_to(net: &Net, y: f64, speed: f64) -> std::thread::JoinHandle<std::process::Output> {
    let mut args: Vec<String> = ["move-l", &format!("{}", AT[0]), &format!("{y}"), &format!("{}", AT[1])]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(["180", "15", "180", "--speed-mm-s", &format!("{speed}")].map(String::from));
    args.extend(net.client_args());
    std::thread::spawn(move || zenarm(&args))
}

/// What a line through the replicas came to.
#[derive(Debug)]
struct Line {
    /// The largest distance of the TCP from the line (mm).
    dev: f64,
    /// Cycles of the motion without a set-point.
    starved: u64,
    /// Batches answered by another replica than the first asked.
    failovers: u64,
    /// The longest first-send-to-answer of those (ms), since the controller started.
    failover_max_ms: f64,
}

fn rec_last(r: &States) -> Option<StateMsg> {
    r.0.lock().unwrap().last().cloned()
}

/// The first state message of a subscription (within 2 s).
async fn first(r: &States) -> StateMsg {
    for _ in 0..200 {
        if let Some(m) = r.0.lock().unwrap().first().cloned() {
            return m;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("no state message");
}

/// A 300 mm line at 50 mm/s while `during` acts on the replicas after 2 s: it must end at
/// its target with no stop latched.
async fn line(s: &zenoh::Session, net: &Net, from: f64, to: f64, during: impl FnOnce()) -> Line {
    let rec = states(s).await;
    let p0 = first(&rec).await.pipeline.unwrap_or_default();
    let mover = move_to(net, to, 50.0);
    tokio::time::sleep(Duration::from_secs(2)).await;
    during();
    let o = tokio::task::spawn_blocking(move || mover.join().expect("move-l thread")).await.expect("join");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "the line stopped: {err}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let all = rec.0.lock().unwrap().clone();
    let last = all.last().expect("states").clone();
    assert!(last.state.latched.is_none(), "{:?}", last.state.latched);
    let end = nalgebra::Vector3::from(last.state.tcp_m) * 1e3 - nalgebra::Vector3::from(point(to));
    assert!(end.norm() < 0.1, "ended {:.3} mm from the target", end.norm());
    let p = last.pipeline.unwrap_or_default();
    Line {
        dev: deviation(&all, point(from), point(to)),
        starved: p.starved_cycles - p0.starved_cycles,
        failovers: p.failovers - p0.failovers,
        failover_max_ms: p.failover_max_us as f64 * 1e-3,
    }
}

fn assert_clean(what: &str, l: &Line) {
    eprintln!(
        "{what}: path within {:.4} mm, {} starved, {} failed over (longest so far {:.1} ms)",
        l.dev, l.starved, l.failovers, l.failover_max_ms
    );
    assert!(l.dev < 0.1, "{what}: the path left the line by {:.4} mm", l.dev);
    assert_eq!(l.starved, 0, "{what}: starved cycles");
}

/// The four runs of issue 18 on `net`.
async fn replicas_hold(net: Net) {
    let _controller = net.controller();
    std::thread::sleep(Duration::from_millis(500));
    let a = net.replica("a");
    let b = net.replica("b");
    let s = net.session().await;
    until_live(&s, &["a", "b"]).await;
    for args in [&["power", "on"][..], &["home"]] {
        let o = net.run(args);
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let o = tokio::task::spawn_blocking({
        let m = move_to(&net, Y0, 150.0);
        move || m.join().expect("move")
    })
    .await
    .expect("join");
    assert!(o.status.success(), "to the line's start: {}", String::from_utf8_lossy(&o.stderr));
    // The load is spread: each batch of the approach went to one replica in turn.
    let rec = states(&s).await;
    let m = first(&rec).await;
    let answered = |i: &str| m.replicas.iter().find(|r| r.instance == i).map_or(0, |r| r.answered);
    let (na, nb) = (answered("a"), answered("b"));
    eprintln!("load: replica a answered {na} batches, b {nb}");
    assert!(na + nb >= 4 && na.abs_diff(nb) <= 2, "round robin over two replicas: a {na}, b {nb}");
    drop(rec);

    // 1. Replica `a` frozen mid-line (a hung process; its socket stays open, its token too
    //    until zenoh's lease on the link runs out): its batches go to `b` after the hedge.
    let l = line(&s, &net, Y0, Y1, || signal(&a, "-STOP")).await;
    assert_clean("a replica frozen", &l);
    assert!(l.failovers > 0, "the frozen replica's batches were answered by the other: {l:?}");
    signal(&a, "-KILL");
    drop(a);

    // 2. Replica `b` killed mid-line, with `c` there: c answers.
    let c = net.replica("c");
    until_live(&s, &["b", "c"]).await;
    let l = line(&s, &net, Y1, Y0, || signal(&b, "-KILL")).await;
    assert_clean("a replica killed", &l);
    drop(b);

    // 3. A replica added while a line runs, then the only other one killed: the new one
    //    carries the rest of the line.
    let d = Arc::new(Mutex::new(None));
    let d2 = d.clone();
    let at = &net;
    let l = line(&s, &net, Y0, Y1, move || {
        *d2.lock().unwrap() = Some(at.replica("d"));
        std::thread::sleep(Duration::from_millis(1500));
        signal(&c, "-KILL");
        drop(c);
    })
    .await;
    assert_clean("a replica added, the other killed", &l);

    // 4. Every replica killed mid-line: the controlled stop, with its cause.
    let rec = states(&s).await;
    let mover = move_to(&net, Y0, 50.0);
    tokio::time::sleep(Duration::from_secs(2)).await;
    if let Some(d) = d.lock().unwrap().take() {
        signal(&d, "-KILL");
    }
    let o = tokio::task::spawn_blocking(move || mover.join().expect("thread")).await.expect("join");
    assert!(!o.status.success(), "the line cannot finish without a replica");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("ik-pipeline-watchdog"), "{err}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let last = rec_last(&rec).expect("states");
    assert_eq!(last.state.latched.map(|l| l.cause), Some("ik-pipeline-watchdog".to_string()));
    assert!(last.state.velocities.iter().all(|v| v.abs() < 1e-6), "at rest after the stop");
}

/// Runs `f` on a multi-threaded runtime of its own.
fn block_on<F: std::future::Future>(f: F) -> F::Output {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime").block_on(f)
}

#[test]
fn lines_go_on_through_a_frozen_a_killed_and_an_added_replica_and_stop_when_none_is_left() {
    let _turn = common::one_controller_at_a_time();
    block_on(replicas_hold(Net::direct()));
}

#[test]
fn the_same_through_a_zenoh_router_with_every_node_its_client() {
    let _turn = common::one_controller_at_a_time();
    block_on(replicas_hold(Net::router()));
}

/// One kill of the failover runs.
#[derive(Debug, Clone, Copy)]
struct Kill {
    frozen: bool,
    /// Batches failed over within the kill's window.
    failovers: u64,
    /// The longest first-send-to-answer of those (ms; 0 when none was needed).
    failover_ms: f64,
}

/// `kills` kills of replicas (the `i`th frozen if `frozen(i)`, else killed), 1.5 s apart, while lines run
/// back and forth; a fresh replica replaces each. Every line must complete with no starved
/// cycle; returns each kill's failovers.
async fn failovers(kills: usize, frozen: fn(usize) -> bool) -> (Vec<Kill>, u64, f64) {
    let net = Net::direct();
    let _controller = net.controller();
    std::thread::sleep(Duration::from_millis(500));
    let mut live: std::collections::VecDeque<(String, Killed)> = std::collections::VecDeque::new();
    for i in 0..3 {
        let name = format!("r{i}");
        live.push_back((name.clone(), net.replica(&name)));
    }
    let s = net.session().await;
    until_live(&s, &["r0", "r1", "r2"]).await;
    for args in [&["power", "on"][..], &["home"]] {
        assert!(net.run(args).status.success(), "{args:?}");
    }
    let m = move_to(&net, Y0, 150.0);
    assert!(tokio::task::spawn_blocking(move || m.join().unwrap()).await.unwrap().status.success());
    let rec = states(&s).await;
    let p0 = first(&rec).await.pipeline.unwrap_or_default();
    let mut dead = Vec::new();
    let mut out = Vec::new();
    let mut n = 0usize;
    let mut y = Y1;
    while out.len() < kills {
        let mover = move_to(&net, y, 50.0);
        let line_start = Instant::now();
        tokio::time::sleep(Duration::from_millis(700)).await;
        // Kills 1.5 s apart while the line (6 s) runs.
        while line_start.elapsed() < Duration::from_millis(4800) && out.len() < kills {
            let (_, victim) = live.pop_front().expect("a replica");
            let frozen = frozen(out.len());
            let seen = rec.0.lock().unwrap().len();
            signal(&victim, if frozen { "-STOP" } else { "-KILL" });
            dead.push(victim);
            n += 1;
            let name = format!("r{}", n + 2);
            live.push_back((name.clone(), net.replica(&name)));
            tokio::time::sleep(Duration::from_millis(1500)).await;
            // The kill's window: every state message since it.
            let window: Vec<_> = rec.0.lock().unwrap()[seen..].iter().filter_map(|m| m.pipeline).collect();
            let before = rec.0.lock().unwrap()[..seen].last().and_then(|m| m.pipeline).unwrap_or_default();
            let mut k = Kill { frozen, failovers: 0, failover_ms: 0.0 };
            let mut last_count = before.failovers;
            for p in &window {
                if p.failovers > last_count {
                    k.failover_ms = k.failover_ms.max(p.last_failover_us as f64 * 1e-3);
                    last_count = p.failovers;
                }
            }
            k.failovers = last_count - before.failovers;
            out.push(k);
        }
        let o = tokio::task::spawn_blocking(move || mover.join().unwrap()).await.unwrap();
        assert!(o.status.success(), "a line with kills stopped: {}", String::from_utf8_lossy(&o.stderr));
        y = if y == Y1 { Y0 } else { Y1 };
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let last = rec_last(&rec).expect("states");
    assert!(last.state.latched.is_none(), "{:?}", last.state.latched);
    let p = last.pipeline.unwrap_or_default();
    (out, p.starved_cycles - p0.starved_cycles, p.failover_max_us as f64 * 1e-3)
}

fn report(kills: &[Kill], starved: u64, max_ms: f64) {
    for (what, frozen) in [("kill -STOP", true), ("kill -9", false)] {
        let mut v: Vec<f64> = kills.iter().filter(|k| k.frozen == frozen).map(|k| k.failover_ms).collect();
        v.sort_by(f64::total_cmp);
        let fo: u64 = kills.iter().filter(|k| k.frozen == frozen).map(|k| k.failovers).sum();
        let p50 = v.get(v.len() / 2).copied().unwrap_or_default();
        eprintln!(
            "failover report | {what} | {} kills | {fo} batches failed over | first send → another's answer, per kill: p50 {p50:.1} ms, max {:.1} ms |",
            v.len(),
            v.last().copied().unwrap_or_default()
        );
    }
    eprintln!("failover report: starved cycles {starved} (set-points lost), longest failed-over batch {max_ms:.1} ms");
}

#[test]
fn four_kills_on_running_lines_lose_no_set_point() {
    let _turn = common::one_controller_at_a_time();
    let (kills, starved, max_ms) = block_on(failovers(4, |i| i % 2 == 0));
    report(&kills, starved, max_ms);
    assert_eq!(starved, 0, "set-points lost");
    // A frozen replica's batch is answered by another within the look-ahead (200 ms).
    assert!(kills.iter().filter(|k| k.frozen).all(|k| k.failover_ms < 200.0), "{kills:?}");
    assert!(kills.iter().any(|k| k.frozen && k.failovers > 0), "a frozen replica's batches failed over: {kills:?}");
}

/// The failover table of docs/network.md: 20 replicas frozen, one every 1.5 s. Run with
/// `cargo test -p zenarm --test replicas -- --ignored --nocapture`.
#[test]
#[ignore = "report (about a minute): the failover table of docs/network.md"]
fn failover_table_twenty_frozen() {
    let _turn = common::one_controller_at_a_time();
    let (kills, starved, max_ms) = block_on(failovers(20, |_| true));
    report(&kills, starved, max_ms);
    assert_eq!(starved, 0, "set-points lost");
}

/// The same with 20 replicas killed (`kill -9`).
#[test]
#[ignore = "report (about a minute): the failover table of docs/network.md"]
fn failover_table_twenty_killed() {
    let _turn = common::one_controller_at_a_time();
    let (kills, starved, max_ms) = block_on(failovers(20, |_| false));
    report(&kills, starved, max_ms);
    assert_eq!(starved, 0, "set-points lost");
}
