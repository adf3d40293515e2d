//! FRF identification (issue 3): the estimator of eq. (9) on a simulated
//! discrete LTI system with a known FRF, `bench identify` over the simulated
//! bus, the same logged samples re-estimated with scipy
//! (`tests/python/frf_check.py`), and bad FRF files and poor coherence refused.

mod common;

use calibration::frf::{max_rel_err_pct, Experiment};
use calibration::multisine::{default_bins, Multisine, MultisineSpec, PhaseKind};
use calibration::quality::{check_coherence, CoherencePolicy};
use calibration::{Complex64, EstimatorConfig};
use std::f64::consts::PI;
use std::process::Command;

/// Gaussian noise from a seeded LCG (Box–Muller): reproducible, no dependency.
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
    }
}

/// A lightly damped resonator g·z⁻¹ / (1 − 2r cos θ z⁻¹ + r² z⁻²) at `f_hz`, damping ζ, at 1 kHz.
#[derive(Clone, Copy)]
struct Mode {
    g: f64,
    a1: f64,
    a2: f64,
}
impl Mode {
    fn new(g: f64, f_hz: f64, zeta: f64) -> Self {
        let w = 2.0 * PI * f_hz / 1000.0;
        let r = (-zeta * w).exp();
        Mode {
            g,
            a1: 2.0 * r * (w * (1.0 - zeta * zeta).sqrt()).cos(),
            a2: -r * r,
        }
    }
    fn frf(&self, f_hz: f64) -> Complex64 {
        let zi = Complex64::from_polar(1.0, -2.0 * PI * f_hz / 1000.0);
        self.g * zi / (1.0 - self.a1 * zi - self.a2 * zi * zi)
    }
    fn simulate(&self, u: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; u.len()];
        for k in 0..u.len() {
            let y1 = if k >= 1 { y[k - 1] } else { 0.0 };
            let y2 = if k >= 2 { y[k - 2] } else { 0.0 };
            let u1 = if k >= 1 { u[k - 1] } else { 0.0 };
            y[k] = self.a1 * y1 + self.a2 * y2 + self.g * u1;
        }
        y
    }
}

/// 2×2 plant: output i = Σ_j mode[i][j] * u_j + noise σ.
fn lti_experiments(
    periods: usize,
    transient: usize,
    sigma: f64,
) -> (Vec<Experiment>, [[Mode; 2]; 2], Vec<usize>) {
    let modes = [
        [Mode::new(0.02, 40.0, 0.05), Mode::new(0.005, 120.0, 0.02)],
        [Mode::new(0.004, 75.0, 0.03), Mode::new(0.03, 12.0, 0.04)],
    ];
    let n = 1000;
    let bins = default_bins(n);
    let mut noise = Noise(42);
    let exps = (0..2)
        .map(|j| {
            let ms = Multisine::new(MultisineSpec {
                period_samples: n,
                sample_rate_hz: 1000.0,
                bins: bins.clone(),
                peak: 1.0,
                phases: PhaseKind::Random { seed: j as u64 },
            })
            .expect("design");
            let u_j = ms.repeat(periods + transient);
            let zero = vec![0.0; u_j.len()];
            let inputs = if j == 0 {
                vec![u_j.clone(), zero]
            } else {
                vec![zero, u_j.clone()]
            };
            let outputs = (0..2)
                .map(|i| {
                    modes[i][j]
                        .simulate(&u_j)
                        .into_iter()
                        .map(|y| y + sigma * noise.gauss())
                        .collect()
                })
                .collect();
            Experiment { inputs, outputs }
        })
        .collect();
    (exps, modes, bins)
}

