//! The MIVIDA platform's CAN nodes (six PMAs, the payload accelerometer) on
//! one physics world, as one [`BusNode`].
//!
//! - **physics** in [`BusNode::advance_to`]: whole RK4 steps on the bus clock
//!   (from the first time the node sees), the accelerometer filter in lockstep;
//! - **SYNC** (0x080): first the command watchdog, then the commands received
//!   since the previous SYNC take effect (`command_timing = "next_sync"`, a
//!   CANopen synchronous RPDO: the plant the controller sees is exactly
//!   ZOH · z⁻¹ on any bus), then the accelerometer is sampled and MIVIDA_ACCEL
//!   sent; every `status_period` SYNCs (the DBC's 10 ms) each PMA sends its status,
//!   staggered (PMA k in the periods ≡ k + 1): one status frame per cycle, so the
//!   commands always arrive before the next SYNC;
//! - **PMA_CMD_A / PMA_CMD_B** (0x221 / 0x224): CRC and counter checked on receipt.
//!
//! # Watchdog
//!
//! Armed by the first valid command. All six currents go to zero (safe state)
//! when either command frame misses `watchdog_cycles` consecutive SYNC periods,
//! or `e2e_failure_limit` consecutive command frames fail their E2E check, or
//! (SYNC lost too) no valid command came for `watchdog_cycles + 1` cycles.
//! It clears after `recovery_cycles` consecutive SYNC periods in which both
//! frames arrived valid. Events go to a fixed-capacity queue ([`RigEvent`]s,
//! as the fin rig's). Nothing allocates after construction.

use drivers::devices::mivida::PMA_COUNT;
use drivers::frame::RxFrame;
use drivers::protocol::e2e::{CounterCheck, CounterStatus};
use drivers::protocol::{
    MividaAccel, Pma1Status, Pma2Status, Pma3Status, Pma4Status, Pma5Status, Pma6Status, PmaCmdA,
    PmaCmdB, ProtocolError, ShakerCmd, Sync,
};
use drivers::{BusNode, Outbox};

