//! report.html of a car-like robot run (`robot-state-feedback`,
//! `robot-output-feedback`, `robot-canopen`, `robot-regulation`): the plots of
//! the near-optimal chained-form paper's Figs. 1a–1f and 2a–2d from the run on
//! the bus, beside its summary metrics.
//!
//! The per-cycle figures the law computes on line (the tracking error x_e, the
//! feedback v, the optimality residue ‖E‖² of (40)/(54), the observer error)
//! are not recorded cycle by cycle: the report rebuilds the scenario's law and
//! replays the recorded run through it (the same measured poses at the same
//! times), which gives them back exactly — the replayed commands are compared
//! with the recorded ones and the largest difference is printed, so a replay
//! that drifted from the run would show. The sub-optimal (or near-optimal)
//! comparison law is the controller's own kinematic shadow (`shadow = true`).

use crate::runner::CycleSample;
use crate::scenario::LoadedScenario;
use crate::summary::Summary;
use crate::svg_plot::{lines, Axes, Series};
use crate::BenchError;
use controllers::Controller;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Points per plotted curve at most (the run is decimated to this).
const MAX_POINTS: usize = 3000;

/// The pose slots the robot laws read, in their order.
const POSE: [&str; 4] = ["pose_x_m", "pose_y_m", "pose_theta_rad", "pose_steer_rad"];

/// Whether `sc` is a robot scenario this report knows.
pub fn applies(sc: &LoadedScenario) -> bool {
    matches!(
        sc.scenario.controller.kind.as_str(),
        "robot_tracking" | "robot_regulation"
    )
}

/// One decimated point of the replay.
struct Point {
    t_s: f64,
    xe: [f64; 4],
    v: [f64; 2],
    residue: f64,
    shadow_xe: Option<[f64; 4]>,
    shadow_v: Option<[f64; 2]>,
    shadow_residue: Option<f64>,
    pose: [f64; 4],
    shadow_pose: Option<[f64; 4]>,
    reference_pose: [f64; 4],
    observer_error: Option<f64>,
}

