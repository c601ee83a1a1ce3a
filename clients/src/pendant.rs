//! The browser pendant (docs/pendant.md): a web page served by `zenarm up` on
//! `http://127.0.0.1:8080` — the emergency stop and the safety state in plain words always
//! on screen, a 3-D view of the arm (links as cylinders sized from the model, the tool
//! frame, the TCP trail, the workspace cuboid), joint readouts with their range bars and the
//! configuration in words, a plot of the joint angles, buttons for power, home (asking on a
//! homed arm), reset, mode and stop, joint and Cartesian jogging (base or tool frame, speed
//! override) under an enabling device held on purpose, and a program view (load, check,
//! run, pause, resume, abort, the current line).
//!
//! The page and its script are embedded in the binary (no build step, no CDN). The server
//! is a zenoh client of the controller like any other: it subscribes to
//! `zenarm/*/state` (so a recording played by `zenarm replay` shows as robot `replay`),
//! computes the link frames of each state with the robot model (forward kinematics, thesis
//! eq. 3.1) and streams a view to the page as server-sent events; the buttons are `POST`s
//! that it turns into `cmd/<verb>` queries under a control lease held as `pendant`, into
//! twists on `teleop/twist` (jogging), and into queries of the simulated safety I/O on `io/sim` (the emergency stop
//! and the simulated safety inputs — an emergency stop needs no lease).
//!
//! The lease is taken when a button that needs it is pressed and given back after
//! [`IDLE_RELEASE`] without a pendant action while the robot is at rest, so the command line
//! and other clients are refused only while someone is using the pendant.
//!
//! HTTP API (JSON bodies; every request must name an allowed host — the bound address,
//! `localhost`, `127.0.0.1` or `[::1]` on the pendant's port, or a name given with
//! `--pendant-host` — so that a DNS-rebinding page that points its own name at 127.0.0.1
//! is refused; every `POST` must be `application/json` and, when the browser sends an
//! `Origin`, come from an allowed origin — a page elsewhere cannot drive the robot):
//! - `GET /` the page, `GET /pendant.js`, `GET /pendant.css`;
//! - `GET /api/robots` the robots whose state has been seen;
//! - `GET /api/view?robot=R` one [`View`], `GET /api/stream?robot=R` views as events;
//! - `POST /api/cmd/{power|home|reset|mode|stop|pause|resume|abort}?robot=R` with
//!   `{"on": bool}` (power) or `{"mode": "t1"|"auto"}` (mode), `{}` otherwise;
//! - `POST /api/jog?robot=R` with `{"linear_mm_s": [x, y, z], "angular_deg_s": [x, y, z],
//!   "frame": "base"|"tool"}` or `{"joints_deg_s": [6 values]}` (a joint jog);
//! - the program view and the enabling device: [`programs`];
//! - `POST /api/release?robot=R` with `{}`: gives control back now;
//! - `POST /api/estop?robot=R` with `{"pressed": bool}`;
//! - `POST /api/io?robot=R` with any of `{"enabling": "released"|"enabled"|"panic",
//!   "light_curtain_clear": bool, "door_closed": bool}`.
//!
//! Every reply to a `POST` is `{"ok": bool, "message": "…"}`: 200 when done, 400 for a
//! malformed request (nothing is sent to the robot), 409 when the controller refuses (its
//! words), 504 when no controller answers.
//!
//! Over 500 lines: the HTTP server, its guards (host, origin, size) and the API handlers
//! belong together; the page and its script are in `clients/src/pendant/`.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use axum::Router;
use axum::extract::{FromRequest, Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};
use zenarm_client::{Control, Refusal};
use zenarm_kinematics::model::RobotModel;
use zenarm_kinematics::rotation::rotation_to_rpy;
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

mod programs;
pub use programs::DEFAULT_PROGRAMS_DIR;

/// The pendant's address unless `--pendant-addr` says otherwise.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
/// Its name as a control holder.
pub const HOLDER: &str = "pendant";
/// The lease is given back after this long without a pendant action (robot at rest).
pub const IDLE_RELEASE: Duration = Duration::from_secs(10);
/// Views are sent at most this often (≈ 30 per second).
const VIEW_PERIOD: Duration = Duration::from_millis(33);
/// A robot whose last state is older than this is shown as not connected.
const STALE: Duration = Duration::from_secs(1);
/// Jog speeds accepted from the page (the controller caps them further, T1: 240 mm/s).
const JOG_MAX_MM_S: f64 = 250.0;
const JOG_MAX_DEG_S: f64 = 45.0;

const INDEX_HTML: &str = include_str!("pendant/index.html");
const PENDANT_JS: &str = include_str!("pendant/pendant.js");
const PENDANT_CSS: &str = include_str!("pendant/pendant.css");

