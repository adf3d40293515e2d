//! The gain-scheduled observer-based pitch autopilot at run time (the
//! autopilot paper's eq. (5) with the interpolation law (26)), scheduled on
//! the measured Mach ρ.
//!
//! Each cycle (T = `cycle_s`), with deviations from the trim at the design α
//! (η₀(ρ), q₀(ρ), δ₀(ρ) from the plant table) and the shaped plant
//! (A_s, B_s, C_s)(ρ) (the airframe with servo, W1 = k(s + z)/s and
//! W2 = diag(1, w_q s/(s + ω_w)), linearised on a Mach grid and interpolated
//! linearly):
//!
//! ```text
//! y_s = [η − η₀, w_q (q − x_w)]                        W2 (x_w: the washout's state)
//! u_s = K(ρ) (x̂ − N_x(ρ) (r − η₀))                   state command (2-DOF)
//! δ_c = δ₀ + δ_ff(r, ρ) + k z ξ + k u_s,  clamped to ±max_fin_rad   W1
//! x̂̇ = A_s x̂ + B_s u_s + L(ρ) (C_s x̂ − y_s)            eq. (5), RK4 over T
//! ξ̇ = u_s                                               (frozen while δ_c is clamped and u_s pushes outward)
//! ẋ_w = ω_w (q − x_w)
//! ```
//!
//! Integral action: W1's integrator forces u_s → 0 in any steady state, and
//! the washout makes W2's q channel vanish at DC, so a steady state has
//! y_s = [η − η₀, 0]; the observer's steady state then gives
//! K (x̂ − N_x (r − η₀)) = 0 with x̂ = N_x (η − η₀) (N_x spans the
//! controller model's steady states with u_s = 0), i.e. η = r whatever the
//! airframe's true q/η steady-state ratio (which a static q weight would
//! have turned into a steady-state error).
//!
//! Moving equilibrium: the deviations are taken about the equilibrium
//! family of eqs. (2)–(3) at the measured ρ; when ρ changes between cycles
//! under a held command r, x̂ and ξ are shifted by the change of the steady
//! state N_x(ρ) (r − η₀(ρ)) (a feedforward of r and ρ only: without it W1's
//! integrator has to chase the fin trim that a falling Mach keeps moving,
//! a ramp a type-1 loop follows with a constant error).
//!
//! Nonlinear trim feedforward δ_ff (optional: an empty trim table turns it
//! off): the linear model predicts the fin trim δ₀ + k z N_x,ξ (r − η₀) for a
//! held command, the α = 5° tangent of the airframe's trim curve; at the
//! flight's α ≈ 15–20° the nonlinear trim δ*(r, ρ) (C_M = 0 with η = r, from
//! the design's nominal aerodynamic model, tabulated over η and Mach) is up
//! to 0.1–0.2 rad away, and W1's integrator had to travel that gap, which
//! left a slow tail of 2–4 % of the step after 1.5 s. With
//! δ_ff = δ*(r, ρ) − δ₀(ρ) − k z N_x,ξ(ρ) (r − η₀(ρ)), the controller's own
//! steady state for a held r (x̂ = N_x (r − η₀), u_s = 0) is exactly the
//! airframe's nonlinear trim, so the integrator only has to cover the model
//! error (the coefficient uncertainty). A feedforward of (r, ρ) only: the
//! feedback loop of the certificate is unchanged, and the steady state is
//! still η = r by the argument above whatever δ_ff is.
//!
//! As flown, the trim feedforward is s_ff · δ_ff(r, ρ) through a first-order
//! lag of time constant τ_ff (`trim_ff_scale`, `trim_ff_tau_s` in
//! designs/autopilot.toml; 1 and 0: all of it, at once): δ* is the NOMINAL
//! airframe's trim, and under the moment-coefficient uncertainty
//! (autopilot-robust) a draw that needs less fin overshoots by the excess,
//! which only W1's slow integrator removes. Still a feedforward of (r, ρ).
//! Likewise the integrator feedforward below flies s_ξ · N_x,ξ Δr
//! (`integrator_ff_scale`, default 1).
//!
//! Reference feedforward of W1's integrator: when r changes between cycles
//! by Δr, ξ and its estimate x̂_ξ jump by N_x,ξ(ρ) Δr, so that the fin
//! gets the new command's (linear) trim k z N_x,ξ Δr at once instead of
//! through the integrator (plus δ_ff's nonlinear part). Without it the
//! integrator's closed-loop mode (near W1's zero −z) left a slow tail of
//! 1–2.5 % of the step 1 s after it, on the linear loop already. A
//! feedforward of r (the controller's own states are reset, the plant's are
//! not touched): the feedback loop is unchanged.
//!
//! Gains by [`Schedule`]:
//! - `interpolate`: law (26). Outside the overlaps [b_i, c_i] the local
//!   (K_i, L_i); inside, with μ = (c_i − ρ)/(c_i − b_i),
//!   K = (μ K_i P_i + (1 − μ) K_{i+1} P_{i+1}) P(ρ)⁻¹ = μ K_i + (1 − μ) K_{i+1}
//!   (P_1 = … = P_q, Theorem 1) and
//!   L = Q(ρ)⁻¹ (μ Q_i L_i + (1 − μ) Q_{i+1} L_{i+1}), Q(ρ) = μ Q_i + (1 − μ) Q_{i+1},
//!   with the Q_i of LMI (24) ([`QSource::Lmi`]; a Lyapunov fallback only
//!   when that LMI is infeasible, reported as `q_from_lmi` = 0);
//! - `hard_switch`: the local controller of the nearer design point;
//! - `linear`: naive linear interpolation of K and L over the overlaps.
//!
//! `process` does not allocate: every matrix is fixed-size.

