//! Glover–McFarlane H∞ loop shaping (normalised coprime factor robust
//! stabilisation) of a strictly proper shaped plant G_s = (A, B, C, 0), in the
//! observer form of the autopilot paper's eq. (4).
//!
//! Following Skogestad & Postlethwaite, *Multivariable Feedback Control*,
//! 2nd ed., §9.4.1 (and `JuliaControl/RobustAndOptimalControl.jl`
//! `glover_mcfarlane`), with D = 0:
//!
//! ```text
//! control ARE:  Aᵀ X + X A − X B Bᵀ X + Cᵀ C = 0
//! filter  ARE:  A Z + Z Aᵀ − Z Cᵀ C Z + B Bᵀ = 0
//! γ_min = √(1 + ρ(X Z)),   ε_max = 1/γ_min
//! ```
//!
//! and, for a chosen γ > γ_min, the central controller written as an
//! observer (Sefton & Glover; MUSYN `ncfsyn`):
//!
//! ```text
//! x̂̇ = (A + B K + L C) x̂ − L y,     u = K x̂,
//! K = −Bᵀ X,   L = −[I − γ⁻²(I + Z X)]⁻¹ Z Cᵀ
//! ```
//!
//! which is Skogestad's eq. (9.80) with a positive-feedback sign convention
//! (u = K(s) y, K(s) = K (sI − A − BK − LC)⁻¹ (−L)).
//!
//! The margin the implemented controller achieves,
//! b(G_s, K) = 1/‖[I; K](I − G_s K)⁻¹ [I, G_s]‖∞, is computed with
//! [`super::hinf::hinf_norm`]; b ≤ ε_max, with equality only at γ = γ_min.

use nalgebra::DMatrix;
use thiserror::Error;

use super::care::{care, RiccatiError};
use super::hinf::hinf_norm;
use super::ss::StateSpace;

/// Why a loop-shaping design failed.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum NcfError {
    /// A Riccati equation failed.
    #[error(transparent)]
    Riccati(#[from] RiccatiError),
    /// The shaped plant is not strictly proper, or γ factor ≤ 1.
    #[error("ncf: {0}")]
    Input(&'static str),
    /// The closed loop is unstable or its norm failed.
    #[error("ncf: closed loop {0}")]
    ClosedLoop(&'static str),
}

/// One Glover–McFarlane design in observer form.
#[derive(Debug, Clone, PartialEq)]
pub struct NcfDesign {
    /// Control ARE solution X.
    pub x: DMatrix<f64>,
    /// Filter ARE solution Z.
    pub z: DMatrix<f64>,
    /// γ_min = √(1 + ρ(XZ)).
    pub gamma_min: f64,
    /// The γ used for the controller.
    pub gamma: f64,
    /// State-feedback gain K = −BᵀX (m×n).
    pub k: DMatrix<f64>,
    /// Observer gain L (n×p).
    pub l: DMatrix<f64>,
    /// b(G_s, K) of the implemented controller.
    pub b_achieved: f64,
}

impl NcfDesign {
    /// ε_max = 1/γ_min.
    pub fn eps_max(&self) -> f64 {
        1.0 / self.gamma_min
    }
    /// The controller as a state-space model from y to u (positive feedback).
    pub fn controller(&self, gs: &StateSpace) -> StateSpace {
        let ak = &gs.a + &gs.b * &self.k + &self.l * &gs.c;
        StateSpace {
            a: ak,
            b: -&self.l,
            c: self.k.clone(),
            d: DMatrix::zeros(self.k.nrows(), self.l.ncols()),
        }
    }
}

/// Spectral radius of a square matrix.
fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

/// The closed loop (v₁ at the output, v₂ at the input) → (e, K e) whose H∞
/// norm is 1/b(G, K) for positive feedback u = K y (D_K = 0, D_G = 0):
/// e = v₁ + G(v₂ + K e).
pub fn four_block(g: &StateSpace, k: &StateSpace) -> StateSpace {
    let (n, nk, m, p) = (g.n(), k.n(), g.m(), g.p());
    let mut a = DMatrix::zeros(n + nk, n + nk);
    a.view_mut((0, 0), (n, n)).copy_from(&g.a);
    a.view_mut((0, n), (n, nk)).copy_from(&(&g.b * &k.c));
    a.view_mut((n, 0), (nk, n)).copy_from(&(&k.b * &g.c));
    a.view_mut((n, n), (nk, nk)).copy_from(&k.a);
    let mut b = DMatrix::zeros(n + nk, p + m);
    b.view_mut((0, p), (n, m)).copy_from(&g.b);
    b.view_mut((n, 0), (nk, p)).copy_from(&k.b);
    let mut c = DMatrix::zeros(p + m, n + nk);
    c.view_mut((0, 0), (p, n)).copy_from(&g.c);
    c.view_mut((p, n), (m, nk)).copy_from(&k.c);
    let mut d = DMatrix::zeros(p + m, p + m);
    for i in 0..p {
        d[(i, i)] = 1.0;
    }
    StateSpace { a, b, c, d }
}

/// Design for the shaped plant `gs` (D must be 0) at γ = `gamma_factor`·γ_min.
pub fn ncfsyn(gs: &StateSpace, gamma_factor: f64) -> Result<NcfDesign, NcfError> {
    if gs.d.iter().any(|v| *v != 0.0) {
        return Err(NcfError::Input(
            "shaped plant must be strictly proper (D = 0)",
        ));
    }
    if !(gamma_factor.is_finite() && gamma_factor > 1.0) {
        return Err(NcfError::Input("gamma factor must be > 1"));
    }
    let n = gs.n();
    let x = care(
        &gs.a,
        &(&gs.b * gs.b.transpose()),
        &(gs.c.transpose() * &gs.c),
    )?;
    let at = gs.a.transpose();
    let z = care(
        &at,
        &(gs.c.transpose() * &gs.c),
        &(&gs.b * gs.b.transpose()),
    )?;
    let gamma_min = (1.0 + spectral_radius(&(&x * &z))).sqrt();
    let gamma = gamma_factor * gamma_min;
    let eye = DMatrix::<f64>::identity(n, n);
    let w = &eye - (&eye + &z * &x) / (gamma * gamma);
    let k = -(gs.b.transpose() * &x);
    let l = -(w
        .lu()
        .solve(&(&z * gs.c.transpose()))
        .ok_or(NcfError::Input("I − γ⁻²(I + ZX) singular"))?);
    let mut d = NcfDesign {
        x,
        z,
        gamma_min,
        gamma,
        k,
        l,
        b_achieved: 0.0,
    };
    let cl = four_block(gs, &d.controller(gs));
    if !cl.is_stable() {
        return Err(NcfError::ClosedLoop("unstable"));
    }
    let (norm, _) = hinf_norm(&cl, 1e-10).ok_or(NcfError::ClosedLoop("H∞ norm failed"))?;
    d.b_achieved = 1.0 / norm;
    Ok(d)
}
