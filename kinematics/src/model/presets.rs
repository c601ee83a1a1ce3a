//! Built-in robots: Stäubli RX60 (the default), RX60L and Puma 560, each in
//! standard DH, modified DH and product-of-exponentials form; and four OPW arms
//! (KUKA KR 6 R700 sixx, ABB IRB 2400/10, Fanuc M-10iA, Stäubli TX2-60) built from their OPW
//! parameters ([`super::opw`]) as product-of-exponentials chains; and two UR e-series
//! arms (UR5e, UR10e) from Universal Robots' DH tables.
//!
//! The three forms of one arm are written down independently (not converted
//! from one another) and the tests check that they give the same FK to 1e-12 m.
//!
//! # Stäubli RX60
//! Geometry from the thesis's class `StaeubliRX60(290, 341, 49, 310)` and
//! the manufacturer's manual (Stäubli D28045004E): d1 = 341 mm (base to
//! shoulder), d2 = 49 mm (shoulder offset along the axis-2 direction), a2 = 290 mm
//! (upper arm), d4 = 310 mm (forearm to the wrist centre). The chain ends at the
//! **wrist centre**, like the thesis's `DK` (no flange length: the real flange is
//! ≈ 65 mm further, unconfirmed; add it as the tool frame). At q = 0 the arm points
//! straight up, the end frame is at (0, 49, 941) mm with identity orientation, and
//! the joint axes are z, y, y, z, y, z (errata, "Kinematics").
//! Joint ranges and nominal speeds: `rx60.md` ("Joints").
//!
//! The thesis's Table 2.1 mixes conventions (errata); the tables here were derived
//! anew from the zero pose above and checked against the listing's `DK`.
//!
//! # Puma 560
//! Standard DH parameters of Corke & Armstrong-Hélouvry (the "Robotics Toolbox"
//! model): a2 = 431.8 mm, a3 = 20.3 mm, d3 = 150.05 mm, d4 = 431.8 mm; joint
//! ranges from the same model (its `qlim`). Speeds are **assumed** round values (no datasheet
//! figure at hand): 180 °/s for J1–J3, 360 °/s for J4–J6.

use std::f64::consts::FRAC_PI_2 as H;

use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};

use super::opw::OpwParameters;
use super::{Chain, DhLink, Joint, JointKind, JointLimits, ModifiedDhLink, PoeChain, RobotModel};
use crate::screw::Twist;
use crate::transform::Pose;

/// Which of the three descriptions to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Convention {
    /// Standard Denavit–Hartenberg.
    Dh,
    /// Modified (Craig) Denavit–Hartenberg.
    ModifiedDh,
    /// Product of exponentials.
    Poe,
}

/// The presets written in all three conventions (see [`by_name_as`]).
pub const NAMES: [&str; 3] = ["rx60", "rx60l", "puma560"];

/// The OPW presets (product of exponentials from their OPW parameters only).
pub const OPW_NAMES: [&str; 4] = ["kr6r700", "irb2400", "m10ia", "tx2-60"];

/// The presets with three parallel axes (standard DH only).
pub const UR_NAMES: [&str; 2] = ["ur5e", "ur10e"];

/// Every name accepted by [`by_name`]: [`NAMES`], [`OPW_NAMES`], [`UR_NAMES`].
pub const ALL: [&str; 9] = ["rx60", "rx60l", "puma560", "kr6r700", "irb2400", "m10ia", "tx2-60", "ur5e", "ur10e"];

/// A preset by name (`rx60`, `rx60l`, `puma560`; case-insensitive), in standard DH.
///
/// # Example
/// ```
/// use zenarm_kinematics::model::presets;
/// assert_eq!(presets::by_name("RX60").unwrap().name(), "Stäubli RX60");
/// assert!(presets::by_name("ur5").is_none());
/// ```
pub fn by_name(name: &str) -> Option<RobotModel> {
    match name.to_ascii_lowercase().as_str() {
        "kr6r700" | "kr6-r700-sixx" => Some(kuka_kr6_r700_sixx()),
        "irb2400" | "irb2400-10" => Some(abb_irb2400_10()),
        "tx2-60" | "tx260" => Some(staubli_tx2_60()),
        "m10ia" | "m-10ia" => Some(fanuc_m10ia()),
        "ur5e" => Some(ur5e()),
        "ur10e" => Some(ur10e()),
        _ => by_name_as(name, Convention::Dh),
    }
}

