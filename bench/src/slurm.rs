//! Slurm job arrays for `bench sweep --executor slurm` (issue 9, docs/slurm.md).
//!
//! A sweep of N points becomes one job array: `sbatch --array=<indices>%MAX`,
//! each array task running `BENCH ARGS… --point $SLURM_ARRAY_TASK_ID` (the point
//! contract of docs/sweeps.md). This module only talks to Slurm through its own
//! command-line tools (`sbatch`, `squeue`, `scancel`, `scontrol`, `sinfo`, and
//! `sacct` when accounting is on); it schedules nothing itself.
//!
//! - [`batch_script`]: the `#SBATCH` script of an [`ArrayJob`] (what `--dry-run` prints).
//! - [`submit_and_wait`]: submit with `sbatch --parsable`, wait (polling `squeue`, or
//!   `sbatch --wait`), and return each index's final [`TaskState`] in an [`ArrayOutcome`].
//!   A timeout or Ctrl-C (SIGINT/SIGTERM) cancels the array with `scancel`.
//! - [`check_reachable`]: is there a Slurm controller to submit to?
//!
//! Final states come from `squeue --states=all`, which lists finished jobs while the
//! controller still holds them (`MinJobAge`, 300 s by default; the test cluster of
//! tests/slurm/cluster.sh sets 3600 s). A job the controller has already purged is
//! looked up with `sacct` (when accounting is on); indices neither knows end as
//! [`TaskState::Unknown`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use thiserror::Error;

/// One job array: the same bench command for every index, one array task per index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArrayJob {
    /// Job name (`#SBATCH --job-name`), e.g. `hilbench-autopilot-monte-carlo`.
    pub name: String,
    /// The bench executable every task runs (an absolute path on a path all nodes share).
    pub bench_exe: PathBuf,
    /// The bench arguments before `--point`, e.g.
    /// `["sweep", SWEEP, "--set", "draws=16", "--out", DIR]`. Each is shell-quoted in the script.
    pub args: Vec<String>,
    /// The array indices (sweep point numbers) to run; any order, duplicates ignored.
    pub indices: Vec<usize>,
    /// At most this many tasks of the array run at once (`%MAX`); 0 means no limit.
    pub max_parallel: usize,
    /// Folder of the task logs: task I writes its stdout and stderr to `log_dir/I.log`
    /// ([`ArrayJob::task_log`]). The batch script itself is written to `log_dir/<name>.sbatch`.
    pub log_dir: PathBuf,
    /// The tasks' working directory (`#SBATCH --chdir`).
    pub workdir: PathBuf,
}

impl ArrayJob {
    /// The log file of array task `index`: `log_dir/<index>.log`.
    pub fn task_log(&self, index: usize) -> PathBuf {
        self.log_dir.join(format!("{index}.log"))
    }

    /// Where [`submit_and_wait`] writes the batch script: `log_dir/<name>.sbatch`.
    pub fn script_path(&self) -> PathBuf {
        self.log_dir
            .join(format!("{}.sbatch", sanitize_name(&self.name)))
    }
}

/// How [`submit_and_wait`] waits for the array to finish.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Submit with `sbatch --parsable --wait` and wait for that process to exit.
    /// sbatch polls the controller with a growing interval (up to 10 s here), so short
    /// arrays finish up to ≈ 10 s late; the final states then come from `squeue`.
    SbatchWait,
    /// Submit with `sbatch --parsable`, then poll `squeue` every
    /// [`SlurmOptions::poll_interval`] (default; the shortest latency).
    #[default]
    Poll,
}

/// Options of one submission.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmOptions {
    /// Do not contact Slurm: [`submit_and_wait`] returns the batch script in
    /// [`ArrayOutcome::script`] with no job id and no task states.
    pub dry_run: bool,
    /// How to wait for the array.
    pub wait: WaitMode,
    /// Interval between two `squeue` polls (and between checks of the timeout and of
    /// Ctrl-C in [`WaitMode::SbatchWait`]); default 250 ms.
    pub poll_interval: Duration,
    /// Extra `sbatch` arguments, passed before the script (e.g. `--partition=short`,
    /// `--time=00:10:00`, `--mem=1G`); they override the script's `#SBATCH` lines.
    pub extra_sbatch_args: Vec<String>,
    /// Cancel the array (`scancel`) and return [`SlurmError::Timeout`] when it has not
    /// finished this long after submission; `None` waits for ever.
    pub timeout: Option<Duration>,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        Self {
            dry_run: false,
            wait: WaitMode::Poll,
            poll_interval: Duration::from_millis(250),
            extra_sbatch_args: Vec::new(),
            timeout: None,
        }
    }
}

