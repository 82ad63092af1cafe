//! Agents and static objects around the anchor: selection (nearest first, ties by track index),
//! history and training-grid futures from a per-log track -> (frame -> box) lookup.

use carp_ingest::log::{LogData, TrackedBox};

use crate::config::FeatureConfig;
use crate::error::{ErrCtx, FeatureError, all_finite};
use crate::frame::AnchorFrame;
use crate::geom::{Pt, dist};
use crate::sample::{FUT_CH, POSE_CH, Sample};

/// Per-log lookup built once: for every track, its boxes as `(frame, box index)` sorted by frame.
#[derive(Debug, Clone, Default)]
pub struct LogIndex {
    track_boxes: Vec<Vec<(u32, u32)>>,
}

impl LogIndex {
    /// Builds the lookup in one pass over `log.boxes` (boxes of unknown tracks are ignored here
    /// and reported when a sample touches them).
    pub fn new(log: &LogData) -> Self {
        let mut track_boxes = vec![Vec::new(); log.tracks.len()];
        for (i, b) in log.boxes.iter().enumerate() {
            if let Some(v) = track_boxes.get_mut(b.track as usize) {
                v.push((b.frame, i as u32));
            }
        }
        for v in &mut track_boxes {
            v.sort_unstable();
        }
        Self { track_boxes }
    }

    /// Index into `log.boxes` of `track`'s box at `frame`, if it has one.
    pub fn box_at(&self, track: u32, frame: usize) -> Option<usize> {
        let v = self.track_boxes.get(track as usize)?;
        let i = v.partition_point(|&(f, _)| (f as usize) < frame);
        v.get(i)
            .filter(|&&(f, _)| f as usize == frame)
            .map(|&(_, b)| b as usize)
    }
}

/// A log with its per-log lookups: build once per log, then compute all its samples.
#[derive(Debug, Clone)]
pub struct LogContext<'a> {
    /// The log.
    pub log: &'a LogData,
    /// Track -> box lookup.
    pub index: LogIndex,
}

impl<'a> LogContext<'a> {
    /// Builds the per-log lookups (one pass over the boxes).
    pub fn new(log: &'a LogData) -> Self {
        Self {
            log,
            index: LogIndex::new(log),
        }
    }
}

/// A selected agent, kept in the location frame for KNN.
#[derive(Debug, Clone)]
pub(crate) struct AgentTrack {
    /// Position at the anchor time.
    pub present: Pt,
    /// Positions at the training-grid future steps (`None` = missing).
    pub future: Vec<Option<Pt>>,
}

fn box_loc(b: &TrackedBox, origin: [f64; 2]) -> Pt {
    [b.x - origin[0], b.y - origin[1]]
}

fn check_box(b: &TrackedBox, idx: usize, ctx: &ErrCtx) -> Result<(), FeatureError> {
    if all_finite(&[b.x, b.y, b.yaw, b.vx, b.vy, b.width, b.length]) {
        Ok(())
    } else {
        Err(ctx.non_finite(format!(
            "lidar_box row {idx} (track {}, frame {})",
            b.track, b.frame
        )))
    }
}

