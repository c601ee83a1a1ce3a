//! # zenarm-bridge
//!
//! The legacy UDP bridge (`reference/legacy-udp-protocol.md`, thesis 5.3 and
//! Appendix A.1). **Not built yet** — this crate holds the place in the workspace
//! layout; its issue ("Legacy UDP bridge") is open.
//!
//! # Layout
//! Empty so far.