/// The state of one array task, as Slurm names it (`squeue -O State`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TaskState {
    /// Waiting for resources or for the `%MAX` throttle.
    Pending,
    /// Running (or completing, configuring, suspended: not finished yet).
    Running,
    /// Exited with status 0.
    Completed,
    /// Exited non-zero or was killed by a signal (Slurm's `FAILED`; see
    /// [`TaskOutcome::exit_code`] and [`TaskOutcome::signal`]).
    Failed,
    /// Cancelled (`scancel`, by us on timeout or Ctrl-C, or by an operator).
    Cancelled,
    /// Reached its time limit.
    Timeout,
    /// Ran out of memory.
    OutOfMemory,
    /// Its node failed.
    NodeFail,
    /// Another final state Slurm reports (`BOOT_FAIL`, `DEADLINE`, `PREEMPTED`, …).
    OtherFinal(String),
    /// Slurm no longer knows the task (purged after `MinJobAge`, no accounting).
    Unknown,
}

impl TaskState {
    /// Map a Slurm state name (`COMPLETED`, `FAILED`, `CANCELLED by 0`, `RUNNING`, …).
    pub fn from_slurm(name: &str) -> Self {
        let base = name
            .split_whitespace()
            .next()
            .unwrap_or("")
            .trim_end_matches('+');
        match base {
            "PENDING" | "REQUEUED" | "REQUEUE_FED" | "REQUEUE_HOLD" => Self::Pending,
            "RUNNING" | "COMPLETING" | "CONFIGURING" | "SUSPENDED" | "RESIZING" | "SIGNALING"
            | "STAGE_OUT" | "STOPPED" | "RESV_DEL_HOLD" | "SPECIAL_EXIT" => Self::Running,
            "COMPLETED" => Self::Completed,
            "FAILED" => Self::Failed,
            "CANCELLED" => Self::Cancelled,
            "TIMEOUT" => Self::Timeout,
            "OUT_OF_MEMORY" => Self::OutOfMemory,
            "NODE_FAIL" => Self::NodeFail,
            "" => Self::Unknown,
            other => Self::OtherFinal(other.to_string()),
        }
    }

    /// Has the task finished (any final state, or no longer known)?
    pub fn is_final(&self) -> bool {
        !matches!(self, Self::Pending | Self::Running)
    }
}

/// One array task's final (or last seen) state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskOutcome {
    /// The array index (sweep point).
    pub index: usize,
    /// Its state.
    pub state: TaskState,
    /// Exit status of the batch script when it exited (`bench sweep --point`: 0 pass,
    /// 1 a bound failed, 2 error), `None` when it did not exit by itself or is unknown.
    pub exit_code: Option<i32>,
    /// The signal that killed it, if one did.
    pub signal: Option<i32>,
    /// Slurm's reason field (`None`, `NonZeroExitCode`, `JobArrayTaskLimit`, …).
    pub reason: String,
}

/// What [`submit_and_wait`] returns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArrayOutcome {
    /// The array's job id (`None` for a dry run).
    pub job_id: Option<u64>,
    /// The batch script submitted (or, for a dry run, the one that would be).
    pub script: String,
    /// Each requested index's final state (empty for a dry run).
    pub tasks: BTreeMap<usize, TaskOutcome>,
    /// From `sbatch` to the last final state.
    pub elapsed: Duration,
}

