//! The MIVIDA platform emulator against analytic answers: modes, allocation,
//! end-stops, the exact P2 against a direct simulation, the DBC frames.

#![allow(clippy::needless_range_loop)]

use drivers::devices::mivida::{
    force_allocation, wrench_matrix, MividaPmaConfig, MividaPmaDriver, PMA_COUNT,
};
use drivers::devices::DeviceDriver;
use drivers::frame::{RxFrame, TimestampSource};
use drivers::protocol::{MividaAccel, Pma1Status, Sync};
use drivers::{BusNode, CanFrame, Outbox};
use nalgebra::Complex;
use plant_emulators::mivida::{
    model::PlatformPhysics, true_frf, MividaConfig, MividaParams, MividaPlatform, PlatformModel,
    SensorModel,
};

fn params() -> MividaParams {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/mivida.toml"
    ))
    .expect("scenarios/mivida.toml");
    let v: toml::Table = toml::from_str(&text).expect("TOML");
    let e = v.get("emulator").expect("[emulator]").clone();
    e.try_into().expect("MividaParams")
}

#[test]
fn undamped_modes_are_in_the_stated_ranges() {
    let m = PlatformModel::new(&params()).unwrap();
    let f = m.undamped_modes_hz();
    eprintln!("undamped modes, Hz: {f:.2?}");
    assert_eq!(f.len(), 15);
    // 3 base modes near the 1.9 Hz support, 6 payload suspension modes in
    // 5–15 Hz, 6 PMA modes near 25 Hz.
    assert!(f[..3].iter().all(|&x| (1.5..2.5).contains(&x)), "{f:?}");
    assert!(f[3..9].iter().all(|&x| (5.0..15.0).contains(&x)), "{f:?}");
    assert!(f[9..].iter().all(|&x| (22.0..30.0).contains(&x)), "{f:?}");
    let d = m.damped_modes();
    eprintln!("damped modes (Hz, zeta): {d:.3?}");
    assert_eq!(d.len(), 15);
    for (fh, z) in &d[3..9] {
        assert!(
            (0.015..0.06).contains(z),
            "suspension mode {fh} Hz: zeta {z}"
        );
    }
}

#[test]
fn allocation_times_directions_is_identity_on_translations() {
    let p = params();
    let g = wrench_matrix(&p.pma_geometry()).unwrap();
    let t = force_allocation(&p.pma_geometry()).unwrap();
    for r in 0..6 {
        for c in 0..3 {
            let v: f64 = (0..PMA_COUNT).map(|i| g[r][i] * t[i][c]).sum();
            let want = if r == c { 1.0 } else { 0.0 };
            assert!((v - want).abs() < 1e-12, "(G T)[{r}][{c}] = {v}");
        }
    }
    // The model's allocation is the driver's (currents = forces / k_f).
    let m = PlatformModel::new(&p).unwrap();
    for i in 0..PMA_COUNT {
        for c in 0..3 {
            let want = t[i][c] / p.pmas[i].force_constant_n_per_a;
            assert!((m.allocation_a_per_n()[i][c] - want).abs() < 1e-15);
        }
    }
    // High-frequency limit of P2 (proof masses free, far above every mode):
    // the coil force alone, so P2 → diag(1/m_p)-like; its DC gain is exactly 0.
    let lm = m
        .linearised(SensorModel::Truth)
        .with_allocation(m.allocation_a_per_n());
    let h0 = lm.frf_continuous(&[1e-6]);
    assert!(
        h0[0].columns(1, 3).iter().all(|z| z.norm() < 1e-6),
        "P2(DC) = {}",
        h0[0]
    );
}

fn frame_rx(f: CanFrame, t_ns: u64) -> RxFrame {
    RxFrame {
        frame: f,
        mono_ns: t_ns,
        wall_ns: t_ns,
        source: TimestampSource::Virtual,
    }
}

/// Complex amplitude of `x` at `f_hz` over whole periods (1 kHz samples, exactly periodic window).
fn dft(x: &[f64], f_hz: f64, cycle_s: f64) -> Complex<f64> {
    let n = x.len() as f64;
    x.iter()
        .enumerate()
        .map(|(k, &v)| {
            Complex::from_polar(
                2.0 * v / n,
                -2.0 * std::f64::consts::PI * f_hz * k as f64 * cycle_s,
            )
        })
        .sum()
}

