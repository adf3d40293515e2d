//! `bench identify`: the FRF identification experiment of the MIVIDA paper
//! (section IV: P2 on a 500-point grid at 1 kHz, eq. (9)) run over the bus.
//!
//! The bench runs the experiments, [`calibration`] estimates from their data:
//!
//! 1. one experiment per actuator channel j (the n_u experiments of eq. (9)):
//!    an [`Excitation`] plays a periodic multisine on channel j and zero on
//!    the others, through the normal runner ([`crate::run::run_with_samples`]),
//!    so it works on every backend (simulated bus, UDP host bus, kernel CAN);
//! 2. when the scenario has a shaker command slot, one more experiment with
//!    the multisine on the shaker (input = the known shaker force) for P1;
//! 3. the logged commands and measurements of the averaged periods go to
//!    [`calibration::estimate`]; the coherence check refuses a poor estimate;
//! 4. outputs in DIR: `frf.json` + `frf.csv` (P2), `p1.json` + `p1.csv`,
//!    `true-frf.json` (the emulator's exact P2 when known), `bode/` (PNG +
//!    SVG per channel pair, the true FRF overlaid), `data/` (the samples the
//!    estimate used, CSV: what `tests/python/frf_check.py` re-estimates),
//!    `experiments/<channel>/` (each experiment's own run.mcap and
//!    summary.json), `run.mcap` (the last experiment's record with the FRF
//!    files attached) and `summary.json` (`hilbench.identify/1`).
//!
//! With `--true-frf` no experiment runs: DIR/frf.json (+ csv, + p1) holds the
//! emulator's exact FRF in the same format.

use crate::recorder::RecorderError;
use crate::run::{BusChoice, RunOptions, Side};
use crate::scenario::LoadedScenario;
use crate::summary::MetricResult;
use crate::BenchError;
use calibration::multisine::{Multisine, MultisineSpec, PhaseKind};
use calibration::quality::CoherencePolicy;
use calibration::{Channel, EstimatorConfig, Experiment, Frf};
use controllers::excitation::Excitation;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of `bench identify`.
#[derive(Debug, Clone)]
pub struct IdentifyOptions {
    /// Scenario name or path.
    pub scenario: String,
    /// Bus backend.
    pub bus: BusChoice,
    /// Output directory.
    pub out: PathBuf,
    /// Virtual time on the simulated bus.
    pub sim_time: bool,
    /// Averaged periods per experiment.
    pub periods: usize,
    /// Leading periods discarded as transient.
    pub transient_periods: usize,
    /// Samples per period (1000 at 1 kHz: lines 1 … 499 Hz, 1 Hz apart).
    pub period_samples: usize,
    /// Peak of the excitation, in each input's unit (N for the forces).
    pub amplitude: f64,
    /// Peak of the shaker's excitation, in its unit.
    pub shaker_amplitude: f64,
    /// Highest line of the shaker's multisine, Hz (P1's grid ends there).
    pub shaker_max_hz: f64,
    /// Phases of the multisine.
    pub phases: PhaseKind,
    /// Lines in [lo, hi] Hz at `gain` times the others' amplitude (the
    /// actuator experiments only): keeps a non-linear band (the PMA
    /// resonance) in the small-signal range while the rest gets the SNR.
    pub band_gain: Option<(f64, f64, f64)>,
    /// Lines in [lo, hi] Hz excited in experiments of their own, at `peak`
    /// (the actuator channels' unit), and left out of the main experiments:
    /// the large out-of-band lines then cannot intermodulate through a
    /// non-linear band (the PMA resonance) onto its small lines. Costs one
    /// more experiment per channel.
    pub split_band: Option<(f64, f64, f64)>,
    /// Input command slots (default: every command slot ending in `_n` but the shaker's).
    pub inputs: Option<Vec<String>>,
    /// Output state slots (default: every state slot ending in `_mps2`).
    pub outputs: Option<Vec<String>>,
    /// The shaker's command slot (default: a command slot whose name contains `shaker`).
    pub shaker: Option<String>,
    /// Write the emulator's exact FRF instead of running experiments.
    pub true_frf: bool,
    /// Also calibrate the accelerometer (bias from a rest run, gain from the
    /// P2 experiments against the model's nominal sensor) into DIR/accel-cal.json.
    pub calibrate_accel: bool,
    /// Length of the calibration's rest run, s.
    pub rest_s: f64,
    /// When an estimate is good enough to write.
    pub policy: CoherencePolicy,
    /// Bound of `frf_max_rel_err_pct`, %.
    pub max_rel_err_pct: f64,
    /// Coherence above which the estimate is compared with the true FRF.
    pub compare_min_coherence: f64,
    /// Show progress.
    pub progress: bool,
    /// Override the scenario's `timing.plant_clock` (`--plant-clock`).
    pub plant_clock: Option<crate::scenario::PlantClockDecl>,
    /// Override the scenario's `timing.plant_sync_timeout_ms`
    /// (`--plant-sync-timeout-ms`), ms: at least two cycle periods.
    pub plant_sync_timeout_ms: Option<u64>,
}

impl IdentifyOptions {
    /// The run overrides of every experiment: the plant clock and its release timeout.
    fn clock_override(&self) -> crate::run::FaultOptions {
        crate::run::FaultOptions {
            plant_clock: self.plant_clock,
            plant_sync_timeout_ms: self.plant_sync_timeout_ms,
            ..Default::default()
        }
    }
    /// Defaults for `scenario` on `bus`, writing to `out`.
    pub fn new(scenario: &str, bus: BusChoice, out: PathBuf) -> Self {
        IdentifyOptions {
            scenario: scenario.to_string(),
            bus,
            out,
            sim_time: false,
            periods: 20,
            transient_periods: 5,
            period_samples: 1000,
            amplitude: 1.0,
            shaker_amplitude: 30.0,
            shaker_max_hz: 100.0,
            phases: PhaseKind::Random { seed: 1 },
            band_gain: None,
            split_band: None,
            inputs: None,
            outputs: None,
            shaker: None,
            true_frf: false,
            calibrate_accel: false,
            rest_s: 5.0,
            policy: CoherencePolicy::default(),
            max_rel_err_pct: 1.0,
            compare_min_coherence: 0.99,
            progress: true,
            plant_clock: None,
            plant_sync_timeout_ms: None,
        }
    }
}

/// One experiment as the summary lists it.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentSummary {
    /// Which FRF it feeds (`P2`, `P1`).
    pub frf: String,
    /// The excited slot.
    pub excited: String,
    /// Its run directory.
    pub dir: String,
    /// Simulated (bus) time, s.
    pub duration_s: f64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Missed cycles.
    pub missed_cycles: u64,
    /// Frames lost by the E2E counters.
    pub frames_lost: u64,
    /// Frames that arrived after their receive window (their cycle used the
    /// previous value).
    pub frames_late: u64,
    /// Times the SYNC-clocked plant clock was released to the bus clock
    /// (`plant_clock = "sync"`; 0 otherwise): with none, no frame lost and
    /// none late, the experiment is the one the simulated bus runs.
    pub plant_clock_releases: u64,
    /// Cycles whose sensor frames were not all in by the end of the receive
    /// window (the controller side used a previous value).
    pub stale_cycles: u64,
}

