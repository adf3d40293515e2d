//! The robot tracking law as a bench [`Controller`] (`kind = "robot_tracking"`).
//!
//! Reads the pose sensor (`pose_x_m`, `pose_y_m`, `pose_theta_rad`,
//! `pose_steer_rad`), writes `wheel_rate_cmd_radps` (ω_c1) and
//! `steer_rate_cmd_radps` (ω_c2). P2(t) of (28) is solved when the
//! controller is built (offline, allocating), never in `process`.
//!
//! Near- vs sub-optimal in one run: the law named by `variant` flies the
//! robot over the bus; with `shadow = true` the other law flies an
//! in-controller kinematic model of the car (83), ideal actuators, from the
//! first measured pose, in the same cycles. Each law's residue and cost are
//! measured on the trajectory that law flies (bus or shadow), and the
//! metrics say which is which: `residue_near_optimal`, `cost_near_optimal`…
//! for both laws, `final_tracking_error` (the bus run's ‖x_e‖) and
//! `final_tracking_error_shadow`.
//!
//! `feedback = "output"` (section IV): the law uses only x_c, y_c and the
//! observer (58) ([`super::observer`]); the measured θ_c, φ_c serve only the
//! diagnostic `observer_error_final` (‖z − ẑ‖ at the end), beside
//! `observer_max_cond` (largest cond(S_o)) and `observer_floored_cycles`.

use serde::Deserialize;

use super::chained::CarGeometry;
use super::observer::Observer;
use super::reference::SinusoidalReference;
use super::riccati::{PeriodicRiccati, RiccatiSpec};
use super::sim::rk4;
use super::state_feedback::{Variant, Weights};
use super::tracking::TrackingLaw;
use crate::params::ParamError;
use crate::Controller;

const STATE: &[&str] = &["pose_x_m", "pose_y_m", "pose_theta_rad", "pose_steer_rad"];
const COMMANDS: &[&str] = &["wheel_rate_cmd_radps", "steer_rate_cmd_radps"];

/// `[controller.params]` of a robot tracking scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotTrackingParams {
    /// "near_optimal" (49) or "sub_optimal" (39): the law on the bus.
    pub variant: String,
    /// Fly the other law on an in-controller kinematic model too.
    #[serde(default)]
    pub shadow: bool,
    /// ρ_c (m), the controller's model of the car.
    pub wheel_radius_m: f64,
    /// l_c (m).
    pub wheel_base_m: f64,
    /// Reference a0.
    pub a0: f64,
    /// Reference a1.
    pub a1: f64,
    /// Reference b0.
    pub b0: f64,
    /// Reference b1.
    pub b1: f64,
    /// Reference b2.
    pub b2: f64,
    /// Reference ω (rad/s).
    pub omega_radps: f64,
    /// q1 of (23).
    pub q1: f64,
    /// q2.
    pub q2: f64,
    /// r1.
    pub r1: f64,
    /// r2.
    pub r2: f64,
    /// Start of the residue window (s): ∫‖E‖² over t ≥ this.
    pub residue_window_start_s: f64,
    /// Stored knots of P2 over one period.
    pub riccati_knots: usize,
    /// RK4 sub-steps per knot of the offline sweep.
    pub riccati_substeps: usize,
    /// "state" (section III, default) or "output" (section IV: only x_c, y_c).
    #[serde(default = "default_feedback")]
    pub feedback: String,
    /// Output feedback: ẑ(t0) (the paper: [−1, 0, 0]).
    #[serde(default)]
    pub observer_initial: Option<[f64; 3]>,
    /// Output feedback: the window δ_o of (63) (s; the paper: 2).
    #[serde(default)]
    pub observer_window_s: Option<f64>,
    /// Output feedback: the bound κ_max on cond(Ŝ_o) (see [`super::observer`]).
    #[serde(default)]
    pub observer_kappa_max: Option<f64>,
    /// The controller period (s): set by the bench from `cycle_hz`.
    #[serde(default)]
    pub cycle_s: f64,
}

fn default_feedback() -> String {
    "state".into()
}

