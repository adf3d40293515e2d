//! Protocol-layer tests of the emulated CANopen drive, frame by frame.

use super::*;
use crate::robot::motor::MotorParams;
use canopen_rs::sdo::{SdoClient, SdoEvent};
use canopen_rs::{Address, DataType, NodeId, Value};
use drivers::canopen::cia402::State;
use drivers::{BusNode, CanFrame, Outbox, RxFrame, TimestampSource};

const ID: u32 = 5;

fn params() -> DriveParams {
    DriveParams {
        motor: MotorParams {
            tau_s: 0.02,
            rate_max_radps: 50.0,
            accel_max_radps2: 2000.0,
            counts_per_rev: 4096.0,
        },
        step_s: 0.001,
        position_gain_per_s: 60.0,
    }
}

struct Bench {
    dev: CanopenDevice<Cia402Drive>,
    t_ns: u64,
    out: Outbox,
    sdo: SdoClient,
}

impl Bench {
    fn new() -> Bench {
        let mut b = Bench {
            dev: drive_node("drive", ID, params()).unwrap(),
            t_ns: 0,
            out: Outbox::new(),
            sdo: SdoClient::new(NodeId::new(ID as u8).unwrap()),
        };
        b.dev.advance_to(0, &mut b.out);
        b
    }
    fn take(&mut self) -> Vec<CanFrame> {
        let v = self.out.frames().to_vec();
        self.out.clear();
        v
    }
    fn advance_ms(&mut self, ms: u64) {
        for _ in 0..ms {
            self.t_ns += 1_000_000;
            self.dev.advance_to(self.t_ns, &mut self.out);
        }
    }
    fn send(&mut self, id: u32, data: &[u8]) -> Vec<CanFrame> {
        let rx = RxFrame {
            frame: CanFrame::new(id, data).unwrap(),
            mono_ns: self.t_ns,
            wall_ns: self.t_ns,
            source: TimestampSource::Virtual,
        };
        self.dev.on_frame(&rx, &mut self.out);
        self.take()
    }
    fn nmt(&mut self, cs: u8) -> Vec<CanFrame> {
        self.send(0, &[cs, ID as u8])
    }
    fn sync(&mut self) -> Vec<CanFrame> {
        self.send(0x80, &[])
    }
    /// One SDO transaction: Ok(value) or Err(abort code).
    fn sdo(&mut self, mut req: [u8; 8]) -> Result<Option<Value>, u32> {
        for _ in 0..64 {
            let resp = self.send(0x600 + ID, &req);
            let r = resp
                .iter()
                .find(|f| f.id() == 0x580 + ID)
                .expect("SDO response");
            let mut p = [0u8; 8];
            p.copy_from_slice(r.data());
            match self.sdo.on_response(&p) {
                SdoEvent::Send(next) => req = next,
                SdoEvent::Complete(v) => return Ok(v),
                SdoEvent::Aborted(code) => return Err(code),
            }
        }
        panic!("SDO transaction did not end");
    }
    fn read(&mut self, i: u16, s: u8, t: DataType) -> Result<Option<Value>, u32> {
        let req = self.sdo.read(Address::new(i, s), t);
        self.sdo(req)
    }
    fn write(&mut self, i: u16, s: u8, v: Value) -> Result<Option<Value>, u32> {
        let req = self.sdo.write(Address::new(i, s), v);
        self.sdo(req)
    }
}

#[test]
fn boots_and_sends_heartbeats_at_the_0x1017_period() {
    let mut b = Bench::new();
    let boot = b.take();
    assert_eq!(boot.len(), 1);
    assert_eq!((boot[0].id(), boot[0].data()), (0x705, &[0u8][..]));
    b.advance_ms(1000);
    let hb: Vec<_> = b.take().into_iter().filter(|f| f.id() == 0x705).collect();
    assert_eq!(hb.len(), 10, "100 ms heartbeat over 1 s");
    assert!(hb.iter().all(|f| f.data() == [0x7F]), "pre-operational");
}

