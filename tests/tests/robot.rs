//! The car-like robot (issue 6) over the simulated bus in virtual time,
//! against a pure kinematic simulation of the same controller (no bus,
//! `controllers::robot::sim`).
//!
//! `robot-state-feedback` flies the near-optimal law over the bus (the
//! sub-optimal one in its kinematic shadow); the same scenario with
//! `variant = "sub_optimal"` flies the sub-optimal law over the bus. So both
//! residues below come from bus trajectories of their own law.
//!
//! Tolerances: the bus run differs from the kinematic simulation by the
//! pose noise, the encoders' and DBC's quantisation, one cycle of bus
//! latency and the drives' 10 ms lag (which the simulation models with the
//! same lag and limits): residue integrals within 30 %, costs within 5 %,
//! final ‖x_e‖ within 30 %.

mod common;
use common::*;

use controllers::robot::controller::{RobotTrackingController, RobotTrackingParams};
use controllers::robot::sim::{simulate, Actuators};
use std::path::Path;

fn scenario_text() -> String {
    scenario_file("robot-state-feedback")
}

fn scenario_file(name: &str) -> String {
    std::fs::read_to_string(root().join(format!("scenarios/{name}.toml"))).unwrap()
}

fn run_bus(dir: &Path, text: &str) -> serde_json::Value {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).unwrap();
    let out = dir.join("out");
    let o = bench(&[
        "run",
        path.to_str().unwrap(),
        "--bus",
        "sim",
        "--sim-time",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text_of(&o));
    summary(&out)
}

/// The run's report.html (bench/src/robot_report.rs): every figure of the
/// paper's Fig. 1 (and Fig. 2d with an observer), and the replay of the
/// recorded run through a fresh law reproduces the recorded commands exactly.
fn check_report(dir: &Path, observer: bool) {
    let path = dir.join("out").join("report.html");
    let h = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for needle in [
        "(Fig. 1a)",
        "(Fig. 1b)",
        "(Fig. 1c)",
        "(Fig. 1d)",
        "Optimality residue",
        "Cartesian phase portrait",
    ] {
        assert!(h.contains(needle), "{}: no {needle}", path.display());
    }
    assert_eq!(h.contains("Observer (Fig. 2d)"), observer);
    assert!(
        h.contains("its commands agree with the recorded ones to 0.000e0 rad/s"),
        "the replay differs from the run: {}",
        h.split("Replay</h2>")
            .nth(1)
            .unwrap_or("")
            .chars()
            .take(300)
            .collect::<String>()
    );
}

