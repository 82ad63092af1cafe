//! Invariant-view module, on the device, at every rollout step: K nearest agents (each with its
//! window of past poses up to its predicted pose for step t, paper §3.2 "agent information ...
//! poses for the past H time steps") and K nearest lanes / polygons to the current ego pose, K_r
//! route points from the route point nearest the ego, all re-centred and rotated to the ego pose,
//! with time stamps shifted so the current step is t = 0 (earlier poses negative seconds).
//!
//! The window is on the rollout's time grid: `window` poses `dt` apart covering the history span
//! of s_0 (2 s of history at 1 s steps: poses at t - 2, t - 1, t), taken from the logged history
//! while they lie before the anchor time and from the transition model's predictions after it.
//! The ego token is still its one current pose.

use burn::tensor::{Device, Int, Tensor, TensorData};
use carp_cache::batch::{D_A, D_M};

use crate::tensors::BatchTensors;

/// IVM switches and sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IvmOptions {
    /// Re-centre and rotate to the current ego pose.
    pub transform: bool,
    /// K-nearest selection (off: every element, the whole route).
    pub knn: bool,
    /// K agents.
    pub ka: usize,
    /// K lanes.
    pub k_lanes: usize,
    /// K polygons.
    pub k_polys: usize,
    /// K_r route points.
    pub kr: usize,
    /// Poses per agent in a step's view (1 = the current pose only).
    pub window: usize,
    /// History frames per rollout step (rollout step / history step), to pick the logged poses
    /// of the window that lie before the anchor time.
    pub history_stride: usize,
}

impl IvmOptions {
    /// Window length and history stride for history frames `h1` `history_step_s` apart and
    /// rollout steps of `step_s`: as many poses `step_s` apart as the history span holds.
    pub fn window_for(h1: usize, history_step_s: f64, step_s: f64) -> (usize, usize) {
        let stride = (step_s / history_step_s).round().max(1.0) as usize;
        (1 + h1.saturating_sub(1) / stride, stride)
    }
}

/// Per-batch (s_0) tensors the IVM gathers from.
#[derive(Debug, Clone)]
pub struct IvmScene {
    /// [B, N, D_A] last history frame of each agent (sizes, category).
    pub agents_attr: Tensor<3>,
    /// [B, N] agent valid at the present.
    pub agents_valid: Tensor<2>,
    /// [B, D_A] last ego frame.
    pub ego_attr: Tensor<2>,
    /// [B*M, Np, 3 D_M]
    pub lanes: Tensor<3>,
    /// [B*M, Np]
    pub lanes_pv: Tensor<2>,
    /// [B*P, Np, D_M]
    pub polys: Tensor<3>,
    /// [B*P, Np]
    pub polys_pv: Tensor<2>,
    /// [B*L, R, D_M]
    pub routes: Tensor<3>,
    /// [B*L, R]
    pub routes_pv: Tensor<2>,
    /// (N, M, P, L, R, Np).
    pub dims: (usize, usize, usize, usize, usize, usize),
}

impl IvmScene {
    /// Prepares the scene tensors from a batch.
    pub fn new(bt: &BatchTensors) -> Self {
        let [b, n, h1, _] = bt.agents.dims();
        let [_, m, np, _] = bt.lanes.dims();
        let p = bt.polygons.dims()[1];
        let [_, l, r, _] = bt.routes.dims();
        Self {
            agents_attr: bt
                .agents
                .clone()
                .slice([0..b, 0..n, h1 - 1..h1, 0..D_A])
                .reshape([b, n, D_A]),
            agents_valid: bt
                .agents_valid
                .clone()
                .slice([0..b, 0..n, h1 - 1..h1])
                .reshape([b, n]),
            ego_attr: bt
                .ego_history
                .clone()
                .slice([0..b, h1 - 1..h1, 0..D_A])
                .reshape([b, D_A]),
            lanes: bt.lanes.clone().reshape([b * m, np, 3 * D_M]),
            lanes_pv: bt.lanes_point_valid.clone().reshape([b * m, np]),
            polys: bt.polygons.clone().reshape([b * p, np, D_M]),
            polys_pv: bt.polygons_point_valid.clone().reshape([b * p, np]),
            routes: bt.routes.clone().reshape([b * l, r, D_M]),
            routes_pv: bt.routes_point_valid.clone().reshape([b * l, r]),
            dims: (n, m, p, l, r, np),
        }
    }
}

