//! DIR/report.html: the pass rate with its Wilson interval, each metric
//! against each swept parameter, histograms and worst cases for random
//! draws, and the table of points. The plots are SVG (plotters), embedded in
//! the page; a binary built without the `plots` feature writes the tables only.

use super::merge::{Merged, Row};
use super::plan::Plan;
use super::SweepError;
use std::fmt::Write as _;
use std::path::Path;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A quantity per point: a bounded metric or an extra figure.
pub struct Series {
    /// Its name.
    pub name: String,
    /// Lower bound, if any.
    pub min: Option<f64>,
    /// Upper bound, if any.
    pub max: Option<f64>,
    /// (row index, value) of the rows that have one.
    pub values: Vec<(usize, f64)>,
}

fn series(m: &Merged) -> Vec<Series> {
    let mut out = Vec::new();
    for name in &m.metric_names {
        let cell = m.rows.iter().find_map(|r| r.outcome.metrics.get(name));
        out.push(Series {
            name: name.clone(),
            min: cell.and_then(|c| c.min),
            max: cell.and_then(|c| c.max),
            values: m
                .rows
                .iter()
                .enumerate()
                .filter_map(|(k, r)| {
                    r.outcome
                        .metrics
                        .get(name)
                        .and_then(|c| c.value)
                        .map(|v| (k, v))
                })
                .filter(|(_, v)| v.is_finite())
                .collect(),
        });
    }
    for name in &m.figure_names {
        out.push(Series {
            name: name.clone(),
            min: None,
            max: None,
            values: m
                .rows
                .iter()
                .enumerate()
                .filter_map(|(k, r)| {
                    r.outcome
                        .figures
                        .get(name)
                        .copied()
                        .flatten()
                        .map(|v| (k, v))
                })
                .filter(|(_, v)| v.is_finite())
                .collect(),
        });
    }
    out
}

