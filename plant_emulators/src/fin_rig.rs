//! The fin-servo scenario's emulated devices: the fin servo (CANopen node 1)
//! and the accelerometer on the fin (node 2), sharing one physics world.
//!
//! [`FinRig`] is a [`BusNode`]:
//!
//! - **physics** runs in [`BusNode::advance_to`]: whole RK4 steps of the servo
//!   on the bus clock (counted from the first time the rig sees), with the
//!   accelerometer's filter stepped in lockstep;
//! - **SYNC** (ID 0x080, any payload: a CANopen SYNC may be empty or carry its
//!   counter) samples both sensors at that instant and sends FIN_FB (if the
//!   servo is emulated) and ACCEL (if the accelerometer is emulated), each
//!   with its own 4-bit rolling counter;
//! - **FIN_CMD** (ID 0x201) is checked end to end (CRC by `decode`, counter by
//!   [`CounterCheck`]) and, if valid, applied at once: with `FinEnable = 1` the
//!   servo follows `FinAngleCmd_rad`, with 0 it holds zero.
//!
//! # Counter policy
//!
//! A repeated counter (stale data) rejects the frame and counts as an E2E
//! failure. A jump (frames lost in between) is counted in
//! [`RigStats::counter_errors`] but the frame itself is fresh and CRC-valid,
//! so it is applied (AUTOSAR's "OK, some lost").
//!
//! # Watchdog
//!
//! Armed by the first valid command. It trips — command forced to zero,
//! `FinSafeState = 1` — when either
//!
//! - `watchdog_cycles` consecutive SYNC periods pass without a valid command
//!   (checked at each SYNC: a period is missed when no valid command arrived
//!   since the previous SYNC), or, should SYNC stop too, when no valid command
//!   arrived for `watchdog_cycles + 1` cycles of `cycle_s` (checked on time);
//! - `e2e_failure_limit` consecutive FIN_CMD frames fail their E2E check.
//!
//! It clears after `recovery_cycles` consecutive valid commands with no missed
//! period and no E2E failure in between; the servo then follows the latest
//! command.
//!
//! `FinSafeState` is also 1 while the servo holds zero because it was never
//! enabled or `FinEnable = 0`: in every case it means "not following the bus
//! command".
//!
//! Every transition (tripped, cleared, the first E2E failure after a good
//! frame) is queued once as a [`RigEvent`] in a fixed-capacity queue the host
//! drains off the hot path ([`FinRig::events`]). Nothing here allocates after
//! construction, and no frame, however malformed, panics.

use drivers::frame::RxFrame;
use drivers::protocol::e2e::{CounterCheck, CounterStatus};
use drivers::protocol::{Accel, FinCmd, FinFb, ProtocolError, Sync};
use drivers::{BusNode, Outbox};
use serde::Deserialize;

use crate::accelerometer::{AccelParams, Accelerometer};
use crate::fin_servo::{FinServo, FinServoParams};
use crate::params::{positive, ParamError};

/// The emulator parameters of the fin-servo scenario: its `[emulator]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FinRigParams {
    /// The servo (`[emulator.servo]`).
    #[serde(default)]
    pub servo: FinServoParams,
    /// The accelerometer (`[emulator.accel]`).
    #[serde(default)]
    pub accel: AccelParams,
    /// SYNC periods without a valid command before the safe state. Default 5.
    #[serde(default = "default_watchdog")]
    pub watchdog_cycles: u32,
    /// Consecutive FIN_CMD E2E failures before the safe state. Default 3.
    #[serde(default = "default_e2e_limit")]
    pub e2e_failure_limit: u32,
    /// Consecutive valid commands that end the safe state. Default 10.
    #[serde(default = "default_recovery")]
    pub recovery_cycles: u32,
}

fn default_watchdog() -> u32 {
    5
}
fn default_e2e_limit() -> u32 {
    3
}
fn default_recovery() -> u32 {
    10
}

