//! Host-side driver of the fin servo: FIN_FB in, FIN_CMD out.

use super::e2e::{enable_and_set_point, safe_set_point, E2eDriver, E2eProfile};
#[cfg(doc)]
use super::DeviceDriver;
use super::{flag, put};
use crate::frame::CanFrame;
use crate::protocol::{FinCmd, FinFb, ProtocolError};

/// State slots: angle (rad, positive trailing edge down), rate (rad/s), and
/// the servo's flags as 0.0/1.0; `fin_cmd_echo_rad` is the last command the
/// servo accepted (rad).
const STATE: &[&str] = &[
    "fin_angle_rad",
    "fin_rate_radps",
    "fin_safe_state",
    "fin_cmd_echo_rad",
    "fin_at_limit",
    "fin_rate_limited",
];
/// Command slots: angle command (rad) and enable (>= 0.5 = follow the command,
/// else the servo goes to its safe state).
const COMMANDS: &[&str] = &["fin_angle_cmd_rad", "fin_enable"];
const RX: &[u32] = &[FinFb::ID];

/// The fin servo's mapping: FIN_FB into the state slots, the command slots
/// into one FIN_CMD per cycle.
#[derive(Debug, Clone, Copy)]
pub struct FinServoProfile;

/// Drives one fin servo: decodes FIN_FB (E2E checked) into the state slots
/// named by [`DeviceDriver::state_names`], and encodes the command slots into
/// one FIN_CMD per cycle with its own rolling counter.
///
/// Commands: `fin_angle_cmd_rad` (rad; clamped to the DBC range when encoded)
/// and `fin_enable` (1.0 to follow the command, 0.0 for the servo's safe
/// state). A non-finite angle command, or a missing slot, sends the safe
/// command (enable off, angle 0). The runner must set `fin_enable` to 1.0 to
/// arm the servo; [`DeviceDriver::safe_commands`] sets it to 0.0.
pub type FinServoDriver = E2eDriver<FinServoProfile>;

impl Default for FinServoDriver {
    fn default() -> Self {
        Self::new("fin_servo")
    }
}

impl E2eProfile for FinServoProfile {
    const STATE: &'static [&'static str] = STATE;
    const COMMANDS: &'static [&'static str] = COMMANDS;
    const RX: &'static [u32] = RX;
    type Feedback = FinFb;
    fn decode(_index: usize, frame: &CanFrame) -> Result<(FinFb, u8), ProtocolError> {
        FinFb::decode(frame)
    }
    fn put(fb: &FinFb, state: &mut [f64]) {
        put(state, 0, fb.fin_angle_rad);
        put(state, 1, fb.fin_rate_radps);
        put(state, 2, flag(fb.fin_safe_state));
        put(state, 3, fb.fin_cmd_echo_rad);
        put(state, 4, flag(fb.fin_at_limit));
        put(state, 5, flag(fb.fin_rate_limited));
    }
    fn encode(commands: &[f64], counter: u8) -> Option<CanFrame> {
        let (fin_enable, fin_angle_cmd_rad) = enable_and_set_point(commands);
        let cmd = FinCmd {
            fin_enable,
            fin_angle_cmd_rad,
        };
        Some(cmd.encode(counter))
    }
    fn safe(commands: &mut [f64]) {
        safe_set_point(commands);
    }
}
