//! The certificate, independent of the optimiser: on a grid (ten times finer
//! than the design grid, on the exact plant FRF), the IQC inequality (2) with
//! the design's multiplier and the performance bound ‖W S P1‖ ≤ 1; the
//! largest η ≤ the design's η for which (2) holds there, bisected on the
//! certificate itself (independent of the optimiser's claim) over two
//! one-parameter families of valid multipliers of (3) built from the design's
//! (D, D̄, E, Ē) at its claimed η_c, each monotone in η:
//!
//! - "D fixed": Π₁₁ = diag(η²D, ζ²D̄), Π₂₂ = −diag(D, D̄) (Π₁₁ shrinks with η);
//! - "D scaled": D(η) = (η_c/η)²D, i.e. Π₁₁ = diag(η_c²D, ζ²D̄),
//!   Π₂₂ = −diag((η_c/η)²D, D̄) (Π₂₂ grows with 1/η). For Algorithm 1's
//!   multiplier (16) this is (16) itself at η: T*T ≺ diag(η⁻²I, ζ⁻²I).
//!
//! Both are multipliers of (3) at η (D(η) ⪰ 0, E skew unchanged), so either
//! one holding certifies η; the larger certified η is reported. And closed-loop stability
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
    /// Also bisect the "D scaled" family (module doc); false: "D fixed" only
    /// (as before, so that designs/mivida.toml's certified intervals stay).
    pub scaled_family: bool,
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
    /// Which multiplier family certified `eta_certified_hz` ("claimed" when the
    /// claim held as it stands, "D fixed" or "D scaled": module doc).
    pub family: &'static str,
    /// The multiplier of that family at the certified η (the one that meets (2)).
    pub multiplier: Multiplier,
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

/// The multiplier of family `scaled` (module doc) at η.
fn at_eta(mult: &Multiplier, eta: f64, scaled: bool) -> Multiplier {
    let mut mu = mult.clone();
    if scaled && eta > 0.0 {
        let r = mult.eta_hz / eta;
        mu.d = &mult.d * (r * r);
    }
    mu.eta_hz = eta;
    mu
}

/// λmax(D, D̄) of a multiplier: the scale of its IQC values.
fn d_scale(mult: &Multiplier) -> f64 {
    let a = lambda_max(&mult.d.map(|v| super::C64::new(v, 0.0)));
    let b = if mult.dbar.nrows() > 0 {
        lambda_max(&mult.dbar.map(|v| super::C64::new(v, 0.0)))
    } else {
        0.0
    };
    a.max(b).max(1e-300)
}

fn worst(ts: &[CMat], mu: &Multiplier) -> (f64, usize) {
    let mut w = (f64::NEG_INFINITY, 0);
    for (i, t) in ts.iter().enumerate() {
        let v = mu.iqc_value(t);
        if v > w.0 {
            w = (v, i);
        }
    }
    w
}

/// The largest η in (0, claimed] for which family `scaled` meets (2) on
/// every frequency (bisection to 1e-6 relative; 0: none found).
fn bisect(ts: &[CMat], mult: &Multiplier, scaled: bool) -> f64 {
    let claimed = mult.eta_hz;
    let (mut lo, mut hi) = (0.0, claimed);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if worst(ts, &at_eta(mult, mid, scaled)).0 < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-6 * claimed {
            break;
        }
    }
    lo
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
    let claimed = mult.eta_hz;
    let (vc, _) = worst(&ts, mult);
    let vc = vc / d_scale(mult);
    let (lo, family) = if vc < 0.0 {
        (claimed, "claimed")
    } else {
        let fixed = bisect(&ts, mult, false);
        let scaled = if cfg.scaled_family {
            bisect(&ts, mult, true)
        } else {
            0.0
        };
        if scaled > fixed {
            (scaled, "D scaled")
        } else {
            (fixed, "D fixed")
        }
    };
    let mu = at_eta(mult, lo, family == "D scaled");
    let (v, iw) = worst(&ts, &mu);
    let v = v / d_scale(&mu);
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
    let iqc_margin = -v;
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
        iqc_margin_claimed: -vc,
        family,
        multiplier: mu,
        perf_margin,
        perf_worst_f_hz: pf,
        frozen,
        ok,
    })
}
