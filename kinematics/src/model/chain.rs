//! The three chain descriptions and their compiled (precomputed) forms.

use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};

use super::joint::{Joint, JointKind};
use crate::error::{KinematicsError, Result};
use crate::rotation::skew;
use crate::screw::Twist;
use crate::transform::Pose;

/// One link in **standard** (distal) Denavit–Hartenberg parameters.
///
/// # Math
/// A_i = R_z(θ_i) · T_z(d_i) · T_x(a_i) · R_x(α_i), with θ_i = q_i + `theta_offset`
/// for a revolute joint and d_i = `d` + q_i for a prismatic one (thesis section 2.1,
/// written in the usual layout; the thesis's eq. 2.1 is the same product in its layout).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhLink {
    /// d_i: offset along z_{i−1} (m).
    pub d: f64,
    /// a_i: length along x_i (m).
    pub a: f64,
    /// α_i: twist about x_i (rad).
    pub alpha: f64,
    /// Constant added to the joint variable of a revolute joint (rad).
    pub theta_offset: f64,
}

/// One link in **modified** (proximal, Craig) Denavit–Hartenberg parameters.
///
/// # Math
/// A_i = R_x(α_{i−1}) · T_x(a_{i−1}) · R_z(θ_i) · T_z(d_i)   (Craig, *Introduction to
/// Robotics*, eq. 3.6). `alpha` and `a` are those of the **previous** axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModifiedDhLink {
    /// α_{i−1}: twist about x_{i−1} (rad).
    pub alpha: f64,
    /// a_{i−1}: length along x_{i−1} (m).
    pub a: f64,
    /// Constant added to the joint variable of a revolute joint (rad).
    pub theta_offset: f64,
    /// d_i: offset along z_i (m).
    pub d: f64,
}

/// A chain in product-of-exponentials form (the thesis's "screw method", section 2.2).
///
/// # Math
/// T(q) = e^{[𝒮₁]q₁} ⋯ e^{[𝒮ₙ]qₙ} · M   (Lynch & Park eq. 4.14), every 𝒮ᵢ a unit
/// screw in the chain's frame 0 at q = 0, M = `link_homes[n−1]` the flange at q = 0.
/// Link frame i is e^{[𝒮₁]q₁} ⋯ e^{[𝒮ᵢ]qᵢ} · `link_homes[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoeChain {
    /// Unit screw axis of each joint at the zero configuration.
    pub screws: Vec<Twist>,
    /// Frame of each link at the zero configuration; the last is the flange M.
    pub link_homes: Vec<Pose>,
}

/// A kinematic chain in one of the three descriptions.
#[derive(Debug, Clone, PartialEq)]
pub enum Chain {
    /// Standard Denavit–Hartenberg.
    Dh(Vec<DhLink>),
    /// Modified (Craig) Denavit–Hartenberg.
    ModifiedDh(Vec<ModifiedDhLink>),
    /// Product of exponentials.
    Poe(PoeChain),
}

impl Chain {
    /// Number of links (= joints).
    pub fn len(&self) -> usize {
        match self {
            Chain::Dh(l) => l.len(),
            Chain::ModifiedDh(l) => l.len(),
            Chain::Poe(p) => p.screws.len(),
        }
    }

    /// `true` for a chain without links.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The convention's name as used in model files.
    pub fn convention(&self) -> &'static str {
        match self {
            Chain::Dh(_) => "dh",
            Chain::ModifiedDh(_) => "modified-dh",
            Chain::Poe(_) => "poe",
        }
    }
}

/// The twist α of a DH link, with the right angles most arms use kept exact.
#[derive(Debug, Clone, Copy)]
enum Twist90 {
    Zero,
    PlusHalf,
    MinusHalf,
    /// α = ±π (an axis reversed: both y and z turn over).
    Half,
    General,
}

