//! The autopilot scenarios' emulated devices on one physics world: the fin
//! servo (FIN_CMD in, FIN_FB out, with the fin rig's E2E checks and command
//! watchdog, [`crate::fin_rig`]), the pitch-axis airframe it moves, the
//! inertial unit (MISSILE_IMU) and the air-data computer (MISSILE_AIR_DATA).
//!
//! Physics: every RK4 step of the servo (`servo.step_s`) is followed by one
//! RK4 step of the airframe with the fin held at the servo's new angle, and
//! one step of each sensor filter. On SYNC the rig sends FIN_FB and this
//! world adds MISSILE_IMU and MISSILE_AIR_DATA (each with its own counter),
//! for the devices that are emulated.
//!
//! Wind (the paper's section 4): a step gust that changes α by
//! `wind.alpha_step_rad` at `wind.t_s` (s after the world's first bus time).
//!
//! If the airframe departs (a non-finite state, |α| > 90° or M < 0.1) the
//! integration stops, the state freezes and `AirDataValid` goes to 0: a
//! diverging closed loop never panics the emulator.

use drivers::frame::RxFrame;
use drivers::protocol::{MissileAirData, MissileImu, Sync};
use drivers::{BusNode, Outbox};
use serde::Deserialize;

use super::aero::AirframeParams;
use super::airframe::{AirframeModel, AirframeState};
use super::sensors::{rng, AirDataParams, Channel, ImuParams};
use crate::fin_rig::{EventQueue, FinRig, FinRigConfig, FinRigParams, RigStats};
use crate::fin_servo::{FinServo, FinServoParams};
use crate::params::{finite, positive, ParamError};
use rand_chacha::ChaCha8Rng;

/// Initial flight condition (`[emulator.initial]`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialState {
    /// α at t = 0, rad.
    pub alpha_rad: f64,
    /// q at t = 0, rad/s.
    pub q_radps: f64,
    /// Mach at t = 0.
    pub mach: f64,
}

impl Default for InitialState {
    fn default() -> Self {
        InitialState {
            alpha_rad: 0.0,
            q_radps: 0.0,
            mach: 3.0,
        }
    }
}

/// A step gust (`[emulator.wind]`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct WindParams {
    /// When, s after the world's first bus time.
    pub t_s: f64,
    /// Change of α, rad (5° = 0.0873 in the paper).
    pub alpha_step_rad: f64,
}

/// The `[emulator]` table of the autopilot scenarios.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct MissileParams {
    /// Fin servo (`[emulator.servo]`).
    #[serde(default)]
    pub servo: FinServoParams,
    /// Airframe (`[emulator.airframe]`).
    #[serde(default)]
    pub airframe: AirframeParams,
    /// Inertial unit (`[emulator.imu]`).
    #[serde(default)]
    pub imu: ImuParams,
    /// Air data (`[emulator.air_data]`).
    #[serde(default)]
    pub air_data: AirDataParams,
    /// Initial condition.
    #[serde(default)]
    pub initial: InitialState,
    /// Optional wind step.
    #[serde(default)]
    pub wind: Option<WindParams>,
    /// SYNC periods without a valid FIN_CMD before the servo's safe state. Default 5.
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

impl Default for MissileParams {
    fn default() -> Self {
        MissileParams {
            servo: FinServoParams::default(),
            airframe: AirframeParams::default(),
            imu: ImuParams::default(),
            air_data: AirDataParams::default(),
            initial: InitialState::default(),
            wind: None,
            watchdog_cycles: default_watchdog(),
            e2e_failure_limit: default_e2e_limit(),
            recovery_cycles: default_recovery(),
        }
    }
}

