//! `bench design KIND`: offline controller designs that write an output
//! directory (controller.json, summary.json, report.md).
//!
//! - [`autopilot`]: the missile pitch autopilot's local Glover–McFarlane
//!   designs in observer form (issue 5).
//! - [`mivida`]: the MIVIDA data-driven LPV controller (issue 4), report in [`mivida_report`].

pub mod autopilot;
pub mod autopilot_lmi;
pub mod autopilot_tables;
pub mod mivida;
pub mod mivida_report;
