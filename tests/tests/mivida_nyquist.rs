//! The data-only stabilisation check (generalised Nyquist count of
//! det(I + P2·K·N(θ)) on FRF data, `controllers::lpv::nyquist`) against the
//! closed-loop eigenvalues of the emulator's linearised model
//! (`ExactPlant::ss`, the certificate's check): the same number of unstable
//! closed-loop poles for static and for unstable dynamic gains at frozen θ on
//! and off ρ̄, stabilising and deliberately destabilising ones, both verdicts
//! exercised.

use bench::design::mivida::ExactPlant;
use controllers::lpv::{nyquist_count, Controller, DesignData, Notch, NyquistConfig};
use nalgebra::DMatrix;
use plant_emulators::mivida::MividaParams;
use std::path::PathBuf;

fn params() -> MividaParams {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenarios/mivida.toml")).unwrap();
    let v: toml::Table = toml::from_str(&text).unwrap();
    v["emulator"].clone().try_into().unwrap()
}

#[test]
fn nyquist_count_on_exact_frf_agrees_with_model_eigenvalues() {
    let plant = ExactPlant::from_params(params(), 1e-3).unwrap();
    let notch = Notch {
        beta: 0.997,
        rho_bar_hz: 60.0,
        ts_s: 1e-3,
    };
    // The exact FRF on 0.25 Hz lines, 1–499 Hz, used as data (interpolated
    // between lines for the refinement, as the design's check does).
    let grid: Vec<f64> = (4..2000).map(|i| i as f64 * 0.25).collect();
    let (p2, p1) = plant.frf(&grid).unwrap();
    let data = DesignData::new(1e-3, grid.clone(), p2, p1).unwrap();
    let scale = nalgebra::Complex::new(data.p2_scale, 0.0);
    let p_at = |f: f64| data.at(f).p2 * scale;
    let cfg = NyquistConfig::default();
    let (mut stable, mut unstable, mut refused) = (0, 0, 0);
    // K = g·I and K = g/(1 − 1.02 z⁻¹)·I (three unstable open-loop poles).
    for pole in [0.0, 1.02] {
        for g in [-0.3, -3e-3, 3e-3, 0.3] {
            let mut k = Controller::zero(3, 1);
            k.x[0] = DMatrix::identity(3, 3) * g;
            k.y[1] = DMatrix::identity(3, 3) * (-pole);
            for rho in [40.0, 80.0] {
                let z_eig = plant
                    .ss
                    .closed_loop(&k, &notch, notch.theta(rho))
                    .unwrap()
                    .complex_eigenvalues()
                    .iter()
                    .filter(|l| l.norm() >= 1.0)
                    .count() as i64;
                match nyquist_count(&notch, rho, &k, &p_at, &grid, &cfg) {
                    Ok(n) => {
                        eprintln!("pole {pole}, g {g}, ρ {rho}: {n:?}, eigenvalues {z_eig}");
                        assert_eq!(
                            n.closed_loop_unstable, z_eig,
                            "pole {pole}, g {g}, ρ {rho}: Nyquist {n:?} vs eigenvalues {z_eig}"
                        );
                        if z_eig == 0 {
                            stable += 1;
                        } else {
                            unstable += 1;
                        }
                    }
                    Err(e) => {
                        eprintln!("pole {pole}, g {g}, ρ {rho}: refused: {e}");
                        refused += 1;
                    }
                }
            }
        }
    }
    eprintln!("stable {stable}, unstable {unstable}, refused {refused}");
    assert!(stable >= 2 && unstable >= 2, "both verdicts exercised");
    assert!(refused <= 4, "refused {refused} of 16");
}
