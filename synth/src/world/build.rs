//! Builds the [`World`] from the [`Plan`]: roads split into ≤ 75 m roadblocks with 2–3 lanes
//! per direction, short connectors between consecutive roadblocks, signalised junctions with
//! left/right/straight connectors, stop lines, crosswalks, walkways, car park.

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI};

use super::layout::{Dir, Plan, dir_vec};
use super::*;
use crate::geom::{Polyline, bezier, fillet_path, offset_line, rect, ring_from_sides, wrap};

/// Longest axis slice per roadblock, metres; outer lanes on bends stay under 80 m.
const MAX_LANE_LEN: f64 = 66.0;
/// Gap between consecutive roadblocks bridged by a short connector, metres.
const SEG_GAP: f64 = 3.0;
/// Speed limit on turning connectors, m/s (20 mph).
const TURN_SPEED: f64 = 8.94;

/// Lanes of one roadblock touching a junction arm.
#[derive(Debug, Clone, Default)]
struct ArmSide {
    block: i64,
    lanes: Vec<usize>,
}

#[derive(Debug, Clone, Default)]
struct Arm {
    incoming: ArmSide,
    outgoing: ArmSide,
    hw: f64,
}

struct Builder {
    w: World,
    next_fid: i64,
    left_hand: bool,
}

impl Builder {
    fn fid(&mut self) -> i64 {
        self.next_fid += 1;
        self.next_fid
    }

    fn boundary(&mut self, line: Vec<P>, type_fid: i64) -> i64 {
        let fid = self.fid();
        self.w.boundaries.push(BoundaryRec {
            fid,
            line,
            type_fid,
        });
        fid
    }

    /// Lateral offset (left positive) of lane `i` of `n` relative to its direction's axis.
    fn lane_offset(&self, i: usize, n: usize) -> f64 {
        if self.left_hand {
            (n as f64 - i as f64 - 0.5) * LANE_WIDTH
        } else {
            -(i as f64 + 0.5) * LANE_WIDTH
        }
    }

    /// A connector with its boundaries and polygon fid; returns its index.
    #[allow(clippy::too_many_arguments)]
    fn connector(
        &mut self,
        center: Vec<P>,
        exit: usize,
        entry: usize,
        group: i64,
        intersection: Option<i64>,
        turn: Turn,
        speed: f64,
    ) -> usize {
        let fid = self.fid();
        let left = offset_line(&center, LANE_WIDTH / 2.0);
        let right = offset_line(&center, -LANE_WIDTH / 2.0);
        let left_bnd = self.boundary(left.clone(), 3);
        let right_bnd = self.boundary(right.clone(), 3);
        let baseline_fid = self.fid();
        let poly_fid = self.fid();
        let (el, en) = (&self.w.lanes[exit], &self.w.lanes[entry]);
        let rec = ConnRec {
            fid,
            group,
            exit_lane: el.fid,
            exit_group: el.roadblock,
            entry_lane: en.fid,
            entry_group: en.roadblock,
            intersection,
            turn,
            center,
            left,
            right,
            left_bnd,
            right_bnd,
            stop_lines: vec![],
            signal: None,
            speed,
            baseline_fid,
            poly_fid,
        };
        self.w.connectors.push(rec);
        self.w.connectors.len() - 1
    }

    /// A roadblock connector over connectors `conns` (ordered left to right).
    fn group(&mut self, fid: i64, conns: &[usize], intersection: Option<i64>) {
        let first = &self.w.connectors[conns[0]];
        let last = &self.w.connectors[*conns.last().unwrap_or(&conns[0])];
        let rec = GroupConnRec {
            fid,
            from: first.exit_group,
            to: first.entry_group,
            intersection,
            ring: ring_from_sides(&first.left, &last.right),
            left_bnd: first.left_bnd,
            right_bnd: last.right_bnd,
        };
        self.w.group_connectors.push(rec);
    }

