//! `results.png`: bars of CLS-NR, selector loss and generator loss per variant (no text; the
//! variants are in the order of the results table, which `results.md` says).

use anyhow::{Context, Result};
use std::path::Path;
use tiny_skia::{Color, Paint, Pixmap, Rect, Transform};

use super::results::{Outcome, Row};

/// Geometry of the chart, in pixels.
pub const MARGIN: u32 = 12;
/// Height of one panel's plot area.
pub const PANEL_H: u32 = 150;
/// Horizontal room of one variant.
pub const SLOT_W: u32 = 36;
/// Width of a bar inside its slot.
pub const BAR_W: u32 = 24;

/// Panel colours: CLS-NR blue, selector loss orange, generator loss green.
const COLOURS: [(u8, u8, u8); 3] = [(31, 119, 180), (255, 127, 14), (44, 160, 44)];
/// Mark of a failed variant or a missing value.
const FAILED: (u8, u8, u8) = (214, 39, 40);

/// Bar heights in pixels, one panel per row of the result: CLS-NR on a fixed 0..1 scale, each
/// loss on 0..its largest finite value, rounded to whole pixels; `None` for a failed variant or a non-finite value.
pub fn bar_heights(rows: &[Row]) -> [Vec<Option<f32>>; 3] {
    let vals: [Vec<Option<f64>>; 3] = [0, 1, 2].map(|p| {
        rows.iter()
            .map(|r| match &r.outcome {
                Outcome::Done(m) => {
                    let v = [m.cls_nr, m.selector_loss, m.generator_loss][p];
                    v.is_finite().then_some(v)
                }
                Outcome::Failed(_) => None,
            })
            .collect()
    });
    let h = PANEL_H as f64;
    [0, 1, 2].map(|p| {
        let top = if p == 0 {
            1.0
        } else {
            vals[p].iter().flatten().fold(0.0f64, |a, &b| a.max(b))
        };
        vals[p]
            .iter()
            .map(|v| {
                v.map(|v| {
                    if top > 0.0 {
                        ((v / top).clamp(0.0, 1.0) * h).round() as f32
                    } else {
                        0.0
                    }
                })
            })
            .collect()
    })
}

fn paint(c: (u8, u8, u8)) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(c.0, c.1, c.2, 255));
    p.anti_alias = false;
    p
}

fn fill(pix: &mut Pixmap, x0: f32, y0: f32, x1: f32, y1: f32, c: (u8, u8, u8)) {
    if let Some(r) = Rect::from_ltrb(x0, y0, x1, y1) {
        pix.fill_rect(r, &paint(c), Transform::identity(), None);
    }
}

/// Draws the chart: three panels stacked top to bottom, one bar per variant left to right,
/// light grid lines at quarters, a black baseline.
pub fn render(rows: &[Row]) -> Result<Pixmap> {
    let n = rows.len().max(1) as u32;
    let w = 2 * MARGIN + n * SLOT_W;
    let h = MARGIN + 3 * (PANEL_H + MARGIN);
    let mut pix = Pixmap::new(w, h).context("allocating the chart")?;
    pix.fill(Color::WHITE);
    let heights = bar_heights(rows);
    for (p, hs) in heights.iter().enumerate() {
        let top = (MARGIN + p as u32 * (PANEL_H + MARGIN)) as f32;
        let base = top + PANEL_H as f32;
        let (x0, x1) = (MARGIN as f32, (w - MARGIN) as f32);
        fill(&mut pix, x0, top, x1, base, (245, 245, 245));
        for q in 0..4 {
            let y = top + q as f32 * PANEL_H as f32 / 4.0;
            fill(&mut pix, x0, y, x1, y + 1.0, (210, 210, 210));
        }
        for (i, bh) in hs.iter().enumerate() {
            let bx = MARGIN as f32 + (i as u32 * SLOT_W + (SLOT_W - BAR_W) / 2) as f32;
            match bh {
                Some(bh) => fill(&mut pix, bx, base - bh, bx + BAR_W as f32, base, COLOURS[p]),
                None => fill(&mut pix, bx, base - 8.0, bx + BAR_W as f32, base, FAILED),
            }
        }
        fill(&mut pix, x0, base, x1, base + 1.0, (0, 0, 0));
    }
    Ok(pix)
}

/// Renders and writes `path`.
pub fn write_png(rows: &[Row], path: &Path) -> Result<()> {
    render(rows)?
        .save_png(path)
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cmd_eval::VariantMetrics;

    fn done(cls: f64, sel: f64, gen_loss: f64) -> Row {
        Row {
            name: "v".into(),
            outcome: Outcome::Done(VariantMetrics {
                cls_nr: cls,
                selector_loss: sel,
                generator_loss: gen_loss,
                ..VariantMetrics::default()
            }),
        }
    }

    #[test]
    fn heights_follow_the_scales() {
        let rows = vec![
            done(1.0, 2.0, 10.0),
            done(0.5, 1.0, f64::NAN),
            Row {
                name: "f".into(),
                outcome: Outcome::Failed("x".into()),
            },
        ];
        let [cls, sel, generator] = bar_heights(&rows);
        assert_eq!(cls, vec![Some(150.0), Some(75.0), None]);
        assert_eq!(sel, vec![Some(150.0), Some(75.0), None]);
        assert_eq!(generator, vec![Some(150.0), None, None]);
        let [_, sel, _] = bar_heights(&[done(0.2, 0.0, 0.0)]);
        assert_eq!(sel, vec![Some(0.0)]);
    }

    /// Counts the pixels of `colour` in column `x` of the picture.
    fn column_count(pix: &Pixmap, x: u32, colour: (u8, u8, u8)) -> u32 {
        (0..pix.height())
            .filter(|&y| {
                let c = pix.pixel(x, y).unwrap();
                (c.red(), c.green(), c.blue()) == colour
            })
            .count() as u32
    }

    #[test]
    fn picture_has_bars_of_the_computed_heights() {
        let rows = vec![
            done(1.0, 4.0, 1.0),
            done(0.5, 1.0, 1.0),
            Row {
                name: "f".into(),
                outcome: Outcome::Failed("x".into()),
            },
        ];
        let pix = render(&rows).unwrap();
        assert_eq!(pix.width(), 2 * MARGIN + 3 * SLOT_W);
        assert_eq!(pix.height(), MARGIN + 3 * (PANEL_H + MARGIN));
        let centre = |i: u32| MARGIN + i * SLOT_W + SLOT_W / 2;
        // CLS-NR 1.0 fills the panel, 0.5 half of it.
        assert_eq!(column_count(&pix, centre(0), COLOURS[0]), 150);
        assert_eq!(column_count(&pix, centre(1), COLOURS[0]), 75);
        // Selector losses 4 and 1 on a 0..4 scale: 37.5 px, rounded to 38.
        assert_eq!(column_count(&pix, centre(0), COLOURS[1]), 150);
        assert_eq!(column_count(&pix, centre(1), COLOURS[1]), 38);
        // The failed variant: a red mark in each panel, no bars.
        assert_eq!(column_count(&pix, centre(2), FAILED), 3 * 8);
        assert_eq!(column_count(&pix, centre(2), COLOURS[0]), 0);
        // Between slots only background, grid and baseline.
        assert_eq!(column_count(&pix, MARGIN + SLOT_W, COLOURS[0]), 0);
    }
}
