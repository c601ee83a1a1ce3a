//! Motion sources: the reference θ_ref (and feed-forward θ̇_ff) of each cycle.

use crate::AXES;

/// Longest planned motion (s): a joint move, a line, a program. Slower asks are refused,
/// never run at another speed.
pub const MAX_MOTION_S: f64 = 600.0;

/// Smallest speed fraction of a joint move (of the joint speeds).
pub const MIN_SPEED_FRACTION: f64 = 0.001;

/// A synchronised point-to-point joint move: every joint follows the same trapezoidal
/// profile s(t) ∈ [0, 1] scaled by its own distance, so all arrive together.
///
/// # Math
/// θ_ref(t) = θ₀ + s(t) Δθ, θ̇_ff = ṡ(t) Δθ, with ṡ ≤ ṡ_max = minᵢ vᵢ/|Δθᵢ| and
/// s̈ ≤ s̈_max = minᵢ aᵢ/|Δθᵢ|: accelerate for t_a = ṡ_max/s̈_max, cruise, decelerate
/// (a triangle when the move is too short to reach ṡ_max).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMove {
    start: [f64; AXES],
    delta: [f64; AXES],
    t0_ns: u64,
    ta: f64,
    tc: f64,
    sv: f64,
    sa: f64,
}

impl JointMove {
    /// Plans a move from `start` to `target` under speed limits `v` and accelerations `a`.
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::motion::JointMove;
    /// let m = JointMove::plan([0.0; 6], [1.0, 0.5, 0.0, 0.0, 0.0, 0.0], [1.0; 6], [2.0; 6], 0);
    /// assert!((m.duration() - 1.5).abs() < 1e-12); // 0.5 s up, 0.5 s cruise, 0.5 s down
    /// let (q, v) = m.sample(m.duration_ns());
    /// assert!((q[0] - 1.0).abs() < 1e-12 && (q[1] - 0.5).abs() < 1e-12 && v[0].abs() < 1e-12);
    /// ```
    pub fn plan(start: [f64; AXES], target: [f64; AXES], v: [f64; AXES], a: [f64; AXES], t0_ns: u64) -> Self {
        let mut delta = [0.0; AXES];
        let (mut sv, mut sa) = (f64::INFINITY, f64::INFINITY);
        for i in 0..AXES {
            delta[i] = target[i] - start[i];
            let d = delta[i].abs();
            if d > 1e-12 {
                sv = sv.min(v[i] / d);
                sa = sa.min(a[i] / d);
            }
        }
        if !sv.is_finite() {
            return Self { start, delta, t0_ns, ta: 0.0, tc: 0.0, sv: 1.0, sa: 1.0 };
        }
        // Distance covered by accelerating to sv and back: sv²/sa. More than 1 → triangle.
        let (ta, tc, sv) = if sv * sv / sa >= 1.0 {
            let ta = (1.0 / sa).sqrt();
            (ta, 0.0, sa * ta)
        } else {
            let ta = sv / sa;
            (ta, (1.0 - sv * ta) / sv, sv)
        };
        Self { start, delta, t0_ns, ta, tc, sv, sa }
    }

    /// [`JointMove::plan`], slowed as a whole until the TCP stays under `cap` (m/s): speeds
    /// × s and accelerations × s² give the same path in time scaled by 1/s, and the TCP
    /// speed (from `tcp`, the TCP position of joints, on 200 samples) scales by s.
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::motion::JointMove;
    /// // One joint turning a 0.5 m lever at up to 2 rad/s: 1 m/s at the TCP, capped at 0.25.
    /// let tcp = |q: &[f64; 6]| nalgebra::Vector3::new(0.5 * q[0].cos(), 0.5 * q[0].sin(), 0.0);
    /// let m = JointMove::plan_capped([0.0; 6], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [2.0; 6], [20.0; 6], 0, 0.25, tcp);
    /// let peak = (0..1000).map(|k| m.sample(k * m.duration_ns() / 1000).1[0].abs() * 0.5).fold(0.0, f64::max);
    /// assert!(peak <= 0.25 + 1e-9 && peak > 0.2, "{peak}");
    /// ```
    pub fn plan_capped(
        start: [f64; AXES],
        target: [f64; AXES],
        v: [f64; AXES],
        a: [f64; AXES],
        t0_ns: u64,
        cap: f64,
        tcp: impl Fn(&[f64; AXES]) -> nalgebra::Vector3<f64>,
    ) -> Self {
        let mut scale = 1.0;
        let mut m = Self::plan(start, target, v, a, t0_ns);
        for _ in 0..4 {
            let n = 200;
            let d = m.duration();
            let mut prev = tcp(&start);
            let mut peak: f64 = 0.0;
            for k in 1..=n {
                let t = d * k as f64 / n as f64;
                let (q, _) = m.sample(t0_ns + (t * 1e9) as u64);
                let x = tcp(&q);
                peak = peak.max((x - prev).norm() / (d / n as f64));
                prev = x;
            }
            if peak.is_nan() || peak <= cap {
                break;
            }
            scale *= 0.98 * cap / peak;
            m = Self::plan(start, target, v.map(|x| x * scale), a.map(|x| x * scale * scale), t0_ns);
        }
        m
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        2.0 * self.ta + self.tc
    }

    /// When the move ends (ns, rounded up; saturating — a move of [`MAX_MOTION_S`] at most
    /// is accepted, so it never saturates in use).
    pub fn duration_ns(&self) -> u64 {
        ((self.duration() * 1e9).ceil() as u64).saturating_add(self.t0_ns)
    }

    /// The target.
    pub fn target(&self) -> [f64; AXES] {
        let mut t = self.start;
        for (x, d) in t.iter_mut().zip(&self.delta) {
            *x += d;
        }
        t
    }

    /// Reference and feed-forward velocity at `now_ns`.
    pub fn sample(&self, now_ns: u64) -> ([f64; AXES], [f64; AXES]) {
        let t = now_ns.saturating_sub(self.t0_ns) as f64 * 1e-9;
        let (ta, tc, sv, sa) = (self.ta, self.tc, self.sv, self.sa);
        let (s, ds) = if t <= 0.0 {
            (0.0, 0.0)
        } else if t < ta {
            (0.5 * sa * t * t, sa * t)
        } else if t < ta + tc {
            (0.5 * sv * ta + sv * (t - ta), sv)
        } else if t < 2.0 * ta + tc {
            let r = 2.0 * ta + tc - t;
            (1.0 - 0.5 * sa * r * r, sa * r)
        } else {
            (1.0, 0.0)
        };
        let mut q = self.start;
        let mut v = [0.0; AXES];
        for i in 0..AXES {
            q[i] += s * self.delta[i];
            v[i] = ds * self.delta[i];
        }
        (q, v)
    }
}

/// Who feeds a set-point stream (each has its own watchdog and stop cause).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SetpointSource {
    /// The client holding control (joint or Cartesian stream, legacy bridge).
    Client,
    /// The controller's own IK pipeline (Cartesian motions solved ahead of time).
    IkPipeline,
}