/// (sin x, cos x), exact for the multiples of π/2 (sin π is 1.2e-16 otherwise): a DH
/// offset or twist of a right angle as a sign, not as a rounding.
fn exact_sin_cos(x: f64) -> (f64, f64) {
    let h = std::f64::consts::FRAC_PI_2;
    let k = (x / h).round();
    if k * h == x && k.abs() <= 8.0 {
        match (k as i64).rem_euclid(4) {
            0 => (0.0, 1.0),
            1 => (1.0, 0.0),
            2 => (0.0, -1.0),
            _ => (-1.0, 0.0),
        }
    } else {
        x.sin_cos()
    }
}

/// A DH link with cos α, sin α precomputed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DhC {
    prismatic: bool,
    kind: Twist90,
    d: f64,
    a: f64,
    ca: f64,
    sa: f64,
    off: f64,
    /// sin and cos of `off`, for FK from precomputed sin/cos of the joint values.
    so: f64,
    co: f64,
}

impl DhC {
    fn new(prismatic: bool, d: f64, a: f64, alpha: f64, off: f64) -> Self {
        let (sa, ca) = alpha.sin_cos();
        let h = std::f64::consts::FRAC_PI_2;
        let kind = if alpha == 0.0 {
            Twist90::Zero
        } else if alpha == h {
            Twist90::PlusHalf
        } else if alpha == -h {
            Twist90::MinusHalf
        } else if alpha.abs() == std::f64::consts::PI {
            Twist90::Half
        } else {
            Twist90::General
        };
        // For the exact right angles use exact cosines and sines (cos(π/2) = 6e-17 otherwise).
        let (sa, ca) = match kind {
            Twist90::Zero => (0.0, 1.0),
            Twist90::PlusHalf => (1.0, 0.0),
            Twist90::MinusHalf => (-1.0, 0.0),
            Twist90::Half => (0.0, -1.0),
            Twist90::General => (sa, ca),
        };
        let (so, co) = exact_sin_cos(off);
        Self { prismatic, kind, d, a, ca, sa, off, so, co }
    }
}

/// A POE joint with [ω]×, [ω]×², [ω]×v and [ω]×²v precomputed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PoeC {
    prismatic: bool,
    screw: Twist,
    k: Matrix3<f64>,
    k2: Matrix3<f64>,
    kv: Vector3<f64>,
    k2v: Vector3<f64>,
}

/// The compiled chain used by FK and Jacobians.
#[derive(Debug, Clone)]
pub(crate) enum Compiled {
    Dh(Vec<DhC>),
    Mdh(Vec<DhC>),
    /// The screws, the link frames at zero, and the same chain as DH links between a fixed
    /// first and last transform ([`PoeAsDh`]) for the flange's hot path when it exists.
    Poe(Vec<PoeC>, Vec<Pose>, Option<Box<PoeAsDh>>),
}

/// A revolute POE chain as standard DH links between two fixed transforms:
/// e^{[𝒮₁]q₁}⋯e^{[𝒮ₙ]qₙ}M = F₀ · A₁(q₁)⋯Aₙ(qₙ) · L, with F₀ a frame whose z is axis 1,
/// Aᵢ = R_z(qᵢ + θᵢ⁰) T_z(dᵢ) T_x(aᵢ) R_x(αᵢ) (the last with d = a = α = θ⁰ = 0) and
/// L = Fₙ(0)⁻¹ M. Built from the axes at the zero configuration by the common normals
/// of consecutive axes (the DH construction, Spong, Hutchinson & Vidyasagar §3.2), it is
/// the same function of q: a joint turns about the same line by the same angle. It walks
/// like a DH chain — two columns per rotation, right angles as swaps — where the screw
/// form multiplies a full Rodrigues matrix per joint (the profile of the OPW closed form
/// found its FK check at 1.5× the DH arms'). Twists within [`RIGHT_ANGLE_SNAP`] of a
/// multiple of π/2 are taken as that multiple (axes meant parallel or perpendicular whose
/// home pose, a rotation by a right angle in floating point, left 1e-17 in them), lengths
/// below [`LENGTH_SNAP`] as 0.
#[derive(Debug, Clone)]
pub(crate) struct PoeAsDh {
    first: Pose,
    links: Vec<DhC>,
    last: Pose,
}

/// Twists (rad) this close to a multiple of π/2 are snapped to it in [`PoeAsDh`].
const RIGHT_ANGLE_SNAP: f64 = 1e-12;

