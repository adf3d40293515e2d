//! The car-like robot's emulated devices (issue 6) as one [`BusNode`]: the
//! drive-wheel motor (node RobotDrive), the steering motor (RobotSteer) and a
//! pose sensor (RobotPose), sharing the kinematics (83) of [`car`].
//!
//! - **physics** in [`BusNode::advance_to`]: whole steps of `step_s` on the
//!   bus clock: both drives' velocity loops ([`motor`]), then one RK4 step of
//!   (83) with the drives' rates;
//! - **SYNC** (0x080) samples every device: ROBOT_DRIVE_FB (wheel encoder
//!   count, wheel rate), ROBOT_STEER_FB (steering-axis encoder count from φ_c,
//!   steering rate), ROBOT_POSE_XY and ROBOT_POSE_ANG (pose + Gaussian noise),
//!   each with its own rolling counter;
//! - **ROBOT_DRIVE_CMD** / **ROBOT_STEER_CMD** are E2E-checked and watched
//!   per drive ([`channel`]): in the safe state the drive's rate command is 0.
//!
//! Events go to the fin rig's fixed-capacity [`EventQueue`]; nothing here
//! allocates after construction and no frame panics.

pub mod car;
pub mod channel;
pub mod motor;

use drivers::frame::RxFrame;
use drivers::protocol::{
    ProtocolError, RobotDriveCmd, RobotDriveFb, RobotPoseAng, RobotPoseXy, RobotSteerCmd,
    RobotSteerFb, Sync,
};
use drivers::{BusNode, Outbox};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

use crate::fin_rig::{E2eFailure, EventQueue, RigEvent, RigEventKind};
use crate::params::{finite, non_negative, positive, ParamError};
use car::Car;
use channel::{Channel, WatchdogLimits};
use motor::{Motor, MotorParams};

/// Pose sensor noise (`[emulator.pose]`), standard deviations per sample.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSensorParams {
    /// σ of x_c and y_c (m).
    pub noise_xy_m: f64,
    /// σ of θ_c (rad).
    pub noise_theta_rad: f64,
    /// σ of φ_c (rad).
    pub noise_steer_rad: f64,
}

/// The robot's `[emulator]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotParams {
    /// Driving-wheel radius ρ_c (m).
    pub wheel_radius_m: f64,
    /// Distance between the wheel axles l_c (m).
    pub wheel_base_m: f64,
    /// Steering stop (rad), inside (0, π/2).
    pub steer_limit_rad: f64,
    /// Initial pose [x_c m, y_c m, θ_c rad, φ_c rad].
    pub initial_pose: [f64; 4],
    /// Physics step (s).
    pub step_s: f64,
    /// Drive wheel motor.
    pub drive: MotorParams,
    /// Steering motor.
    pub steer: MotorParams,
    /// Pose sensor.
    pub pose: PoseSensorParams,
    /// SYNC periods without a valid command before a drive's safe state.
    pub watchdog_cycles: u32,
    /// Consecutive E2E failures before a drive's safe state.
    pub e2e_failure_limit: u32,
    /// Consecutive valid commands that end the safe state.
    pub recovery_cycles: u32,
}

impl RobotParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("wheel_radius_m", self.wheel_radius_m)?;
        positive("wheel_base_m", self.wheel_base_m)?;
        ParamError::check(
            self.steer_limit_rad > 0.0 && self.steer_limit_rad < std::f64::consts::FRAC_PI_2,
            "steer_limit_rad",
            self.steer_limit_rad,
            "must be inside (0, π/2)",
        )?;
        for (f, v) in [
            ("initial_pose[0]", self.initial_pose[0]),
            ("initial_pose[1]", self.initial_pose[1]),
            ("initial_pose[2]", self.initial_pose[2]),
        ] {
            finite(f, v)?;
        }
        ParamError::check(
            self.initial_pose[3].abs() <= self.steer_limit_rad,
            "initial_pose[3]",
            self.initial_pose[3],
            "must be within the steering stop",
        )?;
        positive("step_s", self.step_s)?;
        self.drive.validate([
            "drive.tau_s",
            "drive.rate_max_radps",
            "drive.accel_max_radps2",
            "drive.counts_per_rev",
        ])?;
        self.steer.validate([
            "steer.tau_s",
            "steer.rate_max_radps",
            "steer.accel_max_radps2",
            "steer.counts_per_rev",
        ])?;
        non_negative("pose.noise_xy_m", self.pose.noise_xy_m)?;
        non_negative("pose.noise_theta_rad", self.pose.noise_theta_rad)?;
        non_negative("pose.noise_steer_rad", self.pose.noise_steer_rad)?;
        for (f, v) in [
            ("watchdog_cycles", self.watchdog_cycles),
            ("e2e_failure_limit", self.e2e_failure_limit),
            ("recovery_cycles", self.recovery_cycles),
        ] {
            ParamError::check(v >= 1, f, v.into(), "must be >= 1")?;
        }
        Ok(())
    }
}

