//! # zenarm-wire
//!
//! The wire of zenarm: every key expression, every message and the codec, in one crate
//! at the bottom of the dependency graph (no zenoh session logic here, so the bridge and
//! the nodes share it without importing each other). `docs/protocol.md` describes it for
//! users of other languages.
//!
//! Messages are JSON (encoding `application/json`, with the message type and version
//! as the encoding's schema suffix, e.g. `application/json;zenarm.IkRequest.v1`), so a
//! Python client needs nothing beyond `eclipse-zenoh` and the standard library.
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`keys`] | key expressions under `zenarm/<robot>/…` |
//! | [`msg`] | the messages, one module per service (versioned serde structs, unknown fields rejected) |
//! | [`codec`] | bytes ↔ messages with typed errors: objects only, bounds checked, no NaN as `null` |
//! | [`auth`] | the control lease's secret and the signature of its holder's messages |
//! | [`limits`] | every bound on what a peer may ask, as named constants |

pub mod auth;
pub mod codec;
pub mod keys;
pub mod limits;
pub mod msg;

pub use codec::{DecodeError, EncodeError, Message};
