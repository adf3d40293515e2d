//! Offline robust-control design on small dense models (nalgebra): the
//! Riccati solver, H∞ norms, Glover–McFarlane loop shaping in observer form,
//! classical margins, the bounded-real LMI (8) of the observer loop and
//! Theorem 1's common-P conditions (24) (clarabel SDP). Used by `bench design autopilot`; cross-checked against
//! scipy and python-control in `tests/python/autopilot_design_check.py`.

// Index loops mirror the matrix algebra.
#![allow(clippy::needless_range_loop)]

pub mod care;
pub mod common_p;
pub mod hinf;
pub mod lmi;
pub mod margins;
pub mod ncf;
pub mod ss;

pub use care::{care, care_residual, lyapunov, RiccatiError};
pub use common_p::{solve_common_p, CommonPError, CommonPSolution, Objective};
pub use hinf::hinf_norm;
pub use lmi::{lmi8, max_eig, ObserverLoop};
pub use margins::{margins, Margins};
pub use ncf::{four_block, ncfsyn, NcfDesign, NcfError};
pub use ss::StateSpace;