/// Link lengths (m) below this are taken as 0 in [`PoeAsDh`]: the rounding residue of the
/// distance between axes that intersect (a spherical wrist's), a femtometre.
const LENGTH_SNAP: f64 = 1e-15;

impl PoeAsDh {
    /// The DH form of revolute screws `screws` with flange `m` at zero; `None` for a chain
    /// with a prismatic joint, or when the form does not reproduce the screws' FK within
    /// 1e-12 at a few test configurations (a guard, not an expected case).
    fn new(screws: &[PoeC], m: &Pose) -> Option<Self> {
        if screws.is_empty() || screws.iter().any(|j| j.prismatic) {
            return None;
        }
        // Axis i at zero: direction ωᵢ through the point ωᵢ × vᵢ (v = −ω × q).
        let axis = |j: &PoeC| (j.screw.omega, j.screw.omega.cross(&j.screw.v));
        let unit = |v: Vector3<f64>| v / v.norm();
        let snap = |a: f64| {
            let h = std::f64::consts::FRAC_PI_2;
            let k = (a / h).round();
            if (a - k * h).abs() < RIGHT_ANGLE_SNAP { k * h } else { a }
        };
        // F₀: on axis 1, z along it, x any perpendicular.
        let (z0, o0) = axis(&screws[0]);
        let e = if z0.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let x0 = unit(e - z0 * z0.dot(&e));
        let mut frames = vec![(x0, z0, o0)];
        for j in &screws[1..] {
            let (xp, zp, op) = *frames.last()?;
            let (z, q) = axis(j);
            let n = zp.cross(&z);
            let (x, o) = if n.norm() > 1e-12 {
                // The common normal: x along zₚ × z, o where it meets axis i.
                let x = unit(n);
                // o = q + t z on axis i with (o − oₚ) ⟂ … : solve oₚ + s zₚ + u x = q + t z.
                let w = q - op;
                let m2 = nalgebra::Matrix3::from_columns(&[zp, x, -z]);
                let stu = m2.try_inverse()? * w;
                (x, q + z * stu[2])
            } else {
                // Parallel: the perpendicular through oₚ (d = 0); coincident: x kept.
                let w = q - op;
                let perp = w - zp * w.dot(&zp);
                if perp.norm() > 1e-12 { (unit(perp), op + perp) } else { (xp, op) }
            };
            frames.push((x, z, o));
        }
        let mut links = Vec::with_capacity(screws.len());
        for k in 1..frames.len() {
            let ((xp, zp, op), (x, z, o)) = (frames[k - 1], frames[k]);
            let yp = zp.cross(&xp);
            let theta0 = x.dot(&yp).atan2(x.dot(&xp));
            let metre = |v: f64| if v.abs() < LENGTH_SNAP { 0.0 } else { v };
            let d = metre((o - op).dot(&zp));
            let a = metre((o - op).dot(&x));
            let alpha = snap(zp.cross(&z).dot(&x).atan2(zp.dot(&z)));
            links.push(DhC::new(false, d, a, alpha, snap(theta0)));
        }
        links.push(DhC::new(false, 0.0, 0.0, 0.0, 0.0));
        let frame = |(x, z, o): (Vector3<f64>, Vector3<f64>, Vector3<f64>)| {
            pose(Matrix3::from_columns(&[x, z.cross(&x), z]), o)
        };
        let first = frame(frames[0]);
        let last = frame(*frames.last()?).inverse() * m;
        let me = Self { first, links, last };
        // The guard: the same FK as the screws at a few configurations.
        let n = screws.len();
        for t in [0.0, 0.7, -1.9, 2.6] {
            let q: Vec<f64> = (0..n).map(|i| t * (1.0 + i as f64 * 0.37)).collect();
            let (mut rt, mut pt) = (Matrix3::identity(), Vector3::zeros());
            for (j, &qi) in screws.iter().zip(&q) {
                let (r, p) = poe_exp(j, qi);
                mul_right(&mut rt, &mut pt, &r, &p);
            }
            let want = pose(rt * m.rotation.matrix(), pt + rt * m.translation.vector);
            let mut f = Frame::of(&Pose::identity());
            me.advance(&mut f, &q, 0..n, |_, qi, off, _, _| (qi + off).sin_cos());
            let got = me.finish(f);
            let (dp, dr) = crate::transform::pose_distance(&got, &want);
            if !(dp < 1e-12 && dr < 1e-12) {
                return None;
            }
        }
        Some(me)
    }