impl Default for FinRigParams {
    fn default() -> Self {
        FinRigParams {
            servo: FinServoParams::default(),
            accel: AccelParams::default(),
            watchdog_cycles: default_watchdog(),
            e2e_failure_limit: default_e2e_limit(),
            recovery_cycles: default_recovery(),
        }
    }
}

impl FinRigParams {
    /// Check every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.servo.validate()?;
        self.accel.validate()?;
        ParamError::check(
            self.watchdog_cycles >= 1,
            "watchdog_cycles",
            self.watchdog_cycles.into(),
            "must be >= 1",
        )?;
        ParamError::check(
            self.e2e_failure_limit >= 1,
            "e2e_failure_limit",
            self.e2e_failure_limit.into(),
            "must be >= 1",
        )?;
        ParamError::check(
            self.recovery_cycles >= 1,
            "recovery_cycles",
            self.recovery_cycles.into(),
            "must be >= 1",
        )?;
        Ok(())
    }
}

/// Everything a [`FinRig`] needs: the scenario's emulator table plus what the
/// bench knows from elsewhere in the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct FinRigConfig {
    /// The `[emulator]` table.
    pub params: FinRigParams,
    /// Send FIN_FB (the servo device is `emulated`).
    pub emulate_servo: bool,
    /// Send ACCEL (the accelerometer device is `emulated`).
    pub emulate_accel: bool,
    /// The SYNC period, s (1 / `cycle_hz`): the accelerometer's output rate
    /// (sets its noise σ) and the watchdog's time backstop.
    pub cycle_s: f64,
    /// The scenario's seed (the accelerometer noise).
    pub seed: u64,
}

impl FinRigConfig {
    /// Both devices emulated, default parameters, 1 kHz, seed 0.
    pub fn default_emulated() -> Self {
        FinRigConfig {
            params: FinRigParams::default(),
            emulate_servo: true,
            emulate_accel: true,
            cycle_s: 1e-3,
            seed: 0,
        }
    }
}

/// Counters the bench reads (monotonic since construction).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RigStats {
    /// FIN_CMD frames accepted and applied.
    pub commands_ok: u64,
    /// FIN_CMD frames with a bad CRC.
    pub crc_errors: u64,
    /// FIN_CMD frames with a repeated or jumping counter.
    pub counter_errors: u64,
    /// FIN_CMD (ID 0x201) frames that could not be decoded otherwise (wrong
    /// length, remote or error frame).
    pub malformed_frames: u64,
    /// Times the watchdog put the servo in its safe state.
    pub watchdog_trips: u64,
    /// SYNC frames received.
    pub syncs: u64,
    /// FIN_FB frames sent.
    pub fin_fb_sent: u64,
    /// ACCEL frames sent.
    pub accel_sent: u64,
}

/// Why the watchdog tripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TripReason {
    /// No valid command for the configured number of cycles.
    CommandTimeout,
    /// Too many consecutive E2E failures.
    E2eFailures,
}

/// What went wrong with one FIN_CMD frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eFailure {
    /// CRC mismatch.
    Crc,
    /// Counter equal to the previous one (frame rejected).
    CounterRepeated,
    /// Counter jumped: this many frames were lost (frame applied).
    CounterLost(u8),
    /// Wrong length, remote or error frame.
    Malformed,
}

/// What happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RigEventKind {
    /// The watchdog put the servo in its safe state.
    WatchdogTripped(TripReason),
    /// Valid commands resumed; the servo follows them again.
    WatchdogCleared,
    /// The first E2E failure after a good command frame.
    E2eFailure(E2eFailure),
}

/// A rig event, timed on the bus clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RigEvent {
    /// Bus time, ns.
    pub t_ns: u64,
    /// What happened.
    pub kind: RigEventKind,
}

/// A fixed-capacity FIFO of [`RigEvent`]s: pushing never allocates; when full,
/// new events are counted as dropped.
#[derive(Debug, Clone)]
pub struct EventQueue {
    buf: [RigEvent; EventQueue::CAPACITY],
    head: usize,
    len: usize,
    dropped: u64,
}

