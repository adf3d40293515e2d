//! The observer (58) of section IV with the gain of Lemma 5, n = 4:
//!
//! ẑ̇ = μ(t) A2* ẑ + B2 v2 + F2(x1e, u2d) x1e + L(t)(z1 − ẑ1), μ = u1d + v1
//! (A2(u1d) ẑ + G2(ẑ) v1 = μ A2* ẑ), and L = S_o⁻¹ C2ᵀ (66) with (63)
//! S_o(t) = ∫_{t−δ_o}^t Φ_μᵀ(s,t) C2ᵀ C2 Φ_μ(s,t) ds, whose integrand is
//! w wᵀ, w = [1, β, β²/2], β(s,t) = ∫_t^s μ: the printed (60) is garbled;
//! this is its entry-by-entry form S_ij = ∫ β^{i+j} / (i! j!) ds.
//!
//! # Conditioning
//!
//! When μ stays near zero across the window, β ≈ 0, S_o is nearly
//! singular (cond up to ~1e7 on the paper's reference) and L's last entries
//! grow like 1/μ², multiplying the measurement noise. Two measures keep the
//! 1 kHz implementation well conditioned:
//!
//! 1. **eigenvalue floor**: S_o = V Λ Vᵀ (symmetric 3×3 eigen-solve), each
//!    λ_i raised to at least λ_max / κ_max, L = V Λ̂⁻¹ Vᵀ C2ᵀ. This is the gain
//!    of a Lyapunov matrix Ŝ ⪰ S_o whose condition number is at most κ_max;
//!    where the floor is inactive L is exactly (66). Cycles with the floor
//!    active and the largest cond(S_o) seen are reported.
//! 2. **implicit correction**: each step integrates the model explicitly and
//!    the output injection implicitly in ẑ1 (backward Euler), so the
//!    discrete observer stays stable for any ‖L‖·h.
//!
//! Before δ_o of history exists the correction is off (ẑ runs open loop),
//! or, with [`Observer::with_growing_window`], runs on the window [t0, t].

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// The observer's state and its window of ∫μ.
#[derive(Debug, Clone)]
pub struct Observer {
    z_hat: Vector3<f64>,
    z0: Vector3<f64>,
    window_s: f64,
    kappa_max: f64,
    ring_t: Vec<f64>,
    ring_m: Vec<f64>,
    head: usize,
    len: usize,
    m_now: f64,
    gain: Vector3<f64>,
    floored_cycles: u64,
    max_cond: f64,
    growing_window: bool,
}

impl Observer {
    /// ẑ(t0) = `z0`, window δ_o = `window_s`, at most `capacity` samples in
    /// the window (allocates here only), condition bound κ_max.
    pub fn new(z0: [f64; 3], window_s: f64, capacity: usize, kappa_max: f64) -> Self {
        Observer {
            z_hat: Vector3::from(z0),
            z0: Vector3::from(z0),
            window_s,
            kappa_max,
            ring_t: vec![0.0; capacity.max(2)],
            ring_m: vec![0.0; capacity.max(2)],
            head: 0,
            len: 0,
            m_now: 0.0,
            gain: Vector3::zeros(),
            floored_cycles: 0,
            max_cond: 1.0,
            growing_window: false,
        }
    }

    /// Before δ_o of history exists, use the window [t0, t] (still under the
    /// eigenvalue floor) instead of running open loop.
    pub fn with_growing_window(mut self) -> Self {
        self.growing_window = true;
        self
    }

    /// Back to ẑ(t0), empty window.
    pub fn reset(&mut self) {
        self.z_hat = self.z0;
        self.head = 0;
        self.len = 0;
        self.m_now = 0.0;
        self.gain = Vector3::zeros();
        self.floored_cycles = 0;
        self.max_cond = 1.0;
    }

    /// Appends (t, M(t)) with M advanced by ∫μ over the last interval.
    pub fn record(&mut self, t_s: f64, mu_integral: f64) {
        self.m_now += mu_integral;
        let cap = self.ring_t.len();
        let idx = (self.head + self.len) % cap;
        self.ring_t[idx] = t_s;
        self.ring_m[idx] = self.m_now;
        if self.len < cap {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % cap;
        }
        // Drop samples older than the window (keep one at or before its start).
        while self.len >= 3 {
            let next = self.ring_t[(self.head + 1) % cap];
            if t_s - next >= self.window_s {
                self.head = (self.head + 1) % cap;
                self.len -= 1;
            } else {
                break;
            }
        }
    }

    /// S_o(t − δ_o, t) by the trapezoid rule over the recorded samples,
    /// or `None` until δ_o of history exists.
    pub fn gramian(&self) -> Option<Matrix3<f64>> {
        if self.len < 2 {
            return None;
        }
        let cap = self.ring_t.len();
        let last = (self.head + self.len - 1) % cap;
        let (t_now, m_now) = (self.ring_t[last], self.ring_m[last]);
        if self.growing_window {
            if t_now - self.ring_t[self.head] <= 0.0 {
                return None;
            }
        } else if t_now - self.ring_t[self.head] < self.window_s * (1.0 - 1e-9) {
            return None;
        }
        let w = |k: usize| {
            let i = (self.head + k) % cap;
            let b = self.ring_m[i] - m_now;
            (self.ring_t[i], Vector3::new(1.0, b, 0.5 * b * b))
        };
        let mut s = Matrix3::zeros();
        let (mut t_prev, mut w_prev) = w(0);
        let t_start = t_now - self.window_s;
        for k in 1..self.len {
            let (t, wk) = w(k);
            // The first interval may start before the window: clip it.
            let lo = t_prev.max(t_start);
            if t > lo {
                let h = t - lo;
                let frac = if t > t_prev {
                    (lo - t_prev) / (t - t_prev)
                } else {
                    0.0
                };
                let wl = w_prev + (wk - w_prev) * frac;
                s += (wl * wl.transpose() + wk * wk.transpose()) * (0.5 * h);
            }
            t_prev = t;
            w_prev = wk;
        }
        Some(s)
    }

