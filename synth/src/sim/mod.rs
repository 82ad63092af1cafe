//! The traffic simulation of one log: vehicles (IDM, signals, lane changes), bicycles,
//! pedestrians, static objects and the ego, stepped at 20 Hz (the lidar clock); the ego pose
//! stream is produced at 100 Hz by exact constant-acceleration interpolation inside steps.

pub mod peds;
pub mod spawn;
pub mod vehicle;

use carp_ingest::log::Category;

use crate::SynthOptions;
use crate::geom::{P, Polyline, dist, point_in_ring, wrap};
use crate::names::{Location, LogClock};
use crate::rng::Rng;
use crate::tags::{Facts, LeadFact, SLOT_FRAMES, tags_for, written_tags};
use crate::world::{ElemKind, Light, Turn, World};
use peds::Ped;
use vehicle::{LaneChange, Occupancy, Vehicle, pose_on, travel};

/// Simulation step = lidar period, seconds.
pub const DT: f64 = 0.05;
/// Ego pose period, seconds (100 Hz).
pub const POSE_DT: f64 = 0.01;
/// Ego pose clock offset from the lidar clock, µs (so linked poses never share a timestamp).
pub const POSE_OFFSET_US: i64 = 1_700;
/// Range within which objects get lidar boxes, metres.
pub const VISIBLE_RANGE: f64 = 100.0;
/// Slowest speed at which a vehicle starts a lane change, m/s (slower, the cosine lateral
/// profile turns the box across the old lane).
pub const LC_MIN_SPEED: f64 = 5.0;
/// Scene length in lidar frames (20 s).
pub const SCENE_FRAMES: usize = 400;
/// Ego: rear axle to box centre (Pacifica, nuplan-format §1.5).
pub const EGO_CENTER_OFF: f64 = 1.461;

/// One ego_pose row (local metres; body-frame velocity/acceleration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRow {
    /// Timestamp, µs.
    pub t_us: i64,
    /// Rear axle x, y (local) and heading.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Heading, rad.
    pub h: f64,
    /// Body-frame velocity.
    pub vx: f64,
    /// See `vx`.
    pub vy: f64,
    /// Body-frame acceleration.
    pub ax: f64,
    /// See `ax`.
    pub ay: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
}

/// One track (a visibility run of one object).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackRow {
    /// Category.
    pub cat: Category,
    /// Length, width, height.
    pub size: [f64; 3],
}

/// One lidar_box (local metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxRow {
    /// Track index.
    pub track: u32,
    /// Centre.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Yaw.
    pub yaw: f64,
    /// Global velocity.
    pub vx: f64,
    /// See `vx`.
    pub vy: f64,
}

/// One scene: frames `[first, end)`, the goal frame, the route.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneRow {
    /// First frame.
    pub first: usize,
    /// One past the last frame.
    pub end: usize,
    /// Frame whose linked ego pose is the goal.
    pub goal_frame: usize,
    /// Roadblock / roadblock-connector fids driven from scene start to the goal.
    pub roadblocks: Vec<i64>,
}

