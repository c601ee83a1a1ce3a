//! The holder's streams into the node: `stream/joints` (to the control thread's joint
//! stream), `stream/pose` (to the Cartesian stream's IK, [`super::pose_stream`]) and
//! `teleop/twist` (to the jog loop, [`super::teleop`]) — each message authorized against
//! the lease (signature, holder, increasing `seq`) before it is used.

use std::sync::atomic::Ordering;

use zenarm_wire::codec::decode;
use zenarm_wire::msg::*;
use zenoh::sample::Sample;

use super::context::{Node, PoseIn, Twist};
use super::control_loop::StreamPoint;
use super::inbox::Arrived;
use super::lease::Channel;

impl Node {
    fn stream_auth(&self, ch: Channel, lease: &str, seq: u64, s: &Sample, bytes: &[u8], at_ns: u64) -> bool {
        let tag = s.attachment().map(|a| a.to_bytes().into_owned());
        let ok = match self.lease.lock() {
            Ok(mut l) => {
                l.authorize_stream(ch, lease, seq, (s.key_expr().as_str(), bytes, tag.as_deref()), at_ns).is_ok()
            }
            Err(_) => false,
        };
        if !ok {
            self.counters.refused.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    fn malformed(&self) {
        self.counters.malformed.fetch_add(1, Ordering::Relaxed);
    }

    /// `stream/joints`: the holder's set-points, in order, of the right length.
    pub fn joint_setpoint(&self, a: Arrived<Sample>) {
        let s = a.item;
        let bytes = s.payload().to_bytes();
        let Ok(m) = decode::<JointSetpointMsg>(&bytes) else { return self.malformed() };
        if !self.stream_auth(Channel::Joints, &m.lease, m.seq, &s, &bytes, a.at_ns) {
            return;
        }
        let Ok(q) = <[f64; 6]>::try_from(m.joints.as_slice()) else { return self.malformed() };
        if self.stream.try_send(StreamPoint { halts: self.shared.halts(), q, end: m.end }).is_err() {
            self.counters.full.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// `stream/pose`: the holder's flange poses, to the Cartesian stream's IK.
    pub fn pose_setpoint(&self, a: Arrived<Sample>) {
        let s = a.item;
        let bytes = s.payload().to_bytes();
        let Ok(m) = decode::<PoseSetpointMsg>(&bytes) else { return self.malformed() };
        if !self.stream_auth(Channel::Pose, &m.lease, m.seq, &s, &bytes, a.at_ns) {
            return;
        }
        let Ok(pose) = m.pose.to_pose() else { return self.malformed() };
        if self.pose_tx.try_send(PoseIn { halts: self.shared.halts(), at_ns: a.at_ns, pose, end: m.end }).is_err() {
            self.counters.full.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// `teleop/twist`: the holder's twist, for the jog loop.
    pub fn twist(&self, a: Arrived<Sample>) {
        let s = a.item;
        let bytes = s.payload().to_bytes();
        let Ok(m) = decode::<TwistMsg>(&bytes) else { return self.malformed() };
        if !self.stream_auth(Channel::Twist, &m.lease, m.seq, &s, &bytes, a.at_ns) {
            return;
        }
        if let Ok(mut g) = self.twist.lock() {
            *g = Some(Twist {
                linear: nalgebra::Vector3::from(m.linear_m_s),
                angular: nalgebra::Vector3::from(m.angular_rad_s),
                joints: m.joints_rad_s,
                at_ns: a.at_ns,
            });
        }
    }
}
