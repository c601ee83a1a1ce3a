//! The binary batch: [`IkBatchRequest`] and [`IkBatchReply`] in a fixed little-endian
//! layout, for paths of thousands of poses where JSON's text costs more than the solve
//! (`docs/protocol.md`, "Binary batches", has the byte tables).
//!
//! Negotiated by the zenoh encoding: a request sent with [`binary_encoding_of`] (base
//! `application/octet-stream`, schema `zenarm.IkBatchRequest.v<version>`) is answered in
//! the same layout; a request in JSON is answered in JSON, so JSON clients keep working.
//! Errors are [`crate::msg::ErrorReply`] in JSON either way (small, rare, read by people).
//!
//! Bounded like every message: the payload's size is checked against the message's
//! `MAX_BYTES` first, then every count against its bound (`MAX_BATCH`, `MAX_JOINTS`,
//! `MAX_NAME_BYTES`) **and** against the bytes that are left, before anything is
//! allocated for it; the frame must end exactly where its counts say; then the message's
//! own bounds ([`Message::validate`]) as for JSON. A float JSON cannot carry (NaN, ±∞) is
//! refused on both sides, so the two encodings carry the same messages.

use zenarm_kinematics::ik::{Rejection, TargetFrame};

use super::{DecodeError, EncodeError, Message};
use crate::limits::{MAX_BATCH, MAX_JOINTS, MAX_NAME_BYTES};
use crate::msg::{IkBatchItem, IkBatchReply, IkBatchRequest, IkOptionsMsg, IkStatusMsg, PoseMsg, VERSION};

/// The first four bytes of a binary batch request (layout 1).
pub const REQUEST_MAGIC: [u8; 4] = *b"ZBQ1";

/// The first four bytes of a binary batch reply (layout 1).
pub const REPLY_MAGIC: [u8; 4] = *b"ZBR1";

/// The longest `message` of an `invalid-input` item in a binary reply (bytes).
pub const MAX_ITEM_MESSAGE_BYTES: usize = 1024;

/// Bytes of one pose: 3 + 4 little-endian `f64`.
pub const POSE_BYTES: usize = 7 * 8;

/// The zenoh encoding of a binary message of type `M`:
/// `application/octet-stream;zenarm.<Name>.v<version>`.
///
/// # Example
/// ```
/// use zenarm_wire::{codec::binary::binary_encoding_of, msg::IkBatchRequest};
/// assert_eq!(binary_encoding_of::<IkBatchRequest>(), "application/octet-stream;zenarm.IkBatchRequest.v2");
/// ```
pub fn binary_encoding_of<M: Message>() -> String {
    format!("application/octet-stream;zenarm.{}.v{VERSION}", M::NAME)
}

/// Whether an encoding (as zenoh prints it) asks for the binary layout: its base is
/// `application/octet-stream` and its schema names a zenarm message.
///
/// # Example
/// ```
/// use zenarm_wire::codec::binary::is_binary;
/// assert!(is_binary("application/octet-stream;zenarm.IkBatchRequest.v2"));
/// assert!(!is_binary("application/json;zenarm.IkBatchRequest.v2"));
/// assert!(!is_binary("application/octet-stream"));
/// ```
pub fn is_binary(encoding: &str) -> bool {
    encoding.strip_prefix("application/octet-stream;").is_some_and(|s| s.starts_with("zenarm."))
}

