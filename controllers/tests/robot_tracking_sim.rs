//! Section V's state-feedback runs in a pure kinematic simulation (no bus):
//! the car (83) from the paper's x(0) = (−2, −1, π, 0) (pose x_c = −2 m,
//! y_c = −1 m, θ_c = atan π, φ_c = 0), 1 kHz zero-order hold, r1 = r2 = 20,
//! q1 = q2 = 1. Each law flies its own trajectory; its residue is measured
//! on that trajectory.

use controllers::robot::chained::CarGeometry;
use controllers::robot::observer::Observer;
use controllers::robot::reference::SinusoidalReference;
use controllers::robot::riccati::{PeriodicRiccati, RiccatiSpec};
use controllers::robot::sim::{simulate, Actuators, SimResult};
use controllers::robot::state_feedback::{RunFigures, Variant, Weights};
use controllers::robot::tracking::TrackingLaw;

fn run(variant: Variant, t_end_s: f64) -> (SimResult, RunFigures) {
    let (r, f, _) = run_with(variant, t_end_s, None);
    (r, f)
}

/// With `observer = Some(κ_max)`: output feedback, δ_o = 2 s, ẑ(t0) = (−1, 0, 0).
fn run_with(variant: Variant, t_end_s: f64, observer: Option<f64>) -> (SimResult, RunFigures, f64) {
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
    let g = CarGeometry {
        wheel_radius_m: 0.1,
        wheel_base_m: 0.5,
    };
    let pose0 = g.from_chained([-2.0, -1.0, std::f64::consts::PI, 0.0]);
    let mut law = TrackingLaw::new(g, r, w, variant, p2, 10.0);
    if let Some(kappa) = observer {
        law = law
            .with_observer(Observer::new([-1.0, 0.0, 0.0], 2.0, 2100, kappa).with_growing_window());
    }
    let res = simulate(&mut law, pose0, 1e-3, t_end_s, Actuators::Ideal, 100);
    assert_eq!(law.clamped(), 0, "θ_c left (−1.5, 1.5) rad");
    (res, law.figures(), law.observer_error())
}

/// Output feedback (section IV) with only (x_c, y_c) used: the observer
/// error converges, both laws track, and the near-optimal residue over
/// t ≥ 10 s is ≥ 10× lower (at κ_max = 1e3, the scenario's value).
#[test]
fn output_feedback_converges_and_near_optimal_residue_is_ten_times_lower() {
    let (so, fso, eso) = run_with(Variant::SubOptimal, 60.0, Some(1e3));
    let (no, fno, eno) = run_with(Variant::NearOptimal, 60.0, Some(1e3));
    eprintln!(
        "output feedback: residue(t≥10) sub {:.4e} near {:.4e} ratio {:.1}; J sub {:.3} ({:.3} + {:.3}) near {:.3} ({:.3} + {:.3}); |xe| {:.2e} {:.2e}; observer error {:.2e} {:.2e}",
        fso.residue_integral,
        fno.residue_integral,
        fso.residue_integral / fno.residue_integral,
        fso.cost(),
        fso.cost_state,
        fso.cost_control,
        fno.cost(),
        fno.cost_state,
        fno.cost_control,
        so.final_tracking_error,
        no.final_tracking_error,
        eso,
        eno
    );
    assert!(fno.residue_integral * 10.0 <= fso.residue_integral);
    // ‖z − ẑ‖ from 3.3 (π − 0 in x3e) to below 1e-4.
    assert!(eso < 1e-4 && eno < 1e-4);
    assert!(so.final_tracking_error < 1e-4 && no.final_tracking_error < 1e-4);
}

#[test]
fn near_optimal_residue_is_ten_times_lower_and_both_converge() {
    let (so, fso) = run(Variant::SubOptimal, 60.0);
    let (no, fno) = run(Variant::NearOptimal, 60.0);
    eprintln!(
        "residue(t≥10): sub {:.4e} near {:.4e} ratio {:.1}; J sub {:.3} ({:.3} + {:.3}) near {:.3} ({:.3} + {:.3}); final |xe| {:.2e} {:.2e}",
        fso.residue_integral,
        fno.residue_integral,
        fso.residue_integral / fno.residue_integral,
        fso.cost(),
        fso.cost_state,
        fso.cost_control,
        fno.cost(),
        fno.cost_state,
        fno.cost_control,
        so.final_tracking_error,
        no.final_tracking_error
    );
    assert!(fno.residue_integral * 10.0 <= fso.residue_integral);
    assert!(fno.residue_integral_all * 10.0 <= fso.residue_integral_all);
    // Exponential convergence: ‖x_e‖ over every 10 s window after the first
    // falls by at least e^{-1} (rate ≥ 0.1 /s), down to 1e-4 of its start.
    for res in [&so, &no] {
        let at = |t: f64| {
            res.log
                .iter()
                .find(|(s, _, _)| (*s - t).abs() < 1e-9)
                .map(|x| x.1)
                .expect("logged")
        };
        let e0 = at(0.0);
        for k in 1..5 {
            let (a, b) = (at(10.0 * k as f64), at(10.0 * (k + 1) as f64));
            assert!(
                b <= a * (-1.0f64).exp(),
                "‖x_e‖ {a:.3e} at {}0 s → {b:.3e}",
                k
            );
        }
        assert!(at(50.0) < 1e-4 * e0);
        assert!(res.final_tracking_error < 1e-4 * e0);
    }
}
