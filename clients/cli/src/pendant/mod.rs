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
//! | module | what |
//! |---|---|
//! | this file | binding, the routes, serving |
//! | `guard` | the host and origin guards, the bounded JSON body of a `POST` |
//! | `app` | the server's state (robots seen, leases held) and its replies |
//! | `api` | the handlers of the HTTP API |
//! | `view` | the 3-D view model sent to the page, refusals in the page's words |
//! | [`programs`] | the program view and the enabling device |
//!
//! The page, its script and style are `index.html`, `pendant.js` and `pendant.css` beside
//! these files, embedded in the binary.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Result, anyhow};
use axum::Router;
use axum::http::header;
use axum::routing::{get, post};
use zenarm_client::Control;
use zenarm_kinematics::model::RobotModel;
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

mod api;
mod app;
mod guard;
mod programs;
mod view;
use api::*;
use app::*;
pub use guard::allowed_hosts;
use guard::*;
pub use programs::DEFAULT_PROGRAMS_DIR;

/// The pendant's address unless `--pendant-addr` says otherwise.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
const INDEX_HTML: &str = include_str!("index.html");
const PENDANT_JS: &str = include_str!("pendant.js");
const PENDANT_CSS: &str = include_str!("pendant.css");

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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use std::time::Duration;

    use axum::http::{HeaderMap, StatusCode};

    use super::guard::*;
    use super::view::*;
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