/// Everything one log DB will contain, in local metres.
#[derive(Debug, Clone)]
pub struct SimLog {
    /// Log name.
    pub name: String,
    /// Calendar data.
    pub clock: LogClock,
    /// Log start, µs.
    pub start_us: i64,
    /// Lidar timestamps, µs.
    pub lidar_us: Vec<i64>,
    /// 100 Hz ego poses.
    pub poses: Vec<PoseRow>,
    /// Linked pose per frame.
    pub frame_pose: Vec<usize>,
    /// Tracks.
    pub tracks: Vec<TrackRow>,
    /// Boxes per frame, sorted by track.
    pub boxes: Vec<Vec<BoxRow>>,
    /// Light status per frame for every signalised connector (fid order).
    pub lights: Vec<Vec<(i64, Light)>>,
    /// (frame, tag) pairs, sorted.
    pub tags: Vec<(usize, &'static str)>,
    /// Scenes.
    pub scenes: Vec<SceneRow>,
    /// Element under the ego per frame.
    pub ego_elem: Vec<usize>,
}

/// A static object.
#[derive(Debug, Clone, Copy)]
pub struct Static {
    /// Category (cone, barrier, czone sign, generic object, or a parked vehicle).
    pub cat: Category,
    /// Centre.
    pub p: P,
    /// Yaw.
    pub h: f64,
    /// Length, width, height.
    pub size: [f64; 3],
}

/// Ego state recorded at a step, enough to interpolate inside it.
#[derive(Debug, Clone)]
struct EgoStep {
    elem: usize,
    s: f64,
    v: f64,
    a: f64,
    lc: Option<LaneChange>,
    plan: Vec<usize>,
}

fn ego_pose_at(w: &World, st: &EgoStep, delta: f64, t: f64) -> (P, f64, f64, f64) {
    let (ds, v1) = travel(st.v, st.a, delta);
    let mut s = st.s + ds;
    let mut elem = st.elem;
    let mut lc = st.lc;
    let mut k = 0;
    while s > w.elems[elem].line.len() && k < st.plan.len() {
        s -= w.elems[elem].line.len();
        elem = st.plan[k];
        k += 1;
        if w.elems[elem].junction.is_some() {
            lc = None;
        }
    }
    let (p, h) = pose_on(w, elem, s, v1, lc, t);
    let dd = lc.map_or(0.0, |l| l.offset(t).1);
    (
        p,
        h,
        (v1 * v1 + dd * dd).sqrt(),
        if v1 > 0.0 { st.a } else { 0.0 },
    )
}

/// Calendar start and name pieces of log `k`; the first segment number encodes `k`
/// (`10 k + r`, r < 10) so names of one run never collide.
fn make_clock(rng: &mut Rng, minutes: f64, k: usize) -> LogClock {
    let vehicles = [
        "veh-12", "veh-14", "veh-20", "veh-24", "veh-26", "veh-35", "veh-37", "veh-38", "veh-40",
        "veh-47",
    ];
    let seg_start = (k as u32).wrapping_mul(10) + rng.below(10) as u32;
    LogClock {
        ymdhms: [
            2021,
            5 + rng.below(6) as i64,
            1 + rng.below(28) as i64,
            rng.below(24) as i64,
            rng.below(60) as i64,
            rng.below(60) as i64,
        ],
        vehicle: vehicles[rng.below(vehicles.len())].to_string(),
        seg_start,
        seg_end: seg_start + (minutes * 60.0).round() as u32,
    }
}

/// Simulates log `k` of `opts`.
pub fn simulate(w: &World, loc: &Location, opts: &SynthOptions, k: usize) -> SimLog {
    let mut rng = Rng::new(opts.seed, 1_000 + k as u64);
    let clock = make_clock(&mut rng, opts.minutes_per_log, k);
    let name = clock.log_name();
    let start_us = clock.unix_us();
    let base_us = start_us + 500_000;
    let n_frames = ((opts.minutes_per_log * 60.0 / DT).round() as usize).max(1);
    let sidewalks: Vec<Polyline> = w
        .sidewalks
        .iter()
        .map(|s| Polyline::new(s.clone()))
        .collect();

    let mut veh = spawn::vehicles(w, &mut rng, opts.agent_density);
    let mut peds = spawn::pedestrians(w, &mut rng, opts.agent_density, &sidewalks);
    let statics = spawn::statics(w, &mut rng, opts.agent_density);
    // warm-up without the ego so queues and gaps look like steady traffic
    let warm = 40.0;
    let mut t = -warm;
    while t < -1e-9 {
        step_vehicles(w, &mut veh, t, None);
        for p in &mut peds {
            p.step(&w.junctions, &sidewalks, t, DT);
        }
        t += DT;
    }
    let ego_i = spawn::insert_ego(w, &mut veh, &mut rng);

    let n_veh = veh.len();
    let n_obj = n_veh + peds.len() + statics.len();
    let mut cur_track: Vec<Option<u32>> = vec![None; n_obj];
    let mut tracks: Vec<TrackRow> = vec![];
    let mut boxes: Vec<Vec<BoxRow>> = Vec::with_capacity(n_frames);
    let mut lights = Vec::with_capacity(n_frames);
    let mut facts: Vec<Facts> = Vec::with_capacity(n_frames);
    let mut ego_steps: Vec<EgoStep> = Vec::with_capacity(n_frames + 1);
    let mut ego_elem = Vec::with_capacity(n_frames);
    let mut signalised: Vec<(i64, usize, usize)> = w
        .connectors
        .iter()
        .filter_map(|c| c.signal.map(|(j, ph)| (c.fid, j, ph)))
        .collect();
    signalised.sort();

    let near = if loc.left_hand {
        Turn::Left
    } else {
        Turn::Right
    };
    for f in 0..n_frames + 1 {
        let t = f as f64 * DT;
        if f < n_frames {
            let (ego_p, ego_h) = veh[ego_i].pose(w, t);
            // boxes
            let mut frame_boxes = vec![];
            let mut push = |obj: usize,
                            cat: Category,
                            size: [f64; 3],
                            p: P,
                            h: f64,
                            v: f64,
                            frame_boxes: &mut Vec<BoxRow>| {
                if dist(p, ego_p) <= VISIBLE_RANGE {
                    let tr = *cur_track[obj].get_or_insert_with(|| {
                        tracks.push(TrackRow { cat, size });
                        (tracks.len() - 1) as u32
                    });
                    frame_boxes.push(BoxRow {
                        track: tr,
                        x: p[0],
                        y: p[1],
                        yaw: wrap(h),
                        vx: v * h.cos(),
                        vy: v * h.sin(),
                    });
                } else {
                    cur_track[obj] = None;
                }
            };
            for (i, vh) in veh.iter().enumerate() {
                if i == ego_i {
                    continue;
                }
                let (p, h) = vh.box_pose(w, t);
                push(i, vh.cat, vh.size, p, h, vh.v, &mut frame_boxes);
            }
            for (i, pd) in peds.iter().enumerate() {
                let (p, h, v) = pd.pose(&w.junctions, &sidewalks);
                push(
                    n_veh + i,
                    Category::Pedestrian,
                    [0.6, 0.7, 1.75],
                    p,
                    h,
                    v,
                    &mut frame_boxes,
                );
            }
            for (i, s) in statics.iter().enumerate() {
                push(
                    n_veh + peds.len() + i,
                    s.cat,
                    s.size,
                    s.p,
                    s.h,
                    0.0,
                    &mut frame_boxes,
                );
            }
            frame_boxes.sort_by_key(|b| b.track);
            lights.push(
                signalised
                    .iter()
                    .map(|&(fid, j, ph)| (fid, w.junctions[j].light(ph, t)))
                    .collect::<Vec<_>>(),
            );
            facts.push(ego_facts(
                w, &veh, ego_i, ego_p, ego_h, &peds, &sidewalks, &statics, t, near,
            ));
            boxes.push(frame_boxes);
            ego_elem.push(veh[ego_i].elem);
        }
        step_vehicles(w, &mut veh, t, Some((ego_i, &mut ego_steps)));
        for p in &mut peds {
            p.step(&w.junctions, &sidewalks, t, DT);
        }
    }

    // lidar clock with small jitter; 100 Hz ego poses offset by POSE_OFFSET_US
    let lidar_us: Vec<i64> = (0..n_frames)
        .map(|f| base_us + f as i64 * 50_000 + (rng.below(401) as i64 - 200))
        .collect();
    let first_pose_us = base_us - 10_000 + POSE_OFFSET_US;
    let n_poses = n_frames * 5 + 2;
    let mut raw = Vec::with_capacity(n_poses);
    for j in 0..n_poses {
        let t_us = first_pose_us + j as i64 * 10_000;
        let tau = (t_us - base_us) as f64 * 1e-6;
        let kstep = ((tau / DT).floor().max(0.0) as usize).min(ego_steps.len() - 1);
        let delta = tau - kstep as f64 * DT;
        let (p, h, v, a) = ego_pose_at(w, &ego_steps[kstep], delta, tau);
        raw.push((t_us, p, h, v, a));
    }
    let poses: Vec<PoseRow> = (0..raw.len())
        .map(|j| {
            let jp = j.saturating_sub(1);
            let jn = (j + 1).min(raw.len() - 1);
            let span = (raw[jn].0 - raw[jp].0) as f64 * 1e-6;
            let yaw_rate = if span > 0.0 {
                wrap(raw[jn].2 - raw[jp].2) / span
            } else {
                0.0
            };
            let (t_us, p, h, v, a) = raw[j];
            PoseRow {
                t_us,
                x: p[0],
                y: p[1],
                h,
                vx: v,
                vy: 0.0,
                ax: a,
                ay: v * yaw_rate,
                yaw_rate,
            }
        })
        .collect();
    let frame_pose: Vec<usize> = lidar_us
        .iter()
        .map(|&t| (((t - first_pose_us) as f64 / 10_000.0).round() as usize).min(poses.len() - 1))
        .collect();

    // scenes
    let mut scenes = vec![];
    let mut first = 0;
    while first < n_frames {
        let end = (first + SCENE_FRAMES).min(n_frames);
        let goal_frame = (end - 1 + 100).min(n_frames - 1);
        let mut roadblocks: Vec<i64> = vec![];
        for &e in &ego_elem[first..=goal_frame] {
            let b = w.elems[e].block;
            if !roadblocks.contains(&b) {
                roadblocks.push(b);
            }
        }
        scenes.push(SceneRow {
            first,
            end,
            goal_frame,
            roadblocks,
        });
        first = end;
    }

    // tags (lateral acceleration from the linked 100 Hz pose)
    for (f, fa) in facts.iter_mut().enumerate() {
        fa.lat_acc = poses[frame_pose[f]].ay;
    }
    let mut tags = vec![];
    // the frame at which the ego entered its current junction connector (`usize::MAX`: it was
    // already on it when the log began, so its entry is not in the log)
    let mut entry: Option<usize> = None;
    for f in 0..n_frames {
        entry = facts[f]
            .junction_turn
            .map(|_| entry.unwrap_or(if f == 0 { usize::MAX } else { f }));
        let since_entry_s = entry
            .filter(|&e| e != usize::MAX)
            .map(|e| (lidar_us[f] - lidar_us[e]) as f64 * 1e-6);
        let fired = tags_for(&facts[f], since_entry_s);
        for tag in written_tags(&fired, f / SLOT_FRAMES) {
            tags.push((f, tag));
        }
    }
    tags.sort();
    tags.dedup();

    SimLog {
        name,
        clock,
        start_us,
        lidar_us,
        poses,
        frame_pose,
        tracks,
        boxes,
        lights,
        tags,
        scenes,
        ego_elem,
    }
}

/// Builds the per-element occupancy (lane-changing vehicles also hold their old lane).
fn occupancy(w: &World, veh: &[Vehicle], t: f64) -> Occupancy {
    let mut occ: Occupancy = vec![vec![]; w.elems.len()];
    for (i, v) in veh.iter().enumerate() {
        occ[v.elem].push((v.s, i));
        if let Some(lc) = v.lc
            && lc.offset(t).0.abs() > 1.2
            && w.elems[lc.from_elem].block == w.elems[v.elem].block
        {
            let (p, _) = v.pose(w, t);
            occ[lc.from_elem].push((w.elems[lc.from_elem].line.project(p), i));
        }
    }
    for o in &mut occ {
        o.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }
    occ
}

/// One 20 Hz step of all vehicles: lane-change decisions, IDM, integration.
fn step_vehicles(w: &World, veh: &mut [Vehicle], t: f64, ego: Option<(usize, &mut Vec<EgoStep>)>) {
    let occ = occupancy(w, veh, t);
    let boxes: Vec<(P, f64)> = veh.iter().map(|v| v.box_pose(w, t)).collect();
    // lane changes (sequential, deterministic order)
    for i in 0..veh.len() {
        if veh[i].cat != Category::Vehicle || veh[i].lc.is_some() || t < veh[i].lc_next {
            continue;
        }
        veh[i].lc_next = t + 1.0;
        let e = &w.elems[veh[i].elem];
        if !matches!(e.kind, ElemKind::Lane(_)) || veh[i].v < LC_MIN_SPEED {
            continue;
        }
        if veh[i].dist_to_junction(w) < veh[i].v * vehicle::LC_DURATION + 10.0 {
            continue;
        }
        let v0 = veh[i].desired_speed(w);
        let lead = veh[i].lead(i, w, &occ, veh, t);
        let slow_lead = lead.is_some_and(|l| l.who.is_some() && l.gap < 40.0 && l.v < v0 - 2.0);
        // the ego also leaves a straight-only lane to reach a turn lane before a junction
        let straight_ahead = veh[i].is_ego
            && veh[i]
                .plan
                .iter()
                .take(3)
                .any(|&n| w.elems[n].junction.is_some() && w.elems[n].turn == Turn::Straight);
        let want = slow_lead && veh[i].rng.chance(0.6)
            || straight_ahead && veh[i].rng.chance(0.5)
            || veh[i].rng.chance(veh[i].lc_random);
        if !want {
            continue;
        }
        let sides: Vec<usize> = [e.left, e.right].into_iter().flatten().collect();
        if sides.is_empty() {
            continue;
        }
        let target = sides[veh[i].rng.below(sides.len())];
        // room to move over without braking hard behind the current leader, and a clear gap
        let room = lead.is_none_or(|l| l.gap > (veh[i].v * 1.0).max(8.0));
        let safe = room && veh[i].lane_change_clear(i, target, w, veh, &boxes, t);
        if safe {
            veh[i].change_lane(w, target, t);
        }
    }
    // (a lane change keeps the box where it was, so `boxes` still holds)
    let occ = occupancy(w, veh, t);
    let acc: Vec<f64> = (0..veh.len())
        .map(|i| {
            let v0 = veh[i].desired_speed(w);
            let lead = veh[i].lead(i, w, &occ, veh, t);
            let lead = match (lead, veh[i].corridor_lead(i, w, veh, &boxes, t)) {
                (Some(a), Some(b)) if b.gap < a.gap => Some(b),
                (None, b) => b,
                (a, _) => a,
            };
            veh[i].idm(v0, lead)
        })
        .collect();
    for (v, a) in veh.iter_mut().zip(acc) {
        v.a = a;
    }
    if let Some((ei, steps)) = ego {
        let e = &veh[ei];
        steps.push(EgoStep {
            elem: e.elem,
            s: e.s,
            v: e.v,
            a: e.a,
            lc: e.lc,
            plan: e.plan.iter().copied().collect(),
        });
    }
    for v in veh.iter_mut() {
        v.advance(w, DT, t + DT);
        v.refill(w, 150.0);
    }
}

#[allow(clippy::too_many_arguments)]
fn ego_facts(
    w: &World,
    veh: &[Vehicle],
    ego_i: usize,
    ego_p: P,
    ego_h: f64,
    peds: &[Ped],
    sidewalks: &[Polyline],
    statics: &[Static],
    t: f64,
    near: Turn,
) -> Facts {
    let e = &veh[ego_i];
    let elem = &w.elems[e.elem];
    let center = [
        ego_p[0] + EGO_CENTER_OFF * ego_h.cos(),
        ego_p[1] + EGO_CENTER_OFF * ego_h.sin(),
    ];
    let occ = occupancy(w, veh, t);
    let lead = e.lead(ego_i, w, &occ, veh, t).and_then(|l| {
        l.who.map(|j| LeadFact {
            gap: l.gap,
            v: veh[j].v,
            cat: veh[j].cat,
            length: veh[j].size[0],
        })
    });
    // signal ahead
    let mut light_ahead = None;
    if let (ElemKind::Lane(_), Some(&n)) = (elem.kind, e.plan.front())
        && let Some((j, ph)) = w.elems[n].signal
    {
        light_ahead = Some((w.junctions[j].light(ph, t), elem.line.len() - e.s));
    }
    let count = |cat: Category, r: f64, pred: &dyn Fn(&Vehicle) -> bool| {
        veh.iter()
            .enumerate()
            .filter(|(i, v)| {
                *i != ego_i && v.cat == cat && pred(v) && dist(v.box_pose(w, t).0, center) < r
            })
            .count()
    };
    let near_ped = |r: f64, on_cw: bool| {
        peds.iter()
            .filter(|p| {
                (!on_cw || p.on_crosswalk()) && dist(p.pose(&w.junctions, sidewalks).0, center) < r
            })
            .count()
    };
    let near_static = |cat: Category, r: f64| {
        statics
            .iter()
            .filter(|s| s.cat == cat && dist(s.p, center) < r)
            .count()
    };
    let turn = match elem.kind {
        ElemKind::Conn(_) if elem.junction.is_some() => Some(elem.turn),
        _ => None,
    };
    Facts {
        v: e.v,
        a: e.a,
        lat_acc: 0.0,
        lane_change_left: e.lc.map(|l| l.d0 < 0.0),
        junction_turn: turn,
        signalised: elem.signal.is_some(),
        far_turn: turn.is_some_and(|t| t != Turn::Straight && t != near),
        lead,
        light_ahead,
        near_vehicles: count(Category::Vehicle, 30.0, &|_| true),
        near_long: count(Category::Vehicle, 20.0, &|v| v.size[0] > 8.0),
        near_fast: count(Category::Vehicle, 30.0, &|v| v.v > 15.0),
        near_bikes: count(Category::Bicycle, 20.0, &|_| true),
        near_peds: near_ped(20.0, false),
        peds_on_crosswalk: near_ped(25.0, true),
        near_cones: near_static(Category::TrafficCone, 20.0),
        near_barriers: near_static(Category::Barrier, 20.0),
        near_czone: near_static(Category::CzoneSign, 20.0),
        ego_on_crosswalk: w.crosswalks.iter().any(|c| point_in_ring(center, &c.ring)),
        elem_fid: elem.fid,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::names::location;
    use crate::world::{build::build, layout::plan};

    /// Corners of a box (centre, heading, length, width), shrunk by `margin` on each side.
    fn corners(c: P, h: f64, l: f64, wd: f64, margin: f64) -> [P; 4] {
        let (hl, hw) = (l / 2.0 - margin, wd / 2.0 - margin);
        let (cs, sn) = (h.cos(), h.sin());
        [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].map(|(a, b)| {
            [
                c[0] + a * hl * cs - b * hw * sn,
                c[1] + a * hl * sn + b * hw * cs,
            ]
        })
    }

    /// Separating-axis test of two convex quadrilaterals.
    fn quads_overlap(a: &[P; 4], b: &[P; 4]) -> bool {
        for q in [a, b] {
            for k in 0..4 {
                let (p0, p1) = (q[k], q[(k + 1) % 4]);
                let n = [p0[1] - p1[1], p1[0] - p0[0]];
                let proj = |r: &[P; 4]| {
                    r.iter()
                        .map(|p| p[0] * n[0] + p[1] * n[1])
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                            (lo.min(x), hi.max(x))
                        })
                };
                let (a0, a1) = proj(a);
                let (b0, b1) = proj(b);
                if a1 < b0 || b1 < a0 {
                    return false;
                }
            }
        }
        true
    }