/// A parameter's value on a plot axis: the number itself, or the position of
/// a string among the distinct values (labels listed under the plot).
fn param_axis(m: &Merged, key: &str) -> (Vec<Option<f64>>, Vec<String>) {
    let mut labels: Vec<String> = Vec::new();
    let xs = m
        .rows
        .iter()
        .map(|r| match r.outcome.params.get(key) {
            Some(serde_json::Value::Number(n)) => n.as_f64(),
            Some(v) => {
                let s = match v {
                    serde_json::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                let k = labels.iter().position(|l| *l == s).unwrap_or_else(|| {
                    labels.push(s);
                    labels.len() - 1
                });
                Some(k as f64)
            }
            None => None,
        })
        .collect();
    (xs, labels)
}

/// How bad a value is against its bounds (larger = worse): distance past the
/// nearer bound, normalised by the bound's magnitude; the value itself when unbounded.
fn badness(s: &Series, v: f64) -> f64 {
    match (s.min, s.max) {
        (_, Some(hi)) if s.min.is_none() => (v - hi) / hi.abs().max(1e-12),
        (Some(lo), None) => (lo - v) / lo.abs().max(1e-12),
        (Some(lo), Some(hi)) => {
            ((lo - v) / lo.abs().max(1e-12)).max((v - hi) / hi.abs().max(1e-12))
        }
        _ => v,
    }
}

/// Write DIR/report.html.
pub fn write(plan: &Plan, m: &Merged, out: &Path) -> Result<(), SweepError> {
    let mut h = String::new();
    let c = &m.counts;
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>sweep {name}</title>\
         <style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}table{{border-collapse:collapse;font-size:12px}}\
         td,th{{border:1px solid #ccc;padding:2px 6px}}.pass{{color:#070}}.fail{{color:#b00}}.error,.missing{{color:#b0b}}</style></head><body>\
         <h1>Sweep {name}</h1><p>{desc}</p><p>Scenario <b>{sc}</b> ({origin}); sweep file {file}; {n} points{draws}.</p>",
        name = esc(&m.sweep),
        desc = esc(&plan.sweep.file.description),
        sc = esc(&m.scenario),
        origin = esc(&m.scenario_origin),
        file = esc(&m.sweep_file),
        n = c.points,
        draws = if m.draws > 0 {
            format!(", {} random draws under seed {}", m.draws, m.draw_seed)
        } else {
            String::new()
        }
    );
    let rate = match (c.pass_rate, c.pass_rate_ci) {
        (Some(p), Some([lo, hi])) => format!(
            "<b>{:.1} %</b> ({} of {} that ran to the end), {:.0} % Wilson score interval [{:.1} %, {:.1} %]",
            100.0 * p,
            c.pass,
            c.pass + c.fail,
            100.0 * c.confidence,
            100.0 * lo,
            100.0 * hi
        ),
        _ => "n/a (no point ran to the end)".into(),
    };
    let _ = write!(
        h,
        "<h2>Outcome</h2><p>pass {} · fail {} · error {} · missing {}</p><p>Pass rate: {rate}. \
         The interval is Wilson's score interval (Wilson 1927), as scipy's \
         <code>binomtest(k, n).proportion_ci(method=\"wilson\")</code>.</p>",
        c.pass, c.fail, c.error, c.missing
    );
    if !m.fixed.is_empty() {
        h.push_str("<p>Fixed: ");
        for (k, v) in &m.fixed {
            let _ = write!(h, "<code>{}={}</code> ", esc(k), esc(&v.to_string()));
        }
        h.push_str("</p>");
    }
    let ser = series(m);
    #[cfg(feature = "plots")]
    {
        let axes: Vec<(String, Vec<Option<f64>>, Vec<String>)> = m
            .params
            .iter()
            .map(|(k, _)| {
                let (xs, labels) = param_axis(m, k);
                (k.clone(), xs, labels)
            })
            .collect();
        if !axes.is_empty() && !ser.is_empty() {
            h.push_str("<h2>Each metric against each swept parameter</h2>");
            for s in &ser {
                for (key, xs, labels) in &axes {
                    match plots::scatter(s, key, xs, &m.rows) {
                        Ok(svg) => {
                            let _ = write!(h, "<h3>{} vs {}</h3>{svg}", esc(&s.name), esc(key));
                            if !labels.is_empty() {
                                let _ = write!(
                                    h,
                                    "<p>x: {}</p>",
                                    labels
                                        .iter()
                                        .enumerate()
                                        .map(|(i, l)| format!("{i} = {}", esc(l)))
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                );
                            }
                        }
                        Err(e) => {
                            let _ = write!(h, "<p>plot {} vs {key}: {}</p>", esc(&s.name), esc(&e));
                        }
                    }
                }
            }
        }
        if m.draws > 0 {
            h.push_str("<h2>Histograms over the random draws</h2>");
            for s in &ser {
                match plots::histogram(s) {
                    Ok(svg) => {
                        let _ = write!(h, "<h3>{}</h3>{svg}", esc(&s.name));
                    }
                    Err(e) => {
                        let _ = write!(h, "<p>histogram {}: {}</p>", esc(&s.name), esc(&e));
                    }
                }
            }
        }
    }
    #[cfg(not(feature = "plots"))]
    {
        let _ = param_axis;
        h.push_str("<p>(built without the <code>plots</code> feature: tables only)</p>");
    }
    if m.draws > 0 {
        h.push_str("<h2>Worst cases</h2>");
        for s in &ser {
            let mut v = s.values.clone();
            v.sort_by(|a, b| badness(s, b.1).total_cmp(&badness(s, a.1)));
            let _ = write!(
                h,
                "<h3>{} (bounds [{}, {}])</h3><table><tr><th>point</th><th>value</th><th>status</th><th>parameters</th></tr>",
                esc(&s.name),
                s.min.map(|x| x.to_string()).unwrap_or_else(|| "-".into()),
                s.max.map(|x| x.to_string()).unwrap_or_else(|| "-".into())
            );
            for (k, val) in v.iter().take(5) {
                let r = &m.rows[*k];
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td>{val:.6}</td><td class=\"{st}\">{st}</td><td>{}</td></tr>",
                    r.outcome.index,
                    esc(&params_cell(r)),
                    st = r.outcome.status
                );
            }
            h.push_str("</table>");
        }
    }
    h.push_str("<h2>Points</h2><table><tr><th>point</th><th>status</th>");
    for (k, _) in &m.params {
        let _ = write!(h, "<th>{}</th>", esc(k));
    }
    for s in &ser {
        let _ = write!(h, "<th>{}</th>", esc(&s.name));
    }
    h.push_str("<th>log</th><th>rerun</th></tr>");
    for r in &m.rows {
        let _ = write!(
            h,
            "<tr><td>{}</td><td class=\"{st}\">{st}</td>",
            r.outcome.index,
            st = r.outcome.status
        );
        for (k, _) in &m.params {
            let _ = write!(
                h,
                "<td>{}</td>",
                esc(&r
                    .outcome
                    .params
                    .get(k)
                    .map(|v| v.to_string())
                    .unwrap_or_default())
            );
        }
        for s in &ser {
            let v = r
                .outcome
                .metrics
                .get(&s.name)
                .map(|c| (c.value, Some(c.pass)))
                .or_else(|| r.outcome.figures.get(&s.name).map(|v| (*v, None)));
            let _ = match v {
                Some((Some(x), Some(false))) => write!(h, "<td class=\"fail\">{x:.4}</td>"),
                Some((Some(x), _)) => write!(h, "<td>{x:.4}</td>"),
                _ => write!(h, "<td></td>"),
            };
        }
        let _ = write!(
            h,
            "<td>{}</td><td><code>{}</code></td></tr>",
            esc(&r.log),
            esc(&r.outcome.command)
        );
    }
    h.push_str("</table></body></html>\n");
    let p = out.join("report.html");
    std::fs::write(&p, h).map_err(|e| SweepError::Io(format!("{}: {e}", p.display())))
}

