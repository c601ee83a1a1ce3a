//! Path geometry: lines, arcs and helices, circles through three points, cubic splines;
//! each parameterised by its arc length fraction f ∈ [0, 1] (base frame, metres).

use nalgebra::{Rotation3, Vector3};

/// The orientation between two rotations by slerp: R(f) = R₀ · exp(f · log(R₀ᵀ R₁)).
pub fn slerp(r0: &Rotation3<f64>, r1: &Rotation3<f64>, f: f64) -> Rotation3<f64> {
    let d = r0.transpose() * r1;
    r0 * Rotation3::from_scaled_axis(d.scaled_axis() * f)
}

/// A path of the TCP's position; the orientation is interpolated separately.
#[derive(Debug, Clone)]
pub enum Geometry {
    /// p(f) = p₀ + f (p₁ − p₀).
    Line {
        /// Start.
        p0: Vector3<f64>,
        /// End.
        p1: Vector3<f64>,
    },
    /// p(f) = c + r (u cos(f φ) + v sin(f φ)) + n h f: an arc (h = 0) or a helix.
    Arc {
        /// Centre at the start's height.
        c: Vector3<f64>,
        /// Unit vector from the centre to the start.
        u: Vector3<f64>,
        /// Unit vector in the plane, 90° ahead of u in the direction of travel for φ > 0.
        v: Vector3<f64>,
        /// Unit normal (u × v).
        n: Vector3<f64>,
        /// Radius (m).
        r: f64,
        /// Swept angle (rad, signed).
        sweep: f64,
        /// Rise along n (m).
        h: f64,
    },
    /// A cubic spline through points, chord-length parameterised, with its arc-length table.
    Spline(Spline),
}

impl Geometry {
    /// Position at arc-length fraction f.
    pub fn at(&self, f: f64) -> Vector3<f64> {
        let f = f.clamp(0.0, 1.0);
        match self {
            Geometry::Line { p0, p1 } => p0 + (p1 - p0) * f,
            Geometry::Arc { c, u, v, n, r, sweep, h } => {
                let a = sweep * f;
                c + (u * a.cos() + v * a.sin()) * *r + n * (h * f)
            }
            Geometry::Spline(s) => s.at_fraction(f),
        }
    }

    /// Length (m).
    pub fn length(&self) -> f64 {
        match self {
            Geometry::Line { p0, p1 } => (p1 - p0).norm(),
            Geometry::Arc { r, sweep, h, .. } => ((r * sweep).powi(2) + h * h).sqrt(),
            Geometry::Spline(s) => s.length,
        }
    }

    /// Curvature κ (1/m) at fraction f (0 for a line).
    pub fn curvature(&self, f: f64) -> f64 {
        match self {
            Geometry::Line { .. } => 0.0,
            Geometry::Arc { r, sweep, h, .. } => {
                // Helix: κ = r / (r² + p²) with pitch p = h / φ per radian.
                let p = if sweep.abs() > 0.0 { h / sweep } else { 0.0 };
                r / (r * r + p * p)
            }
            Geometry::Spline(s) => s.curvature_at_fraction(f),
        }
    }

    /// An arc from `start` around `centre` in the plane (u axis, v axis) of unit vectors
    /// `eu`, `ev` (so that positive angles turn from eu towards ev), sweeping `sweep`
    /// and rising `h` along eu × ev.
    pub fn arc(
        start: Vector3<f64>,
        centre: Vector3<f64>,
        eu: Vector3<f64>,
        ev: Vector3<f64>,
        sweep: f64,
        h: f64,
    ) -> Self {
        let n = eu.cross(&ev);
        let d = start - centre;
        let d = d - n * d.dot(&n);
        let r = d.norm();
        let u = if r > 0.0 { d / r } else { eu };
        let v = n.cross(&u);
        Geometry::Arc { c: start - u * r, u, v, n, r, sweep, h }
    }

    /// The circle through `s`, `via`, `e` (in that order); `None` when they are collinear.
    ///
    /// # Math
    /// With a = via − s, b = e − s and m = a × b: centre = s + (|a|² b − |b|² a) × m / (2|m|²)
    /// (the circumcentre); travel is positive about m/|m|.
    pub fn circle_through(s: Vector3<f64>, via: Vector3<f64>, e: Vector3<f64>) -> Option<Self> {
        let (a, b) = (via - s, e - s);
        let m = a.cross(&b);
        let mm = m.norm_squared();
        if mm < 1e-18 * (a.norm_squared() * b.norm_squared()).max(1e-30) || mm < 1e-24 {
            return None;
        }
        let c = s + (b * a.norm_squared() - a * b.norm_squared()).cross(&m) / (2.0 * mm);
        let n = m / mm.sqrt();
        let r = (s - c).norm();
        let u = (s - c) / r;
        let v = n.cross(&u);
        let de = e - c;
        let mut sweep = de.dot(&v).atan2(de.dot(&u));
        if sweep <= 0.0 {
            sweep += std::f64::consts::TAU;
        }
        Some(Geometry::Arc { c, u, v, n, r, sweep, h: 0.0 })
    }
}

