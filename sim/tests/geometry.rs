//! Geometry, bicycle model and LQR tracker checks against hand-derived values.
#![allow(clippy::needless_range_loop)] // dense matrix algebra in the reference solver

use carp_ingest::map::Polygon;
use carp_sim::controller::{LqrConfig, track, velocity_curvature_profiles};
use carp_sim::geometry::{
    OrientedBox, point_in_polygon, point_polygon_distance, project_onto_polyline,
};
use carp_sim::trajectory::{Trajectory, TrajectoryPoint};
use carp_sim::vehicle::{Command, VehicleParams, VehicleState, step};

const S2: f64 = std::f64::consts::FRAC_1_SQRT_2;

fn bx(x: f64, y: f64, heading: f64, length: f64, width: f64) -> OrientedBox {
    OrientedBox {
        x,
        y,
        heading,
        length,
        width,
    }
}

#[test]
fn sat_uses_the_rotated_axes() {
    let a = bx(0.0, 0.0, 0.0, 4.0, 2.0);
    // Unit square rotated 45°: its vertices are S2 from the centre along x and y.
    let sq = |x, y| bx(x, y, std::f64::consts::FRAC_PI_4, 1.0, 1.0);
    assert!(a.intersects(&sq(2.0 + S2 - 0.01, 0.0)));
    assert!(!a.intersects(&sq(2.0 + S2 + 0.01, 0.0)));
    // Near A's corner (2, 1) the square's facing edge is x + y = cx + cy − S2; the bounding
    // boxes overlap in both cases, only the diagonal axis separates the second.
    assert!(a.intersects(&sq(2.30, 1.30))); // 3.6 − 0.707 = 2.893 < 3
    assert!(!a.intersects(&sq(2.36, 1.36))); // 3.72 − 0.707 = 3.013 > 3
}

#[test]
fn corners_follow_heading() {
    let c = bx(1.0, 2.0, std::f64::consts::FRAC_PI_2, 4.0, 2.0).corners();
    // Heading north: front-left is (x − 1, y + 2).
    let want = [[0.0, 4.0], [0.0, 0.0], [2.0, 0.0], [2.0, 4.0]];
    for (g, w) in c.iter().zip(want) {
        assert!(
            (g[0] - w[0]).abs() < 1e-12 && (g[1] - w[1]).abs() < 1e-12,
            "{g:?} vs {w:?}"
        );
    }
}

#[test]
fn polygon_with_hole() {
    let poly = Polygon {
        exterior: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
        holes: vec![vec![[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]]],
    };
    assert!(point_in_polygon([1.0, 1.0], &poly));
    assert!(!point_in_polygon([5.0, 5.0], &poly));
    assert!(
        point_in_polygon([10.0, 5.0], &poly),
        "edge counts as inside"
    );
    assert_eq!(point_polygon_distance([5.0, 5.5], &poly), 0.5); // to the hole's top edge
    assert_eq!(point_polygon_distance([13.0, 14.0], &poly), 5.0); // 3-4-5 to corner (10,10)
    assert_eq!(point_polygon_distance([2.0, 2.0], &poly), 0.0);
}