/// Fills the agent and static-object fields of `s`; returns the selected agents for KNN.
pub(crate) fn agent_features(
    ctx_log: &LogContext,
    frame: usize,
    anchor: &AnchorFrame,
    origin: [f64; 2],
    cfg: &FeatureConfig,
    ctx: &ErrCtx,
    s: &mut Sample,
) -> Result<Vec<AgentTrack>, FeatureError> {
    let log = ctx_log.log;
    let range = log
        .frame_boxes
        .get(frame)
        .ok_or_else(|| ctx.bad_log(format!("no box range for frame {frame}")))?
        .clone();
    if range.end as usize > log.boxes.len() || range.start > range.end {
        return Err(ctx.bad_log(format!("box range of frame {frame} out of bounds")));
    }
    let mut agents: Vec<(f64, u32, usize)> = Vec::new();
    let mut statics: Vec<(f64, u32, usize)> = Vec::new();
    for bi in range.start as usize..range.end as usize {
        let b = &log.boxes[bi];
        let track = log
            .tracks
            .get(b.track as usize)
            .ok_or_else(|| ctx.bad_log(format!("lidar_box row {bi}: unknown track {}", b.track)))?;
        check_box(b, bi, ctx)?;
        let d = dist(box_loc(b, origin), anchor.origin);
        if d > cfg.agent_radius_m {
            continue;
        }
        if track.category.is_agent() {
            agents.push((d, b.track, bi));
        } else {
            statics.push((d, b.track, bi));
        }
    }
    let order =
        |a: &(f64, u32, usize), b: &(f64, u32, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    agents.sort_by(order);
    statics.sort_by(order);
    agents.truncate(cfg.num_agents);
    statics.truncate(cfg.num_static);

    let h1 = cfg.history_frames;
    let t = cfg.future_steps;
    let hstep = cfg.history_step_rows();
    let fstep = cfg.future_step_rows();
    let n_frames = log.frames.len();
    s.agents_history = vec![0.0; cfg.num_agents * h1 * POSE_CH];
    s.agents_history_valid = vec![false; cfg.num_agents * h1];
    s.agents_size = vec![0.0; cfg.num_agents * 2];
    s.agents_category = vec![0; cfg.num_agents];
    s.agents_future = vec![0.0; cfg.num_agents * t * FUT_CH];
    s.agents_future_valid = vec![false; cfg.num_agents * t];
    let mut out = Vec::with_capacity(agents.len());
    for (slot, &(_, track, bi)) in agents.iter().enumerate() {
        let b0 = &log.boxes[bi];
        s.agents_size[slot * 2] = b0.length as f32;
        s.agents_size[slot * 2 + 1] = b0.width as f32;
        s.agents_category[slot] = log.tracks[track as usize].category as u8;
        for i in 0..h1 {
            let back = (h1 - 1 - i) * hstep;
            if back > frame {
                continue;
            }
            let Some(hb) = ctx_log.index.box_at(track, frame - back) else {
                continue;
            };
            let b = &log.boxes[hb];
            check_box(b, hb, ctx)?;
            let p = anchor.point(box_loc(b, origin));
            let v = anchor.vector([b.vx, b.vy]);
            let o = (slot * h1 + i) * POSE_CH;
            s.agents_history[o..o + POSE_CH].copy_from_slice(&[
                p[0] as f32,
                p[1] as f32,
                anchor.heading(b.yaw) as f32,
                v[0] as f32,
                v[1] as f32,
            ]);
            s.agents_history_valid[slot * h1 + i] = true;
        }
        let mut future = Vec::with_capacity(t);
        for k in 0..t {
            let f = frame + (k + 1) * fstep;
            let fb = if f < n_frames {
                ctx_log.index.box_at(track, f)
            } else {
                None
            };
            let Some(fb) = fb else {
                future.push(None);
                continue;
            };
            let b = &log.boxes[fb];
            check_box(b, fb, ctx)?;
            let loc = box_loc(b, origin);
            let p = anchor.point(loc);
            let o = (slot * t + k) * FUT_CH;
            s.agents_future[o..o + FUT_CH].copy_from_slice(&[
                p[0] as f32,
                p[1] as f32,
                anchor.heading(b.yaw) as f32,
            ]);
            s.agents_future_valid[slot * t + k] = true;
            future.push(Some(loc));
        }
        out.push(AgentTrack {
            present: box_loc(b0, origin),
            future,
        });
    }

    s.static_objects = vec![0.0; cfg.num_static * POSE_CH];
    s.static_category = vec![0; cfg.num_static];
    s.static_valid = vec![false; cfg.num_static];
    for (slot, &(_, track, bi)) in statics.iter().enumerate() {
        let b = &log.boxes[bi];
        let p = anchor.point(box_loc(b, origin));
        let o = slot * POSE_CH;
        s.static_objects[o..o + POSE_CH].copy_from_slice(&[
            p[0] as f32,
            p[1] as f32,
            anchor.heading(b.yaw) as f32,
            b.length as f32,
            b.width as f32,
        ]);
        s.static_category[slot] = log.tracks[track as usize].category as u8;
        s.static_valid[slot] = true;
    }
    Ok(out)
}