impl MissileParams {
    /// Check every field; names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.rig_params().validate()?;
        self.airframe.validate()?;
        self.imu.validate()?;
        self.air_data.validate()?;
        finite("initial.alpha_rad", self.initial.alpha_rad)?;
        ParamError::check(
            self.initial.alpha_rad.abs() < 0.5,
            "initial.alpha_rad",
            self.initial.alpha_rad,
            "must be within ±0.5 rad",
        )?;
        finite("initial.q_radps", self.initial.q_radps)?;
        ParamError::check(
            self.initial.mach.is_finite() && (0.5..=6.0).contains(&self.initial.mach),
            "initial.mach",
            self.initial.mach,
            "must be within 0.5..6",
        )?;
        if let Some(w) = &self.wind {
            finite("wind.t_s", w.t_s)?;
            ParamError::check(w.t_s >= 0.0, "wind.t_s", w.t_s, "must be >= 0")?;
            ParamError::check(
                w.alpha_step_rad.is_finite() && w.alpha_step_rad.abs() < 0.5,
                "wind.alpha_step_rad",
                w.alpha_step_rad,
                "must be within ±0.5 rad",
            )?;
        }
        Ok(())
    }

    /// The fin rig's part (servo and watchdog; its accelerometer is unused).
    pub fn rig_params(&self) -> FinRigParams {
        FinRigParams {
            servo: self.servo.clone(),
            watchdog_cycles: self.watchdog_cycles,
            e2e_failure_limit: self.e2e_failure_limit,
            recovery_cycles: self.recovery_cycles,
            ..FinRigParams::default()
        }
    }
}

/// Everything a [`MissileWorld`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct MissileConfig {
    /// The `[emulator]` table.
    pub params: MissileParams,
    /// Send FIN_FB.
    pub emulate_servo: bool,
    /// Send MISSILE_IMU.
    pub emulate_imu: bool,
    /// Send MISSILE_AIR_DATA.
    pub emulate_air_data: bool,
    /// SYNC period, s.
    pub cycle_s: f64,
    /// Scenario seed.
    pub seed: u64,
}

/// Counters of the missile world (monotonic).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MissileStats {
    /// The fin rig's counters.
    pub rig: RigStats,
    /// MISSILE_IMU frames sent.
    pub imu_sent: u64,
    /// MISSILE_AIR_DATA frames sent.
    pub air_data_sent: u64,
    /// IMU samples with a clipped channel.
    pub imu_saturated: u64,
    /// 1 once the airframe departed (see the module doc).
    pub departed: u64,
}

struct Physics {
    model: AirframeModel,
    x: AirframeState,
    x_a_m: f64,
    wind: Option<WindParams>,
    wind_done: bool,
    departed: bool,
    eta: Channel,
    q: Channel,
    mach: Channel,
    qbar: Channel,
}

impl Physics {
    fn step(&mut self, servo: &FinServo) {
        if self.departed {
            return;
        }
        let h = servo.params().step_s;
        let d = servo.angle_rad();
        self.x = self.model.rk4(&self.x, d, h);
        if let Some(w) = &self.wind {
            if !self.wind_done && servo.time_s() >= w.t_s {
                self.x.alpha_rad += w.alpha_step_rad;
                self.wind_done = true;
            }
        }
        let x = self.x;
        if !(x.alpha_rad.is_finite() && x.q_radps.is_finite() && x.mach.is_finite())
            || x.alpha_rad.abs() > std::f64::consts::FRAC_PI_2
            || x.mach < 0.1
        {
            self.departed = true;
            return;
        }
        self.eta.step(self.model.normal_accel_g(&x, d, self.x_a_m));
        self.q.step(x.q_radps);
        self.mach.step(x.mach);
        self.qbar.step(self.model.params.dyn_pressure_pa(x.mach));
    }
}

/// Salts of the noise streams (independent of other seeded processes).
const IMU_SEED_SALT: u64 = 0x1A0_0000_0000_0183;
const AIR_SEED_SALT: u64 = 0x1A0_0000_0000_0184;

/// The fin servo, airframe, inertial unit and air data as one bus node.
pub struct MissileWorld {
    cfg: MissileConfig,
    rig: FinRig,
    phys: Physics,
    imu_rng: ChaCha8Rng,
    air_rng: ChaCha8Rng,
    imu_counter: u8,
    air_counter: u8,
    stats: MissileStats,
}

