//! The interpreter: one G-code command and the modal state (absolute or relative, plane,
//! frame, tool, feed, workspace, an open spline) → segments with their geometry, before
//! anything is sampled or solved.

use nalgebra::{Rotation3, Translation3, Vector3};
use zenarm_kinematics::rotation::{EulerZyx, euler_zyx_to_rotation, rot_y, rot_z, rotation_to_euler_zyx};
use zenarm_kinematics::{Pose, RobotModel};

use super::types::*;
use crate::AXES;
use crate::program::gcode::{Block, Boundary, CartWords, Command, Plane};
use crate::program::path::{End, Geometry, Spline};

/// Most points of one spline (G801 … G802): the fit is O(n), its arc-length table 64 n.
pub const MAX_SPLINE_POINTS: usize = 10_000;

pub(super) fn rad_of_deg(v: f64) -> f64 {
    v.to_radians()
}

fn abc_rotation(abc: [f64; 3]) -> Rotation3<f64> {
    euler_zyx_to_rotation(EulerZyx { alpha: rad_of_deg(abc[2]), beta: rad_of_deg(abc[1]), gamma: rad_of_deg(abc[0]) })
}

fn rotation_abc(r: &Rotation3<f64>) -> [f64; 3] {
    let e = rotation_to_euler_zyx(r).first;
    [e.gamma.to_degrees(), e.beta.to_degrees(), e.alpha.to_degrees()]
}

/// Interpreter state.
pub(super) struct St {
    pub(super) abs: bool,
    pub(super) plane: Plane,
    pub(super) frame: Pose,
    pub(super) tool: Pose,
    pub(super) feed_mm_s: f64,
    /// TCP pose, base frame.
    pub(super) tcp: Pose,
    pub(super) q: [f64; AXES],
    pub(super) ws: Option<([f64; 3], [f64; 3])>,
    pub(super) spline: Option<SplineBuild>,
}

pub(super) struct SplineBuild {
    pub(super) line: usize,
    pub(super) col: usize,
    pub(super) ce_mm: f64,
    pub(super) start: Boundary,
    pub(super) points: Vec<Vector3<f64>>,
    pub(super) feed_mm_s: f64,
}

/// A segment before time parameterisation.
pub(super) enum Seg {
    Cart {
        line: usize,
        col: usize,
        kind: SegmentKind,
        geo: Geometry,
        r0: Rotation3<f64>,
        r1: Rotation3<f64>,
        feed_mm_s: f64,
        ce_mm: Option<f64>,
        seg: u32,
    },
    Joint {
        line: usize,
        col: usize,
        q1: [f64; AXES],
        fraction: f64,
    },
    JointToPose {
        line: usize,
        col: usize,
        tcp: Pose,
        fraction: f64,
    },
    Dwell {
        line: usize,
        seconds: f64,
    },
}

fn geo_err(b: &Block, msg: impl Into<String>) -> Problem {
    Problem::new(b.line, b.col, ProblemKind::Geometry, msg)
}

/// The program-frame target of Cartesian words from the current pose.
fn target(st: &St, to: &CartWords) -> (Vector3<f64>, Rotation3<f64>) {
    let cur = st.frame.inverse() * st.tcp;
    let p = cur.translation.vector * 1e3;
    let mut xyz = [p.x, p.y, p.z];
    for i in 0..3 {
        if let Some(v) = to.xyz[i] {
            xyz[i] = if st.abs { v } else { xyz[i] + v };
        }
    }
    let rot = if to.abc.iter().all(Option::is_none) {
        cur.rotation
    } else {
        let mut abc = rotation_abc(&cur.rotation);
        for i in 0..3 {
            if let Some(v) = to.abc[i] {
                abc[i] = if st.abs { v } else { abc[i] + v };
            }
        }
        abc_rotation(abc)
    };
    let base = st.frame * Pose::from_parts(Translation3::new(xyz[0] * 1e-3, xyz[1] * 1e-3, xyz[2] * 1e-3), rot);
    (base.translation.vector, base.rotation)
}

