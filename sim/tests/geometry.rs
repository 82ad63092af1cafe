//! Geometry, bicycle model and LQR tracker checks against hand-derived values.
#![allow(clippy::needless_range_loop)] // dense matrix algebra in the reference solver

use carp_ingest::map::Polygon;
use carp_sim::controller::{LqrConfig, lqr_gain_1, lqr_gain_3, track};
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
fn bicycle_constant_steer_is_a_circle() {
    let p = VehicleParams::PACIFICA;
    let delta: f64 = 0.2;
    let v = 5.0;
    let r = p.wheel_base / delta.tan(); // 15.238 m
    let mut s = VehicleState {
        v,
        steer: delta,
        ..Default::default()
    };
    for _ in 0..100 {
        s = step(
            &s,
            Command {
                accel: 0.0,
                steer: delta,
            },
            0.1,
            &p,
        );
    }
    let th = v * 10.0 / r;
    assert!(
        (s.x - r * th.sin()).abs() < 1e-9,
        "{} vs {}",
        s.x,
        r * th.sin()
    );
    assert!((s.y - r * (1.0 - th.cos())).abs() < 1e-9);
    assert!((s.yaw_rate - v / r).abs() < 1e-9);
}

#[test]
fn bicycle_brakes_to_a_stop_without_reversing() {
    let p = VehicleParams::PACIFICA;
    let mut s = VehicleState {
        v: 2.0,
        ..Default::default()
    };
    for _ in 0..10 {
        s = step(
            &s,
            Command {
                accel: -4.0,
                steer: 0.0,
            },
            0.1,
            &p,
        );
    }
    // Stops after 0.5 s having covered v²/(2a) = 0.5 m.
    assert!((s.x - 0.5).abs() < 1e-12, "{}", s.x);
    assert_eq!(s.v, 0.0);
}

#[test]
fn steering_rate_is_limited() {
    let p = VehicleParams::PACIFICA;
    let s = step(
        &VehicleState::default(),
        Command {
            accel: 0.0,
            steer: 0.5,
        },
        0.1,
        &p,
    );
    assert!((s.steer - p.max_steering_rate * 0.1).abs() < 1e-12);
}

#[test]
fn scalar_riccati_one_step() {
    // K = bq/(r + b²q) = 0.1·10/(1 + 0.01·10) = 1/1.1.
    assert!((lqr_gain_1(1, 0.1, 10.0, 1.0) - 1.0 / 1.1).abs() < 1e-12);
}

/// Solves a small dense system by Gaussian elimination (test-only second method).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        x[r] = (b[r] - (r + 1..n).map(|k| a[r][k] * x[k]).sum::<f64>()) / a[r][r];
    }
    x
}

#[test]
fn riccati_gain_matches_batch_least_squares() {
    // Lateral model at v = 8 m/s, dt = 0.1, L = 3.089; horizon 10.
    let (v, dt, l, n) = (8.0, 0.1, 3.089, 10usize);
    let a = [[1.0, v * dt, 0.0], [0.0, 1.0, v * dt / l], [0.0, 0.0, 1.0]];
    let b = [0.0, 0.0, dt];
    let q = [1.0, 10.0, 0.5];
    let r = 1.0;
    let k = lqr_gain_3(&vec![a; n], b, q, r);
    // Batch: x_k = A^k x0 + Σ_{j<k} A^{k−1−j} B u_j; minimise Σ_{k=1..N} x_kᵀQx_k + r Σ u_j².
    let mv = |m: &[[f64; 3]; 3], x: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|j| m[i][j] * x[j]).sum())
    };
    let x0 = [0.7, -0.2, 0.05];
    // Free response and input responses.
    let mut free = vec![x0];
    for _ in 0..n {
        let last = *free.last().unwrap();
        free.push(mv(&a, last));
    }
    // g[k][j] = response of x_k to a unit u_j.
    let mut g = vec![vec![[0.0; 3]; n]; n + 1];
    for j in 0..n {
        let mut x = b;
        for kk in j + 1..=n {
            g[kk][j] = x;
            x = mv(&a, x);
        }
    }
    let mut h = vec![vec![0.0; n]; n];
    let mut f = vec![0.0; n];
    for i in 0..n {
        h[i][i] += r;
        for kk in 1..=n {
            for d in 0..3 {
                f[i] -= q[d] * g[kk][i][d] * free[kk][d];
                for j in 0..n {
                    h[i][j] += q[d] * g[kk][i][d] * g[kk][j][d];
                }
            }
        }
    }
    let u = solve(h, f);
    let u0_riccati = -(k[0] * x0[0] + k[1] * x0[1] + k[2] * x0[2]);
    assert!(
        (u[0] - u0_riccati).abs() < 1e-9,
        "{} vs {}",
        u[0],
        u0_riccati
    );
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
