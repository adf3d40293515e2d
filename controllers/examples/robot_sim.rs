//! Kinematic simulation of the section V tracking runs (no bus): prints the
//! residue integrals over t ≥ 10 s, costs and final errors of both laws.
//! `cargo run --release -p controllers --example robot_sim [t_end_s]`

use controllers::robot::chained::CarGeometry;
use controllers::robot::observer::Observer;
use controllers::robot::reference::SinusoidalReference;
use controllers::robot::riccati::{PeriodicRiccati, RiccatiSpec};
use controllers::robot::sim::{simulate, Actuators};
use controllers::robot::state_feedback::{Variant, Weights};
use controllers::robot::tracking::TrackingLaw;

fn main() {
    let t_end: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(120.0);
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
    let t0 = std::time::Instant::now();
    let ric = match PeriodicRiccati::solve(spec, |t| r.u1d(t)) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    println!(
        "P2: {} periods, change {:e}, {:?}",
        ric.periods(),
        ric.periodicity_change(),
        t0.elapsed()
    );
    let g = CarGeometry {
        wheel_radius_m: 0.1,
        wheel_base_m: 0.5,
    };
    let pose0 = g.from_chained([-2.0, -1.0, std::f64::consts::PI, 0.0]);
    println!("pose0 = {pose0:?}");
    let kappa: f64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1e4);
    for (v, of) in [
        (Variant::SubOptimal, false),
        (Variant::NearOptimal, false),
        (Variant::SubOptimal, true),
        (Variant::NearOptimal, true),
    ] {
        let mut law = TrackingLaw::new(g, r, w, v, ric.clone(), 10.0);
        if of {
            law = law.with_observer(if std::env::args().nth(3).is_some() {
                Observer::new([-1.0, 0.0, 0.0], 2.0, 2100, kappa).with_growing_window()
            } else {
                Observer::new([-1.0, 0.0, 0.0], 2.0, 2100, kappa)
            });
        }
        let res = simulate(&mut law, pose0, 1e-3, t_end, Actuators::Ideal, 5000);
        let f = law.figures();
        println!(
            "{v:?} output={of}: residue(t>=10) {:.6e} all {:.6e} J {:.4} (state {:.4}, control {:.4}) final |xe| {:.3e} clamped {}",
            f.residue_integral, f.residue_integral_all, f.cost(), f.cost_state, f.cost_control, res.final_tracking_error, law.clamped()
        );
        if let Some(o) = law.observer() {
            println!(
                "observer: error {:.3e} max cond {:.3e} floored {} |L| {:.3e}",
                law.observer_error(),
                o.max_cond(),
                o.floored_cycles(),
                o.gain().norm()
            );
        }
        for (t, e, r) in res.log.iter().step_by(2) {
            print!("[{t:.0} {e:.2e} {r:.2e}] ");
        }
        println!();
    }
}