#[test]
fn lti_system_identified_within_1pct_where_coherent_and_noise_std_is_calibrated() {
    // Experiment length: 2 experiments × (3 transient + 20 averaged) periods of 1 s = 46 s.
    // With P averaged periods an entry of coherence γ² has a relative standard
    // deviation √((1 − γ²)/(γ²(P − 1))): 2.3 % at γ² = 0.99 and P = 20, so the 1 %
    // bound needs the SNR of this test (σ = 2e-6 on outputs of ≈ 1e-3…1e-1), or far
    // more periods (≈ 900 to hold at γ² = 0.99 with 3σ margin); with σ = 2e-5 the
    // worst coherent entry is off by 2.7 % (1.9 of its own noise std).
    let (periods, transient, sigma) = (20, 3, 2e-6);
    let (exps, modes, bins) = lti_experiments(periods, transient, sigma);
    let cfg = EstimatorConfig {
        period_samples: 1000,
        sample_rate_hz: 1000.0,
        bins: bins.clone(),
        transient_periods: transient,
    };
    let est = calibration::estimate(&exps, &cfg).expect("estimate");
    let truth_resp: Vec<Complex64> = est
        .frequencies_hz
        .iter()
        .flat_map(|&f| (0..2).flat_map(move |i| (0..2).map(move |j| (i, j, f))))
        .map(|(i, j, f)| modes[i][j].frf(f))
        .collect();
    let truth = calibration::Frf::exact(
        "P",
        1000.0,
        est.frequencies_hz.clone(),
        est.inputs.clone(),
        est.outputs.clone(),
        truth_resp,
    );
    let (err, f, i, j) = max_rel_err_pct(&est, &truth, 0.99)
        .expect("same grid")
        .expect("coherent entries exist");
    let coherent = est.coherence.iter().filter(|&&c| c >= 0.99).count();
    let kw = est.index(f, i, j);
    eprintln!(
        "worst entry: |P| {:.3e}, |err| {:.3e}, noise std {:.3e}, coherence {:.6}",
        truth.response[kw].norm(),
        (est.response[kw] - truth.response[kw]).norm(),
        est.noise_std[kw],
        est.coherence[kw]
    );
    eprintln!("LTI 2x2, {periods} periods: max rel err {err:.3} % at {} Hz ({i},{j}); {coherent} of {} entries with γ² ≥ 0.99", est.frequencies_hz[f], est.coherence.len());
    assert!(
        err < 1.0,
        "max rel err {err} % at {} Hz ({i},{j})",
        est.frequencies_hz[f]
    );
    assert!(
        coherent > est.coherence.len() / 2,
        "the test must exercise coherent entries: {coherent}"
    );
    // Noise std calibrated: the error of each entry is mostly within 3 noise std (complex Gaussian: P(|e| > 3σ) = e⁻⁹).
    let mut outside = 0;
    for k in 0..est.response.len() {
        if (est.response[k] - truth.response[k]).norm() > 3.0 * est.noise_std[k] {
            outside += 1;
        }
    }
    assert!(
        outside <= est.response.len() / 100,
        "{outside} of {} errors beyond 3 noise std",
        est.response.len()
    );
    // And the estimate is not trivially exact: noise is there and is seen.
    assert!(est.noise_std.iter().all(|&s| s > 0.0), "noise must be seen");
    // The policy accepts it.
    check_coherence(&est, &CoherencePolicy::default(), periods).expect("good estimate accepted");
}

#[test]
fn poor_coherence_refused_with_where_and_what_to_do() {
    let (exps, _, bins) = lti_experiments(3, 1, 0.05);
    let cfg = EstimatorConfig {
        period_samples: 1000,
        sample_rate_hz: 1000.0,
        bins,
        transient_periods: 1,
    };
    let est = calibration::estimate(&exps, &cfg).expect("estimate");
    let e =
        check_coherence(&est, &CoherencePolicy::default(), 3).expect_err("poor coherence refused");
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        msg.contains("poor coherence") && msg.contains("Hz"),
        "{msg}"
    );
    assert!(
        msg.contains("more periods") && msg.contains("amplitude"),
        "{msg}"
    );
    assert!(
        msg.contains("y0 ← u0") || msg.contains("y1 ← u1"),
        "says which pair: {msg}"
    );
}

