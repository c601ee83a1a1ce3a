//! `zenarm cell`: several robots on one zenoh network, in simulation on loopback — a
//! `zenarm router`, and for each robot a controller and a kinematics node, every one its
//! own process and a zenoh client of the router (docs/deploy.md, a cell). With `--demo`
//! every robot draws the thesis's circle (adapted to its workspace) at the same time, and
//! the cell's figures are printed: per robot the circle's radius error, starved cycles and
//! the IK round trips; the router's share of a CPU.

use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use serde::Serialize;
use zenarm_wire::keys;
use zenarm_wire::msg::StateMsg;

use crate::demo::{self, Circle, CircleResult};
use crate::robot::{Seen, watch_states};

/// The shipped client configuration (`config/router/client.json5`), pointed at the cell's
/// router by replacing its default endpoint.
const CLIENT_CONFIG: &str = include_str!("../../../config/router/client.json5");
const SHIPPED_ROUTER: &str = "tcp/127.0.0.1:7447";

/// The default cell: two RX60s and a Puma 560.
pub const DEFAULT_ROBOTS: [&str; 3] = ["rx60-a=rx60", "rx60-b=rx60", "puma-c=puma560"];

/// At most this many robots in one `zenarm cell` (each is two processes and a 1 kHz loop).
pub const MAX_CELL_ROBOTS: usize = 8;

/// How long the cell waits for each process to come up.
const COME_UP: Duration = Duration::from_secs(20);

/// One robot of the cell: its name in the key expressions and its preset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Member {
    /// `zenarm/<name>/…`.
    pub name: String,
    /// The built-in model (`zenarm robots`).
    pub preset: String,
}

/// Parses `name=preset` (or a bare preset, named after it).
pub fn member(text: &str) -> Result<Member> {
    let (name, preset) = text.split_once('=').unwrap_or((text, text));
    if !keys::valid_name(name) {
        bail!("robot name `{name}` in `{text}` is not a key-expression chunk: use letters, digits, - and _");
    }
    if zenarm_kinematics::model::presets::by_name(preset).is_none() {
        bail!("`{preset}` in `{text}` is not a built-in robot (`zenarm robots` lists them)");
    }
    Ok(Member { name: name.into(), preset: preset.into() })
}

/// The cell's processes; every one is killed when this is dropped.
struct Children(Vec<(String, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Children {
    fn spawn(&mut self, what: String, args: &[String]) -> Result<u32> {
        let exe = std::env::current_exe().context("the zenarm binary")?;
        let child = Command::new(exe)
            .args(args)
            .stdout(Stdio::null())
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("start {what}"))?;
        let pid = child.id();
        self.0.push((what, child));
        Ok(pid)
    }

    /// A process that has ended (a port in use, a bad argument): its name and status.
    fn ended(&mut self) -> Option<String> {
        self.0.iter_mut().find_map(|(w, c)| c.try_wait().ok().flatten().map(|s| format!("{w} ended ({s})")))
    }
}

/// What one robot of the cell did in the demo.
#[derive(Debug, Clone, Serialize)]
pub struct MemberFigures {
    /// The robot's name.
    pub robot: String,
    /// Its preset.
    pub preset: String,
    /// Its circle, when it completed.
    pub circle: Option<CircleResult>,
    /// Why its circle did not complete (the others' figures are reported all the same).
    pub error: Option<String>,
    /// Cycles without a set-point during the circle.
    pub starved_cycles: u64,
    /// IK round trips of the controller's stream to its kinematics node (µs), sampled from
    /// the state (each change once): median and 99th percentile.
    pub ik_rtt_p50_us: u64,
    /// See `ik_rtt_p50_us`.
    pub ik_rtt_p99_us: u64,
    /// Round trips sampled.
    pub ik_rtt_samples: usize,
}

/// The cell's figures.
#[derive(Debug, Clone, Serialize)]
pub struct CellFigures {
    /// Each robot's.
    pub robots: Vec<MemberFigures>,
    /// The router's CPU time over the circles' wall time (1.0 = one core).
    pub router_cpu_share: f64,
    /// The circles' wall time (s).
    pub wall_s: f64,
}

/// CPU time (s) of process `pid` so far, from `/proc/<pid>/stat` (utime + stime).
fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / USER_HZ)
}

