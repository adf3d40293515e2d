//! The MIVIDA LPV experiments over the bus (MIVIDA paper, section IV-C,
//! Table I, Figs. 8–9): `bench run mivida-fixed|mivida-sweep|mivida-fast
//! --controller DIR/controller.json [--rho-hz F]`.
//!
//! Each experiment compares the payload accelerations in open and in closed
//! loop under the same shaker profile, per axis, as
//! `attenuation = 20 log10(rms_open / rms_closed)` dB (rms about the window's
//! mean), on steady-state windows. The scenario's `[experiment]` table says how:
//!
//! - `reference = "same_run"`: one run; the law's start-up open loop
//!   (`open_loop_s`) is the reference: `open_window_s` against `closed_window_s`
//!   (a constant shaker frequency: `mivida-fixed`). Works with `--side controller`
//!   (the kernel-vcan guest).
//! - `reference = "open_loop_run"`: first an open-loop run of the same scenario
//!   (same seed, same shaker profile, zero force) into DIR/open-loop/, then the
//!   closed loop into DIR; every step of the shaker profile is compared on
//!   [t_step + `settle_s`, t_next) (`mivida-sweep`, `mivida-fast`).
//!
//! summary.json gets the metrics of kind `experiment` (`signal` names the
//! figure: `attenuation_db.x`, `step_attenuation_db.y@60`, `stable`,
//! `rho_hat_error_hz.rms`, `rho_raw_error_hz.max`, `lpv_tet_p99_us`, …) beside
//! the run's own, and a `mivida_lpv` object with the whole table; DIR/report.html
//! has the plots and the table beside the paper's Table I.

use crate::run::{FaultOptions, RunOptions, Side};
use crate::runner::CycleSample;
use crate::scenario::{self, LoadedScenario};
use crate::summary::{junit_xml, MetricResult, Summary};
use crate::BenchError;
use controllers::lpv::controller_file::LpvControllerFile;
use controllers::lpv::mivida_lpv::{LpvTrace, MividaLpvController, MividaLpvParams, Mode};
use plant_emulators::mivida::{MividaParams, Shaker};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The paper's Table I (attenuation on the MIVIDA hardware, dB): ρ (Hz), x, y, z.
pub const PAPER_TABLE_I_DB: [(f64, [f64; 3]); 7] = [
    (35.0, [15.56, -2.50, -4.81]),
    (40.0, [21.06, 10.34, 1.13]),
    (50.0, [22.47, 32.80, 27.01]),
    (60.0, [17.42, 25.23, 25.57]),
    (70.0, [21.09, 8.62, 22.12]),
    (80.0, [17.71, 9.51, 18.89]),
    (85.0, [14.28, 2.99, 23.21]),
];

/// The axis names of the three inputs, in the report and the metric names.
pub const AXES: [&str; 3] = ["x", "y", "z"];

/// What the attenuation is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// The start-up open loop of the same run.
    SameRun,
    /// A separate open-loop run of the same scenario.
    OpenLoopRun,
}

/// The scenario's `[experiment]` table.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// `"mivida_lpv"`.
    pub kind: String,
    /// Open-loop reference.
    pub reference: Reference,
    /// `same_run`: open-loop window [from, to), s (before the loop closes).
    #[serde(default)]
    pub open_window_s: Option<[f64; 2]>,
    /// `same_run`: closed-loop window [from, to), s.
    #[serde(default)]
    pub closed_window_s: Option<[f64; 2]>,
    /// `open_loop_run`: settling time after each frequency step, s.
    #[serde(default)]
    pub settle_s: f64,
    /// `stable` holds while the closed loop's peak |a| stays below this many
    /// times the open loop's, per axis.
    pub stable_max_peak_ratio: f64,
    /// … and at most this fraction of the closed-loop cycles had a clamped channel.
    pub stable_max_clamped_fraction: f64,
}

/// Options of one experiment (`bench run SCENARIO --controller FILE [--rho-hz F]`).
#[derive(Debug, Clone)]
pub struct LpvRunOptions {
    /// The run (scenario, bus, duration, output directory, side).
    pub run: RunOptions,
    /// Faults and seed.
    pub faults: FaultOptions,
    /// The designed controller (overrides `[controller.params] controller_file`).
    pub controller: Option<PathBuf>,
    /// Constant shaker frequency instead of the scenario's profile, Hz.
    pub rho_hz: Option<f64>,
}

