//! House rule: a `FaultLayer`'s `send`, `recv_until`, `sleep_until` and
//! `drain_log` do not allocate, with every frame fault active at once.
//! `allocation_counter::measure` counts on the test's thread over 300 cycles in virtual time.

use drivers::fault::{FaultLayer, FaultLayerConfig, FaultSpec, Side};
use drivers::protocol::{FinCmd, FinFb};
use drivers::transport::sim::{SimBus, SimBusConfig};
use drivers::CanBus;

const MS: u64 = 1_000_000;

#[test]
fn the_layer_does_not_allocate_on_the_hot_path() {
    let list = [
        "drop:p=0.1",
        "delay:cycles=1,id=0x201@0.05+0.05",
        "duplicate:p=0.1",
        "reorder:p=0.1,id=0x181",
        "corrupt:p=0.1",
        "wrong-dlc:p=0.05",
        "stale:p=0.1",
        "silent:side=controller,id=0x201@0.2+0.01",
        "babble:id=0x001,load=0.2,side=controller@0.25+0.02",
        "restart:side=controller@0.28+0.005",
    ];
    let specs: Vec<FaultSpec> = list.iter().map(|s| s.parse().unwrap()).collect();
    let bus = SimBus::new(SimBusConfig::default());
    let mut c = FaultLayer::new(
        bus.port("c"),
        &specs,
        FaultLayerConfig::new(Side::Controller, 3, 0, MS),
    )
    .unwrap();
    let mut e = bus.port("e");
    let mut records = 0usize;
    let mut received = 0usize;
    let mut restarts = 0usize;
    let mut cycle = |k: u64, c: &mut FaultLayer<_>, records: &mut usize, received: &mut usize| {
        c.sleep_until(k * MS);
        e.send(&FinFb::default().encode((k % 16) as u8)).unwrap();
        c.send(
            &FinCmd {
                fin_enable: true,
                fin_angle_cmd_rad: 0.0,
            }
            .encode((k % 16) as u8),
        )
        .unwrap();
        while c.recv_until(k * MS + MS / 2).unwrap().is_some() {
            *received += 1;
        }
        while e.recv_until(k * MS + MS - 1).unwrap().is_some() {}
        c.drain_log(|_| *records += 1);
    };
    for k in 0..10 {
        cycle(k, &mut c, &mut records, &mut received);
    }
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let allocs = allocation_counter::measure(|| {
        for k in 10..300 {
            cycle(k, &mut c, &mut records, &mut received);
            if c.take_restart_request() {
                restarts += 1;
            }
        }
    })
    .count_total;
    assert_eq!(allocs, 0, "{allocs} allocations in 290 cycles");
    assert!(records > 100, "only {records} injections logged");
    assert!(received > 200, "only {received} frames received");
    assert_eq!(restarts, 1);
    let injected: u64 = c.stats().map(|s| s.injected).sum();
    assert!(injected > 100);
}