/// A spline boundary condition in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum End {
    /// S'' = 0.
    Natural,
    /// S' = the unit tangent.
    Tangent(Vector3<f64>),
}

/// Solves the tridiagonal system sub[i]·x[i−1] + diag[i]·x[i] + sup[i]·x[i+1] = rhs[i]
/// in place (the solution replaces `rhs`) in O(n), by the Thomas algorithm — Gaussian
/// elimination without pivoting, stable for the diagonally dominant spline system
/// (Golub & Van Loan, *Matrix Computations*, 4th ed., §4.3.6). `work` holds n values.
/// `None` when a pivot vanishes or the result is not finite.
///
/// # Example
/// ```
/// use zenarm_controller::program::path::solve_tridiagonal;
/// // [2 1 0; 1 2 1; 0 1 2] x = [4 8 8]  ⇒  x = [1 2 3]
/// let mut x = vec![4.0, 8.0, 8.0];
/// let mut w = vec![0.0; 3];
/// solve_tridiagonal(&[0.0, 1.0, 1.0], &[2.0, 2.0, 2.0], &[1.0, 1.0, 0.0], &mut x, &mut w).unwrap();
/// assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12 && (x[2] - 3.0).abs() < 1e-12);
/// ```
pub fn solve_tridiagonal(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &mut [f64], work: &mut [f64]) -> Option<()> {
    let n = rhs.len();
    if n == 0 || sub.len() < n || diag.len() < n || sup.len() < n || work.len() < n {
        return None;
    }
    // Forward sweep: c'ᵢ = cᵢ / (bᵢ − aᵢ c'ᵢ₋₁), d'ᵢ = (dᵢ − aᵢ d'ᵢ₋₁) / (bᵢ − aᵢ c'ᵢ₋₁).
    let mut prev_c = 0.0;
    let mut prev_d = 0.0;
    for i in 0..n {
        let pivot = diag[i] - sub[i] * prev_c;
        if pivot.abs() < 1e-300 {
            return None;
        }
        let c = sup[i] / pivot;
        let d = (rhs[i] - sub[i] * prev_d) / pivot;
        work[i] = c;
        rhs[i] = d;
        prev_c = c;
        prev_d = d;
    }
    // Back substitution: xᵢ = d'ᵢ − c'ᵢ xᵢ₊₁.
    for i in (0..n.saturating_sub(1)).rev() {
        rhs[i] -= work[i] * rhs[i + 1];
    }
    rhs.iter().all(|x| x.is_finite()).then_some(())
}

/// An interpolating cubic spline S(t) through points at chord-length parameters tᵢ, with
/// a table t ↔ arc length for sampling by distance.
#[derive(Debug, Clone)]
pub struct Spline {
    t: Vec<f64>,
    p: Vec<Vector3<f64>>,
    /// Second derivatives at the knots (per axis).
    m: Vec<Vector3<f64>>,
    /// (t, arc length) table.
    table: Vec<(f64, f64)>,
    /// Total arc length (m).
    pub length: f64,
}

