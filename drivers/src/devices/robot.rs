//! Host-side drivers of the car-like robot: the drive-wheel motor
//! (ROBOT_DRIVE_FB in, ROBOT_DRIVE_CMD out), the steering motor
//! (ROBOT_STEER_FB in, ROBOT_STEER_CMD out) and the pose sensor
//! (ROBOT_POSE_XY and ROBOT_POSE_ANG in), all E2E checked.
//!
//! A non-finite or missing rate command sends the safe command (enable off,
//! rate 0); the runner sets `drive_enable` / `steer_enable` for the run.

use super::{flag, put, DeviceDriver, DriverHealth, RxOutcome, RxTracker};
use crate::frame::RxFrame;
use crate::node::Outbox;
use crate::protocol::{
    ProtocolError, RobotDriveCmd, RobotDriveFb, RobotPoseAng, RobotPoseXy, RobotSteerCmd,
    RobotSteerFb,
};

const DRIVE_STATE: &[&str] = &[
    "wheel_counts",
    "wheel_rate_radps",
    "drive_safe_state",
    "drive_at_limit",
];
const DRIVE_CMD: &[&str] = &["wheel_rate_cmd_radps", "drive_enable"];
const DRIVE_RX: &[u32] = &[RobotDriveFb::ID];
const STEER_STATE: &[&str] = &[
    "steer_counts",
    "steer_rate_radps",
    "steer_safe_state",
    "steer_at_limit",
];
const STEER_CMD: &[&str] = &["steer_rate_cmd_radps", "steer_enable"];
const STEER_RX: &[u32] = &[RobotSteerFb::ID];
const POSE_STATE: &[&str] = &[
    "pose_x_m",
    "pose_y_m",
    "pose_theta_rad",
    "pose_steer_rad",
    "pose_valid",
];
const POSE_RX: &[u32] = &[RobotPoseXy::ID, RobotPoseAng::ID];

/// The drive-wheel motor: state `wheel_counts` (encoder), `wheel_rate_radps`,
/// `drive_safe_state`, `drive_at_limit`; commands `wheel_rate_cmd_radps`,
/// `drive_enable`.
#[derive(Debug, Clone)]
pub struct RobotDriveDriver {
    name: String,
    rx: RxTracker,
    tx_counter: u8,
}

impl RobotDriveDriver {
    /// A driver named `name`.
    pub fn new(name: impl Into<String>) -> Self {
        RobotDriveDriver {
            name: name.into(),
            rx: RxTracker::default(),
            tx_counter: 0,
        }
    }
}

impl DeviceDriver for RobotDriveDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        DRIVE_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        DRIVE_CMD
    }
    fn rx_ids(&self) -> &'static [u32] {
        DRIVE_RX
    }
    fn begin_cycle(&mut self) {
        self.rx.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let (fb, counter) = RobotDriveFb::decode(&rx.frame).inspect_err(|e| self.rx.error(e))?;
        let outcome = self.rx.accept(counter);
        if outcome != RxOutcome::Repeated {
            put(state, 0, fb.wheel_counts);
            put(state, 1, fb.wheel_rate_radps);
            put(state, 2, flag(fb.drive_safe_state));
            put(state, 3, flag(fb.drive_at_limit));
        }
        Ok(outcome)
    }
    fn cycle_complete(&self) -> bool {
        self.rx.complete()
    }
    fn end_rx(&mut self) -> DriverHealth {
        self.rx.end_rx()
    }
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox) {
        let rate = commands.first().copied().unwrap_or(f64::NAN);
        let enable = commands.get(1).copied().unwrap_or(0.0);
        let cmd = if rate.is_finite() {
            RobotDriveCmd {
                drive_enable: enable >= 0.5,
                wheel_rate_cmd_radps: rate,
            }
        } else {
            RobotDriveCmd {
                drive_enable: false,
                wheel_rate_cmd_radps: 0.0,
            }
        };
        out.push(cmd.encode(self.tx_counter));
        self.tx_counter = (self.tx_counter + 1) % crate::protocol::e2e::COUNTER_MODULUS;
    }
    fn safe_commands(&self, commands: &mut [f64]) {
        put(commands, 0, 0.0);
        put(commands, 1, 0.0);
    }
}

/// The steering motor: state `steer_counts` (encoder on the steering axis),
/// `steer_rate_radps`, `steer_safe_state`, `steer_at_limit`; commands
/// `steer_rate_cmd_radps`, `steer_enable`.
#[derive(Debug, Clone)]
pub struct RobotSteerDriver {
    name: String,
    rx: RxTracker,
    tx_counter: u8,
}

