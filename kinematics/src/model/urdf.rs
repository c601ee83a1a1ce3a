//! Robot models from URDF (via the `urdf-rs` crate).
//!
//! The serial chain from the root link to a tip link becomes a product-of-
//! exponentials chain: walking the joints from the root at q = 0, each URDF
//! `origin` (xyz, rpy with R = R_z(y) R_y(p) R_x(r)) is composed into the running
//! frame T; a revolute/continuous joint about unit `axis` (in its own frame)
//! gives 𝒮 = (ω, −ω × p) with ω = R_T·axis and p the frame origin; a prismatic one
//! 𝒮 = (0, R_T·axis). Fixed joints only move T. The link frame of each moving
//! joint is its child link at zero; the flange is the tip link.

use std::collections::HashMap;

use nalgebra::{Translation3, Vector3};

use super::{Chain, Joint, JointKind, JointLimits, PoeChain, RobotModel};
use crate::error::{KinematicsError, Result};
use crate::rotation::{RollPitchYaw, rpy_to_rotation};
use crate::screw::Twist;
use crate::transform::Pose;

fn err(message: impl Into<String>) -> KinematicsError {
    KinematicsError::Urdf { message: message.into() }
}

fn origin_pose(o: &urdf_rs::Pose, joint: &str) -> Result<Pose> {
    let v: Vec<f64> = o.xyz.iter().chain(o.rpy.iter()).copied().collect();
    if !v.iter().all(|x| x.is_finite()) {
        return Err(err(format!("joint `{joint}`: origin is not finite")));
    }
    let rot = rpy_to_rotation(RollPitchYaw { roll: o.rpy[0], pitch: o.rpy[1], yaw: o.rpy[2] });
    Ok(Pose::from_parts(Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]), rot))
}

impl RobotModel {
    /// Reads the serial chain from the root link to `tip` (or to the only leaf link
    /// when `tip` is `None`) of a URDF document.
    ///
    /// # Example
    /// ```
    /// use zenarm_kinematics::model::RobotModel;
    /// let urdf = r#"<robot name="r">
    ///   <link name="base"/><link name="l1"/>
    ///   <joint name="j1" type="revolute">
    ///     <parent link="base"/><child link="l1"/>
    ///     <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
    ///     <limit lower="-1" upper="1" effort="1" velocity="2"/>
    ///   </joint>
    /// </robot>"#;
    /// let m = RobotModel::from_urdf_str(urdf, None).unwrap();
    /// assert_eq!(m.fk(&[0.3]).unwrap().translation.z, 0.5);
    /// assert!(RobotModel::from_urdf_str("<robot", None).is_err());
    /// ```
    pub fn from_urdf_str(xml: &str, tip: Option<&str>) -> Result<Self> {
        let robot = urdf_rs::read_from_string(xml).map_err(|e| err(e.to_string()))?;
        let by_child: HashMap<&str, &urdf_rs::Joint> =
            robot.joints.iter().map(|j| (j.child.link.as_str(), j)).collect();
        let parents: std::collections::HashSet<&str> = robot.joints.iter().map(|j| j.parent.link.as_str()).collect();
        let tip = match tip {
            Some(t) => {
                if !robot.links.iter().any(|l| l.name == t) {
                    return Err(err(format!("tip link `{t}` is not in the document")));
                }
                t.to_string()
            }
            None => {
                let leaves: Vec<&str> =
                    robot.links.iter().map(|l| l.name.as_str()).filter(|n| !parents.contains(n)).collect();
                match leaves.as_slice() {
                    [one] => one.to_string(),
                    [] => return Err(err("no leaf link (is the document empty?)")),
                    many => return Err(err(format!("several leaf links ({}): name the tip link", many.join(", ")))),
                }
            }
        };
        // Walk from the tip back to the root.
        let mut path = Vec::new();
        let mut at = tip.as_str();
        while let Some(j) = by_child.get(at) {
            if path.len() > robot.joints.len() {
                return Err(err("the joint graph has a cycle"));
            }
            path.push(*j);
            at = j.parent.link.as_str();
        }
        path.reverse();

        let mut t = Pose::identity();
        let (mut screws, mut link_homes, mut joints) = (Vec::new(), Vec::new(), Vec::new());
        for j in path {
            t *= origin_pose(&j.origin, &j.name)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => continue,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(err(format!("joint `{}`: type {other:?} is not supported in a serial chain", j.name)));
                }
            };
            let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let n = axis.norm();
            if !(n.is_finite() && n > 1e-12) {
                return Err(err(format!("joint `{}`: axis must be a finite, non-zero vector", j.name)));
            }
            let w = t.rotation * (axis / n);
            screws.push(match kind {
                JointKind::Revolute => Twist::revolute(w, t.translation.vector),
                JointKind::Prismatic => Twist::prismatic(w),
            });
            link_homes.push(t);
            let continuous = j.joint_type == urdf_rs::JointType::Continuous;
            let (min, max) =
                if continuous { (f64::NEG_INFINITY, f64::INFINITY) } else { (j.limit.lower, j.limit.upper) };
            // The URDF specification makes `<limit>` optional for a continuous joint only
            // (urdf-rs then reads velocity 0): its speed is then not given (+∞), which the
            // kinematics accept and a controller refuses, naming the joint.
            let max_speed = if continuous && j.limit.velocity == 0.0 { f64::INFINITY } else { j.limit.velocity };
            if max_speed.is_nan() || max_speed <= 0.0 {
                return Err(err(format!("joint `{}`: limit/@velocity must be > 0", j.name)));
            }
            joints.push(Joint { name: j.name.clone(), kind, limits: JointLimits { min, max, max_speed } });
        }
        if screws.is_empty() {
            return Err(err(format!("no moving joint between the root and `{tip}`")));
        }
        if let Some(last) = link_homes.last_mut() {
            *last = t; // trailing fixed joints end at the tip link: the flange
        }
        RobotModel::new(
            robot.name,
            Chain::Poe(PoeChain { screws, link_homes }),
            joints,
            Pose::identity(),
            Pose::identity(),
        )
        .map_err(|e| err(e.to_string()))
    }
}
