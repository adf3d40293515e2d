//! Sweep files (TOML): a scenario and what varies over it.
//!
//! ```toml
//! name = "autopilot-monte-carlo"
//! scenario = "autopilot-robust"
//! seed = 2024            # seed of the random draws
//! draws = 200            # random draws (a product axis of their own)
//!
//! [set]                  # fixed for every point (same keys as --set)
//! duration_s = 3.5
//!
//! [[param]]              # a grid
//! key = "rho_hz"
//! grid = { start = 35.0, stop = 85.0, step = 5.0 }
//!
//! [[param]]              # a list
//! key = "fault"
//! values = ["drop:p=0.01", "silent@2+0.5"]
//!
//! [[param]]              # a seeded random draw
//! key = "emulator.airframe.scale.c_m"
//! random = { dist = "uniform_rel", pct = 25.0 }
//! ```
//!
//! docs/sweeps.md documents every field.

use super::SweepError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A grid `start, start + step, …` up to `stop` (inclusive, within 1e-9 of a step).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridDecl {
    /// First value, in the parameter's unit.
    pub start: f64,
    /// Last value (inclusive), in the parameter's unit.
    pub stop: f64,
    /// Increment, in the parameter's unit (> 0).
    pub step: f64,
}

/// A random distribution of one parameter.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomDecl {
    /// `uniform_rel` (base·(1 + u), u uniform in ±`pct` %), `uniform` (in
    /// [`min`, `max`]), `normal` (`mean`, `sd`), `normal_rel` (base·(1 + n),
    /// n normal with standard deviation `pct` %).
    pub dist: String,
    /// Relative half-width (`uniform_rel`) or standard deviation (`normal_rel`), %.
    #[serde(default)]
    pub pct: Option<f64>,
    /// `uniform`: lower end, in the parameter's unit.
    #[serde(default)]
    pub min: Option<f64>,
    /// `uniform`: upper end, in the parameter's unit.
    #[serde(default)]
    pub max: Option<f64>,
    /// `normal`: mean, in the parameter's unit.
    #[serde(default)]
    pub mean: Option<f64>,
    /// `normal`: standard deviation, in the parameter's unit.
    #[serde(default)]
    pub sd: Option<f64>,
}

/// One varied parameter: exactly one of `grid`, `values`, `random`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamDecl {
    /// A dotted path into the scenario file (`emulator.airframe.scale.c_m`,
    /// `emulator.pmas.0.resonance_hz`) or a run option (`rho_hz`,
    /// `controller`, `fault`, `bus`).
    pub key: String,
    /// A grid.
    #[serde(default)]
    pub grid: Option<GridDecl>,
    /// An explicit list (numbers, strings, booleans).
    #[serde(default)]
    pub values: Option<Vec<toml::Value>>,
    /// A seeded random draw (one value per draw).
    #[serde(default)]
    pub random: Option<RandomDecl>,
}

/// What the report shows beside the scenario's bounded metrics.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportDecl {
    /// Extra figures per point: name → JSON pointer into the point's
    /// summary.json (e.g. `"/mivida_lpv/attenuation_db/0"`).
    #[serde(default)]
    pub figures: BTreeMap<String, String>,
}

/// A whole sweep file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Sweep name.
    pub name: String,
    /// One line for `bench list`.
    #[serde(default)]
    pub description: String,
    /// Scenario name (built-in) or path, relative to the working directory.
    pub scenario: String,
    /// Seed of the random draws.
    #[serde(default)]
    pub seed: u64,
    /// Number of random draws (needed when a parameter is random; `--set draws=N`).
    #[serde(default)]
    pub draws: Option<usize>,
    /// Values fixed for every point (same keys and meaning as `--set`).
    #[serde(default)]
    pub set: toml::Table,
    /// Parameters the user must give (`--set KEY=…`): key → hint shown when absent.
    #[serde(default)]
    pub required: BTreeMap<String, String>,
    /// The varied parameters.
    #[serde(default, rename = "param")]
    pub params: Vec<ParamDecl>,
    /// Report extras.
    #[serde(default)]
    pub report: ReportDecl,
}

/// A sweep file and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedSweep {
    /// The parsed file.
    pub file: SweepFile,
    /// The path it was read from.
    pub path: PathBuf,
}

/// Find a sweep by path or by name in `sweeps/` beside the working directory.
pub fn resolve(name_or_path: &str) -> Result<PathBuf, SweepError> {
    let p = Path::new(name_or_path);
    if p.is_file() {
        return Ok(p.to_path_buf());
    }
    let local = Path::new("sweeps").join(format!("{name_or_path}.toml"));
    if local.is_file() {
        return Ok(local);
    }
    Err(SweepError::Input(format!(
        "unknown sweep '{name_or_path}': no such file, and no sweeps/{name_or_path}.toml (known: {})",
        list()
            .into_iter()
            .map(|(p, _)| p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default())
            .collect::<Vec<_>>()
            .join(", ")
    )))
}

/// Load a sweep file by path or name.
pub fn load(name_or_path: &str) -> Result<LoadedSweep, SweepError> {
    let path = resolve(name_or_path)?;
    let text = std::fs::read_to_string(&path)
        .map_err(|e| SweepError::Input(format!("{}: cannot read: {e}", path.display())))?;
    let file: SweepFile =
        toml::from_str(&text).map_err(|e| SweepError::Input(format!("{}: {e}", path.display())))?;
    Ok(LoadedSweep { file, path })
}

/// The sweep files in `sweeps/` beside the working directory (path, parse result).
pub fn list() -> Vec<(PathBuf, Result<SweepFile, String>)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir("sweeps")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect()
        })
        .unwrap_or_default();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let r = std::fs::read_to_string(&p)
                .map_err(|e| e.to_string())
                .and_then(|t| toml::from_str::<SweepFile>(&t).map_err(|e| e.to_string()));
            (p, r)
        })
        .collect()
}
