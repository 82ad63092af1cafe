//! Each agent's traffic light ahead, read from the sample's map lanes (`model.agent_light`).
//!
//! The transition model sees every lane's light code as a map token, but which light governs
//! which agent is an association it has to learn through attention, and at CPU scale it did
//! not: its expert-overlap excess sits in the samples whose lights announce a start
//! (`docs/planner-diagnostics.md`, "floors built from the log"). This hands each agent the
//! light of the nearest lit lane point ahead of it, aligned with its heading (in nuPlan the
//! lights sit on lane connectors, which begin at the stop line), and whether any lane in the
//! scene shows yellow (a conflicting movement's yellow precedes the waiting one's green), and how
//! far ahead the nearest vehicle in its way stands (a queued car starts after its leader).
//! Computed on the host from the batch, after the mirror augmentation (which mirrors agents
//! and lanes alike, so the features are unchanged by it).

use carp_cache::Batch;
use carp_cache::batch::{D_A, D_M, Dims};

/// Channels per agent: green, yellow, red indicators of the light ahead (all 0 when none lies
/// within reach), its distance along the heading over [`REACH_M`] (1 when none), 1 when any
/// lane point in the scene shows yellow, and the distance to the nearest other agent or the ego
/// ahead in the same band over [`REACH_M`] (1 when none): a queued car's light is its leader's
/// to answer first.
pub const CHANNELS: usize = 6;
/// How far ahead along its heading a light may lie to govern an agent (metres).
pub const REACH_M: f32 = 30.0;
/// How far beside the agent's heading line the lane point may lie (metres): half a lane and a
/// margin.
pub const LATERAL_M: f32 = 2.5;
/// The lane point's heading must be within 30 degrees of the agent's.
pub const ALIGN_COS: f32 = 0.866;

/// Map point channels (`carp_cache::batch`): x, y, cos h, sin h, ..., light code at 6, valid
/// last. Light codes follow the devkit's `TrafficLightStatusType`: 0 green, 1 yellow, 2 red,
/// 3 unknown (unlit lanes).
const LIGHT: usize = 6;

