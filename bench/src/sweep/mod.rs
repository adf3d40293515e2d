//! Sweeps and Monte Carlo campaigns (`bench sweep`, docs/sweeps.md).
//!
//! - [`file`]: sweep files (TOML): a scenario, grids, lists, random draws.
//! - [`plan`]: the sweep checked against its scenario; each point's parameters
//!   from the sweep seed and its index alone.
//! - [`point`]: one point run in this process, and its completion marker.
//! - [`local`]: the local executor, a pool of worker processes.
//! - [`merge`]: DIR/sweep.json, sweep.csv, junit.xml from the points' markers.
//! - [`interval`]: the pass rate's Wilson score interval.
//! - [`report`]: DIR/report.html with plots.
//! - [`slurm_exec`]: the Slurm executor (one job array, [`crate::slurm`]).

pub mod file;
pub mod interval;
pub mod local;
pub mod merge;
pub mod plan;
pub mod point;
pub mod report;
pub mod slurm_exec;

use std::path::PathBuf;
use thiserror::Error;

/// Errors of a sweep; each names the file, key or point involved.
#[derive(Debug, Error)]
pub enum SweepError {
    /// A sweep file, key or value is wrong (exit status 2, nothing run).
    #[error("{0}")]
    Input(String),
    /// File or process trouble.
    #[error("{0}")]
    Io(String),
}

impl SweepError {
    /// Prefix the message with where it came from.
    pub fn context(self, what: &str) -> SweepError {
        match self {
            SweepError::Input(m) => SweepError::Input(format!("{what}: {m}")),
            SweepError::Io(m) => SweepError::Io(format!("{what}: {m}")),
        }
    }
}

/// Which executor runs the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Executor {
    /// Worker processes on this machine.
    Local,
    /// One Slurm job array.
    Slurm,
}

/// Options of `bench sweep` (all points).
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Sweep name (in `sweeps/`) or path.
    pub sweep: String,
    /// `--set KEY=VALUE` pairs, in order.
    pub sets: Vec<(String, String)>,
    /// Output directory.
    pub out: PathBuf,
    /// Executor.
    pub executor: Executor,
    /// Worker processes (local; default: the number of cores).
    pub jobs: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
    /// Slurm: print the batch script, submit nothing.
    pub dry_run: bool,
    /// Slurm: at most this many array tasks at once (`%MAX`; default: all).
    pub max_parallel: Option<usize>,
}

/// The outcome of a whole sweep.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// The merged table.
    pub merged: merge::Merged,
    /// Points run by this invocation (the others were complete already).
    pub ran: usize,
}

impl SweepOutcome {
    /// 0: every point passed; 1: a point failed a bound; 2: a point erred or is missing.
    pub fn exit_code(&self) -> i32 {
        self.merged.exit_code()
    }
}

/// Run point `index` alone (`--point`): exit status 0, 1 or 2.
pub fn run_one(
    sweep: &str,
    sets: &[(String, String)],
    out: &std::path::Path,
    index: usize,
) -> Result<i32, SweepError> {
    let plan = plan::Plan::new(file::load(sweep)?, sets)?;
    let rec = point::run_point(&plan, out, index)?;
    if let Some(e) = &rec.outcome.error {
        eprintln!("error: point {index}: {e}");
    }
    Ok(match rec.outcome.status.as_str() {
        "pass" => 0,
        "fail" => 1,
        _ => 2,
    })
}

/// Run every point that has no complete marker yet, then merge. `None`:
/// a Slurm dry run (the batch script was printed, nothing ran).
pub fn run_all(o: &SweepOptions) -> Result<Option<SweepOutcome>, SweepError> {
    let plan = plan::Plan::new(file::load(&o.sweep)?, &o.sets)?;
    // Every point's scenario is checked before anything runs.
    for i in 0..plan.n_points {
        plan.setup(i)?;
    }
    std::fs::create_dir_all(o.out.join("points"))
        .map_err(|e| SweepError::Io(format!("{}: cannot create: {e}", o.out.display())))?;
    let todo: Vec<usize> = (0..plan.n_points)
        .filter(|i| !point::read_record(&o.out, *i).is_some_and(|r| r.complete()))
        .collect();
    eprintln!(
        "sweep {} over {} ({}): {} points, {} to run{}",
        plan.sweep.file.name,
        plan.scenario.scenario.name,
        plan.sweep.path.display(),
        plan.n_points,
        todo.len(),
        if todo.len() < plan.n_points {
            format!(" ({} complete already)", plan.n_points - todo.len())
        } else {
            String::new()
        }
    );
    match o.executor {
        Executor::Local if o.dry_run => {
            return Err(SweepError::Input(
                "--dry-run prints the Slurm batch script: use it with --executor slurm".into(),
            ))
        }
        Executor::Local => local::run(&plan, o, &todo)?,
        Executor::Slurm if o.dry_run => {
            print!("{}", slurm_exec::dry_run(&plan, o, &todo)?);
            return Ok(None);
        }
        Executor::Slurm => slurm_exec::run(&plan, o, &todo)?,
    }
    let merged = merge::merge(&plan, &o.out)?;
    report::write(&plan, &merged, &o.out)?;
    Ok(Some(SweepOutcome {
        merged,
        ran: todo.len(),
    }))
}
