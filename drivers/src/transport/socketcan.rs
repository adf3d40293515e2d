//! Kernel SocketCAN (CAN_RAW) transport, classic CAN and CAN FD.
//!
//! Opening goes through the `socketcan` crate (4.x) for the interface lookup,
//! bind and socket options; frames are read and written on the raw descriptor
//! with `recvmsg`/`write`, because
//! - the kernel's receive timestamp must come with the frame (SO_TIMESTAMPNS
//!   control message), not from the racy SIOCGSTAMP ioctl (socketcan-rs #22);
//! - on an FD socket classic frames must be written as 16-byte `can_frame`s
//!   (CAN_MTU) and FD frames as 72-byte `canfd_frame`s (CANFD_MTU); the kernel
//!   tells them apart by the write length (socketcan-rs #57 for the crate's
//!   async FD socket, which writes FD frames only);
//! - reads must not allocate and must honour a deadline (ppoll on the fd).
//!
//! The address family is probed first with `socket(AF_CAN, SOCK_RAW, CAN_RAW)`:
//! a kernel without CONFIG_CAN answers EAFNOSUPPORT ([`BusError::NoKernelCan`],
//! naming the other backends), whereas the crate's `open` would report the
//! misleading ENODEV of the interface lookup.
//!
//! Error frames are enabled (CAN_RAW_ERR_FILTER = CAN_ERR_MASK) unless turned
//! off in [`KernelCanConfig`], and arrive as [`CanFrame::new_error`]`(class, data)`;
//! [`decode_error_frame`] names the class bits and detail bytes.
//! Own transmissions are not received (CAN_RAW_RECV_OWN_MSGS off, the kernel
//! default); other sockets on the host see them (CAN_RAW_LOOPBACK on).

use crate::bus::{BusError, BusName, CanBus, MalformedReason};
use crate::clock;
use crate::frame::{CanFrame, RxFrame, MAX_CLASSIC_LEN, MAX_DATA_LEN};
use crate::transport::udp::sysio;
use ::socketcan::{CanFdSocket, CanSocket, Socket, SocketOptions};
use std::os::fd::{AsRawFd, RawFd};

/// `sizeof(struct can_frame)`: a classic frame on the wire of the socket, bytes.
pub const CAN_MTU: usize = 16;
/// `sizeof(struct canfd_frame)`: an FD frame on the wire of the socket, bytes.
pub const CANFD_MTU: usize = 72;

const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_ERR_FLAG: u32 = 0x2000_0000;
const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
const CAN_SFF_MASK: u32 = 0x0000_07FF;
const CANFD_BRS: u8 = 0x01;
const CANFD_ESI: u8 = 0x02;
const CANFD_FDF: u8 = 0x04;

/// Options of a [`KernelCan`] port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KernelCanConfig {
    /// Enable CAN FD (CAN_RAW_FD_FRAMES): FD and classic frames both ways.
    /// Without it, sending an FD frame is [`BusError::Rejected`].
    pub fd: bool,
    /// Receive error frames (CAN_RAW_ERR_FILTER = CAN_ERR_MASK). Default on.
    pub error_frames: bool,
    /// Other sockets on this host see our frames (CAN_RAW_LOOPBACK). Default on.
    pub loopback: bool,
    /// Receive buffer asked of the kernel, bytes (SO_RCVBUFFORCE as root, else
    /// SO_RCVBUF, which the kernel caps at net.core.rmem_max). Default 4 MiB.
    /// Why: each queued CAN skb costs ≈ 1 kB of the buffer, so the kernel's
    /// default (≈ 208 kB) holds ≈ 200 frames; a process descheduled for tens of
    /// ms (the TCG guest, a loaded host) then loses frames at the socket.
    pub rcvbuf_bytes: usize,
}

impl Default for KernelCanConfig {
    fn default() -> Self {
        KernelCanConfig {
            fd: false,
            error_frames: true,
            loopback: true,
            rcvbuf_bytes: 4 << 20,
        }
    }
}

