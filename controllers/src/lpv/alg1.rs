//! Algorithm 1: minimise t = η⁻² (the printed "max η" with U = diag(η⁻², ζ⁻²)
//! is linear in t) subject to the stability and performance LMIs around
//! K_c ([`super::lmis`]) and the steady-state gain constraint (19), read as
//! the Hermitian part of X(1) − g_min Y(1) ⪰ 0 at DC; K_c = 0 first (the
//! plant is stable), then K_c = the last iterate until η stops growing.
//! Each solve is followed by a check of the exact (not linearised) LMIs on
//! a grid `fine_factor` times finer; the worst violators (local maxima) are
//! added to the grid and the SDP re-solved. After each iterate, the frozen
//! closed loop at θ̄ must be stable on the given plant (T_pq ∈ RH∞).

use super::closed_loop::DiscreteStateSpace;
use super::grid::{design_grid, refine, GridConfig};
use super::lmis::{
    performance_lmi, performance_violation, stability_lmi, stability_violation, t_from_solver,
    Channel, LocalLayout, Param,
};
use super::poly::Layout;
use super::sdp::{Sdp, SolveOptions};
use super::{Controller, DesignData, FreqPoint, LpvError, Notch};
use nalgebra::DMatrix;

/// Re-export: which stability channel.
pub type RateModel = Channel;

/// Algorithm 1's parameters.
#[derive(Debug, Clone)]
pub struct Alg1Config {
    /// Order n of X and Y.
    pub order: usize,
    /// Rate-bounded (ζ) or the no-rate baseline.
    pub channel: Channel,
    /// Performance weight W (linear; the paper's −10 dB is 0.316). 0: no performance LMI.
    pub w: f64,
    /// g_min of (19), in the scaled units of [`super::data`].
    pub g_min: f64,
    /// Outer iterations at most.
    pub max_iter: usize,
    /// Stop when η grows by less than this fraction.
    pub eps_rel: f64,
    /// Grid placement.
    pub grid: GridConfig,
    /// Fine-check grid factor (10).
    pub fine_factor: usize,
    /// Violator rounds per iteration at most.
    pub max_refinements: usize,
    /// Violators added per round.
    pub add_per_refinement: usize,
    /// Accepted relative violation of the exact LMIs on the fine grid.
    pub violation_tol: f64,
    /// Solver options.
    pub solve: SolveOptions,
}

/// One accepted iterate.
#[derive(Debug, Clone)]
pub struct Alg1Iteration {
    /// η of this iterate, Hz (linearised).
    pub eta_hz: f64,
    /// clarabel's status (Solved / AlmostSolved).
    pub status: String,
    /// Design-grid size of the last solve.
    pub grid_len: usize,
    /// Solver wall time summed over the violator rounds, s.
    pub solve_s: f64,
    /// Violator rounds used.
    pub refinements: usize,
    /// Worst relative violation of the exact stability LMI on the fine grid.
    pub fine_stab_violation: f64,
    /// Worst performance violation (σ̄² − 1) on the fine grid.
    pub fine_perf_violation: f64,
    /// Spectral radius of the frozen loop at θ̄ (< 1: stabilising).
    pub radius_at_theta_bar: f64,
    /// The data-only check at θ̄: closed-loop poles outside the unit circle
    /// from the generalised Nyquist count on the FRF data ([`super::nyquist`]);
    /// Err: the count was refused (and why).
    pub nyquist_unstable: Result<i64, String>,
}

/// Algorithm 1's outcome.
#[derive(Debug, Clone)]
pub struct Alg1Result {
    /// The controller in scaled units (X_s = σ_p X).
    pub k_scaled: Controller,
    /// The controller in physical units (N per m/s²).
    pub k: Controller,
    /// η of the final iterate, Hz.
    pub eta_hz: f64,
    /// Accepted iterates.
    pub iterations: Vec<Alg1Iteration>,
    /// The final design grid, Hz.
    pub grid_hz: Vec<f64>,
    /// Why it stopped.
    pub stop_reason: String,
    /// Rows and nonzeros of the last SDP.
    pub sdp_size: (usize, usize),
}

