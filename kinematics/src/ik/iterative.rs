//! The iterative solver (damped least squares) — written next.
