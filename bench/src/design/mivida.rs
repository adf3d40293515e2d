//! `bench design mivida --frf FRF.json`: the data-driven LPV controller of
//! the MIVIDA paper (sections III, IV-A; issue 4) from identified FRF data:
//! the no-rate baseline (ref. [17]), Algorithm 1 (rate-bounded) and
//! Algorithm 2 (full multiplier, K fixed), each certified on a grid ten times
//! finer than its design grid on the emulator's exact FRF, with frozen-θ
//! closed-loop eigenvalues of the emulator's linearised model.
//! Writes DIR/controller.json (docs/mivida-controller-format.md),
//! DIR/summary.json and DIR/design-report.html.

use std::path::Path;
use std::time::Instant;

use controllers::lpv::sdp::{KktSolver, SolveOptions};
use controllers::lpv::{
    self, algorithm1, algorithm2, certify, grid, Alg1Config, Alg1Result, Alg2Config, Certificate,
    CertifyConfig, Channel, Controller, DesignData, DiscreteStateSpace, Multiplier, Notch,
};
use nalgebra::{Complex, DMatrix};
use plant_emulators::mivida::{self, MividaParams, PlatformModel, SensorModel};
use serde::Deserialize;
use serde_json::{json, Value};

use crate::BenchError;

/// The built-in configuration.
pub const DEFAULT_CONFIG: &str = include_str!("../../../designs/mivida.toml");

/// designs/mivida.toml.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MividaDesignConfig {
    /// Scenario whose `[emulator]` gives the certificate's exact model.
    pub scenario: String,
    /// Use P1 (p1.json beside the FRF file).
    pub use_p1: bool,
    /// β of eq. (10).
    pub beta: f64,
    /// ρ̄, Hz.
    pub rho_bar_hz: f64,
    /// Order n.
    pub order: usize,
    /// ζ, Hz per sample.
    pub zeta_hz: f64,
    /// η₀, Hz: the smallest η that counts as a design.
    pub eta0_hz: f64,
    /// W, dB.
    pub w_db: f64,
    /// g_min (scaled units).
    pub g_min: f64,
    /// Algorithm 1's iterations at most.
    pub max_iter: usize,
    /// Relative η growth that stops Algorithm 1.
    pub eps_rel: f64,
    /// Linear base grid points.
    pub n_base: usize,
    /// Packed band round ρ̄: half-width, Hz.
    pub notch_span_hz: f64,
    /// Its spacing, Hz.
    pub notch_step_hz: f64,
    /// Modes packed.
    pub max_modes: usize,
    /// Half-width round a mode, Hz.
    pub mode_span_hz: f64,
    /// Spacing round a mode, Hz.
    pub mode_step_hz: f64,
    /// Fine-check factor.
    pub fine_factor: usize,
    /// Violator rounds per iteration.
    pub max_refinements: usize,
    /// Violators per round.
    pub add_per_refinement: usize,
    /// Accepted relative violation.
    pub violation_tol: f64,
    /// Certificate frequencies at least.
    pub n_cert_min: usize,
    /// Certificate band start, Hz.
    pub cert_lo_hz: f64,
    /// Certificate band end, Hz.
    pub cert_hi_hz: f64,
    /// Frozen θ values on the interval.
    pub frozen_count: usize,
    /// Algorithm 2's relative bisection tolerance.
    pub alg2_rel_tol: f64,
    /// Algorithm 2's largest η tried, Hz.
    pub alg2_eta_max_hz: f64,
    /// clarabel's chordal decomposition.
    pub chordal: bool,
    /// Algorithm 1's SDP lifted (per-frequency local X(e^{jω}), Y(e^{jω})
    /// tied to the coefficients by sparse equalities; default) or direct.
    #[serde(default = "default_lifted")]
    pub lifted: bool,
    /// clarabel's KKT solver: "qdldl" (default) or "faer" (needs the
    /// `faer` feature of `controllers`/`bench`).
    #[serde(default = "default_kkt")]
    pub kkt_solver: String,
    /// Output saturation per channel, N.
    pub force_limit_n: f64,
    /// clarabel's tol_feas, tol_gap_abs and tol_gap_rel (its default 1e-8).
    #[serde(default = "default_tol")]
    pub solver_tol: f64,
    /// η_ref of Algorithm 1's first SDP, Hz (τ = η_ref² t, `SolveOptions::eta_ref_hz`);
    /// later iterations use the previous η. 0 (default): unscaled, as before.
    #[serde(default)]
    pub eta_ref_hz: f64,
    /// Run the no-rate baseline beside Algorithm 1, and the first two
    /// certificates beside Algorithm 2, on two threads (they are independent).
    #[serde(default)]
    pub parallel: bool,
    /// Algorithm 1's rate-bounded stability LMI in its exact compact form
    /// (`SolveOptions::compact_rate`). Default false (the 6m-row form).
    #[serde(default)]
    pub compact_rate: bool,
    /// Algorithm 1's series derived from the no-rate series (η² = η₀²/2 − ζ²,
    /// same K: `controllers::lpv::rate_bounded_from_norate`) instead of solved.
    /// Default false (both solved).
    #[serde(default)]
    pub alg1_from_norate: bool,
    /// Every SDP's first attempt with the robust settings (100× static
    /// regularisation), the retry with clarabel's defaults
    /// (`SolveOptions::robust_first`). Default false.
    #[serde(default)]
    pub robust_first: bool,
    /// Algorithm 2's bisection also stops once its bracket is narrower than
    /// this, Hz (0, the default: only `alg2_rel_tol`).
    #[serde(default)]
    pub alg2_tol_hz: f64,
    /// The certificate also bisects the "D scaled" multiplier family
    /// (`controllers::lpv::certify`), which can back a failing Algorithm-1
    /// claim off to a certified η. Default false (the "D fixed" family only).
    #[serde(default)]
    pub cert_scaled_family: bool,
    /// clarabel's tol_ktratio (its default 1e-6, `SolveOptions::tol_ktratio`).
    #[serde(default = "default_ktratio")]
    pub solver_tol_ktratio: f64,
    /// Trust region of Algorithm 1's SDP round K_c, scaled coefficient units
    /// (`SolveOptions::trust_radius`; docs/mivida-design.md). 0 (default): none.
    #[serde(default)]
    pub trust_radius: f64,
    /// Variable scaling of Algorithm 1's SDPs (`SolveOptions::var_scale`; not
    /// Algorithm 2's): the coefficients and the lifted locals are solved for
    /// in units of this. 0 (default): none.
    #[serde(default)]
    pub var_scale: f64,
}

