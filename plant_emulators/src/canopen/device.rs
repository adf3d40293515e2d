//! A CANopen (CiA 301) device on the bus: canopen-rs's sans-I/O node, hosted
//! as a [`BusNode`], with what a real device adds around it — boot-up and the
//! heartbeat timer (0x1017), RPDOs buffered and applied on SYNC, TPDOs sent on
//! SYNC, PDO (re)configuration over SDO only in pre-operational with the
//! mapping checked (CiA 301 §7.4.7.2), reset node / reset communication, EMCY.
//!
//! The device's own behaviour (a drive, a sensor) is an [`Application`] that
//! reads and writes the object dictionary.

use canopen_rs::{nmt::NmtState, Address, ErrorRegister, Node, NodeId, ObjectDictionary, Value};
use drivers::canopen::abort::{
    abort_payload, ABORT_DEVICE_STATE, ABORT_NOT_MAPPABLE, ABORT_NO_OBJECT, ABORT_PDO_TOO_LONG,
};
use drivers::canopen::{Eds, EdsError, HEARTBEAT_BASE, SDO_RX_BASE, SDO_TX_BASE, SYNC_COB_ID};
use drivers::{BusNode, CanFrame, Outbox, RxFrame};
use thiserror::Error;

/// Object dictionary capacity of an emulated device, entries.
pub const OD_CAPACITY: usize = 192;
/// The object dictionary type of an emulated device.
pub type Od = ObjectDictionary<OD_CAPACITY>;
/// RPDOs and TPDOs per device (the predefined connection set's four).
pub const MAX_PDOS: usize = 4;

/// Why a device could not be built.
#[derive(Debug, Error)]
pub enum DeviceError {
    /// The node ID is not in 1..=127.
    #[error("CANopen node ID {0} is out of range 1..=127")]
    NodeId(u32),
    /// The EDS could not be turned into a dictionary.
    #[error(transparent)]
    Eds(#[from] EdsError),
    /// The application's parameters are invalid.
    #[error("drive parameters: {0}")]
    Params(String),
    /// The EDS lacks an object the application needs.
    #[error("{file}: object 0x{index:04X}sub{sub} is missing or has the wrong type")]
    Object { file: String, index: u16, sub: u8 },
}

/// An emergency the application raises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emergency {
    /// Emergency error code (CiA 301 table 21; CiA 402 codes 0x8611 etc.).
    pub code: u16,
    /// Error register bits to set (`ErrorRegister::DEVICE_PROFILE`, …).
    pub register: u8,
}

/// What the device does: runs on a fixed step, reading its commands from and
/// writing its actual values to the object dictionary.
pub trait Application: Send {
    /// Fixed step, s.
    fn step_s(&self) -> f64;
    /// Advance one step. `pdo_active`: the node is operational.
    /// Returns an emergency to send, or a fault reset (`Err(())`) to clear them.
    fn step(&mut self, od: &mut Od, pdo_active: bool) -> Option<Result<Emergency, ()>>;
    /// Reset node: back to power-on.
    fn reset(&mut self, od: &mut Od);
}

#[derive(Clone, Copy, Default)]
struct RpdoSlot {
    cob: u16,
    synchronous: bool,
    pending: Option<([u8; 8], u8)>,
}

/// Counters of what the device did, for tests and the record.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeviceStats {
    /// SYNCs received while operational.
    pub syncs: u64,
    /// TPDOs sent.
    pub tpdos: u64,
    /// RPDOs applied.
    pub rpdos: u64,
    /// SDO aborts sent by the PDO-configuration checks.
    pub config_aborts: u64,
    /// Boot-ups sent.
    pub boots: u64,
}

/// A CANopen device hosting `A` on the bus.
pub struct CanopenDevice<A: Application> {
    name: String,
    eds: Eds,
    node: Node<OD_CAPACITY>,
    app: A,
    node_id: u8,
    /// Which (index, sub) may be mapped, with their size in bits.
    mappable: Vec<(u16, u8, u8)>,
    rpdos: [RpdoSlot; MAX_PDOS],
    booted: bool,
    next_step_ns: u64,
    step_ns: u64,
    next_heartbeat_ns: u64,
    stats: DeviceStats,
}

fn frame(cob: u16, data: &[u8]) -> Option<CanFrame> {
    CanFrame::new(u32::from(cob), data).ok()
}

