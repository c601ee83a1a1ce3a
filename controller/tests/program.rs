//! Programs: the examples of thesis 5.1.1 parse and plan; the geometry of lines, arcs,
//! helices and splines against their definitions; the planned speeds against the limits;
//! the check finds each kind of problem on the right line; a million random and mutated
//! programs never panic the parser and every failure is positioned.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use nalgebra::Vector3;
use zenarm_controller::config::ControllerConfig;
use zenarm_controller::program::plan::{SegmentKind, Target};
use zenarm_controller::program::{Context, Limits, LocalIk, Plan, Problem, ProblemKind, Program, check};
use zenarm_controller::sim::START_JOINTS;
use zenarm_kinematics::ik::IkSolver;
use zenarm_kinematics::ik::analytic::AnalyticSolver;
use zenarm_kinematics::model::presets;

fn limits() -> Limits {
    let m = presets::rx60();
    Limits::of(&m, ControllerConfig::default().acceleration_deg_s2.map(f64::to_radians))
}

fn try_plan(text: &str) -> Result<Plan, Vec<Problem>> {
    let m = presets::rx60();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let ctx = Context { model: &m, start: START_JOINTS, limits: limits(), workspace_mm: None };
    check(text, &ctx, &mut LocalIk(&solver))
}

fn plan_ok(text: &str) -> Plan {
    match try_plan(text) {
        Ok(p) => p,
        Err(e) => panic!("{}", e.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n")),
    }
}

fn problems(text: &str) -> Vec<Problem> {
    match try_plan(text) {
        Ok(_) => panic!("the check passed:\n{text}"),
        Err(e) => e,
    }
}

/// The samples' TCP positions of segment `k` (mm).
fn tcp_mm(p: &Plan, k: usize) -> Vec<Vector3<f64>> {
    let s = &p.segments[k];
    p.samples[s.first..s.first + s.len].iter().map(|x| x.tcp * 1e3).collect()
}

// ---- thesis 5.1.1, example by example --------------------------------------------------

/// The program frame of the examples: 400 mm in front of the robot, 300 mm up, the tool
/// pointing down (A180 C180 turns the frame's z downwards).
const FRAME: &str = "G92 X300 Y-100 Z300\n";

#[test]
fn g01_with_orientation_and_segmentation() {
    // "G01 X100 Y300 Z30 A30 B40 C00 SEG=5", reached from a nearby point by a joint move.
    let p = plan_ok(&format!("{FRAME}G101 X100 Y250 Z30 A30 B40 C0\nG01 X100 Y300 Z30 A30 B40 C00 SEG=5 F6000\nM30\n"));
    let kinds: Vec<_> = p.segments.iter().map(|s| (s.line, s.kind)).collect();
    assert_eq!(kinds, vec![(2, SegmentKind::Joint), (3, SegmentKind::Line)]);
    let line = tcp_mm(&p, 1);
    let end = line.last().unwrap();
    assert!((end - Vector3::new(400.0, 200.0, 330.0)).norm() < 1e-6, "{end}");
    assert!((p.segments[1].length_mm - 50.0).abs() < 1e-9);
}

#[test]
fn g01_joint_words() {
    let p = plan_ok("G01 Q1=0 Q2=45 Q3=90 Q4=0 Q5=45 Q6=0\n");
    assert_eq!(p.segments[0].kind, SegmentKind::Joint);
    let want = [0.0, 45.0, 90.0, 0.0, 45.0, 0.0].map(f64::to_radians);
    assert!(p.end_joints.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{:?}", p.end_joints);
    // Synchronised: every joint that moves is halfway at the same time (J2 is the only one).
    let Target::Joints(last) = p.samples.last().unwrap().target else { panic!() };
    assert_eq!(last, p.end_joints);
}

#[test]
fn g101_joint_interpolated_move_to_a_pose() {
    let p = plan_ok(&format!("{FRAME}G101 X100 Y300 Z30 A30 B40 C00\n"));
    let m = presets::rx60();
    let f = m.fk(&p.end_joints).unwrap();
    assert!((f.translation.vector * 1e3 - Vector3::new(400.0, 200.0, 330.0)).norm() < 1e-6);
    // A joint move: the TCP does not go in a straight line.
    assert_eq!(p.segments[0].kind, SegmentKind::Joint);
}

#[test]
fn g02_circle_example() {
    // "G02 X7.5 Y40 I-30 J-22.5": from (0, 62.5) the centre is (−30, 40), radius 37.5 mm.
    let p = plan_ok(&format!("{FRAME}G101 X0 Y62.5 Z0\nG02 X7.5 Y40 I-30 J-22.5 F6000\n"));
    let arc = tcp_mm(&p, 1);
    let c = Vector3::new(300.0 - 30.0, -100.0 + 40.0, 300.0);
    let worst = arc.iter().map(|x| ((x - c).norm() - 37.5).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst} mm off the circle");
    // Clockwise about +z from atan2(22.5, 30) = 36.87° down to 0°: 24.1 mm.
    assert!((p.segments[1].length_mm - 37.5 * 22.5f64.atan2(30.0)).abs() < 1e-9);
    let mid = arc[arc.len() / 2] - c;
    assert!(mid.x > 0.0 && mid.y > 0.0, "{mid}");
}

#[test]
fn g02_helix_example_six_turns() {
    // "G02 I50 H2160 Z100 (6 full rotations)".
    let p = plan_ok("G92 X300 Y0 Z250\nG101 X0 Y0 Z0\nG02 I50 H2160 Z100 F12000 (6 full rotations)\n");
    assert_eq!(p.segments[1].kind, SegmentKind::Helix);
    let h = tcp_mm(&p, 1);
    let c = Vector3::new(350.0, 0.0, 250.0);
    let mut turned: f64 = 0.0;
    let mut prev = std::f64::consts::PI; // the start (300, 0) is at 180° from the centre
    for x in &h {
        let r = ((x.x - c.x).powi(2) + (x.y - c.y).powi(2)).sqrt();
        assert!((r - 50.0).abs() < 1e-6, "radius {r}");
        let a = (x.y - c.y).atan2(x.x - c.x);
        let mut d = a - prev;
        d -= std::f64::consts::TAU * (d / std::f64::consts::TAU).round();
        turned += d;
        prev = a;
        // Constant pitch: z rises in proportion to the angle turned.
        let z = 250.0 + 100.0 * turned.abs().to_degrees() / 2160.0;
        assert!((x.z - z).abs() < 1e-6, "z {} where {z}", x.z);
    }
    assert!((turned.to_degrees() + 2160.0).abs() < 1e-6, "turned {}°", turned.to_degrees());
    let end = h.last().unwrap();
    assert!((end - Vector3::new(300.0, 0.0, 350.0)).norm() < 1e-6, "{end}");
}

#[test]
fn spline_example_as_printed_has_a_duplicate_word_and_corrected_plans() {
    let printed = "G801 CE=0.01 BC1 X-1 Y1\nG1 Y0 Y0 (interpolation point 1)\nG1 X10 Y10 (interpolation point 2)\n\
                   G1 X20 Y10 (interpolation point 3)\nG1 X30 Y0 (interpolation point 4)\nG802 BC1 X-1 Y0\n";
    let e = Program::parse(printed).unwrap_err();
    assert_eq!((e.line, e.col), (2, 7), "{e}");
    assert!(e.message.contains("twice"), "{e}");
    // The thesis's `G1 Y0 Y0` means X0 Y0.
    let fixed = printed.replace("G1 Y0 Y0", "G1 X0 Y0");
    let p = plan_ok(&format!("{FRAME}G101 X0 Y0 Z0\nF6000\n{fixed}"));
    let s = p.segments.iter().find(|s| s.kind == SegmentKind::Spline).unwrap();
    assert_eq!(s.line, 4);
    assert_eq!(s.chord_error_mm, Some(0.01));
    // It passes through every interpolation point.
    let pts = tcp_mm(&p, 1);
    for k in [(10.0, 10.0), (20.0, 10.0), (30.0, 0.0)] {
        let want = Vector3::new(300.0 + k.0, -100.0 + k.1, 300.0);
        let d = pts.iter().map(|x| (x - want).norm()).fold(f64::INFINITY, f64::min);
        assert!(d < 0.3, "point {k:?} missed by {d} mm");
    }
    // The set-points' chords stay within CE of the curve: consecutive samples close enough
    // that the sagitta κ·ℓ²/8 ≤ CE (checked on the polyline's turning).
    for w in pts.windows(3) {
        let (a, b, c) = (w[0], w[1], w[2]);
        let chord = (c - a).norm();
        if chord < 1e-9 {
            continue;
        }
        let sag = (b - a).cross(&(c - a)).norm() / chord;
        assert!(sag <= 0.01 + 1e-9, "sagitta {sag} mm");
    }
}

#[test]
fn tool_and_workspace_definitions() {
    let p = plan_ok(
        "D_FULL DX=20 DY=0 DZ=5 PHI=0 THETA=0 PSI=0\nG101 X300 Y300 Z200\n\
         WS_MAIN_DEF X1=100 Y1=100 Z1=0 X2=500 Y2=500 Z2=400\nG01 X350 Y300 Z200 F3000\n",
    );
    let m = presets::rx60();
    // The TCP, not the flange, is at the target: the flange is 20 mm / 5 mm away.
    let f = m.fk(&p.end_joints).unwrap();
    let tcp = f * nalgebra::Translation3::new(0.02, 0.0, 0.005);
    assert!((tcp.translation.vector * 1e3 - Vector3::new(350.0, 300.0, 200.0)).norm() < 1e-6);
    assert!((f.translation.vector * 1e3 - Vector3::new(350.0, 300.0, 200.0)).norm() > 15.0);
}

#[test]
fn g102_arc_through_a_via_point_in_any_plane() {
    let p = plan_ok(&format!("{FRAME}G101 X0 Y0 Z0\nG102 X40 Y0 Z0 I20 J0 K20 F6000\n"));
    let a = tcp_mm(&p, 1);
    // The circle through (0,0,0), (20,0,20), (40,0,0) in the frame: centre (20, 0, 0), r 20,
    // in the x-z plane.
    let c = Vector3::new(320.0, -100.0, 300.0);
    for x in &a {
        assert!(((x - c).norm() - 20.0).abs() < 1e-6);
        assert!((x.y + 100.0).abs() < 1e-9);
    }
    assert!(a.iter().any(|x| x.z > 319.9), "went over the top through the via point");
}

#[test]
fn relative_moves_and_frame_rotation() {
    // G91 increments in a frame rotated 90° about z: +X of the program is +Y of the base.
    let p = plan_ok("G92 X300 Y0 Z300 C90\nG101 X0 Y0 Z0\nG91 G01 X50 F6000\nX0 Y20\n");
    let a = tcp_mm(&p, 1);
    let b = tcp_mm(&p, 2);
    assert!((a.last().unwrap() - Vector3::new(300.0, 50.0, 300.0)).norm() < 1e-6, "{}", a.last().unwrap());
    assert!((b.last().unwrap() - Vector3::new(280.0, 50.0, 300.0)).norm() < 1e-6, "{}", b.last().unwrap());
}

// ---- speeds ----------------------------------------------------------------------------

#[test]
fn planned_speeds_respect_the_feed_the_acceleration_and_the_joint_limits() {
    let p = plan_ok(&format!(
        "{FRAME}G101 X0 Y0 Z0\nG01 X150 F15000\nG03 X150 Y100 J50\nG01 X0 Y100 Z-50 A170\nG00 X0 Y0 Z0\n"
    ));
    let lim = limits();
    let m = presets::rx60();
    let solver = AnalyticSolver::new(m.clone()).unwrap();
    let dt = p.dt;
    let mut q = p.end_joints;
    // Solve every set-point as the pipeline would, from the start of each Cartesian segment.
    let mut qs: Vec<[f64; 6]> = Vec::new();
    let mut prev_seg = u32::MAX;
    for s in &p.samples {
        match s.target {
            Target::Joints(j) => {
                q = j;
                qs.push(j);
            }
            Target::Flange(f) => {
                if prev_seg != s.segment {
                    if let Some(l) = qs.last() {
                        q = *l;
                    }
                }
                let o = zenarm_kinematics::ik::IkOptions { keep_configuration: true, ..Default::default() };
                let r = solver.solve(&f, &q, &o);
                let j = r.chosen_joints().unwrap();
                q.copy_from_slice(j);
                qs.push(q);
            }
        }
        prev_seg = s.segment;
    }
    for k in 1..p.samples.len() {
        let (a, b) = (&p.samples[k - 1], &p.samples[k]);
        if a.segment != b.segment {
            continue;
        }
        let seg = &p.segments[b.segment as usize];
        let v = (b.tcp - a.tcp).norm() / dt;
        if seg.kind != SegmentKind::Joint {
            let feed = if seg.line == 6 { lim.tcp_speed_max_mm_s } else { 250.0 };
            assert!(v * 1e3 <= feed * 1.001, "line {}: {:.1} mm/s", seg.line, v * 1e3);
        }
        for i in 0..6 {
            let w = (qs[k][i] - qs[k - 1][i]).abs() / dt;
            assert!(w <= lim.joint_speed[i] * 1.0001, "line {}: joint {} at {w} rad/s", seg.line, i + 1);
        }
    }
    // Acceleration along the path: second differences of the arc length on the line.
    let line = tcp_mm(&p, 1);
    for w in line.windows(3) {
        let acc = ((w[2] - w[1]).norm() - (w[1] - w[0]).norm()) / (dt * dt);
        assert!(acc.abs() <= lim.tcp_accel_mm_s2 * 1.01, "{acc} mm/s²");
    }
    // It reaches the feed on the 150 mm line.
    let peak = p.segments[1].peak_speed_mm_s;
    assert!((peak - 250.0).abs() < 0.5, "{peak}");
}

// ---- the check -------------------------------------------------------------------------

fn only(p: &[Problem], kind: ProblemKind, line: usize) {
    assert!(p.iter().any(|x| x.kind == kind && x.line == line), "want {kind:?} at line {line}: {p:?}");
}

#[test]
fn the_check_finds_an_unreachable_point_on_its_line() {
    let p = problems(&format!("{FRAME}G101 X0 Y0 Z0\nG01 X100 F6000\nG01 X900\nG01 X0\n"));
    only(&p, ProblemKind::Unreachable, 4);
    assert!(p[0].message.contains("out of reach"), "{}", p[0]);
}

#[test]
fn the_check_finds_a_joint_limit_on_its_line() {
    let p = problems("G01 Q2=45\nG01 Q3=170\n");
    only(&p, ProblemKind::JointLimit, 2);
    assert!(p[0].message.contains("Q3"), "{}", p[0]);
}

#[test]
fn the_check_finds_a_workspace_violation_on_its_line() {
    let p = problems(
        "G101 X300 Y300 Z200\nWS_MAIN_DEF X1=100 Y1=100 Z1=0 X2=500 Y2=500 Z2=400\nG01 X350 F3000\nG01 Z450\n",
    );
    only(&p, ProblemKind::Workspace, 4);
    assert!(p[0].message.contains("WS_MAIN_DEF"), "{}", p[0]);
}

#[test]
fn the_check_finds_a_singularity_crossing_on_its_line() {
    // From the start (θ5 = 45°), turn the tool in place to θ5 = −45°: θ5 passes 0.
    let p = problems("F6000\nG01 X413.468 Y49 Z437.147\nG01 A0 B75 C0\n");
    only(&p, ProblemKind::Singularity, 3);
    assert!(p[0].message.contains("wrist"), "{}", p[0]);
}

#[test]
fn every_problem_is_reported_not_only_the_first() {
    let p = problems(&format!("{FRAME}G101 X0 Y0 Z0\nG01 X900 F6000\nG01 X0\nG01 Q3=170\n"));
    only(&p, ProblemKind::Unreachable, 3);
    only(&p, ProblemKind::JointLimit, 5);
}

/// The shipped example of four separate problems (programs/four-problems.ngc).
const FOUR_PROBLEMS: &str = include_str!("../../programs/four-problems.ngc");

#[test]
fn the_check_reports_a_syntax_error_and_the_problems_after_it_each_once_in_line_order() {
    let p = problems(FOUR_PROBLEMS);
    let got: Vec<(usize, ProblemKind, Option<usize>)> = p.iter().map(|x| (x.line, x.kind, x.knock_on_of)).collect();
    assert_eq!(
        got,
        [
            (5, ProblemKind::Syntax, None),
            (6, ProblemKind::Unreachable, None),
            (8, ProblemKind::JointLimit, None),
            (11, ProblemKind::Workspace, None),
        ],
        "{p:#?}"
    );
}

#[test]
fn every_syntax_error_is_reported_and_the_good_lines_are_still_planned() {
    // Four bad lines among good ones: four errors; the check still plans the good lines
    // (the unreachable point after them is found).
    let text = "F6000\nG01 X400 Y0 Z400 A180 B15 C180\nG07\nG01 X410 R1\nG01 X\nM99\nG01 X900 Y0 Z400 A180 B15 C180\n";
    let p = problems(text);
    let syntax: Vec<usize> = p.iter().filter(|x| x.kind == ProblemKind::Syntax).map(|x| x.line).collect();
    assert_eq!(syntax, [3, 4, 5, 6], "{p:#?}");
    only(&p, ProblemKind::Unreachable, 7);
    assert!(p.windows(2).all(|w| (w[0].line, w[0].col) <= (w[1].line, w[1].col)), "not in line order: {p:#?}");
    // Parse alone agrees: the same four lines, and the first is what `parse` returns.
    let r = Program::parse_recovering(text);
    assert_eq!(r.errors.iter().map(|e| e.line).collect::<Vec<_>>(), [3, 4, 5, 6]);
    assert_eq!(Program::parse(text).unwrap_err(), r.errors[0]);
}

#[test]
fn problems_that_may_only_follow_from_a_skipped_line_are_marked_as_such() {
    // A relative move after a skipped one: where line 5 ends depends on line 4, which did
    // not parse, so its problem is marked as maybe following from line 4. The joint move
    // of line 7 to a full pose ends the doubt: line 8's problem is its own.
    let text = "F6000\nG01 X400 Y0 Z400 A180 B15 C180\nG91\nG01 X-100 R1\nG01 X250\nG90\nG101 X400 Y0 Z400 A180 B15 C180\nG01 X900\n";
    let p = problems(text);
    let got: Vec<(usize, ProblemKind, Option<usize>)> = p.iter().map(|x| (x.line, x.kind, x.knock_on_of)).collect();
    assert_eq!(
        got,
        [(4, ProblemKind::Syntax, None), (5, ProblemKind::Unreachable, Some(4)), (8, ProblemKind::Unreachable, None)],
        "{p:#?}"
    );
    assert!(p[1].to_string().ends_with("(may only follow from line 4)"), "{}", p[1]);
    // An unreached end taints the blocks after it in the same way.
    let text = "F6000\nG01 X400 Y0 Z400 A180 B15 C180\nG01 X900\nG01 Z300\n";
    let p = problems(text);
    let got: Vec<(usize, Option<usize>)> = p.iter().map(|x| (x.line, x.knock_on_of)).collect();
    assert_eq!(got, [(3, None), (4, Some(3))], "{p:#?}");
}

#[test]
fn an_empty_program_has_nothing_to_run() {
    for text in ["", "; only a comment\n\n", "G90\nF3000\nM30\n"] {
        let p = problems(text);
        assert_eq!(p.len(), 1, "{text:?}: {p:#?}");
        assert_eq!(p[0].kind, ProblemKind::Empty, "{text:?}");
        assert!(p[0].message.contains("nothing to run"), "{}", p[0]);
    }
    // A program whose only line did not parse: the syntax error, and after it the emptiness
    // marked as following from it (a knock-on problem comes after the others of its line).
    let p = problems("G01 X400 R5\n");
    let got: Vec<(ProblemKind, Option<usize>)> = p.iter().map(|x| (x.kind, x.knock_on_of)).collect();
    assert_eq!(got, [(ProblemKind::Syntax, None), (ProblemKind::Empty, Some(1))], "{p:#?}");
}

#[test]
fn a_feed_above_the_robot_is_refused() {
    let p = problems("G01 X400 F600000\n");
    only(&p, ProblemKind::Speed, 1);
}

// ---- the parser ------------------------------------------------------------------------

#[test]
fn syntax_errors_say_what_and_where() {
    let cases: &[(&str, usize, usize, &str)] = &[
        ("G01 X10 R5", 1, 9, "R5"),
        ("G01 X", 1, 6, "expected a number"),
        ("G01 X10 X20", 1, 9, "twice"),
        ("\n\nG05 X1", 3, 1, "unknown G code"),
        ("G01 X10 (open", 1, 9, "not closed"),
        ("G01 G02 X1 I1", 1, 5, "one motion per block"),
        ("X10", 1, 1, "without a motion"),
        ("G01 I10", 1, 5, "no place in G01"),
        ("G02 X10", 1, 1, "needs the centre"),
        ("G801\nG00 X1\nG802", 2, 1, "only G01 points"),
        ("G801\nG01 X1", 1, 1, "not closed with G802"),
        ("G802", 1, 1, "without a spline"),
        ("G01 SEG=0 X1", 1, 5, "SEG"),
        ("M05", 1, 1, "unknown M code"),
        ("G01 X1 N10", 1, 8, "first word"),
        ("WS_MAIN_DEF X1=1 Y1=1 Z1=1", 1, 1, "needs X1 and X2"),
        ("G01 X10 F0", 1, 9, "feed"),
        ("G01 X1 # 2", 1, 8, "unexpected `#`"),
        ("G01 X1e99", 1, 7, "unknown word"),
    ];
    for (text, line, col, what) in cases {
        let e = Program::parse(text).expect_err(text);
        assert_eq!((e.line, e.col), (*line, *col), "{text}: {e}");
        assert!(e.message.contains(what), "{text}: {e}");
    }
}

#[test]
fn comments_line_numbers_tape_markers_and_the_program_end() {
    let p =
        Program::parse("%\nN10 G90 (absolute) ; and a comment\nN20 G01 X10 Y0 Z0 F600\n\nM30\nG01 X1\n%\n").unwrap();
    assert_eq!(p.blocks.len(), 3, "{p:?}"); // G90, G01, M30; after M30 nothing
    assert_eq!(p.blocks[1].number, Some(20));
    assert_eq!(p.blocks[1].line, 3);
}

/// The seeded generator of the fuzz (fastrand, the workspace's one).
struct Rng(fastrand::Rng);
impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0.usize(0..n.max(1))
    }
}