/// The state of X parallel views at one step (X = samples x modes, or samples x steps).
#[derive(Debug, Clone)]
pub struct ViewState {
    /// [X] sample of each view.
    pub batch_idx: Vec<i64>,
    /// [X] route (lateral mode) each view follows.
    pub route_idx: Vec<i64>,
    /// [X, 3] ego pose (anchor frame).
    pub ego_pose: Tensor<2>,
    /// [X, 2] ego velocity (anchor frame).
    pub ego_vel: Tensor<2>,
    /// [X, N, 3] agent poses at this step (anchor frame).
    pub agent_pose: Tensor<3>,
    /// [X, N, 2] agent velocities (anchor frame).
    pub agent_vel: Tensor<3>,
    /// [X, N, W, 5] each agent's window (x, y, heading, vx, vy; anchor frame), oldest first,
    /// the last entry being `agent_pose` / `agent_vel`.
    pub agent_window: Tensor<4>,
    /// [X, N, W] 1 where the window pose exists.
    pub agent_window_valid: Tensor<3>,
    /// Seconds between window poses.
    pub window_dt: f32,
}

impl ViewState {
    /// Concatenates views (e.g. every step of a rollout) into one set.
    pub fn cat(views: Vec<ViewState>) -> Self {
        let mut bi = Vec::new();
        let mut ri = Vec::new();
        let (mut ep, mut ev, mut ap, mut av) = (vec![], vec![], vec![], vec![]);
        let (mut aw, mut awv, mut wdt) = (vec![], vec![], 1.0);
        for v in views {
            bi.extend(v.batch_idx);
            ri.extend(v.route_idx);
            ep.push(v.ego_pose);
            ev.push(v.ego_vel);
            ap.push(v.agent_pose);
            av.push(v.agent_vel);
            aw.push(v.agent_window);
            awv.push(v.agent_window_valid);
            wdt = v.window_dt;
        }
        Self {
            batch_idx: bi,
            route_idx: ri,
            ego_pose: Tensor::cat(ep, 0),
            ego_vel: Tensor::cat(ev, 0),
            agent_pose: Tensor::cat(ap, 0),
            agent_vel: Tensor::cat(av, 0),
            agent_window: Tensor::cat(aw, 0),
            agent_window_valid: Tensor::cat(awv, 0),
            window_dt: wdt,
        }
    }
}

/// PointNet inputs of the views: tokens [X, K, P, F] with point validity [X, K, P].
#[derive(Debug, Clone)]
pub struct ViewTokens {
    /// Ego [X, 1, 1, D_A].
    pub ego: (Tensor<4>, Tensor<3>),
    /// Agents [X, Ka, W, D_A] (their windows of poses as points).
    pub agents: (Tensor<4>, Tensor<3>),
    /// Lanes [X, Kl, Np, 3 D_M].
    pub lanes: (Tensor<4>, Tensor<3>),
    /// Polygons [X, Kp, Np, D_M].
    pub polys: (Tensor<4>, Tensor<3>),
    /// Route [X, 1, Kr, D_M].
    pub route: (Tensor<4>, Tensor<3>),
}

fn int1(v: &[i64], dev: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), dev)
}

/// Frame of the views: (ex, ey, cos, sin) as [X, 1, 1, 1] tensors, identity without transform.
fn frame(ego: &Tensor<2>, transform: bool) -> [Tensor<4>; 4] {
    let x = ego.dims()[0];
    let col = |i: usize| ego.clone().slice([0..x, i..i + 1]).reshape([x, 1, 1, 1]);
    if transform {
        let h = col(2);
        [col(0), col(1), h.clone().cos(), h.sin()]
    } else {
        let z = Tensor::zeros([x, 1, 1, 1], &ego.device());
        [z.clone(), z.clone(), z.clone() + 1.0, z]
    }
}

