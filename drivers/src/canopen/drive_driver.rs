//! The bench side of a CiA 402 drive: PDO contents mapped to the SAME state
//! and command slots as the private-DBC drivers, so the controllers do not
//! change — the robot's motors in cyclic synchronous velocity
//! ([`Cia402VelocityDriver`], slots of [`crate::devices::RobotDriveDriver`]
//! and [`crate::devices::RobotSteerDriver`]) and the fin servo in cyclic
//! synchronous position ([`Cia402FinDriver`], slots of
//! [`crate::devices::FinServoDriver`]).
//!
//! PDO layout (the EDS defaults, `eds/hilbench-drive.eds`): TPDO1 =
//! statusword + position actual (counts), TPDO2 = velocity actual (mrad/s) +
//! torque actual + modes display; RPDO1 = controlword + target velocity
//! (mrad/s), RPDO2 = target position + mode. With a start-up configuration
//! ([`Cia402VelocityDriver::with_startup`]) the driver's lifecycle `start`
//! (before the first cycle) does the NMT start-up of its node
//! ([`super::startup::start_drive`]: reset communication, boot-up wait, the
//! PDOs above written over SDO from the EDS, mode, NMT start, power-up to
//! operation enabled) and `stop` (after the last cycle) the quick stop,
//! confirmed over SDO ([`super::startup::quick_stop_drive`]). In the cycle a
//! drive that left operation enabled (fault reset, re-enable) is brought back
//! one CiA 402 transition per SYNC ([`power_up_step`]); disabling, a missing
//! or non-finite command, or the safe commands send quick stop. A heartbeat
//! older than the consumer time counts the cycle as stale (the runner's
//! stale-data rule then puts the bench in its safe state).

use super::cia402::{power_up_step, Command, State, SW_INTERNAL_LIMIT};
use super::eds::Eds;
use super::startup::{quick_stop_drive, start_drive, DriveReport, StartupConfig};
use super::{HEARTBEAT_BASE, SDO_RX_BASE};
use crate::bus::CanBus;
use crate::devices::{DeviceDriver, DriverHealth, LifecycleError, RxOutcome};
use crate::frame::{CanFrame, RxFrame};
use crate::node::Outbox;
use crate::protocol::ProtocolError;

/// Which of the robot's motors the drive is: picks the slot names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorRole {
    /// The drive wheel: `wheel_counts`, `wheel_rate_radps`, … / `wheel_rate_cmd_radps`, `drive_enable`.
    DriveWheel,
    /// The steering motor: `steer_counts`, … / `steer_rate_cmd_radps`, `steer_enable`.
    Steering,
}

const DRIVE_STATE: &[&str] = &[
    "wheel_counts",
    "wheel_rate_radps",
    "drive_safe_state",
    "drive_at_limit",
];
const DRIVE_CMD: &[&str] = &["wheel_rate_cmd_radps", "drive_enable"];
const STEER_STATE: &[&str] = &[
    "steer_counts",
    "steer_rate_radps",
    "steer_safe_state",
    "steer_at_limit",
];
const STEER_CMD: &[&str] = &["steer_rate_cmd_radps", "steer_enable"];

/// What a drive's TPDOs said, decoded.
enum Tpdo {
    /// TPDO1: position actual, counts.
    Position(i32),
    /// TPDO2: velocity actual, mrad/s.
    Velocity(i32),
    /// Heartbeat or EMCY: nothing for the slots.
    Other,
}

/// The CiA 402 link both drivers share: statusword, heartbeat consumer,
/// freshness, and the controlword of the power-up / quick-stop sequence.
#[derive(Debug)]
struct Link {
    node_id: u8,
    /// TPDO1, TPDO2, heartbeat and EMCY of the node.
    rx_ids: [u32; 4],
    state: Option<State>,
    statusword: u16,
    last_cw: u16,
    got_tpdo1: bool,
    got_tpdo2: bool,
    health: DriverHealth,
    heartbeat_timeout_ns: u64,
    last_heartbeat_ns: Option<u64>,
    now_ns: u64,
    startup: Option<(Eds, StartupConfig)>,
    started: Option<DriveReport>,
    stopped: Option<DriveReport>,
}

