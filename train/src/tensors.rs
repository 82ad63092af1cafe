//! `carp_cache::Batch` (flat host buffers) to burn tensors on the training device, with shape
//! checks against the model's feature dims, plus small host<->device helpers.

use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use carp_cache::batch::{D_A, D_M};
use carp_cache::{Batch, Dims};

use crate::error::{Result, TrainError};

/// 1-D float tensor from a slice.
pub fn t1(v: &[f32], d: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), d)
}

/// 2-D float tensor from a slice.
pub fn t2(v: &[f32], shape: [usize; 2], d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), d)
}

/// N-D float tensor from a slice.
pub fn tn<const D: usize>(v: &[f32], shape: [usize; D], d: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), d)
}

/// N-D bool tensor from a slice.
pub fn bn<const D: usize>(v: &[bool], shape: [usize; D], d: &Device) -> Tensor<D, Bool> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), d)
}

/// 1-D int tensor from a slice.
pub fn i1(v: &[i64], d: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), d)
}

/// Reads any float tensor back as a flat vector.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.try_into_vec_as::<f32>().unwrap_or_default()
}

/// Reads a 1-D float tensor back.
pub fn to_vec1(t: Tensor<1>) -> Vec<f32> {
    to_vec(t)
}

/// Reads a one-element tensor as f32.
pub fn scalar<const D: usize>(t: Tensor<D>) -> f32 {
    to_vec(t).first().copied().unwrap_or(f32::NAN)
}

/// Bool mask from float (> 0.5).
pub fn flag<const D: usize>(t: Tensor<D>) -> Tensor<D, Bool> {
    t.greater_elem(0.5)
}

/// The batch on the device. Masks keep the Batch convention (true = valid); attention layers
/// get `.bool_not()` of them (burn: true = padded).
#[derive(Debug, Clone)]
pub struct BatchTensors {
    /// B.
    pub size: usize,
    /// [B, H1, D_A]
    pub ego_history: Tensor<3>,
    /// [B, H1] float 0/1.
    pub ego_history_valid: Tensor<2>,
    /// [B, T, 3]
    pub ego_future: Tensor<3>,
    /// [B, T] float 0/1.
    pub ego_future_valid: Tensor<2>,
    /// [B, N, H1, D_A]
    pub agents: Tensor<4>,
    /// [B, N, H1] float 0/1.
    pub agents_valid: Tensor<3>,
    /// [B, N, agent_light::CHANNELS]: each agent's light ahead at the present
    /// ([`crate::agent_light`]; read only by a transition model with `model.agent_light`).
    pub agents_light: Tensor<3>,
    /// [B, N, T, 3]
    pub agents_future: Tensor<4>,
    /// [B, N, T] float 0/1.
    pub agents_future_valid: Tensor<3>,
    /// [B, S, D_A]
    pub static_objects: Tensor<3>,
    /// [B, S] float 0/1.
    pub static_valid: Tensor<2>,
    /// [B, M, Np, 3 D_M]: centre, left, right channels concatenated per point (paper §3.3).
    pub lanes: Tensor<4>,
    /// [B, M, Np] float 0/1 per point (valid channel of the centre point and lane mask).
    pub lanes_point_valid: Tensor<3>,
    /// [B, P, Np, D_M]
    pub polygons: Tensor<4>,
    /// [B, P, Np] float 0/1.
    pub polygons_point_valid: Tensor<3>,
    /// [B, L, R, D_M]
    pub routes: Tensor<4>,
    /// [B, L, R] float 0/1.
    pub routes_point_valid: Tensor<3>,
    /// [B, L] float 0/1.
    pub routes_valid: Tensor<2>,
    /// Host copy of the combined positive mode (-1 = none).
    pub mode: Vec<i64>,
    /// Host copy of the lateral mode.
    pub mode_lat: Vec<i64>,
    /// Host copy of the longitudinal mode.
    pub mode_lon: Vec<i64>,
}

fn check(name: &str, got: usize, want: usize, shape: &str) -> Result<()> {
    if got != want {
        return Err(TrainError::BatchShape(format!(
            "`{name}` has {got} values, the model expects {want} ({shape})"
        )));
    }
    Ok(())
}

fn f01(v: &[bool]) -> Vec<f32> {
    v.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect()
}