pub(super) fn interpret(
    b: &Block,
    c: &Command,
    st: &mut St,
    model: &RobotModel,
    lim: &Limits,
) -> Result<Vec<Seg>, Problem> {
    let (line, col) = (b.line, b.col);
    Ok(match c {
        Command::Feed(f) => {
            let v = f / 60.0;
            if v > lim.tcp_speed_max_mm_s {
                return Err(Problem::new(
                    line,
                    col,
                    ProblemKind::Speed,
                    format!(
                        "F{f} ({v:.0} mm/s) is above the robot's TCP speed limit of {:.0} mm/s",
                        lim.tcp_speed_max_mm_s
                    ),
                ));
            }
            st.feed_mm_s = v;
            if let Some(s) = &mut st.spline {
                s.feed_mm_s = v;
            }
            vec![]
        }
        Command::Absolute(a) => {
            st.abs = *a;
            vec![]
        }
        Command::SelectPlane(p) => {
            st.plane = *p;
            vec![]
        }
        Command::Frame { xyz, abc } => {
            st.frame =
                Pose::from_parts(Translation3::new(xyz[0] * 1e-3, xyz[1] * 1e-3, xyz[2] * 1e-3), abc_rotation(*abc));
            vec![]
        }
        Command::Tool { d, angles } => {
            let r = rot_z(rad_of_deg(angles[0])) * rot_y(rad_of_deg(angles[1])) * rot_z(rad_of_deg(angles[2]));
            let tool = Pose::from_parts(Translation3::new(d[0] * 1e-3, d[1] * 1e-3, d[2] * 1e-3), r);
            let flange = st.tcp * st.tool.inverse();
            st.tool = tool;
            st.tcp = flange * tool;
            vec![]
        }
        Command::Workspace { a, b } => {
            st.ws = Some((*a, *b));
            vec![]
        }
        Command::Dwell(s) => vec![Seg::Dwell { line, seconds: *s }],
        Command::End => vec![],
        Command::Linear { rapid, to, seg } => {
            let (p1, r1) = target(st, to);
            let (p0, r0) = (st.tcp.translation.vector, st.tcp.rotation);
            let feed = if *rapid { lim.tcp_speed_max_mm_s } else { st.feed_mm_s };
            st.tcp = Pose::from_parts(Translation3::from(p1), r1);
            vec![Seg::Cart {
                line,
                col,
                kind: SegmentKind::Line,
                geo: Geometry::Line { p0, p1 },
                r0,
                r1,
                feed_mm_s: feed,
                ce_mm: None,
                seg: *seg,
            }]
        }
        Command::JointMove { rapid, q } => {
            let mut q1 = st.q;
            for i in 0..AXES {
                if let Some(v) = q[i] {
                    q1[i] = if st.abs { rad_of_deg(v) } else { q1[i] + rad_of_deg(v) };
                }
            }
            if let Some(k) = model.first_limit_violation(&q1) {
                let l = &model.joints()[k].limits;
                return Err(Problem::new(
                    line,
                    col,
                    ProblemKind::JointLimit,
                    format!(
                        "Q{} = {:.2}° is outside joint {}'s range [{:.1}°, {:.1}°]",
                        k + 1,
                        q1[k].to_degrees(),
                        k + 1,
                        l.min.to_degrees(),
                        l.max.to_degrees()
                    ),
                ));
            }
            let fraction = if *rapid { 1.0 } else { lim.joint_feed };
            vec![Seg::Joint { line, col, q1, fraction }]
        }
        Command::JointToPose { rapid, to } => {
            let (p1, r1) = target(st, to);
            let fraction = if *rapid { 1.0 } else { lim.joint_feed };
            let tcp = Pose::from_parts(Translation3::from(p1), r1);
            st.tcp = tcp;
            vec![Seg::JointToPose { line, col, tcp, fraction }]
        }
        Command::Arc { clockwise, plane, to, centre, turns_deg } => {
            let (u, v) = match plane {
                Plane::Xy => (0, 1),
                Plane::Zx => (2, 0),
                Plane::Yz => (1, 2),
            };
            let n = 3 - u - v;
            let cur = st.frame.inverse() * st.tcp;
            let s = cur.translation.vector * 1e3;
            let (p1b, r1) = target(st, to);
            let e = (st.frame.inverse() * Pose::from_parts(Translation3::from(p1b), r1)).translation.vector * 1e3;
            let mut cen = s;
            cen[u] += centre[u].unwrap_or(0.0);
            cen[v] += centre[v].unwrap_or(0.0);
            let r0 = ((s[u] - cen[u]).powi(2) + (s[v] - cen[v]).powi(2)).sqrt();
            if r0 < 1e-3 {
                return Err(geo_err(b, "the arc's centre is at its start: the radius is zero"));
            }
            let a0 = (s[v] - cen[v]).atan2(s[u] - cen[u]);
            let sign = if *clockwise { -1.0 } else { 1.0 };
            let (sweep, end) = match turns_deg {
                Some(h) => {
                    let sw = sign * rad_of_deg(*h);
                    let mut end = e;
                    end[u] = cen[u] + r0 * (a0 + sw).cos();
                    end[v] = cen[v] + r0 * (a0 + sw).sin();
                    (sw, end)
                }
                None => {
                    let r1 = ((e[u] - cen[u]).powi(2) + (e[v] - cen[v]).powi(2)).sqrt();
                    if (r1 - r0).abs() > (0.01f64).max(1e-4 * r0) {
                        return Err(geo_err(
                            b,
                            format!(
                                "the end point is not on the arc: {r0:.3} mm from the centre at the start, {r1:.3} mm at the end"
                            ),
                        ));
                    }
                    let a1 = (e[v] - cen[v]).atan2(e[u] - cen[u]);
                    let mut sw = (sign * (a1 - a0)).rem_euclid(std::f64::consts::TAU);
                    if sw < 1e-9 {
                        sw = std::f64::consts::TAU; // end = start: a full circle
                    }
                    (sign * sw, e)
                }
            };
            let mut eu = Vector3::zeros();
            eu[u] = 1.0;
            let mut ev = Vector3::zeros();
            ev[v] = 1.0;
            let rot = st.frame.rotation;
            let h = (end[n] - s[n]) * 1e-3;
            let centre_base = (st.frame * nalgebra::Point3::from(cen * 1e-3)).coords;
            let geo = Geometry::arc(st.tcp.translation.vector, centre_base, rot * eu, rot * ev, sweep, h);
            let r0rot = st.tcp.rotation;
            let end_base = st.frame * nalgebra::Point3::from(end * 1e-3);
            st.tcp = Pose::from_parts(Translation3::from(end_base.coords), r1);
            let kind = if h.abs() > 1e-9 { SegmentKind::Helix } else { SegmentKind::Arc };
            vec![Seg::Cart { line, col, kind, geo, r0: r0rot, r1, feed_mm_s: st.feed_mm_s, ce_mm: None, seg: 1 }]
        }
        Command::ArcVia { to, via } => {
            let cur = st.frame.inverse() * st.tcp;
            let s = cur.translation.vector * 1e3;
            let mut vp = s;
            for i in 0..3 {
                if let Some(x) = via[i] {
                    vp[i] = if st.abs { x } else { s[i] + x };
                }
            }
            let (p1, r1) = target(st, to);
            let vb = (st.frame * nalgebra::Point3::from(vp * 1e-3)).coords;
            let Some(geo) = Geometry::circle_through(st.tcp.translation.vector, vb, p1) else {
                return Err(geo_err(
                    b,
                    "start, via point and end are on one line (or coincide): no circle through them",
                ));
            };
            let r0 = st.tcp.rotation;
            st.tcp = Pose::from_parts(Translation3::from(p1), r1);
            vec![Seg::Cart {
                line,
                col,
                kind: SegmentKind::Arc,
                geo,
                r0,
                r1,
                feed_mm_s: st.feed_mm_s,
                ce_mm: None,
                seg: 1,
            }]
        }
        Command::SplineStart { chord_error_mm, boundary } => {
            st.spline = Some(SplineBuild {
                line,
                col,
                ce_mm: *chord_error_mm,
                start: *boundary,
                points: vec![st.tcp.translation.vector],
                feed_mm_s: st.feed_mm_s,
            });
            vec![]
        }
        Command::SplinePoint { to } => {
            let (p, r) = target(st, to);
            st.tcp = Pose::from_parts(Translation3::from(p), r);
            if let Some(s) = &mut st.spline {
                if s.points.len() >= MAX_SPLINE_POINTS {
                    return Err(Problem::new(
                        line,
                        col,
                        ProblemKind::TooLong,
                        format!(
                            "the spline of line {} has more than {MAX_SPLINE_POINTS} points (MAX_SPLINE_POINTS): split it",
                            s.line
                        ),
                    ));
                }
                s.points.push(p);
            }
            vec![]
        }
        Command::SplineEnd { boundary } => {
            let Some(sb) = st.spline.take() else { return Ok(vec![]) };
            let end_of = |bc: &Boundary| match bc {
                Boundary::Natural => End::Natural,
                Boundary::Tangent(t) => {
                    let v = st.frame.rotation * Vector3::new(t[0], t[1], t[2]);
                    End::Tangent(v.normalize())
                }
            };
            let Some(sp) = Spline::fit(&sb.points, end_of(&sb.start), end_of(boundary)) else {
                return Err(Problem::new(
                    sb.line,
                    sb.col,
                    ProblemKind::Geometry,
                    "the spline needs at least one point other than its start",
                ));
            };
            let r = st.tcp.rotation;
            vec![Seg::Cart {
                line: sb.line,
                col: sb.col,
                kind: SegmentKind::Spline,
                geo: Geometry::Spline(sp),
                r0: r,
                r1: r,
                feed_mm_s: sb.feed_mm_s,
                ce_mm: Some(sb.ce_mm),
                seg: 1,
            }]
        }
    })
}

pub(super) fn mm(p: &Vector3<f64>) -> String {
    format!("({:.1}, {:.1}, {:.1}) mm", p.x * 1e3, p.y * 1e3, p.z * 1e3)
}

pub(super) fn inside(ws: &([f64; 3], [f64; 3]), p: &Vector3<f64>) -> bool {
    (0..3).all(|i| p[i] * 1e3 >= ws.0[i] - 1e-6 && p[i] * 1e3 <= ws.1[i] + 1e-6)
}
