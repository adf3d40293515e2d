//! The autopilot's hot path (`process`, with the law-(26) interpolation's
//! Cholesky solve inside an overlap) never allocates: counted on the test's
//! thread with `allocation_counter::measure`.

use controllers::autopilot::{
    AutopilotController, AutopilotTables, LocalGains, MatS, MatSY, MatYS, PlantNode, RowS,
    Schedule, VecS,
};
use controllers::Controller;

fn node(mach: f64) -> PlantNode {
    PlantNode {
        mach,
        a: MatS::identity() * -2.0,
        b: VecS::from_element(1.0),
        c: MatYS::from_fn(|i, j| if i == j { 1.0 } else { 0.0 }),
        n_x: VecS::from_element(0.1),
        eta0_g: -1.0,
        q0_radps: 0.01,
        delta0_rad: -0.02,
        k: 0.1,
        z_radps: 2.0,
        w_q: 5.0,
        q_washout_radps: 1.0,
        trim_delta_rad: (0..81).map(|i| -0.01 * (i as f64 - 40.0)).collect(),
    }
}

fn gains(mach: f64, s: f64) -> LocalGains {
    LocalGains {
        mach,
        k: RowS::from_element(-0.1 * s),
        l: MatSY::from_element(-0.5 * s),
        q: MatS::identity() * (1.0 + s),
    }
}

#[test]
fn process_does_not_allocate_across_an_overlap() {
    for schedule in [
        Schedule::Interpolate,
        Schedule::HardSwitch,
        Schedule::Linear,
    ] {
        let t = AutopilotTables {
            plant: vec![node(1.5), node(3.0)],
            points: vec![gains(1.5, 1.0), gains(3.0, 2.0)],
            overlaps: vec![[2.0, 2.5]],
            schedule,
            q_source: controllers::autopilot::QSource::Lmi,
            max_fin_rad: 0.5,
            cycle_s: 1e-3,
            disturbance_t_s: Some(1.0),
            disturbance_band_g: 0.5,
            trim_eta_min_g: -40.0,
            trim_eta_step_g: 1.0,
            trim_ff_scale: 0.8,
            trim_ff_tau_s: 0.05,
            integrator_ff_scale: 0.9,
        };
        let mut c = AutopilotController::new(t).unwrap();
        c.start();
        let mut u = [0.0];
        // The counter is live in this binary (a zero below is not vacuous).
        assert!(
            allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total
                > 0
        );
        let n = allocation_counter::measure(|| {
            for k in 0..3000 {
                let t = k as f64 * 1e-3;
                let mach = 3.0 - 0.5 * t;
                let r = if t > 0.5 { -5.0 } else { 0.0 };
                c.process(t, &[r], &[-1.0 + 0.1 * u[0], 0.01, mach], &mut u);
            }
        })
        .count_total;
        assert_eq!(n, 0, "allocations on the hot path ({schedule:?})");
        assert!(u[0].is_finite() && u[0].abs() <= 0.5);
    }
}
