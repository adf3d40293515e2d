//! Host-side drivers of the car-like robot: the drive-wheel motor
//! (ROBOT_DRIVE_FB in, ROBOT_DRIVE_CMD out), the steering motor
//! (ROBOT_STEER_FB in, ROBOT_STEER_CMD out) and the pose sensor
//! (ROBOT_POSE_XY and ROBOT_POSE_ANG in), all E2E checked.
//!
//! A non-finite or missing rate command sends the safe command (enable off,
//! rate 0); the runner sets `drive_enable` / `steer_enable` for the run.

use super::e2e::{enable_and_set_point, safe_set_point, E2eDriver, E2eProfile};
use super::{flag, put};
use crate::frame::CanFrame;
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

/// The drive-wheel motor's mapping: ROBOT_DRIVE_FB in, ROBOT_DRIVE_CMD out.
#[derive(Debug, Clone, Copy)]
pub struct RobotDriveProfile;

/// The drive-wheel motor: state `wheel_counts` (encoder), `wheel_rate_radps`,
/// `drive_safe_state`, `drive_at_limit`; commands `wheel_rate_cmd_radps`,
/// `drive_enable`.
pub type RobotDriveDriver = E2eDriver<RobotDriveProfile>;

impl E2eProfile for RobotDriveProfile {
    const STATE: &'static [&'static str] = DRIVE_STATE;
    const COMMANDS: &'static [&'static str] = DRIVE_CMD;
    const RX: &'static [u32] = DRIVE_RX;
    type Feedback = RobotDriveFb;
    fn decode(_index: usize, frame: &CanFrame) -> Result<(RobotDriveFb, u8), ProtocolError> {
        RobotDriveFb::decode(frame)
    }
    fn put(fb: &RobotDriveFb, state: &mut [f64]) {
        put(state, 0, fb.wheel_counts);
        put(state, 1, fb.wheel_rate_radps);
        put(state, 2, flag(fb.drive_safe_state));
        put(state, 3, flag(fb.drive_at_limit));
    }
    fn encode(commands: &[f64], counter: u8) -> Option<CanFrame> {
        let (drive_enable, wheel_rate_cmd_radps) = enable_and_set_point(commands);
        let cmd = RobotDriveCmd {
            drive_enable,
            wheel_rate_cmd_radps,
        };
        Some(cmd.encode(counter))
    }
    fn safe(commands: &mut [f64]) {
        safe_set_point(commands);
    }
}

/// The steering motor's mapping: ROBOT_STEER_FB in, ROBOT_STEER_CMD out.
#[derive(Debug, Clone, Copy)]
pub struct RobotSteerProfile;

/// The steering motor: state `steer_counts` (encoder on the steering axis),
/// `steer_rate_radps`, `steer_safe_state`, `steer_at_limit`; commands
/// `steer_rate_cmd_radps`, `steer_enable`.
pub type RobotSteerDriver = E2eDriver<RobotSteerProfile>;

impl E2eProfile for RobotSteerProfile {
    const STATE: &'static [&'static str] = STEER_STATE;
    const COMMANDS: &'static [&'static str] = STEER_CMD;
    const RX: &'static [u32] = STEER_RX;
    type Feedback = RobotSteerFb;
    fn decode(_index: usize, frame: &CanFrame) -> Result<(RobotSteerFb, u8), ProtocolError> {
        RobotSteerFb::decode(frame)
    }
    fn put(fb: &RobotSteerFb, state: &mut [f64]) {
        put(state, 0, fb.steer_counts);
        put(state, 1, fb.steer_rate_radps);
        put(state, 2, flag(fb.steer_safe_state));
        put(state, 3, flag(fb.steer_at_limit));
    }
    fn encode(commands: &[f64], counter: u8) -> Option<CanFrame> {
        let (steer_enable, steer_rate_cmd_radps) = enable_and_set_point(commands);
        let cmd = RobotSteerCmd {
            steer_enable,
            steer_rate_cmd_radps,
        };
        Some(cmd.encode(counter))
    }
    fn safe(commands: &mut [f64]) {
        safe_set_point(commands);
    }
}

/// The pose sensor's mapping: ROBOT_POSE_XY and ROBOT_POSE_ANG in, each
/// E2E checked on its own; no commands.
#[derive(Debug, Clone, Copy)]
pub struct RobotPoseProfile;

/// One of the pose sensor's two messages.
#[derive(Debug, Clone, Copy)]
pub enum RobotPoseMessage {
    /// Position and validity.
    Xy(RobotPoseXy),
    /// Heading and steering angle.
    Ang(RobotPoseAng),
}

/// The pose sensor: state `pose_x_m`, `pose_y_m`, `pose_theta_rad`,
/// `pose_steer_rad`, `pose_valid`; fresh when both frames arrived.
pub type RobotPoseDriver = E2eDriver<RobotPoseProfile>;

impl E2eProfile for RobotPoseProfile {
    const STATE: &'static [&'static str] = POSE_STATE;
    const RX: &'static [u32] = POSE_RX;
    type Feedback = RobotPoseMessage;
    fn decode(index: usize, frame: &CanFrame) -> Result<(RobotPoseMessage, u8), ProtocolError> {
        if index == 0 {
            RobotPoseXy::decode(frame).map(|(m, c)| (RobotPoseMessage::Xy(m), c))
        } else {
            RobotPoseAng::decode(frame).map(|(m, c)| (RobotPoseMessage::Ang(m), c))
        }
    }
    fn put(m: &RobotPoseMessage, state: &mut [f64]) {
        match m {
            RobotPoseMessage::Xy(m) => {
                put(state, 0, m.pose_x_m);
                put(state, 1, m.pose_y_m);
                put(state, 4, flag(m.pose_valid));
            }
            RobotPoseMessage::Ang(m) => {
                put(state, 2, m.pose_theta_rad);
                put(state, 3, m.pose_steer_rad);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices::{slot_index, DeviceDriver, RxOutcome};
    use crate::frame::{RxFrame, TimestampSource};
    use crate::node::Outbox;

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
