//! Regulation (posture stabilisation) of chained form (1), n = 4, by the
//! paper's example 4 (section II-F).
//!
//! - u1 is the dynamic feedback (20):
//!   u̇1 = −u1/(t − t0 + 1) − [ω² − 1/(4(t − t0 + 1)²)] x1, u1(t0) = c_u ‖x(t0)‖,
//!   so that x1(t) = (t − t0 + 1)^{−1/2} [x1(t0) cos ω(t − t0) + (u1(t0) + x1(t0)/2)/ω · sin ω(t − t0)].
//! - The time transformation τ = 2√(t − t0 + 1) − 2 with u1' = √(t − t0 + 1) u1
//!   and u2' = √(t − t0 + 1) u2 gives (22): dz_s/dτ = u1'(τ) A2* z_s + B2 u2',
//!   uniformly completely controllable; u1'(τ) is known in closed form from
//!   x(t0). u2' = −r2⁻¹ B2ᵀ P(τ) z_s with P the solution of (28) in τ (q2 C2ᵀC2,
//!   C2 = [1 0 0]) integrated backwards from P(τ_f) = I over a horizon
//!   beyond the run, and stored on a grid: computed once, at t0, when x(t0)
//!   is known (so this law is for the kinematic simulation; on the bus the
//!   sweep would have to run in the first cycle — not done here).
//!
//! Convergence is asymptotic, not exponential: x1 decays as (t − t0 + 1)^{−1/2}.
//!
//! Found here: ω trades the two parts against each other. In τ, u1'(τ) is a
//! chirp (its frequency ω√(t+1) grows with τ), so it is not uniformly
//! continuous in τ and the controllability of (22) weakens as t grows: with
//! ω = 0.5, ‖z_s(200 s)‖ was still ≈ 12 % of ‖x(t0)‖ from (−2, −1, π, 0);
//! with ω = 0.1 it is ≈ 1e-6 but x1's amplitude (u1(t0) + x1(t0)/2)/ω is
//! 5× larger (x1(200 s) ≈ 1.8).

use nalgebra::{Matrix3, Vector3};

use super::chained::Chained;
use super::riccati::riccati_rhs;

/// Design parameters of example 4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegulationParams {
    /// ω of (20) (rad/s).
    pub omega_radps: f64,
    /// c_u of u1(t0) = c_u ‖x(t0)‖.
    pub c_u: f64,
    /// q2 of the τ-domain cost.
    pub q2: f64,
    /// r2.
    pub r2: f64,
    /// Riccati horizon in t (s), beyond the run.
    pub horizon_s: f64,
    /// Grid step in τ.
    pub dtau: f64,
}

/// The law. Its Riccati grid is allocated by [`RegulationLaw::allocate`]
/// and filled, once x(t0) is known, by a backward sweep that can be spread
/// over cycles ([`RegulationLaw::sweep`]) so that no cycle allocates or
/// overruns; u2 = 0 until the sweep is done.
#[derive(Debug, Clone)]
pub struct RegulationLaw {
    p: RegulationParams,
    a: f64,
    b: f64,
    u1: f64,
    t0_s: Option<f64>,
    t_last_s: f64,
    grid: Vec<Matrix3<f64>>,
    h_tau: f64,
    tau_f: f64,
    /// Next grid index the sweep fills (counts down; 0 filled = done).
    next: usize,
    done: bool,
}

impl RegulationLaw {
    /// u1'(τ) of example 4 at t' = t − t0 (closed form from x1(t0), u1(t0)).
    fn u1_prime(a: f64, b: f64, omega: f64, t: f64) -> f64 {
        let s = t + 1.0;
        let (sn, cs) = (omega * t).sin_cos();
        -(a * cs + b * sn) / (2.0 * s) + omega * (-a * sn + b * cs)
    }

