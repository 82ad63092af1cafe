//! Predicted vehicles kept on the lanes' centre lines (`model.lane_snap`).
//!
//! The transition model regresses each agent's future from s_0 with an L1 loss, so where an
//! agent's choice at a junction is not announced (straight on or turning) its prediction blends
//! the two and cuts between the lanes, sometimes through a car waiting at the stop line
//! (`docs/planner-diagnostics.md`, "Followers kept behind their leaders"). This post-process
//! moves each predicted vehicle position sideways onto the nearest centre line of a lane or
//! connector of the sample whose direction agrees with the predicted heading (within 45
//! degrees) and lies within [`SNAP_M`]; positions farther from any lane (off the map crop, in a
//! car park) are left alone, as are pedestrians and cyclists. Not in the paper.

use carp_cache::batch::{D_A, D_M};

/// How far sideways a predicted position may be moved onto a centre line (metres): one lane
/// width. Chosen on run7's training split (expert overlaps 5.2 % at 1.75 m, 4.7 % at 2.5 m,
/// 4.3 % at 3.5 m, 4.2 % at 5 m).
pub const SNAP_M: f32 = 3.5;
/// The centre line's direction must be within 45 degrees of the predicted heading.
pub const SNAP_COS: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// A position may lie this far beyond either end of a centre-line segment and still be moved
/// sideways onto its line (metres): the gap at the outside of a polyline's bend.
pub const END_SLACK_M: f32 = 1.0;
/// Agent category of vehicles (the devkit's `TrackedObjectType.VEHICLE`).
const VEHICLE: f32 = 0.0;

/// Sample tensors the snap reads, flat row-major as [`crate::tensors::BatchTensors`] holds them.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Agent history [B, N, H1, D_A].
    pub agents: &'a [f32],
    /// Agent validity [B, N, H1] (> 0.5 = valid).
    pub agents_valid: &'a [f32],
    /// Lanes [B, M, NP, 3 D_M]: each point's centre block first.
    pub lanes: &'a [f32],
    /// Lane point validity [B, M, NP].
    pub lanes_valid: &'a [f32],
}