fn default_tol() -> f64 {
    1e-8
}

fn default_ktratio() -> f64 {
    1e-6
}

fn default_lifted() -> bool {
    true
}

fn default_kkt() -> String {
    "qdldl".into()
}

fn cfg_err(origin: &str, field: &str, msg: String) -> BenchError {
    BenchError::Config(format!("{origin}: field {field}: {msg}"))
}

impl MividaDesignConfig {
    /// Parse and check; errors name the file and the field.
    pub fn parse(text: &str, origin: &str) -> Result<Self, BenchError> {
        let c: MividaDesignConfig =
            toml::from_str(text).map_err(|e| BenchError::Config(format!("{origin}: {e}")))?;
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(cfg_err(origin, name, format!("{v} must be finite and > 0")))
            }
        };
        if !(c.beta > 0.0 && c.beta < 1.0) {
            return Err(cfg_err(
                origin,
                "beta",
                format!("{} must be in (0, 1)", c.beta),
            ));
        }
        for (n, v) in [
            ("rho_bar_hz", c.rho_bar_hz),
            ("zeta_hz", c.zeta_hz),
            ("eta0_hz", c.eta0_hz),
            ("g_min", c.g_min),
            ("eps_rel", c.eps_rel),
            ("notch_span_hz", c.notch_span_hz),
            ("notch_step_hz", c.notch_step_hz),
            ("mode_span_hz", c.mode_span_hz),
            ("mode_step_hz", c.mode_step_hz),
            ("violation_tol", c.violation_tol),
            ("cert_lo_hz", c.cert_lo_hz),
            ("cert_hi_hz", c.cert_hi_hz),
            ("alg2_rel_tol", c.alg2_rel_tol),
            ("alg2_eta_max_hz", c.alg2_eta_max_hz),
            ("force_limit_n", c.force_limit_n),
            ("solver_tol", c.solver_tol),
            ("solver_tol_ktratio", c.solver_tol_ktratio),
        ] {
            pos(n, v)?;
        }
        if !(c.alg2_tol_hz.is_finite() && c.alg2_tol_hz >= 0.0) {
            return Err(cfg_err(
                origin,
                "alg2_tol_hz",
                format!("{} must be finite and ≥ 0", c.alg2_tol_hz),
            ));
        }
        for (name, v) in [("trust_radius", c.trust_radius), ("var_scale", c.var_scale)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(cfg_err(origin, name, format!("{v} must be finite and ≥ 0")));
            }
        }
        if !(c.eta_ref_hz.is_finite() && c.eta_ref_hz >= 0.0) {
            return Err(cfg_err(
                origin,
                "eta_ref_hz",
                format!("{} must be finite and ≥ 0", c.eta_ref_hz),
            ));
        }
        if !c.w_db.is_finite() {
            return Err(cfg_err(origin, "w_db", "must be finite".into()));
        }
        if c.order == 0 || c.order > 60 {
            return Err(cfg_err(
                origin,
                "order",
                format!("{} must be in 1..=60", c.order),
            ));
        }
        if c.n_base < 2 * c.order + 1 {
            return Err(cfg_err(
                origin,
                "n_base",
                format!("{} < 2·order + 1 = {}", c.n_base, 2 * c.order + 1),
            ));
        }
        if c.max_iter == 0 || c.fine_factor < 2 || c.frozen_count < 2 {
            return Err(cfg_err(
                origin,
                "max_iter/fine_factor/frozen_count",
                "max_iter ≥ 1, fine_factor ≥ 2, frozen_count ≥ 2".into(),
            ));
        }
        match c.kkt_solver.as_str() {
            "qdldl" => {}
            "faer" if KktSolver::FAER_BUILT => {}
            "faer" => {
                return Err(cfg_err(
                    origin,
                    "kkt_solver",
                    "\"faer\" needs bench built with --features faer".into(),
                ))
            }
            o => {
                return Err(cfg_err(
                    origin,
                    "kkt_solver",
                    format!("{o:?}: expected \"qdldl\" or \"faer\""),
                ))
            }
        }
        if c.cert_hi_hz <= c.cert_lo_hz {
            return Err(cfg_err(
                origin,
                "cert_hi_hz",
                "must exceed cert_lo_hz".into(),
            ));
        }
        Ok(c)
    }

    fn alg1(&self, channel: Channel) -> Alg1Config {
        Alg1Config {
            order: self.order,
            channel,
            w: 10f64.powf(self.w_db / 20.0),
            g_min: self.g_min,
            max_iter: self.max_iter,
            eps_rel: self.eps_rel,
            grid: grid::GridConfig {
                n_base: self.n_base,
                notch_span_hz: self.notch_span_hz,
                notch_step_hz: self.notch_step_hz,
                max_modes: self.max_modes,
                mode_span_hz: self.mode_span_hz,
                mode_step_hz: self.mode_step_hz,
            },
            fine_factor: self.fine_factor,
            max_refinements: self.max_refinements,
            add_per_refinement: self.add_per_refinement,
            violation_tol: self.violation_tol,
            solve: self.solve(),
        }
    }

    fn solve(&self) -> SolveOptions {
        SolveOptions {
            chordal: self.chordal,
            lifted: self.lifted,
            kkt: if self.kkt_solver == "faer" {
                KktSolver::Faer
            } else {
                KktSolver::Qdldl
            },
            tol_feas: self.solver_tol,
            tol_gap: self.solver_tol,
            eta_ref_hz: self.eta_ref_hz,
            compact_rate: self.compact_rate,
            robust_first: self.robust_first,
            tol_ktratio: self.solver_tol_ktratio,
            trust_radius: self.trust_radius,
            var_scale: self.var_scale,
            ..SolveOptions::default()
        }
    }
}

