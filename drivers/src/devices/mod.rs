//! Host-side device drivers: they turn received frames into named state slots
//! and named command slots into frames, so that a controller only ever sees
//! `&[f64]` state and `&mut [f64]` commands (by name) and never a device type.
//!
//! Per cycle the runner calls, for every driver: [`DeviceDriver::begin_cycle`]
//! (after SYNC went out), [`DeviceDriver::on_frame`] for each received frame
//! whose ID is in [`DeviceDriver::rx_ids`], [`DeviceDriver::end_rx`] when the
//! receive window closes (or once [`DeviceDriver::cycle_complete`] holds for
//! all drivers), then [`DeviceDriver::encode_commands`]. Nothing here allocates,
//! locks, logs or does I/O; slices shorter than the name lists are tolerated
//! (missing slots are skipped, missing commands read as the safe value).
//!
//! The lifecycle around the cycle (as copper-rs's tasks have it: `start`
//! before the first cycle, `process` the hot path, `stop` after the last):
//! the runner calls [`DeviceDriver::start`] on every driver before the first
//! cycle and [`DeviceDriver::stop`] after the last cycle's safe commands went
//! out. Those two run off the hot path: they may block on the bus, allocate
//! and use confirmed services (a CANopen master's NMT start-up, SDO, the
//! CiA 402 power-up and quick stop). Drivers without a start-up (the private
//! DBC devices) keep the default, which does nothing.
//!
//! Booleans in state and command slots are 0.0 (false) or 1.0 (true); a
//! command counts as true when it is `>= 0.5`.

mod accelerometer;
pub mod e2e;
mod fin_servo;
pub mod missile;
pub mod mivida;
mod robot;
mod sync_master;

pub use accelerometer::{AccelerometerDriver, AccelerometerProfile};
pub use e2e::{E2eDriver, E2eProfile};
pub use fin_servo::{FinServoDriver, FinServoProfile};
pub use missile::{MissileAirDataDriver, MissileImuDriver};
pub use mivida::{MividaAccelDriver, MividaPmaDriver};
pub use robot::{
    RobotDriveDriver, RobotDriveProfile, RobotPoseDriver, RobotPoseMessage, RobotPoseProfile,
    RobotSteerDriver, RobotSteerProfile,
};
pub use sync_master::SyncMaster;

use crate::bus::CanBus;
use crate::frame::RxFrame;
use crate::node::Outbox;
use crate::protocol::e2e::{CounterCheck, CounterStatus};
use crate::protocol::ProtocolError;

/// What one received frame meant for the stream it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RxOutcome {
    /// Accepted: the first frame, or the counter advanced by exactly one.
    Ok,
    /// The counter did not advance: the sender repeated old data. State was not updated.
    Repeated,
    /// Accepted, but this many frames went missing before it (counter gap).
    Lost(u8),
}

/// Health of one driver at the end of a receive window. `fresh` and
/// `stale_cycles` describe this cycle; the counts are cumulative since creation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DriverHealth {
    /// Every frame expected this cycle arrived and was accepted.
    pub fresh: bool,
    /// Consecutive cycles (this one included) without fresh data; 0 when fresh.
    pub stale_cycles: u32,
    /// Frames missing according to counter gaps.
    pub lost_frames: u64,
    /// Frames whose counter did not advance.
    pub repeated_frames: u64,
    /// Frames rejected for a CRC mismatch.
    pub crc_errors: u64,
    /// Frames rejected for a wrong payload length (or remote/error frames).
    pub length_errors: u64,
}

/// Why a driver's start-up or shutdown ([`DeviceDriver::start`],
/// [`DeviceDriver::stop`]) failed: the device and what went wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("device '{device}': {reason}")]
pub struct LifecycleError {
    /// The driver's instance name.
    pub device: String,
    /// What failed, naming the node, object or timeout.
    pub reason: String,
}