    /// Links `range` (F₀ first when the range starts at 0).
    #[inline(always)]
    fn advance(
        &self,
        f: &mut Frame,
        q: &[f64],
        range: std::ops::Range<usize>,
        trig: impl Fn(usize, f64, f64, f64, f64) -> (f64, f64),
    ) {
        if range.start == 0 {
            f.mul_right(self.first.rotation.matrix(), &self.first.translation.vector);
        }
        let o = range.start;
        for (k, (l, &qi)) in self.links[range.clone()].iter().zip(&q[range]).enumerate() {
            let (st, ct) = trig(o + k, qi, l.off, l.so, l.co);
            f.rot_z(st, ct);
            f.p += f.z * l.d + f.x * l.a;
            f.rot_x(l);
        }
    }

    /// The flange: L on the right.
    #[inline(always)]
    fn finish(&self, mut f: Frame) -> Pose {
        f.mul_right(self.last.rotation.matrix(), &self.last.translation.vector);
        f.pose()
    }
}

fn finite(field: String, vals: &[f64]) -> Result<()> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(KinematicsError::InvalidModel { field, message: "not finite".into() })
    }
}

impl Compiled {
    pub(crate) fn new(chain: &Chain, joints: &[Joint]) -> Result<Self> {
        let prismatic = |i: usize| joints[i].kind == JointKind::Prismatic;
        Ok(match chain {
            Chain::Dh(links) => {
                let mut out = Vec::with_capacity(links.len());
                for (i, l) in links.iter().enumerate() {
                    finite(format!("chain.links[{i}]"), &[l.d, l.a, l.alpha, l.theta_offset])?;
                    out.push(DhC::new(prismatic(i), l.d, l.a, l.alpha, l.theta_offset));
                }
                Compiled::Dh(out)
            }
            Chain::ModifiedDh(links) => {
                let mut out = Vec::with_capacity(links.len());
                for (i, l) in links.iter().enumerate() {
                    finite(format!("chain.links[{i}]"), &[l.d, l.a, l.alpha, l.theta_offset])?;
                    out.push(DhC::new(prismatic(i), l.d, l.a, l.alpha, l.theta_offset));
                }
                Compiled::Mdh(out)
            }
            Chain::Poe(p) => {
                if p.link_homes.len() != p.screws.len() {
                    return Err(KinematicsError::InvalidModel {
                        field: "chain.link_homes".into(),
                        message: format!("{} screws but {} link frames", p.screws.len(), p.link_homes.len()),
                    });
                }
                let mut out = Vec::with_capacity(p.screws.len());
                for (i, s) in p.screws.iter().enumerate() {
                    finite(format!("chain.screws[{i}]"), &[s.omega.x, s.omega.y, s.omega.z, s.v.x, s.v.y, s.v.z])?;
                    let pr = prismatic(i);
                    let (norm, what) = if pr { (s.v.norm(), "axis") } else { (s.omega.norm(), "axis") };
                    if (norm - 1.0).abs() > 1e-9 || (pr && s.omega.norm() > 1e-12) {
                        return Err(KinematicsError::InvalidModel {
                            field: format!("chain.screws[{i}].{what}"),
                            message: format!(
                                "a {} joint needs a unit screw, got |axis| = {norm}",
                                if pr { "prismatic" } else { "revolute" }
                            ),
                        });
                    }
                    let k = skew(&s.omega);
                    let k2 = k * k;
                    out.push(PoeC { prismatic: pr, screw: *s, k, k2, kv: k * s.v, k2v: k2 * s.v });
                }
                let m = p.link_homes.last().copied().unwrap_or_else(Pose::identity);
                let fast = PoeAsDh::new(&out, &m).map(Box::new);
                Compiled::Poe(out, p.link_homes.clone(), fast)
            }
        })
    }
}