/// Re-centres (x, y) and rotates (cos, sin) of the point groups starting at `offsets`.
fn to_local(pts: Tensor<4>, offsets: &[usize], f: &[Tensor<4>; 4]) -> Tensor<4> {
    let [x, k, p, c] = pts.dims();
    let ch = |a: usize, b: usize| pts.clone().slice([0..x, 0..k, 0..p, a..b]);
    let [ex, ey, co, si] = f.clone();
    let mut parts = Vec::new();
    let mut at = 0;
    for &o in offsets {
        if o > at {
            parts.push(ch(at, o));
        }
        let (px, py) = (ch(o, o + 1) - ex.clone(), ch(o + 1, o + 2) - ey.clone());
        let (pc, ps) = (ch(o + 2, o + 3), ch(o + 3, o + 4));
        parts.push(px.clone() * co.clone() + py.clone() * si.clone());
        parts.push(py * co.clone() - px * si.clone());
        parts.push(pc.clone() * co.clone() + ps.clone() * si.clone());
        parts.push(ps * co.clone() - pc * si.clone());
        at = o + 4;
    }
    if at < c {
        parts.push(ch(at, c));
    }
    Tensor::cat(parts, 3)
}

/// Indices of the `k` smallest `dist` [X, E] per row (ties: backend order), as [X, k].
fn nearest(dist: Tensor<2>, k: usize) -> Tensor<2, Int> {
    dist.neg().topk_with_indices(k, 1).1
}

/// Gathers rows `idx` [X, K] of the per-sample elements `src` [B*E, P, F] for views of samples `bidx`.
fn gather_elems(
    src: &Tensor<3>,
    pv: &Tensor<2>,
    bidx: &Tensor<1, Int>,
    idx: Tensor<2, Int>,
    e: usize,
) -> (Tensor<4>, Tensor<3>) {
    let [x, k] = idx.dims();
    let [_, p, f] = src.dims();
    let flat: Tensor<1, Int> =
        (idx + bidx.clone().reshape([x, 1]).mul_scalar(e as i64)).reshape([x * k]);
    let pts = src.clone().select(0, flat.clone()).reshape([x, k, p, f]);
    let v = pv.clone().select(0, flat).reshape([x, k, p]);
    (pts, v)
}

/// Element distance to the ego: min over valid points of the squared distance, [X, E].
fn elem_dist(
    src: &Tensor<3>,
    pv: &Tensor<2>,
    bidx: &Tensor<1, Int>,
    e: usize,
    ego: &Tensor<2>,
) -> Tensor<2> {
    let [be, p, _] = src.dims();
    let b = be / e.max(1);
    let x = bidx.dims()[0];
    let xy: Tensor<4> = src
        .clone()
        .slice([0..be, 0..p, 0..2])
        .reshape([b, e, p, 2])
        .select(0, bidx.clone());
    let v: Tensor<3> = pv.clone().reshape([b, e, p]).select(0, bidx.clone());
    let ex = ego.clone().slice([0..x, 0..1]).reshape([x, 1, 1]);
    let ey = ego.clone().slice([0..x, 1..2]).reshape([x, 1, 1]);
    let dx = xy
        .clone()
        .slice([0..x, 0..e, 0..p, 0..1])
        .reshape([x, e, p])
        - ex;
    let dy = xy.slice([0..x, 0..e, 0..p, 1..2]).reshape([x, e, p]) - ey;
    let d = dx.powi_scalar(2) + dy.powi_scalar(2) + (v.neg() + 1.0).mul_scalar(1e9);
    d.min_dim(2).reshape([x, e])
}

