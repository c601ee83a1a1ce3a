//! # zenarm-tests
//!
//! End-to-end tests that cross crate and process boundaries (they run the
//! `zenarm` binary as a user would). The tests live in `tests/tests/`.
//!
//! # Layout
//! - `tests/cli.rs`: the command line, from the README's main command onwards.
