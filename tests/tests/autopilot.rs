//! The missile pitch autopilot (issue 5): the plant over the bus, the
//! Riccati/H∞ machinery against scipy, and the local designs against scipy
//! and python-control.

mod common;
use common::*;

use controllers::robust::{care, hinf_norm, StateSpace};
use nalgebra::DMatrix;
use plant_emulators::missile::{AirframeModel, MissileParams};
use std::io::Write;
use std::process::{Command, Stdio};

/// A small deterministic generator (the test must not depend on our own RNG wiring).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn mat(&mut self, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| self.next())
    }
}

fn rows(m: &DMatrix<f64>) -> serde_json::Value {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect::<Vec<f64>>())
        .collect::<Vec<_>>()
        .into()
}

fn python_json(script: &str, input: &serde_json::Value) -> serde_json::Value {
    let mut child = Command::new("python3")
        .arg(root().join("tests/python").join(script))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{script} failed");
    serde_json::from_slice(&out.stdout).expect("python prints JSON")
}

#[test]
fn riccati_and_hinf_norm_match_scipy_on_random_problems() {
    if !require_python(&["scipy", "numpy"]) {
        return;
    }
    let mut r = Lcg(0x5eed_0005);
    let mut cares = Vec::new();
    let mut i = 0;
    while cares.len() < 30 {
        let n = 2 + i % 9;
        let m = 1 + i % 3;
        i += 1;
        // Shift A around the imaginary axis: some open-loop unstable problems.
        let a = r.mat(n, n) + DMatrix::identity(n, n) * r.next();
        let b = r.mat(n, m);
        let cq = r.mat(n, n);
        let q = cq.transpose() * &cq + DMatrix::identity(n, n) * 0.1;
        let x = care(&a, &(&b * b.transpose()), &q).expect("stabilisable, detectable");
        // Agreement to 1e-8 is only meaningful when X is well conditioned
        // (relative accuracy ≈ cond(X)·ε): keep problems with cond(X) < 1e6.
        let ev = x.symmetric_eigenvalues();
        if ev.max() / ev.min().abs() > 1e6 {
            continue;
        }
        cares.push(serde_json::json!({"a": rows(&a), "b": rows(&b), "q": rows(&q), "x": rows(&x)}));
    }
    assert!(i < 60, "too many ill-conditioned draws: {i}");
    let mut hinfs = Vec::new();
    for i in 0..15 {
        let n = 2 + i % 7;
        // Stable: A = M − (ρ(M) + margin) I.
        let mm = r.mat(n, n) * 3.0;
        let rho = mm
            .complex_eigenvalues()
            .iter()
            .map(|l| l.re)
            .fold(f64::MIN, f64::max);
        let a = &mm - DMatrix::identity(n, n) * (rho + 0.05 + 0.5 * r.next().abs());
        let g = StateSpace::new(a, r.mat(n, 2), r.mat(2, n), r.mat(2, 2) * 0.3).unwrap();
        let (norm, _) = hinf_norm(&g, 1e-12).expect("stable");
        hinfs.push(serde_json::json!({"a": rows(&g.a), "b": rows(&g.b), "c": rows(&g.c), "d": rows(&g.d), "norm": norm}));
    }
    let res = python_json(
        "care_check.py",
        &serde_json::json!({"care": cares, "hinf": hinfs}),
    );
    let care_err = res["care_max_rel"].as_f64().unwrap();
    let hinf_err = res["hinf_max_rel"].as_f64().unwrap();
    eprintln!("CARE vs scipy max rel {care_err:.2e}; H∞ vs sweep max rel {hinf_err:.2e}");
    assert!(care_err < 1e-8, "CARE differs from scipy by {care_err}");
    assert!(
        hinf_err < 1e-8,
        "H∞ norm differs from the refined sweep by {hinf_err}"
    );
}

