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
use crate::tags::{Facts, LeadFact, tags_for};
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
    for f in 0..n_frames {
        let prev = if f > 0 { Some(&facts[f - 1]) } else { None };
        for tag in tags_for(&facts[f], prev) {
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
    // lane changes (sequential, deterministic order)
    for i in 0..veh.len() {
        if veh[i].cat != Category::Vehicle || veh[i].lc.is_some() || t < veh[i].lc_next {
            continue;
        }
        veh[i].lc_next = t + 1.0;
        let e = &w.elems[veh[i].elem];
        if !matches!(e.kind, ElemKind::Lane(_)) || veh[i].v < 3.0 {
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
        let (p, _) = veh[i].pose(w, t);
        let s_t = w.elems[target].line.project(p);
        let me = &veh[i];
        let safe = occ[target].iter().all(|&(s, j)| {
            let o = &veh[j];
            if s >= s_t {
                s - o.rear - s_t - me.front > (0.8 * me.v).max(6.0)
            } else {
                s_t - me.rear - s - o.front > (1.0 * o.v).max(6.0)
            }
        });
        if safe {
            veh[i].change_lane(w, target, t);
        }
    }
    let occ = occupancy(w, veh, t);
    let acc: Vec<f64> = (0..veh.len())
        .map(|i| {
            let v0 = veh[i].desired_speed(w);
            let lead = veh[i].lead(i, w, &occ, veh, t);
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