impl<A: Application> CanopenDevice<A> {
    /// The device `node_id` with the dictionary of `eds`, running `app`.
    pub fn new(name: &str, eds: Eds, node_id: u32, mut app: A) -> Result<Self, DeviceError> {
        let id =
            drivers::canopen::check_node_id(node_id).map_err(|_| DeviceError::NodeId(node_id))?;
        let node_id_t = NodeId::new(id).map_err(|_| DeviceError::NodeId(node_id))?;
        let mut od = eds.dictionary::<OD_CAPACITY>(id)?;
        app.reset(&mut od);
        let mappable = eds
            .vars
            .iter()
            .filter(|v| v.pdo_mappable)
            .map(|v| (v.index, v.sub, (v.data_type.size() * 8) as u8))
            .collect();
        let step_ns = ((app.step_s() * 1e9).round() as u64).max(1_000);
        let mut dev = CanopenDevice {
            name: name.to_string(),
            eds,
            node: Node::new(node_id_t, od),
            app,
            node_id: id,
            mappable,
            rpdos: [RpdoSlot::default(); MAX_PDOS],
            booted: false,
            next_step_ns: 0,
            step_ns,
            next_heartbeat_ns: 0,
            stats: DeviceStats::default(),
        };
        dev.reconfigure_pdos();
        Ok(dev)
    }

    /// The node ID.
    pub fn node_id(&self) -> u8 {
        self.node_id
    }
    /// The NMT state.
    pub fn nmt_state(&self) -> NmtState {
        self.node.state()
    }
    /// The object dictionary.
    pub fn od(&self) -> &Od {
        self.node.od()
    }
    /// The object dictionary, for the device side (tests, fault injection).
    pub fn od_mut(&mut self) -> &mut Od {
        self.node.od_mut()
    }
    /// The application.
    pub fn app(&self) -> &A {
        &self.app
    }
    /// What the device did so far.
    pub fn stats(&self) -> DeviceStats {
        self.stats
    }

    fn od_u32(&self, index: u16, sub: u8) -> Option<u32> {
        match self.node.od().read(Address::new(index, sub)).ok()? {
            Value::Unsigned32(v) => Some(v),
            _ => None,
        }
    }
    fn od_u8(&self, index: u16, sub: u8) -> Option<u8> {
        match self.node.od().read(Address::new(index, sub)).ok()? {
            Value::Unsigned8(v) => Some(v),
            _ => None,
        }
    }

    fn reconfigure_pdos(&mut self) {
        self.node.configure_pdos_from_od();
        for n in 0..MAX_PDOS {
            let comm = 0x1400 + n as u16;
            self.rpdos[n] = match self.od_u32(comm, 1) {
                Some(cob) if cob & 0x8000_0000 == 0 => RpdoSlot {
                    cob: (cob & 0x7FF) as u16,
                    synchronous: self.od_u8(comm, 2).map(|t| t <= 240).unwrap_or(false),
                    pending: None,
                },
                _ => RpdoSlot::default(),
            };
        }
    }

    fn heartbeat_period_ns(&self) -> u64 {
        match self.node.od().read(Address::new(0x1017, 0)) {
            Ok(Value::Unsigned16(ms)) => u64::from(ms) * 1_000_000,
            _ => 0,
        }
    }

    fn send(out: &mut Outbox, tx: canopen_rs::TxFrame) {
        if let Some(f) = frame(tx.cob_id, tx.data()) {
            out.push(f);
        }
    }

    fn boot(&mut self, t_ns: u64, out: &mut Outbox) {
        let tx = self.node.boot();
        Self::send(out, tx);
        self.stats.boots += 1;
        self.booted = true;
        let hb = self.heartbeat_period_ns();
        self.next_heartbeat_ns = if hb > 0 { t_ns + hb } else { u64::MAX };
    }

    /// Reset node (`full`) or reset communication: reload the defaults.
    fn reset(&mut self, full: bool) -> Result<(), EdsError> {
        let fresh = self.eds.dictionary::<OD_CAPACITY>(self.node_id)?;
        for v in &self.eds.vars {
            let comm = (0x1000..0x2000).contains(&v.index);
            if full || comm {
                let a = Address::new(v.index, v.sub);
                if let Some(e) = fresh.entry(a) {
                    let _ = self.node.od_mut().set(a, e.value);
                }
            }
        }
        if full {
            self.app.reset(self.node.od_mut());
        }
        self.reconfigure_pdos();
        Ok(())
    }

    /// The PDO-configuration checks a real device makes before accepting an
    /// SDO download into 0x1400..0x1BFF: `Some(abort code)` to refuse it.
    fn check_pdo_config(&self, data: &[u8]) -> Option<(u16, u8, u32)> {
        if data.len() < 8 || data[0] & 0xE0 != 0x20 {
            return None; // not a download initiate
        }
        let index = u16::from_le_bytes([data[1], data[2]]);
        let sub = data[3];
        if !(0x1400..=0x1BFF).contains(&index) {
            return None;
        }
        if self.node.state() == NmtState::Operational {
            return Some((index, sub, ABORT_DEVICE_STATE));
        }
        let is_map = (0x1600..0x1800).contains(&index) || (0x1A00..0x1C00).contains(&index);
        if !is_map || data[0] & 0x02 == 0 {
            return None;
        }
        let value = u32::from_le_bytes([data[4], data[5], data[6], data[7]]);
        if sub == 0 {
            // Enabling n entries: their total must fit in 8 bytes.
            let mut bits = 0u32;
            for s in 1..=(value as u8) {
                bits += self.od_u32(index, s).map(|m| m & 0xFF).unwrap_or(0);
            }
            if bits > 64 {
                return Some((index, sub, ABORT_PDO_TOO_LONG));
            }
        } else if value != 0 {
            let (oi, os, len) = ((value >> 16) as u16, (value >> 8) as u8, value as u8);
            if self.node.od().entry(Address::new(oi, os)).is_none() {
                return Some((index, sub, ABORT_NO_OBJECT));
            }
            let ok = self
                .mappable
                .iter()
                .any(|&(i, s, bits)| i == oi && s == os && bits == len);
            if !ok {
                return Some((index, sub, ABORT_NOT_MAPPABLE));
            }
        }
        None
    }

