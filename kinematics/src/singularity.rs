//! Singularities of an articulated arm with spherical wrist: which kind, and how far.
//!
//! - **wrist**: axes 4 and 6 line up (θ5 = 0 on the RX60); distance ‖ω₄ × ω₆‖ = |sin θ5|;
//! - **elbow** (the outer/inner border): upper arm and forearm in line, stretched
//!   or folded; distance |sin ∠(upper arm, forearm)| measured ⟂ axis 3;
//! - **shoulder** (the inner cylinder of thesis fig. 8.1): the wrist centre in the
//!   plane of axis 1 and axis 2, so axis 1 cannot move it sideways; distance in metres.
//!
//! For any chain, [`RobotModel::min_singular_value`] is the generic measure.

use nalgebra::Vector3;

use crate::error::Result;
use crate::model::RobotModel;
use crate::model::chain::walk;
use crate::screw::Twist;
use crate::structure::{ArmStructure, line_of};

/// The kinds of singularity of the arm class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SingularityKind {
    /// Axes 4 and 6 collinear.
    Wrist,
    /// Arm stretched or folded: the wrist centre on the outer or inner sphere.
    Elbow,
    /// Wrist centre on the inner cylinder (in the plane of axes 1 and 2).
    Shoulder,
}

/// Thresholds below which a distance counts as singular.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularityThresholds {
    /// On |sin θ5|-like wrist distance (default 0.01 ≈ 0.57°).
    pub wrist: f64,
    /// On |sin| of the elbow angle (default 0.01).
    pub elbow: f64,
    /// On the shoulder distance in metres (default 0.005 m).
    pub shoulder_m: f64,
}

impl Default for SingularityThresholds {
    fn default() -> Self {
        Self { wrist: 0.01, elbow: 0.01, shoulder_m: 0.005 }
    }
}

/// Distances to each singularity and the kinds that are within threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct SingularityReport {
    /// ‖ω₄ × ω₆‖ (0 = singular, 1 = axes perpendicular).
    pub wrist: f64,
    /// |sin| of the angle between upper arm and forearm (0 = stretched or folded).
    pub elbow: f64,
    /// Distance (m) of the wrist centre from the plane of axes 1 and 2.
    pub shoulder_m: f64,
    /// The kinds within threshold, in the order wrist, elbow, shoulder.
    pub kinds: Vec<SingularityKind>,
}

impl SingularityReport {
    /// `true` when no distance is within threshold.
    pub fn is_regular(&self) -> bool {
        self.kinds.is_empty()
    }
}

impl RobotModel {
    /// Classifies the singularities of configuration `q` (articulated arms with a
    /// spherical wrist; [`ArmStructure::detect`] says why another arm is refused).
    ///
    /// # Math
    /// With world joint axes ωᵢ through points cᵢ and wrist centre w:
    /// wrist = ‖ω₄ × ω₆‖; elbow = |(u × f)·ω₃| / (‖u‖‖f‖) with u = (c₃ − c₂)⊥ω₂ and
    /// f = (w − c₃)⊥ω₃; shoulder = |(w − c₁) · (ω₁ × ω₂)|.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::{model::presets, singularity::{SingularityKind::*, SingularityThresholds}};
    /// let m = presets::rx60();
    /// // The zero pose (arm straight up, θ5 = 0) is singular in all three ways.
    /// let r = m.singularities(&[0.0; 6], &SingularityThresholds::default()).unwrap();
    /// assert_eq!(r.kinds, vec![Wrist, Elbow, Shoulder]);
    /// let r = m.singularities(&[0.2, 0.3, 1.2, 0.0, 0.8, 0.0], &SingularityThresholds::default()).unwrap();
    /// assert!(r.is_regular());
    /// ```
    pub fn singularities(&self, q: &[f64], th: &SingularityThresholds) -> Result<SingularityReport> {
        let m = self.signed_measures(q)?;
        let (wrist, elbow, shoulder_m) = (m.wrist_norm, m.elbow.abs(), m.shoulder.abs());
        let mut kinds = Vec::new();
        if wrist < th.wrist {
            kinds.push(SingularityKind::Wrist);
        }
        if elbow < th.elbow {
            kinds.push(SingularityKind::Elbow);
        }
        if shoulder_m < th.shoulder_m {
            kinds.push(SingularityKind::Shoulder);
        }
        Ok(SingularityReport { wrist, elbow, shoulder_m, kinds })
    }
}

impl RobotModel {
    /// The named configuration (shoulder side, elbow, wrist) of joints `q`, from the
    /// signs of the same measures as [`RobotModel::singularities`]:
    /// shoulder `Front` ⇔ (w − c₁)·(ω₁ × ω₂) < 0, elbow `Up` ⇔ (u × f)·ω₃ > 0,
    /// wrist `NoFlip` ⇔ (ω₄ × ω₆)·ω₅ > 0. On a singularity the sign is that of a
    /// rounding error: any answer is as good.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::ik::{Configuration, Elbow, Shoulder, Wrist};
    /// use zenarm_kinematics::model::presets;
    /// let c = presets::rx60().configuration(&[0.0, 0.3, 1.5, 0.0, 0.5, 0.0]).unwrap();
    /// assert_eq!(c, Configuration { shoulder: Shoulder::Front, elbow: Elbow::Up, wrist: Wrist::NoFlip });
    /// ```
    pub fn configuration(&self, q: &[f64]) -> Result<crate::ik::Configuration> {
        use crate::ik::{Configuration, Elbow, Shoulder, Wrist};
        let m = self.signed_measures(q)?;
        Ok(Configuration {
            shoulder: if m.shoulder < 0.0 { Shoulder::Front } else { Shoulder::Back },
            elbow: if m.elbow > 0.0 { Elbow::Up } else { Elbow::Down },
            wrist: if m.wrist > 0.0 { Wrist::NoFlip } else { Wrist::Flip },
        })
    }

    /// The signed shoulder, elbow and wrist measures at `q` (see [`RobotModel::singularities`]).
    fn signed_measures(&self, q: &[f64]) -> Result<Measures> {
        self.check_joints(q)?;
        let arm = ArmStructure::detect(self)?;
        let mut s = [Twist::new(Vector3::zeros(), Vector3::zeros()); 6];
        let flange = walk(&self.compiled, self.base(), q, |_, _| {}, |i, t| s[i] = *t);
        let w = arm.wrist_centre(&flange);
        let l: Vec<_> = s.iter().map(line_of).collect();
        let perp = |v: Vector3<f64>, a: &Vector3<f64>| v - a * a.dot(&v);
        let u = perp(l[2].0 - l[1].0, &l[1].1);
        let f = perp(w - l[2].0, &l[2].1);
        let w46 = l[3].1.cross(&l[5].1);
        Ok(Measures {
            shoulder: (w - l[0].0).dot(&l[0].1.cross(&l[1].1)),
            elbow: u.cross(&f).dot(&l[2].1) / (u.norm() * f.norm()),
            wrist: w46.dot(&l[4].1),
            wrist_norm: w46.norm(),
        })
    }
}

/// Signed distances to the three singularities.
struct Measures {
    /// (w − c₁)·(ω₁ × ω₂), metres.
    shoulder: f64,
    /// (u × f)·ω₃ / (‖u‖‖f‖).
    elbow: f64,
    /// (ω₄ × ω₆)·ω₅.
    wrist: f64,
    /// ‖ω₄ × ω₆‖.
    wrist_norm: f64,
}
