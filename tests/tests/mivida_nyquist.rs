//! The data-only stabilisation check (generalised Nyquist count of
//! det(I + P2·K·N(θ)) on FRF data, `controllers::lpv::nyquist`) against the
//! closed-loop eigenvalues of the emulator's linearised model
//! (`ExactPlant::ss`, the certificate's check). Data: the exact FRF of the
//! `mivida` scenario's emulator on 0.25 Hz lines (1–499.75 Hz), interpolated
//! between lines as the design's check does. K = k(z)·I, k static or with
//! unstable poles (z = 1.02, z = −1.02, a pair of modulus 1.01 at 150 Hz),
//! twelve gains of both signs, frozen θ at ρ = 40, 60 (ρ̄), 80 Hz: 144 cases,
//! each count equal to the number of closed-loop eigenvalues on or outside
//! the circle, both verdicts many times, refusals bounded.
//!
//! Found by this test (fixed in `controllers`): nalgebra 0.33's eigenvalue QR
//! looped for ever on the static-K closed loop (`controllers::lpv::eig`), and
//! the count's former π/4 phase-step bound missed a whole turn of
//! det(I + L) between two samples (K = 0.01/(1 − 1.02z⁻¹)·I, ρ = 80 Hz).

use std::time::Instant;

use bench::design::mivida::ExactPlant;
use controllers::lpv::eig::{eigenvalues, spectral_radius};
use controllers::lpv::{nyquist_count, Controller, DesignData, Notch, NyquistConfig};
use nalgebra::{Complex, DMatrix};

#[test]
fn nyquist_count_on_exact_frf_agrees_with_model_eigenvalues() {
    let t0 = Instant::now();
    let plant = ExactPlant::load("mivida").expect("the built-in scenario mivida loads");
    let ts = plant.cycle_s;
    eprintln!("ExactPlant: {:.3} s", t0.elapsed().as_secs_f64());
    // The count's premise: P stable (its poles are not counted).
    let t = Instant::now();
    let p_radius = spectral_radius(&plant.ss.a).expect("plant eigenvalues");
    eprintln!(
        "plant spectral radius {p_radius:.6}: {:.3} s",
        t.elapsed().as_secs_f64()
    );
    assert!(
        p_radius < 1.0,
        "the emulator's model must be stable: radius {p_radius}"
    );
    let notch = Notch {
        beta: 0.997,
        rho_bar_hz: 60.0,
        ts_s: ts,
    };
    // The exact FRF on 0.25 Hz lines, 1–499.75 Hz, used as data (interpolated
    // between lines for the refinement, as the design's check does).
    let t = Instant::now();
    let grid: Vec<f64> = (4..2000).map(|i| i as f64 * 0.25).collect();
    let (p2, p1) = plant.frf(&grid).expect("exact FRF");
    let data = DesignData::new(ts, grid.clone(), p2, p1).expect("design data");
    eprintln!(
        "exact FRF on {} lines: {:.3} s",
        grid.len(),
        t.elapsed().as_secs_f64()
    );
    let scale = Complex::new(data.p2_scale, 0.0);
    let p_at = |f: f64| data.at(f).p2 * scale;
    let cfg = NyquistConfig::default();
    // K = k(z)·I, k(z) = g / d(z⁻¹): static (d = 1), and three unstable
    // denominators: a real pole at z = 1.02 (near DC, where P2 → 0: the loop
    // cannot move it), one at z = −1.02 (at the Nyquist frequency) and a
    // complex pair of modulus 1.01 at 150 Hz.
    let wp = 2.0 * std::f64::consts::PI * 150.0 * ts;
    let denominators: [(&str, Vec<f64>); 4] = [
        ("static", vec![]),
        ("pole +1.02", vec![-1.02]),
        ("pole −1.02", vec![1.02]),
        (
            "pair 1.01∠150 Hz",
            vec![-2.0 * 1.01 * wp.cos(), 1.01 * 1.01],
        ),
    ];
    let gains = [1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3];
    let (mut stable, mut unstable, mut refused, mut stabilised_unstable_k) = (0, 0, 0, 0);
    let (mut t_eig, mut t_nyq, mut n_cases) = (0.0, 0.0, 0);
    for (name, d) in &denominators {
        for g in gains.iter().flat_map(|&g| [-g, g]) {
            let mut k = Controller::zero(3, d.len().max(1));
            k.x[0] = DMatrix::identity(3, 3) * g;
            for (i, &di) in d.iter().enumerate() {
                k.y[i + 1] = DMatrix::identity(3, 3) * di;
            }
            for rho in [40.0, 60.0, 80.0] {
                n_cases += 1;
                let t = Instant::now();
                let acl = plant
                    .ss
                    .closed_loop(&k, &notch, notch.theta(rho))
                    .expect("closed loop");
                let z_eig = eigenvalues(&acl)
                    .expect("closed-loop eigenvalues")
                    .iter()
                    .filter(|l| l.norm() >= 1.0)
                    .count() as i64;
                t_eig += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let r = nyquist_count(&notch, rho, &k, &p_at, &grid, &cfg);
                t_nyq += t.elapsed().as_secs_f64();
                match r {
                    Ok(n) => {
                        eprintln!(
                            "{name}, g {g}, ρ {rho}: W {}, P_ol {}, Z {} ({} evaluations); eigenvalues {z_eig}",
                            n.winding, n.open_loop_unstable, n.closed_loop_unstable, n.n_evaluated
                        );
                        assert_eq!(
                            n.closed_loop_unstable, z_eig,
                            "{name}, g {g}, ρ {rho}: the Nyquist count {n:?} disagrees with the closed-loop eigenvalues ({z_eig} on or outside the circle)"
                        );
                        if z_eig == 0 {
                            stable += 1;
                            if n.open_loop_unstable > 0 {
                                stabilised_unstable_k += 1;
                            }
                        } else {
                            unstable += 1;
                        }
                    }
                    Err(e) => {
                        eprintln!("{name}, g {g}, ρ {rho}: refused: {e} (eigenvalues {z_eig})");
                        refused += 1;
                    }
                }
            }
        }
    }
    eprintln!(
        "{n_cases} cases: stable {stable} ({stabilised_unstable_k} with an unstable K), unstable {unstable}, refused {refused}; eigenvalues {t_eig:.3} s, Nyquist {t_nyq:.3} s, total {:.3} s",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        stable >= 10 && unstable >= 10,
        "both verdicts must be exercised many times: {stable} stable, {unstable} unstable"
    );
    assert!(
        refused <= n_cases / 10,
        "the count refused {refused} of {n_cases} cases (at most a tenth allowed)"
    );
}
