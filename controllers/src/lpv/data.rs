//! The design data: P2 (and P1) per frequency, in the design's scaled units.
//!
//! Scaling (raw units made clarabel fail, `reference-notes.md`): P2 is divided
//! by σ_p = max_ω σ̄(P2(e^{jω})), so that the scaled plant peaks at 1 and the
//! scaled controller is K_s = σ_p K (X_s = σ_p X, Y unchanged); P1 is divided
//! by its own peak σ̄, so that the performance bound ‖W S P1‖∞ ≤ 1 reads "the
//! closed-loop disturbance response never exceeds 1/W times the open loop's
//! peak". The uncertainty channels are in linearised Hz ([`super::lft`]).

use super::{CMat, LpvError, C64};

/// One design frequency.
#[derive(Debug, Clone)]
pub struct FreqPoint {
    /// Frequency, Hz.
    pub f_hz: f64,
    /// ω = 2π f Ts, rad/sample.
    pub omega: f64,
    /// Scaled P2 (m×m).
    pub p2: CMat,
    /// Scaled P1 (m×n_d).
    pub p1: CMat,
}

/// Raw FRF data on a strictly increasing grid (physical units).
#[derive(Debug, Clone)]
pub struct DesignData {
    /// Sample time, s.
    pub ts_s: f64,
    /// Frequencies, Hz.
    pub freqs_hz: Vec<f64>,
    /// P2 per frequency (m×m, (m/s²)/N).
    pub p2: Vec<CMat>,
    /// P1 per frequency (m×n_d), same grid.
    pub p1: Vec<CMat>,
    /// σ_p: P2's scaling (see the module doc).
    pub p2_scale: f64,
    /// P1's scaling.
    pub p1_scale: f64,
}

fn sigma_max(m: &CMat) -> f64 {
    m.singular_values().iter().fold(0.0f64, |a, &b| a.max(b))
}

impl DesignData {
    /// Check and scale. `p1` may be empty: then P1 = I (the bound becomes
    /// one on the sensitivity, ‖W S‖∞ ≤ 1).
    pub fn new(
        ts_s: f64,
        freqs_hz: Vec<f64>,
        p2: Vec<CMat>,
        p1: Vec<CMat>,
    ) -> Result<Self, LpvError> {
        if freqs_hz.len() < 2 || p2.len() != freqs_hz.len() {
            return Err(LpvError::Input(format!(
                "{} frequencies and {} P2 matrices (need ≥ 2, equal)",
                freqs_hz.len(),
                p2.len()
            )));
        }
        let m = p2[0].nrows();
        if p2.iter().any(|p| p.nrows() != m || p.ncols() != m) {
            return Err(LpvError::Input(
                "P2 must be square and the same size at every frequency".into(),
            ));
        }
        if freqs_hz.windows(2).any(|w| w[1] <= w[0])
            || freqs_hz.iter().any(|f| !f.is_finite() || *f <= 0.0)
        {
            return Err(LpvError::Input(
                "frequencies must be positive and strictly increasing".into(),
            ));
        }
        if freqs_hz[freqs_hz.len() - 1] >= 0.5 / ts_s {
            return Err(LpvError::Input("frequencies must lie below Nyquist".into()));
        }
        let p1 = if p1.is_empty() {
            vec![CMat::identity(m, m); freqs_hz.len()]
        } else {
            p1
        };
        if p1.len() != freqs_hz.len() || p1.iter().any(|p| p.nrows() != m) {
            return Err(LpvError::Input(
                "P1 must have one m-row matrix per frequency".into(),
            ));
        }
        let p2_scale = p2.iter().map(sigma_max).fold(0.0f64, f64::max);
        let p1_scale = p1.iter().map(sigma_max).fold(0.0f64, f64::max);
        if !(p2_scale.is_finite() && p2_scale > 0.0 && p1_scale.is_finite() && p1_scale > 0.0) {
            return Err(LpvError::Input(
                "P2 and P1 must be finite and not all zero".into(),
            ));
        }
        Ok(DesignData {
            ts_s,
            freqs_hz,
            p2,
            p1,
            p2_scale,
            p1_scale,
        })
    }

    /// Plant size m.
    pub fn m(&self) -> usize {
        self.p2[0].nrows()
    }

    /// Frequency range of the data, Hz.
    pub fn range_hz(&self) -> (f64, f64) {
        (self.freqs_hz[0], self.freqs_hz[self.freqs_hz.len() - 1])
    }

    /// The scaled data at `f_hz`: exact at a data frequency, else linear
    /// interpolation of P·e^{jω} (the one-sample bus delay taken out, so
    /// that the phase is smooth between lines). Clamped to the data range.
    pub fn at(&self, f_hz: f64) -> FreqPoint {
        let f = &self.freqs_hz;
        let fc = f_hz.clamp(f[0], f[f.len() - 1]);
        let k = f.partition_point(|&x| x <= fc).clamp(1, f.len() - 1);
        let (f0, f1) = (f[k - 1], f[k]);
        let a = ((fc - f0) / (f1 - f0)).clamp(0.0, 1.0);
        let om = |x: f64| 2.0 * std::f64::consts::PI * x * self.ts_s;
        let omega = om(fc);
        let interp = |m: &[CMat], s: f64| -> CMat {
            if a == 0.0 {
                return &m[k - 1] / C64::new(s, 0.0);
            }
            if a == 1.0 {
                return &m[k] / C64::new(s, 0.0);
            }
            let e0 = C64::from_polar(1.0, om(f0));
            let e1 = C64::from_polar(1.0, om(f1));
            let back = C64::from_polar(1.0, -omega);
            (&m[k - 1] * (e0 * (1.0 - a)) + &m[k] * (e1 * a)) * (back / s)
        };
        FreqPoint {
            f_hz: fc,
            omega,
            p2: interp(&self.p2, self.p2_scale),
            p1: interp(&self.p1, self.p1_scale),
        }
    }

    /// The line spacing at the data's two ends, Hz (the wider of the two):
    /// how far the data may be held past its edge lines to close a Nyquist
    /// contour ([`super::NyquistConfig::edge_hold_hz`]).
    pub fn edge_spacing_hz(&self) -> f64 {
        let f = &self.freqs_hz;
        match f.len() {
            0 | 1 => 0.0,
            n => (f[1] - f[0]).max(f[n - 1] - f[n - 2]),
        }
    }

    /// The Nyquist count's settings for these data: the ends closed with the
    /// edge lines held ([`super::nyquist`]).
    pub fn nyquist_config(&self) -> super::NyquistConfig {
        super::NyquistConfig {
            edge_hold_hz: self.edge_spacing_hz(),
            ..super::NyquistConfig::default()
        }
    }

    /// [`Self::at`] on a list of frequencies.
    pub fn points(&self, freqs_hz: &[f64]) -> Vec<FreqPoint> {
        freqs_hz.iter().map(|&f| self.at(f)).collect()
    }

    /// Local maxima of σ̄(P2) on the data grid (candidate lightly damped modes), Hz,
    /// strongest first, at most `max`.
    pub fn peaks_hz(&self, max: usize) -> Vec<f64> {
        let s: Vec<f64> = self.p2.iter().map(sigma_max).collect();
        let mut pk: Vec<(f64, f64)> = (1..s.len() - 1)
            .filter(|&i| s[i] > s[i - 1] && s[i] >= s[i + 1])
            .map(|i| (s[i], self.freqs_hz[i]))
            .collect();
        pk.sort_by(|a, b| b.0.total_cmp(&a.0));
        pk.into_iter().take(max).map(|p| p.1).collect()
    }
}
