//! CANopen devices: the CiA 301 device framework ([`device`]) and the
//! CiA 402 drive on it ([`drive`]), and the fin servo as a CiA 402 CSP drive
//! ([`fin_drive`]).
pub mod device;
pub mod drive;
pub mod fin_drive;
pub mod host;

pub use device::{Application, CanopenDevice, DeviceError, DeviceStats, Emergency};
pub use drive::{Cia402Drive, DriveParams};
pub use fin_drive::{fin_drive_node, Cia402FinServo, FinDriveParams};

/// The hilbench drive's EDS, as kept in the repository (`eds/hilbench-drive.eds`).
pub const DRIVE_EDS: &str = include_str!("../../../eds/hilbench-drive.eds");

/// An emulated CiA 402 drive as a bus node, from the repository's EDS.
pub fn drive_node(
    name: &str,
    node_id: u32,
    params: DriveParams,
) -> Result<CanopenDevice<Cia402Drive>, DeviceError> {
    let eds = drivers::canopen::Eds::parse(DRIVE_EDS, "eds/hilbench-drive.eds")?;
    let drive = Cia402Drive::new(params).map_err(|e| DeviceError::Params(e.to_string()))?;
    CanopenDevice::new(name, eds, node_id, drive)
}
#[cfg(test)]
mod tests;
