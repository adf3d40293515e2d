//! The pitch autopilot's local designs (the autopilot paper's section 4):
//! at each operating point P_i = (α₀, M_i), the airframe with its fin servo
//! is linearised (eq. (3), `plant_emulators::missile::airframe`), shaped with
//! W1 = k (s + z)/s on the fin command and W2 = diag(1, w_q s/(s + ω_w)) on
//! [η, q] (a washout on q: the q channel has no DC gain, so W1's integrator
//! leaves no steady-state error on η; see `controllers::autopilot`), and a
//! Glover–McFarlane controller is computed in observer form (eq. (4),
//! `controllers::robust::ncf`): K_i, L_i on the shaped plant's states
//! [α, q, δ, δ̇, ξ, x_w] (ξ: W1's integrator, x_w: W2's washout state).
//!
//! Reported per point: ε_max = 1/γ_min (the paper's "robust stability
//! margin"), the margin b(G_s, K) of the implemented controller at
//! γ = `gamma_factor`·γ_min, GM and PM of the loop broken at the fin command
//! (L = −K∞ G_s; python-control's definitions), and the linear closed loop's
//! response to a unit η step with the reference entering as a state command
//! u_s = K (x̂ − N_x r) (2-DOF; N_x: the steady state of the shaped plant
//! with η = r), i.e. the paper's Table 1 criteria.
//!
//! The stability-performance covering (Defs. 1–2) is swept on frozen Mach
//! ([`covering`]); the LMI certificate (8)/(24) and the rate bound are in
//! [`super::autopilot_lmi`].

use std::path::Path;

use controllers::robust::{margins, ncfsyn, StateSpace};
use nalgebra::DMatrix;
use plant_emulators::missile::{AirframeModel, LinearAirframe, MissileParams};
use serde::Deserialize;
use serde_json::{json, Value};

use crate::BenchError;

/// The design's configuration (designs/autopilot.toml).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutopilotDesignConfig {
    /// Scenario whose `[emulator]` gives the plant.
    pub scenario: String,
    /// Trim α of every point, rad.
    pub alpha_rad: f64,
    /// γ = gamma_factor · γ_min.
    pub gamma_factor: f64,
    /// Settling band, fraction of the final value.
    pub settle_band: f64,
    /// Settling-time requirement, s.
    pub max_settling_s: f64,
    /// Overshoot requirement, %.
    pub max_overshoot_pct: f64,
    /// Steady-state error requirement (linear loop's DC gain), %.
    pub max_steady_state_err_pct: f64,
    /// Step-response window, s.
    pub step_window_s: f64,
    /// Tail requirement: |1 − η(t)| for t ≥ tail_from_s, s …
    pub tail_from_s: f64,
    /// … stays under max_tail_err_pct, %.
    pub max_tail_err_pct: f64,
    /// Level of the covering's neighbourhoods U_i (margin b).
    pub covering_min_margin: f64,
    /// Mach step of the covering sweep.
    pub covering_step: f64,
    /// Where LMI (8) is imposed for each C_i (`active` or `covering`).
    pub lmi_region: super::autopilot_lmi::LmiRegion,
    /// Mach step of the LMI grid.
    pub lmi_step: f64,
    /// Margin ε of the strict LMIs: F ⪯ −ε I, P, Q_i ⪰ ε I.
    pub lmi_eps: f64,
    /// Rate stage: g_i ≤ (1 + lmi_level_slack) × the first stage's g_i.
    pub lmi_level_slack: f64,
    /// Relaxed problem (when infeasible): P, Q_i ⪯ lmi_bound · I.
    pub lmi_bound: f64,
    /// Relaxed problem: g_i ≤ lmi_g_max.
    pub lmi_g_max: f64,
    /// Margin grid start, rad/s.
    pub margin_w_min: f64,
    /// Margin grid end, rad/s.
    pub margin_w_max: f64,
    /// Margin grid points.
    pub margin_points: usize,
    /// Nonlinear trim feedforward at run time (controllers::autopilot module
    /// doc): tabulate the airframe's fin trim δ*(η, M) from the nominal model.
    #[serde(default)]
    pub trim_feedforward: bool,
    /// Trim table: η from −trim_eta_max_g to +trim_eta_max_g, g.
    #[serde(default = "default_trim_eta_max")]
    pub trim_eta_max_g: f64,
    /// Trim table: η step, g.
    #[serde(default = "default_trim_eta_step")]
    pub trim_eta_step_g: f64,
    /// Trim table: |α| searched up to this, rad (commands beyond it are
    /// clamped to the trim at ±trim_alpha_max_rad).
    #[serde(default = "default_trim_alpha_max")]
    pub trim_alpha_max_rad: f64,
    /// Fraction of the trim feedforward's nonlinear part flown (1: all of it;
    /// controllers::autopilot, `trim_ff_scale`).
    #[serde(default = "default_trim_ff_scale")]
    pub trim_ff_scale: f64,
    /// First-order lag on the trim feedforward, s (0: none).
    #[serde(default)]
    pub trim_ff_tau_s: f64,
    /// Fraction of W1's integrator feedforward jump flown (1: all of it).
    #[serde(default = "default_trim_ff_scale")]
    pub integrator_ff_scale: f64,
    /// The operating points and their weights.
    pub points: Vec<PointWeights>,
}

fn default_trim_eta_max() -> f64 {
    40.0
}
fn default_trim_eta_step() -> f64 {
    0.5
}
fn default_trim_ff_scale() -> f64 {
    1.0
}

fn default_trim_alpha_max() -> f64 {
    25f64.to_radians()
}

