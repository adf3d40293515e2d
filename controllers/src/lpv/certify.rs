//! The certificate, independent of the optimiser: on a grid (ten times finer
//! than the design grid, on the exact plant FRF), the IQC inequality (2) with
//! the design's multiplier and the performance bound ‖W S P1‖ ≤ 1; the
//! largest η ≤ the design's η for which (2) holds there (Π₁₁ = η²D shrinks
//! with η, so the check is monotone and bisected); and closed-loop stability
//! of every frozen θ on the certified interval from eigenvalues of the
//! plant's state-space model.

use super::alg2::Multiplier;
use super::closed_loop::{DiscreteStateSpace, FrozenCheck};
use super::lmis::{lambda_max, t_pq, t_zd, Channel};
use super::{CMat, Controller, LpvError, Notch};

/// Certificate parameters.
#[derive(Debug, Clone, Copy)]
pub struct CertifyConfig {
    /// The stability channel of the design.
    pub channel: Channel,
    /// Performance weight W (linear; 0: not checked).
    pub w: f64,
    /// P1's design scaling (performance is checked on P1 / p1_scale, as designed).
    pub p1_scale: f64,
    /// Frozen θ values on the interval.
    pub frozen_count: usize,
}

/// What the certificate found.
#[derive(Debug, Clone)]
pub struct Certificate {
    /// Frequencies checked.
    pub n_freqs: usize,
    /// The η the design claimed, Hz.
    pub eta_claimed_hz: f64,
    /// The largest η ≤ claimed for which (2) holds on every checked frequency, Hz.
    pub eta_certified_hz: f64,
    /// ρ interval of the certified η, Hz.
    pub rho_interval_hz: [f64; 2],
    /// IQC margin at the certified η: −max_ω λmax([T;I]*Π[T;I]) / λmax(diag(D, D̄)) (> 0: met).
    pub iqc_margin: f64,
    /// Frequency of the worst IQC value, Hz.
    pub iqc_worst_f_hz: f64,
    /// IQC margin at the claimed η (negative: the claim fails somewhere).
    pub iqc_margin_claimed: f64,
    /// Performance margin 1 − max σ̄(W S P1/p1_scale) (≥ 0: met).
    pub perf_margin: f64,
    /// Its frequency, Hz.
    pub perf_worst_f_hz: f64,
    /// The frozen-θ eigenvalue sweep on the certified interval (None: no plant model).
    pub frozen: Option<FrozenCheck>,
    /// Everything met at the certified η: IQC margin > 0, performance within
    /// 1e-3, every frozen θ on the certified interval stable.
    pub ok: bool,
}

fn worst(ts: &[CMat], mult: &Multiplier, eta: f64) -> (f64, usize) {
    let mut mu = mult.clone();
    mu.eta_hz = eta;
    let mut w = (f64::NEG_INFINITY, 0);
    for (i, t) in ts.iter().enumerate() {
        let v = mu.iqc_value(t);
        if v > w.0 {
            w = (v, i);
        }
    }
    w
}

/// Certify K (physical units) with multiplier `mult` on `freqs_hz` with the
/// exact `p2`, `p1` (physical), and the frozen loop on `plant`.
#[allow(clippy::too_many_arguments)]
pub fn certify(
    notch: &Notch,
    freqs_hz: &[f64],
    p2: &[CMat],
    p1: &[CMat],
    k: &Controller,
    mult: &Multiplier,
    plant: Option<&DiscreteStateSpace>,
    cfg: &CertifyConfig,
) -> Result<Certificate, LpvError> {
    if freqs_hz.len() != p2.len() || (cfg.w > 0.0 && p1.len() != p2.len()) {
        return Err(LpvError::Input(
            "certificate: frequencies and FRFs differ in length".into(),
        ));
    }
    let om = |f: f64| 2.0 * std::f64::consts::PI * f * notch.ts_s;
    let ts: Vec<CMat> = freqs_hz
        .iter()
        .zip(p2)
        .map(|(&f, p)| t_pq(notch, om(f), p, k, cfg.channel))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| LpvError::Design("certificate: Φ singular on the fine grid".into()))?;
    let dscale = {
        let a = lambda_max(&mult.d.map(|v| super::C64::new(v, 0.0)));
        let b = if mult.dbar.nrows() > 0 {
            lambda_max(&mult.dbar.map(|v| super::C64::new(v, 0.0)))
        } else {
            0.0
        };
        a.max(b).max(1e-300)
    };
    let claimed = mult.eta_hz;
    let (vc, _) = worst(&ts, mult, claimed);
    let (mut lo, mut hi) = (0.0, claimed);
    if vc < 0.0 {
        lo = claimed;
    } else {
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if worst(&ts, mult, mid).0 < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-6 * claimed {
                break;
            }
        }
    }
    let (v, iw) = worst(&ts, mult, lo);
    let rho = notch.rho_interval_hz(lo);
    let (mut perf, mut pf) = (f64::NEG_INFINITY, f64::NAN);
    if cfg.w > 0.0 {
        for (i, (&f, (pp2, pp1))) in freqs_hz.iter().zip(p2.iter().zip(p1)).enumerate() {
            let _ = i;
            let t = t_zd(
                notch,
                om(f),
                pp2,
                &(pp1 / super::C64::new(cfg.p1_scale, 0.0)),
                k,
                cfg.w,
            )
            .ok_or_else(|| LpvError::Design(format!("certificate: S singular at {f} Hz")))?;
            let s = lambda_max(&(t.adjoint() * &t)).max(0.0).sqrt();
            if s > perf {
                perf = s;
                pf = f;
            }
        }
    }
    let frozen = match plant {
        Some(p) => Some(p.frozen_sweep(k, notch, rho, cfg.frozen_count)?),
        None => None,
    };
    let perf_margin = if cfg.w > 0.0 {
        1.0 - perf
    } else {
        f64::INFINITY
    };
    let iqc_margin = -v / dscale;
    // The interval reported is the certified one (η_certified ≤ claimed).
    let ok = iqc_margin > 0.0
        && lo > 0.0
        && perf_margin > -1e-3
        && frozen.as_ref().is_none_or(|f| f.stable);
    Ok(Certificate {
        n_freqs: freqs_hz.len(),
        eta_claimed_hz: claimed,
        eta_certified_hz: lo,
        rho_interval_hz: rho,
        iqc_margin,
        iqc_worst_f_hz: freqs_hz[iw],
        iqc_margin_claimed: -vc / dscale,
        perf_margin,
        perf_worst_f_hz: pf,
        frozen,
        ok,
    })
}