/// Drive the emulator over its own CAN frames (host driver encodes the
/// forces, the platform decodes them and answers SYNC with MIVIDA_ACCEL), one
/// sine per force channel at `freqs_hz[c]`, and return the measured
/// P2(:, c) at those frequencies.
fn simulate_p2(
    p: &MividaParams,
    freqs_hz: [f64; 3],
    amp_n: f64,
    secs: f64,
    window_s: f64,
) -> [[Complex<f64>; 3]; 3] {
    let cycle_s = 1e-3;
    let cycle_ns = 1_000_000u64;
    let mut plat = MividaPlatform::new(MividaConfig {
        params: p.clone(),
        emulate_pmas: true,
        emulate_accel: true,
        emulate_shaker: false,
        cycle_s,
        seed: 1,
    })
    .unwrap();
    let mut drv = MividaPmaDriver::new(
        "pmas",
        &MividaPmaConfig {
            pmas: p.pma_geometry(),
            status_period_cycles: 10,
        },
    )
    .unwrap();
    let n = (secs / cycle_s).round() as usize;
    let nw = (window_s / cycle_s).round() as usize;
    let mut y = vec![[0.0; 3]; n];
    let mut u = vec![[0.0; 3]; n];
    let mut out = Outbox::new();
    let sync = CanFrame::new(Sync::ID, &[0]).unwrap();
    let ramp_s = 0.5;
    for k in 0..n {
        let t = k as u64 * cycle_ns;
        plat.advance_to(t, &mut out);
        out.clear();
        plat.on_frame(&frame_rx(sync, t + 65_000), &mut out);
        for f in out.frames() {
            if f.id() == MividaAccel::ID {
                let (a, _) = MividaAccel::decode(f).unwrap();
                y[k] = [
                    a.mivida_accel_x_mps2,
                    a.mivida_accel_y_mps2,
                    a.mivida_accel_z_mps2,
                ];
            }
        }
        out.clear();
        let ts = k as f64 * cycle_s;
        let w = if ts < ramp_s {
            0.5 - 0.5 * (std::f64::consts::PI * ts / ramp_s).cos()
        } else {
            1.0
        };
        for c in 0..3 {
            u[k][c] = w * amp_n * (2.0 * std::f64::consts::PI * freqs_hz[c] * ts).sin();
        }
        drv.encode_commands(&[u[k][0], u[k][1], u[k][2], 1.0], &mut out);
        let cmds: Vec<CanFrame> = out.frames().to_vec();
        out.clear();
        for (j, f) in cmds.into_iter().enumerate() {
            plat.advance_to(t + 300_000 + j as u64 * 135_000, &mut out);
            plat.on_frame(&frame_rx(f, t + 300_000 + j as u64 * 135_000), &mut out);
        }
        out.clear();
    }
    let mut h = [[Complex::new(0.0, 0.0); 3]; 3];
    for c in 0..3 {
        let uc: Vec<f64> = u[n - nw..].iter().map(|v| v[c]).collect();
        let ud = dft(&uc, freqs_hz[c], cycle_s);
        for r in 0..3 {
            let yr: Vec<f64> = y[n - nw..].iter().map(|v| v[r]).collect();
            // Bias is constant: it does not reach a non-zero bin.
            h[r][c] = dft(&yr, freqs_hz[c], cycle_s) / ud;
        }
    }
    h
}

#[test]
fn p2_from_the_discretised_model_matches_the_nonlinear_emulator() {
    let mut p = params();
    p.accel.noise_density_ug_rthz = 0.0;
    p.shaker.amplitude_n = 0.0;
    let sets = [[40.0, 61.0, 150.0], [150.0, 40.0, 97.0]];
    let mut worst: f64 = 0.0;
    for fs in sets {
        let est = simulate_p2(&p, fs, 0.3, 3.0, 1.0);
        let tf = true_frf(&p, &fs, 1e-3, 1e-3).unwrap();
        for c in 0..3 {
            let h = &tf.p2[c];
            let col_norm = (0..3).map(|r| h[(r, c)].norm_sqr()).sum::<f64>().sqrt();
            let err = (0..3)
                .map(|r| (est[r][c] - h[(r, c)]).norm_sqr())
                .sum::<f64>()
                .sqrt()
                / col_norm;
            let diag = (est[c][c] - h[(c, c)]).norm() / h[(c, c)].norm();
            eprintln!(
                "f = {} Hz, channel {c}: |P2| = {:.4e}, column error {:.3e}, diagonal error {:.3e}",
                fs[c],
                h[(c, c)].norm(),
                err,
                diag
            );
            worst = worst.max(err).max(diag);
        }
    }
    assert!(worst <= 0.01, "worst relative error {worst}");
}