const FORCES: [&str; 3] = ["force_x_n", "force_y_n", "force_z_n"];
const ACCELS: [&str; 3] = ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"];
const CMDS: [&str; 3] = ["force_x_cmd_n", "force_y_cmd_n", "force_z_cmd_n"];

/// P2 (and P1) from the FRF files, in the model's channel order.
pub fn load_data(frf_path: &Path, use_p1: bool) -> Result<(DesignData, String), BenchError> {
    let file = frf_path.display().to_string();
    let p2f =
        calibration::frf_file::load(frf_path).map_err(|e| BenchError::Config(format!("{e}")))?;
    let pos = |list: &[calibration::frf::Channel], name: &str, field: &str| {
        list.iter()
            .position(|c| c.name == name)
            .ok_or_else(|| BenchError::Config(format!("{file}: field {field}: no channel {name}")))
    };
    let rows: Vec<usize> = ACCELS
        .iter()
        .map(|n| pos(&p2f.outputs, n, "outputs"))
        .collect::<Result<_, _>>()?;
    let cols: Vec<usize> = FORCES
        .iter()
        .map(|n| pos(&p2f.inputs, n, "inputs"))
        .collect::<Result<_, _>>()?;
    let nf = p2f.frequencies_hz.len();
    let p2: Vec<lpv::CMat> = (0..nf)
        .map(|f| DMatrix::from_fn(3, 3, |i, j| p2f.at(f, rows[i], cols[j])))
        .collect();
    let mut p1 = Vec::new();
    let mut note = format!("P2 from {file} ({nf} lines)");
    if use_p1 {
        let p1_path = frf_path.with_file_name("p1.json");
        if p1_path.exists() {
            let f1 = calibration::frf_file::load(&p1_path)
                .map_err(|e| BenchError::Config(format!("{e}")))?;
            let f1file = p1_path.display().to_string();
            if f1.frequencies_hz.len() < 2 {
                return Err(BenchError::Config(format!(
                    "{f1file}: field frequencies_hz: fewer than 2 lines"
                )));
            }
            let r1: Vec<usize> = ACCELS
                .iter()
                .map(|n| {
                    f1.outputs.iter().position(|c| c.name == *n).ok_or_else(|| {
                        BenchError::Config(format!("{f1file}: field outputs: no channel {n}"))
                    })
                })
                .collect::<Result<_, _>>()?;
            let nd = f1.n_inputs();
            // P1 onto P2's grid: linear inside P1's band (delay phase taken
            // out), held at the nearest edge outside it (conservative for a
            // disturbance path that falls off with frequency).
            let g1 = &f1.frequencies_hz;
            let raw: Vec<lpv::CMat> = (0..g1.len())
                .map(|f| DMatrix::from_fn(3, nd, |i, j| f1.at(f, r1[i], j)))
                .collect();
            let ts = 1.0 / p2f.sample_rate_hz;
            p1 = p2f
                .frequencies_hz
                .iter()
                .map(|&f| {
                    let fc = f.clamp(g1[0], g1[g1.len() - 1]);
                    let k = g1.partition_point(|&x| x <= fc).clamp(1, g1.len() - 1);
                    let a = ((fc - g1[k - 1]) / (g1[k] - g1[k - 1])).clamp(0.0, 1.0);
                    let ph = |x: f64| Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * x * ts);
                    (&raw[k - 1] * (ph(g1[k - 1]) * (1.0 - a)) + &raw[k] * (ph(g1[k]) * a))
                        * ph(-fc)
                })
                .collect();
            note.push_str(&format!(
                ", P1 from {f1file} ({} lines, {}–{} Hz, held outside)",
                g1.len(),
                g1[0],
                g1[g1.len() - 1]
            ));
        } else {
            note.push_str(", no p1.json: performance on the sensitivity");
        }
    }
    let data = DesignData::new(1.0 / p2f.sample_rate_hz, p2f.frequencies_hz.clone(), p2, p1)
        .map_err(|e| BenchError::Config(format!("{file}: {e}")))?;
    Ok((data, note))
}