fn identify_fin_servo(dir: &std::path::Path) -> std::process::Output {
    identify_fin_servo_with(dir, "4", "2", &[])
}

/// `bench identify fin-servo` (angle command → angle) with these periods,
/// transient periods and extra arguments.
fn identify_fin_servo_with(
    dir: &std::path::Path,
    periods: &str,
    transient: &str,
    extra: &[&str],
) -> std::process::Output {
    let out = dir.to_string_lossy().to_string();
    let mut args = vec![
        "identify",
        "fin-servo",
        "--sim-time",
        "--quiet",
        "--inputs",
        "fin_angle_cmd_rad",
        "--outputs",
        "fin_angle_rad",
        "--periods",
        periods,
        "--transient",
        transient,
        "--amplitude",
        "0.02",
        "--out",
        &out,
    ];
    args.extend_from_slice(extra);
    common::bench(&args)
}

#[test]
fn identify_over_the_simulated_bus_writes_every_output_and_scipy_agrees() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = identify_fin_servo(dir.path());
    assert!(o.status.success(), "{}", common::text(&o));
    let frf = calibration::frf_file::load(&dir.path().join("frf.json")).expect("frf.json loads");
    assert_eq!(
        (frf.frequencies_hz.len(), frf.n_outputs(), frf.n_inputs()),
        (499, 1, 1)
    );
    // The servo (ω = 150 rad/s, ζ = 0.7) passes 1 Hz with unit gain and the bus adds a delay.
    let p1hz = frf.at(0, 0, 0);
    assert!(
        (p1hz.norm() - 1.0).abs() < 0.01,
        "|P(1 Hz)| = {}",
        p1hz.norm()
    );
    assert!(p1hz.arg() < 0.0, "phase lag at 1 Hz: {}", p1hz.arg());
    // Gain falls past the servo's bandwidth (≈ 24 Hz).
    assert!(
        frf.at(99, 0, 0).norm() < 0.1,
        "|P(100 Hz)| = {}",
        frf.at(99, 0, 0).norm()
    );
    for f in [
        "frf.csv",
        "summary.json",
        "run.mcap",
        "data/p2-0.csv",
        "bode/P2_fin_angle_rad__fin_angle_cmd_rad.png",
        "bode/P2_fin_angle_rad__fin_angle_cmd_rad.svg",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} written");
    }
    let s = common::summary(dir.path());
    assert_eq!(s["schema"], "hilbench.identify/1");
    for m in [
        "frf_max_rel_err_pct",
        "min_coherence",
        "experiment_s",
        "speedup",
    ] {
        assert!(s["metrics"][m].is_object(), "metric {m}: {s}");
    }
    assert_eq!(s["metrics"]["experiment_s"]["value"], 6.0);
    // run.mcap carries the FRF as an attachment.
    let bytes = std::fs::read(dir.path().join("run.mcap")).expect("run.mcap");
    let summary = mcap::Summary::read(&bytes)
        .expect("mcap summary")
        .expect("has a summary");
    let names: Vec<String> = summary
        .attachment_indexes
        .iter()
        .map(|a| a.name.clone())
        .collect();
    assert!(
        names.iter().any(|n| n == "frf.json"),
        "attachments: {names:?}"
    );
    // scipy on the same logged samples.
    if common::require_python(&["numpy", "scipy"]) {
        let py = Command::new("python3")
            .arg(common::root().join("tests/python/frf_check.py"))
            .arg(dir.path())
            .output()
            .expect("python3 runs");
        let t = common::text(&py);
        eprintln!("{t}");
        assert!(py.status.success(), "scipy disagrees: {t}");
    }
}

