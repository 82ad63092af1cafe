//! Followers kept behind their leaders in the transition model's predictions (`model.leader_clamp`).
//!
//! The transition model predicts every agent from s_0 alone, each one's future decoded from its
//! own token, so nothing stops a car closing on a standing queue from being predicted through the
//! car ahead of it. On generated data that is the part of the expert-overlap rate that the light
//! inputs do not move: cars behind a standing ego predicted to stop too late
//! (`docs/planner-diagnostics.md`). This post-process keeps each follower, along its present
//! heading, at least [`GAP_M`] (or its present gap, where that is less) behind its leader's
//! predicted rear, never behind its own present position. The leader is the nearest vehicle ahead at s_0 in the follower's way (centre within
//! half the two widths of its heading line, heading within 30 degrees, no further than the
//! follower covers at constant velocity); for the ego, whose future the non-reactive model does
//! not know, its present acceleration held along its heading until it stands (a braking ego is
//! predicted to stop, as the logged followers of one do). Not in the paper.

use carp_cache::batch::D_A;

use crate::agent_light::{ALIGN_COS, REACH_M};
use crate::rewards::{DEFAULT_EGO_SIZE, REAR_AXLE_TO_CENTER};

/// The least bumper-to-bumper gap a follower keeps to its leader (metres), unless it stands
/// closer at s_0: then it keeps that gap (a tight queue is not pushed apart).
pub const GAP_M: f32 = 1.0;

/// The s_0 tensors the clamp reads, flat row-major as in [`carp_cache::Batch`]: agents
/// [B, N, H1, D_A] with validity [B, N, H1], ego history [B, H1, D_A] with validity [B, H1]
/// (validity > 0.5 = valid).
#[derive(Debug, Clone, Copy)]
pub struct Present<'a> {
    /// Agent history.
    pub agents: &'a [f32],
    /// Agent history validity.
    pub agents_valid: &'a [f32],
    /// Ego history (rear axle).
    pub ego: &'a [f32],
    /// Ego history validity.
    pub ego_valid: &'a [f32],
}

/// The ego's acceleration is held within these bounds (m/s^2): a history's finite difference
/// beyond them is noise.
pub const EGO_ACCEL: (f32, f32) = (-6.0, 2.0);

/// A vehicle at s_0: box centre, unit heading, velocity, half length, half width, and for the
/// ego its speed along its heading and acceleration.
#[derive(Debug, Clone, Copy)]
struct Vehicle {
    c: (f32, f32),
    u: (f32, f32),
    v: (f32, f32),
    hl: f32,
    hw: f32,
    lon: (f32, f32),
}

/// Distance covered in `time` seconds from speed `v` at constant acceleration `a`, ending at a
/// stop (never reversing).
fn travelled(v: f32, a: f32, time: f32) -> f32 {
    let v = v.max(0.0);
    if a < 0.0 && v + a * time <= 0.0 {
        v * v / (-2.0 * a)
    } else {
        v * time + 0.5 * a * time * time
    }
}

fn vehicle(p: &[f32], rear_offset: f32, size: (f32, f32)) -> Vehicle {
    let norm = (p[2] * p[2] + p[3] * p[3]).sqrt().max(1e-6);
    let u = (p[2] / norm, p[3] / norm);
    Vehicle {
        c: (p[0] + rear_offset * u.0, p[1] + rear_offset * u.1),
        u,
        v: (p[4], p[5]),
        hl: 0.5 * size.0.max(0.1),
        hw: 0.5 * size.1.max(0.1),
        lon: (p[4] * u.0 + p[5] * u.1, 0.0),
    }
}