use nalgebra::{SMatrix, SVector};
use serde::Deserialize;

use crate::params::ParamError;
use crate::step_tracker::StepTracker;
use crate::Controller;

/// Shaped-plant order: [α, q, δ, δ̇, ξ, x_w] (ξ: W1's integrator; x_w:
/// W2's q washout).
pub const NS: usize = 6;
/// Outputs: [η, q].
pub const NY: usize = 2;

/// NS×NS.
pub type MatS = SMatrix<f64, NS, NS>;
/// NS×NY.
pub type MatSY = SMatrix<f64, NS, NY>;
/// NY×NS.
pub type MatYS = SMatrix<f64, NY, NS>;
/// 1×NS.
pub type RowS = SMatrix<f64, 1, NS>;
/// NS-vector.
pub type VecS = SVector<f64, NS>;

/// How the local gains are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// The paper's law (26).
    Interpolate,
    /// Switch at the middle of each overlap.
    HardSwitch,
    /// Linear interpolation of K and L over each overlap.
    Linear,
}

/// Where the Q_i of law (26) come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QSource {
    /// The solution of LMI (8)/(24) with a common P (the paper's law).
    Lmi,
    /// FALLBACK, not the paper's law: Lyapunov matrices of each point's
    /// observer error, (A_s,i + L_i C_s,i)ᵀ Q_i + Q_i (…) = −I, used only
    /// when the common-P LMI is infeasible.
    LyapunovFallback,
}

/// One node of the plant table (a Mach grid point).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantNode {
    /// Mach.
    pub mach: f64,
    /// Shaped A_s.
    pub a: MatS,
    /// Shaped B_s.
    pub b: VecS,
    /// Shaped C_s (W2 included).
    pub c: MatYS,
    /// State command per g of η: N_x.
    pub n_x: VecS,
    /// Trim η₀, g.
    pub eta0_g: f64,
    /// Trim q₀, rad/s.
    pub q0_radps: f64,
    /// Trim δ₀, rad.
    pub delta0_rad: f64,
    /// W1 gain k.
    pub k: f64,
    /// W1 zero z, rad/s.
    pub z_radps: f64,
    /// W2 weight w_q.
    pub w_q: f64,
    /// W2's q washout corner ω_w, rad/s.
    pub q_washout_radps: f64,
    /// Nonlinear fin trim δ*(η, M) at this node's Mach, rad, on the η grid of
    /// [`AutopilotTables::trim_eta_min_g`] / [`AutopilotTables::trim_eta_step_g`]
    /// (empty: no trim feedforward).
    pub trim_delta_rad: Vec<f64>,
}

/// One design point's local controller.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalGains {
    /// Mach of the point.
    pub mach: f64,
    /// State feedback K_i.
    pub k: RowS,
    /// Observer gain L_i.
    pub l: MatSY,
    /// Q_i of the interpolation law.
    pub q: MatS,
}