    /// Steps the traffic of one log (as `simulate` does) and returns, per overlapping pair of
    /// vehicle boxes (shrunk by 0.2 m), a description of where it happened.
    fn vehicle_overlaps(seed: u64, loc: &str, seconds: f64) -> (usize, Vec<String>) {
        let loc = location(loc).unwrap();
        let w = build(&plan(), loc.left_hand);
        let mut rng = Rng::new(seed, 1_000);
        let mut veh = spawn::vehicles(&w, &mut rng, 1.0);
        let mut t = -40.0;
        while t < -1e-9 {
            step_vehicles(&w, &mut veh, t, None);
            t += DT;
        }
        let ego_i = spawn::insert_ego(&w, &mut veh, &mut rng);
        let mut out = vec![];
        let mut frames = 0;
        let n = (seconds / DT) as usize;
        for f in 0..n {
            let t = f as f64 * DT;
            let quads: Vec<[P; 4]> = veh
                .iter()
                .map(|v| {
                    let (p, h) = v.box_pose(&w, t);
                    corners(p, h, v.size[0], v.size[1], 0.2)
                })
                .collect();
            let mut any = false;
            for i in 0..veh.len() {
                for j in i + 1..veh.len() {
                    if quads_overlap(&quads[i], &quads[j]) {
                        any = true;
                        let d = |k: usize| {
                            let v = &veh[k];
                            let e = &w.elems[v.elem];
                            format!(
                                "{}{}:{:?}/{:?}{} v={:.1} s={:.1}",
                                if k == ego_i { "EGO " } else { "" },
                                e.fid,
                                e.kind,
                                e.turn,
                                if v.lc.is_some() { " LC" } else { "" },
                                v.v,
                                v.s
                            )
                        };
                        out.push(format!("t={t:.2} {} | {}", d(i), d(j)));
                    }
                }
            }
            frames += usize::from(any);
            step_vehicles(&w, &mut veh, t, None);
        }
        (frames, out)
    }

