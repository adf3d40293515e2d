//! The inertial shaker on the base: a force along x (or `direction`),
//! `F(t) = A sin φ(t)` for t ≥ `start_s` (0 before), with `φ̇ = 2π ρ(t)` and
//! φ(start_s) = 0, ρ(t) (Hz) following a programmable profile:
//!
//! - `constant`: ρ = `frequency_hz`;
//! - `ramp`: ρ = `f0_hz` until `t0_s`, linear to `f1_hz` over `duration_s`, then `f1_hz`;
//! - `staircase`: ρ = `f0_hz` + k·`step_hz` on [start + k·`dwell_s`, start + (k+1)·`dwell_s`),
//!   up to `f_end_hz` (the paper's Fig. 8 test: 35 → 85 Hz, +1 Hz every 2 s);
//! - `steps`: explicit `[t_s, f_hz]` pairs (ρ = the last pair with t_s ≤ t; the first before).
//!
//! Every profile is stored as pieces of linearly varying frequency, so the
//! phase is evaluated in closed form (no drift):
//! `φ(t) = φ_k + 2π (f_k τ + ½ ḟ_k τ²)`, τ = t − t_k on piece k.

use serde::{Deserialize, Serialize};

use crate::params::{non_negative, positive, ParamError};

/// The frequency profile ρ(t) (times in s since the emulator started).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShakerProfile {
    /// Constant frequency.
    Constant {
        /// ρ, Hz.
        frequency_hz: f64,
    },
    /// Linear ramp.
    Ramp {
        /// Start frequency, Hz.
        f0_hz: f64,
        /// End frequency, Hz.
        f1_hz: f64,
        /// Ramp start, s.
        t0_s: f64,
        /// Ramp length, s.
        duration_s: f64,
    },
    /// Equal steps at equal dwell times from the shaker's start.
    Staircase {
        /// First frequency, Hz.
        f0_hz: f64,
        /// Step, Hz (may be negative).
        step_hz: f64,
        /// Time on each step, s.
        dwell_s: f64,
        /// Last frequency, Hz (held).
        f_end_hz: f64,
    },
    /// Explicit steps `[t_s, f_hz]`, in time order.
    Steps {
        /// The steps.
        steps: Vec<[f64; 2]>,
    },
}

/// The `[emulator.shaker]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ShakerParams {
    /// Force amplitude A, N (0 switches the shaker off).
    pub amplitude_n: f64,
    /// Switch-on time, s.
    #[serde(default)]
    pub start_s: f64,
    /// ρ(t).
    pub profile: ShakerProfile,
    /// Direction of the force on the base (base axes; normalised; default
    /// [1, 0, 0], along x). An oblique mount puts the disturbance on every
    /// axis, as the paper's hardware evidently had it (Table I attenuates y
    /// and z): the MIVIDA LPV scenarios use one.
    #[serde(default = "x_axis")]
    pub direction: [f64; 3],
}

fn x_axis() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

impl ShakerParams {
    /// The force direction, normalised (`None` when zero or not finite).
    pub fn unit_direction(&self) -> Option<[f64; 3]> {
        let d = self.direction;
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        (n.is_finite() && n > 0.0).then(|| [d[0] / n, d[1] / n, d[2] / n])
    }
}

