//! A small MIVIDA LPV design (order 2, coarse grid, Algorithm 1's first
//! iteration from K_c = 0) from the emulator's exact FRF, then the independent
//! certificate on a grid ten times finer: the IQC inequality (2), the
//! performance bound and frozen-θ closed-loop eigenvalues on the emulator's
//! linearised model. The certificate must also reject a controller it should
//! not pass (the design's K with 30× the gain).

use bench::design::mivida::ExactPlant;
use controllers::lpv::grid::{refine, GridConfig};
use controllers::lpv::sdp::SolveOptions;
use controllers::lpv::{
    algorithm1, certify, Alg1Config, CertifyConfig, Channel, DesignData, Multiplier, Notch,
};
use plant_emulators::mivida::MividaParams;
use std::path::PathBuf;

fn params() -> MividaParams {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenarios/mivida.toml")).unwrap();
    let v: toml::Table = toml::from_str(&text).unwrap();
    v["emulator"].clone().try_into().unwrap()
}

#[test]
fn small_design_from_exact_frf_is_certified() {
    let plant = ExactPlant::from_params(params(), 1e-3).unwrap();
    let freqs: Vec<f64> = (1..500).map(|f| f as f64).collect();
    let (p2, p1) = plant.frf(&freqs).unwrap();
    let data = DesignData::new(1e-3, freqs, p2, p1).unwrap();
    let notch = Notch {
        beta: 0.997,
        rho_bar_hz: 60.0,
        ts_s: 1e-3,
    };
    let ch = Channel::RateBounded { zeta_hz: 1.0 };
    let cfg = Alg1Config {
        order: 2,
        channel: ch,
        w: 10f64.powf(-10.0 / 20.0),
        g_min: 0.01,
        max_iter: 1,
        eps_rel: 0.01,
        grid: GridConfig {
            n_base: 40,
            notch_span_hz: 2.0,
            notch_step_hz: 0.25,
            max_modes: 2,
            mode_span_hz: 1.0,
            mode_step_hz: 0.5,
        },
        fine_factor: 10,
        max_refinements: 0,
        add_per_refinement: 0,
        violation_tol: 1e-3,
        solve: SolveOptions {
            chordal: false,
            ..SolveOptions::default()
        },
    };
    let r = algorithm1(&data, &notch, &cfg, Some(&plant.ss), None, |m| {
        eprintln!("{m}")
    })
    .unwrap();
    assert_eq!(r.iterations.len(), 1, "{}", r.stop_reason);
    assert!(r.eta_hz > 0.5, "η = {}", r.eta_hz);
    assert!(r.iterations[0].radius_at_theta_bar < 1.0);
    let fine = refine(&r.grid_hz, 10, 0.5, 499.5);
    let (p2f, p1f) = plant.frf(&fine).unwrap();
    let cc = CertifyConfig {
        channel: ch,
        w: cfg.w,
        p1_scale: data.p1_scale,
        frozen_count: 21,
        scaled_family: false,
    };
    let mult = Multiplier::alg1(3, r.eta_hz, ch);
    let c = certify(&notch, &fine, &p2f, &p1f, &r.k, &mult, Some(&plant.ss), &cc).unwrap();
    eprintln!("{c:?}");
    assert!(c.ok, "{c:?}");
    assert!(c.n_freqs >= 10 * (r.grid_hz.len() - 1));
    // The exact plant is the design's data here: the claim must hold almost entirely.
    assert!(
        c.eta_certified_hz > 0.9 * r.eta_hz,
        "{} vs {}",
        c.eta_certified_hz,
        r.eta_hz
    );
    assert!(c.rho_interval_hz[0] < 60.0 && c.rho_interval_hz[1] > 60.0);
    // A controller it must not pass: 30× the gain destabilises or breaks (2).
    let hot = r.k.scaled_x(30.0);
    let bad = certify(&notch, &fine, &p2f, &p1f, &hot, &mult, Some(&plant.ss), &cc).unwrap();
    assert!(!bad.ok || bad.eta_certified_hz < 0.5 * r.eta_hz, "{bad:?}");
}
