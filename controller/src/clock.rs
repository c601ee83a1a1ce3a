//! Time: the controller logic never reads a clock itself; it is handed the time.

/// A monotonic clock in nanoseconds.
pub trait Clock {
    /// Nanoseconds since an arbitrary fixed origin.
    fn now_ns(&self) -> u64;
}

/// The process's monotonic clock.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    origin: std::time::Instant,
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self { origin: std::time::Instant::now() }
    }
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        self.origin.elapsed().as_nanos() as u64
    }
}

/// A clock that only moves when told to — for deterministic tests.
///
/// # Example
/// ```
/// use zenarm_controller::clock::{Clock, ManualClock};
/// let c = ManualClock::default();
/// c.advance_ns(1_000_000);
/// assert_eq!(c.now_ns(), 1_000_000);
/// ```
#[derive(Debug, Default)]
pub struct ManualClock {
    t: std::cell::Cell<u64>,
}

impl ManualClock {
    /// Moves the clock forward.
    pub fn advance_ns(&self, dt: u64) {
        self.t.set(self.t.get() + dt);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.t.get()
    }
}
