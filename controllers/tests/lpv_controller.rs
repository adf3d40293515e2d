//! The MIVIDA LPV controller (controllers::lpv::mivida_lpv): `process` never
//! allocates (counted on the test's thread with `allocation_counter::measure`, through
//! every mode: open loop, ramp, closed, hold, reset, back-off, off), and the
//! safety logic keeps an unstable K from ever running open loop.

use controllers::lpv::controller_file::{LpvControllerFile, NPosition};
use controllers::lpv::mivida_lpv::{
    EstimatorParams, LpvTrace, MividaLpvController, MividaLpvParams, Mode, SafetyParams,
};
use controllers::Controller;
use std::f64::consts::PI;
use std::sync::Arc;

/// Diagonal law of order 2: K = x₀ / (1 − p z⁻¹)-ish per axis; `p` > 1 makes K unstable.
fn file(p: f64, limit: f64) -> LpvControllerFile {
    let diag = |v: f64| -> Vec<Vec<f64>> {
        (0..3)
            .map(|r| (0..3).map(|c| if r == c { v } else { 0.0 }).collect())
            .collect()
    };
    LpvControllerFile {
        origin: "test".into(),
        ts_s: 1e-3,
        inputs: vec![
            "accel_x_mps2".into(),
            "accel_y_mps2".into(),
            "accel_z_mps2".into(),
        ],
        outputs: vec!["force_x_n".into(), "force_y_n".into(), "force_z_n".into()],
        order: 2,
        x: vec![diag(2.0), diag(-1.0), diag(0.0)],
        y: vec![diag(1.0), diag(-p), diag(0.0)],
        beta: 0.997,
        rho_bar_hz: 60.0,
        n_position: NPosition::Output,
        rho_interval_hz: [50.0, 70.0],
        rate_bound_hz: 1.0,
        force_limit_n: limit,
        design: serde_json::Value::Null,
    }
}

fn params() -> MividaLpvParams {
    MividaLpvParams {
        controller_file: None,
        open_loop_s: 1.0,
        ramp_s: 0.1,
        force_limit_n: None,
        estimator: EstimatorParams {
            window_samples: 1000,
            damping_r: 0.99998,
            band_hz: [25.0, 120.0],
            update_every: 1,
            min_amplitude_mps2: 1e-4,
            rate_limit: true,
            jump_hz: 3.0,
            confirm_s: 0.0,
        },
        safety: SafetyParams {
            sample_seq_state: "accel_sample_seq".into(),
            sensor_saturated_state: "accel_saturated".into(),
            actuator_safe_state: "pma_safe_state".into(),
            stale_hold_cycles: 3,
            resume_fresh_cycles: 20,
            max_saturated_cycles: 50,
            saturation_backoff_s: 0.2,
            max_saturation_episodes: 3,
        },
    }
}

/// State in the controller's order: a_x, a_y, a_z, seq, sensor saturated, actuators safe.
fn state(t: f64, seq: f64) -> [f64; 6] {
    let ph = 2.0 * PI * 63.0 * t;
    [
        0.01 * ph.sin(),
        0.006 * ph.cos(),
        0.02 * (ph + 1.0).sin(),
        seq,
        0.0,
        0.0,
    ]
}

#[test]
fn names_and_estimate_in_open_loop() {
    let c = MividaLpvController::new(&params(), &file(0.5, 5.0)).unwrap();
    assert_eq!(
        c.state_names(),
        &[
            "accel_x_mps2",
            "accel_y_mps2",
            "accel_z_mps2",
            "accel_sample_seq",
            "accel_saturated",
            "pma_safe_state"
        ]
    );
    assert_eq!(c.command_names(), &["force_x_n", "force_y_n", "force_z_n"]);
    let mut c = c;
    c.start();
    let mut u = [9.0; 3];
    for k in 0..900 {
        let t = k as f64 * 1e-3;
        c.process(t, &[], &state(t, k as f64), &mut u);
        assert_eq!(u, [0.0; 3], "open loop commands zero");
    }
    // The window (1000) is not full yet: ρ̂ still at ρ̄.
    assert!((c.rho_hat_hz() - 60.0).abs() < 1e-9);
    for k in 900..=1000 {
        let t = k as f64 * 1e-3;
        c.process(t, &[], &state(t, k as f64), &mut u);
    }
    assert_eq!(c.mode(), Mode::Ramping);
    // Rate-limited towards 63 Hz by c(ρ̄)·ζ per sample: ≈ 1 Hz per sample.
    for k in 1001..1100 {
        let t = k as f64 * 1e-3;
        c.process(t, &[], &state(t, k as f64), &mut u);
    }
    assert!((c.rho_hat_hz() - 63.0).abs() < 0.05, "{}", c.rho_hat_hz());
}

