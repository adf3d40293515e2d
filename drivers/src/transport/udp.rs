//! The UDP multicast host bus, wire-compatible with python-can's `udp_multicast` interface.
//!
//! # Wire format
//! One datagram carries one frame, encoded as a msgpack map with exactly the
//! fields of python-can 4.x `can/interfaces/udp_multicast/utils.py::pack_message`,
//! in the same order and with the same msgpack types:
//!
//! | key | msgpack type | meaning |
//! |---|---|---|
//! | `timestamp` | float 64 | sender's wall time, s since the Unix epoch (receivers restamp) |
//! | `arbitration_id` | uint | 11- or 29-bit ID (error frames: the CAN_ERR_* class mask) |
//! | `is_extended_id` | bool | 29-bit ID |
//! | `is_remote_frame` | bool | RTR |
//! | `is_error_frame` | bool | error frame |
//! | `channel` | nil (we send nil; str or int accepted and ignored) | |
//! | `dlc` | uint | python-can's `dlc` is the payload length in **bytes** (0..64), not the DLC code |
//! | `data` | bin | payload (empty for remote frames) |
//! | `is_fd` | bool | CAN FD |
//! | `bitrate_switch` | bool | CAN FD BRS |
//! | `error_state_indicator` | bool | CAN FD ESI |
//!
//! Default group and port as python-can's `UdpMulticastBus` (`bus.py`): IPv6
//! `ff15:7079:7468:6f6e:6465:6d6f:6d63:6173`, IPv4 `239.74.163.2`, port 43113,
//! hop limit / TTL 1 (the local network only).
//!
//! Encoding and decoding are done by hand in [`wire`] on fixed buffers: no
//! allocation per frame (rmp-serde would allocate for the map and the bytes).
//! Unknown keys are skipped (forward compatibility); `timestamp` and `channel`
//! are optional on reception; every other field is required.
//!
//! # Own transmissions
//! python-can sends and receives on one socket and so receives its own frames.
//! [`UdpBus`] does not (the [`CanBus`] contract): it sends from a second socket,
//! connected to the group, and drops every received datagram whose source
//! address (IP and port) equals that socket's local address. Other ports in the
//! same process or on the same host still receive the frame (multicast loopback
//! stays on).
//!
//! # Timestamps
//! The receive socket has `SO_TIMESTAMPNS`: the kernel's CLOCK_REALTIME stamp of
//! the datagram's arrival comes with `recvmsg` ([`Kernel`](crate::frame::TimestampSource::Kernel));
//! `mono_ns` is derived as `mono_now − (wall_now − kernel_wall)`, i.e. the stamp's
//! age subtracted from the monotonic clock, so a wall-clock step between frames
//! does not shift the monotonic stamps. Without the control message the host
//! clocks are read after `recvmsg` ([`Host`](crate::frame::TimestampSource::Host)).

use crate::bus::{BusError, BusName, CanBus, MalformedReason};
use crate::clock;
use crate::frame::{CanFrame, RxFrame};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// python-can's default IPv4 group (`UdpMulticastBus.DEFAULT_GROUP_IPv4`).
pub const DEFAULT_GROUP_IPV4: Ipv4Addr = Ipv4Addr::new(239, 74, 163, 2);
/// python-can's default IPv6 group (`UdpMulticastBus.DEFAULT_GROUP_IPv6`), site-local scope.
pub const DEFAULT_GROUP_IPV6: Ipv6Addr = Ipv6Addr::new(
    0xff15, 0x7079, 0x7468, 0x6f6e, 0x6465, 0x6d6f, 0x6d63, 0x6173,
);
/// python-can's default UDP port.
pub const DEFAULT_PORT: u16 = 43113;
/// python-can's default IPv6 hop limit / IPv4 TTL: 1, the local network only.
pub const DEFAULT_HOP_LIMIT: u32 = 1;
/// Receive buffer, bytes. python-can reads up to 4096; our largest datagram is
/// [`wire::MAX_ENCODED_LEN`]. Longer datagrams are reported as malformed.
pub const RX_BUFFER_LEN: usize = 4096;

/// Where and how a [`UdpBus`] joins the multicast bus.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UdpConfig {
    /// Multicast group (IPv4 in 224.0.0.0/4 or IPv6 in ff00::/8); selects the IP version.
    pub group: IpAddr,
    /// UDP port, shared by all members.
    pub port: u16,
    /// Network interface name (e.g. `"eth0"`) to join on and send from;
    /// `None` lets the kernel choose by the routing table, as python-can does.
    pub interface: Option<String>,
    /// IPv6 hop limit / IPv4 TTL of sent datagrams (python-can: 1).
    pub hop_limit: u32,
    /// Accept datagrams only from this host's own addresses (the addresses of
    /// its interfaces when the bus opened); others are refused as
    /// [`BusError::Malformed`] naming the sender. python-can: false.
    pub host_only: bool,
}

impl UdpConfig {
    /// python-can's IPv4 default: `239.74.163.2:43113`, TTL 1, any interface.
    pub fn default_ipv4() -> Self {
        UdpConfig {
            group: IpAddr::V4(DEFAULT_GROUP_IPV4),
            port: DEFAULT_PORT,
            interface: None,
            hop_limit: DEFAULT_HOP_LIMIT,
            host_only: false,
        }
    }

    /// The same configuration kept on this host: TTL / hop limit 0 (Linux
    /// loops the datagram back to local sockets and transmits it on no
    /// interface) and datagrams from other hosts refused. python-can peers on
    /// the same host still take part (their TTL-1 datagrams carry a local
    /// source address). The bench's default.
    pub fn on_host_only(mut self) -> Self {
        self.hop_limit = 0;
        self.host_only = true;
        self
    }

