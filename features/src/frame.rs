//! The anchor frame: location-frame coordinates -> ego rear axle at the anchor time
//! (translate by the anchor position, rotate by −heading), headings wrapped to (−π, π].

use std::f64::consts::PI;

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = a.rem_euclid(2.0 * PI);
    if t > PI { t - 2.0 * PI } else { t }
}

/// Rotates a vector by `angle` (counter-clockwise).
pub fn rotate(v: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// A rigid 2-D frame given by its origin and heading in the location frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorFrame {
    /// Origin (location frame).
    pub origin: [f64; 2],
    /// Heading of the frame's x axis (location frame), wrapped.
    pub heading: f64,
    cos: f64,
    sin: f64,
}

impl AnchorFrame {
    /// The frame at `(x, y)` with heading `heading` (all in the location frame).
    pub fn new(x: f64, y: f64, heading: f64) -> Self {
        let heading = wrap_angle(heading);
        let (sin, cos) = heading.sin_cos();
        Self {
            origin: [x, y],
            heading,
            cos,
            sin,
        }
    }

    /// A location-frame point in this frame.
    pub fn point(&self, p: [f64; 2]) -> [f64; 2] {
        self.vector([p[0] - self.origin[0], p[1] - self.origin[1]])
    }

    /// A location-frame vector (velocity, direction) in this frame: rotated, not shifted.
    pub fn vector(&self, v: [f64; 2]) -> [f64; 2] {
        [
            self.cos * v[0] + self.sin * v[1],
            -self.sin * v[0] + self.cos * v[1],
        ]
    }

    /// A location-frame heading in this frame, wrapped to (−π, π].
    pub fn heading(&self, h: f64) -> f64 {
        wrap_angle(h - self.heading)
    }

    /// A point of this frame back in the location frame (inverse of [`Self::point`]).
    pub fn to_location(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.origin[0] + self.cos * p[0] - self.sin * p[1],
            self.origin[1] + self.sin * p[0] + self.cos * p[1],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_half_open() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-5.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.25) - 0.25).abs() < 1e-15);
    }

    #[test]
    fn anchor_transform_by_hand() {
        // Anchor at (10, 5) facing +y (heading π/2): a point 3 m further along +y is 3 m ahead,
        // a point 2 m to −x is 2 m to the left.
        let f = AnchorFrame::new(10.0, 5.0, PI / 2.0);
        let p = f.point([10.0, 8.0]);
        assert!((p[0] - 3.0).abs() < 1e-12 && p[1].abs() < 1e-12);
        let q = f.point([8.0, 5.0]);
        assert!(q[0].abs() < 1e-12 && (q[1] - 2.0).abs() < 1e-12);
        let v = f.vector([1.0, 0.0]);
        assert!(v[0].abs() < 1e-12 && (v[1] + 1.0).abs() < 1e-12);
        assert!((f.heading(PI) - PI / 2.0).abs() < 1e-12);
        let back = f.to_location(q);
        assert!((back[0] - 8.0).abs() < 1e-12 && (back[1] - 5.0).abs() < 1e-12);
        let r = rotate([1.0, 0.0], PI / 2.0);
        assert!(r[0].abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-12);
    }
}