impl ArrayOutcome {
    /// The indices that did not complete with exit status 0 (failed, cancelled,
    /// timed out, unknown…). Whether a sweep point is complete is decided by its
    /// `point.json` (docs/sweeps.md: exit 1, a failed bound, is a complete point).
    pub fn not_completed(&self) -> Vec<usize> {
        self.tasks
            .values()
            .filter(|t| t.state != TaskState::Completed)
            .map(|t| t.index)
            .collect()
    }
}

/// Errors of the Slurm executor; each names the command that was tried.
#[derive(Debug, Error)]
pub enum SlurmError {
    /// No Slurm controller answers (or its tools are not installed).
    #[error(
        "Slurm is not reachable: {tried}: {detail}. Start or configure a cluster (SLURM_CONF), \
         or run the sweep on this machine with `--executor local`"
    )]
    NotReachable {
        /// What was tried, e.g. "`scontrol ping`" or "looking for sbatch on PATH".
        tried: String,
        /// What came back.
        detail: String,
    },
    /// The job description cannot be turned into a batch script.
    #[error("invalid Slurm array job `{name}`: {why}")]
    InvalidJob {
        /// The job's name.
        name: String,
        /// What is wrong.
        why: String,
    },
    /// A file of the job (the batch script, the log folder) could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A Slurm command failed or printed what we cannot read.
    #[error("`{command}` failed: {detail}")]
    Command {
        /// The command line.
        command: String,
        /// Its status and stderr, or what could not be parsed.
        detail: String,
    },
    /// The array did not finish in time; it was cancelled.
    #[error("Slurm job {job_id} did not finish within {after:?}: cancelled it (scancel {job_id})")]
    Timeout {
        /// The array's job id.
        job_id: u64,
        /// The timeout.
        after: Duration,
        /// The states after cancelling.
        outcome: Box<ArrayOutcome>,
    },
    /// Interrupted (SIGINT/SIGTERM) while waiting; the array was cancelled.
    #[error("interrupted while waiting for Slurm job {job_id}: cancelled it (scancel {job_id})")]
    Interrupted {
        /// The array's job id.
        job_id: u64,
        /// The states after cancelling.
        outcome: Box<ArrayOutcome>,
    },
}

/// `0-3,7,9-10`: sorted, deduplicated indices with runs compressed as Slurm's
/// `--array` syntax writes them.
pub fn compress_indices(indices: &[usize]) -> String {
    let mut v: Vec<usize> = indices.to_vec();
    v.sort_unstable();
    v.dedup();
    let mut out = String::new();
    let mut i = 0;
    while i < v.len() {
        let start = v[i];
        let mut end = start;
        while i + 1 < v.len() && v[i + 1] == end + 1 {
            i += 1;
            end = v[i];
        }
        if !out.is_empty() {
            out.push(',');
        }
        if end == start {
            let _ = write!(out, "{start}");
        } else {
            let _ = write!(out, "{start}-{end}");
        }
        i += 1;
    }
    out
}

/// Parse Slurm's index list syntax (`0-3,7`, `1-9:2`, with an optional `%MAX`
/// suffix) back into indices; `None` when it is not one.
pub fn parse_indices(list: &str) -> Option<Vec<usize>> {
    let list = list.trim().trim_start_matches('[').trim_end_matches(']');
    let list = list.split('%').next().unwrap_or("");
    let mut out = Vec::new();
    for part in list.split(',') {
        let (range, step) = match part.split_once(':') {
            Some((r, s)) => (r, s.parse::<usize>().ok().filter(|s| *s > 0)?),
            None => (part, 1),
        };
        match range.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (a.parse::<usize>().ok()?, b.parse::<usize>().ok()?);
                if b < a {
                    return None;
                }
                out.extend((a..=b).step_by(step));
            }
            None => out.push(range.parse::<usize>().ok()?),
        }
    }
    Some(out)
}

/// Quote `s` for bash: bare when it has only safe characters, else in single quotes.
pub fn shell_quote(s: &str) -> String {
    let safe = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%^".contains(c));
    if safe {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// A job name Slurm and file names accept: anything but `[A-Za-z0-9._-]` becomes `_`.
fn sanitize_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "hilbench".to_string()
    } else {
        s
    }
}