#[test]
fn projection_onto_l_shaped_polyline() {
    let line = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
    let p = project_onto_polyline(&line, [12.0, 5.0]).unwrap();
    assert!((p.s - 15.0).abs() < 1e-12);
    assert!(
        (p.lateral + 2.0).abs() < 1e-12,
        "east of a northbound segment is right"
    );
    assert!((p.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let q = project_onto_polyline(&line, [3.0, 1.5]).unwrap();
    assert!((q.s - 3.0).abs() < 1e-12 && (q.lateral - 1.5).abs() < 1e-12);
}

#[test]
fn bicycle_step_is_the_devkits_forward_euler_with_lags() {
    let p = VehicleParams::PACIFICA;
    let s0 = VehicleState {
        x: 1.0,
        y: 2.0,
        heading: 0.3,
        v: 5.0,
        accel: 0.5,
        steer: 0.1,
        yaw_rate: 0.2,
        ..Default::default()
    };
    let dt = 0.1;
    let s = step(
        &s0,
        Command {
            accel: 2.0,
            steer_rate: 0.4,
        },
        dt,
        &p,
    );
    // Lags: a = a0 + dt/(dt+0.2)·(a_cmd − a0); δ = δ0 + dt/(dt+0.05)·(dt·rate).
    let a = 0.5 + (1.0 / 3.0) * 1.5;
    let d = 0.1 + (2.0 / 3.0) * 0.04;
    assert!((s.accel - a).abs() < 1e-12, "{}", s.accel);
    assert!((s.steer - d).abs() < 1e-12, "{}", s.steer);
    // Position and heading from the old speed, heading and steering angle.
    assert!((s.x - (1.0 + 5.0 * 0.3f64.cos() * dt)).abs() < 1e-12);
    assert!((s.y - (2.0 + 5.0 * 0.3f64.sin() * dt)).abs() < 1e-12);
    assert!((s.heading - (0.3 + 5.0 * 0.1f64.tan() / p.wheel_base * dt)).abs() < 1e-12);
    // Speed from the lagged acceleration; yaw rate from the new speed and steering angle.
    let v = 5.0 + a * dt;
    assert!((s.v - v).abs() < 1e-12);
    let w = v * d.tan() / p.wheel_base;
    assert!((s.yaw_rate - w).abs() < 1e-12);
    assert!((s.yaw_accel - (w - 0.2) / dt).abs() < 1e-9);
}

#[test]
fn bicycle_rolls_back_as_the_devkit_does() {
    // The devkit model does not clamp the speed at zero.
    let p = VehicleParams::PACIFICA;
    let mut s = VehicleState {
        v: 0.2,
        ..Default::default()
    };
    for _ in 0..20 {
        s = step(
            &s,
            Command {
                accel: -1.0,
                steer_rate: 0.0,
            },
            0.1,
            &p,
        );
    }
    assert!(s.v < 0.0, "{}", s.v);
}

#[test]
fn steering_angle_is_clipped() {
    let p = VehicleParams::PACIFICA;
    let mut s = VehicleState::default();
    for _ in 0..50 {
        s = step(
            &s,
            Command {
                accel: 0.0,
                steer_rate: 5.0,
            },
            0.1,
            &p,
        );
    }
    assert!(
        (s.steer - p.max_steering_angle).abs() < 1e-12,
        "{}",
        s.steer
    );
}

#[test]
fn velocity_fit_recovers_constant_speed_and_circle_curvature() {
    // Poses every 0.1 s on a circle of radius 20 m at 6 m/s.
    let (r, v, dt) = (20.0, 6.0, 0.1);
    let poses: Vec<[f64; 3]> = (0..=80)
        .map(|k| {
            let th = v * k as f64 * dt / r;
            [r * th.sin(), r - r * th.cos(), th]
        })
        .collect();
    let (vel, curv) = velocity_curvature_profiles(&poses, dt, 1e-4, 1e-2).unwrap();
    assert_eq!(vel.len(), 80);
    assert_eq!(curv.len(), 80);
    // Chord length over dt is the speed the fit sees: 2r·sin(Δθ/2)/dt.
    let chord = 2.0 * r * (v * dt / r / 2.0).sin() / dt;
    for (k, x) in vel.iter().enumerate() {
        assert!((x - chord).abs() < 1e-3, "v[{k}] = {x}");
    }
    for (k, c) in curv.iter().enumerate() {
        assert!(
            (c - (v * dt / r) / (chord * dt)).abs() < 1e-3,
            "kappa[{k}] = {c}"
        );
    }
}

#[test]
fn tracker_longitudinal_is_the_one_step_lqr() {
    // Straight reference at 10 m/s, ego on it at 8 m/s: a = q·B·(v_ref − v)/(q·B² + r), B = 1 s.
    let p = VehicleParams::PACIFICA;
    let cfg = LqrConfig::default();
    let traj = Trajectory::new(
        (0..=16)
            .map(|k| {
                let t = k as f64 * 0.5;
                TrajectoryPoint {
                    t,
                    x: 10.0 * t,
                    y: 0.0,
                    heading: 0.0,
                    v: 10.0,
                }
            })
            .collect(),
    );
    let s = VehicleState {
        v: 8.0,
        ..Default::default()
    };
    let c = track(&s, &traj, &cfg, &p);
    assert!((c.accel - 10.0 * 2.0 / 11.0).abs() < 1e-6, "{}", c.accel);
    assert!(c.steer_rate.abs() < 1e-9, "{}", c.steer_rate);
    // 0.5 m left of the path: steer right.
    let s = VehicleState { y: 0.5, ..s };
    assert!(track(&s, &traj, &cfg, &p).steer_rate < 0.0);
    // Stopped ego and stopped reference: the P controller, zero steering rate.
    let still = Trajectory::new(vec![
        TrajectoryPoint::default(),
        TrajectoryPoint {
            t: 8.0,
            ..Default::default()
        },
    ]);
    let s = VehicleState {
        v: 0.1,
        y: 0.5,
        ..Default::default()
    };
    let c = track(&s, &still, &cfg, &p);
    assert!((c.accel + 0.5 * 0.1).abs() < 1e-9, "{}", c.accel);
    assert_eq!(c.steer_rate, 0.0);
}

/// Reference: 30 m straight east then a left arc of radius 40, at 8 m/s, sampled at 0.1 s.
fn reference() -> Trajectory {
    let (v, r) = (8.0, 40.0);
    let pts = (0..=200)
        .map(|k| {
            let t = k as f64 * 0.1;
            let s = v * t;
            let (x, y, h) = if s <= 30.0 {
                (s, 0.0, 0.0)
            } else {
                let a = (s - 30.0) / r;
                (30.0 + r * a.sin(), r - r * a.cos(), a)
            };
            TrajectoryPoint {
                t,
                x,
                y,
                heading: h,
                v,
            }
        })
        .collect();
    Trajectory::new(pts)
}

#[test]
fn lqr_tracks_straight_then_curve() {
    let p = VehicleParams::PACIFICA;
    let cfg = LqrConfig::default();
    let traj = reference();
    let line: Vec<[f64; 2]> = traj.points.iter().map(|q| [q.x, q.y]).collect();
    // Start 0.5 m left of the path.
    let mut s = VehicleState {
        y: 0.5,
        v: 8.0,
        ..Default::default()
    };
    let mut sq = 0.0;
    let steps = 150;
    for _ in 0..steps {
        let cmd = track(&s, &traj, &cfg, &p);
        s = step(&s, cmd, 0.1, &p);
        let e = project_onto_polyline(&line, [s.x, s.y]).unwrap().distance;
        sq += e * e;
    }
    let rms = (sq / steps as f64).sqrt();
    assert!(rms < 0.3, "lateral RMS {rms}");
    // Speed is held: 15 s at 8 m/s covers ≈ 120 m of path.
    let prog = project_onto_polyline(&line, [s.x, s.y]).unwrap().s;
    assert!((prog - 120.0).abs() < 2.0, "progress {prog}");
}

#[test]
fn trajectory_interpolates_heading_across_pi() {
    let t = Trajectory::new(vec![
        TrajectoryPoint {
            t: 0.0,
            x: 0.0,
            y: 0.0,
            heading: 3.1,
            v: 1.0,
        },
        TrajectoryPoint {
            t: 1.0,
            x: 1.0,
            y: 0.0,
            heading: -3.1,
            v: 3.0,
        },
    ]);
    let m = t.state_at(0.5).unwrap();
    assert!((m.heading.abs() - std::f64::consts::PI).abs() < 1e-12);
    assert!((m.x - 0.5).abs() < 1e-12 && (m.v - 2.0).abs() < 1e-12);
}
