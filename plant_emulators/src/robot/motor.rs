//! A robot drive: a velocity loop seen from outside as a first-order lag
//! from the rate command to the rate, ω̇ = (ω_cmd − ω)/τ, with the
//! acceleration bounded by the motor's torque limit (|ω̇| ≤ `accel_max_radps2`)
//! and the command clamped to `rate_max_radps`; and an incremental encoder
//! (`counts_per_rev`) on the shaft, reported as a wrapping i32 count.

use serde::Deserialize;

use crate::params::{positive, ParamError};

/// One drive's parameters (`[emulator.drive]`, `[emulator.steer]`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    /// Velocity-loop time constant τ (s).
    pub tau_s: f64,
    /// Rate limit (rad/s).
    pub rate_max_radps: f64,
    /// Acceleration limit from the torque limit (rad/s²).
    pub accel_max_radps2: f64,
    /// Encoder counts per revolution (of the wheel, or of the steering axis).
    pub counts_per_rev: f64,
}

impl MotorParams {
    /// Checks every field; `prefix` names the table.
    pub fn validate(&self, prefix: [&'static str; 4]) -> Result<(), ParamError> {
        positive(prefix[0], self.tau_s)?;
        positive(prefix[1], self.rate_max_radps)?;
        positive(prefix[2], self.accel_max_radps2)?;
        positive(prefix[3], self.counts_per_rev)
    }
}

/// A drive's state.
#[derive(Debug, Clone)]
pub struct Motor {
    p: MotorParams,
    cmd_radps: f64,
    rate_radps: f64,
    angle_rad: f64,
    at_limit: bool,
}

impl Motor {
    /// At rest, angle 0.
    pub fn new(p: MotorParams) -> Self {
        Motor {
            p,
            cmd_radps: 0.0,
            rate_radps: 0.0,
            angle_rad: 0.0,
            at_limit: false,
        }
    }

    /// Sets the rate command (clamped to the rate limit; non-finite → 0).
    pub fn set_command(&mut self, cmd_radps: f64) {
        let c = if cmd_radps.is_finite() {
            cmd_radps
        } else {
            0.0
        };
        self.cmd_radps = c.clamp(-self.p.rate_max_radps, self.p.rate_max_radps);
    }

    /// Advances by `h_s` (exact lag when the torque limit is inactive).
    pub fn step(&mut self, h_s: f64) {
        let a = (-h_s / self.p.tau_s).exp();
        let target = a * self.rate_radps + (1.0 - a) * self.cmd_radps;
        let dmax = self.p.accel_max_radps2 * h_s;
        let d = target - self.rate_radps;
        let limited = d.abs() > dmax;
        let next = self.rate_radps + d.clamp(-dmax, dmax);
        self.at_limit = limited || self.cmd_radps.abs() >= self.p.rate_max_radps;
        self.angle_rad += 0.5 * (self.rate_radps + next) * h_s;
        self.rate_radps = next;
    }

    /// Rate (rad/s).
    pub fn rate_radps(&self) -> f64 {
        self.rate_radps
    }

    /// Shaft angle (rad).
    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }

    /// Torque or rate limit active at the last step.
    pub fn at_limit(&self) -> bool {
        self.at_limit
    }

    /// Encoder count (floor of angle × cpr / 2π), wrapped to i32.
    pub fn counts(&self) -> i32 {
        let c = (self.angle_rad * self.p.counts_per_rev / std::f64::consts::TAU).floor();
        (c.rem_euclid(4_294_967_296.0) as u64 as u32) as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_reaches_63_percent_in_one_time_constant_and_encoder_counts() {
        let p = MotorParams {
            tau_s: 0.02,
            rate_max_radps: 50.0,
            accel_max_radps2: 1e6,
            counts_per_rev: 4096.0,
        };
        let mut m = Motor::new(p);
        m.set_command(10.0);
        for _ in 0..200 {
            m.step(1e-4);
        }
        let want = 10.0 * (1.0 - (-1.0f64).exp());
        assert!((m.rate_radps() - want).abs() < 1e-9, "{}", m.rate_radps());
        // Angle = ∫ rate = 10 (t − τ(1 − e^{−t/τ})) at t = τ.
        let ang = 10.0 * (0.02 - 0.02 * (1.0 - (-1.0f64).exp()));
        assert!((m.angle_rad() - ang).abs() < 1e-6);
        assert_eq!(
            m.counts(),
            (ang * 4096.0 / std::f64::consts::TAU).floor() as i32
        );
    }

    #[test]
    fn torque_limit_bounds_the_acceleration() {
        let p = MotorParams {
            tau_s: 0.001,
            rate_max_radps: 50.0,
            accel_max_radps2: 100.0,
            counts_per_rev: 1.0,
        };
        let mut m = Motor::new(p);
        m.set_command(80.0);
        for _ in 0..1000 {
            m.step(1e-4);
        }
        assert!((m.rate_radps() - 10.0).abs() < 1e-9);
        assert!(m.at_limit());
    }
}