use super::model::PlatformPhysics;
use super::params::{CommandTiming, MividaParams};
use crate::accelerometer::STANDARD_GRAVITY_MPS2;
use crate::fin_rig::{E2eFailure, RigEvent, RigEventKind, RigStats, TripReason};
use crate::params::{positive, ParamError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Everything a [`MividaPlatform`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct MividaConfig {
    /// The `[emulator]` table.
    pub params: MividaParams,
    /// The PMAs are emulated (accept commands, send status).
    pub emulate_pmas: bool,
    /// The accelerometer is emulated (send MIVIDA_ACCEL).
    pub emulate_accel: bool,
    /// The shaker's amplifier takes SHAKER_CMD force commands (added to its
    /// programmed profile; zero after `watchdog_cycles` SYNCs without one).
    pub emulate_shaker: bool,
    /// SYNC period, s.
    pub cycle_s: f64,
    /// Scenario seed (accelerometer noise).
    pub seed: u64,
}

/// A fixed-capacity event FIFO (never allocates after construction).
#[derive(Debug, Clone)]
pub struct MividaEvents {
    buf: [RigEvent; 64],
    head: usize,
    len: usize,
    dropped: u64,
}

impl MividaEvents {
    fn new() -> Self {
        MividaEvents {
            buf: [RigEvent {
                t_ns: 0,
                kind: RigEventKind::WatchdogCleared,
            }; 64],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }
    fn push(&mut self, e: RigEvent) {
        if self.len == self.buf.len() {
            self.dropped += 1;
            return;
        }
        let n = self.buf.len();
        self.buf[(self.head + self.len) % n] = e;
        self.len += 1;
    }
    /// Oldest event, removed.
    pub fn pop(&mut self) -> Option<RigEvent> {
        if self.len == 0 {
            return None;
        }
        let e = self.buf[self.head];
        self.head = (self.head + 1) % self.buf.len();
        self.len -= 1;
        Some(e)
    }
    /// Events lost to a full queue.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Extra counters of the platform (beyond [`RigStats`]'s).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MividaStats {
    /// The shared counters (`fin_fb_sent` unused: see `status_sent`).
    pub rig: RigStats,
    /// PMA status frames sent.
    pub status_sent: u64,
    /// RK4 steps in which some PMA touched an end-stop.
    pub stop_contacts: u64,
}

const ACCEL_SEED_SALT: u64 = 0x4D49_5649_4441_0020;

/// The platform; see the module doc.
pub struct MividaPlatform {
    cfg: MividaConfig,
    physics: PlatformPhysics,
    rng: ChaCha8Rng,
    noise_sigma_mps2: f64,
    step_ns: u64,
    cycle_ns: u64,
    backstop_ns: u64,
    status_period: u64,
    origin_ns: Option<u64>,
    now_ns: u64,
    counters: [CounterCheck; 2],
    pending_a: [f64; PMA_COUNT],
    pending_enable: [bool; 2],
    fresh: [bool; 2],
    missed: [u32; 2],
    armed: bool,
    tripped: bool,
    shaker: ShakerInput,
    e2e_streak: u32,
    recovery: u32,
    last_valid_ns: u64,
    accel_counter: u8,
    status_counter: [u8; PMA_COUNT],
    stop_latch: [bool; PMA_COUNT],
    limit_latch: [bool; PMA_COUNT],
    stats: MividaStats,
    events: MividaEvents,
}

impl MividaPlatform {
    /// Build at rest; fails naming the first bad parameter.
    pub fn new(cfg: MividaConfig) -> Result<Self, ParamError> {
        positive("cycle_s", cfg.cycle_s)?;
        let p = &cfg.params;
        let physics = PlatformPhysics::new(p)?;
        let range_max = MividaAccel::SPEC
            .signal("MividaAccelX_mps2")
            .map_or(1.6, |s| s.max);
        ParamError::check(
            p.accel.range_mps2 <= range_max,
            "accel.range_mps2",
            p.accel.range_mps2,
            "must fit the DBC's MIVIDA_ACCEL range (1.63835 m/s²)",
        )?;
        crate::params::positive("accel.bandwidth_hz", p.accel.bandwidth_hz)?;
        ParamError::check(
            p.accel.bandwidth_hz * p.step_s <= 0.05,
            "accel.bandwidth_hz",
            p.accel.bandwidth_hz,
            "must be at most 0.05 / step_s (the filter is integrated by RK4)",
        )?;
        crate::params::non_negative("accel.noise_density_ug_rthz", p.accel.noise_density_ug_rthz)?;
        crate::params::positive("accel.lsb_mps2", p.accel.lsb_mps2)?;
        crate::params::positive("accel.range_mps2", p.accel.range_mps2)?;
        for k in 0..3 {
            crate::params::finite("accel.bias_mps2", p.accel.bias_mps2[k])?;
            ParamError::check(
                p.accel.scale_error[k].is_finite() && p.accel.scale_error[k] > -1.0,
                "accel.scale_error",
                p.accel.scale_error[k],
                "must be finite and > -1",
            )?;
        }
        // σ = n √(f_s/2), as crate::accelerometer (white noise band-limited to Nyquist).
        let noise_sigma_mps2 = p.accel.noise_density_ug_rthz
            * 1e-6
            * STANDARD_GRAVITY_MPS2
            * (0.5 / cfg.cycle_s).sqrt();
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ ACCEL_SEED_SALT);
        let step_ns = (p.step_s * 1e9).round() as u64;
        ParamError::check(
            step_ns > 0 && ((step_ns as f64) * 1e-9 - p.step_s).abs() < 1e-15,
            "step_s",
            p.step_s,
            "must be a whole number of nanoseconds",
        )?;
        let cycle_ns = (cfg.cycle_s * 1e9).round() as u64;
        let status_ms = Pma1Status::SPEC.cycle_time_ms.max(1) as f64;
        let status_period = ((status_ms * 1e-3 / cfg.cycle_s).round() as u64).max(1);
        Ok(MividaPlatform {
            backstop_ns: cycle_ns.saturating_mul(u64::from(p.watchdog_cycles) + 1),
            step_ns,
            cycle_ns,
            status_period,
            physics,
            rng,
            noise_sigma_mps2,
            origin_ns: None,
            now_ns: 0,
            counters: [CounterCheck::new(), CounterCheck::new()],
            pending_a: [0.0; PMA_COUNT],
            pending_enable: [false; 2],
            fresh: [false; 2],
            missed: [0; 2],
            armed: false,
            tripped: false,
            shaker: ShakerInput::default(),
            e2e_streak: 0,
            recovery: 0,
            last_valid_ns: 0,
            accel_counter: 0,
            status_counter: [0; PMA_COUNT],
            stop_latch: [false; PMA_COUNT],
            limit_latch: [false; PMA_COUNT],
            stats: MividaStats::default(),
            events: MividaEvents::new(),
            cfg,
        })
    }

    /// The physics (read-only).
    pub fn physics(&self) -> &PlatformPhysics {
        &self.physics
    }
    /// Counters.
    pub fn stats(&self) -> MividaStats {
        self.stats
    }
    /// Events waiting.
    pub fn events(&mut self) -> &mut MividaEvents {
        &mut self.events
    }
    /// Is the watchdog holding zero current?
    pub fn watchdog_tripped(&self) -> bool {
        self.tripped
    }
    /// Cycles between two status frames of one PMA.
    pub fn status_period_cycles(&self) -> u64 {
        self.status_period
    }
    /// The configuration.
    pub fn config(&self) -> &MividaConfig {
        &self.cfg
    }

    fn push_event(&mut self, kind: RigEventKind) {
        self.events.push(RigEvent {
            t_ns: self.now_ns,
            kind,
        });
    }

    fn trip(&mut self, reason: TripReason) {
        if self.tripped {
            return;
        }
        self.tripped = true;
        self.recovery = 0;
        self.stats.rig.watchdog_trips += 1;
        self.push_event(RigEventKind::WatchdogTripped(reason));
        self.apply();
    }

    /// Make the pending commands the coil currents (zero in the safe state).
    fn apply(&mut self) {
        let mut i = [0.0; PMA_COUNT];
        if !self.tripped {
            for (k, ik) in i.iter_mut().enumerate() {
                if self.pending_enable[k / 3] {
                    *ik = self.pending_a[k];
                }
            }
        }
        let lim = self.physics.set_currents(&i);
        for (l, x) in self.limit_latch.iter_mut().zip(lim) {
            *l |= x;
        }
    }

    fn physics_to(&mut self, t_ns: u64) {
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
        while self.physics.steps() < target {
            self.physics.step();
            let mut any = false;
            for (i, l) in self.stop_latch.iter_mut().enumerate() {
                let s = self.physics.at_stop(i);
                *l |= s;
                any |= s;
            }
            if any {
                self.stats.stop_contacts += 1;
            }
        }
    }

    fn on_sync(&mut self, out: &mut Outbox) {
        self.stats.rig.syncs += 1;
        if self.cfg.emulate_shaker {
            self.shaker_on_sync();
        }
        if self.cfg.emulate_pmas {
            if self.armed {
                let mut all_fresh = true;
                for g in 0..2 {
                    if self.fresh[g] {
                        self.missed[g] = 0;
                    } else {
                        all_fresh = false;
                        self.missed[g] = self.missed[g].saturating_add(1);
                    }
                }
                if self
                    .missed
                    .iter()
                    .any(|&m| m >= self.cfg.params.watchdog_cycles)
                {
                    self.trip(TripReason::CommandTimeout);
                }
                if self.tripped {
                    if all_fresh && self.e2e_streak == 0 {
                        self.recovery += 1;
                        if self.recovery >= self.cfg.params.recovery_cycles {
                            self.tripped = false;
                            self.recovery = 0;
                            self.push_event(RigEventKind::WatchdogCleared);
                        }
                    } else {
                        self.recovery = 0;
                    }
                }
            }
            self.fresh = [false; 2];
            if self.cfg.params.command_timing == CommandTiming::NextSync {
                self.apply();
            }
        }
        if self.cfg.emulate_accel {
            let (a, saturated) = self.sample_accel();
            let m = MividaAccel {
                mivida_accel_saturated: saturated,
                mivida_accel_x_mps2: a[0],
                mivida_accel_y_mps2: a[1],
                mivida_accel_z_mps2: a[2],
            };
            out.push(m.encode(self.accel_counter));
            self.accel_counter = (self.accel_counter + 1) % 16;
            self.stats.rig.accel_sent += 1;
        }
        if self.cfg.emulate_pmas {
            // Staggered: PMA k sends in the SYNC periods ≡ k + 1 (mod status_period),
            // one status frame per cycle rather than a burst of six. Six status
            // frames (IDs 0x1A1–0x1A6, above the commands' 0x221/0x224) in one
            // cycle hold the bus ≈ 0.72 ms after MIVIDA_ACCEL: PMA_CMD_B then
            // arrived after the next SYNC and was never applied (PMAs 4–6 held
            // the previous current a second cycle every 10 ms), and the late SYNC
            // moved that cycle's sample and current switch by ≈ 25 µs — a
            // periodic input error that cost P2 5–40 % (docs/identification.md).
            let phase = self.stats.rig.syncs % self.status_period;
            for k in 0..PMA_COUNT {
                if phase == (k as u64 + 1) % self.status_period {
                    self.send_status(k, out);
                }
            }
        }
    }

    /// One accelerometer reading, m/s²: (1 + e)·z₁ + bias + noise, clipped
    /// to ±range (flagged), quantised to the LSB (the fin accelerometer's chain).
    fn sample_accel(&mut self) -> ([f64; 3], bool) {
        let p = &self.cfg.params.accel;
        let z = self.physics.filtered_accel_mps2();
        let mut out = [0.0; 3];
        let mut saturated = false;
        for k in 0..3 {
            let noise = if self.noise_sigma_mps2 > 0.0 {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                self.noise_sigma_mps2 * n
            } else {
                0.0
            };
            let mut v = (1.0 + p.scale_error[k]) * z[k] + p.bias_mps2[k] + noise;
            if v.abs() > p.range_mps2 {
                saturated = true;
                v = v.clamp(-p.range_mps2, p.range_mps2);
            }
            let q = (v / p.lsb_mps2).round() * p.lsb_mps2;
            out[k] = if q.abs() > p.range_mps2 {
                q - q.signum() * p.lsb_mps2
            } else {
                q
            };
        }
        (out, saturated)
    }

    fn send_status(&mut self, k: usize, out: &mut Outbox) {
        let i = self.physics.currents_a();
        let safe = self.tripped;
        {
            let (st, sk, lim, cur) = (
                self.stop_latch[k],
                self.physics.stroke_m(k),
                self.limit_latch[k],
                i[k],
            );
            let c = self.status_counter[k];
            let f = match k {
                0 => Pma1Status {
                    pma1_safe_state: safe,
                    pma1_at_stop: st,
                    pma1_current_limited: lim,
                    pma1_stroke_m: sk,
                    pma1_current_a: cur,
                }
                .encode(c),
                1 => Pma2Status {
                    pma2_safe_state: safe,
                    pma2_at_stop: st,
                    pma2_current_limited: lim,
                    pma2_stroke_m: sk,
                    pma2_current_a: cur,
                }
                .encode(c),
                2 => Pma3Status {
                    pma3_safe_state: safe,
                    pma3_at_stop: st,
                    pma3_current_limited: lim,
                    pma3_stroke_m: sk,
                    pma3_current_a: cur,
                }
                .encode(c),
                3 => Pma4Status {
                    pma4_safe_state: safe,
                    pma4_at_stop: st,
                    pma4_current_limited: lim,
                    pma4_stroke_m: sk,
                    pma4_current_a: cur,
                }
                .encode(c),
                4 => Pma5Status {
                    pma5_safe_state: safe,
                    pma5_at_stop: st,
                    pma5_current_limited: lim,
                    pma5_stroke_m: sk,
                    pma5_current_a: cur,
                }
                .encode(c),
                _ => Pma6Status {
                    pma6_safe_state: safe,
                    pma6_at_stop: st,
                    pma6_current_limited: lim,
                    pma6_stroke_m: sk,
                    pma6_current_a: cur,
                }
                .encode(c),
            };
            out.push(f);
            self.status_counter[k] = (c + 1) % 16;
            self.stats.status_sent += 1;
        }
        self.stop_latch[k] = false;
        self.limit_latch[k] = false;
    }

    fn e2e_failure(&mut self, what: E2eFailure) {
        if self.e2e_streak == 0 {
            self.push_event(RigEventKind::E2eFailure(what));
        }
        self.e2e_streak = self.e2e_streak.saturating_add(1);
        self.recovery = 0;
        if self.e2e_streak >= self.cfg.params.e2e_failure_limit {
            self.trip(TripReason::E2eFailures);
        }
    }

    fn on_command(&mut self, rx: &RxFrame, group: usize) {
        let decoded: Result<(bool, [f64; 3], u8), ProtocolError> = if group == 0 {
            PmaCmdA::decode(&rx.frame).map(|(m, c)| {
                (
                    m.pma_enable_a,
                    [
                        m.pma1_current_cmd_a,
                        m.pma2_current_cmd_a,
                        m.pma3_current_cmd_a,
                    ],
                    c,
                )
            })
        } else {
            PmaCmdB::decode(&rx.frame).map(|(m, c)| {
                (
                    m.pma_enable_b,
                    [
                        m.pma4_current_cmd_a,
                        m.pma5_current_cmd_a,
                        m.pma6_current_cmd_a,
                    ],
                    c,
                )
            })
        };
        let (enable, currents, counter) = match decoded {
            Ok(v) => v,
            Err(ProtocolError::CrcMismatch { .. }) => {
                self.stats.rig.crc_errors += 1;
                self.e2e_failure(E2eFailure::Crc);
                return;
            }
            Err(_) => {
                self.stats.rig.malformed_frames += 1;
                self.e2e_failure(E2eFailure::Malformed);
                return;
            }
        };
        match self.counters[group].check(counter) {
            CounterStatus::Initial | CounterStatus::Ok => {}
            CounterStatus::Repeated => {
                self.stats.rig.counter_errors += 1;
                self.e2e_failure(E2eFailure::CounterRepeated);
                return;
            }
            CounterStatus::Lost(n) => {
                self.stats.rig.counter_errors += 1;
                self.push_event(RigEventKind::E2eFailure(E2eFailure::CounterLost(n)));
            }
        }
        self.stats.rig.commands_ok += 1;
        self.e2e_streak = 0;
        self.armed = true;
        self.fresh[group] = true;
        self.missed[group] = 0;
        self.last_valid_ns = self.now_ns;
        self.pending_enable[group] = enable;
        self.pending_a[3 * group..3 * group + 3].copy_from_slice(&currents);
        if self.cfg.params.command_timing == CommandTiming::OnReceipt {
            self.apply();
        }
    }
}

/// The shaker amplifier's command input (SHAKER_CMD), applied at SYNC.
#[derive(Debug, Clone, Copy, Default)]
struct ShakerInput {
    counter: CounterCheck,
    pending_n: f64,
    pending_enable: bool,
    fresh: bool,
    missed: u32,
    /// Zero force is being held because commands stopped.
    timed_out: bool,
}

impl MividaPlatform {
    fn on_shaker_command(&mut self, rx: &RxFrame) {
        let (m, counter) = match ShakerCmd::decode(&rx.frame) {
            Ok(v) => v,
            Err(ProtocolError::CrcMismatch { .. }) => {
                self.stats.rig.crc_errors += 1;
                self.push_event(RigEventKind::E2eFailure(E2eFailure::Crc));
                return;
            }
            Err(_) => {
                self.stats.rig.malformed_frames += 1;
                self.push_event(RigEventKind::E2eFailure(E2eFailure::Malformed));
                return;
            }
        };
        match self.shaker.counter.check(counter) {
            CounterStatus::Initial | CounterStatus::Ok => {}
            CounterStatus::Repeated => {
                self.stats.rig.counter_errors += 1;
                self.push_event(RigEventKind::E2eFailure(E2eFailure::CounterRepeated));
                return;
            }
            CounterStatus::Lost(n) => {
                self.stats.rig.counter_errors += 1;
                self.push_event(RigEventKind::E2eFailure(E2eFailure::CounterLost(n)));
            }
        }
        self.stats.rig.commands_ok += 1;
        self.shaker.fresh = true;
        self.shaker.pending_n = m.shaker_force_cmd_n;
        self.shaker.pending_enable = m.shaker_enable;
        if self.cfg.params.command_timing == CommandTiming::OnReceipt {
            self.apply_shaker();
        }
    }

    /// Synchronous command: the force received in the last cycle applies from
    /// this SYNC; after `watchdog_cycles` SYNCs without one, zero.
    fn shaker_on_sync(&mut self) {
        if self.shaker.fresh {
            self.shaker.missed = 0;
            self.shaker.timed_out = false;
        } else {
            self.shaker.missed = self.shaker.missed.saturating_add(1);
            if self.shaker.missed >= self.cfg.params.watchdog_cycles {
                self.shaker.timed_out = true;
            }
        }
        self.shaker.fresh = false;
        self.apply_shaker();
    }

    fn apply_shaker(&mut self) {
        let f = if self.shaker.pending_enable && !self.shaker.timed_out {
            self.shaker.pending_n
        } else {
            0.0
        };
        self.physics.set_shaker_command_n(f);
    }
}

impl BusNode for MividaPlatform {
    fn name(&self) -> &str {
        "mivida_platform"
    }

    fn advance_to(&mut self, t_ns: u64, _out: &mut Outbox) {
        self.physics_to(t_ns);
        if self.cfg.emulate_pmas
            && self.armed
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
        let id = f.id();
        if id == Sync::ID {
            if !f.is_remote() {
                self.on_sync(out);
            }
        } else if self.cfg.emulate_pmas && id == PmaCmdA::ID {
            self.on_command(rx, 0);
        } else if self.cfg.emulate_pmas && id == PmaCmdB::ID {
            self.on_command(rx, 1);
        } else if self.cfg.emulate_shaker && id == ShakerCmd::ID {
            self.on_shaker_command(rx);
        }
    }

    fn max_step_ns(&self) -> u64 {
        self.cycle_ns
    }
}
