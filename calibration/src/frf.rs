//! The FRF estimate of the paper's eq. (9), averaged over periods.
//!
//! Eq. (9): P(e^{jω}) = [Σ_k 𝕐(k) e^{−jωT_s k}] · [Σ_k 𝕌(k) e^{−jωT_s k}]⁻¹,
//! where column e of 𝕌(k) (n_u × n_e) and 𝕐(k) (n_y × n_e) holds the inputs
//! and outputs of experiment e at sample k. Here each experiment's record is
//! cut into periods of N samples (the excitation's period, see
//! [`crate::multisine`]); the first `transient_periods` are discarded and the
//! DFT of each remaining period is taken at the excited bins. With Ū_e, Ȳ_e
//! the period averages, per bin:
//!
//! - estimate  P = Ȳ · Ū⁻¹ (n_e = n_u), or P = Ȳ · Ū^R with the right inverse
//!   Ū^R = Ū*(ŪŪ*)⁻¹ of the paper's notation when n_e > n_u;
//! - noise: σ²_{e,i} = Σ_p |Y^p_{e,i} − Ȳ_{e,i}|² / (P_e − 1), the period-to-period
//!   variance of output i in experiment e; the inputs are the bench's own
//!   commands, known exactly, so Var(P_ij) = Σ_e σ²_{e,i}/P_e · |(Ū⁻¹)_{ej}|², and
//!   `noise_std` = √Var(P_ij) is the standard deviation of the averaged estimate;
//! - coherence: γ²_ij = |P_ij|² / (|P_ij|² + Σ_e (P_e − 1)/P_e · σ²_{e,i} |(Ū⁻¹)_{ej}|²).
//!   For the one-channel-per-experiment design (Ū diagonal) this is exactly the
//!   ordinary coherence |S_yu|² / (S_uu S_yy) of output i and input j estimated
//!   over the periods as segments (rectangular window, no overlap), i.e. what
//!   `scipy.signal.coherence(u, y, window="boxcar", nperseg=N, noverlap=0,
//!   detrend=False)` returns; it is 1 without noise and falls as the noise
//!   grows, and it stays defined for any invertible Ū.
//!
//! DFT convention: X(k) = Σ_n x[n] e^{−j2πkn/N} (numpy's and rustfft's).

use crate::CalibrationError;
use nalgebra::DMatrix;
use num_complex::Complex64;
use rustfft::FftPlanner;
use std::collections::BTreeMap;

/// One named signal channel with its SI unit.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Channel {
    /// Signal name as in the bench's slots (`force_x_n`, `accel_x_mps2`).
    pub name: String,
    /// SI unit (`N`, `m/s^2`).
    pub unit: String,
}

impl Channel {
    /// A channel.
    pub fn new(name: &str, unit: &str) -> Self {
        Channel {
            name: name.to_string(),
            unit: unit.to_string(),
        }
    }
}

/// A frequency-response matrix on a grid, with its quality figures.
///
/// Entry (f, i, j) is output i over input j at frequency f, in
/// `outputs[i].unit / inputs[j].unit`.
#[derive(Debug, Clone, PartialEq)]
pub struct Frf {
    /// What it is (`P2`: actuator channels → accelerations; `P1`: shaker → accelerations).
    pub name: String,
    /// Sample rate of the data it was estimated from (or of the discrete model), Hz.
    pub sample_rate_hz: f64,
    /// Grid, Hz, strictly increasing.
    pub frequencies_hz: Vec<f64>,
    /// Input channels (columns).
    pub inputs: Vec<Channel>,
    /// Output channels (rows).
    pub outputs: Vec<Channel>,
    /// Responses, flat `[f][i][j]` (see [`Frf::index`]).
    pub response: Vec<Complex64>,
    /// Coherence γ² in [0, 1], flat like `response` (1 for an exact model).
    pub coherence: Vec<f64>,
    /// Standard deviation of each estimated entry, same unit as the entry (0 for an exact model).
    pub noise_std: Vec<f64>,
    /// Free-form provenance (scenario, periods, bus, git revision, …).
    pub metadata: BTreeMap<String, String>,
}