/// Indices of the pose slots in the run's state slots.
fn pose_slots(state_names: &[&str]) -> Result<[usize; 4], BenchError> {
    let mut idx = [0usize; 4];
    for (k, name) in POSE.iter().enumerate() {
        idx[k] = state_names.iter().position(|n| n == name).ok_or_else(|| {
            BenchError::Config(format!(
                "robot report: the run has no state slot '{name}' (slots: {})",
                state_names.join(", ")
            ))
        })?;
    }
    Ok(idx)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn series(name: &str, pts: impl Iterator<Item = (f64, f64)>) -> Series {
    (name.to_string(), pts.collect())
}

/// Writes DIR/report.html for a robot run; `samples` and `state_names` are
/// the controller side's (empty when this process ran no controller: then
/// nothing is written and `Ok(None)` returned).
pub fn write(
    sc: &LoadedScenario,
    summary: &Summary,
    samples: &[CycleSample],
    state_names: &[&str],
    out: &Path,
) -> Result<Option<PathBuf>, BenchError> {
    if samples.is_empty() || !applies(sc) {
        return Ok(None);
    }
    let idx = pose_slots(state_names)?;
    let every = samples.len().div_ceil(MAX_POINTS).max(1);
    let pose_of = |s: &CycleSample| {
        [
            s.state[idx[0]],
            s.state[idx[1]],
            s.state[idx[2]],
            s.state[idx[3]],
        ]
    };
    let mut h = String::new();
    let title = format!("{} — robot run report", summary.scenario);
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{}</title>\
         <style>body{{font-family:sans-serif;max-width:960px;margin:auto}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px}}</style></head><body>\
         <h1>{}</h1><p>Bus: {} · {} cycles, {} missed · paper: near-optimal-nonholonomic-chained.md, section V</p>",
        esc(&title),
        esc(&title),
        esc(&summary.bus),
        summary.cycles,
        summary.missed_cycles
    );
    h.push_str(
        "<h2>Metrics</h2><table><tr><th>metric</th><th>value</th><th>bound</th><th>pass</th></tr>",
    );
    for (name, m) in &summary.metrics {
        let bound = match (m.min, m.max) {
            (Some(a), Some(b)) => format!("[{a}, {b}]"),
            (Some(a), None) => format!("≥ {a}"),
            (None, Some(b)) => format!("≤ {b}"),
            (None, None) => "—".into(),
        };
        let v = m.value.map_or("n/a".to_string(), |v| format!("{v:.6e}"));
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{v}</td><td>{bound}</td><td>{}</td></tr>",
            esc(name),
            if m.pass { "yes" } else { "NO" }
        );
    }
    h.push_str("</table>");
    let value = |k: &str| summary.metrics.get(k).and_then(|m| m.value);
    if let (Some(n), Some(s)) = (value("residue_near_optimal"), value("residue_sub_optimal")) {
        let _ = write!(
            h,
            "<p>The paper's claim: the optimality residue ∫‖E‖² over t ≥ 10 s at least ten times \
             lower under the near-optimal law. Here: near {n:.4e}, sub {s:.4e}, ratio {:.1}.</p>",
            s / n.max(1e-300)
        );
    }

    match sc.scenario.controller.kind.as_str() {
        "robot_tracking" => {
            let mut c = crate::graph::robot_tracking(sc)?;
            c.start();
            let mut pts = Vec::with_capacity(samples.len() / every + 1);
            let mut cmds = [0.0f64; 2];
            let mut max_cmd_diff = 0.0f64;
            let mut compared = 0usize;
            for (i, s) in samples.iter().enumerate() {
                let pose = pose_of(s);
                c.process(s.t_s, &[], &pose, &mut cmds);
                for (&a, &b) in cmds.iter().zip(&s.command[..2]) {
                    if a.is_finite() && b.is_finite() {
                        max_cmd_diff = max_cmd_diff.max((a - b).abs());
                    }
                }
                compared += 1;
                if i % every != 0 {
                    continue;
                }
                let law = c.law();
                let fb = law.last_feedback();
                let sh = c.shadow_law();
                let g = law.geometry();
                pts.push(Point {
                    t_s: s.t_s,
                    xe: law.tracking_error(),
                    v: fb.map_or([f64::NAN; 2], |f| [f.v1, f.v2]),
                    residue: fb.map_or(f64::NAN, |f| f.residue),
                    shadow_xe: sh.map(|l| l.tracking_error()),
                    shadow_v: sh.and_then(|l| l.last_feedback()).map(|f| [f.v1, f.v2]),
                    shadow_residue: sh.and_then(|l| l.last_feedback()).map(|f| f.residue),
                    pose,
                    shadow_pose: c.shadow_pose(),
                    reference_pose: g.from_chained(law.reference_state()),
                    observer_error: law.observer().map(|_| law.observer_error()),
                });
            }
            let bus_law = c.law().variant();
            let other = c.shadow_law().map(|l| l.variant());
            let _ = write!(
                h,
                "<h2>Replay</h2><p>The recorded run ({compared} cycles) replayed through a fresh \
                 {bus_law:?} law: its commands agree with the recorded ones to {max_cmd_diff:.3e} \
                 rad/s at most (0 when the replay is exact).</p>"
            );
            tracking_plots(
                &mut h,
                &pts,
                &format!("{bus_law:?}"),
                other.map(|v| format!("{v:?}")),
            );
        }
        _ => {
            // Regulation (example 4): the measured posture over time and in the plane.
            let pts: Vec<(f64, [f64; 4])> = samples
                .iter()
                .step_by(every)
                .map(|s| (s.t_s, pose_of(s)))
                .collect();
            let names = ["x_c (m)", "y_c (m)", "θ_c (rad)", "φ_c (rad)"];
            let s: Vec<Series> = (0..4)
                .map(|k| series(names[k], pts.iter().map(|p| (p.0, p.1[k]))))
                .collect();
            h.push_str("<h2>Regulation to the origin (example 4)</h2>");
            h.push_str(&lines("Measured posture", "t (s)", "", Axes::default(), &s));
            let path = vec![series("robot", pts.iter().map(|p| (p.1[0], p.1[1])))];
            h.push_str(&lines(
                "Cartesian path",
                "x_c (m)",
                "y_c (m)",
                Axes::default(),
                &path,
            ));
        }
    }
    h.push_str("</body></html>\n");
    let path = out.join("report.html");
    std::fs::write(&path, h).map_err(|e| BenchError::Io(format!("{}: {e}", path.display())))?;
    Ok(Some(path))
}

