//! Control laws on SI signals (run time) and their offline design.
//!
//! A controller reads state slices and writes command slices, named by
//! [`Controller::state_names`] and friends; it never sees a frame, a transport
//! or a device type, and cannot tell whether its plant is emulated.
//!
//! - [`autopilot`]: the gain-scheduled observer-based pitch autopilot (eq. (5), law (26)).
//! - [`fin_position`]: the fin position loop (feedforward + PI with anti-windup).
//! - [`excitation`]: open-loop periodic excitation (multisine tables) for identification.
//! - [`reference`]: reference profiles from the scenario (steps, chirps, holds).
//! - [`robot`]: near-optimal tracking and regulation of a car-like robot (chained form).
//! - [`lpv`]: the MIVIDA LPV disturbance-rejection law at run time (SDFT estimator, K(z)N(z, θ(k))).
//! - [`zero`]: the open-loop controller (zero on every command slot).
//! - [`metrics`]: step and tracking metrics of recorded signals.
//! - [`robust`]: offline robust design (Riccati, H∞ norm, Glover–McFarlane).
// Link the system OpenBLAS that clarabel's SDP cones need.
extern crate openblas_src;

pub mod autopilot;
pub mod excitation;
pub mod fin_position;
pub mod lpv;
pub mod metrics;
pub mod params;
pub mod reference;
pub mod robot;
pub mod robust;
pub mod step_tracker;
pub mod zero;

pub use fin_position::{FinPositionController, FinPositionParams};
pub use params::ParamError;
pub use reference::Profile;

/// A run-time control law.
///
/// The host resolves the names once, before the run, and then calls
/// [`Controller::process`] every cycle with slices in exactly the order of
/// the names: `reference[i]` is `reference_names()[i]`, `state[i]` is
/// `state_names()[i]`, `commands[i]` is `command_names()[i]`. All signals
/// are SI (rad, rad/s, m/s²), and the unit is part of the name.
pub trait Controller: Send {
    /// A name for the record ("fin_position").
    fn name(&self) -> &str;
    /// The state it reads, by name (e.g. "fin_angle_rad").
    fn state_names(&self) -> &[&'static str];
    /// The commands it writes (e.g. "fin_angle_cmd_rad").
    fn command_names(&self) -> &[&'static str];
    /// The references it follows (e.g. "fin_angle_ref_rad").
    fn reference_names(&self) -> &[&'static str];
    /// Called once before the first cycle (may allocate).
    fn start(&mut self) {}
    /// One control cycle at time `t_s` (s since the run started). HOT PATH:
    /// never allocates, locks, logs or does I/O. Slices shorter than their
    /// name lists leave the commands untouched.
    fn process(&mut self, t_s: f64, reference: &[f64], state: &[f64], commands: &mut [f64]);
    /// Called once after the last cycle.
    fn stop(&mut self) {}
    /// Figures the law accumulated on line (costs, residues, estimator errors),
    /// read once after [`Controller::stop`]: `(name, value)`, SI, unit in the
    /// name. A scenario bounds them with `kind = "controller"` metrics.
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}
