//! Offline design of the MIVIDA data-driven LPV disturbance-rejection
//! controller (Klauser & Karimi, `data-driven-lpv-mivida.md`, sections II–III;
//! issue 4, design half). Pure functions on frequency-response data; the run
//! time (SDFT, the time-varying law) lives elsewhere.
//!
//! The law is K_N(z, θ(k)) = K(z) N(z, θ(k)) (eq. 10), K = Y⁻¹X, in negative
//! feedback u = −K_N a, with N *after* K (`n_position = "output"`):
//! a → K → N → −u. Sensitivity S = (I + P2 K_N)⁻¹.
//!
//! - [`notch`]: N(z, θ) of eq. (10), θ = −2 cos(2π ρ Ts) and the Hz scaling;
//! - [`lft`]: the exact, stable LFT of N that pulls δθ and its increment out
//!   (replaces the printed eqs. (12)–(13)), with a time-domain simulator;
//! - [`poly`]: matrix polynomials X, Y in z⁻¹ and the variable layout;
//! - [`sdp`]: Hermitian LMIs → clarabel's real PSD triangle cones;
//! - [`data`]: the design data (P2, P1 per frequency, scaled) and interpolation;
//! - [`lmis`]: the frequency-wise LMIs of Algorithm 1 (eqs. 6–8, 15–19);
//! - [`alg1`]: Algorithm 1 (and the no-rate baseline of ref. [17]);
//! - [`alg2`]: Algorithm 2, the full multiplier of eq. (3) with K fixed;
//! - [`closed_loop`]: frozen-θ closed-loop eigenvalues on a state-space plant;
//! - [`certify`]: the optimiser-independent certificate on a fine grid;
//! - [`grid`]: design-grid placement.

// Index loops mirror the matrix algebra.
#![allow(clippy::needless_range_loop)]

pub mod alg1;
pub mod alg2;
pub mod certify;
pub mod closed_loop;
pub mod data;
pub mod grid;
pub mod lft;
pub mod lmis;
pub mod notch;
pub mod poly;
pub mod sdp;

pub use alg1::{algorithm1, Alg1Config, Alg1Iteration, Alg1Result, RateModel};
pub use alg2::{algorithm2, Alg2Config, Alg2Result, Multiplier};
pub use certify::{certify, Certificate, CertifyConfig};
pub use closed_loop::{DiscreteStateSpace, FrozenCheck};
pub use data::{DesignData, FreqPoint};
pub use lmis::Channel;
pub use notch::Notch;
pub use poly::Controller;

/// Errors of the LPV design.
#[derive(Debug, thiserror::Error)]
pub enum LpvError {
    /// The inputs do not fit (dimensions, non-finite numbers, empty grids).
    #[error("lpv design input: {0}")]
    Input(String),
    /// The SDP solver failed (NumericalError, InsufficientProgress, …) or the
    /// problem is infeasible: clarabel reports infeasibility as NumericalError
    /// often, so both are treated as "infeasible or failed".
    #[error("lpv design SDP: {0}")]
    Solver(String),
    /// No stabilising iterate (the first solve already destabilises).
    #[error("lpv design: {0}")]
    Design(String),
}

/// Complex scalar.
pub type C64 = nalgebra::Complex<f64>;
/// Dense complex matrix.
pub type CMat = nalgebra::DMatrix<C64>;
