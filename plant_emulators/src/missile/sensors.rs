//! The missile's inertial unit (normal acceleration ahead of the c.g., pitch
//! rate) and air-data computer (Mach, dynamic pressure).
//!
//! Each channel: truth → first-order low-pass at `bandwidth_hz` (exact
//! discretisation at the physics step h: y ← y + (1 − e^{−2π f_c h})(x − y))
//! → sampled on SYNC → + bias → + white noise → clip to ±range (sets the
//! saturation flag). Noise: a one-sided density n band-limited to the output
//! rate's Nyquist band gives σ = n √(f_s/2) per sample (as the fin-rig
//! accelerometer, [`crate::accelerometer`]). ChaCha8 seeded from the scenario
//! seed: runs are reproducible.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

use crate::params::{finite, non_negative, positive, ParamError};

/// The inertial unit (`[emulator.imu]`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuParams {
    /// Accelerometer position ahead of the c.g., m (0.5 in MathWorks' data).
    pub x_a_m: f64,
    /// Bandwidth of both channels, Hz.
    pub bandwidth_hz: f64,
    /// Normal-acceleration noise density, g/√Hz.
    pub accel_noise_g_rthz: f64,
    /// Normal-acceleration bias, g.
    pub accel_bias_g: f64,
    /// Normal-acceleration full scale, g (inside the DBC's ±49.15).
    pub accel_range_g: f64,
    /// Pitch-rate noise density, (rad/s)/√Hz.
    pub rate_noise_radps_rthz: f64,
    /// Pitch-rate bias, rad/s.
    pub rate_bias_radps: f64,
    /// Pitch-rate full scale, rad/s (inside the DBC's ±16.38).
    pub rate_range_radps: f64,
}

impl Default for ImuParams {
    fn default() -> Self {
        ImuParams {
            x_a_m: 0.5,
            bandwidth_hz: 200.0,
            accel_noise_g_rthz: 1e-4,
            accel_bias_g: 0.0,
            accel_range_g: 40.0,
            rate_noise_radps_rthz: 1e-4,
            rate_bias_radps: 0.0,
            rate_range_radps: 10.0,
        }
    }
}

impl ImuParams {
    /// Check every field; names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        finite("imu.x_a_m", self.x_a_m)?;
        positive("imu.bandwidth_hz", self.bandwidth_hz)?;
        non_negative("imu.accel_noise_g_rthz", self.accel_noise_g_rthz)?;
        finite("imu.accel_bias_g", self.accel_bias_g)?;
        positive("imu.accel_range_g", self.accel_range_g)?;
        ParamError::check(
            self.accel_range_g <= 49.0,
            "imu.accel_range_g",
            self.accel_range_g,
            "must fit the DBC's MISSILE_IMU range (49.15 g)",
        )?;
        non_negative("imu.rate_noise_radps_rthz", self.rate_noise_radps_rthz)?;
        finite("imu.rate_bias_radps", self.rate_bias_radps)?;
        positive("imu.rate_range_radps", self.rate_range_radps)?;
        ParamError::check(
            self.rate_range_radps <= 16.0,
            "imu.rate_range_radps",
            self.rate_range_radps,
            "must fit the DBC's MISSILE_IMU range (16.38 rad/s)",
        )
    }
}

/// The air-data computer (`[emulator.air_data]`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AirDataParams {
    /// Bandwidth of both channels, Hz.
    pub bandwidth_hz: f64,
    /// Mach noise density, 1/√Hz.
    pub mach_noise_rthz: f64,
    /// Mach bias.
    pub mach_bias: f64,
}

impl Default for AirDataParams {
    fn default() -> Self {
        AirDataParams {
            bandwidth_hz: 20.0,
            mach_noise_rthz: 1e-4,
            mach_bias: 0.0,
        }
    }
}

impl AirDataParams {
    /// Check every field; names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("air_data.bandwidth_hz", self.bandwidth_hz)?;
        non_negative("air_data.mach_noise_rthz", self.mach_noise_rthz)?;
        finite("air_data.mach_bias", self.mach_bias)
    }
}

/// One sensor channel (see the module doc).
#[derive(Debug, Clone)]
pub struct Channel {
    k: f64,
    y: f64,
    bias: f64,
    sigma: f64,
    range: f64,
}

impl Channel {
    /// Filter at `bandwidth_hz` stepped every `step_s`; noise density
    /// `density` sampled at `sample_hz`; ±`range` (∞ for none).
    pub fn new(
        bandwidth_hz: f64,
        step_s: f64,
        density: f64,
        sample_hz: f64,
        bias: f64,
        range: f64,
    ) -> Self {
        Channel {
            k: 1.0 - (-2.0 * std::f64::consts::PI * bandwidth_hz * step_s).exp(),
            y: 0.0,
            bias,
            sigma: density * (0.5 * sample_hz).sqrt(),
            range,
        }
    }
    /// Start settled at `x`.
    pub fn settle(&mut self, x: f64) {
        self.y = x;
    }
    /// One physics step with truth `x`.
    pub fn step(&mut self, x: f64) {
        self.y += self.k * (x - self.y);
    }
    /// The filtered truth (no bias, noise or clipping).
    pub fn filtered(&self) -> f64 {
        self.y
    }
    /// Noise σ per sample.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
    /// A sample: (value, saturated).
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> (f64, bool) {
        let n: f64 = if self.sigma > 0.0 {
            StandardNormal.sample(rng)
        } else {
            0.0
        };
        let v = self.y + self.bias + self.sigma * n;
        if v.abs() > self.range {
            (self.range.copysign(v), true)
        } else {
            (v, false)
        }
    }
}

/// A seeded generator for a sensor's noise.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_step_reaches_63_percent_at_tau() {
        let h = 5e-5;
        let mut c = Channel::new(20.0, h, 0.0, 1000.0, 0.0, f64::INFINITY);
        let tau = 1.0 / (2.0 * std::f64::consts::PI * 20.0);
        for _ in 0..((tau / h).round() as usize) {
            c.step(1.0);
        }
        let want = 1.0 - (-1.0f64).exp();
        assert!((c.filtered() - want).abs() < 2e-3, "{}", c.filtered());
    }

    #[test]
    fn noise_sigma_and_saturation() {
        let c = Channel::new(20.0, 5e-5, 1e-3, 1000.0, 0.0, 0.05);
        let mut r = rng(7);
        let n = 20_000;
        let mut s2 = 0.0;
        let mut sat = 0;
        for _ in 0..n {
            let (v, s) = c.sample(&mut r);
            s2 += v * v;
            sat += usize::from(s);
        }
        let sigma = (s2 / n as f64).sqrt();
        let want = 1e-3 * 500f64.sqrt();
        assert!((sigma - want).abs() < 0.03 * want, "{sigma} vs {want}");
        assert!(sat > 0, "3σ ≈ 0.067 > 0.05 range: some samples clip");
    }
}
