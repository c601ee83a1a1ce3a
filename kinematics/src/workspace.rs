//! The theoretical workspace of the wrist centre — thesis fig. 8.1 and section 8.1.2.
//!
//! Ignoring joint limits, the wrist centre of an RX60-class arm (axis 2 crossing
//! axis 1, shoulder offset b, upper arm L₂, forearm L₃) can reach exactly the
//! points whose distance r from the shoulder point and distance ρ from axis 1 satisfy
//! ```text
//!   r_in ≤ r ≤ R      with R = √((L₂ + L₃)² + b²),  r_in = √((L₂ − L₃)² + b²)
//!   ρ ≥ |b|           (the forbidden inner cylinder)
//! ```
//! The thesis uses R and the cylinder (its `obj.R = sqrt((a2+d4)^2 + d2^2)` and
//! `r = d2`); the inner sphere r_in (the folded elbow, 20 mm on the RX60) is added
//! here for completeness. The region is symmetric about axis 1, so every question
//! reduces to the half-plane (ρ, h) with h the height above the shoulder along axis 1.
//!
//! ```text
//!   h ▲        outer circle r = R
//!     │ ....
//!     │     ' .          ρ ≥ b   and   r_in ≤ √(ρ² + h²) ≤ R
//!     │  reach  '.
//!   ──┼───────────┼──► ρ
//!     │b          R
//! ```
//!
//! **OPW arms** (axis 2 at a shoulder radius a1 from axis 1): turning axis 1 carries
//! axis 2 around a circle of radius a1, so in the arm plane the wrist centre lies in
//! an annulus L₂ − L₃ ≤ ‖(x, h) − (±a1, 0)‖ ≤ L₂ + L₃ about the shoulder in front
//! (+a1, shoulder front) or behind (−a1, the arm turned by π), with
//! x = √(ρ² − b²) the distance within the arm plane. The region in the half-plane is
//! the union of the two annuli for x ≥ 0; distances are measured in the (x, h) plane
//! (the true distance when b = 0, as on every OPW arm with a1 ≠ 0 we ship).

use nalgebra::Vector3;

use crate::error::{Result, ensure_finite};
use crate::model::RobotModel;
use crate::structure::ArmStructure;

/// Which border a point lies on (several at once where they meet).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Border {
    /// On the outer sphere r = R (arm stretched).
    pub outer_sphere: bool,
    /// On the inner sphere r = r_in (arm folded).
    pub inner_sphere: bool,
    /// On the inner cylinder ρ = |b| (shoulder singularity).
    pub inner_cylinder: bool,
}

/// Where a point lies relative to the workspace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Region {
    /// Strictly inside, farther than the tolerance from every border.
    Inside,
    /// Within the tolerance of a border.
    OnBorder(Border),
    /// Outside; `distance` (m) to the nearest reachable point.
    Outside {
        /// Distance to the workspace (m).
        distance: f64,
    },
}

/// The workspace of an RX60-class arm's wrist centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Shoulder point (world).
    pub centre: Vector3<f64>,
    /// Axis 1 direction (world, unit).
    pub axis: Vector3<f64>,
    /// Outer radius R: the farthest reach from `centre` (with a1: √((L₂ + L₃ + a1)² + b²)).
    pub outer_radius: f64,
    /// Inner radius r_in: the nearest (with a1: √(max(|L₂ − L₃| − a1, 0)² + b²), a bound).
    pub inner_radius: f64,
    /// Cylinder radius |b|.
    pub cylinder_radius: f64,
    /// Shoulder radius a1 (0 for the RX60 class; then the region is the one above).
    pub shoulder_radius: f64,
    /// L₂ + L₃ and |L₂ − L₃|: the annulus of the arm plane about the shoulder.
    arm_reach: (f64, f64),
}

