//! The pendant server's state — the robots seen, the leases it holds, the programs and the
//! enabling devices — and the shapes of its requests and replies (a bounded JSON body, a
//! reply in words with its status), shared by the handlers.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Result;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use zenarm_client::{Control, Refusal};
use zenarm_kinematics::model::RobotModel;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use super::view::*;

/// Its name as a control holder.
pub const HOLDER: &str = "pendant";
/// The lease is given back after this long without a pendant action (robot at rest).
pub const IDLE_RELEASE: Duration = Duration::from_secs(10);
/// The pendant's control of one robot.
pub(super) struct Held {
    pub(super) control: Arc<Control>,
    pub(super) last_use: Instant,
}

pub(super) struct Inner {
    pub(super) session: zenoh::Session,
    pub(super) model: RobotModel,
    pub(super) robot: String,
    pub(super) latest: Mutex<HashMap<String, (Instant, StateMsg)>>,
    pub(super) held: Mutex<HashMap<String, Held>>,
    /// The hosts (`name:port`) requests may name.
    pub(super) hosts: Vec<String>,
    /// One lease acquisition at a time per pendant.
    pub(super) acquiring: tokio::sync::Mutex<()>,
    /// Where the programs of the program view are.
    pub(super) programs: PathBuf,
    /// The latest program status of each robot.
    pub(super) program_status: Mutex<HashMap<String, ProgramStatusMsg>>,
    /// Held enabling devices: until when each lasts without a repeat.
    pub(super) enabling: Mutex<HashMap<String, Instant>>,
    /// The controller's workspace cuboid (mm), drawn when given.
    pub(super) workspace: Option<[[f64; 3]; 2]>,
}

#[derive(Clone)]
pub(super) struct App(pub(super) Arc<Inner>);

/// `?robot=` (default: the robot of `zenarm up`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Which {
    pub(super) robot: Option<String>,
}

impl App {
    pub(super) fn robot(&self, w: &Which) -> Result<String, Reply> {
        let r = w.robot.clone().unwrap_or_else(|| self.0.robot.clone());
        if !keys::valid_name(&r) {
            return Err(Reply::bad(format!("`{r}` is not a robot name")));
        }
        Ok(r)
    }

    pub(super) fn view(&self, robot: &str) -> Option<View> {
        let l = self.0.latest.lock().ok()?;
        let (at, m) = l.get(robot)?;
        let mut v = view_of(&self.0.model, robot, m, at.elapsed());
        v.workspace_mm = self.0.workspace;
        v.program = self.0.program_status.lock().ok().and_then(|p| p.get(robot).cloned());
        Some(v)
    }

    pub(super) fn state(&self, robot: &str) -> Option<StateMsg> {
        let l = self.0.latest.lock().ok()?;
        l.get(robot).filter(|(at, _)| at.elapsed() < STALE).map(|(_, m)| m.clone())
    }

    /// The pendant's control of `robot`: the one it holds, or a new one.
    pub(super) async fn control(&self, robot: &str) -> Result<Arc<Control>, Reply> {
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
    pub(super) fn touch(&self, robot: &str) -> Option<Arc<Control>> {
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
pub(super) async fn keep_leases(app: App) {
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
pub(super) struct Reply {
    pub(super) status: StatusCode,
    pub(super) message: String,
}

impl Reply {
    pub(super) fn ok(message: impl Into<String>) -> Self {
        Self { status: StatusCode::OK, message: message.into() }
    }
    pub(super) fn bad(message: impl Into<String>) -> Self {
        Self { status: StatusCode::BAD_REQUEST, message: message.into() }
    }
    pub(super) fn refused(message: impl Into<String>) -> Self {
        Self { status: StatusCode::CONFLICT, message: message.into() }
    }
    pub(super) fn silent(message: impl Into<String>) -> Self {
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

pub(super) async fn sim_io(app: &App, robot: &str, r: &SimIoRequest) -> Result<(), Reply> {
    crate::robot::sim_io(&app.0.session, robot, r).await.map(|_| ()).map_err(|e| Reply::silent(format!("{e:#}")))
}
