//! `carp render`: a PNG picture of one sample as the trainer sees it (anchor frame): map elements,
//! agents with their history, candidate routes in distinct colours, the ground-truth future and
//! the assigned modes.

use anyhow::{Context, Result};
use carp_cache::batch::{D_A, D_M};
use carp_cache::{Batch, Dims};
use std::path::Path;
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Colours of routes 0..N_lat (the assigned lateral mode is drawn thicker).
const ROUTE_COLOURS: [(u8, u8, u8); 6] = [
    (230, 25, 75),
    (60, 180, 75),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
];

/// Picture settings.
pub struct RenderOptions {
    /// Image side in pixels.
    pub size_px: u32,
    /// Half-width of the shown area in metres.
    pub half_extent_m: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            size_px: 900,
            half_extent_m: 60.0,
        }
    }
}

struct Canvas {
    pix: Pixmap,
    scale: f32,
    half: f32,
}

impl Canvas {
    fn to_px(&self, x: f32, y: f32) -> (f32, f32) {
        // Anchor frame: x forward, y left. Picture: ego at centre, forward = up.
        let px = (self.half - y) * self.scale;
        let py = (self.half - x) * self.scale;
        (px, py)
    }

    fn polyline(&mut self, pts: &[(f32, f32)], rgb: (u8, u8, u8), alpha: u8, width: f32) {
        let length: f32 = pts
            .windows(2)
            .map(|w| ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt())
            .sum();
        if pts.len() < 2 || length < 1e-3 {
            return; // nothing to stroke (padding or a stationary trail)
        }
        let mut pb = PathBuilder::new();
        let (x0, y0) = self.to_px(pts[0].0, pts[0].1);
        pb.move_to(x0, y0);
        for &(x, y) in &pts[1..] {
            let (px, py) = self.to_px(x, y);
            pb.line_to(px, py);
        }
        if let Some(path) = pb.finish() {
            let mut paint = Paint::default();
            paint.set_color_rgba8(rgb.0, rgb.1, rgb.2, alpha);
            paint.anti_alias = true;
            let stroke = Stroke {
                width,
                ..Stroke::default()
            };
            self.pix
                .stroke_path(&path, &paint, &stroke, Transform::identity(), None);
        }
    }

    fn polygon(&mut self, pts: &[(f32, f32)], rgb: (u8, u8, u8), alpha: u8) {
        if pts.len() < 3 {
            return;
        }
        let mut pb = PathBuilder::new();
        let (x0, y0) = self.to_px(pts[0].0, pts[0].1);
        pb.move_to(x0, y0);
        for &(x, y) in &pts[1..] {
            let (px, py) = self.to_px(x, y);
            pb.line_to(px, py);
        }
        pb.close();
        if let Some(path) = pb.finish() {
            let mut paint = Paint::default();
            paint.set_color_rgba8(rgb.0, rgb.1, rgb.2, alpha);
            paint.anti_alias = true;
            self.pix.fill_path(
                &path,
                &paint,
                FillRule::EvenOdd,
                Transform::identity(),
                None,
            );
        }
    }

    /// An oriented box centred at (x, y) with heading (cos, sin).
    fn oriented_box(&mut self, b: BoxShape, rgb: (u8, u8, u8), alpha: u8) {
        let (hl, hw) = (b.length / 2.0, b.width / 2.0);
        let corners = [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)]
            .map(|(a, c)| (b.x + a * b.cos - c * b.sin, b.y + a * b.sin + c * b.cos));
        self.polygon(&corners, rgb, alpha);
        // heading tick
        let tip = (b.x + hl * b.cos, b.y + hl * b.sin);
        self.polyline(&[(b.x, b.y), tip], (20, 20, 20), 200, 1.5);
    }
}

#[derive(Clone, Copy)]
struct BoxShape {
    x: f32,
    y: f32,
    cos: f32,
    sin: f32,
    length: f32,
    width: f32,
}

