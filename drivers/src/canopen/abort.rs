//! SDO abort codes and their names (CiA 301 §7.2.4.3.17, table 22).
//!
//! canopen-rs's `SdoAbortCode` carries the codes its server sends; a master
//! must name every code a real device may send, so the full table lives here.

/// The CiA 301 abort codes, `(code, name)`, in the standard's order.
pub const ABORT_CODES: &[(u32, &str)] = &[
    (0x0503_0000, "Toggle bit not alternated"),
    (0x0504_0000, "SDO protocol timed out"),
    (0x0504_0001, "Client/server command specifier not valid or unknown"),
    (0x0504_0002, "Invalid block size"),
    (0x0504_0003, "Invalid sequence number"),
    (0x0504_0004, "CRC error"),
    (0x0504_0005, "Out of memory"),
    (0x0601_0000, "Unsupported access to an object"),
    (0x0601_0001, "Attempt to read a write only object"),
    (0x0601_0002, "Attempt to write a read only object"),
    (0x0602_0000, "Object does not exist in the object dictionary"),
    (0x0604_0041, "Object cannot be mapped to the PDO"),
    (
        0x0604_0042,
        "The number and length of the objects to be mapped would exceed PDO length",
    ),
    (0x0604_0043, "General parameter incompatibility reason"),
    (0x0604_0047, "General internal incompatibility in the device"),
    (0x0606_0000, "Access failed due to a hardware error"),
    (
        0x0607_0010,
        "Data type does not match, length of service parameter does not match",
    ),
    (
        0x0607_0012,
        "Data type does not match, length of service parameter too high",
    ),
    (
        0x0607_0013,
        "Data type does not match, length of service parameter too low",
    ),
    (0x0609_0011, "Sub-index does not exist"),
    (0x0609_0030, "Invalid value for parameter (download only)"),
    (0x0609_0031, "Value of parameter written too high (download only)"),
    (0x0609_0032, "Value of parameter written too low (download only)"),
    (0x0609_0036, "Maximum value is less than minimum value"),
    (0x060A_0023, "Resource not available: SDO connection"),
    (0x0800_0000, "General error"),
    (
        0x0800_0020,
        "Data cannot be transferred or stored to the application",
    ),
    (
        0x0800_0021,
        "Data cannot be transferred or stored to the application because of local control",
    ),
    (
        0x0800_0022,
        "Data cannot be transferred or stored to the application because of the present device state",
    ),
    (
        0x0800_0023,
        "Object dictionary dynamic generation fails or no object dictionary is present",
    ),
    (0x0800_0024, "No data available"),
];

/// Object cannot be mapped to the PDO.
pub const ABORT_NOT_MAPPABLE: u32 = 0x0604_0041;
/// The mapped objects would exceed the PDO length (8 bytes).
pub const ABORT_PDO_TOO_LONG: u32 = 0x0604_0042;
/// Object does not exist in the object dictionary.
pub const ABORT_NO_OBJECT: u32 = 0x0602_0000;
/// Not allowed in the present device state (e.g. PDO configuration while operational).
pub const ABORT_DEVICE_STATE: u32 = 0x0800_0022;
/// Invalid value for parameter.
pub const ABORT_INVALID_VALUE: u32 = 0x0609_0030;
/// SDO protocol timed out.
pub const ABORT_TIMEOUT: u32 = 0x0504_0000;

/// The CiA 301 name of an abort code, or `None` for a code the standard does not define.
pub fn abort_name(code: u32) -> Option<&'static str> {
    ABORT_CODES
        .iter()
        .find(|(c, _)| *c == code)
        .map(|(_, name)| *name)
}

/// The 8-byte SDO abort frame payload (ccs 4) for `index`/`sub` with `code`.
pub fn abort_payload(index: u16, sub: u8, code: u32) -> [u8; 8] {
    let i = index.to_le_bytes();
    let c = code.to_le_bytes();
    [0x80, i[0], i[1], sub, c[0], c[1], c[2], c[3]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_cover_the_standard_table_and_nothing_else() {
        assert_eq!(ABORT_CODES.len(), 31);
        assert_eq!(
            abort_name(0x0602_0000),
            Some("Object does not exist in the object dictionary")
        );
        assert_eq!(
            abort_name(ABORT_PDO_TOO_LONG).map(|n| n.contains("exceed PDO length")),
            Some(true)
        );
        assert_eq!(abort_name(0x1234_5678), None);
        // Codes are unique.
        for (i, (a, _)) in ABORT_CODES.iter().enumerate() {
            assert!(ABORT_CODES[i + 1..].iter().all(|(b, _)| b != a));
        }
    }

    #[test]
    fn abort_payload_is_little_endian_and_agrees_with_canopen_rs() {
        let p = abort_payload(0x1A00, 1, ABORT_NOT_MAPPABLE);
        assert_eq!(p, [0x80, 0x00, 0x1A, 0x01, 0x41, 0x00, 0x04, 0x06]);
        let ours = abort_payload(0x2000, 3, 0x0602_0000);
        let theirs = canopen_rs::sdo::encode_abort(
            canopen_rs::Address::new(0x2000, 3),
            canopen_rs::sdo::SdoAbortCode::ObjectDoesNotExist,
        );
        assert_eq!(ours, theirs);
    }
}