/// One analysed window (a frequency step, or the fixed case's one window).
#[derive(Debug, Clone, Serialize)]
pub struct StepResult {
    /// True shaker frequency, Hz.
    pub rho_hz: f64,
    /// Closed-loop window [from, to), s.
    pub window_s: [f64; 2],
    /// Open-loop rms per axis (about the mean), m/s².
    pub rms_open_mps2: [f64; 3],
    /// Closed-loop rms per axis, m/s².
    pub rms_closed_mps2: [f64; 3],
    /// 20 log10(rms_open/rms_closed) per axis, dB.
    pub attenuation_db: [f64; 3],
    /// Scheduled ρ̂ − ρ in the window: rms, Hz.
    pub rho_hat_error_rms_hz: f64,
    /// The paper's Table I row at this frequency, if it has one (dB).
    pub paper_db: Option<[f64; 3]>,
}

/// The experiment's outcome (summary.json's `mivida_lpv`).
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentResult {
    /// The controller file used.
    pub controller: String,
    /// Its certified interval, Hz.
    pub rho_interval_hz: [f64; 2],
    /// Its rate bound ζ, Hz per sample.
    pub rate_bound_hz: f64,
    /// Reference kind.
    pub reference: Reference,
    /// Attenuation over every analysed window together, per axis, dB.
    pub attenuation_db: [f64; 3],
    /// Per step (one for the fixed case).
    pub steps: Vec<StepResult>,
    /// Bounded, no saturation runaway (see [`ExperimentConfig`]).
    pub stable: bool,
    /// Why not, when not.
    pub stable_note: String,
    /// Peak |a| closed / open, per axis.
    pub peak_ratio: [f64; 3],
    /// Fraction of closed-loop cycles with a clamped channel.
    pub clamped_fraction: f64,
    /// Scheduled ρ̂ − ρ over the windows: rms and max |·|, Hz.
    pub rho_hat_error_hz: [f64; 2],
    /// Raw estimate − ρ over the windows: rms and max |·|, Hz.
    pub rho_raw_error_hz: [f64; 2],
    /// The law's figures ([`controllers::Controller::metrics`]).
    pub law: std::collections::BTreeMap<String, f64>,
    /// The open-loop run's directory (`open_loop_run`).
    pub open_loop_dir: Option<String>,
}

fn cfg_err(sc: &LoadedScenario, e: impl std::fmt::Display) -> BenchError {
    BenchError::Scenario(format!("{}: [experiment]: {e}", sc.origin))
}

/// The `[controller.params]` of a `mivida_lpv` scenario.
pub fn params(sc: &LoadedScenario) -> Result<MividaLpvParams, BenchError> {
    crate::graph::parse_table(sc, "controller.params", &sc.scenario.controller.params)
}

/// Load the controller file and check it against the scenario (sample time).
pub fn load_controller_file(
    sc: &LoadedScenario,
    path: &Path,
) -> Result<LpvControllerFile, BenchError> {
    let f = LpvControllerFile::load(path).map_err(|e| BenchError::Config(e.to_string()))?;
    let ts = 1.0 / sc.scenario.cycle_hz;
    if (f.ts_s - ts).abs() > 1e-9 * ts {
        return Err(BenchError::Config(format!(
            "{}: field `ts_s`: {} s, but scenario {} runs at {} Hz ({ts} s)",
            path.display(),
            f.ts_s,
            sc.origin,
            sc.scenario.cycle_hz
        )));
    }
    if f.inputs.len() != 3 {
        return Err(BenchError::Config(format!(
            "{}: field `inputs`: {} channels, the MIVIDA experiments compare three axes",
            path.display(),
            f.inputs.len()
        )));
    }
    Ok(f)
}

/// The controller file's path: `--controller`, else `[controller.params] controller_file`.
pub fn controller_path(
    sc: &LoadedScenario,
    p: &MividaLpvParams,
    given: Option<&Path>,
) -> Result<PathBuf, BenchError> {
    match (given, &p.controller_file) {
        (Some(g), _) => Ok(g.to_path_buf()),
        (None, Some(f)) => Ok(PathBuf::from(f)),
        (None, None) => Err(BenchError::Config(format!(
            "{}: no controller: give --controller DIR/controller.json (`bench design mivida --frf FRF.json --out DIR` writes it) \
             or [controller.params] controller_file",
            sc.origin
        ))),
    }
}