#[test]
fn period_samples_sets_the_line_spacing_and_the_servo_still_identifies() {
    // 2000 samples per period at 1 kHz: lines 0.5 Hz apart, 0.5 … 499.5 Hz.
    let dir = tempfile::tempdir().expect("tempdir");
    let o = identify_fin_servo_with(dir.path(), "3", "1", &["--period-samples", "2000"]);
    assert!(o.status.success(), "{}", common::text(&o));
    let frf = calibration::frf_file::load(&dir.path().join("frf.json")).expect("frf.json loads");
    let f = &frf.frequencies_hz;
    assert_eq!(f.len(), 999, "lines 1..999 of a 2000-sample period");
    assert!(
        (f[0] - 0.5).abs() < 1e-12 && (f[998] - 499.5).abs() < 1e-9,
        "{} … {}",
        f[0],
        f[998]
    );
    // The servo passes 1 Hz (line 1) with unit gain, as on the 1 Hz grid.
    let p1hz = frf.at(1, 0, 0);
    assert!(
        (p1hz.norm() - 1.0).abs() < 0.01,
        "|P(1 Hz)| = {}",
        p1hz.norm()
    );
    let s = common::summary(dir.path());
    assert_eq!(s["period_samples"], 2000);
    assert_eq!(s["metrics"]["experiment_s"]["value"], 8.0);
}

#[test]
fn shaker_peak_beyond_its_frame_range_refused_before_any_experiment() {
    // SHAKER_CMD.ShakerForceCmd_N spans ±32.767 N: 40 N would be clipped on the
    // bus, biasing P1 with full coherence. Refused up front, nothing written.
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("id");
    let o = common::bench(&[
        "identify",
        "mivida",
        "--sim-time",
        "--quiet",
        "--periods",
        "2",
        "--shaker-amplitude",
        "40",
        "--out",
        &out.to_string_lossy(),
    ]);
    let t = common::text(&o);
    assert_eq!(o.status.code(), Some(2), "a usage error: {t}");
    assert!(
        t.contains("--shaker-amplitude 40")
            && t.contains("ShakerForceCmd_N")
            && t.contains("32.767"),
        "names the flag, the signal and its range: {t}"
    );
    assert!(
        !out.join("frf.json").exists() && !out.join("experiments").exists(),
        "nothing ran"
    );
}

#[test]
fn truncated_mismatched_and_non_finite_frf_files_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = identify_fin_servo(dir.path());
    assert!(o.status.success(), "{}", common::text(&o));
    let good = std::fs::read_to_string(dir.path().join("frf.json")).expect("frf.json");
    let check = |name: &str, text: &str, want: &[&str]| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).expect("write");
        let e = calibration::frf_file::load(&p).expect_err(name).to_string();
        assert!(e.contains(name), "names the file: {e}");
        for w in want {
            assert!(e.contains(w), "{name}: '{w}' in: {e}");
        }
    };
    check("cut.json", &good[..good.len() * 2 / 3], &["truncated"]);
    let mut doc: serde_json::Value = serde_json::from_str(&good).expect("json");
    doc["dims"]["n_inputs"] = serde_json::json!(2);
    check("dims.json", &doc.to_string(), &["inputs", "2"]);
    let mut doc: serde_json::Value = serde_json::from_str(&good).expect("json");
    doc["response"][7][0][0][0] = serde_json::Value::Null;
    check(
        "nan.json",
        &doc.to_string(),
        &["response[7][0][0][0]", "not a finite number"],
    );
    let mut doc: serde_json::Value = serde_json::from_str(&good).expect("json");
    doc["coherence"][3][0][0] = serde_json::json!(1.5);
    check("coh.json", &doc.to_string(), &["coherence[3][0][0]"]);
    check(
        "inf.json",
        &good.replacen("\"sample_rate_hz\": 1000.0", "\"sample_rate_hz\": 1e999", 1),
        &["inf.json"],
    );
    // The untouched file still loads.
    calibration::frf_file::parse(&good, "good.json").expect("good file loads");
}

