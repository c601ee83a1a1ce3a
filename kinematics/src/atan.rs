//! The two-argument arctangent of the closed forms, θ = atan2(y, x), written out: the
//! profile of the RX60 closed form (`docs/performance.md`, "Where the time goes") found
//! the C library's `atan2` — 21 calls a solve, about 140 instructions each — at 16 % of the
//! solve. This one is about a third of that, within 2 ulp of the library's on every input
//! (the tests below; the library's is correctly rounded), with the library's own answer
//! for the rare inputs (a zero, an infinity, a NaN, magnitudes beyond 1e±300).
//!
//! **The method.** With t = min(|x|, |y|) / max(|x|, |y|) ∈ (0, 1]:
//!
//! 1. atan2 follows from atan t by the octant: π/2 − atan t if |y| > |x|, then π − (that)
//!    if x < 0, with the sign of y;
//! 2. atan t = atan c + atan u, u = (t − c)/(1 + c t) (the addition theorem of the tangent,
//!    exact for any c), with the centre c ∈ {0, ½, 1} nearest t in angle (borders at the
//!    half-angles: tan(½ atan ½) = √5 − 2 and tan(½ (atan ½ + π/4)) ≈ 0.7208), so that
//!    |u| ≤ √5 − 2 ≈ 0.236. The centres are powers of two or zero, so c d and c n are
//!    exact and so is n − d for c = 1 (Sterbenz: n ≥ d/2 there): the reduction adds no
//!    error but the two roundings of u. Written as u = (n − c d)/(d + c n) with t = n/d,
//!    it costs the one division that t itself would;
//! 3. atan u = u + u z g(z), z = u², where g(z) = (atan √z / √z − 1)/z = −1/3 + z/5 − …
//!    is replaced by its degree-7 Chebyshev interpolant on [0, (√5 − 2)²] (fitted in
//!    60-digit arithmetic with mpmath's `chebyfit`; |error| ≤ 1.3e-16 in g, so
//!    ≤ 1.7e-18 in atan u, a twentieth of an ulp of the smallest result of its branch);
//! 4. the constants atan c (atan ½, π/4), π/2 and π are each a double and the rounding
//!    error of that double, added last.
//!
//! Branch-free but for the rare inputs: the octant and k are selections, so random angles
//! cost no mispredictions.

/// The borders between the centres: tan of the half-angles between them (√5 − 2, and
/// tan(½ (atan ½ + π/4))).
const BORDER_1: f64 = 0.2360679774997897;
const BORDER_2: f64 = 0.7207592200561265;

/// The centres c.
const CENTRE: [f64; 3] = [0.0, 0.5, 1.0];

/// atan c of each centre, as a double and its rounding error.
const ATAN_HI: [f64; 3] = [0.0, 0.4636476090008061, std::f64::consts::FRAC_PI_4];
const ATAN_LO: [f64; 3] = [0.0, 2.2698777452961687e-17, 3.061616997868383e-17];

/// π/2 and π, as a double and its rounding error.
const FRAC_PI_2_HI: f64 = std::f64::consts::FRAC_PI_2;
const FRAC_PI_2_LO: f64 = 6.123233995736766e-17;
const PI_HI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.2246467991473532e-16;

/// g(z) ≈ Σ Gᵢ zⁱ (step 3 of the module's method), constant term first.
const G: [f64; 8] = [
    -0.3333333333333332,
    0.1999999999997181,
    -0.14285714275071024,
    0.11111109577421376,
    -0.09090800276086021,
    0.07688097292501461,
    -0.06575666955968326,
    0.04837355120196174,
];

/// Beyond these magnitudes (of the larger of |x|, |y|) the library answers: c n and d + c n
/// could overflow, and subnormal quotients lose the borders' comparisons.
const TINY: f64 = 1e-300;
const HUGE: f64 = 1e300;

