//! Planar geometry helpers in local metres: polylines with arc length, offsets, fillets,
//! Bézier connectors and point-in-polygon.

/// A 2-D point, metres.
pub type P = [f64; 2];

/// Wraps an angle to (-π, π].
pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a % t;
    if x <= -std::f64::consts::PI {
        x += t;
    } else if x > std::f64::consts::PI {
        x -= t;
    }
    x
}

/// Largest vertex spacing of the baseline paths carp writes, m. nuPlan's baselines are densely
/// sampled polylines and the devkit relies on it: `create_path_from_se2` drops a path's last
/// vertex, so a 2-point baseline gives its IDM agents a 1-point path, which it rejects.
pub const BASELINE_STEP_M: f64 = 1.0;

/// Inserts evenly spaced vertices into every segment longer than `max_step`, keeping the
/// original vertices, so the line is geometrically unchanged.
pub fn densify(line: &[P], max_step: f64) -> Vec<P> {
    let mut out = Vec::with_capacity(line.len());
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = (dist(a, b) / max_step).ceil().max(1.0) as usize;
        for k in 0..n {
            let t = k as f64 / n as f64;
            out.push([a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]);
        }
    }
    if let Some(&last) = line.last() {
        out.push(last);
    }
    out
}

/// Euclidean distance.
pub fn dist(a: P, b: P) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A polyline with cumulative arc length, for position/heading lookups by `s`.
#[derive(Debug, Clone, Default)]
pub struct Polyline {
    /// Vertices.
    pub pts: Vec<P>,
    /// Cumulative arc length at each vertex (`cum[0] == 0`).
    pub cum: Vec<f64>,
}

impl Polyline {
    /// Builds the arc-length table; duplicate consecutive vertices are dropped.
    pub fn new(raw: Vec<P>) -> Self {
        let mut pts: Vec<P> = Vec::with_capacity(raw.len());
        for p in raw {
            if pts.last().is_none_or(|q| dist(*q, p) > 1e-6) {
                pts.push(p);
            }
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        for i in 0..pts.len() {
            if i > 0 {
                acc += dist(pts[i - 1], pts[i]);
            }
            cum.push(acc);
        }
        Polyline { pts, cum }
    }

    /// Total length.
    pub fn len(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// True when the line has fewer than two vertices.
    pub fn is_empty(&self) -> bool {
        self.pts.len() < 2
    }

    /// Index of the segment containing `s` (clamped).
    fn seg(&self, s: f64) -> usize {
        let n = self.pts.len();
        if n < 2 {
            return 0;
        }
        let i = self.cum.partition_point(|&c| c <= s);
        i.saturating_sub(1).min(n - 2)
    }

    /// Heading of segment `i`.
    fn seg_heading(&self, i: usize) -> f64 {
        let a = self.pts[i];
        let b = self.pts[i + 1];
        (b[1] - a[1]).atan2(b[0] - a[0])
    }

    /// Point and tangent heading at arc length `s` (clamped to the line; extrapolated linearly
    /// beyond the ends so vehicles slightly past an end still get a sane pose).
    pub fn at(&self, s: f64) -> (P, f64) {
        if self.pts.len() < 2 {
            return (self.pts.first().copied().unwrap_or([0.0, 0.0]), 0.0);
        }
        let i = self.seg(s);
        let h = self.seg_heading(i);
        let ds = s - self.cum[i];
        let a = self.pts[i];
        ([a[0] + ds * h.cos(), a[1] + ds * h.sin()], h)
    }

    /// Unit left normal at `s`: the bisector of the adjacent segments at a vertex, the segment
    /// normal elsewhere (a pure function of `s`, so offsets of shared ends coincide exactly).
    fn normal(&self, s: f64) -> P {
        let i = self.seg(s);
        let mut h = self.seg_heading(i);
        let at_vertex = |k: usize| (self.cum[k] - s).abs() < 1e-9;
        if i > 0 && at_vertex(i) {
            let h0 = self.seg_heading(i - 1);
            h = h0 + wrap(h - h0) / 2.0;
        } else if i + 2 < self.pts.len() && at_vertex(i + 1) {
            let h1 = self.seg_heading(i + 1);
            h += wrap(h1 - h) / 2.0;
        }
        [-h.sin(), h.cos()]
    }

    /// Point at `s` moved `d` metres to the left (negative = right).
    pub fn offset_point(&self, s: f64, d: f64) -> P {
        let (p, _) = self.at(s);
        let n = self.normal(s);
        [p[0] + d * n[0], p[1] + d * n[1]]
    }

    /// The part between `s0 < s1`, offset `d` to the left, keeping interior vertices.
    pub fn offset_slice(&self, s0: f64, s1: f64, d: f64) -> Vec<P> {
        let mut out = vec![self.offset_point(s0, d)];
        for (k, &c) in self.cum.iter().enumerate() {
            if c > s0 + 1e-6 && c < s1 - 1e-6 {
                let n = self.normal(c);
                let p = self.pts[k];
                out.push([p[0] + d * n[0], p[1] + d * n[1]]);
            }
        }
        out.push(self.offset_point(s1, d));
        out
    }

    /// Arc length of the point of the line nearest to `p`.
    pub fn project(&self, p: P) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for i in 0..self.pts.len().saturating_sub(1) {
            let a = self.pts[i];
            let b = self.pts[i + 1];
            let ab = [b[0] - a[0], b[1] - a[1]];
            let l2 = ab[0] * ab[0] + ab[1] * ab[1];
            let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0);
            let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
            let d = dist(p, q);
            if d < best.0 {
                best = (d, self.cum[i] + t * l2.sqrt());
            }
        }
        best.1
    }

