//! OPW arms: the seven-length description of industrial 6R arms with an ortho-parallel
//! basis and a spherical wrist (Brandstötter, Angerer & Hofbaur, "An analytical solution
//! of the inverse kinematics problem of industrial serial manipulators with an
//! ortho-parallel basis and a spherical wrist", Austrian Robotics Workshop 2014), turned
//! into a product-of-exponentials chain.
//!
//! # The zero configuration of the parameters
//! With every model angle 0 the arm stands straight up in the base frame:
//! - axis 1 is z through the origin;
//! - axis 2 is y through (a1, b, c1) — a1 the shoulder radius, b the lateral offset,
//!   c1 the shoulder height;
//! - axis 3 is y through (a1, b, c1 + c2) — c2 the upper arm;
//! - axis 4 is z through (a1 + a2, b, c1 + c2) — a2 the elbow offset (often negative);
//! - axes 5 (y) and 6 (z) pass the wrist centre (a1 + a2, b, c1 + c2 + c3) — c3 the
//!   forearm;
//! - the flange is c4 above the wrist centre, with the base's orientation.
//!
//! A controller's joint value qᵢ maps to the model angle θᵢ = σᵢ qᵢ − oᵢ (σᵢ = ±1 the
//! sign correction, oᵢ the offset), the convention of the paper and of the
//! ROS-Industrial `opw_kinematics` parameter files. The chain built here takes the
//! controller's joint values: its home (q = 0) is the configuration θ = −o, and axis i
//! turns by σᵢ: e^{[σᵢ𝒮ᵢ]qᵢ}.

use nalgebra::{Rotation3, Translation3, Unit, Vector3};

use super::{Chain, Joint, PoeChain, RobotModel};
use crate::error::Result;
use crate::screw::Twist;
use crate::transform::Pose;

/// The OPW parameters of an arm (metres, radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpwParameters {
    /// Shoulder radius: axis 2's distance from axis 1.
    pub a1: f64,
    /// Elbow offset: the forearm's distance from axis 3, ⟂ to it (negative: below).
    pub a2: f64,
    /// Lateral offset of axis 2's plane along y.
    pub b: f64,
    /// Shoulder height.
    pub c1: f64,
    /// Upper arm (axis 2 to axis 3).
    pub c2: f64,
    /// Forearm (axis 3 to the wrist centre, along the forearm).
    pub c3: f64,
    /// Wrist centre to flange.
    pub c4: f64,
    /// Joint offsets oᵢ (θᵢ = σᵢqᵢ − oᵢ).
    pub offsets: [f64; 6],
    /// Sign corrections σᵢ (±1).
    pub signs: [f64; 6],
}

impl OpwParameters {
    /// The six joint frames at the model angles θ (each frame's origin on its joint
    /// axis, the axis its local z for joints 1, 4, 6 and its local y for 2, 3, 5),
    /// composed as in the paper: pose_i = pose_{i−1} · Trans(tᵢ) · Rot(axisᵢ, θᵢ).
    fn frames(&self, theta: &[f64; 6]) -> [(Pose, Vector3<f64>); 6] {
        let (z, y) = (Vector3::z(), Vector3::y());
        let steps = [
            (Vector3::new(0.0, 0.0, self.c1), z),
            (Vector3::new(self.a1, self.b, 0.0), y),
            (Vector3::new(0.0, 0.0, self.c2), y),
            (Vector3::new(self.a2, 0.0, 0.0), z),
            (Vector3::new(0.0, 0.0, self.c3), y),
            (Vector3::new(0.0, 0.0, self.c4), z),
        ];
        let mut pose = Pose::identity();
        let mut out = [(Pose::identity(), z); 6];
        for (i, (t, axis)) in steps.into_iter().enumerate() {
            let at_joint = pose * Pose::from_parts(Translation3::from(t), Rotation3::identity());
            let world_axis = at_joint.rotation * axis;
            pose = at_joint
                * Pose::from_parts(
                    Translation3::identity(),
                    Rotation3::from_axis_angle(&Unit::new_unchecked(axis), theta[i]),
                );
            out[i] = (pose, world_axis);
        }
        out
    }

    /// The chain in product-of-exponentials form, in the controller's joint values.
    pub fn chain(&self) -> Chain {
        let home = self.offsets.map(|o| -o);
        let frames = self.frames(&home);
        let screws = frames
            .iter()
            .zip(self.signs)
            .map(|((pose, axis), s)| Twist::revolute(axis * s, pose.translation.vector))
            .collect();
        let link_homes = frames.iter().map(|(p, _)| *p).collect();
        Chain::Poe(PoeChain { screws, link_homes })
    }

    /// A model of the arm with these joints (limits in the controller's joint values).
    pub fn model(&self, name: &str, joints: Vec<Joint>) -> Result<RobotModel> {
        RobotModel::new(name, self.chain(), joints, Pose::identity(), Pose::identity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_zero_configuration_stands_up_with_the_flange_above_the_wrist() {
        let p = OpwParameters {
            a1: 0.025,
            a2: -0.035,
            b: 0.01,
            c1: 0.4,
            c2: 0.315,
            c3: 0.365,
            c4: 0.08,
            offsets: [0.0; 6],
            signs: [1.0; 6],
        };
        let f = p.frames(&[0.0; 6]);
        let flange = f[5].0.translation.vector;
        assert!((flange - Vector3::new(0.025 - 0.035, 0.01, 0.4 + 0.315 + 0.365 + 0.08)).norm() < 1e-15);
        let axes: Vec<_> = f.iter().map(|(_, a)| *a).collect();
        assert_eq!(axes, vec![Vector3::z(), Vector3::y(), Vector3::y(), Vector3::z(), Vector3::y(), Vector3::z()]);
    }
}