/// The clock ticks per second of `/proc/<pid>/stat`'s times: Linux's `USER_HZ`, 100 on
/// every architecture it exports to user space (`sysconf(_SC_CLK_TCK)`).
const USER_HZ: f64 = 100.0;

/// The p-quantile (0–1) of sorted values.
fn quantile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// How a cell runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct Options {
    /// Every robot's circle, the figures, and the end (else: until Ctrl-C or SIGTERM).
    pub demo: bool,
    /// The figures as JSON.
    pub json: bool,
    /// The controllers' loops at normal priority.
    pub no_realtime: bool,
    /// One kinematics process for every robot instead of one each.
    pub shared_kinematics: bool,
}

/// Runs the cell: `listen` is the router's endpoint.
pub fn run(listen: &str, members: &[Member], o: Options) -> Result<()> {
    let Options { demo, json, no_realtime, shared_kinematics } = o;
    if members.is_empty() || members.len() > MAX_CELL_ROBOTS {
        bail!("a cell has 1 to {MAX_CELL_ROBOTS} robots (MAX_CELL_ROBOTS), not {}", members.len());
    }
    let mut names: Vec<&str> = members.iter().map(|m| m.name.as_str()).collect();
    names.sort_unstable();
    if names.windows(2).any(|w| w[0] == w[1]) {
        bail!("two robots of the cell have one name: each needs its own key space");
    }
    if !CLIENT_CONFIG.contains(SHIPPED_ROUTER) {
        bail!("config/router/client.json5 no longer names {SHIPPED_ROUTER}");
    }
    let dir = std::env::temp_dir().join(format!("zenarm-cell-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let cfg = dir.join("client.json5");
    std::fs::write(&cfg, CLIENT_CONFIG.replace(SHIPPED_ROUTER, listen))
        .with_context(|| format!("{}", cfg.display()))?;
    let cfg_arg = cfg.display().to_string();
    let mut kids = Children(Vec::new());
    let router = kids.spawn("the router".into(), &["router".into(), "--listen".into(), listen.into()])?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let result = rt.block_on(async {
        // The router takes a moment to listen: connect within COME_UP.
        let until = Instant::now() + COME_UP;
        let session = loop {
            match zenoh::open(zenoh::Config::from_file(&cfg).map_err(|e| anyhow!("{e}"))?).await {
                Ok(s) => break s,
                Err(e) => {
                    if let Some(ended) = kids.ended() {
                        bail!("{ended} (is {listen} free?)");
                    }
                    if Instant::now() > until {
                        bail!("no router on {listen} within {} s: {e}", COME_UP.as_secs());
                    }
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        };
        for m in members {
            let z = ["--zenoh-config".to_string(), cfg_arg.clone()];
            let mut c: Vec<String> = ["controller", "--robot", &m.preset, "--name", &m.name].map(String::from).to_vec();
            c.extend(z.clone());
            if no_realtime {
                c.push("--no-realtime".into());
            }
            kids.spawn(format!("the controller of {}", m.name), &c)?;
            if shared_kinematics {
                continue;
            }
            let mut k: Vec<String> = ["kinematics", "--robot", &m.preset, "--name", &m.name, "--solver", "analytic"]
                .map(String::from)
                .to_vec();
            k.extend(["--instance".into(), "k1".into()]);
            k.extend(z);
            kids.spawn(format!("the kinematics node of {}", m.name), &k)?;
        }
        if let (true, Some((first, rest))) = (shared_kinematics, members.split_first()) {
            // One node loads every model: the first robot's, and the others' with --also.
            let mut k: Vec<String> =
                ["kinematics", "--robot", &first.preset, "--name", &first.name, "--solver", "analytic"]
                    .map(String::from)
                    .to_vec();
            for m in rest {
                k.extend(["--also".into(), format!("{}={}", m.name, m.preset)]);
            }
            k.extend(["--instance".into(), "shared".into(), "--zenoh-config".into(), cfg_arg.clone()]);
            kids.spawn("the kinematics node of the cell".into(), &k)?;
        }
        let (seen, _sub) = watch_states(&session).await?;
        let until = Instant::now() + COME_UP;
        loop {
            if let Some(e) = kids.ended() {
                bail!("{e}");
            }
            let up = seen.lock().map_err(|_| anyhow!("lock"))?.clone();
            let served = |m: &&Member| up.get(&m.name).is_some_and(|s| s.pipeline.is_some_and(|p| p.replicas > 0));
            let missing: Vec<&str> = members.iter().filter(|m| !served(m)).map(|m| m.name.as_str()).collect();
            if missing.is_empty() {
                break;
            }
            if Instant::now() > until {
                bail!(
                    "the cell did not come up within {} s: {missing:?} without state or kinematics",
                    COME_UP.as_secs()
                );
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        if !json {
            outln!(
                "zenarm cell: a router on {listen}, {} robots, each a controller and a kinematics node:",
                members.len()
            );
            for m in members {
                outln!("  zenarm/{} ({})", m.name, m.preset);
            }
            outln!("  clients: --zenoh-config {cfg_arg} (or config/router/client.json5 for the default endpoint)");
        }
        if !demo {
            outln!("  `zenarm status --all --zenoh-config {cfg_arg}` lists them; Ctrl-C stops the cell");
            ended().await?;
            return Ok(());
        }
        let figures = circles(&session, members, &seen, router).await?;
        if json {
            outln!("{}", serde_json::to_string(&figures)?);
        } else {
            print_figures(&figures);
        }
        let failed: Vec<&str> = figures.robots.iter().filter(|r| r.error.is_some()).map(|r| r.robot.as_str()).collect();
        if !failed.is_empty() {
            bail!("the circles of {failed:?} did not complete (each robot's figures above)");
        }
        let bad: Vec<&str> = figures.robots.iter().filter(|r| r.starved_cycles > 0).map(|r| r.robot.as_str()).collect();
        if !bad.is_empty() {
            bail!("starved cycles on {bad:?}: the look-ahead ran dry");
        }
        Ok(())
    });
    drop(kids);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// Until Ctrl-C or SIGTERM (either ends every process of the cell).
async fn ended() -> Result<()> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
    Ok(())
}

/// Every robot's circle at once, with the figures.
async fn circles(s: &zenoh::Session, members: &[Member], seen: &Seen, router: u32) -> Result<CellFigures> {
    let before = seen.lock().map_err(|_| anyhow!("lock"))?.clone();
    // IK round trips, sampled from the state at its rate (each change once).
    let samples: Arc<Mutex<BTreeMap<String, Vec<u64>>>> = Arc::default();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sampler = {
        let (seen, samples, stop) = (seen.clone(), samples.clone(), stop.clone());
        tokio::spawn(async move {
            let mut last: BTreeMap<String, u64> = BTreeMap::new();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let now = seen.lock().map(|s| s.clone()).unwrap_or_default();
                for (robot, m) in now {
                    let rtt = m.pipeline.map_or(0, |p| p.ik_rtt_us);
                    if rtt > 0 && last.get(&robot) != Some(&rtt) {
                        last.insert(robot.clone(), rtt);
                        if let Ok(mut v) = samples.lock() {
                            v.entry(robot).or_default().push(rtt);
                        }
                    }
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
    };
    let cpu0 = cpu_s(router);
    let t0 = Instant::now();
    let runs = members.iter().map(|m| async move {
        let c = Circle::for_preset(&m.preset)?;
        demo::circle_for(s, &m.name, c, false).await.with_context(|| format!("the circle of {}", m.name))
    });
    let results = futures_util::future::join_all(runs).await;
    let wall_s = t0.elapsed().as_secs_f64();
    let cpu = cpu0.zip(cpu_s(router)).map_or(0.0, |(a, b)| b - a);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = sampler.await;
    let after = seen.lock().map_err(|_| anyhow!("lock"))?.clone();
    let samples = samples.lock().map_err(|_| anyhow!("lock"))?.clone();
    let mut robots = Vec::new();
    for (m, r) in members.iter().zip(results) {
        let (circle, error) = match r {
            Ok(c) => (Some(c), None),
            Err(e) => (None, Some(format!("{e:#}"))),
        };
        let starved =
            |b: &BTreeMap<String, StateMsg>| b.get(&m.name).and_then(|s| s.pipeline).map_or(0, |p| p.starved_cycles);
        let mut rtts = samples.get(&m.name).cloned().unwrap_or_default();
        rtts.sort_unstable();
        robots.push(MemberFigures {
            robot: m.name.clone(),
            preset: m.preset.clone(),
            circle,
            error,
            starved_cycles: starved(&after).saturating_sub(starved(&before)),
            ik_rtt_p50_us: quantile(&rtts, 0.5),
            ik_rtt_p99_us: quantile(&rtts, 0.99),
            ik_rtt_samples: rtts.len(),
        });
    }
    Ok(CellFigures { robots, router_cpu_share: cpu / wall_s.max(1e-9), wall_s })
}

fn print_figures(f: &CellFigures) {
    outln!(
        "circles at the same time, {:.1} s; the router used {:.1} % of a core",
        f.wall_s,
        f.router_cpu_share * 100.0
    );
    outln!("  robot      preset    radius err max / mean (mm)  starved  IK round trip p50 / p99 (ms)");
    for r in &f.robots {
        let radius = match &r.circle {
            Some(c) => format!("{:>8.3} / {:<8.3}", c.radius_error_max_mm, c.radius_error_mean_mm),
            None => format!("{:<19}", "failed"),
        };
        outln!(
            "  {:<10} {:<9} {radius}            {:>7}  {:>6.2} / {:.2} ({} samples)",
            r.robot,
            r.preset,
            r.starved_cycles,
            r.ik_rtt_p50_us as f64 * 1e-3,
            r.ik_rtt_p99_us as f64 * 1e-3,
            r.ik_rtt_samples
        );
        if let Some(e) = &r.error {
            outln!("    {}: {e}", r.robot);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn members_are_named_presets_and_bad_ones_say_what() {
        assert_eq!(member("rx60-a=rx60").unwrap(), Member { name: "rx60-a".into(), preset: "rx60".into() });
        assert_eq!(member("puma560").unwrap(), Member { name: "puma560".into(), preset: "puma560".into() });
        assert!(member("a/b=rx60").unwrap_err().to_string().contains("key-expression chunk"));
        assert!(member("x=nosuch").unwrap_err().to_string().contains("not a built-in robot"));
        for d in DEFAULT_ROBOTS {
            member(d).unwrap();
        }
    }

    #[test]
    fn a_cell_beyond_max_cell_robots_or_with_a_name_twice_is_refused_before_anything_starts() {
        let many: Vec<Member> = (0..=MAX_CELL_ROBOTS).map(|i| member(&format!("r{i}=rx60")).unwrap()).collect();
        let e = run("tcp/127.0.0.1:1", &many, Options::default()).unwrap_err().to_string();
        assert!(e.contains("MAX_CELL_ROBOTS"), "{e}");
        let twice = [member("a=rx60").unwrap(), member("a=puma560").unwrap()];
        let e = run("tcp/127.0.0.1:1", &twice, Options::default()).unwrap_err().to_string();
        assert!(e.contains("one name"), "{e}");
    }

    #[test]
    fn quantiles_of_sorted_samples() {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(quantile(&v, 0.5), 51);
        assert_eq!(quantile(&v, 0.99), 99);
        assert_eq!(quantile(&[], 0.5), 0);
    }

    #[test]
    fn this_process_has_used_some_cpu() {
        let t = cpu_s(std::process::id()).unwrap();
        assert!((0.0..1e6).contains(&t));
    }
}