    fn road(&mut self, plan: &Plan, r: usize, arms: &mut BTreeMap<(usize, Dir), Arm>) {
        let spec = &plan.roads[r];
        let end_point = |(j, d): (usize, Dir)| {
            let c = plan.junctions[j].center;
            let u = dir_vec(d);
            let h = plan.junctions[j].half;
            [c[0] + u[0] * h, c[1] + u[1] * h]
        };
        let mut way = vec![end_point(spec.from)];
        way.extend(spec.via.iter().copied());
        way.push(end_point(spec.to));
        let axis = Polyline::new(fillet_path(&way, 35.0, 2.0));
        let len = axis.len();
        let nseg = ((len + SEG_GAP) / (MAX_LANE_LEN + SEG_GAP)).ceil().max(1.0) as usize;
        let seg = (len - (nseg as f64 - 1.0) * SEG_GAP) / nseg as f64;
        let ranges: Vec<(f64, f64)> = (0..nseg)
            .map(|k| {
                let a = k as f64 * (seg + SEG_GAP);
                (a, a + seg)
            })
            .collect();
        let n = spec.lanes;
        let hw = n as f64 * LANE_WIDTH;
        // blocks[dir][k] = (roadblock fid, lane indices), k in that direction's travel order
        let mut blocks: [Vec<(i64, Vec<usize>)>; 2] = [vec![], vec![]];
        for (dir, blocks_d) in blocks.iter_mut().enumerate() {
            let ax = if dir == 0 {
                axis.clone()
            } else {
                axis.reversed()
            };
            for &(a, b) in &ranges {
                let rb = self.fid();
                let bnd_off = |j: usize, this: &Self| {
                    if this.left_hand {
                        (n - j) as f64 * LANE_WIDTH
                    } else {
                        -(j as f64) * LANE_WIDTH
                    }
                };
                let mut bnds = vec![];
                for j in 0..=n {
                    let line = ax.offset_slice(a, b, bnd_off(j, self));
                    let t = if j == 0 || j == n { 2 } else { 0 };
                    bnds.push((self.boundary(line.clone(), t), line));
                }
                let mut lane_idx = vec![];
                for i in 0..n {
                    let fid = self.fid();
                    let baseline_fid = self.fid();
                    let center = ax.offset_slice(a, b, self.lane_offset(i, n));
                    self.w.dubins.push(PointRec {
                        fid: 0,
                        p: center[0],
                        heading: ax.at(a).1,
                    });
                    self.w.lanes.push(LaneRec {
                        fid,
                        roadblock: rb,
                        index: i as i32,
                        center,
                        left_bnd: bnds[i].0,
                        right_bnd: bnds[i + 1].0,
                        left: bnds[i].1.clone(),
                        right: bnds[i + 1].1.clone(),
                        speed: spec.speed,
                        baseline_fid,
                    });
                    lane_idx.push(self.w.lanes.len() - 1);
                }
                let ring = ring_from_sides(&bnds[0].1, &bnds[n].1);
                self.w.roadblocks.push(RoadblockRec {
                    fid: rb,
                    lanes: lane_idx.iter().map(|&i| self.w.lanes[i].fid).collect(),
                    ring,
                    left_bnd: bnds[0].0,
                    right_bnd: bnds[n].0,
                });
                blocks_d.push((rb, lane_idx));
            }
            // connectors between consecutive roadblocks
            for k in 0..nseg.saturating_sub(1) {
                let gid = self.fid();
                let mut conns = vec![];
                for i in 0..n {
                    let center =
                        ax.offset_slice(ranges[k].1, ranges[k + 1].0, self.lane_offset(i, n));
                    let c = self.connector(
                        center,
                        blocks_d[k].1[i],
                        blocks_d[k + 1].1[i],
                        gid,
                        None,
                        Turn::Straight,
                        spec.speed,
                    );
                    self.w.connectors[c].group = gid;
                    conns.push(c);
                }
                self.group(gid, &conns, None);
            }
        }
        // road segments, walkways, roadside spots (both directions together, forward order)
        for (k, &(a, b)) in ranges.iter().enumerate() {
            let a2 = (a - SEG_GAP / 2.0).max(0.0);
            let b2 = (b + SEG_GAP / 2.0).min(len);
            let fid = self.fid();
            let fwd = blocks[0][k].0;
            let bwd = blocks[1][nseg - 1 - k].0;
            self.w.road_segments.push(PolyRec {
                fid,
                ring: ring_from_sides(
                    &axis.offset_slice(a2, b2, hw),
                    &axis.offset_slice(a2, b2, -hw),
                ),
                type_fid: 0,
                lists: vec![format!("{fwd},{bwd}")],
                value: 0.0,
            });
            for side in [1.0, -1.0] {
                let fid = self.fid();
                let outer = axis.offset_slice(a2, b2, side * (hw + 3.5));
                let inner = axis.offset_slice(a2, b2, side * (hw + 0.5));
                let ring = if side > 0.0 {
                    ring_from_sides(&outer, &inner)
                } else {
                    ring_from_sides(&inner, &outer)
                };
                self.w.walkways.push(PolyRec {
                    fid,
                    ring,
                    type_fid: 0,
                    lists: vec![],
                    value: 0.0,
                });
            }
            if k % 3 == 1 {
                let mid = 0.5 * (a + b);
                let h = axis.at(mid).1;
                for q in 0..4 {
                    let p = axis.offset_point(mid + q as f64 * 2.5, -(hw - 0.3));
                    self.w.roadside.push((p, h));
                }
            }
        }
        for side in [1.0, -1.0] {
            self.w
                .sidewalks
                .push(axis.offset_slice(0.0, len, side * (hw + 2.0)));
        }
        let side = |blk: &(i64, Vec<usize>)| ArmSide {
            block: blk.0,
            lanes: blk.1.clone(),
        };
        let from = arms.entry(spec.from).or_default();
        from.outgoing = side(&blocks[0][0]);
        from.incoming = side(&blocks[1][nseg - 1]);
        from.hw = hw;
        let to = arms.entry(spec.to).or_default();
        to.incoming = side(&blocks[0][nseg - 1]);
        to.outgoing = side(&blocks[1][0]);
        to.hw = hw;
    }

