//! Algorithm 2 (re-derived; the printed form has conjugate transposes where
//! transposes belong and a redundant second LMI): with K fixed, find the
//! largest η for which constant real multipliers of eq. (3) exist,
//! D, D̄ ⪰ 0 symmetric, E, Ē skew, such that the IQC inequality (2)
//!
//! T*Π₁₁T + T*Π₁₂ + Π₁₂ᵀT + Π₂₂ ≺ 0,  Π₁₁ = diag(η²D, ζ²D̄), Π₁₂ = diag(E, Ē),
//! Π₂₂ = −diag(D, D̄),
//!
//! holds on the grid. Constant real D, E are valid for time-varying real δ
//! (pointwise: (η² − δ²) pᵀDp + 2δ pᵀEp ≥ 0, pᵀEp = 0); a complex or
//! frequency-dependent D would not be. The multiplier is scale-free, so
//! tr D + tr D̄ = 1 normalises it (without that the solver returns 0). Each
//! η is a feasibility SDP (max s with −γ_ω M(ω) ⪰ sI), and η is bisected.

use super::lmis::{t_pq, Channel};
use super::sdp::{Sdp, SolveOptions};
use super::{CMat, Controller, LpvError, Notch, C64};
use nalgebra::DMatrix;

/// Algorithm 2's parameters.
#[derive(Debug, Clone, Copy)]
pub struct Alg2Config {
    /// The channel (as designed).
    pub channel: Channel,
    /// Relative bisection tolerance on η.
    pub rel_tol: f64,
    /// Absolute bisection tolerance on η, Hz: the bisection also stops once
    /// the bracket is narrower than this (0: only `rel_tol`).
    pub tol_hz: f64,
    /// Upper bound tried for η, Hz.
    pub eta_max_hz: f64,
    /// Required margin s > min_margin (relative) for "feasible".
    pub min_margin: f64,
    /// Solver options.
    pub solve: SolveOptions,
}

/// A multiplier of eq. (3) (D, D̄ symmetric ⪰ 0; E, Ē skew), at η.
#[derive(Debug, Clone, PartialEq)]
pub struct Multiplier {
    /// η, Hz (linearised).
    pub eta_hz: f64,
    /// ζ, Hz per sample (0 for the no-rate channel).
    pub zeta_hz: f64,
    /// D.
    pub d: DMatrix<f64>,
    /// D̄ (empty for the no-rate channel).
    pub dbar: DMatrix<f64>,
    /// E.
    pub e: DMatrix<f64>,
    /// Ē.
    pub ebar: DMatrix<f64>,
}

impl Multiplier {
    /// Algorithm 1's multiplier (16) in input-side form: D = η⁻²I, D̄ = ζ⁻²I, E = Ē = 0.
    pub fn alg1(m: usize, eta_hz: f64, ch: Channel) -> Self {
        let (zeta, nb) = match ch {
            Channel::RateBounded { zeta_hz } => (zeta_hz, m),
            Channel::NoRate => (0.0, 0),
        };
        Multiplier {
            eta_hz,
            zeta_hz: zeta,
            d: DMatrix::identity(m, m) * eta_hz.powi(-2),
            dbar: if nb > 0 {
                DMatrix::identity(m, m) * zeta.powi(-2)
            } else {
                DMatrix::zeros(0, 0)
            },
            e: DMatrix::zeros(m, m),
            ebar: DMatrix::zeros(nb, nb),
        }
    }

    /// λmax of [T; I]* Π [T; I] (< 0: the IQC inequality (2) holds at this frequency).
    pub fn iqc_value(&self, t: &CMat) -> f64 {
        let m = self.d.nrows();
        let rate = self.dbar.nrows() > 0;
        let nq = if rate { 2 * m } else { m };
        let mut p11 = DMatrix::<f64>::zeros(nq, nq);
        let mut p12 = DMatrix::<f64>::zeros(nq, nq);
        let mut p22 = DMatrix::<f64>::zeros(nq, nq);
        p11.view_mut((0, 0), (m, m))
            .copy_from(&(&self.d * self.eta_hz.powi(2)));
        p12.view_mut((0, 0), (m, m)).copy_from(&self.e);
        p22.view_mut((0, 0), (m, m)).copy_from(&(-&self.d));
        if rate {
            p11.view_mut((m, m), (m, m))
                .copy_from(&(&self.dbar * self.zeta_hz.powi(2)));
            p12.view_mut((m, m), (m, m)).copy_from(&self.ebar);
            p22.view_mut((m, m), (m, m)).copy_from(&(-&self.dbar));
        }
        let c = |x: &DMatrix<f64>| x.map(|v| C64::new(v, 0.0));
        let h =
            t.adjoint() * c(&p11) * t + t.adjoint() * c(&p12) + c(&p12.transpose()) * t + c(&p22);
        super::lmis::lambda_max(&h)
    }
}

