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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices::slot_index;
    use crate::frame::{CanFrame, TimestampSource};

    fn rx(frame: CanFrame) -> RxFrame {
        RxFrame {
            frame,
            mono_ns: 0,
            wall_ns: 0,
            source: TimestampSource::Virtual,
        }
    }

    #[test]
    fn pose_is_fresh_only_with_both_frames_and_fills_its_slots() {
        let mut d = RobotPoseDriver::new("pose");
        let names = d.state_names();
        let mut state = vec![f64::NAN; names.len()];
        d.begin_cycle();
        let xy = RobotPoseXy {
            pose_valid: true,
            pose_x_m: -2.0,
            pose_y_m: 1.25,
        };
        assert_eq!(d.on_frame(&rx(xy.encode(0)), &mut state), Ok(RxOutcome::Ok));
        assert!(!d.cycle_complete());
        let ang = RobotPoseAng {
            pose_theta_rad: 1.2626,
            pose_steer_rad: -0.3,
        };
        assert_eq!(
            d.on_frame(&rx(ang.encode(0)), &mut state),
            Ok(RxOutcome::Ok)
        );
        assert!(d.cycle_complete());
        let get = |n: &str| slot_index(names, n).map(|i| state[i]).unwrap();
        assert!((get("pose_x_m") + 2.0).abs() <= 1e-5 && (get("pose_y_m") - 1.25).abs() <= 1e-5);
        assert!(
            (get("pose_theta_rad") - 1.2626).abs() <= 1e-6
                && (get("pose_steer_rad") + 0.3).abs() <= 5e-5
        );
        assert_eq!(get("pose_valid"), 1.0);
        assert!(d.end_rx().fresh);
        // Next cycle, only XY (repeated counter): not fresh, repeat counted.
        d.begin_cycle();
        assert_eq!(
            d.on_frame(&rx(xy.encode(0)), &mut state),
            Ok(RxOutcome::Repeated)
        );
        let h = d.end_rx();
        assert!(!h.fresh && h.repeated_frames == 1 && h.stale_cycles == 1);
        // A corrupted frame is refused and counted.
        let mut bad = ang.encode(1);
        bad.data_mut()[4] ^= 0x01;
        assert!(d.on_frame(&rx(bad), &mut state).is_err());
        assert_eq!(d.end_rx().crc_errors, 1);
    }

    #[test]
    fn drive_and_steer_commands_round_trip_and_nan_is_safe() {
        let mut d = RobotDriveDriver::new("drive");
        let mut out = Outbox::new();
        d.encode_commands(&[12.5, 1.0], &mut out);
        d.encode_commands(&[f64::NAN, 1.0], &mut out);
        let (c0, k0) = RobotDriveCmd::decode(&out.frames()[0]).unwrap();
        let (c1, k1) = RobotDriveCmd::decode(&out.frames()[1]).unwrap();
        assert!(c0.drive_enable && (c0.wheel_rate_cmd_radps - 12.5).abs() <= 0.002);
        assert!(!c1.drive_enable && c1.wheel_rate_cmd_radps == 0.0);
        assert_eq!((k0, k1), (0, 1));
        let mut s = RobotSteerDriver::new("steer");
        let mut out = Outbox::new();
        s.encode_commands(&[-0.75], &mut out);
        let (c, _) = RobotSteerCmd::decode(&out.frames()[0]).unwrap();
        // A missing enable slot reads as off.
        assert!(!c.steer_enable && (c.steer_rate_cmd_radps + 0.75).abs() <= 5e-4);
        let mut state = vec![f64::NAN; 4];
        let fb = RobotSteerFb {
            steer_safe_state: true,
            steer_at_limit: false,
            steer_counts: -1234.0,
            steer_rate_radps: 0.5,
        };
        assert_eq!(s.on_frame(&rx(fb.encode(3)), &mut state), Ok(RxOutcome::Ok));
        assert_eq!(state[0], -1234.0);
        assert_eq!(state[2], 1.0);
    }
}
