//! Each fault kind through a `FaultLayer` over two simulated-bus ports in
//! virtual time: exact counts and timing, determinism under a seed.

use drivers::fault::{
    FaultAction, FaultKind, FaultLayer, FaultLayerConfig, FaultRecord, FaultSpec, Side,
    EXTERNAL_FAULT_INDEX,
};
use drivers::protocol::e2e::{CounterCheck, CounterStatus};
use drivers::protocol::{verify_frame, FinCmd, FinFb};
use drivers::transport::sim::{SimBus, SimBusConfig, SimPort};
use drivers::{BusError, CanBus, CanFrame, RxFrame, TimestampSource};

const MS: u64 = 1_000_000;
const P: u64 = MS;

fn specs(list: &[&str]) -> Vec<FaultSpec> {
    list.iter().map(|s| s.parse().unwrap()).collect()
}

fn cmd(k: u64) -> CanFrame {
    FinCmd {
        fin_enable: true,
        fin_angle_cmd_rad: (k % 100) as f64 * 1e-3,
    }
    .encode((k % 16) as u8)
}

fn fb(k: u64) -> CanFrame {
    FinFb {
        fin_angle_rad: (k % 100) as f64 * 1e-3,
        ..Default::default()
    }
    .encode((k % 16) as u8)
}

fn counter(f: &CanFrame) -> u8 {
    f.data()[1] & 0x0F
}

fn layer(port: SimPort, side: Side, list: &[&str], seed: u64) -> FaultLayer<SimPort> {
    FaultLayer::new(port, &specs(list), FaultLayerConfig::new(side, seed, 0, P)).unwrap()
}

/// The controller sends one FIN_CMD per cycle through a layer with `list`;
/// returns what the other port received, and the layer's log.
fn tx_run(list: &[&str], seed: u64, cycles: u64) -> (Vec<RxFrame>, Vec<FaultRecord>) {
    let bus = SimBus::new(SimBusConfig::default());
    let mut a = layer(bus.port("controller"), Side::Controller, list, seed);
    let mut b = bus.port("emulators");
    let mut got = Vec::new();
    let mut log = Vec::new();
    for k in 0..cycles {
        a.sleep_until(k * P);
        a.send(&cmd(k)).unwrap();
        while let Some(rx) = b.recv_until(k * P + P - 1).unwrap() {
            got.push(rx);
        }
        a.drain_log(|r| log.push(r));
    }
    (got, log)
}

/// The emulators send one FIN_FB per cycle; the controller's layer applies
/// rx faults `list`; returns what the controller got.
fn rx_run(list: &[&str], seed: u64, cycles: u64) -> (Vec<RxFrame>, FaultLayer<SimPort>) {
    let bus = SimBus::new(SimBusConfig::default());
    let mut a = layer(bus.port("controller"), Side::Controller, list, seed);
    let mut b = bus.port("emulators");
    let mut got = Vec::new();
    for k in 0..cycles {
        a.sleep_until(k * P);
        b.send(&fb(k)).unwrap();
        while let Some(rx) = a.recv_until(k * P + P - 1).unwrap() {
            got.push(rx);
        }
    }
    (got, a)
}

fn counters(v: &[RxFrame]) -> Vec<u8> {
    v.iter().map(|r| counter(&r.frame)).collect()
}

#[test]
fn no_fault_baseline_is_one_frame_per_cycle() {
    let (got, log) = tx_run(&[], 1, 200);
    assert_eq!(got.len(), 200);
    assert!(log.is_empty());
    for r in &got {
        assert!(verify_frame(&r.frame).is_ok());
    }
}

#[test]
fn drop_probability_is_deterministic_under_the_seed() {
    let (a, log) = tx_run(&["drop:p=0.1"], 7, 2000);
    let lost = 2000 - a.len();
    assert!(
        (140..=260).contains(&lost),
        "lost {lost} of 2000 at p = 0.1"
    );
    assert_eq!(log.len(), lost);
    assert!(log.iter().all(|r| r.kind == FaultKind::Drop
        && r.action == FaultAction::Dropped
        && r.id == FinCmd::ID));
    let (again, _) = tx_run(&["drop:p=0.1"], 7, 2000);
    assert_eq!(counters(&a), counters(&again));
    let times: Vec<u64> = a.iter().map(|r| r.mono_ns).collect();
    let times2: Vec<u64> = again.iter().map(|r| r.mono_ns).collect();
    assert_eq!(times, times2);
    let (other, _) = tx_run(&["drop:p=0.1"], 8, 2000);
    assert_ne!(
        a.iter().map(|r| r.mono_ns).collect::<Vec<_>>(),
        other.iter().map(|r| r.mono_ns).collect::<Vec<_>>(),
        "another seed must drop other frames"
    );
}

