//! Frames of the legacy protocol (`docs/bridge.md`, thesis Appendix A.1):
//! bytes ⇄ typed datagrams, and the axis convention of the wire. No sockets here.
//!
//! | direction | size | content |
//! |---|---|---|
//! | client → controller | 4 B | `int32` [`START_CODE`] (11): start a session |
//! | controller → client | 24 B | six `float32`: actual axis angles, millidegrees |
//! | client → controller | 24 B | six `int32`: axis set-points, millidegrees |
//!
//! Everything little-endian. The wire carries *PLC axis* angles, which differ from the
//! kinematic joints of Appendix A.3 on axes 5 and 6 (see [`plc_to_joints`]).

/// The start code: the client's first datagram, one `int32`.
pub const START_CODE: i32 = 11;

/// The thesis's controller port.
pub const DEFAULT_PORT: u16 = 25000;

/// The thesis's client port (its replies went there).
pub const CLIENT_PORT: u16 = 30000;

/// Size of a start datagram.
pub const START_LEN: usize = 4;

/// Size of a set-point or actual-angles datagram.
pub const ANGLES_LEN: usize = 24;

/// A datagram from a legacy client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inbound {
    /// `int32` 11: start a session.
    Start,
    /// Six `int32` axis set-points (millidegrees, PLC convention).
    Setpoint([i32; 6]),
}

/// Why a datagram is not a frame of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Neither 4 nor 24 bytes.
    #[error("a {0}-byte datagram: the protocol has 4-byte start and 24-byte set-point datagrams")]
    WrongSize(usize),
    /// A 4-byte datagram that is not the start code.
    #[error("code {0}: the only 4-byte datagram is the start code 11")]
    UnknownCode(i32),
}

impl Inbound {
    /// Parses one datagram.
    ///
    /// # Example
    /// ```
    /// use zenarm_bridge::frame::{Inbound, FrameError};
    /// assert_eq!(Inbound::parse(&11i32.to_le_bytes()), Ok(Inbound::Start));
    /// assert_eq!(Inbound::parse(&12i32.to_le_bytes()), Err(FrameError::UnknownCode(12)));
    /// assert_eq!(Inbound::parse(&[0; 5]), Err(FrameError::WrongSize(5)));
    /// let mut b = [0u8; 24];
    /// b[..4].copy_from_slice(&(-90_000i32).to_le_bytes());
    /// assert_eq!(Inbound::parse(&b), Ok(Inbound::Setpoint([-90_000, 0, 0, 0, 0, 0])));
    /// ```
    pub fn parse(bytes: &[u8]) -> Result<Self, FrameError> {
        match bytes.len() {
            START_LEN => {
                let code = i32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
                if code == START_CODE { Ok(Inbound::Start) } else { Err(FrameError::UnknownCode(code)) }
            }
            ANGLES_LEN => {
                let mut v = [0i32; 6];
                for (k, c) in bytes.chunks_exact(4).enumerate() {
                    v[k] = i32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                }
                Ok(Inbound::Setpoint(v))
            }
            n => Err(FrameError::WrongSize(n)),
        }
    }
}

/// The start datagram a client sends.
pub fn encode_start() -> [u8; START_LEN] {
    START_CODE.to_le_bytes()
}

/// A set-point datagram (six `int32` millidegrees, PLC convention), as a client sends it.
pub fn encode_setpoint(plc_mdeg: &[i32; 6]) -> [u8; ANGLES_LEN] {
    let mut b = [0u8; ANGLES_LEN];
    for (k, v) in plc_mdeg.iter().enumerate() {
        b[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
    b
}

/// The actual-angles datagram of kinematic joints `q` (rad): six `float32` millidegrees in
/// the PLC convention.
pub fn encode_actual(q: &[f64; 6]) -> [u8; ANGLES_LEN] {
    let plc = joints_to_plc(q);
    let mut b = [0u8; ANGLES_LEN];
    for (k, v) in plc.iter().enumerate() {
        b[4 * k..4 * k + 4].copy_from_slice(&(*v as f32).to_le_bytes());
    }
    b
}

/// Reads an actual-angles datagram (client side): PLC millidegrees.
pub fn decode_actual(bytes: &[u8]) -> Option<[f64; 6]> {
    if bytes.len() != ANGLES_LEN {
        return None;
    }
    let mut v = [0.0; 6];
    for (k, c) in bytes.chunks_exact(4).enumerate() {
        v[k] = f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64;
    }
    Some(v)
}

const MDEG_PER_RAD: f64 = 180_000.0 / std::f64::consts::PI;

/// PLC axis angles (millidegrees) → kinematic joints (rad), listing A.1 lines 76–82:
/// `j5 = −plc5` (axis 5 turns the other way) and `j6 = plc6 − j5` (the wrist gearing
/// couples axis 6 to axis 5); the other axes are equal.
///
/// # Example
/// ```
/// use zenarm_bridge::frame::{plc_to_joints, joints_to_plc};
/// let q = plc_to_joints(&[0.0, 0.0, 0.0, 0.0, 45_000.0, 10_000.0]);
/// assert!((q[4] + 45f64.to_radians()).abs() < 1e-12);              // j5 = −plc5
/// assert!((q[5] - 55f64.to_radians()).abs() < 1e-12);              // j6 = plc6 − j5
/// let back = joints_to_plc(&q);
/// assert!((back[4] - 45_000.0).abs() < 1e-9 && (back[5] - 10_000.0).abs() < 1e-9);
/// ```
pub fn plc_to_joints(plc_mdeg: &[f64; 6]) -> [f64; 6] {
    let mut q: [f64; 6] = std::array::from_fn(|k| plc_mdeg[k] / MDEG_PER_RAD);
    q[4] = -q[4];
    q[5] -= q[4];
    q
}

/// Kinematic joints (rad) → PLC axis angles (millidegrees), listing A.1 lines 100–106:
/// `plc5 = −j5`, `plc6 = j6 − plc5`.
pub fn joints_to_plc(q: &[f64; 6]) -> [f64; 6] {
    let mut p: [f64; 6] = std::array::from_fn(|k| q[k] * MDEG_PER_RAD);
    p[4] = -p[4];
    p[5] -= p[4];
    p
}

/// Rounds PLC millidegrees to the wire's `int32` as the listing does (`int32()` rounds to
/// nearest); `None` outside the `int32` range or not finite.
pub fn round_to_wire(plc_mdeg: &[f64; 6]) -> Option<[i32; 6]> {
    let mut out = [0i32; 6];
    for (k, v) in plc_mdeg.iter().enumerate() {
        let r = v.round();
        if !(r.is_finite() && r >= i32::MIN as f64 && r <= i32::MAX as f64) {
            return None;
        }
        out[k] = r as i32;
    }
    Some(out)
}
