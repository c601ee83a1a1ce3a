//! The kinematics questions of the command line: `fk`, `workspace`, `ik` (closed form,
//! iterative, or both side by side), `model` and `robots` — the library, no network.

use anyhow::{Context, Result, bail};
use serde::Serialize;
use zenarm_kinematics::{
    model::presets,
    rotation::{rotation_to_quaternion, rotation_to_rpy},
    singularity::SingularityThresholds,
    structure::ArmStructure,
    workspace::{Region, Workspace},
};

use crate::cli::{IkSolverArg, RobotArgs};

#[derive(Serialize)]
struct FkReport {
    robot: String,
    joints_deg: Vec<f64>,
    position_mm: [f64; 3],
    rotation: [[f64; 3]; 3],
    rpy_deg: [f64; 3],
    quaternion_wxyz: [f64; 4],
    /// Which frame `position_mm`, `rotation`, `rpy_deg` and `quaternion_wxyz` are of:
    /// `tcp` when the model has a tool, else `flange`.
    frame: &'static str,
    /// The flange position when the pose above is the TCP's.
    flange_mm: Option<[f64; 3]>,
    wrist_centre_mm: Option<[f64; 3]>,
    singularities: Option<SingularityJson>,
    limit_violation: Option<String>,
}

#[derive(Serialize)]
struct SingularityJson {
    wrist: f64,
    elbow: f64,
    shoulder_mm: f64,
    kinds: Vec<zenarm_kinematics::singularity::SingularityKind>,
}

