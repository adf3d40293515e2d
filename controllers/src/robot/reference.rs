//! Reference of section V: u1d = a0 + a1 sin(ω t), u2d = b0 + b1 cos(ω t) +
//! b2 cos(2ω t) (the paper: ω = 0.1 rad/s, period 20π s), and the reference
//! trajectory (2) it generates from x_d(0).

use super::chained::{chained_rhs, Chained};
use crate::params::ParamError;

/// Sinusoidal reference inputs (the paper's names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinusoidalReference {
    /// a0 (m/s in chained units).
    pub a0: f64,
    /// a1.
    pub a1: f64,
    /// b0.
    pub b0: f64,
    /// b1.
    pub b1: f64,
    /// b2.
    pub b2: f64,
    /// ω (rad/s): 0.1 in the paper.
    pub omega_radps: f64,
}

impl SinusoidalReference {
    /// The paper's values: a0 = 0.3183, a1 = 1, b0 = b1 = 0, b2 = 0.0106, ω = 0.1.
    /// (a0 is the paper's rounding of 1/π, kept as printed.)
    #[allow(clippy::approx_constant)]
    pub fn paper() -> Self {
        SinusoidalReference {
            a0: 0.3183,
            a1: 1.0,
            b0: 0.0,
            b1: 0.0,
            b2: 0.0106,
            omega_radps: 0.1,
        }
    }

    /// Checks every coefficient is finite and ω positive.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (f, v) in [
            ("a0", self.a0),
            ("a1", self.a1),
            ("b0", self.b0),
            ("b1", self.b1),
            ("b2", self.b2),
        ] {
            ParamError::check(v.is_finite(), f, v, "must be finite")?;
        }
        ParamError::check(
            self.omega_radps.is_finite() && self.omega_radps > 0.0,
            "omega_radps",
            self.omega_radps,
            "must be a positive frequency",
        )
    }

    /// Period 2π/ω of u_d (s).
    pub fn period_s(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.omega_radps
    }

    /// u1d(t).
    pub fn u1d(&self, t_s: f64) -> f64 {
        self.a0 + self.a1 * (self.omega_radps * t_s).sin()
    }

    /// u2d(t).
    pub fn u2d(&self, t_s: f64) -> f64 {
        let w = self.omega_radps * t_s;
        self.b0 + self.b1 * w.cos() + self.b2 * (2.0 * w).cos()
    }

    /// One RK4 step of (2) from x_d(t) to x_d(t + h).
    pub fn step(&self, xd: Chained, t_s: f64, h_s: f64) -> Chained {
        let f = |x: Chained, t: f64| chained_rhs(x, self.u1d(t), self.u2d(t));
        let add = |x: Chained, k: Chained, c: f64| -> Chained {
            std::array::from_fn(|i| x[i] + c * k[i])
        };
        let k1 = f(xd, t_s);
        let k2 = f(add(xd, k1, h_s / 2.0), t_s + h_s / 2.0);
        let k3 = f(add(xd, k2, h_s / 2.0), t_s + h_s / 2.0);
        let k4 = f(add(xd, k3, h_s), t_s + h_s);
        std::array::from_fn(|i| xd[i] + h_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Section V: over [0, 20π] the reference goes from 0 to ≈ [20, 10, 0, 0].
    /// x1d and x4d have closed forms: x1d(20π) = 20π a0 = 19.999…, x4d(20π) = 0.
    #[test]
    fn one_period_moves_the_reference_as_the_paper_says() {
        let r = SinusoidalReference::paper();
        let n = 62_832;
        let h = r.period_s() / n as f64;
        let mut x = [0.0; 4];
        for k in 0..n {
            x = r.step(x, k as f64 * h, h);
        }
        assert!((x[0] - r.a0 * r.period_s()).abs() < 1e-9);
        assert!((x[0] - 20.0).abs() < 0.01);
        assert!(x[3].abs() < 1e-9);
        assert!((x[1] - 10.0).abs() < 0.5, "x2d(20π) = {}", x[1]);
        assert!(x[2].abs() < 0.05, "x3d(20π) = {}", x[2]);
    }
}
