//! The coherence check: an FRF whose coherence is poor is refused with where
//! it is poor and what to do, never written silently.

use crate::frf::Frf;
use crate::CalibrationError;

/// When an estimate is good enough to write.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoherencePolicy {
    /// Coherence γ² below this counts as poor (a per-period signal-to-noise
    /// measure: it does not grow with the number of periods)...
    pub min_coherence: f64,
    /// ...unless averaging brought the estimate's noise std, relative to the
    /// largest |P| of the matrix at that frequency (it falls as 1/√periods),
    /// down to this. Relative to the matrix, not to the entry: a coupling 30 dB
    /// below the diagonal is known well enough for design once its absolute
    /// uncertainty is small at the matrix's scale, even where its own
    /// coherence is poor; for the largest entry the two are the same.
    pub max_rel_noise_std: f64,
    /// Largest fraction of the significant (frequency, pair) entries allowed to be poor.
    pub max_poor_fraction: f64,
    /// Entries whose |P_ij| is below this fraction of the largest |P| of the
    /// matrix at the same frequency are not judged (structurally near-zero
    /// couplings have a poor coherence by nature and do not matter for design).
    pub significance_floor: f64,
}

impl Default for CoherencePolicy {
    /// γ² ≥ 0.9, or a noise std ≤ 2 % of the matrix's largest entry, on at least 95 % of the
    /// entries above 1 % of the matrix's largest.
    fn default() -> Self {
        CoherencePolicy {
            min_coherence: 0.9,
            max_rel_noise_std: 0.02,
            max_poor_fraction: 0.05,
            significance_floor: 0.01,
        }
    }
}

/// One channel pair's poor bands.
#[derive(Debug, Clone, PartialEq)]
pub struct PoorBands {
    /// Output index.
    pub output: usize,
    /// Input index.
    pub input: usize,
    /// Contiguous frequency ranges (Hz, inclusive) where the coherence is poor.
    pub bands_hz: Vec<(f64, f64)>,
    /// Worst coherence and its frequency, Hz.
    pub worst: (f64, f64),
}

/// Where the coherence of `frf` is poor (significant entries only), per pair.
pub fn poor_bands(frf: &Frf, policy: &CoherencePolicy) -> (Vec<PoorBands>, usize, usize) {
    let (ny, nu, nf) = (frf.n_outputs(), frf.n_inputs(), frf.frequencies_hz.len());
    let mut judged = 0;
    let mut poor = 0;
    let mut out = Vec::new();
    let scale: Vec<f64> = (0..nf)
        .map(|f| {
            (0..ny * nu)
                .map(|k| frf.response[f * ny * nu + k].norm())
                .fold(0.0, f64::max)
        })
        .collect();
    for i in 0..ny {
        for j in 0..nu {
            let mut bands: Vec<(f64, f64)> = Vec::new();
            let mut worst = (f64::INFINITY, 0.0);
            let mut open: Option<(f64, f64)> = None;
            for (f, &scale_f) in scale.iter().enumerate() {
                let k = frf.index(f, i, j);
                let significant = frf.response[k].norm() >= policy.significance_floor * scale_f;
                let hz = frf.frequencies_hz[f];
                let rel_std = frf.noise_std[k] / scale_f;
                let bad = significant
                    && frf.coherence[k] < policy.min_coherence
                    && (rel_std.is_nan() || rel_std > policy.max_rel_noise_std);
                if significant {
                    judged += 1;
                }
                if bad {
                    poor += 1;
                    if frf.coherence[k] < worst.0 {
                        worst = (frf.coherence[k], hz);
                    }
                    open = Some(match open {
                        Some((a, _)) => (a, hz),
                        None => (hz, hz),
                    });
                } else if let Some(b) = open.take() {
                    bands.push(b);
                }
            }
            if let Some(b) = open {
                bands.push(b);
            }
            if !bands.is_empty() {
                out.push(PoorBands {
                    output: i,
                    input: j,
                    bands_hz: bands,
                    worst,
                });
            }
        }
    }
    (out, judged, poor)
}

/// Refuse an FRF whose coherence is poor on more than the policy allows:
/// the error says, per channel pair, the bands where it is poor and the
/// worst value, and suggests more periods or a larger amplitude.
/// `periods` is the number of averaged periods the estimate used (for the advice).
pub fn check_coherence(
    frf: &Frf,
    policy: &CoherencePolicy,
    periods: usize,
) -> Result<(), CalibrationError> {
    let (bands, judged, poor) = poor_bands(frf, policy);
    if judged == 0 {
        return Err(CalibrationError::PoorCoherence(format!(
            "{}: no entry is significant: the outputs did not respond to the excitation at all \
             (is the excitation reaching the plant? is the amplitude zero?)",
            frf.name
        )));
    }
    let fraction = poor as f64 / judged as f64;
    if fraction <= policy.max_poor_fraction {
        return Ok(());
    }
    let mut msg = format!(
        "{}: coherence below {} with a noise std above {} % of the matrix's largest entry on {poor} of {judged} significant entries ({:.1} %, at most {:.1} % allowed); not writing this FRF.",
        frf.name,
        policy.min_coherence,
        100.0 * policy.max_rel_noise_std,
        100.0 * fraction,
        100.0 * policy.max_poor_fraction
    );
    for b in &bands {
        let list: Vec<String> = b
            .bands_hz
            .iter()
            .take(8)
            .map(|(a, z)| {
                if a == z {
                    format!("{a:.0} Hz")
                } else {
                    format!("{a:.0}–{z:.0} Hz")
                }
            })
            .collect();
        msg.push_str(&format!(
            "\n  {} ← {}: poor at {}{} (worst γ² = {:.3} at {:.0} Hz)",
            frf.outputs[b.output].name,
            frf.inputs[b.input].name,
            list.join(", "),
            if b.bands_hz.len() > 8 { ", …" } else { "" },
            b.worst.0,
            b.worst.1
        ));
    }
    msg.push_str(&format!(
        "\n  the noise std of the average falls as 1/√periods: average more periods (now {periods}; \
         4× the periods halves it, --periods {}), or raise the excitation amplitude where the actuators allow",
        periods * 4
    ));
    Err(CalibrationError::PoorCoherence(msg))
}
