//! The 3-D view of the arm sent to the page: the link frames of a state from the robot model
//! (forward kinematics, thesis eq. 3.1), the tool, the workspace, the safety state in words.

use std::time::Duration;

use serde::Serialize;
use zenarm_kinematics::model::RobotModel;
use zenarm_kinematics::rotation::rotation_to_rpy;
use zenarm_wire::msg::*;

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
pub(super) fn link_radius_mm(model: &RobotModel) -> f64 {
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

/// A robot whose last state is older than this is shown as not connected.
pub(super) const STALE: Duration = Duration::from_secs(1);

/// The controller's refusals name the command line's commands for the next step; on the
/// page the same step is a button.
pub(super) fn in_buttons(message: &str) -> String {
    [
        ("run `zenarm home`", "press Home"),
        ("(`zenarm power on`)", "(press Power on)"),
        ("(`zenarm power on`, then `zenarm home`)", "(press Power on, then Home)"),
    ]
    .iter()
    .fold(message.to_string(), |m, (cli, page)| m.replace(cli, page))
}