/// A preset by name in the given convention.
pub fn by_name_as(name: &str, c: Convention) -> Option<RobotModel> {
    match name.to_ascii_lowercase().as_str() {
        "rx60" => Some(rx60_as(c)),
        "rx60l" => Some(rx60l_as(c)),
        "puma560" | "puma" => Some(puma560_as(c)),
        _ => None,
    }
}

/// A relaxed, non-singular pose of a preset (rad) — where the simulated arm starts and
/// homes, and about whose flange the demo's circle is drawn: the upper arm raised, the
/// forearm forward, the wrist bent 45° (on the UR arms their usual "tool down" pose).
/// Each is checked by the tests: within limits, away from every singularity, and a 50 mm
/// circle about it reachable in one configuration.
///
/// # Example
/// ```
/// use zenarm_kinematics::model::presets;
/// let q = presets::ready("rx60").unwrap();
/// assert!((q[2].to_degrees() - 90.0).abs() < 1e-12);
/// ```
pub fn ready(name: &str) -> Option<[f64; 6]> {
    let deg: [f64; 6] = match name.to_ascii_lowercase().as_str() {
        "rx60" | "rx60l" | "tx2-60" | "tx260" => [0.0, 30.0, 90.0, 0.0, 45.0, 0.0],
        "puma560" | "puma" => [0.0, 45.0, -135.0, 0.0, 45.0, 0.0],
        "kr6r700" | "kr6-r700-sixx" => [0.0, -90.0, 90.0, 0.0, 45.0, 0.0],
        "irb2400" | "irb2400-10" => [0.0, 0.0, 0.0, 0.0, 45.0, 0.0],
        "m10ia" | "m-10ia" => [0.0, 0.0, 0.0, 0.0, -45.0, 0.0],
        "ur5e" | "ur10e" => [0.0, -90.0, 90.0, -90.0, -90.0, 0.0],
        _ => return None,
    };
    Some(deg.map(f64::to_radians))
}

fn rad_of_deg(d: f64) -> f64 {
    d.to_radians()
}

fn revolute(name: &str, min_deg: f64, max_deg: f64, speed_deg_s: f64) -> Joint {
    Joint {
        name: name.into(),
        kind: JointKind::Revolute,
        limits: JointLimits { min: rad_of_deg(min_deg), max: rad_of_deg(max_deg), max_speed: rad_of_deg(speed_deg_s) },
    }
}

fn trusted(name: &str, chain: Chain, joints: Vec<Joint>) -> RobotModel {
    // Preset constants are fixed at compile time and each preset is built and checked
    // by the unit tests below, so this error is not reachable from any input.
    match RobotModel::new(name, chain, joints, Pose::identity(), Pose::identity()) {
        Ok(m) => m,
        Err(e) => unreachable!("built-in preset {name} is invalid: {e}"),
    }
}

fn opw(name: &str, p: &OpwParameters, joints: [(f64, f64, f64); 6]) -> RobotModel {
    let joints =
        joints.iter().enumerate().map(|(i, &(lo, hi, v))| revolute(&format!("J{}", i + 1), lo, hi, v)).collect();
    // As for `trusted`: fixed constants, built and checked by the tests.
    match p.model(name, joints) {
        Ok(m) => m,
        Err(e) => unreachable!("built-in preset {name} is invalid: {e}"),
    }
}

/// KUKA KR 6 R700 sixx (KR AGILUS). OPW parameters of the ROS-Industrial
/// `kuka_kr6_support` package (`opw_parameters_kr6r700sixx.yaml`, the set
/// rs-opw-kinematics ships as `kuka_kr6_r700_sixx`): a1 = 25, a2 = −35, b = 0,
/// c1 = 400, c2 = 315, c3 = 365, c4 = 80 mm, offset −90° on A2, signs (−, +, +, −, +, −)
/// (KUKA's axes 1, 4, 6 turn clockwise seen from above). Ranges and speeds: KUKA's
/// *KR AGILUS sixx specification*, as carried by the same package: A1 ±170° 360°/s,
/// A2 −190°…+45° 300°/s, A3 −120°…+156° 360°/s, A4 ±185° 381°/s, A5 ±120° 388°/s,
/// A6 ±350° 615°/s.
pub fn kuka_kr6_r700_sixx() -> RobotModel {
    let p = OpwParameters {
        a1: 0.025,
        a2: -0.035,
        b: 0.0,
        c1: 0.400,
        c2: 0.315,
        c3: 0.365,
        c4: 0.080,
        offsets: [0.0, -H, 0.0, 0.0, 0.0, 0.0],
        signs: [-1.0, 1.0, 1.0, -1.0, 1.0, -1.0],
    };
    let j = [
        (-170.0, 170.0, 360.0),
        (-190.0, 45.0, 300.0),
        (-120.0, 156.0, 360.0),
        (-185.0, 185.0, 381.0),
        (-120.0, 120.0, 388.0),
        (-350.0, 350.0, 615.0),
    ];
    opw("KUKA KR 6 R700 sixx", &p, j)
}

