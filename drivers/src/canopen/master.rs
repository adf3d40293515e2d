//! The CANopen master's confirmed services, before the cycle: NMT, SDO
//! transfers (canopen-rs's client), waiting for boot-ups and scanning the bus.
//!
//! These block on the bus with deadlines and allocate freely: they are
//! start-up and tooling work (the CLI, a driver's configuration), never the
//! 1 kHz path.

use super::abort::abort_name;
use super::{check_node_id, HEARTBEAT_BASE, NMT_COB_ID, SDO_RX_BASE, SDO_TX_BASE};
use crate::bus::{BusError, CanBus};
use crate::frame::CanFrame;
use canopen_rs::sdo::{SdoClient, SdoEvent};
use canopen_rs::{Address, DataType, NodeId, Value};
use thiserror::Error;

/// Why a master service failed.
#[derive(Debug, Error)]
pub enum MasterError {
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A node ID out of 1..=127.
    #[error("{0}")]
    NodeId(String),
    /// The node aborted the SDO transfer.
    #[error("node {node}: SDO {index:04X}sub{sub:X} aborted with 0x{code:08X} ({name})")]
    Abort {
        node: u8,
        index: u16,
        sub: u8,
        code: u32,
        name: &'static str,
    },
    /// No answer in time.
    #[error("node {node}: no answer to {what} within {timeout_ms} ms")]
    Timeout {
        node: u8,
        what: String,
        timeout_ms: u64,
    },
    /// These nodes sent no boot-up in time.
    #[error("no boot-up from node(s) {missing:?} within {timeout_ms} ms")]
    NeverBooted { missing: Vec<u8>, timeout_ms: u64 },
}

/// An NMT node-control command (CiA 301 §7.2.8.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nmt {
    /// Start remote node (→ operational).
    Start = 0x01,
    /// Stop remote node (→ stopped).
    Stop = 0x02,
    /// Enter pre-operational.
    PreOperational = 0x80,
    /// Reset node.
    ResetNode = 0x81,
    /// Reset communication.
    ResetCommunication = 0x82,
}

/// The NMT state a heartbeat reports.
pub fn nmt_state_name(byte: u8) -> &'static str {
    match byte & 0x7F {
        0x00 => "boot-up",
        0x04 => "stopped",
        0x05 => "operational",
        0x7F => "pre-operational",
        _ => "unknown",
    }
}

/// A node found on the bus by [`Master::scan`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoundNode {
    /// Node ID.
    pub id: u8,
    /// Device type (0x1000), if the node answered SDO.
    pub device_type: Option<u32>,
    /// Identity 0x1018 sub 1..4 (vendor, product, revision, serial), where read.
    pub identity: [Option<u32>; 4],
    /// Last heartbeat or boot-up state seen.
    pub nmt_state: Option<u8>,
}

/// A CANopen master's services on one bus port.
pub struct Master<'a> {
    bus: &'a mut dyn CanBus,
    /// How long a confirmed service waits for an answer, ns.
    pub timeout_ns: u64,
    heartbeats: [Option<u8>; 128],
}

impl<'a> Master<'a> {
    /// A master on `bus` waiting `timeout_ms` for each answer.
    pub fn new(bus: &'a mut dyn CanBus, timeout_ms: u64) -> Self {
        Master {
            bus,
            timeout_ns: timeout_ms * 1_000_000,
            heartbeats: [None; 128],
        }
    }

    fn node(id: u32) -> Result<u8, MasterError> {
        check_node_id(id).map_err(MasterError::NodeId)
    }

    fn note(&mut self, f: &CanFrame) {
        let id = f.id();
        if (HEARTBEAT_BASE + 1..=HEARTBEAT_BASE + 127).contains(&id)
            && f.len() == 1
            && !f.is_remote()
        {
            self.heartbeats[(id - HEARTBEAT_BASE) as usize] = Some(f.data()[0]);
        }
    }

    /// The bus clock, ns.
    pub fn now_ns(&self) -> u64 {
        self.bus.now_ns()
    }

    /// Take (and note the heartbeats of) every frame until `deadline_ns`.
    pub fn drain_until(&mut self, deadline_ns: u64) -> Result<(), MasterError> {
        while let Some(rx) = self.bus.recv_until(deadline_ns)? {
            self.note(&rx.frame);
        }
        Ok(())
    }

    /// Send an NMT command to `node` (0: all nodes).
    pub fn nmt(&mut self, cmd: Nmt, node: u32) -> Result<(), MasterError> {
        let target = if node == 0 { 0 } else { Self::node(node)? };
        let f = CanFrame::new(NMT_COB_ID, &[cmd as u8, target])
            .map_err(|_| MasterError::NodeId(format!("NMT frame for node {node}")))?;
        self.bus.send(&f)?;
        Ok(())
    }

    /// Wait until every node of `nodes` sent its boot-up (after a reset).
    pub fn wait_boot(&mut self, nodes: &[u8], timeout_ms: u64) -> Result<(), MasterError> {
        let deadline = self.bus.now_ns() + timeout_ms * 1_000_000;
        let mut seen = vec![false; nodes.len()];
        while !seen.iter().all(|s| *s) {
            match self.bus.recv_until(deadline)? {
                Some(rx) => {
                    self.note(&rx.frame);
                    let id = rx.frame.id();
                    if rx.frame.data() == [0] {
                        for (k, n) in nodes.iter().enumerate() {
                            if id == HEARTBEAT_BASE + u32::from(*n) {
                                seen[k] = true;
                            }
                        }
                    }
                }
                None => {
                    let missing = nodes
                        .iter()
                        .zip(&seen)
                        .filter(|(_, s)| !**s)
                        .map(|(n, _)| *n)
                        .collect();
                    return Err(MasterError::NeverBooted {
                        missing,
                        timeout_ms,
                    });
                }
            }
        }
        Ok(())
    }

