//! `Excitation::process` never allocates: counted with a wrapping global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use controllers::excitation::Excitation;
use controllers::Controller;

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
fn excitation_process_does_not_allocate() {
    let table: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
    let mut e = Excitation::single_channel(
        vec!["force_x_n", "force_y_n", "force_z_n"],
        2,
        table,
        1000.0,
    )
    .expect("valid excitation");
    e.start();
    let mut u = [0.0; 3];
    let mut sum = 0.0;
    ON.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    for k in 0..5000 {
        e.process(k as f64 * 1e-3, &[], &[], &mut u);
        sum += u[2];
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    ON.with(|c| c.set(false));
    assert_eq!(after - before, 0, "allocations on the hot path");
    assert!(sum.is_finite() && u[0] == 0.0);
}
