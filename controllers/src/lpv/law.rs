//! K_N(z, θ(k)) = K(z) N(z, θ(k)) (MIVIDA paper, eq. 10) as difference
//! equations, exactly as `docs/mivida-controller-format.md` fixes them:
//!
//! ```text
//! N:  v(k) = w(k) − β θ(k) v(k−1) − β² v(k−2)             (θ(k) multiplies v(k−1): the LFT the design assumed)
//! K:  u(k) = Σ_{i=0..n} Xᵢ e(k−i) − Σ_{i=1..n} Yᵢ u(k−i)   (Σ Yᵢ u(k−i) = Σ Xᵢ e(k−i), Y₀ = I)
//! ```
//!
//! in negative feedback: the force is −K_N·a. With `n_position = "input"`
//! the chain is a → N → K → sat → −u; with `"output"` it is a → K → N → sat → −u.
//!
//! # Saturation and anti-windup
//!
//! Each output channel is clamped to ±`force_limit_n`. The block that drives
//! the clamp remembers the value actually applied, not the one it computed:
//! with N at the input, K's past outputs u(k−i) in the recursion are the
//! clamped ones (the format's anti-windup); with N at the output, N's past
//! outputs v(k−1), v(k−2) are the clamped ones (K is not clamped there and
//! keeps its own outputs). The clamp is what the runner sends: the loop never
//! acts on a value the law does not know.
//!
//! Storage is allocated once in [`LpvLaw::new`]; [`LpvLaw::step`] never allocates.

use super::controller_file::{LpvControllerFile, NPosition};

/// The law's difference equations and their state.
#[derive(Debug, Clone)]
pub struct LpvLaw {
    n_e: usize,
    n_u: usize,
    order: usize,
    position: NPosition,
    beta: f64,
    limit: f64,
    /// Xᵢ[r][c] at i·n_u·n_e + r·n_e + c, i = 0..=n.
    x: Vec<f64>,
    /// Yᵢ[r][c] at (i−1)·n_u·n_u + r·n_u + c, i = 1..=n.
    y: Vec<f64>,
    /// e(k−i)[c] at i·n_e + c, i = 0..=n (index 0: the newest).
    e_hist: Vec<f64>,
    /// u(k−i)[r] at (i−1)·n_u + r, i = 1..=n.
    u_hist: Vec<f64>,
    /// N's v(k−1), v(k−2) per channel it filters.
    v1: Vec<f64>,
    v2: Vec<f64>,
    /// Scratch: K's output this step.
    u: Vec<f64>,
}

impl LpvLaw {
    /// The law of a checked controller file, states at zero.
    pub fn new(f: &LpvControllerFile) -> Self {
        let (n_e, n_u, order) = (f.inputs.len(), f.outputs.len(), f.order);
        let mut x = Vec::with_capacity((order + 1) * n_u * n_e);
        for m in &f.x {
            for row in m {
                x.extend_from_slice(row);
            }
        }
        let mut y = Vec::with_capacity(order * n_u * n_u);
        for m in f.y.iter().skip(1) {
            for row in m {
                y.extend_from_slice(row);
            }
        }
        let n_n = match f.n_position {
            NPosition::Input => n_e,
            NPosition::Output => n_u,
        };
        LpvLaw {
            n_e,
            n_u,
            order,
            position: f.n_position,
            beta: f.beta,
            limit: f.force_limit_n,
            x,
            y,
            e_hist: vec![0.0; (order + 1) * n_e],
            u_hist: vec![0.0; order * n_u],
            v1: vec![0.0; n_n],
            v2: vec![0.0; n_n],
            u: vec![0.0; n_u],
        }
    }

    /// Number of input channels (measured accelerations).
    pub fn n_inputs(&self) -> usize {
        self.n_e
    }

    /// Number of output channels (forces).
    pub fn n_outputs(&self) -> usize {
        self.n_u
    }

    /// Output clamp per channel, N.
    pub fn limit(&self) -> f64 {
        self.limit
    }