impl MissileWorld {
    /// Build the world at the initial condition, fin at zero, sensors settled.
    pub fn new(cfg: MissileConfig) -> Result<Self, ParamError> {
        cfg.params.validate()?;
        positive("cycle_s", cfg.cycle_s)?;
        let p = &cfg.params;
        let rig = FinRig::new(FinRigConfig {
            params: p.rig_params(),
            emulate_servo: cfg.emulate_servo,
            emulate_accel: false,
            cycle_s: cfg.cycle_s,
            seed: cfg.seed,
        })?;
        let model = AirframeModel::new(&p.airframe)?;
        let h = p.servo.step_s;
        let fs = 1.0 / cfg.cycle_s;
        let i = &p.imu;
        let ad = &p.air_data;
        let x = AirframeState {
            alpha_rad: p.initial.alpha_rad,
            q_radps: p.initial.q_radps,
            mach: p.initial.mach,
        };
        let mut phys = Physics {
            x_a_m: i.x_a_m,
            wind: p.wind.clone(),
            wind_done: false,
            departed: false,
            eta: Channel::new(
                i.bandwidth_hz,
                h,
                i.accel_noise_g_rthz,
                fs,
                i.accel_bias_g,
                i.accel_range_g,
            ),
            q: Channel::new(
                i.bandwidth_hz,
                h,
                i.rate_noise_radps_rthz,
                fs,
                i.rate_bias_radps,
                i.rate_range_radps,
            ),
            mach: Channel::new(
                ad.bandwidth_hz,
                h,
                ad.mach_noise_rthz,
                fs,
                ad.mach_bias,
                6.5,
            ),
            qbar: Channel::new(ad.bandwidth_hz, h, 0.0, fs, 0.0, 655_000.0),
            model,
            x,
        };
        phys.eta.settle(phys.model.normal_accel_g(&x, 0.0, i.x_a_m));
        phys.q.settle(x.q_radps);
        phys.mach.settle(x.mach);
        phys.qbar.settle(phys.model.params.dyn_pressure_pa(x.mach));
        Ok(MissileWorld {
            imu_rng: rng(cfg.seed ^ IMU_SEED_SALT),
            air_rng: rng(cfg.seed ^ AIR_SEED_SALT),
            cfg,
            rig,
            phys,
            imu_counter: 0,
            air_counter: 0,
            stats: MissileStats::default(),
        })
    }

    /// The airframe's true state.
    pub fn state(&self) -> AirframeState {
        self.phys.x
    }
    /// The airframe model in effect.
    pub fn model(&self) -> &AirframeModel {
        &self.phys.model
    }
    /// The fin rig (servo, watchdog).
    pub fn rig(&self) -> &FinRig {
        &self.rig
    }
    /// Counters so far.
    pub fn stats(&self) -> MissileStats {
        MissileStats {
            rig: self.rig.stats(),
            departed: u64::from(self.phys.departed),
            ..self.stats
        }
    }
    /// Rig events waiting to be drained.
    pub fn events(&mut self) -> &mut EventQueue {
        self.rig.events()
    }
    /// The configuration.
    pub fn config(&self) -> &MissileConfig {
        &self.cfg
    }

    fn physics_to(&mut self, t_ns: u64) {
        let phys = &mut self.phys;
        self.rig
            .advance_physics_with(t_ns, |servo| phys.step(servo));
    }

    fn on_sync(&mut self, out: &mut Outbox) {
        if self.cfg.emulate_imu {
            let (eta, s1) = self.phys.eta.sample(&mut self.imu_rng);
            let (q, s2) = self.phys.q.sample(&mut self.imu_rng);
            let msg = MissileImu {
                imu_saturated: s1 || s2,
                normal_accel_g: eta,
                pitch_rate_radps: q,
            };
            out.push(msg.encode(self.imu_counter));
            self.imu_counter = (self.imu_counter + 1) % 16;
            self.stats.imu_sent += 1;
            self.stats.imu_saturated += u64::from(s1 || s2);
        }
        if self.cfg.emulate_air_data {
            let (m, _) = self.phys.mach.sample(&mut self.air_rng);
            let msg = MissileAirData {
                air_data_valid: !self.phys.departed,
                mach: m.max(0.0),
                dyn_pressure_pa: self.phys.qbar.filtered().max(0.0),
            };
            out.push(msg.encode(self.air_counter));
            self.air_counter = (self.air_counter + 1) % 16;
            self.stats.air_data_sent += 1;
        }
    }
}

impl BusNode for MissileWorld {
    fn name(&self) -> &str {
        "missile"
    }

    fn advance_to(&mut self, t_ns: u64, out: &mut Outbox) {
        self.physics_to(t_ns);
        self.rig.advance_to(t_ns, out);
    }

    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        self.physics_to(rx.mono_ns);
        self.rig.on_frame(rx, out);
        let f = &rx.frame;
        if !f.is_error() && !f.is_extended() && !f.is_remote() && f.id() == Sync::ID {
            self.on_sync(out);
        }
    }

    fn max_step_ns(&self) -> u64 {
        self.rig.max_step_ns()
    }
}