impl ShakerParams {
    /// Check the fields; errors name them.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("shaker.amplitude_n", self.amplitude_n)?;
        non_negative("shaker.start_s", self.start_s)?;
        ParamError::check(
            self.unit_direction().is_some(),
            "shaker.direction",
            self.direction[0],
            "must be a finite non-zero vector",
        )?;
        match &self.profile {
            ShakerProfile::Constant { frequency_hz } => {
                positive("shaker.profile.frequency_hz", *frequency_hz)?
            }
            ShakerProfile::Ramp {
                f0_hz,
                f1_hz,
                t0_s,
                duration_s,
            } => {
                positive("shaker.profile.f0_hz", *f0_hz)?;
                positive("shaker.profile.f1_hz", *f1_hz)?;
                non_negative("shaker.profile.t0_s", *t0_s)?;
                positive("shaker.profile.duration_s", *duration_s)?;
            }
            ShakerProfile::Staircase {
                f0_hz,
                step_hz,
                dwell_s,
                f_end_hz,
            } => {
                positive("shaker.profile.f0_hz", *f0_hz)?;
                positive("shaker.profile.f_end_hz", *f_end_hz)?;
                positive("shaker.profile.dwell_s", *dwell_s)?;
                ParamError::check(
                    step_hz.is_finite() && *step_hz != 0.0,
                    "shaker.profile.step_hz",
                    *step_hz,
                    "must be finite and non-zero",
                )?;
                ParamError::check(
                    ((f_end_hz - f0_hz) / step_hz).abs() <= 10_000.0,
                    "shaker.profile.step_hz",
                    *step_hz,
                    "at most 10000 steps",
                )?;
            }
            ShakerProfile::Steps { steps } => {
                ParamError::check(
                    !steps.is_empty(),
                    "shaker.profile.steps",
                    0.0,
                    "needs at least one [t_s, f_hz]",
                )?;
                let mut prev = f64::NEG_INFINITY;
                for s in steps {
                    ParamError::check(
                        s[0].is_finite() && s[0] > prev,
                        "shaker.profile.steps",
                        s[0],
                        "times must be finite and increasing",
                    )?;
                    positive("shaker.profile.steps", s[1])?;
                    prev = s[0];
                }
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Piece {
    t0_s: f64,
    f0_hz: f64,
    slope_hz_per_s: f64,
    phase0_rad: f64,
}

/// The shaker: ρ(t) as pieces, the force in closed form. Evaluation never allocates.
#[derive(Debug, Clone)]
pub struct Shaker {
    amplitude_n: f64,
    start_s: f64,
    pieces: Vec<Piece>,
}

const TAU: f64 = 2.0 * std::f64::consts::PI;

impl Shaker {
    /// Build from validated parameters.
    pub fn new(p: &ShakerParams) -> Result<Self, ParamError> {
        p.validate()?;
        let s = p.start_s;
        // (t, f, slope) breakpoints, t ≥ start.
        let mut raw: Vec<(f64, f64, f64)> = Vec::new();
        match &p.profile {
            ShakerProfile::Constant { frequency_hz } => raw.push((s, *frequency_hz, 0.0)),
            ShakerProfile::Ramp {
                f0_hz,
                f1_hz,
                t0_s,
                duration_s,
            } => {
                let slope = (f1_hz - f0_hz) / duration_s;
                let t1 = t0_s + duration_s;
                if t1 <= s {
                    raw.push((s, *f1_hz, 0.0));
                } else {
                    if *t0_s > s {
                        raw.push((s, *f0_hz, 0.0));
                        raw.push((*t0_s, *f0_hz, slope));
                    } else {
                        raw.push((s, f0_hz + slope * (s - t0_s), slope));
                    }
                    raw.push((t1, *f1_hz, 0.0));
                }
            }
            ShakerProfile::Staircase {
                f0_hz,
                step_hz,
                dwell_s,
                f_end_hz,
            } => {
                let n = ((f_end_hz - f0_hz) / step_hz).floor().max(0.0) as usize;
                for k in 0..=n {
                    raw.push((s + k as f64 * dwell_s, f0_hz + k as f64 * step_hz, 0.0));
                }
                if (f0_hz + n as f64 * step_hz - f_end_hz).abs() > 1e-9 {
                    raw.push((s + (n + 1) as f64 * dwell_s, *f_end_hz, 0.0));
                }
            }
            ShakerProfile::Steps { steps } => {
                let first = steps.iter().rposition(|st| st[0] <= s).unwrap_or(0);
                raw.push((s, steps[first][1], 0.0));
                for st in &steps[first + 1..] {
                    if st[0] > s {
                        raw.push((st[0], st[1], 0.0));
                    }
                }
            }
        }
        let mut pieces: Vec<Piece> = Vec::with_capacity(raw.len());
        let mut phase = 0.0;
        for &(t0, f0, slope) in &raw {
            if let Some(p) = pieces.last() {
                let tau = t0 - p.t0_s;
                phase += TAU * (p.f0_hz * tau + 0.5 * p.slope_hz_per_s * tau * tau);
                phase %= TAU;
            }
            pieces.push(Piece {
                t0_s: t0,
                f0_hz: f0,
                slope_hz_per_s: slope,
                phase0_rad: phase,
            });
        }
        Ok(Shaker {
            amplitude_n: p.amplitude_n,
            start_s: s,
            pieces,
        })
    }

    /// The piece holding t (binary search: no state, no allocation).
    fn piece(&self, t_s: f64) -> &Piece {
        let k = self.pieces.partition_point(|p| p.t0_s <= t_s);
        &self.pieces[k.saturating_sub(1)]
    }

    /// ρ(t), Hz.
    pub fn frequency_hz(&self, t_s: f64) -> f64 {
        let t = t_s.max(self.start_s);
        let p = self.piece(t);
        p.f0_hz + p.slope_hz_per_s * (t - p.t0_s)
    }

    /// φ(t), rad (0 before the start).
    pub fn phase_rad(&self, t_s: f64) -> f64 {
        if t_s < self.start_s {
            return 0.0;
        }
        let p = self.piece(t_s);
        let tau = t_s - p.t0_s;
        p.phase0_rad + TAU * (p.f0_hz * tau + 0.5 * p.slope_hz_per_s * tau * tau)
    }

    /// F(t), N, along the base's x axis.
    #[inline]
    pub fn force_n(&self, t_s: f64) -> f64 {
        if t_s < self.start_s || self.amplitude_n == 0.0 {
            return 0.0;
        }
        self.amplitude_n * self.phase_rad(t_s).sin()
    }

    /// The amplitude A, N.
    pub fn amplitude_n(&self) -> f64 {
        self.amplitude_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same_angle(a: f64, b: f64) -> bool {
        let d = (a - b).rem_euclid(TAU);
        d < 1e-9 || TAU - d < 1e-9
    }

    #[test]
    fn staircase_phase_is_continuous_and_frequency_steps() {
        let p = ShakerParams {
            amplitude_n: 1.0,
            start_s: 0.0,
            direction: [1.0, 0.0, 0.0],
            profile: ShakerProfile::Staircase {
                f0_hz: 35.0,
                step_hz: 1.0,
                dwell_s: 2.0,
                f_end_hz: 85.0,
            },
        };
        let s = Shaker::new(&p).unwrap();
        assert_eq!(s.frequency_hz(1.0), 35.0);
        assert_eq!(s.frequency_hz(2.5), 36.0);
        assert_eq!(s.frequency_hz(1000.0), 85.0);
        // 35 Hz for 2 s then 36 Hz for 0.5 s.
        assert!(same_angle(
            s.phase_rad(2.5),
            TAU * (35.0 * 2.0 + 36.0 * 0.5)
        ));
    }

    #[test]
    fn ramp_phase_is_the_integral() {
        let p = ShakerParams {
            amplitude_n: 1.0,
            start_s: 0.0,
            direction: [1.0, 0.0, 0.0],
            profile: ShakerProfile::Ramp {
                f0_hz: 10.0,
                f1_hz: 20.0,
                t0_s: 1.0,
                duration_s: 2.0,
            },
        };
        let s = Shaker::new(&p).unwrap();
        // ∫₀⁴ ρ dt = 10 + 15·2 + 20 = 60 cycles.
        assert!(same_angle(s.phase_rad(4.0), TAU * 60.0));
        assert!((s.frequency_hz(2.0) - 15.0).abs() < 1e-12);
    }
}
