//! Training-data augmentation: mirroring a sample across its anchor frame's x axis.
//!
//! A mirrored scene (y -> -y) is the same traffic in a left-hand-driving world: the lanes, their
//! directions and the agents mirror together, so how cars follow, stop and turn in it is as
//! plausible as in the log. The transition model learns the agents' dynamics, not the country's
//! driving side, so mirrored copies give it more varied scenes from the same logs. Mirroring
//! never changes a distance, so the KNN selections and masks stay as they are; a lane's left and
//! right boundaries trade places.

use carp_cache::batch::{D_A, D_M};
use carp_cache::{Batch, Dims};

use crate::rng::Rng;

/// Agent / ego channels (D_a) that change sign: y, sin h, vy.
const AGENT_FLIP: [usize; 3] = [1, 3, 5];
/// Map point channels (D_m) that change sign: y, sin h.
const MAP_FLIP: [usize; 2] = [1, 3];
/// Future pose channels (x, y, heading) that change sign: y, heading.
const POSE_FLIP: [usize; 2] = [1, 2];

/// Which samples of a batch of `size` to mirror at `step`: each with probability `prob`, drawn
/// from `(seed, step, sample)` alone so a resumed run, or one on another thread count, mirrors
/// the same samples.
pub fn mirror_draw(size: usize, prob: f64, seed: u64, step: u64) -> Vec<bool> {
    (0..size)
        .map(|i| {
            let mut r = Rng::new(
                seed ^ 0x6d69_7272_6f72_0000
                    ^ step.wrapping_mul(0xd6e8_feb8_6659_fd93)
                    ^ (i as u64).wrapping_mul(0xa076_1d64_78bd_642f),
            );
            (r.uniform() as f64) < prob
        })
        .collect()
}

fn flip_rows(v: &mut [f32], width: usize, channels: &[usize]) {
    for row in v.chunks_exact_mut(width) {
        for &c in channels {
            row[c] = -row[c];
        }
    }
}

/// Mirrors sample `i` of `batch` (shaped by `d`) in place: every position, heading and velocity
/// in every per-sample array, and the lanes' left and right boundaries swapped.
pub fn mirror_sample(batch: &mut Batch, d: &Dims, i: usize) {
    let b = batch.size;
    let cut = |len: usize| {
        let stride = len / b.max(1);
        i * stride..(i + 1) * stride
    };
    let r = cut(batch.ego_history.len());
    flip_rows(&mut batch.ego_history[r], D_A, &AGENT_FLIP);
    let r = cut(batch.agents.len());
    flip_rows(&mut batch.agents[r], D_A, &AGENT_FLIP);
    let r = cut(batch.static_objects.len());
    flip_rows(&mut batch.static_objects[r], D_A, &AGENT_FLIP);
    for v in [
        &mut batch.ego_future,
        &mut batch.ego_future_eval,
        &mut batch.agents_future,
    ] {
        let r = cut(v.len());
        flip_rows(&mut v[r], 3, &POSE_FLIP);
    }
    let r = cut(batch.map_polygons.len());
    flip_rows(&mut batch.map_polygons[r], D_M, &MAP_FLIP);
    let r = cut(batch.routes.len());
    flip_rows(&mut batch.routes[r], D_M, &MAP_FLIP);
    let r = cut(batch.map_lanes.len());
    let lanes = &mut batch.map_lanes[r];
    flip_rows(lanes, D_M, &MAP_FLIP);
    // [M, 3 Np, D_m]: centre, left, right; the mirror's left boundary is the log's right one.
    let block = d.np * D_M;
    for lane in lanes.chunks_exact_mut(3 * block) {
        let (left, right) = lane[block..].split_at_mut(block);
        left.swap_with_slice(right);
    }
}

