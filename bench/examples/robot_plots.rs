//! Plots of the robot's kinematic simulation (no bus), section V settings:
//! residue ‖E‖² and tracking error ‖x_e‖ over time for the sub- and
//! near-optimal laws, state and output feedback, and the Cartesian paths
//! against the reference. Writes PNG files into DIR (default `out/robot`).
//!
//! `cargo run --release -p bench --example robot_plots -- [DIR]`

use controllers::robot::chained::CarGeometry;
use controllers::robot::observer::Observer;
use controllers::robot::reference::SinusoidalReference;
use controllers::robot::riccati::{PeriodicRiccati, RiccatiSpec};
use controllers::robot::sim::{simulate, Actuators, SimResult};
use controllers::robot::state_feedback::{Variant, Weights};
use controllers::robot::tracking::TrackingLaw;
use plotters::prelude::*;

type Err = Box<dyn std::error::Error>;

fn runs(output: bool) -> Result<Vec<(&'static str, SimResult)>, Err> {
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
    let p2 = PeriodicRiccati::solve(spec, |t| r.u1d(t))?;
    let g = CarGeometry {
        wheel_radius_m: 0.1,
        wheel_base_m: 0.5,
    };
    let pose0 = g.from_chained([-2.0, -1.0, std::f64::consts::PI, 0.0]);
    let mut v = Vec::new();
    for (name, variant) in [
        ("sub-optimal", Variant::SubOptimal),
        ("near-optimal", Variant::NearOptimal),
    ] {
        let mut law = TrackingLaw::new(g, r, w, variant, p2.clone(), 10.0);
        if output {
            law = law.with_observer(
                Observer::new([-1.0, 0.0, 0.0], 2.0, 2100, 1e3).with_growing_window(),
            );
        }
        v.push((
            name,
            simulate(&mut law, pose0, 1e-3, 80.0, Actuators::Ideal, 50),
        ));
    }
    Ok(v)
}

fn log_plot(
    path: &std::path::Path,
    title: &str,
    runs: &[(&str, SimResult)],
    pick: fn(&(f64, f64, f64)) -> f64,
) -> Result<(), Err> {
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut c = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..80f64, -16f64..4f64)?;
    c.configure_mesh().x_desc("t (s)").y_desc("log10").draw()?;
    for (i, (name, r)) in runs.iter().enumerate() {
        let col = if i == 0 { RED } else { BLUE };
        c.draw_series(LineSeries::new(
            r.log.iter().map(|s| (s.0, pick(s).max(1e-16).log10())),
            &col,
        ))?
        .label(*name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
    }
    c.configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn path_plot(path: &std::path::Path, title: &str, runs: &[(&str, SimResult)]) -> Result<(), Err> {
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut c = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(-3f64..40f64, -2f64..16f64)?;
    c.configure_mesh()
        .x_desc("x_c (m)")
        .y_desc("y_c (m)")
        .draw()?;
    if let Some((_, r)) = runs.first() {
        c.draw_series(LineSeries::new(
            r.path.iter().map(|p| (p.2[0], p.2[1])),
            &BLACK,
        ))?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    for (i, (name, r)) in runs.iter().enumerate() {
        let col = if i == 0 { RED } else { BLUE };
        c.draw_series(LineSeries::new(
            r.path.iter().map(|p| (p.1[0], p.1[1])),
            &col,
        ))?
        .label(*name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
    }
    c.configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn main() -> Result<(), Err> {
    let dir = std::path::PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "out/robot".into()),
    );
    std::fs::create_dir_all(&dir)?;
    for (tag, output) in [("state", false), ("output", true)] {
        let r = runs(output)?;
        log_plot(
            &dir.join(format!("{tag}_residue.png")),
            &format!("{tag} feedback: residue ‖E‖²"),
            &r,
            |s| s.2,
        )?;
        log_plot(
            &dir.join(format!("{tag}_tracking_error.png")),
            &format!("{tag} feedback: ‖x_e‖"),
            &r,
            |s| s.1,
        )?;
        path_plot(
            &dir.join(format!("{tag}_path.png")),
            &format!("{tag} feedback: Cartesian paths"),
            &r,
        )?;
    }
    println!("plots in {}", dir.display());
    Ok(())
}