impl Default for EventQueue {
    fn default() -> Self {
        Self::new()
    }
}

impl EventQueue {
    /// Events held before new ones are dropped.
    pub const CAPACITY: usize = 64;

    /// An empty queue.
    pub fn new() -> Self {
        let blank = RigEvent {
            t_ns: 0,
            kind: RigEventKind::WatchdogCleared,
        };
        EventQueue {
            buf: [blank; Self::CAPACITY],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }

    /// Queue `ev` (counted as dropped when full); never allocates.
    pub fn push(&mut self, ev: RigEvent) {
        if self.len == Self::CAPACITY {
            self.dropped += 1;
            return;
        }
        self.buf[(self.head + self.len) % Self::CAPACITY] = ev;
        self.len += 1;
    }

    /// The oldest event, removed.
    pub fn pop(&mut self) -> Option<RigEvent> {
        if self.len == 0 {
            return None;
        }
        let ev = self.buf[self.head];
        self.head = (self.head + 1) % Self::CAPACITY;
        self.len -= 1;
        Some(ev)
    }

    /// Events waiting.
    pub fn len(&self) -> usize {
        self.len
    }
    /// None waiting?
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Events lost because the queue was full, since construction.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
    /// Pop every waiting event, oldest first.
    pub fn drain(&mut self) -> impl Iterator<Item = RigEvent> + '_ {
        std::iter::from_fn(move || self.pop())
    }
}

/// The fin servo and accelerometer emulators as one bus node; see the module doc.
pub struct FinRig {
    cfg: FinRigConfig,
    servo: FinServo,
    accel: Accelerometer,
    step_ns: u64,
    cycle_ns: u64,
    backstop_ns: u64,
    origin_ns: Option<u64>,
    now_ns: u64,
    // Command path.
    counter_check: CounterCheck,
    last_cmd_rad: f64,
    enabled: bool,
    armed: bool,
    tripped: bool,
    cmd_this_cycle: bool,
    missed_cycles: u32,
    e2e_streak: u32,
    recovery_streak: u32,
    last_valid_ns: u64,
    // Feedback path.
    fb_counter: u8,
    accel_counter: u8,
    rate_limited_latch: bool,
    stats: RigStats,
    events: EventQueue,
}

/// Standard seed offset of the accelerometer's noise stream, so that other
/// random processes seeded from the same scenario seed are not correlated with it.
const ACCEL_SEED_SALT: u64 = 0xACCE_1E20_0000_0002;