/// ABB IRB 2400/10. OPW parameters of the ROS-Industrial `abb_irb2400_support`
/// package (the set rs-opw-kinematics ships as `irb2400_10`): a1 = 100, a2 = −135,
/// b = 0, c1 = 615, c2 = 705, c3 = 755, c4 = 85 mm, offset −90° on axis 3 (ABB's
/// axis 3 is 0 with the forearm horizontal). Ranges and speeds: ABB's *IRB 2400
/// product specification* for the /10 variant: axis 1 ±180° 150°/s, axis 2
/// −100°…+110° 150°/s, axis 3 −60°…+65° 150°/s, axis 4 ±200° 360°/s, axis 5 ±120°
/// 360°/s, axis 6 ±400° 450°/s.
pub fn abb_irb2400_10() -> RobotModel {
    let p = OpwParameters {
        a1: 0.100,
        a2: -0.135,
        b: 0.0,
        c1: 0.615,
        c2: 0.705,
        c3: 0.755,
        c4: 0.085,
        offsets: [0.0, 0.0, -H, 0.0, 0.0, 0.0],
        signs: [1.0; 6],
    };
    let j = [
        (-180.0, 180.0, 150.0),
        (-100.0, 110.0, 150.0),
        (-60.0, 65.0, 150.0),
        (-200.0, 200.0, 360.0),
        (-120.0, 120.0, 360.0),
        (-400.0, 400.0, 450.0),
    ];
    opw("ABB IRB 2400/10", &p, j)
}

/// Fanuc M-10iA. OPW parameters of the ROS-Industrial `fanuc_m10ia_support` package (the
/// set rs-opw-kinematics ships as `fanuc_m10ia`): a1 = 150, a2 = −200, b = 0, c1 = 450,
/// c2 = 600, c3 = 640, c4 = 100 mm, offsets −90° on J3 and 180° on J6, signs
/// (+, +, −, −, −, −). Joint values are ROS-Industrial's, in which J3 is the controller's
/// J3 + J2 (Fanuc's J2/J3 interaction) and the flange is the `tool0` frame.
///
/// Ranges and speeds in whole degrees from FANUC's *M-10iA* data sheet (J2 −90…+160°,
/// J3 −180…+265°, J4 and J5 ±190°, J6 ±360°; 210, 190, 210, 400, 400, 600 °/s — the
/// figures as quoted in issue 29; the sheet itself was not at hand to re-read). J1's range
/// has no data-sheet figure here: ROS-Industrial's ±3.14 rad, read as ±180°. ROS-Industrial
/// writes the others as rounded radians (±3.31 rad = ±189.65°, 3.67 rad/s = 210.28 °/s);
/// like that package, the data sheet's J3 range is applied to its J3. Sources side by
/// side: `docs/kinematics.md`, section 11.
pub fn fanuc_m10ia() -> RobotModel {
    let p = OpwParameters {
        a1: 0.150,
        a2: -0.200,
        b: 0.0,
        c1: 0.450,
        c2: 0.600,
        c3: 0.640,
        c4: 0.100,
        offsets: [0.0, 0.0, -H, 0.0, 0.0, std::f64::consts::PI],
        signs: [1.0, 1.0, -1.0, -1.0, -1.0, -1.0],
    };
    let j = [
        (-180.0, 180.0, 210.0),
        (-90.0, 160.0, 190.0),
        (-180.0, 265.0, 210.0),
        (-190.0, 190.0, 400.0),
        (-190.0, 190.0, 400.0),
        (-360.0, 360.0, 600.0),
    ];
    opw("Fanuc M-10iA", &p, j)
}

