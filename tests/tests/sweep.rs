//! `bench sweep` (issue 9, docs/sweeps.md): a point run alone gives the same
//! result as inside the whole sweep; resuming runs only the points without a
//! complete result; bad input is refused naming the key (exit 2); a point
//! that errs is recorded with its log while the others complete; the pass
//! rate's Wilson interval matches scipy's.

mod common;
use common::{bench, require_python, root, text};
use std::path::Path;

fn json(p: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&t).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The cheap fin-servo sweep, 4 × 2 × 1 draw = 8 points.
const SMALL: &[&str] = &["--set", "draws=1", "--quiet", "--jobs", "2"];

#[test]
fn point_alone_matches_the_sweep_and_resume_runs_only_missing_points() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("full");
    let mut args = vec!["sweep", "fin-servo-gains", "--out", s(&out)];
    args.extend_from_slice(SMALL);
    let o = bench(&args);
    let m = json(&out.join("sweep.json"));
    let c = &m["counts"];
    assert_eq!(c["points"], 8, "{}", text(&o));
    assert_eq!(c["error"], 0, "{}", text(&o));
    assert_eq!(c["missing"], 0, "{}", text(&o));
    let (pass, fail) = (c["pass"].as_u64().unwrap(), c["fail"].as_u64().unwrap());
    assert_eq!(pass + fail, 8);
    // Exit status: 1 when a point failed a bound (the low-gain points do).
    assert_eq!(
        o.status.code(),
        Some(if fail > 0 { 1 } else { 0 }),
        "{}",
        text(&o)
    );
    let junit = std::fs::read_to_string(out.join("junit.xml")).unwrap();
    assert_eq!(junit.matches("<testcase").count(), 8);
    assert_eq!(junit.matches("<failure").count() as u64, fail);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9, "{csv}");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("<svg") && html.contains("Wilson"),
        "report without plots"
    );

    // Point 5 alone, elsewhere: same parameters and metrics.
    let alone = dir.path().join("alone");
    let o = bench(&[
        "sweep",
        "fin-servo-gains",
        "--point",
        "5",
        "--set",
        "draws=1",
        "--out",
        s(&alone),
    ]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", text(&o));
    let a = json(&alone.join("points/5/point.json"));
    let b = json(&out.join("points/5/point.json"));
    assert_eq!(a["params"], b["params"]);
    assert_eq!(a["metrics"], b["metrics"]);
    assert_eq!(a["status"], b["status"]);
    assert_eq!(
        json(&alone.join("points/5/summary.json"))["metrics"],
        json(&out.join("points/5/summary.json"))["metrics"]
    );
    // The row's rerun command is that command.
    let row = &m["rows"][5];
    assert!(
        row["command"]
            .as_str()
            .unwrap()
            .contains("--point 5 --set draws=1 --out"),
        "{row}"
    );

    // Resume: remove two points' markers; only those run again.
    std::fs::remove_file(out.join("points/2/point.json")).unwrap();
    std::fs::remove_dir_all(out.join("points/6")).unwrap();
    let before: Vec<String> = (0..8)
        .filter(|i| *i != 2 && *i != 6)
        .map(|i| std::fs::read_to_string(out.join(format!("points/{i}/point.json"))).unwrap())
        .collect();
    let o = bench(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("8 points, 2 to run (6 complete already)"),
        "{}",
        text(&o)
    );
    let after: Vec<String> = (0..8)
        .filter(|i| *i != 2 && *i != 6)
        .map(|i| std::fs::read_to_string(out.join(format!("points/{i}/point.json"))).unwrap())
        .collect();
    // wall_s differs on a rerun: identical text means not rerun.
    assert_eq!(before, after);
    let m2 = json(&out.join("sweep.json"));
    assert_eq!(m2["counts"]["pass"], m["counts"]["pass"]);
    for i in [2, 6] {
        assert_eq!(m2["rows"][i]["metrics"], m["rows"][i]["metrics"]);
    }
    // Nothing left to run.
    let o = bench(&args);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("0 to run"),
        "{}",
        text(&o)
    );
}

fn sweep_file(dir: &Path, name: &str, body: &str) -> String {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, format!("name = \"{name}\"\n{body}")).unwrap();
    p.display().to_string()
}

fn refused(args: &[&str], needles: &[&str]) {
    let o = bench(args);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(!t.contains("panicked"), "{t}");
    for n in needles {
        assert!(t.contains(n), "missing {n:?} in:\n{t}");
    }
}