/// Check the file's `outputs` against the command slots of the scenario's
/// drivers. The format document's example names (`force_x_cmd_n`, …) name the
/// PMA driver's `force_x_n`, … slots: such a name is taken for the slot
/// without `_cmd` (a note says so); any other unknown name is an error.
fn resolve_outputs(
    sc: &LoadedScenario,
    f: &mut LpvControllerFile,
    path: &Path,
) -> Result<(), BenchError> {
    let cmds: Vec<&'static str> = crate::graph::drivers(sc)?
        .iter()
        .flat_map(|d| d.command_names().iter().copied())
        .collect();
    for (i, name) in f.outputs.iter_mut().enumerate() {
        if cmds.contains(&name.as_str()) {
            continue;
        }
        let alias = name.replace("_cmd_n", "_n");
        if alias != *name && cmds.contains(&alias.as_str()) {
            eprintln!(
                "note: {}: outputs[{i}] '{name}' is written to the command slot '{alias}'",
                path.display()
            );
            *name = alias;
            continue;
        }
        return Err(BenchError::Config(format!(
            "{}: field `outputs[{i}]`: '{name}' is no command slot of scenario {} (have: {})",
            path.display(),
            sc.origin,
            cmds.join(", ")
        )));
    }
    Ok(())
}

/// Build the law for a scenario (also used by `graph::controller`).
pub fn build_controller(
    sc: &LoadedScenario,
    given: Option<&Path>,
) -> Result<(MividaLpvController, LpvControllerFile, PathBuf), BenchError> {
    let p = params(sc)?;
    let path = controller_path(sc, &p, given)?;
    let mut f = load_controller_file(sc, &path)?;
    resolve_outputs(sc, &mut f, &path)?;
    let c = MividaLpvController::new(&p, &f)
        .map_err(|e| BenchError::Scenario(format!("{}: [controller.params]: {e}", sc.origin)))?;
    Ok((c, f, path))
}

/// The scenario text with the shaker held at `rho_hz` (for `--rho-hz`).
fn with_constant_shaker(sc: &LoadedScenario, rho_hz: f64) -> Result<String, BenchError> {
    if !(rho_hz > 0.0 && rho_hz < 0.5 * sc.scenario.cycle_hz) {
        return Err(BenchError::Config(format!(
            "--rho-hz {rho_hz}: must be in (0, {}) Hz",
            0.5 * sc.scenario.cycle_hz
        )));
    }
    let mut t: toml::Table = toml::from_str(&sc.text)
        .map_err(|e| BenchError::Scenario(format!("{}: {e}", sc.origin)))?;
    let shaker = t
        .get_mut("emulator")
        .and_then(|e| e.as_table_mut())
        .and_then(|e| e.get_mut("shaker"))
        .and_then(|s| s.as_table_mut())
        .ok_or_else(|| {
            BenchError::Scenario(format!(
                "{}: --rho-hz needs an [emulator.shaker] table",
                sc.origin
            ))
        })?;
    let mut prof = toml::Table::new();
    prof.insert("kind".into(), toml::Value::String("constant".into()));
    prof.insert("frequency_hz".into(), toml::Value::Float(rho_hz));
    shaker.insert("profile".into(), toml::Value::Table(prof));
    let desc = format!(
        "{} (shaker held at {rho_hz} Hz by --rho-hz)",
        sc.scenario.description
    );
    t.insert("description".into(), toml::Value::String(desc));
    toml::to_string(&t).map_err(|e| BenchError::Io(format!("scenario with --rho-hz: {e}")))
}