/// Stäubli TX2-60: the RX60's successor with the TX60 arm — b = 20 mm shoulder
/// offset, c1 = 375 mm, upper arm c2 = 290 mm, forearm c3 = 310 mm, flange c4 = 70 mm
/// (reach 670 mm), upright at zero like the RX60 (Stäubli's *TX2-60 data sheet*).
///
/// Ranges J1 ±180°, J2 ±127.5°, J3 ±142.5°, J4 ±270°, J5 −121°…+132.5°, J6 ±270°; speeds
/// 435, 385, 500, 995, 1065, 1445 °/s. Two sources disagree and the data sheet was not at
/// hand to settle it: the figures recorded from it when the preset was written (J3 ±142.5°,
/// J2/J3 410/540 °/s) and ROS-Industrial's `staubli_tx2_60_support` (J3 ±152.5°, J2/J3
/// 385/500 °/s, marked "nominal velocity limits"). Where they differ the preset takes the
/// **more restrictive** figure of the two — a narrower range and a slower joint never let
/// the controller command what the arm cannot do. Sources side by side:
/// `docs/kinematics.md`, section 11. rs-opw-kinematics has no TX2-60 set; the tests give
/// it these parameters.
pub fn staubli_tx2_60() -> RobotModel {
    let p = OpwParameters {
        a1: 0.0,
        a2: 0.0,
        b: 0.020,
        c1: 0.375,
        c2: 0.290,
        c3: 0.310,
        c4: 0.070,
        offsets: [0.0; 6],
        signs: [1.0; 6],
    };
    let j = [
        (-180.0, 180.0, 435.0),
        (-127.5, 127.5, 385.0),
        (-142.5, 142.5, 500.0),
        (-270.0, 270.0, 995.0),
        (-121.0, 132.5, 1065.0),
        (-270.0, 270.0, 1445.0),
    ];
    opw("Stäubli TX2-60", &p, j)
}

/// A UR e-series arm from Universal Robots' published DH table ("DH parameters for
/// calculations of kinematics and dynamics"): d1, a2, a3, d4, d5, d6 with
/// α = (90°, 0, 0, 90°, −90°, 0); every joint ±360°.
fn ur(name: &str, (d1, a2, a3, d4, d5, d6): (f64, f64, f64, f64, f64, f64), speeds: [f64; 6]) -> RobotModel {
    let l = |d: f64, a: f64, alpha: f64| DhLink { d, a, alpha, theta_offset: 0.0 };
    let chain = Chain::Dh(vec![
        l(d1, 0.0, H),
        l(0.0, a2, 0.0),
        l(0.0, a3, 0.0),
        l(d4, 0.0, H),
        l(d5, 0.0, -H),
        l(d6, 0.0, 0.0),
    ]);
    let joints = (0..6).map(|i| revolute(&format!("J{}", i + 1), -360.0, 360.0, speeds[i])).collect();
    trusted(name, chain, joints)
}

/// Universal Robots UR5e: d1 = 162.5, a2 = −425, a3 = −392.2, d4 = 133.3, d5 = 99.7,
/// d6 = 99.6 mm (UR's DH table); joint speeds 180°/s (UR5e technical specifications).
pub fn ur5e() -> RobotModel {
    ur("Universal Robots UR5e", (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996), [180.0; 6])
}