/// Builds the view tokens of every view (the IVM).
pub fn view_tokens(
    scene: &IvmScene,
    view: &ViewState,
    opt: &IvmOptions,
    hist_keep: Tensor<1>,
) -> ViewTokens {
    let dev = view.ego_pose.device();
    let (n, m, p, l, r, _) = scene.dims;
    let x = view.batch_idx.len();
    let bidx = int1(&view.batch_idx, &dev);
    let f = frame(&view.ego_pose, opt.transform);
    let [ex, ey, co, si] = f.clone();
    let col = |t: &Tensor<2>, i: usize| t.clone().slice([0..x, i..i + 1]).reshape([x, 1, 1, 1]);

    // Ego token.
    let ego_attr = scene
        .ego_attr
        .clone()
        .select(0, bidx.clone())
        .reshape([x, 1, 1, D_A]);
    let keep = hist_keep.reshape([x, 1, 1, 1]);
    let (vx, vy) = (
        col(&view.ego_vel, 0) * keep.clone(),
        col(&view.ego_vel, 1) * keep,
    );
    let (h, px, py) = (
        col(&view.ego_pose, 2),
        col(&view.ego_pose, 0),
        col(&view.ego_pose, 1),
    );
    let ego_pt = Tensor::cat(
        vec![
            px,
            py,
            h.clone().cos(),
            h.sin(),
            vx,
            vy,
            ego_attr.clone().slice([0..x, 0..1, 0..1, 6..8]),
            ego_attr
                .clone()
                .slice([0..x, 0..1, 0..1, 8..9])
                .zeros_like(),
            ego_attr.slice([0..x, 0..1, 0..1, 9..10]),
        ],
        3,
    );
    let ego = (to_local(ego_pt, &[0], &f), Tensor::ones([x, 1, 1], &dev));

    // Agents at this step, each with its window of poses as points.
    let attr = scene
        .agents_attr
        .clone()
        .select(0, bidx.clone())
        .reshape([x, n, 1, D_A]);
    let w = view.agent_window.dims()[2];
    let valid = scene.agents_valid.clone().select(0, bidx.clone());
    let win = view.agent_window.clone();
    let wch = |a: usize, b: usize| win.clone().slice([0..x, 0..n, 0..w, a..b]);
    let ah = wch(2, 3);
    let times: Vec<f32> = (0..w)
        .map(|k| -((w - 1 - k) as f32) * view.window_dt)
        .collect();
    let times = Tensor::<1>::from_floats(times.as_slice(), &dev)
        .reshape([1, 1, w, 1])
        .repeat_dim(0, x)
        .repeat_dim(1, n);
    let pts = Tensor::cat(
        vec![
            wch(0, 2),
            ah.clone().cos(),
            ah.sin(),
            wch(3, 5),
            attr.clone()
                .slice([0..x, 0..n, 0..1, 6..8])
                .repeat_dim(2, w),
            times,
            attr.slice([0..x, 0..n, 0..1, 9..10]).repeat_dim(2, w),
        ],
        3,
    );
    let mut pts = to_local(pts, &[0], &f);
    if opt.transform {
        // Rotate the velocity channels too.
        let vxa = pts.clone().slice([0..x, 0..n, 0..w, 4..5]);
        let vya = pts.clone().slice([0..x, 0..n, 0..w, 5..6]);
        let rv = Tensor::cat(
            vec![
                vxa.clone() * co.clone() + vya.clone() * si.clone(),
                vya * co.clone() - vxa * si.clone(),
            ],
            3,
        );
        pts = pts.slice_assign([0..x, 0..n, 0..w, 4..6], rv);
    }
    // A window pose counts only for an agent present at the anchor time.
    let wvalid = view.agent_window_valid.clone() * valid.clone().reshape([x, n, 1]);
    let ap = view.agent_pose.clone();
    let agents = if opt.knn && opt.ka < n {
        let d: Tensor<2> = (ap.clone().slice([0..x, 0..n, 0..1]).reshape([x, n, 1, 1])
            - ex.clone())
        .powi_scalar(2)
        .reshape([x, n])
            + (ap.slice([0..x, 0..n, 1..2]).reshape([x, n, 1, 1]) - ey.clone())
                .powi_scalar(2)
                .reshape([x, n])
            + (valid.clone().neg() + 1.0).mul_scalar(1e9);
        let idx = nearest(d, opt.ka);
        let g = pts.gather(
            1,
            idx.clone()
                .reshape([x, opt.ka, 1, 1])
                .repeat_dim(2, w)
                .repeat_dim(3, D_A),
        );
        let gv = wvalid.gather(1, idx.reshape([x, opt.ka, 1]).repeat_dim(2, w));
        (g, gv)
    } else {
        (pts, wvalid)
    };

    // Map elements.
    let pick = |src: &Tensor<3>, pv: &Tensor<2>, e: usize, k: usize| {
        let idx = if opt.knn && k < e {
            nearest(elem_dist(src, pv, &bidx, e, &view.ego_pose), k)
        } else {
            let all: Vec<i64> = (0..x).flat_map(|_| 0..e as i64).collect();
            Tensor::<2, Int>::from_data(TensorData::new(all, [x, e]), &dev)
        };
        gather_elems(src, pv, &bidx, idx, e)
    };
    let (lp, lv) = pick(&scene.lanes, &scene.lanes_pv, m, opt.k_lanes);
    let (pp, pv) = pick(&scene.polys, &scene.polys_pv, p, opt.k_polys);
    let lanes = (to_local(lp, &[0, D_M, 2 * D_M], &f), lv);
    let polys = (to_local(pp, &[0], &f), pv);

    // Route of each view: K_r points from the one nearest the ego.
    let ridx: Vec<i64> = view
        .batch_idx
        .iter()
        .zip(&view.route_idx)
        .map(|(b, k)| b * l as i64 + k)
        .collect();
    let ridx = int1(&ridx, &dev);
    let rp = scene.routes.clone().select(0, ridx.clone());
    let rv = scene.routes_pv.clone().select(0, ridx);
    let route = if opt.knn && opt.kr < r {
        let ex2 = ex.reshape([x, 1]);
        let ey2 = ey.reshape([x, 1]);
        let d = (rp.clone().slice([0..x, 0..r, 0..1]).reshape([x, r]) - ex2).powi_scalar(2)
            + (rp.clone().slice([0..x, 0..r, 1..2]).reshape([x, r]) - ey2).powi_scalar(2)
            + (rv.clone().neg() + 1.0).mul_scalar(1e9);
        let start: Tensor<2, Int> = d.argmin(1);
        let offs: Vec<i64> = (0..opt.kr as i64).collect();
        let raw = start + int1(&offs, &dev).reshape([1, opt.kr]);
        let inside = raw.clone().lower_equal_elem(r as i64 - 1).float();
        let idx = raw.clamp_max(r as i64 - 1);
        let g = rp.gather(1, idx.clone().unsqueeze_dim::<3>(2).repeat_dim(2, D_M));
        let v = rv.gather(1, idx) * inside;
        (g.reshape([x, 1, opt.kr, D_M]), v.reshape([x, 1, opt.kr]))
    } else {
        (rp.reshape([x, 1, r, D_M]), rv.reshape([x, 1, r]))
    };
    let route = (to_local(route.0, &[0], &f), route.1);
    ViewTokens {
        ego,
        agents,
        lanes,
        polys,
        route,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{tn, to_vec};

    #[test]
    fn knn_picks_nearest_agents_and_route_points_in_ego_frame() {
        let cfg = crate::testkit::tiny_features();
        let d = carp_cache::Dims::from_config(&cfg);
        let batch = crate::testkit::synthetic_batch(&cfg, 1, 2);
        let dev = Device::flex();
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let scene = IvmScene::new(&bt);
        // Ego at (10, 0) heading 0; agents 0..2 valid (slot 3 is padding in the testkit) at
        // x = 30, 12, 9 on y = 0 -> the 2 nearest are slot 2 (1 m behind) and slot 1 (2 m ahead).
        let ego = tn(&[10.0, 0.0, 0.0], [1, 3], &dev);
        let ap = tn(
            &[
                30.0, 0.0, 0.0, 12.0, 0.0, 0.0, 9.0, 0.0, 0.0, 10.0, 0.0, 0.0,
            ],
            [1, 4, 3],
            &dev,
        );
        // Windows of 2 poses 1 s apart: each agent 5 m further back (-x) a second earlier at
        // 5 m/s; agent 1's earlier pose is missing.
        let xs = [30.0f32, 12.0, 9.0, 10.0];
        let win: Vec<f32> = xs
            .iter()
            .flat_map(|&x| [x - 5.0, 0.0, 0.0, 5.0, 0.0, x, 0.0, 0.0, 5.0, 0.0])
            .collect();
        let view = ViewState {
            batch_idx: vec![0],
            route_idx: vec![0],
            ego_pose: ego,
            ego_vel: tn(&[0.0, 0.0], [1, 2], &dev),
            agent_pose: ap,
            agent_vel: tn(&[5.0, 0.0, 5.0, 0.0, 5.0, 0.0, 5.0, 0.0], [1, 4, 2], &dev),
            agent_window: tn(&win, [1, 4, 2, 5], &dev),
            agent_window_valid: tn(&[1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0], [1, 4, 2], &dev),
            window_dt: 1.0,
        };
        let opt = IvmOptions {
            transform: true,
            knn: true,
            ka: 2,
            k_lanes: 2,
            k_polys: 1,
            kr: 4,
            window: 2,
            history_stride: 2,
        };
        let tok = view_tokens(&scene, &view, &opt, tn(&[1.0], [1], &dev));
        assert_eq!(tok.agents.0.dims(), [1, 2, 2, D_A]);
        let ag = to_vec(tok.agents.0);
        // Nearest first: slot 2 (window x 4, 9 -> local -6, -1), then slot 1 (7, 12 -> -3, 2);
        // time stamps -1 s and 0 s; velocity 5 m/s along the ego's heading.
        let xs: Vec<f32> = (0..4).map(|k| ag[k * D_A]).collect();
        assert_eq!(
            xs,
            vec![-6.0, -1.0, -3.0, 2.0],
            "local x of the window poses"
        );
        let ts: Vec<f32> = (0..4).map(|k| ag[k * D_A + 8]).collect();
        assert_eq!(
            ts,
            vec![-1.0, 0.0, -1.0, 0.0],
            "time stamps of the window poses"
        );
        assert!((0..4).all(|k| ag[k * D_A + 4] == 5.0 && ag[k * D_A + 5] == 0.0));
        assert_eq!(to_vec(tok.agents.1), vec![1.0, 1.0, 0.0, 1.0]);
        // Route 0 runs along y = 0 with 3 m spacing from x = 0: the nearest point to x = 10 is
        // x = 9 (index 3), so K_r = 4 points are x = 9, 12, 15, 18 -> local -1, 2, 5, 8.
        let rt = to_vec(tok.route.0);
        let rx: Vec<f32> = (0..4).map(|k| rt[k * D_M]).collect();
        assert_eq!(rx, vec![-1.0, 2.0, 5.0, 8.0]);
        // Nearest lanes to (10, 0): lane 0 (y = 0) then lane 1 (y = 3.5) (lane 2 at -3.5 ties
        // lane 1 at the same distance; the centre line y channel tells which one came).
        let ln = to_vec(tok.lanes.0);
        let per_elem = d.np * 3 * D_M;
        assert_eq!(ln[1], 0.0);
        assert_eq!(ln[per_elem + 1].abs(), 3.5);
    }

    #[test]
    fn window_covers_the_history_span_on_the_rollout_grid() {
        // 21 frames at 0.1 s, 1 s steps: poses at -2, -1, 0 s, 10 history frames per step.
        assert_eq!(IvmOptions::window_for(21, 0.1, 1.0), (3, 10));
        // The testkit: 4 frames at 0.5 s, 1 s steps: -1 s and 0 s.
        assert_eq!(IvmOptions::window_for(4, 0.5, 1.0), (2, 2));
        // One frame of history: the current pose only.
        assert_eq!(IvmOptions::window_for(1, 0.1, 1.0), (1, 10));
    }

    #[test]
    fn local_transform_by_hand() {
        let dev = Device::flex();
        // Ego at (1, 1) heading 90 deg; a point at (1, 3) heading 90 deg is 2 m straight ahead,
        // heading 0 in the ego frame: (2, 0, cos 0 = 1, sin 0 = 0), extra channel untouched.
        let ego = tn(&[1.0, 1.0, std::f32::consts::FRAC_PI_2], [1, 3], &dev);
        let pts = tn(&[1.0, 3.0, 0.0, 1.0, 7.0], [1, 1, 1, 5], &dev);
        let out = to_vec(to_local(pts, &[0], &frame(&ego, true)));
        let want = [2.0, 0.0, 1.0, 0.0, 7.0];
        for i in 0..5 {
            assert!((out[i] - want[i]).abs() < 1e-5, "{out:?}");
        }
    }
}
