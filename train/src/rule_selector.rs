//! Rule-augmented selector (inference): safety (no collision with predicted agents, footprint on
//! the drivable area) gates a weighted rule score of progress, time to collision, speed-limit
//! compliance and comfort (PDM-Closed's weights 5 : 5 : 4 : 2), mixed 1 : 0.3 with the mode
//! selector's probabilities; an emergency stop (zero-speed trajectory) when no candidate is safe.
//! Without the TTC and speed-limit terms the selector prefers the fastest safe candidate, since
//! progress is measured against the best candidate.

use carp_cache::Batch;

use carp_cache::batch::D_A;

use crate::rewards::{DrivableFn, agent_boxes, ego_box, ego_size};
use carp_sim::geometry::f32::{OrientedBox, Pose};

/// Weights of the selector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleWeights {
    /// Weight of the rule score (paper: 1).
    pub rule: f32,
    /// Weight of the mode score (paper: 0.3).
    pub mode: f32,
    /// Acceleration bound of the comfort score, m/s^2.
    pub max_accel: f32,
    /// Score time to collision (PDM weight 5): 0 when the ego, moved ahead along its heading
    /// at its speed for any of [`TTC_PROBES_S`], meets an agent moved by its own velocity.
    pub ttc: bool,
    /// Score speed-limit compliance (PDM weight 4): 1 − overspeed integral over
    /// (`max_overspeed` × horizon), floored at 0 (nuPlan's speed_limit_compliance).
    pub speed_limit: bool,
    /// Overspeed normalisation of the speed-limit score, m/s (nuPlan: 2.23).
    pub max_overspeed: f32,
    /// Gate only on collisions the ego is at fault for, by the devkit's collision classes
    /// ([`Contact::at_fault`]); off: any overlap with a predicted agent makes a candidate unsafe.
    pub at_fault_only: bool,
    /// Seconds of each candidate the safety gate and the rule terms look at (0: all of it);
    /// PDM-Closed scores 4 s, the length of its proposals.
    pub horizon_s: f32,
    /// Treat red connectors as blocked past their first points (PDM-Closed puts red-light
    /// connectors in its occupancy map): a candidate whose front bumper enters a red connector
    /// the ego was not already on is unsafe.
    pub red_light: bool,
}

/// Look-ahead times of the TTC check, s: below nuPlan's 0.95 s TTC threshold.
pub const TTC_PROBES_S: [f32; 3] = [0.3, 0.6, 0.9];

impl Default for RuleWeights {
    fn default() -> Self {
        Self {
            rule: 1.0,
            mode: 0.3,
            max_accel: 4.0,
            ttc: true,
            speed_limit: true,
            max_overspeed: 2.23,
            at_fault_only: true,
            horizon_s: 0.0,
            red_light: true,
        }
    }
}

/// Speed at or below which the devkit calls an ego or agent stopped, m/s.
pub const STOPPED_SPEED: f32 = 0.05;
/// Angle off the ego heading beyond which the devkit calls a contact a hit from behind, degrees.
pub const BEHIND_ANGLE_DEG: f32 = 150.0;

/// How the ego touches an agent: the devkit's collision classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contact {
    /// The ego is stopped (not at fault).
    StoppedEgo,
    /// The agent is stopped (at fault).
    StoppedAgent,
    /// The agent hits the ego from behind (not at fault).
    Rear,
    /// The agent is on the ego's front bumper (at fault).
    Front,
    /// Side contact (at fault in the devkit when the ego straddles lanes).
    Lateral,
}

impl Contact {
    /// Whether the selector blames the ego: front, stopped-agent and lateral contacts (the
    /// devkit's lateral condition, the ego straddling lanes, is unknown here: the cautious choice).
    pub fn at_fault(self) -> bool {
        matches!(self, Self::StoppedAgent | Self::Front | Self::Lateral)
    }
}

