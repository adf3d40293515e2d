//! The hot path (`Controller::process`, `Profile::value`) never allocates:
//! counted with a wrapping global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use controllers::{Controller, FinPositionController, FinPositionParams, Profile};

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
fn process_and_value_do_not_allocate() {
    let profile: Profile = toml::from_str(
        "[[segments]]\nkind = \"step\"\nt_s = 0.1\nvalue_rad = 0.1\n\
         [[segments]]\nkind = \"chirp\"\nt_s = 0.5\nduration_s = 1.0\nf0_hz = 1.0\nf1_hz = 5.0\namplitude_rad = 0.05\n\
         [[segments]]\nkind = \"hold\"\nt_s = 1.2\n",
    )
    .unwrap();
    let mut c = FinPositionController::new(FinPositionParams::default()).unwrap();
    c.start();
    let mut u = [0.0];
    let mut y = 0.0;
    ON.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        let r = profile.value(t);
        c.process(t, &[r], &[y], &mut u);
        y += 0.5 * (u[0] - y);
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    ON.with(|c| c.set(false));
    assert_eq!(after - before, 0, "allocations on the hot path");
    assert!(y.is_finite());
}
