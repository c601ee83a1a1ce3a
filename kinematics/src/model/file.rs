//! Robot models in TOML files.
//!
//! Lengths in metres (`_m`), angles in degrees (`_deg`), speeds in `_deg_s` or
//! `_m_s`. Unknown fields are errors; every error names the field.
//!
//! ```toml
//! name = "Stäubli RX60"
//!
//! [chain]
//! convention = "dh"                 # "dh", "modified-dh" or "poe"
//! links = [
//!   { d_m = 0.341, a_m = 0.0,  alpha_deg = -90.0 },
//!   { d_m = 0.049, a_m = 0.29, alpha_deg = 0.0, theta_offset_deg = -90.0 },
//!   # …
//! ]
//!
//! [[joints]]
//! name = "J1"
//! min_deg = -160.0
//! max_deg = 160.0
//! max_speed_deg_s = 287.0
//!
//! [tool]                            # optional, like [base]
//! xyz_m = [0.0, 0.0, 0.065]
//! rpy_deg = [0.0, 0.0, 0.0]
//! ```
//! For `convention = "poe"` give `screws = [{ axis = [0, 0, 1], point_m = [0, 0, 0] }, …]`
//! (add `prismatic = true` for a sliding joint, `frame = { … }` for the link frame at
//! zero) and `flange = { xyz_m = […], rpy_deg = […] }`.

use nalgebra::{Translation3, Vector3};
use serde::{Deserialize, Serialize};

use super::presets::Convention;
use super::{Chain, DhLink, Joint, JointKind, JointLimits, ModifiedDhLink, PoeChain, RobotModel};
use crate::error::{KinematicsError, Result};
use crate::rotation::{RollPitchYaw, rotation_to_rpy, rpy_to_rotation};
use crate::screw::Twist;
use crate::transform::Pose;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// Robot name.
    pub name: String,
    /// The kinematic chain.
    pub chain: ChainFile,
    /// One entry per joint, base to flange.
    pub joints: Vec<JointFile>,
    /// World ← chain frame 0 (default: identity).
    #[serde(default)]
    pub base: FrameFile,
    /// Flange ← TCP (default: identity).
    #[serde(default)]
    pub tool: FrameFile,
}

/// `[chain]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainFile {
    /// `dh`, `modified-dh` or `poe`.
    pub convention: Convention,
    /// DH links (for `dh` and `modified-dh`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub links: Vec<LinkFile>,
    /// Joint screws (for `poe`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub screws: Vec<ScrewFile>,
    /// Flange frame at zero (for `poe`: the M of T = e^{[𝒮₁]q₁}⋯M).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flange: Option<FrameFile>,
}

/// One DH link. For `modified-dh`, `alpha_deg` and `a_m` are α_{i−1}, a_{i−1}.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkFile {
    /// d (m).
    pub d_m: f64,
    /// a (m).
    pub a_m: f64,
    /// α (degrees).
    pub alpha_deg: f64,
    /// Joint offset θ₀ (degrees).
    #[serde(default)]
    pub theta_offset_deg: f64,
}

/// One POE joint screw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScrewFile {
    /// Joint axis direction at zero (normalised on load).
    pub axis: [f64; 3],
    /// A point on the axis (m); ignored for prismatic joints.
    #[serde(default)]
    pub point_m: [f64; 3],
    /// `true` for a prismatic joint.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub prismatic: bool,
    /// Link frame at zero (default: at `point_m`, world-aligned).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<FrameFile>,
}

/// A frame: translation and roll-pitch-yaw (R = R_z(yaw) R_y(pitch) R_x(roll)).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameFile {
    /// Translation (m).
    #[serde(default)]
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw (degrees).
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

/// One joint with its limits (degree fields for revolute, metre fields for prismatic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointFile {
    /// Name.
    pub name: String,
    /// `revolute` (default) or `prismatic`.
    #[serde(default = "revolute")]
    pub kind: JointKind,
    /// Lower limit (revolute).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_deg: Option<f64>,
    /// Upper limit (revolute).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_deg: Option<f64>,
    /// Speed limit (revolute).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed_deg_s: Option<f64>,
    /// Lower limit (prismatic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_m: Option<f64>,
    /// Upper limit (prismatic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_m: Option<f64>,
    /// Speed limit (prismatic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed_m_s: Option<f64>,
}

fn revolute() -> JointKind {
    JointKind::Revolute
}

impl FrameFile {
    fn to_pose(self, field: &str) -> Result<Pose> {
        let v: Vec<f64> = self.xyz_m.iter().chain(self.rpy_deg.iter()).copied().collect();
        if !v.iter().all(|x| x.is_finite()) {
            return Err(KinematicsError::InvalidModel { field: field.into(), message: "not finite".into() });
        }
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        let rot = rpy_to_rotation(RollPitchYaw { roll: r, pitch: p, yaw: y });
        Ok(Pose::from_parts(Translation3::from(Vector3::from(self.xyz_m)), rot))
    }

