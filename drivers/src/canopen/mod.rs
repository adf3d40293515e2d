//! CANopen (CiA 301) and the CiA 402 drive profile, shared by the emulated
//! devices and the bench's master.
//!
//! The CiA 301 layer — frame codecs, the SDO server and client (expedited and
//! segmented), NMT, PDO mapping, EMCY, the sans-I/O device node — is the
//! `canopen-rs` crate (no_std, allocation-free, cross-checked by its authors
//! against python-canopen). What it lacks and lives here:
//!
//! - [`eds`]: CiA 306 electronic data sheets, parsed with `rust-ini`, into a
//!   `canopen_rs::ObjectDictionary`;
//! - [`abort`]: the full CiA 301 abort-code table with names (canopen-rs
//!   names only the codes its own server sends);
//! - [`cia402`]: the CiA 402 drive state machine;
//! - [`master`]: the master's NMT, SDO, boot-up wait and scan (start-up and
//!   tooling, not the cycle);
//! - [`startup`]: a CiA 402 drive's NMT start-up (reset, boot-up, PDOs from
//!   the EDS over SDO, power-up) and quick stop, for the drivers' lifecycle
//!   `start` / `stop`.
pub mod abort;
pub mod busload;
pub mod cia402;
pub mod drive_driver;
pub mod eds;
pub mod master;
pub mod startup;

pub use abort::{abort_name, ABORT_CODES};
pub use eds::{Eds, EdsError, EdsVar};

use crate::frame::CanFrame;

/// COB-ID of NMT node control.
pub const NMT_COB_ID: u32 = 0x000;
/// COB-ID of SYNC.
pub const SYNC_COB_ID: u32 = 0x080;
/// Base COB-ID of EMCY (`+ node`).
pub const EMCY_BASE: u32 = 0x080;
/// Base COB-ID of the heartbeat / boot-up (`+ node`).
pub const HEARTBEAT_BASE: u32 = 0x700;
/// Base COB-ID of SDO requests (`+ node`).
pub const SDO_RX_BASE: u32 = 0x600;
/// Base COB-ID of SDO responses (`+ node`).
pub const SDO_TX_BASE: u32 = 0x580;

/// A CANopen node ID: 1..=127.
pub fn check_node_id(id: u32) -> Result<u8, String> {
    if (1..=127).contains(&id) {
        Ok(id as u8)
    } else {
        Err(format!("CANopen node ID {id} is out of range 1..=127"))
    }
}

/// A canopen-rs frame as a classic CAN frame.
pub fn to_can_frame(tx: &canopen_rs::TxFrame) -> Option<CanFrame> {
    CanFrame::new(u32::from(tx.cob_id), tx.data()).ok()
}
