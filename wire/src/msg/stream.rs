//! `stream/joints`, `stream/pose`, `teleop/twist`: what the control holder streams. Each
//! message is signed ([`crate::auth`]) and carries a `seq` that increases per stream.

use serde::{Deserialize, Serialize};

use super::{PoseMsg, is_false, message, v_default};
use crate::auth::valid_lease_id;
use crate::codec::{DecodeError, check_joints};
use crate::limits::{MAX_JOG_JOINT_RAD_S, MAX_TWIST_M_S, MAX_TWIST_RAD_S};

fn check_lease(l: &str) -> Result<(), DecodeError> {
    if valid_lease_id(l) { Ok(()) } else { Err(DecodeError::invalid("lease", "must be 16 lowercase hex digits")) }
}

/// `stream/joints` publication: one joint set-point from the client holding control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JointSetpointMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The holder's lease id (others' set-points are dropped).
    pub lease: String,
    /// Sequence number (increasing).
    pub seq: u64,
    /// Joint set-point (rad).
    pub joints: Vec<f64>,
    /// The last set-point of the stream: the controller reaches it and holds it, back in
    /// standby without a stop (no `setpoint-watchdog` when the stream then falls silent).
    /// Left out: `false`.
    #[serde(default, skip_serializing_if = "is_false")]
    pub end: bool,
}

fn check_joint_sp(m: &JointSetpointMsg) -> Result<(), DecodeError> {
    check_lease(&m.lease)?;
    check_joints("joints", &m.joints)
}

/// `stream/pose` publication: one Cartesian (flange) set-point from the client holding
/// control; the controller solves it on the selected kinematics node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseSetpointMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The holder's lease id.
    pub lease: String,
    /// Sequence number (increasing).
    pub seq: u64,
    /// Flange pose in the base frame.
    pub pose: PoseMsg,
    /// The last pose of the stream: once its solution is delivered the controller holds it,
    /// back in standby without a stop (no watchdog when the stream then falls silent).
    /// Left out: `false`.
    #[serde(default, skip_serializing_if = "is_false")]
    pub end: bool,
}

fn check_pose_sp(m: &PoseSetpointMsg) -> Result<(), DecodeError> {
    check_lease(&m.lease)?;
    m.pose.check("pose")
}

/// `teleop/twist`: a Cartesian velocity of the flange (base frame) from the control
/// holder, for jogging and teleoperation (keyboard, 3-D mouse, gamepad, vision) — or,
/// with `joints_rad_s`, a joint jog (joint velocities; the Cartesian parts zero).
/// Publish at 20 Hz or more while moving (a twist counts for 100 ms); a zero twist for
/// 300 ms, or silence, ends the jog on the pose it reached (standby, not a stop).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TwistMsg {
    /// Version.
    #[serde(default = "v_default")]
    pub v: u32,
    /// The holder's lease id.
    pub lease: String,
    /// Increasing per sender.
    pub seq: u64,
    /// Linear velocity (m/s), base frame (at most [`MAX_TWIST_M_S`] per component).
    pub linear_m_s: [f64; 3],
    /// Angular velocity (rad/s), base frame, about the flange (at most [`MAX_TWIST_RAD_S`]).
    pub angular_rad_s: [f64; 3],
    /// A joint jog: the joints' velocities (rad/s, at most [`MAX_JOG_JOINT_RAD_S`] each),
    /// with `linear_m_s` and `angular_rad_s` zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints_rad_s: Option<[f64; 6]>,
}

fn check_twist(m: &TwistMsg) -> Result<(), DecodeError> {
    check_lease(&m.lease)?;
    let joints = m.joints_rad_s.unwrap_or_default();
    for (f, v, max, bound) in [
        ("linear_m_s", &m.linear_m_s[..], MAX_TWIST_M_S, "MAX_TWIST_M_S"),
        ("angular_rad_s", &m.angular_rad_s[..], MAX_TWIST_RAD_S, "MAX_TWIST_RAD_S"),
        ("joints_rad_s", &joints[..], MAX_JOG_JOINT_RAD_S, "MAX_JOG_JOINT_RAD_S"),
    ] {
        if let Some(i) = v.iter().position(|x| !(x.is_finite() && x.abs() <= max)) {
            return Err(DecodeError::invalid(
                format!("{f}[{i}]"),
                format!("must be finite and within ±{max} ({bound})"),
            ));
        }
    }
    if m.joints_rad_s.is_some() && m.linear_m_s.iter().chain(&m.angular_rad_s).any(|x| *x != 0.0) {
        return Err(DecodeError::invalid(
            "joints_rad_s",
            "a joint jog has no Cartesian part: linear_m_s and angular_rad_s must be zero",
        ));
    }
    Ok(())
}

message!(request JointSetpointMsg, crate::limits::MAX_REQUEST_BYTES, check_joint_sp);
message!(request PoseSetpointMsg, crate::limits::MAX_REQUEST_BYTES, check_pose_sp);
message!(request TwistMsg, crate::limits::MAX_REQUEST_BYTES, check_twist);