/// The emulator's exact model: discrete P2 (ZOH + one cycle of bus delay) and
/// the exact FRFs on any grid.
pub struct ExactPlant {
    /// Parameters of the scenario's [emulator].
    pub params: MividaParams,
    /// Cycle, s.
    pub cycle_s: f64,
    /// x⁺ = A x + B u, y = C x (the delay as states).
    pub ss: DiscreteStateSpace,
}

impl ExactPlant {
    /// From the scenario.
    pub fn load(scenario: &str) -> Result<Self, BenchError> {
        let sc =
            crate::scenario::load(scenario).map_err(|e| BenchError::Scenario(e.to_string()))?;
        let params: MividaParams =
            crate::graph::parse_table(&sc, "emulator", &sc.scenario.emulator)?;
        Self::from_params(params, 1.0 / sc.scenario.cycle_hz)
            .map_err(|e| BenchError::Scenario(format!("{}: {e}", sc.origin)))
    }

    /// From the emulator's parameters and the bus cycle (s).
    pub fn from_params(params: MividaParams, cycle_s: f64) -> Result<Self, BenchError> {
        let m = PlatformModel::new(&params)
            .map_err(|e| BenchError::Scenario(format!("[emulator]: {e}")))?;
        let lm = m
            .linearised(SensorModel::Measured)
            .with_allocation(m.allocation_a_per_n());
        // Force inputs are columns 1..4 (column 0: the shaker).
        let b = lm.b.columns(1, 3).into_owned();
        let d = lm.d.columns(1, 3).into_owned();
        let n = lm.a.nrows();
        let mut aug = DMatrix::<f64>::zeros(n + 3, n + 3);
        aug.view_mut((0, 0), (n, n)).copy_from(&(&lm.a * cycle_s));
        aug.view_mut((0, n), (n, 3)).copy_from(&(&b * cycle_s));
        let e = aug.exp();
        let phi = e.view((0, 0), (n, n)).into_owned();
        let gam = e.view((0, n), (n, 3)).into_owned();
        // States [x; u_d], u_d(k) = u(k−1): x⁺ = Φx + Γu_d, y = Cx + D u_d.
        let mut a = DMatrix::zeros(n + 3, n + 3);
        a.view_mut((0, 0), (n, n)).copy_from(&phi);
        a.view_mut((0, n), (n, 3)).copy_from(&gam);
        let mut bb = DMatrix::zeros(n + 3, 3);
        bb.view_mut((n, 0), (3, 3))
            .copy_from(&DMatrix::identity(3, 3));
        let mut c = DMatrix::zeros(3, n + 3);
        c.view_mut((0, 0), (3, n)).copy_from(&lm.c);
        c.view_mut((0, n), (3, 3)).copy_from(&d);
        Ok(ExactPlant {
            params,
            cycle_s,
            ss: DiscreteStateSpace { a, b: bb, c },
        })
    }

    /// Exact P2 and commanded P1 on `freqs_hz`.
    pub fn frf(&self, freqs_hz: &[f64]) -> Result<(Vec<lpv::CMat>, Vec<lpv::CMat>), BenchError> {
        let t = mivida::true_frf(&self.params, freqs_hz, self.cycle_s, self.cycle_s)
            .map_err(|e| BenchError::Scenario(format!("[emulator]: {e}")))?;
        Ok((t.p2, t.p1_commanded))
    }
}

/// One certified design.
pub struct Certified {
    /// Which (no-rate / alg1 / alg2).
    pub name: &'static str,
    /// The certificate.
    pub cert: Certificate,
    /// Grid it was checked on, Hz.
    pub grid_hz: Vec<f64>,
    /// The data-only check beside the eigenvalues: the generalised Nyquist
    /// count from the identified FRF at the same frozen θ (Err: refused, why).
    pub nyquist: Result<Vec<lpv::NyquistCount>, String>,
}

/// Algorithm 2's η (Hz), its multiplier and its bisection steps (η, feasible, margin).
pub type Alg2Outcome = (f64, Multiplier, Vec<(f64, bool, f64)>);