/// Everything the autopilot needs (built by the bench from the design).
#[derive(Debug, Clone, PartialEq)]
pub struct AutopilotTables {
    /// Plant nodes, increasing Mach.
    pub plant: Vec<PlantNode>,
    /// Local controllers, increasing Mach.
    pub points: Vec<LocalGains>,
    /// Overlaps [b_i, c_i] between points i and i+1.
    pub overlaps: Vec<[f64; 2]>,
    /// Gain law.
    pub schedule: Schedule,
    /// Where the Q_i come from (reported as the metric `q_from_lmi`).
    pub q_source: QSource,
    /// Fin command limit, rad.
    pub max_fin_rad: f64,
    /// Cycle, s.
    pub cycle_s: f64,
    /// When a disturbance (the wind step) is expected, s: the controller
    /// reports how long |η − r| stays outside `disturbance_band_g` after it.
    pub disturbance_t_s: Option<f64>,
    /// Recovery band, g.
    pub disturbance_band_g: f64,
    /// First η of the trim tables' uniform grid, g.
    pub trim_eta_min_g: f64,
    /// Step of the trim tables' η grid, g.
    pub trim_eta_step_g: f64,
    /// Fraction of the trim feedforward flown, s_ff (module doc; 1: all).
    pub trim_ff_scale: f64,
    /// Time constant of the trim feedforward's first-order lag, s (0: none).
    pub trim_ff_tau_s: f64,
    /// Fraction of W1's integrator feedforward jump N_x,ξ Δr flown, s_ξ (1: all).
    pub integrator_ff_scale: f64,
}

impl AutopilotTables {
    /// Check the tables; names the first bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let n = self.points.len();
        ParamError::check(n >= 1, "controller.points", n as f64, "needs >= 1 point")?;
        ParamError::check(
            self.overlaps.len() + 1 == n,
            "controller.params.overlaps_mach",
            self.overlaps.len() as f64,
            "needs one overlap per pair of neighbouring design points",
        )?;
        for (i, o) in self.overlaps.iter().enumerate() {
            let (lo, hi) = (self.points[i].mach, self.points[i + 1].mach);
            ParamError::check(
                o[0].is_finite() && o[1].is_finite() && lo <= o[0] && o[0] < o[1] && o[1] <= hi,
                "controller.params.overlaps_mach",
                o[0],
                "each [b_i, c_i] must satisfy M_i <= b_i < c_i <= M_{i+1}",
            )?;
        }
        ParamError::check(
            self.plant.len() >= 2 && self.plant.windows(2).all(|w| w[0].mach < w[1].mach),
            "controller.plant",
            self.plant.len() as f64,
            "needs >= 2 nodes in increasing Mach",
        )?;
        for n in &self.plant {
            ParamError::check(
                n.q_washout_radps.is_finite() && n.q_washout_radps >= 0.0,
                "controller.plant.q_washout_radps",
                n.q_washout_radps,
                "must be finite and >= 0",
            )?;
        }
        let nt = self.plant[0].trim_delta_rad.len();
        for n in &self.plant {
            ParamError::check(
                n.trim_delta_rad.len() == nt && n.trim_delta_rad.iter().all(|d| d.is_finite()),
                "controller.plant.trim_delta_rad",
                n.trim_delta_rad.len() as f64,
                "every node needs the same number of finite trim values",
            )?;
        }
        if nt > 0 {
            ParamError::check(
                nt >= 2
                    && self.trim_eta_min_g.is_finite()
                    && self.trim_eta_step_g.is_finite()
                    && self.trim_eta_step_g > 0.0,
                "controller.trim_eta_step_g",
                self.trim_eta_step_g,
                "a trim table needs >= 2 values and a finite grid with step > 0",
            )?;
        }
        ParamError::check(
            self.trim_ff_scale.is_finite() && (0.0..=1.5).contains(&self.trim_ff_scale),
            "controller.trim_ff_scale",
            self.trim_ff_scale,
            "must be within [0, 1.5]",
        )?;
        ParamError::check(
            self.integrator_ff_scale.is_finite() && (0.0..=1.5).contains(&self.integrator_ff_scale),
            "controller.integrator_ff_scale",
            self.integrator_ff_scale,
            "must be within [0, 1.5]",
        )?;
        ParamError::check(
            self.trim_ff_tau_s.is_finite() && self.trim_ff_tau_s >= 0.0,
            "controller.trim_ff_tau_s",
            self.trim_ff_tau_s,
            "must be finite and >= 0",
        )?;
        ParamError::check(
            self.max_fin_rad.is_finite() && self.max_fin_rad > 0.0,
            "controller.params.max_fin_rad",
            self.max_fin_rad,
            "must be finite and > 0",
        )?;
        if let Some(td) = self.disturbance_t_s {
            ParamError::check(
                td.is_finite() && td >= 0.0,
                "controller.params.disturbance_t_s",
                td,
                "must be finite and >= 0",
            )?;
        }
        ParamError::check(
            self.disturbance_band_g.is_finite() && self.disturbance_band_g > 0.0,
            "controller.params.disturbance_band_g",
            self.disturbance_band_g,
            "must be finite and > 0",
        )?;
        ParamError::check(
            self.cycle_s.is_finite() && self.cycle_s > 0.0,
            "controller.params.cycle_s",
            self.cycle_s,
            "must be finite and > 0",
        )
    }
}