    fn from_pose(p: &Pose) -> Self {
        let a = rotation_to_rpy(&p.rotation).first;
        Self {
            xyz_m: p.translation.vector.into(),
            rpy_deg: [a.roll.to_degrees(), a.pitch.to_degrees(), a.yaw.to_degrees()],
        }
    }
}

fn need(v: Option<f64>, field: String, kind: &str) -> Result<f64> {
    v.ok_or_else(|| KinematicsError::InvalidModel { field, message: format!("required for a {kind} joint") })
}

fn forbid(v: Option<f64>, field: String, kind: &str) -> Result<()> {
    match v {
        Some(_) => Err(KinematicsError::InvalidModel { field, message: format!("not allowed for a {kind} joint") }),
        None => Ok(()),
    }
}

impl JointFile {
    fn to_joint(&self, i: usize) -> Result<Joint> {
        let f = |s: &str| format!("joints[{i}].{s}");
        let limits = match self.kind {
            JointKind::Revolute => {
                forbid(self.min_m, f("min_m"), "revolute")?;
                forbid(self.max_m, f("max_m"), "revolute")?;
                forbid(self.max_speed_m_s, f("max_speed_m_s"), "revolute")?;
                JointLimits {
                    min: need(self.min_deg, f("min_deg"), "revolute")?.to_radians(),
                    max: need(self.max_deg, f("max_deg"), "revolute")?.to_radians(),
                    max_speed: need(self.max_speed_deg_s, f("max_speed_deg_s"), "revolute")?.to_radians(),
                }
            }
            JointKind::Prismatic => {
                forbid(self.min_deg, f("min_deg"), "prismatic")?;
                forbid(self.max_deg, f("max_deg"), "prismatic")?;
                forbid(self.max_speed_deg_s, f("max_speed_deg_s"), "prismatic")?;
                JointLimits {
                    min: need(self.min_m, f("min_m"), "prismatic")?,
                    max: need(self.max_m, f("max_m"), "prismatic")?,
                    max_speed: need(self.max_speed_m_s, f("max_speed_m_s"), "prismatic")?,
                }
            }
        };
        Ok(Joint { name: self.name.clone(), kind: self.kind, limits })
    }

    fn from_joint(j: &Joint) -> Self {
        let l = &j.limits;
        match j.kind {
            JointKind::Revolute => Self {
                name: j.name.clone(),
                kind: j.kind,
                min_deg: Some(l.min.to_degrees()),
                max_deg: Some(l.max.to_degrees()),
                max_speed_deg_s: Some(l.max_speed.to_degrees()),
                min_m: None,
                max_m: None,
                max_speed_m_s: None,
            },
            JointKind::Prismatic => Self {
                name: j.name.clone(),
                kind: j.kind,
                min_deg: None,
                max_deg: None,
                max_speed_deg_s: None,
                min_m: Some(l.min),
                max_m: Some(l.max),
                max_speed_m_s: Some(l.max_speed),
            },
        }
    }
}