impl Spline {
    /// Fits the spline; `None` with fewer than two distinct points.
    ///
    /// # Math
    /// Per axis, on each piece [tᵢ, tᵢ₊₁] of length hᵢ, the cubic with knot values pᵢ and
    /// second derivatives Mᵢ; continuity of S' gives the tridiagonal system
    /// hᵢ₋₁ Mᵢ₋₁ + 2(hᵢ₋₁ + hᵢ) Mᵢ + hᵢ Mᵢ₊₁ = 6((pᵢ₊₁ − pᵢ)/hᵢ − (pᵢ − pᵢ₋₁)/hᵢ₋₁); the ends
    /// give M₀ = 0 (natural) or 2h₀M₀ + h₀M₁ = 6((p₁ − p₀)/h₀ − d₀) (clamped to d₀), and
    /// likewise at the last knot.
    pub fn fit(points: &[Vector3<f64>], start: End, end: End) -> Option<Self> {
        let mut p: Vec<Vector3<f64>> = Vec::with_capacity(points.len());
        for q in points {
            if p.last().is_none_or(|l: &Vector3<f64>| (q - l).norm() > 1e-9) {
                p.push(*q);
            }
        }
        let n = p.len();
        if n < 2 {
            return None;
        }
        let mut t = vec![0.0; n];
        for i in 1..n {
            t[i] = t[i - 1] + (p[i] - p[i - 1]).norm();
        }
        let h: Vec<f64> = (0..n - 1).map(|i| t[i + 1] - t[i]).collect();
        let k = n - 1;
        // The tridiagonal matrix (the same for the three axes): sub-, main and
        // super-diagonal; row 0 and row k are the end conditions.
        let (mut sub, mut diag, mut sup) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for i in 1..k {
            sub[i] = h[i - 1];
            diag[i] = 2.0 * (h[i - 1] + h[i]);
            sup[i] = h[i];
        }
        match start {
            End::Natural => diag[0] = 1.0,
            End::Tangent(_) => {
                diag[0] = 2.0 * h[0];
                sup[0] = h[0];
            }
        }
        match end {
            End::Natural => diag[k] = 1.0,
            End::Tangent(_) => {
                sub[k] = h[k - 1];
                diag[k] = 2.0 * h[k - 1];
            }
        }
        let mut m = vec![Vector3::zeros(); n];
        let mut rhs = vec![0.0; n];
        let mut work = vec![0.0; n];
        for axis in 0..3 {
            for i in 1..k {
                rhs[i] = 6.0 * ((p[i + 1][axis] - p[i][axis]) / h[i] - (p[i][axis] - p[i - 1][axis]) / h[i - 1]);
            }
            rhs[0] = match start {
                End::Natural => 0.0,
                End::Tangent(d) => 6.0 * ((p[1][axis] - p[0][axis]) / h[0] - d[axis]),
            };
            rhs[k] = match end {
                End::Natural => 0.0,
                End::Tangent(d) => 6.0 * (d[axis] - (p[k][axis] - p[k - 1][axis]) / h[k - 1]),
            };
            solve_tridiagonal(&sub, &diag, &sup, &mut rhs, &mut work)?;
            for i in 0..n {
                m[i][axis] = rhs[i];
            }
        }
        let mut s = Self { t, p, m, table: Vec::new(), length: 0.0 };
        // Arc length by the midpoint rule on 64 sub-intervals per piece.
        let mut table = vec![(0.0, 0.0)];
        let mut len = 0.0;
        let mut prev = s.eval(0.0).0;
        for i in 0..n - 1 {
            for k in 1..=64 {
                let tt = s.t[i] + h[i] * k as f64 / 64.0;
                let q = s.eval(tt).0;
                len += (q - prev).norm();
                prev = q;
                table.push((tt, len));
            }
        }
        s.table = table;
        s.length = len;
        Some(s)
    }

    /// S(t), S'(t), S''(t).
    pub fn eval(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let n = self.t.len();
        let t = t.clamp(self.t[0], self.t[n - 1]);
        let i = match self.t.binary_search_by(|x| x.total_cmp(&t)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let h = self.t[i + 1] - self.t[i];
        let (a, b) = (self.t[i + 1] - t, t - self.t[i]);
        let (m0, m1, p0, p1) = (self.m[i], self.m[i + 1], self.p[i], self.p[i + 1]);
        let pos = m0 * (a * a * a / (6.0 * h))
            + m1 * (b * b * b / (6.0 * h))
            + (p0 / h - m0 * (h / 6.0)) * a
            + (p1 / h - m1 * (h / 6.0)) * b;
        let d1 = -m0 * (a * a / (2.0 * h)) + m1 * (b * b / (2.0 * h)) + (p1 - p0) / h - (m1 - m0) * (h / 6.0);
        let d2 = m0 * (a / h) + m1 * (b / h);
        (pos, d1, d2)
    }

    fn t_at_fraction(&self, f: f64) -> f64 {
        let s = f.clamp(0.0, 1.0) * self.length;
        let k = self.table.partition_point(|x| x.1 < s);
        if k == 0 {
            return self.table[0].0;
        }
        if k >= self.table.len() {
            return self.table[self.table.len() - 1].0;
        }
        let (a, b) = (self.table[k - 1], self.table[k]);
        let w = if b.1 > a.1 { (s - a.1) / (b.1 - a.1) } else { 0.0 };
        a.0 + w * (b.0 - a.0)
    }

    /// Position at arc-length fraction f.
    pub fn at_fraction(&self, f: f64) -> Vector3<f64> {
        self.eval(self.t_at_fraction(f)).0
    }

    /// Curvature |S' × S''| / |S'|³ at arc-length fraction f.
    pub fn curvature_at_fraction(&self, f: f64) -> f64 {
        let (_, d1, d2) = self.eval(self.t_at_fraction(f));
        let s = d1.norm();
        if s < 1e-12 { 0.0 } else { d1.cross(&d2).norm() / (s * s * s) }
    }
}