    fn on_sync(&mut self, out: &mut Outbox) {
        if self.node.state() != NmtState::Operational {
            return;
        }
        self.stats.syncs += 1;
        for n in 0..MAX_PDOS {
            if let Some((data, len)) = self.rpdos[n].pending.take() {
                let cob = self.rpdos[n].cob;
                self.node.on_frame(cob, &data[..len as usize]);
                self.stats.rpdos += 1;
            }
        }
        for tx in self.node.sync_tpdos() {
            Self::send(out, tx);
            self.stats.tpdos += 1;
        }
    }
}

impl<A: Application> BusNode for CanopenDevice<A> {
    fn name(&self) -> &str {
        &self.name
    }

    fn advance_to(&mut self, t_ns: u64, out: &mut Outbox) {
        if !self.booted {
            self.next_step_ns = t_ns;
            self.boot(t_ns, out);
        }
        while self.next_step_ns <= t_ns {
            let operational = self.node.state() == NmtState::Operational;
            match self.app.step(self.node.od_mut(), operational) {
                Some(Ok(e)) => {
                    let tx = self
                        .node
                        .raise_emergency(e.code, ErrorRegister(e.register), [0; 5]);
                    Self::send(out, tx);
                }
                Some(Err(())) => {
                    let tx = self.node.clear_errors();
                    Self::send(out, tx);
                }
                None => {}
            }
            self.next_step_ns += self.step_ns;
        }
        if t_ns >= self.next_heartbeat_ns {
            let tx = self.node.heartbeat();
            Self::send(out, tx);
            let hb = self.heartbeat_period_ns();
            self.next_heartbeat_ns = if hb > 0 { t_ns + hb } else { u64::MAX };
        }
    }

    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        let f = &rx.frame;
        if f.is_extended() || f.is_error() || f.len() > 8 || f.id() > 0x7FF {
            return;
        }
        let cob = f.id() as u16;
        if f.is_remote() {
            if u32::from(cob) == HEARTBEAT_BASE + u32::from(self.node_id) {
                let tx = self.node.node_guard_response();
                Self::send(out, tx);
            }
            return;
        }
        let data = f.data();
        if u32::from(cob) == SYNC_COB_ID && data.len() <= 1 {
            self.on_sync(out);
            return;
        }
        if let Some(n) = self.rpdos.iter().position(|r| r.cob != 0 && r.cob == cob) {
            if self.rpdos[n].synchronous {
                let mut buf = [0u8; 8];
                buf[..data.len()].copy_from_slice(data);
                self.rpdos[n].pending = Some((buf, data.len() as u8));
            } else if self.node.state() == NmtState::Operational {
                self.node.on_frame(cob, data);
                self.stats.rpdos += 1;
            }
            return;
        }
        let sdo = u32::from(cob) == SDO_RX_BASE + u32::from(self.node_id);
        if sdo
            && matches!(
                self.node.state(),
                NmtState::PreOperational | NmtState::Operational
            )
        {
            if let Some((index, sub, code)) = self.check_pdo_config(data) {
                if let Some(f) = frame(
                    (SDO_TX_BASE + u32::from(self.node_id)) as u16,
                    &abort_payload(index, sub, code),
                ) {
                    out.push(f);
                }
                self.stats.config_aborts += 1;
                return;
            }
        }
        // NMT: look at the command before canopen-rs applies it, to tell a
        // reset node from a reset communication.
        let nmt_reset = if cob == 0 && data.len() >= 2 && (data[1] == 0 || data[1] == self.node_id)
        {
            match data[0] {
                0x81 => Some(true),
                0x82 => Some(false),
                _ => None,
            }
        } else {
            None
        };
        if let Some(tx) = self.node.on_frame(cob, data) {
            Self::send(out, tx);
        }
        if let Some(addr) = self.node.take_written_object() {
            if (0x1400..=0x1BFF).contains(&addr.index) {
                self.reconfigure_pdos();
            }
        }
        if let Some(full) = nmt_reset {
            // The EDS built a dictionary at start-up, so it builds one now.
            let _ = self.reset(full);
            self.boot(rx.mono_ns, out);
        }
    }

    fn max_step_ns(&self) -> u64 {
        self.step_ns
    }
}
