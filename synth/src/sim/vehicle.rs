//! Vehicles on the lane graph: IDM car following, red-light stops, curvature speed limits,
//! gap-checked lane changes. The ego is a vehicle with its own parameters.

use std::collections::VecDeque;

use carp_ingest::log::Category;

use crate::geom::{P, dist, wrap};
use crate::rng::Rng;
use crate::world::{ElemKind, Light, World};

/// Corridor look-ahead (`Vehicle::corridor_lead`): base metres plus metres per m/s of speed,
/// capped.
pub const CORRIDOR_BASE_M: f64 = 20.0;
/// See `CORRIDOR_BASE_M`.
pub const CORRIDOR_PER_MPS: f64 = 4.0;
/// See `CORRIDOR_BASE_M`.
pub const CORRIDOR_MAX_M: f64 = 100.0;
/// Lateral clearance beyond the two half-widths within which a vehicle counts as in the corridor.
pub const CORRIDOR_MARGIN_M: f64 = 0.5;

/// Lateral distance from a lane's centreline within which a box centre counts as on the lane
/// (lane-change gap check).
pub const LC_LATERAL_M: f64 = 2.0;

/// Lane-change duration, seconds.
pub const LC_DURATION: f64 = 4.0;

/// An active lane change: lateral offset from the new lane decays with a cosine profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneChange {
    /// Start time, s.
    pub t0: f64,
    /// Initial lateral offset from the new lane (left positive), m.
    pub d0: f64,
    /// The lane left behind (still occupied while the offset is large).
    pub from_elem: usize,
}

impl LaneChange {
    /// Offset and its rate at time `t`.
    pub fn offset(&self, t: f64) -> (f64, f64) {
        let u = ((t - self.t0) / LC_DURATION).clamp(0.0, 1.0);
        let ph = std::f64::consts::PI * u;
        let d = self.d0 * 0.5 * (1.0 + ph.cos());
        let dd = if u > 0.0 && u < 1.0 {
            -self.d0 * 0.5 * std::f64::consts::PI / LC_DURATION * ph.sin()
        } else {
            0.0
        };
        (d, dd)
    }
}

/// One vehicle (car, truck, bicycle or the ego).
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Category (vehicle or bicycle).
    pub cat: Category,
    /// Box length, width, height.
    pub size: [f64; 3],
    /// Distance from the reference point to the front / rear bumper.
    pub front: f64,
    /// See `front`.
    pub rear: f64,
    /// Reference point to box centre along the heading (1.461 for the ego's rear axle).
    pub center_off: f64,
    /// Current element.
    pub elem: usize,
    /// Arc length on it.
    pub s: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Acceleration chosen for the current step.
    pub a: f64,
    /// Upcoming elements.
    pub plan: VecDeque<usize>,
    /// Desired speed as a fraction of the limit.
    pub speed_factor: f64,
    /// Absolute desired speed cap (bicycles).
    pub speed_cap: f64,
    /// IDM max acceleration and comfortable braking.
    pub accel: f64,
    /// See `accel`.
    pub brake: f64,
    /// Time headway, s.
    pub headway: f64,
    /// Active lane change.
    pub lc: Option<LaneChange>,
    /// Next time a lane change may be considered.
    pub lc_next: f64,
    /// Probability of a spontaneous lane change per check.
    pub lc_random: f64,
    /// Own random stream.
    pub rng: Rng,
    /// True for the ego.
    pub is_ego: bool,
}

/// What a vehicle sees ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lead {
    /// Bumper-to-bumper gap, m.
    pub gap: f64,
    /// Leader speed, m/s.
    pub v: f64,
    /// Leader vehicle index, None for a stop line.
    pub who: Option<usize>,
}

/// Per-element occupancy: (s, vehicle index) sorted by s.
pub type Occupancy = Vec<Vec<(f64, usize)>>;

impl Vehicle {
    /// Fills the plan so that at least `horizon` metres lie ahead.
    pub fn refill(&mut self, w: &World, horizon: f64) {
        let mut ahead = w.elems[self.elem].line.len() - self.s;
        for &e in &self.plan {
            ahead += w.elems[e].line.len();
        }
        while ahead < horizon {
            let last = *self.plan.back().unwrap_or(&self.elem);
            let succ = &w.elems[last].succ;
            if succ.is_empty() {
                break;
            }
            // the ego prefers turns so logs contain left/right-turn scenarios
            let turns: Vec<usize> = succ
                .iter()
                .copied()
                .filter(|&c| w.elems[c].turn != crate::world::Turn::Straight)
                .collect();
            let next = if self.is_ego && !turns.is_empty() && self.rng.chance(0.75) {
                turns[self.rng.below(turns.len())]
            } else {
                succ[self.rng.below(succ.len())]
            };
            self.plan.push_back(next);
            ahead += w.elems[next].line.len();
        }
    }