/// A message with a binary layout.
pub trait Binary: Message + Sized {
    /// Appends the message's bytes (its floats already checked finite).
    fn write_le(&self, out: &mut Vec<u8>) -> Result<(), EncodeError>;
    /// Reads a whole frame (its size already checked); bounds come after.
    fn read_le(r: &mut Reader<'_>) -> Result<Self, DecodeError>;
}

/// Encodes a message in its binary layout; a NaN or an infinity is an error naming its
/// field, as for JSON.
///
/// # Example
/// ```
/// use zenarm_wire::codec::binary::{decode_binary, encode_binary};
/// use zenarm_wire::msg::{IkBatchRequest, IkOptionsMsg, PoseMsg, VERSION};
/// let r = IkBatchRequest {
///     v: VERSION,
///     poses: vec![PoseMsg { position_m: [0.3, 0.0, 0.5], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0] }],
///     seed: vec![0.0; 6],
///     chain: true,
///     options: IkOptionsMsg::default(),
/// };
/// let b = encode_binary(&r).unwrap();
/// assert_eq!(b.len(), 16 + 6 * 8 + 56);
/// assert_eq!(decode_binary::<IkBatchRequest>(&b).unwrap(), r);
/// ```
pub fn encode_binary<M: Binary>(m: &M) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::new();
    m.write_le(&mut out)?;
    Ok(out)
}

/// Decodes a binary frame, checking its size, every count before allocation, that it
/// ends where its counts say, its version and the message's bounds.
///
/// # Example
/// ```
/// use zenarm_wire::codec::{DecodeError, binary::decode_binary};
/// use zenarm_wire::msg::IkBatchRequest;
/// // A count of 4 billion poses in a 16-byte frame: refused before anything is allocated.
/// let mut b = b"ZBQ1".to_vec();
/// b.extend_from_slice(&2u32.to_le_bytes());
/// b.extend_from_slice(&u32::MAX.to_le_bytes());
/// b.extend_from_slice(&[1, 0, 0, 0]);
/// assert!(matches!(decode_binary::<IkBatchRequest>(&b), Err(DecodeError::TooLarge { .. })));
/// ```
pub fn decode_binary<M: Binary>(bytes: &[u8]) -> Result<M, DecodeError> {
    super::check_size::<M>(bytes, "binary ")?;
    let mut r = Reader { b: bytes, at: 0, what: M::NAME };
    let m = M::read_le(&mut r)?;
    if r.at != bytes.len() {
        return Err(r.malformed(format!("{} bytes after the end of the frame", bytes.len() - r.at)));
    }
    if m.version() != VERSION {
        return Err(DecodeError::WrongVersion { got: m.version(), expected: VERSION });
    }
    m.validate()?;
    Ok(m)
}

/// A cursor over a frame; every read checks the bytes left.
#[derive(Debug)]
pub struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    what: &'static str,
}

