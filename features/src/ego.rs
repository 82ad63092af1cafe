//! Ego history (H+1 frames, oldest first), training-grid future and 10 Hz evaluation future
//! in the anchor frame. The log's ego velocity is body-frame: it is rotated by the frame's own
//! heading to the location frame, then into the anchor frame.

use carp_ingest::log::{EgoState, LogData};

use crate::config::FeatureConfig;
use crate::error::{ErrCtx, FeatureError, all_finite};
use crate::frame::{AnchorFrame, rotate};
use crate::geom::Pt;
use crate::sample::{FUT_CH, POSE_CH, Sample};

/// lidar_pc rows per 0.1 s step of the evaluation future.
pub const EVAL_STEP_ROWS: usize = 2;

fn ego_at<'a>(log: &'a LogData, f: usize, ctx: &ErrCtx) -> Result<&'a EgoState, FeatureError> {
    let e = &log.frames[f].ego;
    if all_finite(&[e.x, e.y, e.heading, e.vx, e.vy]) {
        Ok(e)
    } else {
        Err(ctx.non_finite(format!("ego_pose of lidar_pc row {f}")))
    }
}

/// Fills the ego fields of `s`; returns the training-grid future positions in the location
/// frame (`None` where the log has ended), used for modes and KNN.
pub(crate) fn ego_features(
    log: &LogData,
    frame: usize,
    anchor: &AnchorFrame,
    origin: [f64; 2],
    cfg: &FeatureConfig,
    ctx: &ErrCtx,
    s: &mut Sample,
) -> Result<Vec<Option<Pt>>, FeatureError> {
    let h1 = cfg.history_frames;
    let hstep = cfg.history_step_rows();
    s.ego_history = vec![0.0; h1 * POSE_CH];
    s.ego_history_valid = vec![false; h1];
    for i in 0..h1 {
        let back = (h1 - 1 - i) * hstep;
        if back > frame {
            continue;
        }
        let e = ego_at(log, frame - back, ctx)?;
        let p = anchor.point([e.x - origin[0], e.y - origin[1]]);
        let v = anchor.vector(rotate([e.vx, e.vy], e.heading));
        s.ego_history[i * POSE_CH..(i + 1) * POSE_CH].copy_from_slice(&[
            p[0] as f32,
            p[1] as f32,
            anchor.heading(e.heading) as f32,
            v[0] as f32,
            v[1] as f32,
        ]);
        s.ego_history_valid[i] = true;
    }
    let future = future_poses(
        log,
        frame,
        cfg.future_steps,
        cfg.future_step_rows(),
        anchor,
        origin,
        ctx,
    )?;
    s.ego_future = vec![0.0; cfg.future_steps * FUT_CH];
    s.ego_future_valid = vec![false; cfg.future_steps];
    let mut locs = Vec::with_capacity(cfg.future_steps);
    for (k, f) in future.iter().enumerate() {
        locs.push(f.map(|(loc, _)| loc));
        if let Some((_, a)) = f {
            s.ego_future[k * FUT_CH..(k + 1) * FUT_CH].copy_from_slice(a);
            s.ego_future_valid[k] = true;
        }
    }
    let eval = future_poses(
        log,
        frame,
        cfg.future_eval_steps,
        EVAL_STEP_ROWS,
        anchor,
        origin,
        ctx,
    )?;
    s.ego_future_eval = vec![0.0; cfg.future_eval_steps * FUT_CH];
    s.ego_future_eval_valid = vec![false; cfg.future_eval_steps];
    for (k, f) in eval.iter().enumerate() {
        if let Some((_, a)) = f {
            s.ego_future_eval[k * FUT_CH..(k + 1) * FUT_CH].copy_from_slice(a);
            s.ego_future_eval_valid[k] = true;
        }
    }
    Ok(locs)
}

/// Future poses at rows `frame + step, frame + 2 step, ...`: (location position, anchor pose).
#[allow(clippy::type_complexity)]
fn future_poses(
    log: &LogData,
    frame: usize,
    n: usize,
    step: usize,
    anchor: &AnchorFrame,
    origin: [f64; 2],
    ctx: &ErrCtx,
) -> Result<Vec<Option<(Pt, [f32; 3])>>, FeatureError> {
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let f = frame + (k + 1) * step;
        if f >= log.frames.len() {
            out.push(None);
            continue;
        }
        let e = ego_at(log, f, ctx)?;
        let loc = [e.x - origin[0], e.y - origin[1]];
        let p = anchor.point(loc);
        out.push(Some((
            loc,
            [p[0] as f32, p[1] as f32, anchor.heading(e.heading) as f32],
        )));
    }
    Ok(out)
}
