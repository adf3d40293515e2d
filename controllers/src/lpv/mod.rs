//! The MIVIDA LPV disturbance-rejection law at run time (MIVIDA paper,
//! `data-driven-lpv-mivida.md`, sections III-B and IV-B), as read from the
//! offline design's `controller.json` (`docs/mivida-controller-format.md`).
//!
//! - [`controller_file`]: `controller.json` (schema `hilbench.mivida_lpv.v1`), read and checked.
//! - [`sdft`]: the damped sliding DFT on the measured accelerations and the
//!   interpolated strongest peak ρ̂(k) (section IV-B).
//! - [`law`]: K_N(z, θ(k)) = K(z) N(z, θ(k)) (eq. 10) as difference
//!   equations on the X, Y coefficients, with output saturation and anti-windup.
//! - [`mivida_lpv`]: the [`crate::Controller`]: estimator → θ(k) → law,
//!   with the safety logic (start-up, stale sensor frames, saturation episodes)
//!   and the law's own task execution time.
pub mod controller_file;
pub mod law;
pub mod mivida_lpv;
pub mod sdft;