impl Reader<'_> {
    /// A `Malformed` error at the current byte (reported as line 1, column = byte + 1).
    fn malformed(&self, message: String) -> DecodeError {
        DecodeError::Malformed {
            message: format!("binary {} at byte {}: {message}", self.what, self.at),
            line: 1,
            column: self.at + 1,
        }
    }

    fn left(&self) -> usize {
        self.b.len() - self.at
    }

    fn take(&mut self, n: usize, field: &str) -> Result<&[u8], DecodeError> {
        if self.left() < n {
            return Err(self.malformed(format!("`{field}` needs {n} bytes, {} left", self.left())));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    fn u8(&mut self, field: &str) -> Result<u8, DecodeError> {
        Ok(self.take(1, field)?[0])
    }

    fn u16(&mut self, field: &str) -> Result<u16, DecodeError> {
        let s = self.take(2, field)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }

    fn u32(&mut self, field: &str) -> Result<u32, DecodeError> {
        let s = self.take(4, field)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    fn u64(&mut self, field: &str) -> Result<u64, DecodeError> {
        let s = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }

    /// A float JSON could carry (finite).
    fn f64(&mut self, field: &dyn Fn() -> String) -> Result<f64, DecodeError> {
        let s = self.take(8, "a float")?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        let x = f64::from_le_bytes(a);
        if !x.is_finite() {
            self.at -= 8;
            return Err(DecodeError::invalid(field(), "must be a finite number (NaN and infinities are refused)"));
        }
        Ok(x)
    }

    fn magic(&mut self, want: [u8; 4]) -> Result<(), DecodeError> {
        let got = self.take(4, "magic")?;
        if got != want {
            self.at -= 4;
            return Err(self.malformed(format!(
                "not a binary {} (starts {:02x?}, expected {:?})",
                self.what,
                &self.b[..4],
                String::from_utf8_lossy(&want)
            )));
        }
        Ok(())
    }

    /// A count, refused over `max` (`bound`) or over what `each` bytes per element leave
    /// (`what` is formatted only for an error: a batch has thousands of counts).
    fn count(
        &mut self,
        n: usize,
        max: usize,
        bound: &'static str,
        each: usize,
        what: &dyn Fn() -> String,
    ) -> Result<usize, DecodeError> {
        if n > max {
            // Said where, as for a malformed frame: the byte the reading had reached.
            return Err(DecodeError::too_large(
                format!("{} (binary, refused at byte {})", what(), self.at),
                n,
                max,
                bound,
            ));
        }
        if n.saturating_mul(each) > self.left() {
            return Err(self.malformed(format!(
                "{n} {} need at least {} bytes, {} left",
                what(),
                n * each,
                self.left()
            )));
        }
        Ok(n)
    }

    fn joints(&mut self, n: usize, field: &dyn Fn() -> String) -> Result<Vec<f64>, DecodeError> {
        let n = self.count(n, MAX_JOINTS, "MAX_JOINTS", 8, &|| format!("`{}` values", field()))?;
        let mut v = Vec::with_capacity(n);
        self.floats(n, &mut v, &|i| format!("{}[{i}]", field()))?;
        Ok(v)
    }

    /// `n` finite floats appended to `out` in one read (the count already checked against
    /// the bytes left); `field(i)` names the `i`-th for an error.
    fn floats(&mut self, n: usize, out: &mut Vec<f64>, field: &dyn Fn(usize) -> String) -> Result<(), DecodeError> {
        let start = self.at;
        let bytes = self.take(8 * n, "floats")?;
        let before = out.len();
        out.extend(bytes.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])));
        if let Some(i) = out[before..].iter().position(|x| !x.is_finite()) {
            out.truncate(before);
            self.at = start + 8 * i;
            return Err(DecodeError::invalid(field(i), "must be a finite number (NaN and infinities are refused)"));
        }
        Ok(())
    }

    fn flag(&mut self, field: &str) -> Result<bool, DecodeError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            x => {
                self.at -= 1;
                Err(self.malformed(format!("`{field}` is {x}, not 0 or 1")))
            }
        }
    }

    fn text(&mut self, n: usize, max: usize, bound: &'static str, field: &str) -> Result<String, DecodeError> {
        let n = self.count(n, max, bound, 1, &|| format!("`{field}` bytes"))?;
        let s = self.take(n, field)?;
        match std::str::from_utf8(s) {
            Ok(t) => Ok(t.to_string()),
            Err(e) => {
                self.at -= n;
                Err(self.malformed(format!("`{field}` is not UTF-8: {e}")))
            }
        }
    }
}

fn put_f64(out: &mut Vec<u8>, x: f64, field: &dyn Fn() -> String) -> Result<(), EncodeError> {
    if !x.is_finite() {
        return Err(EncodeError::NotFinite { path: field() });
    }
    out.extend_from_slice(&x.to_le_bytes());
    Ok(())
}

fn put_len(out: &mut Vec<u8>, n: usize, max: usize, field: &dyn Fn() -> String) -> Result<(), EncodeError> {
    if n > max {
        return Err(EncodeError::Serde(format!("`{}` has {n} values, more than {max}", field())));
    }
    out.push(n as u8);
    Ok(())
}

// Request flags (byte 14).
const KEEP_CONFIGURATION: u8 = 1;
const NEAREST_REACHABLE: u8 = 1 << 1;
const POSITION_TOLERANCE: u8 = 1 << 2;
const ORIENTATION_TOLERANCE: u8 = 1 << 3;
const TIME_BUDGET: u8 = 1 << 4;
const RESTART_SEED: u8 = 1 << 5;
const WEIGHTS: u8 = 1 << 6;