impl Frf {
    /// Number of outputs (rows).
    pub fn n_outputs(&self) -> usize {
        self.outputs.len()
    }
    /// Number of inputs (columns).
    pub fn n_inputs(&self) -> usize {
        self.inputs.len()
    }
    /// Flat index of (frequency f, output i, input j).
    pub fn index(&self, f: usize, i: usize, j: usize) -> usize {
        (f * self.outputs.len() + i) * self.inputs.len() + j
    }
    /// Entry (f, i, j).
    pub fn at(&self, f: usize, i: usize, j: usize) -> Complex64 {
        self.response[self.index(f, i, j)]
    }
    /// Smallest coherence over every frequency and channel pair.
    pub fn min_coherence(&self) -> f64 {
        self.coherence.iter().copied().fold(f64::INFINITY, f64::min)
    }
    /// An exact FRF (coherence 1, noise 0), e.g. a model's.
    pub fn exact(
        name: &str,
        sample_rate_hz: f64,
        frequencies_hz: Vec<f64>,
        inputs: Vec<Channel>,
        outputs: Vec<Channel>,
        response: Vec<Complex64>,
    ) -> Self {
        let n = response.len();
        Frf {
            name: name.to_string(),
            sample_rate_hz,
            frequencies_hz,
            inputs,
            outputs,
            response,
            coherence: vec![1.0; n],
            noise_std: vec![0.0; n],
            metadata: BTreeMap::new(),
        }
    }
}

/// One identification experiment: every input and output channel, sampled
/// at the same instants (`inputs[j][k]` is input j at sample k).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Experiment {
    /// Input channels, n_u × samples (the commands the bench sent).
    pub inputs: Vec<Vec<f64>>,
    /// Output channels, n_y × samples (the measurements it received).
    pub outputs: Vec<Vec<f64>>,
}

/// How to cut and average the records.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    /// Samples per excitation period, N.
    pub period_samples: usize,
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// DFT bins of one period to estimate at (the excited lines).
    pub bins: Vec<usize>,
    /// Leading periods discarded as transient.
    pub transient_periods: usize,
}

/// Averaged spectra of one experiment at the grid's bins (kept for checks and plots).
#[derive(Debug, Clone, PartialEq)]
pub struct AveragedSpectra {
    /// Periods averaged.
    pub periods: usize,
    /// Ū, `[channel][bin]`.
    pub inputs: Vec<Vec<Complex64>>,
    /// Ȳ, `[channel][bin]`.
    pub outputs: Vec<Vec<Complex64>>,
    /// σ² of each output (period-to-period variance of one period's DFT), `[channel][bin]`.
    pub output_variance: Vec<Vec<f64>>,
}

/// Period averages of one experiment (see the module documentation).
pub fn average_periods(
    exp: &Experiment,
    cfg: &EstimatorConfig,
    index: usize,
) -> Result<AveragedSpectra, CalibrationError> {
    let n = cfg.period_samples;
    let len = exp
        .inputs
        .first()
        .or(exp.outputs.first())
        .map(|c| c.len())
        .unwrap_or(0);
    for (kind, chans) in [("input", &exp.inputs), ("output", &exp.outputs)] {
        for (c, ch) in chans.iter().enumerate() {
            if ch.len() != len {
                return Err(CalibrationError::Data(format!(
                    "experiment {index}: {kind} {c} has {} samples, input 0 has {len}",
                    ch.len()
                )));
            }
        }
    }
    let total = len / n;
    if total < cfg.transient_periods + 2 {
        return Err(CalibrationError::Data(format!(
            "experiment {index}: {len} samples hold {total} whole periods of {n}; \
             need {} transient + at least 2 averaged periods (the noise estimate needs two)",
            cfg.transient_periods
        )));
    }
    let periods = total - cfg.transient_periods;
    // Only the averaged periods must be finite (the transient may start before the first sensor frame).
    let used = cfg.transient_periods * n..total * n;
    for (kind, chans) in [("input", &exp.inputs), ("output", &exp.outputs)] {
        for (c, ch) in chans.iter().enumerate() {
            if let Some(k) = ch[used.clone()].iter().position(|x| !x.is_finite()) {
                let k = k + used.start;
                return Err(CalibrationError::Data(format!(
                    "experiment {index}: {kind} {c} is not finite at sample {k} ({}), inside the averaged periods",
                    ch[k]
                )));
            }
        }
    }
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let mut buf = vec![Complex64::new(0.0, 0.0); n];
    let nb = cfg.bins.len();
    let mut spectra = |ch: &[f64]| -> (Vec<Complex64>, Vec<f64>) {
        let mut per: Vec<Vec<Complex64>> = Vec::with_capacity(periods);
        for p in 0..periods {
            let s = (cfg.transient_periods + p) * n;
            for (b, &x) in buf.iter_mut().zip(&ch[s..s + n]) {
                *b = Complex64::new(x, 0.0);
            }
            fft.process(&mut buf);
            per.push(cfg.bins.iter().map(|&k| buf[k]).collect());
        }
        let mut mean = vec![Complex64::new(0.0, 0.0); nb];
        for row in &per {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += v;
            }
        }
        for m in mean.iter_mut() {
            *m /= periods as f64;
        }
        let mut var = vec![0.0; nb];
        for row in &per {
            for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v - m).norm_sqr();
            }
        }
        for s in var.iter_mut() {
            *s /= (periods - 1) as f64;
        }
        (mean, var)
    };
    let inputs = exp.inputs.iter().map(|c| spectra(c).0).collect();
    let mut outputs = Vec::with_capacity(exp.outputs.len());
    let mut output_variance = Vec::with_capacity(exp.outputs.len());
    for c in &exp.outputs {
        let (m, v) = spectra(c);
        outputs.push(m);
        output_variance.push(v);
    }
    Ok(AveragedSpectra {
        periods,
        inputs,
        outputs,
        output_variance,
    })
}

