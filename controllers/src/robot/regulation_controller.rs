//! Example 4's regulation law as a bench [`Controller`]
//! (`kind = "robot_regulation"`): pose → chained x → (u1, u2) of
//! [`super::regulation`] → (ω_c1, ω_c2). x(t0) is the first measured pose;
//! the Riccati sweep in τ runs `sweep_steps_per_cycle` RK4 steps per cycle
//! into a grid allocated when the controller is built (u2 = 0 until done).

use serde::Deserialize;

use super::chained::CarGeometry;
use super::regulation::{RegulationLaw, RegulationParams};
use super::tracking::THETA_LIMIT_RAD;
use crate::params::ParamError;
use crate::Controller;

const STATE: &[&str] = &["pose_x_m", "pose_y_m", "pose_theta_rad", "pose_steer_rad"];
const COMMANDS: &[&str] = &["wheel_rate_cmd_radps", "steer_rate_cmd_radps"];

/// `[controller.params]` of a robot regulation scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotRegulationParams {
    /// ρ_c (m).
    pub wheel_radius_m: f64,
    /// l_c (m).
    pub wheel_base_m: f64,
    /// ω of (20) (rad/s).
    pub omega_radps: f64,
    /// c_u of u1(t0) = c_u ‖x(t0)‖.
    pub c_u: f64,
    /// q2 of the τ-domain cost.
    pub q2: f64,
    /// r2.
    pub r2: f64,
    /// Riccati horizon in t (s): longer than the run.
    pub horizon_s: f64,
    /// Grid step in τ.
    pub dtau: f64,
    /// RK4 steps of the sweep per cycle.
    pub sweep_steps_per_cycle: usize,
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct RobotRegulationController {
    geometry: CarGeometry,
    law: RegulationLaw,
    steps_per_cycle: usize,
    started: bool,
    x0_norm: f64,
    last_x: [f64; 4],
    ready_at_s: f64,
}

impl RobotRegulationController {
    /// Validates `p` and allocates the sweep grid.
    pub fn new(p: &RobotRegulationParams) -> Result<Self, ParamError> {
        let geometry = CarGeometry {
            wheel_radius_m: p.wheel_radius_m,
            wheel_base_m: p.wheel_base_m,
        };
        geometry.validate()?;
        for (f, v) in [
            ("omega_radps", p.omega_radps),
            ("q2", p.q2),
            ("r2", p.r2),
            ("horizon_s", p.horizon_s),
            ("dtau", p.dtau),
        ] {
            ParamError::check(
                v.is_finite() && v > 0.0,
                f,
                v,
                "must be positive and finite",
            )?;
        }
        ParamError::check(
            p.c_u.is_finite() && p.c_u != 0.0,
            "c_u",
            p.c_u,
            "must be finite and non-zero",
        )?;
        ParamError::check(
            p.horizon_s <= 1.0e4,
            "horizon_s",
            p.horizon_s,
            "must be <= 1e4 s",
        )?;
        ParamError::check(p.dtau >= 1e-5, "dtau", p.dtau, "must be >= 1e-5")?;
        ParamError::check(
            p.sweep_steps_per_cycle >= 1,
            "sweep_steps_per_cycle",
            p.sweep_steps_per_cycle as f64,
            "must be >= 1",
        )?;
        let law = RegulationLaw::allocate(RegulationParams {
            omega_radps: p.omega_radps,
            c_u: p.c_u,
            q2: p.q2,
            r2: p.r2,
            horizon_s: p.horizon_s,
            dtau: p.dtau,
        });
        Ok(RobotRegulationController {
            geometry,
            law,
            steps_per_cycle: p.sweep_steps_per_cycle,
            started: false,
            x0_norm: f64::NAN,
            last_x: [f64::NAN; 4],
            ready_at_s: f64::NAN,
        })
    }
}

impl Controller for RobotRegulationController {
    fn name(&self) -> &str {
        "robot_regulation"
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
        self.started = false;
    }
    fn process(&mut self, t_s: f64, _reference: &[f64], state: &[f64], commands: &mut [f64]) {
        if state.len() < STATE.len() || commands.len() < COMMANDS.len() {
            return;
        }
        let mut pose = [state[0], state[1], state[2], state[3]];
        if !pose.iter().all(|v| v.is_finite()) || !t_s.is_finite() {
            commands[0] = 0.0;
            commands[1] = 0.0;
            return;
        }
        pose[2] = pose[2].clamp(-THETA_LIMIT_RAD, THETA_LIMIT_RAD);
        pose[3] = pose[3].clamp(-THETA_LIMIT_RAD, THETA_LIMIT_RAD);
        let x = self.geometry.to_chained(pose);
        if !self.started {
            self.law.begin(t_s, x);
            self.x0_norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
            self.started = true;
        }
        if !self.law.ready() {
            self.law.sweep(self.steps_per_cycle);
            if self.law.ready() {
                self.ready_at_s = t_s;
            }
        }
        let (u1, u2) = self.law.step(t_s, x);
        self.last_x = x;
        let (w1, w2) = self.geometry.to_wheel_rates(pose, u1, u2);
        commands[0] = w1;
        commands[1] = w2;
    }
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        let x = self.last_x;
        vec![
            ("initial_state_norm", self.x0_norm),
            ("final_x1", x[0].abs()),
            (
                "final_zs_norm",
                (x[1] * x[1] + x[2] * x[2] + x[3] * x[3]).sqrt(),
            ),
            (
                "final_state_norm",
                x.iter().map(|v| v * v).sum::<f64>().sqrt(),
            ),
            ("sweep_ready_s", self.ready_at_s),
        ]
    }
}
