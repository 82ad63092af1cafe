//! The devkit's lane paths: `extract_discrete_polyline` (a baseline's vertices with their
//! headings) and `InterpolatedPath` as `create_path_from_se2` builds it, with the
//! `trim_path` / `trim_path_up_to_progress` cuts. Shared by the IDM planner and the IDM agents.
//!
//! Devkit quirks reproduced: `create_path_from_se2` zips n states with n−1 "repeated" flags, so
//! the last state is always dropped, and a state is dropped when the next one is within 1e-8 m
//! of it (`np.isclose(diff, 0)`); headings are interpolated linearly after `np.unwrap`.

use carp_ingest::map::Point2;

use crate::vehicle::principal_value;

/// A baseline's vertices with the heading of each to its successor, the last repeating the
/// one before (`compute_linestring_heading`); empty for fewer than two vertices.
pub fn discrete_path(baseline: &[Point2]) -> Vec<[f64; 3]> {
    if baseline.len() < 2 {
        return Vec::new();
    }
    let n = baseline.len();
    (0..n)
        .map(|i| {
            let (u, v) = if i + 1 < n {
                (baseline[i], baseline[i + 1])
            } else {
                (baseline[i - 1], baseline[i])
            };
            [
                baseline[i][0],
                baseline[i][1],
                (v[1] - u[1]).atan2(v[0] - u[0]),
            ]
        })
        .collect()
}

/// A path of `(progress, x, y, heading)` states, interpolated linearly in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct InterpolatedPath {
    states: Vec<[f64; 4]>,
    unwrapped: Vec<f64>,
}

impl InterpolatedPath {
    /// `create_path_from_se2(poses)`: progress from 0 by the Euclidean steps, the last pose and
    /// any pose followed by a coincident one dropped. `None` when fewer than two states remain
    /// (the devkit asserts "Path has to has more than 1 element!").
    pub fn from_poses(poses: &[[f64; 3]]) -> Option<Self> {
        let mut progress = Vec::with_capacity(poses.len());
        let mut acc = 0.0;
        for (i, p) in poses.iter().enumerate() {
            if i > 0 {
                acc += (p[0] - poses[i - 1][0]).hypot(p[1] - poses[i - 1][1]);
            }
            progress.push(acc);
        }
        let states: Vec<[f64; 4]> = (0..poses.len().saturating_sub(1))
            .filter(|&i| (progress[i + 1] - progress[i]).abs() > 1e-8)
            .map(|i| [progress[i], poses[i][0], poses[i][1], poses[i][2]])
            .collect();
        if states.len() < 2 {
            return None;
        }
        let mut unwrapped: Vec<f64> = Vec::with_capacity(states.len());
        for s in &states {
            let h = match unwrapped.last() {
                Some(&prev) => prev + principal_value(s[3] - prev),
                None => s[3],
            };
            unwrapped.push(h);
        }
        Some(InterpolatedPath { states, unwrapped })
    }

    /// The sampled states `(progress, x, y, heading)`.
    pub fn states(&self) -> &[[f64; 4]] {
        &self.states
    }

    /// Progress of the first state.
    pub fn start(&self) -> f64 {
        self.states[0][0]
    }

    /// Progress of the last state.
    pub fn end(&self) -> f64 {
        self.states[self.states.len() - 1][0]
    }

    /// `progress` clamped to the path.
    pub fn clamp(&self, p: f64) -> f64 {
        self.start().max(p.min(self.end()))
    }

    /// `(x, y, heading)` at `progress` (inside the path), linear in x, y and unwrapped heading
    /// (scipy `interp1d`: the segment found by a left search, clipped to the first and last).
    pub fn at(&self, progress: f64) -> [f64; 3] {
        let st = &self.states;
        let i = st
            .partition_point(|s| s[0] < progress)
            .clamp(1, st.len() - 1);
        let (a, b) = (&st[i - 1], &st[i]);
        let w = if b[0] > a[0] {
            (progress - a[0]) / (b[0] - a[0])
        } else {
            0.0
        };
        let h = self.unwrapped[i - 1] + w * (self.unwrapped[i] - self.unwrapped[i - 1]);
        [
            a[1] + w * (b[1] - a[1]),
            a[2] + w * (b[2] - a[2]),
            principal_value(h),
        ]
    }

    /// `trim_path(path, start, end)` as points: the interpolated start, the states strictly
    /// inside, the interpolated end (the last or first two states at the degenerate ends).
    pub fn trim(&self, start: f64, end: f64) -> Vec<Point2> {
        let st = &self.states;
        let xy = |s: &[f64; 4]| [s[1], s[2]];
        let Some(front) = st.iter().position(|s| s[0] > start) else {
            return st[st.len() - 2..].iter().map(xy).collect();
        };
        let Some(tail) = st.iter().rposition(|s| s[0] < end) else {
            return st[..2].iter().map(xy).collect();
        };
        let a = self.at(start);
        let b = self.at(end);
        let mut out = vec![[a[0], a[1]]];
        if front <= tail {
            out.extend(st[front..=tail].iter().map(xy));
        }
        out.push([b[0], b[1]]);
        out
    }

    /// `trim_path_up_to_progress(path, progress)` as poses: the interpolated pose at
    /// `progress`, then every state beyond it (the last two states when none is).
    pub fn trim_up_to(&self, progress: f64) -> Vec<[f64; 3]> {
        let st = &self.states;
        let pose = |s: &[f64; 4]| [s[1], s[2], s[3]];
        match st.iter().position(|s| s[0] > progress) {
            Some(i) => std::iter::once(self.at(progress))
                .chain(st[i..].iter().map(pose))
                .collect(),
            None => st[st.len() - 2..].iter().map(pose).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn create_path_drops_the_last_and_repeated_states() {
        // 4 poses, the 2nd and 3rd coincide: state 1 (followed by a coincident one) and the
        // last are dropped, leaving poses 0 and 2 at progress 0 and 1.
        let poses = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 0.0, 0.5],
            [1.0, 2.0, 1.0],
        ];
        let p = InterpolatedPath::from_poses(&poses).unwrap();
        assert_eq!(p.states(), &[[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.5]]);
        // A 2-pose baseline gives one state: the devkit's "Path has to has more than 1 element".
        assert!(InterpolatedPath::from_poses(&poses[..2]).is_none());
    }

    #[test]
    fn headings_interpolate_across_the_wrap() {
        let poses = [[0.0, 0.0, 3.1], [1.0, 0.0, -3.1], [2.0, 0.0, -3.1]];
        let p = InterpolatedPath::from_poses(&poses).unwrap();
        // Unwrapped: 3.1 → 2π − 3.1 ≈ 3.183; the midpoint is π (principal value ±π).
        let h = p.at(0.5)[2];
        assert!((h.abs() - std::f64::consts::PI).abs() < 1e-9, "{h}");
        assert_eq!(p.trim_up_to(0.25).len(), 2);
        assert_eq!(p.trim_up_to(5.0), vec![[0.0, 0.0, 3.1], [1.0, 0.0, -3.1]]);
        assert_eq!(
            discrete_path(&[[0.0, 0.0], [0.0, 1.0]])[1][2],
            std::f64::consts::FRAC_PI_2
        );
    }
}