const STATE: &[&str] = &["normal_accel_g", "pitch_rate_radps", "mach"];
const COMMANDS: &[&str] = &["fin_angle_cmd_rad"];
const REFERENCE: &[&str] = &["normal_accel_ref_g"];

/// The run-time autopilot; see the module doc.
pub struct AutopilotController {
    t: AutopilotTables,
    x_hat: VecS,
    xi: f64,
    x_w: f64,
    /// The trim feedforward as flown (after scale and lag), rad.
    ff: f64,
    mach_prev: f64,
    r_prev: f64,
    started: bool,
    mach_min: f64,
    mach_max: f64,
    sat_cycles: u64,
    cycles: u64,
    steps: StepTracker,
    dist_last_out_s: f64,
    dist_peak_g: f64,
}

struct Interp {
    a: MatS,
    b: VecS,
    c: MatYS,
    n_x: VecS,
    eta0: f64,
    delta0: f64,
    k: f64,
    z: f64,
    w_q: f64,
    w_w: f64,
}

impl AutopilotController {
    /// Build from validated tables.
    pub fn new(t: AutopilotTables) -> Result<Self, ParamError> {
        t.validate()?;
        Ok(AutopilotController {
            x_hat: VecS::zeros(),
            xi: 0.0,
            x_w: 0.0,
            ff: f64::NAN,
            mach_prev: f64::NAN,
            r_prev: f64::NAN,
            started: false,
            mach_min: f64::INFINITY,
            mach_max: f64::NEG_INFINITY,
            sat_cycles: 0,
            cycles: 0,
            // Table 1's criteria per step of ≥ 1 g: ±5 % settling band,
            // steady-state error averaged over the last 0.3 s of each step.
            steps: StepTracker::new(0.05, 1.0, 0.3, t.cycle_s),
            dist_last_out_s: f64::NAN,
            dist_peak_g: 0.0,
            t,
        })
    }

    fn plant_at(&self, m: f64) -> Interp {
        let p = &self.t.plant;
        let m = m.clamp(p[0].mach, p[p.len() - 1].mach);
        let j = p
            .windows(2)
            .position(|w| m <= w[1].mach)
            .unwrap_or(p.len() - 2);
        let (n0, n1) = (&p[j], &p[j + 1]);
        let s = (m - n0.mach) / (n1.mach - n0.mach);
        let lerp = |a: f64, b: f64| a + s * (b - a);
        Interp {
            a: n0.a + (n1.a - n0.a) * s,
            b: n0.b + (n1.b - n0.b) * s,
            c: n0.c + (n1.c - n0.c) * s,
            n_x: n0.n_x + (n1.n_x - n0.n_x) * s,
            eta0: lerp(n0.eta0_g, n1.eta0_g),
            delta0: lerp(n0.delta0_rad, n1.delta0_rad),
            k: lerp(n0.k, n1.k),
            z: lerp(n0.z_radps, n1.z_radps),
            w_q: lerp(n0.w_q, n1.w_q),
            w_w: lerp(n0.q_washout_radps, n1.q_washout_radps),
        }
    }

