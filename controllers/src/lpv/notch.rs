//! The time-varying filter N(z, θ) = 1/(1 + βθz⁻¹ + β²z⁻²) (eq. 10),
//! θ = −2 cos(2π ρ Ts), and the scaling of δθ into "linearised Hz".

use super::C64;

/// N's parameters: β, the centre ρ̄ and the sample time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Notch {
    /// Damping factor β of eq. (10), 0 < β < 1.
    pub beta: f64,
    /// Centre frequency ρ̄, Hz.
    pub rho_bar_hz: f64,
    /// Sample time Ts, s.
    pub ts_s: f64,
}

impl Notch {
    /// θ(ρ) = −2 cos(2π ρ Ts) (section III-B).
    pub fn theta(&self, rho_hz: f64) -> f64 {
        -2.0 * (2.0 * std::f64::consts::PI * rho_hz * self.ts_s).cos()
    }

    /// θ̄ = θ(ρ̄).
    pub fn theta_bar(&self) -> f64 {
        self.theta(self.rho_bar_hz)
    }

    /// c = dθ/dρ at ρ̄ (1/Hz): δθ = c·δρ in linearised Hz. All uncertainty
    /// bounds η, ζ of the design are in these units (Hz).
    pub fn c_per_hz(&self) -> f64 {
        let w = 2.0 * std::f64::consts::PI * self.rho_bar_hz * self.ts_s;
        4.0 * std::f64::consts::PI * self.ts_s * w.sin()
    }

    /// ρ(θ) = arccos(−θ/2)/(2π Ts), Hz (θ clamped to [−2, 2]).
    pub fn rho_hz(&self, theta: f64) -> f64 {
        (-theta / 2.0).clamp(-1.0, 1.0).acos() / (2.0 * std::f64::consts::PI * self.ts_s)
    }

    /// The exact frequency interval [ρ_min, ρ_max] (Hz) of |δθ| ≤ c·η, η in
    /// linearised Hz (not symmetric in Hz: θ is not linear in ρ).
    pub fn rho_interval_hz(&self, eta_hz: f64) -> [f64; 2] {
        let tb = self.theta_bar();
        let d = self.c_per_hz() * eta_hz;
        let a = self.rho_hz(tb - d);
        let b = self.rho_hz(tb + d);
        [a.min(b), a.max(b)]
    }

    /// N(z, θ) at z = e^{jω} (ω rad/sample).
    pub fn n_at(&self, omega: f64, theta: f64) -> C64 {
        let zi = C64::from_polar(1.0, -omega);
        C64::new(1.0, 0.0)
            / (C64::new(1.0, 0.0) + zi * (self.beta * theta) + zi * zi * (self.beta * self.beta))
    }

    /// N̄ = N(z, θ̄).
    pub fn n_bar_at(&self, omega: f64) -> C64 {
        self.n_at(omega, self.theta_bar())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn c_matches_finite_difference_and_interval_contains_centre() {
        let n = Notch {
            beta: 0.997,
            rho_bar_hz: 60.0,
            ts_s: 1e-3,
        };
        let h = 1e-5;
        let fd = (n.theta(60.0 + h) - n.theta(60.0 - h)) / (2.0 * h);
        assert!((fd - n.c_per_hz()).abs() < 1e-6 * fd.abs());
        // The notes' value: 4.63e-3 per Hz at 60 Hz.
        assert!((n.c_per_hz() - 4.63e-3).abs() < 1e-5);
        let [lo, hi] = n.rho_interval_hz(10.0);
        assert!(lo < 60.0 && hi > 60.0);
        assert!((n.rho_hz(n.theta(42.0)) - 42.0).abs() < 1e-9);
        // Peak of |N̄| at ρ̄ (the inverted notch).
        let w = |f: f64| 2.0 * std::f64::consts::PI * f * 1e-3;
        assert!(n.n_bar_at(w(60.0)).norm() > 10.0 * n.n_bar_at(w(55.0)).norm());
    }
}
