//! `zenarm register`: the tool by pivoting, the robot's base in a cell from matched points,
//! a user frame from three taught points — the closed forms of
//! `zenarm_kinematics::registration`, on measurements read from CSV files
//! (docs/calibration.md). `--write-model` writes the robot's model with the registered tool
//! or base, which `fk`, `ik`, `up` and the nodes load with `--model`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nalgebra::Vector3;
use serde::Serialize;
use zenarm_kinematics::Pose;
use zenarm_kinematics::registration::{MAX_REGISTRATION_MEASUREMENTS, frame_from_points, pivot, rigid_fit};
use zenarm_kinematics::rotation::{rotation_to_quaternion, rotation_to_rpy};

use crate::cli::RobotArgs;
use crate::kin_cmd::mm;

/// Largest measurement file read (bytes): 10 000 lines of a dozen numbers fit with room.
pub const MAX_MEASUREMENT_FILE_BYTES: u64 = 4 << 20;

/// The rows of numbers of a CSV file (commas or blanks between them; `#` starts a comment;
/// blank lines skipped), each of `width` numbers; an error names the line and the column.
fn rows(path: &Path, width: usize) -> Result<Vec<Vec<f64>>> {
    // Read at most one byte past the bound: a file that grows while it is read is bounded too.
    use std::io::Read as _;
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut text = String::new();
    file.take(MAX_MEASUREMENT_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .with_context(|| format!("reading {} (UTF-8 text)", path.display()))?;
    if text.len() as u64 > MAX_MEASUREMENT_FILE_BYTES {
        bail!("{}: over {MAX_MEASUREMENT_FILE_BYTES} bytes (MAX_MEASUREMENT_FILE_BYTES)", path.display());
    }
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let body = line.split('#').next().unwrap_or("");
        if body.trim().is_empty() {
            continue;
        }
        if out.len() == MAX_REGISTRATION_MEASUREMENTS {
            bail!(
                "{}:{}: more than {MAX_REGISTRATION_MEASUREMENTS} measurements (MAX_REGISTRATION_MEASUREMENTS)",
                path.display(),
                i + 1
            );
        }
        let mut row = Vec::with_capacity(width);
        let mut start = None;
        for (at, ch) in body.char_indices().chain(std::iter::once((body.len(), ' '))) {
            let sep = ch == ',' || ch.is_whitespace();
            match (start, sep) {
                (None, false) => start = Some(at),
                (Some(s0), true) => {
                    let field = &body[s0..at];
                    match field.parse::<f64>() {
                        Ok(v) if v.is_finite() => row.push(v),
                        _ => bail!("{}:{}:{}: `{field}` is not a finite number", path.display(), i + 1, s0 + 1),
                    }
                    start = None;
                }
                _ => {}
            }
        }
        if row.len() != width {
            bail!("{}:{}: {} numbers, {width} expected", path.display(), i + 1, row.len());
        }
        out.push(row);
    }
    Ok(out)
}

#[derive(Serialize)]
struct FrameJson {
    position_mm: [f64; 3],
    rpy_deg: [f64; 3],
    quaternion_wxyz: [f64; 4],
}

fn frame_json(p: &Pose) -> FrameJson {
    let rpy = rotation_to_rpy(&p.rotation).first;
    let q = rotation_to_quaternion(&p.rotation).first;
    FrameJson {
        position_mm: mm(&p.translation.vector),
        rpy_deg: [rpy.roll.to_degrees(), rpy.pitch.to_degrees(), rpy.yaw.to_degrees()],
        quaternion_wxyz: [q.w, q.i, q.j, q.k],
    }
}

fn print_frame(what: &str, p: &Pose) {
    let f = frame_json(p);
    let [x, y, z] = f.position_mm;
    let [r, pi, ya] = f.rpy_deg;
    outln!("{what}: {x:.4} {y:.4} {z:.4} mm, roll-pitch-yaw {r:.5} {pi:.5} {ya:.5}°");
}

fn write_model(path: &Path, model: &zenarm_kinematics::RobotModel) -> Result<()> {
    std::fs::write(path, model.to_toml_string()?).with_context(|| format!("writing {}", path.display()))?;
    outln!("wrote {} (load it with --model {})", path.display(), path.display());
    Ok(())
}

#[derive(Serialize)]
struct PivotJson {
    poses: usize,
    tool_mm: [f64; 3],
    tool_sd_mm: [f64; 3],
    point_mm: [f64; 3],
    point_sd_mm: [f64; 3],
    rms_mm: f64,
    max_mm: f64,
    worst_pose: usize,
}