    /// Change the output clamp (N, > 0).
    pub fn set_limit(&mut self, limit: f64) {
        if limit > 0.0 && limit.is_finite() {
            self.limit = limit;
        }
    }

    /// Every state to zero (the law as if it had never run).
    pub fn reset(&mut self) {
        for v in self
            .e_hist
            .iter_mut()
            .chain(self.u_hist.iter_mut())
            .chain(self.v1.iter_mut())
            .chain(self.v2.iter_mut())
            .chain(self.u.iter_mut())
        {
            *v = 0.0;
        }
    }

    /// All states finite.
    pub fn is_finite(&self) -> bool {
        self.e_hist
            .iter()
            .chain(&self.u_hist)
            .chain(&self.v1)
            .chain(&self.v2)
            .all(|v| v.is_finite())
    }

    /// One step of N with θ(k) on channel `c`: returns v(k) (not yet stored).
    #[inline]
    fn n_out(&self, c: usize, theta: f64, w: f64) -> f64 {
        let b = self.beta;
        w - b * theta * self.v1[c] - b * b * self.v2[c]
    }

    #[inline]
    fn n_store(&mut self, c: usize, v: f64) {
        self.v2[c] = self.v1[c];
        self.v1[c] = v;
    }

    /// K's output for the e history as it stands (e_hist[0] = e(k)), into `self.u`.
    fn k_output(&mut self) {
        let (n_e, n_u) = (self.n_e, self.n_u);
        for r in 0..n_u {
            let mut acc = 0.0;
            for i in 0..=self.order {
                let xi = &self.x[i * n_u * n_e + r * n_e..i * n_u * n_e + (r + 1) * n_e];
                let ei = &self.e_hist[i * n_e..(i + 1) * n_e];
                for (a, b) in xi.iter().zip(ei) {
                    acc += a * b;
                }
            }
            for i in 1..=self.order {
                let yi =
                    &self.y[(i - 1) * n_u * n_u + r * n_u..(i - 1) * n_u * n_u + (r + 1) * n_u];
                let ui = &self.u_hist[(i - 1) * n_u..i * n_u];
                for (a, b) in yi.iter().zip(ui) {
                    acc -= a * b;
                }
            }
            self.u[r] = acc;
        }
    }

    /// Push e(k) into K's input history.
    fn push_e(&mut self, e: impl Fn(usize) -> f64) {
        let n_e = self.n_e;
        if self.order > 0 {
            self.e_hist.copy_within(0..self.order * n_e, n_e);
        }
        for c in 0..n_e {
            self.e_hist[c] = e(c);
        }
    }

    /// Push K's u(k) (what K is to remember) into its output history.
    fn push_u(&mut self, u: impl Fn(usize) -> f64) {
        let n_u = self.n_u;
        if self.order == 0 {
            return;
        }
        if self.order > 1 {
            self.u_hist.copy_within(0..(self.order - 1) * n_u, n_u);
        }
        for r in 0..n_u {
            self.u_hist[r] = u(r);
        }
    }

