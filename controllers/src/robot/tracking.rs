//! The tracking law as it runs: measured pose → chained coordinates →
//! tracking error x_e = x_d⁻¹ ∗ x → law (39) or (49) → chained inputs
//! u = u_d + v → wheel and steering rates (section V's control map).
//!
//! The reference x_d(t) is generated inside the law from x_d(0) = 0 by RK4
//! on (2) with the inputs of [`SinusoidalReference`]; P2(t) is the stored
//! periodic solution of (28). Cost (24) and the residue integral are
//! accumulated on line, on the trajectory this law actually flies.

use nalgebra::Vector3;

use super::chained::{tracking_error, CarGeometry, Chained};
use super::observer::Observer;
use super::reference::SinusoidalReference;
use super::riccati::PeriodicRiccati;
use super::state_feedback::{evaluate, Feedback, RunFigures, Variant, Weights};

/// Largest |θ_c| the transform accepts (rad): the chained map needs
/// θ_c ∈ (−π/2, π/2); a pose beyond is clamped here and counted.
pub const THETA_LIMIT_RAD: f64 = 1.5;

/// Reference integration step inside the law (s).
const REF_STEP_S: f64 = 1e-3;

/// A running tracking law.
#[derive(Debug, Clone)]
pub struct TrackingLaw {
    geometry: CarGeometry,
    reference: SinusoidalReference,
    weights: Weights,
    variant: Variant,
    riccati: PeriodicRiccati,
    window_start_s: f64,
    xd: Chained,
    t_ref_s: f64,
    t_last_s: Option<f64>,
    last_xe: Chained,
    last_xe_true: Chained,
    last_feedback: Option<Feedback>,
    figures: RunFigures,
    clamped: u64,
    hold_s: f64,
    observer: Option<Observer>,
    held: Held,
    observer_error: f64,
}

/// What the last cycle applied, for the observer's next step.
#[derive(Debug, Clone, Copy, Default)]
struct Held {
    mu: f64,
    v2: f64,
    u2d: f64,
    x1e: f64,
}

impl TrackingLaw {
    /// A law from validated parts; `window_start_s` starts the residue window.
    pub fn new(
        geometry: CarGeometry,
        reference: SinusoidalReference,
        weights: Weights,
        variant: Variant,
        riccati: PeriodicRiccati,
        window_start_s: f64,
    ) -> Self {
        TrackingLaw {
            geometry,
            reference,
            weights,
            variant,
            riccati,
            window_start_s,
            xd: [0.0; 4],
            t_ref_s: 0.0,
            t_last_s: None,
            last_xe: [0.0; 4],
            last_xe_true: [0.0; 4],
            last_feedback: None,
            figures: RunFigures::default(),
            clamped: 0,
            hold_s: 0.0,
            observer: None,
            held: Held::default(),
            observer_error: f64::NAN,
        }
    }

    /// Output feedback (section IV): the law sees only (x_c, y_c) and
    /// estimates z = [x2e, x3e, x4e] with `observer`; θ_c and φ_c for the
    /// control map come from the estimate. The measured θ_c, φ_c are used only
    /// for the diagnostic ‖z − ẑ‖.
    pub fn with_observer(mut self, observer: Observer) -> Self {
        self.observer = Some(observer);
        self
    }

    /// The observer, if output feedback.
    pub fn observer(&self) -> Option<&Observer> {
        self.observer.as_ref()
    }

    /// ‖z − ẑ‖ at the last cycle (z from the measured pose; NaN for state feedback).
    pub fn observer_error(&self) -> f64 {
        self.observer_error
    }

    /// Back to t = 0, x_d = 0, figures cleared.
    pub fn reset(&mut self) {
        self.xd = [0.0; 4];
        self.t_ref_s = 0.0;
        self.t_last_s = None;
        self.last_xe = [0.0; 4];
        self.last_xe_true = [0.0; 4];
        self.last_feedback = None;
        self.figures = RunFigures::default();
        self.clamped = 0;
        self.hold_s = 0.0;
        self.held = Held::default();
        self.observer_error = f64::NAN;
        if let Some(o) = &mut self.observer {
            o.reset();
        }
    }

    /// Advances x_d to `t_s` (forward only).
    fn advance_reference(&mut self, t_s: f64) {
        while self.t_ref_s < t_s - 1e-12 {
            let h = (t_s - self.t_ref_s).min(REF_STEP_S);
            self.xd = self.reference.step(self.xd, self.t_ref_s, h);
            self.t_ref_s += h;
        }
    }