/// A path for an `#SBATCH` line, double-quoted (sbatch strips the quotes). Slurm expands
/// `%` patterns in `--output`, so paths with `%`, `"`, `\` or a newline are refused by
/// [`validate`].
fn sbatch_path(p: &Path) -> String {
    format!("\"{}\"", p.display())
}

/// Check that `job` can be written as a batch script: indices present, paths
/// free of characters an `#SBATCH` line cannot carry.
pub fn validate(job: &ArrayJob) -> Result<(), SlurmError> {
    let bad = |why: String| SlurmError::InvalidJob {
        name: job.name.clone(),
        why,
    };
    if job.indices.is_empty() {
        return Err(bad("no indices to run (an empty array)".into()));
    }
    for (what, p) in [("log_dir", &job.log_dir), ("workdir", &job.workdir)] {
        let s = p.to_string_lossy();
        if s.is_empty() {
            return Err(bad(format!("{what} is empty")));
        }
        if let Some(c) = s
            .chars()
            .find(|c| matches!(c, '%' | '"' | '\n' | '\r' | '\\'))
        {
            return Err(bad(format!(
                "{what} {} contains {c:?}, which an #SBATCH line cannot carry",
                p.display()
            )));
        }
    }
    let all = std::iter::once(job.bench_exe.to_string_lossy().into_owned())
        .chain(job.args.iter().cloned());
    for a in all {
        if a.contains('\0') {
            return Err(bad(format!("argument {a:?} contains a NUL byte")));
        }
    }
    Ok(())
}

/// The batch script of `job`: an `#SBATCH --array=<compressed indices>[%MAX]` script
/// whose task `I` runs `BENCH ARGS… --point I`, stdout and stderr to `log_dir/I.log`,
/// in `workdir`, one CPU per task. Arguments are shell-quoted; the environment
/// (PATH, SLURM_CONF, …) is the submitter's (sbatch's default `--export=ALL`).
pub fn batch_script(job: &ArrayJob) -> String {
    let mut array = compress_indices(&job.indices);
    if job.max_parallel > 0 {
        let _ = write!(array, "%{}", job.max_parallel);
    }
    let log = job.log_dir.join("%a.log");
    let mut cmd = shell_quote(&job.bench_exe.to_string_lossy());
    for a in &job.args {
        cmd.push(' ');
        cmd.push_str(&shell_quote(a));
    }
    format!(
        "#!/bin/bash\n\
         # Written by hilbench (bench/src/slurm.rs, docs/slurm.md): array task I runs sweep point I.\n\
         #SBATCH --job-name={name}\n\
         #SBATCH --array={array}\n\
         #SBATCH --output={log}\n\
         #SBATCH --error={log}\n\
         #SBATCH --chdir={workdir}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         set -u\n\
         exec {cmd} --point \"$SLURM_ARRAY_TASK_ID\"\n",
        name = sanitize_name(&job.name),
        log = sbatch_path(&log),
        workdir = sbatch_path(&job.workdir),
    )
}

/// Find `exe` in the folders of `path` (a PATH value).
fn on_path(exe: &str, path: Option<&std::ffi::OsStr>) -> Option<PathBuf> {
    std::env::split_paths(path?)
        .map(|d| d.join(exe))
        .find(|p| p.is_file())
}

/// Is a Slurm cluster reachable from here? Looks for `sbatch`, `squeue`, `scancel`,
/// `scontrol` and `sinfo` on PATH, then runs `scontrol ping` (the controller must
/// answer UP) and `sinfo` (it must list at least one node).
pub fn check_reachable() -> Result<(), SlurmError> {
    check_reachable_in(std::env::var_os("PATH").as_deref())
}