/// Local transform of a standard DH link.
#[inline(always)]
fn dh_local(l: &DhC, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let (theta, d) = if l.prismatic { (l.off, l.d + q) } else { (q + l.off, l.d) };
    let (st, ct) = theta.sin_cos();
    let r = Matrix3::new(ct, -st * l.ca, st * l.sa, st, ct * l.ca, -ct * l.sa, 0.0, l.sa, l.ca);
    (r, Vector3::new(l.a * ct, l.a * st, d))
}

/// Local transform of a modified DH link.
#[inline(always)]
fn mdh_local(l: &DhC, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let (theta, d) = if l.prismatic { (l.off, l.d + q) } else { (q + l.off, l.d) };
    let (st, ct) = theta.sin_cos();
    let r = Matrix3::new(ct, -st, 0.0, st * l.ca, ct * l.ca, -l.sa, st * l.sa, ct * l.sa, l.ca);
    (r, Vector3::new(l.a, -l.sa * d, l.ca * d))
}

/// e^{[𝒮]q} of a precompiled POE joint (Rodrigues, Lynch & Park eq. 3.51 and 3.88).
#[inline(always)]
fn poe_exp(j: &PoeC, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
    if j.prismatic {
        return (Matrix3::identity(), j.screw.v * q);
    }
    let (s, c) = q.sin_cos();
    let r = Matrix3::identity() + j.k * s + j.k2 * (1.0 - c);
    let p = j.screw.v * q + j.kv * (1.0 - c) + j.k2v * (q - s);
    (r, p)
}

/// Applies `(r, p)` on the right of the accumulated `(rt, pt)`: T ← T·A.
#[inline(always)]
fn mul_right(rt: &mut Matrix3<f64>, pt: &mut Vector3<f64>, r: &Matrix3<f64>, p: &Vector3<f64>) {
    *pt += *rt * p;
    *rt *= r;
}

fn pose(r: Matrix3<f64>, p: Vector3<f64>) -> Pose {
    Pose::from_parts(Translation3::from(p), Rotation3::from_matrix_unchecked(r))
}

/// Visits the chain: `frame(i, T_i)` gets each link frame (chain frame 0 = `start`),
/// `axis(i, ω_i, point_i)` each joint axis in the same frame as `start`.
/// Returns the flange. Joint count and finiteness must have been checked.
#[inline(always)]
pub(crate) fn walk(
    c: &Compiled,
    start: &Pose,
    q: &[f64],
    mut frame: impl FnMut(usize, &Pose),
    mut axis: impl FnMut(usize, &Twist),
) -> Pose {
    let mut rt = *start.rotation.matrix();
    let mut pt = start.translation.vector;
    match c {
        Compiled::Dh(links) => {
            for (i, (l, &qi)) in links.iter().zip(q).enumerate() {
                // Joint i moves about (or along) z_{i−1}, through o_{i−1}.
                let z = rt.column(2).into_owned();
                axis(i, &if l.prismatic { Twist::prismatic(z) } else { Twist::revolute(z, pt) });
                let (r, p) = dh_local(l, qi);
                mul_right(&mut rt, &mut pt, &r, &p);
                frame(i, &pose(rt, pt));
            }
            pose(rt, pt)
        }
        Compiled::Mdh(links) => {
            for (i, (l, &qi)) in links.iter().zip(q).enumerate() {
                let (r, p) = mdh_local(l, qi);
                mul_right(&mut rt, &mut pt, &r, &p);
                // Joint i moves about (or along) z_i, through o_i.
                let z = rt.column(2).into_owned();
                axis(i, &if l.prismatic { Twist::prismatic(z) } else { Twist::revolute(z, pt) });
                frame(i, &pose(rt, pt));
            }
            pose(rt, pt)
        }
        Compiled::Poe(joints, homes, _) => {
            for (i, (j, &qi)) in joints.iter().zip(q).enumerate() {
                // 𝒮ᵢ in the start frame: Ad_{start·e^{[𝒮₁]q₁}⋯e^{[𝒮ᵢ₋₁]qᵢ₋₁}} 𝒮ᵢ (Lynch & Park eq. 5.11).
                let w = rt * j.screw.omega;
                axis(i, &Twist { omega: w, v: pt.cross(&w) + rt * j.screw.v });
                let (r, p) = poe_exp(j, qi);
                mul_right(&mut rt, &mut pt, &r, &p);
                let h = &homes[i];
                frame(i, &pose(rt * h.rotation.matrix(), pt + rt * h.translation.vector));
            }
            let m = homes.last().copied().unwrap_or_else(Pose::identity);
            pose(rt * m.rotation.matrix(), pt + rt * m.translation.vector)
        }
    }
}