/// Moves the vehicles' positions of `pred` ([B, N, T, 3]: x, y, heading) sideways onto the
/// nearest agreeing centre line within [`SNAP_M`], headings kept. Returns the points moved.
pub fn snap_to_lanes(
    sc: Scene<'_>,
    (b, n, h1, t, m, np): (usize, usize, usize, usize, usize, usize),
    pred: &mut [f32],
) -> usize {
    let mut moved = 0;
    for s in 0..b {
        // Centre-line segments of the sample: start, unit direction, length.
        let mut segs: Vec<[f32; 5]> = vec![];
        for e in 0..m {
            let base = (s * m + e) * np;
            for k in 0..np.saturating_sub(1) {
                if sc.lanes_valid[base + k] < 0.5 || sc.lanes_valid[base + k + 1] < 0.5 {
                    continue;
                }
                let p = &sc.lanes[(base + k) * 3 * D_M..];
                let q = &sc.lanes[(base + k + 1) * 3 * D_M..];
                let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                let len = dx.hypot(dy);
                if len > 1e-3 {
                    segs.push([p[0], p[1], dx / len, dy / len, len]);
                }
            }
        }
        for a in 0..n {
            let f = (s * n + a) * h1 + h1 - 1;
            if sc.agents_valid[f] < 0.5 || sc.agents[f * D_A + 9].round() != VEHICLE {
                continue;
            }
            for k in 0..t {
                let p = ((s * n + a) * t + k) * 3;
                let (x, y) = (pred[p], pred[p + 1]);
                let (hs, hc) = pred[p + 2].sin_cos();
                // The nearest agreeing line: the signed sideways offset to remove.
                let mut best: Option<(f32, f32, f32)> = None;
                for g in &segs {
                    if g[2] * hc + g[3] * hs < SNAP_COS {
                        continue;
                    }
                    let (rx, ry) = (x - g[0], y - g[1]);
                    let along = rx * g[2] + ry * g[3];
                    if along < -END_SLACK_M || along > g[4] + END_SLACK_M {
                        continue;
                    }
                    let side = rx * g[3] - ry * g[2];
                    if side.abs() <= SNAP_M && best.is_none_or(|(d, _, _)| side.abs() < d) {
                        best = Some((side.abs(), side * g[3], -side * g[2]));
                    }
                }
                if let Some((_, ox, oy)) = best.filter(|(d, _, _)| *d > 1e-4) {
                    pred[p] -= ox;
                    pred[p + 1] -= oy;
                    moved += 1;
                }
            }
        }
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lanes as polylines of (x, y) centre points (direction from point to point), 5 points
    /// each; agents as (category) with one history frame; one predicted step each.
    struct Case {
        agents: Vec<f32>,
        valid: Vec<f32>,
        lanes: Vec<f32>,
        lanes_valid: Vec<f32>,
        n: usize,
        m: usize,
    }

    const NP: usize = 5;

    fn case(lanes: &[[(f32, f32); NP]], categories: &[f32]) -> Case {
        let mut l = vec![];
        for lane in lanes {
            for k in 0..NP {
                let (x, y) = lane[k];
                let (nx, ny) = lane[(k + 1).min(NP - 1)];
                let h = (ny - y).atan2(nx - x);
                let mut point = vec![0.0; 3 * D_M];
                point[..4].copy_from_slice(&[x, y, h.cos(), h.sin()]);
                point[D_M - 1] = 1.0;
                l.extend(point);
            }
        }
        let mut agents = vec![];
        for &c in categories {
            let mut a = vec![0.0; D_A];
            a[2] = 1.0;
            a[9] = c;
            agents.extend(a);
        }
        Case {
            agents,
            valid: vec![1.0; categories.len()],
            lanes_valid: vec![1.0; lanes.len() * NP],
            lanes: l,
            n: categories.len(),
            m: lanes.len(),
        }
    }

    fn run(c: &Case, pred: &mut [f32]) -> usize {
        let sc = Scene {
            agents: &c.agents,
            agents_valid: &c.valid,
            lanes: &c.lanes,
            lanes_valid: &c.lanes_valid,
        };
        snap_to_lanes(sc, (1, c.n, 1, 1, c.m, NP), pred)
    }

    /// A straight lane along +x at height `y`, from x = -10 to 10.
    fn straight(y: f32) -> [(f32, f32); NP] {
        [(-10.0, y), (-5.0, y), (0.0, y), (5.0, y), (10.0, y)]
    }

    #[test]
    fn a_vehicle_beside_an_agreeing_line_is_moved_sideways_onto_it() {
        let c = case(&[straight(0.0)], &[VEHICLE, VEHICLE, VEHICLE]);
        // 1.2 m beside it heading 20 degrees; 3.4 m (within reach); 3.6 m (beyond).
        let h = 20f32.to_radians();
        let mut p = vec![3.0, 1.2, h, -2.0, -3.4, 0.0, 4.0, 3.6, 0.0];
        assert_eq!(run(&c, &mut p), 2);
        assert_eq!(&p[..3], &[3.0, 0.0, h], "moved sideways only, heading kept");
        assert_eq!(&p[3..6], &[-2.0, 0.0, 0.0]);
        assert_eq!(&p[6..], &[4.0, 3.6, 0.0]);
    }

    #[test]
    fn the_nearest_of_two_lines_wins_and_a_bend_is_followed() {
        // Lanes at y = 0 and y = 3.5: a point at y = 2 is 1.5 m from the upper one.
        let c = case(&[straight(0.0), straight(3.5)], &[VEHICLE]);
        let mut p = vec![1.0, 2.0, 0.0];
        run(&c, &mut p);
        assert!(
            (p[1] - 3.5).abs() < 1e-6 && (p[0] - 1.0).abs() < 1e-6,
            "{p:?}"
        );
        // A lane turning left by 90 degrees at (0, 0): a point heading north 1 m right of
        // its second leg (x = 1, y = 6) goes onto it at (0, 6).
        let bend = [
            (-10.0, 0.0),
            (-5.0, 0.0),
            (0.0, 0.0),
            (0.0, 5.0),
            (0.0, 10.0),
        ];
        let c = case(&[bend], &[VEHICLE]);
        let mut p = vec![1.0, 6.0, std::f32::consts::FRAC_PI_2];
        run(&c, &mut p);
        assert!(p[0].abs() < 1e-5 && (p[1] - 6.0).abs() < 1e-5, "{p:?}");
    }

    #[test]
    fn disagreeing_lines_far_ends_other_road_users_and_padding_are_left_alone() {
        let c = case(&[straight(0.0)], &[VEHICLE]);
        // Heading 50 degrees off the line (cos 0.64 < 0.707); beyond the end by 1.5 m.
        for q in [
            [3.0, 1.0, 50f32.to_radians()],
            [11.5, 1.0, 0.0],
            [-11.5, 1.0, 0.0],
        ] {
            let mut p = q.to_vec();
            assert_eq!(run(&c, &mut p), 0, "{q:?}");
        }
        // Within the slack beyond the end (0.8 m): moved sideways.
        let mut p = vec![10.8, 1.0, 0.0];
        assert_eq!(run(&c, &mut p), 1);
        assert_eq!(&p[..2], &[10.8, 0.0]);
        // A pedestrian (category 1) and a cyclist (2) stay where predicted.
        let c = case(&[straight(0.0)], &[1.0, 2.0]);
        let mut p = vec![3.0, 1.0, 0.0, 3.0, 1.0, 0.0];
        assert_eq!(run(&c, &mut p), 0);
        // Padded lane points (validity 0) are no line; an absent agent is not moved.
        let mut c = case(&[straight(0.0)], &[VEHICLE]);
        c.lanes_valid = vec![0.0; NP];
        let mut p = vec![3.0, 1.0, 0.0];
        assert_eq!(run(&c, &mut p), 0);
        let mut c = case(&[straight(0.0)], &[VEHICLE]);
        c.valid[0] = 0.0;
        assert_eq!(run(&c, &mut p), 0);
    }
}