/// The class of a contact between the ego (rear-axle `pose`, footprint `ego`, speed `ego_v`)
/// and `agent` (speed `agent_v`), in the devkit's order: stopped ego, stopped agent, behind
/// (agent centre > 150° off the heading), front bumper, else lateral.
pub fn contact(
    pose: Pose,
    ego: &OrientedBox,
    ego_v: f32,
    agent: &OrientedBox,
    agent_v: f32,
) -> Contact {
    if ego_v <= STOPPED_SPEED {
        return Contact::StoppedEgo;
    }
    if agent_v <= STOPPED_SPEED {
        return Contact::StoppedAgent;
    }
    let (dx, dy) = (agent.pose.x - pose.x, agent.pose.y - pose.y);
    let n = dx.hypot(dy).max(1e-6);
    let (s, c) = pose.h.sin_cos();
    let angle = ((c * dx + s * dy) / n).clamp(-1.0, 1.0).acos();
    if angle > BEHIND_ANGLE_DEG.to_radians() {
        return Contact::Rear;
    }
    let k = ego.corners();
    if agent.touches_segment(k[3], k[0]) {
        Contact::Front
    } else {
        Contact::Lateral
    }
}

/// Predicted agents of sample `b` at step `t` with their speeds (finite difference of the
/// predicted poses; the last history frame before step 0).
pub fn agent_states(
    batch: &Batch,
    pred: &[f32],
    b: usize,
    t: usize,
    dims: (usize, usize, usize),
    dt: f32,
) -> Vec<(OrientedBox, f32)> {
    let (n, h1, tt) = dims;
    let boxes = agent_boxes(batch, pred, b, t, dims);
    let mut out = Vec::with_capacity(boxes.len());
    let mut k = 0;
    for i in 0..n {
        if !batch.agents_mask[(b * n + i) * h1 + h1 - 1] {
            continue;
        }
        let a = (((b * n + i) * h1) + h1 - 1) * D_A;
        let p = ((b * n + i) * tt + t) * 3;
        let (px, py) = if t == 0 {
            (batch.agents[a], batch.agents[a + 1])
        } else {
            (pred[p - 3], pred[p - 2])
        };
        let v = (pred[p] - px).hypot(pred[p + 1] - py) / dt.max(1e-6);
        out.push((boxes[k], v));
        k += 1;
    }
    out
}

/// Whether the ego at rear-axle `pose` (speed `ego_v`) collides with a predicted agent at step
/// `t`: any overlap, or with `at_fault_only` only the ones [`Contact::at_fault`] blames on it.
#[allow(clippy::too_many_arguments)]
pub fn ego_collides(
    batch: &Batch,
    pred: &[f32],
    b: usize,
    t: usize,
    dims: (usize, usize, usize),
    dt: f32,
    (pose, ego_v, length, width): (Pose, f32, f32, f32),
    at_fault_only: bool,
) -> bool {
    let bx = ego_box(pose, length, width);
    agent_states(batch, pred, b, t, dims, dt)
        .iter()
        .any(|(a, v)| {
            a.overlaps(&bx) && (!at_fault_only || contact(pose, &bx, ego_v, a, *v).at_fault())
        })
}

/// Traffic-light channel value of a red connector in `map_lanes` (SPEC §4: 0 green, 1 yellow,
/// 2 red, 3 unknown).
const LIGHT_RED: f32 = 2.0;
/// A front bumper this close (m) to a connector's centre line, heading within 60°, is on it.
const ON_CONNECTOR_M: f32 = 2.0;
/// Centre points of a connector that still count as its stop line (its first two: the
/// points lie 1–2 m apart, so an ego stopped with its bumper just over the line is not blamed).
const STOP_LINE_POINTS: usize = 2;

/// A connector of the sample: red light?, centre points (x, y, heading).
type Connector = (bool, Vec<(f32, f32, f32)>);

/// The sample's connectors, from `map_lanes`.
fn connectors(batch: &Batch, b: usize) -> Vec<Connector> {
    use carp_cache::batch::D_M;
    let bsz = batch.size.max(1);
    let nm = batch.map_lanes_mask.len() / bsz;
    let np = batch.map_lanes.len() / (bsz * nm.max(1) * 3 * D_M);
    (0..nm)
        .filter(|&m| batch.map_lanes_mask[b * nm + m])
        .filter_map(|m| {
            let o = (b * nm + m) * 3 * np * D_M;
            // Channel 5: category (1 = connector); 6: traffic light.
            if batch.map_lanes[o + 5] != 1.0 {
                return None;
            }
            let red = batch.map_lanes[o + 6] == LIGHT_RED;
            let pts = (0..np)
                .map(|p| {
                    let q = o + p * D_M;
                    let l = &batch.map_lanes[q..q + 4];
                    (l[0], l[1], l[3].atan2(l[2]))
                })
                .collect();
            Some((red, pts))
        })
        .collect()
}