#[test]
fn nmt_transitions_and_reset_node() {
    let mut b = Bench::new();
    b.take();
    b.nmt(0x01);
    assert_eq!(b.dev.nmt_state(), canopen_rs::nmt::NmtState::Operational);
    b.nmt(0x02);
    assert_eq!(b.dev.nmt_state(), canopen_rs::NmtState::Stopped);
    // Stopped: SDO is not served.
    assert!(b.send(0x605, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]).is_empty());
    b.nmt(0x80);
    assert_eq!(b.dev.nmt_state(), canopen_rs::NmtState::PreOperational);
    b.write(0x1017, 0, Value::Unsigned16(250)).unwrap();
    b.write(0x6065, 0, Value::Unsigned32(7)).unwrap();
    // Reset communication restores 0x1000..0x1FFF only; reset node everything.
    let boot = b.nmt(0x82);
    assert_eq!(
        boot.iter()
            .filter(|f| f.id() == 0x705 && f.data() == [0])
            .count(),
        1
    );
    assert_eq!(
        b.read(0x1017, 0, DataType::Unsigned16),
        Ok(Some(Value::Unsigned16(100)))
    );
    assert_eq!(
        b.read(0x6065, 0, DataType::Unsigned32),
        Ok(Some(Value::Unsigned32(7)))
    );
    b.nmt(0x81);
    assert_eq!(
        b.read(0x6065, 0, DataType::Unsigned32),
        Ok(Some(Value::Unsigned32(4096)))
    );
    // Commands to another node are ignored.
    b.send(0, &[0x01, 9]);
    assert_eq!(b.dev.nmt_state(), canopen_rs::NmtState::PreOperational);
}

#[test]
fn sdo_expedited_segmented_and_aborts() {
    let mut b = Bench::new();
    assert_eq!(
        b.read(0x1000, 0, DataType::Unsigned32),
        Ok(Some(Value::Unsigned32(0x0002_0192)))
    );
    // 14 bytes: a segmented upload.
    match b.read(0x1008, 0, DataType::VisibleString) {
        Ok(Some(Value::VisibleString(s))) => assert_eq!(s.as_str(), Some("hilbench drive")),
        other => panic!("{other:?}"),
    }
    assert_eq!(b.read(0x1234, 0, DataType::Unsigned8), Err(0x0602_0000));
    assert_eq!(b.write(0x1000, 0, Value::Unsigned32(1)), Err(0x0601_0002));
    assert_eq!(
        drivers::canopen::abort_name(0x0601_0002),
        Some("Attempt to write a read only object")
    );
}

#[test]
fn tpdo_remapped_in_preop_and_mapping_checks() {
    let mut b = Bench::new();
    // Too long: 0x1A00 already holds 16 + 32 bits; add 32 + 16 → 96 bits.
    b.write(0x1A00, 0, Value::Unsigned8(0)).unwrap();
    b.write(0x1A00, 3, Value::Unsigned32(0x606C_0020)).unwrap();
    b.write(0x1A00, 4, Value::Unsigned32(0x6077_0010)).unwrap();
    assert_eq!(b.write(0x1A00, 0, Value::Unsigned8(4)), Err(0x0604_0042));
    // Not mappable, and absent.
    assert_eq!(
        b.write(0x1A00, 1, Value::Unsigned32(0x1018_0120)),
        Err(0x0604_0041)
    );
    assert_eq!(
        b.write(0x1A00, 1, Value::Unsigned32(0x2222_0020)),
        Err(0x0602_0000)
    );
    // Remap TPDO1 to the velocity actual value alone.
    b.write(0x1A00, 1, Value::Unsigned32(0x606C_0020)).unwrap();
    b.write(0x1A00, 0, Value::Unsigned8(1)).unwrap();
    b.nmt(0x01);
    // Operational: configuration is refused.
    assert_eq!(b.write(0x1A00, 0, Value::Unsigned8(0)), Err(0x0800_0022));
    b.advance_ms(5);
    let frames = b.sync();
    let t1 = frames.iter().find(|f| f.id() == 0x185).expect("TPDO1");
    assert_eq!(t1.len(), 4);
}

