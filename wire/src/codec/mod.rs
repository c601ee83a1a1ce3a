//! Bytes ↔ messages. Decoding never panics: a payload is too large, malformed (with the
//! parser's line and column, or the path of a positional array), of the wrong version,
//! out of a documented bound, or decoded. Encoding refuses a number JSON cannot carry.
//!
//! Strict by design (`docs/protocol.md`, "Conventions"):
//! - a message is a JSON **object**: an array in the place of an object (a message read
//!   positionally, `[1, "x", false]`) is `malformed`, at any depth;
//! - unknown fields are errors (every message type denies them);
//! - an optional number may not be `null`, nor in a request ([`Message::REQUEST`]) any
//!   optional field: a field not given is left out;
//! - each message type has its own size limit ([`Message::MAX_BYTES`]) and bounds
//!   ([`Message::validate`]), checked before the message is used.

pub mod binary;
mod finite;
mod strict;

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::msg::VERSION;

pub use crate::limits::MAX_MESSAGE_BYTES;

/// A message type of the wire.
pub trait Message: Serialize + DeserializeOwned {
    /// Its name, as in the encoding suffix.
    const NAME: &'static str;
    /// Its largest payload (bytes).
    const MAX_BYTES: usize = crate::limits::MAX_REQUEST_BYTES;
    /// The version it carries.
    fn version(&self) -> u32;
    /// Checks every bound of the message (counts, lengths, ranges); called by [`decode`].
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
    /// A request (what a node is sent): its optional fields are left out when not given,
    /// and a `null` in their place is `malformed`. Replies and the state carry `null` for
    /// "none".
    const REQUEST: bool = false;
}

/// Why a payload was refused.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The payload, or a count or duration in it, exceeds a bound.
    #[error("{what} of {len} exceeds the limit of {max} ({bound})")]
    TooLarge {
        /// What is too large (`payload bytes`, `poses`).
        what: String,
        /// Its size.
        len: f64,
        /// The limit.
        max: f64,
        /// The bound's name (`MAX_MESSAGE_BYTES`, `MAX_BATCH`).
        bound: &'static str,
    },
    /// Not the expected JSON (the message names the field; line and column are 1-based).
    #[error("malformed payload at line {line}, column {column}: {message}")]
    Malformed {
        /// The parser's message.
        message: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
    },
    /// A version this build does not speak.
    #[error("message version {got} is not supported (this node speaks {expected})")]
    WrongVersion {
        /// Version received.
        got: u32,
        /// Version spoken.
        expected: u32,
    },
    /// Decoded, but a value is unusable.
    #[error("invalid `{field}`: {message}")]
    Invalid {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl DecodeError {
    /// A count or size over its bound.
    pub fn too_large(what: impl Into<String>, len: impl Into<Size>, max: impl Into<Size>, bound: &'static str) -> Self {
        Self::TooLarge { what: what.into(), len: len.into().0, max: max.into().0, bound }
    }

    /// A value out of its range.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Invalid { field: field.into(), message: message.into() }
    }
}

/// A size or a duration, for [`DecodeError::too_large`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Size(pub f64);

impl From<usize> for Size {
    fn from(v: usize) -> Self {
        Size(v as f64)
    }
}

impl From<f64> for Size {
    fn from(v: f64) -> Self {
        Size(v)
    }
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// A NaN or an infinity (JSON has neither; serde_json would write `null`).
    #[error("`{path}` is not a finite number")]
    NotFinite {
        /// Where, e.g. `results[3].status.distance_m`.
        path: String,
    },
    /// serde refused the value.
    #[error("cannot encode: {0}")]
    Serde(String),
}

/// The encoding a message of type `M` declares: `application/json;zenarm.<Name>.v<version>`.
///
/// # Example
/// ```
/// use zenarm_wire::{codec::encoding_of, msg::IkRequest};
/// assert_eq!(encoding_of::<IkRequest>(), "application/json;zenarm.IkRequest.v2");
/// ```
pub fn encoding_of<M: Message>() -> String {
    format!("application/json;zenarm.{}.v{VERSION}", M::NAME)
}

/// Encodes a message as JSON bytes; a NaN or an infinity anywhere in it is an error
/// naming its field (no number is ever written as `null`).
///
/// # Example
/// ```
/// use zenarm_wire::{codec::encode, msg::{FkRequest, VERSION}};
/// assert!(encode(&FkRequest { v: VERSION, joints: vec![0.0; 6] }).is_ok());
/// let e = encode(&FkRequest { v: VERSION, joints: vec![0.0, f64::NAN] }).unwrap_err();
/// assert_eq!(e.to_string(), "`joints[1]` is not a finite number");
/// ```
pub fn encode<M: Message>(m: &M) -> Result<Vec<u8>, EncodeError> {
    if let Some(path) = finite::first_non_finite(m) {
        return Err(EncodeError::NotFinite { path });
    }
    serde_json::to_vec(m).map_err(|e| EncodeError::Serde(e.to_string()))
}