/// [B, N, CHANNELS] row-major, each agent's light ahead at the present frame (zeros for agents
/// not valid at the present).
pub fn agent_lights(batch: &Batch, d: &Dims) -> Vec<f32> {
    let (b, n, h1, m, np) = (batch.size, d.n, d.h1, d.m, d.np);
    let mut out = vec![0.0f32; b * n * CHANNELS];
    for s in 0..b {
        // Lit centre points of the valid lanes: (x, y, cos, sin, code).
        let mut lit: Vec<[f32; 5]> = Vec::new();
        let mut yellow = false;
        for e in 0..m {
            if !batch.map_lanes_mask[s * m + e] {
                continue;
            }
            for k in 0..np {
                // Centre block (0 of 3) of lane e, point k.
                let o = (((s * m + e) * 3) * np + k) * D_M;
                let p = &batch.map_lanes[o..o + D_M];
                if p[D_M - 1] < 0.5 {
                    continue;
                }
                let code = p[LIGHT].round();
                if (0.0..=2.0).contains(&code) {
                    lit.push([p[0], p[1], p[2], p[3], code]);
                    yellow |= code == 1.0;
                }
            }
        }
        // Present positions of the agents and the ego (None where not valid at the present).
        let present = |a: usize| -> Option<&[f32]> {
            if a < n {
                let o = ((s * n + a) * h1 + h1 - 1) * D_A;
                batch.agents_mask[(s * n + a) * h1 + h1 - 1].then(|| &batch.agents[o..o + D_A])
            } else {
                let o = (s * h1 + h1 - 1) * D_A;
                batch.ego_history_mask[s * h1 + h1 - 1].then(|| &batch.ego_history[o..o + D_A])
            }
        };
        for a in 0..n {
            let Some(ag) = present(a) else {
                continue;
            };
            let f = &mut out[(s * n + a) * CHANNELS..(s * n + a + 1) * CHANNELS];
            let norm = (ag[2] * ag[2] + ag[3] * ag[3]).sqrt().max(1e-6);
            let (ux, uy) = (ag[2] / norm, ag[3] / norm);
            let mut best: Option<(f32, f32)> = None;
            for q in &lit {
                let (rx, ry) = (q[0] - ag[0], q[1] - ag[1]);
                let along = rx * ux + ry * uy;
                let lateral = (rx * uy - ry * ux).abs();
                let qn = (q[2] * q[2] + q[3] * q[3]).sqrt().max(1e-6);
                let aligned = (q[2] * ux + q[3] * uy) / qn >= ALIGN_COS;
                if (0.0..=REACH_M).contains(&along)
                    && lateral <= LATERAL_M
                    && aligned
                    && best.is_none_or(|(d0, _)| along < d0)
                {
                    best = Some((along, q[4]));
                }
            }
            match best {
                Some((along, code)) => {
                    f[code as usize] = 1.0;
                    f[3] = along / REACH_M;
                }
                None => f[3] = 1.0,
            }
            f[4] = if yellow { 1.0 } else { 0.0 };
            // The nearest other vehicle (agent or ego) ahead in the band, any heading.
            let mut lead = REACH_M;
            for other in (0..=n).filter(|&o| o != a) {
                if let Some(q) = present(other) {
                    let (rx, ry) = (q[0] - ag[0], q[1] - ag[1]);
                    let along = rx * ux + ry * uy;
                    if along > 0.0 && along < lead && (rx * uy - ry * ux).abs() <= LATERAL_M {
                        lead = along;
                    }
                }
            }
            f[5] = lead / REACH_M;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use carp_features::FeatureConfig;

    /// A zeroed batch of one sample (the arrays `agent_lights` reads) for a small config.
    fn empty() -> (Batch, Dims) {
        let cfg = FeatureConfig {
            num_agents: 3,
            num_map_lanes: 3,
            points_per_element: 4,
            ..FeatureConfig::default()
        };
        let d = Dims::from_config(&cfg);
        let bt = Batch {
            size: 1,
            agents: vec![0.0; d.n * d.h1 * D_A],
            agents_mask: vec![false; d.n * d.h1],
            map_lanes: vec![0.0; d.m * 3 * d.np * D_M],
            map_lanes_mask: vec![false; d.m],
            ego_history: vec![0.0; d.h1 * D_A],
            ego_history_mask: vec![false; d.h1],
            ..Default::default()
        };
        (bt, d)
    }

    /// Agent `a` present at (x, y) heading `h`.
    fn agent(bt: &mut Batch, d: &Dims, a: usize, x: f32, y: f32, h: f32) {
        let o = (a * d.h1 + d.h1 - 1) * D_A;
        bt.agents[o..o + 4].copy_from_slice(&[x, y, h.cos(), h.sin()]);
        bt.agents_mask[a * d.h1 + d.h1 - 1] = true;
    }

    /// Lane `e`: its points along x from `x0`, 1 m apart, at y, heading `h`, light `code`.
    fn lane(bt: &mut Batch, d: &Dims, e: usize, x0: f32, y: f32, h: f32, code: f32) {
        bt.map_lanes_mask[e] = true;
        for k in 0..d.np {
            let o = ((e * 3) * d.np + k) * D_M;
            let p = &mut bt.map_lanes[o..o + D_M];
            p[..4].copy_from_slice(&[x0 + k as f32, y, h.cos(), h.sin()]);
            p[LIGHT] = code;
            p[D_M - 1] = 1.0;
        }
    }

    #[test]
    fn the_nearest_aligned_light_ahead_by_hand() {
        let (mut bt, d) = empty();
        // Red connector from x = 10 to 13 on y = 0 heading +x; green one from x = 20 on y = 0.
        lane(&mut bt, &d, 0, 10.0, 0.0, 0.0, 2.0);
        lane(&mut bt, &d, 1, 20.0, 0.0, 0.0, 0.0);
        // Agent 0 at the origin heading +x: the red one, 10 m ahead.
        agent(&mut bt, &d, 0, 0.0, 0.0, 0.0);
        // Agent 1 at x = 15 heading +x: past the red connector's end (13), so the green at 20.
        agent(&mut bt, &d, 1, 15.0, 0.0, 0.0);
        // Agent 2 at x = 25 heading -x (oncoming): lights behind it or opposed: none.
        agent(&mut bt, &d, 2, 25.0, 0.0, std::f32::consts::PI);
        let f = agent_lights(&bt, &d);
        // Agent 0's nearest vehicle ahead is agent 1 (15 m); agent 1 has agent 2 10 m ahead
        // (oncoming, in the band); agent 2 faces -x: agent 1 is 10 m ahead of it.
        assert_eq!(
            &f[0..6],
            &[0.0, 0.0, 1.0, 10.0 / REACH_M, 0.0, 15.0 / REACH_M]
        );
        assert_eq!(
            &f[6..12],
            &[1.0, 0.0, 0.0, 5.0 / REACH_M, 0.0, 10.0 / REACH_M]
        );
        assert_eq!(&f[12..18], &[0.0, 0.0, 0.0, 1.0, 0.0, 10.0 / REACH_M]);
        // The ego standing 4 m ahead of agent 0 is its nearest vehicle ahead.
        let o = (d.h1 - 1) * D_A;
        bt.ego_history[o..o + 4].copy_from_slice(&[4.0, 1.0, 1.0, 0.0]);
        bt.ego_history_mask[d.h1 - 1] = true;
        let f = agent_lights(&bt, &d);
        assert_eq!(f[5], 4.0 / REACH_M);
        assert_eq!(f[11], 10.0 / REACH_M);
    }

    #[test]
    fn reach_lateral_offset_heading_unlit_and_yellow() {
        let (mut bt, d) = empty();
        // A red connector 2 m to the side (within 2.5), one 3 m to the other side (not), and a
        // crossing yellow one (heading +y) ahead: only the first governs; the yellow is a scene cue.
        lane(&mut bt, &d, 0, 5.0, 2.0, 0.0, 2.0);
        lane(&mut bt, &d, 1, 4.0, -3.0, 0.0, 0.0);
        lane(&mut bt, &d, 2, 3.0, 0.0, std::f32::consts::FRAC_PI_2, 1.0);
        agent(&mut bt, &d, 0, 0.0, 0.0, 0.0);
        // Agent 1 far behind: 40 m from the nearest point (beyond the 30 m reach).
        agent(&mut bt, &d, 1, -35.0, 2.0, 0.0);
        let f = agent_lights(&bt, &d);
        // Agent 1 (35 m behind, 2 m aside) is beyond reach of agent 0 and agent 0 is 35 m ahead
        // of agent 1: neither has a vehicle ahead within reach.
        assert_eq!(&f[0..6], &[0.0, 0.0, 1.0, 5.0 / REACH_M, 1.0, 1.0]);
        assert_eq!(&f[6..12], &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        // Agent 2 is not valid at the present: all zeros.
        assert_eq!(&f[12..18], &[0.0; 6]);
        // Unknown (3) and padded lanes do not count; without the yellow lane no scene cue.
        bt.map_lanes_mask[2] = false;
        for e in 0..2 {
            for k in 0..d.np {
                bt.map_lanes[((e * 3) * d.np + k) * D_M + LIGHT] = 3.0;
            }
        }
        let f = agent_lights(&bt, &d);
        assert_eq!(&f[0..6], &[0.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
    }
}