/// DIR/summary.json of `bench identify` (`hilbench.identify/1`).
#[derive(Debug, Clone, Serialize)]
pub struct IdentifySummary {
    /// Schema version.
    pub schema: &'static str,
    /// Scenario name.
    pub scenario: String,
    /// Bus description.
    pub bus: String,
    /// The emulators' plant clock of the experiments: `wall` or `sync`.
    pub plant_clock: String,
    /// Samples per period, periods averaged, periods discarded.
    pub period_samples: usize,
    /// Averaged periods per experiment.
    pub periods: usize,
    /// Discarded transient periods per experiment.
    pub transient_periods: usize,
    /// Grid: number of frequencies, first and last, Hz.
    pub frequencies: (usize, f64, f64),
    /// Inputs and outputs of P2.
    pub inputs: Vec<String>,
    /// Outputs.
    pub outputs: Vec<String>,
    /// The experiments run.
    pub experiments: Vec<ExperimentSummary>,
    /// `frf_max_rel_err_pct`, `min_coherence`, `experiment_s`, `speedup`, …
    pub metrics: BTreeMap<String, MetricResult>,
    /// Output files.
    pub files: BTreeMap<String, String>,
    /// Every bound held.
    pub pass: bool,
}

/// What `identify` hands back.
#[derive(Debug, Clone)]
pub struct IdentifyReport {
    /// The summary (also in DIR/summary.json).
    pub summary: IdentifySummary,
    /// The P2 estimate (or the exact one with `--true-frf`).
    pub p2: Frf,
    /// P1, when the scenario has a shaker.
    pub p1: Option<Frf>,
    /// The emulator's exact P2, when known.
    pub true_p2: Option<Frf>,
}

/// The SI unit a slot's name ends in.
pub fn unit_of(name: &str) -> &'static str {
    for (suffix, unit) in [
        ("_mps2", "m/s^2"),
        ("_radps", "rad/s"),
        ("_rad", "rad"),
        ("_mps", "m/s"),
        ("_m", "m"),
        ("_n", "N"),
        ("_nm", "N·m"),
        ("_a", "A"),
    ] {
        if name.ends_with(suffix) {
            return unit;
        }
    }
    "1"
}

/// The emulator's exact FRFs (P2, and P1 when it has a shaker) on `freqs_hz`,
/// when the scenario's emulator exports its linearised model. Convention:
/// from the command the controller wrote in cycle k to the measurement it
/// received in cycle k (the bus's one-cycle delay included), as identified.
pub fn true_frfs(
    sc: &LoadedScenario,
    freqs_hz: &[f64],
    inputs: &[&'static str],
    outputs: &[&'static str],
) -> Result<Option<(Frf, Option<Frf>)>, BenchError> {
    use plant_emulators::mivida::{self, CommandTiming, MividaParams};
    if !sc.has_device("mivida_pmas") || !sc.has_device("mivida_accel") {
        return Ok(None);
    }
    let params: MividaParams = crate::graph::parse_table(sc, "emulator", &sc.scenario.emulator)?;
    if params.command_timing != CommandTiming::NextSync {
        // On receipt, the delay depends on the bus: no exact FRF to compare with.
        return Ok(None);
    }
    let cycle_s = 1.0 / sc.scenario.cycle_hz;
    let t = mivida::true_frf(&params, freqs_hz, cycle_s, cycle_s)
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin)))?;
    // The model's channel order.
    const FORCES: [&str; 3] = ["force_x_n", "force_y_n", "force_z_n"];
    const ACCELS: [&str; 3] = ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"];
    let pos = |list: &[&str], name: &str| list.iter().position(|x| *x == name);
    let rows: Option<Vec<usize>> = outputs.iter().map(|o| pos(&ACCELS, o)).collect();
    let cols: Option<Vec<usize>> = inputs.iter().map(|i| pos(&FORCES, i)).collect();
    let (Some(rows), Some(cols)) = (rows, cols) else {
        return Ok(None);
    };
    let out_ch: Vec<Channel> = outputs
        .iter()
        .map(|s| Channel::new(s, unit_of(s)))
        .collect();
    // A calibrated driver divides axis k by its gain: so does the truth.
    let row_gain: Vec<f64> = match sc
        .scenario
        .devices
        .iter()
        .find(|d| d.kind == "mivida_accel")
    {
        Some(d) => match crate::graph::accel_calibration(sc, &d.name)? {
            Some(c) => rows.iter().map(|&i| c.gain[i]).collect(),
            None => vec![1.0; rows.len()],
        },
        None => vec![1.0; rows.len()],
    };
    let mut r2 = Vec::with_capacity(freqs_hz.len() * rows.len() * cols.len());
    let mut r1 = Vec::with_capacity(freqs_hz.len() * rows.len());
    // With the shaker's amplifier on the bus, P1 is identified through its
    // command (held and applied at the next SYNC, like the PMAs'); without
    // it, P1 is the continuous disturbance path.
    let commanded = sc.has_device("mivida_shaker");
    let p1_src = if commanded { &t.p1_commanded } else { &t.p1 };
    for (p2, p1) in t.p2.iter().zip(p1_src) {
        for (r, &i) in rows.iter().enumerate() {
            for &j in &cols {
                r2.push(p2[(i, j)] / row_gain[r]);
            }
            r1.push(p1[(i, 0)] / row_gain[r]);
        }
    }
    let mut p2 = Frf::exact(
        "P2",
        sc.scenario.cycle_hz,
        freqs_hz.to_vec(),
        inputs.iter().map(|s| Channel::new(s, unit_of(s))).collect(),
        out_ch.clone(),
        r2,
    );
    p2.metadata.insert(
        "source".into(),
        "emulator linearised model (exact, ZOH and z⁻¹)".into(),
    );
    p2.metadata
        .insert("scenario".into(), sc.scenario.name.clone());
    let mut p1 = Frf::exact(
        "P1",
        sc.scenario.cycle_hz,
        freqs_hz.to_vec(),
        vec![Channel::new("shaker_force_n", "N")],
        out_ch,
        r1,
    );
    p1.metadata.insert(
        "source".into(),
        if commanded {
            "emulator linearised model (exact, shaker force command: ZOH and z⁻¹)"
        } else {
            "emulator linearised model (exact, continuous shaker force)"
        }
        .into(),
    );
    p1.metadata
        .insert("scenario".into(), sc.scenario.name.clone());
    Ok(Some((p2, Some(p1))))
}