/// Decodes a message, checking size, shape, version and the message's bounds.
///
/// # Example
/// ```
/// use zenarm_wire::{codec::{decode, DecodeError}, msg::FkRequest};
/// let r: FkRequest = decode(br#"{"v":2,"joints":[0,0,0,0,0,0]}"#).unwrap();
/// assert_eq!(r.joints.len(), 6);
/// assert!(matches!(decode::<FkRequest>(b"{\"v\":2,\"joints\":[0,"), Err(DecodeError::Malformed { .. })));
/// assert!(matches!(decode::<FkRequest>(br#"{"v":9,"joints":[]}"#), Err(DecodeError::WrongVersion { got: 9, .. })));
/// let e = decode::<FkRequest>(br#"{"v":2,"joints":[],"speed":3}"#).unwrap_err();
/// assert!(e.to_string().contains("speed"));
/// // Objects only: a message read positionally is refused.
/// assert!(matches!(decode::<FkRequest>(br#"[2, [0,0,0,0,0,0]]"#), Err(DecodeError::Malformed { .. })));
/// ```
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    check_size::<M>(bytes, "")?;
    let malformed =
        |e: serde_json::Error| DecodeError::Malformed { message: e.to_string(), line: e.line(), column: e.column() };
    // One pass, objects only (`strict`); a request's optional fields refuse `null`.
    let _null = strict::RefuseNull::set(M::REQUEST);
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let m = match M::deserialize(strict::Strict(&mut de)).and_then(|m| de.end().map(|()| m)) {
        Ok(m) => m,
        Err(e) if e.to_string().contains(strict::POSITIONAL) => return Err(positional_at::<M>(bytes, &e)),
        Err(e) => return Err(malformed(e)),
    };
    if m.version() != VERSION {
        return Err(DecodeError::WrongVersion { got: m.version(), expected: VERSION });
    }
    m.validate()?;
    Ok(m)
}

/// The payload's size against the message's bound, before it is read (`kind`: `""` for
/// JSON, `"binary "` for the layout).
pub(crate) fn check_size<M: Message>(bytes: &[u8], kind: &str) -> Result<(), DecodeError> {
    let max = M::MAX_BYTES.min(MAX_MESSAGE_BYTES);
    if bytes.len() > max {
        let bound = if max == MAX_MESSAGE_BYTES { "MAX_MESSAGE_BYTES" } else { "the message's MAX_BYTES" };
        return Err(DecodeError::too_large(format!("a {kind}{} payload (bytes)", M::NAME), bytes.len(), max, bound));
    }
    Ok(())
}

/// The path of the first array in `input` where `output` (the decoded message written
/// back) has an object.
/// The refusal of a positional array, naming its place. Only on this path is the payload
/// read a second time, leniently, to compare its shape with the message's: every place the
/// message has an object, the payload must have one too.
fn positional_at<M: Message>(bytes: &[u8], e: &serde_json::Error) -> DecodeError {
    let path = (|| {
        let m: M = serde_json::from_slice(bytes).ok()?;
        let input: serde_json::Value = serde_json::from_slice(bytes).ok()?;
        let output = serde_json::to_value(&m).ok()?;
        positional(&input, &output, String::new())
    })();
    let at = match path {
        Some(p) if !p.is_empty() => format!("`{p}`"),
        _ => "the message".to_string(),
    };
    DecodeError::Malformed { message: format!("{at} is {}", strict::POSITIONAL), line: e.line(), column: e.column() }
}

fn positional(input: &serde_json::Value, output: &serde_json::Value, path: String) -> Option<String> {
    use serde_json::Value::{Array, Object};
    match (input, output) {
        (Array(_), Object(_)) => Some(path),
        (Object(i), Object(o)) => o.iter().find_map(|(k, vo)| {
            let vi = i.get(k)?;
            positional(vi, vo, if path.is_empty() { k.clone() } else { format!("{path}.{k}") })
        }),
        (Array(i), Array(o)) => {
            i.iter().zip(o).enumerate().find_map(|(n, (vi, vo))| positional(vi, vo, format!("{path}[{n}]")))
        }
        _ => None,
    }
}

/// Whether `c` is an invisible format character (Unicode general category Cf) that
/// reorders or hides the text around it: the bidirectional marks, embeddings, overrides
/// and isolates (U+061C, U+200E–U+200F, U+202A–U+202E, U+2066–U+2069), the zero-width
/// characters and joiners (U+200B–U+200D, U+2060–U+2064, U+FEFF), the soft hyphen
/// (U+00AD) and the Mongolian vowel separator (U+180E). A name shown to an operator
/// ("controlled by …") must read as what it is: `alice\u{202E}ecila` shows as
/// "aliceecila" reversed.
pub fn is_format_char(c: char) -> bool {
    matches!(
        c,
        '\u{00AD}'
            | '\u{061C}'
            | '\u{180E}'
            | '\u{200B}'..='\u{200F}'
            | '\u{202A}'..='\u{202E}'
            | '\u{2060}'..='\u{2064}'
            | '\u{2066}'..='\u{2069}'
            | '\u{FEFF}'
    )
}