fn text_of(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn metric(s: &serde_json::Value, name: &str) -> f64 {
    s["metrics"][name]["value"]
        .as_f64()
        .unwrap_or_else(|| panic!("summary has no metric {name}"))
}

/// The kinematic simulation of the scenario's own controller parameters.
fn sim(variant: &str, act: Actuators) -> (f64, f64, f64, f64) {
    sim_of(&scenario_text(), variant, act)
}

fn sim_of(text: &str, variant: &str, act: Actuators) -> (f64, f64, f64, f64) {
    let v: toml::Table = toml::from_str(text).unwrap();
    let mut p: RobotTrackingParams = v["controller"]["params"].clone().try_into().unwrap();
    p.variant = variant.into();
    p.shadow = false;
    p.cycle_s = 1.0 / v["cycle_hz"].as_float().unwrap();
    let c = RobotTrackingController::new(&p).unwrap();
    let mut law = c.law().clone();
    let pose0: [f64; 4] = v["emulator"]["initial_pose"].clone().try_into().unwrap();
    let t_end: f64 = v["duration_s"].as_float().unwrap();
    let res = simulate(&mut law, pose0, 1e-3, t_end, act, 1000);
    let f = law.figures();
    (
        f.residue_integral,
        f.cost(),
        res.final_tracking_error,
        f.cost_state,
    )
}

fn lag() -> Actuators {
    let v: toml::Table = toml::from_str(&scenario_text()).unwrap();
    let e = &v["emulator"];
    Actuators::Lag {
        wheel_tau_s: e["drive"]["tau_s"].as_float().unwrap(),
        steer_tau_s: e["steer"]["tau_s"].as_float().unwrap(),
        wheel_rate_max_radps: e["drive"]["rate_max_radps"].as_float().unwrap(),
        steer_rate_max_radps: e["steer"]["rate_max_radps"].as_float().unwrap(),
    }
}

#[test]
fn state_feedback_over_the_bus_matches_the_kinematic_simulation() {
    let d = tempfile::tempdir().unwrap();
    let text = scenario_text();
    let near = run_bus(&d.path().join("near"), &text);
    let sub_text = text.replace("variant = \"near_optimal\"", "variant = \"sub_optimal\"");
    assert_ne!(sub_text, text);
    let sub = run_bus(&d.path().join("sub"), &sub_text);
    assert_eq!(near["pass"], true, "{}", near["metrics"]);
    check_report(&d.path().join("near"), false);

    let bus_near = (
        metric(&near, "residue_near_optimal"),
        metric(&near, "cost_near_optimal"),
        metric(&near, "final_tracking_error"),
    );
    let bus_sub = (
        metric(&sub, "residue_sub_optimal"),
        metric(&sub, "cost_sub_optimal"),
        metric(&sub, "final_tracking_error"),
    );
    let sim_near = sim("near_optimal", lag());
    let sim_sub = sim("sub_optimal", lag());
    let ideal_near = sim("near_optimal", Actuators::Ideal);
    let ideal_sub = sim("sub_optimal", Actuators::Ideal);
    eprintln!(
        "bus   near: residue {:.4e} J {:.3} |xe| {:.2e}",
        bus_near.0, bus_near.1, bus_near.2
    );
    eprintln!(
        "bus   sub:  residue {:.4e} J {:.3} |xe| {:.2e}",
        bus_sub.0, bus_sub.1, bus_sub.2
    );
    eprintln!(
        "sim   near: residue {:.4e} J {:.3} |xe| {:.2e} (drive lag)",
        sim_near.0, sim_near.1, sim_near.2
    );
    eprintln!(
        "sim   sub:  residue {:.4e} J {:.3} |xe| {:.2e} (drive lag)",
        sim_sub.0, sim_sub.1, sim_sub.2
    );
    eprintln!(
        "ideal near: residue {:.4e} J {:.3} |xe| {:.2e}",
        ideal_near.0, ideal_near.1, ideal_near.2
    );
    eprintln!(
        "ideal sub:  residue {:.4e} J {:.3} |xe| {:.2e}",
        ideal_sub.0, ideal_sub.1, ideal_sub.2
    );

    // The paper's claim, on bus trajectories of each law.
    assert!(
        bus_near.0 * 10.0 <= bus_sub.0,
        "near {:.3e} vs sub {:.3e}",
        bus_near.0,
        bus_sub.0
    );
    // Bus against the kinematic simulation with the same drive lag.
    for (b, s, what) in [(bus_near, sim_near, "near"), (bus_sub, sim_sub, "sub")] {
        assert!(
            (b.0 - s.0).abs() <= 0.3 * s.0,
            "{what}: residue bus {:.4e} vs sim {:.4e}",
            b.0,
            s.0
        );
        assert!(
            (b.1 - s.1).abs() <= 0.05 * s.1,
            "{what}: cost bus {:.3} vs sim {:.3}",
            b.1,
            s.1
        );
        // The 10 ms drive lag leaves a steady ‖x_e‖ of a few mm on the moving
        // reference (ideal actuators: ≈ 1e-5): bus and simulation agree on it.
        assert!(
            b.2 < 1e-2 && (b.2 - s.2).abs() <= 0.3 * s.2,
            "{what}: final |xe| bus {:.2e} sim {:.2e}",
            b.2,
            s.2
        );
    }
    // Ideal actuators track to the ZOH floor; the lag is what leaves mm.
    assert!(ideal_near.2 < 1e-4 && ideal_sub.2 < 1e-4);
    // The shadow (sub-optimal law on the controller's kinematic model, ideal
    // actuators) agrees with the ideal-actuator simulation.
    let shadow = metric(&near, "residue_sub_optimal");
    assert!(
        (shadow - ideal_sub.0).abs() <= 0.05 * ideal_sub.0,
        "shadow {shadow:.4e} vs ideal sim {:.4e}",
        ideal_sub.0
    );
}

/// Output feedback: both laws over the bus (only x_c, y_c used), observer
/// converged, near-optimal residue ≥ 10× lower; against the kinematic
/// simulation (same drive lag, no pose noise): residues within a factor 2
/// (the 20 µm pose noise enters the innovation terms of (72)/(74)), costs
/// within 10 %.
#[test]
fn output_feedback_over_the_bus_matches_the_kinematic_simulation() {
    let d = tempfile::tempdir().unwrap();
    let text = scenario_file("robot-output-feedback");
    let near = run_bus(&d.path().join("near"), &text);
    let sub_text = text.replace("variant = \"near_optimal\"", "variant = \"sub_optimal\"");
    assert_ne!(sub_text, text);
    let sub = run_bus(&d.path().join("sub"), &sub_text);
    assert_eq!(near["pass"], true, "{}", near["metrics"]);
    check_report(&d.path().join("near"), true);
    let bn = (
        metric(&near, "residue_near_optimal"),
        metric(&near, "cost_near_optimal"),
    );
    let bs = (
        metric(&sub, "residue_sub_optimal"),
        metric(&sub, "cost_sub_optimal"),
    );
    let sn = sim_of(&text, "near_optimal", lag());
    let ss = sim_of(&text, "sub_optimal", lag());
    eprintln!(
        "output bus near: residue {:.4e} J {:.3}; sub: residue {:.4e} J {:.3}",
        bn.0, bn.1, bs.0, bs.1
    );
    eprintln!("output sim near: residue {:.4e} J {:.3}; sub: residue {:.4e} J {:.3} (drive lag, no noise)", sn.0, sn.1, ss.0, ss.1);
    eprintln!(
        "observer error final: near {:.2e} sub {:.2e}; max cond(S_o) {:.2e}",
        metric(&near, "observer_error_final"),
        metric(&sub, "observer_error_final"),
        near["metrics"]["observer_max_cond"]["value"]
            .as_f64()
            .unwrap_or(f64::NAN)
    );
    assert!(bn.0 * 10.0 <= bs.0, "near {:.3e} vs sub {:.3e}", bn.0, bs.0);
    for (b, s, what) in [(bn, sn, "near"), (bs, ss, "sub")] {
        assert!(
            b.0 <= 2.0 * s.0 && b.0 >= 0.5 * s.0,
            "{what}: residue bus {:.4e} vs sim {:.4e}",
            b.0,
            s.0
        );
        assert!(
            (b.1 - s.1).abs() <= 0.1 * s.1,
            "{what}: cost bus {:.3} vs sim {:.3}",
            b.1,
            s.1
        );
    }
    assert!(metric(&near, "observer_error_final") < 2e-3);
    assert!(metric(&sub, "observer_error_final") < 2e-3);
}

/// Regulation (example 4) over the bus from several initial postures: the
/// chained state goes to the origin, [x2, x3, x4] to within 5e-2 and x1 as
/// (t+1)^{−1/2}; |x1(200 s)| agrees with the pure kinematic simulation of
/// the same law on chained form (1) within 15 % (measured: 0.4–11 %; from
/// (−2, −1, π, 0) u1(t0) = c_u‖x(t0)‖ = 3.9 needs ω_c1 = 129 rad/s at
/// θ_c = 72°, beyond the drive's 60 rad/s limit, and the drives' 10 ms lag
/// and the 0.16 s before the τ-sweep is ready shift the slowly decaying x1).
#[test]
fn regulation_over_the_bus_from_several_postures() {
    use controllers::robot::chained::{chained_rhs, CarGeometry};
    use controllers::robot::regulation::{RegulationLaw, RegulationParams};
    let d = tempfile::tempdir().unwrap();
    let text = scenario_file("robot-regulation");
    let v: toml::Table = toml::from_str(&text).unwrap();
    let c = &v["controller"]["params"];
    let g = CarGeometry {
        wheel_radius_m: c["wheel_radius_m"].as_float().unwrap(),
        wheel_base_m: c["wheel_base_m"].as_float().unwrap(),
    };
    let params = RegulationParams {
        omega_radps: c["omega_radps"].as_float().unwrap(),
        c_u: c["c_u"].as_float().unwrap(),
        q2: c["q2"].as_float().unwrap(),
        r2: c["r2"].as_float().unwrap(),
        horizon_s: c["horizon_s"].as_float().unwrap(),
        dtau: c["dtau"].as_float().unwrap(),
    };
    let t_end = v["duration_s"].as_float().unwrap();
    let default_pose = "initial_pose = [-2.0, -1.0, 1.2626272556789118, 0.0]";
    assert!(text.contains(default_pose));
    for (i, pose) in [
        [-2.0, -1.0, 1.2626272556789118, 0.0],
        [1.0, 2.0, 0.0, 0.0],
        [0.5, -1.5, -0.6, 0.2],
    ]
    .into_iter()
    .enumerate()
    {
        let t = text.replace(
            default_pose,
            &format!(
                "initial_pose = [{}, {}, {}, {}]",
                pose[0], pose[1], pose[2], pose[3]
            ),
        );
        let s = run_bus(&d.path().join(format!("p{i}")), &t);
        let (zs, x1) = (metric(&s, "final_zs_norm"), metric(&s, "final_x1"));
        // The same law on (1), ideal, no bus.
        let x0 = g.to_chained(pose);
        let mut law = RegulationLaw::new(params, x0);
        let mut x = x0;
        let h = 1e-3;
        for k in 0..(t_end / h).round() as usize {
            let (u1, u2) = law.step(k as f64 * h, x);
            let d = chained_rhs(x, u1, u2);
            x = std::array::from_fn(|j| x[j] + h * d[j]);
        }
        let zs_sim = (x[1] * x[1] + x[2] * x[2] + x[3] * x[3]).sqrt();
        eprintln!("posture {pose:?} (chained {x0:.3?}): bus |x1| {x1:.4} ‖z_s‖ {zs:.2e}; sim |x1| {:.4} ‖z_s‖ {zs_sim:.2e}", x[0].abs());
        assert!(zs < 5e-2, "‖z_s‖ = {zs}");
        assert!(
            (x1 - x[0].abs()).abs() <= 0.15 * x[0].abs().max(0.05),
            "|x1| bus {x1} vs sim {}",
            x[0].abs()
        );
    }
}

/// Bad robot parameters are refused before the run, naming the field.
#[test]
fn bad_robot_parameters_name_the_field() {
    let d = tempfile::tempdir().unwrap();
    let text = scenario_text();
    for (i, (from, to, want)) in [
        ("r2 = 20.0", "r2 = -1.0", "r2"),
        (
            "variant = \"near_optimal\"",
            "variant = \"best\"",
            "variant",
        ),
        (
            "steer_limit_rad = 1.4",
            "steer_limit_rad = 1.6",
            "steer_limit_rad",
        ),
        (
            "tau_s = 0.01                         # wheel",
            "tau_s = 0.0 # wheel",
            "drive.tau_s",
        ),
        (
            "wheel_base_m = 0.5\nsteer_limit",
            "wheel_base_m = -0.5\nsteer_limit",
            "wheel_base_m",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        assert!(text.contains(from), "{from}");
        let dir = d.path().join(format!("bad{i}"));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scenario.toml");
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        let o = bench(&[
            "run",
            path.to_str().unwrap(),
            "--bus",
            "sim",
            "--sim-time",
            "--quiet",
            "--out",
            dir.join("out").to_str().unwrap(),
        ]);
        let msg = text_of(&o);
        assert!(!o.status.success(), "{to}: accepted");
        assert!(
            msg.contains(want),
            "{to}: message does not name {want}: {msg}"
        );
    }
}