    fn junction(&mut self, plan: &Plan, j: usize, arms: &BTreeMap<(usize, Dir), Arm>) {
        let spec = &plan.junctions[j];
        let c = spec.center;
        let half = spec.half;
        let ifid = self.fid();
        self.w.intersections.push(PolyRec {
            fid: ifid,
            ring: rect(c[0] - half, c[1] - half, c[0] + half, c[1] + half),
            type_fid: 1,
            lists: vec![],
            value: 0.0,
        });
        for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
            let fid = self.fid();
            let (x0, x1) = (c[0] + sx * half, c[0] + sx * (half + 3.5));
            let (y0, y1) = (c[1] + sy * half, c[1] + sy * (half + 3.5));
            self.w.walkways.push(PolyRec {
                fid,
                ring: rect(x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1)),
                type_fid: 0,
                lists: vec![],
                value: 0.0,
            });
        }
        let near = if self.left_hand {
            Turn::Left
        } else {
            Turn::Right
        };
        let four = spec.arms.len() == 4;
        let stem = spec
            .arms
            .iter()
            .copied()
            .find(|a| !spec.arms.contains(&((a + 2) % 4)));
        // phase of a movement
        let phase_of = |ai: Dir, turn: Turn| -> usize {
            if four {
                let base = if ai.is_multiple_of(2) { 0 } else { 2 };
                if turn == Turn::Straight || turn == near {
                    base
                } else {
                    base + 1
                }
            } else if Some(ai) == stem {
                2
            } else if turn == Turn::Straight || turn == near {
                0
            } else {
                1
            }
        };
        let greens = if four {
            vec![16.0, 8.0, 16.0, 8.0]
        } else {
            vec![14.0, 8.0, 10.0]
        };
        let jidx = self.w.junctions.len();
        let mut crossings = vec![];
        for &ai in &spec.arms {
            let Some(arm_in) = arms.get(&(j, ai)).cloned() else {
                continue;
            };
            let u = dir_vec(ai);
            let v = [-u[1], u[0]];
            let hw = arm_in.hw;
            // crosswalk inside the square at this arm
            let pt = |along: f64, across: f64| {
                [
                    c[0] + u[0] * along + v[0] * across,
                    c[1] + u[1] * along + v[1] * across,
                ]
            };
            let cw_fid = self.fid();
            let lane_fids: Vec<String> = arm_in
                .incoming
                .lanes
                .iter()
                .chain(arm_in.outgoing.lanes.iter())
                .map(|&l| self.w.lanes[l].fid.to_string())
                .collect();
            self.w.crosswalks.push(PolyRec {
                fid: cw_fid,
                ring: vec![
                    pt(half - 4.5, -(hw + 1.0)),
                    pt(half - 0.5, -(hw + 1.0)),
                    pt(half - 0.5, hw + 1.0),
                    pt(half - 4.5, hw + 1.0),
                ],
                type_fid: 0,
                lists: vec![ifid.to_string(), lane_fids.join(",")],
                value: 0.0,
            });
            crossings.push((pt(half - 2.5, -(hw + 1.5)), pt(half - 2.5, hw + 1.5), u));
            // stop line and traffic light on the incoming lanes
            let inl = &arm_in.incoming.lanes;
            let l0 = &self.w.lanes[inl[0]];
            let ln = &self.w.lanes[*inl.last().unwrap_or(&inl[0])];
            let lb = *l0.left.last().unwrap_or(&c);
            let rb = *ln.right.last().unwrap_or(&c);
            let back = [u[0] * 2.0, u[1] * 2.0];
            let stop_fid = self.fid();
            let tl_fid = self.fid();
            let hin = (-u[1]).atan2(-u[0]);
            self.w.traffic_lights.push(PointRec {
                fid: tl_fid,
                p: [rb[0] + u[0] * 0.5 - v[0], rb[1] + u[1] * 0.5 - v[1]],
                heading: wrap(hin + PI),
            });
            let mut stop_conns = vec![];
            // connectors to every other arm
            for &ao in &spec.arms {
                if ao == ai {
                    continue;
                }
                let Some(arm_out) = arms.get(&(j, ao)) else {
                    continue;
                };
                let hout = dir_vec(ao)[1].atan2(dir_vec(ao)[0]);
                let dh = wrap(hout - hin);
                let turn = if dh.abs() < 0.3 {
                    Turn::Straight
                } else if dh > 0.0 {
                    Turn::Left
                } else {
                    Turn::Right
                };
                let (ni, no) = (inl.len(), arm_out.outgoing.lanes.len());
                // Without a straight movement (the stem of a T) the lanes split between the
                // two turns so that every incoming lane keeps a successor.
                let has_straight = spec.arms.contains(&((ai + 2) % 4));
                let split = ni.div_ceil(2);
                // On 3-lane approaches with a far-side turn the far-side lane is a dedicated
                // turn lane, so straight traffic is never stuck behind a protected turn.
                let far = if self.left_hand {
                    Turn::Right
                } else {
                    Turn::Left
                };
                let far_lane = if self.left_hand { ni - 1 } else { 0 };
                let has_far = spec.arms.iter().any(|&a| {
                    let h = dir_vec(a)[1].atan2(dir_vec(a)[0]);
                    let d = wrap(h - hin);
                    a != ai && d.abs() > 0.3 && (d > 0.0) == (far == Turn::Left)
                });
                let pairs: Vec<(usize, usize)> = match (turn, has_straight) {
                    (Turn::Straight, _) => (0..ni.min(no))
                        .filter(|&i| !(ni >= 3 && has_far && i == far_lane))
                        .map(|i| (i, i))
                        .collect(),
                    (Turn::Left, true) => vec![(0, 0)],
                    (Turn::Right, true) => vec![(ni - 1, no - 1)],
                    (Turn::Left, false) => (0..split).map(|i| (i, i.min(no - 1))).collect(),
                    (Turn::Right, false) => (split..ni)
                        .map(|i| (i, (no - 1).saturating_sub(ni - 1 - i)))
                        .collect(),
                };
                let gid = self.fid();
                let phase = phase_of(ai, turn);
                let speed = if turn == Turn::Straight {
                    self.w.lanes[arm_out.outgoing.lanes[0]].speed
                } else {
                    TURN_SPEED
                };
                let mut conns = vec![];
                for (i, o) in pairs {
                    let exit = inl[i];
                    let entry = arm_out.outgoing.lanes[o];
                    let p0 = *self.w.lanes[exit].center.last().unwrap_or(&c);
                    let p3 = self.w.lanes[entry].center[0];
                    let npts = if turn == Turn::Straight { 4 } else { 14 };
                    let k = if turn == Turn::Straight {
                        1.0 / 3.0
                    } else {
                        0.5
                    };
                    let center = bezier(p0, hin, p3, hout, k, npts);
                    let ci = self.connector(center, exit, entry, gid, Some(ifid), turn, speed);
                    self.w.connectors[ci].stop_lines = vec![stop_fid];
                    self.w.connectors[ci].signal = Some((jidx, phase));
                    stop_conns.push(self.w.connectors[ci].fid.to_string());
                    conns.push(ci);
                }
                self.group(gid, &conns, Some(ifid));
            }
            let lanes_txt: Vec<String> = inl
                .iter()
                .map(|&l| self.w.lanes[l].fid.to_string())
                .collect();
            self.w.stop_polygons.push(PolyRec {
                fid: stop_fid,
                ring: vec![
                    [lb[0] + back[0], lb[1] + back[1]],
                    lb,
                    rb,
                    [rb[0] + back[0], rb[1] + back[1]],
                ],
                type_fid: 2,
                lists: vec![
                    arm_in.incoming.block.to_string(),
                    lanes_txt.join(","),
                    stop_conns.join(","),
                    tl_fid.to_string(),
                    cw_fid.to_string(),
                    String::new(),
                ],
                value: 0.0,
            });
        }
        self.w.junctions.push(Junction {
            center: c,
            half,
            fid: ifid,
            greens,
            offset: spec.offset,
            crossings,
        });
    }

    fn carpark(&mut self, plan: &Plan) {
        let [x0, y0, x1, y1] = plan.carpark;
        let fid = self.fid();
        self.w.carparks.push(PolyRec {
            fid,
            ring: rect(x0, y0, x1, y1),
            type_fid: 0,
            lists: vec![],
            value: FRAC_PI_2,
        });
        let [a0, b0, a1, b1] = plan.driveway;
        let fid = self.fid();
        self.w.generic.push(PolyRec {
            fid,
            ring: rect(a0, b0, a1, b1),
            type_fid: 0,
            lists: vec![],
            value: 0.0,
        });
        for (row, y) in [(0, y0 + 4.0), (1, y1 - 4.0)] {
            let mut x = x0 + 3.0;
            while x < x1 - 2.0 {
                if !(a0 - 2.0..a1 + 2.0).contains(&x) {
                    let h = if row == 0 { FRAC_PI_2 } else { -FRAC_PI_2 };
                    self.w.parking.push(([x, y], h));
                }
                x += 3.0;
            }
        }
    }

    fn elems(&mut self) {
        let nl = self.w.lanes.len();
        let mut lane_elem = BTreeMap::new();
        for (i, l) in self.w.lanes.iter().enumerate() {
            lane_elem.insert(l.fid, i);
        }
        let mut out: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
        for (ci, c) in self.w.connectors.iter().enumerate() {
            out.entry(c.exit_lane).or_default().push(nl + ci);
        }
        let mut elems = vec![];
        for (i, l) in self.w.lanes.iter().enumerate() {
            let rb = self.w.roadblocks.iter().find(|r| r.fid == l.roadblock);
            let neigh = |d: i32| {
                rb.and_then(|r| {
                    r.lanes
                        .get((l.index + d) as usize)
                        .and_then(|f| lane_elem.get(f).copied())
                })
            };
            let line = Polyline::new(l.center.clone());
            elems.push(Elem {
                kind: ElemKind::Lane(i),
                curve_speed: curve_speed(&line),
                line,
                succ: out.get(&l.fid).cloned().unwrap_or_default(),
                speed: l.speed,
                left: if l.index > 0 { neigh(-1) } else { None },
                right: neigh(1),
                block: l.roadblock,
                junction: None,
                signal: None,
                turn: Turn::Straight,
                fid: l.fid,
            });
        }
        for (ci, c) in self.w.connectors.iter().enumerate() {
            let line = Polyline::new(c.center.clone());
            let junction = c
                .intersection
                .and_then(|f| self.w.junctions.iter().position(|j| j.fid == f));
            elems.push(Elem {
                kind: ElemKind::Conn(ci),
                curve_speed: curve_speed(&line),
                line,
                succ: lane_elem
                    .get(&c.entry_lane)
                    .map(|&e| vec![e])
                    .unwrap_or_default(),
                speed: c.speed,
                left: None,
                right: None,
                block: c.group,
                junction,
                signal: c.signal,
                turn: c.turn,
                fid: c.fid,
            });
        }
        self.w.elems = elems;
    }
}