/// Figs. 1a–1f (state feedback) or 2a–2d (output feedback).
fn tracking_plots(h: &mut String, pts: &[Point], bus: &str, other: Option<String>) {
    let xe_names = ["x1e", "x2e", "x3e", "x4e"];
    let xe = |f: &dyn Fn(&Point) -> Option<[f64; 4]>| -> Vec<Series> {
        (0..4)
            .map(|k| {
                series(
                    xe_names[k],
                    pts.iter().filter_map(|p| f(p).map(|x| (p.t_s, x[k]))),
                )
            })
            .collect()
    };
    let v = |f: &dyn Fn(&Point) -> Option<[f64; 2]>| -> Vec<Series> {
        ["v1 = u1 − u1d", "v2 = u2 − u2d"]
            .iter()
            .enumerate()
            .map(|(k, n)| series(n, pts.iter().filter_map(|p| f(p).map(|x| (p.t_s, x[k])))))
            .collect()
    };
    let lin = Axes::default();
    h.push_str("<h2>Tracking errors and controls (Figs. 1a–1d, 2a–2b)</h2>");
    h.push_str(&lines(
        &format!("Tracking error x_e, {bus} law on the bus (Fig. 1a)"),
        "t (s)",
        "chained coordinates",
        lin,
        &xe(&|p| Some(p.xe)),
    ));
    h.push_str(&lines(
        &format!("Feedback control, {bus} law on the bus (Fig. 1b)"),
        "t (s)",
        "",
        lin,
        &v(&|p| Some(p.v)),
    ));
    if let Some(o) = &other {
        h.push_str(&lines(
            &format!("Tracking error x_e, {o} law on the kinematic shadow (Fig. 1c)"),
            "t (s)",
            "chained coordinates",
            lin,
            &xe(&|p| p.shadow_xe),
        ));
        h.push_str(&lines(
            &format!("Feedback control, {o} law on the kinematic shadow (Fig. 1d)"),
            "t (s)",
            "",
            lin,
            &v(&|p| p.shadow_v),
        ));
    }
    let mut res = vec![series(
        &format!("{bus} (bus)"),
        pts.iter().map(|p| (p.t_s, p.residue)),
    )];
    if let Some(o) = &other {
        res.push(series(
            &format!("{o} (shadow)"),
            pts.iter()
                .filter_map(|p| p.shadow_residue.map(|r| (p.t_s, r))),
        ));
    }
    h.push_str("<h2>Optimality residue (Figs. 1e, 2c)</h2>");
    h.push_str(&lines(
        "‖E‖² of (40)/(54)",
        "t (s)",
        "‖E‖²",
        Axes {
            logx: false,
            logy: true,
        },
        &res,
    ));
    let mut path = vec![
        series(
            "reference",
            pts.iter()
                .map(|p| (p.reference_pose[0], p.reference_pose[1])),
        ),
        series(
            &format!("{bus} (bus)"),
            pts.iter().map(|p| (p.pose[0], p.pose[1])),
        ),
    ];
    if let Some(o) = &other {
        path.push(series(
            &format!("{o} (shadow)"),
            pts.iter()
                .filter_map(|p| p.shadow_pose.map(|q| (q[0], q[1]))),
        ));
    }
    h.push_str("<h2>Cartesian phase portrait (Fig. 1f)</h2>");
    h.push_str(&lines(
        "Path in the plane",
        "x_c (m)",
        "y_c (m)",
        lin,
        &path,
    ));
    if pts.iter().any(|p| p.observer_error.is_some()) {
        let e = vec![series(
            "‖z − ẑ‖",
            pts.iter()
                .filter_map(|p| p.observer_error.map(|e| (p.t_s, e))),
        )];
        h.push_str("<h2>Observer (Fig. 2d)</h2>");
        h.push_str(&lines(
            "State-estimation error of observer (58)",
            "t (s)",
            "",
            Axes {
                logx: false,
                logy: true,
            },
            &e,
        ));
    }
}
