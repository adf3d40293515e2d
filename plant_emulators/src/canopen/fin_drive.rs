//! The fin servo as an emulated CiA 402 drive in cyclic synchronous position
//! (mode 8): the SAME servo model as the private-DBC fin servo
//! ([`crate::fin_servo::FinServo`]: second-order position loop, rate and
//! deflection limits) behind the CiA 402 state machine, so a scenario can
//! swap the DBC servo for a CANopen one and compare the tracking.
//!
//! Units on the bus (as `eds/hilbench-drive.eds` states): position in
//! encoder counts (`counts_per_rev` per revolution, object 0x2000), velocity
//! in mrad/s, torque actual in per mille of ω²·θ_max (the servo's largest
//! angular acceleration at full deflection).
//!
//! Outside operation enabled the servo holds where it is (command = present
//! angle); quick stop holds too and completes once |θ̇| < 1 mrad/s; a
//! deflection at a hard stop sets the statusword's internal-limit bit.

use super::device::{Application, Emergency, Od};
use super::drive::MODE_CSP;
use crate::fin_servo::{FinServo, FinServoParams};
use crate::params::{positive, ParamError};
use canopen_rs::{Address, Value};
use drivers::canopen::cia402::{State, StateMachine, SW_FOLLOWS_COMMAND, SW_INTERNAL_LIMIT};
use serde::Deserialize;
use std::f64::consts::TAU;

/// The CANopen fin servo's parameters (`[emulator.servo]` and the encoder).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FinDriveParams {
    /// The servo model, as for the private-DBC fin servo.
    pub servo: FinServoParams,
    /// Encoder counts per revolution (0x2000), > 0.
    pub counts_per_rev: f64,
}

impl FinDriveParams {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.servo.validate()?;
        positive("servo.counts_per_rev", self.counts_per_rev)
    }
}

/// The emulated CSP fin drive.
pub struct Cia402FinServo {
    p: FinDriveParams,
    servo: FinServo,
    sm: StateMachine,
    mode: i8,
    counts_per_rad: f64,
}

fn od_i32(od: &Od, i: u16) -> Option<i32> {
    match od.read(Address::new(i, 0)) {
        Ok(Value::Integer32(v)) => Some(v),
        _ => None,
    }
}

fn set(od: &mut Od, i: u16, v: Value) {
    // Objects the EDS lacks are not published: the EDS is the device's contract.
    let _ = od.set(Address::new(i, 0), v);
}

impl Cia402FinServo {
    /// A fin drive after power-on (switch on disabled), fin at zero.
    pub fn new(p: FinDriveParams) -> Result<Self, ParamError> {
        p.validate()?;
        Ok(Cia402FinServo {
            servo: FinServo::new(&p.servo)?,
            counts_per_rad: p.counts_per_rev / TAU,
            sm: StateMachine::new(),
            mode: 0,
            p,
        })
    }

    /// The drive's CiA 402 state.
    pub fn state(&self) -> State {
        self.sm.state()
    }

    /// The servo model (angle, rate).
    pub fn servo(&self) -> &FinServo {
        &self.servo
    }
}

impl Application for Cia402FinServo {
    fn step_s(&self) -> f64 {
        self.p.servo.step_s
    }

    fn reset(&mut self, od: &mut Od) {
        if let Ok(fresh) = Cia402FinServo::new(self.p.clone()) {
            *self = fresh;
        }
        set(od, 0x2000, Value::Unsigned32(self.p.counts_per_rev as u32));
        set(od, 0x6041, Value::Unsigned16(self.sm.statusword(0)));
    }

    fn step(&mut self, od: &mut Od, _pdo_active: bool) -> Option<Result<Emergency, ()>> {
        let mut event = None;
        if self
            .sm
            .on_controlword(match od.read(Address::new(0x6040, 0)) {
                Ok(Value::Unsigned16(v)) => v,
                _ => 0,
            })
            == Some(15)
        {
            event = Some(Err(()));
        }
        if let Ok(Value::Integer8(m)) = od.read(Address::new(0x6060, 0)) {
            if m == MODE_CSP {
                self.mode = m;
            }
        }
        let mut extra = 0u16;
        match self.sm.state() {
            State::OperationEnabled if self.mode == MODE_CSP => {
                if let Some(t) = od_i32(od, 0x607A) {
                    self.servo.set_command(f64::from(t) / self.counts_per_rad);
                }
                extra |= SW_FOLLOWS_COMMAND;
            }
            State::QuickStopActive => {
                self.servo.set_command(self.servo.angle_rad());
                if self.servo.rate_radps().abs() < 1e-3 {
                    self.sm.quick_stop_complete();
                }
            }
            _ => self.servo.set_command(self.servo.angle_rad()),
        }
        self.servo.step();
        if self.servo.at_limit() {
            extra |= SW_INTERNAL_LIMIT;
        }
        let sp = &self.p.servo;
        let accel_max = sp.omega_rad_s * sp.omega_rad_s * sp.max_angle_rad;
        let torque = (self.servo.accel_radps2() / accel_max * 1000.0).clamp(-32768.0, 32767.0);
        let pos = (self.servo.angle_rad() * self.counts_per_rad)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        set(od, 0x6064, Value::Integer32(pos));
        set(
            od,
            0x606C,
            Value::Integer32((self.servo.rate_radps() * 1e3).round() as i32),
        );
        set(od, 0x6077, Value::Integer16(torque as i16));
        set(od, 0x6061, Value::Integer8(self.mode));
        set(od, 0x6041, Value::Unsigned16(self.sm.statusword(extra)));
        event
    }
}

/// The fin drive as a bus node, from the repository's EDS.
pub fn fin_drive_node(
    name: &str,
    node_id: u32,
    params: FinDriveParams,
) -> Result<super::CanopenDevice<Cia402FinServo>, super::DeviceError> {
    let eds = drivers::canopen::Eds::parse(super::DRIVE_EDS, "eds/hilbench-drive.eds")?;
    let app = Cia402FinServo::new(params).map_err(|e| super::DeviceError::Params(e.to_string()))?;
    super::CanopenDevice::new(name, eds, node_id, app)
}
