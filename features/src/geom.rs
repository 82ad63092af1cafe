//! Small planar geometry helpers on f64 points: point-segment and point-polyline projection,
//! point-in-ring tests, arc-length resampling.

/// A 2-D point.
pub type Pt = [f64; 2];

/// Squared distance between two points.
pub fn dist2(a: Pt, b: Pt) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    dx * dx + dy * dy
}

/// Distance between two points.
pub fn dist(a: Pt, b: Pt) -> f64 {
    dist2(a, b).sqrt()
}

/// Projects `p` on segment `a-b`: (squared distance, clamped parameter in [0, 1]).
pub fn project_segment(p: Pt, a: Pt, b: Pt) -> (f64, f64) {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = d[0] * d[0] + d[1] * d[1];
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * d[0], a[1] + t * d[1]];
    (dist2(p, q), t)
}

/// The closest point of a polyline to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Index of the segment (points `seg`, `seg + 1`).
    pub seg: usize,
    /// Parameter along that segment, in [0, 1].
    pub t: f64,
    /// The closest point.
    pub point: Pt,
    /// Distance from the query point.
    pub dist: f64,
    /// Arc length from the polyline's first point to the closest point.
    pub s: f64,
}

/// Projects `p` on a polyline (first segment wins ties); `None` for fewer than two points.
pub fn project_polyline(p: Pt, pts: &[Pt]) -> Option<Projection> {
    if pts.len() < 2 {
        return None;
    }
    let mut best: Option<(f64, usize, f64)> = None;
    for i in 0..pts.len() - 1 {
        let (d2, t) = project_segment(p, pts[i], pts[i + 1]);
        if best.is_none_or(|b| d2 < b.0) {
            best = Some((d2, i, t));
        }
    }
    let (d2, seg, t) = best?;
    let s: f64 = pts[..=seg]
        .windows(2)
        .map(|w| dist(w[0], w[1]))
        .sum::<f64>()
        + t * dist(pts[seg], pts[seg + 1]);
    let a = pts[seg];
    let b = pts[seg + 1];
    Some(Projection {
        seg,
        t,
        point: [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
        dist: d2.sqrt(),
        s,
    })
}

/// Distance from `p` to a polyline; a single point counts as a point, none as infinity.
pub fn polyline_dist(p: Pt, pts: &[Pt]) -> f64 {
    match pts.len() {
        0 => f64::INFINITY,
        1 => dist(p, pts[0]),
        _ => pts
            .windows(2)
            .map(|w| project_segment(p, w[0], w[1]).0)
            .fold(f64::INFINITY, f64::min)
            .sqrt(),
    }
}

/// The edges of a ring (closed implicitly when the last point differs from the first).
pub fn ring_edges(ring: &[Pt]) -> impl Iterator<Item = (Pt, Pt)> + '_ {
    let n = ring.len();
    let closed = n > 1 && ring[0] == ring[n - 1];
    let count = if n < 2 {
        0
    } else if closed {
        n - 1
    } else {
        n
    };
    (0..count).map(move |i| (ring[i], ring[(i + 1) % n]))
}

/// Even-odd point-in-ring test.
pub fn point_in_ring(p: Pt, ring: &[Pt]) -> bool {
    let mut inside = false;
    for (a, b) in ring_edges(ring) {
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Distance from `p` to a polygon given by its ring: 0 inside, else to the nearest edge.
pub fn ring_dist(p: Pt, ring: &[Pt]) -> f64 {
    if ring.len() >= 3 && point_in_ring(p, ring) {
        return 0.0;
    }
    if ring.len() == 1 {
        return dist(p, ring[0]);
    }
    ring_edges(ring)
        .map(|(a, b)| project_segment(p, a, b).0)
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// Total length of a polyline.
pub fn polyline_length(pts: &[Pt]) -> f64 {
    pts.windows(2).map(|w| dist(w[0], w[1])).sum()
}

/// Samples a polyline at arc lengths `s0, s0 + step, ...` (`n` samples). Each sample is
/// `Some((point, heading))` while within the polyline, `None` past its end. The heading is the
/// direction of the segment holding the sample. Zero-length segments are skipped.
pub fn sample_polyline(pts: &[Pt], s0: f64, step: f64, n: usize) -> Vec<Option<(Pt, f64)>> {
    let mut out = Vec::with_capacity(n);
    // Non-degenerate segments with their start arc length.
    let mut segs: Vec<(Pt, Pt, f64, f64)> = Vec::with_capacity(pts.len());
    let mut acc = 0.0;
    for w in pts.windows(2) {
        let l = dist(w[0], w[1]);
        if l > 1e-9 {
            segs.push((w[0], w[1], acc, l));
            acc += l;
        }
    }
    let total = acc;
    let mut k = 0usize;
    for i in 0..n {
        let s = s0 + step * i as f64;
        if segs.is_empty() || s > total + 1e-6 || s < -1e-9 {
            out.push(None);
            continue;
        }
        while k + 1 < segs.len() && s > segs[k].2 + segs[k].3 {
            k += 1;
        }
        let (a, b, start, l) = segs[k];
        let t = ((s - start) / l).clamp(0.0, 1.0);
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        out.push(Some((p, (b[1] - a[1]).atan2(b[0] - a[0]))));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_by_hand() {
        let line = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
        let p = project_polyline([12.0, 4.0], &line).unwrap();
        assert_eq!(p.seg, 1);
        assert!((p.dist - 2.0).abs() < 1e-12);
        assert!((p.s - 14.0).abs() < 1e-12);
        assert!((p.t - 0.4).abs() < 1e-12);
        // Before the start: clamps to the first point.
        let q = project_polyline([-3.0, 4.0], &line).unwrap();
        assert_eq!((q.seg, q.t), (0, 0.0));
        assert!((q.dist - 5.0).abs() < 1e-12);
        assert!((polyline_dist([5.0, -1.0], &line) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ring_inside_and_distance() {
        let sq = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]];
        assert!(point_in_ring([1.0, 1.0], &sq));
        assert!(!point_in_ring([5.0, 1.0], &sq));
        assert_eq!(ring_dist([1.0, 3.0], &sq), 0.0);
        // The implicit closing edge (0,4)-(0,0) is used.
        assert!((ring_dist([-2.0, 2.0], &sq) - 2.0).abs() < 1e-12);
        // An explicitly closed ring gives the same answer.
        let closed = [sq[0], sq[1], sq[2], sq[3], sq[0]];
        assert!((ring_dist([-2.0, 2.0], &closed) - 2.0).abs() < 1e-12);
        assert!((ring_dist([7.0, 8.0], &sq) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn sampling_by_arc_length() {
        let line = [[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]];
        let s = sample_polyline(&line, 1.0, 1.5, 5);
        let (p0, h0) = s[0].unwrap();
        assert!((p0[0] - 1.0).abs() < 1e-12 && h0.abs() < 1e-12);
        // s = 4.0 lies 1 m up the second segment.
        let (p2, h2) = s[2].unwrap();
        assert!((p2[0] - 3.0).abs() < 1e-12 && (p2[1] - 1.0).abs() < 1e-12);
        assert!((h2 - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // s = 5.5 is still inside (total 6), s = 7.0 is past the end.
        assert!(s[3].is_some());
        assert!(s[4].is_none());
        assert!((polyline_length(&line) - 6.0).abs() < 1e-12);
    }
}
