//! The MIVIDA LPV law's recursions (controllers::lpv::law):
//!
//! - against scipy.signal.lfilter and an independent numpy evaluation
//!   (`tests/python/lpv_law_check.py`), 3×3, both N positions, frozen and
//!   time-varying θ, a common-denominator and a coupled Y;
//! - the frozen-θ law's steady-state frequency response against
//!   −K(e^{jω}) N(e^{jω}, θ), K = Y⁻¹X, computed from the coefficients.

use controllers::lpv::controller_file::{LpvControllerFile, NPosition};
use controllers::lpv::law::LpvLaw;
use nalgebra::{Complex, DMatrix};
use std::f64::consts::PI;
use std::process::Command;

struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Coefficients of Π (1 − p z⁻¹) over `poles` (a stable monic polynomial).
fn poly(poles: &[f64]) -> Vec<f64> {
    let mut c = vec![1.0];
    for p in poles {
        let mut n = vec![0.0; c.len() + 1];
        for (i, v) in c.iter().enumerate() {
            n[i] += v;
            n[i + 1] -= p * v;
        }
        c = n;
    }
    c
}

/// A 3×3 law of order 4: X random; Y = y(z)·I (common denominator) or
/// y(z)·I plus a small coupling.
fn file(position: NPosition, coupled: bool, seed: u64) -> LpvControllerFile {
    let mut r = Lcg(seed);
    let den = poly(&[0.6, -0.4, 0.3, 0.5]);
    let order = den.len() - 1;
    let x: Vec<Vec<Vec<f64>>> = (0..=order)
        .map(|_| {
            (0..3)
                .map(|_| (0..3).map(|_| r.uniform()).collect())
                .collect()
        })
        .collect();
    let y: Vec<Vec<Vec<f64>>> = (0..=order)
        .map(|i| {
            (0..3)
                .map(|a| {
                    (0..3)
                        .map(|b| {
                            let d = if a == b { den[i] } else { 0.0 };
                            if coupled && i > 0 && a != b {
                                d + 0.03 * r.uniform()
                            } else {
                                d
                            }
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    LpvControllerFile {
        origin: "test".into(),
        ts_s: 1e-3,
        inputs: vec!["ax".into(), "ay".into(), "az".into()],
        outputs: vec!["fx".into(), "fy".into(), "fz".into()],
        order,
        x,
        y,
        beta: 0.99,
        rho_bar_hz: 60.0,
        n_position: position,
        rho_interval_hz: [40.0, 80.0],
        rate_bound_hz: 1.0,
        force_limit_n: 1e12,
        design: serde_json::Value::Null,
    }
}

fn theta(hz: f64) -> f64 {
    -2.0 * (2.0 * PI * hz * 1e-3).cos()
}

#[test]
fn recursions_match_scipy_lfilter_and_a_direct_evaluation() {
    let mut cases = Vec::new();
    for (name, pos, coupled, varying) in [
        ("input, Y = yI, frozen θ", NPosition::Input, false, false),
        ("output, Y = yI, frozen θ", NPosition::Output, false, false),
        ("input, coupled Y, varying θ", NPosition::Input, true, true),
        (
            "output, coupled Y, varying θ",
            NPosition::Output,
            true,
            true,
        ),
    ] {
        let f = file(pos, coupled, 42);
        let mut law = LpvLaw::new(&f);
        let mut r = Lcg(9);
        let (mut a_all, mut th_all, mut out_all) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..400 {
            let a = [r.uniform(), r.uniform(), r.uniform()];
            let th = if varying {
                theta(60.0 + 15.0 * (k as f64 * 0.02).sin())
            } else {
                theta(55.0)
            };
            let mut out = [0.0; 3];
            law.step(th, &a, 1.0, &mut out);
            a_all.push(a.to_vec());
            th_all.push(th);
            out_all.push(out.to_vec());
        }
        cases.push(serde_json::json!({
            "name": name,
            "x": f.x, "y": f.y, "beta": f.beta,
            "n_position": if pos == NPosition::Input { "input" } else { "output" },
            "a": a_all, "theta": th_all, "force": out_all,
        }));
    }
    let dir = std::env::temp_dir().join(format!("lpv_law_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cases.json");
    std::fs::write(&path, serde_json::to_string(&cases).unwrap()).unwrap();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/python/lpv_law_check.py"
    );
    let out = Command::new("python3")
        .arg(script)
        .arg(&path)
        .output()
        .expect("python3 runs");
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "scipy cross-check failed: {stdout}");
    assert_eq!(stdout.matches("ok ").count(), 4, "{stdout}");
    assert_eq!(stdout.matches("lfilter").count(), 2, "{stdout}");
}

/// z⁻¹ polynomial matrix Σ Mᵢ z⁻ⁱ at z = e^{jω}.
fn eval(m: &[Vec<Vec<f64>>], w: f64) -> DMatrix<Complex<f64>> {
    let (r, c) = (m[0].len(), m[0][0].len());
    DMatrix::from_fn(r, c, |a, b| {
        m.iter()
            .enumerate()
            .map(|(i, mi)| Complex::from_polar(mi[a][b], -w * i as f64))
            .sum()
    })
}

#[test]
fn frozen_theta_response_is_k_times_n() {
    let th_hz = 60.0;
    for pos in [NPosition::Input, NPosition::Output] {
        let f = file(pos, true, 7);
        for &hz in &[40.0, 59.0, 60.0, 61.0, 85.0] {
            let w = 2.0 * PI * hz * 1e-3;
            let k = eval(&f.y, w).try_inverse().expect("Y invertible") * eval(&f.x, w);
            let b = f.beta;
            let n = Complex::new(1.0, 0.0)
                / (Complex::new(1.0, 0.0)
                    + Complex::from_polar(b * theta(th_hz), -w)
                    + Complex::from_polar(b * b, -2.0 * w));
            for col in 0..3 {
                let mut law = LpvLaw::new(&f);
                // Transient (β = 0.99: N's decays as 0.99^k), then a lock-in
                // over 1000 samples: whole periods at every test frequency.
                let (settle, win) = (6000, 1000);
                let mut acc = [Complex::new(0.0, 0.0); 3];
                for k in 0..settle + win {
                    let mut a = [0.0; 3];
                    a[col] = (w * k as f64).cos();
                    let mut out = [0.0; 3];
                    law.step(theta(th_hz), &a, 1.0, &mut out);
                    if k >= settle {
                        for r in 0..3 {
                            acc[r] += Complex::from_polar(out[r], -w * k as f64);
                        }
                    }
                }
                for r in 0..3 {
                    let got = acc[r] * (2.0 / win as f64);
                    let want = -(k[(r, col)] * n);
                    let err = (got - want).norm() / want.norm().max(1e-12);
                    assert!(
                        err < 1e-6,
                        "{pos:?} {hz} Hz, ({r},{col}): law {got} vs −K·N {want} (rel err {err:e})"
                    );
                }
            }
        }
    }
}