/// A frame as its three axis columns and origin: the form the hot path updates in place.
#[derive(Clone, Copy)]
struct Frame {
    x: Vector3<f64>,
    y: Vector3<f64>,
    z: Vector3<f64>,
    p: Vector3<f64>,
}

impl Frame {
    fn of(t: &Pose) -> Self {
        let r = t.rotation.matrix();
        Self {
            x: r.column(0).into_owned(),
            y: r.column(1).into_owned(),
            z: r.column(2).into_owned(),
            p: t.translation.vector,
        }
    }

    fn pose(&self) -> Pose {
        pose(Matrix3::from_columns(&[self.x, self.y, self.z]), self.p)
    }

    /// T ← T·(r, p) for a general link transform.
    #[inline(always)]
    fn mul_right(&mut self, r: &Matrix3<f64>, p: &Vector3<f64>) {
        self.p += self.x * p.x + self.y * p.y + self.z * p.z;
        let col = |k: usize| self.x * r[(0, k)] + self.y * r[(1, k)] + self.z * r[(2, k)];
        let (x, y, z) = (col(0), col(1), col(2));
        (self.x, self.y, self.z) = (x, y, z);
    }

    /// T ← T·R_z(θ): only the x and y columns change.
    #[inline(always)]
    fn rot_z(&mut self, st: f64, ct: f64) {
        let x = self.x * ct + self.y * st;
        self.y = self.y * ct - self.x * st;
        self.x = x;
    }

    /// T ← T·R_x(α): only the y and z columns change (a swap for α = ±π/2).
    #[inline(always)]
    fn rot_x(&mut self, l: &DhC) {
        match l.kind {
            Twist90::Zero => {}
            Twist90::PlusHalf => {
                let y = self.z;
                self.z = -self.y;
                self.y = y;
            }
            Twist90::MinusHalf => {
                let y = -self.z;
                self.z = self.y;
                self.y = y;
            }
            Twist90::Half => {
                self.y = -self.y;
                self.z = -self.z;
            }
            Twist90::General => {
                let y = self.y * l.ca + self.z * l.sa;
                self.z = self.z * l.ca - self.y * l.sa;
                self.y = y;
            }
        }
    }
}

/// The flange pose only (the hot path: no callbacks, no link frames).
///
/// DH links are applied column by column — T·R_z(θ) changes two columns, T·T_z(d)T_x(a)
/// only the origin, T·R_x(α) two columns — about 30 multiplications per link instead
/// of the 45 of a full 3×3 product.
#[inline]
pub(crate) fn flange(c: &Compiled, start: &Pose, q: &[f64]) -> Pose {
    let mut f = Frame::of(start);
    advance(c, &mut f, q, 0..q.len(), |_, qi, off, _, _| (qi + off).sin_cos());
    finish(c, f)
}

/// A partly evaluated chain: the frame after the first links (see [`advance_sc`]).
#[derive(Clone)]
pub(crate) struct Partial(Frame);

/// Starts a chain evaluation at the base.
pub(crate) fn start_at(start: &Pose) -> Partial {
    Partial(Frame::of(start))
}

