//! Plain 2-D f32 geometry on poses and oriented boxes for the model code (carp-train's rewards
//! and rule selector): frame changes and a separating-axis overlap test.

/// A pose (x, y, heading) in some frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// x, metres.
    pub x: f32,
    /// y, metres.
    pub y: f32,
    /// Heading, radians.
    pub h: f32,
}

impl Pose {
    /// New pose.
    pub fn new(x: f32, y: f32, h: f32) -> Self {
        Self { x, y, h }
    }

    /// Expresses the world point `(px, py)` in this pose's frame.
    pub fn to_local(&self, px: f32, py: f32) -> (f32, f32) {
        let (s, c) = self.h.sin_cos();
        let (dx, dy) = (px - self.x, py - self.y);
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// Maps the local point `(lx, ly)` of this pose's frame to the world frame.
    pub fn to_world(&self, lx: f32, ly: f32) -> (f32, f32) {
        let (s, c) = self.h.sin_cos();
        (self.x + c * lx - s * ly, self.y + s * lx + c * ly)
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let mut r = (a + std::f32::consts::PI).rem_euclid(two_pi) - std::f32::consts::PI;
    if r <= -std::f32::consts::PI {
        r += two_pi;
    }
    r
}

/// An oriented rectangle: centre pose, length along the heading, width across.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre and heading.
    pub pose: Pose,
    /// Extent along the heading, metres.
    pub length: f32,
    /// Extent across the heading, metres.
    pub width: f32,
}

impl OrientedBox {
    /// The four corners, counter-clockwise from front-left.
    pub fn corners(&self) -> [(f32, f32); 4] {
        let (hl, hw) = (self.length / 2.0, self.width / 2.0);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].map(|(lx, ly)| self.pose.to_world(lx, ly))
    }

    /// Separating-axis test: true when the segment `a`–`b` touches the rectangle (the devkit's
    /// front-bumper test of its collision classes).
    pub fn touches_segment(&self, a: (f32, f32), b: (f32, f32)) -> bool {
        let corners = self.corners();
        let (s, c) = self.pose.h.sin_cos();
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let mut axes = vec![(c, s), (-s, c)];
        if dx != 0.0 || dy != 0.0 {
            axes.push((-dy, dx));
        }
        axes.into_iter().all(|(ax, ay)| {
            let (lo, hi) = corners
                .iter()
                .fold((f32::MAX, f32::MIN), |(lo, hi), (x, y)| {
                    let p = x * ax + y * ay;
                    (lo.min(p), hi.max(p))
                });
            let (pa, pb) = (a.0 * ax + a.1 * ay, b.0 * ax + b.1 * ay);
            pa.max(pb) >= lo && pa.min(pb) <= hi
        })
    }

    /// Separating-axis test: true when the two rectangles overlap (touching counts).
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        let (a, b) = (self.corners(), other.corners());
        for bx in [self, other] {
            let (s, c) = bx.pose.h.sin_cos();
            for (ax, ay) in [(c, s), (-s, c)] {
                let proj = |pts: &[(f32, f32); 4]| {
                    pts.iter().fold((f32::MAX, f32::MIN), |(lo, hi), (x, y)| {
                        let p = x * ax + y * ay;
                        (lo.min(p), hi.max(p))
                    })
                };
                let (alo, ahi) = proj(&a);
                let (blo, bhi) = proj(&b);
                if ahi < blo || bhi < alo {
                    return false;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_by_hand() {
        // Pose at (1, 2) heading 90 deg: world (1, 3) is 1 m ahead -> local (1, 0).
        let p = Pose::new(1.0, 2.0, std::f32::consts::FRAC_PI_2);
        let (lx, ly) = p.to_local(1.0, 3.0);
        assert!((lx - 1.0).abs() < 1e-6 && ly.abs() < 1e-6);
        let (wx, wy) = p.to_world(0.0, 1.0); // 1 m to the left -> world (0, 2)
        assert!((wx - 0.0).abs() < 1e-6 && (wy - 2.0).abs() < 1e-6);
        assert!(
            (wrap_angle(3.5 * std::f32::consts::PI) - -0.5 * std::f32::consts::PI).abs() < 1e-5
        );
        assert!((wrap_angle(std::f32::consts::PI) - std::f32::consts::PI).abs() < 1e-6);
    }

    #[test]
    fn box_overlap_cases() {
        let b = |x, y, h| OrientedBox {
            pose: Pose::new(x, y, h),
            length: 4.0,
            width: 2.0,
        };
        assert!(b(0.0, 0.0, 0.0).overlaps(&b(3.9, 0.0, 0.0))); // 4 m long: gap -0.1
        assert!(!b(0.0, 0.0, 0.0).overlaps(&b(4.1, 0.0, 0.0)));
        assert!(!b(0.0, 0.0, 0.0).overlaps(&b(0.0, 2.1, 0.0)));
        // Rotated 45 deg at (3.2, 0): its nearest corner is at 3.2 - sqrt(2)*1.5 ~= 1.08 < 2 -> overlap.
        assert!(b(0.0, 0.0, 0.0).overlaps(&b(3.2, 0.0, std::f32::consts::FRAC_PI_4)));
        // Diagonal placement where the AABBs would overlap but the boxes do not.
        assert!(!b(0.0, 0.0, std::f32::consts::FRAC_PI_4).overlaps(&b(
            2.6,
            -2.6,
            std::f32::consts::FRAC_PI_4
        )));
    }

    #[test]
    fn segment_touch_cases() {
        // 4 x 2 box at the origin, heading 0: x in [-2, 2], y in [-1, 1].
        let bx = OrientedBox {
            pose: Pose::new(0.0, 0.0, 0.0),
            length: 4.0,
            width: 2.0,
        };
        assert!(bx.touches_segment((-3.0, 0.0), (3.0, 0.0))); // crosses through
        assert!(bx.touches_segment((1.0, 0.5), (1.5, 0.5))); // inside
        assert!(bx.touches_segment((2.0, -3.0), (2.0, 3.0))); // along the front edge
        assert!(!bx.touches_segment((2.1, -3.0), (2.1, 3.0))); // 0.1 m ahead of it
        // Diagonal segment past the corner (2, 1): x + y = 3.2 misses, x + y = 2.9 cuts it.
        assert!(!bx.touches_segment((3.2, 0.0), (0.0, 3.2)));
        assert!(bx.touches_segment((2.9, 0.0), (0.0, 2.9)));
        // A point (degenerate segment).
        assert!(bx.touches_segment((0.0, 0.0), (0.0, 0.0)));
        assert!(!bx.touches_segment((0.0, 1.5), (0.0, 1.5)));
    }
}