impl Link {
    fn new(node_id: u32, heartbeat_timeout_ms: u64) -> Result<Self, String> {
        let id = super::check_node_id(node_id)?;
        let n = u32::from(id);
        let rx_ids = [0x180 + n, 0x280 + n, HEARTBEAT_BASE + n, 0x80 + n];
        Ok(Link {
            node_id: id,
            rx_ids,
            state: None,
            statusword: 0,
            last_cw: 0,
            got_tpdo1: false,
            got_tpdo2: false,
            health: DriverHealth::default(),
            heartbeat_timeout_ns: heartbeat_timeout_ms * 1_000_000,
            last_heartbeat_ns: None,
            now_ns: 0,
            startup: None,
            started: None,
            stopped: None,
        })
    }

    /// Lifecycle start: the NMT start-up and power-up of the node.
    fn start(&mut self, name: &str, bus: &mut dyn CanBus) -> Result<(), LifecycleError> {
        let Some((eds, cfg)) = &self.startup else {
            return Ok(());
        };
        let r = start_drive(bus, eds, self.node_id, cfg).map_err(|reason| LifecycleError {
            device: name.to_string(),
            reason,
        })?;
        self.statusword = r.statusword;
        self.state = r.state;
        self.last_cw = Command::SwitchOnEnable.controlword();
        self.last_heartbeat_ns = None;
        self.now_ns = bus.now_ns();
        self.started = Some(r);
        Ok(())
    }

    /// Lifecycle stop: quick stop, confirmed at rest.
    fn stop(&mut self, name: &str, bus: &mut dyn CanBus) -> Result<(), LifecycleError> {
        let Some((_, cfg)) = &self.startup else {
            return Ok(());
        };
        let r = quick_stop_drive(bus, self.node_id, cfg).map_err(|reason| LifecycleError {
            device: name.to_string(),
            reason,
        })?;
        self.statusword = r.statusword;
        self.state = r.state;
        self.stopped = Some(r);
        Ok(())
    }

    fn begin_cycle(&mut self) {
        self.got_tpdo1 = false;
        self.got_tpdo2 = false;
    }

    fn on_frame(&mut self, rx: &RxFrame) -> Result<Tpdo, ProtocolError> {
        let f = &rx.frame;
        let n = u32::from(self.node_id);
        self.now_ns = self.now_ns.max(rx.mono_ns);
        let d = f.data();
        let wrong = |expected: usize| ProtocolError::WrongLength {
            id: f.id(),
            name: "CiA 402 TPDO",
            expected,
            got: d.len(),
        };
        if f.is_remote() || f.is_error() {
            self.health.length_errors += 1;
            return Err(ProtocolError::NotData {
                id: f.id(),
                name: "CiA 402 TPDO",
            });
        }
        match f.id() {
            id if id == 0x180 + n => {
                let (Some(sw), Some(pos)) = (d.get(0..2), le_i32(d, 2)) else {
                    self.health.length_errors += 1;
                    return Err(wrong(6));
                };
                self.statusword = u16::from_le_bytes([sw[0], sw[1]]);
                self.state = State::from_statusword(self.statusword);
                self.got_tpdo1 = true;
                Ok(Tpdo::Position(pos))
            }
            id if id == 0x280 + n => {
                let Some(v) = le_i32(d, 0) else {
                    self.health.length_errors += 1;
                    return Err(wrong(4));
                };
                self.got_tpdo2 = true;
                Ok(Tpdo::Velocity(v))
            }
            id if id == HEARTBEAT_BASE + n => {
                self.last_heartbeat_ns = Some(rx.mono_ns);
                Ok(Tpdo::Other)
            }
            // EMCY: the fault shows in the statusword.
            _ => Ok(Tpdo::Other),
        }
    }

    fn safe(&self) -> bool {
        self.state != Some(State::OperationEnabled)
    }

    fn at_limit(&self) -> bool {
        self.statusword & SW_INTERNAL_LIMIT != 0
    }

