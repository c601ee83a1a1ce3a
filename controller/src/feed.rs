//! The feed hold: a path's set-points (one per period at full feed) passed to the loop at
//! a rate r ∈ [0, 1], so that a pause decelerates *along the path* and a resume picks up
//! where it stopped — the set-points are interpolated, never skipped.
//!
//! # Math
//! With the path position p = k + u (set-point k, fraction u ∈ [0, 1)), each cycle
//! p ← p + r and the reference is θ_ref = θₖ + u (θₖ₊₁ − θₖ), θ̇_ff = r (θₖ₊₁ − θₖ)/Δt.
//! r follows its target (0: pause, 1: run) at a rate bounded so that no joint decelerates
//! faster than half its acceleration limit: |ṙ| ≤ minᵢ (aᵢ/2) / |θ̇ᵢ(r = 1)|, and at most
//! over 0.3 s from full feed.

use crate::AXES;

/// What the loop does this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FeedStep {
    /// Follow this reference with this feed-forward.
    Setpoint([f64; AXES], [f64; AXES]),
    /// The next set-point has not arrived: the look-ahead ran dry.
    Starved,
    /// Nothing left: the path is done (its last set-point was given).
    Done,
}

/// The feed hold of one path.
#[derive(Debug, Clone)]
pub struct FeedHold {
    cur: Option<[f64; AXES]>,
    next: Option<[f64; AXES]>,
    u: f64,
    rate: f64,
    target: f64,
    passed: u64,
    /// The path said it has no more set-points.
    ended: bool,
    dt: f64,
    accel: [f64; AXES],
}

impl FeedHold {
    /// A hold for a loop of period `dt` (s) and joint accelerations `accel` (rad/s²).
    pub fn new(dt: f64, accel: [f64; AXES]) -> Self {
        Self { cur: None, next: None, u: 0.0, rate: 1.0, target: 1.0, passed: 0, ended: false, dt, accel }
    }

    /// Starts a new path at full feed.
    pub fn reset(&mut self) {
        *self = Self::new(self.dt, self.accel);
    }

    /// Pause (`0`) or run (`1`); values in between slow the path down.
    pub fn set_target(&mut self, r: f64) {
        self.target = r.clamp(0.0, 1.0);
    }

    /// The feed rate now.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// At rest with a pause requested.
    pub fn held(&self) -> bool {
        self.target == 0.0 && self.rate == 0.0
    }

    /// Set-points passed so far (the path's progress).
    pub fn passed(&self) -> u64 {
        self.passed
    }

    /// One cycle. `pull` gives the next set-point of the path, `Err(true)` when the path
    /// has ended, `Err(false)` when the next one has not arrived yet.
    pub fn step(&mut self, pull: impl FnMut() -> Result<[f64; AXES], bool>) -> FeedStep {
        let (r, ended) = self.step_inner(pull);
        self.ended = ended;
        r
    }

    fn step_inner(&mut self, mut pull: impl FnMut() -> Result<[f64; AXES], bool>) -> (FeedStep, bool) {
        let mut ended = self.ended;
        let mut fetch = |ended: &mut bool| {
            if *ended {
                return None; // the end is final: nothing is pulled after it
            }
            match pull() {
                Ok(q) => Some(q),
                Err(e) => {
                    *ended |= e;
                    None
                }
            }
        };
        let Some(mut cur) = self.cur else {
            match fetch(&mut ended) {
                Some(q) => {
                    self.cur = Some(q);
                    self.passed = 1;
                    self.next = fetch(&mut ended);
                    return (FeedStep::Setpoint(q, self.ff(q)), ended);
                }
                None if ended => return (FeedStep::Done, ended),
                None => return (FeedStep::Starved, ended),
            }
        };
        // The feed rate follows its target, bounded by the joints' decelerations.
        let dv = match self.next {
            Some(n) => {
                let mut lim = self.dt / 0.3;
                for i in 0..AXES {
                    let w = (n[i] - cur[i]).abs() / self.dt;
                    if w > 1e-12 {
                        lim = lim.min(0.5 * self.accel[i] / w * self.dt);
                    }
                }
                lim
            }
            None => 1.0,
        };
        self.rate += (self.target - self.rate).clamp(-dv, dv);
        self.u += self.rate;
        while self.u >= 1.0 - 1e-12 {
            let n = match self.next.take() {
                Some(n) => Some(n),
                None => fetch(&mut ended),
            };
            match n {
                Some(n) => {
                    cur = n;
                    self.cur = Some(n);
                    self.passed += 1;
                    self.u = (self.u - 1.0).max(0.0);
                }
                None => {
                    self.u = 0.0;
                    return (if ended { FeedStep::Done } else { FeedStep::Starved }, ended);
                }
            }
        }
        if self.next.is_none() {
            self.next = fetch(&mut ended);
        }
        match self.next {
            Some(n) => {
                let q = std::array::from_fn(|i| cur[i] + self.u * (n[i] - cur[i]));
                (FeedStep::Setpoint(q, self.ff(cur)), ended)
            }
            // The last set-point (or the next one is late): hold it.
            None => (FeedStep::Setpoint(cur, [0.0; AXES]), ended),
        }
    }

