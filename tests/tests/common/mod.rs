#![allow(dead_code)]
//! Shared helpers of the whole-bench tests: find the `bench`
//! binary, run it, read its outputs, and run the outside peers (python-can,
//! cantools, the python `mcap` reader).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// The `bench` command line built for these tests (same code as the `bench` binary).
pub fn bench_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_bench-cli"))
}

/// Run `bench` with `args` from the workspace root.
pub fn bench(args: &[&str]) -> Output {
    Command::new(bench_bin())
        .args(args)
        .current_dir(root())
        .output()
        .expect("bench runs")
}

/// Read DIR/summary.json.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json exists");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// Does python3 import all of `modules`?
pub fn python_has(modules: &[&str]) -> bool {
    let code = format!("import {}", modules.join(", "));
    Command::new("python3")
        .args(["-c", &code])
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Python peers are required, unless HILBENCH_ALLOW_NO_PYTHON=1 says otherwise
/// (then the test says loudly that it skipped). CI installs them (scripts/setup.sh).
pub fn require_python(modules: &[&str]) -> bool {
    if python_has(modules) {
        return true;
    }
    if std::env::var("HILBENCH_ALLOW_NO_PYTHON").as_deref() == Ok("1") {
        eprintln!("SKIPPED: python modules {modules:?} missing (HILBENCH_ALLOW_NO_PYTHON=1)");
        return false;
    }
    panic!("python modules {modules:?} are missing: run scripts/setup.sh");
}

/// A UDP bus spec unique to this test process and `salt`, so parallel tests don't cross-talk.
pub fn unique_udp(salt: u16) -> (String, u16) {
    let port = 44000
        + ((std::process::id() as u16)
            .wrapping_mul(7)
            .wrapping_add(salt * 131))
            % 20000;
    ("239.74.163.2".to_string(), port)
}

/// Output text of a process, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The record's `/bench/events` as (kind, code) pairs, in record order.
#[allow(dead_code)]
pub fn events(mcap_path: &Path) -> Vec<(String, u64)> {
    let bytes = std::fs::read(mcap_path).unwrap();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/bench/events" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            out.push((
                v["kind"].as_str().unwrap_or("").to_string(),
                v["code"].as_u64().unwrap_or(0),
            ));
        }
    }
    out
}