impl FinRig {
    /// Build the rig, fin at rest at zero, sensors settled. Fails naming the
    /// first invalid parameter.
    pub fn new(cfg: FinRigConfig) -> Result<Self, ParamError> {
        cfg.params.validate()?;
        positive("cycle_s", cfg.cycle_s)?;
        let p = &cfg.params;
        if let Some(sig) = Accel::SPEC.signal("AccelX_mps2") {
            ParamError::check(
                p.accel.range_mps2 <= sig.max,
                "accel.range_mps2",
                p.accel.range_mps2,
                "must fit the DBC's ACCEL range (65.534 m/s²)",
            )?;
        }
        let servo = FinServo::new(&p.servo)?;
        let mut accel = Accelerometer::new(
            &p.accel,
            p.servo.step_s,
            1.0 / cfg.cycle_s,
            cfg.seed ^ ACCEL_SEED_SALT,
        )?;
        accel.settle(p.accel.truth_mps2(0.0, 0.0, 0.0));
        let cycle_ns = (cfg.cycle_s * 1e9).round() as u64;
        positive("cycle_s", cycle_ns as f64)?;
        let backstop_ns = cycle_ns.saturating_mul(u64::from(p.watchdog_cycles) + 1);
        Ok(FinRig {
            step_ns: p.servo.step_ns(),
            cycle_ns,
            backstop_ns,
            servo,
            accel,
            origin_ns: None,
            now_ns: 0,
            counter_check: CounterCheck::new(),
            last_cmd_rad: 0.0,
            enabled: false,
            armed: false,
            tripped: false,
            cmd_this_cycle: false,
            missed_cycles: 0,
            e2e_streak: 0,
            recovery_streak: 0,
            last_valid_ns: 0,
            fb_counter: 0,
            accel_counter: 0,
            rate_limited_latch: false,
            stats: RigStats::default(),
            events: EventQueue::new(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FinRigConfig {
        &self.cfg
    }
    /// The servo physics (read-only).
    pub fn servo(&self) -> &FinServo {
        &self.servo
    }
    /// The accelerometer (read-only).
    pub fn accelerometer(&self) -> &Accelerometer {
        &self.accel
    }
    /// Counters so far.
    pub fn stats(&self) -> RigStats {
        self.stats
    }
    /// Events waiting to be drained.
    pub fn events(&mut self) -> &mut EventQueue {
        &mut self.events
    }
    /// Is the watchdog holding the servo in its safe state?
    pub fn watchdog_tripped(&self) -> bool {
        self.tripped
    }
    /// Is the servo holding zero instead of following the bus command
    /// (watchdog, never enabled, or `FinEnable = 0`)? This is `FinSafeState`.
    pub fn safe_state(&self) -> bool {
        self.tripped || !self.enabled
    }
    /// The last command accepted from the bus, rad (echoed in FIN_FB).
    pub fn last_command_rad(&self) -> f64 {
        self.last_cmd_rad
    }
    /// Bus time the rig has advanced to, ns.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    fn push_event(&mut self, kind: RigEventKind) {
        self.events.push(RigEvent {
            t_ns: self.now_ns,
            kind,
        });
    }

    fn apply_command(&mut self) {
        let cmd = if self.safe_state() {
            0.0
        } else {
            self.last_cmd_rad
        };
        self.servo.set_command(cmd);
    }

    fn trip(&mut self, reason: TripReason) {
        if self.tripped {
            return;
        }
        self.tripped = true;
        self.recovery_streak = 0;
        self.stats.watchdog_trips += 1;
        self.push_event(RigEventKind::WatchdogTripped(reason));
        self.apply_command();
    }

    fn physics_to(&mut self, t_ns: u64) {
        self.advance_physics_with(t_ns, |_| {});
    }

    /// Advance the physics to bus time `t_ns` by whole servo steps, calling
    /// `each_step` with the servo after every step (for a world that
    /// integrates more physics in lockstep with the servo, e.g. the missile
    /// airframe). Never allocates. Frames must still go through
    /// [`BusNode::on_frame`], which finds the physics already there.
    pub fn advance_physics_with(&mut self, t_ns: u64, mut each_step: impl FnMut(&FinServo)) {
        let origin = match self.origin_ns {
            Some(o) => o,
            None => {
                self.origin_ns = Some(t_ns);
                self.now_ns = t_ns;
                self.last_valid_ns = t_ns;
                return;
            }
        };
        if t_ns <= self.now_ns {
            return;
        }
        self.now_ns = t_ns;
        let target = (t_ns - origin) / self.step_ns;
        let accel_p = &self.cfg.params.accel;
        while self.servo.steps() < target {
            self.servo.step();
            self.rate_limited_latch |= self.servo.rate_limited();
            let truth = accel_p.truth_mps2(
                self.servo.angle_rad(),
                self.servo.rate_radps(),
                self.servo.accel_radps2(),
            );
            self.accel.step(truth);
            each_step(&self.servo);
        }
    }

    fn on_sync(&mut self, out: &mut Outbox) {
        self.stats.syncs += 1;
        if self.armed {
            if self.cmd_this_cycle {
                self.missed_cycles = 0;
            } else {
                self.missed_cycles = self.missed_cycles.saturating_add(1);
                self.recovery_streak = 0;
                if self.missed_cycles >= self.cfg.params.watchdog_cycles {
                    self.trip(TripReason::CommandTimeout);
                }
            }
        }
        self.cmd_this_cycle = false;

        if self.cfg.emulate_servo {
            let fb = FinFb {
                fin_safe_state: self.safe_state(),
                fin_at_limit: self.servo.at_limit(),
                fin_rate_limited: self.rate_limited_latch,
                fin_angle_rad: self.servo.angle_rad(),
                fin_rate_radps: self.servo.rate_radps(),
                fin_cmd_echo_rad: self.last_cmd_rad,
            };
            out.push(fb.encode(self.fb_counter));
            self.fb_counter = (self.fb_counter + 1) % 16;
            self.stats.fin_fb_sent += 1;
        }
        self.rate_limited_latch = false;
        if self.cfg.emulate_accel {
            let s = self.accel.sample();
            let msg = Accel {
                accel_saturated: s.saturated,
                accel_x_mps2: s.accel_mps2[0],
                accel_y_mps2: s.accel_mps2[1],
                accel_z_mps2: s.accel_mps2[2],
            };
            out.push(msg.encode(self.accel_counter));
            self.accel_counter = (self.accel_counter + 1) % 16;
            self.stats.accel_sent += 1;
        }
    }

    fn e2e_failure(&mut self, what: E2eFailure) {
        if self.e2e_streak == 0 {
            self.push_event(RigEventKind::E2eFailure(what));
        }
        self.e2e_streak = self.e2e_streak.saturating_add(1);
        self.recovery_streak = 0;
        if self.e2e_streak >= self.cfg.params.e2e_failure_limit {
            self.trip(TripReason::E2eFailures);
        }
    }

    fn on_command(&mut self, rx: &RxFrame) {
        let (cmd, counter) = match FinCmd::decode(&rx.frame) {
            Ok(v) => v,
            Err(ProtocolError::CrcMismatch { .. }) => {
                self.stats.crc_errors += 1;
                self.e2e_failure(E2eFailure::Crc);
                return;
            }
            Err(_) => {
                self.stats.malformed_frames += 1;
                self.e2e_failure(E2eFailure::Malformed);
                return;
            }
        };
        match self.counter_check.check(counter) {
            CounterStatus::Initial | CounterStatus::Ok => {}
            CounterStatus::Repeated => {
                self.stats.counter_errors += 1;
                self.e2e_failure(E2eFailure::CounterRepeated);
                return;
            }
            CounterStatus::Lost(n) => {
                self.stats.counter_errors += 1;
                // Not a failure streak: the frame is good. One event per loss.
                self.push_event(RigEventKind::E2eFailure(E2eFailure::CounterLost(n)));
            }
        }
        self.stats.commands_ok += 1;
        self.e2e_streak = 0;
        self.armed = true;
        self.cmd_this_cycle = true;
        self.missed_cycles = 0;
        self.last_valid_ns = self.now_ns;
        self.last_cmd_rad = cmd.fin_angle_cmd_rad;
        self.enabled = cmd.fin_enable;
        if self.tripped {
            self.recovery_streak += 1;
            if self.recovery_streak >= self.cfg.params.recovery_cycles {
                self.tripped = false;
                self.recovery_streak = 0;
                self.push_event(RigEventKind::WatchdogCleared);
            }
        }
        self.apply_command();
    }
}

impl BusNode for FinRig {
    fn name(&self) -> &str {
        "fin_rig"
    }

    fn advance_to(&mut self, t_ns: u64, _out: &mut Outbox) {
        self.physics_to(t_ns);
        if self.armed
            && !self.tripped
            && self.now_ns.saturating_sub(self.last_valid_ns) > self.backstop_ns
        {
            self.trip(TripReason::CommandTimeout);
        }
    }

    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        self.physics_to(rx.mono_ns);
        let f = &rx.frame;
        if f.is_error() || f.is_extended() {
            return;
        }
        if f.id() == Sync::ID {
            if !f.is_remote() {
                self.on_sync(out);
            }
        } else if f.id() == FinCmd::ID {
            self.on_command(rx);
        }
    }

    fn max_step_ns(&self) -> u64 {
        // Physics catches up by whole steps whenever called; the only timer is
        // the watchdog backstop, which needs no finer resolution than a cycle.
        self.cycle_ns
    }
}