/// Speed at which lateral acceleration stays under 2 m/s² on the sharpest bend.
fn curve_speed(line: &Polyline) -> f64 {
    (2.0 / line.max_curvature().max(1e-4)).sqrt().min(40.0)
}

/// Builds the whole world; `left_hand` mirrors lane placement for left-hand traffic.
pub fn build(plan: &Plan, left_hand: bool) -> World {
    let mut b = Builder {
        w: World::default(),
        next_fid: 1000,
        left_hand,
    };
    let mut arms = BTreeMap::new();
    for r in 0..plan.roads.len() {
        b.road(plan, r, &mut arms);
    }
    for j in 0..plan.junctions.len() {
        b.junction(plan, j, &arms);
    }
    b.carpark(plan);
    // dubins nodes and the remaining point fids, assigned last in a fixed order
    let mut dubins = std::mem::take(&mut b.w.dubins);
    for d in &mut dubins {
        d.fid = b.fid();
    }
    b.w.dubins = dubins;
    b.elems();
    b.w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::dist;

    #[test]
    fn lanes_short_and_connected_end_to_start() {
        let w = build(&super::super::layout::plan(), false);
        assert!(!w.lanes.is_empty());
        for l in &w.lanes {
            let len = Polyline::new(l.center.clone()).len();
            assert!(len <= 80.0 && len > 10.0, "lane {} is {len} m", l.fid);
        }
        let lane = |f: i64| w.lanes.iter().find(|l| l.fid == f).unwrap();
        for c in &w.connectors {
            let ex = lane(c.exit_lane);
            let en = lane(c.entry_lane);
            assert!(dist(*ex.center.last().unwrap(), c.center[0]) < 1e-6);
            assert!(dist(*c.center.last().unwrap(), en.center[0]) < 1e-6);
        }
        // every lane has a successor and a predecessor: the network is closed
        for (i, e) in w.elems.iter().enumerate() {
            assert!(!e.succ.is_empty(), "elem {i} has no successor");
        }
        // the 4-way junction has straight, left and right connectors
        let at_a: Vec<&ConnRec> = w
            .connectors
            .iter()
            .filter(|c| c.intersection == Some(w.junctions[0].fid))
            .collect();
        for t in [Turn::Straight, Turn::Left, Turn::Right] {
            assert!(at_a.iter().any(|c| c.turn == t), "{t:?}");
        }
    }

    #[test]
    fn lane_index_zero_is_leftmost() {
        for left_hand in [false, true] {
            let w = build(&super::super::layout::plan(), left_hand);
            for rb in &w.roadblocks {
                if rb.lanes.len() < 2 {
                    continue;
                }
                let l0 = w.lanes.iter().find(|l| l.fid == rb.lanes[0]).unwrap();
                let l1 = w.lanes.iter().find(|l| l.fid == rb.lanes[1]).unwrap();
                let pl = Polyline::new(l0.center.clone());
                let (p, h) = pl.at(pl.len() / 2.0);
                let pl1 = Polyline::new(l1.center.clone());
                let (q, _) = pl1.at(pl1.len() / 2.0);
                // lane 1 lies to the right of lane 0: negative cross product
                let cross = h.cos() * (q[1] - p[1]) - h.sin() * (q[0] - p[0]);
                assert!(cross < 0.0, "roadblock {} lh={left_hand}", rb.fid);
            }
        }
    }

    #[test]
    fn drivable_area_covers_every_baseline_vertex() {
        for left_hand in [false, true] {
            let w = build(&super::super::layout::plan(), left_hand);
            let rings: Vec<&Vec<P>> = w
                .road_segments
                .iter()
                .chain(&w.intersections)
                .chain(&w.carparks)
                .chain(&w.generic)
                .map(|p| &p.ring)
                .collect();
            let lines = w
                .lanes
                .iter()
                .map(|l| &l.center)
                .chain(w.connectors.iter().map(|c| &c.center));
            for line in lines {
                for p in line {
                    assert!(
                        rings.iter().any(|r| crate::geom::point_in_ring(*p, r)),
                        "{p:?} outside the drivable area (lh={left_hand})"
                    );
                }
            }
        }
    }
}
