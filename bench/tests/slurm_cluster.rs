//! `bench::slurm` against a real Slurm cluster: submission, waiting (polling and
//! `sbatch --wait`), per-index final states with deliberately failing and crashing
//! indices, cancellation on timeout and on SIGINT.
//!
//! Needs a running cluster and HILBENCH_SLURM=1 (scripts/test-all.sh brings up the
//! one-node cluster of tests/slurm/cluster.sh and sets both HILBENCH_SLURM and
//! SLURM_CONF). Without HILBENCH_SLURM=1 each test prints why it skipped.
//! The "bench" the tasks run is a small shell script written by each test: it
//! records its argv in the task's log and fails as told by its point number.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use bench::slurm::{self, ArrayJob, SlurmError, SlurmOptions, TaskState, WaitMode};

/// The tests of this file run one at a time: a SIGINT cancels every wait in the process.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Is the cluster meant to be up? Otherwise say why the test skips.
fn cluster() -> bool {
    if std::env::var("HILBENCH_SLURM").as_deref() == Ok("1") {
        if let Err(e) = slurm::check_reachable() {
            panic!("HILBENCH_SLURM=1 but {e}");
        }
        true
    } else {
        eprintln!(
            "SKIPPED: no Slurm cluster (HILBENCH_SLURM is not 1; scripts/test-all.sh starts \
             one with tests/slurm/cluster.sh up)"
        );
        false
    }
}

/// A fake bench: prints its argv; point 2 exits 3, point 5 kills itself with
/// SIGKILL, points ≥ 100 sleep 60 s; the others exit 0 after `sleep_s`.
/// The space is in the folder's name, not the file's: Slurm's proctrack/linuxproc
/// reads /proc/PID/stat with a pattern that a space in the command name breaks, and
/// then no longer finds (nor kills, on scancel) the processes (docs/slurm.md).
fn fake_bench(dir: &Path, sleep_s: f64) -> PathBuf {
    let bin = dir.join("bin dir");
    std::fs::create_dir_all(&bin).expect("mkdir");
    let p = bin.join("fake-bench");
    let script = format!(
        "#!/bin/bash\n\
         echo \"argv:$*\"\n\
         i=\"${{@: -1}}\"\n\
         echo \"task:$SLURM_ARRAY_TASK_ID\"\n\
         case \"$i\" in\n\
           2) echo 'point 2 fails' >&2; exit 3 ;;\n\
           5) kill -9 $$ ;;\n\
         esac\n\
         if [ \"$i\" -ge 100 ]; then sleep 60; fi\n\
         sleep {sleep_s}\n"
    );
    std::fs::write(&p, script).expect("write the fake bench");
    let st = std::process::Command::new("chmod")
        .args(["+x", &p.to_string_lossy()])
        .status()
        .expect("chmod runs");
    assert!(st.success());
    p
}

fn job(dir: &Path, name: &str, indices: Vec<usize>, max_parallel: usize) -> ArrayJob {
    ArrayJob {
        name: name.into(),
        bench_exe: fake_bench(dir, 0.1),
        args: vec![
            "sweep".into(),
            "my sweep".into(),
            "--set".into(),
            "k=v w".into(),
        ],
        indices,
        max_parallel,
        log_dir: dir.join("logs"),
        workdir: dir.to_path_buf(),
    }
}

/// A temporary folder the cluster's tasks can write (slurmd runs them as this user).
fn tmp() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("hilbench-slurm-test")
        .tempdir()
        .expect("tempdir")
}

