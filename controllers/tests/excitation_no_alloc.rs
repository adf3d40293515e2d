//! `Excitation::process` never allocates: counted on the test's thread with `allocation_counter::measure`.

use controllers::excitation::Excitation;
use controllers::Controller;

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
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| {
        for k in 0..5000 {
            e.process(k as f64 * 1e-3, &[], &[], &mut u);
            sum += u[2];
        }
    })
    .count_total;
    assert_eq!(n, 0, "allocations on the hot path");
    assert!(sum.is_finite() && u[0] == 0.0);
}
