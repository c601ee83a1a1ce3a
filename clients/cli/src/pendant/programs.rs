//! The pendant's program view and enabling device (docs/pendant.md).
//!
//! - `GET /api/programs`: the `.ngc` files of the pendant's programs directory
//!   (`programs/` where `zenarm up` runs, or `--pendant-programs`);
//! - `GET /api/program?name=N`: one of them, as text;
//! - `POST /api/program?robot=R` with `{"name", "text", "check_only"}`: the controller's
//!   check (anyone) or check and run (under the pendant's lease), answered with every
//!   problem and its line; the running program's status comes with each view;
//! - `POST /api/enable?robot=R` with `{"held": bool}`: the enabling device as a deliberate
//!   hold. The page sends `held: true` every [`ENABLE_REFRESH_MS`] while the button is
//!   pressed; each press renews the simulated I/O's own hold of [`ENABLE_HOLD`] (`io/sim`'s
//!   `hold_ms`), which lets go of the device when that stops — a closed tab, a lost
//!   connection, a frozen page or a pendant that went away let go of it like a hand does.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use zenarm_wire::keys;
use zenarm_wire::limits::{MAX_NAME_BYTES, MAX_PROGRAM_BYTES};
use zenarm_wire::msg::*;

use super::app::{App, Reply, sim_io};
use super::guard::{PROGRAM_BODY_LIMIT, Post};
use super::view::in_buttons;

/// The programs directory unless `--pendant-programs` says otherwise.
pub const DEFAULT_PROGRAMS_DIR: &str = "programs";

/// Most programs listed (the first ones by name).
pub const MAX_LISTED: usize = 500;

/// How often the page repeats a held enabling device (ms): it is released
/// [`ENABLE_HOLD`] after the last.
pub const ENABLE_REFRESH_MS: u64 = 150;

/// How long a held enabling device lasts without the page repeating it.
pub const ENABLE_HOLD: Duration = Duration::from_millis(600);

/// How long a check or a run may take to be answered.
const PROGRAM_TIMEOUT: Duration = Duration::from_secs(60);

/// A program's name as the page may ask for it: a file name of the directory itself
/// (no separator, not hidden), ending in `.ngc`, at most [`MAX_NAME_BYTES`].
fn checked_name(name: &str) -> Result<&str, Reply> {
    let fine = !name.is_empty()
        && name.len() <= MAX_NAME_BYTES
        && name.ends_with(".ngc")
        && !name.starts_with('.')
        && !name.contains(['/', '\\', '\0']);
    if fine {
        Ok(name)
    } else {
        Err(Reply::bad(format!(
            "`{name}` is not a program of the list (a `.ngc` file name of at most {MAX_NAME_BYTES} bytes)"
        )))
    }
}

fn list_dir(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| checked_name(n).is_ok())
        .collect();
    names.sort();
    names.truncate(MAX_LISTED);
    names
}

