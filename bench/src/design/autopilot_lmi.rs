//! The autopilot's LMI certificate (the autopilot paper's Lemma 1 / eq. (8)
//! and Theorem 1 / conditions (24)) and the scheduling-rate bound (41).
//!
//! At each frozen Mach ρ of a grid of region i (see [`LmiRegion`]), the loop
//! of C_i = (K_i, L_i) with the run-time shaped plant G_s(ρ) (the airframe
//! linearised at α₀ and ρ, shaped with the weights interpolated at ρ, as the
//! flown controller does) and the Glover–McFarlane channel
//! ([`controllers::robust::ObserverLoop::glover_mcfarlane`]). One SDP
//! (clarabel, [`controllers::robust::solve_common_p`]) for a common P and
//! Q_1..Q_q, minimising Σ g_i with F ⪯ −ε I. The certificate is then
//! re-checked outside the solver: each matrix (8) assembled from the returned
//! P, Q_i, g_i, its largest eigenvalue by `SymmetricEigen`; the certificate
//! holds only if every one is < 0.
//!
//! If the SDP is infeasible, the relaxed problem (min t with F ⪯ t I,
//! ε I ⪯ P, Q_i ⪯ `lmi_bound` I, g_i ≤ `lmi_g_max`) says by how much.
//!
//! Rate bound. Eq. (41) is garbled in the OCR and not dimensionless as
//! printed (a Mach interval over a norm of Q). Re-derived from (27)–(30) and
//! the proof's Lyapunov function V = ξᵀ diag(P⁻¹, Q(ρ)) ξ in the error
//! coordinates (10): with P common, in the overlap [b_i, c_i] the matrix (8)
//! of the interpolated controller (26) is exactly μ F_i(ρ) + (1 − μ) F_{i+1}(ρ)
//! (F_j: (8) of C_j at ρ; the paper's (30)), and a time-varying ρ adds
//! dQ/dt = ρ̇ (Q_{i+1} − Q_i)/(c_i − b_i) to its (2,2) block (E: that block's
//! selector), D_i = E (Q_{i+1} − Q_i) E/(c_i − b_i). The matrix is affine
//! in ρ̇ and in μ, so if F_j(ρ) ± r_i D_i ≺ 0 for j = i, i+1 at every ρ of
//! the overlap, V̇ keeps the dissipation inequality (exponential stability
//! and the level g_m of the LPV loop (27)) for every |ρ̇| < r_i, and
//!
//! ```text
//! rate_bound = min_i r_i,   r_i = sup { r : max eig(F_j(ρ) ± r D_i) < 0 }
//! ```
//!
//! (bisection on eigenvalues of the assembled matrices, on the overlap's
//! grid). It is (41)'s (c_i − b_i)/‖Q_{i+1} − Q_i‖ with the margin of
//! (8) that the printed bound leaves out, and coordinate-free.
//! Outside the overlaps Q is constant and P common: no rate limit. The
//! paper's literal min (c_i − b_i)/‖Q_{i+1} − Q_i‖₂ is reported beside it.

use controllers::robust::{lmi8, max_eig, solve_common_p, CommonPError, Objective, ObserverLoop};
use nalgebra::DMatrix;
use plant_emulators::missile::{AirframeModel, MissileParams};
use serde::Deserialize;

use super::autopilot::{shaped_plant, weights_at, AutopilotDesignConfig, PointDesign};
use crate::BenchError;

/// Where LMI (8) is imposed for C_i.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LmiRegion {
    /// Where law (26) flies C_i: [b_{i−1}, c_i] (b_0 = M_1, c_q = M_q), what
    /// the proof of Theorem 1 (parts A–C) uses.
    Active,
    /// All of U_i ∩ [M_1, M_q], as (24) is stated.
    Covering,
}