/// θ = atan2(y, x) ∈ [−π, π] (the module's method); the library's answer where x or y is
/// zero, infinite or NaN.
#[inline]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (n, d) = if swap { (ax, ay) } else { (ay, ax) };
    // `!(d < HUGE)` is true for NaN as well.
    if !(d > TINY && d < HUGE) || n == 0.0 || x.is_nan() || y.is_nan() {
        return y.atan2(x);
    }
    let k = usize::from(n > BORDER_1 * d) + usize::from(n > BORDER_2 * d);
    let c = CENTRE[k];
    let u = (n - c * d) / (d + c * n);
    let z = u * u;
    let g = G[0] + z * (G[1] + z * (G[2] + z * (G[3] + z * (G[4] + z * (G[5] + z * (G[6] + z * G[7]))))));
    // atan(n/d) ∈ [0, π/4]
    let r = ATAN_HI[k] + (u + (u * z * g + ATAN_LO[k]));
    let r = if swap { (FRAC_PI_2_HI - r) + FRAC_PI_2_LO } else { r };
    let r = if x < 0.0 { (PI_HI - r) + PI_LO } else { r };
    r.copysign(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Units in the last place between `a` and `b` (of the larger's magnitude).
    fn ulps(a: f64, b: f64) -> f64 {
        let scale = a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
        let ulp = f64::from_bits(scale.to_bits() + 1) - scale;
        (a - b).abs() / ulp
    }

    /// The largest error, in ulp, of [`atan2`] against the library's over `pairs`.
    fn worst(pairs: impl Iterator<Item = (f64, f64)>) -> (f64, f64, f64) {
        let mut w = (0.0, 0.0, 0.0);
        for (y, x) in pairs {
            let e = ulps(atan2(y, x), y.atan2(x));
            if e > w.0 {
                w = (e, y, x);
            }
        }
        w
    }

    #[test]
    fn within_two_ulp_of_the_library_on_random_angles_and_radii() {
        let mut rng = fastrand::Rng::with_seed(7);
        let w = worst((0..1_000_000).map(|_| {
            let (a, r) = ((rng.f64() * 2.0 - 1.0) * std::f64::consts::PI, 10f64.powf(rng.f64() * 12.0 - 6.0));
            (r * a.sin(), r * a.cos())
        }));
        assert!(w.0 <= 2.0, "{} ulp at atan2({:e}, {:e})", w.0, w.1, w.2);
    }

    #[test]
    fn within_two_ulp_at_the_borders_of_the_octants_and_centres() {
        // t near 0, tan(π/16), tan(π/8), tan(3π/16), 1 — from both sides, in all quadrants.
        let mut rng = fastrand::Rng::with_seed(11);
        let borders = [1e-290, 1e-20, 1e-8, BORDER_1, CENTRE[1], BORDER_2, 1.0];
        let w = worst((0..200_000).map(|i| {
            let t = borders[i % borders.len()] * (1.0 + (rng.f64() - 0.5) * 1e-12);
            let d = 10f64.powf(rng.f64() * 8.0 - 4.0);
            let (mut y, mut x) = (t * d, d);
            if i % 3 == 0 {
                std::mem::swap(&mut y, &mut x);
            }
            (if rng.bool() { -y } else { y }, if rng.bool() { -x } else { x })
        }));
        assert!(w.0 <= 2.0, "{} ulp at atan2({:e}, {:e})", w.0, w.1, w.2);
    }

    #[test]
    fn the_rare_inputs_are_the_librarys() {
        let special =
            [0.0, -0.0, 1.0, -1.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, 5e-324, 1e-300, f64::MAX, 1e300];
        for y in special {
            for x in special {
                let (a, b) = (atan2(y, x), y.atan2(x));
                assert!(a.to_bits() == b.to_bits() || ulps(a, b) <= 2.0, "atan2({y}, {x}) = {a}, library {b}");
            }
        }
        assert_eq!(atan2(-0.0, -1.0), -std::f64::consts::PI);
        assert_eq!(atan2(0.0, -1.0), std::f64::consts::PI);
    }
}
