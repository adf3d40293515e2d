//! An emulated CiA 402 drive: the robot's motor model
//! ([`crate::robot::motor::Motor`]) behind the drive state machine, in
//! profile velocity (3), cyclic synchronous position (8) and cyclic
//! synchronous velocity (9) modes.
//!
//! Units on the bus (as the EDS states): position in encoder counts
//! (0x2000 per revolution), velocity in mrad/s, acceleration in mrad/s²,
//! torque in per mille of the largest torque (the motor's acceleration limit).

use super::device::{Application, Emergency, Od};
use crate::params::{positive, ParamError};
use crate::robot::motor::{Motor, MotorParams};
use canopen_rs::{Address, ErrorRegister, Value};
use drivers::canopen::cia402::{
    State, StateMachine, SW_FOLLOWING_ERROR, SW_FOLLOWS_COMMAND, SW_INTERNAL_LIMIT,
    SW_TARGET_REACHED,
};
use serde::Deserialize;
use std::f64::consts::TAU;

/// Profile velocity.
pub const MODE_PV: i8 = 3;
/// Cyclic synchronous position.
pub const MODE_CSP: i8 = 8;
/// Cyclic synchronous velocity.
pub const MODE_CSV: i8 = 9;
/// EMCY code of a following error (CiA 402).
pub const EMCY_FOLLOWING_ERROR: u16 = 0x8611;
/// EMCY code of a position limit exceeded (CiA 402 "reference limit").
pub const EMCY_POSITION_LIMIT: u16 = 0x8612;

/// The drive's parameters (the scenario's `[*.drive]` table).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct DriveParams {
    /// The motor behind the drive.
    pub motor: MotorParams,
    /// Fixed integration step, s.
    pub step_s: f64,
    /// Position loop gain in CSP, 1/s (velocity command per position error).
    pub position_gain_per_s: f64,
}

impl DriveParams {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.motor.validate([
            "drive.motor.tau_s",
            "drive.motor.rate_max_radps",
            "drive.motor.accel_max_radps2",
            "drive.motor.counts_per_rev",
        ])?;
        positive("drive.step_s", self.step_s)?;
        positive("drive.position_gain_per_s", self.position_gain_per_s)
    }
}

fn get_i32(od: &Od, i: u16, s: u8) -> i32 {
    match od.read(Address::new(i, s)) {
        Ok(Value::Integer32(v)) => v,
        _ => 0,
    }
}
fn get_u32(od: &Od, i: u16, s: u8) -> u32 {
    match od.read(Address::new(i, s)) {
        Ok(Value::Unsigned32(v)) => v,
        _ => 0,
    }
}
fn get_u16(od: &Od, i: u16, s: u8) -> u16 {
    match od.read(Address::new(i, s)) {
        Ok(Value::Unsigned16(v)) => v,
        _ => 0,
    }
}
fn get_i8(od: &Od, i: u16, s: u8) -> i8 {
    match od.read(Address::new(i, s)) {
        Ok(Value::Integer8(v)) => v,
        _ => 0,
    }
}
fn set(od: &mut Od, i: u16, s: u8, v: Value) {
    // Objects the EDS lacks are not published: the EDS is the device's contract.
    let _ = od.set(Address::new(i, s), v);
}

/// The emulated drive.
pub struct Cia402Drive {
    p: DriveParams,
    motor: Motor,
    sm: StateMachine,
    mode: i8,
    /// Velocity command after the PV ramp or quick-stop ramp, rad/s.
    ramp_radps: f64,
    /// Previous CSP target, rad (velocity feed-forward).
    last_target_rad: Option<f64>,
    /// Time the following error has been outside its window, s.
    fe_time_s: f64,
    error_code: u16,
    fault_pending: Option<u16>,
}

impl Cia402Drive {
    /// A drive after power-on (switch on disabled).
    pub fn new(p: DriveParams) -> Result<Self, ParamError> {
        p.validate()?;
        Ok(Cia402Drive {
            motor: Motor::new(p.motor.clone()),
            p,
            sm: StateMachine::new(),
            mode: 0,
            ramp_radps: 0.0,
            last_target_rad: None,
            fe_time_s: 0.0,
            error_code: 0,
            fault_pending: None,
        })
    }

    /// The drive's state.
    pub fn state(&self) -> State {
        self.sm.state()
    }
    /// The motor's rate, rad/s.
    pub fn rate_radps(&self) -> f64 {
        self.motor.rate_radps()
    }
    /// The motor's angle, rad.
    pub fn angle_rad(&self) -> f64 {
        self.motor.angle_rad()
    }

    fn counts_to_rad(&self, c: f64) -> f64 {
        c * TAU / self.p.motor.counts_per_rev
    }

    /// Raise a device fault from outside (fault injection).
    pub fn inject_fault(&mut self, code: u16) {
        self.fault_pending = Some(code);
    }
}

impl Application for Cia402Drive {
    fn step_s(&self) -> f64 {
        self.p.step_s
    }

    fn reset(&mut self, od: &mut Od) {
        let p = self.p.clone();
        *self = Cia402Drive {
            motor: Motor::new(p.motor.clone()),
            p,
            sm: StateMachine::new(),
            mode: 0,
            ramp_radps: 0.0,
            last_target_rad: None,
            fe_time_s: 0.0,
            error_code: 0,
            fault_pending: None,
        };
        set(
            od,
            0x2000,
            0,
            Value::Unsigned32(self.p.motor.counts_per_rev as u32),
        );
        set(od, 0x6041, 0, Value::Unsigned16(self.sm.statusword(0)));
    }