/// Everything a run produced.
pub struct MividaDesign {
    /// The no-rate baseline.
    pub norate: Alg1Result,
    /// Algorithm 1.
    pub alg1: Alg1Result,
    /// Algorithm 2's η, Hz, and its multiplier.
    pub alg2: Option<Alg2Outcome>,
    /// Certificates: no-rate, Algorithm 1, Algorithm 2.
    pub certs: Vec<Certified>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Peak resident memory, MB.
    pub peak_rss_mb: f64,
    /// summary.json.
    pub summary: Value,
}

/// User + system CPU time of this process so far (all threads), s: on a
/// machine shared with other jobs the wall time says little about the design.
pub fn cpu_s() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    if r == 0 {
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(ru.ru_utime) + tv(ru.ru_stime)
    } else {
        f64::NAN
    }
}

/// Peak resident set size of this process, MB (getrusage ru_maxrss, kB on Linux).
pub fn peak_rss_mb() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    if r == 0 {
        ru.ru_maxrss as f64 / 1024.0
    } else {
        f64::NAN
    }
}

fn cert_grid(cfg: &MividaDesignConfig, design_grid: &[f64]) -> Vec<f64> {
    let mut g = grid::refine(design_grid, cfg.fine_factor, cfg.cert_lo_hz, cfg.cert_hi_hz);
    let n = cfg.n_cert_min.max(2);
    g.extend(
        (0..n).map(|i| {
            cfg.cert_lo_hz + (cfg.cert_hi_hz - cfg.cert_lo_hz) * i as f64 / (n - 1) as f64
        }),
    );
    grid::tidy(g, cfg.cert_lo_hz, cfg.cert_hi_hz)
}

#[allow(clippy::too_many_arguments)]
fn run_cert(
    name: &'static str,
    cfg: &MividaDesignConfig,
    notch: &Notch,
    plant: &ExactPlant,
    data: &DesignData,
    k: &Controller,
    mult: &Multiplier,
    channel: Channel,
    design_grid: &[f64],
) -> Result<Certified, BenchError> {
    let g = cert_grid(cfg, design_grid);
    let (p2, p1) = plant.frf(&g)?;
    let (p1, w) = if data.p1.first().map(|p| p.ncols()) == p1.first().map(|p| p.ncols())
        && cfg.use_p1
        && data.p1[0] != DMatrix::identity(3, 3)
    {
        (p1, 10f64.powf(cfg.w_db / 20.0))
    } else {
        (
            vec![DMatrix::identity(3, 3); g.len()],
            10f64.powf(cfg.w_db / 20.0),
        )
    };
    let cc = CertifyConfig {
        channel,
        w,
        p1_scale: data.p1_scale,
        frozen_count: cfg.frozen_count,
        scaled_family: cfg.cert_scaled_family,
    };
    let cert = certify(notch, &g, &p2, &p1, k, mult, Some(&plant.ss), &cc)
        .map_err(|e| BenchError::Config(format!("certificate ({name}): {e}")))?;
    // The identified FRF (physical units) on the certificate grid inside the
    // data band, frozen θ as the eigenvalue sweep's.
    let (lo, hi) = data.range_hz();
    // … from the data's own edge lines, so that the ends left to close are
    // no wider than a line spacing (NyquistConfig::edge_hold_hz).
    let mut ng: Vec<f64> = vec![lo];
    ng.extend(g.iter().copied().filter(|&f| f > lo && f < hi));
    ng.push(hi);
    let scale = Complex::new(data.p2_scale, 0.0);
    let p_at = |f: f64| data.at(f).p2 * scale;
    let nyquist = lpv::nyquist_sweep(
        notch,
        cert.rho_interval_hz,
        cfg.frozen_count,
        k,
        &p_at,
        &ng,
        &data.nyquist_config(),
    )
    .map_err(|e| e.to_string());
    Ok(Certified {
        name,
        cert,
        grid_hz: g,
        nyquist,
    })
}