    #[test]
    fn vehicles_do_not_drive_into_each_other() {
        // Before the corridor and lane-change checks: 298, 755 and 1 of these logs' 2,400
        // frames had two vehicle boxes overlapping (cars entering a lane another connector also
        // feeds, diverges, lane changes next to the ends of a lane).
        let mut total = (0, 0);
        for (seed, loc) in [
            (1, "us-nv-las-vegas-strip"),
            (2, "sg-one-north"),
            (3, "us-ma-boston"),
            (4, "us-pa-pittsburgh-hazelwood"),
        ] {
            let (frames, pairs) = vehicle_overlaps(seed, loc, 120.0);
            for p in pairs.iter().take(5) {
                eprintln!("{loc} {p}");
            }
            eprintln!(
                "{loc}: {frames} of {} frames with an overlap",
                (120.0 / DT) as usize
            );
            total = (total.0 + frames, total.1 + (120.0 / DT) as usize);
        }
        // a residue at junction corners (a turning box's swing) is tolerated: at most 0.1 %
        assert!(
            total.0 * 1000 <= total.1,
            "vehicle boxes overlap in {} of {} frames",
            total.0,
            total.1
        );
    }

    /// A car `s` metres along element `elem` of `w`, at speed `v`, with an empty plan.
    fn car_at(w: &World, elem: usize, s: f64, v: f64) -> Vehicle {
        let mut rng = Rng::new(5, 5);
        let mut c = spawn::car(&mut rng, elem, s, v, 9);
        c.size = [4.6, 1.9, 1.6];
        c.front = 2.3;
        c.rear = 2.3;
        c.plan.clear();
        let _ = w;
        c
    }