/// Run one experiment end to end; returns the closed-loop run's summary with
/// the experiment's metrics (written to DIR/summary.json and DIR/junit.xml).
pub async fn run(o: LpvRunOptions) -> Result<Summary, BenchError> {
    let sc0 = scenario::load(&o.run.scenario).map_err(|e| BenchError::Scenario(e.to_string()))?;
    if sc0.scenario.controller.kind != "mivida_lpv" {
        return Err(BenchError::Config(format!(
            "{}: --controller/--rho-hz are for the MIVIDA LPV scenarios (controller.kind = \"mivida_lpv\"), this one is '{}'",
            sc0.origin, sc0.scenario.controller.kind
        )));
    }
    let cfg: ExperimentConfig =
        ExperimentConfig::deserialize(toml::Value::Table(sc0.scenario.experiment.clone()))
            .map_err(|e| cfg_err(&sc0, e))?;
    if cfg.kind != "mivida_lpv" {
        return Err(cfg_err(
            &sc0,
            format!("kind '{}': expected \"mivida_lpv\"", cfg.kind),
        ));
    }
    std::fs::create_dir_all(&o.run.out).map_err(|e| {
        BenchError::Io(format!(
            "{}: cannot create output directory: {e}",
            o.run.out.display()
        ))
    })?;
    // The scenario as run (with --rho-hz applied), beside the outputs.
    let text = match o.rho_hz {
        Some(f) => with_constant_shaker(&sc0, f)?,
        None => sc0.text.clone(),
    };
    let eff_path = o.run.out.join("scenario.toml");
    std::fs::write(&eff_path, &text)
        .map_err(|e| BenchError::Io(format!("{}: {e}", eff_path.display())))?;
    let sc = scenario::parse(&text, &eff_path.display().to_string())
        .map_err(|e| BenchError::Scenario(e.to_string()))?;
    let duration_s = o.run.duration_s.unwrap_or(sc.scenario.duration_s);

    // Emulators alone: no law, no analysis.
    if o.run.side == Side::Emulators {
        let mut opts = o.run.clone();
        opts.scenario = eff_path.display().to_string();
        let (s, _, _, _) =
            crate::run::run_with_samples_faulted(opts, None, o.faults.clone()).await?;
        return Ok(s);
    }
    let (law, file, path) = build_controller(&sc, o.controller.as_deref())?;
    let p = params(&sc)?;
    validate(&sc, &cfg, &p, duration_s)?;
    if cfg.reference == Reference::OpenLoopRun && o.run.side != Side::Both {
        return Err(cfg_err(
            &sc,
            "reference = \"open_loop_run\" needs both sides in this process (drop --side)",
        ));
    }

    let cycles = (duration_s * sc.scenario.cycle_hz).round() as usize;
    let trace = Arc::new(LpvTrace::new(cycles + 16));
    let law = law.with_trace(trace.clone());

    let mut open: Option<(Vec<CycleSample>, Vec<&'static str>)> = None;
    let open_dir = o.run.out.join("open-loop");
    if cfg.reference == Reference::OpenLoopRun {
        let mut opts = o.run.clone();
        opts.scenario = eff_path.display().to_string();
        opts.out = open_dir.clone();
        let names: Vec<&'static str> = controllers::Controller::command_names(&law).to_vec();
        let zero = Box::new(controllers::zero::ZeroController::new(names));
        let (_, samples, names, _) =
            crate::run::run_with_samples_faulted(opts, Some(zero), o.faults.clone()).await?;
        open = Some((samples, names));
    }
    let mut opts = o.run.clone();
    opts.scenario = eff_path.display().to_string();
    let (mut summary, samples, names, law_figures) =
        crate::run::run_with_samples_faulted(opts, Some(Box::new(law)), o.faults.clone()).await?;
    if samples.is_empty() {
        return Ok(summary);
    }
    let mp: MividaParams = crate::graph::parse_table(&sc, "emulator", &sc.scenario.emulator)?;
    let shaker = Shaker::new(&mp.shaker)
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator.shaker]: {e}", sc.origin)))?;
    let law_metrics: std::collections::BTreeMap<String, f64> = law_figures
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    let res = analyse(&Inputs {
        sc: &sc,
        cfg: &cfg,
        p: &p,
        file: &file,
        path: &path,
        shaker: &shaker,
        closed: (&samples, &names),
        open: open.as_ref().map(|(s, n)| (s.as_slice(), n.as_slice())),
        trace: &trace,
        law: law_metrics,
        open_dir: open.as_ref().map(|_| open_dir.display().to_string()),
    })?;

    // Metrics of kind `experiment`, judged here.
    for m in sc
        .scenario
        .metrics
        .iter()
        .filter(|m| m.kind == "experiment")
    {
        let sig = m.signal.as_deref().unwrap_or("");
        let (value, note, applies) = match figure(&res, sig) {
            Ok(v) => (Some(v), format!("MIVIDA experiment: {sig}"), true),
            Err(Figure::NotApplicable(e)) => (None, format!("not applicable: {e}"), false),
            Err(Figure::Error(e)) => (None, e, true),
        };
        let pass = !applies
            || value
                .is_some_and(|v| m.min.is_none_or(|lo| v >= lo) && m.max.is_none_or(|hi| v <= hi));
        summary.metrics.insert(
            m.name.clone(),
            MetricResult {
                value,
                min: m.min,
                max: m.max,
                pass,
                note,
            },
        );
    }
    summary.pass = summary.metrics.values().all(|m| m.pass);
    // ρ̂(k) against ρ(t), every cycle: DIR/rho.csv.
    let csv_path = o.run.out.join("rho.csv");
    let mut csv = String::from("t_s,rho_true_hz,rho_hat_hz,rho_raw_hz,mode\n");
    for k in 0..trace.len() {
        if let Some((t, h, r, m)) = trace.get(k) {
            csv.push_str(&format!(
                "{t:.3},{:.4},{h:.4},{r:.4},{m:?}\n",
                shaker.frequency_hz(t)
            ));
        }
    }
    std::fs::write(&csv_path, csv)
        .map_err(|e| BenchError::Io(format!("{}: {e}", csv_path.display())))?;
    summary
        .files
        .insert("rho_trace".into(), csv_path.display().to_string());
    let report_path = o.run.out.join("report.html");
    summary
        .files
        .insert("report".into(), report_path.display().to_string());
    summary
        .files
        .insert("scenario".into(), eff_path.display().to_string());
    if let Some(d) = &res.open_loop_dir {
        summary.files.insert("open_loop_run".into(), d.clone());
    }
    let plots = crate::lpv_report::Plots::collect(
        &res,
        &samples,
        &names,
        open.as_ref().map(|(s, n)| (s.as_slice(), n.as_slice())),
        &trace,
        &shaker,
        &file,
        &cfg,
        &p,
    );
    let html = crate::lpv_report::html(&sc, &res, &plots);
    std::fs::write(&report_path, html)
        .map_err(|e| BenchError::Io(format!("{}: {e}", report_path.display())))?;

    let mut v = serde_json::to_value(&summary).map_err(|e| BenchError::Io(e.to_string()))?;
    if let Some(obj) = v.as_object_mut() {
        obj.insert(
            "mivida_lpv".into(),
            serde_json::to_value(&res).map_err(|e| BenchError::Io(e.to_string()))?,
        );
    }
    let sp = o.run.out.join("summary.json");
    let json = serde_json::to_string_pretty(&v).map_err(|e| BenchError::Io(e.to_string()))?;
    std::fs::write(&sp, json).map_err(|e| BenchError::Io(format!("{}: {e}", sp.display())))?;
    let jp = o.run.out.join("junit.xml");
    let xml = junit_xml(&summary).map_err(|e| BenchError::Io(e.to_string()))?;
    std::fs::write(&jp, xml).map_err(|e| BenchError::Io(format!("{}: {e}", jp.display())))?;
    Ok(summary)
}