    /// Reference-point pose (x, y, heading) and d-rate at time `t`, local metres.
    pub fn pose(&self, w: &World, t: f64) -> (P, f64) {
        pose_on(w, self.elem, self.s, self.v, self.lc, t)
    }

    /// Box centre and heading.
    pub fn box_pose(&self, w: &World, t: f64) -> (P, f64) {
        let (p, h) = self.pose(w, t);
        (
            [
                p[0] + self.center_off * h.cos(),
                p[1] + self.center_off * h.sin(),
            ],
            h,
        )
    }

    /// Nearest leader within 150 m along the plan, including red/yellow stop lines.
    pub fn lead(
        &self,
        me: usize,
        w: &World,
        occ: &Occupancy,
        vehicles: &[Vehicle],
        t: f64,
    ) -> Option<Lead> {
        let mut best: Option<Lead> = None;
        let consider = |best: &mut Option<Lead>, l: Lead| {
            if best.is_none_or(|b| l.gap < b.gap) {
                *best = Some(l);
            }
        };
        // same element
        for &(s, j) in &occ[self.elem] {
            if j != me && s > self.s {
                let o = &vehicles[j];
                consider(
                    &mut best,
                    Lead {
                        gap: s - o.rear - self.s - self.front,
                        v: o.v,
                        who: Some(j),
                    },
                );
                break;
            }
        }
        if best.is_some() {
            return best;
        }
        let mut offset = w.elems[self.elem].line.len() - self.s;
        let mut prev = self.elem;
        for &e in self.plan.iter().take(4) {
            // stop line before a signalised connector
            if let (ElemKind::Lane(_), Some((j, ph))) = (w.elems[prev].kind, w.elems[e].signal) {
                let light = w.junctions[j].light(ph, t);
                let stop_gap = offset - 1.0 - self.front;
                let must_stop = match light {
                    Light::Red => true,
                    Light::Yellow => stop_gap > self.v * self.v / (2.0 * 3.0),
                    Light::Green => false,
                };
                if must_stop && stop_gap > -0.5 {
                    consider(
                        &mut best,
                        Lead {
                            gap: stop_gap.max(0.05),
                            v: 0.0,
                            who: None,
                        },
                    );
                    return best;
                }
            }
            if let Some(&(s, j)) = occ[e].first()
                && j != me
            {
                let o = &vehicles[j];
                consider(
                    &mut best,
                    Lead {
                        gap: offset + s - o.rear - self.front,
                        v: o.v,
                        who: Some(j),
                    },
                );
                return best;
            }
            offset += w.elems[e].line.len();
            prev = e;
            if offset > 150.0 {
                break;
            }
        }
        best
    }

