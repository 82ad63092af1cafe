//! Ego vehicle parameters (Chrysler Pacifica, nuplan-format §1.5) and the devkit's
//! `KinematicBicycleModel` with the rear axle as reference point.
//!
//! [`step`] reproduces the devkit's `propagate_state` as it is, quirks included:
//! - the commanded acceleration and steering angle pass first-order lags (time constants
//!   0.2 s and 0.05 s, discretised as `dt / (dt + τ)`), the steering target being
//!   `δ + dt·δ̇_cmd`;
//! - forward Euler on the *old* state: position from the old speed and heading, and the yaw
//!   rate from the old steering angle (the lagged steering only takes effect next step);
//! - the speed is not clamped at zero (a braking ego can roll backwards) and there are no
//!   acceleration or steering-rate limits, only the steering-angle clip at ±π/3;
//! - the stored yaw rate is recomputed from the new speed and steering angle, the yaw
//!   acceleration as its difference to the previous state's yaw rate over `dt`;
//! - heading wrapped to [−π, π) (`principal_value`).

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
    /// Time constant of the acceleration's first-order lag, s (devkit: 0.2).
    pub accel_time_constant: f64,
    /// Time constant of the steering angle's first-order lag, s (devkit: 0.05).
    pub steering_time_constant: f64,
}

impl VehicleParams {
    /// The nuPlan ego (Chrysler Pacifica, the devkit's `get_pacifica_parameters`) with the
    /// devkit `KinematicBicycleModel`'s default lags.
    pub const PACIFICA: VehicleParams = VehicleParams {
        width: 2.297,
        front_length: 4.049,
        rear_length: 1.127,
        wheel_base: 3.089,
        rear_axle_to_center: 1.461,
        max_steering_angle: std::f64::consts::FRAC_PI_3,
        accel_time_constant: 0.2,
        steering_time_constant: 0.05,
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
    /// Longitudinal speed at the rear axle (negative when the devkit model rolls back).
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

/// One control input, the devkit tracker's ideal dynamic state: acceleration and steering
/// rate, held over a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Command {
    /// Longitudinal rear-axle acceleration, m/s².
    pub accel: f64,
    /// Steering-angle rate, rad/s.
    pub steer_rate: f64,
}

/// Angle wrapped to [−π, π), the devkit's `principal_value`.
pub fn principal_value(a: f64) -> f64 {
    let pi = std::f64::consts::PI;
    (a + pi).rem_euclid(std::f64::consts::TAU) - pi
}

/// Propagates `s` by `dt` seconds under `cmd` as the devkit's `KinematicBicycleModel` does
/// (see the module comment for its quirks, which are reproduced on purpose).
pub fn step(s: &VehicleState, cmd: Command, dt: f64, p: &VehicleParams) -> VehicleState {
    // `_update_commands`: first-order lags on acceleration and steering angle.
    let accel = dt / (dt + p.accel_time_constant) * (cmd.accel - s.accel) + s.accel;
    let ideal_steer = dt * cmd.steer_rate + s.steer;
    let lagged_steer = dt / (dt + p.steering_time_constant) * (ideal_steer - s.steer) + s.steer;
    let steer_rate = (lagged_steer - s.steer) / dt;
    // `get_state_dot` on the propagating state, which still holds the old steering angle.
    let yaw_dot = s.v * s.steer.tan() / p.wheel_base;
    let v = s.v + accel * dt;
    let steer = (s.steer + steer_rate * dt).clamp(-p.max_steering_angle, p.max_steering_angle);
    let yaw_rate = v * steer.tan() / p.wheel_base;
    VehicleState {
        t: s.t + dt,
        x: s.x + s.v * s.heading.cos() * dt,
        y: s.y + s.v * s.heading.sin() * dt,
        heading: principal_value(s.heading + yaw_dot * dt),
        v,
        accel,
        steer,
        yaw_rate,
        yaw_accel: (yaw_rate - s.yaw_rate) / dt,
    }
}