/// The nonlinear fin trim δ*(η, M), rad, on the η grid −η_max..η_max (step
/// η_step): at frozen Mach, α by bisection on the trimmed η(α) (eq. (2):
/// C_M = 0, α̇ = 0, so q̇ = 0 and the accelerometer position drops out),
/// clamped to |α| ≤ α_max.
pub fn trim_table(
    model: &AirframeModel,
    mach: f64,
    eta_max_g: f64,
    eta_step_g: f64,
    alpha_max_rad: f64,
) -> Vec<f64> {
    let eta_at = |a: f64| {
        let (d, q) = model.trim(a, mach);
        let x = plant_emulators::missile::AirframeState {
            alpha_rad: a,
            q_radps: q,
            mach,
        };
        (model.normal_accel_g(&x, d, 0.0), d)
    };
    let n = (2.0 * eta_max_g / eta_step_g).round() as usize;
    (0..=n)
        .map(|i| {
            let r = -eta_max_g + i as f64 * eta_step_g;
            // η(α) decreases with α (body z down): bracket [lo, hi] in α.
            let (mut lo, mut hi) = (-alpha_max_rad, alpha_max_rad);
            if r >= eta_at(lo).0 {
                return eta_at(lo).1;
            }
            if r <= eta_at(hi).0 {
                return eta_at(hi).1;
            }
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if eta_at(mid).0 > r {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            eta_at(0.5 * (lo + hi)).1
        })
        .collect()
}

/// One operating point's weights.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointWeights {
    /// Name (P1…).
    pub name: String,
    /// Mach (frozen).
    pub mach: f64,
    /// W1 gain k.
    pub k: f64,
    /// W1 zero z, rad/s.
    pub z_radps: f64,
    /// W2 weight on q.
    pub w_q: f64,
    /// W2's q washout corner ω_w, rad/s (W2_q = w_q s/(s + ω_w)).
    pub q_washout_radps: f64,
}

/// The built-in configuration.
pub const DEFAULT_CONFIG: &str = include_str!("../../../designs/autopilot.toml");

/// The paper's Table 2 (ε, GM dB, PM deg per point).
pub const PAPER_TABLE2: [(f64, f64, f64); 4] = [
    (0.564, 15.1, 74.8),
    (0.578, 14.9, 75.1),
    (0.554, 14.0, 73.4),
    (0.551, 13.7, 73.7),
];

fn cfg_err(field: &str, msg: &str) -> BenchError {
    BenchError::Config(format!("design config: {field}: {msg}"))
}

impl AutopilotDesignConfig {
    /// Parse and check.
    pub fn parse(text: &str, origin: &str) -> Result<Self, BenchError> {
        let c: AutopilotDesignConfig =
            toml::from_str(text).map_err(|e| BenchError::Config(format!("{origin}: {e}")))?;
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(cfg_err(name, &format!("{v} must be finite and > 0")))
            }
        };
        if !(c.alpha_rad.is_finite() && c.alpha_rad.abs() < 0.4) {
            return Err(cfg_err("alpha_rad", "must be within ±0.4 rad"));
        }
        if !(c.gamma_factor.is_finite() && c.gamma_factor > 1.0) {
            return Err(cfg_err("gamma_factor", "must be > 1"));
        }
        pos("settle_band", c.settle_band)?;
        pos("max_settling_s", c.max_settling_s)?;
        pos("max_overshoot_pct", c.max_overshoot_pct)?;
        pos("max_steady_state_err_pct", c.max_steady_state_err_pct)?;
        pos("step_window_s", c.step_window_s)?;
        pos("tail_from_s", c.tail_from_s)?;
        pos("max_tail_err_pct", c.max_tail_err_pct)?;
        if c.tail_from_s >= c.step_window_s {
            return Err(cfg_err("tail_from_s", "must be < step_window_s"));
        }
        pos("margin_w_min", c.margin_w_min)?;
        pos("covering_min_margin", c.covering_min_margin)?;
        pos("covering_step", c.covering_step)?;
        pos("lmi_step", c.lmi_step)?;
        pos("lmi_eps", c.lmi_eps)?;
        pos("lmi_bound", c.lmi_bound)?;
        pos("lmi_level_slack", c.lmi_level_slack)?;
        pos("lmi_g_max", c.lmi_g_max)?;
        pos("trim_eta_max_g", c.trim_eta_max_g)?;
        pos("trim_eta_step_g", c.trim_eta_step_g)?;
        if c.trim_eta_max_g / c.trim_eta_step_g > 1.0e4 {
            return Err(cfg_err(
                "trim_eta_step_g",
                "at most 20,000 table entries per Mach",
            ));
        }
        if !(c.trim_ff_scale.is_finite() && (0.0..=1.5).contains(&c.trim_ff_scale)) {
            return Err(cfg_err("trim_ff_scale", "must be within [0, 1.5]"));
        }
        if !(c.integrator_ff_scale.is_finite() && (0.0..=1.5).contains(&c.integrator_ff_scale)) {
            return Err(cfg_err("integrator_ff_scale", "must be within [0, 1.5]"));
        }
        if !(c.trim_ff_tau_s.is_finite() && c.trim_ff_tau_s >= 0.0) {
            return Err(cfg_err("trim_ff_tau_s", "must be finite and >= 0 s"));
        }
        if !(c.trim_alpha_max_rad.is_finite()
            && c.trim_alpha_max_rad > 0.0
            && c.trim_alpha_max_rad < 0.6)
        {
            return Err(cfg_err("trim_alpha_max_rad", "must be within (0, 0.6) rad"));
        }
        if !(c.margin_w_max > c.margin_w_min && c.margin_w_max.is_finite()) {
            return Err(cfg_err("margin_w_max", "must be finite and > margin_w_min"));
        }
        if c.margin_points < 100 {
            return Err(cfg_err("margin_points", "must be >= 100"));
        }
        if c.points.is_empty() {
            return Err(cfg_err("points", "needs at least one point"));
        }
        for (i, p) in c.points.iter().enumerate() {
            if !(p.mach.is_finite() && (1.0..=4.0).contains(&p.mach)) {
                return Err(cfg_err(&format!("points[{i}].mach"), "must be within 1..4"));
            }
            pos(&format!("points[{i}].k"), p.k)?;
            pos(&format!("points[{i}].z_radps"), p.z_radps)?;
            pos(&format!("points[{i}].w_q"), p.w_q)?;
            pos(&format!("points[{i}].q_washout_radps"), p.q_washout_radps)?;
        }
        Ok(c)
    }
}

