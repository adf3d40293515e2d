//! Line plots as SVG text (plotters), for the HTML reports: one chart, several
//! named series, linear or logarithmic axes. Without the `plots` feature (the
//! static guest build) a plot is a one-line note instead.

/// One named curve: (x, y) points; non-finite y values are skipped.
pub type Series = (String, Vec<(f64, f64)>);

/// Axis scales.
#[derive(Debug, Clone, Copy, Default)]
pub struct Axes {
    /// Logarithmic x axis (values ≤ 0 are left out).
    pub logx: bool,
    /// Logarithmic y axis (values ≤ 0 are left out).
    pub logy: bool,
}

/// Bounds of the finite (and, on a log axis, positive) points.
fn bounds(series: &[Series], axes: Axes) -> Option<(f64, f64, f64, f64)> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in series.iter().flat_map(|s| s.1.iter()) {
        let ok = p.0.is_finite()
            && p.1.is_finite()
            && (!axes.logx || p.0 > 0.0)
            && (!axes.logy || p.1 > 0.0);
        if ok {
            x0 = x0.min(p.0);
            x1 = x1.max(p.0);
            y0 = y0.min(p.1);
            y1 = y1.max(p.1);
        }
    }
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        return None;
    }
    if y0.partial_cmp(&y1) != Some(std::cmp::Ordering::Less) {
        if axes.logy {
            y0 /= 10.0;
            y1 *= 10.0;
        } else {
            y0 -= 1.0;
            y1 += 1.0;
        }
    }
    Some((x0, x1, y0, y1))
}

/// A line chart of `series` (900 × 420 px), or a short note when there is
/// nothing to draw or drawing failed.
#[cfg(feature = "plots")]
pub fn lines(title: &str, xlabel: &str, ylabel: &str, axes: Axes, series: &[Series]) -> String {
    use plotters::coord::Shift;
    use plotters::prelude::*;
    let Some((x0, x1, y0, y1)) = bounds(series, axes) else {
        return format!("<p>({title}: no data)</p>");
    };
    let (ylo, yhi) = if axes.logy {
        (y0, y1)
    } else {
        let pad = 0.05 * (y1 - y0);
        (y0 - pad, y1 + pad)
    };
    let colors = [
        BLUE,
        RED,
        RGBColor(0, 140, 0),
        MAGENTA,
        RGBColor(230, 140, 0),
        CYAN,
        BLACK,
        RGBColor(120, 120, 120),
    ];
    fn e<E: std::fmt::Debug>(x: E) -> String {
        format!("{x:?}")
    }
    let mut svg = String::new();
    let draw = |root: &DrawingArea<SVGBackend, Shift>| -> Result<(), String> {
        root.fill(&WHITE).map_err(e)?;
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(xlabel)
                    .y_desc(ylabel)
                    .draw()
                    .map_err(e)?;
                for (i, (name, s)) in series.iter().enumerate() {
                    let c = colors[i % colors.len()];
                    let pts = s.iter().copied().filter(|p| {
                        p.0.is_finite()
                            && p.1.is_finite()
                            && (!axes.logx || p.0 > 0.0)
                            && (!axes.logy || p.1 > 0.0)
                    });
                    chart
                        .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                        .map_err(e)?
                        .label(name.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(e)?;
            }};
        }
        let mut b = ChartBuilder::on(root);
        b.caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60);
        match (axes.logx, axes.logy) {
            (false, false) => body!(b.build_cartesian_2d(x0..x1, ylo..yhi).map_err(e)?),
            (true, false) => {
                body!(b
                    .build_cartesian_2d((x0..x1).log_scale(), ylo..yhi)
                    .map_err(e)?)
            }
            (false, true) => {
                body!(b
                    .build_cartesian_2d(x0..x1, (ylo..yhi).log_scale())
                    .map_err(e)?)
            }
            (true, true) => body!(b
                .build_cartesian_2d((x0..x1).log_scale(), (ylo..yhi).log_scale())
                .map_err(e)?),
        }
        root.present().map_err(e)?;
        Ok(())
    };
    let r = {
        let root = SVGBackend::with_string(&mut svg, (900, 420)).into_drawing_area();
        draw(&root)
    };
    match r {
        Ok(()) => svg,
        Err(m) => format!("<p>({title}: plot failed: {m})</p>"),
    }
}

/// Without the `plots` feature: a note in place of the chart.
#[cfg(not(feature = "plots"))]
pub fn lines(title: &str, _x: &str, _y: &str, axes: Axes, series: &[Series]) -> String {
    match bounds(series, axes) {
        None => format!("<p>({title}: no data)</p>"),
        Some(_) => format!(
            "<p>({title}: {} series; this bench was built without the `plots` feature)</p>",
            series.len()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_skip_non_finite_and_non_positive_on_log_axes() {
        let s: Vec<Series> = vec![(
            "a".into(),
            vec![(0.0, -1.0), (1.0, f64::NAN), (2.0, 10.0), (3.0, 100.0)],
        )];
        assert_eq!(bounds(&s, Axes::default()), Some((0.0, 3.0, -1.0, 100.0)));
        let log = Axes {
            logx: false,
            logy: true,
        };
        assert_eq!(bounds(&s, log), Some((2.0, 3.0, 10.0, 100.0)));
        let none: Vec<Series> = vec![("b".into(), vec![(1.0, f64::NAN)])];
        assert_eq!(bounds(&none, Axes::default()), None);
    }

    #[test]
    fn a_plot_is_an_svg_or_a_note() {
        let s: Vec<Series> = vec![(
            "sin".into(),
            (0..50)
                .map(|i| (i as f64, (i as f64 * 0.1).sin()))
                .collect(),
        )];
        let out = lines("t", "x", "y", Axes::default(), &s);
        #[cfg(feature = "plots")]
        assert!(out.contains("<svg") && out.contains("sin"), "{out}");
        #[cfg(not(feature = "plots"))]
        assert!(out.contains("without the `plots` feature"));
        assert!(lines("empty", "x", "y", Axes::default(), &[]).contains("no data"));
    }
}