    /// The reversed line.
    pub fn reversed(&self) -> Polyline {
        let mut p = self.pts.clone();
        p.reverse();
        Polyline::new(p)
    }

    /// Largest curvature (1/m) estimated from heading change per length between segments.
    pub fn max_curvature(&self) -> f64 {
        let mut k: f64 = 0.0;
        for i in 1..self.pts.len().saturating_sub(1) {
            let dh = wrap(self.seg_heading(i) - self.seg_heading(i - 1)).abs();
            let l = 0.5 * (self.cum[i + 1] - self.cum[i - 1]);
            if l > 1e-6 {
                k = k.max(dh / l);
            }
        }
        k
    }
}

/// Offsets a whole polyline `d` to the left (vertex bisector normals).
pub fn offset_line(pts: &[P], d: f64) -> Vec<P> {
    let pl = Polyline::new(pts.to_vec());
    let l = pl.len();
    pl.offset_slice(0.0, l, d)
}

/// A path through `way` with straight legs and circular fillets of `radius` at interior
/// waypoints, sampled about every `step` metres on arcs.
pub fn fillet_path(way: &[P], radius: f64, step: f64) -> Vec<P> {
    if way.len() < 3 {
        return way.to_vec();
    }
    let mut out = vec![way[0]];
    for i in 1..way.len() - 1 {
        let (a, b, c) = (way[i - 1], way[i], way[i + 1]);
        let h0 = (b[1] - a[1]).atan2(b[0] - a[0]);
        let h1 = (c[1] - b[1]).atan2(c[0] - b[0]);
        let turn = wrap(h1 - h0);
        let t = radius * (turn.abs() / 2.0).tan();
        let t = t.min(dist(a, b) * 0.45).min(dist(b, c) * 0.45);
        let r = t / (turn.abs() / 2.0).tan().max(1e-9);
        let p0 = [b[0] - t * h0.cos(), b[1] - t * h0.sin()];
        out.push(p0);
        let sign = turn.signum();
        let centre = [p0[0] - sign * r * h0.sin(), p0[1] + sign * r * h0.cos()];
        let n = ((turn.abs() * r) / step).ceil().max(2.0) as usize;
        for k in 1..=n {
            let hk = h0 + turn * k as f64 / n as f64;
            out.push([
                centre[0] + sign * r * hk.sin(),
                centre[1] - sign * r * hk.cos(),
            ]);
        }
    }
    out.push(*way.last().unwrap_or(&[0.0, 0.0]));
    out
}