/// The result at one point.
#[derive(Debug, Clone)]
pub struct PointDesign {
    /// Weights.
    pub weights: PointWeights,
    /// Linearised plant.
    pub plant: LinearAirframe,
    /// Shaped plant G_s = W2 G W1.
    pub shaped: StateSpace,
    /// The Glover–McFarlane design.
    pub ncf: controllers::robust::NcfDesign,
    /// Reference state command N_x (shaped-plant states per g of η).
    pub n_x: DMatrix<f64>,
    /// Margins of L = −K∞ G_s.
    pub margins: controllers::robust::Margins,
    /// Step response: settling s, overshoot %, undershoot %, final value.
    pub step: StepFigures,
}

/// Step-response figures of the linear closed loop.
#[derive(Debug, Clone, Copy)]
pub struct StepFigures {
    /// Last time outside the settling band, s.
    pub settling_s: f64,
    /// Overshoot, % of the command.
    pub overshoot_pct: f64,
    /// Initial undershoot (wrong-way response), % of the command.
    pub undershoot_pct: f64,
    /// Value at the end of the window (per unit command).
    pub final_value: f64,
    /// Steady-state error |1 − η(∞)/r| of the linear loop, %, from its DC
    /// gain −C A_cl⁻¹ B_cl (exactly 0 with W1's integrator and W2's washout,
    /// up to rounding).
    pub steady_state_err_pct: f64,
    /// Largest |1 − η(t)| from `tail_from_s` to the end of the window, %
    /// (what the flights' steady-state error, measured 1.2–1.5 s after a
    /// step, sees of the linear loop's slow modes).
    pub tail_err_pct: f64,
}

/// Shape the plant: states [x (4), ξ, x_w], input u_s, outputs
/// [η, w_q (q − x_w)] (W1 = k (s + z)/s before the servo, ξ̇ = u_s;
/// W2 = diag(1, w_q s/(s + ω_w)), ẋ_w = ω_w (q − x_w)).
pub fn shaped_plant(p: &LinearAirframe, w: &PointWeights) -> StateSpace {
    let n = p.a.nrows();
    let (ixi, iw) = (n, n + 1);
    let mut a = DMatrix::zeros(n + 2, n + 2);
    a.view_mut((0, 0), (n, n)).copy_from(&p.a);
    a.view_mut((0, ixi), (n, 1))
        .copy_from(&(&p.b * (w.k * w.z_radps)));
    a.view_mut((iw, 0), (1, n))
        .copy_from(&(p.c.row(1) * w.q_washout_radps));
    a[(iw, iw)] = -w.q_washout_radps;
    let mut b = DMatrix::zeros(n + 2, 1);
    b.view_mut((0, 0), (n, 1)).copy_from(&(&p.b * w.k));
    b[(ixi, 0)] = 1.0;
    let mut c = DMatrix::zeros(2, n + 2);
    c.view_mut((0, 0), (1, n)).copy_from(&p.c.row(0));
    c.view_mut((1, 0), (1, n)).copy_from(&(p.c.row(1) * w.w_q));
    c[(1, iw)] = -w.w_q;
    StateSpace {
        a,
        b,
        c,
        d: DMatrix::zeros(2, 1),
    }
}

/// The linear closed loop for a unit η reference: the shaped plant (its
/// states are the airframe's and the controller's W1, W2 states exactly)
/// and the observer, states [x_s, x̂], input r; u_s = K (x̂ − N_x r).
fn step_closed_loop(pd: &PointDesign) -> (DMatrix<f64>, DMatrix<f64>) {
    let s = &pd.shaped;
    let ns = s.n();
    let f = &pd.ncf.k;
    let h = &pd.ncf.l;
    let mut a = DMatrix::zeros(2 * ns, 2 * ns);
    a.view_mut((0, 0), (ns, ns)).copy_from(&s.a);
    a.view_mut((0, ns), (ns, ns)).copy_from(&(&s.b * f));
    a.view_mut((ns, 0), (ns, ns)).copy_from(&(-(h * &s.c)));
    a.view_mut((ns, ns), (ns, ns))
        .copy_from(&(&s.a + &s.b * f + h * &s.c));
    let v = -(f * &pd.n_x)[(0, 0)];
    let mut b = DMatrix::zeros(2 * ns, 1);
    b.view_mut((0, 0), (ns, 1)).copy_from(&(&s.b * v));
    b.view_mut((ns, 0), (ns, 1)).copy_from(&(&s.b * v));
    (a, b)
}

fn step_figures(pd: &PointDesign, window_s: f64, band: f64, tail_from_s: f64) -> StepFigures {
    let (a, b) = step_closed_loop(pd);
    let nn = a.nrows();
    let dt = 1e-3;
    let mut aug = DMatrix::zeros(nn + 1, nn + 1);
    aug.view_mut((0, 0), (nn, nn)).copy_from(&(&a * dt));
    aug.view_mut((0, nn), (nn, 1)).copy_from(&(&b * dt));
    let e = aug.exp();
    let ad = e.view((0, 0), (nn, nn)).clone_owned();
    let bd = e.view((0, nn), (nn, 1)).clone_owned();
    let c = &pd.shaped.c;
    // The run time's reference feedforward of W1's integrator: at the step,
    // ξ and its estimate jump to N_x,ξ (controllers::autopilot module doc).
    let ns = pd.shaped.n();
    let mut x = DMatrix::zeros(nn, 1);
    x[(ns - 2, 0)] = pd.n_x[(ns - 2, 0)];
    x[(2 * ns - 2, 0)] = pd.n_x[(ns - 2, 0)];
    let steps = (window_s / dt).round() as usize;
    let mut y = Vec::with_capacity(steps);
    for _ in 0..steps {
        y.push((c.row(0) * x.view((0, 0), (c.ncols(), 1)))[(0, 0)]);
        x = &ad * &x + &bd;
    }
    let last_out = y
        .iter()
        .rposition(|v| (v - 1.0).abs() > band)
        .map(|i| (i + 1) as f64 * dt)
        .unwrap_or(0.0);
    let dc = a
        .clone()
        .lu()
        .solve(&b)
        .map(|x| -(c.row(0) * x.view((0, 0), (c.ncols(), 1)))[(0, 0)])
        .unwrap_or(f64::NAN);
    let tail_i = ((tail_from_s / dt).round() as usize).min(y.len());
    let tail = y[tail_i..]
        .iter()
        .map(|v| (v - 1.0).abs())
        .fold(0.0, f64::max);
    let ymax = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ymin = y.iter().copied().fold(f64::INFINITY, f64::min);
    StepFigures {
        settling_s: last_out,
        overshoot_pct: ((ymax - 1.0) * 100.0).max(0.0),
        undershoot_pct: (-ymin * 100.0).max(0.0),
        final_value: y.last().copied().unwrap_or(f64::NAN),
        steady_state_err_pct: 100.0 * (1.0 - dc).abs(),
        tail_err_pct: 100.0 * tail,
    }
}