    /// The trim feedforward δ_ff(r, ρ) of the module doc, rad (0 without a
    /// trim table): δ*(r, ρ) interpolated linearly in η and Mach (η clamped
    /// to the table), minus the linear model's trim for r.
    pub fn trim_feedforward_rad(&self, m: f64, r: f64) -> f64 {
        let p = &self.t.plant;
        let nt = p[0].trim_delta_rad.len();
        if nt < 2 {
            return 0.0;
        }
        let m = m.clamp(p[0].mach, p[p.len() - 1].mach);
        let j = p
            .windows(2)
            .position(|w| m <= w[1].mach)
            .unwrap_or(p.len() - 2);
        let s = (m - p[j].mach) / (p[j + 1].mach - p[j].mach);
        let u = ((r - self.t.trim_eta_min_g) / self.t.trim_eta_step_g).clamp(0.0, (nt - 1) as f64);
        let i = (u.floor() as usize).min(nt - 2);
        let f = u - i as f64;
        let at = |n: &PlantNode| {
            n.trim_delta_rad[i] + f * (n.trim_delta_rad[i + 1] - n.trim_delta_rad[i])
        };
        let d_star = at(&p[j]) + s * (at(&p[j + 1]) - at(&p[j]));
        let l = self.plant_at(m);
        d_star - l.delta0 - l.k * l.z * l.n_x[NS - 2] * (r - l.eta0)
    }

    /// K(ρ), L(ρ) by the schedule (see the module doc).
    pub fn gains_at(&self, m: f64) -> (RowS, MatSY) {
        let pts = &self.t.points;
        for (i, o) in self.t.overlaps.iter().enumerate() {
            let (b, c) = (o[0], o[1]);
            if m < b {
                return (pts[i].k, pts[i].l);
            }
            if m <= c {
                let mu = (c - m) / (c - b);
                let (p0, p1) = (&pts[i], &pts[i + 1]);
                return match self.t.schedule {
                    Schedule::HardSwitch => {
                        if mu >= 0.5 {
                            (p0.k, p0.l)
                        } else {
                            (p1.k, p1.l)
                        }
                    }
                    Schedule::Linear => {
                        (p0.k * mu + p1.k * (1.0 - mu), p0.l * mu + p1.l * (1.0 - mu))
                    }
                    Schedule::Interpolate => {
                        let q = p0.q * mu + p1.q * (1.0 - mu);
                        let lbar = p0.q * p0.l * mu + p1.q * p1.l * (1.0 - mu);
                        let l = q.cholesky().map(|ch| ch.solve(&lbar)).unwrap_or(p0.l);
                        (p0.k * mu + p1.k * (1.0 - mu), l)
                    }
                };
            }
        }
        let last = &pts[pts.len() - 1];
        (last.k, last.l)
    }
}