impl RobotSteerDriver {
    /// A driver named `name`.
    pub fn new(name: impl Into<String>) -> Self {
        RobotSteerDriver {
            name: name.into(),
            rx: RxTracker::default(),
            tx_counter: 0,
        }
    }
}

impl DeviceDriver for RobotSteerDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        STEER_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        STEER_CMD
    }
    fn rx_ids(&self) -> &'static [u32] {
        STEER_RX
    }
    fn begin_cycle(&mut self) {
        self.rx.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let (fb, counter) = RobotSteerFb::decode(&rx.frame).inspect_err(|e| self.rx.error(e))?;
        let outcome = self.rx.accept(counter);
        if outcome != RxOutcome::Repeated {
            put(state, 0, fb.steer_counts);
            put(state, 1, fb.steer_rate_radps);
            put(state, 2, flag(fb.steer_safe_state));
            put(state, 3, flag(fb.steer_at_limit));
        }
        Ok(outcome)
    }
    fn cycle_complete(&self) -> bool {
        self.rx.complete()
    }
    fn end_rx(&mut self) -> DriverHealth {
        self.rx.end_rx()
    }
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox) {
        let rate = commands.first().copied().unwrap_or(f64::NAN);
        let enable = commands.get(1).copied().unwrap_or(0.0);
        let cmd = if rate.is_finite() {
            RobotSteerCmd {
                steer_enable: enable >= 0.5,
                steer_rate_cmd_radps: rate,
            }
        } else {
            RobotSteerCmd {
                steer_enable: false,
                steer_rate_cmd_radps: 0.0,
            }
        };
        out.push(cmd.encode(self.tx_counter));
        self.tx_counter = (self.tx_counter + 1) % crate::protocol::e2e::COUNTER_MODULUS;
    }
    fn safe_commands(&self, commands: &mut [f64]) {
        put(commands, 0, 0.0);
        put(commands, 1, 0.0);
    }
}

/// The pose sensor: state `pose_x_m`, `pose_y_m`, `pose_theta_rad`,
/// `pose_steer_rad`, `pose_valid`; fresh when both frames arrived.
#[derive(Debug, Clone)]
pub struct RobotPoseDriver {
    name: String,
    xy: RxTracker,
    ang: RxTracker,
}

impl RobotPoseDriver {
    /// A driver named `name`.
    pub fn new(name: impl Into<String>) -> Self {
        RobotPoseDriver {
            name: name.into(),
            xy: RxTracker::default(),
            ang: RxTracker::default(),
        }
    }
}

impl DeviceDriver for RobotPoseDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        POSE_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn rx_ids(&self) -> &'static [u32] {
        POSE_RX
    }
    fn begin_cycle(&mut self) {
        self.xy.begin_cycle();
        self.ang.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        if rx.frame.id() == RobotPoseXy::ID {
            let (m, counter) = RobotPoseXy::decode(&rx.frame).inspect_err(|e| self.xy.error(e))?;
            let outcome = self.xy.accept(counter);
            if outcome != RxOutcome::Repeated {
                put(state, 0, m.pose_x_m);
                put(state, 1, m.pose_y_m);
                put(state, 4, flag(m.pose_valid));
            }
            Ok(outcome)
        } else {
            let (m, counter) =
                RobotPoseAng::decode(&rx.frame).inspect_err(|e| self.ang.error(e))?;
            let outcome = self.ang.accept(counter);
            if outcome != RxOutcome::Repeated {
                put(state, 2, m.pose_theta_rad);
                put(state, 3, m.pose_steer_rad);
            }
            Ok(outcome)
        }
    }
    fn cycle_complete(&self) -> bool {
        self.xy.complete() && self.ang.complete()
    }
    fn end_rx(&mut self) -> DriverHealth {
        let a = self.xy.end_rx();
        let b = self.ang.end_rx();
        DriverHealth {
            fresh: a.fresh && b.fresh,
            stale_cycles: a.stale_cycles.max(b.stale_cycles),
            lost_frames: a.lost_frames + b.lost_frames,
            repeated_frames: a.repeated_frames + b.repeated_frames,
            crc_errors: a.crc_errors + b.crc_errors,
            length_errors: a.length_errors + b.length_errors,
        }
    }
    fn encode_commands(&mut self, _commands: &[f64], _out: &mut Outbox) {}
    fn safe_commands(&self, _commands: &mut [f64]) {}
}