/// Checks a name field: at most [`crate::limits::MAX_NAME_BYTES`] bytes of printable
/// characters — no control character and no invisible format character
/// ([`is_format_char`]).
///
/// # Example
/// ```
/// use zenarm_wire::codec::check_name;
/// assert!(check_name("client", "alice").is_ok());
/// assert!(check_name("client", "Zoë 3").is_ok());
/// assert!(check_name("client", "alice\u{202E}ecila").is_err()); // a right-to-left override
/// assert!(check_name("client", "al\u{200B}ice").is_err()); // a zero-width space
/// assert!(check_name("client", "a\nb").is_err());
/// ```
pub fn check_name(field: &str, s: &str) -> Result<(), DecodeError> {
    use crate::limits::MAX_NAME_BYTES;
    if s.len() > MAX_NAME_BYTES {
        return Err(DecodeError::too_large(format!("`{field}` (bytes)"), s.len(), MAX_NAME_BYTES, "MAX_NAME_BYTES"));
    }
    if s.chars().any(char::is_control) {
        return Err(DecodeError::invalid(field, "has a control character"));
    }
    if let Some(c) = s.chars().find(|c| is_format_char(*c)) {
        return Err(DecodeError::invalid(
            field,
            format!("has an invisible format character (U+{:04X}) that reorders or hides the text", u32::from(c)),
        ));
    }
    Ok(())
}

/// Checks a joint vector: at most [`crate::limits::MAX_JOINTS`] finite values within
/// ±[`crate::limits::MAX_JOINT_VALUE`].
pub fn check_joints(field: &str, q: &[f64]) -> Result<(), DecodeError> {
    use crate::limits::{MAX_JOINT_VALUE, MAX_JOINTS};
    if q.len() > MAX_JOINTS {
        return Err(DecodeError::too_large(format!("`{field}` (values)"), q.len(), MAX_JOINTS, "MAX_JOINTS"));
    }
    if let Some(i) = q.iter().position(|v| !(v.is_finite() && v.abs() <= MAX_JOINT_VALUE)) {
        return Err(DecodeError::invalid(
            format!("{field}[{i}]"),
            format!("must be finite and within ±{MAX_JOINT_VALUE} (MAX_JOINT_VALUE)"),
        ));
    }
    Ok(())
}

/// Checks an optional number against a range `(lo, hi]` (`lo_open`) or `[lo, hi]`.
pub fn check_range(field: &str, v: f64, lo: f64, hi: f64, lo_open: bool, bound: &str) -> Result<(), DecodeError> {
    let above = if lo_open { v > lo } else { v >= lo };
    if !(v.is_finite() && above && v <= hi) {
        let l = if lo_open { "(" } else { "[" };
        return Err(DecodeError::invalid(field, format!("must be in {l}{lo}, {hi}] ({bound}), got {v}")));
    }
    Ok(())
}

/// Implements [`Message`] for message types (used by the files of [`crate::msg`]): `message!(Type)`,
/// `message!(Type, MAX_BYTES)` or `message!(Type, MAX_BYTES, validate_fn)`.
macro_rules! message {
    (request $t:ident, $max:expr) => {
        impl $crate::codec::Message for $t {
            const NAME: &'static str = stringify!($t);
            const MAX_BYTES: usize = $max;
            const REQUEST: bool = true;
            fn version(&self) -> u32 {
                self.v
            }
        }
    };
    (request $t:ident, $max:expr, $check:path) => {
        impl $crate::codec::Message for $t {
            const NAME: &'static str = stringify!($t);
            const MAX_BYTES: usize = $max;
            const REQUEST: bool = true;
            fn version(&self) -> u32 {
                self.v
            }
            fn validate(&self) -> Result<(), $crate::codec::DecodeError> {
                $check(self)
            }
        }
    };
    ($t:ident) => {
        impl $crate::codec::Message for $t {
            const NAME: &'static str = stringify!($t);
            fn version(&self) -> u32 {
                self.v
            }
        }
    };
    ($t:ident, $max:expr) => {
        impl $crate::codec::Message for $t {
            const NAME: &'static str = stringify!($t);
            const MAX_BYTES: usize = $max;
            fn version(&self) -> u32 {
                self.v
            }
        }
    };
    ($t:ident, $max:expr, $check:path) => {
        impl $crate::codec::Message for $t {
            const NAME: &'static str = stringify!($t);
            const MAX_BYTES: usize = $max;
            fn version(&self) -> u32 {
                self.v
            }
            fn validate(&self) -> Result<(), $crate::codec::DecodeError> {
                $check(self)
            }
        }
    };
}
pub(crate) use message;
