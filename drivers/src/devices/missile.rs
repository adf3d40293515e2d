//! Host-side drivers of the missile's inertial unit (MISSILE_IMU in) and
//! air-data computer (MISSILE_AIR_DATA in); neither takes commands. The fin is
//! driven by the ordinary [`super::FinServoDriver`].

use super::e2e::{E2eDriver, E2eProfile};
use super::{flag, put};
use crate::frame::CanFrame;
use crate::protocol::{MissileAirData, MissileImu, ProtocolError};

/// State slots: normal acceleration ahead of the c.g. (in g, 9.80665 m/s²,
/// as the autopilot paper states it; body z, positive down), pitch rate
/// (rad/s), saturation flag (0.0/1.0).
const IMU_STATE: &[&str] = &["normal_accel_g", "pitch_rate_radps", "imu_saturated"];
const IMU_RX: &[u32] = &[MissileImu::ID];

/// State slots: Mach (dimensionless), dynamic pressure (Pa), valid flag (0.0/1.0).
const AIR_STATE: &[&str] = &["mach", "dyn_pressure_pa", "air_data_valid"];
const AIR_RX: &[u32] = &[MissileAirData::ID];

/// The inertial unit's mapping: MISSILE_IMU into the state slots; no commands.
#[derive(Debug, Clone, Copy)]
pub struct MissileImuProfile;

/// Drives the missile inertial unit: decodes MISSILE_IMU (E2E checked).
pub type MissileImuDriver = E2eDriver<MissileImuProfile>;

impl E2eProfile for MissileImuProfile {
    const STATE: &'static [&'static str] = IMU_STATE;
    const RX: &'static [u32] = IMU_RX;
    type Feedback = MissileImu;
    fn decode(_index: usize, frame: &CanFrame) -> Result<(MissileImu, u8), ProtocolError> {
        MissileImu::decode(frame)
    }
    fn put(m: &MissileImu, state: &mut [f64]) {
        put(state, 0, m.normal_accel_g);
        put(state, 1, m.pitch_rate_radps);
        put(state, 2, flag(m.imu_saturated));
    }
}

/// The air-data computer's mapping: MISSILE_AIR_DATA into the state slots; no commands.
#[derive(Debug, Clone, Copy)]
pub struct MissileAirDataProfile;

/// Drives the missile air-data computer: decodes MISSILE_AIR_DATA (E2E checked).
pub type MissileAirDataDriver = E2eDriver<MissileAirDataProfile>;

impl E2eProfile for MissileAirDataProfile {
    const STATE: &'static [&'static str] = AIR_STATE;
    const RX: &'static [u32] = AIR_RX;
    type Feedback = MissileAirData;
    fn decode(_index: usize, frame: &CanFrame) -> Result<(MissileAirData, u8), ProtocolError> {
        MissileAirData::decode(frame)
    }
    fn put(m: &MissileAirData, state: &mut [f64]) {
        put(state, 0, m.mach);
        put(state, 1, m.dyn_pressure_pa);
        put(state, 2, flag(m.air_data_valid));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices::{DeviceDriver, RxOutcome};
    use crate::frame::{RxFrame, TimestampSource};

    fn rx(frame: CanFrame) -> RxFrame {
        RxFrame {
            frame,
            mono_ns: 0,
            wall_ns: 0,
            source: TimestampSource::Virtual,
        }
    }

    #[test]
    fn imu_round_trip_and_repeat() {
        let mut d = MissileImuDriver::new("imu");
        let mut st = [0.0; 3];
        let m = MissileImu {
            imu_saturated: false,
            normal_accel_g: -12.3,
            pitch_rate_radps: 0.75,
        };
        d.begin_cycle();
        assert_eq!(
            d.on_frame(&rx(m.encode(3)), &mut st).unwrap(),
            RxOutcome::Ok
        );
        assert!((st[0] + 12.3).abs() <= 0.00075 && (st[1] - 0.75).abs() <= 0.00025);
        assert!(d.end_rx().fresh);
        d.begin_cycle();
        st = [0.0; 3];
        assert_eq!(
            d.on_frame(&rx(m.encode(3)), &mut st).unwrap(),
            RxOutcome::Repeated
        );
        assert_eq!(st[0], 0.0, "a repeated counter does not update the state");
        let h = d.end_rx();
        assert!(!h.fresh && h.repeated_frames == 1);
    }

    #[test]
    fn air_data_round_trip_and_crc() {
        let mut d = MissileAirDataDriver::new("air");
        let mut st = [0.0; 3];
        let m = MissileAirData {
            air_data_valid: true,
            mach: 2.5512,
            dyn_pressure_pa: 203_000.0,
        };
        d.begin_cycle();
        d.on_frame(&rx(m.encode(0)), &mut st).unwrap();
        assert!((st[0] - 2.5512).abs() <= 5e-5 && (st[1] - 203_000.0).abs() <= 5.0);
        assert_eq!(st[2], 1.0);
        let mut bad = m.encode(1);
        bad.data_mut()[3] ^= 0x10;
        assert!(d.on_frame(&rx(bad), &mut st).is_err());
        assert_eq!(d.end_rx().crc_errors, 1);
    }
}
