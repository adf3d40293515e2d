//! `bench canopen …`: scan the bus, SDO read/write, NMT commands, with the
//! master services of [`drivers::canopen::master`].

use crate::run::BusChoice;
use anyhow::{bail, Context, Result};
use canopen_rs::Value;
use clap::Subcommand;
use drivers::canopen::eds::parse_int;
use drivers::canopen::master::{nmt_state_name, Master, Nmt};

/// `bench canopen` sub-commands.
#[derive(Subcommand)]
pub enum CanopenCmd {
    /// List the nodes present (SDO 0x1000 answers and heartbeats), with identity 0x1018.
    Scan {
        /// Bus: `udp`, `udp:GROUP:PORT`, or a SocketCAN interface.
        #[arg(long, default_value = "udp")]
        bus: BusChoice,
        /// How long to listen, ms.
        #[arg(long, default_value_t = 500)]
        listen_ms: u64,
    },
    /// SDO upload or download.
    Sdo {
        /// `read` or `write`.
        #[arg(value_parser = ["read", "write"])]
        op: String,
        /// Node ID (1..=127).
        node: u32,
        /// Object index (`0x1018`).
        index: String,
        /// Sub-index.
        sub: String,
        /// Value to write (decimal or 0x hex).
        value: Option<String>,
        /// Data type of the written value: u8, u16, u32, i8, i16, i32.
        #[arg(long = "type", default_value = "u32")]
        data_type: String,
        /// Bus: `udp`, `udp:GROUP:PORT`, or a SocketCAN interface.
        #[arg(long, default_value = "udp")]
        bus: BusChoice,
        /// SDO timeout, ms.
        #[arg(long, default_value_t = 500)]
        timeout_ms: u64,
    },
    /// NMT node control.
    Nmt {
        /// start, stop, preop, reset or reset-comm.
        #[arg(value_parser = ["start", "stop", "preop", "reset", "reset-comm"])]
        cmd: String,
        /// Node ID (1..=127; 0 = all nodes).
        node: u32,
        /// Bus: `udp`, `udp:GROUP:PORT`, or a SocketCAN interface.
        #[arg(long, default_value = "udp")]
        bus: BusChoice,
    },
}

fn number<T: TryFrom<i128>>(s: &str, what: &str) -> Result<T> {
    parse_int(s)
        .and_then(|v| T::try_from(v).ok())
        .with_context(|| format!("{what} '{s}' is not a number in range"))
}

/// Run one `bench canopen` command; the exit status.
pub fn run(cmd: CanopenCmd) -> Result<i32> {
    let bus_of = |b: &BusChoice| -> Result<Box<dyn drivers::CanBus>> {
        if matches!(b, BusChoice::Sim) {
            bail!("bench canopen needs a real bus (udp, udp:GROUP:PORT or a SocketCAN interface), not sim");
        }
        Ok(crate::run::open_port(b, None, "canopen", false)?)
    };
    match cmd {
        CanopenCmd::Scan { bus, listen_ms } => {
            let mut port = bus_of(&bus)?;
            let mut m = Master::new(port.as_mut(), 300);
            let found = m.scan(listen_ms)?;
            if found.is_empty() {
                println!("no CANopen node answered on {}", port.describe());
                return Ok(1);
            }
            println!("node  device_type  vendor      product     revision    serial      nmt");
            let hex = |v: Option<u32>| {
                v.map(|x| format!("0x{x:08X}"))
                    .unwrap_or_else(|| "-".into())
            };
            for n in found {
                println!(
                    "{:<5} {:<12} {:<11} {:<11} {:<11} {:<11} {}",
                    n.id,
                    hex(n.device_type),
                    hex(n.identity[0]),
                    hex(n.identity[1]),
                    hex(n.identity[2]),
                    hex(n.identity[3]),
                    n.nmt_state.map(nmt_state_name).unwrap_or("-")
                );
            }
            Ok(0)
        }
        CanopenCmd::Sdo {
            op,
            node,
            index,
            sub,
            value,
            data_type,
            bus,
            timeout_ms,
        } => {
            let index: u16 = number(&index, "index")?;
            let sub: u8 = number(&sub, "sub-index")?;
            let mut port = bus_of(&bus)?;
            let mut m = Master::new(port.as_mut(), timeout_ms);
            if op == "read" {
                let b = m.sdo_read(node, index, sub)?;
                let hex: Vec<String> = b.iter().map(|x| format!("{x:02X}")).collect();
                if b.len() <= 4 && !b.is_empty() {
                    let mut w = [0u8; 4];
                    w[..b.len()].copy_from_slice(&b);
                    let v = u32::from_le_bytes(w);
                    println!(
                        "{node} {index:04X}sub{sub:X} = 0x{v:0width$X} ({v}) [{}]",
                        hex.join(" "),
                        width = b.len() * 2
                    );
                } else {
                    let text = String::from_utf8_lossy(&b);
                    println!(
                        "{node} {index:04X}sub{sub:X} = [{}] \"{text}\"",
                        hex.join(" ")
                    );
                }
            } else {
                let Some(v) = value else {
                    bail!("sdo write needs a VALUE")
                };
                let val = match data_type.as_str() {
                    "u8" => Value::Unsigned8(number(&v, "value")?),
                    "u16" => Value::Unsigned16(number(&v, "value")?),
                    "u32" => Value::Unsigned32(number(&v, "value")?),
                    "i8" => Value::Integer8(number(&v, "value")?),
                    "i16" => Value::Integer16(number(&v, "value")?),
                    "i32" => Value::Integer32(number(&v, "value")?),
                    other => bail!("--type {other}: expected u8, u16, u32, i8, i16 or i32"),
                };
                m.sdo_write(node, index, sub, val)?;
                println!("{node} {index:04X}sub{sub:X} written");
            }
            Ok(0)
        }
        CanopenCmd::Nmt { cmd, node, bus } => {
            let c = match cmd.as_str() {
                "start" => Nmt::Start,
                "stop" => Nmt::Stop,
                "preop" => Nmt::PreOperational,
                "reset" => Nmt::ResetNode,
                _ => Nmt::ResetCommunication,
            };
            let mut port = bus_of(&bus)?;
            let mut m = Master::new(port.as_mut(), 500);
            m.nmt(c, node)?;
            if matches!(c, Nmt::ResetNode | Nmt::ResetCommunication) && node != 0 {
                m.wait_boot(&[node as u8], 2000)?;
                println!("node {node}: reset, boot-up received");
            } else {
                println!("node {node}: NMT {cmd} sent");
            }
            Ok(0)
        }
    }
}