    /// Allocates the grid for `p` (no design yet).
    pub fn allocate(p: RegulationParams) -> Self {
        let tau_f = 2.0 * (p.horizon_s + 1.0).sqrt() - 2.0;
        let n = ((tau_f / p.dtau).ceil() as usize).max(1);
        RegulationLaw {
            p,
            a: 0.0,
            b: 0.0,
            u1: 0.0,
            t0_s: None,
            t_last_s: 0.0,
            grid: vec![Matrix3::identity(); n + 1],
            h_tau: tau_f / n as f64,
            tau_f,
            next: n,
            done: false,
        }
    }

    /// Designs the law for x(t0 = 0) = `x0` at once (kinematic simulation).
    pub fn new(p: RegulationParams, x0: Chained) -> Self {
        let mut law = Self::allocate(p);
        law.begin(0.0, x0);
        law.sweep(usize::MAX);
        law
    }

    /// Back to "not started" (the grid is kept, to be refilled).
    pub fn reset(&mut self) {
        self.t0_s = None;
        self.done = false;
        self.next = self.grid.len() - 1;
        self.u1 = 0.0;
    }

    /// Starts at t0 with x(t0): u1(t0) = c_u ‖x(t0)‖, and the closed-form
    /// constants of u1'(τ); the sweep restarts from P(τ_f) = I.
    pub fn begin(&mut self, t0_s: f64, x0: Chained) {
        let norm = x0.iter().map(|v| v * v).sum::<f64>().sqrt();
        self.u1 = self.p.c_u * norm;
        self.a = x0[0];
        self.b = (self.u1 + 0.5 * x0[0]) / self.p.omega_radps;
        self.t0_s = Some(t0_s);
        self.t_last_s = t0_s;
        let n = self.grid.len() - 1;
        self.grid[n] = Matrix3::identity();
        self.next = n;
        self.done = false;
    }

