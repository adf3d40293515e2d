//! Plant emulators: physics, and each device's CAN behaviour.
//!
//! - [`fin_servo`]: the fin servo's second-order position loop with stops and
//!   rate limit (RK4 at a fixed step).
//! - [`accelerometer`]: a three-axis accelerometer on the fin (bandwidth,
//!   noise, bias, scale, quantisation, saturation).
//! - [`fin_rig`]: the fin-servo scenario's emulated devices as one
//!   [`drivers::BusNode`]: SYNC-triggered feedback, E2E-checked commands, a
//!   command watchdog.
//! - [`mivida`]: the MIVIDA platform (payload on mounts, six PMAs, payload
//!   accelerometer, inertial shaker), its linearised model and exact FRFs.
//! - [`missile`]: the pitch-axis missile airframe with fin servo, inertial
//!   unit and air data (the autopilot scenarios).
//!
//! - [`canopen`]: CANopen devices (CiA 301 framework on canopen-rs, CiA 402
//!   drive).
//!
//! - [`robot`]: the car-like robot (kinematics (83)), its drive and steering
//!   motors and pose sensor.
//!
//! - [`sync_clock`]: the SYNC-clocked ("lockstep") plant clock, one period
//!   of physics per SYNC (`[timing] plant_clock = "sync"`).
//!
//! Emulators use the drivers' protocol and transports; they never see a
//! controller or the bench.
pub mod accelerometer;
pub mod canopen;
pub mod fin_rig;
pub mod fin_servo;
pub mod missile;
pub mod mivida;
pub mod params;
pub mod robot;
pub mod sync_clock;

pub use accelerometer::{AccelParams, AccelSample, Accelerometer};
pub use fin_rig::{
    E2eFailure, EventQueue, FinRig, FinRigConfig, FinRigParams, RigEvent, RigEventKind, RigStats,
    TripReason,
};
pub use fin_servo::{FinServo, FinServoParams};
pub use params::ParamError;