/// Mirrors the samples of `batch` that [`mirror_draw`] picks; returns how many it mirrored.
pub fn mirror_batch(batch: &mut Batch, d: &Dims, prob: f64, seed: u64, step: u64) -> usize {
    let pick = mirror_draw(batch.size, prob, seed, step);
    for (i, _) in pick.iter().enumerate().filter(|(_, p)| **p) {
        mirror_sample(batch, d, i);
    }
    pick.iter().filter(|p| **p).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dims() -> Dims {
        Dims {
            h1: 2,
            t: 3,
            t10: 4,
            n: 2,
            s: 1,
            m: 2,
            p: 1,
            np: 2,
            l: 1,
            r: 2,
            lon: 3,
            ka: 1,
            km: 1,
            kr: 1,
        }
    }

    /// A batch of `b` samples with distinct values everywhere (value = index + 1000 * array).
    fn batch(b: usize, d: &Dims) -> Batch {
        let fill = |n: usize, k: f32| (0..n).map(|i| i as f32 + 1000.0 * k).collect::<Vec<f32>>();
        Batch {
            size: b,
            ego_history: fill(b * d.h1 * D_A, 1.0),
            ego_future: fill(b * d.t * 3, 2.0),
            ego_future_eval: fill(b * d.t10 * 3, 3.0),
            agents: fill(b * d.n * d.h1 * D_A, 4.0),
            agents_future: fill(b * d.n * d.t * 3, 5.0),
            static_objects: fill(b * d.s * D_A, 6.0),
            map_lanes: fill(b * d.m * 3 * d.np * D_M, 7.0),
            map_polygons: fill(b * d.p * d.np * D_M, 8.0),
            routes: fill(b * d.l * d.r * D_M, 9.0),
            mode: vec![5; b],
            knn_agents: vec![1; b * d.t * d.ka],
            ..Default::default()
        }
    }

    /// One agent of one sample by hand: its y, sin h and vy change sign and nothing else moves;
    /// its future's y and heading too; the other sample is untouched.
    #[test]
    fn mirror_flips_the_right_channels_of_one_sample_by_hand() {
        let d = dims();
        let mut b = batch(2, &d);
        b.agents[..D_A].copy_from_slice(&[3.0, 2.0, 0.6, 0.8, 4.0, 1.5, 4.5, 1.8, -0.1, 1.0]);
        b.agents_future[..3].copy_from_slice(&[5.0, 2.5, 0.9]);
        let orig = b.clone();
        mirror_sample(&mut b, &d, 0);
        assert_eq!(
            &b.agents[..D_A],
            &[3.0, -2.0, 0.6, -0.8, 4.0, -1.5, 4.5, 1.8, -0.1, 1.0]
        );
        assert_eq!(&b.agents_future[..3], &[5.0, -2.5, -0.9]);
        let half = b.agents.len() / 2;
        assert_eq!(b.agents[half..], orig.agents[half..]);
        assert_eq!(b.mode, orig.mode);
        assert_eq!(b.knn_agents, orig.knn_agents);
    }

    /// A lane's left and right boundaries trade places, each point mirrored; the centre stays in
    /// its block.
    #[test]
    fn mirror_swaps_lane_boundaries() {
        let d = dims();
        let mut b = batch(1, &d);
        let orig = b.clone();
        mirror_sample(&mut b, &d, 0);
        let block = d.np * D_M;
        let flip = |v: &[f32]| -> Vec<f32> {
            v.iter()
                .enumerate()
                .map(|(k, x)| {
                    if MAP_FLIP.contains(&(k % D_M)) {
                        -x
                    } else {
                        *x
                    }
                })
                .collect()
        };
        for lane in 0..d.m {
            let at = lane * 3 * block;
            let (c, l, r) = (at, at + block, at + 2 * block);
            assert_eq!(b.map_lanes[c..l], flip(&orig.map_lanes[c..l])[..]);
            assert_eq!(b.map_lanes[l..r], flip(&orig.map_lanes[r..r + block])[..]);
            assert_eq!(b.map_lanes[r..r + block], flip(&orig.map_lanes[l..r])[..]);
        }
    }

    /// Mirroring twice gives the batch back, bit for bit, for every sample.
    #[test]
    fn mirror_twice_is_the_identity() {
        let d = dims();
        let orig = batch(3, &d);
        let mut b = orig.clone();
        for i in 0..3 {
            mirror_sample(&mut b, &d, i);
        }
        assert_ne!(b, orig);
        for i in 0..3 {
            mirror_sample(&mut b, &d, i);
        }
        assert_eq!(b, orig);
    }

    /// The draw depends on seed, step and sample only, picks about `prob` of the samples, and
    /// none at 0 / all at 1.
    #[test]
    fn mirror_draw_is_reproducible_and_has_its_rate() {
        let a = mirror_draw(4000, 0.5, 7, 12);
        assert_eq!(a, mirror_draw(4000, 0.5, 7, 12));
        assert_ne!(a, mirror_draw(4000, 0.5, 7, 13));
        let n = a.iter().filter(|v| **v).count();
        assert!((1800..2200).contains(&n), "{n} of 4000");
        assert!(mirror_draw(100, 0.0, 7, 12).iter().all(|v| !v));
        assert!(mirror_draw(100, 1.0, 7, 12).iter().all(|v| *v));
        let d = dims();
        let mut b = batch(5, &d);
        assert_eq!(mirror_batch(&mut b, &d, 1.0, 0, 0), 5);
    }
}
