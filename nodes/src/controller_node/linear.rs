//! `move_linear`: a straight line from the current flange pose to the target at a path
//! speed — trapezoidal along the line (1 m/s²), orientation by slerp — sampled once per
//! control period *on demand* and streamed through the remote-IK pipeline. Its duration is
//! bounded before anything is planned ([`MAX_MOTION_S`]).
//!
//! Pure: no zenoh — a line planned and sampled from poses and a period; unit-tested below.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use zenarm_controller::group::GroupState;
use zenarm_controller::program::Reach;
use zenarm_kinematics::Pose;
use zenarm_kinematics::transform::{from_isometry, to_isometry};
use zenarm_wire::limits::MAX_MOTION_S;
use zenarm_wire::msg::*;

/// Path acceleration of `move_linear` (m/s²).
pub const LINE_ACCEL_M_S2: f64 = 1.0;

/// A straight line with a trapezoidal speed profile, sampled every `dt`.
///
/// # Math
/// For length L, speed v and acceleration a: if v²/a ≥ L a triangle, t_a = √(L/a),
/// t_c = 0; otherwise t_a = v/a, t_c = (L − v²/a)/v. Then
/// d(t) = ½ a t² (t < t_a), ½ v_p t_a + v_p (t − t_a) (t < t_a + t_c),
/// L − ½ a (T − t)² after, with T = 2 t_a + t_c, and the pose at s = d/L:
/// p = p₀ + s (p₁ − p₀), R = slerp(R₀, R₁, s).
#[derive(Debug, Clone)]
pub(crate) struct Line {
    p0: Vector3<f64>,
    dp: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    q1: UnitQuaternion<f64>,
    len: f64,
    a: f64,
    vp: f64,
    ta: f64,
    tc: f64,
    total: f64,
    dt: f64,
    /// Set-points in all (the first one period after the start, the last at the target).
    pub steps: usize,
}

/// Why a line is not planned.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum LineError {
    /// It would take longer than [`MAX_MOTION_S`] (its duration, s).
    TooLong(f64),
    /// A speed, period or coordinate that cannot be planned.
    Invalid(&'static str),
}

impl Line {
    /// The line from `start` to `target` at `speed_mm_s`, sampled every `dt` s.
    pub fn plan(start: &Pose, target: &Pose, speed_mm_s: f64, dt: f64) -> Result<Self, LineError> {
        if !(speed_mm_s.is_finite() && speed_mm_s > 0.0) {
            return Err(LineError::Invalid("speed_mm_s"));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LineError::Invalid("period"));
        }
        let p0 = start.translation.vector;
        let dp = target.translation.vector - p0;
        let len = dp.norm();
        if !len.is_finite() {
            return Err(LineError::Invalid("pose"));
        }
        let (v, a) = (speed_mm_s * 1e-3, LINE_ACCEL_M_S2);
        let (ta, tc) = if v * v / a >= len { ((len / a).sqrt(), 0.0) } else { (v / a, (len - v * v / a) / v) };
        let vp = if tc == 0.0 { a * ta } else { v };
        let total = 2.0 * ta + tc;
        // Bounded before anything of the line's size exists.
        if !(0.0..=MAX_MOTION_S).contains(&total) {
            return Err(LineError::TooLong(total));
        }
        let steps = ((total / dt).ceil() as usize).max(1);
        Ok(Self {
            p0,
            dp,
            q0: to_isometry(start).rotation,
            q1: to_isometry(target).rotation,
            len,
            a,
            vp,
            ta,
            tc,
            total,
            dt,
            steps,
        })
    }

    /// The pose of set-point `i` (0: the start; `steps`: the target).
    pub fn at(&self, i: usize) -> Pose {
        let (a, ta, tc, vp, total, len) = (self.a, self.ta, self.tc, self.vp, self.total, self.len);
        let t = (i as f64 * self.dt).min(total);
        let d = if t < ta {
            0.5 * a * t * t
        } else if t < ta + tc {
            0.5 * vp * ta + vp * (t - ta)
        } else {
            let r = total - t;
            len - 0.5 * a * r * r
        };
        let s = if len > 0.0 { (d / len).clamp(0.0, 1.0) } else { 1.0 };
        let s = if i >= self.steps { 1.0 } else { s };
        let rot = self.q0.slerp(&self.q1, s);
        from_isometry(&Isometry3::from_parts(Translation3::from(self.p0 + self.dp * s), rot))
    }

    /// Duration (s).
    #[cfg(test)]
    pub fn duration_s(&self) -> f64 {
        self.total
    }
}

