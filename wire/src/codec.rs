//! Bytes ↔ messages. Decoding never panics: a payload is too large, malformed (with the
//! parser's line and column), of the wrong version, or decoded.

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::msg::VERSION;

/// Largest payload accepted (bytes): a full [`crate::msg::MAX_BATCH`] batch fits.
pub const MAX_MESSAGE_BYTES: usize = 4 * 1024 * 1024;

/// A message type of the wire.
pub trait Message: Serialize + DeserializeOwned {
    /// Its name, as in the encoding suffix.
    const NAME: &'static str;
    /// The version it carries.
    fn version(&self) -> u32;
}

/// Why a payload was refused.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The payload exceeds [`MAX_MESSAGE_BYTES`].
    #[error("payload of {len} bytes exceeds the limit of {max}")]
    TooLarge {
        /// Its length.
        len: usize,
        /// The limit.
        max: usize,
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

/// The encoding a message of type `M` declares: `application/json;zenarm.<Name>.v<version>`.
///
/// # Example
/// ```
/// use zenarm_wire::{codec::encoding_of, msg::IkRequest};
/// assert_eq!(encoding_of::<IkRequest>(), "application/json;zenarm.IkRequest.v1");
/// ```
pub fn encoding_of<M: Message>() -> String {
    format!("application/json;zenarm.{}.v{VERSION}", M::NAME)
}

/// Encodes a message as JSON bytes.
///
/// Non-finite floats have no JSON form; serde_json writes them as `null`, which the
/// decoder then refuses — in a list, in a required field, and in an optional number, which
/// is left out when absent and may not be `null` when present (a NaN never travels as a
/// number, nor as "not given").
pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    serde_json::to_vec(m).unwrap_or_else(|e| format!("{{\"encode_error\":\"{e}\"}}").into_bytes())
}

/// Decodes a message, checking size and version.
///
/// # Example
/// ```
/// use zenarm_wire::{codec::{decode, DecodeError}, msg::FkRequest};
/// let r: FkRequest = decode(br#"{"v":1,"joints":[0,0,0,0,0,0]}"#).unwrap();
/// assert_eq!(r.joints.len(), 6);
/// assert!(matches!(decode::<FkRequest>(b"{\"v\":1,\"joints\":[0,"), Err(DecodeError::Malformed { .. })));
/// assert!(matches!(decode::<FkRequest>(br#"{"v":9,"joints":[]}"#), Err(DecodeError::WrongVersion { got: 9, .. })));
/// let e = decode::<FkRequest>(br#"{"v":1,"joints":[],"speed":3}"#).unwrap_err();
/// assert!(e.to_string().contains("speed"));
/// ```
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(DecodeError::TooLarge { len: bytes.len(), max: MAX_MESSAGE_BYTES });
    }
    let m: M = serde_json::from_slice(bytes).map_err(|e| DecodeError::Malformed {
        message: e.to_string(),
        line: e.line(),
        column: e.column(),
    })?;
    if m.version() != VERSION {
        return Err(DecodeError::WrongVersion { got: m.version(), expected: VERSION });
    }
    Ok(m)
}