impl Binary for IkBatchRequest {
    fn write_le(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let o = &self.options;
        if self.poses.len() > MAX_BATCH {
            return Err(EncodeError::Serde(format!("{} poses, more than MAX_BATCH ({MAX_BATCH})", self.poses.len())));
        }
        out.reserve(16 + 8 * (self.seed.len() + 4) + POSE_BYTES * self.poses.len());
        out.extend_from_slice(&REQUEST_MAGIC);
        out.extend_from_slice(&self.v.to_le_bytes());
        out.extend_from_slice(&(self.poses.len() as u32).to_le_bytes());
        out.push(u8::from(self.chain));
        out.push(match o.frame {
            None => 0,
            Some(TargetFrame::Flange) => 1,
            Some(TargetFrame::Tcp) => 2,
        });
        let mut flags = 0;
        for (on, bit) in [
            (o.keep_configuration, KEEP_CONFIGURATION),
            (o.nearest_reachable, NEAREST_REACHABLE),
            (o.position_tolerance_m.is_some(), POSITION_TOLERANCE),
            (o.orientation_tolerance_rad.is_some(), ORIENTATION_TOLERANCE),
            (o.time_budget_ms.is_some(), TIME_BUDGET),
            (o.seed.is_some(), RESTART_SEED),
            (o.weights.is_some(), WEIGHTS),
        ] {
            if on {
                flags |= bit;
            }
        }
        out.push(flags);
        put_len(out, self.seed.len(), MAX_JOINTS, &|| "seed".into())?;
        for (i, x) in self.seed.iter().enumerate() {
            put_f64(out, *x, &|| format!("seed[{i}]"))?;
        }
        if let Some(w) = &o.weights {
            put_len(out, w.len(), MAX_JOINTS, &|| "options.weights".into())?;
            for (i, x) in w.iter().enumerate() {
                put_f64(out, *x, &|| format!("options.weights[{i}]"))?;
            }
        }
        for (v, name) in [
            (o.position_tolerance_m, "options.position_tolerance_m"),
            (o.orientation_tolerance_rad, "options.orientation_tolerance_rad"),
            (o.time_budget_ms, "options.time_budget_ms"),
        ] {
            if let Some(x) = v {
                put_f64(out, x, &|| name.to_string())?;
            }
        }
        if let Some(s) = o.seed {
            out.extend_from_slice(&s.to_le_bytes());
        }
        for (i, p) in self.poses.iter().enumerate() {
            for (k, x) in p.position_m.iter().enumerate() {
                put_f64(out, *x, &|| format!("poses[{i}].position_m[{k}]"))?;
            }
            for (k, x) in p.quaternion_wxyz.iter().enumerate() {
                put_f64(out, *x, &|| format!("poses[{i}].quaternion_wxyz[{k}]"))?;
            }
        }
        Ok(())
    }

