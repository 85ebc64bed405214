//! lidarnav's simulated rover as ArduPilot's physics: steering and throttle PWM in, the
//! JSON state out. Pure (no sockets): [`crate::backend`] does the UDP.
//!
//! Mapping (a rover's default outputs: SERVO1 = ground steering, SERVO3 = throttle):
//! - `pwm[0]` steering: 1500 straight, 2000 full right, 1000 full left → front-wheel angle
//!   ±`max_steer_deg` (lidarnav's steer is positive to the left, so the sign flips);
//! - `pwm[2]` throttle: 1500 stop, 2000 full forward, 1000 full reverse → the speed the
//!   bicycle model goes to (±`max_speed_mps`, at `max_accel_mps2`): throttle is a speed
//!   demand, as an ESC with a speed loop gives. An ArduPilot speed controller then sees a
//!   linear plant: CRUISE_THROTTLE = 100·CRUISE_SPEED / max_speed.
//! - PWM 0 (no output yet) is neutral.
//!
//! Frames: the sim's world is ENU (x east, y north, yaw counter-clockwise from east); the
//! state is NED from home (the start pose), yaw clockwise from north, body FRD.
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::{Pose2, VehicleParams};
use lidarnav_sim::{DriveCommand, RoverState};

use crate::json::{AttitudeField, PhysicsState};

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.80665;

/// PWM of a normalised output in [-1, 1] (ArduPilot's 1000–2000 µs range).
pub fn pwm_of(norm: f64) -> u16 {
    (1500.0 + 500.0 * norm.clamp(-1.0, 1.0)).round() as u16
}

/// The normalised output of a PWM (0 = no output → 0).
pub fn norm_of(pwm: u16) -> f64 {
    if pwm == 0 {
        0.0
    } else {
        ((f64::from(pwm) - 1500.0) / 500.0).clamp(-1.0, 1.0)
    }
}

/// The simulated rover under ArduPilot's outputs.
#[derive(Clone, Debug)]
pub struct RoverPhysics {
    pub vehicle: VehicleParams,
    pub state: RoverState,
    /// Where home (NED origin) is in the sim's world.
    pub home: Pose2,
    pub time_s: f64,
}

impl RoverPhysics {
    pub fn new(vehicle: VehicleParams, start: Pose2) -> RoverPhysics {
        RoverPhysics {
            vehicle,
            state: RoverState {
                pose: start,
                speed_mps: 0.0,
                steer_rad: 0.0,
            },
            home: start,
            time_s: 0.0,
        }
    }

    /// The drive command of a steering and a throttle PWM.
    pub fn command_of(&self, steer_pwm: u16, throttle_pwm: u16) -> DriveCommand {
        DriveCommand {
            steer_rad: -norm_of(steer_pwm) * self.vehicle.max_steer_deg.to_radians(),
            speed_mps: norm_of(throttle_pwm) * self.vehicle.max_speed_mps,
        }
    }

    /// Advances by `dt` under the outputs and returns the state SITL reads.
    pub fn step(&mut self, pwm: &[u16], dt: f64) -> PhysicsState {
        let steer = pwm.first().copied().unwrap_or(0);
        let throttle = pwm.get(2).copied().unwrap_or(0);
        let cmd = self.command_of(steer, throttle);
        let v0 = self.state.speed_mps;
        let dt = if dt.is_finite() {
            dt.clamp(0.0, 0.1)
        } else {
            0.0
        };
        if dt > 0.0 {
            self.state.step(cmd, &self.vehicle, dt);
            self.time_s += dt;
        }
        let a_fwd = if dt > 0.0 {
            (self.state.speed_mps - v0) / dt
        } else {
            0.0
        };
        self.output(a_fwd)
    }

    /// The state now (forward acceleration `a_fwd`, m/s²).
    pub fn output(&self, a_fwd: f64) -> PhysicsState {
        let v = self.state.speed_mps;
        let k = self.state.steer_rad.tan() / self.vehicle.wheelbase_m;
        // yaw rate counter-clockwise (ENU) → clockwise about FRD z
        let r_frd = -v * k;
        let p = self.state.pose;
        let (dx, dy) = (p.x - self.home.x, p.y - self.home.y);
        let yaw_ned = wrap_angle(std::f64::consts::FRAC_PI_2 - p.yaw);
        PhysicsState {
            timestamp: self.time_s,
            gyro: [0.0, 0.0, r_frd],
            // specific force: forward acceleration, centripetal to the right for a right turn,
            // and the ground's reaction to gravity (up = −z in FRD)
            accel_body: [a_fwd, v * r_frd, -GRAVITY],
            position: [dy, dx, 0.0],
            velocity: [v * p.yaw.sin(), v * p.yaw.cos(), 0.0],
            attitude: AttitudeField::Euler([0.0, 0.0, yaw_ned]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_rest_level_reads_minus_g() {
        let mut ph = RoverPhysics::new(VehicleParams::default(), Pose2::new(3.0, 4.0, 0.0));
        let s = ph.step(&[1500; 16], 0.02);
        assert_eq!(s.accel_body, [0.0, 0.0, -GRAVITY]);
        assert_eq!(s.position, [0.0, 0.0, 0.0]);
        // facing east: yaw 90° clockwise from north
        assert!((s.euler()[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn full_throttle_north_moves_north_and_right_steer_turns_clockwise() {
        let v = VehicleParams::default();
        let mut ph = RoverPhysics::new(v, Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        let mut pwm = [1500u16; 16];
        pwm[2] = 2000;
        let mut s = ph.step(&pwm, 0.02);
        for _ in 0..200 {
            s = ph.step(&pwm, 0.02);
        }
        assert!((ph.state.speed_mps - v.max_speed_mps).abs() < 1e-9);
        assert!(
            s.position[0] > 5.0 && s.position[1].abs() < 1e-6,
            "{:?}",
            s.position
        );
        assert!(s.velocity[0] > 1.9);
        pwm[0] = 2000;
        for _ in 0..10 {
            s = ph.step(&pwm, 0.02);
        }
        assert!(s.gyro[2] > 0.0, "right turn is a positive FRD yaw rate");
        assert!(s.euler()[2] > 0.0, "heading turned clockwise from north");
        assert!(s.accel_body[1] > 0.0, "centripetal to the right");
        assert!(ph.state.steer_rad < 0.0, "right is negative in lidarnav");
    }

    #[test]
    fn pwm_mapping_is_symmetric_and_clamped() {
        assert_eq!(pwm_of(0.0), 1500);
        assert_eq!(pwm_of(1.0), 2000);
        assert_eq!(pwm_of(-3.0), 1000);
        assert_eq!(norm_of(0), 0.0);
        assert_eq!(norm_of(1750), 0.5);
        assert_eq!(norm_of(2200), 1.0);
    }
}
