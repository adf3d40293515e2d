//! DIR/report.html of a MIVIDA LPV experiment: the acceleration histories open
//! vs closed loop (as the paper's Figs. 8–9), ρ̂(k) against the true ρ(t), and
//! the attenuation table beside the paper's Table I. The plots are SVG
//! (plotters), embedded in the page; a binary built without the `plots`
//! feature writes the tables only.

use crate::lpv_experiment::{
    ExperimentConfig, ExperimentResult, Reference, AXES, PAPER_TABLE_I_DB,
};
use crate::runner::CycleSample;
use crate::scenario::LoadedScenario;
use controllers::lpv::controller_file::LpvControllerFile;
use controllers::lpv::mivida_lpv::{LpvTrace, MividaLpvParams};
use plant_emulators::mivida::Shaker;

/// Points (t s, value) of one curve, decimated to a min/max envelope.
pub type Curve = Vec<(f64, f64)>;

/// Everything the plots show.
#[derive(Debug, Clone, Default)]
pub struct Plots {
    /// Per axis: open-loop curve(s) and closed-loop curve.
    pub accel: Vec<(Curve, Curve)>,
    /// The time the loop closed (open_loop_s + ramp_s), s.
    pub closes_s: f64,
    /// True ρ(t), scheduled ρ̂(k), raw estimate, Hz.
    pub rho: (Curve, Curve, Curve),
    /// The certified interval, Hz.
    pub interval_hz: [f64; 2],
}

const MAX_BUCKETS: usize = 1500;

/// Min/max envelope of (t, v) points: at most 2·MAX_BUCKETS points.
fn envelope(points: impl Iterator<Item = (f64, f64)>) -> Curve {
    let pts: Vec<(f64, f64)> = points.filter(|p| p.1.is_finite()).collect();
    if pts.len() <= 2 * MAX_BUCKETS {
        return pts;
    }
    let per = pts.len().div_ceil(MAX_BUCKETS);
    let mut out = Vec::with_capacity(2 * MAX_BUCKETS);
    for chunk in pts.chunks(per) {
        let (mut lo, mut hi) = (chunk[0], chunk[0]);
        for p in chunk {
            if p.1 < lo.1 {
                lo = *p;
            }
            if p.1 > hi.1 {
                hi = *p;
            }
        }
        if lo.0 <= hi.0 {
            out.extend([lo, hi]);
        } else {
            out.extend([hi, lo]);
        }
    }
    out
}

