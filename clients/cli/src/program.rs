//! `zenarm run [--check] prog.ngc`: G-code programs (`docs/programs.md`).
//!
//! - `--check --offline`: parse and plan here with the kinematics library, from given joints
//!   (no controller needed);
//! - `--check`: the controller checks it from the robot's joints through its kinematics node;
//! - otherwise the controller checks and runs it; a progress line follows it, `p`/`r`/`a`
//!   (then Enter) pause, resume and abort it, Ctrl-C aborts it; a report ends it.

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use zenarm_controller::config::ControllerConfig;
use zenarm_controller::program::{Context, Limits, LocalIk, ProblemKind, check};
use zenarm_kinematics::ik::IkSolver;
use zenarm_kinematics::model::presets;
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;

use crate::demo::{must, take_control_as};
use zenarm_client::Control;

/// Prints one problem like a compiler: `file:line:col: kind: message`, the line, a caret;
/// a problem that may only follow from an earlier one says so.
fn show(file: &str, text: &str, line: usize, col: usize, kind: &str, message: &str, knock_on_of: Option<usize>) {
    match knock_on_of {
        Some(l) => eprintln!("{file}:{line}:{col}: {kind}: {message} (may only follow from line {l})"),
        None => eprintln!("{file}:{line}:{col}: {kind}: {message}"),
    }
    if let Some(src) = text.split('\n').nth(line.saturating_sub(1)) {
        let src = src.trim_end_matches('\r');
        eprintln!("{line:5} | {src}");
        eprintln!("      | {}^", " ".repeat(col.saturating_sub(1).min(src.chars().count())));
    }
}

/// A program file's text: UTF-8 (a byte-order mark is dropped), or UTF-16 with its
/// byte-order mark (as some Windows editors save it). Anything else is refused with the
/// line and column of the first byte that is not UTF-8.
pub(crate) fn program_text(bytes: &[u8], file: &str) -> Result<String> {
    let utf16 = |le: bool| -> Result<String> {
        let body = &bytes[2..];
        if body.len() % 2 != 0 {
            bail!("{file}: a UTF-16 file of an odd number of bytes (cut off?); save it as UTF-8");
        }
        let units = body
            .chunks_exact(2)
            .map(|c| if le { u16::from_le_bytes([c[0], c[1]]) } else { u16::from_be_bytes([c[0], c[1]]) });
        char::decode_utf16(units)
            .collect::<Result<String, _>>()
            .map_err(|e| anyhow!("{file}: not valid UTF-16 ({e}); save it as UTF-8"))
    };
    match bytes {
        [0xEF, 0xBB, 0xBF, rest @ ..] => program_text(rest, file),
        [0xFF, 0xFE, ..] => utf16(true),
        [0xFE, 0xFF, ..] => utf16(false),
        _ => match std::str::from_utf8(bytes) {
            Ok(t) => Ok(t.to_string()),
            Err(e) => {
                let good = &bytes[..e.valid_up_to()];
                let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
                let start = good.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                let col = String::from_utf8_lossy(&good[start..]).chars().count() + 1;
                let hint = if bytes.iter().take(64).filter(|&&b| b == 0).count() > 8 {
                    " (it looks like UTF-16 without a byte-order mark)"
                } else {
                    ""
                };
                bail!("{file}:{line}:{col}: the file is not UTF-8 text{hint}; save it as UTF-8")
            }
        },
    }
}

fn read(path: &Path) -> Result<(String, String)> {
    let bytes = std::fs::read(path).map_err(|e| anyhow!("cannot read {}: {e}", path.display()))?;
    let text = program_text(&bytes, &path.display().to_string())?;
    let mut name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "program".into());
    // A name on the wire is at most MAX_NAME_BYTES: a longer file name is cut at a character.
    while name.len() > zenarm_wire::limits::MAX_NAME_BYTES {
        name.pop();
    }
    Ok((name, text))
}