/// Algorithm 2's outcome.
#[derive(Debug, Clone)]
pub struct Alg2Result {
    /// The largest feasible η found (≥ the start), Hz.
    pub eta_hz: f64,
    /// Its multiplier.
    pub multiplier: Multiplier,
    /// (η tried, feasible, margin s) per bisection step.
    pub steps: Vec<(f64, bool, f64)>,
    /// Total solver time, s.
    pub solve_s: f64,
}

fn sym_basis(m: usize) -> Vec<DMatrix<f64>> {
    let mut v = Vec::new();
    for a in 0..m {
        for b in a..m {
            let mut e = DMatrix::zeros(m, m);
            e[(a, b)] = 1.0;
            e[(b, a)] = 1.0;
            v.push(e);
        }
    }
    v
}

fn skew_basis(m: usize) -> Vec<DMatrix<f64>> {
    let mut v = Vec::new();
    for a in 0..m {
        for b in a + 1..m {
            let mut e = DMatrix::zeros(m, m);
            e[(a, b)] = 1.0;
            e[(b, a)] = -1.0;
            v.push(e);
        }
    }
    v
}

/// One feasibility SDP at η: the margin s and the multiplier.
fn feasibility(
    ts: &[CMat],
    m: usize,
    eta: f64,
    ch: Channel,
    opt: SolveOptions,
) -> Result<(f64, Multiplier, f64), LpvError> {
    let rate = matches!(ch, Channel::RateBounded { .. });
    let zeta = match ch {
        Channel::RateBounded { zeta_hz } => zeta_hz,
        Channel::NoRate => 0.0,
    };
    let sb = sym_basis(m);
    let kb = skew_basis(m);
    let blocks = if rate { 2 } else { 1 };
    // variables: [D (sym) | D̄ (sym) | E (skew) | Ē (skew) | s]
    let nsym = sb.len();
    let nsk = kb.len();
    let nvar = blocks * (nsym + nsk) + 1;
    let s_idx = nvar - 1;
    let nq = blocks * m;
    // Π pieces per variable: (Π₁₁, Π₁₂, Π₂₂) as nq×nq real.
    let mut pieces: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> = Vec::with_capacity(nvar - 1);
    for blk in 0..blocks {
        let w2 = if blk == 0 { eta * eta } else { zeta * zeta };
        for s in &sb {
            let (mut a, b, mut c) = (
                DMatrix::zeros(nq, nq),
                DMatrix::zeros(nq, nq),
                DMatrix::zeros(nq, nq),
            );
            a.view_mut((blk * m, blk * m), (m, m)).copy_from(&(s * w2));
            c.view_mut((blk * m, blk * m), (m, m)).copy_from(&(-s));
            pieces.push((a, b, c));
        }
    }
    for blk in 0..blocks {
        for k in &kb {
            let (a, mut b, c) = (
                DMatrix::zeros(nq, nq),
                DMatrix::zeros(nq, nq),
                DMatrix::zeros(nq, nq),
            );
            b.view_mut((blk * m, blk * m), (m, m)).copy_from(k);
            pieces.push((a, b, c));
        }
    }
    let cx = |x: &DMatrix<f64>| x.map(|v| C64::new(v, 0.0));
    let mut sdp = Sdp::new(nvar);
    for t in ts {
        let g = 1.0 / (1.0 + t.norm_squared());
        let th = t.adjoint();
        let mut fj = Vec::with_capacity(nvar);
        for (j, (a, b, c)) in pieces.iter().enumerate() {
            let mj = &th * cx(a) * t + &th * cx(b) + cx(&b.transpose()) * t + cx(c);
            fj.push((j, mj * C64::new(-g, 0.0)));
        }
        fj.push((s_idx, -CMat::identity(nq, nq)));
        sdp.add_herm_lmi(&CMat::zeros(nq, nq), &fj);
    }
    // D, D̄ ⪰ 0
    for blk in 0..blocks {
        let fj: Vec<(usize, DMatrix<f64>)> = sb
            .iter()
            .enumerate()
            .map(|(i, s)| (blk * nsym + i, s.clone()))
            .collect();
        sdp.add_real_lmi(&DMatrix::zeros(m, m), &fj);
    }
    // tr D + tr D̄ = 1
    let tr: Vec<(usize, f64)> = (0..blocks * nsym)
        .map(|j| (j, pieces[j].2.trace().abs()))
        .filter(|x| x.1 > 0.0)
        .collect();
    sdp.add_eq(-1.0, &tr);
    // s ≤ 1 keeps the problem bounded.
    sdp.add_ge(1.0, &[(s_idx, -1.0)]);
    let mut q = vec![0.0; nvar];
    q[s_idx] = -1.0;
    // The multipliers are trace-normalised (O(1)): no variable scaling here.
    let opt = SolveOptions {
        var_scale: 0.0,
        ..opt
    };
    let sol = sdp.solve(&q, opt)?;
    let x = &sol.x;
    let mat = |basis: &[DMatrix<f64>], off: usize| -> DMatrix<f64> {
        basis
            .iter()
            .enumerate()
            .fold(DMatrix::zeros(m, m), |acc, (i, b)| acc + b * x[off + i])
    };
    let d = mat(&sb, 0);
    let (dbar, e, ebar) = if rate {
        (mat(&sb, nsym), mat(&kb, 2 * nsym), mat(&kb, 2 * nsym + nsk))
    } else {
        (DMatrix::zeros(0, 0), mat(&kb, nsym), DMatrix::zeros(0, 0))
    };
    Ok((
        x[s_idx],
        Multiplier {
            eta_hz: eta,
            zeta_hz: zeta,
            d,
            dbar,
            e,
            ebar,
        },
        sol.solve_s,
    ))
}