#[test]
fn drop_filter_and_direction() {
    // Only FIN_FB (0x181): FIN_CMD passes. dir=rx on the controller: its sends pass.
    let (got, _) = tx_run(&["drop:p=1,id=0x181"], 1, 50);
    assert_eq!(got.len(), 50);
    let (got, _) = tx_run(&["drop:p=1,dir=rx"], 1, 50);
    assert_eq!(got.len(), 50);
    let (got, _) = rx_run(&["drop:p=1,dir=rx"], 1, 50);
    assert!(got.is_empty());
    // A fault of the other side does nothing here without mirror_peer.
    let (got, _) = tx_run(&["drop:p=1,side=emulators"], 1, 50);
    assert_eq!(got.len(), 50);
}

#[test]
fn drop_burst_loses_exactly_n_consecutive_frames_at_its_start() {
    let (got, log) = tx_run(&["drop:burst=20@0.1"], 1, 300);
    assert_eq!(got.len(), 280);
    assert_eq!(log.len(), 20);
    // Cycles 100..=119 are missing, all others are there.
    let t: Vec<u64> = got.iter().map(|r| r.mono_ns / P).collect();
    let expected: Vec<u64> = (0..300).filter(|k| !(100..120).contains(k)).collect();
    assert_eq!(t, expected);
    assert_eq!(log[0].t_ns, 100 * P);
}

#[test]
fn delay_one_cycle_arrives_exactly_one_period_later() {
    let (base, _) = tx_run(&[], 1, 100);
    let (late, log) = tx_run(&["delay:cycles=1@0.02+0.05"], 1, 100);
    assert_eq!(base.len(), late.len());
    for (b, l) in base.iter().zip(&late) {
        assert_eq!(b.frame, l.frame);
        let k = b.mono_ns / P;
        let extra = l.mono_ns - b.mono_ns;
        if (20..70).contains(&k) {
            assert_eq!(extra, P, "cycle {k}");
        } else if k == 70 {
            // Queued behind cycle 69's frame, released at the same instant.
            let dur = drivers::timing::frame_duration_ns(&cmd(69), &Default::default());
            assert_eq!(extra, dur, "cycle {k}");
        } else {
            assert_eq!(extra, 0, "cycle {k}");
        }
    }
    let delayed = log
        .iter()
        .filter(|r| matches!(r.action, FaultAction::Delayed { delay_ns } if delay_ns == P))
        .count();
    let released = log
        .iter()
        .filter(|r| matches!(r.action, FaultAction::Released { held_ns } if held_ns == P))
        .count();
    assert_eq!((delayed, released), (50, 50));
}

#[test]
fn delay_on_receive_shifts_the_timestamps() {
    let (base, _) = rx_run(&[], 1, 50);
    let (late, a) = rx_run(&["delay:us=300,dir=rx"], 1, 50);
    assert_eq!(base.len(), late.len());
    for (b, l) in base.iter().zip(&late) {
        assert_eq!(l.mono_ns - b.mono_ns, 300_000);
        assert_eq!(l.wall_ns - b.wall_ns, 300_000);
    }
    assert_eq!(a.fault_stats(0).unwrap().injected, 50);
}

#[test]
fn recv_until_never_passes_its_deadline_with_frames_held() {
    let bus = SimBus::new(SimBusConfig::default());
    let mut a = layer(
        bus.port("c"),
        Side::Controller,
        &["delay:us=5000,dir=rx"],
        1,
    );
    let mut b = bus.port("e");
    b.send(&fb(0)).unwrap();
    assert!(a.recv_until(2 * MS).unwrap().is_none());
    assert_eq!(a.now_ns(), 2 * MS);
    assert_eq!(a.held(), (0, 1));
    assert!(a.recv_until(4 * MS).unwrap().is_none());
    let rx = a.recv_until(10 * MS).unwrap().unwrap();
    assert_eq!(a.now_ns(), rx.mono_ns);
    assert!(rx.mono_ns > 5 * MS && rx.mono_ns < 6 * MS);
}