/// Offline check: plans with the library's `solver` from `joints_deg`, in T1 or AUTO.
pub fn check_offline(path: &Path, joints_deg: &[f64], t1: bool, solver: &str, json: bool) -> Result<()> {
    let (name, text) = read(path)?;
    if joints_deg.len() != 6 {
        bail!("--joints needs 6 angles (degrees), got {}", joints_deg.len());
    }
    let model = presets::rx60();
    let s: Box<dyn IkSolver> = match solver {
        "analytic" => Box::new(zenarm_kinematics::ik::analytic::AnalyticSolver::new(model.clone())?),
        "jacobian" => Box::new(zenarm_kinematics::ik::iterative::IterativeSolver::new(model.clone())),
        other => bail!("unknown solver `{other}` (analytic, jacobian)"),
    };
    let mut start = [0.0; 6];
    for (x, d) in start.iter_mut().zip(joints_deg) {
        *x = d.to_radians();
    }
    let cfg = ControllerConfig::default();
    let ctx = Context {
        model: &model,
        start,
        limits: Limits::for_controller(&model, &cfg, t1),
        workspace_mm: cfg.workspace.map(|w| (w.min_mm, w.max_mm)),
    };
    let result = check(&text, &ctx, &mut LocalIk(s.as_ref()));
    let kind =
        |k: ProblemKind| serde_json::to_value(k).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
    match result {
        Ok(p) => {
            if json {
                let v = serde_json::json!({
                    "ok": true, "segments": p.segments, "duration_s": p.duration_s(),
                    "notes": p.notes,
                });
                outln!("{v}");
            } else {
                for n in &p.notes {
                    show(&name, &text, n.line, n.col, "note", &n.message, None);
                }
                let len = p.segments.iter().fold(0.0, |a, s| a + s.length_mm);
                outln!(
                    "{name}: the check passed — {} segments, {len:.1} mm of path, {:.2} s{}",
                    p.segments.len(),
                    p.duration_s(),
                    if t1 { " in T1" } else { " in AUTO" }
                );
            }
            Ok(())
        }
        Err(problems) => {
            if json {
                outln!("{}", serde_json::json!({ "ok": false, "problems": problems }));
            } else {
                for p in &problems {
                    show(&name, &text, p.line, p.col, &kind(p.kind), &p.message, p.knock_on_of);
                }
            }
            bail!("{name}: the check found {} problem(s)", problems.len())
        }
    }
}

/// How long a program's check may take to be answered.
const CHECK_TIMEOUT: Duration = Duration::from_secs(60);

async fn ask(s: &zenoh::Session, robot: &str, req: &ProgramRequest) -> Result<ProgramReply> {
    match zenarm_client::ask::ask(s, &keys::cmd(robot, "program"), req, CHECK_TIMEOUT).await {
        Ok(r) => Ok(r),
        Err(zenarm_client::Refusal::Refused { code, message }) => Ok(ProgramReply::err_code(&code, message)),
        Err(e) => Err(e.into()),
    }
}

fn refused(name: &str, text: &str, r: &ProgramReply, json: bool) -> anyhow::Error {
    if json {
        outln!("{}", serde_json::to_string(r).unwrap_or_default());
    } else {
        for p in &r.problems {
            show(name, text, p.line, p.col, &p.kind, &p.message, p.knock_on_of);
        }
    }
    match r.code.as_deref() {
        Some("check-failed") => anyhow!("{name}: the check found {} problem(s); nothing moved", r.problems.len()),
        _ => anyhow!(
            "{name}: refused: {} ({})",
            r.message.clone().unwrap_or_default(),
            r.code.clone().unwrap_or_default()
        ),
    }
}

/// The run's state as on the wire.
fn state_name(s: ProgramStateMsg) -> &'static str {
    match s {
        ProgramStateMsg::Running => "running",
        ProgramStateMsg::Paused => "paused",
        ProgramStateMsg::Done => "done",
        ProgramStateMsg::Aborted => "aborted",
        ProgramStateMsg::Stopped => "stopped",
    }
}

fn bar(p: &ProgramStatusMsg) -> String {
    let f = if p.total_s > 0.0 { (p.elapsed_s / p.total_s).clamp(0.0, 1.0) } else { 1.0 };
    let n = (f * 30.0).round() as usize;
    format!(
        "[{}{}] {:3.0} %  line {:<4} segment {}/{}  {:.1} s of {:.1} s ({:.1} s left)  path dev {:.3} mm  {}",
        "#".repeat(n),
        ".".repeat(30 - n),
        f * 100.0,
        p.line,
        p.segment,
        p.segments,
        p.elapsed_s,
        p.total_s,
        (p.total_s - p.elapsed_s).max(0.0),
        p.max_path_dev_mm,
        state_name(p.state)
    )
}

/// Checks (and, unless `check_only`, runs) a program on the controller of `robot`.
pub async fn run(s: &zenoh::Session, robot: &str, path: &Path, check_only: bool, json: bool) -> Result<()> {
    let (name, text) = read(path)?;
    if check_only {
        let r = ask(
            s,
            robot,
            &ProgramRequest {
                v: VERSION,
                lease: None,
                seq: None,
                name: name.clone(),
                text: text.clone(),
                check_only: true,
            },
        )
        .await?;
        if !r.ok {
            return Err(refused(&name, &text, &r, json));
        }
        if json {
            outln!("{}", serde_json::to_string(&r)?);
        } else {
            for n in &r.notes {
                show(&name, &text, n.line, n.col, "note", &n.message, None);
            }
            outln!(
                "{name}: the check passed — {} segments, {:.1} mm of path, {:.2} s",
                r.segments,
                r.length_mm,
                r.duration_s
            );
        }
        return Ok(());
    }
    let client = format!("zenarm-cli {}", std::process::id());
    let c = take_control_as(s, robot, &client).await?;
    let result = execute(s, &c, robot, &name, &text, json).await;
    let _ = c.release().await;
    result
}

