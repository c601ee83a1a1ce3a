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
mod common;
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

pub(crate) use crate::codec::message;
pub use crate::limits::MAX_BATCH;
pub use common::VERSION;
pub(crate) use common::{is_false, number_if_present, v_default};