    fn end_rx(&mut self) -> DriverHealth {
        let heartbeat_ok = match (self.heartbeat_timeout_ns, self.last_heartbeat_ns) {
            (0, _) => true,
            (_, None) => true, // not heard yet: the start-up waited for the boot-up
            (t, Some(last)) => self.now_ns.saturating_sub(last) <= t,
        };
        let fresh = self.got_tpdo1 && self.got_tpdo2 && heartbeat_ok;
        self.health.fresh = fresh;
        self.health.stale_cycles = if fresh {
            0
        } else {
            self.health.stale_cycles.saturating_add(1)
        };
        self.health
    }

    /// This cycle's controlword: one power-up step while enabled, quick stop
    /// (then shutdown) while disabled.
    fn controlword(&mut self, enable: bool) -> u16 {
        self.last_cw = self.controlword_inner(enable);
        self.last_cw
    }

    fn controlword_inner(&self, enable: bool) -> u16 {
        match (enable, self.state) {
            (true, Some(s)) => {
                power_up_step(s, self.last_cw).unwrap_or(Command::SwitchOnEnable.controlword())
            }
            (true, None) => Command::Shutdown.controlword(),
            (false, Some(State::OperationEnabled | State::QuickStopActive)) => {
                Command::QuickStop.controlword()
            }
            (false, _) => Command::Shutdown.controlword(),
        }
    }

    fn push(&self, out: &mut Outbox, base: u32, data: &[u8]) {
        if let Ok(f) = CanFrame::new(base + u32::from(self.node_id), data) {
            out.push(f);
        }
    }
}

fn put(state: &mut [f64], i: usize, v: f64) {
    if let Some(s) = state.get_mut(i) {
        *s = v;
    }
}

fn flag(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

fn le_i32(d: &[u8], at: usize) -> Option<i32> {
    d.get(at..at + 4)
        .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn saturate_i32(x: f64) -> i32 {
    x.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// What one cycle's commands ask of a drive, in PDO units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cia402Targets {
    /// Follow the targets (power up one step per SYNC); false: quick stop.
    pub enable: bool,
    /// RPDO1's target velocity, mrad/s.
    pub velocity_mradps: i32,
    /// RPDO2's target position, counts (with mode 8); `None`: no RPDO2 this cycle.
    pub position_counts: Option<i32>,
}

/// A drive's mode of operation as the controller sees it: which slots, what
/// TPDO1's position means in them, and the targets from the command slots.
/// The CiA 402 link itself (statusword, heartbeat, power-up, start-up and
/// quick stop) is [`Cia402Driver`]'s, the same for every mode.
pub trait Cia402Mode: Send + std::fmt::Debug {
    /// State slots (those of the private-DBC driver the mode stands in for).
    fn state_names(&self) -> &'static [&'static str];
    /// Command slots (idem).
    fn command_names(&self) -> &'static [&'static str];
    /// TPDO1 arrived: position actual `counts`, the drive `safe` (not in
    /// operation enabled) and `at_limit` (internal limit active). Velocity
    /// actual (TPDO2) always goes to slot 1 in rad/s.
    fn put_position(&self, counts: i32, safe: bool, at_limit: bool, state: &mut [f64]);
    /// This cycle's targets from the command slots; a missing or non-finite
    /// command, or enable off, gives `enable: false`.
    fn targets(&mut self, commands: &[f64]) -> Cia402Targets;
}

/// A CiA 402 drive as a [`DeviceDriver`], in the mode `M`.
#[derive(Debug)]
pub struct Cia402Driver<M: Cia402Mode> {
    name: String,
    link: Link,
    mode: M,
}

impl<M: Cia402Mode> Cia402Driver<M> {
    fn with_mode(
        name: impl Into<String>,
        node_id: u32,
        heartbeat_timeout_ms: u64,
        mode: M,
    ) -> Result<Self, String> {
        Ok(Cia402Driver {
            name: name.into(),
            link: Link::new(node_id, heartbeat_timeout_ms)?,
            mode,
        })
    }

