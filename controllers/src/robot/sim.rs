//! Pure kinematic simulation of a [`TrackingLaw`] (no bus): the law runs
//! every `dt_s` on the exact pose, its wheel and steering rates are held
//! for one step (zero-order hold, as over the bus), and (83) is integrated
//! with RK4. Optionally the rates pass through first-order drive lags with
//! rate limits, to compare drive lag with ideal actuators.

use super::chained::CarGeometry;
use super::tracking::TrackingLaw;

/// The drives between the law and the kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Actuators {
    /// Rates applied exactly.
    Ideal,
    /// First-order lags (time constants) with symmetric rate limits.
    Lag {
        /// Wheel velocity loop time constant (s).
        wheel_tau_s: f64,
        /// Steering velocity loop time constant (s).
        steer_tau_s: f64,
        /// |ω_c1| limit (rad/s).
        wheel_rate_max_radps: f64,
        /// |ω_c2| limit (rad/s).
        steer_rate_max_radps: f64,
    },
}

/// Summary of one simulated run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// Samples (t, ‖x_e‖, residue) every `log_every` steps.
    pub log: Vec<(f64, f64, f64)>,
    /// Samples (t, pose, x_d) every `log_every` steps.
    pub path: Vec<(f64, [f64; 4], [f64; 4])>,
    /// Final ‖x_e‖.
    pub final_tracking_error: f64,
    /// Final pose.
    pub final_pose: [f64; 4],
}

pub(crate) fn rk4(g: &CarGeometry, pose: [f64; 4], w1: f64, w2: f64, h: f64) -> [f64; 4] {
    let add =
        |x: [f64; 4], k: [f64; 4], c: f64| -> [f64; 4] { std::array::from_fn(|i| x[i] + c * k[i]) };
    let k1 = g.kinematics(pose, w1, w2);
    let k2 = g.kinematics(add(pose, k1, h / 2.0), w1, w2);
    let k3 = g.kinematics(add(pose, k2, h / 2.0), w1, w2);
    let k4 = g.kinematics(add(pose, k3, h), w1, w2);
    std::array::from_fn(|i| pose[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Runs `law` from `pose0` for `t_end_s` at step `dt_s`.
pub fn simulate(
    law: &mut TrackingLaw,
    pose0: [f64; 4],
    dt_s: f64,
    t_end_s: f64,
    act: Actuators,
    log_every: usize,
) -> SimResult {
    let g = law.geometry();
    let n = (t_end_s / dt_s).round() as usize;
    let mut pose = pose0;
    let (mut w1, mut w2) = (0.0, 0.0);
    let mut log = Vec::with_capacity(n / log_every.max(1) + 1);
    let mut path = Vec::with_capacity(n / log_every.max(1) + 1);
    for k in 0..=n {
        let t = k as f64 * dt_s;
        let (c1, c2) = law.step(t, pose);
        if k % log_every.max(1) == 0 {
            let xe = law.tracking_error();
            let r = law.last_feedback().map_or(0.0, |f| f.residue);
            log.push((t, xe.iter().map(|v| v * v).sum::<f64>().sqrt(), r));
            path.push((t, pose, law.reference_state()));
        }
        if k == n {
            break;
        }
        match act {
            Actuators::Ideal => {
                w1 = c1;
                w2 = c2;
            }
            Actuators::Lag {
                wheel_tau_s,
                steer_tau_s,
                wheel_rate_max_radps,
                steer_rate_max_radps,
            } => {
                // Exact discretisation of the lag over one step, command clamped.
                let a1 = (-dt_s / wheel_tau_s).exp();
                let a2 = (-dt_s / steer_tau_s).exp();
                w1 = a1 * w1 + (1.0 - a1) * c1.clamp(-wheel_rate_max_radps, wheel_rate_max_radps);
                w2 = a2 * w2 + (1.0 - a2) * c2.clamp(-steer_rate_max_radps, steer_rate_max_radps);
            }
        }
        pose = rk4(&g, pose, w1, w2, dt_s);
    }
    let xe = law.tracking_error();
    SimResult {
        log,
        path,
        final_tracking_error: xe.iter().map(|v| v * v).sum::<f64>().sqrt(),
        final_pose: pose,
    }
}