/// What the page draws, for one robot at one instant.
#[derive(Debug, Clone, Serialize)]
pub struct View {
    /// The robot's name (`rx60`, `replay`, …).
    pub robot: String,
    /// A state arrived within the last second.
    pub live: bool,
    /// Age of the last state (ms).
    pub age_ms: u64,
    /// Controller time of that state (ns).
    pub time_ns: u64,
    /// Who holds control (`pendant`, `zenarm-cli 1234`, …), if anyone.
    pub holder: Option<String>,
    /// Group state (`disabled`, `standby`, `moving`, `stopping`, `error-stop`, …).
    pub group: String,
    /// Operating mode (`t1`, `auto`).
    pub mode: String,
    /// All axes homed.
    pub homed: bool,
    /// All power stages on.
    pub powered: bool,
    /// Joint angles (deg).
    pub joints_deg: Vec<f64>,
    /// Commanded joint velocities (deg/s).
    pub velocities_deg_s: Vec<f64>,
    /// Following errors (deg).
    pub following_error_deg: Vec<f64>,
    /// TCP position (mm, world).
    pub tcp_mm: [f64; 3],
    /// TCP orientation: roll, pitch, yaw (deg; R = R_z(yaw) R_y(pitch) R_x(roll)).
    pub tcp_rpy_deg: [f64; 3],
    /// TCP speed (mm/s).
    pub tcp_speed_mm_s: f64,
    /// The arm as a polyline (mm): the base, every link frame's origin, the TCP.
    pub links_mm: Vec<[f64; 3]>,
    /// Each joint's axis (world, unit vectors) at these joints: the angular rows of the
    /// geometric Jacobian (thesis eq. 3.20), so the page draws each joint's housing along it.
    pub joint_axes: Vec<[f64; 3]>,
    /// The flange's position (mm, world): where the tool begins.
    pub flange_mm: [f64; 3],
    /// Each link's radius for drawing it as a cylinder (mm), sized from the robot's reach.
    pub link_radius_mm: f64,
    /// Each joint's range (deg): `[min, max]`.
    pub limits_deg: Vec<[f64; 2]>,
    /// The arm's configuration in words (`shoulder front, elbow up, wrist not flipped`),
    /// for arms whose structure names one.
    pub configuration: Option<String>,
    /// The controller's workspace cuboid (mm, base frame: min, max), when one is defined.
    pub workspace_mm: Option<[[f64; 3]; 2]>,
    /// The running (or last) program's status, when one has run.
    pub program: Option<ProgramStatusMsg>,
    /// The TCP's x, y and z axes as unit vectors (world), for the triad.
    pub tcp_axes: [[f64; 3]; 3],
    /// The safety state in plain words.
    pub safety: Safety,
    /// The safety inputs as the controller last saw them.
    pub inputs: Option<SafetyInputsMsg>,
    /// The latest batch of remote IK took this long (µs), when known.
    pub ik_rtt_us: Option<u64>,
}

/// The safety state for people, in the controller's own words (`StateMsg.safety`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Safety {
    /// `ok` (motion allowed), `info` (nothing wrong, e.g. drives off), `stopping`,
    /// `stopped` (a latched stop: reset needed) or `input` (an input forbids motion).
    pub level: String,
    /// What it is and what to do.
    pub text: String,
}

/// The view of a state message, with the link frames from `model`.
pub fn view_of(model: &RobotModel, robot: &str, msg: &StateMsg, age: Duration) -> View {
    let st = &msg.state;
    let q = st.joints;
    let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
    let mut links_mm = Vec::new();
    let mut tcp_mm = [f64::NAN; 3];
    let mut tcp_rpy_deg = [f64::NAN; 3];
    let mut tcp_axes = [[0.0; 3]; 3];
    let mut flange_mm = [f64::NAN; 3];
    let mut joint_axes = Vec::new();
    if let Ok(j) = model.jacobian_geometric(&q) {
        joint_axes = (0..j.ncols()).map(|k| [j[(3, k)], j[(4, k)], j[(5, k)]]).collect();
    }
    if let (Ok(frames), Ok(tcp), Ok(flange)) = (model.link_frames(&q), model.fk_tcp(&q), model.fk(&q)) {
        flange_mm = [flange.translation.x * 1e3, flange.translation.y * 1e3, flange.translation.z * 1e3];
        let mm = |p: &nalgebra::Vector3<f64>| [p.x * 1e3, p.y * 1e3, p.z * 1e3];
        links_mm.push(mm(&model.base().translation.vector));
        links_mm.extend(frames.iter().map(|f| mm(&f.translation.vector)));
        tcp_mm = mm(&tcp.translation.vector);
        links_mm.push(tcp_mm);
        let r = rotation_to_rpy(&tcp.rotation).first;
        tcp_rpy_deg = [r.roll.to_degrees(), r.pitch.to_degrees(), r.yaw.to_degrees()];
        let m = tcp.rotation.matrix();
        for (i, axis) in tcp_axes.iter_mut().enumerate() {
            *axis = [m[(0, i)], m[(1, i)], m[(2, i)]];
        }
    }
    View {
        robot: robot.to_string(),
        live: age < STALE,
        age_ms: age.as_millis().min(u128::from(u64::MAX)) as u64,
        time_ns: st.time_ns,
        holder: msg.holder.clone(),
        group: crate::robot::group_name(st.group).to_string(),
        mode: crate::robot::mode_name(st.mode).to_string(),
        homed: st.homed,
        powered: st.powered.iter().all(|p| *p),
        joints_deg: deg(&q),
        velocities_deg_s: deg(&st.velocities),
        following_error_deg: deg(&st.following_error),
        tcp_mm,
        tcp_rpy_deg,
        tcp_speed_mm_s: st.tcp_speed_m_s * 1e3,
        links_mm,
        joint_axes,
        flange_mm,
        link_radius_mm: link_radius_mm(model),
        limits_deg: model.joints().iter().map(|j| [j.limits.min.to_degrees(), j.limits.max.to_degrees()]).collect(),
        configuration: model.configuration(&q).ok().map(|c| c.words()),
        workspace_mm: None,
        program: None,
        tcp_axes,
        safety: Safety { level: msg.safety.level.clone(), text: in_buttons(&msg.safety.text) },
        inputs: Some(st.inputs),
        ik_rtt_us: msg.pipeline.map(|p| p.ik_rtt_us),
    }
}