    /// Nearest vehicle whose box lies in this vehicle's corridor ahead, on any element: the
    /// traffic `lead` cannot see because it only looks along this vehicle's own lane-graph
    /// elements (a car entering the same exit lane from another connector, one still ahead on
    /// the other branch of a diverge, one crossing the junction after its phase ended, a lane
    /// changer). `boxes` holds every vehicle's box centre and heading at the current time.
    pub fn corridor_lead(
        &self,
        me: usize,
        w: &World,
        vehicles: &[Vehicle],
        boxes: &[(P, f64)],
        t: f64,
    ) -> Option<Lead> {
        let reach = (CORRIDOR_BASE_M + CORRIDOR_PER_MPS * self.v).min(CORRIDOR_MAX_M);
        let (my_c, _) = boxes[me];
        // the centreline ahead, sampled every metre from the reference point
        let mut path: Vec<(P, f64)> = Vec::with_capacity(reach as usize + 2);
        let (mut elem, mut s) = (self.elem, self.s);
        let mut next = self.plan.iter();
        let mut d = 0.0;
        while d <= reach {
            let line = &w.elems[elem].line;
            if s > line.len() {
                match next.next() {
                    Some(&e) => {
                        s -= line.len();
                        elem = e;
                        continue;
                    }
                    None => break,
                }
            }
            path.push(line.at(s));
            s += 1.0;
            d += 1.0;
        }
        if path.len() < 2 {
            return None;
        }
        let (my_hl, my_hw) = (self.size[0] / 2.0, self.size[1] / 2.0);
        let mut best: Option<Lead> = None;
        for (j, o) in vehicles.iter().enumerate() {
            let (c, h) = boxes[j];
            if j == me || dist(c, my_c) > reach + my_hl + o.size[0] {
                continue;
            }
            let k = (0..path.len())
                .min_by(|&a, &b| dist(path[a].0, c).total_cmp(&dist(path[b].0, c)))
                .unwrap_or(0);
            let (q, ph) = path[k];
            let (dx, dy) = (c[0] - q[0], c[1] - q[1]);
            let along = k as f64 + dx * ph.cos() + dy * ph.sin();
            // a lane changer still sweeps the band between the new centreline and its offset
            let lat = -dx * ph.sin() + dy * ph.cos();
            let off = self.lc.map_or(0.0, |l| l.offset(t).0);
            let lateral = if (off.min(0.0)..=off.max(0.0)).contains(&lat) {
                0.0
            } else {
                lat.abs().min((lat - off).abs())
            };
            let dh = wrap(h - ph);
            let (hl, hw) = (o.size[0] / 2.0, o.size[1] / 2.0);
            let ext_lat = hl * dh.sin().abs() + hw * dh.cos().abs();
            let ext_lon = hl * dh.cos().abs() + hw * dh.sin().abs();
            // only what is ahead of this vehicle's centre and inside its width (plus a margin)
            if along <= self.center_off || lateral > my_hw + ext_lat + CORRIDOR_MARGIN_M {
                continue;
            }
            if k + 1 == path.len() && along - ext_lon > reach {
                continue;
            }
            let gap = along - ext_lon - self.front;
            if best.is_none_or(|b| gap < b.gap) {
                best = Some(Lead {
                    gap,
                    v: (o.v * dh.cos()).max(0.0),
                    who: Some(j),
                });
            }
        }
        best
    }

    /// Desired speed here, lowered ahead of bends so the vehicle arrives at their speed.
    pub fn desired_speed(&self, w: &World) -> f64 {
        let e = &w.elems[self.elem];
        let mut v0 = (e.speed * self.speed_factor)
            .min(e.curve_speed)
            .min(self.speed_cap);
        let mut dist = e.line.len() - self.s;
        for &n in self.plan.iter().take(3) {
            let ne = &w.elems[n];
            let vn = (ne.speed * self.speed_factor)
                .min(ne.curve_speed)
                .min(self.speed_cap);
            v0 = v0.min((vn * vn + 2.0 * 1.2 * dist.max(0.0)).sqrt());
            dist += ne.line.len();
            if dist > 80.0 {
                break;
            }
        }
        v0.max(0.5)
    }

    /// IDM acceleration.
    pub fn idm(&self, v0: f64, lead: Option<Lead>) -> f64 {
        let free = self.accel * (1.0 - (self.v / v0).powi(4));
        let a = match lead {
            Some(l) => {
                let s_star = 2.0
                    + (self.v * self.headway
                        + self.v * (self.v - l.v) / (2.0 * (self.accel * self.brake).sqrt()))
                    .max(0.0);
                free - self.accel * (s_star / l.gap.max(0.1)).powi(2)
            }
            None => free,
        };
        a.clamp(-7.0, self.accel)
    }

    /// Advances by `dt` with the chosen acceleration (exact constant-acceleration motion,
    /// stopping at zero speed), moving onto the next elements as needed.
    pub fn advance(&mut self, w: &World, dt: f64, t_end: f64) {
        let (ds, v1) = travel(self.v, self.a, dt);
        self.s += ds;
        self.v = v1;
        while self.s > w.elems[self.elem].line.len() {
            let Some(next) = self.plan.pop_front() else {
                self.s = w.elems[self.elem].line.len();
                break;
            };
            self.s -= w.elems[self.elem].line.len();
            self.elem = next;
            // a lane change carries on along the same road, never into a junction
            if w.elems[next].junction.is_some() {
                self.lc = None;
            }
        }
        if let Some(lc) = self.lc
            && t_end >= lc.t0 + LC_DURATION
        {
            self.lc = None;
        }
    }