fn validate(
    sc: &LoadedScenario,
    cfg: &ExperimentConfig,
    p: &MividaLpvParams,
    duration_s: f64,
) -> Result<(), BenchError> {
    let closes = p.open_loop_s;
    match cfg.reference {
        Reference::SameRun => {
            let (Some(ow), Some(cw)) = (cfg.open_window_s, cfg.closed_window_s) else {
                return Err(cfg_err(
                    sc,
                    "reference = \"same_run\" needs open_window_s and closed_window_s",
                ));
            };
            if !(ow[0] >= 0.0 && ow[0] < ow[1] && ow[1] <= closes) {
                return Err(cfg_err(sc, format!(
                    "open_window_s {ow:?}: must lie before the loop closes ([controller.params] open_loop_s = {closes} s)"
                )));
            }
            if !(cw[0] >= closes + p.ramp_s && cw[0] < cw[1] && cw[1] <= duration_s + 1e-9) {
                return Err(cfg_err(sc, format!(
                    "closed_window_s {cw:?}: must lie after the loop closed (open_loop_s + ramp_s = {} s) and within the run's {duration_s} s",
                    closes + p.ramp_s
                )));
            }
        }
        Reference::OpenLoopRun => {
            if !(cfg.settle_s >= 0.0 && cfg.settle_s.is_finite()) {
                return Err(cfg_err(sc, "settle_s must be ≥ 0"));
            }
        }
    }
    if !(cfg.stable_max_peak_ratio > 0.0 && cfg.stable_max_clamped_fraction >= 0.0) {
        return Err(cfg_err(
            sc,
            "stable_max_peak_ratio must be > 0 and stable_max_clamped_fraction ≥ 0",
        ));
    }
    Ok(())
}