impl Plots {
    /// Gather the curves of one experiment.
    #[allow(clippy::too_many_arguments)]
    pub fn collect(
        _res: &ExperimentResult,
        closed: &[CycleSample],
        closed_names: &[&'static str],
        open: Option<(&[CycleSample], &[&'static str])>,
        trace: &LpvTrace,
        shaker: &Shaker,
        file: &LpvControllerFile,
        cfg: &ExperimentConfig,
        p: &MividaLpvParams,
    ) -> Plots {
        let closes = p.open_loop_s + p.ramp_s;
        let slots = crate::lpv_experiment::axis_slots(file, closed_names).ok();
        let oslots = open.and_then(|(_, n)| crate::lpv_experiment::axis_slots(file, n).ok());
        let mut accel = Vec::new();
        if let Some(cs) = slots {
            for k in 0..3 {
                let (o, c) = match (cfg.reference, open, oslots) {
                    (Reference::OpenLoopRun, Some((os, _)), Some(osl)) => (
                        envelope(os.iter().map(|s| (s.t_s, s.state[osl[k]]))),
                        envelope(closed.iter().map(|s| (s.t_s, s.state[cs[k]]))),
                    ),
                    _ => (
                        envelope(
                            closed
                                .iter()
                                .filter(|s| s.t_s < closes)
                                .map(|s| (s.t_s, s.state[cs[k]])),
                        ),
                        envelope(
                            closed
                                .iter()
                                .filter(|s| s.t_s >= closes)
                                .map(|s| (s.t_s, s.state[cs[k]])),
                        ),
                    ),
                };
                accel.push((o, c));
            }
        }
        let n = trace.len();
        let every = n.div_ceil(4 * MAX_BUCKETS).max(1);
        let pts: Vec<(f64, f64, f64)> = (0..n)
            .step_by(every)
            .filter_map(|i| trace.get(i))
            .map(|(t, h, r, _)| (t, h, r))
            .collect();
        Plots {
            accel,
            closes_s: closes,
            rho: (
                pts.iter()
                    .map(|q| (q.0, shaker.frequency_hz(q.0)))
                    .collect(),
                pts.iter().map(|q| (q.0, q.1)).collect(),
                pts.iter()
                    .filter(|q| q.2.is_finite())
                    .map(|q| (q.0, q.2))
                    .collect(),
            ),
            interval_hz: file.rho_interval_hz,
        }
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn f2(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "–".into()
    }
}

/// The whole page.
pub fn html(sc: &LoadedScenario, r: &ExperimentResult, plots: &Plots) -> String {
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>");
    h.push_str(&esc(&sc.scenario.name));
    h.push_str(" — MIVIDA LPV experiment</title><style>body{font-family:sans-serif;max-width:1100px;margin:auto}\
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;padding:3px 8px;text-align:right}\
th{background:#eee}.ok{color:#070}.bad{color:#b00}</style></head><body>\n");
    h.push_str(&format!(
        "<h1>{} — MIVIDA LPV disturbance rejection</h1>\n<p>{}</p>\n",
        esc(&sc.scenario.name),
        esc(&sc.scenario.description)
    ));
    h.push_str(&format!(
        "<p>Controller <code>{}</code>: certified interval [{:.1}, {:.1}] Hz, rate bound ζ = {} Hz per sample. \
         Reference: {}. Attenuation = 20 log10(rms<sub>open</sub>/rms<sub>closed</sub>) of each acceleration about its mean, \
         on steady-state windows (MIVIDA paper, section IV-C).</p>\n",
        esc(&r.controller),
        r.rho_interval_hz[0],
        r.rho_interval_hz[1],
        r.rate_bound_hz,
        match r.reference {
            Reference::SameRun => "the start-up open loop of the same run",
            Reference::OpenLoopRun => "an open-loop run of the same scenario (same seed, same shaker profile)",
        }
    ));
    h.push_str(&format!(
        "<p>Overall attenuation: x {} dB, y {} dB, z {} dB. Stable: <b class=\"{}\">{}</b> ({}). \
         Peak |a| closed/open: {} / {} / {}. Clamped cycles: {:.2} %. \
         ρ̂ − ρ (scheduled): rms {} Hz, max {} Hz; raw estimate: rms {} Hz, max {} Hz.</p>\n",
        f2(r.attenuation_db[0]),
        f2(r.attenuation_db[1]),
        f2(r.attenuation_db[2]),
        if r.stable { "ok" } else { "bad" },
        r.stable,
        esc(&r.stable_note),
        f2(r.peak_ratio[0]),
        f2(r.peak_ratio[1]),
        f2(r.peak_ratio[2]),
        100.0 * r.clamped_fraction,
        f2(r.rho_hat_error_hz[0]),
        f2(r.rho_hat_error_hz[1]),
        f2(r.rho_raw_error_hz[0]),
        f2(r.rho_raw_error_hz[1]),
    ));
    h.push_str("<h2>Attenuation (dB) beside the paper's Table I</h2>\n<table><tr><th>ρ (Hz)</th><th>window (s)</th>");
    for a in AXES {
        h.push_str(&format!("<th>{a} here</th>"));
    }
    for a in AXES {
        h.push_str(&format!("<th>{a} paper</th>"));
    }
    h.push_str("<th>rms ρ̂ − ρ (Hz)</th></tr>\n");
    for s in &r.steps {
        h.push_str(&format!(
            "<tr><td>{:.1}</td><td>{:.1}–{:.1}</td>",
            s.rho_hz, s.window_s[0], s.window_s[1]
        ));
        for v in s.attenuation_db {
            h.push_str(&format!("<td>{}</td>", f2(v)));
        }
        match s.paper_db {
            Some(p) => {
                for v in p {
                    h.push_str(&format!("<td>{v:.2}</td>"));
                }
            }
            None => h.push_str("<td colspan=\"3\">–</td>"),
        }
        h.push_str(&format!("<td>{}</td></tr>\n", f2(s.rho_hat_error_rms_hz)));
    }
    h.push_str("</table>\n<p>The paper's Table I (hardware, dB, x / y / z): ");
    let rows: Vec<String> = PAPER_TABLE_I_DB
        .iter()
        .map(|(f, v)| format!("{f:.0} Hz: {:.2} / {:.2} / {:.2}", v[0], v[1], v[2]))
        .collect();
    h.push_str(&rows.join("; "));
    h.push_str(".</p>\n");
    h.push_str("<h2>The law's figures</h2>\n<table><tr><th>figure</th><th>value</th></tr>\n");
    for (k, v) in &r.law {
        h.push_str(&format!(
            "<tr><td style=\"text-align:left\">{}</td><td>{v:.3}</td></tr>\n",
            esc(k)
        ));
    }
    h.push_str("</table>\n");
    match svg::all(plots) {
        Ok(svgs) => {
            for (title, s) in svgs {
                h.push_str(&format!("<h2>{}</h2>\n", esc(&title)));
                h.push_str(&s);
                h.push('\n');
            }
        }
        Err(e) => h.push_str(&format!("<p>No plots: {}</p>\n", esc(&e))),
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(not(feature = "plots"))]
mod svg {
    use super::Plots;
    pub fn all(_p: &Plots) -> Result<Vec<(String, String)>, String> {
        Err("this bench was built without the `plots` feature".into())
    }
}

#[cfg(feature = "plots")]
mod svg {
    use super::{Curve, Plots};
    use crate::lpv_experiment::AXES;
    use plotters::prelude::*;

    fn range(curves: &[&Curve]) -> (f64, f64, f64, f64) {
        let mut r = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for c in curves {
            for p in c.iter() {
                r.0 = r.0.min(p.0);
                r.1 = r.1.max(p.0);
                r.2 = r.2.min(p.1);
                r.3 = r.3.max(p.1);
            }
        }
        if !r.0.is_finite() {
            return (0.0, 1.0, -1.0, 1.0);
        }
        if r.1 <= r.0 {
            r.1 = r.0 + 1.0;
        }
        let pad = 0.05 * (r.3 - r.2).max(1e-9);
        (r.0, r.1, r.2 - pad, r.3 + pad)
    }

    fn accel_svg(p: &Plots, k: usize) -> Result<String, String> {
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, (1000, 320)).into_drawing_area();
            let e = |x: DrawingAreaErrorKind<_>| format!("{x:?}");
            root.fill(&WHITE).map_err(e)?;
            let (o, c) = &p.accel[k];
            let (x0, x1, y0, y1) = range(&[o, c]);
            let mut ch = ChartBuilder::on(&root)
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(e)?;
            ch.configure_mesh()
                .x_desc("t (s)")
                .y_desc(format!("a_{} (m/s²)", AXES[k]))
                .draw()
                .map_err(e)?;
            ch.draw_series(LineSeries::new(o.clone(), RGBColor(200, 60, 60)))
                .map_err(e)?
                .label("open loop")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(200, 60, 60))
                });
            ch.draw_series(LineSeries::new(c.clone(), RGBColor(30, 90, 200)))
                .map_err(e)?
                .label("closed loop")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(30, 90, 200))
                });
            ch.draw_series(LineSeries::new(
                vec![(p.closes_s, y0), (p.closes_s, y1)],
                BLACK.mix(0.4),
            ))
            .map_err(e)?;
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
            root.present().map_err(e)?;
        }
        Ok(s)
    }

    fn rho_svg(p: &Plots) -> Result<String, String> {
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, (1000, 360)).into_drawing_area();
            let e = |x: DrawingAreaErrorKind<_>| format!("{x:?}");
            root.fill(&WHITE).map_err(e)?;
            let (truth, hat, raw) = &p.rho;
            let (x0, x1, mut y0, mut y1) = range(&[truth, hat, raw]);
            y0 = y0.min(p.interval_hz[0] - 2.0);
            y1 = y1.max(p.interval_hz[1] + 2.0);
            let mut ch = ChartBuilder::on(&root)
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(e)?;
            ch.configure_mesh()
                .x_desc("t (s)")
                .y_desc("frequency (Hz)")
                .draw()
                .map_err(e)?;
            for b in p.interval_hz {
                ch.draw_series(LineSeries::new(vec![(x0, b), (x1, b)], BLACK.mix(0.3)))
                    .map_err(e)?;
            }
            ch.draw_series(LineSeries::new(raw.clone(), RGBColor(160, 160, 160)))
                .map_err(e)?
                .label("raw SDFT estimate")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(160, 160, 160))
                });
            ch.draw_series(LineSeries::new(truth.clone(), RED.stroke_width(2)))
                .map_err(e)?
                .label("true ρ(t) (shaker)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
            ch.draw_series(LineSeries::new(hat.clone(), BLUE))
                .map_err(e)?
                .label("scheduled ρ̂(k) (clamped, rate-limited)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
            root.present().map_err(e)?;
        }
        Ok(s)
    }

    pub fn all(p: &Plots) -> Result<Vec<(String, String)>, String> {
        let mut out = Vec::new();
        for (k, axis) in AXES.iter().enumerate().take(p.accel.len()) {
            out.push((
                format!("Acceleration along {axis}: open vs closed loop (Figs. 8, 9)"),
                accel_svg(p, k)?,
            ));
        }
        out.push(("Estimated ρ̂(k) against the true ρ(t)".into(), rho_svg(p)?));
        Ok(out)
    }
}
