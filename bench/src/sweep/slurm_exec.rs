//! The Slurm executor: the points without a complete marker become one job
//! array ([`crate::slurm`]), each task running `bench sweep SWEEP --point
//! $SLURM_ARRAY_TASK_ID` into the shared DIR; the points that did not
//! complete are resubmitted once; each task's log is then copied to its
//! point's log.txt, and the merge runs as for the local executor.

use super::plan::Plan;
use super::point::{point_dir, read_record};
use super::{SweepError, SweepOptions};
use crate::slurm::{ArrayJob, SlurmOptions};
use std::path::{Path, PathBuf};

fn absolute(p: &Path) -> Result<PathBuf, SweepError> {
    std::path::absolute(p).map_err(|e| SweepError::Io(format!("{}: {e}", p.display())))
}

/// The array job running `indices` of `plan` into `out`.
pub fn array_job(plan: &Plan, o: &SweepOptions, indices: &[usize]) -> Result<ArrayJob, SweepError> {
    let out = absolute(&o.out)?;
    let mut args = vec![
        "sweep".to_string(),
        absolute(&plan.sweep.path)?.display().to_string(),
    ];
    for (k, v) in &plan.cli_sets {
        args.push("--set".into());
        args.push(format!("{k}={v}"));
    }
    args.push("--out".into());
    args.push(out.display().to_string());
    let max_parallel = if plan.simulated() {
        o.max_parallel.unwrap_or(0)
    } else {
        eprintln!(
            "sweep {}: the runs use a real bus (wall-clock timing): one array task at a time (%1)",
            plan.sweep.file.name
        );
        1
    };
    Ok(ArrayJob {
        name: format!("hilbench-{}", plan.sweep.file.name),
        bench_exe: std::env::current_exe()
            .map_err(|e| SweepError::Io(format!("cannot find this executable: {e}")))?,
        args,
        indices: indices.to_vec(),
        max_parallel,
        log_dir: out.join("slurm"),
        workdir: std::env::current_dir()
            .map_err(|e| SweepError::Io(format!("no working directory: {e}")))?,
    })
}

fn slurm_err(e: crate::slurm::SlurmError) -> SweepError {
    SweepError::Io(e.to_string())
}

/// The batch script `--dry-run` prints.
pub fn dry_run(plan: &Plan, o: &SweepOptions, todo: &[usize]) -> Result<String, SweepError> {
    let job = array_job(plan, o, todo)?;
    let opts = SlurmOptions {
        dry_run: true,
        ..SlurmOptions::default()
    };
    crate::slurm::submit_and_wait(&job, &opts)
        .map(|r| r.script)
        .map_err(slurm_err)
}

/// Submit `todo`, wait, resubmit the points that did not complete once.
pub fn run(plan: &Plan, o: &SweepOptions, todo: &[usize]) -> Result<(), SweepError> {
    if todo.is_empty() {
        return Ok(());
    }
    crate::slurm::check_reachable().map_err(slurm_err)?;
    for &i in todo {
        let d = point_dir(&o.out, i);
        std::fs::create_dir_all(&d)
            .map_err(|e| SweepError::Io(format!("{}: cannot create: {e}", d.display())))?;
    }
    let mut pending = todo.to_vec();
    for attempt in 0..2 {
        let job = array_job(plan, o, &pending)?;
        eprintln!(
            "sweep {}: submitting {} points as one Slurm array{}",
            plan.sweep.file.name,
            pending.len(),
            if attempt > 0 {
                " (resubmission of the failed points)"
            } else {
                ""
            }
        );
        let outcome =
            crate::slurm::submit_and_wait(&job, &SlurmOptions::default()).map_err(slurm_err)?;
        for &i in &pending {
            let src = job.task_log(i);
            if src.is_file() {
                let dst = point_dir(&o.out, i).join("log.txt");
                let _ = std::fs::copy(&src, &dst);
            }
        }
        let not_done: Vec<usize> = pending
            .iter()
            .copied()
            .filter(|i| !read_record(&o.out, *i).is_some_and(|r| r.complete()))
            .collect();
        eprintln!(
            "sweep {}: Slurm job {} done in {:.1} s; {} of {} points without a complete result{}",
            plan.sweep.file.name,
            outcome.job_id.map(|j| j.to_string()).unwrap_or_default(),
            outcome.elapsed.as_secs_f64(),
            not_done.len(),
            pending.len(),
            if !not_done.is_empty() && attempt == 0 {
                ": resubmitting them once"
            } else {
                ""
            }
        );
        for i in &not_done {
            if let Some(t) = outcome.tasks.get(i) {
                eprintln!(
                    "  point {i}: {:?} exit {:?} signal {:?} {} (log {})",
                    t.state,
                    t.exit_code,
                    t.signal,
                    t.reason,
                    job.task_log(*i).display()
                );
            }
        }
        if not_done.is_empty() {
            break;
        }
        pending = not_done;
    }
    Ok(())
}