impl Workspace {
    /// The workspace of an arm of the RX60 class.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use zenarm_kinematics::{model::presets, workspace::Workspace};
    /// let w = Workspace::of(&presets::rx60()).unwrap();
    /// assert_relative_eq!(w.outer_radius, (0.6f64.powi(2) + 0.049f64.powi(2)).sqrt(), epsilon = 1e-12);
    /// assert_relative_eq!(w.cylinder_radius, 0.049, epsilon = 1e-12);
    /// ```
    pub fn of(model: &RobotModel) -> Result<Self> {
        let s = ArmStructure::detect(model)?;
        let b2 = s.offset * s.offset;
        Ok(Self {
            shoulder_radius: s.shoulder_radius,
            arm_reach: (s.upper_arm + s.forearm, (s.upper_arm - s.forearm).abs()),
            centre: s.axis1_point,
            axis: s.axis1,
            outer_radius: ((s.upper_arm + s.forearm + s.shoulder_radius).powi(2) + b2).sqrt(),
            inner_radius: (((s.upper_arm - s.forearm).abs() - s.shoulder_radius).max(0.0).powi(2) + b2).sqrt(),
            cylinder_radius: s.offset,
        })
    }

    /// (ρ, h) of a point: distance from axis 1 and height above the shoulder.
    fn half_plane(&self, p: &Vector3<f64>) -> (f64, f64) {
        let d = p - self.centre;
        let h = d.dot(&self.axis);
        ((d - self.axis * h).norm(), h)
    }

    /// The nearest reachable point in the half-plane, and its distance.
    fn nearest_2d(&self, rho: f64, h: f64) -> ((f64, f64), f64) {
        if self.shoulder_radius > 0.0 {
            return self.nearest_2d_offset(rho, h);
        }
        let (rr, ri, b) = (self.outer_radius, self.inner_radius, self.cylinder_radius);
        let inside = |x: f64, y: f64| {
            let r = (x * x + y * y).sqrt();
            x >= b - 1e-15 && r <= rr + 1e-15 && r >= ri - 1e-15
        };
        if inside(rho, h) {
            return ((rho, h), 0.0);
        }
        let r = (rho * rho + h * h).sqrt();
        let mut cands: Vec<(f64, f64)> = Vec::with_capacity(8);
        if r > 0.0 {
            cands.push((rho * rr / r, h * rr / r));
            cands.push((rho * ri / r, h * ri / r));
        }
        cands.push((b, h));
        for rad in [rr, ri] {
            if rad >= b {
                let z = (rad * rad - b * b).sqrt();
                cands.push((b, z));
                cands.push((b, -z));
            }
        }
        cands
            .into_iter()
            .filter(|&(x, y)| inside(x, y))
            .map(|c| (c, (c.0 - rho).hypot(c.1 - h)))
            .fold(((b, 0.0), f64::INFINITY), |best, c| if c.1 < best.1 { c } else { best })
    }

    /// [`Self::nearest_2d`] for an OPW arm (a1 > 0): the nearest point of the union of the
    /// two annuli about (±a1, 0) with x ≥ 0, in x = √(ρ² − b²); returned as (ρ, h).
    fn nearest_2d_offset(&self, rho: f64, h: f64) -> ((f64, f64), f64) {
        let (a1, b) = (self.shoulder_radius, self.cylinder_radius);
        let (lo_hi, lo_in) = self.arm_reach;
        let x = (rho * rho - b * b).max(0.0).sqrt();
        let below_cylinder = (b - rho).max(0.0);
        let in_annulus = |cx: f64, px: f64, py: f64| {
            let r = (px - cx).hypot(py);
            r <= lo_hi + 1e-15 && r >= lo_in - 1e-15
        };
        let inside = |px: f64, py: f64| px >= -1e-15 && (in_annulus(a1, px, py) || in_annulus(-a1, px, py));
        let to_rho = |px: f64| (px.max(0.0) * px.max(0.0) + b * b).sqrt();
        if inside(x, h) {
            return ((to_rho(x), h), below_cylinder);
        }
        let mut cands = [(0.0, 0.0); 14];
        let mut n = 0;
        for cx in [a1, -a1] {
            let r = (x - cx).hypot(h);
            for rad in [lo_hi, lo_in] {
                if r > 0.0 {
                    cands[n] = (cx + (x - cx) * rad / r, h * rad / r);
                    n += 1;
                }
                // Where the circle meets x = 0.
                if rad >= a1 {
                    let z = (rad * rad - a1 * a1).sqrt();
                    cands[n] = (0.0, z);
                    cands[n + 1] = (0.0, -z);
                    n += 2;
                }
            }
        }
        cands[n] = (0.0, h);
        n += 1;
        let (best, d) = cands[..n]
            .iter()
            .filter(|&&(px, py)| inside(px, py))
            .map(|&c| (c, (c.0 - x).hypot(c.1 - h)))
            .fold(((0.0, 0.0), f64::INFINITY), |best, c| if c.1 < best.1 { c } else { best });
        ((to_rho(best.0), best.1), d.hypot(below_cylinder))
    }