/// `zenarm register pivot FILE`: the joint readings (one pose a line, degrees unless
/// `rad`) of the tool tip held at one point; the tip on the flange, the point, the residuals.
pub(crate) fn pivot_cmd(robot: &RobotArgs, file: &Path, rad: bool, out: Option<&PathBuf>, json: bool) -> Result<()> {
    let model = robot.load()?;
    let unit = if rad { 1.0 } else { std::f64::consts::PI / 180.0 };
    let mut flange = Vec::new();
    for (k, q) in rows(file, model.dof())?.iter().enumerate() {
        let q: Vec<f64> = q.iter().map(|v| v * unit).collect();
        flange.push(model.fk(&q).with_context(|| format!("{}: pose {}", file.display(), k + 1))?);
    }
    let p = pivot(&flange)?;
    let worst = p.residuals_m.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(i, _)| i + 1);
    if json {
        let j = PivotJson {
            poses: flange.len(),
            tool_mm: mm(&p.tool_m),
            tool_sd_mm: mm(&p.tool_sd_m),
            point_mm: mm(&p.point_m),
            point_sd_mm: mm(&p.point_sd_m),
            rms_mm: p.rms_m * 1e3,
            max_mm: p.max_m * 1e3,
            worst_pose: worst,
        };
        outln!("{}", serde_json::to_string(&j)?);
    } else {
        let ([x, y, z], [sx, sy, sz]) = (mm(&p.tool_m), mm(&p.tool_sd_m));
        outln!(
            "tool tip on the flange: {x:.4} {y:.4} {z:.4} mm (± {sx:.4} {sy:.4} {sz:.4} mm, one standard deviation)"
        );
        let [x, y, z] = mm(&p.point_m);
        outln!("the fixed point: {x:.4} {y:.4} {z:.4} mm");
        outln!(
            "residuals of {} poses: rms {:.4} mm, max {:.4} mm (pose {worst})",
            flange.len(),
            p.rms_m * 1e3,
            p.max_m * 1e3
        );
    }
    if let Some(path) = out {
        // The tip's translation; the tool's orientation as the model had it.
        let tool = Pose::from_parts(nalgebra::Translation3::from(p.tool_m), model.tool().rotation);
        write_model(path, &model.with_tool(tool))?;
    }
    Ok(())
}

#[derive(Serialize)]
struct BaseJson {
    points: usize,
    cell_from_robot: FrameJson,
    base: FrameJson,
    rms_mm: f64,
    max_mm: f64,
}

/// `zenarm register base FILE`: points as the robot reports them (its world frame, mm) and
/// the same points as the cell measures them (mm), six numbers a line; the transform cell ←
/// robot, and the model's base that puts the robot's world in the cell.
pub(crate) fn base_cmd(robot: &RobotArgs, file: &Path, out: Option<&PathBuf>, json: bool) -> Result<()> {
    let model = robot.load()?;
    let rows = rows(file, 6)?;
    let a: Vec<Vector3<f64>> = rows.iter().map(|r| Vector3::new(r[0], r[1], r[2]) * 1e-3).collect();
    let b: Vec<Vector3<f64>> = rows.iter().map(|r| Vector3::new(r[3], r[4], r[5]) * 1e-3).collect();
    let fit = rigid_fit(&a, &b)?;
    let base = fit.transform * model.base();
    if json {
        let j = BaseJson {
            points: a.len(),
            cell_from_robot: frame_json(&fit.transform),
            base: frame_json(&base),
            rms_mm: fit.rms_m * 1e3,
            max_mm: fit.max_m * 1e3,
        };
        outln!("{}", serde_json::to_string(&j)?);
    } else {
        print_frame("the robot's world in the cell", &fit.transform);
        print_frame("the model's base in the cell", &base);
        outln!("residuals of {} points: rms {:.4} mm, max {:.4} mm", a.len(), fit.rms_m * 1e3, fit.max_m * 1e3);
    }
    if let Some(path) = out {
        write_model(path, &model.with_base(base))?;
    }
    Ok(())
}

/// `zenarm register frame ORIGIN X XY`: a user frame from three taught points (mm).
pub(crate) fn frame_cmd(points_mm: &[f64], json: bool) -> Result<()> {
    let v = |k: usize| Vector3::new(points_mm[3 * k], points_mm[3 * k + 1], points_mm[3 * k + 2]) * 1e-3;
    let f = frame_from_points(v(0), v(1), v(2))?;
    if json {
        outln!("{}", serde_json::to_string(&frame_json(&f))?);
    } else {
        print_frame("user frame", &f);
    }
    Ok(())
}
