//! The robot controllers' hot path (`process`: tracking with shadow, output
//! feedback with the observer's window and eigen-solve, regulation with its
//! spread-out sweep) never allocates: counted on the test's thread with `allocation_counter::measure`.

use controllers::robot::controller::{RobotTrackingController, RobotTrackingParams};
use controllers::robot::regulation_controller::{RobotRegulationController, RobotRegulationParams};
use controllers::Controller;

fn tracking(feedback: &str) -> RobotTrackingParams {
    RobotTrackingParams {
        variant: "near_optimal".into(),
        shadow: true,
        wheel_radius_m: 0.1,
        wheel_base_m: 0.5,
        a0: controllers::robot::reference::SinusoidalReference::paper().a0,
        a1: 1.0,
        b0: 0.0,
        b1: 0.0,
        b2: 0.0106,
        omega_radps: 0.1,
        q1: 1.0,
        q2: 1.0,
        r1: 20.0,
        r2: 20.0,
        residue_window_start_s: 10.0,
        riccati_knots: 1024,
        riccati_substeps: 8,
        feedback: feedback.into(),
        observer_initial: Some([-1.0, 0.0, 0.0]),
        observer_window_s: Some(2.0),
        observer_kappa_max: Some(1e3),
        cycle_s: 1e-3,
    }
}

/// Drives `c` for 4 s on a crude car model and counts allocations.
fn count(c: &mut dyn Controller) -> usize {
    c.start();
    let mut pose = [-2.0, -1.0, 1.2626, 0.0];
    let mut u = [0.0; 2];
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| {
        for k in 0..4000 {
            let t = k as f64 * 1e-3;
            c.process(t, &[], &pose, &mut u);
            let v = 0.1 * u[0];
            pose[0] += 1e-3 * v * pose[2].cos();
            pose[1] += 1e-3 * v * pose[2].sin();
            pose[2] += 1e-3 * v * pose[3].tan() / 0.5;
            pose[3] = (pose[3] + 1e-3 * u[1]).clamp(-1.4, 1.4);
        }
    })
    .count_total as usize;
    assert!(u.iter().all(|v| v.is_finite()));
    n
}

#[test]
fn robot_controllers_do_not_allocate_in_process() {
    let mut sf = RobotTrackingController::new(&tracking("state")).unwrap();
    assert_eq!(count(&mut sf), 0, "state feedback");
    let mut of = RobotTrackingController::new(&tracking("output")).unwrap();
    assert_eq!(count(&mut of), 0, "output feedback");
    let mut reg = RobotRegulationController::new(&RobotRegulationParams {
        wheel_radius_m: 0.1,
        wheel_base_m: 0.5,
        omega_radps: 0.1,
        c_u: 1.0,
        q2: 1.0,
        r2: 1.0,
        horizon_s: 100.0,
        dtau: 1e-3,
        sweep_steps_per_cycle: 200,
    })
    .unwrap();
    assert_eq!(count(&mut reg), 0, "regulation");
}