    /// python-can's default (IPv6): `[ff15:7079:7468:6f6e:6465:6d6f:6d63:6173]:43113`, hop limit 1.
    pub fn default_ipv6() -> Self {
        UdpConfig {
            group: IpAddr::V6(DEFAULT_GROUP_IPV6),
            ..Self::default_ipv4()
        }
    }

    /// The same configuration on another group and port (tests, separate benches).
    pub fn with_group_port(mut self, group: IpAddr, port: u16) -> Self {
        self.group = group;
        self.port = port;
        self
    }
}

/// One port on the UDP multicast host bus (see the module documentation).
///
/// Both sockets are non-blocking; [`CanBus::recv_until`] waits with `ppoll` up
/// to the deadline (ns resolution). `send` and `recv_until` do not allocate
/// except to build an error.
pub struct UdpBus {
    rx: OwnedFd,
    tx: OwnedFd,
    /// Local address of `tx`: datagrams from here are our own.
    own: SockAddr,
    /// With `host_only`: this host's addresses when the bus opened.
    local_addrs: Option<Vec<IpAddr>>,
    name: BusName,
    rx_buf: Box<[u8; RX_BUFFER_LEN]>,
    tx_buf: [u8; wire::MAX_ENCODED_LEN],
}

impl std::fmt::Debug for UdpBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpBus")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl UdpBus {
    /// Join the bus described by `config`.
    ///
    /// Errors: [`BusError::NoInterface`] if `config.interface` does not exist,
    /// [`BusError::Io`] naming the failing step otherwise (socket, bind, join…).
    pub fn open(config: UdpConfig) -> Result<Self, BusError> {
        let name: BusName = match config.group {
            IpAddr::V4(g) => format!("udp:{g}:{}", config.port),
            IpAddr::V6(g) => format!("udp:[{g}]:{}", config.port),
        }
        .into();
        let io = |context: &'static str| {
            let name = name.clone();
            move |source: std::io::Error| BusError::Io {
                bus: name.clone(),
                context,
                source,
            }
        };
        if !config.group.is_multicast() {
            return Err(BusError::Io {
                bus: name.clone(),
                context: "group address",
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "not a multicast address",
                ),
            });
        }
        let ifindex: u32 = match &config.interface {
            None => 0,
            Some(iface) => {
                let c =
                    std::ffi::CString::new(iface.as_str()).map_err(|_| BusError::NoInterface {
                        iface: iface.clone(),
                        source: std::io::Error::from_raw_os_error(libc::ENODEV),
                    })?;
                // SAFETY: `c` is a valid NUL-terminated string.
                let idx = unsafe { libc::if_nametoindex(c.as_ptr()) };
                if idx == 0 {
                    return Err(BusError::NoInterface {
                        iface: iface.clone(),
                        source: std::io::Error::last_os_error(),
                    });
                }
                idx
            }
        };
        let v6 = config.group.is_ipv6();
        let family = if v6 { libc::AF_INET6 } else { libc::AF_INET };
        let group = SockAddr::new(config.group, config.port);

        // Receive socket: bound to group:port (so that only this group's
        // datagrams arrive), shared with other members by SO_REUSEADDR/PORT.
        let rx = new_udp_socket(family).map_err(io("socket (receive)"))?;
        let fd = rx.as_raw_fd();
        setsockopt_int(fd, libc::SOL_SOCKET, libc::SO_REUSEADDR, 1).map_err(io("SO_REUSEADDR"))?;
        setsockopt_int(fd, libc::SOL_SOCKET, libc::SO_REUSEPORT, 1).map_err(io("SO_REUSEPORT"))?;
        setsockopt_int(fd, libc::SOL_SOCKET, libc::SO_TIMESTAMPNS, 1)
            .map_err(io("SO_TIMESTAMPNS"))?;
        if v6 {
            // Best effort (Linux ≥ 4.20): deliver only groups this socket joined.
            let _ = setsockopt_int(fd, libc::IPPROTO_IPV6, IPV6_MULTICAST_ALL, 0);
        } else {
            setsockopt_int(fd, libc::IPPROTO_IP, libc::IP_MULTICAST_ALL, 0)
                .map_err(io("IP_MULTICAST_ALL"))?;
        }
        // SAFETY: `group` holds a valid sockaddr of `group.len` bytes.
        if unsafe { libc::bind(fd, group.as_ptr(), group.len) } != 0 {
            return Err(io("bind to group:port")(std::io::Error::last_os_error()));
        }
        match config.group {
            IpAddr::V4(g) => {
                let mreq = libc::ip_mreqn {
                    imr_multiaddr: libc::in_addr {
                        s_addr: u32::from_ne_bytes(g.octets()),
                    },
                    imr_address: libc::in_addr {
                        s_addr: libc::INADDR_ANY,
                    },
                    imr_ifindex: ifindex as libc::c_int,
                };
                setsockopt_struct(fd, libc::IPPROTO_IP, libc::IP_ADD_MEMBERSHIP, &mreq)
                    .map_err(io("IP_ADD_MEMBERSHIP"))?;
            }
            IpAddr::V6(g) => {
                let mreq = libc::ipv6_mreq {
                    ipv6mr_multiaddr: libc::in6_addr {
                        s6_addr: g.octets(),
                    },
                    ipv6mr_interface: ifindex,
                };
                setsockopt_struct(fd, libc::IPPROTO_IPV6, libc::IPV6_ADD_MEMBERSHIP, &mreq)
                    .map_err(io("IPV6_JOIN_GROUP"))?;
            }
        }

        // Send socket: hop limit as python-can, loopback on, connected to the
        // group so that getsockname() yields the exact source address.
        let tx = new_udp_socket(family).map_err(io("socket (send)"))?;
        let tfd = tx.as_raw_fd();
        let hops = config.hop_limit as libc::c_int;
        if v6 {
            setsockopt_int(tfd, libc::IPPROTO_IPV6, libc::IPV6_MULTICAST_HOPS, hops)
                .map_err(io("IPV6_MULTICAST_HOPS"))?;
            setsockopt_int(tfd, libc::IPPROTO_IPV6, libc::IPV6_MULTICAST_LOOP, 1)
                .map_err(io("IPV6_MULTICAST_LOOP"))?;
            if ifindex != 0 {
                setsockopt_int(
                    tfd,
                    libc::IPPROTO_IPV6,
                    libc::IPV6_MULTICAST_IF,
                    ifindex as libc::c_int,
                )
                .map_err(io("IPV6_MULTICAST_IF"))?;
            }
        } else {
            setsockopt_int(tfd, libc::IPPROTO_IP, libc::IP_MULTICAST_TTL, hops)
                .map_err(io("IP_MULTICAST_TTL"))?;
            setsockopt_int(tfd, libc::IPPROTO_IP, libc::IP_MULTICAST_LOOP, 1)
                .map_err(io("IP_MULTICAST_LOOP"))?;
            if ifindex != 0 {
                let mreq = libc::ip_mreqn {
                    imr_multiaddr: libc::in_addr { s_addr: 0 },
                    imr_address: libc::in_addr {
                        s_addr: libc::INADDR_ANY,
                    },
                    imr_ifindex: ifindex as libc::c_int,
                };
                setsockopt_struct(tfd, libc::IPPROTO_IP, libc::IP_MULTICAST_IF, &mreq)
                    .map_err(io("IP_MULTICAST_IF"))?;
            }
        }
        // SAFETY: `group` holds a valid sockaddr of `group.len` bytes.
        if unsafe { libc::connect(tfd, group.as_ptr(), group.len) } != 0 {
            return Err(io("connect send socket to group")(
                std::io::Error::last_os_error(),
            ));
        }
        let mut own = SockAddr::zeroed();
        // SAFETY: `own.storage` is a writable sockaddr_storage of `own.len` bytes.
        if unsafe { libc::getsockname(tfd, own.as_mut_ptr(), &mut own.len) } != 0 {
            return Err(io("getsockname of send socket")(
                std::io::Error::last_os_error(),
            ));
        }

        let local_addrs = if config.host_only {
            Some(host_addresses().map_err(io("getifaddrs (host-only bus)"))?)
        } else {
            None
        };
        Ok(UdpBus {
            rx,
            tx,
            own,
            local_addrs,
            name,
            rx_buf: Box::new([0u8; RX_BUFFER_LEN]),
            tx_buf: [0u8; wire::MAX_ENCODED_LEN],
        })
    }

    /// The source address our own datagrams carry (the send socket's local address).
    pub fn own_source_addr(&self) -> Option<std::net::SocketAddr> {
        self.own.socket_addr()
    }
}