/// Universal Robots UR10e: d1 = 180.7, a2 = −612.7, a3 = −571.55, d4 = 174.15,
/// d5 = 119.85, d6 = 116.55 mm (UR's DH table); joint speeds 120°/s for the base and
/// shoulder, 180°/s for the others (UR10e technical specifications).
pub fn ur10e() -> RobotModel {
    ur(
        "Universal Robots UR10e",
        (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
        [120.0, 120.0, 180.0, 180.0, 180.0, 180.0],
    )
}

fn rx60_joints() -> Vec<Joint> {
    vec![
        revolute("J1", -160.0, 160.0, 287.0),
        revolute("J2", -127.5, 127.5, 287.0),
        revolute("J3", -134.5, 134.5, 319.0),
        revolute("J4", -270.0, 270.0, 410.0),
        revolute("J5", -109.5, 120.5, 320.0),
        revolute("J6", -270.0, 270.0, 700.0),
    ]
}

/// Geometry of the RX60 family in metres: (d1, d2, a2, d4).
fn rx60_family(name: &str, d1: f64, d2: f64, a2: f64, d4: f64, c: Convention) -> RobotModel {
    let chain = match c {
        Convention::Dh => Chain::Dh(vec![
            DhLink { d: d1, a: 0.0, alpha: -H, theta_offset: 0.0 },
            DhLink { d: d2, a: a2, alpha: 0.0, theta_offset: -H },
            DhLink { d: 0.0, a: 0.0, alpha: H, theta_offset: H },
            DhLink { d: d4, a: 0.0, alpha: -H, theta_offset: 0.0 },
            DhLink { d: 0.0, a: 0.0, alpha: H, theta_offset: 0.0 },
            DhLink { d: 0.0, a: 0.0, alpha: 0.0, theta_offset: 0.0 },
        ]),
        Convention::ModifiedDh => Chain::ModifiedDh(vec![
            ModifiedDhLink { alpha: 0.0, a: 0.0, theta_offset: 0.0, d: d1 },
            ModifiedDhLink { alpha: -H, a: 0.0, theta_offset: -H, d: d2 },
            ModifiedDhLink { alpha: 0.0, a: a2, theta_offset: H, d: 0.0 },
            ModifiedDhLink { alpha: H, a: 0.0, theta_offset: 0.0, d: d4 },
            ModifiedDhLink { alpha: -H, a: 0.0, theta_offset: 0.0, d: 0.0 },
            ModifiedDhLink { alpha: H, a: 0.0, theta_offset: 0.0, d: 0.0 },
        ]),
        Convention::Poe => {
            // Joint axes at zero (z, y, y, z, y, z) and a point on each.
            let (z, y) = (Vector3::z(), Vector3::y());
            let shoulder = Vector3::new(0.0, 0.0, d1);
            let elbow = Vector3::new(0.0, d2, d1 + a2);
            let wrist = Vector3::new(0.0, d2, d1 + a2 + d4);
            let screws = vec![
                Twist::revolute(z, Vector3::zeros()),
                Twist::revolute(y, shoulder),
                Twist::revolute(y, elbow),
                Twist::revolute(z, elbow),
                Twist::revolute(y, wrist),
                Twist::revolute(z, wrist),
            ];
            // Link frames at zero: those of the thesis's DK (frame i has z along axis i).
            let x_up = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0); // x = +z, y = +x, z = +y
            let z_y = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0); // x = +x, y = −z, z = +y
            let f = |r: Matrix3<f64>, p: Vector3<f64>| {
                Pose::from_parts(Translation3::from(p), Rotation3::from_matrix_unchecked(r))
            };
            let link_homes = vec![
                f(Matrix3::identity(), shoulder),
                f(x_up, Vector3::new(0.0, d2, d1)),
                f(z_y, elbow),
                f(Matrix3::identity(), elbow),
                f(z_y, wrist),
                f(Matrix3::identity(), wrist),
            ];
            Chain::Poe(PoeChain { screws, link_homes })
        }
    };
    trusted(name, chain, rx60_joints())
}

/// The Stäubli RX60 (standard arm) in standard DH form — the default robot.
///
/// # Example
/// ```
/// use zenarm_kinematics::model::presets;
/// let m = presets::rx60();
/// assert_eq!(m.joints()[3].limits.max.to_degrees().round(), 270.0);
/// ```
pub fn rx60() -> RobotModel {
    rx60_as(Convention::Dh)
}

/// The Stäubli RX60 in the given convention.
pub fn rx60_as(c: Convention) -> RobotModel {
    rx60_family("Stäubli RX60", 0.341, 0.049, 0.290, 0.310, c)
}

/// The Stäubli RX60L (long arm: a2 = d4 = 400 mm; `rx60.md`), standard DH.
pub fn rx60l() -> RobotModel {
    rx60l_as(Convention::Dh)
}

/// The Stäubli RX60L in the given convention.
pub fn rx60l_as(c: Convention) -> RobotModel {
    rx60_family("Stäubli RX60L", 0.341, 0.049, 0.400, 0.400, c)
}

/// The Puma 560, standard DH.
pub fn puma560() -> RobotModel {
    puma560_as(Convention::Dh)
}