    fn read_le(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        r.magic(REQUEST_MAGIC)?;
        let v = r.u32("v")?;
        let n = r.u32("poses (count)")? as usize;
        let chain = r.flag("chain")?;
        let frame = match r.u8("options.frame")? {
            0 => None,
            1 => Some(TargetFrame::Flange),
            2 => Some(TargetFrame::Tcp),
            x => {
                return Err(r.malformed(format!("`options.frame` is {x}: 0 (not given), 1 (flange) or 2 (tcp)")));
            }
        };
        let flags = r.u8("flags")?;
        if flags & 0x80 != 0 {
            return Err(r.malformed("flag bit 7 is reserved (must be 0)".into()));
        }
        let seed_len = r.u8("seed (count)")? as usize;
        let seed = r.joints(seed_len, &|| "seed".into())?;
        let weights = if flags & WEIGHTS != 0 {
            let k = r.u8("options.weights (count)")? as usize;
            Some(r.joints(k, &|| "options.weights".into())?)
        } else {
            None
        };
        let mut opt = |bit: u8, name: &'static str| -> Result<Option<f64>, DecodeError> {
            if flags & bit != 0 { r.f64(&|| name.to_string()).map(Some) } else { Ok(None) }
        };
        let position_tolerance_m = opt(POSITION_TOLERANCE, "options.position_tolerance_m")?;
        let orientation_tolerance_rad = opt(ORIENTATION_TOLERANCE, "options.orientation_tolerance_rad")?;
        let time_budget_ms = opt(TIME_BUDGET, "options.time_budget_ms")?;
        let restart = if flags & RESTART_SEED != 0 { Some(r.u64("options.seed")?) } else { None };
        let n = r.count(n, MAX_BATCH, "MAX_BATCH", POSE_BYTES, &|| "poses".into())?;
        let mut flat = Vec::with_capacity(7 * n);
        r.floats(7 * n, &mut flat, &|k| {
            let (i, k) = (k / 7, k % 7);
            if k < 3 { format!("poses[{i}].position_m[{k}]") } else { format!("poses[{i}].quaternion_wxyz[{}]", k - 3) }
        })?;
        let poses = flat
            .chunks_exact(7)
            .map(|p| PoseMsg { position_m: [p[0], p[1], p[2]], quaternion_wxyz: [p[3], p[4], p[5], p[6]] })
            .collect();
        Ok(Self {
            v,
            poses,
            seed,
            chain,
            options: IkOptionsMsg {
                frame,
                keep_configuration: flags & KEEP_CONFIGURATION != 0,
                nearest_reachable: flags & NEAREST_REACHABLE != 0,
                weights,
                position_tolerance_m,
                orientation_tolerance_rad,
                time_budget_ms,
                seed: restart,
            },
        })
    }
}

// Item kinds of a reply.
const EXACT: u8 = 0;
const APPROXIMATE: u8 = 1;
const UNREACHABLE: u8 = 2;
const NO_ADMISSIBLE: u8 = 3;
const INVALID_INPUT: u8 = 4;

/// `joints` count of an item without joints.
const NO_JOINTS: u8 = 0xFF;

/// The fewest bytes of one item (kind, joints count).
const MIN_ITEM_BYTES: usize = 2;

impl Binary for IkBatchReply {
    fn write_le(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        if self.results.len() > MAX_BATCH {
            return Err(EncodeError::Serde(format!(
                "{} results, more than MAX_BATCH ({MAX_BATCH})",
                self.results.len()
            )));
        }
        if self.solver.len() > MAX_NAME_BYTES {
            return Err(EncodeError::Serde(format!(
                "solver name of {} bytes, more than {MAX_NAME_BYTES}",
                self.solver.len()
            )));
        }
        out.reserve(24 + self.solver.len() + self.results.len() * (2 + 6 * 8));
        out.extend_from_slice(&REPLY_MAGIC);
        out.extend_from_slice(&self.v.to_le_bytes());
        out.extend_from_slice(&(self.results.len() as u32).to_le_bytes());
        out.push(u8::from(self.partial));
        out.push(self.solver.len() as u8);
        out.extend_from_slice(&[0, 0]);
        put_f64(out, self.time_us, &|| "time_us".into())?;
        out.extend_from_slice(self.solver.as_bytes());
        for (i, item) in self.results.iter().enumerate() {
            let kind = match item.status {
                IkStatusMsg::Exact => EXACT,
                IkStatusMsg::Approximate { .. } => APPROXIMATE,
                IkStatusMsg::Unreachable { .. } => UNREACHABLE,
                IkStatusMsg::NoAdmissible { .. } => NO_ADMISSIBLE,
                IkStatusMsg::InvalidInput { .. } => INVALID_INPUT,
            };
            out.push(kind);
            match &item.joints {
                None => out.push(NO_JOINTS),
                Some(j) => put_len(out, j.len(), MAX_JOINTS, &|| format!("results[{i}].joints"))?,
            }
            match &item.status {
                IkStatusMsg::Exact => {}
                IkStatusMsg::Approximate { position_error_m, orientation_error_rad } => {
                    put_f64(out, *position_error_m, &|| format!("results[{i}].status.position_error_m"))?;
                    put_f64(out, *orientation_error_rad, &|| format!("results[{i}].status.orientation_error_rad"))?;
                }
                IkStatusMsg::Unreachable { distance_m } => {
                    put_f64(out, *distance_m, &|| format!("results[{i}].status.distance_m"))?;
                }
                IkStatusMsg::NoAdmissible { reason } => out.push(match reason {
                    Rejection::JointLimits => 0,
                    Rejection::Configuration => 1,
                }),
                IkStatusMsg::InvalidInput { message } => {
                    // Cut at a character boundary: a status message is for people.
                    let mut end = message.len().min(MAX_ITEM_MESSAGE_BYTES);
                    while !message.is_char_boundary(end) {
                        end -= 1;
                    }
                    out.extend_from_slice(&(end as u16).to_le_bytes());
                    out.extend_from_slice(&message.as_bytes()[..end]);
                }
            }
            if let Some(j) = &item.joints {
                for (k, x) in j.iter().enumerate() {
                    put_f64(out, *x, &|| format!("results[{i}].joints[{k}]"))?;
                }
            }
        }
        Ok(())
    }

