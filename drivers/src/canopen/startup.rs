//! The master's start-up and shutdown of one CiA 402 drive, before the first
//! cycle and after the last (the driver lifecycle's `start` / `stop`, never
//! the 1 kHz path): NMT reset communication and the boot-up wait, PDO
//! configuration over SDO from the EDS (0x1400/0x1600, 0x1800/0x1A00) with
//! the node ID of the scenario, the mode of operation (0x6060), NMT start,
//! the CiA 402 power-up to operation enabled, and the quick stop at the end.
//!
//! The PDO layout the bench-side drivers decode ([`DRIVE_PDOS`]) is checked
//! against the EDS before anything is sent: every mapped object must exist
//! in the EDS with `PDOMapping=1`, its size must match, a PDO holds at most
//! 8 bytes — errors name the EDS file, the PDO and the object.

use super::cia402::{power_up_step, Command, State};
use super::eds::Eds;
use super::master::{Master, MasterError, Nmt};
use crate::bus::CanBus;
use canopen_rs::Value;

/// One PDO the drivers expect: its communication and mapping parameter
/// indices and the objects it maps, in order (index, sub, bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoSpec {
    /// Name for errors (`"TPDO1"`).
    pub name: &'static str,
    /// Communication parameter index (0x1400.., 0x1800..).
    pub comm: u16,
    /// Mapping parameter index (0x1600.., 0x1A00..).
    pub map: u16,
    /// Mapped objects: (index, sub-index, length in bits).
    pub entries: &'static [(u16, u8, u8)],
}

impl PdoSpec {
    /// A mapping entry as CiA 301 writes it (index << 16 | sub << 8 | bits).
    pub fn entry_word(e: (u16, u8, u8)) -> u32 {
        (u32::from(e.0) << 16) | (u32::from(e.1) << 8) | u32::from(e.2)
    }
}

/// The layout of `eds/hilbench-drive.eds` that
/// [`super::drive_driver::Cia402VelocityDriver`] and
/// [`super::drive_driver::Cia402FinDriver`] decode.
pub const DRIVE_PDOS: &[PdoSpec] = &[
    PdoSpec {
        name: "RPDO1",
        comm: 0x1400,
        map: 0x1600,
        entries: &[(0x6040, 0, 16), (0x60FF, 0, 32)],
    },
    PdoSpec {
        name: "RPDO2",
        comm: 0x1401,
        map: 0x1601,
        entries: &[(0x607A, 0, 32), (0x6060, 0, 8)],
    },
    PdoSpec {
        name: "TPDO1",
        comm: 0x1800,
        map: 0x1A00,
        entries: &[(0x6041, 0, 16), (0x6064, 0, 32)],
    },
    PdoSpec {
        name: "TPDO2",
        comm: 0x1801,
        map: 0x1A01,
        entries: &[(0x606C, 0, 32), (0x6077, 0, 16), (0x6061, 0, 8)],
    },
];

/// Timeouts and the mode of one drive's start-up (from the scenario).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartupConfig {
    /// Wait for the boot-up after reset communication, ms.
    pub boot_timeout_ms: u64,
    /// Wait for each SDO answer, ms.
    pub sdo_timeout_ms: u64,
    /// Power-up to operation enabled, and quick stop to rest, at most this long, ms.
    pub state_timeout_ms: u64,
    /// Mode of operation written to 0x6060 (8 CSP, 9 CSV).
    pub mode: i8,
}

impl Default for StartupConfig {
    /// 2 s boot-up, 100 ms SDO, 2 s power-up / quick stop; CSV.
    fn default() -> Self {
        StartupConfig {
            boot_timeout_ms: 2000,
            sdo_timeout_ms: 100,
            state_timeout_ms: 2000,
            mode: 9,
        }
    }
}

/// What the drive said at the end of a start-up or a quick stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveReport {
    /// Its state (statusword 0x6041).
    pub state: Option<State>,
    /// The statusword.
    pub statusword: u16,
    /// Velocity actual 0x606C, mrad/s.
    pub velocity_mradps: i32,
    /// Position actual 0x6064, counts.
    pub position_counts: i32,
}