#[test]
fn duplicate_sends_every_frame_twice() {
    let (got, log) = tx_run(&["duplicate:p=1@0+0.01"], 1, 20);
    assert_eq!(got.len(), 30);
    let c = counters(&got);
    assert_eq!(&c[..6], &[0, 0, 1, 1, 2, 2]);
    assert_eq!(log.len(), 10);
    let (got, _) = rx_run(&["duplicate:p=1"], 1, 10);
    assert_eq!(
        counters(&got),
        vec![0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9]
    );
}

#[test]
fn reorder_swaps_with_the_next_matching_frame() {
    let (got, log) = tx_run(&["reorder:p=1"], 1, 8);
    assert_eq!(counters(&got), vec![1, 0, 3, 2, 5, 4, 7, 6]);
    assert!(log
        .iter()
        .any(|r| r.action == FaultAction::Reordered { swapped: true }));
    let (got, _) = rx_run(&["reorder:p=1"], 1, 8);
    assert_eq!(counters(&got), vec![1, 0, 3, 2, 5, 4, 7, 6]);
    let mut check = CounterCheck::new();
    let statuses: Vec<CounterStatus> = counters(&got).iter().map(|&c| check.check(c)).collect();
    assert!(statuses.iter().any(|s| matches!(s, CounterStatus::Lost(_))));
}

#[test]
fn corrupt_is_caught_by_the_e2e_crc() {
    let (got, log) = tx_run(&["corrupt:p=1,id=0x201"], 3, 200);
    assert_eq!(got.len(), 200);
    assert_eq!(log.len(), 200);
    for (r, rec) in got.iter().zip(&log) {
        assert!(
            verify_frame(&r.frame).is_err(),
            "{:?} passed the CRC",
            r.frame
        );
        let FaultAction::Corrupted { byte, bit } = rec.action else {
            panic!("{rec:?}")
        };
        let k = r.mono_ns / P;
        let mut fixed = r.frame;
        fixed.data_mut()[usize::from(byte)] ^= 1 << bit;
        assert_eq!(fixed, cmd(k), "exactly one bit flipped");
    }
    let (got, _) = tx_run(&["corrupt:p=0.05"], 3, 1000);
    let bad = got
        .iter()
        .filter(|r| verify_frame(&r.frame).is_err())
        .count();
    assert!(
        (25..=80).contains(&bad),
        "{bad} corrupted of 1000 at p = 0.05"
    );
}

#[test]
fn wrong_dlc_changes_the_length() {
    let (got, log) = tx_run(&["wrong-dlc:p=1,len=5"], 1, 10);
    assert!(got
        .iter()
        .all(|r| r.frame.len() == 5 && verify_frame(&r.frame).is_err()));
    assert_eq!(log[0].action, FaultAction::DlcChanged { from: 8, to: 5 });
    let (got, _) = tx_run(&["wrong-dlc:p=1"], 1, 3);
    assert!(got.iter().all(|r| r.frame.len() == 7));
}

#[test]
fn stale_repeats_the_previous_frame_of_that_id() {
    let (got, log) = tx_run(&["stale:p=1@0.005+0.003"], 1, 12);
    assert_eq!(counters(&got), vec![0, 1, 2, 3, 4, 4, 4, 4, 8, 9, 10, 11]);
    assert_eq!(log.len(), 3);
    let mut check = CounterCheck::new();
    let s: Vec<CounterStatus> = counters(&got).iter().map(|&c| check.check(c)).collect();
    assert_eq!(s[5], CounterStatus::Repeated);
    assert_eq!(s[8], CounterStatus::Lost(3));
    // Intact frames, just old ones: the CRC passes.
    assert!(got.iter().all(|r| verify_frame(&r.frame).is_ok()));
    let (got, _) = rx_run(&["stale:p=1@0.005+0.001"], 1, 8);
    assert_eq!(counters(&got), vec![0, 1, 2, 3, 4, 4, 6, 7]);
}