/// What the world needs beyond its table.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotConfig {
    /// The `[emulator]` table.
    pub params: RobotParams,
    /// Emulate the drive motor / steering motor / pose sensor.
    pub emulate: [bool; 3],
    /// The SYNC period (s): the watchdog's time backstop.
    pub cycle_s: f64,
    /// Seed of the pose noise.
    pub seed: u64,
}

/// Counters (monotonic).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RobotStats {
    /// Command frames applied (both drives).
    pub commands_ok: u64,
    /// Command frames with a bad CRC.
    pub crc_errors: u64,
    /// Repeated or jumping counters.
    pub counter_errors: u64,
    /// Undecodable command frames.
    pub malformed_frames: u64,
    /// Watchdog trips (both drives).
    pub watchdog_trips: u64,
    /// SYNCs received.
    pub syncs: u64,
    /// Physics steps with the steering stop engaged.
    pub steer_stop_steps: u64,
}

const POSE_SEED_SALT: u64 = 0x0B07_5E05_0000_0006;

/// The robot's devices on one bus node; see the module doc.
pub struct RobotWorld {
    cfg: RobotConfig,
    car: Car,
    drive: Motor,
    steer: Motor,
    ch: [Channel; 2],
    rng: ChaCha8Rng,
    step_ns: u64,
    steps: u64,
    backstop_ns: u64,
    origin_ns: Option<u64>,
    now_ns: u64,
    last_valid_ns: [u64; 2],
    tx_counter: [u8; 4],
    stop_latch: bool,
    stats: RobotStats,
    events: EventQueue,
    /// The drive-wheel and steering motors as CiA 402 drives (issue 8), or
    /// None for the private-DBC motors.
    canopen: Option<Box<CanopenMotors>>,
}

/// The robot's two motors as emulated CiA 402 drives ([`crate::canopen`]).
pub struct CanopenMotors {
    /// The drive-wheel motor's drive.
    pub drive: crate::canopen::CanopenDevice<crate::canopen::Cia402Drive>,
    /// The steering motor's drive.
    pub steer: crate::canopen::CanopenDevice<crate::canopen::Cia402Drive>,
    scratch: Outbox,
}

impl RobotWorld {
    /// The same world with its motors as CiA 402 drives `drive_node` and
    /// `steer_node` (CSV, PDOs as in `eds/hilbench-drive.eds`), each with the
    /// motor model of `[emulator.drive]` / `[emulator.steer]` at `step_s`.
    /// The pose sensor stays on the private DBC.
    pub fn with_canopen_drives(
        mut self,
        drive_node: u32,
        steer_node: u32,
        position_gain_per_s: f64,
    ) -> Result<Self, crate::canopen::DeviceError> {
        let p = &self.cfg.params;
        let mk = |name: &str, id: u32, motor: &MotorParams| {
            crate::canopen::drive_node(
                name,
                id,
                crate::canopen::DriveParams {
                    motor: motor.clone(),
                    step_s: p.step_s,
                    position_gain_per_s,
                },
            )
        };
        let drive = mk("robot_drive", drive_node, &p.drive)?;
        let steer = mk("robot_steer", steer_node, &p.steer)?;
        self.canopen = Some(Box::new(CanopenMotors {
            drive,
            steer,
            scratch: Outbox::new(),
        }));
        Ok(self)
    }

    fn flush_canopen(&mut self, out: &mut Outbox) {
        if let Some(c) = self.canopen.as_mut() {
            for f in c.scratch.frames() {
                out.push(*f);
            }
            c.scratch.clear();
        }
    }

