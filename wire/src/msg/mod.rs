//! The messages, one file per service. Every message carries `v` (its version); unknown
//! fields are rejected; units are metres, radians and seconds unless a field name says
//! otherwise.
//!
//! | module | key | messages |
//! |---|---|---|
//! | [`pose`] | — | [`PoseMsg`] |
//! | [`kin`] | `kin/<solver>/{fk,ik,ik_batch}` | FK, IK and batch requests and replies, [`ErrorReply`] |
//! | [`lease`] | `cmd/lease` | [`LeaseRequest`], [`LeaseReply`] |
//! | [`command`] | `cmd/<verb>` | one request type per verb, the typed [`Command`], [`CommandReply`] |
//! | [`state`] | `state` | [`StateMsg`]: group, axes, joints, safety, stops, pipeline |
//! | [`stream`] | `stream/joints`, `stream/pose`, `teleop/twist` | set-points and twists |
//! | [`safety`] | `io/safety`, `io/sim` | [`SafetyIoMsg`] |
//! | [`program`] | `cmd/program`, `program` | program requests, replies and status |
//! | [`events`] | `events`, `bridge/udp/status` | [`EventMsg`], [`BridgeStatusMsg`] |

pub mod command;
pub mod events;
pub mod kin;
pub mod lease;
pub mod pose;
pub mod program;
pub mod safety;
pub mod state;
pub mod stream;

pub use command::*;
pub use events::*;
pub use kin::*;
pub use lease::*;
pub use pose::*;
pub use program::*;
pub use safety::*;
pub use state::*;
pub use stream::*;

/// The version of every message defined here (2: lease ids and signatures, typed state).
pub const VERSION: u32 = 2;

pub use crate::limits::MAX_BATCH;

pub(crate) fn v_default() -> u32 {
    VERSION
}

/// For `skip_serializing_if`: a flag left out when it is not set.
#[allow(clippy::trivially_copy_pass_by_ref)] // serde passes a reference
pub(crate) fn is_false(b: &bool) -> bool {
    !*b
}

/// An optional number which, when present, must be a number: `null` is refused. serde_json
/// writes a NaN or an infinity as `null`; read as "not given", a NaN speed would move the
/// robot at the default speed. Fields using it are left out when `None`.
pub(crate) fn number_if_present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    <f64 as serde::Deserialize>::deserialize(d).map(Some)
}

/// Implements [`crate::Message`] for message types: `message!(Type)`,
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
