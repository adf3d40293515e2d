//! Host-side drivers of the missile's inertial unit (MISSILE_IMU in) and
//! air-data computer (MISSILE_AIR_DATA in); neither takes commands. The fin is
//! driven by the ordinary [`super::FinServoDriver`].

use super::{flag, put, DeviceDriver, DriverHealth, RxOutcome, RxTracker};
use crate::frame::RxFrame;
use crate::node::Outbox;
use crate::protocol::{MissileAirData, MissileImu, ProtocolError};

/// State slots: normal acceleration ahead of the c.g. (in g, 9.80665 m/s²,
/// as the autopilot paper states it; body z, positive down), pitch rate
/// (rad/s), saturation flag (0.0/1.0).
const IMU_STATE: &[&str] = &["normal_accel_g", "pitch_rate_radps", "imu_saturated"];
const IMU_RX: &[u32] = &[MissileImu::ID];

/// State slots: Mach (dimensionless), dynamic pressure (Pa), valid flag (0.0/1.0).
const AIR_STATE: &[&str] = &["mach", "dyn_pressure_pa", "air_data_valid"];
const AIR_RX: &[u32] = &[MissileAirData::ID];

/// Drives the missile inertial unit: decodes MISSILE_IMU (E2E checked).
#[derive(Debug, Clone)]
pub struct MissileImuDriver {
    name: String,
    rx: RxTracker,
    last: Option<MissileImu>,
}

impl MissileImuDriver {
    /// A driver named `name`, no sample seen yet.
    pub fn new(name: impl Into<String>) -> Self {
        MissileImuDriver {
            name: name.into(),
            rx: RxTracker::default(),
            last: None,
        }
    }
    /// The last accepted sample.
    pub fn last_sample(&self) -> Option<MissileImu> {
        self.last
    }
}

impl DeviceDriver for MissileImuDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        IMU_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn rx_ids(&self) -> &'static [u32] {
        IMU_RX
    }
    fn begin_cycle(&mut self) {
        self.rx.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let (m, counter) = MissileImu::decode(&rx.frame).inspect_err(|e| self.rx.error(e))?;
        let outcome = self.rx.accept(counter);
        if outcome != RxOutcome::Repeated {
            put(state, 0, m.normal_accel_g);
            put(state, 1, m.pitch_rate_radps);
            put(state, 2, flag(m.imu_saturated));
            self.last = Some(m);
        }
        Ok(outcome)
    }
    fn cycle_complete(&self) -> bool {
        self.rx.complete()
    }
    fn end_rx(&mut self) -> DriverHealth {
        self.rx.end_rx()
    }
    fn encode_commands(&mut self, _commands: &[f64], _out: &mut Outbox) {}
    fn safe_commands(&self, _commands: &mut [f64]) {}
}

/// Drives the missile air-data computer: decodes MISSILE_AIR_DATA (E2E checked).
#[derive(Debug, Clone)]
pub struct MissileAirDataDriver {
    name: String,
    rx: RxTracker,
    last: Option<MissileAirData>,
}

impl MissileAirDataDriver {
    /// A driver named `name`, no sample seen yet.
    pub fn new(name: impl Into<String>) -> Self {
        MissileAirDataDriver {
            name: name.into(),
            rx: RxTracker::default(),
            last: None,
        }
    }
    /// The last accepted sample.
    pub fn last_sample(&self) -> Option<MissileAirData> {
        self.last
    }
}

impl DeviceDriver for MissileAirDataDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        AIR_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn rx_ids(&self) -> &'static [u32] {
        AIR_RX
    }
    fn begin_cycle(&mut self) {
        self.rx.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let (m, counter) = MissileAirData::decode(&rx.frame).inspect_err(|e| self.rx.error(e))?;
        let outcome = self.rx.accept(counter);
        if outcome != RxOutcome::Repeated {
            put(state, 0, m.mach);
            put(state, 1, m.dyn_pressure_pa);
            put(state, 2, flag(m.air_data_valid));
            self.last = Some(m);
        }
        Ok(outcome)
    }
    fn cycle_complete(&self) -> bool {
        self.rx.complete()
    }
    fn end_rx(&mut self) -> DriverHealth {
        self.rx.end_rx()
    }
    fn encode_commands(&mut self, _commands: &[f64], _out: &mut Outbox) {}
    fn safe_commands(&self, _commands: &mut [f64]) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{CanFrame, RxFrame, TimestampSource};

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