/// Clamps `pred` ([B, N, T, 3] anchor-frame x, y, heading, as
/// [`crate::model::transition::TransitionModel::forward`] gives) in place, `dt` seconds per
/// step. Returns how many (agent, step) points it moved.
pub fn clamp_to_leaders(
    s0: Present<'_>,
    (b, n, h1, t): (usize, usize, usize, usize),
    dt: f32,
    pred: &mut [f32],
) -> usize {
    let mut moved = 0;
    for s in 0..b {
        // The present vehicles: agents 0..n, the ego at n.
        let mut veh: Vec<Option<Vehicle>> = (0..n)
            .map(|a| {
                let f = (s * n + a) * h1 + h1 - 1;
                (s0.agents_valid[f] > 0.5).then(|| {
                    let p = &s0.agents[f * D_A..(f + 1) * D_A];
                    vehicle(p, 0.0, (p[6], p[7]))
                })
            })
            .collect();
        let f = s * h1 + h1 - 1;
        veh.push((s0.ego_valid[f] > 0.5).then(|| {
            let p = &s0.ego[f * D_A..(f + 1) * D_A];
            let size = if p[6] > 0.0 && p[7] > 0.0 {
                (p[6], p[7])
            } else {
                DEFAULT_EGO_SIZE
            };
            let mut e = vehicle(p, REAR_AXLE_TO_CENTER, size);
            // Acceleration from the last two valid history frames (channel 8: time, s).
            if h1 >= 2 && s0.ego_valid[f - 1] > 0.5 {
                let q = &s0.ego[(f - 1) * D_A..f * D_A];
                let dt_h = p[8] - q[8];
                if dt_h > 1e-3 {
                    let a = (e.lon.0 - (q[4] * e.u.0 + q[5] * e.u.1)) / dt_h;
                    e.lon.1 = a.clamp(EGO_ACCEL.0, EGO_ACCEL.1);
                }
            }
            e
        }));
        let horizon = t as f32 * dt;
        let leaders: Vec<Option<usize>> = (0..n).map(|a| leader(&veh, a, horizon)).collect();
        // Leaders are clamped before their followers: passes until nothing moves (a queue of k
        // cars needs k passes in the worst order; points only move back, so this ends).
        for _ in 0..n.max(1) {
            let mut changed = false;
            for a in 0..n {
                let (Some(me), Some(j)) = (veh[a], leaders[a]) else {
                    continue;
                };
                let lead = veh[j].expect("a leader is present");
                // The gap kept: GAP_M, or the present bumper-to-bumper gap where that is less
                // (a queue standing closer is not pushed apart).
                let (rx0, ry0) = (lead.c.0 - me.c.0, lead.c.1 - me.c.1);
                let gap = GAP_M.min(rx0 * me.u.0 + ry0 * me.u.1 - me.hl - lead.hl);
                for k in 0..t {
                    let centre = if j == n {
                        let d = travelled(lead.lon.0, lead.lon.1, (k + 1) as f32 * dt);
                        (lead.c.0 + d * lead.u.0, lead.c.1 + d * lead.u.1)
                    } else {
                        let p = ((s * n + j) * t + k) * 3;
                        (pred[p], pred[p + 1])
                    };
                    let (rx, ry) = (centre.0 - me.c.0, centre.1 - me.c.1);
                    if (rx * me.u.1 - ry * me.u.0).abs() > me.hw + lead.hw {
                        continue; // the leader has left the follower's way at this step
                    }
                    let cap = (rx * me.u.0 + ry * me.u.1) - me.hl - lead.hl - gap;
                    let p = ((s * n + a) * t + k) * 3;
                    let along = (pred[p] - me.c.0) * me.u.0 + (pred[p + 1] - me.c.1) * me.u.1;
                    let target = cap.max(0.0);
                    if along > target + 1e-4 {
                        let back = along - target;
                        pred[p] -= back * me.u.0;
                        pred[p + 1] -= back * me.u.1;
                        moved += 1;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
    }
    moved
}

/// The nearest present vehicle ahead of agent `a` in its way: centre ahead along its heading by
/// at most [`REACH_M`] or what it covers in `horizon` seconds at its speed, whichever is more,
/// within half the two widths of its heading line, heading within 30 degrees.
fn leader(veh: &[Option<Vehicle>], a: usize, horizon: f32) -> Option<usize> {
    let me = veh[a]?;
    let reach = REACH_M.max(me.v.0.hypot(me.v.1) * horizon);
    let mut best: Option<(f32, usize)> = None;
    for (j, other) in veh.iter().enumerate() {
        let Some(o) = other.filter(|_| j != a) else {
            continue;
        };
        let (rx, ry) = (o.c.0 - me.c.0, o.c.1 - me.c.1);
        let along = rx * me.u.0 + ry * me.u.1;
        let lateral = (rx * me.u.1 - ry * me.u.0).abs();
        let aligned = o.u.0 * me.u.0 + o.u.1 * me.u.1 >= ALIGN_COS;
        if along > 0.0
            && along <= reach
            && lateral <= me.hw + o.hw
            && aligned
            && best.is_none_or(|(d, _)| along < d)
        {
            best = Some((along, j));
        }
    }
    best.map(|(_, j)| j)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One sample, `n` agents, one history frame, `t` steps: agents given as (x, y, heading,
    /// speed, length, width); the ego at the origin heading +x at `ego_v`.
    struct Scene {
        agents: Vec<f32>,
        valid: Vec<f32>,
        ego: Vec<f32>,
        ego_valid: Vec<f32>,
        n: usize,
    }

    fn scene(agents: &[(f32, f32, f32, f32, f32, f32)], ego_v: f32) -> Scene {
        let mut a = vec![];
        for &(x, y, h, v, l, w) in agents {
            let (sn, cs) = h.sin_cos();
            a.extend([x, y, cs, sn, v * cs, v * sn, l, w, 0.0, 1.0]);
        }
        Scene {
            valid: vec![1.0; agents.len()],
            agents: a,
            ego: vec![0.0, 0.0, 1.0, 0.0, ego_v, 0.0, 5.0, 2.0, 0.0, 7.0],
            ego_valid: vec![1.0],
            n: agents.len(),
        }
    }

    fn run(sc: &Scene, pred: &mut [f32], t: usize) -> usize {
        let s0 = Present {
            agents: &sc.agents,
            agents_valid: &sc.valid,
            ego: &sc.ego,
            ego_valid: &sc.ego_valid,
        };
        clamp_to_leaders(s0, (1, sc.n, 1, t), 0.5, pred)
    }

    /// Constant-velocity predictions of the scene's agents at 0.5 s steps.
    fn cv(agents: &[(f32, f32, f32, f32, f32, f32)], t: usize) -> Vec<f32> {
        let mut p = vec![];
        for &(x, y, h, v, _, _) in agents {
            for k in 1..=t {
                let d = v * 0.5 * k as f32;
                p.extend([x + d * h.cos(), y + d * h.sin(), h]);
            }
        }
        p
    }

    #[test]
    fn a_car_closing_on_the_standing_ego_stops_behind_it() {
        // Ego standing at the origin (centre 1.461 m ahead, half length 2.5); a 4 m car 20 m
        // behind the rear axle at 10 m/s. Its cap: centre at 1.461 - 2.5 - 2 - 1 = -4.039, i.e.
        // 15.961 m ahead of where it is; constant velocity reaches 5, 10, 15, 20 m.
        let ag = [(-20.0, 0.3, 0.0, 10.0, 4.0, 1.8)];
        let mut p = cv(&ag, 4);
        assert_eq!(run(&scene(&ag, 0.0), &mut p, 4), 1);
        let xs: Vec<f32> = (0..4).map(|k| p[k * 3]).collect();
        assert_eq!(&xs[..3], &[-15.0, -10.0, -5.0]);
        assert!((xs[3] - (-4.039)).abs() < 1e-4, "{xs:?}");
        assert_eq!(p[10], 0.3, "moved along its heading only");
        assert_eq!(p[11], 0.0, "heading kept");
    }

    #[test]
    fn a_queue_is_clamped_leader_first_and_never_behind_the_present() {
        // Listed follower first so that one pass is not enough: the middle car (agent 1) stands
        // 8 m behind the standing ego's rear axle and is predicted to creep 3 m per step; agent 0
        // is 10 m behind it at 8 m/s. Agent 1's cap: 8 + 1.461 - 2.5 - 2 - 1 = 3.961 m ahead;
        // agent 0's cap behind agent 1's centre x1: x1 + 18 - 2 - 2 - 1 ahead.
        let ag = [
            (-18.0, 0.0, 0.0, 8.0, 4.0, 1.8),
            (-8.0, 0.0, 0.0, 6.0, 4.0, 1.8),
        ];
        let mut p = cv(&ag, 3);
        assert_eq!(run(&scene(&ag, 0.0), &mut p, 3), 3);
        let x = |a: usize, k: usize| p[(a * 3 + k) * 3];
        assert!((x(1, 0) - (-5.0)).abs() < 1e-5);
        assert!((x(1, 1) - (-8.0 + 3.961)).abs() < 1e-4);
        assert!((x(1, 2) - (-8.0 + 3.961)).abs() < 1e-4);
        assert!((x(0, 0) - (-14.0)).abs() < 1e-5);
        assert!((x(0, 1) - (-10.0)).abs() < 1e-5);
        // Behind agent 1's clamped -4.039 (its unclamped 1.0 would have allowed -6).
        assert!((x(0, 2) - (-18.0 + 8.961)).abs() < 1e-4, "{}", x(0, 2));
        // Already too close at s_0 (cap 3 + 1.461 - 5.5 = -1.039): held where it stands.
        let ag = [(-3.0, 0.0, 0.0, 3.0, 4.0, 1.8)];
        let mut p = cv(&ag, 2);
        run(&scene(&ag, 0.0), &mut p, 2);
        assert_eq!((p[0], p[3]), (-3.0, -3.0));
    }

    #[test]
    fn a_moving_ego_is_followed_at_constant_velocity() {
        // Ego at 8 m/s; follower 12 m behind at 14 m/s: cap at step k (0.5 k s) is
        // 12 + 1.461 + 4 k - 2.5 - 2 - 1 = 7.961 + 4 k ahead; constant velocity 7 k.
        let ag = [(-12.0, 0.0, 0.0, 14.0, 4.0, 1.8)];
        let mut p = cv(&ag, 4);
        assert_eq!(run(&scene(&ag, 8.0), &mut p, 4), 2);
        for k in 1..=4 {
            let want = -12.0 + (7.0 * k as f32).min(7.961 + 4.0 * k as f32);
            assert!((p[(k - 1) * 3] - want).abs() < 1e-4, "step {k}");
        }
    }

    #[test]
    fn only_aligned_present_vehicles_ahead_in_the_way_lead() {
        // Each of these is run into (or passed) by constant velocity, yet has no leader: beside
        // the way (lateral 2.5 m > 0.9 + 1.0), behind a crossing ego, oncoming, behind an absent
        // ego. Nothing moves.
        let beside = [(-20.0, 2.5, 0.0, 10.0, 4.0, 1.8)];
        let behind = [(-20.0, 0.0, 0.0, 10.0, 4.0, 1.8)];
        let oncoming = [(20.0, 0.0, std::f32::consts::PI, 10.0, 4.0, 1.8)];
        let mut p = cv(&beside, 4);
        assert_eq!(run(&scene(&beside, 0.0), &mut p, 4), 0);
        assert_eq!(p, cv(&beside, 4));
        let mut crossing = scene(&behind, 0.0);
        crossing.ego[2] = 0.0;
        crossing.ego[3] = 1.0;
        let mut p = cv(&behind, 4);
        assert_eq!(run(&crossing, &mut p, 4), 0);
        let mut p = cv(&oncoming, 4);
        assert_eq!(run(&scene(&oncoming, 0.0), &mut p, 4), 0);
        let mut absent = scene(&behind, 0.0);
        absent.ego_valid[0] = 0.0;
        let mut p = cv(&behind, 4);
        assert_eq!(run(&absent, &mut p, 4), 0);
        // The same follower behind the standing ego is moved (the control for the cases above).
        let mut p = cv(&behind, 4);
        assert_eq!(run(&scene(&behind, 0.0), &mut p, 4), 1);
    }

    #[test]
    fn a_leader_that_turns_away_frees_the_follower() {
        // Agent 0 stands 10 m ahead of agent 1 and is predicted 3 m to the side at step 2; agent
        // 1 at 16 m/s: step 1 capped at 10 - 2 - 2 - 1 = 5 m ahead (CV 8), step 2 free (CV 16).
        let ag = [
            (0.0, 0.0, 0.0, 0.0, 4.0, 1.8),
            (-10.0, 0.0, 0.0, 16.0, 4.0, 1.8),
        ];
        let mut sc = scene(&ag, 0.0);
        sc.ego_valid[0] = 0.0;
        let mut p = cv(&ag, 2);
        p[3 + 1] = 3.0; // agent 0, step 2: y = 3
        assert_eq!(run(&sc, &mut p, 2), 1);
        assert!((p[6] - (-5.0)).abs() < 1e-5, "step 1 capped");
        assert!((p[9] - 6.0).abs() < 1e-5, "step 2 free: constant velocity");
    }

    #[test]
    fn a_braking_ego_is_followed_to_its_stop() {
        // Two history frames 0.5 s apart: the ego at 6 then 4 m/s, so -4 m/s^2, standing after
        // 1 s and 2 m. Follower 12 m behind at 10 m/s: cap 12 + 1.461 - 2.5 - 2 - 1 + d(t) =
        // 7.961 + d, with d 1.5 m at 0.5 s and 2 m from 1 s on; constant velocity 5 k m.
        let mut sc = scene(&[(-12.0, 0.0, 0.0, 10.0, 4.0, 1.8)], 4.0);
        let first = sc.agents.clone();
        sc.agents = [first.clone(), first].concat();
        sc.agents[8] = -0.5;
        sc.valid = vec![1.0, 1.0];
        let now = sc.ego.clone();
        sc.ego = [now.clone(), now].concat();
        sc.ego[4] = 6.0;
        sc.ego[8] = -0.5;
        sc.ego_valid = vec![1.0, 1.0];
        let mut p = cv(&[(-12.0, 0.0, 0.0, 10.0, 4.0, 1.8)], 3);
        let s0 = Present {
            agents: &sc.agents,
            agents_valid: &sc.valid,
            ego: &sc.ego,
            ego_valid: &sc.ego_valid,
        };
        assert_eq!(clamp_to_leaders(s0, (1, 1, 2, 3), 0.5, &mut p), 2);
        assert!((p[0] - (-7.0)).abs() < 1e-5, "5 m < 9.461: untouched");
        assert!((p[3] - (-12.0 + 9.961)).abs() < 1e-4, "{}", p[3]);
        assert!((p[6] - (-12.0 + 9.961)).abs() < 1e-4, "{}", p[6]);
        // The same history at constant speed would have let it reach 7.961 + 4 k.
        assert!((travelled(4.0, 0.0, 1.5) - 6.0).abs() < 1e-6);
        assert!((travelled(4.0, -4.0, 0.5) - 1.5).abs() < 1e-6);
        assert!((travelled(4.0, -4.0, 3.0) - 2.0).abs() < 1e-6);
    }

    #[test]
    fn a_fast_follower_beyond_thirty_metres_is_led() {
        // 50 m behind the standing ego at 12 m/s, 16 steps of 0.5 s: it covers 96 m, so the
        // ego (51.461 m ahead) leads it; cap 51.461 - 4.5 - 1 = 45.961, passed from step 8 on.
        let ag = [(-50.0, 0.0, 0.0, 12.0, 4.0, 1.8)];
        let mut p = cv(&ag, 16);
        assert_eq!(run(&scene(&ag, 0.0), &mut p, 16), 9);
        assert!((p[15 * 3] - (-50.0 + 45.961)).abs() < 1e-4);
        // At 2 m/s it covers 16 m: no leader within 30 m, nothing moves.
        let slow = [(-50.0, 0.0, 0.0, 2.0, 4.0, 1.8)];
        let mut p = cv(&slow, 16);
        assert_eq!(run(&scene(&slow, 0.0), &mut p, 16), 0);
    }

    #[test]
    fn a_tight_queue_keeps_its_present_gap() {
        // Agent 1 stands 4.5 m behind agent 0's centre (bumper gap 0.5 m < GAP_M); both are
        // predicted at 2 m/s (1 m a step). Cap: 4.5 + k - 4 - 0.5 = k: constant velocity itself, so
        // nothing moves (with GAP_M it would be held 0.5 m back at every step).
        let ag = [
            (0.0, 0.0, 0.0, 2.0, 4.0, 1.8),
            (-4.5, 0.0, 0.0, 2.0, 4.0, 1.8),
        ];
        let mut sc = scene(&ag, 0.0);
        sc.ego_valid[0] = 0.0;
        let mut p = cv(&ag, 3);
        assert_eq!(run(&sc, &mut p, 3), 0);
        // The follower predicted faster (1.5 m a step) closes no further than 0.5 m: -4.5 + k.
        let mut p = cv(&[ag[0], (-4.5, 0.0, 0.0, 3.0, 4.0, 1.8)], 3);
        assert_eq!(run(&sc, &mut p, 3), 3);
        for k in 1..=3 {
            assert!(
                (p[(3 + k - 1) * 3] - (-4.5 + k as f32)).abs() < 1e-4,
                "step {k}"
            );
        }
    }
}
