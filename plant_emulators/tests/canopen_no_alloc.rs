//! The CANopen cycle (SYNC, RPDO, TPDO on the emulated CiA 402 drive; decode
//! and encode in the bench-side driver) never allocates: counted on the test's
//! thread with `allocation_counter::measure`.

use drivers::canopen::cia402::State;
use drivers::canopen::drive_driver::{Cia402VelocityDriver, MotorRole};
use drivers::devices::DeviceDriver;
use drivers::frame::{CanFrame, RxFrame, TimestampSource};
use drivers::{BusNode, Outbox};
use plant_emulators::canopen::{drive_node, DriveParams};
use plant_emulators::robot::motor::MotorParams;

#[test]
fn canopen_cycle_does_not_allocate() {
    let p = DriveParams {
        motor: MotorParams {
            tau_s: 0.01,
            rate_max_radps: 60.0,
            accel_max_radps2: 600.0,
            counts_per_rev: 4096.0,
        },
        step_s: 1e-4,
        position_gain_per_s: 50.0,
    };
    let mut dev = drive_node("drive", 3, p).unwrap();
    let mut drv = Cia402VelocityDriver::new("drive", MotorRole::DriveWheel, 3, 300).unwrap();
    let rx = |frame, t| RxFrame {
        frame,
        mono_ns: t,
        wall_ns: t,
        source: TimestampSource::Virtual,
    };
    let mut out = Outbox::new();
    let mut cmd_out = Outbox::new();
    let mut state = [0.0; 4];
    let sync = CanFrame::new(0x080, &[]).unwrap();
    dev.advance_to(0, &mut out);
    dev.on_frame(&rx(CanFrame::new(0, &[1, 3]).unwrap(), 0), &mut out);
    out.clear();
    let mut cycle = |k: u64| {
        let t = k * 1_000_000;
        dev.advance_to(t, &mut out);
        drv.begin_cycle();
        dev.on_frame(&rx(sync, t), &mut out);
        for f in out.frames() {
            if drv.rx_ids().contains(&f.id()) {
                let _ = drv.on_frame(&rx(*f, t), &mut state);
            }
        }
        out.clear();
        let _ = drv.end_rx();
        drv.encode_commands(&[5.0, if k < 2000 { 1.0 } else { 0.0 }], &mut cmd_out);
        for f in cmd_out.frames() {
            dev.on_frame(&rx(*f, t + 200_000), &mut out);
        }
        cmd_out.clear();
    };
    // Counted after the first cycles (power-up) are through.
    (0..100).for_each(&mut cycle);
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let n = allocation_counter::measure(|| (100..3000).for_each(&mut cycle)).count_total;
    assert_eq!(n, 0, "allocations on the CANopen cycle");
    // Disabled: quick stop to switch on disabled, then held in ready to switch on.
    assert_eq!(drv.drive_state(), Some(State::ReadyToSwitchOn));
    assert_eq!(state[2], 1.0, "drive_safe_state");
    assert!(dev.stats().tpdos >= 5000);
}
