//! The nodes from the command line: `up` (everything in one process), `controller`,
//! `kinematics`, `safety-io`, `bridge udp`, `pendant`, and the demos against them.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use zenarm_kinematics::model::presets;

use crate::cli::{ConnectArgs, ControllerArgs, RobotArgs, SolverArg, UdpArgs};
use crate::{demo, pendant, record};

/// `zenarm up` (controller, both kinematics nodes and the simulated safety I/O in one
/// process) and `zenarm controller`.
pub(crate) fn serve(
    args: ControllerArgs,
    with_kinematics: bool,
    run_demo: bool,
    bridge: Option<UdpArgs>,
    pendant_at: Option<(std::net::SocketAddr, Vec<String>, std::path::PathBuf)>,
) -> Result<()> {
    use zenarm_nodes::kinematics_node::{self, SolverKind};
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let ControllerArgs {
        robot: preset,
        name,
        no_sim_safety_io,
        listen,
        connect,
        zenoh_config,
        public_listen,
        state_rate_hz,
        lookahead_ms,
        no_realtime,
        record: record_to,
        drives,
        tls,
    } = args;
    let tls = tls.get();
    let Some(model) = presets::by_name(&preset) else {
        bail!("unknown robot `{preset}`: choose one of {} (see `zenarm robots`)", presets::ALL.join(", "));
    };
    let start = presets::ready(&preset).context("a built-in robot without a ready pose")?;
    let robot = name.unwrap_or_else(|| preset.to_ascii_lowercase());
    if !zenarm_wire::keys::valid_name(&robot) {
        bail!("robot name `{robot}` is not a key-expression chunk: use letters, digits, - and _ (set --name)");
    }
    let rx60_family = matches!(preset.to_ascii_lowercase().as_str(), "rx60" | "rx60l");
    let circle = demo::Circle::for_preset(&preset.to_ascii_lowercase())?;
    // The legacy UDP protocol carries the RX60's joints (with its 5→6 coupling): no bridge
    // for another arm.
    let bridge = if rx60_family {
        bridge
    } else {
        if bridge.is_some() {
            outln!("  no legacy UDP bridge: its protocol is the RX60's (docs/bridge.md)");
        }
        None
    };
    if !(lookahead_ms.is_finite() && (1.0..=60_000.0).contains(&lookahead_ms)) {
        bail!("--lookahead-ms must be in [1, 60000], got {lookahead_ms}");
    }
    if !(state_rate_hz.is_finite() && state_rate_hz > 0.0 && state_rate_hz <= 1000.0) {
        bail!("--state-rate-hz must be in (0, 1000], got {state_rate_hz}");
    }
    if zenoh_config.is_some() && !(listen.is_empty() && connect.is_empty()) {
        bail!("give either --zenoh-config or --listen/--connect, not both");
    }
    let listen = if listen.is_empty() && zenoh_config.is_none() { vec![DEFAULT_LISTEN.to_string()] } else { listen };
    let net = NetConfig { listen: listen.clone(), connect: connect.clone(), config_file: zenoh_config.clone() };
    let public = public_listen.map(|ep| NetConfig { listen: vec![ep], connect: vec![], config_file: None });
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let session = net.open_with(tls.as_ref()).await?;
        if !no_realtime {
            // zenoh's threads carry the safety inputs, stops, heartbeats and set-points: real-
            // time above everything but the control thread and the safety I/O.
            raise_zenoh_threads();
        }
        let mirror = match &public {
            Some(p) => Some(zenoh::open(p.to_zenoh()?).await.map_err(|e| anyhow::anyhow!("zenoh (public): {e}"))?),
            None => None,
        };
        let (stop, rx) = tokio::sync::watch::channel(false);
        let mut tasks = Vec::new();
        // The controller first: its drives must come up (an EtherCAT bus within its
        // bring-up timeout) before anything is announced; a failed start ends here, with
        // its cause and a non-zero exit.
        let cfg = zenarm_controller::sim::config_for(&preset, zenarm_controller::config::ControllerConfig::default());
        let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
        let (s, mut crx) = (session.clone(), rx.clone());
        let opts = zenarm_nodes::controller_node::Options {
            robot: robot.clone(),
            cfg: cfg.clone(),
            state_rate_hz,
            realtime: !no_realtime,
            lookahead: (lookahead_ms.round() as usize).max(1),
            mirror,
            model: model.clone(),
            start,
            drives: drives.clone(),
            ready: Some(ready_tx),
        };
        let mut controller = tokio::spawn(async move {
            zenarm_nodes::controller_node::run_with(s, opts, async move {
                let _ = crx.changed().await;
            })
            .await
        });
        tokio::select! {
            r = ready_rx => {
                if r.is_err() {
                    // The controller ended before it was ready: its error says why.
                    return Err(controller_ended(controller.await));
                }
            }
            r = &mut controller => return Err(controller_ended(r)),
            _ = tokio::signal::ctrl_c() => return Ok(()),
        }
        if with_kinematics {
            for kind in [SolverKind::Analytic, SolverKind::Jacobian] {
                let solver = kind.build(model.clone())?;
                let (s, mut rx, r) = (session.clone(), rx.clone(), robot.clone());
                tasks.push(tokio::spawn(async move {
                    kinematics_node::run(s, &r, solver, async move {
                        let _ = rx.changed().await;
                    })
                    .await
                }));
            }
        }
        if !no_sim_safety_io {
            let (s, mut srx, r) = (session.clone(), rx.clone(), robot.clone());
            tasks.push(tokio::spawn(async move {
                let priority = (!no_realtime).then_some(zenarm_nodes::safety_io::SAFETY_IO_PRIORITY);
                zenarm_nodes::safety_io::run_with(s, &r, zenarm_nodes::safety_io::all_clear(), priority, async move {
                    let _ = srx.changed().await;
                })
                .await
            }));
        }
        let mut bridge_addr = None;
        if let Some(b) = &bridge {
            let bound = zenarm_bridge::node::bind(b.config(&robot)?).await.map_err(|e| {
                anyhow::anyhow!(
                    "legacy UDP bridge: {e} (choose another with --udp-listen, e.g. 127.0.0.1:0, or --no-bridge)"
                )
            })?;
            bridge_addr = Some(bound.local_addr()?);
            let (s, mut brx) = (session.clone(), rx.clone());
            tasks.push(tokio::spawn(async move {
                bound
                    .run(s, async move {
                        let _ = brx.changed().await;
                    })
                    .await
                    .map_err(|e| zenarm_nodes::NodeError::Zenoh(e.to_string()))
            }));
        }
        let mut pendant_url = None;
        if let Some((addr, hosts, programs)) = pendant_at {
            let bound = pendant::bind(addr)
                .await?
                .allow_hosts(hosts)
                .programs_dir(programs)
                .workspace(cfg.workspace.map(|w| (w.min_mm, w.max_mm)));
            let at = bound.local_addr()?;
            pendant_url = Some(format!("http://{at}/"));
            if !at.ip().is_loopback() {
                outln!("  warning: the pendant has no authentication: anyone who reaches {at} can move the robot");
            }
            let (s, mut prx, r, m) = (session.clone(), rx.clone(), robot.clone(), model.clone());
            tasks.push(tokio::spawn(async move {
                bound
                    .run(s, &r, m, async move {
                        let _ = prx.changed().await;
                    })
                    .await
                    .map_err(|e| zenarm_nodes::NodeError::Zenoh(format!("{e:#}")))
            }));
        }
        let recorder = record_to.map(|path| {
            let (s, mut rrx, r) = (session.clone(), rx.clone(), robot.clone());
            tokio::spawn(async move {
                record::record(&s, &r, &path, None, async move {
                    let _ = rrx.changed().await;
                })
                .await
            })
        });
        let on = match &drives {
            zenarm_ethercat::DriveSpec::Sim => "simulated".to_string(),
            zenarm_ethercat::DriveSpec::Ethercat { interface, mode, .. } => format!("EtherCAT ({mode:?} on {interface})"),
        };
        if with_kinematics {
            outln!("zenarm up: {on} {} — controller node and kinematics nodes (analytic, jacobian)", model.name());
        } else {
            outln!(
                "zenarm controller: {on} {} — start kinematics nodes with `zenarm kinematics --robot {preset}`",
                model.name()
            );
        }
        match &zenoh_config {
            Some(p) => outln!("  zenoh configuration {}", p.display()),
            None => {
                // Under --tls every tcp/ endpoint is tls/ (the same address and port).
                let shown = |v: &[String]| -> Vec<String> {
                    v.iter().map(|e| if tls.is_some() { e.replacen("tcp/", "tls/", 1) } else { e.clone() }).collect()
                };
                let (l, c) = (shown(&listen), shown(&connect));
                outln!("  zenoh listening on {l:?}, connecting to {c:?} (multicast scouting off)");
                if let Some(ep) = l.first() {
                    let how = if tls.is_some() { " (with --tls and the deployment's certificates)" } else { "" };
                    outln!("  connect with endpoint {ep}{how}");
                }
            }
        }
        if let Some(p) = &public {
            outln!("  read-only state, no credentials needed, on {:?}", p.listen);
        }
        if let Some(a) = bridge_addr {
            outln!("  legacy UDP bridge on {a} (the thesis's protocol; docs/bridge.md)");
        }
        if let Some(u) = &pendant_url {
            outln!("  pendant: {u} (open it in a browser; docs/pendant.md)");
        }
        if !no_sim_safety_io {
            outln!("  simulated safety I/O on zenarm/{robot}/io/safety (change it through io/sim: `zenarm estop`, the pendant)");
        }
        outln!("  state: zenarm/{robot}/state, commands: zenarm/{robot}/cmd/<verb>, control: zenarm/{robot}/cmd/lease,");
        outln!("  kinematics: zenarm/{robot}/kin/<solver>/{{fk,ik,ik_batch}} (docs/protocol.md); Ctrl-C stops");
        if run_demo {
            // A client session of its own, as any user's, connected over loopback.
            let client = match listen.first() {
                Some(ep) => NetConfig::connect_to(ep.clone()),
                None => bail!("--demo needs a --listen endpoint to connect to"),
            };
            let c = client.open_with(tls.as_ref()).await?;
            outln!("demo: the thesis's circle test over zenoh (IK on the kinematics node)");
            match demo::circle_for(&c, &robot, circle, true).await {
                Ok(r) => demo::print(&r, false),
                Err(e) => eprintln!("demo failed: {e:#}"),
            }
            // The thesis's legacy client solves for the RX60 itself (its IK, its circle).
            if let (Some(a), true) = (bridge_addr, preset.eq_ignore_ascii_case("rx60")) {
                outln!("demo: the same circle as the thesis's legacy UDP client (Appendix A.1) through the bridge");
                match demo::legacy_circle(&c, &robot, a, true).await {
                    Ok(r) => demo::print(&r, false),
                    Err(e) => eprintln!("legacy demo failed: {e:#}"),
                }
            }
            let _ = c.close().await;
            outln!("still serving; Ctrl-C stops");
        }
        // Until Ctrl-C — or the controller's end: a fatal error of the running controller
        // (its drives gone for good) ends every node and the process, with the cause.
        let ended = tokio::select! {
            _ = tokio::signal::ctrl_c() => None,
            r = &mut controller => Some(controller_ended(r)),
        };
        let _ = stop.send(true);
        if let Some(r) = recorder {
            if let Ok(Err(e)) = r.await {
                eprintln!("recording failed: {e:#}");
            }
        }
        for t in tasks {
            if let Ok(Err(e)) = t.await {
                eprintln!("node ended with: {e}");
            }
        }
        match ended {
            Some(e) => Err(e),
            None => {
                if let Ok(Err(e)) = controller.await {
                    eprintln!("controller ended with: {e}");
                }
                Ok(())
            }
        }
    })
}

