//! Acceleration-limited re-timing of a planned path.
//!
//! A learned planner's trajectory is a few poses 1 s apart; the tracker drives towards the speed
//! the first segment implies, however far it is from the ego's current speed, so a plan that
//! starts faster than the ego moves gives the devkit's comfort metric accelerations of 5-6 m/s²
//! (its bound is 2.40). Re-timing keeps the plan's path and lets the speed along it rise from the
//! current speed at no more than a bound, never faster than the plan's own speed; braking is
//! kept as planned.

/// Sub-steps per plan step of the speed integration.
const SUBSTEPS: usize = 20;

/// Re-times `poses` (rear-axle `(x, y, heading)` at `dt`, `2·dt`, … after `start`) so the speed
/// along their path starts at `v0` and rises by at most `max_accel` m/s² while never exceeding
/// the plan's speed on each segment. Returns as many poses, at the same times, each on the
/// plan's path at or behind the plan's own progress. `max_accel <= 0` returns `poses` unchanged.
pub fn limit_acceleration(
    start: [f64; 3],
    poses: &[[f64; 3]],
    v0: f64,
    dt: f64,
    max_accel: f64,
) -> Vec<[f64; 3]> {
    if max_accel <= 0.0 || poses.is_empty() || dt <= 0.0 {
        return poses.to_vec();
    }
    let path: Vec<[f64; 3]> = std::iter::once(start)
        .chain(poses.iter().copied())
        .collect();
    let mut arc = vec![0.0; path.len()];
    for k in 1..path.len() {
        arc[k] = arc[k - 1] + (path[k][0] - path[k - 1][0]).hypot(path[k][1] - path[k - 1][1]);
    }
    let h = dt / SUBSTEPS as f64;
    let (mut v, mut s) = (v0.max(0.0), 0.0);
    let mut out = Vec::with_capacity(poses.len());
    for k in 1..path.len() {
        let plan_v = (arc[k] - arc[k - 1]) / dt;
        for _ in 0..SUBSTEPS {
            // The speed over this sub-step: the accelerated speed at its end, capped by the plan.
            let next = (v + max_accel * h).min(plan_v);
            s += 0.5 * (v.min(plan_v) + next) * h;
            v = next;
        }
        // Never ahead of the plan (rounding): the plan's progress bounds the re-timed one.
        s = s.min(arc[k]);
        out.push(point_at(&path, &arc, s));
    }
    out
}

/// The pose at arc length `s` along the polyline `path` (cumulative lengths `arc`): position
/// interpolated linearly, heading along the shortest turn between the segment's end headings.
fn point_at(path: &[[f64; 3]], arc: &[f64], s: f64) -> [f64; 3] {
    let last = path.len() - 1;
    let k = (1..=last).find(|&k| arc[k] >= s).unwrap_or(last);
    let (a, b) = (path[k - 1], path[k]);
    let len = arc[k] - arc[k - 1];
    if len < 1e-9 {
        return b;
    }
    let f = ((s - arc[k - 1]) / len).clamp(0.0, 1.0);
    let dh = crate::geometry::wrap_angle(b[2] - a[2]);
    [
        a[0] + f * (b[0] - a[0]),
        a[1] + f * (b[1] - a[1]),
        a[2] + f * dh,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(speeds: &[f64], dt: f64) -> Vec<[f64; 3]> {
        let mut x = 0.0;
        speeds
            .iter()
            .map(|v| {
                x += v * dt;
                [x, 0.0, 0.0]
            })
            .collect()
    }

    #[test]
    fn a_plan_at_the_current_speed_is_unchanged() {
        let plan = straight(&[10.0; 8], 1.0);
        let out = limit_acceleration([0.0; 3], &plan, 10.0, 1.0, 2.0);
        for (o, p) in out.iter().zip(&plan) {
            assert!((o[0] - p[0]).abs() < 1e-9, "{o:?} vs {p:?}");
        }
    }

    #[test]
    fn a_start_from_standstill_ramps_at_the_bound() {
        // Plan: 4 m/s from t = 0 (4, 8, 12, 16 m). Re-timed at 2 m/s² from 0: v = 2t until
        // t = 2 s, then 4 m/s: s(1) = 1, s(2) = 4, s(3) = 8, s(4) = 12 (by hand).
        let plan = straight(&[4.0; 4], 1.0);
        let out = limit_acceleration([0.0; 3], &plan, 0.0, 1.0, 2.0);
        for (o, want) in out.iter().zip([1.0, 4.0, 8.0, 12.0]) {
            assert!((o[0] - want).abs() < 1e-9, "{out:?}");
            assert_eq!(o[1], 0.0);
        }
    }

    #[test]
    fn braking_is_kept_and_a_cap_of_zero_is_off() {
        // Decelerating plan from the current speed: the plan's speed is below the ramp
        // everywhere, so every pose stays where the plan put it.
        let plan = straight(&[8.0, 6.0, 3.0, 0.0, 0.0], 1.0);
        let out = limit_acceleration([0.0; 3], &plan, 8.0, 1.0, 2.0);
        for (o, p) in out.iter().zip(&plan) {
            assert!((o[0] - p[0]).abs() < 1e-9, "{out:?}");
        }
        let fast = straight(&[9.0; 3], 1.0);
        assert_eq!(limit_acceleration([0.0; 3], &fast, 0.0, 1.0, 0.0), fast);
    }

    #[test]
    fn retimed_poses_stay_on_a_curved_path() {
        // A quarter circle of radius 20 m covered at 6 m/s from standstill: each re-timed pose
        // lies on the chord polyline, its heading between the ends' (0 .. π/2).
        let r = 20.0;
        let n = 6;
        let ang = |k: usize| k as f64 * std::f64::consts::FRAC_PI_2 / n as f64;
        let plan: Vec<[f64; 3]> = (1..=n)
            .map(|k| [r * ang(k).sin(), r * (1.0 - ang(k).cos()), ang(k)])
            .collect();
        let out = limit_acceleration([0.0; 3], &plan, 0.0, 1.0, 1.5);
        assert_eq!(out.len(), plan.len());
        let mut prev_h = 0.0;
        for o in &out {
            let rr = o[0].hypot(o[1] - r);
            // Chords of a 15° arc sag at most r (1 − cos 7.5°) ≈ 0.17 m inside the circle.
            assert!(rr <= r + 1e-9 && rr > r - 0.18, "{o:?}: {rr}");
            assert!(o[2] >= prev_h - 1e-12 && o[2] <= std::f64::consts::FRAC_PI_2 + 1e-12);
            prev_h = o[2];
        }
        // From standstill at 1.5 m/s² the first second covers 0.75 m.
        assert!(
            (out[0][0].hypot(out[0][1]) - 0.75).abs() < 1e-3,
            "{:?}",
            out[0]
        );
    }
}
