//! The missile pitch autopilot's plant (issue 5; the autopilot paper's
//! section 4): Reichert's benchmark airframe at 20,000 ft, the fin servo that
//! moves its tail, an inertial unit and an air-data computer, every parameter
//! from the scenario's `[emulator]` table.
//!
//! - [`aero`]: coefficients C_N, C_M, C_A, atmosphere, airframe parameters
//!   and their sources;
//! - [`airframe`]: the α, q, M equations (RK4), trim and linearisation;
//! - [`sensors`]: the inertial unit's and air-data computer's channels;
//! - [`world`]: the CAN nodes as one [`drivers::BusNode`].

pub mod aero;
pub mod airframe;
pub mod sensors;
pub mod world;

pub use aero::{AeroCoefficients, AeroScale, AirframeParams};
pub use airframe::{AirframeModel, AirframeState, LinearAirframe, G0_MPS2};
pub use sensors::{AirDataParams, ImuParams};
pub use world::{
    InitialState, MissileConfig, MissileParams, MissileStats, MissileWorld, WindParams,
};