/// The certificate and what it gives.
#[derive(Debug, Clone)]
pub struct LmiCertificate {
    /// Did the SDP (min Σ g_i, strict with ε) return a solution?
    pub feasible: bool,
    /// Clarabel's status of that SDP.
    pub status: String,
    /// Common P (of the SDP, or of the relaxed problem when infeasible).
    pub p: DMatrix<f64>,
    /// Q_i.
    pub q: Vec<DMatrix<f64>>,
    /// g_i.
    pub g: Vec<f64>,
    /// g_i of the first stage (min Σ g_i).
    pub g_first_stage: Vec<f64>,
    /// (region, Mach, largest eigenvalue of the assembled (8)), per grid point.
    pub checks: Vec<(usize, f64, f64)>,
    /// max of the largest eigenvalues (< 0: certificate holds).
    pub worst_max_eig: f64,
    /// Every assembled matrix negative definite (margin −worst_max_eig > 0)
    /// and the SDP solved.
    pub ok: bool,
    /// The relaxed problem's t when infeasible (NaN otherwise).
    pub relaxed_t: f64,
    /// The loops (region, Mach, loop), for the JSON cross-check.
    pub loops: Vec<(usize, f64, ObserverLoop)>,
    /// The regions' Mach intervals.
    pub regions: Vec<[f64; 2]>,
    /// Solver time, s.
    pub solve_time_s: f64,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// The Q_i of a certificate that holds (None if it does not), for the run
/// time. The SDP takes seconds, so the answer is cached in the system's
/// temporary directory under a hash of everything it depends on (the design
/// configuration, the plant's parameters, the overlaps): a campaign of many
/// flights solves it once. A missing or unreadable cache entry is recomputed.
pub fn certified_q(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    designs: &[PointDesign],
    overlaps: &[[f64; 2]],
    u: &[[f64; 2]],
) -> Result<Option<Vec<DMatrix<f64>>>, BenchError> {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    format!(
        "{cfg:?}|{params:?}|{overlaps:?}|{u:?}|{}",
        env!("CARGO_PKG_VERSION")
    )
    .hash(&mut h);
    let path =
        std::env::temp_dir().join(format!("hilbench-autopilot-lmi-{:016x}.json", h.finish()));
    let n = controllers::autopilot::NS;
    if let Ok(text) = std::fs::read_to_string(&path) {
        if let Ok(v) = serde_json::from_str::<Option<Vec<Vec<f64>>>>(&text) {
            if v.as_ref()
                .is_none_or(|q| q.len() == designs.len() && q.iter().all(|x| x.len() == n * n))
            {
                return Ok(v.map(|q| {
                    q.iter()
                        .map(|x| DMatrix::from_column_slice(n, n, x))
                        .collect()
                }));
            }
        }
    }
    let cert = certify(model, params, cfg, designs, overlaps, u)?;
    let q = cert.ok.then_some(cert.q);
    let flat: Option<Vec<Vec<f64>>> = q
        .as_ref()
        .map(|q| q.iter().map(|x| x.as_slice().to_vec()).collect());
    // Best effort: a failed write only costs the next run the solve.
    let _ = serde_json::to_string(&flat).map(|t| std::fs::write(&path, t));
    Ok(q)
}

/// The certificate as JSON (DIR/lmi.json): every loop's matrices, the
/// solver's P, Q_i, g_i and the Rust eigenvalue check, for the independent
/// re-check in tests/python/autopilot_lmi_check.py.
pub fn to_json(cert: &LmiCertificate, eps: f64) -> serde_json::Value {
    use serde_json::json;
    let m = |x: &DMatrix<f64>| {
        (0..x.nrows())
            .map(|i| (0..x.ncols()).map(|j| x[(i, j)]).collect::<Vec<f64>>())
            .collect::<Vec<_>>()
    };
    let loops: Vec<serde_json::Value> = cert
        .loops
        .iter()
        .zip(&cert.checks)
        .map(|((i, rho, l), c)| {
            json!({
                "region": i, "mach": rho,
                "a": m(&l.a), "b_u": m(&l.b_u), "b_w": m(&l.b_w), "c_y": m(&l.c_y),
                "d_y": m(&l.d_y), "c_z": m(&l.c_z), "d_z": m(&l.d_z), "d_uz": m(&l.d_uz),
                "k": m(&l.k), "l": m(&l.l), "max_eig": c.2,
            })
        })
        .collect();
    json!({
        "eps": eps,
        "feasible": cert.feasible,
        "status": cert.status,
        "regions_mach": cert.regions,
        "p": m(&cert.p),
        "q": cert.q.iter().map(m).collect::<Vec<_>>(),
        "g": cert.g,
        "g_first_stage": cert.g_first_stage,
        "worst_max_eig": cert.worst_max_eig,
        "lmi_certificate_ok": cert.ok,
        "loops": loops,
    })
}

/// Mach intervals per region.
pub fn regions(
    cfg: &AutopilotDesignConfig,
    overlaps: &[[f64; 2]],
    u: &[[f64; 2]],
) -> Vec<[f64; 2]> {
    let q = cfg.points.len();
    let m0 = cfg.points[0].mach;
    let m1 = cfg.points[q - 1].mach;
    (0..q)
        .map(|i| match cfg.lmi_region {
            LmiRegion::Active => [
                if i == 0 { m0 } else { overlaps[i - 1][0] },
                if i + 1 == q { m1 } else { overlaps[i][1] },
            ],
            LmiRegion::Covering => [u[i][0].max(m0), u[i][1].min(m1)],
        })
        .collect()
}

/// The grid of one interval: step `lmi_step`, both ends, and every overlap end inside.
fn grid(lo: f64, hi: f64, step: f64, overlaps: &[[f64; 2]]) -> Vec<f64> {
    let n = ((hi - lo) / step).ceil().max(1.0) as usize;
    let mut v: Vec<f64> = (0..=n).map(|k| (lo + k as f64 * step).min(hi)).collect();
    for o in overlaps {
        for e in o {
            if *e >= lo && *e <= hi {
                v.push(*e);
            }
        }
    }
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    v
}

/// The observer loop of C_i with the run-time shaped plant at Mach ρ.
pub fn loop_at(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    d: &PointDesign,
    rho: f64,
) -> ObserverLoop {
    let plant = model.linearise(
        cfg.alpha_rad,
        rho,
        params.servo.omega_rad_s,
        params.servo.zeta,
        params.imu.x_a_m,
    );
    let gs = shaped_plant(&plant, &weights_at(&cfg.points, rho));
    ObserverLoop::glover_mcfarlane(&gs, &d.ncf.k, &d.ncf.l)
}

/// Solve (24) on the grid and re-check it.
pub fn certify(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    designs: &[PointDesign],
    overlaps: &[[f64; 2]],
    u: &[[f64; 2]],
) -> Result<LmiCertificate, BenchError> {
    let regs = regions(cfg, overlaps, u);
    let mut loops = Vec::new();
    for (i, r) in regs.iter().enumerate() {
        if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
            return Err(BenchError::Config(format!(
                "LMI (24): region of {} is empty ({:?})",
                cfg.points[i].name, r
            )));
        }
        for rho in grid(r[0], r[1], cfg.lmi_step, overlaps) {
            loops.push((i, rho, loop_at(model, params, cfg, &designs[i], rho)));
        }
    }
    let pairs: Vec<(usize, ObserverLoop)> = loops.iter().map(|(i, _, l)| (*i, l.clone())).collect();
    let q = designs.len();
    let solver_err = |e: CommonPError| BenchError::Config(format!("LMI (24): {e}"));
    // Stage 1 (min Σ g_i) and stage 2 (room for a scheduling rate).
    let rate_weight: Vec<f64> = loops
        .iter()
        .map(|(j, rho, _)| {
            overlaps
                .iter()
                .enumerate()
                .find(|(i, o)| (*j == *i || *j == *i + 1) && *rho >= o[0] && *rho <= o[1])
                .map_or(0.0, |(_, o)| 1.0 / (o[1] - o[0]))
        })
        .collect();
    let (feasible, status, sol, relaxed_t) = match solve_common_p(
        &pairs,
        q,
        cfg.lmi_eps,
        Objective::RateMargin {
            level_slack: cfg.lmi_level_slack,
            rate_weight,
        },
    ) {
        Ok(s) => (true, s.status.clone(), s, f64::NAN),
        Err(CommonPError::NotSolved(status)) => {
            let r = solve_common_p(
                &pairs,
                q,
                cfg.lmi_eps,
                Objective::MaxEigenvalue {
                    bound: cfg.lmi_bound,
                    g_max: cfg.lmi_g_max,
                },
            )
            .map_err(solver_err)?;
            let t = r.t;
            (false, status, r, t)
        }
        Err(e) => return Err(solver_err(e)),
    };
    let checks: Vec<(usize, f64, f64)> = loops
        .iter()
        .map(|(i, rho, l)| (*i, *rho, max_eig(&lmi8(l, &sol.p, &sol.q[*i], sol.g[*i]))))
        .collect();
    let worst = checks.iter().map(|c| c.2).fold(f64::NEG_INFINITY, f64::max);
    let pos_def = |m: &DMatrix<f64>| max_eig(&(-m)) < 0.0;
    let ok = feasible && worst < 0.0 && pos_def(&sol.p) && sol.q.iter().all(pos_def);
    Ok(LmiCertificate {
        feasible,
        status,
        p: sol.p,
        q: sol.q,
        g_first_stage: sol.g_first_stage,
        g: sol.g,
        checks,
        worst_max_eig: worst,
        ok,
        relaxed_t,
        loops,
        regions: regs,
        solve_time_s: sol.solve_time_s,
        iterations: sol.iterations,
    })
}