/// Bisection on η with K fixed, starting from a feasible `eta_start_hz`
/// (Algorithm 1's η). `p2` per grid frequency (physical or scaled: T_pq is
/// invariant under the scaling), `omegas` in rad/sample.
pub fn algorithm2(
    notch: &Notch,
    omegas: &[f64],
    p2: &[CMat],
    k: &Controller,
    eta_start_hz: f64,
    cfg: &Alg2Config,
    mut progress: impl FnMut(&str),
) -> Result<Alg2Result, LpvError> {
    let m = k.size();
    let ts: Vec<CMat> = omegas
        .iter()
        .zip(p2)
        .map(|(&om, p)| t_pq(notch, om, p, k, cfg.channel))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| LpvError::Design("Φ singular on the grid: T_pq undefined".into()))?;
    let mut steps = Vec::new();
    let mut solve_s = 0.0;
    let mut try_eta = |eta: f64, steps: &mut Vec<(f64, bool, f64)>| -> Option<Multiplier> {
        match feasibility(&ts, m, eta, cfg.channel, cfg.solve) {
            Ok((s, mult, dt)) => {
                solve_s += dt;
                let ok = s > cfg.min_margin;
                steps.push((eta, ok, s));
                progress(&format!(
                    "Algorithm 2: η = {eta:.4} Hz: margin {s:.3e} ({})",
                    if ok { "feasible" } else { "infeasible" }
                ));
                ok.then_some(mult)
            }
            Err(e) => {
                steps.push((eta, false, f64::NAN));
                progress(&format!(
                    "Algorithm 2: η = {eta:.4} Hz: {e} (taken as infeasible)"
                ));
                None
            }
        }
    };
    let mut lo = eta_start_hz;
    let mut best = match try_eta(lo, &mut steps) {
        Some(mu) => mu,
        None => {
            // Algorithm 1's own multiplier is feasible by construction; if the
            // solver disagrees, fall back to it.
            Multiplier::alg1(m, lo, cfg.channel)
        }
    };
    let mut hi = (2.0 * lo).min(cfg.eta_max_hz);
    // grow
    while hi < cfg.eta_max_hz {
        match try_eta(hi, &mut steps) {
            Some(mu) => {
                best = mu;
                lo = hi;
                hi = (2.0 * hi).min(cfg.eta_max_hz);
            }
            None => break,
        }
    }
    while (hi - lo) > cfg.rel_tol * lo && (hi - lo) > cfg.tol_hz {
        let mid = 0.5 * (lo + hi);
        match try_eta(mid, &mut steps) {
            Some(mu) => {
                best = mu;
                lo = mid;
            }
            None => hi = mid,
        }
    }
    Ok(Alg2Result {
        eta_hz: lo,
        multiplier: best,
        steps,
        solve_s,
    })
}