    #[test]
    fn corridor_sees_the_other_branch_of_a_diverge() {
        let loc = location("us-nv-las-vegas-strip").unwrap();
        let w = build(&plan(), loc.left_hand);
        // a lane whose end splits into two connectors
        let lane = (0..w.elems.len())
            .find(|&e| matches!(w.elems[e].kind, ElemKind::Lane(_)) && w.elems[e].succ.len() >= 2)
            .unwrap();
        let (c1, c2) = (w.elems[lane].succ[0], w.elems[lane].succ[1]);
        let len = w.elems[lane].line.len();
        // A 1.5 m into branch c1; B 4 m before the end of the lane, planning branch c2
        let a = car_at(&w, c1, 1.5, 2.0);
        let mut b = car_at(&w, lane, len - 4.0, 8.0);
        b.plan.push_back(c2);
        b.plan.extend(w.elems[c2].succ.iter().copied());
        let veh = vec![a, b];
        let occ = occupancy(&w, &veh, 0.0);
        let boxes: Vec<(P, f64)> = veh.iter().map(|v| v.box_pose(&w, 0.0)).collect();
        // following its own elements only, B sees nothing of A
        assert!(
            veh[1]
                .lead(1, &w, &occ, &veh, 0.0)
                .is_none_or(|l| l.who != Some(0))
        );
        let l = veh[1]
            .corridor_lead(1, &w, &veh, &boxes, 0.0)
            .expect("A is in B's corridor");
        assert_eq!(l.who, Some(0));
        // bumper gap by hand: 4 m of lane + 1.5 m of branch between the centres (the branches
        // have barely separated there), less the two half lengths
        let expect = 4.0 + 1.5 - 2.3 - 2.3;
        assert!((l.gap - expect).abs() < 0.6, "gap {} vs {expect}", l.gap);
        // and A, ahead, does not brake for B behind it
        assert!(
            veh[0]
                .corridor_lead(0, &w, &veh, &boxes, 0.0)
                .is_none_or(|l| l.who != Some(1))
        );
    }

