//! Placeholder; the FK benchmark is written next.
fn main() {}