/// The linearised airframe at (α_design, M = w.mach), its shaped plant and
/// the state command N_x per g of η: everything of a point but the
/// controller (what the run-time plant table needs, without the synthesis,
/// margins and step of [`design_point`], which dominated the start-up).
pub fn plant_point(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    w: &PointWeights,
) -> Result<(LinearAirframe, StateSpace, DMatrix<f64>), BenchError> {
    let plant = model.linearise(
        cfg.alpha_rad,
        w.mach,
        params.servo.omega_rad_s,
        params.servo.zeta,
        params.imu.x_a_m,
    );
    let shaped = shaped_plant(&plant, w);
    // N_x: steady state of the shaped plant with η = 1 and u_s = 0:
    // the airframe's steady state per unit fin command u, ξ = u/(k z), and
    // the washout state settled on q (x_w = q).
    let neg_a = -&plant.a;
    let x_per_u = neg_a
        .lu()
        .solve(&plant.b)
        .ok_or_else(|| BenchError::Config(format!("design point {}: A singular", w.name)))?;
    let eta_per_u = (plant.c.row(0) * &x_per_u)[(0, 0)];
    let u_ss = 1.0 / eta_per_u;
    let n = plant.a.nrows();
    let mut n_x = DMatrix::zeros(n + 2, 1);
    n_x.view_mut((0, 0), (n, 1)).copy_from(&(&x_per_u * u_ss));
    n_x[(n, 0)] = u_ss / (w.k * w.z_radps);
    n_x[(n + 1, 0)] = (plant.c.row(1) * &x_per_u)[(0, 0)] * u_ss;
    Ok((plant, shaped, n_x))
}

/// Design one point.
pub fn design_point(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    w: &PointWeights,
) -> Result<PointDesign, BenchError> {
    let (plant, shaped, n_x) = plant_point(model, params, cfg, w)?;
    let ncf = ncfsyn(&shaped, cfg.gamma_factor)
        .map_err(|e| BenchError::Config(format!("design point {}: {e}", w.name)))?;
    let kss = ncf.controller(&shaped);
    let mut l = shaped
        .then(&kss)
        .ok_or_else(|| BenchError::Config("loop shapes".into()))?;
    l.c = -l.c;
    l.d = -l.d;
    let m = margins(&l, cfg.margin_w_min, cfg.margin_w_max, cfg.margin_points);
    let mut pd = PointDesign {
        weights: w.clone(),
        plant,
        shaped,
        ncf,
        n_x,
        margins: m,
        step: StepFigures {
            settling_s: f64::NAN,
            overshoot_pct: f64::NAN,
            undershoot_pct: f64::NAN,
            final_value: f64::NAN,
            steady_state_err_pct: f64::NAN,
            tail_err_pct: f64::NAN,
        },
    };
    pd.step = step_figures(&pd, cfg.step_window_s, cfg.settle_band, cfg.tail_from_s);
    Ok(pd)
}

/// The stability-performance covering (Defs. 1–2) on a frozen-Mach sweep.
#[derive(Debug, Clone)]
pub struct Covering {
    /// Sweep Mach values.
    pub mach: Vec<f64>,
    /// b(G_s(ρ), C_i) per point i and sweep value (0 where C_i does not stabilise).
    pub margin: Vec<Vec<f64>>,
    /// U_i = [lo, hi].
    pub u: Vec<[f64; 2]>,
    /// γ_i = 1 / min b over U_i.
    pub gamma: Vec<f64>,
    /// [b_i, c_i] = U_i ∩ U_{i+1} ∩ [M_i, M_{i+1}] (None if empty).
    pub overlaps: Vec<Option<[f64; 2]>>,
    /// Γ ⊂ ∪ U_i on the sweep?
    pub covers: bool,
}