    /// Classifies a wrist-centre position; `tol` (m) is the border's half-width.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::{model::presets, workspace::{Region, Workspace}};
    /// let w = Workspace::of(&presets::rx60()).unwrap();
    /// assert_eq!(w.classify(&Vector3::new(0.3, 0.049, 0.5), 1e-6).unwrap(), Region::Inside);
    /// // The zero pose wrist centre: stretched straight up, on the cylinder too.
    /// let Region::OnBorder(b) = w.classify(&Vector3::new(0.0, 0.049, 0.941), 1e-6).unwrap() else { panic!() };
    /// assert!(b.outer_sphere && b.inner_cylinder);
    /// let Region::Outside { distance } = w.classify(&Vector3::new(2.0, 0.0, 0.341), 1e-6).unwrap() else { panic!() };
    /// assert!((distance - (2.0 - w.outer_radius)).abs() < 1e-12);
    /// ```
    pub fn classify(&self, p: &Vector3<f64>, tol: f64) -> Result<Region> {
        ensure_finite(p.as_slice(), "point")?;
        let (rho, h) = self.half_plane(p);
        let border = if self.shoulder_radius > 0.0 {
            // Distances from the shoulder in front of and behind axis 1, in the arm plane.
            let x = (rho * rho - self.cylinder_radius.powi(2)).max(0.0).sqrt();
            let (rf, rb) = ((x - self.shoulder_radius).hypot(h), (x + self.shoulder_radius).hypot(h));
            let on = |r: f64, rad: f64| (r - rad).abs() <= tol;
            Border {
                outer_sphere: on(rf, self.arm_reach.0) || on(rb, self.arm_reach.0),
                inner_sphere: on(rf, self.arm_reach.1) || on(rb, self.arm_reach.1),
                inner_cylinder: (rho - self.cylinder_radius).abs() <= tol,
            }
        } else {
            let r = (rho * rho + h * h).sqrt();
            Border {
                outer_sphere: (r - self.outer_radius).abs() <= tol,
                inner_sphere: (r - self.inner_radius).abs() <= tol,
                inner_cylinder: (rho - self.cylinder_radius).abs() <= tol,
            }
        };
        let on = border.outer_sphere || border.inner_sphere || border.inner_cylinder;
        let (_, dist) = self.nearest_2d(rho, h);
        Ok(if on && dist <= tol {
            Region::OnBorder(border)
        } else if dist > 0.0 {
            Region::Outside { distance: dist }
        } else {
            Region::Inside
        })
    }

    /// The reachable point nearest to `p` (p itself when reachable).
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::Vector3;
    /// use zenarm_kinematics::{model::presets, workspace::Workspace};
    /// let w = Workspace::of(&presets::rx60()).unwrap();
    /// let n = w.nearest_reachable(&Vector3::new(2.0, 0.049, 0.341)).unwrap();
    /// assert_relative_eq!((n - w.centre).norm(), w.outer_radius, epsilon = 1e-12);
    /// ```
    pub fn nearest_reachable(&self, p: &Vector3<f64>) -> Result<Vector3<f64>> {
        ensure_finite(p.as_slice(), "point")?;
        let d = p - self.centre;
        let h = d.dot(&self.axis);
        let radial = d - self.axis * h;
        let rho = radial.norm();
        let ((rho2, h2), _) = self.nearest_2d(rho, h);
        // Direction in the half-plane; on the axis itself any direction is as near: take one ⟂ axis.
        let dir = if rho > 1e-15 {
            radial / rho
        } else {
            self.axis
                .cross(&Vector3::x())
                .try_normalize(1e-12)
                .unwrap_or_else(|| self.axis.cross(&Vector3::y()).normalize())
        };
        Ok(self.centre + self.axis * h2 + dir * rho2)
    }
}
