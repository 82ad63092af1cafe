//! The planner output: timestamped rear-axle poses with speeds, and its interpolation to the
//! 0.1 s simulation grid.

use crate::geometry::wrap_angle;

/// One trajectory sample (rear axle, UTM frame).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrajectoryPoint {
    /// Time, seconds on the scenario clock.
    pub t: f64,
    /// Rear-axle x.
    pub x: f64,
    /// Rear-axle y.
    pub y: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Longitudinal speed, m/s.
    pub v: f64,
}

/// A planned trajectory: samples with strictly increasing `t`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Samples, sorted by time.
    pub points: Vec<TrajectoryPoint>,
}

impl Trajectory {
    /// Builds a trajectory from samples, sorting them by time and dropping duplicate times.
    pub fn new(mut points: Vec<TrajectoryPoint>) -> Self {
        points.retain(|p| p.t.is_finite() && p.x.is_finite() && p.y.is_finite());
        points.sort_by(|a, b| a.t.total_cmp(&b.t));
        points.dedup_by(|b, a| (b.t - a.t).abs() < 1e-9);
        Trajectory { points }
    }

    /// Builds a trajectory from poses `(x, y, heading)` at times `t0 + (i+1)·dt` preceded by
    /// the current state at `t0`, with speeds from finite differences.
    pub fn from_poses(t0: f64, start: TrajectoryPoint, poses: &[[f64; 3]], dt: f64) -> Self {
        let mut pts = vec![TrajectoryPoint { t: t0, ..start }];
        for (i, p) in poses.iter().enumerate() {
            pts.push(TrajectoryPoint {
                t: t0 + (i + 1) as f64 * dt,
                x: p[0],
                y: p[1],
                heading: p[2],
                v: 0.0,
            });
        }
        for i in 1..pts.len() {
            let d = (pts[i].x - pts[i - 1].x).hypot(pts[i].y - pts[i - 1].y);
            pts[i].v = d / dt;
        }
        Trajectory::new(pts)
    }

    /// Time of the first sample.
    pub fn start_time(&self) -> Option<f64> {
        self.points.first().map(|p| p.t)
    }

    /// Time of the last sample.
    pub fn end_time(&self) -> Option<f64> {
        self.points.last().map(|p| p.t)
    }

    /// State at time `t`: linear in position and speed, shortest-arc in heading; clamped to
    /// the first/last sample outside the covered span. `None` when empty.
    pub fn state_at(&self, t: f64) -> Option<TrajectoryPoint> {
        let pts = &self.points;
        let first = *pts.first()?;
        let last = *pts.last()?;
        if t <= first.t {
            return Some(TrajectoryPoint { t, ..first });
        }
        if t >= last.t {
            return Some(TrajectoryPoint { t, ..last });
        }
        let i = pts.partition_point(|p| p.t <= t);
        let (a, b) = (pts[i - 1], pts[i]);
        let w = (t - a.t) / (b.t - a.t);
        Some(TrajectoryPoint {
            t,
            x: a.x + w * (b.x - a.x),
            y: a.y + w * (b.y - a.y),
            heading: wrap_angle(a.heading + w * wrap_angle(b.heading - a.heading)),
            v: a.v + w * (b.v - a.v),
        })
    }

    /// Samples at `t0, t0 + dt, …` for `n` points.
    pub fn resample(&self, t0: f64, dt: f64, n: usize) -> Vec<TrajectoryPoint> {
        (0..n)
            .filter_map(|k| self.state_at(t0 + k as f64 * dt))
            .collect()
    }
}
