//! Frozen-θ closed-loop eigenvalues on a discrete state-space plant: the
//! check that each iterate and the final controller stabilise (the IQC
//! theorem needs T_pq ∈ RH∞; the certificate needs every frozen θ).

use super::{Controller, LpvError, Notch};
use nalgebra::DMatrix;

/// x(k+1) = A x(k) + B u(k), y(k) = C x(k) (strictly proper: the bus delay
/// makes it so). Units: u in N, y in m/s² (physical, not scaled).
#[derive(Debug, Clone)]
pub struct DiscreteStateSpace {
    /// A (n_x × n_x).
    pub a: DMatrix<f64>,
    /// B (n_x × m).
    pub b: DMatrix<f64>,
    /// C (m × n_x).
    pub c: DMatrix<f64>,
}

/// The result of a frozen-θ sweep.
#[derive(Debug, Clone)]
pub struct FrozenCheck {
    /// (ρ Hz, spectral radius of the closed loop) per frozen value.
    pub radius: Vec<(f64, f64)>,
    /// Every radius < 1.
    pub stable: bool,
    /// The largest radius.
    pub worst_radius: f64,
}

impl DiscreteStateSpace {
    /// The closed-loop matrix of a → K → N(θ) → −u at frozen θ, K in physical units.
    pub fn closed_loop(
        &self,
        k: &Controller,
        notch: &Notch,
        theta: f64,
    ) -> Result<DMatrix<f64>, LpvError> {
        let m = self.b.ncols();
        let np = self.a.nrows();
        if self.c.nrows() != m || k.size() != m || self.c.ncols() != np || self.b.nrows() != np {
            return Err(LpvError::Input(
                "state-space and controller sizes differ".into(),
            ));
        }
        let n = k.order();
        let nk = m * n;
        let dim = np + nk + 2 * m;
        let (ok, os1, os2) = (np, np + nk, np + nk + m);
        // e = C x_p (m × dim)
        let mut e = DMatrix::zeros(m, dim);
        e.view_mut((0, 0), (m, np)).copy_from(&self.c);
        // r = x_K1 + X0 e
        let mut r = &k.x[0] * &e;
        if n >= 1 {
            for i in 0..m {
                r[(i, ok + i)] += 1.0;
            }
        }
        // v = r − βθ s1 − β² s2
        let b = notch.beta;
        let mut v = r.clone();
        for i in 0..m {
            v[(i, os1 + i)] -= b * theta;
            v[(i, os2 + i)] -= b * b;
        }
        let mut acl = DMatrix::zeros(dim, dim);
        // x_p⁺ = A x_p + B(−v)
        let mut top = -(&self.b * &v);
        {
            let mut tv = top.view_mut((0, 0), (np, np));
            tv += &self.a;
        }
        acl.view_mut((0, 0), (np, dim)).copy_from(&top);
        // K: x_i⁺ = −Yᵢ x₁ + x_{i+1} + (Xᵢ − Yᵢ X₀) e
        for i in 1..=n {
            let row = ok + (i - 1) * m;
            let mut blk = (&k.x[i] - &k.y[i] * &k.x[0]) * &e;
            for a in 0..m {
                for c in 0..m {
                    blk[(a, ok + c)] -= k.y[i][(a, c)];
                }
                if i < n {
                    blk[(a, ok + i * m + a)] += 1.0;
                }
            }
            acl.view_mut((row, 0), (m, dim)).copy_from(&blk);
        }
        // s1⁺ = v, s2⁺ = s1
        acl.view_mut((os1, 0), (m, dim)).copy_from(&v);
        for i in 0..m {
            acl[(os2 + i, os1 + i)] = 1.0;
        }
        Ok(acl)
    }

    /// Spectral radius of the frozen closed loop.
    pub fn radius(&self, k: &Controller, notch: &Notch, theta: f64) -> Result<f64, LpvError> {
        super::eig::spectral_radius(&self.closed_loop(k, notch, theta)?)
    }

    /// Frozen θ = θ(ρ) for `count` values of ρ evenly spaced on [lo, hi] Hz.
    pub fn frozen_sweep(
        &self,
        k: &Controller,
        notch: &Notch,
        rho_hz: [f64; 2],
        count: usize,
    ) -> Result<FrozenCheck, LpvError> {
        let count = count.max(2);
        let mut radius = Vec::with_capacity(count);
        for i in 0..count {
            let rho = rho_hz[0] + (rho_hz[1] - rho_hz[0]) * i as f64 / (count - 1) as f64;
            radius.push((rho, self.radius(k, notch, notch.theta(rho))?));
        }
        let worst = radius.iter().fold(0.0f64, |a, r| a.max(r.1));
        Ok(FrozenCheck {
            stable: worst < 1.0,
            worst_radius: worst,
            radius,
        })
    }
}
