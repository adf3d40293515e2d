//! Host-side driver of the three-axis accelerometer: ACCEL in, nothing out.

use super::e2e::{E2eDriver, E2eProfile};
#[cfg(doc)]
use super::DeviceDriver;
use super::{flag, put};
use crate::frame::CanFrame;
use crate::protocol::{Accel, ProtocolError};

/// State slots: specific force along x, y, z (m/s², sensor axes) and the
/// saturation flag (0.0/1.0, 1 when any axis clipped).
const STATE: &[&str] = &[
    "accel_x_mps2",
    "accel_y_mps2",
    "accel_z_mps2",
    "accel_saturated",
];
const RX: &[u32] = &[Accel::ID];

/// The accelerometer's mapping: ACCEL into the state slots; no commands.
#[derive(Debug, Clone, Copy)]
pub struct AccelerometerProfile;

/// Drives one accelerometer: decodes ACCEL (E2E checked) into the state slots
/// named by [`DeviceDriver::state_names`]. It takes no commands.
pub type AccelerometerDriver = E2eDriver<AccelerometerProfile>;

impl Default for AccelerometerDriver {
    fn default() -> Self {
        Self::new("accelerometer")
    }
}

impl E2eProfile for AccelerometerProfile {
    const STATE: &'static [&'static str] = STATE;
    const RX: &'static [u32] = RX;
    type Feedback = Accel;
    fn decode(_index: usize, frame: &CanFrame) -> Result<(Accel, u8), ProtocolError> {
        Accel::decode(frame)
    }
    fn put(a: &Accel, state: &mut [f64]) {
        put(state, 0, a.accel_x_mps2);
        put(state, 1, a.accel_y_mps2);
        put(state, 2, a.accel_z_mps2);
        put(state, 3, flag(a.accel_saturated));
    }
}