/// Why a robot controller could not be built.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum RobotParamsError {
    /// A field out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// `variant` is neither law.
    #[error("variant = '{0}': use near_optimal or sub_optimal")]
    Variant(String),
    /// `feedback` is neither.
    #[error("feedback = '{0}': use state or output")]
    Feedback(String),
    /// An observer field missing for output feedback.
    #[error("{0} is required when feedback = \"output\"")]
    Missing(&'static str),
    /// The offline Riccati solution failed.
    #[error("riccati: {0}")]
    Riccati(#[from] super::riccati::RiccatiError),
}

/// Metric names of one law.
struct Names {
    residue: &'static str,
    cost: &'static str,
    cost_state: &'static str,
    cost_control: &'static str,
}

fn names(v: Variant) -> Names {
    match v {
        Variant::NearOptimal => Names {
            residue: "residue_near_optimal",
            cost: "cost_near_optimal",
            cost_state: "cost_state_near_optimal",
            cost_control: "cost_control_near_optimal",
        },
        Variant::SubOptimal => Names {
            residue: "residue_sub_optimal",
            cost: "cost_sub_optimal",
            cost_state: "cost_state_sub_optimal",
            cost_control: "cost_control_sub_optimal",
        },
    }
}

/// The shadow: the other law on a kinematic model.
#[derive(Debug, Clone)]
struct Shadow {
    law: TrackingLaw,
    pose: Option<[f64; 4]>,
    rates: (f64, f64),
    t_last_s: f64,
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct RobotTrackingController {
    law: TrackingLaw,
    shadow: Option<Shadow>,
}

impl RobotTrackingController {
    /// Validates `p` and solves (28) offline (allocates).
    pub fn new(p: &RobotTrackingParams) -> Result<Self, RobotParamsError> {
        let variant = Variant::parse(&p.variant)
            .ok_or_else(|| RobotParamsError::Variant(p.variant.clone()))?;
        let geometry = CarGeometry {
            wheel_radius_m: p.wheel_radius_m,
            wheel_base_m: p.wheel_base_m,
        };
        geometry.validate()?;
        let reference = SinusoidalReference {
            a0: p.a0,
            a1: p.a1,
            b0: p.b0,
            b1: p.b1,
            b2: p.b2,
            omega_radps: p.omega_radps,
        };
        reference.validate()?;
        let weights = Weights {
            q1: p.q1,
            q2: p.q2,
            r1: p.r1,
            r2: p.r2,
        };
        weights.validate()?;
        ParamError::check(
            p.residue_window_start_s.is_finite() && p.residue_window_start_s >= 0.0,
            "residue_window_start_s",
            p.residue_window_start_s,
            "must be >= 0",
        )?;
        ParamError::check(
            p.riccati_knots >= 16,
            "riccati_knots",
            p.riccati_knots as f64,
            "must be >= 16",
        )?;
        ParamError::check(
            p.riccati_substeps >= 1,
            "riccati_substeps",
            p.riccati_substeps as f64,
            "must be >= 1",
        )?;
        let spec = RiccatiSpec {
            q2: p.q2,
            r2: p.r2,
            period_s: reference.period_s(),
            knots: p.riccati_knots,
            substeps: p.riccati_substeps,
            tol: 1e-12,
            max_periods: 1000,
        };
        let p2 = PeriodicRiccati::solve(spec, |t| reference.u1d(t))?;
        let other = match variant {
            Variant::NearOptimal => Variant::SubOptimal,
            Variant::SubOptimal => Variant::NearOptimal,
        };
        let observer = match p.feedback.as_str() {
            "state" => None,
            "output" => {
                let z0 = p
                    .observer_initial
                    .ok_or(RobotParamsError::Missing("observer_initial"))?;
                for v in z0 {
                    ParamError::check(v.is_finite(), "observer_initial", v, "must be finite")?;
                }
                let w = p
                    .observer_window_s
                    .ok_or(RobotParamsError::Missing("observer_window_s"))?;
                ParamError::check(
                    w.is_finite() && w > 0.0 && w <= 60.0,
                    "observer_window_s",
                    w,
                    "must be in (0, 60] s",
                )?;
                let k = p
                    .observer_kappa_max
                    .ok_or(RobotParamsError::Missing("observer_kappa_max"))?;
                ParamError::check(
                    k.is_finite() && k >= 10.0,
                    "observer_kappa_max",
                    k,
                    "must be >= 10",
                )?;
                ParamError::check(
                    p.cycle_s.is_finite() && p.cycle_s > 0.0,
                    "cycle_s",
                    p.cycle_s,
                    "must be positive",
                )?;
                let capacity = (w / p.cycle_s).ceil() as usize + 16;
                Some(Observer::new(z0, w, capacity, k).with_growing_window())
            }
            other => return Err(RobotParamsError::Feedback(other.into())),
        };
        let make = |v: Variant, p2: PeriodicRiccati| {
            let law = TrackingLaw::new(
                geometry,
                reference,
                weights,
                v,
                p2,
                p.residue_window_start_s,
            );
            match &observer {
                Some(o) => law.with_observer(o.clone()),
                None => law,
            }
        };
        let shadow = p.shadow.then(|| Shadow {
            law: make(other, p2.clone()),
            pose: None,
            rates: (0.0, 0.0),
            t_last_s: 0.0,
        });
        Ok(RobotTrackingController {
            law: make(variant, p2),
            shadow,
        })
    }

    /// The law flying the bus.
    pub fn law(&self) -> &TrackingLaw {
        &self.law
    }

    /// The other variant, flown beside on a kinematic shadow of the robot
    /// (`shadow = true`), for the paper's near- vs sub-optimal comparison.
    pub fn shadow_law(&self) -> Option<&TrackingLaw> {
        self.shadow.as_ref().map(|s| &s.law)
    }

    /// The shadow's simulated pose (x_c m, y_c m, θ_c rad, φ_c rad).
    pub fn shadow_pose(&self) -> Option<[f64; 4]> {
        self.shadow.as_ref().and_then(|s| s.pose)
    }
}

impl Controller for RobotTrackingController {
    fn name(&self) -> &str {
        "robot_tracking"
    }
    fn state_names(&self) -> &[&'static str] {
        STATE
    }
    fn command_names(&self) -> &[&'static str] {
        COMMANDS
    }
    fn reference_names(&self) -> &[&'static str] {
        &[]
    }
    fn start(&mut self) {
        self.law.reset();
        if let Some(s) = &mut self.shadow {
            s.law.reset();
            s.pose = None;
            s.rates = (0.0, 0.0);
        }
    }
    fn process(&mut self, t_s: f64, _reference: &[f64], state: &[f64], commands: &mut [f64]) {
        if state.len() < STATE.len() || commands.len() < COMMANDS.len() {
            return;
        }
        let pose = [state[0], state[1], state[2], state[3]];
        let (w1, w2) = self.law.step(t_s, pose);
        commands[0] = w1;
        commands[1] = w2;
        if let Some(s) = &mut self.shadow {
            let g = s.law.geometry();
            let p = match s.pose {
                None if pose.iter().all(|v| v.is_finite()) => pose,
                None => return,
                Some(p) => {
                    let h = t_s - s.t_last_s;
                    if h > 0.0 {
                        rk4(&g, p, s.rates.0, s.rates.1, h)
                    } else {
                        p
                    }
                }
            };
            s.pose = Some(p);
            s.t_last_s = t_s;
            s.rates = s.law.step(t_s, p);
        }
    }
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        let mut m = Vec::new();
        let mut put = |law: &TrackingLaw| {
            let n = names(law.variant());
            let f = law.figures();
            m.push((n.residue, f.residue_integral));
            m.push((n.cost, f.cost()));
            m.push((n.cost_state, f.cost_state));
            m.push((n.cost_control, f.cost_control));
        };
        put(&self.law);
        if let Some(s) = &self.shadow {
            put(&s.law);
        }
        let norm = |e: [f64; 4]| e.iter().map(|v| v * v).sum::<f64>().sqrt();
        m.push(("final_tracking_error", norm(self.law.tracking_error())));
        m.push(("theta_clamped_cycles", self.law.clamped() as f64));
        if let Some(s) = &self.shadow {
            m.push(("final_tracking_error_shadow", norm(s.law.tracking_error())));
        }
        if let Some(o) = self.law.observer() {
            m.push(("observer_error_final", self.law.observer_error()));
            m.push(("observer_max_cond", o.max_cond()));
            m.push(("observer_floored_cycles", o.floored_cycles() as f64));
        }
        m
    }
}
