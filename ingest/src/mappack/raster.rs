//! Scanline rasteriser of the drivable area (bit per cell, cell-centre-inside rule).
//!
//! A cell is drivable when its centre lies inside at least one polygon. Each polygon is filled
//! with the even-odd rule over all its rings together, so holes stay empty; polygons are then
//! OR-ed. Along a row, crossings are computed with edges half-open in y (an edge counts when
//! exactly one endpoint is above the row's centre line) and a cell centre at `x` is inside
//! between crossings `x0 <= x < x1`: the same rule as [`crate::map::planar::point_in_ring`].

use super::types::DrivableRaster;
use crate::map::planar::bounds;
use crate::map::{Point2, Polygon};

/// Largest raster accepted, in cells (1 GiB of bits); bigger extents give an empty raster.
pub const MAX_CELLS: u64 = 1 << 33;

/// Rasterises `polygons` (location frame, metres) at `cell_m`. The raster's origin is the
/// polygons' lower-left bound floored to a multiple of `cell_m`. No polygons, a non-positive or
/// non-finite cell size, or an extent over [`MAX_CELLS`] give an empty (0 x 0) raster.
pub fn rasterize(polygons: &[Polygon], cell_m: f64) -> DrivableRaster {
    let empty = DrivableRaster {
        origin: [0.0, 0.0],
        cell_m,
        width: 0,
        height: 0,
        bits: Vec::new(),
    };
    let Some((lo, hi)) = bounds(polygons.iter().flat_map(|p| p.exterior.iter())) else {
        return empty;
    };
    let finite = [lo[0], lo[1], hi[0], hi[1]].iter().all(|v| v.is_finite());
    if !(cell_m.is_finite() && cell_m > 0.0 && finite) {
        return empty;
    }
    let origin = [
        (lo[0] / cell_m).floor() * cell_m,
        (lo[1] / cell_m).floor() * cell_m,
    ];
    let w = ((hi[0] - origin[0]) / cell_m).ceil().max(1.0);
    let h = ((hi[1] - origin[1]) / cell_m).ceil().max(1.0);
    if w * h > MAX_CELLS as f64 || w > u32::MAX as f64 || h > u32::MAX as f64 {
        tracing::warn!(w, h, "drivable raster too large; left empty");
        return empty;
    }
    let (width, height) = (w as u32, h as u32);
    let mut raster = DrivableRaster {
        origin,
        cell_m,
        width,
        height,
        bits: vec![0u8; (width as usize * height as usize).div_ceil(8)],
    };
    let mut xs: Vec<f64> = Vec::new();
    for poly in polygons {
        fill_polygon(&mut raster, poly, &mut xs);
    }
    raster
}

/// Edges (a, b) of every ring of the polygon, closing edge included.
fn edges(poly: &Polygon) -> impl Iterator<Item = (Point2, Point2)> + '_ {
    std::iter::once(&poly.exterior)
        .chain(poly.holes.iter())
        .filter(|r| r.len() >= 3)
        .flat_map(|r| (0..r.len()).map(move |i| (r[i], r[(i + 1) % r.len()])))
}