    fn step(&mut self, od: &mut Od, _pdo_active: bool) -> Option<Result<Emergency, ()>> {
        let h = self.p.step_s;
        let mut event = None;
        match self.sm.on_controlword(get_u16(od, 0x6040, 0)) {
            Some(15) => {
                self.error_code = 0;
                event = Some(Err(()));
            }
            // Entering quick stop: the ramp starts from the present rate.
            Some(11) => self.ramp_radps = self.motor.rate_radps(),
            _ => {}
        }
        let requested = get_i8(od, 0x6060, 0);
        if matches!(requested, MODE_PV | MODE_CSP | MODE_CSV) {
            if requested != self.mode {
                self.last_target_rad = None;
                self.ramp_radps = self.motor.rate_radps();
            }
            self.mode = requested;
        }
        let rate = self.motor.rate_radps();
        let pos_counts = self.motor.angle_rad() * self.p.motor.counts_per_rev / TAU;
        let mut extra = 0u16;
        let mut following_error = 0.0;
        match self.sm.state() {
            State::OperationEnabled => match self.mode {
                MODE_CSV => {
                    let v = f64::from(get_i32(od, 0x60FF, 0)) * 1e-3;
                    self.motor.set_command(v);
                    extra |= SW_FOLLOWS_COMMAND;
                }
                MODE_PV => {
                    let v = f64::from(get_i32(od, 0x60FF, 0)) * 1e-3;
                    let a = f64::from(get_u32(od, 0x6083, 0)) * 1e-3;
                    let d = (v - self.ramp_radps).clamp(-a * h, a * h);
                    self.ramp_radps += d;
                    self.motor.set_command(self.ramp_radps);
                    if (rate - v).abs() < 0.01 * v.abs().max(1.0) {
                        extra |= SW_TARGET_REACHED;
                    }
                }
                MODE_CSP => {
                    let target = get_i32(od, 0x607A, 0);
                    let target_rad = self.counts_to_rad(f64::from(target));
                    let ff = self
                        .last_target_rad
                        .map(|last| (target_rad - last) / h)
                        .unwrap_or(0.0);
                    self.last_target_rad = Some(target_rad);
                    let err_rad = target_rad - self.motor.angle_rad();
                    self.motor
                        .set_command(ff + self.p.position_gain_per_s * err_rad);
                    following_error = f64::from(target) - pos_counts;
                    let window = f64::from(get_u32(od, 0x6065, 0));
                    let timeout_s = f64::from(get_u16(od, 0x6066, 0)) * 1e-3;
                    if following_error.abs() > window {
                        self.fe_time_s += h;
                        extra |= SW_FOLLOWING_ERROR;
                        if self.fe_time_s > timeout_s {
                            self.fault_pending.get_or_insert(EMCY_FOLLOWING_ERROR);
                        }
                    } else {
                        self.fe_time_s = 0.0;
                    }
                    extra |= SW_FOLLOWS_COMMAND;
                }
                _ => self.motor.set_command(0.0),
            },
            State::QuickStopActive | State::FaultReactionActive => {
                // Quick stop deceleration ramp to rest.
                let a = f64::from(get_u32(od, 0x6085, 0)) * 1e-3;
                self.ramp_radps -= self.ramp_radps.clamp(-a * h, a * h);
                self.motor.set_command(self.ramp_radps);
                if rate.abs() < 1e-3 && self.ramp_radps.abs() < 1e-3 {
                    self.sm.quick_stop_complete();
                    self.sm.fault_reaction_complete();
                }
            }
            _ => {
                self.ramp_radps = 0.0;
                self.motor.set_command(0.0);
            }
        }
        // Position limits hold in every mode with power on.
        let (lo, hi) = (get_i32(od, 0x607D, 1), get_i32(od, 0x607D, 2));
        if self.sm.state().power_applied()
            && (pos_counts < f64::from(lo) || pos_counts > f64::from(hi))
        {
            extra |= SW_INTERNAL_LIMIT;
            self.fault_pending.get_or_insert(EMCY_POSITION_LIMIT);
        }
        if let Some(code) = self.fault_pending.take() {
            if self.sm.fault().is_some() {
                self.error_code = code;
                self.ramp_radps = rate;
                event = Some(Ok(Emergency {
                    code,
                    register: ErrorRegister::DEVICE_PROFILE,
                }));
            }
        }
        let before = self.motor.rate_radps();
        self.motor.step(h);
        let accel = (self.motor.rate_radps() - before) / h;
        let torque = (accel / self.p.motor.accel_max_radps2 * 1000.0).clamp(-32768.0, 32767.0);
        let pos = (self.motor.angle_rad() * self.p.motor.counts_per_rev / TAU)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        set(od, 0x6064, 0, Value::Integer32(pos));
        set(
            od,
            0x606C,
            0,
            Value::Integer32((self.motor.rate_radps() * 1e3).round() as i32),
        );
        set(od, 0x6077, 0, Value::Integer16(torque as i16));
        set(
            od,
            0x60F4,
            0,
            Value::Integer32(following_error.round() as i32),
        );
        set(od, 0x6061, 0, Value::Integer8(self.mode));
        set(od, 0x603F, 0, Value::Unsigned16(self.error_code));
        set(od, 0x6041, 0, Value::Unsigned16(self.sm.statusword(extra)));
        event
    }
}
