//! The lane graph with the devkit's direction semantics (nuplan-format §2.4).
//!
//! Traffic flows `exit_lane_fid` -> connector -> `entry_lane_fid`, so a lane's `outgoing`
//! connectors are those whose `exit_lane_fid` is the lane and its `incoming` connectors are those
//! whose `entry_lane_fid` is the lane. Neighbours are the lanes of the same roadblock with
//! `lane_index` ± 1 (smaller index = further left).

use std::collections::BTreeMap;

use super::model::MapModel;

/// Fills every derived link of the model from the raw foreign keys: lane incoming/outgoing
/// connectors, left/right neighbours, roadblock lanes and incoming/outgoing roadblock
/// connectors, roadblock-connector members. All lists are sorted by fid (roadblock lanes by
/// `lane_index`, then fid). When two lanes of one roadblock share a `lane_index`, the one with
/// the smaller fid is the neighbour of the adjacent indices. Links to fids that do not exist are
/// dropped. Rebuilds the fid lookups first.
pub fn link_lane_graph(model: &mut MapModel) {
    model.rebuild_lookups();
    for lane in &mut model.lanes {
        lane.incoming.clear();
        lane.outgoing.clear();
        lane.left_neighbor = None;
        lane.right_neighbor = None;
    }
    // Connectors are sorted by fid, so pushing in order keeps the lists sorted.
    for c in &model.connectors {
        if let Some(&i) = model.lane_by_fid.get(&c.exit_lane_fid) {
            model.lanes[i].outgoing.push(c.fid);
        }
        if let Some(&i) = model.lane_by_fid.get(&c.entry_lane_fid) {
            model.lanes[i].incoming.push(c.fid);
        }
    }

    // Lanes per roadblock, ordered by (lane_index, fid).
    let mut groups: BTreeMap<i64, Vec<(i32, i64, usize)>> = BTreeMap::new();
    for (i, l) in model.lanes.iter().enumerate() {
        groups
            .entry(l.roadblock_fid)
            .or_default()
            .push((l.lane_index, l.fid, i));
    }
    for members in groups.values_mut() {
        members.sort_unstable();
        // First lane (smallest fid) per lane_index.
        let mut by_index: BTreeMap<i32, i64> = BTreeMap::new();
        for &(idx, fid, _) in members.iter() {
            by_index.entry(idx).or_insert(fid);
        }
        for &(idx, _, i) in members.iter() {
            let lane = &mut model.lanes[i];
            lane.left_neighbor = idx.checked_sub(1).and_then(|k| by_index.get(&k).copied());
            lane.right_neighbor = idx.checked_add(1).and_then(|k| by_index.get(&k).copied());
        }
    }

    for rb in &mut model.roadblocks {
        rb.lane_fids = groups
            .get(&rb.fid)
            .map(|m| m.iter().map(|&(_, fid, _)| fid).collect())
            .unwrap_or_default();
        rb.incoming.clear();
        rb.outgoing.clear();
    }
    for rc in &model.roadblock_connectors {
        if let Some(&i) = model.roadblock_by_fid.get(&rc.to_roadblock_fid) {
            model.roadblocks[i].incoming.push(rc.fid);
        }
        if let Some(&i) = model.roadblock_by_fid.get(&rc.from_roadblock_fid) {
            model.roadblocks[i].outgoing.push(rc.fid);
        }
    }
    for rc in &mut model.roadblock_connectors {
        rc.connector_fids.clear();
    }
    for c in &model.connectors {
        if let Some(&i) = model
            .roadblock_connector_by_fid
            .get(&c.roadblock_connector_fid)
        {
            model.roadblock_connectors[i].connector_fids.push(c.fid);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::model::{Lane, LaneConnector, Roadblock, RoadblockConnector};

    fn lane(fid: i64, rb: i64, idx: i32) -> Lane {
        Lane {
            fid,
            roadblock_fid: rb,
            lane_index: idx,
            ..Default::default()
        }
    }

    fn conn(fid: i64, exit: i64, entry: i64, rbc: i64) -> LaneConnector {
        LaneConnector {
            fid,
            exit_lane_fid: exit,
            entry_lane_fid: entry,
            roadblock_connector_fid: rbc,
            ..Default::default()
        }
    }

    #[test]
    fn direction_neighbours_and_roadblocks() {
        // Roadblock 10: lanes 1 (index 0), 2 (index 1), 3 (index 2). Roadblock 20: lane 4.
        // Connectors 100: 1 -> 4, 101: 2 -> 4 (both in roadblock connector 30), 102: 4 -> 99
        // (lane 99 does not exist).
        let mut m = MapModel {
            lanes: vec![
                lane(1, 10, 0),
                lane(2, 10, 1),
                lane(3, 10, 2),
                lane(4, 20, 0),
            ],
            connectors: vec![
                conn(100, 1, 4, 30),
                conn(101, 2, 4, 30),
                conn(102, 4, 99, 31),
            ],
            roadblocks: vec![
                Roadblock {
                    fid: 10,
                    ..Default::default()
                },
                Roadblock {
                    fid: 20,
                    ..Default::default()
                },
            ],
            roadblock_connectors: vec![RoadblockConnector {
                fid: 30,
                from_roadblock_fid: 10,
                to_roadblock_fid: 20,
                ..Default::default()
            }],
            ..Default::default()
        };
        link_lane_graph(&mut m);
        let l = |f| m.lane(f).unwrap();
        assert_eq!(l(1).outgoing, vec![100]);
        assert!(l(1).incoming.is_empty());
        assert_eq!(l(4).incoming, vec![100, 101]);
        assert_eq!(l(4).outgoing, vec![102]);
        assert_eq!((l(1).left_neighbor, l(1).right_neighbor), (None, Some(2)));
        assert_eq!(
            (l(2).left_neighbor, l(2).right_neighbor),
            (Some(1), Some(3))
        );
        assert_eq!((l(3).left_neighbor, l(3).right_neighbor), (Some(2), None));
        assert_eq!((l(4).left_neighbor, l(4).right_neighbor), (None, None));
        assert_eq!(m.roadblocks[0].lane_fids, vec![1, 2, 3]);
        assert_eq!(m.roadblocks[0].outgoing, vec![30]);
        assert_eq!(m.roadblocks[1].incoming, vec![30]);
        assert!(m.roadblocks[1].outgoing.is_empty());
        assert_eq!(m.roadblock_connectors[0].connector_fids, vec![100, 101]);
    }
}