/// Check `pdos` against `eds`: every mapping parameter and mapped object
/// present, mappable, of the stated size, at most 64 bits per PDO, and the
/// EDS's default mapping equal to the layout (the drivers decode it).
pub fn check_layout(eds: &Eds, pdos: &[PdoSpec]) -> Result<(), String> {
    for p in pdos {
        let bits: u32 = p.entries.iter().map(|e| u32::from(e.2)).sum();
        if bits > 64 {
            return Err(format!(
                "{}: {} maps {bits} bits, more than the 8 bytes of a CAN frame",
                eds.file, p.name
            ));
        }
        for (k, e) in p.entries.iter().enumerate() {
            let obj = eds.var(e.0, e.1).ok_or_else(|| {
                format!(
                    "{}: {} maps object {:04X}sub{:X}, which the EDS lacks",
                    eds.file, p.name, e.0, e.1
                )
            })?;
            if !obj.pdo_mappable {
                return Err(format!(
                    "{}: {} maps object {:04X}sub{:X} ({}), which has PDOMapping=0 (line {})",
                    eds.file, p.name, e.0, e.1, obj.name, obj.line
                ));
            }
            let size = obj.data_type.fixed_size().map(|b| b * 8);
            if size != Some(usize::from(e.2)) {
                return Err(format!(
                    "{}: {} maps {:04X}sub{:X} ({}) with {} bits, its data type has {size:?}",
                    eds.file, p.name, e.0, e.1, obj.name, e.2
                ));
            }
            let default = eds
                .var(p.map, k as u8 + 1)
                .and_then(|v| super::eds::parse_int(&v.default));
            if default != Some(i128::from(PdoSpec::entry_word(*e))) {
                return Err(format!(
                    "{}: {:04X}sub{} is {:?}, the drivers decode 0x{:08X} there",
                    eds.file,
                    p.map,
                    k + 1,
                    eds.var(p.map, k as u8 + 1).map(|v| v.default.as_str()),
                    PdoSpec::entry_word(*e)
                ));
            }
        }
    }
    Ok(())
}

fn eds_u32(eds: &Eds, index: u16, sub: u8, node: u8) -> Result<u32, String> {
    let v = eds
        .var(index, sub)
        .ok_or_else(|| format!("{}: no object {index:04X}sub{sub:X}", eds.file))?;
    match v.value(node) {
        Ok(Value::Unsigned32(x)) => Ok(x),
        Ok(Value::Unsigned8(x)) => Ok(u32::from(x)),
        Ok(other) => Err(format!(
            "{}: {index:04X}sub{sub:X} has type {other:?}, not an unsigned",
            eds.file
        )),
        Err(e) => Err(format!("{}: {index:04X}sub{sub:X}: {e}", eds.file)),
    }
}

/// Write one PDO's communication and mapping parameters over SDO (the
/// CiA 301 sequence: disable the COB-ID, transmission type, mapping count 0,
/// entries, count, enable), the COB-ID and transmission type taken from the
/// EDS for `node`.
pub fn configure_pdo(m: &mut Master, eds: &Eds, node: u8, p: &PdoSpec) -> Result<(), String> {
    let cob = eds_u32(eds, p.comm, 1, node)?;
    let ttype = eds_u32(eds, p.comm, 2, node)?;
    let n = u32::from(node);
    let e = |e: MasterError| format!("{}: {e}", p.name);
    m.sdo_write(n, p.comm, 1, Value::Unsigned32(cob | 0x8000_0000))
        .map_err(e)?;
    m.sdo_write(n, p.comm, 2, Value::Unsigned8(ttype as u8))
        .map_err(e)?;
    m.sdo_write(n, p.map, 0, Value::Unsigned8(0)).map_err(e)?;
    for (k, entry) in p.entries.iter().enumerate() {
        m.sdo_write(
            n,
            p.map,
            k as u8 + 1,
            Value::Unsigned32(PdoSpec::entry_word(*entry)),
        )
        .map_err(e)?;
    }
    m.sdo_write(n, p.map, 0, Value::Unsigned8(p.entries.len() as u8))
        .map_err(e)?;
    m.sdo_write(n, p.comm, 1, Value::Unsigned32(cob & 0x7FFF_FFFF))
        .map_err(e)
}

