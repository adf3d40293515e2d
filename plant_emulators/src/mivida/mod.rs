//! The MIVIDA micro-vibration damping platform (issue 3; the paper's section IV):
//! a payload plate on passive mounts over a base moved by an inertial shaker,
//! six proof-mass actuators (PMA) and a payload accelerometer, every parameter
//! from the scenario's `[emulator]` table.
//!
//! - [`params`]: the table ([`MividaParams`]) and its checks;
//! - [`shaker`]: the shaker force and its frequency profile ρ(t);
//! - [`model`]: the physics (RK4), the linearised model (A, B, C, D) and the
//!   exact FRFs P1 (shaker → accelerations) and P2 (3 force channels through
//!   the allocation → accelerations, with ZOH and the bus's z⁻¹);
//! - [`platform`]: the CAN nodes as one [`drivers::BusNode`].
//!
//! docs/mivida-model.md gives the equations and where each number comes from.

// Index loops mirror the matrix algebra of the model.
#![allow(clippy::needless_range_loop)]

pub mod model;
pub mod params;
pub mod platform;
pub mod shaker;

pub use model::{LinearModel, PlatformModel, PlatformPhysics, SensorModel};
pub use params::{CommandTiming, MividaParams};
pub use platform::{MividaConfig, MividaPlatform, MividaStats};
pub use shaker::{Shaker, ShakerParams, ShakerProfile};

use nalgebra::{Complex, DMatrix};

/// The exact FRFs the controller side would identify.
#[derive(Debug, Clone)]
pub struct TrueFrf {
    /// Frequencies, Hz.
    pub freqs_hz: Vec<f64>,
    /// P1 per frequency: 3×1, (m/s²)/N of shaker force (continuous: the
    /// shaker's force is not sampled, the accelerations are; measured sensor model).
    pub p1: Vec<DMatrix<Complex<f64>>>,
    /// P1 through the shaker amplifier's bus command (SHAKER_CMD): 3×1, the
    /// commanded force held (ZOH) over the cycle and applied like the PMA
    /// commands — what `bench identify` estimates.
    pub p1_commanded: Vec<DMatrix<Complex<f64>>>,
    /// P2 per frequency: 3×3, (m/s²)/N of commanded force channel, through
    /// the allocation, the ZOH at `cycle_s` and the command timing's delay.
    pub p2: Vec<DMatrix<Complex<f64>>>,
}

/// P1 and P2 of the platform on `freqs_hz` (Hz; ω = 2π f · cycle_s in the
/// paper's e^{jω}), as seen through the sensor (bandwidth, scale error), for
/// commands sent once per cycle `cycle_s` and taking effect as the scenario's
/// `command_timing` says (`next_sync`: exactly z⁻¹; `on_receipt`: after
/// `on_receipt_delay_s`).
pub fn true_frf(
    params: &MividaParams,
    freqs_hz: &[f64],
    cycle_s: f64,
    on_receipt_delay_s: f64,
) -> Result<TrueFrf, crate::params::ParamError> {
    let m = PlatformModel::new(params)?;
    let lm = m
        .linearised(SensorModel::Measured)
        .with_allocation(m.allocation_a_per_n());
    let delay = match params.command_timing {
        CommandTiming::NextSync => cycle_s,
        CommandTiming::OnReceipt => on_receipt_delay_s,
    };
    let p1 = lm
        .frf_continuous(freqs_hz)
        .into_iter()
        .map(|h| h.columns(0, 1).into_owned())
        .collect();
    let sampled = lm.frf_sampled(freqs_hz, cycle_s, delay);
    let p1_commanded = sampled
        .iter()
        .map(|h| h.columns(0, 1).into_owned())
        .collect();
    let p2 = sampled
        .into_iter()
        .map(|h| h.columns(1, 3).into_owned())
        .collect();
    Ok(TrueFrf {
        freqs_hz: freqs_hz.to_vec(),
        p1,
        p1_commanded,
        p2,
    })
}