fn params_cell(r: &Row) -> String {
    r.outcome
        .params
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(feature = "plots")]
mod plots {
    use super::{Row, Series};
    use plotters::coord::Shift;
    use plotters::prelude::*;

    type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

    fn bounds_of(vals: impl Iterator<Item = f64>) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        if hi - lo < 1e-12 * (1.0 + lo.abs()) {
            return (
                lo - 0.5 * (1.0 + lo.abs()) * 0.01,
                hi + 0.5 * (1.0 + hi.abs()) * 0.01,
            );
        }
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }

    fn err<E: std::fmt::Debug>(e: E) -> String {
        format!("{e:?}")
    }

    /// Metric against a parameter; pass green, fail red; bounds dashed-grey.
    pub fn scatter(
        s: &Series,
        key: &str,
        xs: &[Option<f64>],
        rows: &[Row],
    ) -> Result<String, String> {
        let pts: Vec<(f64, f64, bool)> = s
            .values
            .iter()
            .filter_map(|(k, v)| {
                xs[*k].map(|x| {
                    (
                        x,
                        *v,
                        rows[*k].outcome.metrics.get(&s.name).is_none_or(|c| c.pass),
                    )
                })
            })
            .collect();
        let mut svg = String::new();
        {
            let root: Area = SVGBackend::with_string(&mut svg, (760, 300)).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            let (x0, x1) = bounds_of(pts.iter().map(|p| p.0));
            let (y0, y1) = bounds_of(
                pts.iter()
                    .map(|p| p.1)
                    .chain(s.min.iter().copied())
                    .chain(s.max.iter().copied()),
            );
            let mut ch = ChartBuilder::on(&root)
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(err)?;
            ch.configure_mesh()
                .x_desc(key)
                .y_desc(s.name.as_str())
                .draw()
                .map_err(err)?;
            for b in s.min.iter().chain(s.max.iter()) {
                ch.draw_series(LineSeries::new(vec![(x0, *b), (x1, *b)], BLACK.mix(0.4)))
                    .map_err(err)?;
            }
            ch.draw_series(pts.iter().map(|(x, y, ok)| {
                Circle::new(
                    (*x, *y),
                    3,
                    if *ok {
                        RGBColor(20, 140, 40)
                    } else {
                        RGBColor(200, 30, 30)
                    }
                    .filled(),
                )
            }))
            .map_err(err)?;
            root.present().map_err(err)?;
        }
        Ok(svg)
    }

    /// Histogram of a metric over the rows (20 bins), bounds as vertical lines.
    pub fn histogram(s: &Series) -> Result<String, String> {
        const BINS: usize = 20;
        let (x0, x1) = bounds_of(s.values.iter().map(|v| v.1));
        let w = (x1 - x0) / BINS as f64;
        let mut counts = [0u32; BINS];
        for (_, v) in &s.values {
            let k = (((v - x0) / w) as usize).min(BINS - 1);
            counts[k] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut svg = String::new();
        {
            let root: Area = SVGBackend::with_string(&mut svg, (760, 260)).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            let (bx0, bx1) = (
                s.min.map(|m| m.min(x0)).unwrap_or(x0),
                s.max.map(|m| m.max(x1)).unwrap_or(x1),
            );
            let mut ch = ChartBuilder::on(&root)
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(50)
                .build_cartesian_2d(bx0..bx1, 0.0..top)
                .map_err(err)?;
            ch.configure_mesh()
                .x_desc(s.name.as_str())
                .y_desc("points")
                .draw()
                .map_err(err)?;
            ch.draw_series(counts.iter().enumerate().map(|(k, n)| {
                let a = x0 + k as f64 * w;
                Rectangle::new(
                    [(a, 0.0), (a + w, *n as f64)],
                    RGBColor(60, 110, 200).filled(),
                )
            }))
            .map_err(err)?;
            for b in s.min.iter().chain(s.max.iter()) {
                ch.draw_series(LineSeries::new(vec![(*b, 0.0), (*b, top)], RED))
                    .map_err(err)?;
            }
            root.present().map_err(err)?;
        }
        Ok(svg)
    }
}
