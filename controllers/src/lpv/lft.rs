//! The exact, stable LFT of the time-varying filter N (replaces eqs. 11–13).
//!
//! N is v(k) = w(k) − β θ(k) v(k−1) − β² v(k−2) with θ(k) = θ̄ + δθ(k).
//! Write the time-varying term with δθ(k) = δθ(k−1) + θ̊(k):
//!
//! δθ(k)·β v(k−1) = [δθ·βv](k−1) + θ̊(k)·β v(k−1),
//!
//! so two channels are pulled out, scaled to linearised Hz (c = dθ/dρ at ρ̄,
//! [`super::Notch::c_per_hz`]):
//!
//! - p₁(k) = cβ v(k),   q₁(k) = δ₁(k) p₁(k),  δ₁ = δθ/c  (|δ₁| ≤ η Hz);
//! - p₂(k) = cβ v(k−1), q₂(k) = δ₂(k) p₂(k),  δ₂ = θ̊/c   (|δ₂| ≤ ζ Hz);
//!
//! and the LTI block is v = N̄ (w − z⁻¹ q₁ − q₂), N̄ = N(z, θ̄): stable (β < 1),
//! no integrator (the printed (12)–(13) put 1/(1 − z⁻¹) in it), and
//! well-posed (q₁ enters delayed, p₂ is delayed). For arbitrarily fast θ
//! (the no-rate baseline of ref. [17]) one channel suffices: p = cβ z⁻¹ v,
//! q = δ₁ p, v = N̄ (w − q).

use super::{Notch, C64};

/// The LTI block at z = e^{jω}: rows (p₁, p₂, v), columns (q₁, q₂, w),
/// each a scalar (the MIMO block is this times I₃).
pub fn lti_block(notch: &Notch, omega: f64) -> [[C64; 3]; 3] {
    let nb = notch.n_bar_at(omega);
    let zi = C64::from_polar(1.0, -omega);
    let cb = notch.c_per_hz() * notch.beta;
    // v row: N̄ (w − z⁻¹ q₁ − q₂)
    let v = [-nb * zi, -nb, nb];
    let p1 = [v[0] * cb, v[1] * cb, v[2] * cb];
    let p2 = [v[0] * cb * zi, v[1] * cb * zi, v[2] * cb * zi];
    [p1, p2, v]
}

/// Direct simulation of N: v(k) = w(k) − β θ(k) v(k−1) − β² v(k−2), zero
/// initial state.
pub fn simulate_direct(beta: f64, w: &[f64], theta: &[f64]) -> Vec<f64> {
    let (mut v1, mut v2) = (0.0, 0.0);
    w.iter()
        .zip(theta)
        .map(|(&wk, &th)| {
            let v = wk - beta * th * v1 - beta * beta * v2;
            v2 = v1;
            v1 = v;
            v
        })
        .collect()
}

/// Simulation of the LFT interconnection: the LTI block of [`lti_block`]
/// (as a difference equation) closed with q₁ = δ₁ p₁, q₂ = δ₂ p₂, where
/// δ₁(k) = (θ(k) − θ̄)/c and δ₂(k) = (θ(k) − θ(k−1))/c (θ(−1) = θ(0)).
pub fn simulate_lft(notch: &Notch, w: &[f64], theta: &[f64]) -> Vec<f64> {
    let tb = notch.theta_bar();
    let c = notch.c_per_hz();
    let b = notch.beta;
    let (mut v1, mut v2, mut q1_prev) = (0.0, 0.0, 0.0);
    let mut th_prev = theta.first().copied().unwrap_or(tb);
    w.iter()
        .zip(theta)
        .map(|(&wk, &th)| {
            let d1 = (th - tb) / c;
            let d2 = (th - th_prev) / c;
            let p2 = c * b * v1;
            let q = q1_prev + d2 * p2;
            // N̄ on (w − q): v = (w − q) − βθ̄ v(k−1) − β² v(k−2)
            let v = (wk - q) - b * tb * v1 - b * b * v2;
            let p1 = c * b * v;
            q1_prev = d1 * p1;
            v2 = v1;
            v1 = v;
            th_prev = th;
            v
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xorshift64*: a deterministic random sequence without a dependency.
    fn rng(seed: &mut u64) -> f64 {
        *seed ^= *seed >> 12;
        *seed ^= *seed << 25;
        *seed ^= *seed >> 27;
        let x = seed.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn lft_equals_direct_time_varying_filter() {
        let notch = Notch {
            beta: 0.997,
            rho_bar_hz: 60.0,
            ts_s: 1e-3,
        };
        let mut s = 0x1234_5678_9abc_def1u64;
        let n = 5000;
        let w: Vec<f64> = (0..n).map(|_| rng(&mut s) - 0.5).collect();
        // A random walk of ρ in [30, 90] Hz with steps up to 3 Hz.
        let mut rho = 60.0;
        let theta: Vec<f64> = (0..n)
            .map(|_| {
                rho = (rho + 6.0 * (rng(&mut s) - 0.5)).clamp(30.0, 90.0);
                notch.theta(rho)
            })
            .collect();
        let a = simulate_direct(notch.beta, &w, &theta);
        let b = simulate_lft(&notch, &w, &theta);
        let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let err = a
            .iter()
            .zip(&b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(scale > 1.0, "the filter must be excited ({scale})");
        assert!(err < 1e-9 * scale, "LFT vs direct: {err} (scale {scale})");
    }

    #[test]
    fn frozen_lft_block_closes_to_n_theta() {
        let notch = Notch {
            beta: 0.997,
            rho_bar_hz: 60.0,
            ts_s: 1e-3,
        };
        let d1 = 7.0; // Hz, frozen: δ₂ = 0
        let th = notch.theta_bar() + notch.c_per_hz() * d1;
        for &f in &[5.0, 59.5, 60.0, 66.0, 200.0] {
            let om = 2.0 * std::f64::consts::PI * f * notch.ts_s;
            let m = lti_block(&notch, om);
            // q₁ = d1 p₁ = d1 (m00 q₁ + m02 w) → q₁ = d1 m02 w / (1 − d1 m00)
            let q1 = m[0][2] * d1 / (C64::new(1.0, 0.0) - m[0][0] * d1);
            let v = m[2][0] * q1 + m[2][2];
            let want = notch.n_at(om, th);
            assert!(
                (v - want).norm() < 1e-9 * want.norm(),
                "{f} Hz: {v} vs {want}"
            );
        }
    }
}