/// Estimate the FRF of eq. (9) from n_e ≥ n_u experiments (see the module
/// documentation for the estimate, its noise and its coherence). Channel
/// names are `u0…`, `y0…` until the caller sets [`Frf::inputs`] and
/// [`Frf::outputs`].
pub fn estimate(
    experiments: &[Experiment],
    cfg: &EstimatorConfig,
) -> Result<Frf, CalibrationError> {
    let first = experiments
        .first()
        .ok_or_else(|| CalibrationError::Data("no experiment to estimate from".into()))?;
    let n_u = first.inputs.len();
    let n_y = first.outputs.len();
    if n_u == 0 || n_y == 0 {
        return Err(CalibrationError::Data(format!(
            "experiment 0 has {n_u} inputs and {n_y} outputs: need at least one of each"
        )));
    }
    let n_e = experiments.len();
    if n_e < n_u {
        return Err(CalibrationError::Data(format!(
            "{n_e} experiments for {n_u} inputs: eq. (9) needs at least one experiment per input"
        )));
    }
    for (e, x) in experiments.iter().enumerate() {
        if x.inputs.len() != n_u || x.outputs.len() != n_y {
            return Err(CalibrationError::Data(format!(
                "experiment {e} has {} inputs and {} outputs, experiment 0 has {n_u} and {n_y}",
                x.inputs.len(),
                x.outputs.len()
            )));
        }
    }
    let n = cfg.period_samples;
    for (i, &k) in cfg.bins.iter().enumerate() {
        if k == 0 || 2 * k >= n {
            return Err(CalibrationError::Data(format!(
                "bins[{i}] = {k}: outside 1..{} for a {n}-sample period",
                n.div_ceil(2)
            )));
        }
    }
    let avg: Vec<AveragedSpectra> = experiments
        .iter()
        .enumerate()
        .map(|(e, x)| average_periods(x, cfg, e))
        .collect::<Result<_, _>>()?;
    let nb = cfg.bins.len();
    let mut response = Vec::with_capacity(nb * n_y * n_u);
    let mut coherence = Vec::with_capacity(nb * n_y * n_u);
    let mut noise_std = Vec::with_capacity(nb * n_y * n_u);
    let freqs = crate::multisine::bin_frequencies_hz(&cfg.bins, n, cfg.sample_rate_hz);
    for (b, &freq) in freqs.iter().enumerate() {
        let u = DMatrix::<Complex64>::from_fn(n_u, n_e, |j, e| avg[e].inputs[j][b]);
        let y = DMatrix::<Complex64>::from_fn(n_y, n_e, |i, e| avg[e].outputs[i][b]);
        // Ū⁻¹ (n_e = n_u) or the right inverse Ū*(ŪŪ*)⁻¹, n_e × n_u.
        let uinv = if n_e == n_u {
            u.clone().try_inverse()
        } else {
            let uh = u.adjoint();
            (&u * &uh).try_inverse().map(|m| uh * m)
        };
        let u_norm = u.norm();
        let uinv = match uinv {
            Some(m) if m.iter().all(|c| c.is_finite()) && u_norm * m.norm() < 1e12 => m,
            _ => {
                return Err(CalibrationError::Data(format!(
                    "the input spectra at {:.3} Hz (bin {}) are singular: some input channel is not \
                     excited there in any experiment (check the excitation's grid against the estimator's)",
                    freq, cfg.bins[b]
                )))
            }
        };
        let p = &y * &uinv;
        for i in 0..n_y {
            for j in 0..n_u {
                let pij = p[(i, j)];
                let mut var = 0.0;
                let mut spread = 0.0;
                for (e, a) in avg.iter().enumerate() {
                    let w = uinv[(e, j)].norm_sqr() * a.output_variance[i][b];
                    var += w / a.periods as f64;
                    spread += w * (a.periods - 1) as f64 / a.periods as f64;
                }
                let m2 = pij.norm_sqr();
                let coh = if m2 + spread > 0.0 {
                    m2 / (m2 + spread)
                } else {
                    1.0
                };
                response.push(pij);
                coherence.push(coh);
                noise_std.push(var.sqrt());
            }
        }
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("estimator".into(), "eq. (9), period-averaged".into());
    metadata.insert("period_samples".into(), n.to_string());
    metadata.insert(
        "transient_periods".into(),
        cfg.transient_periods.to_string(),
    );
    metadata.insert(
        "averaged_periods".into(),
        avg.iter()
            .map(|a| a.periods.to_string())
            .collect::<Vec<_>>()
            .join(","),
    );
    metadata.insert("experiments".into(), n_e.to_string());
    Ok(Frf {
        name: "P".into(),
        sample_rate_hz: cfg.sample_rate_hz,
        frequencies_hz: freqs,
        inputs: (0..n_u)
            .map(|j| Channel::new(&format!("u{j}"), ""))
            .collect(),
        outputs: (0..n_y)
            .map(|i| Channel::new(&format!("y{i}"), ""))
            .collect(),
        response,
        coherence,
        noise_std,
        metadata,
    })
}

/// The largest relative error |P̂ − P| / |P|, %, over the entries where the
/// estimate's coherence is at least `min_coherence`, with where it occurred
/// (frequency index, output, input). `None` when no entry qualifies.
pub fn max_rel_err_pct(
    estimate: &Frf,
    truth: &Frf,
    min_coherence: f64,
) -> Result<Option<(f64, usize, usize, usize)>, CalibrationError> {
    check_same_grid(estimate, truth)?;
    let mut worst: Option<(f64, usize, usize, usize)> = None;
    for f in 0..estimate.frequencies_hz.len() {
        for i in 0..estimate.n_outputs() {
            for j in 0..estimate.n_inputs() {
                let k = estimate.index(f, i, j);
                if estimate.coherence[k] < min_coherence {
                    continue;
                }
                let t = truth.response[k];
                let err = (estimate.response[k] - t).norm() / t.norm() * 100.0;
                let err = if err.is_nan() { f64::INFINITY } else { err };
                if worst.is_none_or(|w| err > w.0) {
                    worst = Some((err, f, i, j));
                }
            }
        }
    }
    Ok(worst)
}

/// Two estimates of the same channels on disjoint grids (the main lines and
/// a band identified on its own) as one FRF on the union, sorted by
/// frequency; metadata from `a`.
pub fn merge_grids(a: &Frf, b: &Frf) -> Result<Frf, CalibrationError> {
    if a.n_outputs() != b.n_outputs() || a.n_inputs() != b.n_inputs() {
        return Err(CalibrationError::Data(format!(
            "cannot merge {}×{} with {}×{}",
            a.n_outputs(),
            a.n_inputs(),
            b.n_outputs(),
            b.n_inputs()
        )));
    }
    let per = a.n_outputs() * a.n_inputs();
    let mut rows: Vec<(f64, &Frf, usize)> = (0..a.frequencies_hz.len())
        .map(|k| (a.frequencies_hz[k], a, k))
        .chain((0..b.frequencies_hz.len()).map(|k| (b.frequencies_hz[k], b, k)))
        .collect();
    rows.sort_by(|x, y| x.0.total_cmp(&y.0));
    if rows.windows(2).any(|w| w[0].0 == w[1].0) {
        return Err(CalibrationError::Data(
            "cannot merge grids that share a frequency".into(),
        ));
    }
    let mut out = Frf {
        frequencies_hz: Vec::with_capacity(rows.len()),
        response: Vec::with_capacity(rows.len() * per),
        coherence: Vec::with_capacity(rows.len() * per),
        noise_std: Vec::with_capacity(rows.len() * per),
        ..a.clone()
    };
    for (hz, src, k) in rows {
        out.frequencies_hz.push(hz);
        let r = k * per..(k + 1) * per;
        out.response.extend_from_slice(&src.response[r.clone()]);
        out.coherence.extend_from_slice(&src.coherence[r.clone()]);
        out.noise_std.extend_from_slice(&src.noise_std[r]);
    }
    Ok(out)
}

/// Refuse two FRFs that are not on the same grid with the same dimensions.
pub fn check_same_grid(a: &Frf, b: &Frf) -> Result<(), CalibrationError> {
    if a.n_outputs() != b.n_outputs() || a.n_inputs() != b.n_inputs() {
        return Err(CalibrationError::Data(format!(
            "{} is {}×{}, {} is {}×{}",
            a.name,
            a.n_outputs(),
            a.n_inputs(),
            b.name,
            b.n_outputs(),
            b.n_inputs()
        )));
    }
    if a.frequencies_hz.len() != b.frequencies_hz.len()
        || a.frequencies_hz
            .iter()
            .zip(&b.frequencies_hz)
            .any(|(x, y)| (x - y).abs() > 1e-9 * x.abs().max(1.0))
    {
        return Err(CalibrationError::Data(format!(
            "{} and {} are not on the same frequency grid ({} and {} points)",
            a.name,
            b.name,
            a.frequencies_hz.len(),
            b.frequencies_hz.len()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two-input, two-output FIR plant y = h * u with known coefficients.
    fn fir(u: &[Vec<f64>], h: &[[[f64; 3]; 2]; 2]) -> Vec<Vec<f64>> {
        let len = u[0].len();
        (0..2)
            .map(|i| {
                (0..len)
                    .map(|k| {
                        let mut s = 0.0;
                        for (j, uj) in u.iter().enumerate() {
                            for (d, c) in h[i][j].iter().enumerate() {
                                if k >= d {
                                    s += c * uj[k - d];
                                }
                            }
                        }
                        s
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn fir_plant_recovered_exactly_from_a_non_diagonal_input_design() {
        let n = 64;
        let bins: Vec<usize> = (1..32).collect();
        let ms = |seed| {
            crate::multisine::Multisine::new(crate::multisine::MultisineSpec {
                period_samples: n,
                sample_rate_hz: 1000.0,
                bins: bins.clone(),
                peak: 1.0,
                phases: crate::multisine::PhaseKind::Random { seed },
            })
            .expect("design")
            .repeat(6)
        };
        let (a, b) = (ms(1), ms(2));
        // Orthogonal design: experiment 1 = [a, b], experiment 2 = [b, -a].
        let e1u = vec![a.clone(), b.clone()];
        let e2u = vec![b.clone(), a.iter().map(|x| -x).collect()];
        let h = [
            [[0.5, 0.2, -0.1], [0.0, 0.3, 0.0]],
            [[0.1, 0.0, 0.0], [1.0, -0.5, 0.25]],
        ];
        let exps = vec![
            Experiment {
                outputs: fir(&e1u, &h),
                inputs: e1u,
            },
            Experiment {
                outputs: fir(&e2u, &h),
                inputs: e2u,
            },
        ];
        let cfg = EstimatorConfig {
            period_samples: n,
            sample_rate_hz: 1000.0,
            bins: bins.clone(),
            transient_periods: 1,
        };
        let frf = estimate(&exps, &cfg).expect("estimate");
        for (f, &k) in bins.iter().enumerate() {
            let z = Complex64::from_polar(1.0, -2.0 * std::f64::consts::PI * k as f64 / n as f64);
            for i in 0..2 {
                for j in 0..2 {
                    let t = h[i][j][0] + h[i][j][1] * z + h[i][j][2] * z * z;
                    let e = frf.at(f, i, j);
                    assert!((e - t).norm() < 1e-12, "bin {k} ({i},{j}): {e} vs {t}");
                    assert!(
                        (frf.coherence[frf.index(f, i, j)] - 1.0).abs() < 1e-12 || t.norm() < 1e-9
                    );
                }
            }
        }
    }

    #[test]
    fn transient_and_too_short_records_refused() {
        let cfg = EstimatorConfig {
            period_samples: 10,
            sample_rate_hz: 1000.0,
            bins: vec![1, 2],
            transient_periods: 2,
        };
        let e = Experiment {
            inputs: vec![vec![0.0; 35]],
            outputs: vec![vec![0.0; 35]],
        };
        let err = estimate(&[e], &cfg).expect_err("3 periods < 2 + 2");
        assert!(err.to_string().contains("3 whole periods"), "{err}");
        let e = Experiment {
            inputs: vec![vec![0.0; 60]],
            outputs: vec![vec![0.0; 60]],
        };
        let err = estimate(&[e], &cfg).expect_err("no excitation");
        assert!(err.to_string().contains("singular"), "{err}");
    }
}