/// [`check_reachable`] with the tools looked up in `path` instead of `$PATH`.
pub fn check_reachable_in(path: Option<&std::ffi::OsStr>) -> Result<(), SlurmError> {
    let mut found = Vec::new();
    for exe in ["sbatch", "squeue", "scancel", "scontrol", "sinfo"] {
        match on_path(exe, path) {
            Some(p) => found.push(p),
            None => {
                return Err(SlurmError::NotReachable {
                    tried: format!("looking for `{exe}` on PATH"),
                    detail: "not found (Debian: apt-get install slurm-client)".into(),
                })
            }
        }
    }
    let unreachable = |tried: &str, detail: String| SlurmError::NotReachable {
        tried: format!("`{tried}`"),
        detail,
    };
    let out = Command::new(&found[3])
        .arg("ping")
        .stdin(Stdio::null())
        .output()
        .map_err(|e| unreachable("scontrol ping", e.to_string()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() || !text.contains("is UP") {
        // Without the `*** RESTORE SLURMCTLD DAEMON TO SERVICE ***` banner.
        let said: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with('*'))
            .collect::<Vec<_>>()
            .join(" ");
        return Err(unreachable(
            "scontrol ping",
            one_line(&format!("{said} {}", String::from_utf8_lossy(&out.stderr))),
        ));
    }
    let out = Command::new(&found[4])
        .args(["--noheader", "--format=%n %T"])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| unreachable("sinfo", e.to_string()))?;
    if !out.status.success() {
        return Err(unreachable(
            "sinfo",
            one_line(&String::from_utf8_lossy(&out.stderr)),
        ));
    }
    if String::from_utf8_lossy(&out.stdout).trim().is_empty() {
        return Err(unreachable("sinfo", "the cluster lists no node".into()));
    }
    Ok(())
}

/// Collapse a command's output into one line for an error message.
fn one_line(s: &str) -> String {
    let s = s.split_whitespace().collect::<Vec<_>>().join(" ");
    if s.is_empty() {
        "no output".into()
    } else {
        s
    }
}

/// The `squeue` format [`parse_squeue`] reads: array task id, state, reason, raw wait status.
pub const SQUEUE_FORMAT: &str = "ArrayTaskID:|,State:|,Reason:|,exit_code:|";

/// Parse `squeue --noheader --array --states=all --format=…` lines ([`SQUEUE_FORMAT`]):
/// `7|COMPLETED|None|0|`, `2|FAILED|NonZeroExitCode|768|`. The last field is the raw
/// wait status (exit code × 256 + signal). A not yet expanded pending range
/// (`1-5%1|PENDING|…`) yields each of its indices. Lines it cannot read are returned
/// in the error.
pub fn parse_squeue(text: &str) -> Result<Vec<TaskOutcome>, String> {
    let mut out = Vec::new();
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        let f: Vec<&str> = line.split('|').map(str::trim).collect();
        if f.len() < 4 {
            return Err(format!("unexpected squeue line {line:?}"));
        }
        let indices =
            parse_indices(f[0]).ok_or_else(|| format!("bad array task id in {line:?}"))?;
        let state = TaskState::from_slurm(f[1]);
        let status: Option<i32> = f[3].parse().ok();
        let (exit_code, signal) = match (&state, status) {
            (s, Some(w)) if s.is_final() && *s != TaskState::Unknown => split_status(w),
            _ => (None, None),
        };
        for index in indices {
            out.push(TaskOutcome {
                index,
                state: state.clone(),
                exit_code,
                signal,
                reason: f[2].to_string(),
            });
        }
    }
    Ok(out)
}

/// A raw wait status into (exit code, signal).
fn split_status(w: i32) -> (Option<i32>, Option<i32>) {
    let sig = w & 0x7f;
    if sig != 0 {
        (None, Some(sig))
    } else {
        (Some((w >> 8) & 0xff), None)
    }
}

/// Parse `sacct --noheader --parsable2 --format=JobID,State,ExitCode` lines
/// (`12_3|FAILED|2:0`; steps such as `12_3.batch` are skipped).
pub fn parse_sacct(text: &str) -> Vec<TaskOutcome> {
    let mut out = Vec::new();
    for line in text.lines().map(str::trim) {
        let f: Vec<&str> = line.split('|').collect();
        if f.len() < 3 || f[0].contains('.') {
            continue;
        }
        let Some((_, idx)) = f[0].split_once('_') else {
            continue;
        };
        let Some(indices) = parse_indices(idx) else {
            continue;
        };
        let state = TaskState::from_slurm(f[1]);
        let (exit_code, signal) = match f[2].split_once(':') {
            Some((e, s)) => {
                let sig = s.parse::<i32>().ok().filter(|s| *s != 0);
                if sig.is_some() {
                    (None, sig)
                } else {
                    (e.parse().ok(), None)
                }
            }
            None => (None, None),
        };
        for index in indices {
            out.push(TaskOutcome {
                index,
                state: state.clone(),
                exit_code,
                signal,
                reason: String::new(),
            });
        }
    }
    out
}