#[test]
fn design_matches_scipy_and_python_control_and_meets_table1() {
    if !require_python(&["scipy", "numpy", "control"]) {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let o = bench(&["design", "autopilot", "--out", d.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let st = Command::new("python3")
        .arg(root().join("tests/python/autopilot_design_check.py"))
        .arg(d.path().join("controller.json"))
        .arg(root().join("scenarios/autopilot-open-loop.toml"))
        .status()
        .unwrap();
    assert!(
        st.success(),
        "the Rust design disagrees with scipy/python-control"
    );
    let s = summary(d.path());
    assert_eq!(s["requirements_met"], true, "{s}");
    // The paper's Figs. 2–3: one curve per local controller, one bar per U_i.
    for (f, names) in [
        ("covering_margin.svg", ["C1 (M 1.5)", "C4 (M 3)"]),
        ("covering_neighbourhoods.svg", ["U1 (γ", "U4 (γ"]),
    ] {
        let svg = std::fs::read_to_string(d.path().join(f)).unwrap();
        for n in names {
            assert!(
                svg.contains(n) || svg.contains("`plots` feature"),
                "{f}: no {n}"
            );
        }
    }
    // Defs. 1–2 on the frozen-Mach sweep: the neighbourhoods cover Mach
    // 1.5–3 and every pair of neighbours overlaps between their points.
    assert_eq!(s["covering"]["covers_envelope"], true, "{}", s["covering"]);
    let ov = s["overlaps_mach"].as_array().unwrap();
    assert_eq!(ov.len(), 3);
    for (i, o) in ov.iter().enumerate() {
        let (b, c) = (o[0].as_f64().unwrap(), o[1].as_f64().unwrap());
        let m = [1.5, 1.95, 2.55, 3.0];
        assert!(
            m[i] <= b && b < c && c <= m[i + 1],
            "overlap {i}: [{b}, {c}]"
        );
    }
    // The paper's Table 1 requirements and Table 2 ranges (ε 0.55–0.58, GM
    // 13.7–15.1 dB, PM 73–75°), with the slack the reference notes found
    // feasible with these weights (ε_max 0.54–0.57).
    for i in 0..4 {
        let eps = s["epsilon"][i].as_f64().unwrap();
        let gm = s["gm_db"][i].as_f64().unwrap();
        let pm = s["pm_deg"][i].as_f64().unwrap();
        let ts = s["settling_s"][i].as_f64().unwrap();
        let os = s["overshoot_pct"][i].as_f64().unwrap();
        // Zero steady-state error: W1's integrator with W2's q washout gives
        // the linear loop a DC gain of exactly 1 (rounding only).
        let sse = s["steady_state_err_pct"][i].as_f64().unwrap();
        assert!(sse < 1e-6, "P{} steady-state error {sse} %", i + 1);
        // No slow tail left where the flights measure the steady-state
        // error (from 1 s after the step on, designs/autopilot.toml).
        let tail = s["tail_err_pct"][i].as_f64().unwrap();
        assert!(tail < 0.5, "P{} error after 1 s {tail} %", i + 1);
        assert!((0.5..=0.6).contains(&eps), "P{} ε {eps}", i + 1);
        assert!(gm > 10.0 && pm > 45.0, "P{} GM {gm} PM {pm}", i + 1);
        assert!(
            ts < 1.0 && os < 10.0,
            "P{} settling {ts} overshoot {os}",
            i + 1
        );
    }
}

/// LMI (8)/(24) (common P, clarabel): `lmi_certificate_ok` is computed, not
/// assumed. The summary's flag equals lmi.json's, which equals "every
/// assembled matrix has a negative largest eigenvalue" (the Rust check), and
/// tests/python/autopilot_lmi_check.py re-assembles every matrix (8) with
/// numpy from the plant and gain matrices, recomputes the flag from
/// numpy.linalg.eigvalsh, and solves the first stage again with cvxpy +
/// CLARABEL (same optimum Σ g_i within 2 %). The rate bound is computed and
/// compared with the flights' prescribed Mach rate.
#[test]
fn lmi_certificate_is_computed_and_matches_numpy_and_cvxpy() {
    if !require_python(&["numpy", "cvxpy"]) {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let o = bench(&["design", "autopilot", "--out", d.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(d.path());
    let lmi: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("lmi.json")).unwrap()).unwrap();
    let nc = s["not_computed"].as_array().unwrap();
    assert!(
        !nc.iter()
            .any(|v| v == "lmi_certificate_ok" || v == "rate_bound_per_s"),
        "{nc:?}"
    );
    let worst = lmi["loops"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["max_eig"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    let ok = s["lmi_certificate_ok"].as_bool().unwrap();
    assert_eq!(ok, lmi["lmi_certificate_ok"].as_bool().unwrap());
    assert_eq!(
        ok,
        lmi["feasible"].as_bool().unwrap() && worst < 0.0,
        "worst {worst}"
    );
    assert_eq!(s["lmi"]["worst_max_eig"].as_f64().unwrap(), worst);
    let rb = s["rate_bound_per_s"].as_f64().unwrap();
    assert!(rb.is_finite() && rb >= 0.0, "rate bound {rb}");
    assert_eq!(
        s["rate_bound_covers_flights"].as_bool().unwrap(),
        rb > 0.15,
        "flown rate {}",
        s["flown_mach_rate_per_s"]
    );
    let st = Command::new("python3")
        .arg(root().join("tests/python/autopilot_lmi_check.py"))
        .arg(d.path().join("lmi.json"))
        .arg(d.path().join("controller.json"))
        .status()
        .unwrap();
    assert!(
        st.success(),
        "the LMI certificate disagrees with numpy/cvxpy"
    );
}

/// Open loop over the simulated bus, Mach held at 3: the airframe starts
/// trimmed with the fin at zero (C_M(α, 3, 0) = 0, found here by bisection);
/// a 0.5° gust at 3 s makes the recorded pitch rate ring at the damped
/// short-period frequency of the linearised airframe (within 2 %) and decay at
/// its rate (within 15 %). (At α = 0 and M > 2.625 the airframe is statically
/// unstable, c_m(−7 + 8M/3) > 0, so the scenario's 5° gust at α = 0 is a
/// nonlinear swing, not a test of the linearisation.)
#[test]
fn open_loop_gust_rings_at_the_linearised_short_period() {
    let text_sc =
        std::fs::read_to_string(root().join("scenarios/autopilot-open-loop.toml")).unwrap();
    let v: toml::Table = toml::from_str(&text_sc).unwrap();
    let mut p: MissileParams = v["emulator"].clone().try_into().unwrap();
    p.airframe.hold_mach = true;
    let model = AirframeModel::new(&p.airframe).unwrap();
    let mach = p.initial.mach;
    let (mut lo, mut hi) = (0.5f64.to_radians(), 10f64.to_radians());
    let cm_lo = model.coeff.c_m(lo, mach, 0.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if (model.coeff.c_m(mid, mach, 0.0) > 0.0) == (cm_lo > 0.0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let alpha_trim = 0.5 * (lo + hi);
    let (_, q_trim) = model.trim(alpha_trim, mach);
    let text_sc = text_sc
        .replace("hold_mach = false", "hold_mach = true")
        .replace(
            "[emulator.initial]\nalpha_rad = 0.0\nq_radps = 0.0",
            &format!("[emulator.initial]\nalpha_rad = {alpha_trim}\nq_radps = {q_trim}"),
        )
        .replace(
            "alpha_step_rad = 0.08726646259943295",
            "alpha_step_rad = 0.008726646259943295",
        );
    assert!(text_sc.contains(&format!("alpha_rad = {alpha_trim}")));
    let d = tempfile::tempdir().unwrap();
    let sc = d.path().join("trimmed.toml");
    std::fs::write(&sc, &text_sc).unwrap();
    let o = bench(&[
        "run",
        sc.to_str().unwrap(),
        "--duration",
        "8",
        "--sim-time",
        "--quiet",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let data = std::fs::read(d.path().join("run.mcap")).unwrap();
    let mut q = Vec::new();
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        if m.channel.topic.ends_with("/decoded/MISSILE_IMU") {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            q.push((m.publish_time, v["PitchRate_radps"].as_f64().unwrap()));
        }
    }
    q.sort_by_key(|s| s.0);
    assert!(q.len() > 7900, "{} samples", q.len());
    let t0 = q[0].0;
    let ts = |s: &(u64, f64)| (s.0 - t0) as f64 * 1e-9;
    let q_before = q.iter().filter(|s| ts(s) > 2.0 && ts(s) < 2.9).map(|s| s.1);
    let n_before = q_before.clone().count() as f64;
    let q_mean = q_before.sum::<f64>() / n_before;
    // Smooth (21-sample moving average: ≈ 1° of phase lag at 5.6 rad/s, the
    // same for every crossing), then zero crossings about the trim rate with
    // hysteresis (noise σ ≈ 2e-3 rad/s) and the largest |q| between crossings.
    let after: Vec<(f64, f64)> = q
        .iter()
        .filter(|s| ts(s) > 3.02 && ts(s) < 7.98)
        .map(|s| (ts(s), s.1 - q_mean))
        .collect();
    let smooth: Vec<(f64, f64)> = after
        .windows(21)
        .map(|w| (w[10].0, w.iter().map(|s| s.1).sum::<f64>() / 21.0))
        .collect();
    let thr = 0.01;
    let (mut cross, mut peaks) = (Vec::new(), Vec::new());
    let mut sign = 0i8;
    let mut last_cross_t = f64::NAN;
    let mut peak = (0.0f64, 0.0f64);
    for w in smooth.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b.1.abs() > peak.1 {
            peak = (b.0, b.1.abs());
        }
        if sign >= 0 && b.1 > thr {
            sign = 1;
        }
        if sign <= 0 && b.1 < -thr {
            sign = -1;
        }
        let crossed =
            (sign == 1 && a.1 > 0.0 && b.1 <= 0.0) || (sign == -1 && a.1 < 0.0 && b.1 >= 0.0);
        if crossed {
            let t = a.0 + (b.0 - a.0) * a.1 / (a.1 - b.1);
            if sign == 1 {
                cross.push(t);
            }
            if last_cross_t.is_finite() {
                peaks.push(peak);
            }
            last_cross_t = t;
            peak = (0.0, 0.0);
            sign = 0;
        }
    }
    assert!(cross.len() >= 2, "crossings {cross:?}");
    let period = (cross[cross.len() - 1] - cross[0]) / (cross.len() - 1) as f64;
    let measured_w = 2.0 * std::f64::consts::PI / period;
    let lin = model.linearise(
        alpha_trim,
        mach,
        p.servo.omega_rad_s,
        p.servo.zeta,
        p.imu.x_a_m,
    );
    let sp = lin
        .a
        .view((0, 0), (2, 2))
        .clone_owned()
        .complex_eigenvalues()
        .iter()
        .copied()
        .max_by(|a, b| a.im.total_cmp(&b.im))
        .unwrap();
    // Decay: fit ln|peak| against time (noise-free enough at this amplitude).
    let big: Vec<(f64, f64)> = peaks.iter().copied().filter(|p| p.1 > 0.01).collect();
    assert!(big.len() >= 3, "peaks {peaks:?}");
    let n = big.len() as f64;
    let (mt, ml) = (
        big.iter().map(|p| p.0).sum::<f64>() / n,
        big.iter().map(|p| p.1.ln()).sum::<f64>() / n,
    );
    let slope = big
        .iter()
        .map(|p| (p.0 - mt) * (p.1.ln() - ml))
        .sum::<f64>()
        / big.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>();
    eprintln!(
        "trim alpha {:.3} deg; ringing {measured_w:.3} rad/s decay {slope:.3} /s; linearised {:.3} rad/s, {:.3} /s",
        alpha_trim.to_degrees(),
        sp.im,
        sp.re
    );
    assert!(
        (measured_w - sp.im).abs() < 0.02 * sp.im,
        "{measured_w} vs {}",
        sp.im
    );
    assert!(
        (slope - sp.re).abs() < 0.15 * sp.re.abs(),
        "{slope} vs {}",
        sp.re
    );
}

/// `bench run SCENARIO --sim-time --quiet --out DIR`.
fn run_sim(scenario: &str, out: &std::path::Path) -> std::process::Output {
    bench(&[
        "run",
        scenario,
        "--sim-time",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The gain-scheduled autopilot over the simulated bus (scenario
/// autopilot-steps): every metric bound of the scenario holds, the flight
/// crossed the whole envelope (Mach 3 → 1.5, so every overlap of law (26)),
/// and the recorded normal acceleration ends each step near its command.
#[test]
fn autopilot_steps_fly_the_envelope_within_bounds() {
    let d = tempfile::tempdir().unwrap();
    let o = run_sim("autopilot-steps", d.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(d.path());
    let m = &s["metrics"];
    for name in [
        "settling_s_max",
        "overshoot_pct_max",
        "steady_state_err_max",
        "stable",
        "steps",
    ] {
        assert_eq!(m[name]["pass"], true, "{name}: {}", m[name]);
    }
    // Independent of the controller's own figures: the recorded IMU η 0.3 s
    // before each step's end against the command, within 6 % of the step.
    let data = std::fs::read(d.path().join("run.mcap")).unwrap();
    let (mut eta, mut mach) = (Vec::new(), Vec::new());
    for msg in mcap::MessageStream::new(&data).unwrap() {
        let msg = msg.unwrap();
        let t = msg.channel.topic.as_str();
        if t.ends_with("/decoded/MISSILE_IMU") || t.ends_with("/decoded/MISSILE_AIR_DATA") {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
            if let Some(x) = v.get("NormalAccel_g").and_then(|x| x.as_f64()) {
                eta.push((msg.publish_time, x));
            }
            if let Some(x) = v.get("Mach").and_then(|x| x.as_f64()) {
                mach.push(x);
            }
        }
    }
    eta.sort_by_key(|e| e.0);
    let mmin = mach.iter().copied().fold(f64::INFINITY, f64::min);
    let mmax = mach.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(mmin < 1.55 && mmax > 2.95, "Mach {mmin}..{mmax}");
    let t0 = eta[0].0;
    let at = |ts: f64| {
        eta.iter()
            .find(|e| (e.0 - t0) as f64 * 1e-9 >= ts)
            .map(|e| e.1)
            .unwrap()
    };
    // (command, previous command, end of the step) from the scenario file.
    for (r, r0, end) in [
        (-10.0, 0.0, 2.0),
        (10.0, -10.0, 3.5),
        (-15.0, 10.0, 5.0),
        (0.0, -15.0, 6.5),
        (8.0, 0.0, 8.0),
        (-6.0, 8.0, 9.9),
    ] {
        let y = at(end - 0.05);
        let f64_step: f64 = r - r0;
        assert!(
            (y - r).abs() < 0.06 * f64_step.abs(),
            "step to {r} g: η {y} g at {} s",
            end - 0.05
        );
    }
}

/// Read one decoded signal of one message from a run's record, sorted by time (s from the first).
fn signal(dir: &std::path::Path, topic_end: &str, field: &str) -> Vec<(f64, f64)> {
    let data = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut v = Vec::new();
    for msg in mcap::MessageStream::new(&data).unwrap() {
        let msg = msg.unwrap();
        if msg.channel.topic.ends_with(topic_end) {
            let j: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
            if let Some(x) = j.get(field).and_then(|x| x.as_f64()) {
                v.push((msg.publish_time, x));
            }
        }
    }
    v.sort_by_key(|s| s.0);
    let t0 = v.first().map(|s| s.0).unwrap_or(0);
    v.into_iter()
        .map(|(t, x)| ((t - t0) as f64 * 1e-9, x))
        .collect()
}

/// The 5° gust at 3 s (scenario autopilot-wind) is seen in the recorded η
/// (a jump of several g) and rejected: the recorded η is back within 0.5 g of
/// the −10 g command 1 s later, as the paper's Fig. 9 claims.
#[test]
fn autopilot_rejects_the_wind_gust_within_a_second() {
    let d = tempfile::tempdir().unwrap();
    let o = run_sim("autopilot-wind", d.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(d.path());
    assert_eq!(
        s["metrics"]["wind_recovery_s"]["pass"], true,
        "{}",
        s["metrics"]
    );
    let eta = signal(d.path(), "/decoded/MISSILE_IMU", "NormalAccel_g");
    let worst_dev = eta
        .iter()
        .filter(|s| s.0 >= 3.0 && s.0 < 3.2)
        .map(|s| (s.1 + 10.0).abs())
        .fold(0.0, f64::max);
    assert!(worst_dev > 3.0, "the gust must show: {worst_dev} g");
    let after = eta
        .iter()
        .filter(|s| s.0 >= 4.0 && s.0 < 6.0)
        .map(|s| (s.1 + 10.0).abs())
        .fold(0.0, f64::max);
    assert!(
        after < 0.5,
        "η {after} g away from the command 1 s after the gust"
    );
}

/// Robustness (the paper's Fig. 8): the four moment coefficients scaled
/// independently, uniformly within ±25 %, 50 seeded draws of
/// autopilot-robust; every draw must pass the scenario's bounds (stable,
/// settling, overshoot, steady-state error). Two runs at a time.
#[test]
fn autopilot_robust_to_25_percent_moment_uncertainty() {
    const DRAWS: usize = 50;
    const SPREAD: f64 = 0.25;
    let base = std::fs::read_to_string(root().join("scenarios/autopilot-robust.toml")).unwrap();
    let nominal = "[emulator.airframe.scale]                 # the campaign overwrites these\na_m = 1.0\nb_m = 1.0\nc_m = 1.0\nd_m = 1.0\n";
    assert!(base.contains(nominal));
    let mut r = Lcg(0x0b05_7025);
    let dir = tempfile::tempdir().unwrap();
    let mut jobs = Vec::new();
    for i in 0..DRAWS {
        let s: Vec<f64> = (0..4).map(|_| 1.0 + SPREAD * r.next()).collect();
        let text = base.replace(
            nominal,
            &format!(
                "[emulator.airframe.scale]\na_m = {}\nb_m = {}\nc_m = {}\nd_m = {}\n",
                s[0], s[1], s[2], s[3]
            ),
        );
        let sc = dir.path().join(format!("draw{i}.toml"));
        std::fs::write(&sc, text).unwrap();
        jobs.push((i, s, sc, dir.path().join(format!("out{i}"))));
    }
    let results: Vec<(usize, Vec<f64>, serde_json::Value)> = std::thread::scope(|scope| {
        let halves: Vec<_> = jobs
            .chunks(DRAWS.div_ceil(2))
            .map(|chunk| {
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|(i, s, sc, out)| {
                            let o = bench(&[
                                "run",
                                sc.to_str().unwrap(),
                                "--sim-time",
                                "--quiet",
                                "--out",
                                out.to_str().unwrap(),
                            ]);
                            assert!(o.status.code().is_some(), "{}", text(&o));
                            (*i, s.clone(), summary(out)["metrics"].clone())
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let worst = |name: &str| {
        results
            .iter()
            .map(|(_, _, m)| m[name]["value"].as_f64().unwrap_or(f64::INFINITY))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    eprintln!(
        "{DRAWS} draws: settling max {:.3} s, overshoot max {:.2} %, steady-state error max {:.2} %",
        worst("settling_s_max"),
        worst("overshoot_pct_max"),
        worst("steady_state_err_max")
    );
    let failed: Vec<_> = results
        .iter()
        .filter(|(_, _, m)| {
            m.as_object()
                .unwrap()
                .values()
                .any(|v| v["pass"] != serde_json::Value::Bool(true))
        })
        .map(|(i, s, m)| format!("draw {i} scales {s:?}: {m}"))
        .collect();
    assert!(
        failed.is_empty(),
        "{} draws failed:\n{}",
        failed.len(),
        failed.join("\n")
    );
}

/// Comparison (scenario autopilot-compare): the paper's law (26) with the
/// LMI's Q_i and the paper's overlaps, hard switching at the middle of each
/// overlap, and naive linear interpolation of K and L, flown from the same
/// file on the same command sequence. Each must pass every bound of the file;
/// the figures are printed side by side (docs/autopilot.md has them).
#[test]
fn autopilot_schedules_compared() {
    let base = std::fs::read_to_string(root().join("scenarios/autopilot-compare.toml")).unwrap();
    let line = "schedule = \"interpolate\"                   # law (26)";
    assert!(base.contains(line));
    let dir = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for schedule in ["interpolate", "hard_switch", "linear"] {
        let sc = dir.path().join(format!("{schedule}.toml"));
        std::fs::write(
            &sc,
            base.replace(line, &format!("schedule = \"{schedule}\"")),
        )
        .unwrap();
        let out = dir.path().join(schedule);
        let o = bench(&[
            "run",
            sc.to_str().unwrap(),
            "--sim-time",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{schedule}: {}", text(&o));
        let m = summary(&out)["metrics"].clone();
        let v = |n: &str| m[n]["value"].as_f64().unwrap_or(f64::NAN);
        rows.push(format!(
            "{schedule:<12} settling {:.3} s  overshoot {:.2} %  steady-state error {:.2} %  Q from LMI {}",
            v("settling_s_max"),
            v("overshoot_pct_max"),
            v("steady_state_err_max"),
            v("q_from_lmi")
        ));
        for name in [
            "settling_s_max",
            "overshoot_pct_max",
            "steady_state_err_max",
            "stable",
        ] {
            assert_eq!(m[name]["pass"], true, "{schedule} {name}: {}", m[name]);
        }
        if schedule == "interpolate" {
            assert_eq!(v("q_from_lmi"), 1.0, "law (26) did not fly the LMI's Q_i");
        }
    }
    eprintln!("{}", rows.join("\n"));
}

/// `bench run AUTOPILOT --controller FILE` (the kernel-vcan guest's way of
/// skipping the start-up design): FILE absent, the tables are designed and
/// written; present, loaded; the flight is the same, figure for figure, as
/// the one designed at run start; a file designed for other inputs (another
/// design configuration) is refused, naming the file.
#[test]
fn autopilot_tables_file_round_trips_and_is_refused_for_other_inputs() {
    let d = tempfile::tempdir().unwrap();
    let tables = d.path().join("tables.json");
    let fly = |extra: &[&str], out: &str| {
        let out = d.path().join(out);
        let mut args = vec![
            "run",
            "autopilot-robust",
            "--sim-time",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = bench(&args);
        (o, out)
    };
    let t = tables.to_str().unwrap();
    let (o, plain) = fly(&[], "plain");
    assert!(o.status.success(), "{}", text(&o));
    let (o, written) = fly(&["--controller", t], "written");
    assert!(o.status.success(), "{}", text(&o));
    assert!(tables.exists());
    let (o, loaded) = fly(&["--controller", t], "loaded");
    assert!(o.status.success(), "{}", text(&o));
    let metrics = |dir: &std::path::Path| summary(dir)["metrics"].clone();
    assert_eq!(metrics(&plain), metrics(&written));
    assert_eq!(metrics(&plain), metrics(&loaded));
    // Another design configuration: the same file no longer fits.
    let cfg = d.path().join("design.toml");
    let text_cfg = std::fs::read_to_string(root().join("designs/autopilot.toml")).unwrap();
    std::fs::write(
        &cfg,
        text_cfg.replace("gamma_factor = 1.02", "gamma_factor = 1.05"),
    )
    .unwrap();
    let sc = std::fs::read_to_string(root().join("scenarios/autopilot-robust.toml")).unwrap();
    let sc = sc.replacen(
        "plant_grid_step = 0.05\n",
        &format!(
            "plant_grid_step = 0.05\ndesign = {:?}\n",
            cfg.to_str().unwrap()
        ),
        1,
    );
    let scp = d.path().join("other.toml");
    std::fs::write(&scp, sc).unwrap();
    let out = d.path().join("other");
    let o = bench(&[
        "run",
        scp.to_str().unwrap(),
        "--sim-time",
        "--quiet",
        "--controller",
        t,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("designed for other inputs") && text(&o).contains("tables.json"),
        "{}",
        text(&o)
    );
}

/// The steady state (scenario autopilot-steps-long: the steps of
/// autopilot-steps held 3 s, each at the same starting Mach): every bound of
/// the file holds, the steady-state error (mean |η − r| over each step's last
/// 0.3 s) under the 0.5 %.
#[test]
fn autopilot_steps_held_reach_the_steady_state_within_half_a_percent() {
    let d = tempfile::tempdir().unwrap();
    let o = run_sim("autopilot-steps-long", d.path());
    assert!(o.status.success(), "{}", text(&o));
    let m = &summary(d.path())["metrics"];
    for name in [
        "settling_s_max",
        "overshoot_pct_max",
        "steady_state_err_max",
        "stable",
        "steps",
    ] {
        assert_eq!(m[name]["pass"], true, "{name}: {}", m[name]);
    }
    let e = m["steady_state_err_max"]["value"].as_f64().unwrap();
    assert!(e < 0.5, "steady-state error {e} %");
}