/// The SCHED_FIFO priority of zenoh's threads (receiving, sending, accepting; its
/// application and network runtimes) in `zenarm up` and `zenarm controller` when real-time
/// is on: below the control thread (80) and the safety I/O (75), above everything else.
pub(crate) const ZENOH_PRIORITY: i32 = 70;

/// Raises zenoh's runtime threads (`rx-*`, `tx-*`, `acc-*`, `app-*`, `net-*`) to
/// [`ZENOH_PRIORITY`]; says so when refused.
fn raise_zenoh_threads() {
    match zenarm_controller::rt::raise_threads(&["rx-", "tx-", "acc-", "app-", "net-"], ZENOH_PRIORITY) {
        Ok(0) => {}
        Ok(_) => {}
        Err(e) => eprintln!("zenoh's threads stay at normal priority: {e}"),
    }
}

/// Why the controller node ended (it runs until shut down, so any end is a failure).
fn controller_ended(r: Result<Result<(), zenarm_nodes::NodeError>, tokio::task::JoinError>) -> anyhow::Error {
    match r {
        Ok(Err(e)) => anyhow::anyhow!("controller: {e}"),
        Ok(Ok(())) => anyhow::anyhow!("controller: ended"),
        Err(e) => anyhow::anyhow!("controller: {e}"),
    }
}