/// Build one SDP of Algorithm 1 on `pts` around `kc` (scaled units).
/// Variables `[t, X₀ … Xₙ, Y₁ … Yₙ]` ([`Layout`]), then, when
/// `cfg.solve.lifted`, 4m² local reals per frequency ([`LocalLayout`]):
/// each frequency's cones see only its own X(e^{jω}), Y(e^{jω}) and t, and
/// 4m² sparse equality rows (n + 2 nonzeros each) tie them to the
/// coefficients, so the KKT factorisation eliminates each frequency locally
/// and only the coefficients' (18n + 10)² block is dense.
pub fn build_sdp(
    l: &Layout,
    notch: &Notch,
    pts: &[FreqPoint],
    kc: &Controller,
    cfg: &Alg1Config,
) -> Sdp {
    let nloc = 4 * l.m * l.m;
    let nvar = if cfg.solve.lifted {
        l.len() + nloc * pts.len()
    } else {
        l.len()
    };
    let mut sdp = Sdp::new(nvar);
    for (k, fp) in pts.iter().enumerate() {
        let param = if cfg.solve.lifted {
            let ll = LocalLayout {
                base: l.len() + k * nloc,
                m: l.m,
            };
            sdp.add_eqs(&ll.ties(l, fp.omega));
            Param::Local { base: ll.base }
        } else {
            Param::Coefficients
        };
        let s = stability_lmi(
            l,
            notch,
            fp,
            kc,
            cfg.channel,
            param,
            cfg.solve.eta_ref_hz,
            cfg.solve.compact_rate,
        );
        sdp.add_herm_lmi(&s.f0, &s.fj);
        if cfg.w > 0.0 {
            if let Some(p) = performance_lmi(l, notch, fp, kc, cfg.w, param) {
                sdp.add_herm_lmi(&p.f0, &p.fj);
            }
        }
    }
    // (19): sym(X(1)) − g_min sym(Y(1)) ⪰ 0, Y₀ = I.
    let m = l.m;
    let f0 = DMatrix::<f64>::identity(m, m) * (-cfg.g_min);
    let mut fj = Vec::new();
    for i in 0..=l.n {
        for a in 0..m {
            for b in 0..m {
                let mut e = DMatrix::<f64>::zeros(m, m);
                e[(a, b)] += 0.5;
                e[(b, a)] += 0.5;
                fj.push((l.x(i, a, b), e.clone()));
                if i >= 1 {
                    fj.push((l.y(i, a, b), e * (-cfg.g_min)));
                }
            }
        }
    }
    sdp.add_real_lmi(&f0, &fj);
    // Trust region |coefficient − K_c's| ≤ R (SolveOptions::trust_radius).
    let r = cfg.solve.trust_radius;
    if r > 0.0 {
        let mut rows = Vec::with_capacity(2 * (2 * l.n + 1) * m * m);
        for i in 0..=l.n {
            for a in 0..m {
                for b in 0..m {
                    let mut cols = vec![(l.x(i, a, b), kc.x[i][(a, b)])];
                    if i >= 1 {
                        cols.push((l.y(i, a, b), kc.y[i][(a, b)]));
                    }
                    for (col, c) in cols {
                        // R − (x − c) ≥ 0 and R + (x − c) ≥ 0.
                        rows.push((r + c, vec![(col, -1.0)]));
                        rows.push((r - c, vec![(col, 1.0)]));
                    }
                }
            }
        }
        sdp.add_ges(&rows);
    }
    sdp
}

/// Worst exact violations on `pts` for K (scaled) at t: per point
/// (relative stability violation, performance violation).
pub fn violations(
    notch: &Notch,
    pts: &[FreqPoint],
    k: &Controller,
    cfg: &Alg1Config,
    t: f64,
) -> Vec<(f64, f64)> {
    pts.iter()
        .map(|fp| {
            let s = stability_violation(notch, fp, k, cfg.channel, t) / t;
            let p = if cfg.w > 0.0 {
                performance_violation(notch, fp, k, cfg.w)
            } else {
                f64::NEG_INFINITY
            };
            (s, p)
        })
        .collect()
}

/// Local maxima of the violation above `tol`, worst first.
fn violators(fine: &[f64], v: &[(f64, f64)], tol: f64, count: usize) -> Vec<f64> {
    let score: Vec<f64> = v.iter().map(|(s, p)| s.max(*p)).collect();
    let mut c: Vec<(f64, f64)> = (0..score.len())
        .filter(|&i| score[i] > tol)
        .filter(|&i| {
            (i == 0 || score[i] >= score[i - 1])
                && (i + 1 == score.len() || score[i] >= score[i + 1])
        })
        .map(|i| (score[i], fine[i]))
        .collect();
    c.sort_by(|a, b| b.0.total_cmp(&a.0));
    c.into_iter().take(count).map(|x| x.1).collect()
}