    /// Distance to the next junction connector along the plan (infinite when none is planned).
    pub fn dist_to_junction(&self, w: &World) -> f64 {
        let mut d = w.elems[self.elem].line.len() - self.s;
        for &e in &self.plan {
            if w.elems[e].junction.is_some() {
                return d;
            }
            d += w.elems[e].line.len();
        }
        f64::INFINITY
    }

    /// Whether lane `target` has room for this vehicle to move in: every vehicle on it, or
    /// whose box is on its centreline extended past both ends (the elements before and after
    /// it, a lane changer still crossing), is far enough ahead (0.8 s, at least 6 m) or behind
    /// (1 s of its speed, at least 6 m). `boxes` holds every vehicle's box centre and heading.
    pub fn lane_change_clear(
        &self,
        me: usize,
        target: usize,
        w: &World,
        vehicles: &[Vehicle],
        boxes: &[(P, f64)],
        t: f64,
    ) -> bool {
        let line = &w.elems[target].line;
        let (p, _) = self.pose(w, t);
        let s_me = line.project(p);
        let (p0, h0) = line.at(0.0);
        let (p1, h1) = line.at(line.len());
        vehicles.iter().enumerate().all(|(j, o)| {
            if j == me {
                return true;
            }
            let (c, h) = boxes[j];
            // arc length along the target's centreline, extended linearly past its ends
            let s_line = line.project(c);
            let (q, hq) = line.at(s_line);
            let along = if s_line <= 0.0 {
                (c[0] - p0[0]) * h0.cos() + (c[1] - p0[1]) * h0.sin()
            } else if s_line >= line.len() {
                line.len() + (c[0] - p1[0]) * h1.cos() + (c[1] - p1[1]) * h1.sin()
            } else {
                s_line
            };
            let base = if s_line <= 0.0 {
                (p0, h0)
            } else if s_line >= line.len() {
                (p1, h1)
            } else {
                (q, hq)
            };
            let lateral =
                (-(c[0] - base.0[0]) * base.1.sin() + (c[1] - base.0[1]) * base.1.cos()).abs();
            let aligned = wrap(h - hq).abs() < std::f64::consts::FRAC_PI_4;
            let on_target = o.elem == target || (aligned && lateral < LC_LATERAL_M);
            if !on_target || (along - s_me).abs() > 80.0 {
                return true;
            }
            // `along` is already o's box centre; compare it with the centre this vehicle will have
            let s_c = s_me + self.center_off;
            let (o_half, me_half) = (o.size[0] / 2.0, self.size[0] / 2.0);
            if along >= s_c {
                along - o_half - s_c - me_half > (0.8 * self.v).max(6.0)
            } else {
                s_c - me_half - along - o_half > (1.0 * o.v).max(6.0)
            }
        })
    }

    /// Starts a lane change to neighbour element `target` at time `t`.
    pub fn change_lane(&mut self, w: &World, target: usize, t: f64) {
        let (p, _) = self.pose(w, t);
        let line = &w.elems[target].line;
        let s_new = line.project(p);
        let (q, h) = line.at(s_new);
        let d0 = -(p[0] - q[0]) * h.sin() + (p[1] - q[1]) * h.cos();
        self.lc = Some(LaneChange {
            t0: t,
            d0,
            from_elem: self.elem,
        });
        self.elem = target;
        self.s = s_new;
        self.plan.clear();
        self.refill(w, 150.0);
    }
}

/// Distance and end speed after `dt` at constant acceleration `a`, stopping at zero.
pub fn travel(v: f64, a: f64, dt: f64) -> (f64, f64) {
    let v1 = v + a * dt;
    if v1 >= 0.0 {
        (v * dt + 0.5 * a * dt * dt, v1)
    } else {
        (if a < 0.0 { v * v / (-2.0 * a) } else { 0.0 }, 0.0)
    }
}

/// Pose on element `elem` at arc length `s` with lane-change state at time `t`.
pub fn pose_on(w: &World, elem: usize, s: f64, v: f64, lc: Option<LaneChange>, t: f64) -> (P, f64) {
    let line = &w.elems[elem].line;
    let (p, h) = line.at(s);
    match lc {
        Some(lc) => {
            let (d, dd) = lc.offset(t);
            let n = [-h.sin(), h.cos()];
            (
                [p[0] + d * n[0], p[1] + d * n[1]],
                wrap(h + dd.atan2(v.max(0.5))),
            )
        }
        None => (p, h),
    }
}