    fn ff(&self, cur: [f64; AXES]) -> [f64; AXES] {
        match self.next {
            Some(n) => std::array::from_fn(|i| self.rate * (n[i] - cur[i]) / self.dt),
            None => [0.0; AXES],
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    fn path(n: usize) -> Vec<[f64; AXES]> {
        (0..n).map(|k| [k as f64 * 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]).collect()
    }

    /// Pulls from `pts`; after them, the end is signalled once (as the pipe does), then
    /// nothing arrives.
    fn run(f: &mut FeedHold, pts: &[[f64; AXES]], at: &mut usize, ended: bool) -> FeedStep {
        f.step(|| {
            if *at < pts.len() {
                *at += 1;
                Ok(pts[*at - 1])
            } else if ended && *at == pts.len() {
                *at += 1;
                Err(true)
            } else {
                Err(false)
            }
        })
    }

    #[test]
    fn at_full_feed_every_setpoint_is_passed_once_per_cycle() {
        let pts = path(100);
        let mut f = FeedHold::new(1e-3, [10.0; AXES]);
        let mut at = 0;
        for k in 0..100 {
            match run(&mut f, &pts, &mut at, true) {
                FeedStep::Setpoint(q, ff) => {
                    assert!((q[0] - k as f64 * 1e-3).abs() < 1e-12, "cycle {k}: {}", q[0]);
                    if k < 99 {
                        assert!((ff[0] - 1.0).abs() < 1e-9, "{}", ff[0]);
                    }
                }
                s => panic!("cycle {k}: {s:?}"),
            }
        }
        assert_eq!(run(&mut f, &pts, &mut at, true), FeedStep::Done);
        assert_eq!(f.passed(), 100);
    }

    #[test]
    fn a_pause_decelerates_along_the_path_and_a_resume_continues_without_a_jump() {
        let pts = path(5000);
        let accel = [10.0; AXES];
        let mut f = FeedHold::new(1e-3, accel);
        let mut at = 0;
        let mut last = 0.0;
        let mut v_prev = 1.0;
        let mut qs = vec![];
        for k in 0..3000 {
            if k == 500 {
                f.set_target(0.0);
            }
            if k == 1500 {
                f.set_target(1.0);
            }
            let FeedStep::Setpoint(q, _) = run(&mut f, &pts, &mut at, false) else { panic!("cycle {k}") };
            let v = (q[0] - last) / 1e-3;
            if k > 1 {
                // Never backwards, never faster than the path, deceleration within a/2.
                assert!(v >= -1e-9 && v <= 1.0 + 1e-9, "cycle {k}: {v}");
                assert!(
                    (v - v_prev).abs() / 1e-3 <= 0.5 * accel[0] + 1e-6,
                    "cycle {k}: {} rad/s²",
                    (v - v_prev) / 1e-3
                );
            }
            // Always on the path: a value between two consecutive set-points.
            assert!(q[0] >= 0.0 && q[0] <= 5.0);
            v_prev = v;
            last = q[0];
            qs.push(q[0]);
            if k == 1400 {
                assert!(f.held(), "at rest by now");
            }
        }
        // Held still while paused.
        assert!((qs[1400] - qs[1200]).abs() < 1e-12);
        // After the resume it runs at full feed again.
        assert!((qs[2999] - qs[2998] - 1e-3).abs() < 1e-9);
    }

    #[test]
    fn a_late_setpoint_is_starvation_not_an_end() {
        let pts = path(3);
        let mut f = FeedHold::new(1e-3, [10.0; AXES]);
        let mut at = 0;
        for _ in 0..3 {
            assert!(matches!(run(&mut f, &pts, &mut at, false), FeedStep::Setpoint(..)));
        }
        assert_eq!(run(&mut f, &pts, &mut at, false), FeedStep::Starved);
        assert_eq!(run(&mut f, &pts, &mut at, true), FeedStep::Done);
    }
}