/// Run Algorithm 1 from `k0` (None: K_c = 0). `plant`: the state-space P2
/// for the frozen-θ̄ stability check of every iterate (physical units).
pub fn algorithm1(
    data: &DesignData,
    notch: &Notch,
    cfg: &Alg1Config,
    plant: Option<&DiscreteStateSpace>,
    k0: Option<&Controller>,
    mut progress: impl FnMut(&str),
) -> Result<Alg1Result, LpvError> {
    let m = data.m();
    let l = Layout { m, n: cfg.order };
    let (lo, hi) = data.range_hz();
    let modes = data.peaks_hz(cfg.grid.max_modes);
    let mut grid = design_grid(&cfg.grid, lo, hi, notch.rho_bar_hz, &modes);
    if grid.len() < 2 * cfg.order + 1 {
        return Err(LpvError::Input(format!(
            "design grid of {} points is smaller than 2n + 1 = {}",
            grid.len(),
            2 * cfg.order + 1
        )));
    }
    let mut kc = match k0 {
        Some(k) => k.clone(),
        None => Controller::zero(m, cfg.order),
    };
    let mut iterations: Vec<Alg1Iteration> = Vec::new();
    let mut stop_reason = format!("{} iterations", cfg.max_iter);
    let mut sdp_size = (0, 0);
    let mut eta_prev = 0.0;
    let tb = notch.theta_bar();
    for it in 1..=cfg.max_iter {
        let mut g = grid.clone();
        let mut solve_s = 0.0;
        let mut last = None;
        // τ = η_ref² t (lmis::stability_lmi): the previous iterate's η from
        // iteration 2 on, so that τ ≈ 1 at the optimum (only when scaling is
        // on: η_ref = 0 keeps every SDP unscaled).
        let mut icfg = cfg.clone();
        if let (Some(prev), true) = (iterations.last(), cfg.solve.eta_ref_hz > 0.0) {
            icfg.solve.eta_ref_hz = prev.eta_hz;
        }
        for r in 0..=cfg.max_refinements {
            let pts = data.points(&g);
            let sdp = build_sdp(&l, notch, &pts, &kc, &icfg);
            sdp_size = (sdp.rows(), sdp.nnz());
            let mut q = vec![0.0; sdp.nvar()];
            q[Layout::T] = 1.0;
            let wall0 = std::time::Instant::now();
            let sol = match sdp.solve(&q, icfg.solve) {
                Ok(s) => s,
                Err(e) => {
                    last = None;
                    progress(&format!("iteration {it}: {e}"));
                    break;
                }
            };
            solve_s += sol.solve_s;
            let chk = sdp.check(&sol.x);
            let t = t_from_solver(
                sol.x[Layout::T],
                cfg.channel,
                icfg.solve.eta_ref_hz,
                icfg.solve.compact_rate,
            )
            .max(1e-300);
            let k = l.controller(&sol.x);
            let fine = refine(&g, cfg.fine_factor, lo, hi);
            let v = violations(notch, &data.points(&fine), &k, cfg, t);
            let ws = v.iter().fold(f64::NEG_INFINITY, |a, x| a.max(x.0));
            let wp = v.iter().fold(f64::NEG_INFINITY, |a, x| a.max(x.1));
            progress(&format!(
                "iteration {it} round {r}: η = {:.4} Hz ({}, {} it, {:.1} s solve, {:.1} s wall with retries, {} freqs, res p/d {:.1e}/{:.1e}, gap {:.1e}, min cone eig {:.1e}, retries {}), fine-grid violation stab {ws:.2e} perf {wp:.2e}",
                t.powf(-0.5),
                sol.status,
                sol.iterations,
                sol.solve_s,
                wall0.elapsed().as_secs_f64(),
                g.len(),
                sol.res_primal,
                sol.res_dual,
                sol.gap_rel,
                chk.min_psd_eig,
                sol.retries
            ));
            let add = violators(&fine, &v, cfg.violation_tol, cfg.add_per_refinement);
            let radius = match plant {
                Some(p) => p.radius(&k.scaled_x(1.0 / data.p2_scale), notch, tb)?,
                None => f64::NAN,
            };
            let p_at = |f: f64| data.at(f).p2;
            let nyq = super::nyquist::nyquist_count(
                notch,
                notch.rho_bar_hz,
                &k,
                &p_at,
                &fine,
                &data.nyquist_config(),
            )
            .map(|c| c.closed_loop_unstable)
            .map_err(|e| e.to_string());
            progress(&format!(
                "iteration {it} round {r}: frozen θ̄: spectral radius {radius:.5} (emulator model), Nyquist count on the FRF data: {}",
                match &nyq {
                    Ok(z) => format!("{z} closed-loop poles outside the unit circle"),
                    Err(e) => e.clone(),
                }
            ));
            last = Some((k, t, sol.status, ws, wp, r, radius, nyq));
            // Re-solve with the violators while the fine check fails or the
            // iterate does not stabilise (a grid that is too coarse).
            if add.is_empty() || r == cfg.max_refinements {
                break;
            }
            g.extend(add);
            g = super::grid::tidy(g, lo, hi);
        }
        let Some((k, t, status, ws, wp, r, radius, nyquist_unstable)) = last else {
            stop_reason = format!("iteration {it}: the SDP failed (infeasible or numerical error)");
            if iterations.is_empty() {
                return Err(LpvError::Solver(stop_reason));
            }
            break;
        };
        // Without a plant model the data-only count decides; with one, the
        // eigenvalues do (a disagreement is logged above, beside each other).
        let nyq_unstable = plant.is_none() && matches!(nyquist_unstable, Ok(z) if z != 0);
        if radius >= 1.0 || nyq_unstable {
            stop_reason = format!(
                "iteration {it}: the iterate does not stabilise (radius {radius:.4} at θ̄, Nyquist {nyquist_unstable:?})"
            );
            progress(&stop_reason);
            if iterations.is_empty() {
                return Err(LpvError::Design(stop_reason));
            }
            break;
        }
        let eta = t.powf(-0.5);
        iterations.push(Alg1Iteration {
            eta_hz: eta,
            status,
            grid_len: g.len(),
            solve_s,
            refinements: r,
            fine_stab_violation: ws,
            fine_perf_violation: wp,
            radius_at_theta_bar: radius,
            nyquist_unstable,
        });
        grid = g;
        kc = k;
        if eta - eta_prev < cfg.eps_rel * eta {
            stop_reason = format!("η grew by less than {} at iteration {it}", cfg.eps_rel);
            break;
        }
        eta_prev = eta;
    }
    let eta_hz = iterations.last().map(|i| i.eta_hz).unwrap_or(0.0);
    Ok(Alg1Result {
        k: kc.scaled_x(1.0 / data.p2_scale),
        k_scaled: kc,
        eta_hz,
        iterations,
        grid_hz: grid,
        stop_reason,
        sdp_size,
    })
}