/// Sweep frozen Mach: at each ρ, the plant G(ρ) shaped with C_i's own
/// weights, closed with C_i's K∞ (observer form), margin by the H∞ norm of
/// the four-block loop.
pub fn covering(
    model: &AirframeModel,
    params: &MissileParams,
    cfg: &AutopilotDesignConfig,
    designs: &[PointDesign],
) -> Covering {
    let m0 = cfg.points[0].mach;
    let m1 = cfg.points[cfg.points.len() - 1].mach;
    let n = ((m1 - m0) / cfg.covering_step).round().max(1.0) as usize;
    let mach: Vec<f64> = (0..=n)
        .map(|i| m0 + (m1 - m0) * i as f64 / n as f64)
        .collect();
    let mut margin = Vec::new();
    for d in designs {
        let k = d.ncf.controller(&d.shaped);
        let row: Vec<f64> = mach
            .iter()
            .map(|&m| {
                let plant = model.linearise(
                    cfg.alpha_rad,
                    m,
                    params.servo.omega_rad_s,
                    params.servo.zeta,
                    params.imu.x_a_m,
                );
                let gs = shaped_plant(&plant, &d.weights);
                let cl = controllers::robust::four_block(&gs, &k);
                match controllers::robust::hinf_norm(&cl, 1e-8) {
                    Some((h, _)) if h.is_finite() && h > 0.0 => 1.0 / h,
                    _ => 0.0,
                }
            })
            .collect();
        margin.push(row);
    }
    let mut u = Vec::new();
    let mut gamma = Vec::new();
    for (i, d) in designs.iter().enumerate() {
        let c = mach
            .iter()
            .position(|&m| m >= d.weights.mach - 1e-9)
            .unwrap_or(0);
        let ok = |j: usize| margin[i][j] >= cfg.covering_min_margin;
        let (mut lo, mut hi) = (c, c);
        if ok(c) {
            while lo > 0 && ok(lo - 1) {
                lo -= 1;
            }
            while hi + 1 < mach.len() && ok(hi + 1) {
                hi += 1;
            }
            u.push([mach[lo], mach[hi]]);
            let worst = (lo..=hi)
                .map(|j| margin[i][j])
                .fold(f64::INFINITY, f64::min);
            gamma.push(1.0 / worst);
        } else {
            u.push([f64::NAN, f64::NAN]);
            gamma.push(f64::INFINITY);
        }
    }
    let overlaps = (0..designs.len().saturating_sub(1))
        .map(|i| {
            let lo = u[i][0].max(u[i + 1][0]).max(designs[i].weights.mach);
            let hi = u[i][1].min(u[i + 1][1]).min(designs[i + 1].weights.mach);
            (lo <= hi).then_some([lo, hi])
        })
        .collect();
    let covers = mach
        .iter()
        .all(|&m| u.iter().any(|r| r[0] <= m + 1e-9 && m <= r[1] + 1e-9));
    Covering {
        mach,
        margin,
        u,
        gamma,
        overlaps,
        covers,
    }
}

/// The overlaps law (26) flies: the computed ones when every pair of
/// neighbours overlaps, else the paper's Table 4.
pub fn flown_overlaps(cov: &Covering) -> Vec<[f64; 2]> {
    match cov.overlaps.iter().copied().collect::<Option<Vec<_>>>() {
        Some(v) => v,
        None => PAPER_OVERLAPS.to_vec(),
    }
}

/// The paper's Table 4 overlaps [b_i, c_i], Mach.
pub const PAPER_OVERLAPS: [[f64; 2]; 3] = [[1.6, 1.8], [2.1, 2.2], [2.7, 2.8]];

/// Rows of a matrix, for JSON.
fn rows(m: &DMatrix<f64>) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|i| Value::Array((0..m.ncols()).map(|j| json!(m[(i, j)])).collect()))
            .collect(),
    )
}

/// The design's plant (the configured scenario's `[emulator]`) and its local designs.
pub fn compute(
    cfg: &AutopilotDesignConfig,
) -> Result<(Vec<PointDesign>, AirframeModel, MissileParams, String), BenchError> {
    let sc =
        crate::scenario::load(&cfg.scenario).map_err(|e| BenchError::Scenario(e.to_string()))?;
    let params: MissileParams = crate::graph::parse_table(&sc, "emulator", &sc.scenario.emulator)?;
    params
        .validate()
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin)))?;
    let model = AirframeModel::new(&params.airframe)
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin)))?;
    let designs: Vec<PointDesign> = cfg
        .points
        .iter()
        .map(|w| design_point(&model, &params, cfg, w))
        .collect::<Result<_, _>>()?;
    Ok((designs, model, params, sc.origin))
}

/// Weights at Mach `m`: linear between the design points, constant outside.
pub fn weights_at(points: &[PointWeights], m: f64) -> PointWeights {
    let first = &points[0];
    let last = &points[points.len() - 1];
    if m <= first.mach {
        return first.clone();
    }
    for w in points.windows(2) {
        if m <= w[1].mach {
            let s = (m - w[0].mach) / (w[1].mach - w[0].mach);
            let l = |a: f64, b: f64| a + s * (b - a);
            return PointWeights {
                name: format!("M{m:.3}"),
                mach: m,
                k: l(w[0].k, w[1].k),
                z_radps: l(w[0].z_radps, w[1].z_radps),
                w_q: l(w[0].w_q, w[1].w_q),
                q_washout_radps: l(w[0].q_washout_radps, w[1].q_washout_radps),
            };
        }
    }
    last.clone()
}

fn to_s(m: &DMatrix<f64>) -> controllers::autopilot::MatS {
    controllers::autopilot::MatS::from_fn(|i, j| m[(i, j)])
}