/// MIVIDA over the simulated bus (virtual time) against the emulator's exact
/// P2 and P1. Experiment: each force channel twice — the lines outside
/// 10–40 Hz at 2.5 N peak, and the 10–40 Hz lines (the PMAs' ≈ 25 Hz
/// resonance, where their velocity-squared damping and cubic stiffness bite)
/// on their own at 0.03 N peak, so that neither the large lines'
/// intermodulation nor the resonance's own non-linearity reaches them — plus
/// the shaker; (5 transient + 40 averaged) periods of 1 s each: 315 s of bus
/// time (≈ 13 s wall in release).
/// Checked over the whole grid: every entry with γ² ≥ 0.99 within 1 % + 3 σ
/// of the truth, and every such entry whose estimated relative noise std is
/// ≤ 1/3 % (the SNR a 1 % claim needs: an entry at exactly γ² = 0.99 from 40
/// periods has 1.6 %) within 1 % (measured 0.92 % over 1438 entries, 53 of
/// them inside 10–40 Hz). docs/identification.md has the figures.
#[test]
fn mivida_identified_within_1pct_where_coherent() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().to_string_lossy().to_string();
    let o = common::bench(&[
        "identify",
        "mivida",
        "--sim-time",
        "--quiet",
        "--amplitude",
        "2.5",
        "--split-band",
        "10:40:0.03",
        "--periods",
        "40",
        "--out",
        &out,
    ]);
    // `frf_max_rel_err_pct` and `p1_max_rel_err_pct` (every entry with
    // γ² ≥ 0.99, the literal rule) can fail at 40 periods on entries
    // right at γ² = 0.99 (1.6 % noise std): noise, checked above as 1 % + 3 σ.
    // Exit 1 is those metrics alone; the coherence check passed and the FRF was written.
    let s = common::summary(dir.path());
    for (name, m) in s["metrics"].as_object().expect("metrics") {
        assert!(
            m["pass"] == true || name == "frf_max_rel_err_pct" || name == "p1_max_rel_err_pct",
            "metric {name} failed: {m}\n{}",
            common::text(&o)
        );
    }
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{}",
        common::text(&o)
    );
    let est = calibration::frf_file::load(&dir.path().join("frf.json")).expect("frf.json");
    let truth =
        calibration::frf_file::load(&dir.path().join("true-frf.json")).expect("true-frf.json");
    assert_eq!((est.n_outputs(), est.n_inputs()), (3, 3));
    assert_eq!(est.frequencies_hz, truth.frequencies_hz);
    let (mut n_snr, mut worst_snr, mut n_coh) = (0usize, 0.0f64, 0usize);
    let mut n_band = 0usize;
    for (f, &hz) in est.frequencies_hz.iter().enumerate() {
        for i in 0..3 {
            for j in 0..3 {
                let k = est.index(f, i, j);
                if est.coherence[k] < 0.99 {
                    continue;
                }
                let p = truth.at(f, i, j);
                let rel = (est.at(f, i, j) - p).norm() / p.norm();
                let rel_std = est.noise_std[k] / p.norm();
                n_coh += 1;
                assert!(
                    rel <= 0.01 + 3.0 * rel_std,
                    "{hz} Hz ({i},{j}): {:.3} % off, noise std {:.3} %",
                    100.0 * rel,
                    100.0 * rel_std
                );
                if rel_std <= 0.01 / 3.0 {
                    n_snr += 1;
                    worst_snr = worst_snr.max(rel);
                    if (10.0..=40.0).contains(&hz) {
                        n_band += 1;
                    }
                }
            }
        }
    }
    eprintln!(
        "mivida P2: {n_snr} coherent high-SNR entries ({n_band} in 10–40 Hz), worst {:.3} %; {n_coh} with γ² ≥ 0.99",
        100.0 * worst_snr
    );
    assert!(n_snr >= 1300, "only {n_snr} high-SNR coherent entries");
    assert!(
        n_band >= 40,
        "only {n_band} high-SNR coherent entries in 10–40 Hz"
    );
    assert!(worst_snr <= 0.01, "worst {:.3} %", 100.0 * worst_snr);
    // P1 (shaker multisine, 30 N, lines to 100 Hz): the shaker's own axis
    // where coherent is within 1 % + 3 σ of the model's P1 through the same
    // ZOH and delay. The y and z couplings are below the sensor's noise.
    let p1 = calibration::frf_file::load(&dir.path().join("p1.json")).expect("p1.json");
    let t1 = calibration::frf_file::load(&dir.path().join("true-p1.json")).expect("true-p1.json");
    assert_eq!(p1.frequencies_hz, t1.frequencies_hz);
    let mut n_p1 = 0;
    for f in 0..p1.frequencies_hz.len() {
        let k = p1.index(f, 0, 0);
        if p1.coherence[k] < 0.99 {
            continue;
        }
        let p = t1.at(f, 0, 0);
        let rel = (p1.at(f, 0, 0) - p).norm() / p.norm();
        let rel_std = p1.noise_std[k] / p.norm();
        n_p1 += 1;
        assert!(
            rel <= 0.01 + 3.0 * rel_std,
            "P1 {} Hz: {:.3} % off, noise std {:.3} %",
            p1.frequencies_hz[f],
            100.0 * rel,
            100.0 * rel_std
        );
    }
    assert!(n_p1 >= 60, "only {n_p1} coherent P1 entries on x");
    // Every diagonal entry outside the band is coherent and high-SNR (x, y, z from 41 Hz on).
    for f in 40..499 {
        for i in 0..3 {
            let k = est.index(f, i, i);
            assert!(
                est.coherence[k] >= 0.99,
                "{} Hz ({i},{i}): γ² {}",
                f + 1,
                est.coherence[k]
            );
        }
    }
}