/// A link's drawing radius (mm): a twentieth of the arm's reach at zero (the sum of its
/// link lengths), between 20 and 80 mm — an RX60 (0.67 m of links) gets 34 mm.
fn link_radius_mm(model: &RobotModel) -> f64 {
    let reach: f64 = model
        .link_frames(&vec![0.0; model.dof()])
        .map(|f| {
            let mut prev = model.base().translation.vector;
            f.iter()
                .map(|p| {
                    let d = (p.translation.vector - prev).norm();
                    prev = p.translation.vector;
                    d
                })
                .sum()
        })
        .unwrap_or(0.6);
    (reach * 1e3 / 20.0).clamp(20.0, 80.0)
}

/// The pendant's control of one robot.
struct Held {
    control: Arc<Control>,
    last_use: Instant,
}

struct Inner {
    session: zenoh::Session,
    model: RobotModel,
    robot: String,
    latest: Mutex<HashMap<String, (Instant, StateMsg)>>,
    held: Mutex<HashMap<String, Held>>,
    /// The hosts (`name:port`) requests may name.
    hosts: Vec<String>,
    /// One lease acquisition at a time per pendant.
    acquiring: tokio::sync::Mutex<()>,
    /// Where the programs of the program view are.
    programs: PathBuf,
    /// The latest program status of each robot.
    program_status: Mutex<HashMap<String, ProgramStatusMsg>>,
    /// Held enabling devices: until when each lasts without a repeat.
    enabling: Mutex<HashMap<String, Instant>>,
    /// The controller's workspace cuboid (mm), drawn when given.
    workspace: Option<[[f64; 3]; 2]>,
}

#[derive(Clone)]
struct App(Arc<Inner>);

/// A bound pendant, ready to serve.
pub struct Pendant {
    listener: tokio::net::TcpListener,
    names: Vec<String>,
    programs: PathBuf,
    workspace: Option<[[f64; 3]; 2]>,
}

/// Binds the pendant's address; a clear error when it is taken.
pub async fn bind(addr: SocketAddr) -> Result<Pendant> {
    let listener = tokio::net::TcpListener::bind(addr).await.map_err(|e| {
        anyhow!("pendant: cannot listen on {addr}: {e} (choose another with --pendant-addr, e.g. 127.0.0.1:0, or --no-pendant)")
    })?;
    Ok(Pendant { listener, names: Vec::new(), programs: PathBuf::from(DEFAULT_PROGRAMS_DIR), workspace: None })
}

/// The hosts a request to a pendant bound at `addr` may name: the address itself, and
/// `localhost`, `127.0.0.1` and `[::1]` on its port, plus `names` (with that port, unless a
/// name gives its own).
pub fn allowed_hosts(addr: SocketAddr, names: &[String]) -> Vec<String> {
    let port = addr.port();
    let mut h =
        vec![addr.to_string(), format!("localhost:{port}"), format!("127.0.0.1:{port}"), format!("[::1]:{port}")];
    for n in names {
        let n = n.trim().to_ascii_lowercase();
        if n.is_empty() {
            continue;
        }
        // `name:port` (or `[v6]:port`) as given; a bare name takes the pendant's port.
        let has_port = match n.rsplit_once(':') {
            Some((host, p)) => p.parse::<u16>().is_ok() && (!host.contains(':') || host.ends_with(']')),
            None => false,
        };
        h.push(if has_port { n } else { format!("{n}:{port}") });
    }
    h
}