/// Draws sample `i` of `batch` and writes a PNG to `out`.
pub fn render_sample(
    batch: &Batch,
    i: usize,
    dims: &Dims,
    opts: &RenderOptions,
    out: &Path,
) -> Result<()> {
    let mut pix = Pixmap::new(opts.size_px, opts.size_px).context("allocating the picture")?;
    pix.fill(Color::from_rgba8(250, 250, 247, 255));
    let mut c = Canvas {
        pix,
        scale: opts.size_px as f32 / (2.0 * opts.half_extent_m),
        half: opts.half_extent_m,
    };

    // Polygons (crosswalks, stop lines, intersections, car parks, walkways).
    let np = dims.np;
    for e in 0..dims.p {
        if !batch.map_polygons_mask[i * dims.p + e] {
            continue;
        }
        let base = ((i * dims.p + e) * np) * D_M;
        let pts: Vec<(f32, f32)> = (0..np)
            .map(|k| {
                let o = base + k * D_M;
                (batch.map_polygons[o], batch.map_polygons[o + 1])
            })
            .collect();
        let cat = batch.map_polygons[base + 5] as u8;
        let rgb = match cat {
            2 => (120, 120, 220), // crosswalk
            3 => (220, 80, 80),   // stop line
            4 => (200, 200, 200), // intersection
            5 => (190, 220, 190), // car park
            _ => (225, 215, 190), // walkway
        };
        c.polygon(&pts, rgb, 110);
    }

    // Lanes and connectors: centre dashed-grey, boundaries darker.
    for e in 0..dims.m {
        if !batch.map_lanes_mask[i * dims.m + e] {
            continue;
        }
        let base = ((i * dims.m + e) * 3 * np) * D_M;
        let part = |k0: usize| -> Vec<(f32, f32)> {
            (0..np)
                .map(|k| {
                    let o = base + (k0 + k) * D_M;
                    (batch.map_lanes[o], batch.map_lanes[o + 1])
                })
                .collect()
        };
        let tl = batch.map_lanes[base + 6] as u8;
        let on_route = batch.map_lanes[base + 7] > 0.5;
        let centre_rgb = match tl {
            0 => (40, 170, 40),
            1 => (230, 180, 0),
            2 => (220, 30, 30),
            _ if on_route => (150, 150, 110),
            _ => (170, 170, 170),
        };
        c.polyline(&part(np), (90, 90, 90), 200, 1.2);
        c.polyline(&part(2 * np), (90, 90, 90), 200, 1.2);
        c.polyline(&part(0), centre_rgb, 200, 1.0);
    }

    // Routes.
    let mode_lat = batch.mode_lat[i];
    for l in 0..dims.l {
        if !batch.routes_mask[i * dims.l + l] {
            continue;
        }
        let pts: Vec<(f32, f32)> = (0..dims.r)
            .filter(|&k| batch.routes_point_mask[(i * dims.l + l) * dims.r + k])
            .map(|k| {
                let o = ((i * dims.l + l) * dims.r + k) * D_M;
                (batch.routes[o], batch.routes[o + 1])
            })
            .collect();
        let width = if l as i64 == mode_lat { 5.0 } else { 2.5 };
        c.polyline(&pts, ROUTE_COLOURS[l % ROUTE_COLOURS.len()], 170, width);
    }

    // Static objects.
    for s in 0..dims.s {
        if !batch.static_mask[i * dims.s + s] {
            continue;
        }
        let o = (i * dims.s + s) * D_A;
        let v = &batch.static_objects[o..o + D_A];
        let b = BoxShape {
            x: v[0],
            y: v[1],
            cos: v[2],
            sin: v[3],
            length: v[6].max(0.3),
            width: v[7].max(0.3),
        };
        c.oriented_box(b, (120, 80, 40), 220);
    }

    // Agents: history trail and current box.
    let h1 = dims.h1;
    for a in 0..dims.n {
        let row = |k: usize| ((i * dims.n + a) * h1 + k) * D_A;
        let present = h1 - 1;
        if !batch.agents_mask[(i * dims.n + a) * h1 + present] {
            continue;
        }
        let trail: Vec<(f32, f32)> = (0..h1)
            .filter(|&k| batch.agents_mask[(i * dims.n + a) * h1 + k])
            .map(|k| (batch.agents[row(k)], batch.agents[row(k) + 1]))
            .collect();
        let v = &batch.agents[row(present)..row(present) + D_A];
        let rgb = match v[9] as u8 {
            1 => (230, 120, 20), // pedestrian
            2 => (20, 160, 160), // bicycle
            _ => (40, 90, 200),  // vehicle
        };
        c.polyline(&trail, rgb, 120, 1.5);
        let b = BoxShape {
            x: v[0],
            y: v[1],
            cos: v[2],
            sin: v[3],
            length: v[6].max(0.5),
            width: v[7].max(0.5),
        };
        c.oriented_box(b, rgb, 200);
    }

    // Ego history, ground-truth future (training grid and 10 Hz), ego box.
    let ego_hist: Vec<(f32, f32)> = (0..h1)
        .filter(|&k| batch.ego_history_mask[i * h1 + k])
        .map(|k| {
            let o = (i * h1 + k) * D_A;
            (batch.ego_history[o], batch.ego_history[o + 1])
        })
        .collect();
    c.polyline(&ego_hist, (0, 0, 0), 160, 2.0);
    let fut10: Vec<(f32, f32)> = std::iter::once((0.0, 0.0))
        .chain(
            (0..dims.t10)
                .filter(|&k| batch.ego_future_eval_mask[i * dims.t10 + k])
                .map(|k| {
                    let o = (i * dims.t10 + k) * 3;
                    (batch.ego_future_eval[o], batch.ego_future_eval[o + 1])
                }),
        )
        .collect();
    c.polyline(&fut10, (0, 0, 0), 230, 2.5);
    for k in 0..dims.t {
        if !batch.ego_future_mask[i * dims.t + k] {
            continue;
        }
        let o = (i * dims.t + k) * 3;
        let (x, y) = (batch.ego_future[o], batch.ego_future[o + 1]);
        let h = batch.ego_future[o + 2];
        c.oriented_box(
            BoxShape {
                x,
                y,
                cos: h.cos(),
                sin: h.sin(),
                length: 1.2,
                width: 1.2,
            },
            (0, 0, 0),
            200,
        );
    }
    // Ego box: rear axle at the origin, centre 1.461 m ahead.
    c.oriented_box(
        BoxShape {
            x: 1.461,
            y: 0.0,
            cos: 1.0,
            sin: 0.0,
            length: 5.176,
            width: 2.297,
        },
        (10, 10, 10),
        230,
    );

    // Legend bar for the modes: lateral colour swatch + longitudinal interval ticks at the top.
    let lon = batch.mode_lon[i];
    let n_lon = dims.lon as i64;
    let w = opts.size_px as f32;
    for j in 0..n_lon {
        let x0 = 10.0 + j as f32 * (w - 20.0) / n_lon as f32;
        let x1 = x0 + (w - 20.0) / n_lon as f32 - 2.0;
        let rgb = if j == lon {
            if mode_lat >= 0 {
                ROUTE_COLOURS[mode_lat as usize % ROUTE_COLOURS.len()]
            } else {
                (0, 0, 0)
            }
        } else {
            (210, 210, 210)
        };
        let rect = tiny_skia::Rect::from_ltrb(x0, 8.0, x1, 20.0).context("legend rect")?;
        let mut paint = Paint::default();
        paint.set_color_rgba8(rgb.0, rgb.1, rgb.2, 255);
        c.pix.fill_rect(rect, &paint, Transform::identity(), None);
    }

    c.pix
        .save_png(out)
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}
