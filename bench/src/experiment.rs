//! One scenario run with the experiment its controller belongs to: the one
//! place that decides how a scenario is run, used by `bench run` and by every
//! sweep point (`bench sweep … --point I`), so a point produces the same
//! outputs (summary.json, run.mcap, the experiment's report.html) as the run.
//!
//! - MIVIDA LPV scenarios (`controller.kind = "mivida_lpv"`, or `--controller`
//!   / `--rho-hz` given): [`crate::lpv_experiment`], open and closed loop,
//!   its own report.
//! - Robot scenarios: the run, then [`crate::robot_report`] from the
//!   controller side's per-cycle samples.
//! - Everything else: the run.

use crate::run::{FaultOptions, RunOptions};
use crate::summary::Summary;
use crate::BenchError;
use std::path::PathBuf;

/// What to run.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    /// The run itself.
    pub run: RunOptions,
    /// Injected faults and seed.
    pub faults: FaultOptions,
    /// MIVIDA LPV controller file (`--controller`).
    pub controller: Option<PathBuf>,
    /// MIVIDA fixed disturbance frequency, Hz (`--rho-hz`).
    pub rho_hz: Option<f64>,
}

/// A finished experiment.
#[derive(Debug)]
pub struct Outcome {
    /// The run's summary (as written to summary.json).
    pub summary: Summary,
    /// The experiment's own report, when it writes one besides the run's outputs.
    pub report: Option<PathBuf>,
}

/// Runs the scenario as its experiment asks (module doc).
pub async fn run(o: ExperimentOptions) -> Result<Outcome, BenchError> {
    // A scenario that does not load is reported by the run itself, with its
    // file and field: here it only means "no experiment of its own".
    let loaded = crate::scenario::load(&o.run.scenario).ok();
    let lpv = loaded
        .as_ref()
        .is_some_and(|sc| sc.scenario.controller.kind == "mivida_lpv");
    // The autopilot with its run-time tables from a file (`--controller FILE`,
    // crate::design::autopilot_tables): built here, flown by the run.
    if let (Some(sc), Some(path)) = (
        loaded
            .as_ref()
            .filter(|sc| sc.scenario.controller.kind == "autopilot"),
        o.controller.as_ref(),
    ) {
        if o.rho_hz.is_some() {
            return Err(BenchError::Config(
                "--rho-hz is for the MIVIDA LPV scenarios, not the autopilot".into(),
            ));
        }
        let c: Option<Box<dyn controllers::Controller>> =
            if o.run.side == crate::run::Side::Emulators {
                None
            } else {
                Some(Box::new(crate::graph::autopilot(sc, Some(path))?))
            };
        let (summary, _, _, _) = crate::run::run_with_samples_faulted(o.run, c, o.faults).await?;
        return Ok(Outcome {
            summary,
            report: None,
        });
    }
    if lpv || o.controller.is_some() || o.rho_hz.is_some() {
        let summary = crate::lpv_experiment::run(crate::lpv_experiment::LpvRunOptions {
            run: o.run,
            faults: o.faults,
            controller: o.controller,
            rho_hz: o.rho_hz,
        })
        .await?;
        return Ok(Outcome {
            summary,
            report: None,
        });
    }
    if let Some(sc) = loaded.filter(crate::robot_report::applies) {
        // The robot's report replays the run's per-cycle samples.
        let out_dir = o.run.out.clone();
        let (summary, samples, names, _) =
            crate::run::run_with_samples_faulted(o.run, None, o.faults).await?;
        let report = crate::robot_report::write(&sc, &summary, &samples, &names, &out_dir)?;
        return Ok(Outcome { summary, report });
    }
    let summary = crate::run::run_faulted(o.run, o.faults).await?;
    Ok(Outcome {
        summary,
        report: None,
    })
}