impl CanBus for UdpBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let timestamp_s = clock::wall_ns() as f64 * 1e-9;
        let n = wire::encode(frame, timestamp_s, &mut self.tx_buf);
        // SAFETY: `tx_buf[..n]` is initialised; the socket is connected.
        let rc = unsafe {
            libc::send(
                self.tx.as_raw_fd(),
                self.tx_buf.as_ptr().cast(),
                n,
                libc::MSG_DONTWAIT | libc::MSG_NOSIGNAL,
            )
        };
        if rc < 0 {
            let e = std::io::Error::last_os_error();
            return Err(match e.raw_os_error() {
                Some(libc::EAGAIN) | Some(libc::ENOBUFS) => BusError::TxQueueFull {
                    bus: self.name.clone(),
                    id: frame.id(),
                },
                _ => BusError::Io {
                    bus: self.name.clone(),
                    context: "send",
                    source: e,
                },
            });
        }
        if rc as usize != n {
            return Err(BusError::Io {
                bus: self.name.clone(),
                context: "send (short write)",
                source: std::io::Error::from(std::io::ErrorKind::WriteZero),
            });
        }
        Ok(())
    }

    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, BusError> {
        let fd = self.rx.as_raw_fd();
        loop {
            let mut src = SockAddr::zeroed();
            match sysio::recv_stamped(fd, &mut self.rx_buf[..], Some(&mut src)) {
                Ok(Some(d)) => {
                    if src.same_endpoint(&self.own) {
                        continue; // our own transmission, looped back
                    }
                    let from = src.socket_addr().map(|a| a.ip());
                    if !source_allowed(self.local_addrs.as_deref(), from) {
                        return Err(BusError::Malformed {
                            bus: self.name.clone(),
                            reason: MalformedReason::ForeignSender { from },
                        });
                    }
                    if d.truncated {
                        return Err(BusError::Malformed {
                            bus: self.name.clone(),
                            reason: MalformedReason::Oversize {
                                limit_bytes: RX_BUFFER_LEN,
                            },
                        });
                    }
                    let frame =
                        wire::decode(&self.rx_buf[..d.len]).map_err(|e| BusError::Malformed {
                            bus: self.name.clone(),
                            reason: MalformedReason::Wire(e),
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

/// `IPV6_MULTICAST_ALL` (linux/in6.h); not exported by libc for glibc targets.
const IPV6_MULTICAST_ALL: libc::c_int = 29;

fn new_udp_socket(family: libc::c_int) -> std::io::Result<OwnedFd> {
    // SAFETY: plain socket(2) call.
    let fd = unsafe {
        libc::socket(
            family,
            libc::SOCK_DGRAM | libc::SOCK_NONBLOCK | libc::SOCK_CLOEXEC,
            0,
        )
    };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` is a fresh descriptor we own.
    Ok(unsafe { OwnedFd::from_raw_fd(fd) })
}

pub(crate) fn setsockopt_int(
    fd: RawFd,
    level: libc::c_int,
    name: libc::c_int,
    val: libc::c_int,
) -> std::io::Result<()> {
    setsockopt_struct(fd, level, name, &val)
}

/// `setsockopt` with a plain-data value (an integer or a `#[repr(C)]` libc struct).
pub(crate) fn setsockopt_struct<T>(
    fd: RawFd,
    level: libc::c_int,
    name: libc::c_int,
    val: &T,
) -> std::io::Result<()> {
    // SAFETY: `val` points to a live `T` of `size_of::<T>()` bytes; callers pass
    // only libc option structs or integers.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            level,
            name,
            (val as *const T).cast(),
            std::mem::size_of::<T>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(())
    }
}

/// May a datagram from `from` enter? Always on an open bus (`local` None);
/// on a host-only bus only from one of `local`.
fn source_allowed(local: Option<&[IpAddr]>, from: Option<IpAddr>) -> bool {
    match local {
        None => true,
        Some(l) => from.is_some_and(|ip| l.contains(&ip)),
    }
}

/// Every address of this host's interfaces (getifaddrs), loopback included.
fn host_addresses() -> std::io::Result<Vec<IpAddr>> {
    let mut head: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `head` with a list we free below.
    if unsafe { libc::getifaddrs(&mut head) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let mut out = vec![
        IpAddr::V4(Ipv4Addr::LOCALHOST),
        IpAddr::V6(Ipv6Addr::LOCALHOST),
    ];
    let mut p = head;
    while !p.is_null() {
        // SAFETY: `p` is a node of the list getifaddrs returned.
        let ifa = unsafe { &*p };
        if !ifa.ifa_addr.is_null() {
            // SAFETY: ifa_addr points to a sockaddr whose family says its size.
            let fam = unsafe { (*ifa.ifa_addr).sa_family } as libc::c_int;
            if fam == libc::AF_INET {
                // SAFETY: family AF_INET: a sockaddr_in.
                let sin = unsafe { &*ifa.ifa_addr.cast::<libc::sockaddr_in>() };
                out.push(IpAddr::V4(Ipv4Addr::from(
                    sin.sin_addr.s_addr.to_ne_bytes(),
                )));
            } else if fam == libc::AF_INET6 {
                // SAFETY: family AF_INET6: a sockaddr_in6.
                let sin6 = unsafe { &*ifa.ifa_addr.cast::<libc::sockaddr_in6>() };
                out.push(IpAddr::V6(Ipv6Addr::from(sin6.sin6_addr.s6_addr)));
            }
        }
        p = ifa.ifa_next;
    }
    // SAFETY: `head` came from getifaddrs and is freed once.
    unsafe { libc::freeifaddrs(head) };
    out.dedup();
    Ok(out)
}

/// A socket address in a `sockaddr_storage` (IPv4 or IPv6).
#[derive(Clone, Copy)]
pub(crate) struct SockAddr {
    storage: libc::sockaddr_storage,
    len: libc::socklen_t,
}

impl SockAddr {
    fn zeroed() -> Self {
        // SAFETY: all-zero is a valid sockaddr_storage.
        SockAddr {
            storage: unsafe { std::mem::zeroed() },
            len: std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t,
        }
    }

    fn new(ip: IpAddr, port: u16) -> Self {
        let mut s = Self::zeroed();
        match ip {
            IpAddr::V4(a) => {
                // SAFETY: sockaddr_storage is large and aligned enough for sockaddr_in.
                let sin = unsafe {
                    &mut *(&mut s.storage as *mut libc::sockaddr_storage)
                        .cast::<libc::sockaddr_in>()
                };
                sin.sin_family = libc::AF_INET as libc::sa_family_t;
                sin.sin_port = port.to_be();
                sin.sin_addr = libc::in_addr {
                    s_addr: u32::from_ne_bytes(a.octets()),
                };
                s.len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
            }
            IpAddr::V6(a) => {
                // SAFETY: sockaddr_storage is large and aligned enough for sockaddr_in6.
                let sin6 = unsafe {
                    &mut *(&mut s.storage as *mut libc::sockaddr_storage)
                        .cast::<libc::sockaddr_in6>()
                };
                sin6.sin6_family = libc::AF_INET6 as libc::sa_family_t;
                sin6.sin6_port = port.to_be();
                sin6.sin6_addr = libc::in6_addr {
                    s6_addr: a.octets(),
                };
                s.len = std::mem::size_of::<libc::sockaddr_in6>() as libc::socklen_t;
            }
        }
        s
    }

    fn as_ptr(&self) -> *const libc::sockaddr {
        (&self.storage as *const libc::sockaddr_storage).cast()
    }

    fn as_mut_ptr(&mut self) -> *mut libc::sockaddr {
        (&mut self.storage as *mut libc::sockaddr_storage).cast()
    }

    fn socket_addr(&self) -> Option<std::net::SocketAddr> {
        match self.storage.ss_family as libc::c_int {
            libc::AF_INET => {
                // SAFETY: family says this storage holds a sockaddr_in.
                let sin = unsafe {
                    &*(&self.storage as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>()
                };
                let ip = Ipv4Addr::from(sin.sin_addr.s_addr.to_ne_bytes());
                Some((ip, u16::from_be(sin.sin_port)).into())
            }
            libc::AF_INET6 => {
                // SAFETY: family says this storage holds a sockaddr_in6.
                let sin6 = unsafe {
                    &*(&self.storage as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>()
                };
                let ip = Ipv6Addr::from(sin6.sin6_addr.s6_addr);
                Some((ip, u16::from_be(sin6.sin6_port)).into())
            }
            _ => None,
        }
    }

    /// Same family, IP address and port (IPv6 flow info and scope are ignored).
    fn same_endpoint(&self, other: &SockAddr) -> bool {
        match (self.socket_addr(), other.socket_addr()) {
            (Some(a), Some(b)) => a.ip() == b.ip() && a.port() == b.port(),
            _ => false,
        }
    }
}

/// Non-blocking socket reads with kernel timestamps and deadline waits, shared
/// by the UDP and SocketCAN transports. No allocation.
pub(crate) mod sysio {
    use crate::clock;
    use crate::frame::TimestampSource;
    use std::os::fd::RawFd;

    /// One datagram read by [`recv_stamped`].
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Datagram {
        /// Bytes placed in the buffer.
        pub len: usize,
        /// The datagram was longer than the buffer (MSG_TRUNC).
        pub truncated: bool,
        /// Arrival on CLOCK_MONOTONIC, ns.
        pub mono_ns: u64,
        /// Arrival on CLOCK_REALTIME, ns since the Unix epoch.
        pub wall_ns: u64,
        /// Kernel stamp (SCM_TIMESTAMPNS) or host clock.
        pub source: TimestampSource,
    }

    /// `recvmsg(MSG_DONTWAIT)` into `buf` with an `SCM_TIMESTAMPNS` control
    /// message; `Ok(None)` when nothing is queued. `src` receives the sender's address.
    pub(crate) fn recv_stamped(
        fd: RawFd,
        buf: &mut [u8],
        src: Option<&mut super::SockAddr>,
    ) -> std::io::Result<Option<Datagram>> {
        // 64 bytes, 8-aligned: room for CMSG_SPACE(sizeof(timespec)) = 32.
        let mut cbuf = [0u64; 8];
        let mut iov = libc::iovec {
            iov_base: buf.as_mut_ptr().cast(),
            iov_len: buf.len(),
        };
        // SAFETY: all-zero is a valid msghdr; pointers are filled in below.
        let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = cbuf.as_mut_ptr().cast();
        msg.msg_controllen = std::mem::size_of_val(&cbuf) as _;
        let src_ptr = src.map(|s| {
            s.len = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
            s as *mut super::SockAddr
        });
        if let Some(s) = src_ptr {
            // SAFETY: `s` points to a live SockAddr for the duration of the call.
            unsafe {
                msg.msg_name = (&mut (*s).storage as *mut libc::sockaddr_storage).cast();
                msg.msg_namelen = (*s).len;
            }
        }
        loop {
            // SAFETY: `msg` points to valid buffers (`buf`, `cbuf`, `src`) that outlive the call.
            let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
            if n >= 0 {
                break finish(&msg, n as usize, buf.len(), src_ptr);
            }
            let e = std::io::Error::last_os_error();
            match e.raw_os_error() {
                Some(libc::EINTR) => continue,
                Some(libc::EAGAIN) => return Ok(None),
                _ => return Err(e),
            }
        }
    }

    fn finish(
        msg: &libc::msghdr,
        n: usize,
        cap: usize,
        src: Option<*mut super::SockAddr>,
    ) -> std::io::Result<Option<Datagram>> {
        if let Some(s) = src {
            // SAFETY: `s` is the live SockAddr passed to recv_stamped.
            unsafe { (*s).len = msg.msg_namelen };
        }
        let mono_now = clock::mono_ns();
        let wall_now = clock::wall_ns();
        let mut stamp: Option<u64> = None;
        // SAFETY: standard CMSG traversal over the control buffer the kernel filled.
        unsafe {
            let mut c = libc::CMSG_FIRSTHDR(msg);
            while !c.is_null() {
                if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                    let ts: libc::timespec = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast());
                    if ts.tv_sec >= 0 && (0..1_000_000_000).contains(&ts.tv_nsec) {
                        stamp = Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64);
                    }
                }
                c = libc::CMSG_NXTHDR(msg, c);
            }
        }
        let (mono_ns, wall_ns, source) = match stamp {
            Some(w) => {
                let age = wall_now.saturating_sub(w);
                (mono_now.saturating_sub(age), w, TimestampSource::Kernel)
            }
            None => (mono_now, wall_now, TimestampSource::Host),
        };
        Ok(Some(Datagram {
            len: n.min(cap),
            truncated: n > cap || msg.msg_flags & libc::MSG_TRUNC != 0,
            mono_ns,
            wall_ns,
            source,
        }))
    }

    /// Wait with `ppoll` until `fd` is readable or CLOCK_MONOTONIC reaches
    /// `deadline_mono_ns`. `Ok(true)`: readable (or an error condition to be
    /// read); `Ok(false)`: deadline passed. Restarted on EINTR.
    pub(crate) fn wait_readable(fd: RawFd, deadline_mono_ns: u64) -> std::io::Result<bool> {
        loop {
            let now = clock::mono_ns();
            if now >= deadline_mono_ns {
                return Ok(false);
            }
            let left = deadline_mono_ns - now;
            let ts = libc::timespec {
                tv_sec: (left / 1_000_000_000) as libc::time_t,
                tv_nsec: (left % 1_000_000_000) as libc::c_long,
            };
            let mut pfd = libc::pollfd {
                fd,
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
            let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
            if rc > 0 {
                return Ok(true);
            }
            if rc < 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() != Some(libc::EINTR) {
                    return Err(e);
                }
            }
        }
    }
}

/// python-can `udp_multicast` msgpack encoding of one frame, on fixed buffers.
pub mod wire {
    use crate::frame::{CanFrame, FrameError, MAX_DATA_LEN};

    /// Largest datagram [`encode`] produces, bytes (an FD frame with 64 bytes
    /// and a 29-bit ID).
    pub const MAX_ENCODED_LEN: usize = 256;

    /// Why a datagram is not a python-can frame. Names the field.
    #[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
    pub enum WireError {
        /// The datagram ended inside `field`.
        #[error("datagram truncated in field '{field}'")]
        Truncated { field: &'static str },
        /// The top-level value is not a msgpack map (not a python-can datagram).
        #[error(
            "not a msgpack map (first byte 0x{first:02X}): not a python-can udp_multicast datagram"
        )]
        NotAMap { first: u8 },
        /// A field has the wrong msgpack type.
        #[error("field '{field}' must be {expected} (msgpack marker 0x{marker:02X})")]
        WrongType {
            field: &'static str,
            expected: &'static str,
            marker: u8,
        },
        /// A required field is missing.
        #[error("field '{field}' missing")]
        Missing { field: &'static str },
        /// `dlc` above 64 bytes.
        #[error("field 'dlc' is {dlc}, more than 64 bytes")]
        DlcTooLarge { dlc: u64 },
        /// `dlc` does not match the length of `data`.
        #[error("field 'dlc' is {dlc} but field 'data' has {len} bytes")]
        LengthMismatch { dlc: u64, len: usize },
        /// The flags contradict each other (remote FD frame, BRS on a classic frame…).
        #[error("inconsistent flags: {what}")]
        Inconsistent { what: &'static str },
        /// `arbitration_id` and the payload do not make a CAN frame.
        #[error("field 'arbitration_id'/'data': {0}")]
        Frame(#[from] FrameError),
        /// Bytes after the map.
        #[error("{extra} bytes after the msgpack map")]
        TrailingBytes { extra: usize },
        /// Nesting deeper than we skip (unknown keys holding deep structures).
        #[error("unknown field nested too deeply")]
        TooDeep,
    }

    struct Writer<'a> {
        buf: &'a mut [u8; MAX_ENCODED_LEN],
        pos: usize,
    }

    impl Writer<'_> {
        // All writes fit: MAX_ENCODED_LEN is checked against the largest frame by a test.
        fn bytes(&mut self, b: &[u8]) {
            self.buf[self.pos..self.pos + b.len()].copy_from_slice(b);
            self.pos += b.len();
        }
        fn key(&mut self, k: &str) {
            debug_assert!(k.len() < 32);
            self.bytes(&[0xa0 | k.len() as u8]);
            self.bytes(k.as_bytes());
        }
        fn bool(&mut self, v: bool) {
            self.bytes(&[if v { 0xc3 } else { 0xc2 }]);
        }
        /// Smallest unsigned encoding, as msgpack-python does.
        fn uint(&mut self, v: u32) {
            if v < 0x80 {
                self.bytes(&[v as u8]);
            } else if v <= 0xff {
                self.bytes(&[0xcc, v as u8]);
            } else if v <= 0xffff {
                self.bytes(&[0xcd]);
                self.bytes(&(v as u16).to_be_bytes());
            } else {
                self.bytes(&[0xce]);
                self.bytes(&v.to_be_bytes());
            }
        }
    }

    /// Encode `frame` as python-can's `pack_message` does, with `timestamp_s`
    /// (wall time, s since the Unix epoch). Returns the datagram length.
    pub fn encode(frame: &CanFrame, timestamp_s: f64, out: &mut [u8; MAX_ENCODED_LEN]) -> usize {
        let mut w = Writer { buf: out, pos: 0 };
        let data: &[u8] = frame.data();
        w.bytes(&[0x8b]); // fixmap, 11 entries
        w.key("timestamp");
        w.bytes(&[0xcb]);
        w.bytes(&timestamp_s.to_bits().to_be_bytes());
        w.key("arbitration_id");
        w.uint(frame.id());
        w.key("is_extended_id");
        // python-can checks standard IDs < 0x800; an error class above that is "extended".
        w.bool(frame.is_extended() || frame.id() > crate::frame::MAX_STANDARD_ID);
        w.key("is_remote_frame");
        w.bool(frame.is_remote());
        w.key("is_error_frame");
        w.bool(frame.is_error());
        w.key("channel");
        w.bytes(&[0xc0]);
        w.key("dlc");
        w.uint(frame.len() as u32);
        w.key("data");
        w.bytes(&[0xc4, data.len() as u8]);
        w.bytes(data);
        w.key("is_fd");
        w.bool(frame.is_fd());
        w.key("bitrate_switch");
        w.bool(frame.is_brs());
        w.key("error_state_indicator");
        w.bool(frame.is_esi());
        w.pos
    }

    struct Reader<'a> {
        buf: &'a [u8],
        pos: usize,
    }

    impl<'a> Reader<'a> {
        fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], WireError> {
            let end = self
                .pos
                .checked_add(n)
                .filter(|&e| e <= self.buf.len())
                .ok_or(WireError::Truncated { field })?;
            let s = &self.buf[self.pos..end];
            self.pos = end;
            Ok(s)
        }
        fn byte(&mut self, field: &'static str) -> Result<u8, WireError> {
            Ok(self.take(1, field)?[0])
        }
        fn be(&mut self, n: usize, field: &'static str) -> Result<u64, WireError> {
            Ok(self
                .take(n, field)?
                .iter()
                .fold(0u64, |acc, &b| (acc << 8) | b as u64))
        }
        fn uint(&mut self, field: &'static str) -> Result<u64, WireError> {
            let m = self.byte(field)?;
            let bad = WireError::WrongType {
                field,
                expected: "a non-negative integer",
                marker: m,
            };
            Ok(match m {
                0x00..=0x7f => m as u64,
                0xcc => self.be(1, field)?,
                0xcd => self.be(2, field)?,
                0xce => self.be(4, field)?,
                0xcf => self.be(8, field)?,
                0xd0..=0xd3 => {
                    let n = 1usize << (m - 0xd0);
                    let raw = self.be(n, field)?;
                    let shift = 64 - 8 * n as u32;
                    let v = ((raw << shift) as i64) >> shift;
                    if v < 0 {
                        return Err(bad);
                    }
                    v as u64
                }
                _ => return Err(bad),
            })
        }
        fn bool(&mut self, field: &'static str) -> Result<bool, WireError> {
            match self.byte(field)? {
                0xc2 => Ok(false),
                0xc3 => Ok(true),
                m => Err(WireError::WrongType {
                    field,
                    expected: "a bool",
                    marker: m,
                }),
            }
        }
        fn number(&mut self, field: &'static str) -> Result<f64, WireError> {
            let m = self
                .buf
                .get(self.pos)
                .copied()
                .ok_or(WireError::Truncated { field })?;
            match m {
                0xca => {
                    self.pos += 1;
                    Ok(f32::from_bits(self.be(4, field)? as u32) as f64)
                }
                0xcb => {
                    self.pos += 1;
                    Ok(f64::from_bits(self.be(8, field)?))
                }
                _ => self
                    .uint(field)
                    .map(|v| v as f64)
                    .map_err(|_| WireError::WrongType {
                        field,
                        expected: "a number",
                        marker: m,
                    }),
            }
        }
        fn bin(&mut self, field: &'static str) -> Result<&'a [u8], WireError> {
            let m = self.byte(field)?;
            let n = match m {
                0xc4 => self.be(1, field)?,
                0xc5 => self.be(2, field)?,
                0xc6 => self.be(4, field)?,
                _ => {
                    return Err(WireError::WrongType {
                        field,
                        expected: "msgpack bin (bytes)",
                        marker: m,
                    })
                }
            };
            self.take(n as usize, field)
        }
        fn str(&mut self, field: &'static str) -> Result<&'a [u8], WireError> {
            let m = self.byte(field)?;
            let n = match m {
                0xa0..=0xbf => (m & 0x1f) as u64,
                0xd9 => self.be(1, field)?,
                0xda => self.be(2, field)?,
                0xdb => self.be(4, field)?,
                _ => {
                    return Err(WireError::WrongType {
                        field,
                        expected: "a string key",
                        marker: m,
                    })
                }
            };
            self.take(n as usize, field)
        }
        /// Skip one value of any type (unknown keys, `channel`).
        fn skip(&mut self, field: &'static str, depth: u32) -> Result<(), WireError> {
            if depth > 8 {
                return Err(WireError::TooDeep);
            }
            let m = self.byte(field)?;
            let (len, items): (u64, u64) = match m {
                0x00..=0x7f | 0xe0..=0xff | 0xc0 | 0xc2 | 0xc3 => (0, 0),
                0x80..=0x8f => (0, 2 * (m & 0x0f) as u64),
                0x90..=0x9f => (0, (m & 0x0f) as u64),
                0xa0..=0xbf => ((m & 0x1f) as u64, 0),
                0xc4 | 0xd9 => (self.be(1, field)?, 0),
                0xc5 | 0xda => (self.be(2, field)?, 0),
                0xc6 | 0xdb => (self.be(4, field)?, 0),
                0xc7 => (self.be(1, field)? + 1, 0),
                0xc8 => (self.be(2, field)? + 1, 0),
                0xc9 => (self.be(4, field)? + 1, 0),
                0xca => (4, 0),
                0xcb => (8, 0),
                0xcc | 0xd0 => (1, 0),
                0xcd | 0xd1 => (2, 0),
                0xce | 0xd2 => (4, 0),
                0xcf | 0xd3 => (8, 0),
                0xd4 => (2, 0),
                0xd5 => (3, 0),
                0xd6 => (5, 0),
                0xd7 => (9, 0),
                0xd8 => (17, 0),
                0xdc => (0, self.be(2, field)?),
                0xdd => (0, self.be(4, field)?),
                0xde => (0, 2 * self.be(2, field)?),
                0xdf => (0, 2 * self.be(4, field)?),
                0xc1 => {
                    return Err(WireError::WrongType {
                        field,
                        expected: "a msgpack value",
                        marker: m,
                    })
                }
            };
            self.take(len as usize, field)?;
            for _ in 0..items {
                self.skip(field, depth + 1)?;
            }
            Ok(())
        }
    }

    /// Decode one python-can datagram into a frame. Never panics, never allocates.
    pub fn decode(buf: &[u8]) -> Result<CanFrame, WireError> {
        let mut r = Reader { buf, pos: 0 };
        let m = r.byte("<map>")?;
        let entries = match m {
            0x80..=0x8f => (m & 0x0f) as u64,
            0xde => r.be(2, "<map>")?,
            0xdf => r.be(4, "<map>")?,
            _ => return Err(WireError::NotAMap { first: m }),
        };
        let mut id: Option<u64> = None;
        let mut ext = None;
        let mut rtr = None;
        let mut err = None;
        let mut dlc: Option<u64> = None;
        let mut data: Option<&[u8]> = None;
        let mut fd = None;
        let mut brs = None;
        let mut esi = None;
        for _ in 0..entries {
            let key = r.str("<key>")?;
            match key {
                b"timestamp" => {
                    r.number("timestamp")?;
                }
                b"arbitration_id" => id = Some(r.uint("arbitration_id")?),
                b"is_extended_id" => ext = Some(r.bool("is_extended_id")?),
                b"is_remote_frame" => rtr = Some(r.bool("is_remote_frame")?),
                b"is_error_frame" => err = Some(r.bool("is_error_frame")?),
                b"channel" => r.skip("channel", 0)?,
                b"dlc" => dlc = Some(r.uint("dlc")?),
                b"data" => data = Some(r.bin("data")?),
                b"is_fd" => fd = Some(r.bool("is_fd")?),
                b"bitrate_switch" => brs = Some(r.bool("bitrate_switch")?),
                b"error_state_indicator" => esi = Some(r.bool("error_state_indicator")?),
                _ => r.skip("<unknown key>", 0)?,
            }
        }
        if r.pos != buf.len() {
            return Err(WireError::TrailingBytes {
                extra: buf.len() - r.pos,
            });
        }
        let id = id.ok_or(WireError::Missing {
            field: "arbitration_id",
        })?;
        let ext = ext.ok_or(WireError::Missing {
            field: "is_extended_id",
        })?;
        let rtr = rtr.ok_or(WireError::Missing {
            field: "is_remote_frame",
        })?;
        let err = err.ok_or(WireError::Missing {
            field: "is_error_frame",
        })?;
        let dlc = dlc.ok_or(WireError::Missing { field: "dlc" })?;
        let data = data.ok_or(WireError::Missing { field: "data" })?;
        let fd = fd.ok_or(WireError::Missing { field: "is_fd" })?;
        let brs = brs.ok_or(WireError::Missing {
            field: "bitrate_switch",
        })?;
        let esi = esi.ok_or(WireError::Missing {
            field: "error_state_indicator",
        })?;

        if dlc > MAX_DATA_LEN as u64 {
            return Err(WireError::DlcTooLarge { dlc });
        }
        let id32 = u32::try_from(id).map_err(|_| FrameError::IdOutOfRange {
            id: u32::MAX,
            bits: if ext { 29 } else { 11 },
        })?;
        if !fd && (brs || esi) {
            return Err(WireError::Inconsistent {
                what: "bitrate_switch/error_state_indicator set on a classic frame",
            });
        }
        if rtr {
            if fd {
                return Err(WireError::Inconsistent {
                    what: "CAN FD remote frame",
                });
            }
            if err {
                return Err(WireError::Inconsistent {
                    what: "remote and error frame at once",
                });
            }
            if !data.is_empty() {
                return Err(WireError::LengthMismatch {
                    dlc,
                    len: data.len(),
                });
            }
            if dlc > 8 {
                return Err(FrameError::TooLong {
                    id: id32,
                    len: dlc as usize,
                    kind: "classic CAN",
                }
                .into());
            }
            if ext != (id32 > crate::frame::MAX_STANDARD_ID) {
                // CanFrame::new_remote infers the ID format from the value.
                if !ext {
                    return Err(FrameError::IdOutOfRange { id: id32, bits: 11 }.into());
                }
                return Err(WireError::Inconsistent {
                    what:
                        "extended remote frame with an ID <= 0x7FF (not representable by CanFrame)",
                });
            }
            return Ok(CanFrame::new_remote(id32, dlc as u8)?);
        }
        if dlc != data.len() as u64 {
            return Err(WireError::LengthMismatch {
                dlc,
                len: data.len(),
            });
        }
        if err {
            if data.len() > 8 {
                return Err(FrameError::TooLong {
                    id: id32,
                    len: data.len(),
                    kind: "error frame",
                }
                .into());
            }
            if id32 > crate::frame::MAX_EXTENDED_ID {
                return Err(FrameError::IdOutOfRange { id: id32, bits: 29 }.into());
            }
            let mut d = [0u8; 8];
            d[..data.len()].copy_from_slice(data);
            return Ok(CanFrame::new_error(id32, &d));
        }
        if !ext && id32 > crate::frame::MAX_STANDARD_ID {
            return Err(FrameError::IdOutOfRange { id: id32, bits: 11 }.into());
        }
        if fd {
            let mut f = CanFrame::new_fd(id32, ext, data, brs)?;
            f.set_esi(esi);
            Ok(f)
        } else if ext {
            Ok(CanFrame::new_extended(id32, data)?)
        } else {
            Ok(CanFrame::new(id32, data)?)
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn largest_frame_fits_and_round_trips() {
            let mut f = CanFrame::new_fd(0x1FFF_FFFF, true, &[0xAB; 64], true).unwrap();
            f.set_esi(true);
            let mut buf = [0u8; MAX_ENCODED_LEN];
            let n = encode(&f, 1.7e9, &mut buf);
            assert!(n <= MAX_ENCODED_LEN);
            assert_eq!(decode(&buf[..n]).unwrap(), f);
        }

        #[test]
        fn malformed_inputs_name_the_field() {
            let f = CanFrame::new(0x123, &[1, 2, 3]).unwrap();
            let mut buf = [0u8; MAX_ENCODED_LEN];
            let n = encode(&f, 0.0, &mut buf);
            // Every truncation is an error, never a panic.
            for cut in 0..n {
                assert!(decode(&buf[..cut]).is_err(), "cut at {cut}");
            }
            assert!(matches!(decode(b"hello"), Err(WireError::NotAMap { .. })));
            // dlc says 4, data has 3.
            let pos = buf[..n].windows(4).position(|w| w == b"dlc\x03").unwrap() + 3;
            buf[pos] = 4;
            assert_eq!(
                decode(&buf[..n]),
                Err(WireError::LengthMismatch { dlc: 4, len: 3 })
            );
            buf[pos] = 0xcc; // not enough bytes left for a valid map after this
            assert!(decode(&buf[..n]).is_err());
        }
    }
}

#[cfg(test)]
mod host_only_tests {
    use super::*;

    #[test]
    fn host_only_admits_this_hosts_addresses_and_refuses_others() {
        let local = host_addresses().expect("getifaddrs");
        assert!(local.contains(&IpAddr::V4(Ipv4Addr::LOCALHOST)));
        // Every interface address of the host is admitted.
        for ip in &local {
            assert!(source_allowed(Some(&local), Some(*ip)), "{ip}");
        }
        // TEST-NET-3 and a documentation IPv6 address are nobody's here.
        let foreign = IpAddr::V4(Ipv4Addr::new(203, 0, 113, 77));
        assert!(!local.contains(&foreign));
        assert!(!source_allowed(Some(&local), Some(foreign)));
        assert!(!source_allowed(
            Some(&local),
            Some(IpAddr::V6(Ipv6Addr::new(0x2001, 0xdb8, 0, 0, 0, 0, 0, 7)))
        ));
        assert!(!source_allowed(Some(&local), None));
        // An open bus (python-can's default) admits anyone.
        assert!(source_allowed(None, Some(foreign)));
    }
}