    #[test]
    fn lane_change_gap_counts_cars_past_the_end_of_the_target_lane() {
        let loc = location("us-nv-las-vegas-strip").unwrap();
        let w = build(&plan(), loc.left_hand);
        // a lane with a right neighbour whose successor continues the road (not a junction)
        let (lane, target) = (0..w.elems.len())
            .filter(|&e| matches!(w.elems[e].kind, ElemKind::Lane(_)))
            .find_map(|e| {
                let r = w.elems[e].right?;
                let s = *w.elems[r].succ.first()?;
                (w.elems[s].junction.is_none()).then_some((e, r))
            })
            .unwrap();
        let len = w.elems[lane].line.len();
        let next = w.elems[target].succ[0];
        let me = car_at(&w, lane, len - 6.0, 8.0);
        // a car 1 m into the target's successor: its rear is ~1 m behind our front, on another
        // element than the target lane itself
        let other = car_at(&w, next, 1.0, 0.0);
        let veh = vec![me, other];
        let boxes: Vec<(P, f64)> = veh.iter().map(|v| v.box_pose(&w, 0.0)).collect();
        assert!(!veh[0].lane_change_clear(0, target, &w, &veh, &boxes, 0.0));
        // 40 m further on it is out of the way
        let far = car_at(&w, w.elems[next].succ[0], 40.0, 0.0);
        let veh = vec![veh[0].clone(), far];
        let boxes: Vec<(P, f64)> = veh.iter().map(|v| v.box_pose(&w, 0.0)).collect();
        assert!(veh[0].lane_change_clear(0, target, &w, &veh, &boxes, 0.0));
    }