/// The drive's statusword, velocity and position, read over SDO.
pub fn read_report(m: &mut Master, node: u8) -> Result<DriveReport, MasterError> {
    let n = u32::from(node);
    let sw = m.sdo_read_u32(n, 0x6041, 0)? as u16;
    let v = m.sdo_read_u32(n, 0x606C, 0)? as i32;
    let p = m.sdo_read_u32(n, 0x6064, 0)? as i32;
    Ok(DriveReport {
        state: State::from_statusword(sw),
        statusword: sw,
        velocity_mradps: v,
        position_counts: p,
    })
}

fn pause(m: &mut Master, ms: u64) -> Result<(), MasterError> {
    let until = m.now_ns() + ms * 1_000_000;
    m.drain_until(until)
}

/// NMT start-up of drive `node` on `bus`: reset communication, boot-up (a
/// timeout names the node), PDOs from `eds`, 0x6060 = `cfg.mode`, the target
/// set to where the drive is (CSP: position actual; CSV: 0), NMT start, then
/// the CiA 402 power-up over SDO to operation enabled.
pub fn start_drive(
    bus: &mut dyn CanBus,
    eds: &Eds,
    node: u8,
    cfg: &StartupConfig,
) -> Result<DriveReport, String> {
    check_layout(eds, DRIVE_PDOS)?;
    let mut m = Master::new(bus, cfg.sdo_timeout_ms);
    let n = u32::from(node);
    let s = |e: MasterError| e.to_string();
    m.nmt(Nmt::ResetCommunication, n).map_err(s)?;
    m.wait_boot(&[node], cfg.boot_timeout_ms).map_err(s)?;
    for p in DRIVE_PDOS {
        configure_pdo(&mut m, eds, node, p)?;
    }
    m.sdo_write(n, 0x6060, 0, Value::Integer8(cfg.mode))
        .map_err(s)?;
    let here = m.sdo_read_u32(n, 0x6064, 0).map_err(s)? as i32;
    m.sdo_write(n, 0x607A, 0, Value::Integer32(here))
        .map_err(s)?;
    m.sdo_write(n, 0x60FF, 0, Value::Integer32(0)).map_err(s)?;
    m.nmt(Nmt::Start, n).map_err(s)?;
    let deadline = m.now_ns() + cfg.state_timeout_ms * 1_000_000;
    let mut last_cw = 0u16;
    loop {
        let r = read_report(&mut m, node).map_err(s)?;
        match r.state {
            Some(State::OperationEnabled) => return Ok(r),
            Some(st) => {
                if let Some(cw) = power_up_step(st, last_cw) {
                    m.sdo_write(n, 0x6040, 0, Value::Unsigned16(cw))
                        .map_err(s)?;
                    last_cw = cw;
                }
            }
            None => {}
        }
        if m.now_ns() > deadline {
            return Err(format!(
                "node {node}: not in operation enabled within {} ms (statusword 0x{:04X}, {:?})",
                cfg.state_timeout_ms, r.statusword, r.state
            ));
        }
        pause(&mut m, 1).map_err(s)?;
    }
}

/// Quick stop of drive `node` over SDO (controlword 0x6040 = quick stop),
/// then wait until it is at rest: switch on disabled, or quick stop active
/// with velocity actual 0.
pub fn quick_stop_drive(
    bus: &mut dyn CanBus,
    node: u8,
    cfg: &StartupConfig,
) -> Result<DriveReport, String> {
    let mut m = Master::new(bus, cfg.sdo_timeout_ms);
    let n = u32::from(node);
    let s = |e: MasterError| e.to_string();
    m.sdo_write(
        n,
        0x6040,
        0,
        Value::Unsigned16(Command::QuickStop.controlword()),
    )
    .map_err(s)?;
    let deadline = m.now_ns() + cfg.state_timeout_ms * 1_000_000;
    loop {
        let r = read_report(&mut m, node).map_err(s)?;
        let at_rest = match r.state {
            Some(State::SwitchOnDisabled) => true,
            Some(State::QuickStopActive) => r.velocity_mradps == 0,
            // Not powered: nothing to stop.
            Some(State::ReadyToSwitchOn | State::NotReadyToSwitchOn | State::Fault) => true,
            _ => false,
        };
        if at_rest {
            return Ok(r);
        }
        if m.now_ns() > deadline {
            return Err(format!(
                "node {node}: not at rest {} ms after quick stop (statusword 0x{:04X}, {} mrad/s)",
                cfg.state_timeout_ms, r.statusword, r.velocity_mradps
            ));
        }
        pause(&mut m, 1).map_err(s)?;
    }
}