/// The accelerometer's calibration (`calibration::accel`): the bias from a
/// rest run (every command zero, the shaker off), the gain per axis as the
/// least-squares ratio of the estimated P2's row to the model's with a
/// perfect scale (same bandwidth) over the entries with γ² ≥ 0.99. When the
/// driver already applies a calibration, the new one is composed with it.
/// Writes DIR/accel-cal.json.
#[allow(clippy::too_many_arguments)]
async fn calibrate_accel(
    sc: &LoadedScenario,
    opts: &IdentifyOptions,
    quiet_scenario: &str,
    p2: &Frf,
    freqs: &[f64],
    inputs: &[&'static str],
    outputs: &[&'static str],
    files: &mut BTreeMap<String, String>,
) -> Result<(), BenchError> {
    use calibration::accel::{bias_from_rest, gain_from_spectra, AccelCalibration, FORMAT};
    let origin = &sc.origin;
    let dev = sc
        .scenario
        .devices
        .iter()
        .find(|d| d.kind == "mivida_accel")
        .ok_or_else(|| {
            BenchError::Config(format!(
                "{origin}: --calibrate-accel: the scenario has no mivida_accel device"
            ))
        })?;
    const AXES: [&str; 3] = ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"];
    let rows: Vec<usize> = AXES
        .iter()
        .map(|a| {
            outputs.iter().position(|o| o == a).ok_or_else(|| {
                BenchError::Config(format!(
                    "{origin}: --calibrate-accel needs the outputs {} (have {})",
                    AXES.join(", "),
                    outputs.join(", ")
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    // 1. Rest.
    let dir = opts.out.join("experiments").join("accel-rest");
    if opts.progress {
        eprintln!(
            "identify: accelerometer calibration: rest run, {} s",
            opts.rest_s
        );
    }
    let (_, samples, state_names, _) = crate::run::run_with_samples_faulted(
        RunOptions {
            scenario: quiet_scenario.to_string(),
            bus: opts.bus.clone(),
            duration_s: Some(opts.rest_s),
            out: dir,
            sim_time: opts.sim_time,
            side: Side::Both,
            progress: opts.progress,
        },
        None,
        opts.clock_override(),
    )
    .await?;
    let rest: Vec<Vec<f64>> = AXES
        .iter()
        .map(|a| {
            let i = state_names.iter().position(|s| s == a).ok_or_else(|| {
                BenchError::Config(format!("rest run: no state slot '{a}' in the record"))
            })?;
            Ok(samples.iter().map(|s| s.state[i]).collect())
        })
        .collect::<Result<_, BenchError>>()?;
    let (bias, bias_std) = bias_from_rest(&rest).map_err(calib_err)?;
    // 2. Gain: the model with a perfect scale (and this run's calibration undone).
    let mut doc: toml::Table =
        toml::from_str(&sc.text).map_err(|e| BenchError::Scenario(format!("{origin}: {e}")))?;
    if let Some(a) = doc
        .get_mut("emulator")
        .and_then(|e| e.get_mut("accel"))
        .and_then(|a| a.as_table_mut())
    {
        a.insert(
            "scale_error".into(),
            toml::Value::Array(vec![toml::Value::Float(0.0); 3]),
        );
    }
    if let Some(devs) = doc.get_mut("devices").and_then(|d| d.as_array_mut()) {
        for d in devs.iter_mut().filter_map(|d| d.as_table_mut()) {
            d.remove("calibration");
        }
    }
    let text = toml::to_string(&doc).map_err(|e| BenchError::Scenario(format!("{origin}: {e}")))?;
    let nominal = crate::scenario::parse(&text, &format!("{origin} (nominal sensor)"))
        .map_err(|e| BenchError::Scenario(e.to_string()))?;
    let (p_nom, _) = true_frfs(&nominal, freqs, inputs, outputs)?.ok_or_else(|| {
        BenchError::Config(format!(
            "{origin}: --calibrate-accel needs the emulator's exact model (mivida, next_sync)"
        ))
    })?;
    let mut measured = vec![Vec::new(); 3];
    let mut reference = vec![Vec::new(); 3];
    for f in 0..p2.frequencies_hz.len() {
        for (axis, &i) in rows.iter().enumerate() {
            for j in 0..p2.n_inputs() {
                let k = p2.index(f, i, j);
                let r = p_nom.response[k];
                // Equal weight per entry (each normalised by |reference|), so the
                // resonance's few large entries do not dominate; only entries
                // known to 1/3 % (noise std) with γ² ≥ 0.99.
                if p2.coherence[k] >= 0.99 && p2.noise_std[k] <= r.norm() / 300.0 {
                    measured[axis].push(p2.response[k] / r.norm());
                    reference[axis].push(r / r.norm());
                }
            }
        }
    }
    let g_res = gain_from_spectra(&measured, &reference).map_err(calib_err)?;
    // 3. Compose with what the driver already applied: m = g0·(g·a + b) + b0.
    let (b0, g0) = match crate::graph::accel_calibration(sc, &dev.name)? {
        Some(c) => (c.bias_mps2, c.gain),
        None => (vec![0.0; 3], vec![1.0; 3]),
    };
    let mut metadata = BTreeMap::new();
    metadata.insert("scenario".into(), sc.scenario.name.clone());
    metadata.insert("bus".into(), format!("{:?}", opts.bus));
    metadata.insert(
        "rest".into(),
        format!(
            "{} samples ({} s), every command zero, shaker off",
            rest[0].len(),
            opts.rest_s
        ),
    );
    metadata.insert(
        "gain_reference".into(),
        "estimated P2 rows vs the emulator's linear model with zero scale error: least squares, each entry with γ² ≥ 0.99 and noise std ≤ 1/3 % weighted equally"
            .into(),
    );
    let cal = AccelCalibration {
        format: FORMAT.into(),
        device: dev.name.clone(),
        axes: AXES.iter().map(|s| s.to_string()).collect(),
        bias_mps2: (0..3).map(|k| b0[k] + g0[k] * bias[k]).collect(),
        bias_std_mps2: (0..3).map(|k| g0[k] * bias_std[k]).collect(),
        gain: (0..3).map(|k| g0[k] * g_res[k]).collect(),
        metadata,
    };
    let path = opts.out.join("accel-cal.json");
    cal.write(&path).map_err(calib_err)?;
    files.insert("accel-cal.json".into(), path.display().to_string());
    eprintln!(
        "identify: accelerometer calibration → {}: bias [{:.6}, {:.6}, {:.6}] m/s² (± {:.1e}), gain [{:.5}, {:.5}, {:.5}]",
        path.display(),
        cal.bias_mps2[0],
        cal.bias_mps2[1],
        cal.bias_mps2[2],
        cal.bias_std_mps2.iter().cloned().fold(0.0, f64::max),
        cal.gain[0],
        cal.gain[1],
        cal.gain[2]
    );
    Ok(())
}

/// The frequencies `keep` (indices) of `frf`.
fn frf_subset(frf: &Frf, keep: &[usize]) -> Frf {
    let per = frf.n_outputs() * frf.n_inputs();
    let pick = |v: &[f64]| -> Vec<f64> {
        keep.iter()
            .flat_map(|&k| v[k * per..(k + 1) * per].iter().copied())
            .collect()
    };
    Frf {
        frequencies_hz: keep.iter().map(|&k| frf.frequencies_hz[k]).collect(),
        response: keep
            .iter()
            .flat_map(|&k| frf.response[k * per..(k + 1) * per].iter().copied())
            .collect(),
        coherence: pick(&frf.coherence),
        noise_std: pick(&frf.noise_std),
        ..frf.clone()
    }
}

/// The shaker amplifier's command frame clamps the force to its signal's
/// range (SHAKER_CMD.ShakerForceCmd_N): a larger multisine peak would be
/// clipped on the bus, and the clipping's distortion is periodic, so it
/// biases P1 coherently (at 60 N: 14 % low at 2 Hz with γ² = 1) where the
/// coherence check cannot see it. Refused before any experiment runs.
fn check_shaker_peak(slot: &str, peak: f64) -> Result<(), BenchError> {
    if slot != "shaker_force_n" {
        return Ok(());
    }
    let spec = drivers::protocol::ShakerCmd::SPEC;
    let Some(sig) = spec.signals.iter().find(|s| s.name == "ShakerForceCmd_N") else {
        return Ok(());
    };
    let limit = sig.max.min(-sig.min);
    if !(peak.is_finite() && peak <= limit) {
        return Err(BenchError::Config(format!(
            "--shaker-amplitude {peak}: beyond {}.{}'s range [{}, {}] {} (the encoder would clip the \
             multisine and bias P1); use at most {limit}",
            spec.name, sig.name, sig.min, sig.max, sig.unit
        )));
    }
    Ok(())
}

/// The scenario's text with `[emulator.shaker] amplitude_n = 0`, when it has a shaker
/// that is on; `None` otherwise.
fn shaker_off(sc: &LoadedScenario) -> Result<Option<String>, BenchError> {
    let mut doc: toml::Table = toml::from_str(&sc.text)
        .map_err(|e| BenchError::Scenario(format!("{}: {e}", sc.origin)))?;
    let amp = doc
        .get_mut("emulator")
        .and_then(|e| e.get_mut("shaker"))
        .and_then(|s| s.get_mut("amplitude_n"));
    match amp {
        Some(v) if v.as_float().unwrap_or(0.0) != 0.0 || v.as_integer().unwrap_or(0) != 0 => {
            *v = toml::Value::Float(0.0);
            let text = toml::to_string(&doc)
                .map_err(|e| BenchError::Scenario(format!("{}: {e}", sc.origin)))?;
            Ok(Some(format!(
                "# {} with the shaker off, for the P2 identification (written by bench identify)\n{text}",
                sc.origin
            )))
        }
        _ => Ok(None),
    }
}

fn find_slot(
    name: &str,
    have: &[&'static str],
    what: &str,
    origin: &str,
) -> Result<&'static str, BenchError> {
    have.iter().copied().find(|s| *s == name).ok_or_else(|| {
        BenchError::Config(format!(
            "{origin}: no {what} slot '{name}' (have: {})",
            have.join(", ")
        ))
    })
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> BenchError {
    BenchError::Io(format!("{}: {e}", path.display()))
}

fn calib_err(e: calibration::CalibrationError) -> BenchError {
    BenchError::Config(e.to_string())
}

/// Run the identification (or write the true FRF) and every output file.
pub async fn identify(opts: IdentifyOptions) -> Result<IdentifyReport, BenchError> {
    let sc =
        crate::scenario::load(&opts.scenario).map_err(|e| BenchError::Scenario(e.to_string()))?;
    let fs = sc.scenario.cycle_hz;
    let drivers = crate::graph::drivers(&sc)?;
    let commands: Vec<&'static str> = drivers
        .iter()
        .flat_map(|d| d.command_names().iter().copied())
        .collect();
    let states: Vec<&'static str> = drivers
        .iter()
        .flat_map(|d| d.state_names().iter().copied())
        .collect();
    let origin = sc.origin.clone();
    let shaker: Option<&'static str> = match &opts.shaker {
        Some(s) => Some(find_slot(s, &commands, "command", &origin)?),
        None => commands.iter().copied().find(|c| c.contains("shaker")),
    };
    let inputs: Vec<&'static str> = match &opts.inputs {
        Some(v) => v
            .iter()
            .map(|s| find_slot(s, &commands, "command", &origin))
            .collect::<Result<_, _>>()?,
        None => commands
            .iter()
            .copied()
            .filter(|c| c.ends_with("_n") && Some(*c) != shaker)
            .collect(),
    };
    let outputs: Vec<&'static str> = match &opts.outputs {
        Some(v) => v
            .iter()
            .map(|s| find_slot(s, &states, "state", &origin))
            .collect::<Result<_, _>>()?,
        None => states
            .iter()
            .copied()
            .filter(|s| s.ends_with("_mps2"))
            .collect(),
    };
    if inputs.is_empty() || outputs.is_empty() {
        return Err(BenchError::Config(format!(
            "{origin}: nothing to identify: inputs [{}] (command slots: {}), outputs [{}] (state slots: {}); \
             name them with --inputs and --outputs",
            inputs.join(", "),
            commands.join(", "),
            outputs.join(", "),
            states.join(", ")
        )));
    }
    if opts.periods < 2 {
        return Err(BenchError::Config(format!(
            "--periods {}: at least 2 (the noise estimate needs two)",
            opts.periods
        )));
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| io_err(&opts.out, e))?;
    let n = opts.period_samples;
    let bins = calibration::multisine::default_bins(n);
    let freqs = calibration::multisine::bin_frequencies_hz(&bins, n, fs);
    let in_ch: Vec<Channel> = inputs.iter().map(|s| Channel::new(s, unit_of(s))).collect();
    let out_ch: Vec<Channel> = outputs
        .iter()
        .map(|s| Channel::new(s, unit_of(s)))
        .collect();
    let truth = true_frfs(&sc, &freqs, &inputs, &outputs)?;
    let mut files = BTreeMap::new();
    let mut metrics = BTreeMap::new();

    if opts.true_frf {
        let (p2, p1) = truth.ok_or_else(|| {
            BenchError::Config(format!(
                "{origin}: scenario '{}' has no emulator with an exact linear model: --true-frf needs one (mivida)",
                sc.scenario.name
            ))
        })?;
        write_frf(&p2, &opts.out, "frf", &mut files)?;
        if let Some(p1) = &p1 {
            write_frf(p1, &opts.out, "p1", &mut files)?;
        }
        let summary = IdentifySummary {
            schema: "hilbench.identify/1",
            scenario: sc.scenario.name.clone(),
            bus: "none (exact model)".into(),
            plant_clock: "none".into(),
            period_samples: n,
            periods: 0,
            transient_periods: 0,
            frequencies: (freqs.len(), freqs[0], freqs[freqs.len() - 1]),
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            outputs: outputs.iter().map(|s| s.to_string()).collect(),
            experiments: Vec::new(),
            metrics,
            files,
            pass: true,
        };
        write_summary(&summary, &opts.out)?;
        return Ok(IdentifyReport {
            summary,
            p2: p2.clone(),
            p1,
            true_p2: Some(p2),
        });
    }

    // The excitation: one period, designed once.
    // P1's lines: the grid up to the shaker's highest line.
    let p1_keep: Vec<usize> = (0..freqs.len())
        .filter(|&k| freqs[k] <= opts.shaker_max_hz)
        .collect();
    let p1_bins: Vec<usize> = p1_keep.iter().map(|&k| bins[k]).collect();
    let design = |peak: f64,
                  seed_offset: u64,
                  shape: bool,
                  bins: &[usize]|
     -> Result<Multisine, BenchError> {
        let gains: Vec<f64> = calibration::multisine::bin_frequencies_hz(bins, n, fs)
            .iter()
            .map(|&f| match opts.band_gain {
                Some((lo, hi, g)) if shape && f >= lo && f <= hi => g,
                _ => 1.0,
            })
            .collect();
        Multisine::shaped(
            MultisineSpec {
                period_samples: n,
                sample_rate_hz: fs,
                bins: bins.to_vec(),
                peak,
                phases: match opts.phases {
                    PhaseKind::Random { seed } => PhaseKind::Random {
                        seed: seed.wrapping_add(seed_offset),
                    },
                    p => p,
                },
            },
            &gains,
        )
        .map_err(calib_err)
    };
    let periods_total = opts.periods + opts.transient_periods;
    let duration_s = (periods_total * n) as f64 / fs;
    // With a split band: the main experiments' lines and the band's.
    let in_split = |k: usize| {
        opts.split_band
            .is_some_and(|(lo, hi, _)| freqs[k] >= lo && freqs[k] <= hi)
    };
    let main_bins: Vec<usize> = (0..bins.len())
        .filter(|&k| !in_split(k))
        .map(|k| bins[k])
        .collect();
    let band_bins: Vec<usize> = (0..bins.len())
        .filter(|&k| in_split(k))
        .map(|k| bins[k])
        .collect();
    if opts.split_band.is_some() && (main_bins.is_empty() || band_bins.is_empty()) {
        return Err(BenchError::Config(format!(
            "--split-band: the band must hold some of the grid's lines and leave some out ({}–{} Hz)",
            freqs[0],
            freqs[freqs.len() - 1]
        )));
    }
    let mut plan: Vec<(String, Vec<&'static str>, usize, Multisine)> = Vec::new();
    for j in 0..inputs.len() {
        plan.push((
            "P2".into(),
            inputs.clone(),
            j,
            design(opts.amplitude, j as u64, true, &main_bins)?,
        ));
    }
    if let Some((_, _, peak)) = opts.split_band {
        for j in 0..inputs.len() {
            plan.push((
                "P2band".into(),
                inputs.clone(),
                j,
                design(peak, 50 + j as u64, false, &band_bins)?,
            ));
        }
    }
    if let Some(sh) = shaker {
        check_shaker_peak(sh, opts.shaker_amplitude)?;
        plan.push((
            "P1".into(),
            vec![sh],
            0,
            design(opts.shaker_amplitude, 100, false, &p1_bins)?,
        ));
    }
    // The P2 experiments run with the disturbance off: a shaker line on the
    // grid (60 Hz) would bias that bin, since it is periodic in every period.
    let quiet_scenario = match shaker_off(&sc)? {
        Some(text) => {
            let p = opts.out.join("scenario-identify.toml");
            std::fs::write(&p, text).map_err(|e| io_err(&p, e))?;
            files.insert("scenario-identify.toml".into(), p.display().to_string());
            p.display().to_string()
        }
        None => opts.scenario.clone(),
    };
    let mut experiments: Vec<ExperimentSummary> = Vec::new();
    let mut data: BTreeMap<String, Vec<Experiment>> = BTreeMap::new();
    let mut bus_desc = String::new();
    let mut wall_total = 0.0;
    let mut plant_clock = String::new();
    let mut last_record = None;
    for (e, (frf_name, cmds, j, ms)) in plan.iter().enumerate() {
        let label = format!("{}-{}", frf_name.to_lowercase(), cmds[*j]);
        let dir = opts.out.join("experiments").join(&label);
        if opts.progress {
            eprintln!(
                "identify: experiment {}/{}: multisine on {} ({} lines {:.0}–{:.0} Hz, peak {} {}, crest factor {:.2}), {} + {} periods = {:.1} s",
                e + 1,
                plan.len(),
                cmds[*j],
                bins.len(),
                freqs[0],
                freqs[freqs.len() - 1],
                ms.spec.peak,
                unit_of(cmds[*j]),
                ms.crest_factor(),
                opts.transient_periods,
                opts.periods,
                duration_s
            );
        }
        let exc = Excitation::single_channel(cmds.clone(), *j, ms.table.clone(), fs)
            .map_err(|e| BenchError::Config(e.to_string()))?;
        let run_opts = RunOptions {
            // P1 too: the programmed disturbance would add its own line.
            scenario: quiet_scenario.clone(),
            bus: opts.bus.clone(),
            duration_s: Some(duration_s),
            out: dir.clone(),
            sim_time: opts.sim_time,
            side: Side::Both,
            progress: opts.progress,
        };
        let t0 = std::time::Instant::now();
        let (summary, samples, state_names, _) = crate::run::run_with_samples_faulted(
            run_opts,
            Some(Box::new(exc)),
            opts.clock_override(),
        )
        .await?;
        let wall = t0.elapsed().as_secs_f64();
        wall_total += wall;
        if let Some(d) = summary.series_decimated {
            // The averaging needs every cycle (crate::cycle_log keeps 5 min of them).
            return Err(BenchError::Config(format!(
                "experiment {label}: {} s is longer than the {} s the runner keeps at full resolution: \
                 use fewer periods",
                summary.duration_s, d.full_resolution_until_s
            )));
        }
        bus_desc = summary.bus.clone();
        let out_idx: Vec<usize> = outputs
            .iter()
            .map(|o| {
                state_names.iter().position(|s| s == o).ok_or_else(|| {
                    BenchError::Config(format!(
                        "experiment {label}: state slot '{o}' not in the record (have {})",
                        state_names.join(", ")
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let exp = Experiment {
            inputs: (0..cmds.len())
                .map(|c| samples.iter().map(|s| s.command[c]).collect())
                .collect(),
            outputs: out_idx
                .iter()
                .map(|&i| samples.iter().map(|s| s.state[i]).collect())
                .collect(),
        };
        experiments.push(ExperimentSummary {
            frf: frf_name.clone(),
            excited: cmds[*j].to_string(),
            dir: dir.display().to_string(),
            duration_s: summary.duration_s,
            wall_s: wall,
            missed_cycles: summary.missed_cycles,
            frames_lost: summary.frames.lost,
            frames_late: summary.frames.late,
            plant_clock_releases: summary
                .emulator
                .get("plant_clock_releases")
                .copied()
                .unwrap_or(0),
            stale_cycles: samples.iter().filter(|s| !s.fresh).count() as u64,
        });
        plant_clock = summary.plant_clock.clone();
        data.entry(frf_name.clone()).or_default().push(exp);
        last_record = Some(dir.join("run.mcap"));
    }
    let experiment_s: f64 = experiments.iter().map(|e| e.duration_s).sum();

    // Estimates.
    let cfg = EstimatorConfig {
        period_samples: n,
        sample_rate_hz: fs,
        bins: bins.clone(),
        transient_periods: opts.transient_periods,
    };
    let label = |mut f: Frf, name: &str, ins: Vec<Channel>| {
        f.name = name.to_string();
        f.inputs = ins;
        f.outputs = out_ch.clone();
        f.metadata
            .insert("scenario".into(), sc.scenario.name.clone());
        f.metadata.insert("bus".into(), bus_desc.clone());
        f.metadata.insert("plant_clock".into(), plant_clock.clone());
        f.metadata.insert(
            "excitation".into(),
            match (opts.split_band, opts.band_gain) {
                (Some((lo, hi, peak)), _) => format!(
                    "{:?} multisine, peak {}; lines {lo}–{hi} Hz in experiments of their own, peak {peak}",
                    opts.phases, opts.amplitude
                ),
                (None, Some((lo, hi, g))) => format!(
                    "{:?} multisine, peak {}, lines {lo}–{hi} Hz at gain {g}",
                    opts.phases, opts.amplitude
                ),
                (None, None) => format!("{:?} multisine, peak {}", opts.phases, opts.amplitude),
            },
        );
        f.metadata.insert(
            "git_rev".into(),
            option_env!("HILBENCH_GIT_REV").unwrap_or("unknown").into(),
        );
        f
    };
    let p2_exps = data.remove("P2").unwrap_or_default();
    let p2 = if let Some(band_exps) = data.remove("P2band") {
        let main = calibration::estimate(
            &p2_exps,
            &EstimatorConfig {
                bins: main_bins.clone(),
                ..cfg.clone()
            },
        )
        .map_err(calib_err)?;
        let band = calibration::estimate(
            &band_exps,
            &EstimatorConfig {
                bins: band_bins.clone(),
                ..cfg.clone()
            },
        )
        .map_err(calib_err)?;
        calibration::frf::merge_grids(&main, &band).map_err(calib_err)?
    } else {
        calibration::estimate(&p2_exps, &cfg).map_err(calib_err)?
    };
    let p2 = label(p2, "P2", in_ch.clone());
    let p1 = match (data.remove("P1"), shaker) {
        (Some(x), Some(sh)) => {
            let cfg1 = EstimatorConfig {
                bins: p1_bins.clone(),
                ..cfg.clone()
            };
            let p = calibration::estimate(&x, &cfg1).map_err(calib_err)?;
            Some((label(p, "P1", vec![Channel::new(sh, unit_of(sh))]), x))
        }
        _ => None,
    };
    // The samples the estimate used, for outside checks (before the coherence check: a refused run is inspectable).
    let data_dir = opts.out.join("data");
    write_data(&data_dir, "P2", &p2_exps, &inputs, &outputs, &mut files)?;
    if let (Some((_, x)), Some(sh)) = (&p1, shaker) {
        write_data(&data_dir, "P1", x, &[sh], &outputs, &mut files)?;
    }
    calibration::quality::check_coherence(&p2, &opts.policy, opts.periods).map_err(calib_err)?;
    // A poor P1 is refused on its own (reported, not written): P2 still stands.
    let mut p1_refused: Option<String> = None;
    if let Some((p, _)) = &p1 {
        if let Err(e) = calibration::quality::check_coherence(p, &opts.policy, opts.periods) {
            eprintln!("identify: P1 not written: {e}");
            p1_refused = Some(e.to_string());
        }
    }
    let p1 = if p1_refused.is_some() { None } else { p1 };
    if opts.calibrate_accel {
        calibrate_accel(
            &sc,
            &opts,
            &quiet_scenario,
            &p2,
            &freqs,
            &inputs,
            &outputs,
            &mut files,
        )
        .await?;
    }
    write_frf(&p2, &opts.out, "frf", &mut files)?;
    if let Some((p, _)) = &p1 {
        write_frf(p, &opts.out, "p1", &mut files)?;
    }
    let (true_p2, true_p1) = match truth {
        Some((a, b)) => (Some(a), b.map(|p| frf_subset(&p, &p1_keep))),
        None => (None, None),
    };
    if let Some(t) = &true_p2 {
        write_frf(t, &opts.out, "true-frf", &mut files)?;
    }
    if let Some(t) = &true_p1 {
        write_frf(t, &opts.out, "true-p1", &mut files)?;
    }

    // Metrics.
    let min_coh = p2.min_coherence();
    let rel = match &true_p2 {
        Some(t) => calibration::frf::max_rel_err_pct(&p2, t, opts.compare_min_coherence)
            .map_err(calib_err)?,
        None => None,
    };
    metrics.insert(
        "frf_max_rel_err_pct".into(),
        match (&true_p2, rel) {
            (Some(_), Some((err, f, i, j))) => MetricResult {
                value: Some(err),
                min: None,
                max: Some(opts.max_rel_err_pct),
                pass: err <= opts.max_rel_err_pct,
                note: format!(
                    "largest |P̂ − P|/|P| over entries with coherence ≥ {}: at {:.0} Hz, {} ← {}",
                    opts.compare_min_coherence, freqs[f], outputs[i], inputs[j]
                ),
            },
            (Some(_), None) => MetricResult {
                value: None,
                min: None,
                max: Some(opts.max_rel_err_pct),
                pass: false,
                note: format!("no entry has coherence ≥ {}", opts.compare_min_coherence),
            },
            (None, _) => MetricResult {
                value: None,
                min: None,
                max: None,
                pass: true,
                note: "the scenario's emulator exports no exact FRF: not compared".into(),
            },
        },
    );
    if let (Some((p, _)), Some(t)) = (&p1, &true_p1) {
        let rel = calibration::frf::max_rel_err_pct(p, t, opts.compare_min_coherence)
            .map_err(calib_err)?;
        metrics.insert(
            "p1_max_rel_err_pct".into(),
            match rel {
                Some((err, f, i, _)) => MetricResult {
                    value: Some(err),
                    min: None,
                    max: Some(opts.max_rel_err_pct),
                    pass: err <= opts.max_rel_err_pct,
                    note: format!(
                        "largest |P̂1 − P1|/|P1| over entries with coherence ≥ {}: at {:.0} Hz, {}",
                        opts.compare_min_coherence, freqs[f], outputs[i]
                    ),
                },
                None => MetricResult {
                    value: None,
                    min: None,
                    max: Some(opts.max_rel_err_pct),
                    pass: false,
                    note: format!("no P1 entry has coherence ≥ {}", opts.compare_min_coherence),
                },
            },
        );
    }
    if let Some(why) = &p1_refused {
        metrics.insert(
            "p1_max_rel_err_pct".into(),
            MetricResult {
                value: None,
                min: None,
                max: Some(opts.max_rel_err_pct),
                pass: false,
                note: format!("P1 refused: {}", why.lines().next().unwrap_or("")),
            },
        );
    }
    let above = p2
        .coherence
        .iter()
        .filter(|&&c| c >= opts.compare_min_coherence)
        .count();
    metrics.insert(
        "min_coherence".into(),
        MetricResult {
            value: Some(min_coh),
            min: None,
            max: None,
            pass: true,
            note: format!(
                "smallest γ² of P2; {above} of {} entries have γ² ≥ {}",
                p2.coherence.len(),
                opts.compare_min_coherence
            ),
        },
    );
    metrics.insert(
        "experiment_s".into(),
        MetricResult {
            value: Some(experiment_s),
            min: None,
            max: None,
            pass: true,
            note: format!(
                "{} experiments × ({} transient + {} averaged) periods of {} samples at {} Hz (bus time)",
                experiments.len(),
                opts.transient_periods,
                opts.periods,
                n,
                fs
            ),
        },
    );
    metrics.insert(
        "speedup".into(),
        MetricResult {
            value: Some(experiment_s / wall_total.max(1e-9)),
            min: None,
            max: None,
            pass: true,
            note: format!(
                "experiment time / wall time ({experiment_s:.1} s in {wall_total:.2} s; {})",
                if opts.sim_time {
                    "virtual time"
                } else {
                    "paced to the wall clock"
                }
            ),
        },
    );

    // Bode plots (a missing font or backend failure is a warning, not a lost identification).
    let bode_dir = opts.out.join("bode");
    std::fs::create_dir_all(&bode_dir).map_err(|e| io_err(&bode_dir, e))?;
    let mut plot_list: Vec<(&Frf, Option<&Frf>)> = vec![(&p2, true_p2.as_ref())];
    if let Some((p, _)) = &p1 {
        plot_list.push((p, true_p1.as_ref()));
    }
    for (est, tr) in plot_list {
        match bode::write_all(est, tr, &bode_dir) {
            Ok(list) => {
                for p in list {
                    files.insert(
                        format!(
                            "bode/{}",
                            p.file_name()
                                .map(|s| s.to_string_lossy().to_string())
                                .unwrap_or_default()
                        ),
                        p.display().to_string(),
                    );
                }
            }
            Err(e) => eprintln!("warning: Bode plots of {} not written: {e}", est.name),
        }
    }

    // run.mcap: the last experiment's record with the FRF files attached.
    if let Some(src) = &last_record {
        let mut att = Vec::new();
        for key in ["frf.json", "frf.csv", "p1.json", "p1.csv", "true-frf.json"] {
            if let Some(p) = files.get(key) {
                let data = std::fs::read(p).map_err(|e| io_err(Path::new(p), e))?;
                let media = if key.ends_with(".json") {
                    "application/json"
                } else {
                    "text/csv"
                };
                att.push((key.to_string(), media.to_string(), data));
            }
        }
        let dst = opts.out.join("run.mcap");
        copy_with_attachments(src, &dst, &att)?;
        files.insert("record".into(), dst.display().to_string());
    }

    let pass = metrics.values().all(|m| m.pass);
    let summary = IdentifySummary {
        schema: "hilbench.identify/1",
        scenario: sc.scenario.name.clone(),
        bus: bus_desc,
        plant_clock,
        period_samples: n,
        periods: opts.periods,
        transient_periods: opts.transient_periods,
        frequencies: (freqs.len(), freqs[0], freqs[freqs.len() - 1]),
        inputs: inputs.iter().map(|s| s.to_string()).collect(),
        outputs: outputs.iter().map(|s| s.to_string()).collect(),
        experiments,
        metrics,
        files,
        pass,
    };
    write_summary(&summary, &opts.out)?;
    Ok(IdentifyReport {
        summary,
        p2,
        p1: p1.map(|(p, _)| p),
        true_p2,
    })
}

fn write_summary(summary: &IdentifySummary, out: &Path) -> Result<(), BenchError> {
    let path = out.join("summary.json");
    let json = serde_json::to_string_pretty(summary).map_err(|e| io_err(&path, e))?;
    std::fs::write(&path, json).map_err(|e| io_err(&path, e))
}

fn write_frf(
    frf: &Frf,
    dir: &Path,
    stem: &str,
    files: &mut BTreeMap<String, String>,
) -> Result<(), BenchError> {
    let j = dir.join(format!("{stem}.json"));
    let c = dir.join(format!("{stem}.csv"));
    calibration::frf_file::write_json(frf, &j).map_err(calib_err)?;
    calibration::frf_file::write_csv(frf, &c).map_err(calib_err)?;
    files.insert(format!("{stem}.json"), j.display().to_string());
    files.insert(format!("{stem}.csv"), c.display().to_string());
    Ok(())
}

/// DIR/data/<frf>-<k>.csv: sample index, every input, every output (shortest round-trip decimal).
fn write_data(
    dir: &Path,
    frf: &str,
    exps: &[Experiment],
    inputs: &[&str],
    outputs: &[&str],
    files: &mut BTreeMap<String, String>,
) -> Result<(), BenchError> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    for (k, e) in exps.iter().enumerate() {
        let path = dir.join(format!("{}-{k}.csv", frf.to_lowercase()));
        let mut s = String::from("n");
        for name in inputs.iter().chain(outputs) {
            s.push(',');
            s.push_str(name);
        }
        s.push('\n');
        let len = e.inputs.first().map(|c| c.len()).unwrap_or(0);
        for t in 0..len {
            let _ = write!(s, "{t}");
            for ch in e.inputs.iter().chain(&e.outputs) {
                let _ = write!(s, ",{}", ch[t]);
            }
            s.push('\n');
        }
        std::fs::write(&path, s).map_err(|e| io_err(&path, e))?;
        files.insert(
            format!("data/{}-{k}.csv", frf.to_lowercase()),
            path.display().to_string(),
        );
    }
    Ok(())
}

/// Copy an MCAP record to `dst`, adding attachments (name, media type, bytes).
fn copy_with_attachments(
    src: &Path,
    dst: &Path,
    extra: &[(String, String, Vec<u8>)],
) -> Result<(), BenchError> {
    use mcap::read::{ChunkFlattener, Options};
    use mcap::records::Record;
    use std::borrow::Cow;
    let buf = std::fs::read(src).map_err(|e| io_err(src, e))?;
    let file = std::fs::File::create(dst).map_err(|e| io_err(dst, e))?;
    let merr = |p: &Path, e: mcap::McapError| BenchError::Recorder(RecorderError::mcap(p, e));
    let mut out = mcap::WriteOptions::new()
        .profile("hilbench")
        .library("hilbench identify")
        .create(std::io::BufWriter::new(file))
        .map_err(|e| merr(dst, e))?;
    let reader = ChunkFlattener::new_with_options(&buf, Options::IgnoreEndMagic.into())
        .map_err(|e| merr(src, e))?;
    for rec in reader {
        match rec.map_err(|e| merr(src, e))? {
            Record::Schema { header, data } => {
                out.add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(|e| merr(dst, e))?;
            }
            Record::Channel(ch) => {
                out.add_channel_with_id(
                    ch.id,
                    ch.schema_id,
                    &ch.topic,
                    &ch.message_encoding,
                    &ch.metadata,
                )
                .map_err(|e| merr(dst, e))?;
            }
            Record::Message { header, data } => {
                out.write_to_known_channel(&header, &data)
                    .map_err(|e| merr(dst, e))?;
            }
            Record::Metadata(m) => out.write_metadata(&m).map_err(|e| merr(dst, e))?,
            Record::Attachment { header, data, .. } => {
                out.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: Cow::Borrowed(&data),
                })
                .map_err(|e| merr(dst, e))?;
            }
            Record::DataEnd(_) => break,
            _ => {}
        }
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    for (name, media, data) in extra {
        out.attach(&mcap::Attachment {
            log_time: now,
            create_time: now,
            name: name.clone(),
            media_type: media.clone(),
            data: Cow::Borrowed(data),
        })
        .map_err(|e| merr(dst, e))?;
    }
    out.finish().map_err(|e| merr(dst, e))?;
    Ok(())
}

/// Without the `plots` feature (the static guest binary) no Bode plots are drawn.
#[cfg(not(feature = "plots"))]
pub mod bode {
    use calibration::Frf;
    use std::path::{Path, PathBuf};

    /// Refuses: this binary was built without the `plots` feature.
    pub fn write_all(
        _est: &Frf,
        _truth: Option<&Frf>,
        _dir: &Path,
    ) -> Result<Vec<PathBuf>, String> {
        Err("this bench was built without the `plots` feature".into())
    }
}

/// Bode plots with plotters: magnitude (dB) over phase (deg), log frequency axis.
#[cfg(feature = "plots")]
pub mod bode {
    use calibration::Frf;
    use plotters::coord::Shift;
    use plotters::prelude::*;
    use std::path::{Path, PathBuf};

    /// (frequency Hz, value) points of one curve.
    type Series = Vec<(f64, f64)>;

    fn db(x: f64) -> f64 {
        20.0 * x.max(1e-300).log10()
    }

    /// Unwrapped phase, degrees.
    fn unwrap_deg(v: &[f64]) -> Vec<f64> {
        let mut out: Vec<f64> = Vec::with_capacity(v.len());
        let mut offset: f64 = 0.0;
        for (k, &p) in v.iter().enumerate() {
            if k > 0 {
                let d = p + offset - out[k - 1];
                if d > 180.0 {
                    offset -= 360.0 * ((d + 180.0) / 360.0).floor();
                } else if d < -180.0 {
                    offset += 360.0 * ((-d + 180.0) / 360.0).floor();
                }
            }
            out.push(p + offset);
        }
        out
    }

    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, Shift>,
        est: &Frf,
        truth: Option<&Frf>,
        i: usize,
        j: usize,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| format!("{x:?}");
        root.fill(&WHITE).map_err(e)?;
        let (upper, lower) = root.split_vertically((55).percent());
        let f = &est.frequencies_hz;
        let (f0, f1) = (f[0], f[f.len() - 1]);
        let series = |frf: &Frf| -> (Series, Series) {
            let mag = (0..f.len())
                .map(|k| (f[k], db(frf.at(k, i, j).norm())))
                .collect();
            let ph: Vec<f64> = (0..f.len())
                .map(|k| frf.at(k, i, j).arg().to_degrees())
                .collect();
            let ph = unwrap_deg(&ph)
                .into_iter()
                .enumerate()
                .map(|(k, p)| (f[k], p))
                .collect();
            (mag, ph)
        };
        let (m_est, p_est) = series(est);
        let tr = truth.map(series);
        let noise: Vec<(f64, f64)> = (0..f.len())
            .map(|k| (f[k], db(est.noise_std[est.index(k, i, j)])))
            .collect();
        let all_m = m_est
            .iter()
            .chain(tr.iter().flat_map(|t| t.0.iter()))
            .map(|p| p.1);
        let (mut lo, mut hi) = all_m.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        lo = lo.max(hi - 160.0) - 5.0;
        hi += 5.0;
        let all_p = p_est
            .iter()
            .chain(tr.iter().flat_map(|t| t.1.iter()))
            .map(|p| p.1);
        let (plo, phi) = all_p.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        let title = format!(
            "{}: {} ← {}  [({})/({})]",
            est.name,
            est.outputs[i].name,
            est.inputs[j].name,
            est.outputs[i].unit,
            est.inputs[j].unit
        );
        let mut chart = ChartBuilder::on(&upper)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(20)
            .y_label_area_size(60)
            .build_cartesian_2d((f0..f1).log_scale(), lo..hi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .y_desc("magnitude (dB)")
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(noise, RGBColor(170, 170, 170)))
            .map_err(e)?
            .label("noise std of the estimate")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(170, 170, 170)));
        if let Some((m, _)) = &tr {
            chart
                .draw_series(LineSeries::new(m.clone(), RED.stroke_width(3)))
                .map_err(e)?
                .label("true (emulator model)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        }
        chart
            .draw_series(LineSeries::new(m_est, BLUE))
            .map_err(e)?
            .label("estimate, eq. (9)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
        let mut chart = ChartBuilder::on(&lower)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d((f0..f1).log_scale(), (plo - 10.0)..(phi + 10.0))
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("phase (deg)")
            .draw()
            .map_err(e)?;
        if let Some((_, p)) = &tr {
            chart
                .draw_series(LineSeries::new(p.clone(), RED.stroke_width(3)))
                .map_err(e)?;
        }
        chart.draw_series(LineSeries::new(p_est, BLUE)).map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }

    /// One PNG and one SVG per channel pair in `dir`; returns the files written.
    pub fn write_all(est: &Frf, truth: Option<&Frf>, dir: &Path) -> Result<Vec<PathBuf>, String> {
        let mut out = Vec::new();
        for i in 0..est.n_outputs() {
            for j in 0..est.n_inputs() {
                let stem = format!(
                    "{}_{}__{}",
                    est.name, est.outputs[i].name, est.inputs[j].name
                );
                let png = dir.join(format!("{stem}.png"));
                let svg = dir.join(format!("{stem}.svg"));
                draw(
                    BitMapBackend::new(&png, (900, 700)).into_drawing_area(),
                    est,
                    truth,
                    i,
                    j,
                )
                .map_err(|e| format!("{}: {e}", png.display()))?;
                draw(
                    SVGBackend::new(&svg, (900, 700)).into_drawing_area(),
                    est,
                    truth,
                    i,
                    j,
                )
                .map_err(|e| format!("{}: {e}", svg.display()))?;
                out.push(png);
                out.push(svg);
            }
        }
        Ok(out)
    }
}