    #[test]
    fn lane_change_gap_to_an_ego_counts_its_box_centre_once() {
        // An ego (box centre 1.461 m ahead of its rear axle) standing in the target lane ahead
        // of a car: the bumper gap is measured from the ego's box centre, which the boxes
        // already hold; subtracting the offset again shrank every gap to an ego by 1.461 m.
        let loc = location("us-nv-las-vegas-strip").unwrap();
        let w = build(&plan(), loc.left_hand);
        let (lane, target) = (0..w.elems.len())
            .filter(|&e| matches!(w.elems[e].kind, ElemKind::Lane(_)))
            .find_map(|e| {
                let r = w.elems[e].right?;
                (w.elems[e].line.len() > 60.0 && w.elems[r].line.len() > 60.0).then_some((e, r))
            })
            .unwrap();
        let me = car_at(&w, lane, 20.0, 0.0);
        let (p, _) = me.pose(&w, 0.0);
        let s_me = w.elems[target].line.project(p);
        // required gap at standstill: 6 m bumper to bumper (both 4.6 m long)
        let ego_at = |gap: f64| {
            let mut e = car_at(&w, target, 0.0, 0.0);
            e.center_off = EGO_CENTER_OFF;
            // box centre = s + center_off; its rear bumper = centre - 2.3; our front = s_me + 2.3
            e.s = s_me + 2.3 + gap + 2.3 - EGO_CENTER_OFF;
            e
        };
        for (gap, clear) in [(6.6, true), (5.4, false)] {
            let veh = vec![me.clone(), ego_at(gap)];
            let boxes: Vec<(P, f64)> = veh.iter().map(|v| v.box_pose(&w, 0.0)).collect();
            assert_eq!(
                veh[0].lane_change_clear(0, target, &w, &veh, &boxes, 0.0),
                clear,
                "gap {gap} m"
            );
        }
    }
}
