//! The MIVIDA LPV experiments through the bench binary:
//!
//! - a bad controller.json is refused before the run, the error naming the
//!   file and the field;
//! - mivida-fixed at 60 Hz in virtual time with a real designed controller
//!   reaches the issue's ≥ 20 dB on every axis (the scenario's own bounds),
//!   stays stable, and writes its report. The controller comes from
//!   `HILBENCH_MIVIDA_CONTROLLER` when set, else from the design itself
//!   (`bench identify mivida-fixed --true-frf` then `bench design mivida` at a
//!   small order, certified).

mod common;
use common::*;

use std::path::{Path, PathBuf};

fn good_controller() -> serde_json::Value {
    let eye = |v: f64| -> serde_json::Value {
        serde_json::json!([[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, v]])
    };
    serde_json::json!({
        "schema": "hilbench.mivida_lpv.v1",
        "ts_s": 0.001,
        "inputs": ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"],
        "outputs": ["force_x_n", "force_y_n", "force_z_n"],
        "order": 1,
        "x": [eye(0.1), eye(0.0)],
        "y": [eye(1.0), eye(0.0)],
        "beta": 0.997,
        "rho_bar_hz": 60.0,
        "n_position": "output",
        "rho_interval_hz": [50.0, 70.0],
        "rate_bound_hz": 1.0,
        "force_limit_n": 2.0,
        "design": {}
    })
}

/// A change that spoils a good controller file.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn bad_controller_file_is_refused_naming_file_and_field() {
    let d = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "beta",
            Box::new(|v| v["beta"] = serde_json::json!(1.2)),
            "field `beta`",
        ),
        (
            "y0",
            Box::new(|v| v["y"][0][0][0] = serde_json::json!(2.0)),
            "field `y[0][0][0]`",
        ),
        (
            "missing",
            Box::new(|v| {
                v.as_object_mut().unwrap().remove("rho_interval_hz");
            }),
            "field `rho_interval_hz`: missing",
        ),
        (
            "ts",
            Box::new(|v| v["ts_s"] = serde_json::json!(0.002)),
            "field `ts_s`",
        ),
        (
            "outputs",
            Box::new(|v| v["outputs"][1] = serde_json::json!("thrust_n")),
            "field `outputs[1]`",
        ),
    ];
    for (name, edit, want) in cases {
        let mut v = good_controller();
        edit(&mut v);
        let path = d.path().join(format!("{name}.json"));
        std::fs::write(&path, v.to_string()).unwrap();
        let o = bench(&[
            "run",
            "mivida-fixed",
            "--sim-time",
            "--quiet",
            "--controller",
            path.to_str().unwrap(),
            "--out",
            d.path().join(name).to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", text(&o));
        assert!(
            err.contains(path.to_str().unwrap()) && err.contains(want),
            "{name}: expected the file and `{want}` in: {err}"
        );
        // Refused before the run: nothing recorded.
        assert!(!d.path().join(name).join("run.mcap").exists(), "{name}");
    }
    let o = bench(&[
        "run",
        "mivida-fixed",
        "--sim-time",
        "--quiet",
        "--out",
        d.path().join("none").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--controller"),
        "{}",
        text(&o)
    );
}

/// A designed controller: the env var's, or one designed now.
fn designed_controller(dir: &Path) -> PathBuf {
    if let Ok(p) = std::env::var("HILBENCH_MIVIDA_CONTROLLER") {
        eprintln!("controller from HILBENCH_MIVIDA_CONTROLLER={p}");
        return PathBuf::from(p);
    }
    let frf = dir.join("frf");
    let o = bench(&[
        "identify",
        "mivida-fixed",
        "--true-frf",
        "--quiet",
        "--out",
        frf.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // A small, quick design: the built-in configuration at a low order.
    let cfg_src = root().join("designs/mivida.toml");
    let mut args: Vec<String> = vec![
        "design".into(),
        "mivida".into(),
        "--frf".into(),
        frf.join("frf.json").display().to_string(),
        "--out".into(),
        dir.join("design").display().to_string(),
    ];
    if let Ok(t) = std::fs::read_to_string(&cfg_src) {
        let order = std::env::var("HILBENCH_MIVIDA_TEST_ORDER").unwrap_or_else(|_| "4".into());
        let t: String = t
            .lines()
            .map(|l| {
                if l.trim_start().starts_with("order =") {
                    format!("order = {order}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let cfg = dir.join("design.toml");
        std::fs::write(&cfg, t).unwrap();
        args.push("--config".into());
        args.push(cfg.display().to_string());
    }
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let t0 = std::time::Instant::now();
    let o = bench(&a);
    assert!(o.status.success(), "bench design mivida: {}", text(&o));
    eprintln!("designed in {:.1} s", t0.elapsed().as_secs_f64());
    dir.join("design").join("controller.json")
}

#[test]
fn fixed_60hz_closed_loop_attenuates_20db_on_every_axis() {
    let d = tempfile::tempdir().unwrap();
    let ctrl = designed_controller(d.path());
    let out = d.path().join("run");
    let o = bench(&[
        "run",
        "mivida-fixed",
        "--sim-time",
        "--quiet",
        "--rho-hz",
        "60",
        "--controller",
        ctrl.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    eprintln!("{}", String::from_utf8_lossy(&o.stdout));
    let s = summary(&out);
    let m = &s["mivida_lpv"];
    let att: Vec<f64> = (0..3)
        .map(|k| m["attenuation_db"][k].as_f64().unwrap())
        .collect();
    eprintln!(
        "attenuation at 60 Hz: x {:.2} dB, y {:.2} dB, z {:.2} dB",
        att[0], att[1], att[2]
    );
    assert_eq!(m["stable"], serde_json::json!(true), "{}", m["stable_note"]);
    for (k, a) in att.iter().enumerate() {
        assert!(*a >= 20.0, "axis {k}: {a} dB < 20 dB");
    }
    // The scenario's bounds said the same (exit 0, every metric passed).
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(s["pass"], serde_json::json!(true));
    for name in [
        "attenuation_x_60hz_db",
        "attenuation_y_60hz_db",
        "attenuation_z_60hz_db",
        "stable",
        "lpv_tet_p99_us",
    ] {
        assert_eq!(
            s["metrics"][name]["pass"],
            serde_json::json!(true),
            "{name}: {}",
            s["metrics"][name]
        );
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("Table I") && html.contains("17.42"),
        "report lacks the paper's table"
    );
    assert!(out.join("rho.csv").exists());
}
