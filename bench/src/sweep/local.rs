//! The local executor: a pool of worker processes, each running one point
//! (`bench sweep SWEEP --point I`, this same executable), with a progress bar
//! over points. A point's standard output and error go to its log.txt.

use super::plan::Plan;
use super::point::{point_args, point_dir, read_record};
use super::{SweepError, SweepOptions};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Default worker count: the machine's cores.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

fn spawn(
    exe: &std::path::Path,
    plan: &Plan,
    o: &SweepOptions,
    i: usize,
) -> Result<Child, SweepError> {
    let dir = point_dir(&o.out, i);
    std::fs::create_dir_all(&dir)
        .map_err(|e| SweepError::Io(format!("{}: cannot create: {e}", dir.display())))?;
    let log_path = dir.join("log.txt");
    let log = std::fs::File::create(&log_path)
        .map_err(|e| SweepError::Io(format!("{}: {e}", log_path.display())))?;
    let log2 = log
        .try_clone()
        .map_err(|e| SweepError::Io(format!("{}: {e}", log_path.display())))?;
    Command::new(exe)
        .args(point_args(plan, &o.out, i))
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log2)
        .spawn()
        .map_err(|e| SweepError::Io(format!("cannot start {}: {e}", exe.display())))
}

/// Run `todo` (point indices) with `o.jobs` workers; returns when all exited.
pub fn run(plan: &Plan, o: &SweepOptions, todo: &[usize]) -> Result<(), SweepError> {
    if todo.is_empty() {
        return Ok(());
    }
    let mut jobs = o.jobs.unwrap_or_else(default_jobs).max(1);
    if !plan.simulated() && jobs > 1 {
        eprintln!(
            "sweep {}: the runs use a real bus (wall-clock timing): running one point at a time (--jobs {jobs} ignored)",
            plan.sweep.file.name
        );
        jobs = 1;
    }
    let exe = std::env::current_exe().map_err(|e| {
        SweepError::Io(format!("cannot find this executable to spawn workers: {e}"))
    })?;
    let bar = if o.progress {
        let b = indicatif::ProgressBar::new(todo.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:40}] {pos}/{len} points ({eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(format!("{} ({jobs} jobs)", plan.sweep.file.name));
        Some(b)
    } else {
        None
    };
    let (mut failed, mut erred) = (0usize, 0usize);
    let mut queue = todo.iter().copied();
    let mut running: Vec<(usize, Child)> = Vec::new();
    loop {
        while running.len() < jobs {
            let Some(i) = queue.next() else { break };
            match spawn(&exe, plan, o, i) {
                Ok(child) => running.push((i, child)),
                Err(e) => {
                    // This point cannot start (its folder, its log): the merge
                    // records it as missing; the others go on.
                    erred += 1;
                    let msg = format!("point {i}: cannot start: {e}");
                    match &bar {
                        Some(b) => {
                            b.println(msg);
                            b.inc(1);
                        }
                        None => eprintln!("{msg}"),
                    }
                }
            }
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
        let mut k = 0;
        while k < running.len() {
            let done = match running[k].1.try_wait() {
                Ok(Some(st)) => Some(st.code()),
                Ok(None) => None,
                Err(_) => Some(None),
            };
            let Some(code) = done else {
                k += 1;
                continue;
            };
            let (i, _) = running.swap_remove(k);
            let rec = read_record(&o.out, i);
            let status = rec
                .as_ref()
                .map(|r| r.outcome.status.clone())
                .unwrap_or_else(|| "missing".into());
            match status.as_str() {
                "pass" => {}
                "fail" => failed += 1,
                _ => {
                    erred += 1;
                    let msg = format!(
                        "point {i}: {status} (exit {}): {}; log {}",
                        code.map(|c| c.to_string())
                            .unwrap_or_else(|| "by signal".into()),
                        rec.and_then(|r| r.outcome.error)
                            .unwrap_or_else(|| "no point.json written".into()),
                        point_dir(&o.out, i).join("log.txt").display()
                    );
                    match &bar {
                        Some(b) => b.println(msg),
                        None => eprintln!("{msg}"),
                    }
                }
            }
            if let Some(b) = &bar {
                b.inc(1);
                b.set_message(format!(
                    "{} ({jobs} jobs, {failed} failed, {erred} errors)",
                    plan.sweep.file.name
                ));
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    Ok(())
}