/// Checks every buffer of `batch` against `dims`; the error names the field and both sizes.
pub fn check_batch(batch: &Batch, d: &Dims) -> Result<()> {
    let b = batch.size;
    if b == 0 {
        return Err(TrainError::BatchShape("empty batch".into()));
    }
    let s = format!(
        "B={b} H1={} T={} N={} S={} M={} P={} Np={} L={} R={}",
        d.h1, d.t, d.n, d.s, d.m, d.p, d.np, d.l, d.r
    );
    check("ego_history", batch.ego_history.len(), b * d.h1 * D_A, &s)?;
    check(
        "ego_history_mask",
        batch.ego_history_mask.len(),
        b * d.h1,
        &s,
    )?;
    check("ego_future", batch.ego_future.len(), b * d.t * 3, &s)?;
    check("ego_future_mask", batch.ego_future_mask.len(), b * d.t, &s)?;
    check("agents", batch.agents.len(), b * d.n * d.h1 * D_A, &s)?;
    check("agents_mask", batch.agents_mask.len(), b * d.n * d.h1, &s)?;
    check(
        "agents_future",
        batch.agents_future.len(),
        b * d.n * d.t * 3,
        &s,
    )?;
    check(
        "agents_future_mask",
        batch.agents_future_mask.len(),
        b * d.n * d.t,
        &s,
    )?;
    check(
        "static_objects",
        batch.static_objects.len(),
        b * d.s * D_A,
        &s,
    )?;
    check("static_mask", batch.static_mask.len(), b * d.s, &s)?;
    check(
        "map_lanes",
        batch.map_lanes.len(),
        b * d.m * 3 * d.np * D_M,
        &s,
    )?;
    check("map_lanes_mask", batch.map_lanes_mask.len(), b * d.m, &s)?;
    check(
        "map_polygons",
        batch.map_polygons.len(),
        b * d.p * d.np * D_M,
        &s,
    )?;
    check(
        "map_polygons_mask",
        batch.map_polygons_mask.len(),
        b * d.p,
        &s,
    )?;
    check("routes", batch.routes.len(), b * d.l * d.r * D_M, &s)?;
    check(
        "routes_point_mask",
        batch.routes_point_mask.len(),
        b * d.l * d.r,
        &s,
    )?;
    check("routes_mask", batch.routes_mask.len(), b * d.l, &s)?;
    check("mode", batch.mode.len(), b, &s)?;
    check("mode_lat", batch.mode_lat.len(), b, &s)?;
    check("mode_lon", batch.mode_lon.len(), b, &s)?;
    for (i, &m) in batch.mode.iter().enumerate() {
        if m >= (d.l * d.lon) as i64 || m < -1 {
            return Err(TrainError::BatchShape(format!(
                "sample {i}: mode {m} outside -1..{} (N_lat * N_lon)",
                d.l * d.lon
            )));
        }
    }
    Ok(())
}

impl BatchTensors {
    /// Uploads `batch` after checking it against `dims`.
    pub fn from_batch(batch: &Batch, d: &Dims, dev: &Device) -> Result<Self> {
        check_batch(batch, d)?;
        let b = batch.size;
        // Lanes [B, M, 3, Np, D_M] -> [B, M, Np, 3 D_M].
        let lanes5: Tensor<5> = tn(&batch.map_lanes, [b, d.m, 3, d.np, D_M], dev);
        let lanes = lanes5
            .clone()
            .permute([0, 1, 3, 2, 4])
            .reshape([b, d.m, d.np, 3 * D_M]);
        let lane_elem = tn(&f01(&batch.map_lanes_mask), [b, d.m, 1], dev);
        let lane_pts: Tensor<3> = lanes5
            .slice([0..b, 0..d.m, 0..1, 0..d.np, D_M - 1..D_M])
            .reshape([b, d.m, d.np]);
        let lanes_point_valid = flag(lane_pts).float() * lane_elem;
        let polygons: Tensor<4> = tn(&batch.map_polygons, [b, d.p, d.np, D_M], dev);
        let poly_elem = tn(&f01(&batch.map_polygons_mask), [b, d.p, 1], dev);
        let poly_pts: Tensor<3> = polygons
            .clone()
            .slice([0..b, 0..d.p, 0..d.np, D_M - 1..D_M])
            .reshape([b, d.p, d.np]);
        let polygons_point_valid = flag(poly_pts).float() * poly_elem;
        let routes_valid = tn(&f01(&batch.routes_mask), [b, d.l], dev);
        Ok(Self {
            size: b,
            ego_history: tn(&batch.ego_history, [b, d.h1, D_A], dev),
            ego_history_valid: tn(&f01(&batch.ego_history_mask), [b, d.h1], dev),
            ego_future: tn(&batch.ego_future, [b, d.t, 3], dev),
            ego_future_valid: tn(&f01(&batch.ego_future_mask), [b, d.t], dev),
            agents: tn(&batch.agents, [b, d.n, d.h1, D_A], dev),
            agents_valid: tn(&f01(&batch.agents_mask), [b, d.n, d.h1], dev),
            agents_light: tn(
                &crate::agent_light::agent_lights(batch, d),
                [b, d.n, crate::agent_light::CHANNELS],
                dev,
            ),
            agents_future: tn(&batch.agents_future, [b, d.n, d.t, 3], dev),
            agents_future_valid: tn(&f01(&batch.agents_future_mask), [b, d.n, d.t], dev),
            static_objects: tn(&batch.static_objects, [b, d.s, D_A], dev),
            static_valid: tn(&f01(&batch.static_mask), [b, d.s], dev),
            lanes,
            lanes_point_valid,
            polygons,
            polygons_point_valid,
            routes: tn(&batch.routes, [b, d.l, d.r, D_M], dev),
            routes_point_valid: tn(&f01(&batch.routes_point_mask), [b, d.l, d.r], dev)
                * routes_valid.clone().unsqueeze_dim(2),
            routes_valid,
            mode: batch.mode.clone(),
            mode_lat: batch.mode_lat.clone(),
            mode_lon: batch.mode_lon.clone(),
        })
    }