/// Largest r with F_j + s r D ≺ 0 for every given F_j and s = ±1 (0 if some
/// F_j ⊀ 0), by bisection on the largest eigenvalue.
pub fn rate_margin(fs: &[DMatrix<f64>], d: &DMatrix<f64>) -> f64 {
    let ok = |r: f64| {
        fs.iter()
            .all(|f| max_eig(&(f + d * r)) < 0.0 && max_eig(&(f - d * r)) < 0.0)
    };
    if !ok(0.0) {
        return 0.0;
    }
    let mut hi = 1.0;
    while ok(hi) && hi < 1e9 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The rate bound (see the module doc), Mach/s: (derived bound, the paper's
/// literal (41), the bound per overlap).
pub fn rate_bound(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    designs: &[PointDesign],
    overlaps: &[[f64; 2]],
    cert: &LmiCertificate,
) -> (f64, f64, Vec<f64>) {
    let mut literal = f64::INFINITY;
    let mut per = Vec::new();
    for (i, o) in overlaps.iter().enumerate() {
        let (b, c) = (o[0], o[1]);
        let dq = &cert.q[i + 1] - &cert.q[i];
        let mut fs = Vec::new();
        let mut n = 0;
        for rho in grid(b, c, cfg.lmi_step.min((c - b) / 4.0), &[]) {
            for j in [i, i + 1] {
                let l = loop_at(model, params, cfg, &designs[j], rho);
                n = l.n();
                fs.push(lmi8(&l, &cert.p, &cert.q[j], cert.g[j]));
            }
        }
        let size = fs.first().map_or(0, |f| f.nrows());
        let mut d = DMatrix::zeros(size, size);
        d.view_mut((n, n), (n, n)).copy_from(&(&dq / (c - b)));
        per.push(rate_margin(&fs, &d));
        let norm = dq.singular_values().max();
        if norm > 0.0 {
            literal = literal.min((c - b) / norm);
        }
    }
    let derived = per.iter().copied().fold(f64::INFINITY, f64::min);
    (derived, literal, per)
}