/// Power up over SDO (as BaseNode402 does without PDOs), then CSV over RPDO1.
#[test]
fn cia402_power_up_and_csv_target_followed_on_sync() {
    let mut b = Bench::new();
    b.nmt(0x01);
    for cw in [0x06u16, 0x07, 0x0F] {
        b.write(0x6040, 0, Value::Unsigned16(cw)).unwrap();
        b.advance_ms(2);
    }
    assert_eq!(b.dev.app().state(), State::OperationEnabled);
    // RPDO1: controlword + target velocity 10 rad/s; applied on the next SYNC only.
    let mut d = [0u8; 6];
    d[..2].copy_from_slice(&0x0Fu16.to_le_bytes());
    d[2..].copy_from_slice(&10_000i32.to_le_bytes());
    b.send(0x205, &d);
    b.advance_ms(50);
    assert!(
        b.dev.app().rate_radps().abs() < 1e-9,
        "RPDO applied before SYNC"
    );
    let mut last_v = 0;
    for _ in 0..200 {
        b.advance_ms(1);
        for f in b.sync() {
            if f.id() == 0x285 {
                last_v = i32::from_le_bytes([f.data()[0], f.data()[1], f.data()[2], f.data()[3]]);
            }
        }
    }
    // 0.2 s is 10 τ: within 0.1 % of 10 rad/s.
    assert!(
        (last_v - 10_000).abs() < 10,
        "velocity actual {last_v} mrad/s"
    );
    assert_eq!(b.dev.stats().rpdos, 1);
}

#[test]
fn csp_following_error_faults_with_emcy_and_fault_reset_clears() {
    let mut b = Bench::new();
    b.nmt(0x01);
    b.write(0x6060, 0, Value::Integer8(8)).unwrap();
    for cw in [0x06u16, 0x07, 0x0F] {
        b.write(0x6040, 0, Value::Unsigned16(cw)).unwrap();
        b.advance_ms(2);
    }
    // A small step is followed ...
    b.write(0x607A, 0, Value::Integer32(400)).unwrap();
    b.advance_ms(300);
    let pos = b.read(0x6064, 0, DataType::Integer32);
    assert!(
        matches!(pos, Ok(Some(Value::Integer32(p))) if (p - 400).abs() <= 2),
        "{pos:?}"
    );
    b.take();
    // ... a jump of 100 revolutions is not: following error → EMCY 0x8611, fault.
    // The fault reaction decelerates at 0x6085 (200 rad/s²) from at most 50 rad/s.
    b.write(0x607A, 0, Value::Integer32(409_600)).unwrap();
    b.advance_ms(600);
    let emcy: Vec<_> = b.take().into_iter().filter(|f| f.id() == 0x085).collect();
    assert_eq!(emcy.len(), 1, "{emcy:?}");
    assert_eq!(&emcy[0].data()[..2], &0x8611u16.to_le_bytes());
    assert_eq!(b.dev.app().state(), State::Fault);
    assert_eq!(
        b.read(0x603F, 0, DataType::Unsigned16),
        Ok(Some(Value::Unsigned16(0x8611)))
    );
    b.write(0x607A, 0, Value::Integer32(400)).unwrap();
    b.write(0x6040, 0, Value::Unsigned16(0x80)).unwrap();
    b.advance_ms(2);
    assert_eq!(b.dev.app().state(), State::SwitchOnDisabled);
    let reset: Vec<_> = b.take().into_iter().filter(|f| f.id() == 0x085).collect();
    assert_eq!(reset.len(), 1);
    assert_eq!(&reset[0].data()[..3], &[0, 0, 0], "error reset EMCY");
}

#[test]
fn quick_stop_brings_the_motor_to_rest() {
    let mut b = Bench::new();
    b.nmt(0x01);
    for cw in [0x06u16, 0x07, 0x0F] {
        b.write(0x6040, 0, Value::Unsigned16(cw)).unwrap();
        b.advance_ms(2);
    }
    b.write(0x60FF, 0, Value::Integer32(20_000)).unwrap();
    b.advance_ms(200);
    assert!(b.dev.app().rate_radps() > 19.0);
    b.write(0x6040, 0, Value::Unsigned16(0x02)).unwrap();
    b.advance_ms(2);
    assert_eq!(b.dev.app().state(), State::QuickStopActive);
    // 200 rad/s² deceleration: 20 rad/s to rest in 0.1 s, plus the motor lag.
    b.advance_ms(300);
    assert_eq!(b.dev.app().state(), State::SwitchOnDisabled);
    assert!(b.dev.app().rate_radps().abs() < 1e-2);
}

