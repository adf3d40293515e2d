//! One Algorithm-1 iteration (K_c = 0, rate-bounded) of the MIVIDA LPV
//! design on an FRF file, for scripts/bench-lpv-design.py: writes the exact
//! scaled data it solved on (JSON) and prints η and the times.
//! `cargo run --release -p bench --example lpv_alg1_once -- FRF.json ORDER N_BASE OUT.json [lifted|direct] [qdldl|faer]`
//! (defaults: lifted, qdldl). Environment: `LPV_TOL` (clarabel tol_feas and
//! tol_gap, default 1e-8), `LPV_ETA_REF_HZ` (the τ = η_ref² t scaling, default 0:
//! unscaled), `LPV_COMPACT=1` (the compact rate-bounded LMI), `LPV_TRUST_R`
//! (`SolveOptions::trust_radius`, default 0: none), `LPV_KTRATIO` (clarabel's
//! tol_ktratio, default 1e-6), `LPV_MAX_ITER` (default 200), `LPV_VAR_SCALE`
//! (`SolveOptions::var_scale`, default 0: none), `LPV_TOL_FEAS` (tol_feas alone,
//! default `LPV_TOL`).

#![recursion_limit = "256"]

use bench::design::mivida::load_data;
use controllers::lpv::alg1::build_sdp;
use controllers::lpv::grid::{design_grid, GridConfig};
use controllers::lpv::poly::Layout;
use controllers::lpv::sdp::{KktSolver, SolveOptions};
use controllers::lpv::{Alg1Config, Channel, Controller, Notch};
use serde_json::json;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        (5..=7).contains(&a.len()),
        "usage: lpv_alg1_once FRF.json ORDER N_BASE OUT.json [lifted|direct] [qdldl|faer]"
    );
    let lifted = match a.get(5).map(String::as_str) {
        None | Some("lifted") => true,
        Some("direct") => false,
        Some(o) => anyhow::bail!("formulation {o}: expected lifted or direct"),
    };
    let kkt = match a.get(6).map(String::as_str) {
        None | Some("qdldl") => KktSolver::Qdldl,
        Some("faer") => KktSolver::Faer,
        Some(o) => anyhow::bail!("KKT solver {o}: expected qdldl or faer"),
    };
    let env_f = |k: &str, d: f64| -> anyhow::Result<f64> {
        match std::env::var(k) {
            Ok(v) => Ok(v.parse()?),
            Err(_) => Ok(d),
        }
    };
    let tol = env_f("LPV_TOL", 1e-8)?;
    let tol_feas = env_f("LPV_TOL_FEAS", tol)?;
    let eta_ref_hz = env_f("LPV_ETA_REF_HZ", 0.0)?;
    let compact_rate = std::env::var("LPV_COMPACT").is_ok_and(|v| v == "1");
    let trust_radius = env_f("LPV_TRUST_R", 0.0)?;
    let var_scale = env_f("LPV_VAR_SCALE", 0.0)?;
    let tol_ktratio = env_f("LPV_KTRATIO", 1e-6)?;
    let max_iter = env_f("LPV_MAX_ITER", 200.0)? as u32;
    let order: usize = a[2].parse()?;
    let n_base: usize = a[3].parse()?;
    let (data, _) = load_data(std::path::Path::new(&a[1]), true)?;
    let notch = Notch {
        beta: 0.997,
        rho_bar_hz: 60.0,
        ts_s: data.ts_s,
    };
    let grid = GridConfig {
        n_base,
        notch_span_hz: 2.0,
        notch_step_hz: 0.25,
        max_modes: 2,
        mode_span_hz: 1.0,
        mode_step_hz: 0.5,
    };
    let (lo, hi) = data.range_hz();
    let f = design_grid(&grid, lo, hi, 60.0, &data.peaks_hz(2));
    let cfg = Alg1Config {
        order,
        channel: Channel::RateBounded { zeta_hz: 1.0 },
        w: 10f64.powf(-0.5),
        g_min: 0.01,
        max_iter: 1,
        eps_rel: 0.01,
        grid,
        fine_factor: 10,
        max_refinements: 0,
        add_per_refinement: 0,
        violation_tol: 1e-3,
        solve: SolveOptions {
            chordal: false,
            lifted,
            kkt,
            tol_feas,
            tol_gap: tol,
            eta_ref_hz,
            compact_rate,
            trust_radius,
            var_scale,
            tol_ktratio,
            max_iter,
            ..SolveOptions::default()
        },
    };
    let pts = data.points(&f);
    let l = Layout { m: 3, n: order };
    let t0 = Instant::now();
    let sdp = build_sdp(&l, &notch, &pts, &Controller::zero(3, order), &cfg);
    let build_s = t0.elapsed().as_secs_f64();
    let mut q = vec![0.0; sdp.nvar()];
    q[Layout::T] = 1.0;
    let sol = sdp.solve(&q, cfg.solve)?;
    let total_s = t0.elapsed().as_secs_f64();
    let t = controllers::lpv::lmis::t_from_solver(
        sol.x[Layout::T],
        cfg.channel,
        eta_ref_hz,
        compact_rate,
    );
    let eta = t.powf(-0.5);
    let chk = sdp.check(&sol.x);
    let dual = sdp.dual_check(&q, &sol.z);
    let max_abs = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let coeff_max_abs = max_abs(&sol.x[1..l.len()]);
    let local_max_abs = max_abs(&sol.x[l.len()..]);
    let norm_x = sol.x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let cm = |m: &controllers::lpv::CMat| -> Vec<Vec<[f64; 2]>> {
        (0..m.nrows())
            .map(|i| {
                (0..m.ncols())
                    .map(|j| [m[(i, j)].re, m[(i, j)].im])
                    .collect()
            })
            .collect()
    };
    let out = json!({
        "order": order, "beta": notch.beta, "rho_bar_hz": 60.0, "ts_s": data.ts_s, "zeta_hz": 1.0,
        "w": cfg.w, "g_min": cfg.g_min, "c_per_hz": notch.c_per_hz(), "theta_bar": notch.theta_bar(),
        "freqs_hz": f, "p2": pts.iter().map(|p| cm(&p.p2)).collect::<Vec<_>>(),
        "p1": pts.iter().map(|p| cm(&p.p1)).collect::<Vec<_>>(),
        "rust": {"eta_hz": eta, "t": t, "status": sol.status, "iterations": sol.iterations,
                  "res_primal": sol.res_primal, "res_dual": sol.res_dual, "gap_abs": sol.gap_abs, "gap_rel": sol.gap_rel,
                  "min_cone_eig": chk.min_psd_eig, "max_eq_residual": chk.max_eq_residual, "tol": tol, "tol_feas": tol_feas, "eta_ref_hz": eta_ref_hz, "compact_rate": compact_rate,
                  "trust_radius": trust_radius, "var_scale": var_scale, "tol_ktratio": tol_ktratio, "coeff_max_abs": coeff_max_abs, "local_max_abs": local_max_abs, "norm_x": norm_x,
                  "primal_obj": sol.x[Layout::T], "dual_obj": dual.dual_obj, "dual_max_abs_residual": dual.max_abs_residual, "dual_residual_norm": dual.residual_norm, "norm_z": dual.norm_z, "dual_min_cone_eig": dual.min_cone_eig,
                  "build_s": build_s, "solve_s": sol.solve_s, "total_s": total_s, "rows": sdp.rows(), "nnz": sdp.nnz(),
                  "variables": sdp.nvar(), "lifted": lifted, "kkt": kkt.name()},
    });
    std::fs::write(&a[4], serde_json::to_string(&out)?)?;
    println!("{}", serde_json::to_string_pretty(&out["rust"])?);
    Ok(())
}