/// The run-time autopilot's tables: the local gains K_i, L_i of the design,
/// Q_i (see below), the overlaps (`None`: the computed ones of
/// [`flown_overlaps`]), and the shaped plant on a Mach grid of `grid_step`
/// from the first to the last design point (weights interpolated linearly in
/// Mach between the design points).
///
/// Q_i: the solution of LMI (24) with a common P
/// ([`super::autopilot_lmi::certify`]) when its certificate holds (the
/// paper's law); otherwise, as a FALLBACK labelled
/// [`controllers::autopilot::QSource::LyapunovFallback`], the Lyapunov
/// matrices (A_s,i + L_i C_s,i)ᵀ Q_i + Q_i (A_s,i + L_i C_s,i) = −I. Only
/// law (26) uses Q_i, so the LMI is solved only for `Schedule::Interpolate`.
pub fn tables(
    cfg: &AutopilotDesignConfig,
    schedule: controllers::autopilot::Schedule,
    overlaps: Option<&[[f64; 2]]>,
    max_fin_rad: f64,
    grid_step: f64,
    cycle_s: f64,
    disturbance: (Option<f64>, f64),
) -> Result<controllers::autopilot::AutopilotTables, BenchError> {
    use controllers::autopilot::{
        AutopilotTables, LocalGains, MatSY, MatYS, PlantNode, QSource, RowS, Schedule, VecS,
    };
    if !(grid_step.is_finite() && grid_step > 0.0) {
        return Err(cfg_err("plant_grid_step", "must be finite and > 0"));
    }
    let (designs, model, params, _) = compute(cfg)?;
    let cov = covering(&model, &params, cfg, &designs);
    let overlaps = match overlaps {
        Some(o) => o.to_vec(),
        None => flown_overlaps(&cov),
    };
    let lmi_q = if schedule == Schedule::Interpolate {
        super::autopilot_lmi::certified_q(&model, &params, cfg, &designs, &overlaps, &cov.u)?
    } else {
        None
    };
    let q_source = if lmi_q.is_some() {
        QSource::Lmi
    } else {
        QSource::LyapunovFallback
    };
    let mut points = Vec::new();
    for (i, d) in designs.iter().enumerate() {
        if d.shaped.n() != controllers::autopilot::NS {
            return Err(cfg_err(
                "points",
                &format!(
                    "shaped plant must have {} states",
                    controllers::autopilot::NS
                ),
            ));
        }
        let q = match &lmi_q {
            Some(q) => q[i].clone(),
            None => {
                let acl = &d.shaped.a + &d.ncf.l * &d.shaped.c;
                controllers::robust::lyapunov(&acl, &DMatrix::identity(acl.nrows(), acl.nrows()))
                    .ok_or_else(|| cfg_err("points", "observer error dynamics not stable"))?
            }
        };
        points.push(LocalGains {
            mach: d.weights.mach,
            k: RowS::from_fn(|_, j| d.ncf.k[(0, j)]),
            l: MatSY::from_fn(|i, j| d.ncf.l[(i, j)]),
            q: to_s(&q),
        });
    }
    let m0 = cfg.points[0].mach;
    let m1 = cfg.points[cfg.points.len() - 1].mach;
    let n = ((m1 - m0) / grid_step).ceil().max(1.0) as usize;
    let mut plant = Vec::new();
    for i in 0..=n {
        let m = (m0 + i as f64 * grid_step).min(m1);
        let w = weights_at(&cfg.points, m);
        let (lin, shaped, n_x) = plant_point(&model, &params, cfg, &w)?;
        plant.push(PlantNode {
            mach: m,
            a: to_s(&shaped.a),
            b: VecS::from_fn(|i, _| shaped.b[(i, 0)]),
            c: MatYS::from_fn(|i, j| shaped.c[(i, j)]),
            n_x: VecS::from_fn(|i, _| n_x[(i, 0)]),
            eta0_g: lin.eta0_g,
            q0_radps: lin.q0_radps,
            delta0_rad: lin.delta0_rad,
            k: w.k,
            z_radps: w.z_radps,
            w_q: w.w_q,
            q_washout_radps: w.q_washout_radps,
            trim_delta_rad: if cfg.trim_feedforward {
                trim_table(
                    &model,
                    m,
                    cfg.trim_eta_max_g,
                    cfg.trim_eta_step_g,
                    cfg.trim_alpha_max_rad,
                )
            } else {
                Vec::new()
            },
        });
        if m >= m1 {
            break;
        }
    }
    Ok(AutopilotTables {
        plant,
        points,
        overlaps,
        schedule,
        q_source,
        max_fin_rad,
        cycle_s,
        disturbance_t_s: disturbance.0,
        disturbance_band_g: disturbance.1,
        trim_eta_min_g: -cfg.trim_eta_max_g,
        trim_eta_step_g: cfg.trim_eta_step_g,
        trim_ff_scale: cfg.trim_ff_scale,
        trim_ff_tau_s: cfg.trim_ff_tau_s,
        integrator_ff_scale: cfg.integrator_ff_scale,
    })
}