/// Run the whole design and write DIR.
pub fn run(
    cfg: &MividaDesignConfig,
    frf_path: &Path,
    out: &Path,
    mut log: impl FnMut(&str),
) -> Result<MividaDesign, BenchError> {
    let t0 = Instant::now();
    std::fs::create_dir_all(out).map_err(|e| BenchError::Io(format!("{}: {e}", out.display())))?;
    let (data, note) = load_data(frf_path, cfg.use_p1)?;
    log(&note);
    let plant = ExactPlant::load(&cfg.scenario)?;
    let notch = Notch {
        beta: cfg.beta,
        rho_bar_hz: cfg.rho_bar_hz,
        ts_s: data.ts_s,
    };
    let dz = |e: lpv::LpvError| BenchError::Config(format!("design: {e}"));
    let ch = Channel::RateBounded {
        zeta_hz: cfg.zeta_hz,
    };
    let (cfg_nr, cfg_a1) = (cfg.alg1(Channel::NoRate), cfg.alg1(ch));
    let (norate, alg1) = if cfg.alg1_from_norate {
        log(
            "no-rate baseline (ref. [17]); Algorithm 1 derived from it (η² = η₀²/2 − ζ², same K) …",
        );
        let norate =
            algorithm1(&data, &notch, &cfg_nr, Some(&plant.ss), None, &mut log).map_err(dz)?;
        let alg1 = lpv::rate_bounded_from_norate(&norate, cfg.zeta_hz).map_err(dz)?;
        (norate, alg1)
    } else if cfg.parallel {
        log("no-rate baseline (ref. [17]) and Algorithm 1 (rate-bounded), on two threads …");
        let (data, notch, ss) = (&data, &notch, &plant.ss);
        let (rn, ra) = std::thread::scope(|sc| {
            let (tx, rx) = std::sync::mpsc::channel::<String>();
            let tx2 = tx.clone();
            let hn = sc.spawn(move || {
                algorithm1(data, notch, &cfg_nr, Some(ss), None, |m| {
                    let _ = tx.send(format!("[no-rate] {m}"));
                })
            });
            let ha = sc.spawn(move || {
                algorithm1(data, notch, &cfg_a1, Some(ss), None, |m| {
                    let _ = tx2.send(format!("[alg1] {m}"));
                })
            });
            for m in rx {
                log(&m);
            }
            (hn.join(), ha.join())
        });
        let joined = |r: std::thread::Result<Result<Alg1Result, lpv::LpvError>>| match r {
            Ok(v) => v.map_err(dz),
            Err(_) => Err(BenchError::Config(
                "design: a design thread panicked".into(),
            )),
        };
        (joined(rn)?, joined(ra)?)
    } else {
        log("no-rate baseline (ref. [17]) …");
        let norate =
            algorithm1(&data, &notch, &cfg_nr, Some(&plant.ss), None, &mut log).map_err(dz)?;
        log("Algorithm 1 (rate-bounded) …");
        let alg1 =
            algorithm1(&data, &notch, &cfg_a1, Some(&plant.ss), None, &mut log).map_err(dz)?;
        (norate, alg1)
    };
    log(&format!(
        "no-rate: η = {:.3} Hz ({})",
        norate.eta_hz, norate.stop_reason
    ));
    log(&format!(
        "Algorithm 1: η = {:.3} Hz ({})",
        alg1.eta_hz, alg1.stop_reason
    ));
    if alg1.eta_hz < cfg.eta0_hz {
        return Err(BenchError::Config(format!(
            "design: Algorithm 1's η = {} Hz < eta0_hz",
            alg1.eta_hz
        )));
    }
    let first_certs = || -> Result<Vec<Certified>, BenchError> {
        Ok(vec![
            run_cert(
                "norate",
                cfg,
                &notch,
                &plant,
                &data,
                &norate.k,
                &Multiplier::alg1(3, norate.eta_hz, Channel::NoRate),
                Channel::NoRate,
                &norate.grid_hz,
            )?,
            run_cert(
                "alg1",
                cfg,
                &notch,
                &plant,
                &data,
                &alg1.k,
                &Multiplier::alg1(3, alg1.eta_hz, ch),
                ch,
                &alg1.grid_hz,
            )?,
        ])
    };
    let alg2_part = |log: &mut dyn FnMut(&str)| -> Result<_, BenchError> {
        log("Algorithm 2 (full multiplier, K fixed) …");
        let pts = data.points(&alg1.grid_hz);
        let omegas: Vec<f64> = pts.iter().map(|p| p.omega).collect();
        let p2s: Vec<lpv::CMat> = pts.iter().map(|p| p.p2.clone()).collect();
        let a2cfg = Alg2Config {
            channel: ch,
            rel_tol: cfg.alg2_rel_tol,
            tol_hz: cfg.alg2_tol_hz,
            eta_max_hz: cfg.alg2_eta_max_hz,
            min_margin: 1e-7,
            solve: cfg.solve(),
        };
        Ok(
            match algorithm2(
                &notch,
                &omegas,
                &p2s,
                &alg1.k_scaled,
                alg1.eta_hz,
                &a2cfg,
                &mut *log,
            ) {
                Ok(r) => {
                    log(&format!("Algorithm 2: η = {:.3} Hz", r.eta_hz));
                    let c = run_cert(
                        "alg2",
                        cfg,
                        &notch,
                        &plant,
                        &data,
                        &alg1.k,
                        &r.multiplier,
                        ch,
                        &alg1.grid_hz,
                    )?;
                    Some(((r.eta_hz, r.multiplier, r.steps), c))
                }
                Err(e) => {
                    log(&format!("Algorithm 2 failed: {e}"));
                    None
                }
            },
        )
    };
    let (first, second) = if cfg.parallel {
        std::thread::scope(|sc| {
            let h = sc.spawn(first_certs);
            let second = alg2_part(&mut log);
            let first = match h.join() {
                Ok(v) => v,
                Err(_) => Err(BenchError::Config(
                    "design: the certificate thread panicked".into(),
                )),
            };
            (first, second)
        })
    } else {
        let first = first_certs();
        (first, alg2_part(&mut log))
    };
    let mut certs = first?;
    let alg2 = match second? {
        Some((a, c)) => {
            certs.push(c);
            Some(a)
        }
        None => None,
    };
    for c in &certs {
        log(&format!(
            "certificate {}: {} freqs, η claimed {:.3} (IQC margin there {:.2e}) certified {:.3} Hz ({}) → [{:.2}, {:.2}] Hz, IQC margin {:.2e}, perf margin {:.3}, frozen worst radius {:.5}: {}",
            c.name,
            c.cert.n_freqs,
            c.cert.eta_claimed_hz,
            c.cert.iqc_margin_claimed,
            c.cert.eta_certified_hz,
            c.cert.family,
            c.cert.rho_interval_hz[0],
            c.cert.rho_interval_hz[1],
            c.cert.iqc_margin,
            c.cert.perf_margin,
            c.cert.frozen.as_ref().map(|f| f.worst_radius).unwrap_or(f64::NAN),
            if c.cert.ok { "ok" } else { "FAILED" }
        ));
        log(&format!("certificate {}: {}", c.name, nyquist_text(c)));
    }
    let final_cert = certs.iter().rev().find(|c| {
        c.name != "norate"
            && c.cert.frozen.as_ref().is_some_and(|f| f.stable)
            && c.cert.iqc_margin > 0.0
    });
    let wall_s = t0.elapsed().as_secs_f64();
    let peak = peak_rss_mb();
    let interval = |name: &str| {
        certs
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.cert.rho_interval_hz)
    };
    // certificate_ok: every rate-bounded interval reported (Algorithm 1's,
    // Algorithm 2's) is certified as reported: IQC (2) at the certified η
    // (backed off from the claim where needed), performance, frozen θ.
    // The no-rate baseline's own verdict is `certificate_norate_ok`.
    let cert_ok = final_cert.is_some_and(|c| c.cert.ok)
        && certs
            .iter()
            .filter(|c| c.name != "norate")
            .all(|c| c.cert.ok);
    let fc = final_cert.map(|c| &c.cert);
    let summary = json!({
        "schema": "hilbench.mivida_design.v1",
        "frf": frf_path.display().to_string(),
        "order": cfg.order,
        "sdp": {"lifted": cfg.lifted, "kkt_solver": cfg.kkt_solver, "chordal": cfg.chordal,
            "robust_first": cfg.robust_first, "alg1_from_norate": cfg.alg1_from_norate,
            "solver_tol_ktratio": cfg.solver_tol_ktratio, "trust_radius": cfg.trust_radius,
            "var_scale": cfg.var_scale},
        "metrics": {
            "eta_norate": norate.eta_hz,
            "eta_alg1": alg1.eta_hz,
            "eta_alg2": alg2.as_ref().map(|a| a.0),
            "rho_interval_norate_hz": interval("norate"),
            "rho_interval_alg1_hz": interval("alg1"),
            "rho_interval_alg2_hz": interval("alg2"),
            "certificate_ok": cert_ok,
            "certificate_final": final_cert.map(|c| c.name),
            "certificate_norate_ok": certs.iter().find(|c| c.name == "norate").map(|c| c.cert.ok),
            "certificate_iqc_margin": fc.map(|c| c.iqc_margin),
            "certificate_perf_margin": fc.map(|c| c.perf_margin),
            "certificate_frozen_worst_radius": fc.and_then(|c| c.frozen.as_ref().map(|f| f.worst_radius)),
            "certificate_n_freqs": fc.map(|c| c.n_freqs),
            "wall_s": wall_s,
            "cpu_s": cpu_s(),
            "peak_rss_mb": peak,
        },
        "certificates": certs.iter().map(|c| json!({
            "name": c.name,
            "n_freqs": c.cert.n_freqs,
            "eta_claimed_hz": c.cert.eta_claimed_hz,
            "eta_certified_hz": c.cert.eta_certified_hz,
            "rho_interval_hz": c.cert.rho_interval_hz,
            "iqc_margin": c.cert.iqc_margin,
            "iqc_margin_claimed": c.cert.iqc_margin_claimed,
            "multiplier_family": c.cert.family,
            "iqc_worst_f_hz": c.cert.iqc_worst_f_hz,
            "perf_margin": c.cert.perf_margin,
            "perf_worst_f_hz": c.cert.perf_worst_f_hz,
            "frozen_worst_radius": c.cert.frozen.as_ref().map(|f| f.worst_radius),
            "nyquist_stable": c.nyquist.as_ref().ok().map(|v| v.iter().all(|n| n.stable())),
            "nyquist_counts": c.nyquist.as_ref().ok().map(|v| v.iter().map(|n| json!({
                "rho_hz": n.rho_hz, "winding": n.winding, "open_loop_unstable": n.open_loop_unstable,
                "closed_loop_unstable": n.closed_loop_unstable, "n_evaluated": n.n_evaluated,
                "edge_gain": n.edge_gain, "edge_held": n.edge_held})).collect::<Vec<_>>()),
            "nyquist_refused": c.nyquist.as_ref().err(),
            "ok": c.cert.ok,
        })).collect::<Vec<_>>(),
        "iterations": {
            "norate": iters_json(&norate),
            "alg1": iters_json(&alg1),
            "alg2_steps": alg2.as_ref().map(|a| a.2.iter().map(|s| json!([s.0, s.1, s.2])).collect::<Vec<_>>()),
        },
        "p2_scale": data.p2_scale,
        "p1_scale": data.p1_scale,
        "paper": {"rho_interval_norate_hz": [44.0, 76.0], "rho_interval_alg1_hz": [54.0, 66.0], "rho_interval_alg2_hz": [16.0, 104.0]},
    });
    let controller = controller_json(
        cfg,
        &alg1,
        fc.map(|c| c.rho_interval_hz)
            .unwrap_or([cfg.rho_bar_hz, cfg.rho_bar_hz]),
        &summary,
        frf_path,
        &data,
    );
    write(
        out,
        "controller.json",
        &serde_json::to_string_pretty(&controller).unwrap_or_default(),
    )?;
    write(
        out,
        "summary.json",
        &serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    let design = MividaDesign {
        norate,
        alg1,
        alg2,
        certs,
        wall_s,
        peak_rss_mb: peak,
        summary,
    };
    let html = super::mivida_report::html(cfg, &notch, &plant, &data, &design)?;
    write(out, "design-report.html", &html)?;
    Ok(design)
}

