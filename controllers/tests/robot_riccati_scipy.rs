//! P2(t) of (28), as stored and interpolated at run time, against scipy's
//! solve_ivp integrating (28) backwards (`tests/python/robot_riccati_check.py`):
//! relative error ≤ 1e-6 at the knots and half-way between them, and the
//! table periodic (one period backwards from P2(T) gives P2(0)).

use controllers::robot::reference::SinusoidalReference;
use controllers::robot::riccati::{PeriodicRiccati, RiccatiSpec};
use controllers::robot::state_feedback::Weights;
use std::fmt::Write as _;
use std::process::Command;

#[test]
fn periodic_riccati_matches_scipy_solve_ivp() {
    let r = SinusoidalReference::paper();
    let w = Weights::paper();
    let spec = RiccatiSpec {
        q2: w.q2,
        r2: w.r2,
        period_s: r.period_s(),
        knots: 4096,
        substeps: 16,
        tol: 1e-12,
        max_periods: 400,
    };
    let p2 = PeriodicRiccati::solve(spec, |t| r.u1d(t)).expect("offline Riccati");
    let h = p2.step_s();
    let mut table = String::new();
    // Knots and mid-points (where interpolation error peaks), every 37th
    // interval to keep the check fast, plus both ends of the period.
    let mut times: Vec<f64> = (0..4096)
        .step_by(37)
        .flat_map(|k| [k as f64 * h, (k as f64 + 0.5) * h])
        .collect();
    times.push(0.0);
    times.push(r.period_s());
    for t in times {
        let p = p2.eval(t);
        write!(table, "{t:.17e}").unwrap();
        for i in 0..3 {
            for j in 0..3 {
                write!(table, " {:.17e}", p[(i, j)]).unwrap();
            }
        }
        table.push('\n');
    }
    let dir = std::env::temp_dir().join(format!("robot_riccati_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("p2.txt");
    std::fs::write(&path, table).unwrap();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/python/robot_riccati_check.py"
    );
    let out = Command::new("python3")
        .arg(script)
        .arg(&path)
        .args([r.a0, r.a1, r.omega_radps, w.q2, w.r2].map(|v| format!("{v:.17e}")))
        .output()
        .expect("python3 runs");
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "scipy cross-check failed: {stdout}");
}