/// Algorithm 1's rate-bounded series derived from the no-rate series
/// instead of solved (design TOML `alg1_from_norate`).
///
/// Derivation. Both stability LMIs (the Schur form of T_pq*T_pq ⪯ U, with
/// the multiplier (16) in input-side form, and ref. [17]'s) bound the same
/// rank-m term after the linearisation (7) of ΦΦ* around Φ_c:
///
/// - rate-bounded: U = diag(tI, ζ⁻²I), B = √2·cβN̄Y[z⁻¹I, I], and
///   [[U, B*], [B, L]] ⪰ 0 ⟺ L ⪰ BU⁻¹B* = 2|cβN̄|²(t⁻¹ + ζ²)·YY*
///   (|z⁻¹| = 1 on the unit circle);
/// - no-rate: B₀ = cβN̄Y, [[t₀I, B₀*], [B₀, L]] ⪰ 0 ⟺ L ⪰ |cβN̄|²t₀⁻¹·YY*,
///
/// with the same L = ΦΦ_c* + Φ_cΦ* − Φ_cΦ_c* (eq. 7) at every frequency.
/// The performance LMI (eq. 15 with W) and (19) do not contain t. So the
/// feasible sets in (X, Y) coincide when t₀⁻¹ = 2(t⁻¹ + ζ²), i.e.
///
///   η² = η₀²/2 − ζ²   (t = η⁻², t₀ = η₀⁻²),
///
/// a strictly increasing map: minimising t and minimising t₀ have the same
/// minimisers K from the same K_c, on every grid. The compact rate LMI
/// ([`super::lmis::stability_lmi`], `compact_rate`) is literally the no-rate
/// LMI with σ = (t⁻¹ + ζ²)⁻¹ = 2t₀ and the gain √2cβ, a congruence of it, so
/// the two interior-point runs solve the same problem. The series is
/// derived iterate by iterate: iterate i of Algorithm 1 starts from K_c =
/// iterate i − 1, which is the no-rate iterate i − 1, so the whole chain
/// (grids, violators, frozen-θ̄ checks) is the no-rate one; only the stop
/// rule is the no-rate series' (its relative η growth). Needs η₀² > 2ζ²
/// (otherwise the rate-bounded SDP is infeasible: η² ≤ 0).
pub fn rate_bounded_from_norate(norate: &Alg1Result, zeta_hz: f64) -> Result<Alg1Result, LpvError> {
    let map = |eta0: f64| -> Result<f64, LpvError> {
        let e2 = 0.5 * eta0 * eta0 - zeta_hz * zeta_hz;
        if e2 > 0.0 {
            Ok(e2.sqrt())
        } else {
            Err(LpvError::Design(format!(
                "Algorithm 1 from the no-rate series: η₀ = {eta0} Hz ≤ √2·ζ = {} Hz, the rate-bounded SDP is infeasible",
                std::f64::consts::SQRT_2 * zeta_hz
            )))
        }
    };
    let mut iterations = Vec::with_capacity(norate.iterations.len());
    for it in &norate.iterations {
        let mut i = it.clone();
        i.eta_hz = map(it.eta_hz)?;
        i.status = format!("{} (derived from the no-rate SDP)", it.status);
        iterations.push(i);
    }
    Ok(Alg1Result {
        k_scaled: norate.k_scaled.clone(),
        k: norate.k.clone(),
        eta_hz: map(norate.eta_hz)?,
        iterations,
        grid_hz: norate.grid_hz.clone(),
        stop_reason: format!(
            "derived from the no-rate series, η² = η₀²/2 − ζ² ({})",
            norate.stop_reason
        ),
        sdp_size: norate.sdp_size,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lpv::grid::GridConfig;
    use crate::lpv::{CMat, C64};

    /// A 3×3 stand-in plant: a fixed real mixing of three lightly damped
    /// second-order sections with one sample of delay.
    fn plant(f_hz: f64, ts_s: f64) -> CMat {
        let z1 = C64::from_polar(1.0, -2.0 * std::f64::consts::PI * f_hz * ts_s);
        let modes = [(9.5, 0.97), (25.4, 0.95), (41.0, 0.96)];
        let mix = DMatrix::from_row_slice(3, 3, &[1.0, 0.3, -0.2, 0.1, 0.8, 0.25, -0.15, 0.2, 1.1]);
        let mut d = CMat::zeros(3, 3);
        for (i, (fm, r)) in modes.iter().enumerate() {
            let c = 2.0 * r * (2.0 * std::f64::consts::PI * fm * ts_s).cos();
            d[(i, i)] = z1 * 0.05 / (C64::new(1.0, 0.0) - z1 * c + z1 * z1 * (r * r));
        }
        mix.map(|v| C64::new(v, 0.0)) * d
    }

    /// The stand-in plant's exact FRF at 1 kHz, the 60 Hz notch and a small grid.
    fn stand_in() -> (DesignData, Notch, GridConfig) {
        let ts = 1e-3;
        let freqs: Vec<f64> = (1..480).map(|f| f as f64).collect();
        let p2: Vec<CMat> = freqs.iter().map(|&f| plant(f, ts)).collect();
        let data = DesignData::new(ts, freqs, p2.clone(), p2).unwrap();
        let notch = Notch {
            beta: 0.997,
            rho_bar_hz: 60.0,
            ts_s: ts,
        };
        let grid = GridConfig {
            n_base: 24,
            notch_span_hz: 1.0,
            notch_step_hz: 0.5,
            max_modes: 1,
            mode_span_hz: 0.5,
            mode_step_hz: 0.5,
        };
        (data, notch, grid)
    }

    #[test]
    fn lifted_and_direct_sdps_agree() {
        let (data, notch, grid) = stand_in();
        let (lo, hi) = data.range_hz();
        let pts = data.points(&design_grid(&grid, lo, hi, 60.0, &data.peaks_hz(1)));
        let order = 3;
        let l = Layout { m: 3, n: order };
        let mut eta = Vec::new();
        // Direct, lifted, lifted with τ = η_ref² t (η_ref = 2 Hz), compact,
        // and with the variable scaling and an inactive trust region (the
        // coefficients stay well inside R = 10⁴ here).
        for (lifted, eta_ref_hz, compact_rate, var_scale, trust_radius) in [
            (false, 0.0, false, 0.0, 0.0),
            (true, 0.0, false, 0.0, 0.0),
            (true, 2.0, false, 0.0, 0.0),
            (true, 2.0, true, 0.0, 0.0),
            (true, 2.0, false, 100.0, 1e4),
        ] {
            let cfg = Alg1Config {
                order,
                channel: Channel::RateBounded { zeta_hz: 1.0 },
                w: 10f64.powf(-0.5),
                g_min: 0.01,
                max_iter: 1,
                eps_rel: 0.01,
                grid: grid.clone(),
                fine_factor: 10,
                max_refinements: 0,
                add_per_refinement: 0,
                violation_tol: 1e-3,
                solve: SolveOptions {
                    chordal: false,
                    lifted,
                    eta_ref_hz,
                    compact_rate,
                    var_scale,
                    trust_radius,
                    ..SolveOptions::default()
                },
            };
            let sdp = build_sdp(&l, &notch, &pts, &Controller::zero(3, order), &cfg);
            let mut q = vec![0.0; sdp.nvar()];
            q[Layout::T] = 1.0;
            let sol = sdp.solve(&q, cfg.solve).unwrap();
            let chk = sdp.check(&sol.x);
            assert!(
                chk.min_psd_eig > -1e-7 && chk.max_eq_residual < 1e-7,
                "lifted {lifted}, η_ref {eta_ref_hz}: {chk:?}"
            );
            let t = t_from_solver(sol.x[Layout::T], cfg.channel, eta_ref_hz, compact_rate);
            // The controller must meet its own linearised LMIs (K_c = 0: exact
            // violations are bounded by the linearised ones): check the exact
            // stability condition on the design grid at the returned t.
            let k = l.controller(&sol.x);
            let worst = violations(&notch, &pts, &k, &cfg, t)
                .iter()
                .fold(f64::NEG_INFINITY, |a, v| a.max(v.0));
            assert!(worst < 1e-5, "lifted {lifted}: exact violation {worst}");
            eta.push(t.powf(-0.5));
        }
        for (name, e) in [
            ("lifted", eta[1]),
            ("lifted, scaled", eta[2]),
            ("lifted, scaled, compact", eta[3]),
            ("lifted, scaled, var_scale, trust region", eta[4]),
        ] {
            let rel = (eta[0] - e).abs() / eta[0];
            assert!(rel < 1e-5, "η direct {} vs {name} {e}: {rel:.2e}", eta[0]);
        }
    }

    /// `rate_bounded_from_norate`: Algorithm 1 solved directly (compact and
    /// 6m-row rate LMI) against the series derived from the no-rate one, from
    /// the same K_c: K_c = 0 (the first iterate) and K_c = the no-rate first
    /// iterate (a second iterate around K_c ≠ 0); η and K(e^{jω}) on the grid.
    #[test]
    fn rate_bounded_series_derived_from_norate_matches_direct() {
        let (data, notch, grid) = stand_in();
        let zeta_hz = 1.0;
        // τ = η_ref² t scaled to the η each SDP will reach (as Algorithm 1
        // does from its second iterate on): unscaled or badly scaled, the
        // two "Solved" answers stop far apart (13 % at η ≈ 60 Hz with
        // η_ref = 2 Hz, measured), a solver-accuracy effect, not a different
        // problem.
        let cfg = |channel: Channel, compact_rate: bool, eta_ref_hz: f64| Alg1Config {
            order: 3,
            channel,
            w: 10f64.powf(-0.5),
            g_min: 0.01,
            max_iter: 1,
            eps_rel: 0.01,
            grid: grid.clone(),
            fine_factor: 10,
            max_refinements: 0,
            add_per_refinement: 0,
            violation_tol: 1e-3,
            solve: SolveOptions {
                chordal: false,
                lifted: true,
                eta_ref_hz,
                compact_rate,
                ..SolveOptions::default()
            },
        };
        let run = |c: &Alg1Config, k0: Option<&Controller>| {
            algorithm1(&data, &notch, c, None, k0, |_| {}).unwrap()
        };
        let first = run(&cfg(Channel::NoRate, false, 2.0), None);
        // The η_ref of the second SDP: the η the first one reached (no-rate
        // η₀ for the no-rate SDP, its rate-bounded image for the direct one).
        let second = rate_bounded_from_norate(&first, zeta_hz).unwrap();
        for (kc, ref0, ref1, eta_tol) in [
            (None, 2.0, 2.0, ETA_TOL),
            (
                Some(&first.k_scaled),
                first.eta_hz,
                second.eta_hz,
                ETA_TOL_KC,
            ),
        ] {
            let norate = run(&cfg(Channel::NoRate, false, ref0), kc);
            let derived = rate_bounded_from_norate(&norate, zeta_hz).unwrap();
            let pts = data.points(&derived.grid_hz);
            for compact in [true, false] {
                let direct = run(&cfg(Channel::RateBounded { zeta_hz }, compact, ref1), kc);
                let rel = (direct.eta_hz - derived.eta_hz).abs() / direct.eta_hz;
                let mut worst = 0.0f64;
                for fp in &pts {
                    let kd = direct.k_scaled.k_at(fp.omega).unwrap();
                    let ke = derived.k_scaled.k_at(fp.omega).unwrap();
                    worst = worst.max((&kd - &ke).norm() / ke.norm().max(1e-12));
                }
                eprintln!(
                    "K_c {}, compact {compact}: η direct {} derived {} ({rel:.2e}), K(e^jω) {worst:.2e}",
                    if kc.is_some() { "≠ 0" } else { "= 0" },
                    direct.eta_hz,
                    derived.eta_hz
                );
                assert!(rel < eta_tol, "compact {compact}: η {rel:.2e} apart");
                assert!(worst < K_TOL, "compact {compact}: K {worst:.2e} apart");
                // The derived K meets the exact rate-bounded stability LMI at
                // the derived η on the design grid (the linearisation (7) is
                // an inner approximation, so the exact condition holds where
                // the linearised one does), as the directly solved K does.
                let rc = cfg(Channel::RateBounded { zeta_hz }, compact, ref1);
                for (name, r) in [("derived", &derived), ("direct", &direct)] {
                    let v = violations(&notch, &pts, &r.k_scaled, &rc, r.eta_hz.powi(-2))
                        .iter()
                        .fold(f64::NEG_INFINITY, |a, x| a.max(x.0).max(x.1));
                    assert!(
                        v < 1e-5,
                        "{name} K, compact {compact}: exact violation {v:.2e}"
                    );
                }
            }
        }
    }

    /// η agreement. clarabel stops at tol_gap = 1e-8 on τ = η_ref²t, but its
    /// residuals are relative to ‖x‖ (the coefficients, ≫ τ), and "Solved"
    /// points of this problem differ from the optimum by ≈ 1e-5 relative in
    /// η at n = 3 (measured: 1.8e-5 and 2.0e-5 between the direct and the
    /// derived η, compact and 6m-row form; docs/mivida-design.md found
    /// ≈ 5e-3 at n = 8 for the same reason): 1e-4.
    const ETA_TOL: f64 = 1e-4;
    /// The same around K_c ≠ 0, where the stand-in's η jumps to ≈ 90 Hz and
    /// t ≈ 1e-4 is 10× off the η_ref scaling: measured 5.6e-3 (compact) and
    /// 4.0e-4 (6m-row form) apart, on either side of the derived η, the
    /// order-8 solver-accuracy effect of docs/mivida-design.md: 1e-2.
    const ETA_TOL_KC: f64 = 1e-2;
    /// K agreement. The optimal value is unique, the minimiser is not: the
    /// optimal face is flat in most of the 18n coefficients (only the
    /// active frequencies' constraints pin K), and two interior-point runs
    /// stop at different points of it. Measured at n = 3, K_c = 0: 2.3e-2
    /// relative in K(e^{jω}) between two runs of the *same* SDP up to a
    /// congruence (the compact form), at η 1.8e-5 apart. So K is compared
    /// loosely (0.11 measured around K_c ≠ 0: 0.25), and what matters is
    /// checked exactly: the derived K meets the rate-bounded LMIs at the
    /// derived η (above).
    const K_TOL: f64 = 0.25;
}