#[test]
fn end_stops_limit_the_stroke() {
    // A PMA driven to its end-stop: the scenario's 0.6 A limit (the bus
    // command's range) keeps it short of the stop, so this test raises it.
    let mut p = params();
    for pm in &mut p.pmas {
        pm.current_limit_a = 2.0;
    }
    let pm = &p.pmas[0];
    let k = pm.stiffness_n_per_m();
    let f = pm.force_constant_n_per_a * pm.current_limit_a;
    // Static balance k s + k3 s³ + k_e e + k_e3 e³ = k_f I, e = s − s_max (analytic equation, bisection).
    let g = |s: f64| {
        let e = (s - pm.stroke_limit_m).max(0.0);
        k * s
            + pm.cubic_stiffness_n_per_m3 * s.powi(3)
            + pm.stop_stiffness_n_per_m * e
            + pm.stop_cubic_stiffness_n_per_m3 * e.powi(3)
            - f
    };
    let (mut lo, mut hi) = (0.0, 0.01);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) > 0.0 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let s_eq = 0.5 * (lo + hi);
    assert!(
        s_eq > pm.stroke_limit_m && s_eq < 1.05 * pm.stroke_limit_m,
        "{s_eq}"
    );
    let mut q = p.clone();
    q.shaker.amplitude_n = 0.0;
    let mut ph = PlatformPhysics::new(&q).unwrap();
    let steps_per_ms = (1e-3 / q.step_s).round() as usize;
    // Ramp PMA 1's current to the limit over 0.6 s, hold 0.6 s.
    for ms in 0..1200 {
        let i = pm.current_limit_a * (ms as f64 / 600.0).min(1.0);
        let mut cur = [0.0; PMA_COUNT];
        cur[0] = i;
        ph.set_currents(&cur);
        for _ in 0..steps_per_ms {
            ph.step();
        }
    }
    // Coil force −k_f I on the proof mass: the stroke is negative.
    let s = -ph.stroke_m(0);
    assert!(ph.at_stop(0));
    assert!(
        (s - s_eq).abs() < 1e-3 * s_eq,
        "stroke {s} vs analytic {s_eq}"
    );
    // Without the stops the same force would give k_f I / k (linear part) beyond the stroke.
    assert!(f / k > 1.4 * pm.stroke_limit_m);
    // Driven at resonance with the full current: bounded by the stops
    // (unbounded, Q ≈ 1/(2ζ) times k_f I / k ≈ 50 mm).
    let mut ph = PlatformPhysics::new(&q).unwrap();
    let mut max_s: f64 = 0.0;
    let w = 2.0 * std::f64::consts::PI * pm.resonance_hz;
    for ms in 0..800 {
        let mut cur = [0.0; PMA_COUNT];
        cur[0] = pm.current_limit_a * (w * ms as f64 * 1e-3).sin();
        ph.set_currents(&cur);
        for _ in 0..steps_per_ms {
            ph.step();
            max_s = max_s.max(ph.stroke_m(0).abs());
        }
    }
    eprintln!(
        "resonant drive: max stroke {max_s:.4e} m, limit {}",
        pm.stroke_limit_m
    );
    assert!(
        max_s > pm.stroke_limit_m && max_s < 1.15 * pm.stroke_limit_m,
        "{max_s}"
    );
}

