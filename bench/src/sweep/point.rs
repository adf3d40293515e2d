//! One point of a sweep, run in this process (`bench sweep SWEEP --point I`),
//! and its completion marker `DIR/points/<I>/point.json` (docs/sweeps.md).

use super::plan::{describe, Plan};
use super::SweepError;
use crate::run::{BusChoice, FaultOptions, RunOptions, Side};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Schema of point.json.
pub const POINT_SCHEMA: &str = "hilbench.sweep-point/1";

/// One bounded metric of a point (as in its summary.json).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MetricCell {
    /// Measured value (None when it could not be computed).
    pub value: Option<f64>,
    /// Lower bound.
    pub min: Option<f64>,
    /// Upper bound.
    pub max: Option<f64>,
    /// Within bounds.
    pub pass: bool,
}

/// A point's outcome: what point.json and sweep.json's row have in common.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointOutcome {
    /// Point index.
    pub index: usize,
    /// `pass`, `fail` (a bound failed), `error` (did not run to the end) or,
    /// in sweep.json only, `missing` (no marker).
    pub status: String,
    /// The varied parameters' values.
    pub params: BTreeMap<String, serde_json::Value>,
    /// The draw index, for sweeps with random parameters.
    pub draw: Option<usize>,
    /// The scenario's bounded metrics.
    pub metrics: BTreeMap<String, MetricCell>,
    /// The sweep's `[report] figures` (JSON pointers into summary.json).
    pub figures: BTreeMap<String, Option<f64>>,
    /// Why the point erred.
    pub error: Option<String>,
    /// The command that reruns this point alone.
    pub command: String,
}

/// point.json: a point's outcome, as its run wrote it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointRecord {
    /// [`POINT_SCHEMA`].
    pub schema: String,
    /// The outcome (its fields sit at point.json's top level).
    #[serde(flatten)]
    pub outcome: PointOutcome,
    /// Wall time of the run, s (timing field: not part of the result).
    pub wall_s: f64,
}

impl PointRecord {
    /// Ran to the end, pass or fail (resuming skips it).
    pub fn complete(&self) -> bool {
        self.outcome.status == "pass" || self.outcome.status == "fail"
    }
}

/// DIR/points/<I>.
pub fn point_dir(out: &Path, index: usize) -> PathBuf {
    out.join("points").join(index.to_string())
}

/// Read DIR/points/<I>/point.json, if there is a readable one.
pub fn read_record(out: &Path, index: usize) -> Option<PointRecord> {
    let text = std::fs::read_to_string(point_dir(out, index).join("point.json")).ok()?;
    serde_json::from_str::<PointRecord>(&text)
        .ok()
        .filter(|r| r.schema == POINT_SCHEMA && r.outcome.index == index)
}

/// Quote one shell word when needed.
pub fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_./=:,@+-%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The bench arguments that run point `index` alone (after the program name).
pub fn point_args(plan: &Plan, out: &Path, index: usize) -> Vec<String> {
    let mut a = vec![
        "sweep".to_string(),
        plan.sweep.path.display().to_string(),
        "--point".into(),
        index.to_string(),
    ];
    for (k, v) in &plan.cli_sets {
        a.push("--set".into());
        a.push(format!("{k}={v}"));
    }
    a.push("--out".into());
    a.push(out.display().to_string());
    a
}

/// The shell command that reruns point `index`.
pub fn point_command(plan: &Plan, out: &Path, index: usize) -> String {
    std::iter::once("bench".to_string())
        .chain(point_args(plan, out, index).iter().map(|s| shell_word(s)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn write_atomic(path: &Path, text: &str) -> Result<(), SweepError> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| SweepError::Io(format!("{}: {e}", path.display())))
}

fn figure(summary: &serde_json::Value, pointer: &str) -> Option<f64> {
    summary.pointer(pointer).and_then(|v| v.as_f64())
}

/// Run point `index` into DIR/points/<I>/ and write its point.json last.
/// Returns the record (status `error` when the run failed: the error is in it).
pub fn run_point(plan: &Plan, out: &Path, index: usize) -> Result<PointRecord, SweepError> {
    let setup = plan.setup(index)?;
    let dir = point_dir(out, index);
    std::fs::create_dir_all(&dir)
        .map_err(|e| SweepError::Io(format!("{}: cannot create: {e}", dir.display())))?;
    let marker = dir.join("point.json");
    match std::fs::remove_file(&marker) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(SweepError::Io(format!("{}: {e}", marker.display()))),
    }
    let _ = std::fs::remove_file(dir.join("summary.json"));
    let sc_path = dir.join("scenario.toml");
    std::fs::write(&sc_path, &setup.scenario_text)
        .map_err(|e| SweepError::Io(format!("{}: {e}", sc_path.display())))?;
    eprintln!(
        "sweep {} point {index}/{}: {}",
        plan.sweep.file.name,
        plan.n_points,
        describe(&setup.params)
    );
    let bus = setup.run.bus.clone().unwrap_or(BusChoice::Sim);
    let opts = RunOptions {
        scenario: sc_path.display().to_string(),
        sim_time: bus == BusChoice::Sim,
        bus,
        duration_s: None,
        out: dir.clone(),
        side: Side::Both,
        progress: false,
    };
    let fo = FaultOptions {
        faults: setup.run.faults.clone(),
        seed: None,
        stop_on_alarm: None,
        plant_clock: None,
        plant_sync_timeout_ms: None,
    };
    let t0 = std::time::Instant::now();
    let result = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| crate::BenchError::Io(format!("cannot start the orchestration runtime: {e}")))
        .and_then(|rt| {
            rt.block_on(crate::experiment::run(
                crate::experiment::ExperimentOptions {
                    run: opts,
                    faults: fo,
                    controller: setup.run.controller.as_ref().map(PathBuf::from),
                    rho_hz: setup.run.rho_hz,
                },
            ))
        })
        .map(|o| o.summary);
    let mut rec = PointOutcome {
        index,
        status: "error".into(),
        params: setup
            .params
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::to_value(v).unwrap_or_default()))
            .collect(),
        draw: plan.draw_of(index),
        metrics: BTreeMap::new(),
        figures: BTreeMap::new(),
        error: None,
        command: point_command(plan, out, index),
    };
    let wall_s = t0.elapsed().as_secs_f64();
    match result {
        Ok(summary) => {
            rec.metrics = summary
                .metrics
                .iter()
                .map(|(k, m)| {
                    (
                        k.clone(),
                        MetricCell {
                            value: m.value,
                            min: m.min,
                            max: m.max,
                            pass: m.pass,
                        },
                    )
                })
                .collect();
            // The experiment's own figures are in summary.json as written.
            let written: serde_json::Value = std::fs::read_to_string(dir.join("summary.json"))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or_default();
            for (name, ptr) in &plan.sweep.file.report.figures {
                rec.figures.insert(name.clone(), figure(&written, ptr));
            }
            if summary.stopped != "completed" {
                rec.error = Some(format!("the run stopped early: {}", summary.stopped));
            } else {
                rec.status = if summary.pass { "pass" } else { "fail" }.into();
            }
        }
        Err(e) => rec.error = Some(e.to_string()),
    }
    let rec = PointRecord {
        schema: POINT_SCHEMA.into(),
        outcome: rec,
        wall_s,
    };
    let json = serde_json::to_string_pretty(&rec).map_err(|e| SweepError::Io(e.to_string()))?;
    write_atomic(&marker, &json)?;
    Ok(rec)
}