/// Run the design and write DIR/controller.json, DIR/summary.json, DIR/report.md.
pub fn run(cfg: &AutopilotDesignConfig, out: &Path) -> Result<Vec<PointDesign>, BenchError> {
    let (designs, model, params, origin) = compute(cfg)?;
    let cov = covering(&model, &params, cfg, &designs);
    let overlaps = flown_overlaps(&cov);
    let cert = super::autopilot_lmi::certify(&model, &params, cfg, &designs, &overlaps, &cov.u)?;
    let (rate_bound, rate_bound_literal, taus) =
        super::autopilot_lmi::rate_bound(&model, &params, cfg, &designs, &overlaps, &cert);
    eprintln!(
        "LMI (24): {} ({}, {} iterations, {} loops), worst largest eigenvalue {:.3e}, g {:?}, relaxed t {:.3e}, {:.2} s; rate bound {:.4}/s (per overlap {:?}; paper's (41) literally {:.4}/s)",
        if cert.ok { "certificate holds" } else { "NO certificate" },
        cert.status,
        cert.iterations,
        cert.loops.len(),
        cert.worst_max_eig,
        cert.g,
        cert.relaxed_t,
        cert.solve_time_s,
        rate_bound,
        taus,
        rate_bound_literal
    );
    // The flights' prescribed Mach rate (autopilot-steps), to compare with the bound.
    let flown_rate = crate::scenario::load("autopilot-steps")
        .ok()
        .and_then(|sc| {
            crate::graph::parse_table::<MissileParams>(&sc, "emulator", &sc.scenario.emulator).ok()
        })
        .and_then(|p| p.airframe.prescribed_mach_rate_per_s);
    std::fs::create_dir_all(out).map_err(|e| BenchError::Io(format!("{}: {e}", out.display())))?;
    let points: Vec<Value> = designs
        .iter()
        .map(|d| {
            json!({
                "name": d.weights.name,
                "mach": d.weights.mach,
                "weights": {"k": d.weights.k, "z_radps": d.weights.z_radps, "w_q": d.weights.w_q, "q_washout_radps": d.weights.q_washout_radps},
                "trim": {
                    "alpha_rad": d.plant.alpha0_rad,
                    "q_radps": d.plant.q0_radps,
                    "delta_rad": d.plant.delta0_rad,
                    "eta_g": d.plant.eta0_g,
                },
                "plant": {"a": rows(&d.plant.a), "b": rows(&d.plant.b), "c": rows(&d.plant.c)},
                "shaped": {"a": rows(&d.shaped.a), "b": rows(&d.shaped.b), "c": rows(&d.shaped.c)},
                "x": rows(&d.ncf.x),
                "z": rows(&d.ncf.z),
                "gamma_min": d.ncf.gamma_min,
                "gamma": d.ncf.gamma,
                "eps_max": d.ncf.eps_max(),
                "b_achieved": d.ncf.b_achieved,
                "k_gain": rows(&d.ncf.k),
                "l_gain": rows(&d.ncf.l),
                "n_x": rows(&d.n_x),
                "gm_db": d.margins.gm_db,
                "w_gm_radps": d.margins.w_gm,
                "pm_deg": d.margins.pm_deg,
                "w_pm_radps": d.margins.w_pm,
                "step": {
                    "settling_s": d.step.settling_s,
                    "overshoot_pct": d.step.overshoot_pct,
                    "undershoot_pct": d.step.undershoot_pct,
                    "final_value": d.step.final_value,
                    "steady_state_err_pct": d.step.steady_state_err_pct,
                    "tail_err_pct": d.step.tail_err_pct,
                },
            })
        })
        .collect();
    let controller = json!({
        "kind": "autopilot_gm_observer",
        "alpha_rad": cfg.alpha_rad,
        "gamma_factor": cfg.gamma_factor,
        "scenario": origin,
        "states": ["alpha_rad", "q_radps", "delta_rad", "delta_dot_radps", "xi", "x_w"],
        "outputs": ["normal_accel_g", "pitch_rate_radps"],
        "points": points,
    });
    let met = designs.iter().all(|d| {
        d.step.settling_s < cfg.max_settling_s
            && d.step.overshoot_pct < cfg.max_overshoot_pct
            && d.step.steady_state_err_pct < cfg.max_steady_state_err_pct
            && d.step.tail_err_pct < cfg.max_tail_err_pct
    });
    let col = |f: &dyn Fn(&PointDesign) -> f64| designs.iter().map(f).collect::<Vec<f64>>();
    let summary = json!({
        "design": "autopilot",
        "epsilon": col(&|d| d.ncf.eps_max()),
        "epsilon_achieved": col(&|d| d.ncf.b_achieved),
        "gamma_min": col(&|d| d.ncf.gamma_min),
        "gm_db": col(&|d| d.margins.gm_db),
        "pm_deg": col(&|d| d.margins.pm_deg),
        "settling_s": col(&|d| d.step.settling_s),
        "overshoot_pct": col(&|d| d.step.overshoot_pct),
        "undershoot_pct": col(&|d| d.step.undershoot_pct),
        "steady_state_err_pct": col(&|d| d.step.steady_state_err_pct),
        "tail_err_pct": col(&|d| d.step.tail_err_pct),
        "requirements_met": met,
        "paper_table2": {
            "epsilon": PAPER_TABLE2.iter().map(|r| r.0).collect::<Vec<_>>(),
            "gm_db": PAPER_TABLE2.iter().map(|r| r.1).collect::<Vec<_>>(),
            "pm_deg": PAPER_TABLE2.iter().map(|r| r.2).collect::<Vec<_>>(),
        },
        "covering": {
            "min_margin": cfg.covering_min_margin,
            "u_mach": cov.u,
            "gamma": cov.gamma,
            "covers_envelope": cov.covers,
        },
        "overlaps_mach": cov.overlaps,
        "overlaps_flown_mach": overlaps,
        "lmi_certificate_ok": cert.ok,
        "lmi": {
            "objective": "stage 1: min sum g_i s.t. F <= -eps I, P, Q_i >= eps I; stage 2: max rate room r, g_i <= (1 + lmi_level_slack) g_i*",
            "region": format!("{:?}", cfg.lmi_region),
            "regions_mach": cert.regions,
            "grid_points": cert.loops.len(),
            "eps": cfg.lmi_eps,
            "feasible": cert.feasible,
            "status": cert.status,
            "g": cert.g,
            "g_first_stage": cert.g_first_stage,
            "worst_max_eig": cert.worst_max_eig,
            "margin": -cert.worst_max_eig,
            "relaxed_t": cert.relaxed_t,
            "solve_time_s": cert.solve_time_s,
        },
        "rate_bound_per_s": rate_bound,
        "rate_bound_per_overlap_per_s": taus,
        "rate_bound_paper_literal_per_s": rate_bound_literal,
        "flown_mach_rate_per_s": flown_rate,
        "rate_bound_covers_flights": flown_rate.is_some_and(|r| r.abs() < rate_bound),
        "paper_overlaps_mach": [[1.6, 1.8], [2.1, 2.2], [2.7, 2.8]],
        "not_computed": [],
    });
    let write = |name: &str, text: String| {
        std::fs::write(out.join(name), text)
            .map_err(|e| BenchError::Io(format!("{}: {e}", out.join(name).display())))
    };
    let pretty = |v: &Value| serde_json::to_string_pretty(v).unwrap_or_default();
    write("controller.json", pretty(&controller))?;
    write(
        "lmi.json",
        pretty(&super::autopilot_lmi::to_json(&cert, cfg.lmi_eps)),
    )?;
    write("summary.json", pretty(&summary))?;
    let mut rep = report(cfg, &designs);
    rep.push_str(&format!(
        "\nCovering (frozen-Mach sweep, step {}, U_i where b(G_s(ρ), C_i) ≥ {}):\n\n| point | U_i (Mach) | γ_i |\n|---|---|---|\n",
        cfg.covering_step, cfg.covering_min_margin
    ));
    for (i, d) in designs.iter().enumerate() {
        rep.push_str(&format!(
            "| {} | [{:.2}, {:.2}] | {:.3} |\n",
            d.weights.name, cov.u[i][0], cov.u[i][1], cov.gamma[i]
        ));
    }
    rep.push_str(&format!(
        "\nOverlaps U_i ∩ U_(i+1) ∩ [M_i, M_(i+1)]: {:?} (paper's Table 4: [1.6, 1.8], [2.1, 2.2], [2.7, 2.8]); envelope covered: {}.\n",
        cov.overlaps, cov.covers
    ));
    rep.push_str(&format!(
        "\nLMI (8)/(24), common P, regions {:?} (grid step {}, {} frozen-Mach loops), eps {}: {} ({}); \
         worst largest eigenvalue of the assembled matrices {:.3e} (margin {:.3e}); levels g_i {:?} \
         (first stage {:?}). lmi_certificate_ok = {}.\n\nScheduling-rate bound (derived from (27)-(30), \
         see autopilot_lmi.rs): {:.4} Mach/s (per overlap {:?}); the paper's (41) read literally: {:.4}; \
         the flights prescribe {:?} Mach/s.\n",
        cert.regions, cfg.lmi_step, cert.loops.len(), cfg.lmi_eps,
        if cert.feasible { "feasible" } else { "INFEASIBLE" }, cert.status,
        cert.worst_max_eig, -cert.worst_max_eig, cert.g, cert.g_first_stage, cert.ok,
        rate_bound, taus, rate_bound_literal, flown_rate
    ));
    let (fig2, fig3) = covering_figures(&cov, &designs, cfg.covering_min_margin);
    write("covering_margin.svg", fig2)?;
    write("covering_neighbourhoods.svg", fig3)?;
    rep.push_str(
        "\nFigures (the paper's Figs. 2–3): `covering_margin.svg`, the margin b(G_s(ρ), C_i) = \
         1/‖G_Ci(ρ)‖∞ of each local controller over frozen Mach with the level that defines U_i \
         (the paper plots a ν-gap lower bound of it); `covering_neighbourhoods.svg`, each U_i as \
         a bar at height i with its design point, and the overlaps [b_i, c_i] at height 0.\n",
    );
    write("report.md", rep)?;
    Ok(designs)
}