#[test]
fn frames_round_trip_and_the_watchdog_zeroes_the_currents() {
    let p = params();
    let mut plat = MividaPlatform::new(MividaConfig {
        params: p.clone(),
        emulate_pmas: true,
        emulate_accel: true,
        emulate_shaker: false,
        cycle_s: 1e-3,
        seed: 3,
    })
    .unwrap();
    let mut drv = MividaPmaDriver::new(
        "pmas",
        &MividaPmaConfig {
            pmas: p.pma_geometry(),
            status_period_cycles: 10,
        },
    )
    .unwrap();
    let sync = CanFrame::new(Sync::ID, &[0]).unwrap();
    let mut out = Outbox::new();
    let mut accel = 0;
    let mut status = 0;
    let mut state = [0.0; 3];
    for k in 0..40u64 {
        let t = k * 1_000_000;
        plat.advance_to(t, &mut out);
        out.clear();
        plat.on_frame(&frame_rx(sync, t + 65_000), &mut out);
        for f in out.frames().to_vec() {
            if f.id() == MividaAccel::ID {
                MividaAccel::decode(&f).unwrap();
                accel += 1;
            } else if f.id() == Pma1Status::ID {
                status += 1;
                drv.on_frame(&frame_rx(f, t), &mut state).unwrap();
            }
        }
        out.clear();
        if k < 20 {
            drv.encode_commands(&[0.5, 0.0, 0.0, 1.0], &mut out);
            for f in out.frames().to_vec() {
                plat.on_frame(&frame_rx(f, t + 300_000), &mut out);
            }
            out.clear();
        }
        if k == 19 {
            // Fx = 0.5 N: currents are T_I · [0.5, 0, 0] (within the DBC's 1e-4 A).
            let want = drv.currents_a([0.5, 0.0, 0.0]);
            for (g, w) in plat.physics().currents_a().iter().zip(want) {
                assert!((g - w).abs() < 1e-4, "{g} vs {w}");
            }
            assert!(!plat.watchdog_tripped());
        }
    }
    assert_eq!(accel, 40);
    assert_eq!(status, 4, "one status per PMA every 10 SYNCs");
    // Commands stopped after cycle 19: the watchdog tripped and zeroed every current.
    assert!(plat.watchdog_tripped());
    assert!(plat.physics().currents_a().iter().all(|&i| i == 0.0));
    assert_eq!(plat.stats().rig.watchdog_trips, 1);
    assert!(drv.status()[0].safe_state);
}

/// On the SYNC-clocked plant clock (`SyncClocked`, timing.plant_clock = "sync"):
/// SYNCs and commands 5 ms apart on the bus clock (a controller five periods
/// late every cycle) still give one period of physics per SYNC and no trip;
/// when SYNC and commands stop altogether, the clock is released after the
/// timeout and the platform's own wall-clock backstop zeroes the currents.
#[test]
fn sync_clock_late_cycles_do_not_trip_and_silence_still_trips_the_backstop() {
    use plant_emulators::sync_clock::SyncClocked;
    let p = params();
    let plat = MividaPlatform::new(MividaConfig {
        params: p.clone(),
        emulate_pmas: true,
        emulate_accel: true,
        emulate_shaker: false,
        cycle_s: 1e-3,
        seed: 3,
    })
    .unwrap();
    let mut node = SyncClocked::new(plat, 1_000_000, 100_000_000);
    let mut drv = MividaPmaDriver::new(
        "pmas",
        &MividaPmaConfig {
            pmas: p.pma_geometry(),
            status_period_cycles: 10,
        },
    )
    .unwrap();
    let sync = CanFrame::new(Sync::ID, &[0]).unwrap();
    let mut out = Outbox::new();
    let step_steps = (1e-3 / p.step_s).round() as u64;
    for k in 0..30u64 {
        let t = k * 5_000_000; // five periods apart on the bus clock
        node.advance_to(t, &mut out);
        node.on_frame(&frame_rx(sync, t + 65_000), &mut out);
        out.clear();
        assert_eq!(node.inner().physics().steps(), k * step_steps, "SYNC {k}");
        drv.encode_commands(&[0.5, 0.0, 0.0, 1.0], &mut out);
        for f in out.frames().to_vec() {
            node.on_frame(&frame_rx(f, t + 3_000_000), &mut out);
        }
        out.clear();
    }
    assert!(!node.inner().watchdog_tripped());
    assert_eq!(node.releases(), 0);
    // Silence: nothing for 200 ms of bus time, in 1 ms steps.
    let t_end = 29 * 5_000_000 + 65_000;
    for ms in 1..=200u64 {
        node.advance_to(t_end + ms * 1_000_000, &mut out);
    }
    assert_eq!(node.releases(), 1);
    assert!(node.inner().watchdog_tripped());
    assert!(node
        .inner()
        .physics()
        .currents_a()
        .iter()
        .all(|&i| i == 0.0));
}