fn fill_polygon(raster: &mut DrivableRaster, poly: &Polygon, xs: &mut Vec<f64>) {
    if poly.exterior.len() < 3 {
        return;
    }
    let Some((lo, hi)) = bounds(poly.exterior.iter()) else {
        return;
    };
    let cell = raster.cell_m;
    let [ox, oy] = raster.origin;
    let r0 = (((lo[1] - oy) / cell) - 0.5).floor().max(0.0) as usize;
    let r1 = ((((hi[1] - oy) / cell) + 0.5).ceil().max(0.0) as usize).min(raster.height as usize);
    let width = raster.width as usize;
    for row in r0..r1 {
        let yc = oy + (row as f64 + 0.5) * cell;
        xs.clear();
        for (a, b) in edges(poly) {
            if (a[1] > yc) != (b[1] > yc) {
                xs.push(a[0] + (yc - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            // Cells with centre ox + (c + 0.5) * cell in [pair[0], pair[1]).
            let c0 = ((pair[0] - ox) / cell - 0.5)
                .ceil()
                .clamp(0.0, width as f64) as usize;
            let c1 = ((pair[1] - ox) / cell - 0.5)
                .ceil()
                .clamp(0.0, width as f64) as usize;
            let base = row * width;
            for c in c0..c1 {
                let i = base + c;
                raster.bits[i / 8] |= 1 << (i % 8);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<Point2> {
        vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    }

    fn count(r: &DrivableRaster) -> u32 {
        r.bits.iter().map(|b| b.count_ones()).sum()
    }

    #[test]
    fn rectangle_cell_count_by_hand() {
        // x 0.2..2.2, y 0.3..1.3, cell 0.5: origin (0, 0), 5 x 3 cells. Centres x 0.25..2.25:
        // 0.25, 0.75, 1.25, 1.75 are in [0.2, 2.2) (4 columns); centres y 0.75, 1.25 are in
        // [0.3, 1.3) (2 rows, 0.25 is below) -> 8 cells.
        let p = Polygon {
            exterior: rect(0.2, 0.3, 2.2, 1.3),
            holes: vec![],
        };
        let r = rasterize(&[p], 0.5);
        assert_eq!((r.origin, r.width, r.height), ([0.0, 0.0], 5, 3));
        assert_eq!(count(&r), 8);
        assert!(r.is_drivable(0.3, 0.8));
        assert!(
            r.is_drivable(0.1, 0.8),
            "column 0: its centre 0.25 is inside"
        );
        assert!(!r.is_drivable(2.3, 0.8), "column 4: centre 2.25 is outside");
        assert!(!r.is_drivable(0.3, 0.4), "row 0: centre 0.25 is below 0.3");
    }

    #[test]
    fn hole_and_union() {
        // 4 x 4 square with a 2 x 2 hole, cell 1: 16 - 4 = 12 cells; a second polygon
        // overlapping the hole fills one more hole cell (union).
        let p = Polygon {
            exterior: rect(0.0, 0.0, 4.0, 4.0),
            holes: vec![rect(1.0, 1.0, 3.0, 3.0)],
        };
        let r = rasterize(std::slice::from_ref(&p), 1.0);
        assert_eq!((r.width, r.height), (4, 4));
        assert_eq!(count(&r), 12);
        assert!(!r.is_drivable(1.5, 1.5));
        assert!(r.is_drivable(0.5, 1.5));
        let q = Polygon {
            exterior: rect(1.0, 1.0, 2.0, 2.0),
            holes: vec![],
        };
        let r = rasterize(&[p, q], 1.0);
        assert_eq!(count(&r), 13);
        assert!(r.is_drivable(1.5, 1.5));
    }

    #[test]
    fn matches_point_in_polygon_on_a_triangle() {
        // Second method: every cell centre tested with point_in_ring.
        let tri = Polygon {
            exterior: vec![[0.3, 0.1], [9.7, 2.2], [4.1, 7.9]],
            holes: vec![],
        };
        let r = rasterize(std::slice::from_ref(&tri), 0.25);
        for row in 0..r.height {
            for col in 0..r.width {
                let x = r.origin[0] + (col as f64 + 0.5) * 0.25;
                let y = r.origin[1] + (row as f64 + 0.5) * 0.25;
                let want = crate::map::planar::point_in_ring([x, y], &tri.exterior);
                assert_eq!(r.is_drivable(x, y), want, "cell ({col}, {row})");
            }
        }
    }

    #[test]
    fn degenerate_inputs_give_an_empty_raster() {
        assert_eq!(rasterize(&[], 0.5).width, 0);
        let p = Polygon {
            exterior: rect(0.0, 0.0, 1.0, 1.0),
            holes: vec![],
        };
        assert_eq!(rasterize(std::slice::from_ref(&p), 0.0).width, 0);
        assert_eq!(rasterize(&[p], f64::NAN).bits.len(), 0);
    }
}