/// The Puma 560 in the given convention.
pub fn puma560_as(c: Convention) -> RobotModel {
    let (a2, a3, d3, d4) = (0.4318, 0.0203, 0.15005, 0.4318);
    let chain = match c {
        Convention::Dh => Chain::Dh(vec![
            DhLink { d: 0.0, a: 0.0, alpha: H, theta_offset: 0.0 },
            DhLink { d: 0.0, a: a2, alpha: 0.0, theta_offset: 0.0 },
            DhLink { d: d3, a: a3, alpha: -H, theta_offset: 0.0 },
            DhLink { d: d4, a: 0.0, alpha: H, theta_offset: 0.0 },
            DhLink { d: 0.0, a: 0.0, alpha: -H, theta_offset: 0.0 },
            DhLink { d: 0.0, a: 0.0, alpha: 0.0, theta_offset: 0.0 },
        ]),
        Convention::ModifiedDh => Chain::ModifiedDh(vec![
            ModifiedDhLink { alpha: 0.0, a: 0.0, theta_offset: 0.0, d: 0.0 },
            ModifiedDhLink { alpha: H, a: 0.0, theta_offset: 0.0, d: 0.0 },
            ModifiedDhLink { alpha: 0.0, a: a2, theta_offset: 0.0, d: d3 },
            ModifiedDhLink { alpha: -H, a: a3, theta_offset: 0.0, d: d4 },
            ModifiedDhLink { alpha: H, a: 0.0, theta_offset: 0.0, d: 0.0 },
            ModifiedDhLink { alpha: -H, a: 0.0, theta_offset: 0.0, d: 0.0 },
        ]),
        Convention::Poe => {
            // At zero the upper arm lies along +x, the forearm points up; axes z, −y, −y, z, −y, z.
            let (z, ny) = (Vector3::z(), -Vector3::y());
            let elbow = Vector3::new(a2, 0.0, 0.0);
            let forearm = Vector3::new(a2 + a3, -d3, 0.0);
            let wrist = Vector3::new(a2 + a3, -d3, d4);
            let screws = vec![
                Twist::revolute(z, Vector3::zeros()),
                Twist::revolute(ny, Vector3::zeros()),
                Twist::revolute(ny, elbow),
                Twist::revolute(z, forearm),
                Twist::revolute(ny, wrist),
                Twist::revolute(z, wrist),
            ];
            let t = |p: Vector3<f64>| Pose::from_parts(Translation3::from(p), Rotation3::identity());
            let link_homes = vec![t(Vector3::zeros()), t(elbow), t(forearm), t(wrist), t(wrist), t(wrist)];
            Chain::Poe(PoeChain { screws, link_homes })
        }
    };
    // The Toolbox model's qlim in its own frames: J2 [−45°, 225°], J3 [−225°, 45°] — the
    // ready pose (0, 90°, −90°, 0, 0, 0) stands the arm up, inside both (these two ranges
    // were swapped before, which put the ready pose outside).
    let joints = vec![
        revolute("J1", -160.0, 160.0, 180.0),
        revolute("J2", -45.0, 225.0, 180.0),
        revolute("J3", -225.0, 45.0, 180.0),
        revolute("J4", -110.0, 170.0, 360.0),
        revolute("J5", -100.0, 100.0, 360.0),
        revolute("J6", -266.0, 266.0, 360.0),
    ];
    trusted("Puma 560", chain, joints)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_is_a_preset_with_a_closed_form() {
        use crate::ik::analytic::AnalyticSolver;
        for name in ALL {
            let m = by_name(name).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(m.dof(), 6, "{name}");
            let family = AnalyticSolver::new(m).unwrap_or_else(|e| panic!("{name}: {e}")).family();
            let want = if UR_NAMES.contains(&name) { "three parallel axes" } else { "spherical wrist" };
            assert_eq!(family, want, "{name}");
        }
    }

    #[test]
    fn the_puma_ready_pose_stands_up_within_its_limits() {
        let q = [0.0, 90f64.to_radians(), -90f64.to_radians(), 0.0, 0.0, 0.0];
        for c in [Convention::Dh, Convention::ModifiedDh, Convention::Poe] {
            let m = puma560_as(c);
            assert_eq!(m.first_limit_violation(&q), None, "{c:?}");
            let p = m.fk(&q).unwrap().translation.vector;
            // Upright: the upper arm and the forearm (431.8 mm each) stacked above the shoulder.
            assert!((p.z - (0.4318 + 0.4318)).abs() < 0.03, "{c:?}: {p:?}");
        }
    }

    #[test]
    fn every_preset_builds_in_every_convention() {
        for name in NAMES {
            for c in [Convention::Dh, Convention::ModifiedDh, Convention::Poe] {
                let m = by_name_as(name, c).expect("preset exists");
                assert_eq!(m.dof(), 6, "{name} {c:?}");
                assert_eq!(m.chain().len(), 6);
            }
        }
    }
}