    /// One sample: measured `a` (n_inputs, m/s²) scaled by `gain` (1 in closed
    /// loop, the bumpless ramp below 1), θ(k); writes the force commands
    /// −sat(K_N a) into `force` (n_outputs, N). Returns true when a channel
    /// was clamped.
    pub fn step(&mut self, theta: f64, a: &[f64], gain: f64, force: &mut [f64]) -> bool {
        let lim = self.limit;
        let mut clamped = false;
        match self.position {
            NPosition::Input => {
                // a → N → e
                for c in 0..self.n_e {
                    let w = gain * a.get(c).copied().unwrap_or(0.0);
                    let v = self.n_out(c, theta, w);
                    self.n_store(c, v);
                }
                let v1 = std::mem::take(&mut self.v1);
                self.push_e(|c| v1[c]);
                self.v1 = v1;
                self.k_output();
                for r in 0..self.n_u {
                    let u = self.u[r];
                    let s = u.clamp(-lim, lim);
                    clamped |= s != u;
                    self.u[r] = s;
                    if let Some(f) = force.get_mut(r) {
                        *f = -s;
                    }
                }
                let u = std::mem::take(&mut self.u);
                self.push_u(|r| u[r]);
                self.u = u;
            }
            NPosition::Output => {
                self.push_e(|c| gain * a.get(c).copied().unwrap_or(0.0));
                self.k_output();
                let u = std::mem::take(&mut self.u);
                self.push_u(|r| u[r]);
                for (r, &ur) in u.iter().enumerate() {
                    let v = self.n_out(r, theta, ur);
                    let s = v.clamp(-lim, lim);
                    clamped |= s != v;
                    self.n_store(r, s);
                    if let Some(f) = force.get_mut(r) {
                        *f = -s;
                    }
                }
                self.u = u;
            }
        }
        clamped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lpv::controller_file::LpvControllerFile;

    fn siso(position: NPosition, x: &[f64], y: &[f64], limit: f64) -> LpvControllerFile {
        LpvControllerFile {
            origin: "test".into(),
            ts_s: 1e-3,
            inputs: vec!["a".into()],
            outputs: vec!["f".into()],
            order: x.len() - 1,
            x: x.iter().map(|v| vec![vec![*v]]).collect(),
            y: y.iter().map(|v| vec![vec![*v]]).collect(),
            beta: 0.9,
            rho_bar_hz: 60.0,
            n_position: position,
            rho_interval_hz: [50.0, 70.0],
            rate_bound_hz: 1.0,
            force_limit_n: limit,
            design: serde_json::Value::Null,
        }
    }

    /// SISO, both positions: the law equals the two recursions written out by hand.
    #[test]
    fn siso_matches_hand_recursion() {
        let (x, y) = ([0.3, -0.2, 0.1], [1.0, -0.5, 0.06]);
        for pos in [NPosition::Input, NPosition::Output] {
            let f = siso(pos, &x, &y, 1e9);
            let mut law = LpvLaw::new(&f);
            let (mut v, mut e, mut u) = ([0.0; 3], [0.0; 3], [0.0; 3]);
            for k in 0..200 {
                let a = ((k * 13 % 17) as f64 - 8.0) * 0.1;
                let th = -2.0 * (0.3 + 0.001 * k as f64).cos();
                let mut out = [0.0];
                law.step(th, &[a], 1.0, &mut out);
                let b = 0.9;
                let want = match pos {
                    NPosition::Input => {
                        let vk = a - b * th * v[0] - b * b * v[1];
                        v = [vk, v[0], v[1]];
                        e = [vk, e[0], e[1]];
                        let uk =
                            x[0] * e[0] + x[1] * e[1] + x[2] * e[2] - y[1] * u[0] - y[2] * u[1];
                        u = [uk, u[0], u[1]];
                        -uk
                    }
                    NPosition::Output => {
                        e = [a, e[0], e[1]];
                        let uk =
                            x[0] * e[0] + x[1] * e[1] + x[2] * e[2] - y[1] * u[0] - y[2] * u[1];
                        u = [uk, u[0], u[1]];
                        let vk = uk - b * th * v[0] - b * b * v[1];
                        v = [vk, v[0], v[1]];
                        -vk
                    }
                };
                assert!(
                    (out[0] - want).abs() < 1e-12,
                    "{pos:?} k {k}: {} vs {want}",
                    out[0]
                );
            }
        }
    }

    /// Anti-windup: with the clamp active, K remembers the clamped u.
    #[test]
    fn clamped_value_is_what_k_remembers() {
        let f = siso(NPosition::Input, &[1.0, 0.0], &[1.0, -0.99], 0.5);
        let mut law = LpvLaw::new(&f);
        let mut out = [0.0];
        let mut any = false;
        for _ in 0..100 {
            any |= law.step(0.0, &[1.0], 1.0, &mut out);
            assert!(out[0].abs() <= 0.5 + 1e-15);
            assert_eq!(law.u_hist[0], -out[0]);
        }
        assert!(any);
        law.reset();
        assert!(law.u_hist.iter().chain(&law.e_hist).all(|v| *v == 0.0));
    }
}