async fn execute(s: &zenoh::Session, c: &Control, robot: &str, name: &str, text: &str, json: bool) -> Result<()> {
    let sub = s.declare_subscriber(keys::program(robot)).await.map_err(|e| anyhow!("zenoh: {e}"))?;
    let r = match c.program(name, text, false, CHECK_TIMEOUT).await {
        Ok(r) => r,
        Err(zenarm_client::Refusal::Refused { code, message }) => ProgramReply::err_code(&code, message),
        Err(e) => return Err(e.into()),
    };
    if !r.ok {
        return Err(refused(name, text, &r, json));
    }
    let id = r.id.unwrap_or(0);
    let tty = std::io::stdout().is_terminal();
    if !json {
        for n in &r.notes {
            show(name, text, n.line, n.col, "note", &n.message, None);
        }
        let keys = if std::io::stdin().is_terminal() {
            "p Enter: pause, r: resume, a: abort; Ctrl-C aborts"
        } else {
            "p, r, a on standard input, one per line: pause, resume, abort; Ctrl-C aborts"
        };
        outln!(
            "{name}: checked, running — {} segments, {:.1} mm of path, {:.2} s ({keys})",
            r.segments,
            r.length_mm,
            r.duration_s
        );
    }
    // Commands from standard input, a terminal or a pipe: p, r, a (one per line).
    let (ktx, mut krx) = tokio::sync::mpsc::channel::<String>(8);
    std::thread::spawn(move || {
        let mut line = String::new();
        while std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) {
            let word = line.trim().to_string();
            if !word.is_empty() && ktx.blocking_send(word).is_err() {
                break;
            }
            line.clear();
        }
    });
    let mut last_line = 0;
    let mut aborting = false;
    let deadline = tokio::time::Instant::now() + crate::deadline::bounded_secs(r.duration_s * 20.0 + 600.0);
    let end = loop {
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => bail!("{name}: no end reported in time"),
            _ = tokio::signal::ctrl_c(), if !aborting => {
                aborting = true;
                eprintln!("\nCtrl-C: aborting (a controlled stop on the path)");
                if let Err(e) = must(c, Command::Abort).await {
                    eprintln!("{e:#}");
                }
            }
            Some(k) = krx.recv() => {
                let cmd = match k.as_str() {
                    "p" | "pause" => Command::Pause,
                    "r" | "resume" => Command::Resume,
                    "a" | "abort" => Command::Abort,
                    other => {
                        eprintln!("`{other}` is not a command here: p pauses, r resumes, a aborts (then Enter)");
                        continue;
                    }
                };
                if let Err(e) = must(c, cmd).await {
                    eprintln!("{e:#}");
                }
            }
            m = sub.recv_async() => {
                let Ok(m) = m else { bail!("the status stream closed") };
                let Ok(p) = decode::<ProgramStatusMsg>(&m.payload().to_bytes()) else { continue };
                if p.id != id {
                    continue;
                }
                if !json {
                    if tty {
                        out!("\r{}   ", bar(&p));
                        let _ = std::io::stdout().flush();
                    } else if p.line != last_line {
                        outln!("{}", bar(&p));
                        last_line = p.line;
                    }
                }
                if matches!(p.state, ProgramStateMsg::Done | ProgramStateMsg::Aborted | ProgramStateMsg::Stopped) {
                    break p;
                }
            }
        }
    };
    if json {
        outln!("{}", serde_json::to_string(&end)?);
    } else {
        if tty {
            outln!();
        }
        match end.state {
            ProgramStateMsg::Done => outln!(
                "{name}: done in {:.2} s, {} segments, max path deviation {:.3} mm",
                end.elapsed_s,
                end.segments,
                end.max_path_dev_mm
            ),
            ProgramStateMsg::Aborted => outln!(
                "{name}: aborted at line {} (segment {}/{}) after {:.2} s; stopped on the path, max path deviation {:.3} mm",
                end.line,
                end.segment,
                end.segments,
                end.elapsed_s,
                end.max_path_dev_mm
            ),
            _ => {}
        }
    }
    if end.state == ProgramStateMsg::Stopped {
        bail!(
            "{name}: stopped at line {} (segment {}/{}) after {:.2} s: {} — once it is clear, `zenarm reset`",
            end.line,
            end.segment,
            end.segments,
            end.elapsed_s,
            end.cause.unwrap_or_else(|| "stop".into())
        );
    }
    if end.state == ProgramStateMsg::Aborted {
        // Not done: a script that runs a program must not take an abort for its end.
        bail!("{name}: aborted at line {} of its {} segments' program: not done", end.line, end.segments);
    }
    Ok(())
}
