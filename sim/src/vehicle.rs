//! Ego vehicle parameters (Chrysler Pacifica, nuplan-format §1.5) and a kinematic bicycle
//! model with the rear axle as reference point.
//!
//! Integration holds acceleration and steering angle constant over a step and moves along the
//! exact arc of constant curvature `tan(δ)/L`, so a constant steering angle traces a true circle
//! (the devkit uses forward Euler; at 0.1 s the two differ by millimetres).

use crate::geometry::OrientedBox;

/// Ego geometry and actuator limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Box width.
    pub width: f64,
    /// Rear axle to front bumper.
    pub front_length: f64,
    /// Rear axle to rear bumper.
    pub rear_length: f64,
    /// Wheel base.
    pub wheel_base: f64,
    /// Rear axle to box centre along the heading.
    pub rear_axle_to_center: f64,
    /// Largest steering angle magnitude, rad (devkit: π/3).
    pub max_steering_angle: f64,
    /// Largest steering rate magnitude, rad/s.
    pub max_steering_rate: f64,
    /// Largest forward acceleration, m/s².
    pub max_accel: f64,
    /// Largest deceleration magnitude, m/s².
    pub max_decel: f64,
}

impl VehicleParams {
    /// The nuPlan ego (Chrysler Pacifica) with moderate actuator limits.
    pub const PACIFICA: VehicleParams = VehicleParams {
        width: 2.297,
        front_length: 4.049,
        rear_length: 1.127,
        wheel_base: 3.089,
        rear_axle_to_center: 1.461,
        max_steering_angle: std::f64::consts::FRAC_PI_3,
        max_steering_rate: 1.0,
        max_accel: 3.0,
        max_decel: 6.0,
    };

    /// Full box length.
    pub fn length(&self) -> f64 {
        self.front_length + self.rear_length
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self::PACIFICA
    }
}

/// Ego state at the rear axle (UTM frame) plus the inputs last applied.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VehicleState {
    /// Time, seconds (scenario clock).
    pub t: f64,
    /// Rear-axle x.
    pub x: f64,
    /// Rear-axle y.
    pub y: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Longitudinal speed at the rear axle (≥ 0).
    pub v: f64,
    /// Longitudinal acceleration applied over the last step.
    pub accel: f64,
    /// Steering angle.
    pub steer: f64,
    /// Yaw rate over the last step.
    pub yaw_rate: f64,
    /// Yaw acceleration over the last step.
    pub yaw_accel: f64,
}

impl VehicleState {
    /// Box centre (rear axle + `rear_axle_to_center` along the heading).
    pub fn center(&self, p: &VehicleParams) -> [f64; 2] {
        [
            self.x + p.rear_axle_to_center * self.heading.cos(),
            self.y + p.rear_axle_to_center * self.heading.sin(),
        ]
    }

    /// The ego footprint.
    pub fn footprint(&self, p: &VehicleParams) -> OrientedBox {
        let [x, y] = self.center(p);
        OrientedBox {
            x,
            y,
            heading: self.heading,
            length: p.length(),
            width: p.width,
        }
    }

    /// Speed of the box centre (rigid body: rear speed plus yaw-rate lever arm).
    pub fn center_speed(&self, p: &VehicleParams) -> f64 {
        self.v.hypot(self.yaw_rate * p.rear_axle_to_center)
    }

    /// Body-frame (longitudinal, lateral) acceleration of the box centre, rigid body with the
    /// rear axle sliding-free: `a − ω²d`, `vω + αd`.
    pub fn center_accel(&self, p: &VehicleParams) -> [f64; 2] {
        let d = p.rear_axle_to_center;
        [
            self.accel - self.yaw_rate * self.yaw_rate * d,
            self.v * self.yaw_rate + self.yaw_accel * d,
        ]
    }
}

/// One control input: acceleration and steering-angle command held over a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Command {
    /// Longitudinal acceleration, m/s².
    pub accel: f64,
    /// Target steering angle, rad (rate-limited by the model).
    pub steer: f64,
}

/// Propagates `s` by `dt` seconds under `cmd`, applying the limits in `p`.
///
/// The speed never goes negative: braking through zero stops the vehicle within the step.
pub fn step(s: &VehicleState, cmd: Command, dt: f64, p: &VehicleParams) -> VehicleState {
    let accel = cmd.accel.clamp(-p.max_decel, p.max_accel);
    let dmax = p.max_steering_rate * dt;
    let steer = (s.steer + (cmd.steer - s.steer).clamp(-dmax, dmax))
        .clamp(-p.max_steering_angle, p.max_steering_angle);
    let v1_raw = s.v + accel * dt;
    let (dist, v1, applied) = if v1_raw >= 0.0 {
        (s.v * dt + 0.5 * accel * dt * dt, v1_raw, accel)
    } else {
        // Stops inside the step; report the acceleration that brings v to 0 over dt.
        let d = if accel < 0.0 {
            s.v * s.v / (2.0 * -accel)
        } else {
            0.0
        };
        (d, 0.0, -s.v / dt)
    };
    let kappa = steer.tan() / p.wheel_base;
    let dh = kappa * dist;
    let (dx, dy) = if dh.abs() < 1e-9 {
        let hm = s.heading + 0.5 * dh;
        (dist * hm.cos(), dist * hm.sin())
    } else {
        let r = 1.0 / kappa;
        (
            r * ((s.heading + dh).sin() - s.heading.sin()),
            -r * ((s.heading + dh).cos() - s.heading.cos()),
        )
    };
    let yaw_rate = dh / dt;
    VehicleState {
        t: s.t + dt,
        x: s.x + dx,
        y: s.y + dy,
        heading: crate::geometry::wrap_angle(s.heading + dh),
        v: v1,
        accel: applied,
        steer,
        yaw_rate,
        yaw_accel: (yaw_rate - s.yaw_rate) / dt,
    }
}
