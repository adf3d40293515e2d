//! The hot path (`Controller::process`, `Profile::value`) never allocates:
//! counted on the test's thread with `allocation_counter::measure`.

use controllers::{Controller, FinPositionController, FinPositionParams, Profile};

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
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| {
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let r = profile.value(t);
            c.process(t, &[r], &[y], &mut u);
            y += 0.5 * (u[0] - y);
        }
    })
    .count_total;
    assert_eq!(n, 0, "allocations on the hot path");
    assert!(y.is_finite());
}