#[test]
fn silent_side_sends_nothing_for_the_window() {
    let bus = SimBus::new(SimBusConfig::default());
    let list = ["silent:side=emulators@0.01+0.005"];
    let mut c = layer(bus.port("c"), Side::Controller, &list, 1);
    let mut e = layer(bus.port("e"), Side::Emulators, &list, 1);
    let (mut to_c, mut to_e) = (Vec::new(), Vec::new());
    for k in 0..30 {
        c.sleep_until(k * P);
        c.send(&cmd(k)).unwrap();
        e.send(&fb(k)).unwrap();
        while let Some(r) = c.recv_until(k * P + P / 2).unwrap() {
            to_c.push(r.mono_ns / P);
        }
        while let Some(r) = e.recv_until(k * P + P - 1).unwrap() {
            to_e.push(r.mono_ns / P);
        }
    }
    assert_eq!(to_e.len(), 30, "the controller was not silenced");
    let expected: Vec<u64> = (0..30).filter(|k| !(10..15).contains(k)).collect();
    assert_eq!(to_c, expected);
    let mut log = Vec::new();
    e.drain_log(|r| log.push(r.action));
    assert_eq!(log.first(), Some(&FaultAction::WindowBegin));
    assert_eq!(
        log.iter()
            .filter(|a| **a == FaultAction::Suppressed)
            .count(),
        5
    );
    assert_eq!(log.last(), Some(&FaultAction::WindowEnd));
}

#[test]
fn restart_is_down_then_asks_once_for_a_new_node() {
    let bus = SimBus::new(SimBusConfig::default());
    let list = ["restart:side=emulators@0.01+0.004"];
    let mut c = bus.port("c");
    let mut e = layer(bus.port("e"), Side::Emulators, &list, 1);
    let mut requests = Vec::new();
    let (mut to_c, mut to_e) = (0, 0);
    for k in 0..30 {
        e.sleep_until(k * P);
        c.send(&cmd(k)).unwrap();
        e.send(&fb(k)).unwrap();
        while e.recv_until(k * P + P / 2).unwrap().is_some() {
            to_e += 1;
        }
        while c.recv_until(k * P + P - 1).unwrap().is_some() {
            to_c += 1;
        }
        if e.take_restart_request() {
            requests.push(k);
        }
    }
    assert_eq!((to_c, to_e), (26, 26));
    assert_eq!(
        requests,
        vec![14],
        "one request, at the end of the down time"
    );
    assert!(!e.take_restart_request());
}

#[test]
fn mirrored_peer_faults_act_on_the_controller_port() {
    // Emulators hosted in the bus have no layer: the controller's applies theirs.
    let bus = SimBus::new(SimBusConfig::default());
    let list = specs(&[
        "silent:side=emulators@0.01+0.005",
        "drop:p=1,dir=tx,side=emulators@0.02+0.002",
    ]);
    let mut cfg = FaultLayerConfig::new(Side::Controller, 1, 0, P);
    cfg.mirror_peer = true;
    let mut c = FaultLayer::new(bus.port("c"), &list, cfg).unwrap();
    let mut e = bus.port("e");
    let mut got = Vec::new();
    for k in 0..30 {
        c.sleep_until(k * P);
        e.send(&fb(k)).unwrap();
        while let Some(r) = c.recv_until(k * P + P - 1).unwrap() {
            got.push(r.mono_ns / P);
        }
    }
    let expected: Vec<u64> = (0..30)
        .filter(|k| !(10..15).contains(k) && !(20..22).contains(k))
        .collect();
    assert_eq!(got, expected);
}

#[test]
fn emulated_bus_off_refuses_sends_for_the_window() {
    // FaultLayer::new (not on_sim): emulated, 128 × 11 bit times at 500 kbit/s = 2.816 ms.
    let bus = SimBus::new(SimBusConfig::default());
    let mut a = layer(bus.port("c"), Side::Controller, &["bus-off@0.01"], 1);
    let _b = bus.port("e");
    let mut refused = Vec::new();
    for k in 0..20 {
        a.sleep_until(k * P);
        if let Err(e) = a.send(&cmd(k)) {
            assert!(matches!(e, BusError::BusOff { .. }), "{e}");
            refused.push(k);
        }
    }
    assert_eq!(refused, vec![10, 11, 12]);
}

/// A transport that hands out frames it was given (kernel error frames here).
struct Scripted {
    t: u64,
    queue: std::collections::VecDeque<RxFrame>,
}