#[test]
fn node_id_out_of_range_is_refused() {
    for id in [0u32, 128, 300] {
        let e = drive_node("x", id, params()).err().map(|e| e.to_string());
        assert!(
            e.as_deref()
                .map(|m| m.contains("out of range"))
                .unwrap_or(false),
            "{e:?}"
        );
    }
}

/// The bench-side CiA 402 driver against the emulated drive, cycle by cycle:
/// power-up over PDOs to operation enabled, the rate command followed, quick
/// stop when disabled, and a lost heartbeat counted as stale.
#[test]
fn bench_side_driver_powers_up_follows_and_quick_stops() {
    use drivers::canopen::drive_driver::{Cia402VelocityDriver, MotorRole};
    use drivers::devices::DeviceDriver;
    let mut b = Bench::new();
    b.nmt(0x01);
    let mut drv = Cia402VelocityDriver::new("drive", MotorRole::DriveWheel, ID, 250).unwrap();
    assert_eq!(drv.state_names()[1], "wheel_rate_radps");
    let mut state = [0.0; 4];
    let cycle =
        |b: &mut Bench, drv: &mut Cia402VelocityDriver, cmd: [f64; 2], state: &mut [f64; 4]| {
            drv.begin_cycle();
            for f in b.sync() {
                if drv.rx_ids().contains(&f.id()) {
                    let rx = RxFrame {
                        frame: f,
                        mono_ns: b.t_ns,
                        wall_ns: b.t_ns,
                        source: TimestampSource::Virtual,
                    };
                    drv.on_frame(&rx, state).unwrap();
                }
            }
            let h = drv.end_rx();
            let mut out = Outbox::new();
            drv.encode_commands(&cmd, &mut out);
            for f in out.frames() {
                b.send(f.id(), f.data());
            }
            b.advance_ms(1);
            h
        };
    for _ in 0..10 {
        cycle(&mut b, &mut drv, [8.0, 1.0], &mut state);
    }
    assert_eq!(drv.drive_state(), Some(State::OperationEnabled));
    for _ in 0..300 {
        cycle(&mut b, &mut drv, [8.0, 1.0], &mut state);
    }
    assert!((state[1] - 8.0).abs() < 0.01, "wheel rate {}", state[1]);
    assert_eq!(state[2], 0.0, "not in the safe state");
    // Disabled: quick stop to rest, then switch on disabled.
    for _ in 0..300 {
        cycle(&mut b, &mut drv, [8.0, 0.0], &mut state);
    }
    assert!(state[1].abs() < 0.01 && state[2] == 1.0, "{state:?}");
    // The drive stops its heartbeat (0x1017 = 0, after the one already due
    // within 100 ms): stale from 250 ms after the last one.
    b.write(0x1017, 0, Value::Unsigned16(0)).unwrap();
    let mut stale = 0;
    for _ in 0..500 {
        stale = cycle(&mut b, &mut drv, [0.0, 0.0], &mut state).stale_cycles;
    }
    assert!(stale > 100, "stale cycles {stale}");
}

/// Bad input from the bus: 20,000 random frames on random COB-IDs (SDO, NMT,
/// PDO, SYNC, RTR, every length) neither panic nor stop the device, which
/// still answers SDO afterwards.
#[test]
fn random_frames_do_not_break_the_device() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let mut b = Bench::new();
    for k in 0..20_000u64 {
        let id = match k % 4 {
            0 => 0x605,
            1 => rng.gen_range(0..=0x7FF),
            2 => [0x000, 0x080, 0x205, 0x305, 0x705][rng.gen_range(0..5)],
            _ => rng.gen_range(0x180..0x400),
        };
        let len = rng.gen_range(0..=8);
        let mut d = [0u8; 8];
        rng.fill(&mut d[..]);
        // Keep the node ID: NMT resets come back with a boot-up.
        let f = if k % 97 == 0 {
            CanFrame::new_remote(0x705, 1).unwrap()
        } else {
            CanFrame::new(id, &d[..len]).unwrap()
        };
        let rx = RxFrame {
            frame: f,
            mono_ns: b.t_ns,
            wall_ns: b.t_ns,
            source: TimestampSource::Virtual,
        };
        b.dev.on_frame(&rx, &mut b.out);
        b.out.clear();
        if k % 10 == 0 {
            b.advance_ms(1);
        }
    }
    b.nmt(0x81);
    b.sdo = SdoClient::new(NodeId::new(ID as u8).unwrap());
    assert_eq!(
        b.read(0x1000, 0, DataType::Unsigned32),
        Ok(Some(Value::Unsigned32(0x0002_0192)))
    );
}