    /// The samples `r` of the batch (every tensor narrowed along its batch dimension), so a loss
    /// over a partition of the samples can be computed chunk by chunk (peak memory).
    pub fn narrow(&self, r: std::ops::Range<usize>) -> Self {
        let (s, n) = (r.start, r.len());
        fn nw<const D: usize>(t: &Tensor<D>, s: usize, n: usize) -> Tensor<D> {
            t.clone().narrow(0, s, n)
        }
        Self {
            size: n,
            ego_history: nw(&self.ego_history, s, n),
            ego_history_valid: nw(&self.ego_history_valid, s, n),
            ego_future: nw(&self.ego_future, s, n),
            ego_future_valid: nw(&self.ego_future_valid, s, n),
            agents: nw(&self.agents, s, n),
            agents_valid: nw(&self.agents_valid, s, n),
            agents_light: nw(&self.agents_light, s, n),
            agents_future: nw(&self.agents_future, s, n),
            agents_future_valid: nw(&self.agents_future_valid, s, n),
            static_objects: nw(&self.static_objects, s, n),
            static_valid: nw(&self.static_valid, s, n),
            lanes: nw(&self.lanes, s, n),
            lanes_point_valid: nw(&self.lanes_point_valid, s, n),
            polygons: nw(&self.polygons, s, n),
            polygons_point_valid: nw(&self.polygons_point_valid, s, n),
            routes: nw(&self.routes, s, n),
            routes_point_valid: nw(&self.routes_point_valid, s, n),
            routes_valid: nw(&self.routes_valid, s, n),
            mode: self.mode[r.clone()].to_vec(),
            mode_lat: self.mode_lat[r.clone()].to_vec(),
            mode_lon: self.mode_lon[r].to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    #[test]
    fn lanes_are_regrouped_per_point_and_shapes_checked() {
        let cfg = testkit::tiny_features();
        let d = Dims::from_config(&cfg);
        let batch = testkit::synthetic_batch(&cfg, 2, 3);
        let dev = Device::flex();
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let lanes = to_vec(bt.lanes.clone());
        // Sample 1, lane 2, point 3: channels 0..9 centre, 9..18 left, 18..27 right boundary.
        let (s, m, p) = (1, 2, 3);
        for part in 0..3 {
            for c in 0..D_M {
                let src = ((((s * d.m + m) * 3 + part) * d.np) + p) * D_M + c;
                let dst = (((s * d.m + m) * d.np) + p) * 3 * D_M + part * D_M + c;
                assert_eq!(lanes[dst], batch.map_lanes[src]);
            }
        }
        let mut bad = batch.clone();
        bad.agents.pop();
        let e = BatchTensors::from_batch(&bad, &d, &dev)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`agents`") && e.contains("N=4"), "{e}");
    }

    /// Narrowing the uploaded batch to samples 1..3 gives the upload of those samples alone.
    #[test]
    fn narrow_equals_the_upload_of_the_samples() {
        let cfg = testkit::tiny_features();
        let d = Dims::from_config(&cfg);
        let batch = testkit::synthetic_batch(&cfg, 4, 3);
        let dev = Device::flex();
        let whole = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let part = whole.narrow(1..3);
        // The per-sample host buffers of samples 1 and 2, cut by hand.
        let cut = |v: &[f32], per: usize| v[per..3 * per].to_vec();
        let b = batch.size;
        assert_eq!(part.size, 2);
        assert_eq!(
            to_vec(part.agents.clone()),
            cut(&batch.agents, batch.agents.len() / b)
        );
        assert_eq!(
            to_vec(part.routes.clone()),
            cut(&batch.routes, batch.routes.len() / b)
        );
        assert_eq!(
            to_vec(part.ego_future.clone()),
            cut(&batch.ego_future, batch.ego_future.len() / b)
        );
        let lanes = to_vec(whole.lanes.clone());
        let per = lanes.len() / b;
        assert_eq!(to_vec(part.lanes.clone()), lanes[per..3 * per].to_vec());
        let pv = to_vec(whole.polygons_point_valid.clone());
        let per = pv.len() / b;
        assert_eq!(
            to_vec(part.polygons_point_valid.clone()),
            pv[per..3 * per].to_vec()
        );
        assert_eq!(part.mode, batch.mode[1..3].to_vec());
        assert_eq!(part.mode_lon, batch.mode_lon[1..3].to_vec());
        assert_eq!(part.agents.dims()[0], 2);
        assert_eq!(part.routes_valid.dims(), [2, d.l]);
    }
}