    /// Up to `max_steps` RK4 steps of the backward sweep of (28) in τ.
    pub fn sweep(&mut self, max_steps: usize) {
        let (a, b, p) = (self.a, self.b, self.p);
        let h = self.h_tau;
        let t_of = |tau: f64| (0.5 * (tau + 2.0)).powi(2) - 1.0;
        let f = |pm: &Matrix3<f64>, tau: f64| {
            riccati_rhs(
                pm,
                Self::u1_prime(a, b, p.omega_radps, t_of(tau)),
                p.q2,
                p.r2,
            )
        };
        let mut steps = 0;
        while !self.done && steps < max_steps {
            let k = self.next - 1;
            let pm = self.grid[k + 1];
            let tau = (k + 1) as f64 * h;
            let k1 = f(&pm, tau);
            let k2 = f(&(pm - k1 * (h / 2.0)), tau - h / 2.0);
            let k3 = f(&(pm - k2 * (h / 2.0)), tau - h / 2.0);
            let k4 = f(&(pm - k3 * h), tau - h);
            let q = pm - (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            self.grid[k] = (q + q.transpose()) * 0.5;
            self.next = k;
            self.done = k == 0;
            steps += 1;
        }
    }

    /// The sweep has filled the grid.
    pub fn ready(&self) -> bool {
        self.done
    }

    /// P(τ) by linear interpolation on the grid (held beyond the horizon).
    fn p_at(&self, tau: f64) -> Matrix3<f64> {
        let n = self.grid.len() - 1;
        let x = (tau / self.tau_f * n as f64).clamp(0.0, n as f64);
        let k = (x as usize).min(n - 1);
        let s = x - k as f64;
        self.grid[k] * (1.0 - s) + self.grid[k + 1] * s
    }

    /// One cycle at t with measured chained x: (u1, u2). u1 is the state of
    /// (20), advanced here from the last call with the measured x1; u2 = 0
    /// until the sweep is done. Call [`RegulationLaw::begin`] first.
    pub fn step(&mut self, t_s: f64, x: Chained) -> (f64, f64) {
        let Some(t0) = self.t0_s else {
            return (0.0, 0.0);
        };
        let h = t_s - self.t_last_s;
        if h > 0.0 {
            // d(s u1)/dt = −s g x1 with s = t − t0 + 1, g = ω² − 1/(4 s²):
            // trapezoid in s, x1 held at its value measured now.
            let s0 = self.t_last_s - t0 + 1.0;
            let s1 = t_s - t0 + 1.0;
            let g = self.p.omega_radps.powi(2) - 1.0 / (4.0 * s1 * s1);
            self.u1 = (s0 * self.u1 - 0.5 * (s0 + s1) * g * x[0] * h) / s1;
            self.t_last_s = t_s;
        }
        if !self.done {
            return (self.u1, 0.0);
        }
        let s = t_s - t0 + 1.0;
        let tau = 2.0 * s.sqrt() - 2.0;
        let pm = self.p_at(tau);
        let z = Vector3::new(x[1], x[2], x[3]);
        let u2p = -(pm * z)[2] / self.p.r2;
        (self.u1, u2p / s.sqrt())
    }

    /// x1 predicted by the closed form of example 4 at t (t0 = 0).
    pub fn x1_closed_form(&self, t_s: f64) -> f64 {
        let (sn, cs) = (self.p.omega_radps * t_s).sin_cos();
        (self.a * cs + self.b * sn) / (t_s + 1.0).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::chained::chained_rhs;

    fn params() -> RegulationParams {
        RegulationParams {
            omega_radps: 0.1,
            c_u: 1.0,
            q2: 1.0,
            r2: 1.0,
            horizon_s: 260.0,
            dtau: 1e-3,
        }
    }

    /// From several initial postures (chained x(t0)), the chained system
    /// under example 4's law goes to the origin: x1 follows its closed form,
    /// and ‖[x2, x3, x4]‖ at 200 s is below 2 % of ‖x(t0)‖ (ω = 0.1; x1 itself decays only as (t+1)^{−1/2}).
    #[test]
    fn regulation_from_several_postures() {
        let starts: [Chained; 4] = [
            [-2.0, -1.0, std::f64::consts::PI, 0.0],
            [1.0, 2.0, 0.0, 0.0],
            [0.0, 1.0, -0.5, 0.3],
            [3.0, -2.0, 1.0, -1.0],
        ];
        for x0 in starts {
            let mut law = RegulationLaw::new(params(), x0);
            let mut x = x0;
            let h = 1e-3;
            let n = 200_000;
            let mut worst_x1 = 0.0f64;
            for k in 0..n {
                let t = k as f64 * h;
                let (u1, u2) = law.step(t, x);
                // RK4 with (u1, u2) held.
                let add = |x: Chained, d: Chained, c: f64| -> Chained {
                    std::array::from_fn(|i| x[i] + c * d[i])
                };
                let k1 = chained_rhs(x, u1, u2);
                let k2 = chained_rhs(add(x, k1, h / 2.0), u1, u2);
                let k3 = chained_rhs(add(x, k2, h / 2.0), u1, u2);
                let k4 = chained_rhs(add(x, k3, h), u1, u2);
                x = std::array::from_fn(|i| {
                    x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                });
                worst_x1 = worst_x1.max((x[0] - law.x1_closed_form(t + h)).abs());
            }
            let n0 = x0.iter().map(|v| v * v).sum::<f64>().sqrt();
            let zf = (x[1] * x[1] + x[2] * x[2] + x[3] * x[3]).sqrt();
            eprintln!(
                "x0 {x0:?}: x(200) = {x:.3?}, ‖z_s‖ {zf:.3e}, x1 vs closed form ≤ {worst_x1:.2e}"
            );
            // x1 decays as (t+1)^{-1/2} (its closed form); z_s = [x2, x3, x4] goes to 0.
            assert!(zf < 2e-2 * n0, "‖z_s(200)‖ = {zf}");
            assert!(
                worst_x1 < 1e-2 * n0,
                "x1 departs from (20)'s closed form by {worst_x1}"
            );
        }
    }
}
