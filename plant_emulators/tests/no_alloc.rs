//! The rig's per-cycle path (`advance_to`, `on_frame`) never allocates:
//! counted with a wrapping global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use drivers::frame::{RxFrame, TimestampSource};
use drivers::protocol::{FinCmd, Sync};
use drivers::{BusNode, Outbox};
use plant_emulators::fin_rig::{FinRig, FinRigConfig};

struct Counting;
// Per thread: the tests of this file run in parallel and must not see each
// other's allocations.
thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

fn allocs() -> usize {
    ALLOCS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static A: Counting = Counting;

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
    let before = allocs();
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
    let after = allocs();
    assert_eq!(after - before, 0, "allocations on the rig's hot path");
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
    let before = allocs();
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
    let after = allocs();
    assert_eq!(
        after - before,
        0,
        "allocations on the missile world's hot path"
    );
    let st = w.stats();
    assert!(st.imu_sent == 2000 && st.air_data_sent == 2000 && st.rig.commands_ok == 2000);
    assert!(w.state().alpha_rad.is_finite());
}