#[test]
fn stale_samples_hold_then_reset_the_law() {
    let mut c = MividaLpvController::new(&params(), &file(0.5, 1e6)).unwrap();
    c.start();
    let mut u = [0.0; 3];
    let mut seq = 0.0;
    let mut k = 0usize;
    let mut step = |c: &mut MividaLpvController, fresh: bool, u: &mut [f64; 3]| {
        let t = k as f64 * 1e-3;
        if fresh {
            seq += 1.0;
        }
        c.process(t, &[], &state(t, seq), u);
        k += 1;
    };
    for _ in 0..1200 {
        step(&mut c, true, &mut u);
    }
    assert_eq!(c.mode(), Mode::Closed);
    // Lost frames: the counter stops. Zero force at once, states held.
    for i in 0..3 {
        step(&mut c, false, &mut u);
        assert_eq!(u, [0.0; 3], "stale cycle {i}");
        assert_eq!(c.mode(), Mode::Hold);
    }
    step(&mut c, false, &mut u);
    assert_eq!(
        c.mode(),
        Mode::Recovering,
        "beyond stale_hold_cycles: reset"
    );
    assert_eq!(u, [0.0; 3]);
    for _ in 0..19 {
        step(&mut c, true, &mut u);
        assert_eq!(u, [0.0; 3]);
    }
    step(&mut c, true, &mut u);
    assert_eq!(
        c.mode(),
        Mode::Ramping,
        "re-closes through the ramp after 20 fresh samples"
    );
    let m: std::collections::HashMap<_, _> = c.metrics().into_iter().collect();
    assert_eq!(m["lpv_stale_resets"], 1.0);
    assert_eq!(m["lpv_hold_cycles"], 3.0);
    // A saturated sensor sample counts as invalid.
    let t = k as f64 * 1e-3;
    let mut s = state(t, 1e9);
    s[4] = 1.0;
    c.process(t, &[], &s, &mut u);
    assert_eq!(u, [0.0; 3]);
    assert_eq!(c.mode(), Mode::Hold);
}

#[test]
fn an_unstable_k_closes_at_full_gain() {
    // g·K_N with g < 1 keeps K's unstable poles: no ramp for an unstable K.
    let mut c = MividaLpvController::new(&params(), &file(1.5, 1e6)).unwrap();
    c.start();
    let mut u = [0.0; 3];
    for k in 0..=1000 {
        let t = k as f64 * 1e-3;
        c.process(t, &[], &state(t, k as f64), &mut u);
    }
    assert_eq!(c.mode(), Mode::Closed);
    let m: std::collections::HashMap<_, _> = c.metrics().into_iter().collect();
    assert!((m["lpv_k_spectral_radius"] - 1.5).abs() < 1e-9, "{m:?}");
    assert_eq!(m["lpv_ramp_cycles"], 0.0);
}

#[test]
fn saturation_episodes_reset_then_switch_the_law_off() {
    // Unstable K with a small clamp and no plant: every run ends clamped.
    let mut c = MividaLpvController::new(&params(), &file(1.5, 0.05)).unwrap();
    c.start();
    let mut u = [0.0; 3];
    let mut modes = Vec::new();
    for k in 0..6000 {
        let t = k as f64 * 1e-3;
        c.process(t, &[], &state(t, k as f64), &mut u);
        assert!(u.iter().all(|v| v.abs() <= 0.05 + 1e-15), "clamped: {u:?}");
        if modes.last() != Some(&c.mode()) {
            modes.push(c.mode());
        }
    }
    eprintln!("modes: {modes:?}");
    assert_eq!(c.mode(), Mode::Off);
    assert_eq!(u, [0.0; 3]);
    let m: std::collections::HashMap<_, _> = c.metrics().into_iter().collect();
    assert_eq!(m["lpv_saturation_episodes"], 3.0);
    assert_eq!(m["lpv_off"], 1.0);
    assert!(modes.contains(&Mode::Backoff));
}

#[test]
fn process_never_allocates() {
    // A: a stable law with frame losses (hold, reset, recovery, ramp);
    // B: an unstable, clamped law (saturation episodes, back-off, off).
    let trace = Arc::new(LpvTrace::new(20_000));
    let mut a = MividaLpvController::new(&params(), &file(0.5, 1e6))
        .unwrap()
        .with_trace(trace.clone());
    let mut b = MividaLpvController::new(&params(), &file(1.5, 0.05)).unwrap();
    a.start();
    b.start();
    let mut u = [0.0; 3];
    let mut seq = 0.0;
    let mut modes = [false; 7];
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| {
        for k in 0..8_000 {
            let t = k as f64 * 1e-3;
            // Every 2 s, frames stop for 10 cycles.
            if k % 2000 >= 10 {
                seq += 1.0;
            }
            a.process(t, &[], &state(t, seq), &mut u);
            modes[a.mode() as usize] = true;
            b.process(t, &[], &state(t, k as f64), &mut u);
            modes[b.mode() as usize] = true;
        }
    })
    .count_total;
    assert_eq!(n, 0, "process allocated {n} times");
    assert!(modes.iter().all(|m| *m), "every mode visited: {modes:?}");
    assert_eq!(trace.len(), 8_000);
    let ma: std::collections::HashMap<_, _> = a.metrics().into_iter().collect();
    assert!(
        ma["lpv_tet_max_us"] > 0.0 && ma["lpv_tet_p99_us"] > 0.0,
        "{ma:?}"
    );
    assert!(ma["lpv_stale_resets"] >= 1.0, "{ma:?}");
}
