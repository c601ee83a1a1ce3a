//! # zenarm-tests
//!
//! What the end-to-end tests are made of, and what `zenarm netem` runs:
//!
//! | module | what |
//! |---|---|
//! | [`netem`] | the impairment proxy (the `zenarm-netem` crate, re-exported) (delay, jitter, loss, bandwidth, reordering, outages, flapping; TCP and UDP; seeded) |
//! | [`scenarios`] | the network scenarios of `docs/network.md`: controller ↔ kinematics node and legacy client ↔ bridge over an impaired link, with their assertions |

pub use zenarm_netem as netem;
pub mod scenarios;