/// Parse `sbatch --parsable` output: `123` or `123;cluster`.
pub fn parse_sbatch_id(text: &str) -> Option<u64> {
    let first = text.lines().map(str::trim).find(|l| !l.is_empty())?;
    first.split(';').next()?.trim().parse().ok()
}

/// Run a Slurm command, returning its stdout.
fn run(cmd: &mut Command) -> Result<String, SlurmError> {
    let line = format!("{cmd:?}").replace('"', "");
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|e| SlurmError::Command {
            command: line.clone(),
            detail: e.to_string(),
        })?;
    if !out.status.success() {
        return Err(SlurmError::Command {
            command: line,
            detail: format!(
                "{}: {}",
                out.status,
                one_line(&String::from_utf8_lossy(&out.stderr))
            ),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Set by the SIGINT/SIGTERM handler [`submit_and_wait`] installs while waiting.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// The handlers SIGINT and SIGTERM had before the first live [`SignalGuard`], and how
/// many guards live (waits may run in several threads at once).
static GUARDS: std::sync::Mutex<(usize, Vec<(libc::c_int, libc::sigaction)>)> =
    std::sync::Mutex::new((0, Vec::new()));

/// SIGINT and SIGTERM set [`INTERRUPTED`] while a guard lives; the previous handlers
/// come back when the last one is dropped.
struct SignalGuard;

impl SignalGuard {
    fn install() -> Self {
        let mut g = GUARDS.lock().unwrap_or_else(|e| e.into_inner());
        if g.0 == 0 {
            INTERRUPTED.store(false, Ordering::SeqCst);
            g.1.clear();
            for sig in [libc::SIGINT, libc::SIGTERM] {
                // SAFETY: a plain handler that only stores an atomic; the sigaction
                // structs are zero-initialised and filled as sigaction(2) says.
                unsafe {
                    let mut sa: libc::sigaction = std::mem::zeroed();
                    sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
                    libc::sigemptyset(&mut sa.sa_mask);
                    let mut prev: libc::sigaction = std::mem::zeroed();
                    libc::sigaction(sig, &sa, &mut prev);
                    g.1.push((sig, prev));
                }
            }
        }
        g.0 += 1;
        Self
    }
}

impl Drop for SignalGuard {
    fn drop(&mut self) {
        let mut g = GUARDS.lock().unwrap_or_else(|e| e.into_inner());
        g.0 = g.0.saturating_sub(1);
        if g.0 == 0 {
            for (sig, prev) in g.1.drain(..) {
                // SAFETY: restores the handler saved by the first `install`.
                unsafe {
                    libc::sigaction(sig, &prev, std::ptr::null_mut());
                }
            }
        }
    }
}

/// Submit `job` as one job array and wait until every index has a final state.
///
/// Writes the batch script ([`batch_script`]) to [`ArrayJob::script_path`] (creating
/// `log_dir`), runs `sbatch --parsable [extra_sbatch_args] SCRIPT` (with `--wait` in
/// [`WaitMode::SbatchWait`]) and waits. Then returns each index's state and exit
/// status. A task that fails is reported, not an error: only Slurm itself failing
/// (not reachable, sbatch refusing the job, squeue failing) is. On timeout or on
/// SIGINT/SIGTERM the array is cancelled with `scancel JOBID` and
/// [`SlurmError::Timeout`] / [`SlurmError::Interrupted`] carry the states after that.
/// With [`SlurmOptions::dry_run`], nothing is written or submitted.
pub fn submit_and_wait(job: &ArrayJob, opts: &SlurmOptions) -> Result<ArrayOutcome, SlurmError> {
    validate(job)?;
    let script = batch_script(job);
    if opts.dry_run {
        return Ok(ArrayOutcome {
            job_id: None,
            script,
            tasks: BTreeMap::new(),
            elapsed: Duration::ZERO,
        });
    }
    check_reachable()?;
    std::fs::create_dir_all(&job.log_dir).map_err(|source| SlurmError::Io {
        path: job.log_dir.clone(),
        source,
    })?;
    let path = job.script_path();
    std::fs::write(&path, &script).map_err(|source| SlurmError::Io {
        path: path.clone(),
        source,
    })?;
    let mut wanted: Vec<usize> = job.indices.clone();
    wanted.sort_unstable();
    wanted.dedup();

    let guard = SignalGuard::install();
    let t0 = Instant::now();
    let mut sbatch = Command::new("sbatch");
    sbatch.arg("--parsable");
    if opts.wait == WaitMode::SbatchWait {
        sbatch.arg("--wait");
    }
    sbatch.args(&opts.extra_sbatch_args).arg(&path);
    let (job_id, child) = match opts.wait {
        WaitMode::Poll => (submit(&mut sbatch)?, None),
        WaitMode::SbatchWait => {
            let (id, child) = submit_waiting(&mut sbatch)?;
            (id, Some(child))
        }
    };
    let result = wait(job_id, child, &wanted, opts, t0);
    drop(guard);
    let (tasks, stop) = result?;
    let outcome = ArrayOutcome {
        job_id: Some(job_id),
        script,
        tasks,
        elapsed: t0.elapsed(),
    };
    match stop {
        Stop::Done => Ok(outcome),
        Stop::Timeout(after) => Err(SlurmError::Timeout {
            job_id,
            after,
            outcome: Box::new(outcome),
        }),
        Stop::Interrupted => Err(SlurmError::Interrupted {
            job_id,
            outcome: Box::new(outcome),
        }),
    }
}

/// `sbatch --parsable …` → the job id.
fn submit(sbatch: &mut Command) -> Result<u64, SlurmError> {
    let line = format!("{sbatch:?}").replace('"', "");
    let out = run(sbatch)?;
    parse_sbatch_id(&out).ok_or_else(|| SlurmError::Command {
        command: line,
        detail: format!("no job id in its output {:?}", out.trim()),
    })
}

/// `sbatch --parsable --wait …`: read the job id from its first line (sbatch prints
/// it at once), keep the process to wait for.
fn submit_waiting(sbatch: &mut Command) -> Result<(u64, Child), SlurmError> {
    let line = format!("{sbatch:?}").replace('"', "");
    let err = |detail: String| SlurmError::Command {
        command: line.clone(),
        detail,
    };
    let mut child = sbatch
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| err(e.to_string()))?;
    let mut first = String::new();
    if let Some(out) = child.stdout.take() {
        let _ = BufReader::new(out).read_line(&mut first);
    }
    match parse_sbatch_id(&first) {
        Some(id) => Ok((id, child)),
        None => {
            let out = child.wait_with_output().map_err(|e| err(e.to_string()))?;
            Err(err(format!(
                "{}: {}",
                out.status,
                one_line(&String::from_utf8_lossy(&out.stderr))
            )))
        }
    }
}

/// Why waiting stopped.
enum Stop {
    Done,
    Timeout(Duration),
    Interrupted,
}

/// The current states of `wanted` in job `job_id` (squeue, then sacct for what it lacks).
fn states(job_id: u64, wanted: &[usize]) -> Result<BTreeMap<usize, TaskOutcome>, SlurmError> {
    let mut squeue = Command::new("squeue");
    squeue.args([
        "--noheader",
        "--array",
        "--states=all",
        &format!("--jobs={job_id}"),
        &format!("--Format={SQUEUE_FORMAT}"),
    ]);
    let line = format!("{squeue:?}").replace('"', "");
    let seen = match run(&mut squeue) {
        Ok(text) => parse_squeue(&text).map_err(|detail| SlurmError::Command {
            command: line.clone(),
            detail,
        })?,
        // A purged job: squeue says "Invalid job id specified".
        Err(SlurmError::Command { detail, .. }) if detail.contains("Invalid job id") => Vec::new(),
        Err(e) => return Err(e),
    };
    let mut map: BTreeMap<usize, TaskOutcome> = seen
        .into_iter()
        .filter(|t| wanted.binary_search(&t.index).is_ok())
        .map(|t| (t.index, t))
        .collect();
    Ok(if map.len() < wanted.len() {
        // Not listed: purged by the controller? Ask accounting, if there is one.
        if let Ok(text) = run(Command::new("sacct").args([
            "--noheader",
            "--parsable2",
            "--format=JobID,State,ExitCode",
            &format!("--jobs={job_id}"),
        ])) {
            for t in parse_sacct(&text) {
                if wanted.binary_search(&t.index).is_ok() {
                    map.entry(t.index).or_insert(t);
                }
            }
        }
        map
    } else {
        map
    })
}

/// How long polling goes on through failing `squeue` calls before giving up.
const SQUEUE_PATIENCE: Duration = Duration::from_secs(60);

/// Wait for `job_id` until every wanted index is final, the timeout, or a signal.
fn wait(
    job_id: u64,
    mut child: Option<Child>,
    wanted: &[usize],
    opts: &SlurmOptions,
    t0: Instant,
) -> Result<(BTreeMap<usize, TaskOutcome>, Stop), SlurmError> {
    let tick = opts.poll_interval.max(Duration::from_millis(10));
    let mut unseen_polls = 0u32;
    let mut last_ok = Instant::now();
    let stop = loop {
        if INTERRUPTED.load(Ordering::SeqCst) {
            break Stop::Interrupted;
        }
        if let Some(limit) = opts.timeout {
            if t0.elapsed() >= limit {
                break Stop::Timeout(limit);
            }
        }
        let done = match child.as_mut() {
            Some(c) => c
                .try_wait()
                .map_err(|e| SlurmError::Command {
                    command: "sbatch --wait".into(),
                    detail: e.to_string(),
                })?
                .is_some(),
            None => match states(job_id, wanted) {
                Ok(map) => {
                    last_ok = Instant::now();
                    if map.is_empty() {
                        unseen_polls += 1;
                    }
                    // Every index final; or the job vanished for good (purged, no accounting).
                    (map.len() == wanted.len() && map.values().all(|t| t.state.is_final()))
                        || unseen_polls > 20
                }
                // A busy controller times out now and then: keep polling for a while.
                // The array is not cancelled: it may well be running fine.
                Err(e) if last_ok.elapsed() >= SQUEUE_PATIENCE => {
                    return Err(SlurmError::Command {
                        command: format!("squeue --jobs={job_id}"),
                        detail: format!(
                            "no answer for {SQUEUE_PATIENCE:?} ({e}); job {job_id} was left \
                             as it is (scancel {job_id} to stop it)"
                        ),
                    })
                }
                Err(_) => false,
            },
        };
        if done {
            break Stop::Done;
        }
        sleep_interruptible(tick);
    };
    if !matches!(stop, Stop::Done) {
        cancel(job_id)?;
        if let Some(mut c) = child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        // Let the controller record the cancellations (a few polls at most).
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until {
            let map = states(job_id, wanted)?;
            if map.values().all(|t| t.state.is_final()) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    let mut map = states(job_id, wanted)?;
    for &i in wanted {
        map.entry(i).or_insert(TaskOutcome {
            index: i,
            state: TaskState::Unknown,
            exit_code: None,
            signal: None,
            reason: "no longer known to squeue or sacct".into(),
        });
    }
    Ok((map, stop))
}

/// Sleep `d`, waking early on SIGINT/SIGTERM.
fn sleep_interruptible(d: Duration) {
    let until = Instant::now() + d;
    while !INTERRUPTED.load(Ordering::SeqCst) {
        let now = Instant::now();
        if now >= until {
            break;
        }
        std::thread::sleep((until - now).min(Duration::from_millis(50)));
    }
}

/// `scancel JOBID`: cancels every task of the array.
pub fn cancel(job_id: u64) -> Result<(), SlurmError> {
    run(Command::new("scancel").arg(job_id.to_string())).map(|_| ())
}

#[cfg(test)]
mod tests;
