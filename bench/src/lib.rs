//! hilbench's bench: the CLI's library half.
//!
//! - [`scenario`]: scenario files (TOML), the static node graph of an experiment.
//! - [`graph`]: builds drivers, controller, reference and emulators from a scenario.
//! - [`runner`]: the controller side's 1 kHz cycle and the emulator side's host loop.
//! - [`rt`]: real-time setup of the cycle thread (mlockall, SCHED_FIFO).
//! - [`run`]: one run end to end (buses, threads, progress, outputs); [`experiment`]: which run a scenario's experiment is (LPV, robot report, plain), for `bench run` and sweep points.
//! - [`identify`]: the FRF identification experiment (`bench identify`).
//! - [`lpv_experiment`], [`lpv_report`]: the MIVIDA LPV experiments (`bench run mivida-fixed --controller …`) and their HTML report.
//! - [`recorder`]: the MCAP recorder behind a lock-free ring; [`export`]: candump export.
//! - [`slurm`]: Slurm job arrays for `bench sweep --executor slurm` (sbatch, squeue, scancel).
//! - [`summary`], [`stats`], [`metrics`], [`busload`]: what a run measured; [`cycle_log`]: the cycles kept in bounded memory.
//! - [`sweep`]: sweeps and Monte Carlo campaigns over a scenario (`bench sweep`).
pub mod busload;
pub mod canopen_cli;
pub mod cli;
pub mod cycle_log;
pub mod design;
pub mod experiment;
pub mod export;
pub mod faults;
pub mod graph;
pub mod hosted;
pub mod identify;
pub mod lpv_experiment;
pub mod lpv_report;
pub mod metrics;
pub mod recorder;
pub mod robot_report;
pub mod rt;
pub mod run;
pub mod runner;
pub mod scenario;
pub mod slurm;
pub mod stats;
pub mod summary;
pub mod svg_plot;
pub mod sweep;

use thiserror::Error;

/// Errors of the bench; each names the file, field, bus or frame involved.
#[derive(Debug, Error)]
pub enum BenchError {
    /// A scenario file is wrong.
    #[error("{0}")]
    Scenario(String),
    /// Options or graph do not fit together.
    #[error("{0}")]
    Config(String),
    /// A bus could not be opened or failed.
    #[error(transparent)]
    Bus(#[from] drivers::BusError),
    /// The recorder failed.
    #[error(transparent)]
    Recorder(#[from] recorder::RecorderError),
    /// File or thread trouble.
    #[error("{0}")]
    Io(String),
}