impl Pendant {
    /// The address it listens on.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.listener.local_addr()?)
    }

    /// Host names requests may also name (a name the pendant is reached by, e.g. a
    /// machine's name on a LAN), besides its address and the loopback names.
    pub fn allow_hosts(mut self, names: Vec<String>) -> Self {
        self.names = names;
        self
    }

    /// The directory of the program view's programs (default [`DEFAULT_PROGRAMS_DIR`]).
    pub fn programs_dir(mut self, dir: PathBuf) -> Self {
        self.programs = dir;
        self
    }

    /// The controller's workspace cuboid (mm, base frame), for the 3-D view.
    pub fn workspace(mut self, cuboid: Option<([f64; 3], [f64; 3])>) -> Self {
        self.workspace = cuboid.map(|(a, b)| [a, b]);
        self
    }

    /// Serves the pendant of `robot` (model `model`) on `session` until `shutdown`.
    pub async fn run(
        self,
        session: zenoh::Session,
        robot: &str,
        model: RobotModel,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> Result<()> {
        let hosts = allowed_hosts(self.listener.local_addr()?, &self.names);
        let app = App(Arc::new(Inner {
            session: session.clone(),
            model,
            robot: robot.to_string(),
            latest: Mutex::new(HashMap::new()),
            held: Mutex::new(HashMap::new()),
            hosts,
            acquiring: tokio::sync::Mutex::new(()),
            programs: self.programs,
            program_status: Mutex::new(HashMap::new()),
            enabling: Mutex::new(HashMap::new()),
            workspace: self.workspace,
        }));
        let sub =
            session.declare_subscriber(format!("{}/*/state", keys::ROOT)).await.map_err(|e| anyhow!("zenoh: {e}"))?;
        let a = app.clone();
        let states = tokio::spawn(async move {
            while let Ok(s) = sub.recv_async().await {
                let key = s.key_expr().as_str();
                let Some(name) = key.split('/').nth(1).map(str::to_string) else { continue };
                if let Ok(m) = decode::<StateMsg>(&s.payload().to_bytes()) {
                    if let Ok(mut l) = a.0.latest.lock() {
                        l.insert(name, (Instant::now(), m));
                    }
                }
            }
        });
        let psub =
            session.declare_subscriber(format!("{}/*/program", keys::ROOT)).await.map_err(|e| anyhow!("zenoh: {e}"))?;
        let a = app.clone();
        let program_states = tokio::spawn(async move {
            while let Ok(s) = psub.recv_async().await {
                let Some(name) = s.key_expr().as_str().split('/').nth(1).map(str::to_string) else { continue };
                if let Ok(m) = decode::<ProgramStatusMsg>(&s.payload().to_bytes()) {
                    if let Ok(mut l) = a.0.program_status.lock() {
                        l.insert(name, m);
                    }
                }
            }
        });
        let a = app.clone();
        let keeper = tokio::spawn(async move { keep_leases(a).await });
        let a = app.clone();
        let deadman = tokio::spawn(async move { programs::enabling_deadman(a).await });
        let router = Router::new()
            .route("/", get(|| async { ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], INDEX_HTML) }))
            .route(
                "/pendant.js",
                get(|| async { ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], PENDANT_JS) }),
            )
            .route("/pendant.css", get(|| async { ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], PENDANT_CSS) }))
            .route("/api/robots", get(robots))
            .route("/api/view", get(view))
            .route("/api/stream", get(stream))
            .route("/api/cmd/{verb}", post(command))
            .route("/api/jog", post(jog))
            .route("/api/estop", post(estop))
            .route("/api/io", post(io))
            .route("/api/release", post(release))
            .route("/api/programs", get(programs::list))
            .route("/api/program", get(programs::load).post(programs::program))
            .route("/api/enable", post(programs::enable))
            .layer(axum::middleware::from_fn_with_state(app.clone(), host_check))
            .with_state(app.clone());
        let served = axum::serve(self.listener, router).with_graceful_shutdown(shutdown).await;
        states.abort();
        program_states.abort();
        keeper.abort();
        deadman.abort();
        // Give control back on the way out.
        let held: Vec<Arc<Control>> = match app.0.held.lock() {
            Ok(mut h) => h.drain().map(|(_, h)| h.control).collect(),
            Err(_) => Vec::new(),
        };
        for c in held {
            if let Ok(c) = Arc::try_unwrap(c) {
                let _ = c.release().await;
            }
        }
        served.map_err(|e| anyhow!("pendant: {e}"))
    }
}

/// `?robot=` (default: the robot of `zenarm up`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Which {
    robot: Option<String>,
}

impl App {
    fn robot(&self, w: &Which) -> Result<String, Reply> {
        let r = w.robot.clone().unwrap_or_else(|| self.0.robot.clone());
        if !keys::valid_name(&r) {
            return Err(Reply::bad(format!("`{r}` is not a robot name")));
        }
        Ok(r)
    }

    fn view(&self, robot: &str) -> Option<View> {
        let l = self.0.latest.lock().ok()?;
        let (at, m) = l.get(robot)?;
        let mut v = view_of(&self.0.model, robot, m, at.elapsed());
        v.workspace_mm = self.0.workspace;
        v.program = self.0.program_status.lock().ok().and_then(|p| p.get(robot).cloned());
        Some(v)
    }

    fn state(&self, robot: &str) -> Option<StateMsg> {
        let l = self.0.latest.lock().ok()?;
        l.get(robot).filter(|(at, _)| at.elapsed() < STALE).map(|(_, m)| m.clone())
    }

    /// The pendant's control of `robot`: the one it holds, or a new one.
    async fn control(&self, robot: &str) -> Result<Arc<Control>, Reply> {
        let _one = self.0.acquiring.lock().await;
        if let Some(c) = self.touch(robot) {
            return Ok(c);
        }
        let c = Arc::new(Control::acquire(&self.0.session, robot, HOLDER, 1000.0).await?);
        if let Ok(mut h) = self.0.held.lock() {
            h.insert(robot.to_string(), Held { control: c.clone(), last_use: Instant::now() });
        }
        Ok(c)
    }

    /// The control held on `robot` (if it is still live), marked as just used.
    fn touch(&self, robot: &str) -> Option<Arc<Control>> {
        let mut h = self.0.held.lock().ok()?;
        if h.get(robot).is_some_and(|held| held.control.is_lost()) {
            h.remove(robot);
        }
        let held = h.get_mut(robot)?;
        held.last_use = Instant::now();
        Some(held.control.clone())
    }
}