/// A position in millimetres.
pub(crate) fn mm(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

pub(crate) fn fk(robot: &RobotArgs, joints: &[f64], rad: bool, json: bool) -> Result<()> {
    let m = robot.load()?;
    if joints.len() != m.dof() {
        return Err(crate::out::Usage(format!(
            "{} has {} joints but {} values were given",
            m.name(),
            m.dof(),
            joints.len()
        ))
        .into());
    }
    let q: Vec<f64> = if rad { joints.to_vec() } else { joints.iter().map(|d| d.to_radians()).collect() };
    let flange = m.fk(&q)?;
    // With a `[tool]` in the model the pose printed is the TCP's (flange · tool).
    let has_tool = *m.tool() != zenarm_kinematics::Pose::identity();
    let t = if has_tool { flange * m.tool() } else { flange };
    let r = t.rotation.matrix();
    let rpy = rotation_to_rpy(&t.rotation).first;
    let quat = rotation_to_quaternion(&t.rotation).first;
    let arm = ArmStructure::detect(&m).ok();
    let sing = if arm.is_some() { m.singularities(&q, &SingularityThresholds::default()).ok() } else { None };
    let report = FkReport {
        robot: m.name().into(),
        joints_deg: q.iter().map(|v| v.to_degrees()).collect(),
        position_mm: mm(&t.translation.vector),
        rotation: [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ],
        rpy_deg: [rpy.roll.to_degrees(), rpy.pitch.to_degrees(), rpy.yaw.to_degrees()],
        quaternion_wxyz: [quat.w, quat.i, quat.j, quat.k],
        frame: if has_tool { "tcp" } else { "flange" },
        flange_mm: has_tool.then(|| mm(&flange.translation.vector)),
        wrist_centre_mm: arm.map(|a| mm(&a.wrist_centre(&flange))),
        singularities: sing.map(|s| SingularityJson {
            wrist: s.wrist,
            elbow: s.elbow,
            shoulder_mm: s.shoulder_m * 1e3,
            kinds: s.kinds,
        }),
        limit_violation: m.first_limit_violation(&q).map(|i| m.joints()[i].name.clone()),
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    outln!("{} — {} pose", report.robot, if has_tool { "TCP (flange · tool)" } else { "flange" });
    outln!(
        "  position   x {:9.3}  y {:9.3}  z {:9.3}  mm",
        report.position_mm[0],
        report.position_mm[1],
        report.position_mm[2]
    );
    outln!("  rpy        r {:9.3}  p {:9.3}  y {:9.3}  deg", report.rpy_deg[0], report.rpy_deg[1], report.rpy_deg[2]);
    let qn = report.quaternion_wxyz;
    outln!("  quaternion w {:.6}  x {:.6}  y {:.6}  z {:.6}", qn[0], qn[1], qn[2], qn[3]);
    for row in report.rotation {
        outln!("  R          [{:9.6} {:9.6} {:9.6}]", row[0], row[1], row[2]);
    }
    if let Some(f) = report.flange_mm {
        outln!("  flange     x {:9.3}  y {:9.3}  z {:9.3}  mm", f[0], f[1], f[2]);
    }
    if let Some(w) = report.wrist_centre_mm {
        outln!("  wrist centre {:9.3} {:9.3} {:9.3} mm", w[0], w[1], w[2]);
    }
    if let Some(s) = &report.singularities {
        let kinds = if s.kinds.is_empty() { "none".to_string() } else { format!("{:?}", s.kinds) };
        outln!("  singular: {kinds} (wrist {:.4}, elbow {:.4}, shoulder {:.1} mm)", s.wrist, s.elbow, s.shoulder_mm);
    }
    if let Some(j) = &report.limit_violation {
        outln!("  warning: {j} is outside its limits");
    }
    Ok(())
}

pub(crate) fn workspace(robot: &RobotArgs, p: &[f64], json: bool) -> Result<()> {
    let m = robot.load()?;
    let w = Workspace::of(&m).context("the workspace model needs an RX60-class arm")?;
    let point = nalgebra::Vector3::new(p[0], p[1], p[2]) / 1e3;
    let region = w.classify(&point, 1e-6)?;
    let (name, distance_mm) = match region {
        Region::Inside => ("inside".to_string(), 0.0),
        Region::OnBorder(b) => {
            let mut parts = vec![];
            if b.outer_sphere {
                parts.push("outer sphere");
            }
            if b.inner_sphere {
                parts.push("inner sphere");
            }
            if b.inner_cylinder {
                parts.push("inner cylinder");
            }
            (format!("on the border ({})", parts.join(" and ")), 0.0)
        }
        Region::Outside { distance } => ("outside".to_string(), distance * 1e3),
    };
    if json {
        outln!(
            "{}",
            serde_json::json!({ "robot": m.name(), "point_mm": p, "region": name, "distance_mm": distance_mm })
        );
    } else if distance_mm > 0.0 {
        outln!("{}: ({}, {}, {}) mm is outside the workspace, {distance_mm:.3} mm from it", m.name(), p[0], p[1], p[2]);
    } else {
        outln!("{}: ({}, {}, {}) mm is {name}", m.name(), p[0], p[1], p[2]);
    }
    Ok(())
}

/// The one exit-code rule of `zenarm ik`, for every solver: success when a solution was
/// chosen that reaches the target (status exact), or — with `--nearest` — the nearest
/// reachable one; an unreachable pose, a miss without `--nearest` (an iterative solver
/// out of time), no admissible solution or bad input exit 1 with the status.
fn reaches(status: &zenarm_kinematics::ik::IkStatus, chosen: bool, nearest: bool) -> bool {
    use zenarm_kinematics::ik::IkStatus;
    match status {
        IkStatus::Exact => chosen,
        IkStatus::Approximate { .. } => nearest && chosen,
        _ => false,
    }
}

pub(crate) fn ik(
    robot: &RobotArgs,
    pose: &[f64],
    current: Option<&[f64]>,
    nearest: bool,
    which: IkSolverArg,
    json: bool,
) -> Result<()> {
    use zenarm_kinematics::ik::{
        IkOptions, IkSolver, IkStatus, TargetFrame, analytic::AnalyticSolver, iterative::IterativeSolver,
    };
    use zenarm_kinematics::rotation::{RollPitchYaw, rpy_to_rotation};
    let m = robot.load()?;
    let mut solvers: Vec<Box<dyn IkSolver>> = Vec::new();
    if matches!(which, IkSolverArg::Analytic | IkSolverArg::All) {
        match AnalyticSolver::new(m.clone()) {
            Ok(s) => solvers.push(Box::new(s)),
            Err(e) if which == IkSolverArg::All => eprintln!("analytic solver skipped: {e}"),
            Err(e) => bail!("{e}; try --solver jacobian"),
        }
    }
    if matches!(which, IkSolverArg::Jacobian | IkSolverArg::All) {
        solvers.push(Box::new(IterativeSolver::new(m.clone())));
    }
    let cur: Vec<f64> = match current {
        Some(c) if c.len() == m.dof() => c.iter().map(|d| d.to_radians()).collect(),
        Some(c) => {
            return Err(crate::out::Usage(format!(
                "--current has {} values but {} has {} joints",
                c.len(),
                m.name(),
                m.dof()
            ))
            .into());
        }
        None => vec![0.0; m.dof()],
    };
    let [x, y, z, r, p, yaw] = [pose[0], pose[1], pose[2], pose[3], pose[4], pose[5]];
    let rot = rpy_to_rotation(RollPitchYaw { roll: r.to_radians(), pitch: p.to_radians(), yaw: yaw.to_radians() });
    let target = zenarm_kinematics::Pose::from_parts(nalgebra::Translation3::new(x / 1e3, y / 1e3, z / 1e3), rot);
    // With a `[tool]` in the model the pose given is the TCP's; the solvers take it off.
    let has_tool = *m.tool() != zenarm_kinematics::Pose::identity();
    let frame = if has_tool { TargetFrame::Tcp } else { TargetFrame::Flange };
    let opts = IkOptions { nearest_reachable: nearest, frame, ..Default::default() };
    let mut reports = Vec::new();
    let mut failure = None;
    for solver in &solvers {
        let start = std::time::Instant::now();
        let res = solver.solve(&target, &cur, &opts);
        let family = solver.closed_form_family();
        let micros = start.elapsed().as_secs_f64() * 1e6;
        let status = match &res.status {
            IkStatus::Exact => "exact".to_string(),
            IkStatus::Approximate { position_error, orientation_error } => format!(
                "approximate (misses by {:.3} mm, {:.4}°)",
                position_error * 1e3,
                orientation_error.to_degrees()
            ),
            IkStatus::Unreachable { distance } => {
                format!("unreachable: {:.3} mm outside the workspace (try --nearest)", distance * 1e3)
            }
            IkStatus::NoAdmissible(r) => format!("no admissible solution ({r:?})"),
            IkStatus::InvalidInput(e) => format!("invalid input: {e}"),
            other => format!("{other:?}"),
        };
        if !reaches(&res.status, res.chosen.is_some(), nearest) {
            failure = Some(status.clone());
        }
        if json {
            let sols: Vec<_> = res
                .solutions
                .iter()
                .map(|s| {
                    serde_json::json!({
                        "joints_deg": s.joints.iter().map(|v| v.to_degrees()).collect::<Vec<_>>(),
                        "configuration": s.configuration.map(|c| c.to_string()),
                        "within_limits": s.within_limits,
                        "position_error_m": s.position_error,
                        "orientation_error_rad": s.orientation_error,
                    })
                })
                .collect();
            reports.push(serde_json::json!({
                "solver": res.solver, "family": family, "status": status, "chosen": res.chosen, "solutions": sols,
                "iterations": res.iterations, "solve_time_us": micros
            }));
        } else {
            let solver_name = match family {
                Some(f) => format!("{} ({f})", res.solver),
                None => res.solver.to_string(),
            };
            outln!(
                "{}{} — solver {solver_name}: {status}, {} solution(s) in {micros:.1} µs{}",
                m.name(),
                if has_tool { " (TCP target)" } else { "" },
                res.solutions.len(),
                if res.iterations > 0 { format!(", {} iterations", res.iterations) } else { String::new() }
            );
            for (i, s) in res.solutions.iter().enumerate() {
                let mark = if res.chosen == Some(i) { "→" } else { " " };
                let q: Vec<String> = s.joints.iter().map(|v| format!("{:8.3}", v.to_degrees())).collect();
                let cfg = s.configuration.map(|c| c.to_string()).unwrap_or_default();
                let lim = if s.within_limits { "" } else { "  (outside limits)" };
                outln!("{mark} {cfg:18} {}{lim}", q.join(" "));
            }
        }
    }
    if json {
        let out = if reports.len() == 1 { reports.remove(0) } else { serde_json::Value::Array(reports) };
        outln!("{out}");
    }
    if let Some(f) = failure {
        bail!("{f}");
    }
    Ok(())
}

/// `zenarm model`: the robot as a TOML model file.
pub(crate) fn model(robot: &RobotArgs) -> Result<()> {
    out!("{}", robot.load()?.to_toml_string()?);
    Ok(())
}

/// `zenarm robots`: the built-in robots.
pub(crate) fn robots() -> Result<()> {
    for n in presets::ALL {
        if let Some(m) = presets::by_name(n) {
            outln!("{n:8} {}", m.name());
        }
    }
    Ok(())
}

/// The SubDevices answering on `interface`.
#[cfg(feature = "ethercat")]
fn scan(interface: &str) -> Result<Vec<zenarm_ethercat::SubDeviceInfo>> {
    zenarm_ethercat::scan(interface).map_err(|e| anyhow::anyhow!("{e}"))
}

/// Without the EtherCAT master: a clear refusal.
#[cfg(not(feature = "ethercat"))]
fn scan(interface: &str) -> Result<Vec<zenarm_ethercat::SubDeviceInfo>> {
    anyhow::bail!(
        "{interface}: this build has no EtherCAT master (build zenarm with the `ethercat` feature, on by default)"
    )
}

/// `zenarm drives ethercat:<interface>`: the SubDevices on the bus.
pub(crate) fn drives(spec: &zenarm_ethercat::DriveSpec, json: bool) -> Result<()> {
    let zenarm_ethercat::DriveSpec::Ethercat { interface, .. } = spec else {
        outln!("simulated drives: nothing to discover (use ethercat:<interface>)");
        return Ok(());
    };
    let found = scan(interface)?;
    if found.is_empty() {
        anyhow::bail!("no EtherCAT SubDevice answers on {interface} (check the cable and the interface)");
    }
    for (k, s) in found.iter().enumerate() {
        let (vendor, product, revision, serial) = s.identity;
        if json {
            let v = serde_json::json!({
                "position": k + 1, "address": s.address, "name": s.name, "vendor_id": vendor,
                "product_code": product, "revision": revision, "serial": serial, "state": s.state,
            });
            outln!("{v}");
        } else {
            outln!(
                "{:2} {:#06x} {:32} vendor {vendor:#010x} product {product:#010x} rev {revision} serial {serial} {}",
                k + 1,
                s.address,
                s.name,
                s.state
            );
        }
    }
    Ok(())
}