impl ModelFile {
    /// Parses a TOML document (syntax and field names only; see [`ModelFile::build`]).
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::file::ModelFile;
    /// let err = ModelFile::parse("name = 'x'\ncolour = 'red'\n").unwrap_err();
    /// assert!(err.to_string().contains("colour"));
    /// ```
    pub fn parse(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| KinematicsError::ModelFile { message: e.to_string() })
    }

    /// Validates the file and builds the model.
    pub fn build(&self) -> Result<RobotModel> {
        let joints = self.joints.iter().enumerate().map(|(i, j)| j.to_joint(i)).collect::<Result<Vec<_>>>()?;
        let c = &self.chain;
        let chain = match c.convention {
            Convention::Dh | Convention::ModifiedDh => {
                if !c.screws.is_empty() || c.flange.is_some() {
                    return Err(KinematicsError::InvalidModel {
                        field: "chain.screws".into(),
                        message: "DH chains take `links`, not `screws`/`flange`".into(),
                    });
                }
                let r = f64::to_radians;
                if c.convention == Convention::Dh {
                    Chain::Dh(
                        c.links
                            .iter()
                            .map(|l| DhLink {
                                d: l.d_m,
                                a: l.a_m,
                                alpha: r(l.alpha_deg),
                                theta_offset: r(l.theta_offset_deg),
                            })
                            .collect(),
                    )
                } else {
                    Chain::ModifiedDh(
                        c.links
                            .iter()
                            .map(|l| ModifiedDhLink {
                                alpha: r(l.alpha_deg),
                                a: l.a_m,
                                theta_offset: r(l.theta_offset_deg),
                                d: l.d_m,
                            })
                            .collect(),
                    )
                }
            }
            Convention::Poe => {
                if !c.links.is_empty() {
                    return Err(KinematicsError::InvalidModel {
                        field: "chain.links".into(),
                        message: "POE chains take `screws` and `flange`, not `links`".into(),
                    });
                }
                let flange = c
                    .flange
                    .ok_or_else(|| KinematicsError::InvalidModel {
                        field: "chain.flange".into(),
                        message: "required for a POE chain".into(),
                    })?
                    .to_pose("chain.flange")?;
                let mut screws = Vec::new();
                let mut link_homes = Vec::new();
                for (i, s) in c.screws.iter().enumerate() {
                    let axis = Vector3::from(s.axis);
                    let n = axis.norm();
                    if !(n.is_finite() && n > 1e-12) {
                        return Err(KinematicsError::InvalidModel {
                            field: format!("chain.screws[{i}].axis"),
                            message: "must be a finite, non-zero vector".into(),
                        });
                    }
                    let point = Vector3::from(s.point_m);
                    screws.push(if s.prismatic {
                        Twist::prismatic(axis / n)
                    } else {
                        Twist::revolute(axis / n, point)
                    });
                    link_homes.push(match s.frame {
                        Some(f) => f.to_pose(&format!("chain.screws[{i}].frame"))?,
                        None => Pose::from_parts(Translation3::from(point), nalgebra::Rotation3::identity()),
                    });
                }
                if let Some(last) = link_homes.last_mut() {
                    *last = flange;
                }
                Chain::Poe(PoeChain { screws, link_homes })
            }
        };
        for (i, j) in self.joints.iter().enumerate() {
            let dh = matches!(c.convention, Convention::Dh | Convention::ModifiedDh);
            let poe_prismatic = c.screws.get(i).is_some_and(|s| s.prismatic);
            if !dh && (j.kind == JointKind::Prismatic) != poe_prismatic {
                return Err(KinematicsError::InvalidModel {
                    field: format!("joints[{i}].kind"),
                    message: format!("does not match `prismatic` of chain.screws[{i}]"),
                });
            }
        }
        RobotModel::new(self.name.clone(), chain, joints, self.base.to_pose("base")?, self.tool.to_pose("tool")?)
    }

    /// The file describing `model` (POE link frames are written out in full).
    pub fn from_model(model: &RobotModel) -> Self {
        let d = f64::to_degrees;
        let chain = match model.chain() {
            Chain::Dh(l) => ChainFile {
                convention: Convention::Dh,
                links: l
                    .iter()
                    .map(|l| LinkFile {
                        d_m: l.d,
                        a_m: l.a,
                        alpha_deg: d(l.alpha),
                        theta_offset_deg: d(l.theta_offset),
                    })
                    .collect(),
                screws: vec![],
                flange: None,
            },
            Chain::ModifiedDh(l) => ChainFile {
                convention: Convention::ModifiedDh,
                links: l
                    .iter()
                    .map(|l| LinkFile {
                        d_m: l.d,
                        a_m: l.a,
                        alpha_deg: d(l.alpha),
                        theta_offset_deg: d(l.theta_offset),
                    })
                    .collect(),
                screws: vec![],
                flange: None,
            },
            Chain::Poe(p) => ChainFile {
                convention: Convention::Poe,
                links: vec![],
                screws: p
                    .screws
                    .iter()
                    .zip(&p.link_homes)
                    .map(|(s, h)| {
                        let prismatic = s.omega.norm() < 1e-12;
                        // The axis point nearest the origin: with v = q × ω, ω × v = q − (ω·q)ω.
                        let point = if prismatic { Vector3::zeros() } else { s.omega.cross(&s.v) };
                        let axis = if prismatic { s.v } else { s.omega };
                        ScrewFile {
                            axis: axis.into(),
                            point_m: point.into(),
                            prismatic,
                            frame: Some(FrameFile::from_pose(h)),
                        }
                    })
                    .collect(),
                flange: p.link_homes.last().map(FrameFile::from_pose),
            },
        };
        Self {
            name: model.name().into(),
            chain,
            joints: model.joints().iter().map(JointFile::from_joint).collect(),
            base: FrameFile::from_pose(model.base()),
            tool: FrameFile::from_pose(model.tool()),
        }
    }

    /// The TOML text of this file.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| KinematicsError::ModelFile { message: e.to_string() })
    }
}

impl RobotModel {
    /// Reads a model from TOML text (see [module docs](self)).
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::RobotModel;
    /// let text = r#"
    /// name = "one-link"
    /// [chain]
    /// convention = "dh"
    /// links = [{ d_m = 0.0, a_m = 1.0, alpha_deg = 0.0 }]
    /// [[joints]]
    /// name = "J1"
    /// min_deg = -90.0
    /// max_deg = 90.0
    /// max_speed_deg_s = 10.0
    /// "#;
    /// let m = RobotModel::from_toml_str(text).unwrap();
    /// assert_eq!(m.fk(&[0.0]).unwrap().translation.x, 1.0);
    /// // A typo is an error that names the field:
    /// let bad = text.replace("max_speed_deg_s", "max_sped_deg_s");
    /// let e = RobotModel::from_toml_str(&bad).unwrap_err().to_string();
    /// assert!(e.contains("max_sped_deg_s"), "{e}");
    /// ```
    pub fn from_toml_str(text: &str) -> Result<Self> {
        ModelFile::parse(text)?.build()
    }

    /// The model as TOML text.
    pub fn to_toml_string(&self) -> Result<String> {
        ModelFile::from_model(self).to_toml()
    }
}
