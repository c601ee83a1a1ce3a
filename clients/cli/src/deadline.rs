//! Waits and deadlines bounded whatever number they are given.

/// `secs` seconds for a deadline or a wait, where the number may come from a file, a reply or
/// a user: beyond a year (or not finite) it is a year — `Instant + Duration` would panic on
/// an overflow, and `Duration::from_secs_f64` on a NaN.
pub(crate) fn bounded_secs(secs: f64) -> std::time::Duration {
    const YEAR_S: f64 = 365.0 * 86_400.0;
    if secs.is_nan() || secs >= YEAR_S {
        std::time::Duration::from_secs_f64(YEAR_S)
    } else {
        std::time::Duration::from_secs_f64(secs.max(0.0))
    }
}