/// The paper's Figs. 2–3 as SVG (bench/src/svg_plot.rs): (Fig. 2) the
/// margin b(G_s(ρ), C_i) of every local controller over the frozen-Mach
/// sweep with the covering level; (Fig. 3) the neighbourhoods U_i as bars at
/// height i (a marker at the design point) and the overlaps [b_i, c_i] at 0.
pub fn covering_figures(cov: &Covering, designs: &[PointDesign], level: f64) -> (String, String) {
    use crate::svg_plot::{lines, Axes, Series};
    let mut fig2: Vec<Series> = designs
        .iter()
        .zip(&cov.margin)
        .map(|(d, row)| {
            (
                format!("C{} (M {})", &d.weights.name[1..], d.weights.mach),
                cov.mach
                    .iter()
                    .zip(row)
                    .map(|(&m, &b)| (m, if b > 0.0 { b } else { f64::NAN }))
                    .collect(),
            )
        })
        .collect();
    if let (Some(&m0), Some(&m1)) = (cov.mach.first(), cov.mach.last()) {
        fig2.push((format!("level {level}"), vec![(m0, level), (m1, level)]));
    }
    let f2 = lines(
        "Stability-performance covering: margin of each local controller over frozen Mach (Fig. 2)",
        "Mach",
        "b(G_s(M), C_i) = 1/||G_Ci||∞",
        Axes::default(),
        &fig2,
    );
    let mut fig3: Vec<Series> = Vec::new();
    for (i, (d, u)) in designs.iter().zip(&cov.u).enumerate() {
        let h = (i + 1) as f64;
        fig3.push((
            format!("U{} (γ {:.2})", i + 1, cov.gamma[i]),
            vec![(u[0], h), (u[1], h)],
        ));
        fig3.push((
            format!("P{} (M {})", i + 1, d.weights.mach),
            vec![(d.weights.mach, h - 0.15), (d.weights.mach, h + 0.15)],
        ));
    }
    for (i, o) in cov.overlaps.iter().enumerate() {
        if let Some([b, c]) = o {
            fig3.push((
                format!("[b{0}, c{0}] = [{b:.2}, {c:.2}]", i + 1),
                vec![(*b, 0.0), (*c, 0.0)],
            ));
        }
    }
    let f3 = lines(
        "Neighbourhoods U_i of the local controllers and their overlaps (Fig. 3)",
        "Mach",
        "controller i (0: overlaps)",
        Axes::default(),
        &fig3,
    );
    (f2, f3)
}

fn report(cfg: &AutopilotDesignConfig, designs: &[PointDesign]) -> String {
    let mut s = String::new();
    s.push_str("# Pitch autopilot: local Glover–McFarlane designs\n\n");
    s.push_str(&format!(
        "Trim α = {:.2}°, fin servo in the model, γ = {} γ_min. ε_max = 1/γ_min is the \
         optimal margin of the shaped plant (the paper's ε); b is the margin of the \
         implemented controller at γ. GM/PM of the loop broken at the fin command.\n\n",
        cfg.alpha_rad.to_degrees(),
        cfg.gamma_factor
    ));
    s.push_str("| point | Mach | k | z rad/s | w_q | ω_w rad/s | ε_max | b | GM dB | PM ° | paper ε | paper GM dB | paper PM ° |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (i, d) in designs.iter().enumerate() {
        let paper = PAPER_TABLE2
            .get(i)
            .copied()
            .unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.1} | {:.1} | {} | {} | {} |\n",
            d.weights.name,
            d.weights.mach,
            d.weights.k,
            d.weights.z_radps,
            d.weights.w_q,
            d.weights.q_washout_radps,
            d.ncf.eps_max(),
            d.ncf.b_achieved,
            d.margins.gm_db,
            d.margins.pm_deg,
            paper.0,
            paper.1,
            paper.2
        ));
    }
    s.push_str(
        "\nLinear step response of η (unit command, 2-DOF state command), Table 1's criteria:\n\n",
    );
    s.push_str(&format!("| point | settling s (±5 %) | overshoot % | undershoot % | final | steady-state error % (DC) | max error % after {} s |\n|---|---|---|---|---|---|---|\n", cfg.tail_from_s));
    for d in designs {
        s.push_str(&format!(
            "| {} | {:.3} | {:.1} | {:.1} | {:.4} | {:.2e} | {:.2} |\n",
            d.weights.name,
            d.step.settling_s,
            d.step.overshoot_pct,
            d.step.undershoot_pct,
            d.step.final_value,
            d.step.steady_state_err_pct,
            d.step.tail_err_pct
        ));
    }
    s
}