    /// Robot at its initial pose, drives at rest. Fails naming the bad field.
    pub fn new(cfg: RobotConfig) -> Result<Self, ParamError> {
        cfg.params.validate()?;
        positive("cycle_s", cfg.cycle_s)?;
        let p = &cfg.params;
        let step_ns = (p.step_s * 1e9).round() as u64;
        positive("step_s", step_ns as f64)?;
        let lim = WatchdogLimits {
            watchdog_cycles: p.watchdog_cycles,
            e2e_failure_limit: p.e2e_failure_limit,
            recovery_cycles: p.recovery_cycles,
        };
        let cycle_ns = (cfg.cycle_s * 1e9).round() as u64;
        Ok(RobotWorld {
            car: Car {
                wheel_radius_m: p.wheel_radius_m,
                wheel_base_m: p.wheel_base_m,
                steer_limit_rad: p.steer_limit_rad,
                pose: p.initial_pose,
            },
            drive: Motor::new(p.drive.clone()),
            steer: Motor::new(p.steer.clone()),
            ch: [Channel::new(lim), Channel::new(lim)],
            rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ POSE_SEED_SALT),
            step_ns,
            steps: 0,
            backstop_ns: cycle_ns.saturating_mul(u64::from(p.watchdog_cycles) + 1),
            origin_ns: None,
            now_ns: 0,
            last_valid_ns: [0; 2],
            tx_counter: [0; 4],
            stop_latch: false,
            stats: RobotStats::default(),
            events: EventQueue::new(),
            canopen: None,
            cfg,
        })
    }

    /// True pose [x_c, y_c, θ_c, φ_c].
    pub fn pose(&self) -> [f64; 4] {
        self.car.pose
    }
    /// Counters.
    /// The two CiA 402 drives, when the motors are CANopen drives.
    pub fn canopen_drives(&self) -> Option<&CanopenMotors> {
        self.canopen.as_deref()
    }

    pub fn stats(&self) -> RobotStats {
        self.stats
    }
    /// Events waiting.
    pub fn events(&mut self) -> &mut EventQueue {
        &mut self.events
    }

    fn push(&mut self, kind: Option<RigEventKind>) {
        if let Some(kind) = kind {
            if matches!(kind, RigEventKind::WatchdogTripped(_)) {
                self.stats.watchdog_trips += 1;
            }
            self.events.push(RigEvent {
                t_ns: self.now_ns,
                kind,
            });
        }
    }

    fn apply(&mut self) {
        self.drive.set_command(self.ch[0].command());
        self.steer.set_command(self.ch[1].command());
    }

    fn physics_to(&mut self, t_ns: u64) {
        let origin = match self.origin_ns {
            Some(o) => o,
            None => {
                self.origin_ns = Some(t_ns);
                self.now_ns = t_ns;
                self.last_valid_ns = [t_ns; 2];
                return;
            }
        };
        if t_ns <= self.now_ns {
            return;
        }
        self.now_ns = t_ns;
        let target = (t_ns - origin) / self.step_ns;
        let h = self.cfg.params.step_s;
        while self.steps < target {
            let (wheel, steer) = match self.canopen.as_mut() {
                Some(c) => {
                    let t = origin + (self.steps + 1) * self.step_ns;
                    c.drive.advance_to(t, &mut c.scratch);
                    c.steer.advance_to(t, &mut c.scratch);
                    (c.drive.app().rate_radps(), c.steer.app().rate_radps())
                }
                None => {
                    self.drive.step(h);
                    self.steer.step(h);
                    (self.drive.rate_radps(), self.steer.rate_radps())
                }
            };
            let stop = self.car.step(wheel, steer, h);
            if stop {
                self.stats.steer_stop_steps += 1;
            }
            self.stop_latch |= stop;
            self.steps += 1;
        }
    }

    fn next_counter(&mut self, i: usize) -> u8 {
        let c = self.tx_counter[i];
        self.tx_counter[i] = (c + 1) % 16;
        c
    }

    fn on_sync(&mut self, out: &mut Outbox) {
        self.stats.syncs += 1;
        let dbc_motors = self.canopen.is_none();
        if dbc_motors {
            for i in 0..2 {
                let ev = self.ch[i].on_sync();
                self.push(ev);
            }
            self.apply();
        }
        if self.cfg.emulate[0] && dbc_motors {
            let fb = RobotDriveFb {
                drive_safe_state: self.ch[0].safe_state(),
                drive_at_limit: self.drive.at_limit(),
                wheel_counts: f64::from(self.drive.counts()),
                wheel_rate_radps: self.drive.rate_radps(),
            };
            let c = self.next_counter(0);
            out.push(fb.encode(c));
        }
        if self.cfg.emulate[1] && dbc_motors {
            let cpr = self.cfg.params.steer.counts_per_rev;
            let counts = (self.car.pose[3] * cpr / std::f64::consts::TAU).floor();
            let fb = RobotSteerFb {
                steer_safe_state: self.ch[1].safe_state(),
                steer_at_limit: self.steer.at_limit() || self.stop_latch,
                steer_counts: counts,
                steer_rate_radps: self.steer.rate_radps(),
            };
            let c = self.next_counter(1);
            out.push(fb.encode(c));
        }
        self.stop_latch = false;
        if self.cfg.emulate[2] {
            let n = &self.cfg.params.pose;
            let mut g = || -> f64 { StandardNormal.sample(&mut self.rng) };
            let (gx, gy, gt, gs) = (g(), g(), g(), g());
            let p = self.car.pose;
            let xy = RobotPoseXy {
                pose_valid: true,
                pose_x_m: p[0] + n.noise_xy_m * gx,
                pose_y_m: p[1] + n.noise_xy_m * gy,
            };
            let ang = RobotPoseAng {
                pose_theta_rad: p[2] + n.noise_theta_rad * gt,
                pose_steer_rad: p[3] + n.noise_steer_rad * gs,
            };
            let c = self.next_counter(2);
            out.push(xy.encode(c));
            let c = self.next_counter(3);
            out.push(ang.encode(c));
        }
    }

    fn on_command(&mut self, i: usize, rx: &RxFrame) {
        let decoded = if i == 0 {
            RobotDriveCmd::decode(&rx.frame)
                .map(|(m, c)| (c, m.drive_enable, m.wheel_rate_cmd_radps))
        } else {
            RobotSteerCmd::decode(&rx.frame)
                .map(|(m, c)| (c, m.steer_enable, m.steer_rate_cmd_radps))
        };
        match decoded {
            Ok((counter, enable, value)) => {
                let (applied, ev) = self.ch[i].on_frame(counter, enable, value);
                if applied {
                    self.stats.commands_ok += 1;
                    self.last_valid_ns[i] = self.now_ns;
                }
                if ev
                    .iter()
                    .flatten()
                    .any(|e| matches!(e, RigEventKind::E2eFailure(_)))
                    || !applied
                {
                    self.stats.counter_errors += 1;
                }
                for e in ev {
                    self.push(e);
                }
            }
            Err(e) => {
                let what = match e {
                    ProtocolError::CrcMismatch { .. } => {
                        self.stats.crc_errors += 1;
                        E2eFailure::Crc
                    }
                    _ => {
                        self.stats.malformed_frames += 1;
                        E2eFailure::Malformed
                    }
                };
                let ev = self.ch[i].on_failure(what);
                for e in ev {
                    self.push(e);
                }
            }
        }
        self.apply();
    }
}