/// One line on the Nyquist sweep of a certificate, for the log and the report.
pub fn nyquist_text(c: &Certified) -> String {
    match &c.nyquist {
        Ok(v) => {
            let bad: Vec<String> = v
                .iter()
                .filter(|n| !n.stable())
                .map(|n| format!("ρ {:.2} Hz: Z = {}", n.rho_hz, n.closed_loop_unstable))
                .collect();
            let p = v.first().map(|n| n.open_loop_unstable).unwrap_or(0);
            let evals = v.iter().map(|n| n.n_evaluated).max().unwrap_or(0);
            if bad.is_empty() {
                format!(
                    "Nyquist count on the identified FRF: all {} frozen θ stable (W = P_ol = {p} unstable open-loop poles of K; ≤ {evals} frequencies with refinement)",
                    v.len()
                )
            } else {
                format!(
                    "Nyquist count on the identified FRF: UNSTABLE at {} of {} frozen θ ({})",
                    bad.len(),
                    v.len(),
                    bad.join(", ")
                )
            }
        }
        Err(e) => format!("Nyquist count refused: {e}"),
    }
}

fn iters_json(r: &Alg1Result) -> Value {
    json!(r
        .iterations
        .iter()
        .map(|i| json!({"eta_hz": i.eta_hz, "status": i.status, "grid": i.grid_len, "solve_s": i.solve_s,
            "refinements": i.refinements, "fine_stab_violation": i.fine_stab_violation,
            "fine_perf_violation": i.fine_perf_violation, "radius_theta_bar": i.radius_at_theta_bar,
            "nyquist_unstable_theta_bar": i.nyquist_unstable.as_ref().ok(),
            "nyquist_refused": i.nyquist_unstable.as_ref().err()}))
        .collect::<Vec<_>>())
}