    /// The drive's state as its last statusword said.
    pub fn drive_state(&self) -> Option<State> {
        self.link.state
    }

    /// Start up over the bus in the lifecycle `start` (NMT reset
    /// communication, boot-up, PDOs from `eds` over SDO, mode, NMT start,
    /// power-up) and quick stop in `stop`; without it the driver expects a
    /// drive already started and configured as the EDS defaults say.
    pub fn with_startup(mut self, eds: Eds, cfg: StartupConfig) -> Self {
        self.link.startup = Some((eds, cfg));
        self
    }

    /// What the drive reported at the end of the lifecycle start (operation enabled).
    pub fn start_report(&self) -> Option<DriveReport> {
        self.link.started
    }

    /// What the drive reported at the end of the lifecycle stop (at rest).
    pub fn stop_report(&self) -> Option<DriveReport> {
        self.link.stopped
    }

    /// The SDO request COB-ID of this drive (for start-up configuration).
    pub fn sdo_cob_id(&self) -> u32 {
        SDO_RX_BASE + u32::from(self.link.node_id)
    }
}

impl<M: Cia402Mode> DeviceDriver for Cia402Driver<M> {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        self.mode.state_names()
    }
    fn command_names(&self) -> &'static [&'static str] {
        self.mode.command_names()
    }
    fn rx_ids(&self) -> &[u32] {
        &self.link.rx_ids
    }
    fn begin_cycle(&mut self) {
        self.link.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        match self.link.on_frame(rx)? {
            Tpdo::Position(pos) => {
                self.mode
                    .put_position(pos, self.link.safe(), self.link.at_limit(), state)
            }
            Tpdo::Velocity(v) => put(state, 1, f64::from(v) * 1e-3),
            Tpdo::Other => {}
        }
        Ok(RxOutcome::Ok)
    }
    fn cycle_complete(&self) -> bool {
        self.link.got_tpdo1 && self.link.got_tpdo2
    }
    fn end_rx(&mut self) -> DriverHealth {
        self.link.end_rx()
    }
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox) {
        let t = self.mode.targets(commands);
        let cw = self.link.controlword(t.enable);
        let mut d = [0u8; 6];
        d[..2].copy_from_slice(&cw.to_le_bytes());
        d[2..].copy_from_slice(&t.velocity_mradps.to_le_bytes());
        self.link.push(out, 0x200, &d);
        if let Some(p) = t.position_counts {
            let mut r = [0u8; 5];
            r[..4].copy_from_slice(&p.to_le_bytes());
            r[4] = 8; // cyclic synchronous position
            self.link.push(out, 0x300, &r);
        }
    }
    fn safe_commands(&self, commands: &mut [f64]) {
        put(commands, 0, 0.0);
        put(commands, 1, 0.0);
    }
    fn start(&mut self, bus: &mut dyn CanBus) -> Result<(), LifecycleError> {
        self.link.start(&self.name, bus)
    }
    fn stop(&mut self, bus: &mut dyn CanBus) -> Result<(), LifecycleError> {
        self.link.stop(&self.name, bus)
    }
}

/// The `[set_point, enable]` pair of the command slots: enabled only with a
/// finite set-point.
fn enabled_set_point(commands: &[f64]) -> Option<f64> {
    let v = commands.first().copied().unwrap_or(f64::NAN);
    let enable = commands.get(1).copied().unwrap_or(0.0) >= 0.5;
    (enable && v.is_finite()).then_some(v)
}

/// Cyclic synchronous velocity (mode 9) for one of the robot's motors, on the
/// slots of [`crate::devices::RobotDriveDriver`] or
/// [`crate::devices::RobotSteerDriver`].
#[derive(Debug, Clone, Copy)]
pub struct VelocityMode {
    role: MotorRole,
}