/// Gives each lease back once the pendant has been idle for [`IDLE_RELEASE`] with the
/// robot at rest, and forgets those the controller took back (the client library keeps the
/// others alive with its heartbeat).
async fn keep_leases(app: App) {
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    loop {
        tick.tick().await;
        let idle: Vec<String> = match app.0.held.lock() {
            Ok(h) => h
                .iter()
                .filter(|(r, h)| {
                    let at_rest = app.state(r).is_none_or(|m| {
                        !matches!(
                            m.state.group,
                            GroupStateMsg::Moving | GroupStateMsg::Paused | GroupStateMsg::Stopping
                        )
                    });
                    h.control.is_lost() || (h.last_use.elapsed() > IDLE_RELEASE && at_rest)
                })
                .map(|(r, _)| r.clone())
                .collect(),
            Err(_) => return,
        };
        for robot in idle {
            let c = app.0.held.lock().ok().and_then(|mut h| h.remove(&robot));
            if let Some(c) = c.and_then(|h| Arc::try_unwrap(h.control).ok()) {
                let _ = c.release().await;
            }
        }
    }
}

/// A reply to the page: `{"ok", "message"}` with a status.
struct Reply {
    status: StatusCode,
    message: String,
}

impl Reply {
    fn ok(message: impl Into<String>) -> Self {
        Self { status: StatusCode::OK, message: message.into() }
    }
    fn bad(message: impl Into<String>) -> Self {
        Self { status: StatusCode::BAD_REQUEST, message: message.into() }
    }
    fn refused(message: impl Into<String>) -> Self {
        Self { status: StatusCode::CONFLICT, message: message.into() }
    }
    fn silent(message: impl Into<String>) -> Self {
        Self { status: StatusCode::GATEWAY_TIMEOUT, message: message.into() }
    }
}

impl IntoResponse for Reply {
    fn into_response(self) -> Response {
        let body = serde_json::json!({ "ok": self.status == StatusCode::OK, "message": self.message });
        (self.status, axum::Json(body)).into_response()
    }
}

impl From<Refusal> for Reply {
    fn from(r: Refusal) -> Self {
        match r {
            Refusal::Refused { message, .. } => Reply::refused(message),
            Refusal::Silent(m) => Reply::silent(m),
        }
    }
}

/// Every request must name an allowed host ([`allowed_hosts`]): a page of another name —
/// even one whose name a DNS server points at 127.0.0.1 (DNS rebinding) — reaches nothing.
async fn host_check(State(app): State<App>, req: Request, next: axum::middleware::Next) -> Response {
    let host = req.headers().get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("").to_ascii_lowercase();
    if !app.0.hosts.contains(&host) {
        return Reply {
            status: StatusCode::FORBIDDEN,
            message: format!("requests for host `{host}` are refused (allowed: {})", app.0.hosts.join(", ")),
        }
        .into_response();
    }
    next.run(req).await
}

/// A `POST` must be JSON (a cross-site form cannot send that without the browser asking
/// first) and, when the browser names its origin, come from an allowed host's page.
fn same_origin(h: &HeaderMap, hosts: &[String]) -> Result<(), Reply> {
    let json = h
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(';').next().is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json")));
    if !json {
        return Err(Reply::bad("the request body must be JSON (Content-Type: application/json)"));
    }
    let host = h.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("").to_ascii_lowercase();
    if !hosts.contains(&host) {
        return Err(Reply {
            status: StatusCode::FORBIDDEN,
            message: format!("requests for host `{host}` are refused"),
        });
    }
    if let Some(origin) = h.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("").to_ascii_lowercase();
        let from = origin.strip_prefix("http://").unwrap_or("");
        if !hosts.iter().any(|a| a == from) {
            return Err(Reply {
                status: StatusCode::FORBIDDEN,
                message: format!("requests from {origin} are refused"),
            });
        }
    }
    Ok(())
}

/// The body as `T`, with serde's words for what is wrong.
fn body<T: serde::de::DeserializeOwned>(b: &[u8]) -> Result<T, Reply> {
    let b = if b.iter().all(u8::is_ascii_whitespace) { b"{}".as_slice() } else { b };
    serde_json::from_slice(b).map_err(|e| Reply::bad(format!("malformed request: {e}")))
}

/// The largest request body the pendant reads (its requests are a few dozen bytes).
const BODY_LIMIT: usize = 64 * 1024;

/// The largest body of `POST /api/program`: a pasted program of the wire's largest size,
/// twice for its JSON escaping.
const PROGRAM_BODY_LIMIT: usize = 2 * zenarm_wire::limits::MAX_PROGRAM_BYTES + 4096;

/// A pendant `POST`, taken apart and checked before any handler runs: JSON from the
/// pendant's own origin ([`same_origin`]), the robot of `?robot=`, the body as `T`. What
/// fails is the [`Reply`] the page shows.
struct Post<T, const LIMIT: usize = BODY_LIMIT> {
    robot: String,
    body: T,
}

impl<T: serde::de::DeserializeOwned, const LIMIT: usize> FromRequest<App> for Post<T, LIMIT> {
    type Rejection = Reply;

    async fn from_request(req: Request, app: &App) -> Result<Self, Reply> {
        let (parts, b) = req.into_parts();
        same_origin(&parts.headers, &app.0.hosts)?;
        let Query(w) = Query::<Which>::try_from_uri(&parts.uri).map_err(|e| Reply::bad(format!("query: {e}")))?;
        let robot = app.robot(&w)?;
        let bytes = axum::body::to_bytes(b, LIMIT)
            .await
            .map_err(|e| Reply::bad(format!("the request body (at most {LIMIT} bytes): {e}")))?;
        Ok(Post { robot, body: body(&bytes)? })
    }
}

