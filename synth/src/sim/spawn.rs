//! Initial population: vehicles and bicycles on lanes, pedestrians at crosswalks and on
//! sidewalks, static objects (cones, signs, barriers, generic objects, parked cars), the ego.

use std::collections::VecDeque;

use carp_ingest::log::Category;

use super::Static;
use super::peds::{CrossState, Ped};
use super::vehicle::Vehicle;
use crate::geom::Polyline;
use crate::rng::Rng;
use crate::world::{ElemKind, World};

/// Mean spacing between spawned vehicles at density 1, metres of lane.
const SPACING_M: f64 = 75.0;

pub(super) fn car(rng: &mut Rng, elem: usize, s: f64, v: f64, seed: u64) -> Vehicle {
    let truck = rng.chance(0.07);
    let size = if truck {
        [
            rng.range(9.5, 12.5),
            rng.range(2.4, 2.6),
            rng.range(3.0, 3.8),
        ]
    } else {
        [
            rng.range(4.3, 5.2),
            rng.range(1.8, 2.05),
            rng.range(1.45, 1.9),
        ]
    };
    Vehicle {
        cat: Category::Vehicle,
        size,
        front: size[0] / 2.0,
        rear: size[0] / 2.0,
        center_off: 0.0,
        elem,
        s,
        v,
        a: 0.0,
        plan: VecDeque::new(),
        speed_factor: rng.range(0.85, 1.08),
        speed_cap: 40.0,
        accel: if truck { 1.0 } else { 1.6 },
        brake: 2.0,
        headway: rng.range(1.1, 1.6),
        lc: None,
        lc_next: rng.range(0.0, 1.0),
        lc_random: 0.01,
        rng: Rng::new(seed, 77),
        is_ego: false,
    }
}

/// Vehicles spread along every lane; bicycles on kerb lanes.
pub fn vehicles(w: &World, rng: &mut Rng, density: f64) -> Vec<Vehicle> {
    let mut out = vec![];
    if density <= 0.0 {
        return out;
    }
    let spacing = SPACING_M / density;
    for (ei, e) in w.elems.iter().enumerate() {
        let ElemKind::Lane(li) = e.kind else { continue };
        let kerb = e.right.is_none();
        let len = e.line.len();
        let mut s = rng.range(3.0, spacing.min(len));
        while s < len - 3.0 {
            let seed = rng.next_u64();
            let v = e.speed.min(e.curve_speed) * rng.range(0.5, 0.9);
            let mut veh = car(rng, ei, s, v, seed);
            if kerb && rng.chance(0.06) {
                veh.cat = Category::Bicycle;
                veh.size = [1.8, 0.6, 1.7];
                veh.front = 0.9;
                veh.rear = 0.9;
                veh.speed_cap = rng.range(4.0, 6.5);
                veh.accel = 0.8;
                veh.v = veh.v.min(veh.speed_cap);
            }
            let _ = li;
            veh.refill(w, 150.0);
            out.push(veh);
            s += spacing * rng.range(0.6, 1.4);
        }
    }
    out
}

/// Crossers at every junction crossing and strollers on sidewalks.
pub fn pedestrians(w: &World, rng: &mut Rng, density: f64, sidewalks: &[Polyline]) -> Vec<Ped> {
    let mut out = vec![];
    for (j, jn) in w.junctions.iter().enumerate() {
        for k in 0..jn.crossings.len() {
            let n = (5.0 * density).round() as usize;
            for _ in 0..n {
                let state = if rng.chance(0.5) {
                    CrossState::Waiting
                } else {
                    let far = rng.range(4.0, 25.0);
                    CrossState::Strolling(rng.range(0.0, far), far, rng.chance(0.5))
                };
                out.push(Ped::Crosser {
                    j,
                    k,
                    side: rng.chance(0.5),
                    state,
                    speed: 1.3,
                    jitter: [rng.range(-0.8, 0.8), rng.range(-0.8, 0.8)],
                    rng: Rng::new(rng.next_u64(), 5),
                });
            }
        }
    }
    for (walk, sw) in sidewalks.iter().enumerate() {
        let n = (sw.len() / 60.0 * density).round() as usize;
        for _ in 0..n {
            let v = rng.range(1.0, 1.6) * if rng.chance(0.5) { 1.0 } else { -1.0 };
            out.push(Ped::Stroller {
                walk,
                s: rng.range(0.0, sw.len()),
                v,
            });
        }
    }
    out
}

