//! # zenarm-controller
//!
//! The controller core: simulated drives, axis and group state machines, the safety
//! supervisor, first-order interpolation and the fixed-rate loop (thesis chapters 5.4,
//! 6 and 7; `docs/controller.md`). Plain logic driven by the time it is handed, so it is
//! tested without a network and without waiting; the zenoh node is a thin shell around it.
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`config`] | the configuration (serde, unknown fields rejected, validated once) |
//! | [`clock`] | clocks: the process's monotonic clock and a manual one for tests |
//! | [`drive`] | the `Drive` trait, the simulated servo, joint-space `DriveSet`, gear-ratio estimation |
//! | [`group`] | axis and group states (PLCopen) |
//! | [`safety`] | safety inputs, modes, stop categories and causes |
//! | [`motion`] | motion sources: synchronised joint moves, set-point streams |
//! | [`program`] | G-code programs: parser, path planner, check |
//! | [`controller`] | the control cycle: supervision, interpolation, stops |
//! | [`rt`] | the fixed-rate loop: absolute deadlines, real-time scheduling, jitter statistics |
//! | [`sim`] | a ready simulated RX60 |
//! | [`error`] | command and configuration errors |
//! | [`feed`] | the feed hold: pause and resume along a path |

pub mod clock;
pub mod config;
pub mod controller;
pub mod drive;
pub mod error;
pub mod feed;
pub mod group;
pub mod motion;
pub mod program;
pub mod rt;
pub mod safety;
pub mod sim;

/// Number of axes the controller drives.
pub const AXES: usize = 6;
