//! The feed hold: a path's set-points (one per period at full feed) passed to the loop at
//! a rate r ∈ [0, 1], so that a pause decelerates *along the path* and a resume picks up
//! where it stopped — the set-points are interpolated, never skipped.
//!
//! # Math
//! With the path position x = k + u (set-point k, fraction u ∈ [0, 1)), each cycle
//! x ← x + r and the reference is θ_ref = P(x) = θₖ + u (θₖ₊₁ − θₖ), the feed-forward
//! θ̇_ff = r (P(x + λ + ½) − P(x + λ − ½))/Δt, the path's velocity λ set-points ahead
//! ([`LEAD_SAMPLES`]).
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

/// Set-points read ahead of the reference (for the feed-forward's look-ahead).
const AHEAD: usize = 4;

/// The feed hold of one path.
#[derive(Debug, Clone)]
pub struct FeedHold {
    /// pts[0] is set-point k (the one the reference has passed), then k+1, …
    pts: std::collections::VecDeque<[f64; AXES]>,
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
        Self {
            pts: std::collections::VecDeque::with_capacity(AHEAD + 1),
            u: 0.0,
            rate: 1.0,
            target: 1.0,
            passed: 0,
            ended: false,
            dt,
            accel,
        }
    }

    /// Starts a new path at full feed (in place: the control loop does not allocate).
    pub fn reset(&mut self) {
        self.pts.clear();
        self.u = 0.0;
        self.rate = 1.0;
        self.target = 1.0;
        self.passed = 0;
        self.ended = false;
    }

    /// Pause (`0`) or run (`1`); values in between slow the path down.
    pub fn set_target(&mut self, r: f64) {
        self.target = r.clamp(0.0, 1.0);
    }

    /// At rest with a pause requested.
    pub fn held(&self) -> bool {
        self.target == 0.0 && self.rate == 0.0
    }

    /// The last set-point reached (the path's end once it is done).
    pub fn last(&self) -> Option<[f64; AXES]> {
        self.pts.front().copied()
    }

    /// Set-points passed so far (the path's progress).
    pub fn passed(&self) -> u64 {
        self.passed
    }

    fn fill(&mut self, pull: &mut impl FnMut() -> Result<[f64; AXES], bool>) {
        while self.pts.len() < AHEAD + 1 && !self.ended {
            match pull() {
                Ok(q) => self.pts.push_back(q),
                Err(e) => {
                    self.ended |= e;
                    break;
                }
            }
        }
    }

    /// The path at position k + x (x ≥ 0 from the current set-point), piecewise linear,
    /// held at the last set-point read.
    fn at(&self, x: f64) -> [f64; AXES] {
        let n = self.pts.len();
        if n == 0 {
            return [0.0; AXES];
        }
        let x = x.clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n - 1);
        let f = x - i as f64;
        let a = self.pts[i];
        if i + 1 >= n || f == 0.0 {
            return a;
        }
        let b = self.pts[i + 1];
        std::array::from_fn(|j| a[j] + f * (b[j] - a[j]))
    }

    /// One cycle. `pull` gives the next set-point of the path, `Err(true)` when the path
    /// has ended, `Err(false)` when the next one has not arrived yet.
    pub fn step(&mut self, mut pull: impl FnMut() -> Result<[f64; AXES], bool>) -> FeedStep {
        if self.pts.is_empty() {
            self.fill(&mut pull);
            if self.pts.is_empty() {
                return if self.ended { FeedStep::Done } else { FeedStep::Starved };
            }
            self.passed = 1;
            self.u = 0.0;
            let q = self.at(0.0);
            return FeedStep::Setpoint(q, self.ff());
        }
        // The feed rate follows its target, bounded by the joints' decelerations.
        let mut dv = 1.0;
        if self.pts.len() >= 2 {
            dv = self.dt / 0.3;
            for i in 0..AXES {
                let w = (self.pts[1][i] - self.pts[0][i]).abs() / self.dt;
                if w > 1e-12 {
                    dv = f64::min(dv, 0.5 * self.accel[i] / w * self.dt);
                }
            }
        }
        self.rate += (self.target - self.rate).clamp(-dv, dv);
        self.u += self.rate;
        while self.u >= 1.0 - 1e-12 {
            if self.pts.len() < 2 {
                self.fill(&mut pull);
            }
            if self.pts.len() >= 2 {
                self.pts.pop_front();
                self.passed += 1;
                self.u = (self.u - 1.0).max(0.0);
            } else {
                self.u = 0.0;
                return if self.ended { FeedStep::Done } else { FeedStep::Starved };
            }
        }
        self.fill(&mut pull);
        FeedStep::Setpoint(self.at(self.u), self.ff())
    }

    /// θ̇_ff = r (P(x + λ + ½) − P(x + λ − ½)) / Δt at path position x = k + u, with the
    /// lead λ ([`LEAD_SAMPLES`]): the path's velocity λ set-points ahead of the reference.
    fn ff(&self) -> [f64; AXES] {
        if self.pts.len() < 2 {
            return [0.0; AXES];
        }
        let x = self.u + LEAD_SAMPLES;
        let (a, b) = (self.at((x - 0.5).max(0.0)), self.at(x + 0.5));
        let span = (x + 0.5) - (x - 0.5).max(0.0);
        std::array::from_fn(|i| self.rate * (b[i] - a[i]) / (span * self.dt))
    }
}

/// The lead of the feed-forward: one period. The drives are read at the start of
/// a cycle and commanded at its end, so a velocity commanded now acts one period later.
/// Measured on the simulated RX60 at 250 mm/s, 4 m/s² (`nodes/tests/program.rs`): a lead
/// of ½ period (a forward difference) overshoots a line's end by 0.081 mm, one period
/// 0.014 mm, 1½ periods 0.010 mm on the line but 0.033 mm on an arc.
pub const LEAD_SAMPLES: f64 = 1.0;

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
                    if k < 98 {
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
                assert!((-1e-9..=1.0 + 1e-9).contains(&v), "cycle {k}: {v}");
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