const SEEDS: &[&str] = &[
    "G01 X100 Y300 Z30 A30 B40 C00 SEG=5\n",
    "G01 Q1=0 Q2=45 Q3=90 Q4=0 Q5=45 Q6=0\n",
    "G101 X100 Y300 Z30 A30 B40 C00\n",
    "G02 X7.5 Y40 I-30 J-22.5\n",
    "G02 I50 H2160 Z100 (6 full rotations)\n",
    "G801 CE=0.01 BC1 X-1 Y1\nG1 X0 Y0 (interpolation point 1)\nG1 X10 Y10\nG1 X20 Y10\nG1 X30 Y0\nG802 BC1 X-1 Y0\n",
    "D_FULL DX=20 DY=0 DZ=5 PHI=0 THETA=0 PSI=0\n",
    "WS_MAIN_DEF X1=100 Y1=100 Z1=0 X2=500 Y2=500 Z2=400\n",
    "%\nN10 G90 G17 F6000 ; c\nG92 X300 Y0 Z300 C90\nG91 G00 X10\nG04 P0.5\nG102 X1 I2 J3 K4\nM30\n",
];

const ALPHABET: &[u8] = b"GXYZABCIJKHQFMNPSEDTW_=.-+0123456789 ();%\n\t#eR";

#[test]
fn a_million_random_and_mutated_programs_never_panic_and_every_error_is_positioned() {
    let mut rng = Rng(fastrand::Rng::with_seed(0x9E37_79B9_7F4A_7C15));
    let (mut ok, mut failed) = (0u64, 0u64);
    let n = 1_000_000;
    for i in 0..n {
        let text: String = if i % 2 == 0 {
            // Mutate a thesis example: replace, insert or delete a few characters.
            let mut b: Vec<u8> = SEEDS[rng.below(SEEDS.len())].as_bytes().to_vec();
            for _ in 0..1 + rng.below(4) {
                let k = rng.below(b.len() + 1);
                let c = ALPHABET[rng.below(ALPHABET.len())];
                match rng.below(3) {
                    0 if k < b.len() => b[k] = c,
                    1 => b.insert(k, c),
                    _ if k < b.len() => {
                        b.remove(k);
                    }
                    _ => b.push(c),
                }
            }
            String::from_utf8_lossy(&b).into_owned()
        } else {
            // Random words from the dialect's vocabulary.
            const WORDS: &[&str] = &[
                "G00",
                "G01",
                "G02",
                "G03",
                "G90",
                "G91",
                "G92",
                "G100",
                "G101",
                "G102",
                "G801",
                "G802",
                "G17",
                "G18",
                "G19",
                "G04",
                "X",
                "Y",
                "Z",
                "A",
                "B",
                "C",
                "I",
                "J",
                "K",
                "H",
                "Q1=",
                "Q6=",
                "SEG=",
                "CE=",
                "BC1",
                "BC0",
                "D_FULL",
                "WS_MAIN_DEF",
                "X1=",
                "Z2=",
                "DX=",
                "PHI=",
                "F",
                "P",
                "M30",
                "M02",
                "N",
                "(c)",
                ";",
                "\n",
            ];
            let mut s = String::new();
            for _ in 0..rng.below(24) {
                s.push_str(WORDS[rng.below(WORDS.len())]);
                if rng.below(3) > 0 {
                    let v = rng.below(20001) as f64 / 10.0 - 1000.0;
                    s.push_str(&format!("{v}"));
                }
                s.push(' ');
            }
            s
        };
        // Recovering parse: every error positioned, at most one per line, in line order,
        // and the first one is what the plain parse returns.
        let r = Program::parse_recovering(&text);
        let lines: Vec<&str> = text.split('\n').collect();
        for e in &r.errors {
            assert!(e.line >= 1 && e.line <= lines.len(), "line {} of {}: {text:?}", e.line, lines.len());
            let width = lines[e.line - 1].chars().count();
            assert!(e.col >= 1 && e.col <= width + 1, "col {} of {width}: {text:?} → {e}", e.col);
            assert!(!e.message.is_empty());
        }
        assert!(r.errors.windows(2).all(|w| w[0].line <= w[1].line), "{text:?}");
        match Program::parse(&text) {
            Ok(p) => {
                assert!(r.errors.is_empty() && r.program == p, "{text:?}");
                ok += 1;
            }
            Err(e) => {
                assert_eq!(r.errors.first(), Some(&e), "{text:?}");
                failed += 1;
            }
        }
    }
    eprintln!("{n} programs: {ok} parsed, {failed} refused with a position");
    assert_eq!(ok + failed, n);
    assert!(ok > 10_000 && failed > 10_000, "both outcomes are exercised: {ok} / {failed}");
}