async fn robots(State(app): State<App>) -> impl IntoResponse {
    let mut names: Vec<String> = app.0.latest.lock().map(|l| l.keys().cloned().collect()).unwrap_or_default();
    if !names.contains(&app.0.robot) {
        names.push(app.0.robot.clone());
    }
    names.sort();
    axum::Json(serde_json::json!({
        "default": app.0.robot,
        "robots": names,
        "enable_refresh_ms": programs::ENABLE_REFRESH_MS,
    }))
}

async fn view(State(app): State<App>, Query(w): Query<Which>) -> Result<axum::Json<View>, Reply> {
    let robot = app.robot(&w)?;
    app.view(&robot)
        .map(axum::Json)
        .ok_or_else(|| Reply { status: StatusCode::NOT_FOUND, message: format!("no state of `{robot}` seen yet") })
}

async fn stream(State(app): State<App>, Query(w): Query<Which>) -> Result<Response, Reply> {
    let robot = app.robot(&w)?;
    // A view whenever a new state has arrived (at most every VIEW_PERIOD), and one a
    // second while none does, so the page can say that the controller is gone.
    let tick = tokio::time::interval(VIEW_PERIOD);
    let s = futures_util::stream::unfold(
        (app, robot, tick, None::<u64>, Instant::now()),
        |(app, robot, mut tick, last, sent)| async move {
            loop {
                tick.tick().await;
                let v = app.view(&robot);
                let fresh = v.as_ref().is_some_and(|v| Some(v.time_ns) != last && v.live);
                if fresh || sent.elapsed() >= Duration::from_secs(1) {
                    let data = match &v {
                        Some(v) => serde_json::to_string(v).unwrap_or_default(),
                        None => serde_json::json!({ "robot": robot, "live": false }).to_string(),
                    };
                    let t = v.as_ref().map(|v| v.time_ns).or(last);
                    let ev = Event::default().event("view").data(data);
                    return Some((Ok::<_, std::convert::Infallible>(ev), (app, robot, tick, t, Instant::now())));
                }
            }
        },
    );
    Ok(Sse::new(s).keep_alive(KeepAlive::default()).into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CmdBody {
    on: Option<bool>,
    mode: Option<String>,
}

async fn command(
    State(app): State<App>,
    Path(verb): Path<String>,
    Post { robot, body: c }: Post<CmdBody>,
) -> Result<Reply, Reply> {
    let verb = verb.as_str();
    let cmd = match verb {
        "power" => Command::Power { on: c.on.ok_or_else(|| Reply::bad("power needs {\"on\": true|false}"))? },
        "mode" => match c.mode.as_deref() {
            Some("t1") => Command::Mode { mode: ModeMsg::T1 },
            Some("auto") => Command::Mode { mode: ModeMsg::Auto },
            _ => return Err(Reply::bad("mode needs {\"mode\": \"t1\"|\"auto\"}")),
        },
        "home" => Command::Home,
        "reset" => Command::Reset,
        "stop" => Command::Stop,
        "pause" => Command::Pause,
        "resume" => Command::Resume,
        "abort" => Command::Abort,
        other => {
            return Err(Reply {
                status: StatusCode::NOT_FOUND,
                message: format!("no command `{other}` (power, home, reset, mode, stop, pause, resume, abort)"),
            });
        }
    };
    if (verb != "power" && c.on.is_some()) || (verb != "mode" && c.mode.is_some()) {
        return Err(Reply::bad(format!("`{verb}` takes no such field")));
    }
    // Anyone may stop the robot; the rest needs control.
    let reply =
        if verb == "stop" { stop(&app, &robot).await? } else { app.control(&robot).await?.command(cmd).await? };
    if reply.ok {
        Ok(Reply::ok(format!("{verb}: done")))
    } else {
        Err(Reply::refused(format!("{verb}: {}", in_buttons(&reply.message.unwrap_or_else(|| "refused".into())))))
    }
}

/// A controlled stop, which anyone may command: under the pendant's lease if it holds one,
/// else unsigned.
async fn stop(app: &App, robot: &str) -> Result<CommandReply, Reply> {
    if let Some(c) = app.touch(robot) {
        return Ok(c.command(Command::Stop).await?);
    }
    let payload = CommandRequest::new(None, None, Command::Stop).encode().map_err(|e| Reply::bad(e.to_string()))?;
    Ok(zenarm_client::ask::query(
        &app.0.session,
        &keys::cmd(robot, "stop"),
        payload,
        None,
        zenarm_client::ask::COMMAND_TIMEOUT,
    )
    .await?)
}

/// The controller's refusals name the command line's commands for the next step; on the
/// page the same step is a button.
fn in_buttons(message: &str) -> String {
    [
        ("run `zenarm home`", "press Home"),
        ("(`zenarm power on`)", "(press Power on)"),
        ("(`zenarm power on`, then `zenarm home`)", "(press Power on, then Home)"),
    ]
    .iter()
    .fold(message.to_string(), |m, (cli, page)| m.replace(cli, page))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JogBody {
    #[serde(default)]
    linear_mm_s: [f64; 3],
    #[serde(default)]
    angular_deg_s: [f64; 3],
    /// `base` (default) or `tool`: the frame of the linear and angular parts.
    frame: Option<String>,
    /// A joint jog instead (deg/s per joint).
    joints_deg_s: Option<[f64; 6]>,
}

async fn jog(State(app): State<App>, Post { robot, body: j }: Post<JogBody>) -> Result<Reply, Reply> {
    let fine = |v: &[f64], max: f64| v.iter().all(|x| x.is_finite() && x.abs() <= max);
    let joints = j.joints_deg_s.unwrap_or_default();
    if !fine(&j.linear_mm_s, JOG_MAX_MM_S) || !fine(&j.angular_deg_s, JOG_MAX_DEG_S) || !fine(&joints, JOG_MAX_DEG_S) {
        return Err(Reply::bad(format!(
            "a jog is at most {JOG_MAX_MM_S} mm/s and {JOG_MAX_DEG_S} °/s per axis or joint, finite"
        )));
    }
    let cartesian = j.linear_mm_s.iter().chain(&j.angular_deg_s).any(|x| *x != 0.0);
    if j.joints_deg_s.is_some() && cartesian {
        return Err(Reply::bad("a jog moves joints or the TCP, not both"));
    }
    let tool = match j.frame.as_deref() {
        None | Some("base") => false,
        Some("tool") => true,
        Some(other) => return Err(Reply::bad(format!("the jog frame is `base` or `tool`, not `{other}`"))),
    };
    let still = !cartesian && joints.iter().all(|x| *x == 0.0);
    // A zero twist ends a jog: no lease is taken for it.
    // In T1 a jog from the page needs the page's enabling device held (a deliberate act),
    // whatever the cell's enabling input says.
    let t1 = app.state(&robot).is_some_and(|m| m.state.mode == ModeMsg::T1);
    let held = app.0.enabling.lock().is_ok_and(|m| m.get(&robot).is_some_and(|until| *until > Instant::now()));
    if t1 && !still && !held {
        return Err(Reply::refused("T1: hold the enabling device (the pendant's button, or Shift) while you jog"));
    }
    let c = if still {
        match app.touch(&robot) {
            Some(c) => c,
            None => return Ok(Reply::ok("not jogging")),
        }
    } else {
        app.control(&robot).await?
    };
    if j.joints_deg_s.is_some() {
        c.put_joint_jog(joints.map(f64::to_radians)).await?;
        return Ok(Reply::ok("jog"));
    }
    let (mut lin, mut ang) = (j.linear_mm_s.map(|x| x * 1e-3), j.angular_deg_s.map(f64::to_radians));
    if tool && cartesian {
        // The tool frame's axes in the base frame: the TCP's orientation now.
        let r = app
            .state(&robot)
            .and_then(|m| app.0.model.fk_tcp(&m.state.joints).ok())
            .ok_or_else(|| Reply::silent("no state of the robot: the tool frame is not known"))?
            .rotation;
        let turn = |v: [f64; 3]| (r * nalgebra::Vector3::from(v)).into();
        (lin, ang) = (turn(lin), turn(ang));
    }
    c.put_twist(lin, ang).await?;
    Ok(Reply::ok("jog"))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Empty {}

async fn release(State(app): State<App>, Post { robot, body: Empty {} }: Post<Empty>) -> Result<Reply, Reply> {
    let held = app.0.held.lock().ok().and_then(|mut h| h.remove(&robot));
    match held.map(|h| Arc::try_unwrap(h.control)) {
        Some(Ok(c)) => {
            c.release().await?;
            Ok(Reply::ok("control released"))
        }
        // In use by a request right now: it lapses when that one is done with it.
        Some(Err(_)) => Ok(Reply::ok("control released")),
        None => Ok(Reply::ok("the pendant does not hold control")),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EstopBody {
    pressed: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IoBody {
    enabling: Option<String>,
    light_curtain_clear: Option<bool>,
    door_closed: Option<bool>,
}

async fn sim_io(app: &App, robot: &str, r: &SimIoRequest) -> Result<(), Reply> {
    crate::robot::sim_io(&app.0.session, robot, r).await.map(|_| ()).map_err(|e| Reply::silent(format!("{e:#}")))
}

async fn estop(State(app): State<App>, Post { robot, body: e }: Post<EstopBody>) -> Result<Reply, Reply> {
    if let Err(silent) =
        sim_io(&app, &robot, &SimIoRequest { estop_pressed: Some(e.pressed), ..Default::default() }).await
    {
        if !e.pressed {
            return Err(silent);
        }
        // No simulated safety I/O (a real one owns `io/safety`): the page's button cannot
        // press the cell's e-stop, but it must still stop the robot.
        let r = stop(&app, &robot).await?;
        return Err(Reply::refused(format!(
            "no simulated safety I/O answered ({}): a controlled stop was commanded instead{}; the cell's emergency stop is its hardware button",
            silent.message,
            if r.ok { "" } else { " and refused" },
        )));
    }
    Ok(Reply::ok(if e.pressed {
        "emergency stop pressed"
    } else {
        "emergency stop released: press Reset to clear the stop"
    }))
}

async fn io(State(app): State<App>, Post { robot, body: i }: Post<IoBody>) -> Result<Reply, Reply> {
    let enabling = match i.enabling.as_deref() {
        None => None,
        Some("released") => Some(EnablingMsg::Released),
        Some("enabled") => Some(EnablingMsg::Enabled),
        Some("panic") => Some(EnablingMsg::Panic),
        Some(_) => return Err(Reply::bad("enabling is \"released\", \"enabled\" or \"panic\"")),
    };
    let r = SimIoRequest {
        v: VERSION,
        estop_pressed: None,
        enabling,
        light_curtain_clear: i.light_curtain_clear,
        door_closed: i.door_closed,
    };
    sim_io(&app, &robot, &r).await?;
    Ok(Reply::ok("inputs set"))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn refusals_name_the_pages_buttons() {
        let not_homed = "`move joints` is not allowed while the robot is Standby: not homed; run `zenarm home`";
        assert_eq!(
            in_buttons(not_homed),
            "`move joints` is not allowed while the robot is Standby: not homed; press Home"
        );
        let off = "`home` is not allowed while the robot is Disabled: power on first (`zenarm power on`)";
        assert!(in_buttons(off).ends_with("power on first (press Power on)"));
        let off = "`move joints` is not allowed while the robot is Disabled: not homed; power on and home first (`zenarm power on`, then `zenarm home`)";
        assert!(in_buttons(off).ends_with("power on and home first (press Power on, then Home)"));
        assert_eq!(in_buttons("controlled by alice"), "controlled by alice");
        // The controller's own refusals, as they are worded today: no command line left.
        let mut c = zenarm_controller::sim::rx60(Default::default(), zenarm_controller::sim::START_JOINTS).unwrap();
        let q = zenarm_controller::sim::START_JOINTS;
        let refusals = [c.home(0).unwrap_err().to_string(), c.move_joints(&q, 0.5, 0).unwrap_err().to_string()];
        for r in &refusals {
            let page = in_buttons(r);
            assert!(!page.contains("zenarm") && page.contains("press Power on"), "{r} → {page}");
        }
    }

    #[test]
    fn the_view_draws_the_arm_from_forward_kinematics() {
        let model = zenarm_kinematics::model::presets::rx60();
        let q = [0.1, -0.4, 1.9, 0.2, 0.5, -0.3];
        let (axes, brakes) = (vec!["standstill"; 6], vec!["released"; 6]);
        let mut msg: StateMsg = serde_json::from_value(serde_json::json!({
            "v": VERSION, "holder": null,
            "state": {
                "time_ns": 1, "group": "standby", "axes": axes, "mode": "t1",
                "inputs": { "estop_pressed": false, "enabling": "enabled", "light_curtain_clear": true, "door_closed": true },
                "homed": true, "joints": q, "velocities": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "reference": q, "following_error": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                "powered": [true, true, true, true, true, true], "brakes": brakes, "tcp_m": [0.0, 0.0, 0.0], "tcp_speed_m_s": 0.0,
                "stopping": null, "latched": null
            },
            "safety": { "level": "ok", "text": "Not homed: run `zenarm home`", "interlocks": [], "io_silent": false },
            "stops": []
        }))
        .unwrap();
        msg.state.homed = true;
        let v = view_of(&model, "rx60", &msg, Duration::ZERO);
        assert_eq!(v.links_mm.len(), 6 + 2);
        let tcp = model.fk_tcp(&q).unwrap().translation.vector * 1e3;
        assert_eq!(v.links_mm.last().copied().unwrap(), [tcp.x, tcp.y, tcp.z]);
        // The triad is orthonormal and right-handed.
        let a = v.tcp_axes.map(nalgebra::Vector3::from);
        assert!((a[0].cross(&a[1]) - a[2]).norm() < 1e-12);
        assert!((v.joints_deg[2] - 1.9f64.to_degrees()).abs() < 1e-12);
        // The controller's words, its command line named as the page's buttons.
        assert_eq!(v.safety.text, "Not homed: press Home");
    }

    #[test]
    fn only_json_from_an_allowed_origin_and_host_is_accepted() {
        let hosts = allowed_hosts("127.0.0.1:8080".parse().unwrap(), &["cell-pc".to_string()]);
        let mut h = HeaderMap::new();
        assert_eq!(same_origin(&h, &hosts).err().unwrap().status, StatusCode::BAD_REQUEST);
        h.insert(header::CONTENT_TYPE, "application/json".parse().unwrap());
        h.insert(header::HOST, "127.0.0.1:8080".parse().unwrap());
        assert!(same_origin(&h, &hosts).is_ok());
        h.insert(header::ORIGIN, "http://127.0.0.1:8080".parse().unwrap());
        assert!(same_origin(&h, &hosts).is_ok());
        h.insert(header::ORIGIN, "http://localhost:8080".parse().unwrap());
        assert!(same_origin(&h, &hosts).is_ok(), "the page loaded as localhost");
        h.insert(header::ORIGIN, "http://evil.example".parse().unwrap());
        assert_eq!(same_origin(&h, &hosts).err().unwrap().status, StatusCode::FORBIDDEN);
        // DNS rebinding: the evil name points at 127.0.0.1, so Host and Origin agree.
        h.insert(header::HOST, "evil.example:8080".parse().unwrap());
        h.insert(header::ORIGIN, "http://evil.example:8080".parse().unwrap());
        assert_eq!(same_origin(&h, &hosts).err().unwrap().status, StatusCode::FORBIDDEN);
        // A configured name.
        h.insert(header::HOST, "cell-pc:8080".parse().unwrap());
        h.insert(header::ORIGIN, "http://cell-pc:8080".parse().unwrap());
        assert!(same_origin(&h, &hosts).is_ok());
        h.insert(header::CONTENT_TYPE, "text/plain".parse().unwrap());
        assert_eq!(same_origin(&h, &hosts).err().unwrap().status, StatusCode::BAD_REQUEST);
    }
}