/// The connector (index into `conns`) and centre-point index nearest to the front bumper of
/// the ego at rear-axle `pose` (length `el`), among those within [`ON_CONNECTOR_M`] and
/// heading within 60°.
fn connector_under(conns: &[Connector], pose: Pose, el: f32) -> Option<(usize, usize)> {
    let (s, c) = pose.h.sin_cos();
    let reach = crate::rewards::REAR_AXLE_TO_CENTER + el / 2.0;
    let (fx, fy) = (pose.x + reach * c, pose.y + reach * s);
    let mut best: Option<(f32, usize, usize)> = None;
    for (i, (_, pts)) in conns.iter().enumerate() {
        for (k, &(x, y, h)) in pts.iter().enumerate() {
            let d = (x - fx).hypot(y - fy);
            if d <= ON_CONNECTOR_M
                && (pose.h - h).cos() >= 0.5
                && best.is_none_or(|(bd, _, _)| d < bd)
            {
                best = Some((d, i, k));
            }
        }
    }
    best.map(|(_, i, k)| (i, k))
}

/// The red-light check of one sample: which poses enter a red connector past its stop line.
pub struct RedLights {
    conns: Vec<Connector>,
    committed: Option<usize>,
    el: f32,
}

impl RedLights {
    /// The check for sample `b` with the ego at rear-axle `start` (length `el`); `on: false`
    /// gives a check that never fires.
    pub fn new(batch: &Batch, b: usize, start: Pose, el: f32, on: bool) -> Self {
        let conns = if on { connectors(batch, b) } else { Vec::new() };
        // A connector the ego is already on, past its stop line (entered on green or yellow),
        // does not block it.
        let committed = connector_under(&conns, start, el)
            .filter(|&(_, p)| p >= STOP_LINE_POINTS)
            .map(|(i, _)| i);
        Self {
            conns,
            committed,
            el,
        }
    }

    /// Whether the ego at rear-axle `pose` has its front bumper on a red connector past the
    /// stop line.
    pub fn runs(&self, pose: Pose) -> bool {
        connector_under(&self.conns, pose, self.el).is_some_and(|(i, p)| {
            self.conns[i].0 && p >= STOP_LINE_POINTS && Some(i) != self.committed
        })
    }
}

/// The weighted rule score of a safe candidate: PDM-Closed's weighted average of progress (5),
/// TTC (5), speed limit (4) and comfort (2) over the terms that are switched on.
fn rule_score(w: &RuleWeights, progress: f32, ttc: f32, speed: f32, comfort: f32) -> f32 {
    let mut num = 5.0 * progress + 2.0 * comfort;
    let mut den = 7.0;
    if w.ttc {
        num += 5.0 * ttc;
        den += 5.0;
    }
    if w.speed_limit {
        num += 4.0 * speed;
        den += 4.0;
    }
    num / den
}

/// Speed limit (m/s) of the lane or connector centre point nearest to `(x, y)` among the
/// sample's selected map elements; 0 (no limit) when none is valid or the map has none.
fn speed_limit_at(batch: &Batch, b: usize, x: f32, y: f32) -> f32 {
    use carp_cache::batch::D_M;
    let bsz = batch.size.max(1);
    let nm = batch.map_lanes_mask.len() / bsz;
    // [B, M, 3 * Np, D_M]: the first Np points of an element are its centre line.
    let np = batch.map_lanes.len() / (bsz * nm.max(1) * 3 * D_M);
    let mut best = (f32::MAX, 0.0f32);
    for m in 0..nm {
        if !batch.map_lanes_mask[b * nm + m] {
            continue;
        }
        for p in 0..np {
            let o = ((b * nm + m) * 3 * np + p) * D_M;
            if batch.map_lanes[o + D_M - 1] <= 0.5 {
                continue;
            }
            let dist = (batch.map_lanes[o] - x).hypot(batch.map_lanes[o + 1] - y);
            if dist < best.0 {
                best = (dist, batch.map_lanes[o + 4]);
            }
        }
    }
    best.1
}

