//! `bench sweep --executor slurm` end to end (docs/slurm.md): a small sweep run as
//! one Slurm job array gives the same merged table as the local executor, timing
//! fields aside; and a cluster that is not there is a clear error suggesting
//! `--executor local`.
//!
//! The cluster test needs HILBENCH_SLURM=1 and a running cluster
//! (scripts/test-all.sh: tests/slurm/cluster.sh up); without it, it prints why it skips.

mod common;

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// The sweep (cheap: ≈ 0.3 s a point) and its overrides: 4 kp × 2 ω × 1 draw = 8 points.
const SWEEP: &str = "fin-servo-gains";
const SETS: [&str; 2] = ["--set", "draws=1"];

/// Metrics that measure the host's timing rather than the experiment.
fn is_timing(metric: &str) -> bool {
    ["missed", "latency", "jitter", "wall", "overrun"]
        .iter()
        .any(|w| metric.contains(w))
}

/// The rows of DIR/sweep.json, keyed by index, with what depends on where and
/// when the point ran removed (folder, log, rerun command, timing metrics).
fn rows(dir: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(dir.join("sweep.json")).expect("sweep.json exists");
    let v: Value = serde_json::from_str(&text).expect("sweep.json is JSON");
    let mut rows = v["rows"].as_array().expect("rows").clone();
    for r in rows.iter_mut() {
        let o = r.as_object_mut().expect("a row is an object");
        for k in ["dir", "log", "command"] {
            o.remove(k);
        }
        if let Some(m) = o.get_mut("metrics").and_then(Value::as_object_mut) {
            m.retain(|k, _| !is_timing(k));
        }
    }
    rows.sort_by_key(|r| r["index"].as_u64());
    rows
}

fn sweep(executor: &str, out: &Path) -> std::process::Output {
    let out_s = out.to_string_lossy();
    let mut args = vec!["sweep", SWEEP, "--executor", executor, "--out", &out_s];
    args.extend(SETS);
    common::bench(&args)
}

#[test]
fn slurm_executor_merges_the_same_results_as_local() {
    if std::env::var("HILBENCH_SLURM").as_deref() != Ok("1") {
        eprintln!(
            "SKIPPED: no Slurm cluster (HILBENCH_SLURM is not 1; scripts/test-all.sh starts \
             one with tests/slurm/cluster.sh up)"
        );
        return;
    }
    let dir = tempfile::Builder::new()
        .prefix("hilbench-sweep-slurm")
        .tempdir()
        .expect("tempdir");
    let (local, slurm) = (dir.path().join("local"), dir.path().join("slurm"));
    let l = sweep("local", &local);
    let s = sweep("slurm", &slurm);
    let err = String::from_utf8_lossy(&s.stderr);
    // 0: all passed, 1: some point failed a bound; both are complete sweeps.
    assert!(
        matches!(l.status.code(), Some(0 | 1)),
        "local: {}",
        String::from_utf8_lossy(&l.stderr)
    );
    assert_eq!(s.status.code(), l.status.code(), "slurm: {err}");
    assert!(err.contains("as one Slurm array"), "{err}");
    let (lr, sr) = (rows(&local), rows(&slurm));
    assert_eq!(lr.len(), 8, "4 kp x 2 omega x 1 draw");
    for r in &sr {
        let st = r["status"].as_str().unwrap_or("");
        assert!(
            st == "pass" || st == "fail",
            "a point did not complete: {r}"
        );
        assert!(
            r["metrics"].as_object().is_some_and(|m| !m.is_empty()),
            "no metrics: {r}"
        );
    }
    assert_eq!(sr, lr, "merged rows differ between the executors");
    // The points really ran as array tasks: the batch script and one log per task.
    let slurm_dir = slurm.join("slurm");
    let names: Vec<String> = std::fs::read_dir(&slurm_dir)
        .expect("DIR/slurm exists")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().any(|n| n.ends_with(".sbatch")), "{names:?}");
    for i in 0..8 {
        assert!(names.contains(&format!("{i}.log")), "{names:?}");
    }
}

#[test]
fn slurm_not_reachable_is_a_clear_error() {
    // No Slurm tools on PATH at all.
    let empty = tempfile::tempdir().expect("tempdir");
    let out_dir = empty.path().join("out");
    let o = Command::new(common::bench_bin())
        .args(["sweep", SWEEP, "--executor", "slurm", "--out"])
        .arg(&out_dir)
        .args(SETS)
        .env("PATH", empty.path())
        .current_dir(common::root())
        .output()
        .expect("bench runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("Slurm is not reachable"), "{err}");
    assert!(err.contains("`sbatch` on PATH"), "{err}");
    assert!(err.contains("--executor local"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out_dir.join("sweep.json").exists(), "no merged table");
}