/// Cones and construction signs at road edges, barriers and parked cars in the car park,
/// generic objects on walkways.
pub fn statics(w: &World, rng: &mut Rng, density: f64) -> Vec<Static> {
    let mut out = vec![];
    for (i, &(p, h)) in w.roadside.iter().enumerate() {
        // roadside spots come in groups of four: three cones and a construction-zone sign
        let cat = if i % 4 == 3 {
            Category::CzoneSign
        } else {
            Category::TrafficCone
        };
        let size = if cat == Category::CzoneSign {
            [0.6, 0.2, 1.2]
        } else {
            [0.4, 0.4, 0.7]
        };
        out.push(Static { cat, p, h, size });
    }
    for &(p, h) in &w.parking {
        if rng.chance(0.6 * density.min(1.5)) {
            out.push(Static {
                cat: Category::Vehicle,
                p,
                h,
                size: [
                    rng.range(4.3, 5.1),
                    rng.range(1.8, 2.0),
                    rng.range(1.45, 1.85),
                ],
            });
        }
    }
    if let Some(cp) = w.carparks.first() {
        let (x0, y0) = (cp.ring[0][0], cp.ring[0][1]);
        let x1 = cp.ring[2][0];
        let ymid = 0.5 * (y0 + cp.ring[2][1]);
        let mut x = x0 + 4.0;
        while x < x1 - 4.0 {
            out.push(Static {
                cat: Category::Barrier,
                p: [x, ymid],
                h: 0.0,
                size: [2.0, 0.5, 1.0],
            });
            x += 8.0;
        }
    }
    for ww in w.walkways.iter().step_by(5) {
        let r = &ww.ring;
        let c = [
            0.5 * (r[0][0] + r[r.len() / 2][0]),
            0.5 * (r[0][1] + r[r.len() / 2][1]),
        ];
        out.push(Static {
            cat: Category::GenericObject,
            p: c,
            h: rng.range(-3.0, 3.0),
            size: [0.7, 0.7, 1.0],
        });
    }
    out
}

/// Puts the ego on the middle lane of road 1, heading west about 100 m before junction A,
/// removing vehicles that would overlap it. Returns its index.
pub fn insert_ego(w: &World, veh: &mut Vec<Vehicle>, rng: &mut Rng) -> usize {
    // a lane whose successor connectors enter junction 0 and which has both neighbours
    let target = w
        .elems
        .iter()
        .position(|e| {
            matches!(e.kind, ElemKind::Lane(_))
                && e.left.is_some()
                && e.right.is_some()
                && e.succ.iter().any(|&c| w.elems[c].junction == Some(0))
        })
        .unwrap_or(0);
    // its predecessor lane (through a segment connector), if any
    let start = w
        .elems
        .iter()
        .position(|e| {
            matches!(e.kind, ElemKind::Lane(_))
                && e.succ
                    .iter()
                    .any(|&c| w.elems[c].succ.contains(&target) && w.elems[c].junction.is_none())
        })
        .unwrap_or(target);
    let s0 = 20.0;
    veh.retain(|v| {
        !((v.elem == start && (v.s - s0).abs() < 25.0)
            || (v.elem == target && v.s < 10.0 && start != target))
    });
    let e = &w.elems[start];
    let v0 = 0.6 * e.speed;
    let seed = rng.next_u64();
    let mut ego = car(rng, start, s0, v0, seed);
    ego.cat = Category::Vehicle;
    ego.size = [5.176, 2.297, 1.777];
    ego.front = 4.049;
    ego.rear = 1.127;
    ego.center_off = super::EGO_CENTER_OFF;
    ego.speed_factor = rng.range(0.93, 1.0);
    ego.accel = 1.3;
    ego.brake = 2.0;
    ego.headway = 1.5;
    ego.lc_random = 0.06;
    ego.is_ego = true;
    ego.plan.clear();
    if start != target
        && let Some(c) = w.elems[start]
            .succ
            .iter()
            .copied()
            .find(|&c| w.elems[c].succ.contains(&target))
    {
        ego.plan.push_back(c);
        ego.plan.push_back(target);
    }
    ego.refill(w, 150.0);
    veh.push(ego);
    veh.len() - 1
}