/// The fin servo as a CSP drive: the bench-side driver powers it up, sets
/// mode 8 over RPDO2 and the angle command is followed.
#[test]
fn fin_driver_in_csp_follows_the_angle_command() {
    use drivers::canopen::drive_driver::Cia402FinDriver;
    use drivers::devices::DeviceDriver;
    let mut b = Bench::new();
    b.nmt(0x01);
    let mut drv = Cia402FinDriver::new("fin", ID, 4096.0, 300).unwrap();
    assert_eq!(drv.state_names()[0], "fin_angle_rad");
    let mut state = [0.0; 6];
    for k in 0..400 {
        drv.begin_cycle();
        for f in b.sync() {
            if drv.rx_ids().contains(&f.id()) {
                let rx = RxFrame {
                    frame: f,
                    mono_ns: b.t_ns,
                    wall_ns: b.t_ns,
                    source: TimestampSource::Virtual,
                };
                drv.on_frame(&rx, &mut state).unwrap();
            }
        }
        drv.end_rx();
        let mut out = Outbox::new();
        let cmd = if k < 50 { 0.0 } else { 0.2 };
        drv.encode_commands(&[cmd, 1.0], &mut out);
        for f in out.frames() {
            b.send(f.id(), f.data());
        }
        b.advance_ms(1);
    }
    assert_eq!(drv.drive_state(), Some(State::OperationEnabled));
    assert_eq!(
        b.read(0x6061, 0, DataType::Integer8),
        Ok(Some(Value::Integer8(8)))
    );
    // Within one encoder count (2π/4096 rad) of 0.2 rad.
    assert!((state[0] - 0.2).abs() < 2.0e-3, "fin angle {}", state[0]);
    assert_eq!(state[3], 0.2, "echo");
}

/// An emulated drive shared with the test while a simulated bus hosts it;
/// logs the SDO requests it receives (index, sub, first data byte).
struct Shared {
    dev: SharedDrive,
    sdo_log: SdoLog,
}

impl BusNode for Shared {
    fn name(&self) -> &str {
        "shared drive"
    }
    fn advance_to(&mut self, t_ns: u64, out: &mut Outbox) {
        if let Ok(mut d) = self.dev.lock() {
            d.advance_to(t_ns, out);
        }
    }
    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        let f = &rx.frame;
        if let Ok(mut d) = self.dev.lock() {
            if f.id() == 0x600 + u32::from(d.node_id()) && f.len() == 8 {
                let b = f.data();
                let v = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
                if let Ok(mut log) = self.sdo_log.lock() {
                    log.push((u16::from_le_bytes([b[1], b[2]]), b[3], b[0], v));
                }
            }
            d.on_frame(rx, out);
        }
    }
    fn max_step_ns(&self) -> u64 {
        1_000_000
    }
}

type SharedDrive = std::sync::Arc<std::sync::Mutex<CanopenDevice<Cia402Drive>>>;
type SdoLog = std::sync::Arc<std::sync::Mutex<Vec<(u16, u8, u8, u32)>>>;

/// A simulated bus (1 Mbit/s, virtual time) hosting drive `node`.
fn sim_with_drive(node: u32) -> (drivers::transport::sim::SimBus, SharedDrive, SdoLog) {
    use drivers::transport::sim::{SimBus, SimBusConfig};
    let mut cfg = SimBusConfig::default();
    cfg.timing.bitrate_bps = 1_000_000;
    let sim = SimBus::new(cfg);
    let dev = std::sync::Arc::new(std::sync::Mutex::new(
        drive_node("drive", node, params()).unwrap(),
    ));
    let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    sim.attach(Box::new(Shared {
        dev: dev.clone(),
        sdo_log: log.clone(),
    }));
    (sim, dev, log)
}

