//! The rig's per-cycle path (`advance_to`, `on_frame`) never allocates:
//! counted with a wrapping global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use drivers::frame::{RxFrame, TimestampSource};
use drivers::protocol::{FinCmd, Sync};
use drivers::{BusNode, Outbox};
use plant_emulators::fin_rig::{FinRig, FinRigConfig};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Count only on the test's own thread (the harness allocates on its own).
    static ON: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if ON.try_with(|c| c.get()).unwrap_or(false) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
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
    ON.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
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
    let after = ALLOCS.load(Ordering::SeqCst);
    ON.with(|c| c.set(false));
    assert_eq!(after - before, 0, "allocations on the rig's hot path");
    assert!(rig.stats().watchdog_trips > 0 && rig.stats().crc_errors > 0);
}