    fn transfer(
        &mut self,
        node: u8,
        addr: Address,
        client: &mut SdoClient,
        mut req: [u8; 8],
    ) -> Result<Option<Value>, MasterError> {
        let what = format!("SDO {:04X}sub{:X}", addr.index, addr.subindex);
        loop {
            let f = CanFrame::new(SDO_RX_BASE + u32::from(node), &req)
                .map_err(|_| MasterError::NodeId(format!("SDO frame for node {node}")))?;
            self.bus.send(&f)?;
            let deadline = self.bus.now_ns() + self.timeout_ns;
            let resp = loop {
                match self.bus.recv_until(deadline)? {
                    Some(rx)
                        if rx.frame.id() == SDO_TX_BASE + u32::from(node)
                            && rx.frame.len() == 8 =>
                    {
                        let mut p = [0u8; 8];
                        p.copy_from_slice(rx.frame.data());
                        break p;
                    }
                    Some(rx) => self.note(&rx.frame),
                    None => {
                        return Err(MasterError::Timeout {
                            node,
                            what,
                            timeout_ms: self.timeout_ns / 1_000_000,
                        })
                    }
                }
            };
            match client.on_response(&resp) {
                SdoEvent::Send(next) => req = next,
                SdoEvent::Complete(v) => return Ok(v),
                SdoEvent::Aborted(code) => {
                    return Err(MasterError::Abort {
                        node,
                        index: addr.index,
                        sub: addr.subindex,
                        code,
                        name: abort_name(code).unwrap_or("not a CiA 301 abort code"),
                    })
                }
            }
        }
    }

    /// SDO upload (read) of `index`/`sub` from `node`: the raw bytes (up to 32).
    pub fn sdo_read(&mut self, node: u32, index: u16, sub: u8) -> Result<Vec<u8>, MasterError> {
        let n = Self::node(node)?;
        let nid = NodeId::new(n).map_err(|_| MasterError::NodeId(format!("node {node}")))?;
        let mut client = SdoClient::new(nid);
        let addr = Address::new(index, sub);
        let req = client.read(addr, DataType::OctetString);
        match self.transfer(n, addr, &mut client, req)? {
            Some(Value::OctetString(s)) => Ok(s.as_bytes().to_vec()),
            Some(other) => {
                let mut buf = [0u8; 8];
                let len = other.encode_le(&mut buf).unwrap_or(0);
                Ok(buf[..len].to_vec())
            }
            None => Ok(Vec::new()),
        }
    }

    /// SDO upload of an unsigned value of up to 4 bytes.
    pub fn sdo_read_u32(&mut self, node: u32, index: u16, sub: u8) -> Result<u32, MasterError> {
        let b = self.sdo_read(node, index, sub)?;
        let mut w = [0u8; 4];
        for (d, s) in w.iter_mut().zip(&b) {
            *d = *s;
        }
        Ok(u32::from_le_bytes(w))
    }

    /// SDO download (write) of `value` to `index`/`sub` of `node`.
    pub fn sdo_write(
        &mut self,
        node: u32,
        index: u16,
        sub: u8,
        value: Value,
    ) -> Result<(), MasterError> {
        let n = Self::node(node)?;
        let nid = NodeId::new(n).map_err(|_| MasterError::NodeId(format!("node {node}")))?;
        let mut client = SdoClient::new(nid);
        let addr = Address::new(index, sub);
        let req = client.write(addr, value);
        self.transfer(n, addr, &mut client, req).map(|_| ())
    }

    /// Find the nodes on the bus: an SDO read of 0x1000 to every ID (as
    /// python canopen's scanner does) and every heartbeat heard within
    /// `listen_ms`; then each node's identity 0x1018.
    pub fn scan(&mut self, listen_ms: u64) -> Result<Vec<FoundNode>, MasterError> {
        let mut device_type = [None; 128];
        for id in 1..=127u32 {
            let req = [0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0];
            if let Ok(f) = CanFrame::new(SDO_RX_BASE + id, &req) {
                self.bus.send(&f)?;
            }
        }
        let deadline = self.bus.now_ns() + listen_ms * 1_000_000;
        while let Some(rx) = self.bus.recv_until(deadline)? {
            let f = rx.frame;
            self.note(&f);
            let id = f.id();
            if (SDO_TX_BASE + 1..=SDO_TX_BASE + 127).contains(&id) && f.len() == 8 {
                let d = f.data();
                if d[0] & 0xE0 == 0x40 && d[1] == 0x00 && d[2] == 0x10 {
                    device_type[(id - SDO_TX_BASE) as usize] =
                        Some(u32::from_le_bytes([d[4], d[5], d[6], d[7]]));
                }
            }
        }
        let mut found = Vec::new();
        for id in 1..=127u8 {
            let dt = device_type[id as usize];
            if dt.is_none() && self.heartbeats[id as usize].is_none() {
                continue;
            }
            let mut identity = [None; 4];
            if dt.is_some() {
                for (k, slot) in identity.iter_mut().enumerate() {
                    *slot = self.sdo_read_u32(u32::from(id), 0x1018, k as u8 + 1).ok();
                }
            }
            found.push(FoundNode {
                id,
                device_type: dt,
                identity,
                nmt_state: self.heartbeats[id as usize],
            });
        }
        Ok(found)
    }
}