    fn read_le(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        r.magic(REPLY_MAGIC)?;
        let v = r.u32("v")?;
        let n = r.u32("results (count)")? as usize;
        let partial = r.flag("partial")?;
        let solver_len = r.u8("solver (length)")? as usize;
        if r.u16("reserved")? != 0 {
            return Err(r.malformed("bytes 14–15 are reserved (must be 0)".into()));
        }
        let time_us = r.f64(&|| "time_us".into())?;
        let solver = r.text(solver_len, MAX_NAME_BYTES, "MAX_NAME_BYTES", "solver")?;
        let n = r.count(n, MAX_BATCH, "MAX_BATCH", MIN_ITEM_BYTES, &|| "results".into())?;
        let mut results = Vec::with_capacity(n);
        for i in 0..n {
            let kind = r.u8("kind")?;
            let joints_len = r.u8("joints (count)")?;
            let f = |name: &'static str| move || format!("results[{i}].status.{name}");
            let status = match kind {
                EXACT => IkStatusMsg::Exact,
                APPROXIMATE => IkStatusMsg::Approximate {
                    position_error_m: r.f64(&f("position_error_m"))?,
                    orientation_error_rad: r.f64(&f("orientation_error_rad"))?,
                },
                UNREACHABLE => IkStatusMsg::Unreachable { distance_m: r.f64(&f("distance_m"))? },
                NO_ADMISSIBLE => IkStatusMsg::NoAdmissible {
                    reason: match r.u8("reason")? {
                        0 => Rejection::JointLimits,
                        1 => Rejection::Configuration,
                        x => return Err(r.malformed(format!("`results[{i}].status.reason` is {x}: 0 or 1"))),
                    },
                },
                INVALID_INPUT => {
                    let len = r.u16("message (length)")? as usize;
                    let message = r.text(
                        len,
                        MAX_ITEM_MESSAGE_BYTES,
                        "MAX_ITEM_MESSAGE_BYTES",
                        &format!("results[{i}].status.message"),
                    )?;
                    IkStatusMsg::InvalidInput { message }
                }
                x => {
                    r.at -= 2;
                    return Err(r.malformed(format!("`results[{i}]` has the kind {x}: 0 to 4")));
                }
            };
            let joints = match joints_len {
                NO_JOINTS => None,
                k => Some(r.joints(k as usize, &|| format!("results[{i}].joints"))?),
            };
            results.push(IkBatchItem { status, joints });
        }
        Ok(Self { v, solver, results, partial, time_us })
    }
}
