//! The one bus abstraction every node uses: a node never knows which backend carries it.

use crate::frame::{CanFrame, RxFrame};
use crate::transport::udp::wire::WireError;
use std::net::IpAddr;
use std::sync::Arc;
use thiserror::Error;

/// A bus's name inside an error: shared, so that building an error on the
/// receive or send path (a hostile datagram, a full queue) does not allocate.
pub type BusName = Arc<str>;

/// Why a received frame or datagram was refused. Plain data, no heap: a flood
/// of bad datagrams must not allocate on the real-time thread.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MalformedReason {
    /// The datagram is not a python-can `udp_multicast` frame (names the field).
    #[error(transparent)]
    Wire(#[from] WireError),
    /// A datagram from another host on a host-only UDP bus.
    #[error(
        "datagram from {} refused: the bus is host-only (udp:…:lan accepts other hosts)",
        sender(.from)
    )]
    ForeignSender {
        /// The sender's address, when the kernel gave one.
        from: Option<IpAddr>,
    },
    /// A datagram longer than the receive buffer.
    #[error("datagram longer than {limit_bytes} bytes")]
    Oversize {
        /// The receive buffer's length, bytes.
        limit_bytes: usize,
    },
    /// A kernel read that is not a CAN frame.
    #[error("{0}")]
    Kernel(&'static str),
}

fn sender(from: &Option<IpAddr>) -> String {
    from.map_or_else(|| "an unknown address".to_string(), |ip| ip.to_string())
}

/// Errors a transport reports. Each names the bus and, where it applies, the frame.
#[derive(Debug, Error)]
pub enum BusError {
    /// The kernel has no CAN support at all (socket(AF_CAN) fails with EAFNOSUPPORT).
    #[error(
        "this kernel has no CAN support (socket(AF_CAN) failed with EAFNOSUPPORT): \
         kernel SocketCAN interface '{iface}' cannot be used here; use --bus sim \
         (simulated bus) or --bus udp (UDP multicast host bus, python-can compatible), \
         or run in the qemu guest (tests/vcan-guest)"
    )]
    NoKernelCan { iface: String },
    /// The interface does not exist (ENODEV) or is down.
    #[error("CAN interface '{iface}' not found or not up: {source} (create it with `ip link add dev {iface} type vcan && ip link set up {iface}`)")]
    NoInterface {
        iface: String,
        source: std::io::Error,
    },
    /// The frame does not fit the bus (FD frame on a classic socket, etc.).
    #[error("bus '{bus}': frame 0x{id:X} rejected: {reason}")]
    Rejected {
        bus: BusName,
        id: u32,
        reason: String,
    },
    /// A malformed frame arrived (bad wire encoding on the UDP bus, truncated read).
    #[error("bus '{bus}': malformed frame received: {reason}")]
    Malformed {
        bus: BusName,
        reason: MalformedReason,
    },
    /// The transmit queue is full (ENOBUFS on SocketCAN, full ring on the simulated bus).
    #[error("bus '{bus}': transmit queue full, frame 0x{id:X} not sent")]
    TxQueueFull { bus: BusName, id: u32 },
    /// The controller is bus-off (simulated fault confinement or a kernel error frame).
    #[error("bus '{bus}': node is bus-off")]
    BusOff { bus: BusName },
    /// Any other I/O error from the operating system.
    #[error("bus '{bus}': {context}: {source}")]
    Io {
        bus: BusName,
        context: &'static str,
        source: std::io::Error,
    },
}

/// One node's port on a CAN bus.
///
/// Contract for real-time use: `send` and `recv_until` never allocate, and
/// `recv_until` never waits past its deadline. A port does not receive its own
/// transmissions (as SocketCAN with CAN_RAW_RECV_OWN_MSGS off).
pub trait CanBus: Send {
    /// Queue `frame` for transmission; never blocks.
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError>;

    /// The next received frame, waiting until at most `deadline_mono_ns` on
    /// this bus's clock ([`CanBus::now_ns`]); `Ok(None)` when the deadline passes.
    /// A deadline in the past polls without waiting.
    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, BusError>;

    /// This bus's clock, ns: CLOCK_MONOTONIC on real transports, virtual time on
    /// the simulated bus in virtual-time mode.
    fn now_ns(&self) -> u64;

    /// Wall time matching [`CanBus::now_ns`] (ns since the Unix epoch), used to
    /// stamp transmitted frames in the record.
    fn wall_ns(&self) -> u64;

    /// Sleep until `deadline_mono_ns` on this bus's clock. Real transports use
    /// clock_nanosleep(TIMER_ABSTIME); the simulated bus in virtual time advances
    /// its clock (delivering frames to the devices it hosts) instead.
    fn sleep_until(&mut self, deadline_mono_ns: u64);

    /// A short description for the record and error messages, e.g. `udp:239.74.163.2:43113`.
    fn describe(&self) -> String;
}

impl CanBus for Box<dyn CanBus> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, BusError> {
        (**self).recv_until(deadline_mono_ns)
    }
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
    fn wall_ns(&self) -> u64 {
        (**self).wall_ns()
    }
    fn sleep_until(&mut self, deadline_mono_ns: u64) {
        (**self).sleep_until(deadline_mono_ns)
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}