impl CanBus for Scripted {
    fn send(&mut self, _: &CanFrame) -> Result<(), BusError> {
        Ok(())
    }
    fn recv_until(&mut self, d: u64) -> Result<Option<RxFrame>, BusError> {
        self.t = self.t.max(d);
        Ok(self.queue.pop_front())
    }
    fn now_ns(&self) -> u64 {
        self.t
    }
    fn wall_ns(&self) -> u64 {
        self.t
    }
    fn sleep_until(&mut self, d: u64) {
        self.t = self.t.max(d);
    }
    fn describe(&self) -> String {
        "scripted".into()
    }
}

#[test]
fn kernel_error_frames_pass_and_are_recorded() {
    use drivers::fault::ErrorFrameSummary;
    // CAN_ERR_BUSOFF | CAN_ERR_CRTL (tx passive) | CAN_ERR_CNT, TEC 255, REC 3.
    let err = CanFrame::new_error(0x40 | 0x04 | 0x200, &[0, 0x20, 0, 0, 0, 0, 255, 3]);
    let s = ErrorFrameSummary::of(&err).unwrap();
    assert!(s.bus_off && s.error_passive);
    assert_eq!(s.counters, Some((255, 3)));
    assert!(s.to_string().contains("bus-off"), "{s}");
    assert!(ErrorFrameSummary::of(&cmd(0)).is_none());
    let rx = RxFrame {
        frame: err,
        mono_ns: 5,
        wall_ns: 5,
        source: TimestampSource::Kernel,
    };
    let inner = Scripted {
        t: 0,
        queue: [rx].into_iter().collect(),
    };
    let mut l = FaultLayer::new(
        inner,
        &specs(&["drop:p=1"]),
        FaultLayerConfig::new(Side::Controller, 0, 0, P),
    )
    .unwrap();
    let got = l.recv_until(10).unwrap().unwrap();
    assert!(
        got.frame.is_error(),
        "error frames are never dropped by frame faults"
    );
    let mut log = Vec::new();
    l.drain_log(|r| log.push(r));
    assert_eq!(log.len(), 1);
    assert_eq!(log[0].fault_index, EXTERNAL_FAULT_INDEX);
    assert!(matches!(
        log[0].action,
        FaultAction::KernelError {
            bus_off: true,
            tec: Some(255),
            rec: Some(3),
            ..
        }
    ));
}

#[test]
fn the_log_ring_counts_overflow() {
    let bus = SimBus::new(SimBusConfig::default());
    let mut a = layer(bus.port("c"), Side::Controller, &["drop:p=1"], 1);
    for _ in 0..(drivers::fault::LOG_CAPACITY + 10) {
        a.send(&cmd(0)).unwrap();
    }
    assert_eq!(a.log_overflow(), 10);
    let mut n = 0;
    a.drain_log(|_| n += 1);
    assert_eq!(n, drivers::fault::LOG_CAPACITY);
    assert_eq!(
        a.fault_stats(0).unwrap().injected,
        drivers::fault::LOG_CAPACITY as u64 + 10
    );
}

/// The host's start-up moved the run's t = 0 later (bench runner): a window
/// not yet begun moves with it, so `@START_S` stays START_S after the first
/// cycle. Without the move, `drop@0.005+0.005` on a layer whose t = 0 was
/// 10 ms early would lie entirely before the first cycle (nothing dropped).
#[test]
fn move_t0_moves_windows_not_yet_begun() {
    let run = |moved: bool| {
        let bus = SimBus::new(SimBusConfig::default());
        let mut a = FaultLayer::new(
            bus.port("controller"),
            &specs(&["drop:dir=rx@0.005+0.005"]),
            FaultLayerConfig::new(Side::Controller, 1, 0, P),
        )
        .unwrap();
        let mut b = bus.port("emulators");
        let t0 = 10 * P;
        if moved {
            a.move_t0(t0);
        }
        let mut got = Vec::new();
        for k in 0..20 {
            let t = t0 + k * P;
            a.sleep_until(t);
            b.send(&fb(k)).unwrap();
            while let Some(rx) = a.recv_until(t + P - 1).unwrap() {
                got.push(counter(&rx.frame));
            }
        }
        got
    };
    // Not moved: the window [5, 10) ms ended before the first cycle at 10 ms.
    assert_eq!(run(false).len(), 20);
    // Moved: dropped exactly cycles 5..10 after the new t = 0.
    let got = run(true);
    let want: Vec<u8> = (0..20u64)
        .filter(|k| !(5..10).contains(k))
        .map(|k| (k % 16) as u8)
        .collect();
    assert_eq!(got, want);
}