fn drive_eds() -> drivers::canopen::Eds {
    drivers::canopen::Eds::parse(DRIVE_EDS, "eds/hilbench-drive.eds").unwrap()
}

/// The driver lifecycle's `start` does the NMT start-up over the bus (reset
/// communication, boot-up, the four PDOs written over SDO in pre-operational
/// with the CiA 301 disable / map / enable sequence, mode 9, NMT start,
/// power-up to operation enabled over SDO), the cycle then follows a rate,
/// and `stop` quick-stops it: the emulated drive itself ends in switch on
/// disabled at rest.
#[test]
fn lifecycle_start_configures_and_stop_quick_stops_the_drive() {
    use drivers::canopen::drive_driver::{Cia402VelocityDriver, MotorRole};
    use drivers::canopen::startup::StartupConfig;
    use drivers::devices::DeviceDriver;
    use drivers::CanBus;
    let (sim, dev, log) = sim_with_drive(ID);
    let mut bus = sim.port("master");
    let mut drv = Cia402VelocityDriver::new("drive", MotorRole::DriveWheel, ID, 300)
        .unwrap()
        .with_startup(drive_eds(), StartupConfig::default());
    drv.start(&mut bus).expect("start-up");
    let t_started_ms = bus.now_ns() as f64 * 1e-6;
    {
        let d = dev.lock().unwrap();
        assert_eq!(d.nmt_state(), canopen_rs::nmt::NmtState::Operational);
        assert_eq!(d.app().state(), State::OperationEnabled);
        assert_eq!(
            d.stats().boots,
            2,
            "power-on boot-up and the one after reset comm"
        );
    }
    assert_eq!(
        drv.start_report().and_then(|r| r.state),
        Some(State::OperationEnabled)
    );
    let log_v = log.lock().unwrap().clone();
    // Downloads (command 0x2F/0x2B/0x23) to every PDO parameter, and the mode.
    for idx in [
        0x1400, 0x1401, 0x1800, 0x1801, 0x1600, 0x1601, 0x1A00, 0x1A01,
    ] {
        assert!(
            log_v
                .iter()
                .any(|(i, _, c, _)| *i == idx && c & 0xE0 == 0x20),
            "no SDO download to {idx:04X}: {log_v:?}"
        );
    }
    // The COB-ID is disabled (bit 31) before the mapping changes, enabled after.
    let cob: Vec<u32> = log_v
        .iter()
        .filter(|(i, s, _, _)| *i == 0x1800 && *s == 1)
        .map(|e| e.3)
        .collect();
    assert_eq!(cob, vec![0x8000_0185, 0x185]);
    assert!(log_v.iter().any(|e| e.0 == 0x6060 && e.3 & 0xFF == 9));
    assert!(log_v.iter().any(|e| e.0 == 0x6040 && e.3 == 0x0F));

    // The cycle: SYNC + RPDO1 (enable, 8 rad/s) each ms, TPDOs into the slots.
    let mut state = [0.0; 4];
    let mut out = Outbox::new();
    for k in 0..400u64 {
        let t = bus.now_ns();
        bus.send(&CanFrame::new(0x80, &[]).unwrap()).unwrap();
        drv.begin_cycle();
        while let Ok(Some(rx)) = bus.recv_until(t + 500_000) {
            if drv.rx_ids().contains(&rx.frame.id()) {
                drv.on_frame(&rx, &mut state).unwrap();
            }
        }
        drv.end_rx();
        drv.encode_commands(&[8.0, 1.0], &mut out);
        for f in out.frames() {
            bus.send(f).unwrap();
        }
        out.clear();
        bus.sleep_until(t + 1_000_000);
        if k == 0 {
            assert_eq!(drv.drive_state(), Some(State::OperationEnabled));
        }
    }
    assert!((state[1] - 8.0).abs() < 0.01, "wheel rate {}", state[1]);
    drv.stop(&mut bus).expect("quick stop");
    let d = dev.lock().unwrap();
    let r = drv.stop_report().unwrap();
    eprintln!(
        "start-up took {t_started_ms:.1} ms of bus time; after stop: {:?}, {} mrad/s; emulated drive {:?} at {:.2e} rad/s",
        r.state,
        r.velocity_mradps,
        d.app().state(),
        d.app().rate_radps()
    );
    assert_eq!(d.app().state(), State::SwitchOnDisabled);
    assert!(d.app().rate_radps().abs() < 1.0e-3);
    assert_eq!(r.state, Some(State::SwitchOnDisabled));
    assert!(r.velocity_mradps.abs() <= 1);
    // The quick-stop controlword went out over SDO.
    assert!(log
        .lock()
        .unwrap()
        .iter()
        .any(|e| e.0 == 0x6040 && e.3 == 0x02));
}

