//! # zenarm-client
//!
//! The client library of zenarm: what the command line, the demos, the pendant, the legacy
//! bridge and the tests share to talk to the nodes — a session from `--connect` or
//! `--zenoh-config` ([`net`]), queries with typed answers ([`ask`]), control of a robot
//! with its heartbeat and signatures ([`control`]), and the typed state ([`state`]).
//! The Python client (`clients/python/`) follows the same rules (`docs/protocol.md`).
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`net`] | zenoh configuration: peer mode, multicast scouting off, loopback by default, bounded messages |
//! | [`ask`] | one query and its typed reply or refusal |
//! | [`control`] | the control lease: acquire, heartbeat, signed commands and streams, hand-over, release |
//! | [`state`] | the newest state of a robot, and waiting for one |

pub mod ask;
pub mod control;
pub mod net;
pub mod state;

pub use ask::Refusal;
pub use control::Control;
pub use net::NetConfig;
pub use state::StateWatch;