/// The literal rule — every entry with γ² ≥ 0.99 within 1 % of the
/// emulator's exact FRF, P2 and P1 — needs the experiment length that brings
/// the noise of the entries right at γ² = 0.99 under 1 %: 320 periods
/// (7 experiments × 325 s = 2275 s of bus time, ≈ 90 s wall in virtual
/// time). Measured 0.88 % (P2) and 0.78 % (P1).
#[test]
fn mivida_literal_rule_holds_at_320_periods() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().to_string_lossy().to_string();
    let o = common::bench(&[
        "identify",
        "mivida",
        "--sim-time",
        "--quiet",
        "--amplitude",
        "2.5",
        "--split-band",
        "10:40:0.03",
        "--periods",
        "320",
        "--out",
        &out,
    ]);
    let s = common::summary(dir.path());
    for name in ["frf_max_rel_err_pct", "p1_max_rel_err_pct"] {
        let m = &s["metrics"][name];
        assert!(m["pass"] == true, "{name}: {m}\n{}", common::text(&o));
        assert!(m["value"].as_f64().is_some_and(|v| v <= 1.0), "{name}: {m}");
    }
    assert_eq!(o.status.code(), Some(0), "{}", common::text(&o));
}

/// `bench identify mivida --calibrate-accel`: the bias from a 5 s rest run and
/// the gain from the P2 experiments (against the model with a perfect scale)
/// recover the emulated accelerometer's bias and scale error from the
/// scenario file; then the same run on a copy of the scenario whose
/// accelerometer names that calibration file finds nothing left to correct
/// (bias ≈ 0, gain ≈ 1 before composition: the driver applies the file), and
/// its FRF still matches the truth divided by the applied gain.
#[test]
fn mivida_accel_calibration_recovers_bias_and_scale_and_the_driver_applies_it() {
    let sc = bench::scenario::load("mivida").expect("mivida");
    let p: plant_emulators::mivida::MividaParams =
        bench::graph::parse_table(&sc, "emulator", &sc.scenario.emulator).expect("params");
    let run = |scenario: &str, dir: &std::path::Path| {
        let out = dir.to_string_lossy().to_string();
        let o = common::bench(&[
            "identify",
            scenario,
            "--sim-time",
            "--quiet",
            "--amplitude",
            "2.5",
            "--split-band",
            "10:40:0.03",
            "--periods",
            "20",
            "--calibrate-accel",
            "--out",
            &out,
        ]);
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{}",
            common::text(&o)
        );
        calibration::accel::AccelCalibration::load(&dir.join("accel-cal.json"))
            .expect("accel-cal.json")
    };
    let d1 = tempfile::tempdir().expect("tempdir");
    let c1 = run("mivida", d1.path());
    for k in 0..3 {
        let b = p.accel.bias_mps2[k];
        assert!(
            (c1.bias_mps2[k] - b).abs() <= 4.0 * c1.bias_std_mps2[k] + 1e-6,
            "axis {k}: bias {} vs {b} (± {})",
            c1.bias_mps2[k],
            c1.bias_std_mps2[k]
        );
        let g = 1.0 + p.accel.scale_error[k];
        assert!(
            (c1.gain[k] - g).abs() <= 2e-4,
            "axis {k}: gain {} vs {g}",
            c1.gain[k]
        );
    }
    // The scenario with the calibration applied by the driver.
    let cal_path = d1.path().join("accel-cal.json");
    let mut doc: toml::Table = toml::from_str(&sc.text).expect("toml");
    for d in doc["devices"].as_array_mut().expect("devices") {
        let t = d.as_table_mut().expect("device");
        if t["kind"].as_str() == Some("mivida_accel") {
            t.insert(
                "calibration".into(),
                toml::Value::String(cal_path.display().to_string()),
            );
        }
    }
    let d2 = tempfile::tempdir().expect("tempdir");
    let sc2 = d2.path().join("mivida-calibrated.toml");
    std::fs::write(&sc2, toml::to_string(&doc).expect("toml")).expect("write");
    let out2 = d2.path().join("out");
    let c2 = run(&sc2.to_string_lossy(), &out2);
    for k in 0..3 {
        // Composed with the applied one: equal to it within the noise.
        assert!(
            (c2.bias_mps2[k] - c1.bias_mps2[k]).abs() <= 6.0 * c1.bias_std_mps2[k],
            "axis {k}: bias {} after {}",
            c2.bias_mps2[k],
            c1.bias_mps2[k]
        );
        assert!(
            (c2.gain[k] - c1.gain[k]).abs() <= 2e-4,
            "axis {k}: gain {} after {}",
            c2.gain[k],
            c1.gain[k]
        );
    }
    let s2 = common::summary(&out2);
    let m = &s2["metrics"]["frf_max_rel_err_pct"];
    assert!(m["value"].as_f64().is_some(), "{m}");
    // A calibration file that does not parse is refused, naming it.
    let bad = d2.path().join("bad-cal.json");
    std::fs::write(
        &bad,
        "{\"format\": \"hilbench.accel-cal/1\", \"device\": 3}",
    )
    .expect("write");
    let text = std::fs::read_to_string(&sc2)
        .expect("read")
        .replace(&cal_path.display().to_string(), &bad.display().to_string());
    let sc3 = d2.path().join("mivida-bad-cal.toml");
    std::fs::write(&sc3, text).expect("write");
    let o = common::bench(&[
        "run",
        &sc3.to_string_lossy(),
        "--sim-time",
        "--duration",
        "0.1",
        "--quiet",
        "--out",
        &d2.path().join("bad").to_string_lossy(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", common::text(&o));
    assert!(
        common::text(&o).contains("bad-cal.json"),
        "{}",
        common::text(&o)
    );
}

/// The same short identification three ways: the simulated bus in virtual
/// time on the default wall plant clock, the same with `--plant-clock sync`,
/// and the UDP host bus (real time, controller and emulator threads talking
/// through multicast) with `--plant-clock sync`. The lockstep clock advances
/// the emulator's physics by exactly one period per SYNC and the cycle waits
/// for the plant's answer, so whatever the host's scheduling did to the UDP
/// run, its FRF is the simulated bus's — to 1e-12 relative (in practice
/// bit for bit) — when no frame was lost, no cycle went stale and the clock
/// was never released; otherwise the comparison is skipped, naming them.
#[test]
fn udp_bus_in_sync_plant_clock_gives_the_simulated_bus_frf() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let out_s = out.to_string_lossy().to_string();
        let mut args = vec![
            "identify",
            "mivida",
            "--quiet",
            "--amplitude",
            "2.5",
            "--periods",
            "2",
            "--transient",
            "1",
            "--out",
            &out_s,
        ];
        args.extend_from_slice(extra);
        let o = common::bench(&args);
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{name}: {}",
            common::text(&o)
        );
        let s = common::summary(&out);
        (out, s)
    };
    let (sim_dir, sim) = run("sim", &["--sim-time"]);
    let (sync_dir, sync) = run("sim-sync", &["--sim-time", "--plant-clock", "sync"]);
    let (g, p) = common::unique_udp(11);
    let bus = format!("udp:{g}:{p}");
    let (udp_dir, udp) = run("udp-sync", &["--bus", &bus, "--plant-clock", "sync"]);
    assert_eq!(sim["plant_clock"], "wall");
    assert_eq!(sync["plant_clock"], "sync");
    assert_eq!(udp["plant_clock"], "sync");
    assert!(
        udp["bus"].as_str().is_some_and(|b| b.starts_with("udp")),
        "{}",
        udp["bus"]
    );
    // The experiment record says which clock ran.
    let exp = udp["experiments"][0]["dir"]
        .as_str()
        .expect("experiment dir");
    let run_summary = common::summary(std::path::Path::new(exp));
    assert_eq!(run_summary["plant_clock"], "sync");
    assert!(run_summary["emulator"]["plant_clock_syncs"].as_u64() >= Some(3000));
    let compare = |a_dir: &std::path::Path, b_dir: &std::path::Path, what: &str| {
        for file in ["frf.json", "p1.json"] {
            // P1 is refused at two periods (poor coherence): then by both.
            assert_eq!(
                a_dir.join(file).exists(),
                b_dir.join(file).exists(),
                "{what}: {file}"
            );
            if !a_dir.join(file).exists() {
                continue;
            }
            let a = calibration::frf_file::load(&a_dir.join(file)).expect("sim FRF");
            let b = calibration::frf_file::load(&b_dir.join(file)).expect("other FRF");
            assert_eq!(a.frequencies_hz, b.frequencies_hz);
            let mut worst = 0.0f64;
            for (x, y) in a.response.iter().zip(&b.response) {
                worst = worst.max((x - y).norm() / x.norm().max(1e-300));
            }
            eprintln!(
                "{what} {file}: largest relative difference from the simulated bus {worst:.3e}"
            );
            assert!(worst <= 1e-12, "{what} {file}: {worst:e}");
        }
    };
    // Sync clock on the simulated bus: the default clock's FRF exactly
    // (in virtual time the SYNCs arrive exactly periodically).
    compare(&sim_dir, &sync_dir, "sim, sync clock");
    let mut disturbed = Vec::new();
    for e in udp["experiments"].as_array().expect("experiments") {
        for key in ["frames_lost", "stale_cycles", "plant_clock_releases"] {
            let n = e[key].as_u64().expect("counter");
            if n > 0 {
                disturbed.push(format!("{}: {key} = {n}", e["excited"]));
            }
        }
    }
    let missed: u64 = udp["experiments"]
        .as_array()
        .expect("experiments")
        .iter()
        .map(|e| e["missed_cycles"].as_u64().unwrap_or(0))
        .sum();
    if disturbed.is_empty() {
        eprintln!("udp, sync clock: {missed} missed cycles over the experiments, no frame lost");
        compare(&sim_dir, &udp_dir, "udp, sync clock");
    } else {
        eprintln!(
            "SKIPPED the UDP comparison: the run was disturbed ({}); {missed} missed cycles",
            disturbed.join(", ")
        );
    }
}