/// A node that never boots: the lifecycle start names it, does not panic,
/// and the drive started before it is quick-stopped again (left safe).
#[test]
fn node_that_never_boots_is_named_and_the_others_are_left_safe() {
    use drivers::canopen::drive_driver::{Cia402VelocityDriver, MotorRole};
    use drivers::canopen::startup::StartupConfig;
    use drivers::devices::{start_all, DeviceDriver};
    let (sim, dev, log) = sim_with_drive(ID);
    let mut bus = sim.port("master");
    let cfg = StartupConfig {
        boot_timeout_ms: 200,
        ..StartupConfig::default()
    };
    let mut drivers: Vec<Box<dyn DeviceDriver>> = vec![
        Box::new(
            Cia402VelocityDriver::new("drive", MotorRole::DriveWheel, ID, 300)
                .unwrap()
                .with_startup(drive_eds(), cfg),
        ),
        Box::new(
            Cia402VelocityDriver::new("steer", MotorRole::Steering, 9, 300)
                .unwrap()
                .with_startup(drive_eds(), cfg),
        ),
    ];
    let e = start_all(&mut drivers, &mut bus).unwrap_err();
    assert_eq!(e.device, "steer");
    assert!(
        e.to_string()
            .contains("no boot-up from node(s) [9] within 200 ms"),
        "{e}"
    );
    // Node 5 was brought to operation enabled, then quick-stopped.
    let l = log.lock().unwrap();
    assert!(l.iter().any(|e| e.0 == 0x6040 && e.3 == 0x0F));
    assert!(l.iter().any(|e| e.0 == 0x6040 && e.3 == 0x02));
    let d = dev.lock().unwrap();
    assert_eq!(d.app().state(), State::SwitchOnDisabled);
}

/// Bad input at start-up: a PDO layout longer than 8 bytes, or onto an
/// object the EDS does not let be mapped, is refused before anything is
/// sent, naming the EDS file, the PDO and the object.
#[test]
fn start_up_layout_checks_refuse_long_or_unmappable_mappings() {
    use drivers::canopen::startup::{check_layout, PdoSpec, DRIVE_PDOS};
    let eds = drive_eds();
    assert_eq!(check_layout(&eds, DRIVE_PDOS), Ok(()));
    let long = [PdoSpec {
        name: "TPDO2",
        comm: 0x1801,
        map: 0x1A01,
        entries: &[(0x606C, 0, 32), (0x6064, 0, 32), (0x6041, 0, 16)],
    }];
    let e = check_layout(&eds, &long).unwrap_err();
    assert!(
        e.contains("TPDO2 maps 80 bits, more than the 8 bytes"),
        "{e}"
    );
    let unmappable = [PdoSpec {
        name: "TPDO1",
        comm: 0x1800,
        map: 0x1A00,
        entries: &[(0x1017, 0, 16)],
    }];
    let e = check_layout(&eds, &unmappable).unwrap_err();
    assert!(
        e.contains("eds/hilbench-drive.eds: TPDO1 maps object 1017sub0")
            && e.contains("PDOMapping=0"),
        "{e}"
    );
    let absent = [PdoSpec {
        name: "RPDO1",
        comm: 0x1400,
        map: 0x1600,
        entries: &[(0x2345, 0, 8)],
    }];
    assert!(check_layout(&eds, &absent)
        .unwrap_err()
        .contains("2345sub0, which the EDS lacks"));
}