/// `GET /api/programs`.
pub(super) async fn list(State(app): State<App>) -> impl IntoResponse {
    let dir = app.0.programs.clone();
    let names = tokio::task::spawn_blocking(move || list_dir(&dir)).await.unwrap_or_default();
    axum::Json(serde_json::json!({ "dir": app.0.programs.display().to_string(), "programs": names }))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Named {
    name: String,
}

fn read_program(dir: &Path, name: &str) -> Result<String, Reply> {
    let path: PathBuf = dir.join(name);
    let not_found = |e: std::io::Error| Reply { status: StatusCode::NOT_FOUND, message: format!("{name}: {e}") };
    let len = std::fs::metadata(&path).map_err(not_found)?.len();
    if len > MAX_PROGRAM_BYTES as u64 {
        return Err(Reply::bad(format!("{name}: {len} bytes, more than a program may have ({MAX_PROGRAM_BYTES})")));
    }
    let bytes = std::fs::read(&path).map_err(not_found)?;
    crate::program::program_text(&bytes, name).map_err(|e| Reply::bad(format!("{e:#}")))
}

/// `GET /api/program?name=N`.
pub(super) async fn load(State(app): State<App>, Query(n): Query<Named>) -> Result<Response, Reply> {
    let name = checked_name(&n.name)?.to_string();
    let dir = app.0.programs.clone();
    let n = name.clone();
    let text = tokio::task::spawn_blocking(move || read_program(&dir, &n))
        .await
        .map_err(|e| Reply::silent(format!("reading {name}: {e}")))??;
    Ok(axum::Json(serde_json::json!({ "name": name, "text": text })).into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ProgramBody {
    name: String,
    text: String,
    #[serde(default)]
    check_only: bool,
}

/// The page's view of a check or a run.
#[derive(Serialize)]
struct ProgramAnswer {
    ok: bool,
    message: String,
    problems: Vec<ProblemMsg>,
    notes: Vec<ProblemMsg>,
    segments: usize,
    duration_s: f64,
    length_mm: f64,
    id: Option<u64>,
}

/// `POST /api/program`.
pub(super) async fn program(
    State(app): State<App>,
    Post { robot, body: p }: Post<ProgramBody, PROGRAM_BODY_LIMIT>,
) -> Response {
    match run_or_check(&app, &robot, p).await {
        Ok((status, a)) => (status, axum::Json(a)).into_response(),
        Err(r) => r.into_response(),
    }
}

async fn run_or_check(app: &App, robot: &str, p: ProgramBody) -> Result<(StatusCode, ProgramAnswer), Reply> {
    if p.name.is_empty() || p.name.len() > MAX_NAME_BYTES {
        return Err(Reply::bad(format!("a program's name has 1 to {MAX_NAME_BYTES} bytes")));
    }
    if p.text.len() > MAX_PROGRAM_BYTES {
        return Err(Reply::bad(format!("a program has at most {MAX_PROGRAM_BYTES} bytes")));
    }
    let r: ProgramReply = if p.check_only {
        let req = ProgramRequest { v: VERSION, lease: None, seq: None, name: p.name, text: p.text, check_only: true };
        match zenarm_client::ask::ask(&app.0.session, &keys::cmd(robot, "program"), &req, PROGRAM_TIMEOUT).await {
            Ok(r) => r,
            Err(zenarm_client::Refusal::Refused { code, message }) => ProgramReply::err_code(&code, message),
            Err(e) => return Err(e.into()),
        }
    } else {
        let c = app.control(robot).await?;
        match c.program(&p.name, &p.text, false, PROGRAM_TIMEOUT).await {
            Ok(r) => r,
            Err(zenarm_client::Refusal::Refused { code, message }) => ProgramReply::err_code(&code, message),
            Err(e) => return Err(e.into()),
        }
    };
    let message = match (r.ok, r.message.clone()) {
        (true, m) => m.unwrap_or_else(|| "done".into()),
        (false, m) => in_buttons(&m.unwrap_or_else(|| "refused".into())),
    };
    let status = if r.ok { StatusCode::OK } else { StatusCode::CONFLICT };
    Ok((
        status,
        ProgramAnswer {
            ok: r.ok,
            message,
            problems: r.problems,
            notes: r.notes,
            segments: r.segments,
            duration_s: r.duration_s,
            length_mm: r.length_mm,
            id: r.id,
        },
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EnableBody {
    held: bool,
}

/// `POST /api/enable`.
pub(super) async fn enable(State(app): State<App>, Post { robot, body: e }: Post<EnableBody>) -> Result<Reply, Reply> {
    if let Ok(mut m) = app.0.enabling.lock() {
        if e.held {
            m.insert(robot.clone(), Instant::now() + ENABLE_HOLD);
        } else {
            m.remove(&robot);
        }
    }
    // Every press and every repeat renews the simulated I/O's own hold ([`ENABLE_HOLD`]
    // from its arrival): the device is held only while this pendant keeps saying so, and a
    // pendant that goes away (its process ended, its network cut) lets go of it within
    // ENABLE_HOLD — by the simulated I/O, not by this server.
    set_enabling(&app, &robot, e.held).await?;
    Ok(Reply::ok(if e.held { "enabling device held" } else { "enabling device released" }))
}

async fn set_enabling(app: &App, robot: &str, held: bool) -> Result<(), Reply> {
    let r = if held {
        let hold_ms = u32::try_from(ENABLE_HOLD.as_millis()).unwrap_or(zenarm_wire::limits::MAX_ENABLING_HOLD_MS);
        SimIoRequest { enabling: Some(EnablingMsg::Enabled), hold_ms: Some(hold_ms), ..Default::default() }
    } else {
        SimIoRequest { enabling: Some(EnablingMsg::Released), ..Default::default() }
    };
    sim_io(app, robot, &r).await
}

/// Forgets every hold whose page stopped repeating it (the jog's check already reads a
/// lapsed one as released). The device itself needs no message: the simulated I/O lets go
/// of a hold that is not renewed within its `hold_ms` ([`ENABLE_HOLD`]), page gone or
/// pendant gone alike.
pub(super) async fn enabling_deadman(app: App) {
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    loop {
        tick.tick().await;
        let Ok(mut m) = app.0.enabling.lock() else { return };
        let now = Instant::now();
        m.retain(|_, until| *until > now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_ngc_file_names_of_the_directory_are_programs() {
        for good in ["four-problems.ngc", "a b.ngc", "x.y.ngc"] {
            assert!(checked_name(good).is_ok(), "{good}");
        }
        let long = format!("{}.ngc", "a".repeat(MAX_NAME_BYTES));
        for bad in ["", "../secret.ngc", "a/b.ngc", "a\\b.ngc", ".hidden.ngc", "notes.txt", long.as_str(), "nul\0.ngc"]
        {
            assert!(checked_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_list_holds_the_shipped_programs_and_reads_them() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../programs");
        let names = list_dir(&dir);
        assert!(names.contains(&"four-problems.ngc".to_string()), "{names:?}");
        assert!(names.contains(&"thesis-examples.ngc".to_string()), "{names:?}");
        let text = read_program(&dir, "four-problems.ngc").unwrap_or_else(|r| panic!("{}", r.message));
        assert!(text.contains("WS_MAIN_DEF"));
        assert_eq!(read_program(&dir, "missing.ngc").err().map(|r| r.status), Some(StatusCode::NOT_FOUND));
    }
}