/// Agent boxes at step `t` moved `tau` seconds ahead by their predicted velocity (finite
/// difference of the predicted poses; the last history frame before step 0).
fn agent_boxes_ahead(
    batch: &Batch,
    pred: &[f32],
    b: usize,
    t: usize,
    dims: (usize, usize, usize),
    dt: f32,
    tau: f32,
) -> Vec<OrientedBox> {
    let (n, h1, tt) = dims;
    let mut out = Vec::new();
    for i in 0..n {
        if !batch.agents_mask[(b * n + i) * h1 + h1 - 1] {
            continue;
        }
        let a = (((b * n + i) * h1) + h1 - 1) * D_A;
        let p = ((b * n + i) * tt + t) * 3;
        let (px, py) = if t == 0 {
            (batch.agents[a], batch.agents[a + 1])
        } else {
            (pred[p - 3], pred[p - 2])
        };
        let (vx, vy) = ((pred[p] - px) / dt, (pred[p + 1] - py) / dt);
        out.push(OrientedBox {
            pose: Pose::new(pred[p] + vx * tau, pred[p + 1] + vy * tau, pred[p + 2]),
            length: batch.agents[a + 6].max(0.1),
            width: batch.agents[a + 7].max(0.1),
        });
    }
    out
}

/// The selector's decision for one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Chosen candidate, `None` on an emergency stop.
    pub index: Option<usize>,
    /// [T', 3] trajectory to execute.
    pub trajectory: Vec<f32>,
    /// Combined score per candidate (unsafe ones 0 rule score).
    pub scores: Vec<f32>,
    /// Safety flag per candidate.
    pub safe: Vec<bool>,
}

