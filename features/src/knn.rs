//! Precomputed KNN for imitation rollouts: per training-grid future step of the ground-truth
//! ego, the nearest agent slots and selected map elements (paper IVM), nearest first, ties by
//! index, `u16::MAX` padding. Steps whose ground truth is missing are all padding.

use crate::agents::AgentTrack;
use crate::config::FeatureConfig;
use crate::geom::{Pt, dist, polyline_dist, ring_dist};
use crate::map_select::MapSelection;
use crate::spatial::MapIndex;

/// Padding value of the KNN index lists.
pub const KNN_PAD: u16 = u16::MAX;

fn k_nearest(mut d: Vec<(f64, u16)>, k: usize, out: &mut [u16]) {
    d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for (o, (_, i)) in out.iter_mut().zip(d.into_iter().take(k)) {
        *o = i;
    }
}

/// Returns `(knn_agents [T, Ka], knn_map [T, Km])`. Agent positions at step t are the agent's
/// future at t, else its latest valid future before t, else its anchor-time position.
pub(crate) fn knn_indices(
    ego_future: &[Option<Pt>],
    agents: &[AgentTrack],
    sel: &MapSelection,
    index: &MapIndex,
    cfg: &FeatureConfig,
) -> (Vec<u16>, Vec<u16>) {
    let (ka, km) = (cfg.knn_agents, cfg.knn_map);
    let t = cfg.future_steps;
    let mut knn_a = vec![KNN_PAD; t * ka];
    let mut knn_m = vec![KNN_PAD; t * km];
    let mut last: Vec<Pt> = agents.iter().map(|a| a.present).collect();
    for (step, ego) in ego_future.iter().enumerate().take(t) {
        for (a, l) in agents.iter().zip(last.iter_mut()) {
            if let Some(Some(p)) = a.future.get(step) {
                *l = *p;
            }
        }
        let Some(ego) = *ego else { continue };
        let d = last
            .iter()
            .enumerate()
            .map(|(i, &p)| (dist(ego, p), i as u16))
            .collect();
        k_nearest(d, ka, &mut knn_a[step * ka..(step + 1) * ka]);
        let lanes = sel
            .lanes
            .iter()
            .enumerate()
            .map(|(i, &id)| (polyline_dist(ego, index.polyline(id)), i as u16));
        let polys = sel.polygons.iter().enumerate().map(|(i, &id)| {
            (
                ring_dist(ego, index.polyline(id)),
                (cfg.num_map_lanes + i) as u16,
            )
        });
        k_nearest(
            lanes.chain(polys).collect(),
            km,
            &mut knn_m[step * km..(step + 1) * km],
        );
    }
    (knn_a, knn_m)
}