enum Sock {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

impl Sock {
    fn raw(&self) -> RawFd {
        match self {
            Sock::Classic(s) => s.as_raw_fd(),
            Sock::Fd(s) => s.as_raw_fd(),
        }
    }
}

/// One CAN_RAW socket bound to a kernel CAN interface (`can0`, `vcan0`, `vxcan1`…).
///
/// Receive timestamps are the kernel's (SO_TIMESTAMPNS, CLOCK_REALTIME) with
/// `mono_ns` derived through the wall − monotonic offset at reception
/// ([`TimestampSource::Kernel`](crate::frame::TimestampSource::Kernel)).
pub struct KernelCan {
    sock: Sock,
    iface: String,
    name: BusName,
    fd_enabled: bool,
}

impl std::fmt::Debug for KernelCan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KernelCan")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// Probe `socket(AF_CAN, SOCK_RAW, CAN_RAW)`: `Ok(())` if the kernel has CAN_RAW.
fn probe_af_can() -> std::io::Result<()> {
    // SAFETY: plain socket(2) call; the descriptor is closed right away.
    let fd = unsafe {
        libc::socket(
            libc::AF_CAN,
            libc::SOCK_RAW | libc::SOCK_CLOEXEC,
            libc::CAN_RAW,
        )
    };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` is ours and open.
    unsafe { libc::close(fd) };
    Ok(())
}

/// Ask for a receive buffer of `bytes`: SO_RCVBUFFORCE (needs CAP_NET_ADMIN,
/// ignores rmem_max), else SO_RCVBUF (capped by the kernel at rmem_max).
fn set_rcvbuf(fd: RawFd, bytes: usize) -> std::io::Result<()> {
    let v: libc::c_int = bytes.min(libc::c_int::MAX as usize / 2) as libc::c_int;
    let set = |opt: libc::c_int| {
        // SAFETY: setsockopt(2) on our open descriptor with a c_int option value.
        unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                opt,
                (&v as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        }
    };
    if set(libc::SO_RCVBUFFORCE) == 0 || set(libc::SO_RCVBUF) == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Does this kernel support CAN_RAW sockets (CONFIG_CAN, CONFIG_CAN_RAW)?
/// Says nothing about whether any interface exists.
pub fn kernel_can_available() -> bool {
    probe_af_can().is_ok()
}

impl KernelCan {
    /// Open `iface` (e.g. `"vcan0"`).
    ///
    /// Errors: [`BusError::NoKernelCan`] when the kernel lacks AF_CAN
    /// (EAFNOSUPPORT), [`BusError::NoInterface`] when `iface` does not exist
    /// (ENODEV), [`BusError::Io`] naming the failing step otherwise.
    pub fn open(iface: &str, config: KernelCanConfig) -> Result<Self, BusError> {
        let name: BusName = format!(
            "{}:{iface}",
            if config.fd {
                "socketcan-fd"
            } else {
                "socketcan"
            }
        )
        .into();
        if let Err(e) = probe_af_can() {
            return Err(match e.raw_os_error() {
                Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => BusError::NoKernelCan {
                    iface: iface.to_string(),
                },
                _ => BusError::Io {
                    bus: name.clone(),
                    context: "socket(AF_CAN, SOCK_RAW, CAN_RAW)",
                    source: e,
                },
            });
        }
        let open_err = |e: std::io::Error| match e.raw_os_error() {
            Some(libc::ENODEV) | Some(libc::ENXIO) => BusError::NoInterface {
                iface: iface.to_string(),
                source: e,
            },
            _ => BusError::Io {
                bus: name.clone(),
                context: "open and bind CAN_RAW socket",
                source: e,
            },
        };
        let sock = if config.fd {
            Sock::Fd(CanFdSocket::open(iface).map_err(open_err)?)
        } else {
            Sock::Classic(CanSocket::open(iface).map_err(open_err)?)
        };
        let io = |context: &'static str| {
            let name = name.clone();
            move |source: std::io::Error| BusError::Io {
                bus: name.clone(),
                context,
                source,
            }
        };
        macro_rules! opts {
            ($s:expr) => {{
                $s.set_nonblocking(true).map_err(io("O_NONBLOCK"))?;
                if config.error_frames {
                    $s.set_error_filter_accept_all()
                        .map_err(io("CAN_RAW_ERR_FILTER"))?;
                } else {
                    $s.set_error_filter_drop_all()
                        .map_err(io("CAN_RAW_ERR_FILTER"))?;
                }
                $s.set_loopback(config.loopback)
                    .map_err(io("CAN_RAW_LOOPBACK"))?;
                $s.set_recv_own_msgs(false)
                    .map_err(io("CAN_RAW_RECV_OWN_MSGS"))?;
                $s.set_recv_timestamp(true).map_err(io("SO_TIMESTAMPNS"))?;
            }};
        }
        match &sock {
            Sock::Classic(s) => opts!(s),
            Sock::Fd(s) => opts!(s),
        }
        set_rcvbuf(sock.raw(), config.rcvbuf_bytes).map_err(io("SO_RCVBUF"))?;
        Ok(KernelCan {
            sock,
            iface: iface.to_string(),
            name,
            fd_enabled: config.fd,
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// CAN FD enabled on this socket?
    pub fn is_fd(&self) -> bool {
        self.fd_enabled
    }
}

/// The kernel's `canfd_frame` (a `can_frame` shares its first 16 bytes:
/// id, len/can_dlc, flags/__pad, res, len8_dlc, data[0..8]).
#[repr(C, align(8))]
#[derive(Clone, Copy)]
struct RawFdFrame {
    can_id: u32,
    len: u8,
    flags: u8,
    res0: u8,
    /// `len8_dlc` in a classic `can_frame`; reserved in `canfd_frame`.
    res1: u8,
    data: [u8; MAX_DATA_LEN],
}

const _: () = assert!(std::mem::size_of::<RawFdFrame>() == CANFD_MTU);

impl RawFdFrame {
    fn zeroed() -> Self {
        RawFdFrame {
            can_id: 0,
            len: 0,
            flags: 0,
            res0: 0,
            res1: 0,
            data: [0; MAX_DATA_LEN],
        }
    }
    fn as_bytes(&self) -> &[u8; CANFD_MTU] {
        // SAFETY: repr(C), no padding (4+1+1+1+1+64 = 72, align 8), all bytes initialised.
        unsafe { &*(self as *const Self).cast::<[u8; CANFD_MTU]>() }
    }
    fn as_bytes_mut(&mut self) -> &mut [u8; CANFD_MTU] {
        // SAFETY: as above; every bit pattern is a valid RawFdFrame.
        unsafe { &mut *(self as *mut Self).cast::<[u8; CANFD_MTU]>() }
    }
}

/// Encode `frame` for the socket: the bytes and the MTU to write (16 or 72).
fn to_raw(frame: &CanFrame) -> (RawFdFrame, usize) {
    let mut raw = RawFdFrame::zeroed();
    raw.can_id = frame.id() | if frame.is_extended() { CAN_EFF_FLAG } else { 0 };
    if frame.is_remote() {
        raw.can_id |= CAN_RTR_FLAG;
    }
    raw.len = frame.len() as u8;
    let data = frame.data();
    raw.data[..data.len()].copy_from_slice(data);
    if frame.is_fd() {
        raw.flags = CANFD_FDF
            | if frame.is_brs() { CANFD_BRS } else { 0 }
            | if frame.is_esi() { CANFD_ESI } else { 0 };
        (raw, CANFD_MTU)
    } else {
        (raw, CAN_MTU)
    }
}

/// Why a kernel frame could not become a [`CanFrame`].
fn from_raw(raw: &RawFdFrame, n: usize) -> Result<CanFrame, &'static str> {
    let fd = match n {
        CAN_MTU => false,
        CANFD_MTU => true,
        _ => return Err("read length is neither CAN_MTU (16) nor CANFD_MTU (72)"),
    };
    let id = raw.can_id;
    if id & CAN_ERR_FLAG != 0 {
        let mut d = [0u8; 8];
        d.copy_from_slice(&raw.data[..8]);
        return Ok(CanFrame::new_error(id & CAN_EFF_MASK, &d));
    }
    let ext = id & CAN_EFF_FLAG != 0;
    let bare = if ext {
        id & CAN_EFF_MASK
    } else {
        id & CAN_SFF_MASK
    };
    let len = raw.len as usize;
    if id & CAN_RTR_FLAG != 0 {
        if ext != (bare > CAN_SFF_MASK) {
            return Err(
                "extended remote frame with an ID <= 0x7FF (not representable by CanFrame)",
            );
        }
        return CanFrame::new_remote(bare, raw.len).map_err(|_| "remote frame with an invalid ID");
    }
    let max = if fd { MAX_DATA_LEN } else { MAX_CLASSIC_LEN };
    if len > max {
        return Err("length field above the frame kind's maximum");
    }
    let data = &raw.data[..len];
    let frame = if fd {
        CanFrame::new_fd(bare, ext, data, raw.flags & CANFD_BRS != 0).map(|mut f| {
            f.set_esi(raw.flags & CANFD_ESI != 0);
            f
        })
    } else if ext {
        CanFrame::new_extended(bare, data)
    } else {
        CanFrame::new(bare, data)
    };
    frame.map_err(|_| "invalid CAN FD length")
}

impl CanBus for KernelCan {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if frame.is_error() {
            return Err(BusError::Rejected {
                bus: self.name.clone(),
                id: frame.id(),
                reason: "error frames cannot be sent on CAN_RAW".into(),
            });
        }
        if frame.is_fd() && !self.fd_enabled {
            return Err(BusError::Rejected {
                bus: self.name.clone(),
                id: frame.id(),
                reason: "CAN FD frame on a classic socket (open with KernelCanConfig { fd: true })"
                    .into(),
            });
        }
        let (raw, mtu) = to_raw(frame);
        loop {
            // SAFETY: `raw` is at least `mtu` bytes of initialised memory.
            let rc = unsafe { libc::write(self.sock.raw(), raw.as_bytes().as_ptr().cast(), mtu) };
            if rc == mtu as isize {
                return Ok(());
            }
            if rc >= 0 {
                return Err(BusError::Io {
                    bus: self.name.clone(),
                    context: "write (short write)",
                    source: std::io::Error::from(std::io::ErrorKind::WriteZero),
                });
            }
            let e = std::io::Error::last_os_error();
            return Err(match e.raw_os_error() {
                Some(libc::EINTR) => continue,
                Some(libc::EAGAIN) | Some(libc::ENOBUFS) => BusError::TxQueueFull { bus: self.name.clone(), id: frame.id() },
                Some(libc::ENETDOWN) => BusError::NoInterface { iface: self.iface.clone(), source: e },
                Some(libc::EINVAL) => BusError::Rejected {
                    bus: self.name.clone(),
                    id: frame.id(),
                    reason: format!("kernel refused the frame ({e}); FD frame on an interface with classic MTU?"),
                },
                _ => BusError::Io { bus: self.name.clone(), context: "write", source: e },
            });
        }
    }

    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, BusError> {
        let fd = self.sock.raw();
        let mut raw = RawFdFrame::zeroed();
        loop {
            match sysio::recv_stamped(fd, raw.as_bytes_mut(), None) {
                Ok(Some(d)) => {
                    let frame = if d.truncated {
                        Err("read longer than CANFD_MTU")
                    } else {
                        from_raw(&raw, d.len)
                    }
                    .map_err(|why| BusError::Malformed {
                        bus: self.name.clone(),
                        reason: MalformedReason::Kernel(why),
                    })?;
                    return Ok(Some(RxFrame {
                        frame,
                        mono_ns: d.mono_ns,
                        wall_ns: d.wall_ns,
                        source: d.source,
                    }));
                }
                Ok(None) => {
                    if !sysio::wait_readable(fd, deadline_mono_ns).map_err(|source| {
                        BusError::Io {
                            bus: self.name.clone(),
                            context: "ppoll",
                            source,
                        }
                    })? {
                        return Ok(None);
                    }
                }
                Err(e) if e.raw_os_error() == Some(libc::ENETDOWN) => {
                    return Err(BusError::NoInterface {
                        iface: self.iface.clone(),
                        source: e,
                    })
                }
                Err(source) => {
                    return Err(BusError::Io {
                        bus: self.name.clone(),
                        context: "recvmsg",
                        source,
                    })
                }
            }
        }
    }

    fn now_ns(&self) -> u64 {
        clock::mono_ns()
    }

    fn wall_ns(&self) -> u64 {
        clock::wall_ns()
    }

    fn sleep_until(&mut self, deadline_mono_ns: u64) {
        clock::sleep_until_mono_ns(deadline_mono_ns)
    }

    fn describe(&self) -> String {
        self.name.to_string()
    }
}

/// Controller problem bits (`data[1]` of a CAN_ERR_CRTL error frame).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControllerProblems {
    /// RX buffer overflow.
    pub rx_overflow: bool,
    /// TX buffer overflow.
    pub tx_overflow: bool,
    /// Reached the warning level for RX errors (REC ≥ 96).
    pub rx_warning: bool,
    /// Reached the warning level for TX errors (TEC ≥ 96).
    pub tx_warning: bool,
    /// Error passive by RX errors (REC ≥ 128).
    pub rx_passive: bool,
    /// Error passive by TX errors (TEC ≥ 128).
    pub tx_passive: bool,
    /// Recovered to error active.
    pub active: bool,
}

/// A kernel error frame (linux/can/error.h) taken apart. Built by [`decode_error_frame`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KernelErrorReport {
    /// The raw class mask (CAN_ERR_* bits of the ID).
    pub class: u32,
    /// CAN_ERR_TX_TIMEOUT: TX timeout (by netdevice driver).
    pub tx_timeout: bool,
    /// CAN_ERR_LOSTARB: lost arbitration, at bit `data[0]` (0 = unspecified).
    pub lost_arbitration_bit: Option<u8>,
    /// CAN_ERR_CRTL: controller problems (`data[1]`).
    pub controller: Option<ControllerProblems>,
    /// CAN_ERR_PROT: protocol violation, type bits (`data[2]`) and location (`data[3]`).
    pub protocol: Option<(u8, u8)>,
    /// CAN_ERR_TRX: transceiver status (`data[4]`).
    pub transceiver: Option<u8>,
    /// CAN_ERR_ACK: no ACK received on transmission.
    pub no_ack: bool,
    /// CAN_ERR_BUSOFF: the controller went bus-off.
    pub bus_off: bool,
    /// CAN_ERR_BUSERROR: bus error (may flood).
    pub bus_error: bool,
    /// CAN_ERR_RESTARTED: the controller restarted after bus-off.
    pub restarted: bool,
    /// CAN_ERR_CNT: error counters (TEC `data[6]`, REC `data[7]`).
    pub counters: Option<(u8, u8)>,
}

impl KernelErrorReport {
    /// Error passive on either direction (controller bits), or bus-off.
    pub fn is_error_passive(&self) -> bool {
        self.controller
            .is_some_and(|c| c.rx_passive || c.tx_passive)
    }

    /// The names of the class bits set, in the order of linux/can/error.h.
    pub fn class_names(&self) -> impl Iterator<Item = &'static str> + '_ {
        ERROR_CLASSES
            .iter()
            .filter(move |(bit, _)| self.class & bit != 0)
            .map(|&(_, name)| name)
    }
}

const ERROR_CLASSES: [(u32, &str); 10] = [
    (libc::CAN_ERR_TX_TIMEOUT, "tx-timeout"),
    (libc::CAN_ERR_LOSTARB, "lost-arbitration"),
    (libc::CAN_ERR_CRTL, "controller"),
    (libc::CAN_ERR_PROT, "protocol-violation"),
    (libc::CAN_ERR_TRX, "transceiver"),
    (libc::CAN_ERR_ACK, "no-ack"),
    (libc::CAN_ERR_BUSOFF, "bus-off"),
    (libc::CAN_ERR_BUSERROR, "bus-error"),
    (libc::CAN_ERR_RESTARTED, "restarted"),
    (libc::CAN_ERR_CNT, "error-counters"),
];

impl std::fmt::Display for KernelErrorReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CAN error 0x{:X}:", self.class)?;
        for n in self.class_names() {
            write!(f, " {n}")?;
        }
        if let Some(c) = self.controller {
            let bits = [
                (c.rx_overflow, "rx-overflow"),
                (c.tx_overflow, "tx-overflow"),
                (c.rx_warning, "rx-warning"),
                (c.tx_warning, "tx-warning"),
                (c.rx_passive, "rx-error-passive"),
                (c.tx_passive, "tx-error-passive"),
                (c.active, "error-active"),
            ];
            write!(f, " [controller:")?;
            for (_, n) in bits.iter().filter(|(on, _)| *on) {
                write!(f, " {n}")?;
            }
            write!(f, "]")?;
        }
        if let Some((kind, loc)) = self.protocol {
            write!(f, " [protocol type 0x{kind:02X} at 0x{loc:02X}]")?;
        }
        if let Some((tec, rec)) = self.counters {
            write!(f, " [TEC {tec} REC {rec}]")?;
        }
        Ok(())
    }
}

/// Take a kernel error frame apart (class bits in the ID, details in the data
/// bytes, as linux/can/error.h). A frame that is not an error frame gives an
/// all-clear report with `class == 0`.
pub fn decode_error_frame(frame: &CanFrame) -> KernelErrorReport {
    if !frame.is_error() {
        return KernelErrorReport::default();
    }
    let class = frame.id();
    let mut d = [0u8; 8];
    let data = frame.data();
    let n = data.len().min(8);
    d[..n].copy_from_slice(&data[..n]);
    let has = |bit: u32| class & bit != 0;
    let c = d[1] as libc::c_int;
    KernelErrorReport {
        class,
        tx_timeout: has(libc::CAN_ERR_TX_TIMEOUT),
        lost_arbitration_bit: has(libc::CAN_ERR_LOSTARB).then_some(d[0]),
        controller: has(libc::CAN_ERR_CRTL).then_some(ControllerProblems {
            rx_overflow: c & libc::CAN_ERR_CRTL_RX_OVERFLOW != 0,
            tx_overflow: c & libc::CAN_ERR_CRTL_TX_OVERFLOW != 0,
            rx_warning: c & libc::CAN_ERR_CRTL_RX_WARNING != 0,
            tx_warning: c & libc::CAN_ERR_CRTL_TX_WARNING != 0,
            rx_passive: c & libc::CAN_ERR_CRTL_RX_PASSIVE != 0,
            tx_passive: c & libc::CAN_ERR_CRTL_TX_PASSIVE != 0,
            active: c & libc::CAN_ERR_CRTL_ACTIVE != 0,
        }),
        protocol: has(libc::CAN_ERR_PROT).then_some((d[2], d[3])),
        transceiver: has(libc::CAN_ERR_TRX).then_some(d[4]),
        no_ack: has(libc::CAN_ERR_ACK),
        bus_off: has(libc::CAN_ERR_BUSOFF),
        bus_error: has(libc::CAN_ERR_BUSERROR),
        restarted: has(libc::CAN_ERR_RESTARTED),
        counters: has(libc::CAN_ERR_CNT).then_some((d[6], d[7])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_round_trip_classic_fd_remote() {
        let mut fdf = CanFrame::new_fd(0x1234_5678, true, &[7; 48], true).unwrap();
        fdf.set_esi(true);
        let frames = [
            CanFrame::new(0x123, &[1, 2, 3]).unwrap(),
            CanFrame::new_extended(0x10, &[9; 8]).unwrap(),
            CanFrame::new_remote(0x7FF, 4).unwrap(),
            CanFrame::new_fd(0x42, false, &[1; 64], false).unwrap(),
            fdf,
            CanFrame::new_error(
                libc::CAN_ERR_BUSOFF | libc::CAN_ERR_CRTL,
                &[0, 0x20, 0, 0, 0, 0, 0x80, 0],
            ),
        ];
        for f in frames {
            let (raw, mtu) = to_raw(&f);
            assert_eq!(mtu, if f.is_fd() { CANFD_MTU } else { CAN_MTU });
            // Error frames come from the kernel with CAN_ERR_FLAG.
            let mut raw = raw;
            if f.is_error() {
                raw.can_id = f.id() | CAN_ERR_FLAG;
            }
            assert_eq!(from_raw(&raw, mtu).unwrap(), f, "{f:?}");
        }
        assert!(from_raw(&RawFdFrame::zeroed(), 20).is_err());
        let mut bad = RawFdFrame::zeroed();
        bad.len = 9;
        assert!(from_raw(&bad, CAN_MTU).is_err());
    }

    #[test]
    fn error_report_names_bits() {
        let f = CanFrame::new_error(
            libc::CAN_ERR_BUSOFF | libc::CAN_ERR_CRTL | libc::CAN_ERR_ACK | libc::CAN_ERR_CNT,
            &[0, libc::CAN_ERR_CRTL_TX_PASSIVE as u8, 0, 0, 0, 0, 130, 5],
        );
        let r = decode_error_frame(&f);
        assert!(r.bus_off && r.no_ack && r.is_error_passive() && !r.restarted);
        assert_eq!(r.counters, Some((130, 5)));
        let s = r.to_string();
        assert!(
            s.contains("bus-off") && s.contains("no-ack") && s.contains("tx-error-passive"),
            "{s}"
        );
        assert_eq!(
            decode_error_frame(&CanFrame::new(1, &[]).unwrap()),
            KernelErrorReport::default()
        );
    }
}