/// Applies links `range` to a partial evaluation, from joint values whose sines and
/// cosines are already known (`sc[i] = (sin qᵢ, cos qᵢ)` for revolute joints). Used by the
/// closed-form IK to check its solutions without recomputing them, sharing the first links
/// between solutions that share those joints.
#[inline]
pub(crate) fn advance_sc(c: &Compiled, p: &mut Partial, q: &[f64], sc: &[(f64, f64)], range: std::ops::Range<usize>) {
    // sin(q + θ₀) = sin q cos θ₀ + cos q sin θ₀, cos(q + θ₀) = cos q cos θ₀ − sin q sin θ₀.
    // Most links have no offset (θ₀ = 0: sin θ₀ = 0, cos θ₀ = 1 exactly): the sum is then
    // (s, c) itself, to the bit, without its four products.
    advance(c, &mut p.0, q, range, |i, _, off, so, co| {
        let (s, c) = sc[i];
        if off == 0.0 { (s, c) } else { (s * co + c * so, c * co - s * so) }
    });
}

/// Whether the wrist flip's chain product is its twin's **to the bit**: with the sines and
/// cosines of joints 4–6 replaced by (−s₄, −c₄), (−s₅, c₅), (−s₆, −c₆) — those of
/// (θ4 + π, −θ5, θ6 + π) — every product and sum of links 4–6 is its twin's or its twin's
/// negated (IEEE negation is exact and commutes with rounding), so the flange comes out the
/// same, when links 4 and 5 put no length on a negated axis (a spherical wrist's zeros) and
/// twist by exact right angles. Decided for a 6-joint chain by evaluating both at 64
/// random configurations from random start frames: any product that is not sign-symmetric
/// differs at almost every one. The closed form then takes a flip's residuals from its twin
/// ([`crate::ik`]'s `checked_solutions`, which also checks each pair's sines and cosines).
pub(crate) fn wrist_flip_is_exact(c: &Compiled) -> bool {
    let n = match c {
        Compiled::Dh(l) | Compiled::Mdh(l) => l.len(),
        Compiled::Poe(j, _, _) => j.len(),
    };
    if n != 6 {
        return false;
    }
    let mut rng = fastrand::Rng::with_seed(0x5EED_F11F);
    let mut angle = || (rng.f64() * 2.0 - 1.0) * std::f64::consts::PI;
    (0..64).all(|_| {
        let start = Pose::from_parts(
            Translation3::new(angle(), angle(), angle()),
            Rotation3::from_euler_angles(angle(), angle(), angle()),
        );
        let q: [f64; 6] = std::array::from_fn(|_| angle());
        let sc = q.map(f64::sin_cos);
        let mut flipped = sc;
        flipped[3] = (-sc[3].0, -sc[3].1);
        flipped[4] = (-sc[4].0, sc[4].1);
        flipped[5] = (-sc[5].0, -sc[5].1);
        let mut shared = start_at(&start);
        advance_sc(c, &mut shared, &q, &sc, 0..3);
        let (mut a, mut b) = (shared.clone(), shared);
        advance_sc(c, &mut a, &q, &sc, 3..6);
        advance_sc(c, &mut b, &q, &flipped, 3..6);
        let (a, b) = (finish_partial(c, a), finish_partial(c, b));
        a.rotation.matrix() == b.rotation.matrix() && a.translation.vector == b.translation.vector
    })
}

/// The flange pose of a fully advanced evaluation.
pub(crate) fn finish_partial(c: &Compiled, p: Partial) -> Pose {
    finish(c, p.0)
}