#[test]
fn array_runs_every_index_and_reports_failures_by_index() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = tmp();
    let j = job(dir.path(), "hilbench-test-poll", vec![0, 1, 2, 3, 5, 8], 2);
    let opts = SlurmOptions {
        poll_interval: Duration::from_millis(100),
        timeout: Some(Duration::from_secs(60)),
        ..SlurmOptions::default()
    };
    let out = slurm::submit_and_wait(&j, &opts).expect("the array runs");
    assert!(out.job_id.is_some());
    assert_eq!(out.tasks.keys().copied().collect::<Vec<_>>(), j.indices);
    for (i, t) in &out.tasks {
        match i {
            2 => {
                assert_eq!(t.state, TaskState::Failed, "{t:?}");
                assert_eq!(t.exit_code, Some(3), "{t:?}");
            }
            5 => {
                assert_eq!(t.signal, Some(9), "{t:?}");
                assert_ne!(t.state, TaskState::Completed, "{t:?}");
            }
            _ => {
                assert_eq!(t.state, TaskState::Completed, "{t:?}");
                assert_eq!(t.exit_code, Some(0), "{t:?}");
            }
        }
        // Every task ran the bench with the args, quoted intact, and its own point.
        let log = std::fs::read_to_string(j.task_log(*i)).expect("the task's log exists");
        assert!(
            log.contains(&format!("argv:sweep my sweep --set k=v w --point {i}\n")),
            "{log}"
        );
        assert!(log.contains(&format!("task:{i}\n")), "{log}");
    }
    assert!(std::fs::read_to_string(j.task_log(2))
        .expect("log 2")
        .contains("point 2 fails"));
    assert_eq!(out.not_completed(), vec![2, 5]);
    assert_eq!(
        std::fs::read_to_string(j.script_path()).expect("script kept"),
        out.script
    );
    // Resubmitting only the failed indices runs only those.
    let j2 = ArrayJob {
        indices: out.not_completed(),
        log_dir: dir.path().join("retry"),
        ..j.clone()
    };
    let out2 = slurm::submit_and_wait(&j2, &opts).expect("the retry runs");
    assert_eq!(out2.tasks.keys().copied().collect::<Vec<_>>(), vec![2, 5]);
    assert!(!j2.task_log(0).exists());
}

#[test]
fn sbatch_wait_mode_waits_for_the_array() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = tmp();
    let j = job(dir.path(), "hilbench-test-wait", vec![0, 1, 2], 0);
    let opts = SlurmOptions {
        wait: WaitMode::SbatchWait,
        timeout: Some(Duration::from_secs(60)),
        ..SlurmOptions::default()
    };
    let out = slurm::submit_and_wait(&j, &opts).expect("the array runs");
    let states: Vec<(usize, TaskState, Option<i32>)> = out
        .tasks
        .values()
        .map(|t| (t.index, t.state.clone(), t.exit_code))
        .collect();
    assert_eq!(
        states,
        vec![
            (0, TaskState::Completed, Some(0)),
            (1, TaskState::Completed, Some(0)),
            (2, TaskState::Failed, Some(3)),
        ]
    );
}

#[test]
fn timeout_cancels_the_array() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = tmp();
    let j = job(dir.path(), "hilbench-test-timeout", vec![100, 101, 102], 1);
    let opts = SlurmOptions {
        poll_interval: Duration::from_millis(100),
        timeout: Some(Duration::from_millis(1500)),
        ..SlurmOptions::default()
    };
    let t0 = Instant::now();
    let e = slurm::submit_and_wait(&j, &opts).expect_err("times out");
    assert!(t0.elapsed() < Duration::from_secs(15), "{:?}", t0.elapsed());
    match e {
        SlurmError::Timeout {
            outcome, job_id, ..
        } => {
            assert_eq!(outcome.job_id, Some(job_id));
            for t in outcome.tasks.values() {
                assert_eq!(t.state, TaskState::Cancelled, "{t:?}");
            }
        }
        other => panic!("expected a timeout, got {other}"),
    }
}

#[test]
fn sigint_while_waiting_cancels_the_array() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = tmp();
    let j = job(dir.path(), "hilbench-test-sigint", vec![100, 101], 0);
    let log = j.task_log(100);
    // Send SIGINT to this process once task 100 runs (its log exists): by then
    // submit_and_wait is waiting, with its handler installed.
    let killer = std::thread::spawn(move || {
        let t0 = Instant::now();
        while !log.exists() && t0.elapsed() < Duration::from_secs(30) {
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(300));
        // SAFETY: kill(2) on our own pid.
        unsafe {
            libc::kill(libc::getpid(), libc::SIGINT);
        }
    });
    let opts = SlurmOptions {
        poll_interval: Duration::from_millis(100),
        timeout: Some(Duration::from_secs(40)),
        ..SlurmOptions::default()
    };
    let e = slurm::submit_and_wait(&j, &opts).expect_err("interrupted");
    killer.join().expect("killer thread");
    match e {
        SlurmError::Interrupted { outcome, .. } => {
            for t in outcome.tasks.values() {
                assert_eq!(t.state, TaskState::Cancelled, "{t:?}");
            }
        }
        other => panic!("expected an interruption, got {other}"),
    }
}