#[test]
fn bad_input_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = s(&out);
    // A mistyped key below a table: the valid keys at that level.
    let f = sweep_file(
        dir.path(),
        "typo",
        "scenario = \"fin-servo\"\n[[param]]\nkey = \"emulator.servo.omegaa_rad_s\"\nvalues = [1.0]\n",
    );
    refused(
        &["sweep", &f, "--out", o],
        &[
            "emulator.servo.omegaa_rad_s",
            "omega_rad_s",
            "zeta",
            "max_rate_radps",
        ],
    );
    // At the top level: the scenario's keys and the run options.
    let f = sweep_file(
        dir.path(),
        "top",
        "scenario = \"fin-servo\"\n[[param]]\nkey = \"durration_s\"\nvalues = [1.0]\n",
    );
    refused(
        &["sweep", &f, "--out", o],
        &[
            "durration_s",
            "duration_s",
            "emulator",
            "fault (run option)",
        ],
    );
    // A mistyped --set key.
    refused(
        &[
            "sweep",
            "fin-servo-gains",
            "--set",
            "controller.params.kpp=1",
            "--out",
            o,
        ],
        &["controller.params.kpp", "ki_per_s"],
    );
    // A run option of another kind of scenario.
    refused(
        &["sweep", "fin-servo-gains", "--set", "rho_hz=40", "--out", o],
        &["rho_hz", "mivida_lpv"],
    );
    // Empty grid, empty list.
    let f = sweep_file(
        dir.path(),
        "empty",
        "scenario = \"fin-servo\"\n[[param]]\nkey = \"controller.params.kp\"\ngrid = { start = 1.0, stop = 0.5, step = 0.1 }\n",
    );
    refused(
        &["sweep", &f, "--out", o],
        &["empty grid", "controller.params.kp"],
    );
    let f = sweep_file(
        dir.path(),
        "emptylist",
        "scenario = \"fin-servo\"\n[[param]]\nkey = \"controller.params.kp\"\nvalues = []\n",
    );
    refused(&["sweep", &f, "--out", o], &["empty list"]);
    // A scenario that does not exist; a sweep that does not exist.
    let f = sweep_file(dir.path(), "nosc", "scenario = \"no-such-scenario\"\n");
    refused(
        &["sweep", &f, "--out", o],
        &["no-such-scenario", "fin-servo"],
    );
    refused(
        &["sweep", "no-such-sweep", "--out", o],
        &["no-such-sweep", "autopilot-monte-carlo"],
    );
    // A wrongly typed value.
    refused(
        &[
            "sweep",
            "fin-servo-gains",
            "--set",
            "emulator.servo.max_rate_radps=\"x\"",
            "--out",
            o,
        ],
        &["emulator.servo.max_rate_radps", "float", "string"],
    );
    // The MIVIDA grid without its controller names the missing parameter.
    refused(
        &["sweep", "mivida-frequency-grid", "--out", o],
        &["needs parameter `controller`", "--set controller="],
    );
    // A point outside the sweep.
    refused(
        &["sweep", "fin-servo-gains", "--point", "99", "--out", o],
        &["--point 99", "16 points"],
    );
    assert!(!out.join("sweep.json").exists(), "bad input ran something");
}