fn mats(v: &[DMatrix<f64>]) -> Value {
    json!(v
        .iter()
        .map(|m| (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect::<Vec<_>>())
            .collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

fn controller_json(
    cfg: &MividaDesignConfig,
    a1: &Alg1Result,
    interval: [f64; 2],
    summary: &Value,
    frf: &Path,
    data: &DesignData,
) -> Value {
    json!({
        "schema": "hilbench.mivida_lpv.v1",
        "ts_s": data.ts_s,
        "inputs": ACCELS,
        "outputs": CMDS,
        "order": cfg.order,
        "x": mats(&a1.k.x),
        "y": mats(&a1.k.y),
        "beta": cfg.beta,
        "rho_bar_hz": cfg.rho_bar_hz,
        "n_position": "output",
        "rho_interval_hz": interval,
        "rate_bound_hz": cfg.zeta_hz,
        "force_limit_n": cfg.force_limit_n,
        "design": {
            "algorithm": "Algorithm 1 (rate-bounded, multiplier (16)); interval from the best certified multiplier",
            "frf": frf.display().to_string(),
            "metrics": summary["metrics"].clone(),
            "grid_len": a1.grid_hz.len(),
            "k_pole_max_modulus": a1.k.pole_moduli().into_iter().fold(0.0f64, f64::max),
            "note": "K may be unstable on its own: never run it open loop",
        },
    })
}

fn write(out: &Path, name: &str, text: &str) -> Result<(), BenchError> {
    std::fs::write(out.join(name), text)
        .map_err(|e| BenchError::Io(format!("{}: {e}", out.join(name).display())))
}

/// |S(e^{jω}, θ)| largest singular value, S = (I + P2 N(θ) K)⁻¹, physical units.
pub fn sens_sigma(notch: &Notch, omega: f64, p2: &lpv::CMat, k: &Controller, theta: f64) -> f64 {
    let nb = notch.n_at(omega, theta);
    match k.k_at(omega) {
        Some(kk) => match (DMatrix::identity(3, 3) + p2 * kk * nb).try_inverse() {
            Some(s) => s.singular_values().iter().fold(0.0f64, |a, &b| a.max(b)),
            None => f64::INFINITY,
        },
        None => f64::NAN,
    }
}

/// The complex unit, for the report.
pub fn unit() -> Complex<f64> {
    Complex::new(1.0, 0.0)
}