impl Controller for AutopilotController {
    fn name(&self) -> &str {
        "autopilot"
    }
    fn state_names(&self) -> &[&'static str] {
        STATE
    }
    fn command_names(&self) -> &[&'static str] {
        COMMANDS
    }
    fn reference_names(&self) -> &[&'static str] {
        REFERENCE
    }
    fn start(&mut self) {
        self.x_hat = VecS::zeros();
        self.xi = 0.0;
        self.x_w = 0.0;
        self.ff = f64::NAN;
        self.r_prev = f64::NAN;
        self.started = false;
    }
    fn process(&mut self, t_s: f64, reference: &[f64], state: &[f64], commands: &mut [f64]) {
        let (Some(&r), Some(&eta), Some(&q), Some(&mach), Some(cmd)) = (
            reference.first(),
            state.first(),
            state.get(1),
            state.get(2),
            commands.first_mut(),
        ) else {
            return;
        };
        if !(r.is_finite() && eta.is_finite() && q.is_finite() && mach.is_finite() && mach > 0.5) {
            // No valid measurement yet: hold the fin at zero.
            *cmd = 0.0;
            return;
        }
        self.cycles += 1;
        self.steps.update(t_s, r, eta);
        if let Some(td) = self.t.disturbance_t_s {
            if t_s >= td {
                let e = (eta - r).abs();
                self.dist_peak_g = self.dist_peak_g.max(e);
                if e > self.t.disturbance_band_g || self.dist_last_out_s.is_nan() {
                    self.dist_last_out_s = t_s;
                }
            }
        }
        self.mach_min = self.mach_min.min(mach);
        self.mach_max = self.mach_max.max(mach);
        let p = self.plant_at(mach);
        let (k, l) = self.gains_at(mach);
        if !self.started {
            // Start the estimate at the measured steady state: x̂ = N_x (η − η₀),
            // W1's integrator on it, the washout settled on the measured q.
            self.x_hat = p.n_x * (eta - p.eta0);
            self.xi = self.x_hat[NS - 2];
            self.x_w = q;
            self.started = true;
        } else if mach != self.mach_prev {
            // The moving equilibrium (eqs. (2)-(3): x_δ = x − x°(ρ)): the
            // steady state for the held command r at the new ρ is
            // N_x(ρ) (r − η₀(ρ)); shift the estimate and W1's integrator by
            // its change since the last cycle. A feedforward of (r, ρ) only
            // (no plant state): the loop of the LMI certificate is unchanged.
            let p_prev = self.plant_at(self.mach_prev);
            let shift = p.n_x * (r - p.eta0) - p_prev.n_x * (r - p_prev.eta0);
            self.x_hat += shift;
            self.xi += shift[NS - 2];
        }
        if self.started && r != self.r_prev && self.r_prev.is_finite() {
            // Reference feedforward of W1's integrator (module doc).
            let jump = self.t.integrator_ff_scale * p.n_x[NS - 2] * (r - self.r_prev);
            self.xi += jump;
            self.x_hat[NS - 2] += jump;
        }
        self.r_prev = r;
        self.mach_prev = mach;
        let y_s = SVector::<f64, NY>::new(eta - p.eta0, p.w_q * (q - self.x_w));
        let u_s = (k * (self.x_hat - p.n_x * (r - p.eta0)))[(0, 0)];
        // Trim feedforward, scaled by s_ff and through its lag (exact over the
        // cycle for the target held); at the first cycle it starts on its target.
        let ff_target = self.t.trim_ff_scale * self.trim_feedforward_rad(mach, r);
        self.ff = if self.ff.is_nan() || self.t.trim_ff_tau_s <= 0.0 {
            ff_target
        } else {
            ff_target + (self.ff - ff_target) * (-self.t.cycle_s / self.t.trim_ff_tau_s).exp()
        };
        let raw = p.delta0 + self.ff + p.k * p.z * self.xi + p.k * u_s;
        let lim = self.t.max_fin_rad;
        let delta_c = raw.clamp(-lim, lim);
        let saturated = raw != delta_c;
        self.sat_cycles += u64::from(saturated);
        *cmd = delta_c;
        // Observer (5), RK4 with u_s and y held over the cycle.
        let h = self.t.cycle_s;
        let f = |x: &VecS| p.a * x + p.b * u_s + l * (p.c * x - y_s);
        let k1 = f(&self.x_hat);
        let k2 = f(&(self.x_hat + k1 * (0.5 * h)));
        let k3 = f(&(self.x_hat + k2 * (0.5 * h)));
        let k4 = f(&(self.x_hat + k3 * h));
        self.x_hat += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        // W1's integrator, conditional on the clamp.
        if !(saturated && (raw - delta_c) * u_s > 0.0) {
            self.xi += h * u_s;
        }
        // W2's washout, exact over the cycle for q held.
        self.x_w = q + (self.x_w - q) * (-p.w_w * h).exp();
    }
    fn stop(&mut self) {
        self.steps.finish();
    }
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        let s = &self.steps;
        // 1 when the loop stayed bounded (|η| under 60 g, inside the IMU's range).
        let stable = if s.y_abs_max.is_finite() && s.y_abs_max < 60.0 {
            1.0
        } else {
            0.0
        };
        vec![
            ("steps", f64::from(s.steps)),
            ("settling_s_max", s.settling_s_max),
            ("overshoot_pct_max", s.overshoot_pct_max),
            ("steady_state_err_pct_max", s.steady_state_err_pct_max),
            ("stable", stable),
            (
                "disturbance_recovery_s",
                self.t
                    .disturbance_t_s
                    .map_or(f64::NAN, |td| self.dist_last_out_s - td),
            ),
            ("disturbance_peak_g", self.dist_peak_g),
            (
                "q_from_lmi",
                if self.t.q_source == QSource::Lmi {
                    1.0
                } else {
                    0.0
                },
            ),
            ("mach_min", self.mach_min),
            ("mach_max", self.mach_max),
            (
                "fin_saturated_pct",
                100.0 * self.sat_cycles as f64 / self.cycles.max(1) as f64,
            ),
        ]
    }
}
