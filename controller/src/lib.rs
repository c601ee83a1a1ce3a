//! # zenarm-controller
//!
//! The controller core: simulated drives, axis and group state machines, the
//! safety supervisor, first-order interpolation and the fixed-rate loop
//! (thesis chapters 5.4, 6, 7). **Not built yet** — this crate holds the place in
//! the workspace layout; its issue ("Controller core") is open.
//!
//! # Layout
//! Empty so far.