/// Why the target cannot be reached, in words ("the target (…) mm is out of reach …").
pub(crate) fn refusal(target: &Pose, reach: Reach) -> CommandReply {
    let p = target.translation.vector * 1e3;
    let hint =
        if reach == Reach::ConfigurationChange { ": a straight line cannot get there (use move_joint)" } else { "" };
    CommandReply::err(
        ReplyCode::Refused,
        format!("the target ({:.1}, {:.1}, {:.1}) mm {}{hint}", p.x, p.y, p.z, reach.why()),
    )
}

/// The refusal of a line that is not planned.
pub(crate) fn line_refusal(e: LineError) -> CommandReply {
    match e {
        LineError::TooLong(s) => CommandReply::err(
            ReplyCode::TooLarge,
            format!("the line would take {s:.0} s, longer than {MAX_MOTION_S:.0} s (MAX_MOTION_S): move faster"),
        ),
        LineError::Invalid(what) => CommandReply::err(ReplyCode::InvalidValue, format!("`{what}` cannot be planned")),
    }
}

/// A line may start only from a homed robot at rest.
pub(crate) fn startable(homed: bool, group: GroupState) -> Result<(), CommandReply> {
    if homed && group == GroupState::Standby {
        Ok(())
    } else {
        Err(CommandReply::err(
            ReplyCode::Refused,
            format!("`move linear` needs a homed robot in standby (it is {group:?})"),
        ))
    }
}

/// The line as a path of the pipeline.
pub(crate) fn path(line: Line) -> Arc<dyn super::pipeline::PathSource> {
    let steps = line.steps;
    Arc::new(super::pipeline::PosePath { len: steps, at: move |i| line.at(i + 1) })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use zenarm_kinematics::model::presets;

    use super::*;

    #[test]
    fn the_line_is_sampled_once_per_period_and_ends_on_the_target() {
        let m = presets::rx60();
        let start = m.fk(&[0.3, 0.6, 1.4, 0.0, 0.7, 0.0]).unwrap();
        let mut target = start;
        target.translation.vector.x += 0.05;
        for dt in [1e-3, 4e-3] {
            let l = Line::plan(&start, &target, 100.0, dt).unwrap();
            // 50 mm at 100 mm/s, 1 m/s²: 0.1 s up, 0.4 s cruise, 0.1 s down.
            assert!((l.duration_s() - 0.6).abs() < 1e-12);
            assert_eq!(l.steps, (0.6 / dt).ceil() as usize);
            assert!((l.at(l.steps).translation.vector - target.translation.vector).norm() < 1e-15);
            // The speed between samples never exceeds the path speed.
            let peak = (0..l.steps)
                .map(|i| (l.at(i + 1).translation.vector - l.at(i).translation.vector).norm() / dt)
                .fold(0.0, f64::max);
            assert!(peak <= 0.1 + 1e-9, "{peak}");
        }
    }

    #[test]
    fn a_crawl_or_a_far_target_is_refused_before_it_is_sampled() {
        let m = presets::rx60();
        let start = m.fk(&[0.3, 0.6, 1.4, 0.0, 0.7, 0.0]).unwrap();
        let mut target = start;
        target.translation.vector.x += 0.05;
        // The 1e-12 and 1e-300 mm/s: a Vec of 10²⁰ set-points before the fix.
        for speed in [1e-12, 1e-300] {
            assert!(matches!(Line::plan(&start, &target, speed, 1e-3), Err(LineError::TooLong(_))));
        }
        let mut far = start;
        far.translation.vector.x = 1e308;
        assert!(Line::plan(&start, &far, 100.0, 1e-3).is_err());
        assert!(Line::plan(&start, &target, f64::NAN, 1e-3).is_err());
    }
}