impl BusNode for RobotWorld {
    fn name(&self) -> &str {
        "robot"
    }

    fn advance_to(&mut self, t_ns: u64, out: &mut Outbox) {
        self.physics_to(t_ns);
        if self.canopen.is_some() {
            // CiA 402 drives: their own heartbeat and state machine, no DBC watchdog.
            self.flush_canopen(out);
            return;
        }
        for i in 0..2 {
            // Backstop should SYNC stop: no valid command for watchdog_cycles + 1 cycles.
            if self.ch[i]
                .on_time_check(self.now_ns.saturating_sub(self.last_valid_ns[i]) > self.backstop_ns)
            {
                self.stats.watchdog_trips += 1;
                self.events.push(RigEvent {
                    t_ns: self.now_ns,
                    kind: RigEventKind::WatchdogTripped(crate::fin_rig::TripReason::CommandTimeout),
                });
                self.apply();
            }
        }
    }

    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        self.physics_to(rx.mono_ns);
        let f = &rx.frame;
        if f.is_error() || f.is_extended() {
            return;
        }
        if let Some(c) = self.canopen.as_mut() {
            c.drive.on_frame(rx, &mut c.scratch);
            c.steer.on_frame(rx, &mut c.scratch);
            self.flush_canopen(out);
            if f.id() == Sync::ID && !f.is_remote() {
                self.on_sync(out);
            }
            return;
        }
        if f.id() == Sync::ID {
            if !f.is_remote() {
                self.on_sync(out);
            }
        } else if f.id() == RobotDriveCmd::ID && self.cfg.emulate[0] {
            self.on_command(0, rx);
        } else if f.id() == RobotSteerCmd::ID && self.cfg.emulate[1] {
            self.on_command(1, rx);
        }
    }

    fn max_step_ns(&self) -> u64 {
        (self.cfg.cycle_s * 1e9).round() as u64
    }
}