    fn window_full(&self) -> bool {
        let cap = self.ring_t.len();
        self.len >= 2
            && self.ring_t[(self.head + self.len - 1) % cap] - self.ring_t[self.head]
                >= self.window_s * (1.0 - 1e-9)
    }

    /// L(t) of (66) with the eigenvalue floor; zero until the window is full.
    pub fn update_gain(&mut self) -> Vector3<f64> {
        let Some(s) = self.gramian() else {
            self.gain = Vector3::zeros();
            return self.gain;
        };
        let eig = SymmetricEigen::new(s);
        let lmax = eig.eigenvalues.max();
        let lmin = eig.eigenvalues.min();
        if lmax <= 0.0 || !lmax.is_finite() {
            self.gain = Vector3::zeros();
            return self.gain;
        }
        let cond = if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        };
        if self.window_full() && cond > self.max_cond {
            self.max_cond = cond;
        }
        let floor = lmax / self.kappa_max;
        let mut floored = false;
        let inv = eig.eigenvalues.map(|l| {
            if l < floor {
                floored = true;
                1.0 / floor
            } else {
                1.0 / l
            }
        });
        if floored {
            self.floored_cycles += 1;
        }
        let v = eig.eigenvectors;
        // L = V Λ̂⁻¹ Vᵀ e1.
        let vt_e1 = Vector3::new(v[(0, 0)], v[(0, 1)], v[(0, 2)]);
        self.gain = v * inv.component_mul(&vt_e1);
        self.gain
    }

    /// One step of (58) over `h_s` with μ, v2, u2d, x1e held, and the
    /// measurement z1 = x2e at the step's end; the injection is implicit.
    pub fn step(&mut self, h_s: f64, mu: f64, v2: f64, u2d: f64, x1e: f64, z1: f64) {
        let z = self.z_hat;
        let f = Vector3::new(mu * z[1] - 0.5 * u2d * x1e * x1e, mu * z[2] - u2d * x1e, v2);
        let a = z + f * h_s;
        let l = self.gain;
        let z1_new = (a[0] + h_s * l[0] * z1) / (1.0 + h_s * l[0]);
        let innov = z1 - z1_new;
        self.z_hat = a + l * (h_s * innov);
        self.z_hat[0] = z1_new;
    }

    /// ẑ.
    pub fn estimate(&self) -> Vector3<f64> {
        self.z_hat
    }

    /// The gain of the last update.
    pub fn gain(&self) -> Vector3<f64> {
        self.gain
    }

    /// Cycles at which the eigenvalue floor was active.
    pub fn floored_cycles(&self) -> u64 {
        self.floored_cycles
    }

    /// Largest cond(S_o) seen over full windows.
    pub fn max_cond(&self) -> f64 {
        self.max_cond
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The trapezoid Gramian against the closed form for constant μ:
    /// β = μ(s − t), S_ij = ∫_{−δ}^0 (μ u)^{i+j} / (i! j!) du.
    #[test]
    fn gramian_matches_the_closed_form_for_constant_mu() {
        let (mu, delta, h) = (0.7, 2.0, 1e-3);
        let mut o = Observer::new([0.0; 3], delta, 4000, 1e12);
        o.record(0.0, 0.0);
        let n = 3000;
        for k in 1..=n {
            o.record(k as f64 * h, mu * h);
        }
        let s = o.gramian().unwrap();
        let fact = [1.0, 1.0, 2.0];
        for i in 0..3 {
            for j in 0..3 {
                let p = (i + j) as i32;
                // ∫_{−δ}^0 (μu)^p du = −(−δ)^{p+1} μ^p / (p+1)
                let exact =
                    -(-delta).powi(p + 1) * mu.powi(p) / f64::from(p + 1) / (fact[i] * fact[j]);
                assert!(
                    (s[(i, j)] - exact).abs() < 1e-5 * (1.0 + exact.abs()),
                    "S[{i}{j}] {} vs {exact}",
                    s[(i, j)]
                );
            }
        }
        // Without the floor active, L solves S_o L = C2ᵀ.
        let l = o.update_gain();
        let r = s * l - Vector3::new(1.0, 0.0, 0.0);
        assert!(r.norm() < 1e-9, "{r}");
        assert_eq!(o.floored_cycles(), 0);
    }

    /// The error dynamics (59) under the implemented step converge for a
    /// μ(t) that passes through zero (the paper's u1d).
    #[test]
    fn estimation_error_converges_through_a_zero_of_mu() {
        let h = 1e-3;
        let mut o = Observer::new([-1.0, 0.0, 0.0], 2.0, 2100, 1e4);
        let mut z = Vector3::new(0.3, -0.5, 0.2);
        o.record(0.0, 0.0);
        let e0 = (z - o.estimate()).norm();
        for k in 1..=60_000 {
            let t = k as f64 * h;
            let mu = super::super::reference::SinusoidalReference::paper().u1d(t - h);
            // True z of (10) with v1 = 0, v2 = −z3 (any bounded input).
            let v2 = -0.2 * z[2];
            z += Vector3::new(mu * z[1], mu * z[2], v2) * h;
            o.record(t, mu * h);
            o.update_gain();
            o.step(h, mu, v2, 0.0, 0.0, z[0]);
        }
        let e = (z - o.estimate()).norm();
        assert!(e < 1e-3 * e0, "observer error {e:.3e} from {e0:.3e}");
        assert!(o.max_cond() > 1e2);
    }
}
