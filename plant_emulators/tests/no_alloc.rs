//! The rig's per-cycle path (`advance_to`, `on_frame`) never allocates:
//! counted on the test's thread with `allocation_counter::measure`.

use drivers::frame::{RxFrame, TimestampSource};
use drivers::protocol::{FinCmd, Sync};
use drivers::{BusNode, Outbox};
use plant_emulators::fin_rig::{FinRig, FinRigConfig};

#[test]
fn rig_cycle_does_not_allocate() {
    let mut rig = FinRig::new(FinRigConfig::default_emulated()).unwrap();
    let mut out = Outbox::new();
    let rx = |frame, t| RxFrame {
        frame,
        mono_ns: t,
        wall_ns: t,
        source: TimestampSource::Virtual,
    };
    rig.advance_to(0, &mut out);
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| {
        for k in 0..2000u64 {
            let t = k * 1_000_000;
            rig.advance_to(t, &mut out);
            rig.on_frame(&rx(Sync { sync_counter: 1.0 }.encode(), t), &mut out);
            // Commands with gaps and corruption, to exercise the watchdog and events.
            if k % 50 < 40 {
                let mut f = FinCmd {
                    fin_enable: true,
                    fin_angle_cmd_rad: 0.05,
                }
                .encode((k % 16) as u8);
                if k % 97 == 0 {
                    f.data_mut()[2] ^= 1;
                }
                rig.advance_to(t + 300_000, &mut out);
                rig.on_frame(&rx(f, t + 300_000), &mut out);
            }
            out.clear();
            while rig.events().pop().is_some() {}
        }
    })
    .count_total;
    assert_eq!(n, 0, "allocations on the rig's hot path");
    assert!(rig.stats().watchdog_trips > 0 && rig.stats().crc_errors > 0);
}

#[test]
fn missile_world_cycle_does_not_allocate() {
    use plant_emulators::missile::{MissileConfig, MissileParams, MissileWorld, WindParams};
    let params = MissileParams {
        wind: Some(WindParams {
            t_s: 0.5,
            alpha_step_rad: 0.05,
        }),
        ..MissileParams::default()
    };
    let mut w = MissileWorld::new(MissileConfig {
        params,
        emulate_servo: true,
        emulate_imu: true,
        emulate_air_data: true,
        cycle_s: 1e-3,
        seed: 3,
    })
    .unwrap();
    let mut out = Outbox::new();
    let rx = |frame, t| RxFrame {
        frame,
        mono_ns: t,
        wall_ns: t,
        source: TimestampSource::Virtual,
    };
    w.advance_to(0, &mut out);
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| {
        for k in 0..2000u64 {
            let t = k * 1_000_000;
            w.advance_to(t, &mut out);
            w.on_frame(&rx(Sync { sync_counter: 1.0 }.encode(), t), &mut out);
            let f = FinCmd {
                fin_enable: true,
                fin_angle_cmd_rad: -0.02,
            }
            .encode((k % 16) as u8);
            w.advance_to(t + 300_000, &mut out);
            w.on_frame(&rx(f, t + 300_000), &mut out);
            out.clear();
            while w.events().pop().is_some() {}
        }
    })
    .count_total;
    assert_eq!(n, 0, "allocations on the missile world's hot path");
    let st = w.stats();
    assert!(st.imu_sent == 2000 && st.air_data_sent == 2000 && st.rig.commands_ok == 2000);
    assert!(w.state().alpha_rad.is_finite());
}