/// A host-side driver for one device on the bus.
pub trait DeviceDriver: Send {
    /// Instance name for the record and error messages (`"fin_servo"`).
    fn name(&self) -> &str;
    /// Names of the state slots this driver fills, e.g. `["fin_angle_rad", "fin_rate_radps"]`.
    fn state_names(&self) -> &'static [&'static str];
    /// Names of the command slots this driver reads, e.g. `["fin_angle_cmd_rad"]`.
    fn command_names(&self) -> &'static [&'static str];
    /// Frame IDs this driver consumes.
    fn rx_ids(&self) -> &[u32];
    /// Start of a cycle (after SYNC went out).
    fn begin_cycle(&mut self);
    /// Decode a frame addressed to this driver into its state slots (indices as in state_names).
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError>;
    /// True once every frame expected this cycle has arrived.
    fn cycle_complete(&self) -> bool;
    /// End of the receive window: health of this cycle (fresh, or stale for n cycles; counter gaps; CRC failures).
    fn end_rx(&mut self) -> DriverHealth;
    /// Encode commands (indices as in command_names) into this cycle's frames.
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox);
    /// The commands that put the device in its safe state (e.g. fin enable off, zero angle).
    fn safe_commands(&self, commands: &mut [f64]);
    /// Start-up before the first cycle, off the hot path: may block on `bus`,
    /// allocate and use confirmed services (e.g. a CANopen master's NMT
    /// start-up, PDO configuration over SDO and the CiA 402 power-up). The
    /// default does nothing.
    fn start(&mut self, bus: &mut dyn CanBus) -> Result<(), LifecycleError> {
        let _ = bus;
        Ok(())
    }
    /// Shutdown after the last cycle (its safe commands already sent), off
    /// the hot path; also called on a driver whose start succeeded when a
    /// later driver's start failed. E.g. a CiA 402 quick stop, confirmed
    /// over SDO. The default does nothing.
    fn stop(&mut self, bus: &mut dyn CanBus) -> Result<(), LifecycleError> {
        let _ = bus;
        Ok(())
    }
}

/// The lifecycle start of every driver, in order, before the first cycle.
/// When one fails, the drivers started before it are stopped again (their
/// devices left safe, e.g. a CiA 402 quick stop) and its error is returned:
/// the device and the reason (e.g. the node that never booted).
pub fn start_all(
    drivers: &mut [Box<dyn DeviceDriver>],
    bus: &mut dyn CanBus,
) -> Result<(), LifecycleError> {
    for i in 0..drivers.len() {
        if let Err(e) = drivers[i].start(bus) {
            for d in drivers[..i].iter_mut() {
                // Best effort: the first error is the one to report.
                let _ = d.stop(bus);
            }
            return Err(e);
        }
    }
    Ok(())
}

/// Freshness and error bookkeeping for one received E2E message stream,
/// shared by the drivers.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct RxTracker {
    counter: CounterCheck,
    fresh_this_cycle: bool,
    health: DriverHealth,
}

impl RxTracker {
    pub(crate) fn begin_cycle(&mut self) {
        self.fresh_this_cycle = false;
    }

    /// Count a decode error.
    pub(crate) fn error(&mut self, e: &ProtocolError) {
        match e {
            ProtocolError::CrcMismatch { .. } => self.health.crc_errors += 1,
            ProtocolError::WrongLength { .. } | ProtocolError::NotData { .. } => {
                self.health.length_errors += 1
            }
            ProtocolError::UnknownId { .. } | ProtocolError::WrongId { .. } => {}
        }
    }

    /// Classify a decoded frame's counter; `true` if its data should be used.
    pub(crate) fn accept(&mut self, counter: u8) -> RxOutcome {
        match self.counter.check(counter) {
            CounterStatus::Initial | CounterStatus::Ok => {
                self.fresh_this_cycle = true;
                RxOutcome::Ok
            }
            CounterStatus::Repeated => {
                self.health.repeated_frames += 1;
                RxOutcome::Repeated
            }
            CounterStatus::Lost(n) => {
                self.health.lost_frames += u64::from(n);
                self.fresh_this_cycle = true;
                RxOutcome::Lost(n)
            }
        }
    }

    pub(crate) fn complete(&self) -> bool {
        self.fresh_this_cycle
    }

    pub(crate) fn end_rx(&mut self) -> DriverHealth {
        self.health.fresh = self.fresh_this_cycle;
        self.health.stale_cycles = if self.fresh_this_cycle {
            0
        } else {
            self.health.stale_cycles.saturating_add(1)
        };
        self.health
    }
}

/// Write `value` to slot `i` if the slice has it.
pub(crate) fn put(state: &mut [f64], i: usize, value: f64) {
    if let Some(s) = state.get_mut(i) {
        *s = value;
    }
}

/// 0.0 / 1.0 for a flag.
pub(crate) fn flag(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

/// The position of `name` in a driver's `state_names` or `command_names`
/// (for wiring slots once at start-up, not per cycle).
pub fn slot_index(names: &[&str], name: &str) -> Option<usize> {
    names.iter().position(|n| *n == name)
}

#[cfg(test)]
mod tests;