struct Inputs<'a> {
    sc: &'a LoadedScenario,
    cfg: &'a ExperimentConfig,
    p: &'a MividaLpvParams,
    file: &'a LpvControllerFile,
    path: &'a Path,
    shaker: &'a Shaker,
    closed: (&'a [CycleSample], &'a [&'static str]),
    open: Option<(&'a [CycleSample], &'a [&'static str])>,
    trace: &'a LpvTrace,
    law: std::collections::BTreeMap<String, f64>,
    open_dir: Option<String>,
}

/// Column indices of the controller's three inputs in a run's state slots.
pub fn axis_slots(
    file: &LpvControllerFile,
    names: &[&'static str],
) -> Result<[usize; 3], BenchError> {
    let mut out = [0usize; 3];
    for (k, o) in out.iter_mut().enumerate() {
        *o = names
            .iter()
            .position(|n| *n == file.inputs[k])
            .ok_or_else(|| {
                BenchError::Config(format!(
                    "state '{}' not in the record (have {})",
                    file.inputs[k],
                    names.join(", ")
                ))
            })?;
    }
    Ok(out)
}

/// rms about the mean of axis `slot` over [from, to), and the sample count.
fn rms(samples: &[CycleSample], slot: usize, from: f64, to: f64) -> (f64, usize) {
    let w: Vec<f64> = samples
        .iter()
        .filter(|s| s.t_s >= from && s.t_s < to && s.state[slot].is_finite())
        .map(|s| s.state[slot])
        .collect();
    if w.is_empty() {
        return (f64::NAN, 0);
    }
    let m = w.iter().sum::<f64>() / w.len() as f64;
    let ss = w.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / w.len() as f64;
    (ss.sqrt(), w.len())
}

fn db(open: f64, closed: f64) -> f64 {
    20.0 * (open / closed).log10()
}

/// Frequency steps of the shaker over [0, end): (start s, end s, Hz).
pub fn shaker_steps(shaker: &Shaker, end_s: f64, dt: f64) -> Vec<(f64, f64, f64)> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    let mut t = 0.0;
    let mut cur = (0.0, shaker.frequency_hz(0.0));
    while t < end_s {
        let f = shaker.frequency_hz(t);
        if (f - cur.1).abs() > 1e-9 {
            out.push((cur.0, t, cur.1));
            cur = (t, f);
        }
        t += dt;
    }
    out.push((cur.0, end_s, cur.1));
    out
}

fn paper_row(rho: f64) -> Option<[f64; 3]> {
    PAPER_TABLE_I_DB
        .iter()
        .find(|(r, _)| (r - rho).abs() < 1e-6)
        .map(|(_, v)| *v)
}

fn analyse(i: &Inputs) -> Result<ExperimentResult, BenchError> {
    let (cs, cn) = i.closed;
    let cslots = axis_slots(i.file, cn)?;
    let end_s = cs
        .last()
        .map(|s| s.t_s + 1.0 / i.sc.scenario.cycle_hz)
        .unwrap_or(0.0);
    let closes = i.p.open_loop_s + i.p.ramp_s;
    // Windows: (closed-loop window, open-loop samples + window, ρ).
    struct Win {
        closed: [f64; 2],
        open: [f64; 2],
        rho: f64,
    }
    let mut wins: Vec<Win> = Vec::new();
    let (os, oslots) = match (i.cfg.reference, i.open) {
        (Reference::SameRun, _) => {
            let (ow, cw) = (
                i.cfg.open_window_s.unwrap_or_default(),
                i.cfg.closed_window_s.unwrap_or_default(),
            );
            wins.push(Win {
                closed: cw,
                open: ow,
                rho: i.shaker.frequency_hz(0.5 * (cw[0] + cw[1])),
            });
            (cs, cslots)
        }
        (Reference::OpenLoopRun, Some((os, on))) => {
            for (a, b, f) in shaker_steps(i.shaker, end_s, 1.0 / i.sc.scenario.cycle_hz) {
                let from = (a + i.cfg.settle_s).max(closes + i.cfg.settle_s);
                if b - from >= 0.2 {
                    wins.push(Win {
                        closed: [from, b],
                        open: [from, b],
                        rho: f,
                    });
                }
            }
            (os, axis_slots(i.file, on)?)
        }
        (Reference::OpenLoopRun, None) => {
            return Err(BenchError::Config("open-loop run missing".into()))
        }
    };
    if wins.is_empty() {
        return Err(cfg_err(
            i.sc,
            "no steady-state window in the run: lengthen the run or shorten settle_s",
        ));
    }
    // ρ̂ error per window (trace times are the controller's t_s).
    let tr: Vec<(f64, f64, f64, Mode)> =
        (0..i.trace.len()).filter_map(|k| i.trace.get(k)).collect();
    let err_in = |w: [f64; 2], raw: bool| -> Vec<f64> {
        tr.iter()
            .filter(|s| s.0 >= w[0] && s.0 < w[1])
            .map(|s| (if raw { s.2 } else { s.1 }) - i.shaker.frequency_hz(s.0))
            .filter(|e| e.is_finite())
            .collect()
    };
    let stats = |v: &[f64]| -> [f64; 2] {
        if v.is_empty() {
            return [f64::NAN, f64::NAN];
        }
        [
            (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt(),
            v.iter().fold(0.0_f64, |m, e| m.max(e.abs())),
        ]
    };
    let mut steps = Vec::new();
    // Mean squares over every window together: Σ rms²·n / Σ n, open and closed.
    let (mut so, mut scl) = ([0.0; 3], [0.0; 3]);
    let (mut no_all, mut nc_all) = ([0usize; 3], [0usize; 3]);
    let (mut all_hat, mut all_raw) = (Vec::new(), Vec::new());
    for w in &wins {
        let mut ro = [0.0; 3];
        let mut rc = [0.0; 3];
        let mut att = [0.0; 3];
        for k in 0..3 {
            let (o, no) = rms(os, oslots[k], w.open[0], w.open[1]);
            let (c, nc) = rms(cs, cslots[k], w.closed[0], w.closed[1]);
            ro[k] = o;
            rc[k] = c;
            att[k] = db(o, c);
            so[k] += o * o * no as f64;
            scl[k] += c * c * nc as f64;
            no_all[k] += no;
            nc_all[k] += nc;
        }
        let eh = err_in(w.closed, false);
        let er = err_in(w.closed, true);
        steps.push(StepResult {
            rho_hz: w.rho,
            window_s: w.closed,
            rms_open_mps2: ro,
            rms_closed_mps2: rc,
            attenuation_db: att,
            rho_hat_error_rms_hz: stats(&eh)[0],
            paper_db: paper_row(w.rho),
        });
        all_hat.extend(eh);
        all_raw.extend(er);
    }
    let attenuation_db = [0, 1, 2].map(|k| {
        10.0 * ((so[k] / no_all[k].max(1) as f64) / (scl[k] / nc_all[k].max(1) as f64)).log10()
    });

    // Stability: bounded against the open loop, no saturation runaway.
    let peak = |s: &[CycleSample], slot: usize, from: f64, to: f64| {
        s.iter()
            .filter(|c| c.t_s >= from && c.t_s < to)
            .map(|c| {
                if c.state[slot].is_finite() {
                    c.state[slot].abs()
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0_f64, f64::max)
    };
    let (open_from, open_to) = match i.cfg.reference {
        Reference::SameRun => {
            let ow = i.cfg.open_window_s.unwrap_or_default();
            (ow[0], ow[1])
        }
        Reference::OpenLoopRun => (closes, end_s),
    };
    let peak_ratio = [0, 1, 2].map(|k| {
        // The open loop's mean is the sensor's bias: compare deviations from it.
        peak(cs, cslots[k], closes, end_s) / peak(os, oslots[k], open_from, open_to).max(1e-12)
    });
    let closed_cycles = i.law.get("lpv_closed_cycles").copied().unwrap_or(0.0);
    let clamped = i.law.get("lpv_clamped_cycles").copied().unwrap_or(0.0);
    let clamped_fraction = if closed_cycles > 0.0 {
        clamped / closed_cycles
    } else {
        0.0
    };
    let episodes = i.law.get("lpv_saturation_episodes").copied().unwrap_or(0.0);
    let off = i.law.get("lpv_off").copied().unwrap_or(0.0);
    let mut why = Vec::new();
    for k in 0..3 {
        if peak_ratio[k].is_nan() || peak_ratio[k] > i.cfg.stable_max_peak_ratio {
            why.push(format!(
                "peak |a_{}| is {:.2}× the open loop's (bound {})",
                AXES[k], peak_ratio[k], i.cfg.stable_max_peak_ratio
            ));
        }
    }
    if clamped_fraction > i.cfg.stable_max_clamped_fraction {
        why.push(format!(
            "{:.1} % of closed-loop cycles clamped (bound {} %)",
            100.0 * clamped_fraction,
            100.0 * i.cfg.stable_max_clamped_fraction
        ));
    }
    if episodes > 0.0 {
        why.push(format!("{episodes} saturation episodes (law reset)"));
    }
    if off > 0.0 {
        why.push("the law switched itself off".into());
    }
    if closed_cycles == 0.0 {
        why.push("the loop never closed".into());
    }
    Ok(ExperimentResult {
        controller: i.path.display().to_string(),
        rho_interval_hz: i.file.rho_interval_hz,
        rate_bound_hz: i.file.rate_bound_hz,
        reference: i.cfg.reference,
        attenuation_db,
        steps,
        stable: why.is_empty(),
        stable_note: if why.is_empty() {
            "bounded, no saturation runaway".into()
        } else {
            why.join("; ")
        },
        peak_ratio,
        clamped_fraction,
        rho_hat_error_hz: stats(&all_hat),
        rho_raw_error_hz: stats(&all_raw),
        law: i.law.clone(),
        open_loop_dir: i.open_dir.clone(),
    })
}

/// Why a figure has no value.
#[derive(Debug, Clone, PartialEq)]
pub enum Figure {
    /// The figure does not exist in this run (a step at a frequency the run
    /// did not visit, e.g. `@60` under `--rho-hz 35`): its bound is not judged.
    NotApplicable(String),
    /// A wrong name, or a value that is not finite: the bound fails.
    Error(String),
}

impl From<String> for Figure {
    fn from(s: String) -> Self {
        Figure::Error(s)
    }
}

/// The value of an experiment figure named by a metric's `signal`.
pub fn figure(r: &ExperimentResult, sig: &str) -> Result<f64, Figure> {
    let axis = |s: &str| AXES.iter().position(|a| *a == s);
    if let Some(a) = sig.strip_prefix("attenuation_db.") {
        return axis(a)
            .map(|k| r.attenuation_db[k])
            .ok_or_else(|| Figure::Error(format!("unknown axis in '{sig}' (x, y, z)")));
    }
    if let Some(rest) = sig.strip_prefix("step_attenuation_db.") {
        let (a, f) = rest
            .split_once('@')
            .ok_or_else(|| format!("'{sig}': expected step_attenuation_db.AXIS@HZ"))?;
        let k = axis(a).ok_or_else(|| format!("unknown axis in '{sig}' (x, y, z)"))?;
        let f: f64 = f
            .parse()
            .map_err(|_| format!("'{sig}': '{f}' is not a frequency in Hz"))?;
        return r
            .steps
            .iter()
            .find(|s| (s.rho_hz - f).abs() < 1e-6)
            .map(|s| s.attenuation_db[k])
            .ok_or_else(|| Figure::NotApplicable(format!("'{sig}': no analysed step at {f} Hz")));
    }
    if let Some(a) = sig.strip_prefix("min_step_attenuation_db.") {
        let k = axis(a).ok_or_else(|| format!("unknown axis in '{sig}' (x, y, z)"))?;
        return r
            .steps
            .iter()
            .map(|s| s.attenuation_db[k])
            .reduce(f64::min)
            .ok_or_else(|| Figure::Error("no steps".into()));
    }
    let v = match sig {
        "stable" => {
            if r.stable {
                1.0
            } else {
                0.0
            }
        }
        "rho_hat_error_hz.rms" => r.rho_hat_error_hz[0],
        "rho_hat_error_hz.max" => r.rho_hat_error_hz[1],
        "rho_raw_error_hz.rms" => r.rho_raw_error_hz[0],
        "rho_raw_error_hz.max" => r.rho_raw_error_hz[1],
        "clamped_fraction" => r.clamped_fraction,
        other => match r.law.get(other) {
            Some(v) => *v,
            None => {
                return Err(Figure::Error(format!(
                    "unknown figure '{other}' (attenuation_db.AXIS, step_attenuation_db.AXIS@HZ, min_step_attenuation_db.AXIS, stable, \
                     rho_hat_error_hz.rms|max, rho_raw_error_hz.rms|max, clamped_fraction, or the law's: {})",
                    r.law.keys().cloned().collect::<Vec<_>>().join(", ")
                )))
            }
        },
    };
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Figure::Error(format!("'{sig}' is not finite ({v})")))
    }
}