/// Picks a trajectory for sample `b` among `cands` ([K, T', 3], anchor frame) with mode
/// probabilities `mode_p` [K], predicted agents `pred` [B, N, T, 3]; `dims` = (N, H1, T).
#[allow(clippy::too_many_arguments)]
pub fn select(
    batch: &Batch,
    b: usize,
    cands: &[f32],
    steps: usize,
    mode_p: &[f32],
    pred: &[f32],
    dims: (usize, usize, usize),
    dt: f32,
    drivable: DrivableFn<'_>,
    w: RuleWeights,
) -> Selection {
    let k = mode_p.len();
    let (_, h1, _) = dims;
    let (el, ew) = ego_size(batch, b, h1);
    let o = (b * h1 + h1 - 1) * carp_cache::batch::D_A;
    let start = Pose::new(
        batch.ego_history[o],
        batch.ego_history[o + 1],
        batch.ego_history[o + 3].atan2(batch.ego_history[o + 2]),
    );
    let mut safe = vec![true; k];
    let mut progress = vec![0.0f32; k];
    let mut comfort = vec![1.0f32; k];
    let mut ttc = vec![1.0f32; k];
    let mut overspeed = vec![0.0f32; k];
    let scored = if w.horizon_s > 0.0 {
        ((w.horizon_s / dt).round() as usize).clamp(1, steps)
    } else {
        steps
    };
    let red = RedLights::new(batch, b, start, el, w.red_light);
    for c in 0..k {
        let mut prev = start;
        let mut prev_v: Option<f32> = None;
        for t in 0..scored {
            let i = (c * steps + t) * 3;
            let pose = Pose::new(cands[i], cands[i + 1], cands[i + 2]);
            let bx = ego_box(pose, el, ew);
            let dist = (pose.x - prev.x).hypot(pose.y - prev.y);
            progress[c] += dist;
            let v = dist / dt;
            if ego_collides(
                batch,
                pred,
                b,
                t,
                dims,
                dt,
                (pose, v, el, ew),
                w.at_fault_only,
            ) || bx.corners().iter().any(|&(x, y)| !drivable(batch, b, x, y))
                || red.runs(pose)
            {
                safe[c] = false;
            }
            if w.ttc && ttc[c] > 0.0 {
                let (s, co) = pose.h.sin_cos();
                let hit = TTC_PROBES_S.iter().any(|&tau| {
                    let ahead = Pose::new(pose.x + v * tau * co, pose.y + v * tau * s, pose.h);
                    let eb = ego_box(ahead, el, ew);
                    agent_boxes_ahead(batch, pred, b, t, dims, dt, tau)
                        .iter()
                        .any(|a| a.overlaps(&eb))
                });
                if hit {
                    ttc[c] = 0.0;
                }
            }
            if w.speed_limit {
                let limit = speed_limit_at(batch, b, pose.x, pose.y);
                if limit > 0.0 && v > limit {
                    overspeed[c] += (v - limit) * dt;
                }
            }
            if let Some(pv) = prev_v
                && ((v - pv) / dt).abs() > w.max_accel
            {
                comfort[c] = 0.0;
            }
            prev_v = Some(v);
            prev = pose;
        }
    }
    let best_progress = progress.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    let horizon = scored as f32 * dt;
    let scores: Vec<f32> = (0..k)
        .map(|c| {
            let speed = (1.0 - overspeed[c] / (w.max_overspeed * horizon).max(1e-6)).max(0.0);
            let rule = if safe[c] {
                rule_score(&w, progress[c] / best_progress, ttc[c], speed, comfort[c])
            } else {
                0.0
            };
            w.rule * rule + w.mode * mode_p[c]
        })
        .collect();
    let index = (0..k)
        .filter(|&c| safe[c])
        .max_by(|&a, &b2| scores[a].total_cmp(&scores[b2]).then(b2.cmp(&a)));
    let trajectory = match index {
        Some(c) => cands[c * steps * 3..(c + 1) * steps * 3].to_vec(),
        None => (0..steps)
            .flat_map(|_| [start.x, start.y, start.h])
            .collect(),
    };
    Selection {
        index,
        trajectory,
        scores,
        safe,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    #[test]
    fn unsafe_candidates_lose_and_none_safe_stops() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 4);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        // One valid agent parked at (20, 0) (4 x 2); ego history ends at (0, 0) (testkit).
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        batch.agents_mask[h1 - 1] = true;
        let a = (h1 - 1) * D_A;
        batch.agents[a] = 20.0;
        batch.agents[a + 1] = 0.0;
        let mut pred = vec![0.0f32; n * t * 3];
        for s in 0..t {
            pred[s * 3] = 20.0;
        }
        // Candidate 0: 5 m per step straight into the agent (x = 20 at step 4) -> unsafe.
        // Candidate 1: 2 m per step, stays behind (front at 9 m) -> safe.
        let mut c = Vec::new();
        for s in 0..4 {
            c.extend_from_slice(&[5.0 * (s + 1) as f32, 0.0, 0.0]);
        }
        for s in 0..4 {
            c.extend_from_slice(&[2.0 * (s + 1) as f32, 0.0, 0.0]);
        }
        let sel = select(
            &batch,
            0,
            &c,
            4,
            &[0.9, 0.1],
            &pred,
            (n, h1, t),
            1.0,
            &testkit::drivable,
            RuleWeights {
                ttc: false,
                speed_limit: false,
                ..RuleWeights::default()
            },
        );
        assert_eq!(sel.safe, vec![false, true]);
        assert_eq!(sel.index, Some(1));
        // Safe candidate: progress 8 / best 20 = 0.4, comfort 1 -> (5*0.4 + 2)/7 + 0.3*0.1.
        assert!(
            (sel.scores[1] - ((2.0 + 2.0) / 7.0 + 0.03)).abs() < 1e-5,
            "{:?}",
            sel.scores
        );
        // With TTC and speed limit: its front (8 + 1.461 + 2 + 0.9 s * 2 m/s = 13.3 m) stays
        // short of the agent's rear (18 m), and 2 m/s is under the 15 m/s limit: both score 1,
        // so (5*0.4 + 5 + 4 + 2)/16 + 0.03.
        let full = select(
            &batch,
            0,
            &c,
            4,
            &[0.9, 0.1],
            &pred,
            (n, h1, t),
            1.0,
            &testkit::drivable,
            RuleWeights::default(),
        );
        assert!(
            (full.scores[1] - (13.0 / 16.0 + 0.03)).abs() < 1e-5,
            "{:?}",
            full.scores
        );
        // Both off-road (y = 9) or colliding -> emergency stop at the present pose.
        let off: Vec<f32> = c
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 3 == 1 { 9.0 } else { *v })
            .collect();
        let stop = select(
            &batch,
            0,
            &off,
            4,
            &[0.5, 0.5],
            &pred,
            (n, h1, t),
            1.0,
            &testkit::drivable,
            RuleWeights::default(),
        );
        assert_eq!(stop.index, None);
        assert_eq!(stop.trajectory, vec![0.0; 12]);
    }

    #[test]
    fn contact_classes_follow_the_devkit_order() {
        // Ego rear axle at the origin heading +x, 5 x 2 footprint centred 1.461 m ahead:
        // front bumper at x = 3.961, rear at x = -1.039.
        let pose = Pose::new(0.0, 0.0, 0.0);
        let ego = ego_box(pose, 5.0, 2.0);
        let car = |x: f32, y: f32| OrientedBox {
            pose: Pose::new(x, y, 0.0),
            length: 4.0,
            width: 2.0,
        };
        // Agent ahead, its rear (5.5 - 2 = 3.5) behind the ego's front bumper: front contact.
        assert_eq!(
            contact(pose, &ego, 5.0, &car(5.5, 0.0), 3.0),
            Contact::Front
        );
        // The same agent parked: stopped-agent, at fault; the ego stopped: not at fault.
        assert_eq!(
            contact(pose, &ego, 5.0, &car(5.5, 0.0), 0.0),
            Contact::StoppedAgent
        );
        assert_eq!(
            contact(pose, &ego, 0.0, &car(5.5, 0.0), 3.0),
            Contact::StoppedEgo
        );
        // A follower 2.5 m behind the rear axle (180 deg): rear, not at fault.
        let c = contact(pose, &ego, 5.0, &car(-2.5, 0.0), 6.0);
        assert_eq!(c, Contact::Rear);
        assert!(!c.at_fault());
        // Beside the ego at x = 1.5, 1.9 m to the left (52 deg off the heading, clear of the
        // front bumper at x = 3.961 since its front is at 3.5): lateral, counted.
        let c = contact(pose, &ego, 5.0, &car(1.5, 1.9), 5.0);
        assert_eq!(c, Contact::Lateral);
        assert!(c.at_fault());
    }

    #[test]
    fn red_connectors_block_past_their_stop_line() {
        let (batch, dims) = testkit::batch_with_connector(LIGHT_RED);
        // 5 m ego: the front bumper sits 1.461 + 2.5 = 3.961 m ahead of the rear axle.
        let red = RedLights::new(&batch, 0, Pose::new(0.0, 0.0, 0.0), 5.0, true);
        let at = |front_x: f32| red.runs(Pose::new(front_x - 3.961, 0.0, 0.0));
        assert!(!at(10.0)); // on the stop line (point 0)
        assert!(!at(15.0)); // point 1: still the stop line's tolerance
        assert!(at(20.0)); // point 2: inside the junction
        assert!(at(30.0));
        // Driving the other way, or 3 m to the side, is not on it.
        assert!(!red.runs(Pose::new(20.0 - 3.961, 0.0, std::f32::consts::PI)));
        assert!(!red.runs(Pose::new(20.0 - 3.961, 3.0, 0.0)));
        // An ego already past the stop line (entered on yellow) is not blocked.
        let inside = RedLights::new(&batch, 0, Pose::new(17.0, 0.0, 0.0), 5.0, true);
        assert!(!inside.runs(Pose::new(25.0, 0.0, 0.0)));
        // Switched off, or the light green: never.
        assert!(
            !RedLights::new(&batch, 0, Pose::new(0.0, 0.0, 0.0), 5.0, false)
                .runs(Pose::new(20.0, 0.0, 0.0))
        );
        let (green, _) = testkit::batch_with_connector(0.0);
        assert!(
            !RedLights::new(&green, 0, Pose::new(0.0, 0.0, 0.0), 5.0, true)
                .runs(Pose::new(20.0, 0.0, 0.0))
        );
        // In the selector: 5 m per step crosses the red line and loses to 1 m per step.
        let mut c = Vec::new();
        for v in [5.0f32, 1.0] {
            for s in 0..4 {
                c.extend_from_slice(&[v * (s + 1) as f32, 0.0, 0.0]);
            }
        }
        let run = |batch: &carp_cache::Batch| {
            select(
                batch,
                0,
                &c,
                4,
                &[0.9, 0.1],
                &vec![0.0; dims.0 * dims.2 * 3],
                dims,
                1.0,
                &testkit::drivable,
                RuleWeights::default(),
            )
        };
        let sel = run(&batch);
        assert_eq!(sel.safe, vec![false, true]);
        assert_eq!(sel.index, Some(1));
        assert_eq!(run(&green).safe, vec![true, true]);
    }

    /// Straight candidates along y = 0 at constant speeds (m per 1 s step), 4 steps each.
    fn straight(speeds: &[f32]) -> Vec<f32> {
        let mut c = Vec::new();
        for v in speeds {
            for s in 0..4 {
                c.extend_from_slice(&[v * (s + 1) as f32, 0.0, 0.0]);
            }
        }
        c
    }

    #[test]
    fn ttc_prefers_the_candidate_that_keeps_a_time_gap() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 4);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        // One agent parked at (20, 0), 4 x 2 m: its rear is at 18 m; ego boxes are 4 x 2 m.
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        batch.agents_mask[h1 - 1] = true;
        let a = (h1 - 1) * D_A;
        batch.agents[a] = 20.0;
        batch.agents[a + 1] = 0.0;
        let mut pred = vec![0.0f32; n * t * 3];
        for s in 0..t {
            pred[s * 3] = 20.0;
        }
        // 3 m/s: at step 4 the front is at 12 + 1.461 + 2 = 15.46 m (no collision), but 0.9 s
        // ahead it reaches 18.16 m > 18 m: TTC fails. 2.5 m/s: 13.46 + 2.25 = 15.71 m: passes.
        let c = straight(&[3.0, 2.5]);
        let run = |w: RuleWeights| {
            select(
                &batch,
                0,
                &c,
                4,
                &[0.5, 0.5],
                &pred,
                (n, h1, t),
                1.0,
                &testkit::drivable,
                w,
            )
        };
        let without = run(RuleWeights {
            ttc: false,
            speed_limit: false,
            ..RuleWeights::default()
        });
        assert_eq!(without.safe, vec![true, true]);
        assert_eq!(without.index, Some(0), "{:?}", without.scores);
        let with = run(RuleWeights {
            speed_limit: false,
            ..RuleWeights::default()
        });
        assert_eq!(with.index, Some(1), "{:?}", with.scores);
        // Progress 12 and 10 of best 12; TTC 0 and 1; comfort 1: (5p + 5ttc + 2)/12 + 0.15.
        let want = [7.0 / 12.0 + 0.15, (5.0 * 10.0 / 12.0 + 7.0) / 12.0 + 0.15];
        for (got, want) in with.scores.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{:?} vs {want}", with.scores);
        }
    }

    #[test]
    fn speed_limit_penalises_the_overspeed_integral() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 4);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        let pred = vec![0.0f32; n * t * 3];
        // The testkit's lanes carry a 15 m/s limit. 20 m/s: overspeed 5 m/s x 4 s = 20 m,
        // score max(0, 1 - 20 / (2.23 x 4)) = 0; 16 m/s: 1 - 4 / 8.92; 15 m/s: 1.
        let c = straight(&[20.0, 16.0, 15.0]);
        let run = |w: RuleWeights| {
            select(
                &batch,
                0,
                &c,
                4,
                &[0.2, 0.4, 0.4],
                &pred,
                (n, h1, t),
                1.0,
                &testkit::drivable,
                w,
            )
        };
        let without = run(RuleWeights {
            ttc: false,
            speed_limit: false,
            ..RuleWeights::default()
        });
        assert_eq!(without.index, Some(0), "{:?}", without.scores);
        let with = run(RuleWeights {
            ttc: false,
            ..RuleWeights::default()
        });
        assert_eq!(with.index, Some(2), "{:?}", with.scores);
        let sl16 = 1.0 - 4.0 / (2.23 * 4.0);
        let want = [
            (5.0 + 2.0) / 11.0 + 0.06,
            (5.0 * 64.0 / 80.0 + 4.0 * sl16 + 2.0) / 11.0 + 0.12,
            (5.0 * 60.0 / 80.0 + 4.0 + 2.0) / 11.0 + 0.12,
        ];
        for (got, want) in with.scores.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{:?} vs {want}", with.scores);
        }
    }
}