/// `zenarm demo circle`.
pub(crate) fn demo_circle(at: ConnectArgs, json: bool) -> Result<()> {
    let robot = at.robot.clone();
    crate::session::with_session(at, move |s| async move {
        let r = demo::circle(&s, &robot, !json).await?;
        demo::print(&r, json);
        Ok(())
    })
}

/// `zenarm demo legacy-circle`.
pub(crate) fn legacy_circle(udp: std::net::SocketAddr, at: ConnectArgs, json: bool) -> Result<()> {
    let robot = at.robot.clone();
    crate::session::with_session(at, move |s| async move {
        let r = demo::legacy_circle(&s, &robot, udp, !json).await?;
        demo::print(&r, json);
        Ok(())
    })
}

/// `zenarm bridge udp`.
pub(crate) fn bridge_udp(udp: &UdpArgs, at: ConnectArgs) -> Result<()> {
    let cfg = udp.config(&at.robot)?;
    crate::session::with_session(at, move |s| async move {
        let robot = cfg.robot.clone();
        let bound = zenarm_bridge::node::bind(cfg).await?;
        outln!("legacy UDP bridge on {} → zenarm/{robot} (docs/bridge.md); Ctrl-C stops", bound.local_addr()?);
        bound
            .run(s, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await?;
        Ok(())
    })
}

/// `zenarm safety-io`: the simulated safety I/O alone.
pub(crate) fn safety_io(at: ConnectArgs) -> Result<()> {
    let robot = at.robot.clone();
    crate::session::with_session(at, move |s| async move {
        outln!(
            "simulated safety I/O: zenarm/{robot}/io/safety every 20 ms, all clear; change it through zenarm/{robot}/io/sim (Ctrl-C stops)"
        );
        zenarm_nodes::safety_io::run(s, &robot, zenarm_nodes::safety_io::all_clear(), async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
        Ok(())
    })
}

/// `zenarm pendant` for a controller elsewhere.
pub(crate) fn pendant(
    addr: std::net::SocketAddr,
    hosts: Vec<String>,
    programs: std::path::PathBuf,
    at: ConnectArgs,
) -> Result<()> {
    let robot = at.robot.clone();
    crate::session::with_session(at, move |s| async move {
        let bound = pendant::bind(addr).await?.allow_hosts(hosts).programs_dir(programs);
        outln!("pendant: http://{}/ (Ctrl-C stops)", bound.local_addr()?);
        bound
            .run(s, &robot, presets::rx60(), async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
    })
}

/// Where a node listens and connects, from its flags.
pub(crate) struct Endpoints {
    /// `--listen`.
    pub listen: Vec<String>,
    /// `--connect`.
    pub connect: Vec<String>,
    /// `--zenoh-config`.
    pub zenoh_config: Option<PathBuf>,
    /// `--tls`, `--mtls`.
    pub tls: Option<zenarm_client::net::Tls>,
}

/// `zenarm kinematics`: a kinematics node.
pub(crate) fn kinematics_node(
    robot: &RobotArgs,
    solver: SolverArg,
    name: Option<String>,
    instance: Option<String>,
    also: &[crate::cell::Member],
    at: Endpoints,
) -> Result<()> {
    let Endpoints { listen, connect, zenoh_config, tls } = at;
    use zenarm_nodes::kinematics_node::{self, SolverKind};
    let instance = instance.unwrap_or_else(kinematics_node::default_instance);
    if !zenarm_wire::keys::valid_name(&instance) {
        bail!("instance name `{instance}` is not a key-expression chunk: use letters, digits, - and _");
    }
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let model = robot.load()?;
    let key_name = name.unwrap_or_else(|| robot.robot.to_ascii_lowercase());
    if !zenarm_wire::keys::valid_name(&key_name) {
        bail!("robot name `{key_name}` is not a key-expression chunk: use letters, digits, - and _ (set --name)");
    }
    let kind = SolverKind::parse(solver.name()).context("unknown solver")?;
    // The other robots this node serves, each with its own solver on its own model.
    if also.len() >= crate::cell::MAX_CELL_ROBOTS {
        bail!(
            "a node serves at most {} robots (MAX_CELL_ROBOTS), not {}",
            crate::cell::MAX_CELL_ROBOTS,
            also.len() + 1
        );
    }
    let mut more = Vec::new();
    for m in also {
        if m.name == key_name || more.iter().any(|(n, _)| *n == m.name) {
            bail!("robot `{}` is served twice by this node", m.name);
        }
        let model = presets::by_name(&m.preset).with_context(|| format!("unknown robot `{}`", m.preset))?;
        let s =
            kind.build(model).with_context(|| format!("the {} solver for {} ({})", solver.name(), m.name, m.preset))?;
        more.push((m.name.clone(), s));
    }
    let solver = kind.build(model)?;
    // Which closed-form family the arm was found to be (the build says why, if none).
    let family = solver.closed_form_family().map(|f| format!(" (closed form: {f})")).unwrap_or_default();
    let listen = if listen.is_empty() && zenoh_config.is_none() { vec![DEFAULT_LISTEN.to_string()] } else { listen };
    let net = NetConfig { listen: listen.clone(), connect: connect.clone(), config_file: zenoh_config.clone() };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let session = net.open_with(tls.as_ref()).await?;
        let name = solver.name();
        match &zenoh_config {
            Some(p) => outln!("kinematics node `{name}`{family} for {key_name}, zenoh config {}", p.display()),
            None => outln!(
                "kinematics node `{name}`{family} for {key_name}: listening on {listen:?}, connecting to {connect:?}"
            ),
        }
        outln!("  replica `{instance}` (zenarm/{key_name}/alive/kin-{name}/{instance})");
        outln!("  ask zenarm/{key_name}/kin/{name}/ik (or kin/*/ik for every solver); Ctrl-C stops");
        for (robot, _) in &more {
            outln!("  also serving zenarm/{robot}/kin/{name}/… (replica `{instance}`)");
        }
        // Every robot's services on the one session, until Ctrl-C ends them all.
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let mut all = vec![(key_name.clone(), solver)];
        all.extend(more);
        let runs = all.into_iter().map(|(robot, solver)| {
            let (session, instance, mut stopped) = (session.clone(), instance.clone(), stopped.clone());
            async move {
                kinematics_node::run_as(session, &robot, solver, &instance, async move {
                    let _ = stopped.changed().await;
                })
                .await
            }
        });
        let all = futures_util::future::try_join_all(runs);
        tokio::pin!(all);
        tokio::select! {
            r = &mut all => { r?; }
            _ = tokio::signal::ctrl_c() => {
                let _ = stop.send(true);
                all.await?;
            }
        }
        Ok(())
    })
}

/// `zenarm router`: a zenoh router, until Ctrl-C.
pub(crate) fn router(
    listen: Vec<String>,
    zenoh_config: Option<PathBuf>,
    tls: Option<zenarm_client::net::Tls>,
) -> Result<()> {
    use zenarm_nodes::net::{DEFAULT_LISTEN, NetConfig};
    let listen = if listen.is_empty() && zenoh_config.is_none() { vec![DEFAULT_LISTEN.to_string()] } else { listen };
    let net = NetConfig { listen: listen.clone(), connect: vec![], config_file: zenoh_config.clone() };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let mut c = net.to_zenoh_router()?;
        if let Some(t) = &tls {
            c = t.apply(c)?;
        }
        let session = zenoh::open(c).await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        match &zenoh_config {
            Some(p) => outln!("zenoh router {}, config {}", session.zid(), p.display()),
            None => outln!("zenoh router {} listening on {listen:?} (multicast scouting off)", session.zid()),
        }
        outln!("  connect nodes and clients to it as zenoh clients (config/router/client.json5); Ctrl-C stops");
        let _ = tokio::signal::ctrl_c().await;
        session.close().await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        Ok(())
    })
}
