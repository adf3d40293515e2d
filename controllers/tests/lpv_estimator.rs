//! The sliding-DFT frequency estimator (MIVIDA paper, section IV-B) against
//! known sinusoids: constant frequencies between bins with noise, steps and
//! ramps in frequency, and the damped recursion's long-run accuracy against a
//! direct DFT of its window.

use controllers::lpv::sdft::DampedSdft;
use std::f64::consts::PI;

const TS: f64 = 1e-3;

/// A small deterministic Gaussian-ish noise (sum of 12 uniforms − 6).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        let mut s = 0.0;
        for _ in 0..12 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s += (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        }
        s - 6.0
    }
}

fn est(window: usize) -> DampedSdft {
    DampedSdft::new(window, 0.9999, 3, TS, [25.0, 120.0]).unwrap()
}

/// Three channels of one sinusoid of phase φ(k), different amplitudes and phases, plus noise.
fn sample(phi: f64, noise: &mut Noise, sigma: f64) -> [f64; 3] {
    [
        1.5e-2 * phi.sin() + sigma * noise.next(),
        0.9e-2 * (phi + 0.7).sin() + sigma * noise.next(),
        3.7e-2 * (phi - 1.9).sin() + sigma * noise.next(),
    ]
}

#[test]
fn constant_frequencies_between_bins_with_noise() {
    for &f in &[35.0, 47.3, 60.0, 61.1, 72.9, 85.0] {
        let mut e = est(500);
        let mut n = Noise(7);
        let mut worst: f64 = 0.0;
        for k in 0..3000 {
            let phi = 2.0 * PI * f * k as f64 * TS;
            e.push(&sample(phi, &mut n, 2.2e-4));
            if k >= 600 {
                let p = e.peak().expect("a peak once the window is full");
                worst = worst.max((p.frequency_hz - f).abs());
            }
        }
        eprintln!(
            "{f} Hz: worst |ρ̂ − ρ| = {worst:.4} Hz (bins of {} Hz)",
            e.bin_hz()
        );
        // Jacobsen's estimator on a rectangular-like window: a few % of a bin.
        assert!(worst < 0.1, "{f} Hz: worst error {worst} Hz");
    }
}

#[test]
fn amplitude_estimate_is_right_on_a_bin() {
    let mut e = DampedSdft::new(500, 0.99999, 1, TS, [25.0, 120.0]).unwrap();
    for k in 0..2000 {
        e.push(&[0.02 * (2.0 * PI * 60.0 * k as f64 * TS).sin()]);
    }
    let p = e.peak().unwrap();
    assert!((p.frequency_hz - 60.0).abs() < 1e-6, "{p:?}");
    assert!((p.amplitude - 0.02).abs() < 2e-4, "{p:?}");
}

#[test]
fn frequency_step_is_followed_within_the_window() {
    let (f0, f1, t_step) = (50.0, 70.0, 2.0);
    let mut e = est(500);
    let mut n = Noise(3);
    let mut phi = 0.0;
    let mut switched_at = None;
    for k in 0..5000 {
        let t = k as f64 * TS;
        let f = if t < t_step { f0 } else { f1 };
        phi += 2.0 * PI * f * TS;
        e.push(&sample(phi, &mut n, 2.2e-4));
        if let Some(p) = e.peak() {
            if t >= t_step && switched_at.is_none() && (p.frequency_hz - f1).abs() < 1.0 {
                switched_at = Some(t - t_step);
            }
            if t >= t_step + 0.5 {
                assert!(
                    (p.frequency_hz - f1).abs() < 0.1,
                    "t {t}: {} Hz",
                    p.frequency_hz
                );
            }
        }
    }
    let d = switched_at.expect("the estimate reaches the new frequency");
    eprintln!("step {f0} → {f1} Hz: within 1 Hz after {d:.3} s");
    // The new tone dominates the N = 500 window after about half of it.
    assert!(d > 0.2 && d < 0.3, "{d}");
}

#[test]
fn frequency_ramp_is_tracked_with_the_window_lag() {
    // 10 Hz/s from 40 to 80 Hz: a windowed DFT sees the mean frequency of
    // its window, ρ(t − N·Ts/2) for the (nearly) rectangular window.
    let slope = 10.0;
    let mut e = est(500);
    let mut n = Noise(11);
    let mut phi = 0.0;
    let mut worst: f64 = 0.0;
    for k in 0..5000 {
        let t = k as f64 * TS;
        let f = (40.0 + slope * (t - 0.5).max(0.0)).min(80.0);
        phi += 2.0 * PI * f * TS;
        e.push(&sample(phi, &mut n, 2.2e-4));
        if (1.5..4.0).contains(&t) {
            let lagged = 40.0 + slope * (t - 0.5 - 0.5 * 500.0 * TS);
            let p = e.peak().unwrap();
            worst = worst.max((p.frequency_hz - lagged).abs());
        }
    }
    eprintln!("ramp {slope} Hz/s: worst |ρ̂ − ρ(t − N Ts/2)| = {worst:.3} Hz");
    assert!(worst < 0.3, "{worst}");
}

#[test]
fn damped_recursion_stays_exact_over_a_million_samples() {
    // Against the direct DFT of the damped window after 10⁶ samples: no drift.
    let (n, r) = (200usize, 0.9999);
    let mut e = DampedSdft::new(n, r, 1, TS, [95.0, 105.0]).unwrap();
    let mut noise = Noise(5);
    let mut last: Vec<f64> = vec![0.0; n];
    for k in 0..1_000_000usize {
        let x = (2.0 * PI * 100.3 * k as f64 * TS).sin() + 0.1 * noise.next();
        e.push(&[x]);
        last[k % n] = x;
    }
    let p = e.peak().unwrap();
    // Recompute the three bins around the peak directly and compare the estimate.
    let k_end = 1_000_000usize - 1;
    let bin = (p.frequency_hz * n as f64 * TS).round() as i64;
    let dft = |b: i64| -> (f64, f64) {
        let (mut re, mut im) = (0.0, 0.0);
        for m in 0..n {
            let x = last[(k_end - m) % n];
            let w = 2.0 * PI * b as f64 * (m + 1) as f64 / n as f64;
            re += r.powi(m as i32) * x * w.cos();
            im += r.powi(m as i32) * x * w.sin();
        }
        (re, im)
    };
    let (l, m, h) = (dft(bin - 1), dft(bin), dft(bin + 1));
    let (ar, ai) = (h.0 - l.0, h.1 - l.1);
    let (br, bi) = (2.0 * m.0 - l.0 - h.0, 2.0 * m.1 - l.1 - h.1);
    let delta = -(ar * br + ai * bi) / (br * br + bi * bi);
    let x = PI / n as f64;
    let want = (bin as f64 + x.tan() / x * delta) / (n as f64 * TS);
    eprintln!(
        "after 1e6 samples: {} Hz, direct {} Hz",
        p.frequency_hz, want
    );
    assert!(
        (p.frequency_hz - want).abs() < 1e-9,
        "{} vs {want}",
        p.frequency_hz
    );
    assert!((p.frequency_hz - 100.3).abs() < 0.1);
}
