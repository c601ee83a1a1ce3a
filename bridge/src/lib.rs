//! # zenarm-bridge
//!
//! The legacy UDP bridge (`docs/bridge.md`, thesis 5.3, 8.1.5 and
//! Appendix A.1): clients written for the thesis's controller run unchanged against the new
//! one. Their datagrams become set-points on the controller's joint stream under a control
//! lease. `docs/bridge.md` describes the protocol, the conventions and the safety rules.
//!
//! # Layout (the mini-redis shape: frame / session / connection)
//! | module | what |
//! |---|---|
//! | [`frame`] | bytes ⇄ typed datagrams; the axis-5 sign and axis-6 coupling of the wire |
//! | [`session`] | the session state machine, without sockets: datagrams in, actions out |
//! | [`node`] | the UDP socket and the zenoh keys that perform the actions |

pub mod frame;
pub mod node;
pub mod session;
