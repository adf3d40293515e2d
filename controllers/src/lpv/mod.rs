//! Offline design of the MIVIDA data-driven LPV disturbance-rejection
//! controller (`data-driven-lpv-mivida.md`, sections II–III), pure functions
//! on frequency-response data, and its run time (sections III-B, IV-B), as
//! read from the design's `controller.json` (`docs/mivida-controller-format.md`).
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
//! - [`eig`]: eigenvalues that always return (nalgebra 0.33's QR can loop for ever);
//! - [`certify`]: the optimiser-independent certificate on a fine grid;
//! - [`nyquist`]: the data-only stabilisation check (generalised Nyquist count on FRF data);
//! - [`grid`]: design-grid placement.
//!
//! Run time:
//! - [`controller_file`]: `controller.json` (schema `hilbench.mivida_lpv.v1`), read and checked;
//! - [`sdft`]: the damped sliding DFT on the measured accelerations and the
//!   interpolated strongest peak ρ̂(k) (section IV-B);
//! - [`law`]: K_N(z, θ(k)) as difference equations on the X, Y coefficients,
//!   with output saturation and anti-windup;
//! - [`mivida_lpv`]: the [`crate::Controller`]: estimator → θ(k) → law, with the
//!   safety logic (start-up, stale sensor frames, saturation episodes) and the
//!   law's own task execution time.

// Index loops mirror the matrix algebra.
#![allow(clippy::needless_range_loop)]

pub mod alg1;
pub mod alg2;
pub mod certify;
pub mod closed_loop;
pub mod controller_file;
pub mod data;
pub mod eig;
pub mod grid;
pub mod law;
pub mod lft;
pub mod lmis;
pub mod mivida_lpv;
pub mod notch;
pub mod nyquist;
pub mod poly;
pub mod sdft;
pub mod sdp;

pub use alg1::{
    algorithm1, rate_bounded_from_norate, Alg1Config, Alg1Iteration, Alg1Result, RateModel,
};
pub use alg2::{algorithm2, Alg2Config, Alg2Result, Multiplier};
pub use certify::{certify, Certificate, CertifyConfig};
pub use closed_loop::{DiscreteStateSpace, FrozenCheck};
pub use data::{DesignData, FreqPoint};
pub use lmis::Channel;
pub use notch::Notch;
pub use nyquist::{nyquist_count, nyquist_sweep, NyquistConfig, NyquistCount};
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