    /// One cycle at `t_s` with measured pose (x_c, y_c, θ_c, φ_c): returns
    /// (ω_c1, ω_c2) in rad/s. Hot-path safe. A non-finite pose gives zero
    /// rates and is not counted in the figures.
    pub fn step(&mut self, t_s: f64, pose: [f64; 4]) -> (f64, f64) {
        if !pose.iter().all(|v| v.is_finite()) || !t_s.is_finite() {
            return (0.0, 0.0);
        }
        let mut pose = pose;
        if pose[2].abs() > THETA_LIMIT_RAD {
            pose[2] = pose[2].clamp(-THETA_LIMIT_RAD, THETA_LIMIT_RAD);
            self.clamped += 1;
        }
        pose[3] = pose[3].clamp(-THETA_LIMIT_RAD, THETA_LIMIT_RAD);
        self.advance_reference(t_s);
        let x = self.geometry.to_chained(pose);
        let xe_true = tracking_error(x, self.xd);
        let p2 = self.riccati.eval(t_s);
        let u2d = self.reference.u2d(t_s);
        let (xe, extra, pose) = match &mut self.observer {
            None => (xe_true, Vector3::zeros(), pose),
            Some(obs) => {
                // x1e and z1 = x2e depend on (x_c, y_c) only.
                let (x1e, z1) = (xe_true[0], xe_true[1]);
                match self.t_last_s {
                    None => obs.record(t_s, 0.0),
                    Some(t0) => {
                        let h = t_s - t0;
                        if h > 0.0 {
                            obs.record(t_s, self.held.mu * h);
                            obs.update_gain();
                            obs.step(
                                h,
                                self.held.mu,
                                self.held.v2,
                                self.held.u2d,
                                self.held.x1e,
                                z1,
                            );
                        }
                    }
                }
                let zh = obs.estimate();
                let d = zh - Vector3::new(xe_true[1], xe_true[2], xe_true[3]);
                self.observer_error = d.norm();
                let innov = z1 - zh[0];
                // (72): Y_o = Y_s(ẑ) + q2 C2ᵀ (z1 − ẑ1) + P2 L (z1 − ẑ1).
                let extra =
                    Vector3::new(self.weights.q2 * innov, 0.0, 0.0) + p2 * obs.gain() * innov;
                let xe_hat = [x1e, zh[0], zh[1], zh[2]];
                // Chained x from (x_c, y_c) and ẑ, then θ_c, φ_c for the control map.
                let xd = self.xd;
                let x3 = zh[1] + xd[2] + xd[3] * x1e;
                let x4 = zh[2] + xd[3];
                let est = self.geometry.from_chained([x[0], x[1], x3, x4]);
                (xe_hat, extra, [pose[0], pose[1], est[2], est[3]])
            }
        };
        let fb = evaluate(self.variant, &self.weights, &p2, xe, u2d, extra);
        // Each sample is weighted by the time until the next one (ZOH).
        if let (Some(t0), Some(prev)) = (self.t_last_s, self.last_feedback) {
            let dt = t_s - t0;
            if dt > 0.0 {
                self.hold_s = dt;
                self.figures.add(
                    t0,
                    dt,
                    &self.weights,
                    self.last_xe,
                    &prev,
                    self.window_start_s,
                );
            }
        }
        self.t_last_s = Some(t_s);
        self.last_xe = xe;
        self.last_xe_true = xe_true;
        self.last_feedback = Some(fb);
        // Feed-forward at the middle of the coming hold interval (its length
        // taken from the last one): the reference is continuous, the drives
        // hold a command for one cycle, and the end-of-interval value would
        // leave an O(dt) bias in x_e.
        let tm = t_s + 0.5 * self.hold_s;
        let u1 = self.reference.u1d(tm) + fb.v1;
        let u2 = self.reference.u2d(tm) + fb.v2;
        self.held = Held {
            mu: u1,
            v2: fb.v2,
            u2d: self.reference.u2d(tm),
            x1e: xe[0],
        };
        self.geometry.to_wheel_rates(pose, u1, u2)
    }

    /// The last tracking error x_e from the measured pose (for output
    /// feedback: from the measured θ_c, φ_c the law itself does not use).
    pub fn tracking_error(&self) -> Chained {
        self.last_xe_true
    }

    /// The tracking error the law used (x̂_e = [x1e, ẑ] for output feedback).
    pub fn law_tracking_error(&self) -> Chained {
        self.last_xe
    }

    /// The last evaluation of the law.
    pub fn last_feedback(&self) -> Option<Feedback> {
        self.last_feedback
    }

    /// The reference x_d at the last cycle.
    pub fn reference_state(&self) -> Chained {
        self.xd
    }

    /// Cost and residue figures so far.
    pub fn figures(&self) -> RunFigures {
        self.figures
    }

    /// Cycles at which θ_c was clamped.
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    /// The car's geometry.
    pub fn geometry(&self) -> CarGeometry {
        self.geometry
    }

    /// Which law.
    pub fn variant(&self) -> Variant {
        self.variant
    }
}