/// Cubic Bézier from `p0` (heading `h0`) to `p3` (heading `h3`), `n` + 1 samples; control
/// points sit `k` × chord length along the end tangents.
pub fn bezier(p0: P, h0: f64, p3: P, h3: f64, k: f64, n: usize) -> Vec<P> {
    let l = dist(p0, p3) * k;
    let p1 = [p0[0] + l * h0.cos(), p0[1] + l * h0.sin()];
    let p2 = [p3[0] - l * h3.cos(), p3[1] - l * h3.sin()];
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let u = 1.0 - t;
            let b = [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t];
            [
                b[0] * p0[0] + b[1] * p1[0] + b[2] * p2[0] + b[3] * p3[0],
                b[0] * p0[1] + b[1] * p1[1] + b[2] * p2[1] + b[3] * p3[1],
            ]
        })
        .collect()
}

/// Polygon ring from a left and a right side (both in travel direction): left forward,
/// right backward. No closing duplicate.
pub fn ring_from_sides(left: &[P], right: &[P]) -> Vec<P> {
    let mut r = left.to_vec();
    r.extend(right.iter().rev());
    r
}

/// Axis-aligned rectangle ring, counter-clockwise.
pub fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<P> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

/// Even-odd point-in-polygon test on a ring without closing vertex.
pub fn point_in_ring(p: P, ring: &[P]) -> bool {
    let mut inside = false;
    let n = ring.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (ring[i], ring[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn densify_keeps_vertices_and_bounds_spacing() {
        let line = [[0.0, 0.0], [2.5, 0.0], [2.5, 0.4], [2.5, 3.4]];
        let d = densify(&line, 1.0);
        // 2.5 m → 3 pieces, 0.4 m → 1, 3.0 m → 3 (exactly 1 m each), plus the end.
        assert_eq!(d.len(), 3 + 1 + 3 + 1);
        for v in line {
            assert!(d.contains(&v), "{v:?} kept");
        }
        for w in d.windows(2) {
            assert!(dist(w[0], w[1]) <= 1.0 + 1e-12);
        }
        assert!((d[1][0] - 2.5 / 3.0).abs() < 1e-12 && d[1][1] == 0.0);
        assert_eq!(densify(&[[1.0, 1.0]], 1.0), vec![[1.0, 1.0]]);
    }

    #[test]
    fn polyline_lookup_and_offset() {
        let pl = Polyline::new(vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]);
        assert_eq!(pl.len(), 20.0);
        let (p, h) = pl.at(15.0);
        assert!((p[0] - 10.0).abs() < 1e-12 && (p[1] - 5.0).abs() < 1e-12);
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // left offset of the first leg is +y
        assert_eq!(pl.offset_point(5.0, 2.0), [5.0, 2.0]);
        assert!((pl.project([12.0, 4.0]) - 14.0).abs() < 1e-12);
    }

    #[test]
    fn fillet_is_tangent_circle() {
        // 90° left turn at (100, 0) with radius 20: arc centre (80, 20), all arc points at 20 m.
        let path = fillet_path(&[[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]], 20.0, 1.0);
        assert_eq!(path[1], [80.0, 0.0]);
        for p in &path[1..path.len() - 1] {
            assert!((dist(*p, [80.0, 20.0]) - 20.0).abs() < 1e-9, "{p:?}");
        }
        let last_arc = path[path.len() - 2];
        assert!((last_arc[0] - 100.0).abs() < 1e-9 && (last_arc[1] - 20.0).abs() < 1e-9);
    }

    #[test]
    fn ring_contains() {
        let r = rect(0.0, 0.0, 2.0, 1.0);
        assert!(point_in_ring([1.0, 0.5], &r));
        assert!(!point_in_ring([2.5, 0.5], &r));
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