/// Applies links `range`; `trig(i, qᵢ, θ₀, sin θ₀, cos θ₀)` gives (sin, cos) of θᵢ = qᵢ + θ₀.
#[inline(always)]
fn advance(
    c: &Compiled,
    f: &mut Frame,
    q: &[f64],
    range: std::ops::Range<usize>,
    trig: impl Fn(usize, f64, f64, f64, f64) -> (f64, f64),
) {
    match c {
        Compiled::Dh(links) => {
            let o = range.start;
            for (k, (l, &qi)) in links[range.clone()].iter().zip(&q[range]).enumerate() {
                let i = o + k;
                // A = R_z(θ) T_z(d) T_x(a) R_x(α)
                let ((st, ct), d) =
                    if l.prismatic { ((l.so, l.co), l.d + qi) } else { (trig(i, qi, l.off, l.so, l.co), l.d) };
                f.rot_z(st, ct);
                f.p += f.z * d + f.x * l.a;
                f.rot_x(l);
            }
        }
        Compiled::Mdh(links) => {
            let o = range.start;
            for (k, (l, &qi)) in links[range.clone()].iter().zip(&q[range]).enumerate() {
                let i = o + k;
                // A = R_x(α) T_x(a) R_z(θ) T_z(d)
                let ((st, ct), d) =
                    if l.prismatic { ((l.so, l.co), l.d + qi) } else { (trig(i, qi, l.off, l.so, l.co), l.d) };
                f.rot_x(l);
                f.p += f.x * l.a;
                f.rot_z(st, ct);
                f.p += f.z * d;
            }
        }
        Compiled::Poe(_, _, Some(dh)) => dh.advance(f, q, range, trig),
        Compiled::Poe(joints, _, None) => {
            let o = range.start;
            for (k, (j, &qi)) in joints[range.clone()].iter().zip(&q[range]).enumerate() {
                let i = o + k;
                let (r, p) = if j.prismatic {
                    (Matrix3::identity(), j.screw.v * qi)
                } else {
                    let (s, c) = trig(i, qi, 0.0, 0.0, 1.0);
                    (
                        Matrix3::identity() + j.k * s + j.k2 * (1.0 - c),
                        j.screw.v * qi + j.kv * (1.0 - c) + j.k2v * (qi - s),
                    )
                };
                f.mul_right(&r, &p);
            }
        }
    }
}

/// The pose of an evaluated frame (POE chains end with the home flange M).
#[inline(always)]
fn finish(c: &Compiled, mut f: Frame) -> Pose {
    if let Compiled::Poe(_, _, Some(dh)) = c {
        return dh.finish(f);
    }
    if let Compiled::Poe(_, homes, None) = c {
        if let Some(m) = homes.last() {
            f.mul_right(m.rotation.matrix(), &m.translation.vector);
        }
    }
    f.pose()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::model::presets;

    /// The DH form of a POE chain ([`PoeAsDh`]) is the same function of q as its screws:
    /// the flange's hot path (which takes it) against the walk of the screws (which does
    /// not), at 2 000 random configurations of each OPW preset, joints beyond ±π included.
    #[test]
    fn the_dh_form_of_each_opw_chain_is_its_screws_fk() {
        let mut rng = fastrand::Rng::with_seed(3);
        for name in presets::OPW_NAMES {
            let m = presets::by_name(name).unwrap();
            let c = &m.compiled;
            assert!(matches!(c, Compiled::Poe(_, _, Some(_))), "{name}: no DH form");
            let mut worst: (f64, f64) = (0.0, 0.0);
            for _ in 0..2000 {
                let q: Vec<f64> = (0..6).map(|_| (rng.f64() * 2.0 - 1.0) * 4.0).collect();
                let fast = flange(c, m.base(), &q);
                let screws = walk(c, m.base(), &q, |_, _| {}, |_, _| {});
                let (dp, dr) = crate::transform::pose_distance(&fast, &screws);
                worst = (worst.0.max(dp), worst.1.max(dr));
            }
            assert!(worst.0 < 1e-14 && worst.1 < 1e-14, "{name}: {worst:?}");
        }
    }

    /// A chain the construction cannot take (a prismatic joint) keeps the screw walk.
    #[test]
    fn a_prismatic_joint_keeps_the_screw_walk() {
        let j = |omega: Vector3<f64>, v: Vector3<f64>, prismatic: bool| {
            let k = skew(&omega);
            PoeC { prismatic, screw: Twist { omega, v }, k, k2: k * k, kv: k * v, k2v: k * k * v }
        };
        let revolute = j(Vector3::z(), Vector3::zeros(), false);
        let slide = j(Vector3::zeros(), Vector3::x(), true);
        assert!(PoeAsDh::new(&[revolute, revolute], &Pose::identity()).is_some());
        assert!(PoeAsDh::new(&[revolute, slide], &Pose::identity()).is_none());
    }
}
