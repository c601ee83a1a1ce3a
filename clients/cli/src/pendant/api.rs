//! The HTTP API's handlers: the robots, the view and its event stream, the commands, the
//! jog, the release of control, the emergency stop and the simulated safety I/O.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use super::app::*;
use super::guard::Post;
use super::programs;
use super::view::*;

/// Views are sent at most this often (≈ 30 per second).
pub(super) const VIEW_PERIOD: Duration = Duration::from_millis(33);
/// Jog speeds accepted from the page (the controller caps them further, T1: 240 mm/s).
pub(super) const JOG_MAX_MM_S: f64 = 250.0;
pub(super) const JOG_MAX_DEG_S: f64 = 45.0;

pub(super) async fn robots(State(app): State<App>) -> impl IntoResponse {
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

pub(super) async fn view(State(app): State<App>, Query(w): Query<Which>) -> Result<axum::Json<View>, Reply> {
    let robot = app.robot(&w)?;
    app.view(&robot)
        .map(axum::Json)
        .ok_or_else(|| Reply { status: StatusCode::NOT_FOUND, message: format!("no state of `{robot}` seen yet") })
}

pub(super) async fn stream(State(app): State<App>, Query(w): Query<Which>) -> Result<Response, Reply> {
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
pub(super) struct CmdBody {
    pub(super) on: Option<bool>,
    pub(super) mode: Option<String>,
}

pub(super) async fn command(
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
pub(super) async fn stop(app: &App, robot: &str) -> Result<CommandReply, Reply> {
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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct JogBody {
    #[serde(default)]
    pub(super) linear_mm_s: [f64; 3],
    #[serde(default)]
    pub(super) angular_deg_s: [f64; 3],
    /// `base` (default) or `tool`: the frame of the linear and angular parts.
    pub(super) frame: Option<String>,
    /// A joint jog instead (deg/s per joint).
    pub(super) joints_deg_s: Option<[f64; 6]>,
}

pub(super) async fn jog(State(app): State<App>, Post { robot, body: j }: Post<JogBody>) -> Result<Reply, Reply> {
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
pub(super) struct Empty {}

pub(super) async fn release(
    State(app): State<App>,
    Post { robot, body: Empty {} }: Post<Empty>,
) -> Result<Reply, Reply> {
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
pub(super) struct EstopBody {
    pub(super) pressed: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct IoBody {
    pub(super) enabling: Option<String>,
    pub(super) light_curtain_clear: Option<bool>,
    pub(super) door_closed: Option<bool>,
}

pub(super) async fn estop(State(app): State<App>, Post { robot, body: e }: Post<EstopBody>) -> Result<Reply, Reply> {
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

pub(super) async fn io(State(app): State<App>, Post { robot, body: i }: Post<IoBody>) -> Result<Reply, Reply> {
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
        hold_ms: None,
        light_curtain_clear: i.light_curtain_clear,
        door_closed: i.door_closed,
    };
    sim_io(&app, &robot, &r).await?;
    Ok(Reply::ok("inputs set"))
}