impl Cia402Mode for VelocityMode {
    fn state_names(&self) -> &'static [&'static str] {
        match self.role {
            MotorRole::DriveWheel => DRIVE_STATE,
            MotorRole::Steering => STEER_STATE,
        }
    }
    fn command_names(&self) -> &'static [&'static str] {
        match self.role {
            MotorRole::DriveWheel => DRIVE_CMD,
            MotorRole::Steering => STEER_CMD,
        }
    }
    fn put_position(&self, counts: i32, safe: bool, at_limit: bool, state: &mut [f64]) {
        put(state, 0, f64::from(counts));
        put(state, 2, flag(safe));
        put(state, 3, flag(at_limit));
    }
    fn targets(&mut self, commands: &[f64]) -> Cia402Targets {
        let rate = enabled_set_point(commands);
        Cia402Targets {
            enable: rate.is_some(),
            velocity_mradps: rate.map_or(0, |r| saturate_i32(r * 1e3)),
            position_counts: None,
        }
    }
}

/// A CiA 402 drive in CSV mode, as a [`DeviceDriver`].
pub type Cia402VelocityDriver = Cia402Driver<VelocityMode>;

impl Cia402VelocityDriver {
    /// The drive `node_id` (1..=127) in `role`; `heartbeat_timeout_ms` is the
    /// consumer heartbeat time (CiA 301 0x1016), 0 to not watch.
    pub fn new(
        name: impl Into<String>,
        role: MotorRole,
        node_id: u32,
        heartbeat_timeout_ms: u64,
    ) -> Result<Self, String> {
        Self::with_mode(name, node_id, heartbeat_timeout_ms, VelocityMode { role })
    }
}

const FIN_STATE: &[&str] = &[
    "fin_angle_rad",
    "fin_rate_radps",
    "fin_safe_state",
    "fin_cmd_echo_rad",
    "fin_at_limit",
    "fin_rate_limited",
];
const FIN_CMD: &[&str] = &["fin_angle_cmd_rad", "fin_enable"];

/// Cyclic synchronous position (mode 8) for the fin servo, on the slots of
/// [`crate::devices::FinServoDriver`]: RPDO1 carries the controlword (target
/// velocity 0), RPDO2 the target position and mode 8. `fin_cmd_echo_rad` is
/// the target sent last (a CiA 402 drive does not echo it);
/// `fin_rate_limited` is 0 (no such statusword bit).
#[derive(Debug, Clone, Copy)]
pub struct PositionMode {
    counts_per_rad: f64,
    last_target_rad: f64,
}

impl Cia402Mode for PositionMode {
    fn state_names(&self) -> &'static [&'static str] {
        FIN_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        FIN_CMD
    }
    fn put_position(&self, counts: i32, safe: bool, at_limit: bool, state: &mut [f64]) {
        put(state, 0, f64::from(counts) / self.counts_per_rad);
        put(state, 2, flag(safe));
        put(state, 3, self.last_target_rad);
        put(state, 4, flag(at_limit));
        put(state, 5, 0.0);
    }
    fn targets(&mut self, commands: &[f64]) -> Cia402Targets {
        let angle = enabled_set_point(commands);
        if let Some(a) = angle {
            self.last_target_rad = a;
        }
        Cia402Targets {
            enable: angle.is_some(),
            velocity_mradps: 0,
            position_counts: angle.map(|a| saturate_i32(a * self.counts_per_rad)),
        }
    }
}

/// The fin servo as a CiA 402 drive in cyclic synchronous position
/// ([`PositionMode`]), as a [`DeviceDriver`].
pub type Cia402FinDriver = Cia402Driver<PositionMode>;

impl Cia402FinDriver {
    /// The fin drive `node_id`, its encoder `counts_per_rev` (EDS 0x2000).
    pub fn new(
        name: impl Into<String>,
        node_id: u32,
        counts_per_rev: f64,
        heartbeat_timeout_ms: u64,
    ) -> Result<Self, String> {
        if !(counts_per_rev.is_finite() && counts_per_rev > 0.0) {
            return Err(format!(
                "counts_per_rev = {counts_per_rev}: must be positive"
            ));
        }
        let mode = PositionMode {
            counts_per_rad: counts_per_rev / std::f64::consts::TAU,
            last_target_rad: 0.0,
        };
        Self::with_mode(name, node_id, heartbeat_timeout_ms, mode)
    }
}