#[test]
fn an_erring_point_is_recorded_and_the_others_complete() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // Point 1's run is refused when it starts (a run longer than the bench's
    // 4 h limit): the scenario file itself is valid, the run errs.
    let f = sweep_file(
        dir.path(),
        "err",
        "scenario = \"fin-servo\"\n[[param]]\nkey = \"duration_s\"\nvalues = [0.5, 20000.0, 0.6]\n",
    );
    let o = bench(&["sweep", &f, "--out", s(&out), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let m = json(&out.join("sweep.json"));
    let rows = m["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[1]["status"], "error");
    assert!(
        rows[1]["error"].as_str().unwrap().contains("20000"),
        "{}",
        rows[1]
    );
    let log = rows[1]["log"].as_str().unwrap();
    assert!(std::fs::read_to_string(log).unwrap().contains("20000"));
    for i in [0, 2] {
        assert!(
            rows[i]["status"] == "pass" || rows[i]["status"] == "fail",
            "{}",
            rows[i]
        );
        assert!(rows[i]["metrics"]["missed_cycles_pct"]["value"].is_number());
    }
    let junit = std::fs::read_to_string(out.join("junit.xml")).unwrap();
    assert_eq!(junit.matches("<error").count(), 1, "{junit}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("point 1: error"),
        "{}",
        text(&o)
    );
    // Resuming reruns the erred point only (it errs again: still recorded).
    let o = bench(&["sweep", &f, "--out", s(&out), "--quiet"]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("1 to run"),
        "{}",
        text(&o)
    );
    // A point that cannot even start (its folder is a file) is an explicit
    // `missing` row with its log's path; the others complete (exit 2).
    std::fs::remove_dir_all(out.join("points/1")).unwrap();
    std::fs::write(out.join("points/1"), "in the way").unwrap();
    let o = bench(&["sweep", &f, "--out", s(&out), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("point 1: cannot start"),
        "{}",
        text(&o)
    );
    let m = json(&out.join("sweep.json"));
    assert_eq!(m["counts"]["missing"], 1, "{}", m["counts"]);
    assert_eq!(m["rows"][1]["status"], "missing");
    assert!(m["rows"][1]["log"]
        .as_str()
        .unwrap()
        .ends_with("points/1/log.txt"));
    assert_eq!(m["rows"][1]["params"]["duration_s"], 20000.0);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert!(
        csv.lines().nth(2).unwrap().starts_with("1,missing,"),
        "{csv}"
    );
}

#[test]
fn autopilot_monte_carlo_draws_within_25_percent() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mc");
    let o = bench(&[
        "sweep",
        "autopilot-monte-carlo",
        "--set",
        "draws=2",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let m = json(&out.join("sweep.json"));
    assert_eq!(m["counts"]["pass"], 2);
    for r in m["rows"].as_array().unwrap() {
        let p = r["params"].as_object().unwrap();
        assert_eq!(p.len(), 4);
        for (k, v) in p {
            let x = v.as_f64().unwrap();
            assert!((0.75..1.25).contains(&x), "{k} = {x}");
        }
        // The scale reached the scenario as run.
        let sc =
            std::fs::read_to_string(Path::new(r["dir"].as_str().unwrap()).join("scenario.toml"))
                .unwrap();
        let t: toml::Table = toml::from_str(&sc).unwrap();
        let c_m = t["emulator"]["airframe"]["scale"]["c_m"]
            .as_float()
            .unwrap();
        assert_eq!(c_m, p["emulator.airframe.scale.c_m"].as_f64().unwrap());
    }
    // Draw 0 and draw 1 differ; both parameters of a draw differ from each other.
    assert_ne!(m["rows"][0]["params"], m["rows"][1]["params"]);
}

/// The pass rate's Wilson score interval against scipy's
/// `binomtest(k, n).proportion_ci(confidence_level, method="wilson")`.
#[test]
fn wilson_interval_matches_scipy() {
    if !require_python(&["scipy"]) {
        return;
    }
    let cases: Vec<(usize, usize, f64)> = vec![
        (0, 1, 0.95),
        (1, 1, 0.95),
        (0, 10, 0.95),
        (3, 10, 0.95),
        (10, 10, 0.95),
        (9, 16, 0.95),
        (187, 200, 0.95),
        (200, 200, 0.95),
        (50, 200, 0.90),
        (7, 11, 0.99),
        (1, 3, 0.5),
    ];
    let input: Vec<String> = cases
        .iter()
        .map(|(k, n, c)| format!("({k},{n},{c})"))
        .collect();
    let script = format!(
        "from scipy.stats import binomtest\nfor k,n,c in [{}]:\n    ci = binomtest(k, n).proportion_ci(confidence_level=c, method='wilson')\n    print(repr(float(ci.low)), repr(float(ci.high)))\n",
        input.join(",")
    );
    let o = std::process::Command::new("python3")
        .args(["-c", &script])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for ((k, n, c), line) in cases.iter().zip(out.lines()) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        let (lo, hi) = bench::sweep::interval::wilson(*k, *n, *c);
        assert!(
            (lo - v[0]).abs() < 1e-8 && (hi - v[1]).abs() < 1e-8,
            "k={k} n={n} c={c}: ours [{lo}, {hi}], scipy [{}, {}]",
            v[0],
            v[1]
        );
    }
}

/// The MIVIDA grid: 11 frequencies 35..85 Hz; a controller file that does
/// not exist makes every point an `error` row naming the file (fast: the
/// law is loaded before the run), and the Slurm dry run prints one array of
/// 11 tasks each running its point.
#[test]
fn mivida_grid_points_and_slurm_dry_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grid");
    let ctl = dir.path().join("no-such-controller.json");
    let set = format!("controller={}", ctl.display());
    let o = bench(&[
        "sweep",
        "mivida-frequency-grid",
        "--set",
        &set,
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let m = json(&out.join("sweep.json"));
    let rows = m["rows"].as_array().unwrap();
    let rho: Vec<f64> = rows
        .iter()
        .map(|r| r["params"]["rho_hz"].as_f64().unwrap())
        .collect();
    assert_eq!(
        rho,
        (0..11).map(|k| 35.0 + 5.0 * k as f64).collect::<Vec<_>>()
    );
    for r in rows {
        assert_eq!(r["status"], "error", "{r}");
        assert!(
            r["error"]
                .as_str()
                .unwrap()
                .contains("no-such-controller.json"),
            "{r}"
        );
    }
    assert_eq!(m["counts"]["error"], 11);
    assert!(m["counts"]["pass_rate"].is_null());

    let o = bench(&[
        "sweep",
        "mivida-frequency-grid",
        "--set",
        &set,
        "--out",
        s(&out),
        "--executor",
        "slurm",
        "--dry-run",
        "--max-parallel",
        "4",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let script = String::from_utf8_lossy(&o.stdout);
    assert!(script.contains("#SBATCH --array=0-10%4"), "{script}");
    assert!(
        script.contains("mivida-frequency-grid.toml --set controller=")
            && script.contains("--point \"$SLURM_ARRAY_TASK_ID\""),
        "{script}"
    );
}

/// A sweep on a real bus (the UDP host bus: wall-clock timing) runs one
/// point at a time, says so, and its points still complete.
#[test]
fn a_real_bus_sweep_runs_one_point_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("udp");
    let (group, port) = common::unique_udp(9);
    let f = sweep_file(
        dir.path(),
        "udp",
        "scenario = \"fin-servo\"\n[[param]]\nkey = \"duration_s\"\nvalues = [0.3, 0.4]\n",
    );
    let bus = format!("bus=udp:{group}:{port}");
    let o = bench(&[
        "sweep",
        &f,
        "--set",
        &bus,
        "--jobs",
        "2",
        "--out",
        s(&out),
        "--quiet",
    ]);
    let t = text(&o);
    assert!(
        t.contains("running one point at a time (--jobs 2 ignored)"),
        "{t}"
    );
    let m = json(&out.join("sweep.json"));
    assert_eq!(m["counts"]["error"], 0, "{t}");
    assert_eq!(m["counts"]["missing"], 0, "{t}");
    let sum = json(&out.join("points/1/summary.json"));
    assert!(sum["bus"].as_str().unwrap().contains("udp"), "{sum}");
    assert!(
        (sum["duration_s"].as_f64().unwrap() - 0.4).abs() < 0.01,
        "{sum}"
    );
}

/// A sweep point runs the scenario as `bench run` does, experiment included:
/// a robot point writes the robot report beside its summary (one dispatcher,
/// bench/src/experiment.rs), and its metrics equal the same run's by `bench run`.
#[test]
fn a_robot_point_writes_the_robot_report_like_bench_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let f = sweep_file(
        dir.path(),
        "robot",
        "scenario = \"robot-state-feedback\"\n[set]\nduration_s = 2.0\n[[param]]\nkey = \"controller.params.r1\"\nvalues = [20.0]\n",
    );
    let o = bench(&["sweep", &f, "--out", s(&out), "--quiet"]);
    assert!(o.status.code() != Some(2), "{}", text(&o));
    let report = out.join("points/0/report.html");
    let html = std::fs::read_to_string(&report)
        .unwrap_or_else(|e| panic!("{}: {e}\n{}", report.display(), text(&o)));
    assert!(html.contains("<svg"), "no plot in {}", report.display());
    let run_out = dir.path().join("run");
    let o = bench(&[
        "run",
        "robot-state-feedback",
        "--sim-time",
        "--duration",
        "2",
        "--quiet",
        "--out",
        s(&run_out),
    ]);
    assert!(o.status.code() != Some(2), "{}", text(&o));
    assert!(run_out.join("report.html").exists(), "{}", text(&o));
    let a = json(&out.join("points/0/summary.json"));
    let b = json(&run_out.join("summary.json"));
    for (name, m) in a["metrics"].as_object().unwrap() {
        let (va, vb) = (&m["value"], &b["metrics"][name]["value"]);
        if va.is_number() && !name.contains("missed") && !name.contains("tet") {
            let (x, y) = (va.as_f64().unwrap(), vb.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(1.0),
                "{name}: point {x} vs run {y}"
            );
        }
    }
}
