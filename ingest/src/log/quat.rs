//! Heading from an `ego_pose` quaternion, exactly as the devkit computes it.

/// Yaw of the quaternion `(w, x, y, z)` with pyquaternion's `yaw_pitch_roll[0]` formula on the
/// normalised quaternion: `atan2(2(w·z − x·y), 1 − 2(y² + z²))` (nuplan-format §1.5).
///
/// Note the minus sign: pyquaternion's convention, not the textbook ZYX `+x·y`. Returns `None`
/// when the quaternion has zero or non-finite norm (it has no orientation).
pub fn yaw_from_quaternion(w: f64, x: f64, y: f64, z: f64) -> Option<f64> {
    let n = (w * w + x * x + y * y + z * z).sqrt();
    if !n.is_finite() || n == 0.0 {
        return None;
    }
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    Some((2.0 * (w * z - x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pure_yaw_quaternion_gives_its_angle() {
        // q = (cos(a/2), 0, 0, sin(a/2)) is a rotation by a about z.
        let a = 2.5_f64;
        let yaw = yaw_from_quaternion((a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()).unwrap();
        assert!((yaw - a).abs() < 1e-12);
    }

    #[test]
    fn unnormalised_quaternion_is_normalised_first() {
        // 2 * (cos 45°, 0, 0, sin 45°): a 90° yaw with norm 2.
        let s = std::f64::consts::FRAC_1_SQRT_2 * 2.0;
        let yaw = yaw_from_quaternion(s, 0.0, 0.0, s).unwrap();
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn zero_quaternion_has_no_yaw() {
        assert_eq!(yaw_from_quaternion(0.0, 0.0, 0.0, 0.0), None);
        assert_eq!(yaw_from_quaternion(f64::INFINITY, 0.0, 0.0, 0.0), None);
    }
}
