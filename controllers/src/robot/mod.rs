//! Car-like robot: near-optimal tracking of a nonholonomic chained system
//! (Qu, Wang, Plaisted, Hull, "Global-stabilizing near-optimal control design
//! for nonholonomic chained systems", IEEE TAC 2006), with n = 4.
//!
//! - [`chained`]: the car's kinematics (83), its coordinate and control
//!   transformations into chained form (1), and the Lie-group tracking error.
//! - [`reference`]: the sinusoidal reference inputs of section V and the
//!   reference trajectory (2) they generate.
//! - [`riccati`]: the periodic solution P2(t) of the differential Riccati
//!   equation (28), computed offline and interpolated at run time.
//! - [`state_feedback`]: the sub-optimal (39) and near-optimal (49), (52)–(53)
//!   state feedbacks, the optimality residue (40), (54) and the cost (24).
//! - [`tracking`]: the law as it runs on a measured pose, with its figures.
//! - [`controller`]: the bench controller `robot_tracking` (bus law + shadow).
//! - [`observer`]: the observer (58) with the gain (66) of Lemma 5, kept well conditioned.
//! - [`regulation`]: example 4 (dynamic u1 of (20), time transformation τ = 2√(t − t0 + 1) − 2).
//! - [`regulation_controller`]: the bench controller `robot_regulation`.
//! - [`sim`]: a pure kinematic simulation of a law (no bus).

pub mod chained;
pub mod controller;
pub mod observer;
pub mod reference;
pub mod regulation;
pub mod regulation_controller;
pub mod riccati;
pub mod sim;
pub mod state_feedback;
pub mod tracking;
