//! Rust ↔ Rust over the UDP multicast host bus on this host.
//!
//! Each test uses its own group and port (derived from the process id) so
//! parallel tests and other benches on the default group do not cross-talk.

use drivers::bus::{BusError, CanBus};
use drivers::frame::{CanFrame, TimestampSource};
use drivers::transport::udp::{wire, UdpBus, UdpConfig};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};

const SEC: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

fn v4_config(test_no: u16) -> UdpConfig {
    let pid = std::process::id();
    let group = Ipv4Addr::new(239, 74, (pid % 251) as u8, test_no as u8 + 1);
    UdpConfig::default_ipv4()
        .with_group_port(IpAddr::V4(group), 30_000 + (pid % 20_000) as u16 + test_no)
}

fn pair(config: &UdpConfig) -> (UdpBus, UdpBus) {
    let a = UdpBus::open(config.clone()).expect("open port A");
    let b = UdpBus::open(config.clone()).expect("open port B");
    (a, b)
}

fn recv_one(bus: &mut UdpBus) -> drivers::frame::RxFrame {
    let deadline = bus.now_ns() + 2 * SEC;
    bus.recv_until(deadline)
        .expect("recv")
        .expect("frame within 2 s")
}

fn sample_frames() -> Vec<CanFrame> {
    let mut fd64 =
        CanFrame::new_fd(0x1ABC_DEF0, true, &(0..64).collect::<Vec<u8>>(), true).unwrap();
    fd64.set_esi(true);
    vec![
        CanFrame::new(0x123, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap(),
        CanFrame::new(0x000, &[]).unwrap(),
        CanFrame::new_extended(0x0000_0042, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
        CanFrame::new_extended(0x1FFF_FFFF, &[9]).unwrap(),
        fd64,
        CanFrame::new_fd(0x7FF, false, &[0x55; 12], false).unwrap(),
        CanFrame::new_remote(0x7FF, 3).unwrap(),
        CanFrame::new_remote(0x1234_5678, 8).unwrap(),
        CanFrame::new_error(0x40 | 0x04, &[0, 0x20, 0, 0, 0, 0, 0x80, 0x7F]),
    ]
}

#[test]
fn frames_arrive_intact_and_own_frames_do_not() {
    let (mut a, mut b) = pair(&v4_config(0));
    assert_eq!(a.describe(), b.describe());
    let frames = sample_frames();
    for f in &frames {
        a.send(f).unwrap();
    }
    let before = b.wall_ns();
    for f in &frames {
        let rx = recv_one(&mut b);
        assert_eq!(rx.frame, *f);
        assert_eq!(
            rx.source,
            TimestampSource::Kernel,
            "SO_TIMESTAMPNS stamp expected"
        );
        assert!(rx.mono_ns <= b.now_ns(), "mono stamp in the future");
        assert!(
            rx.wall_ns + SEC > before && rx.wall_ns <= b.wall_ns() + MS,
            "wall stamp off"
        );
    }
    // A must not see its own frames (python-can would).
    let none = a.recv_until(a.now_ns() + 50 * MS).unwrap();
    assert!(none.is_none(), "own frame received: {none:?}");
    // And the other way round.
    b.send(&frames[0]).unwrap();
    assert_eq!(recv_one(&mut a).frame, frames[0]);
    assert!(b.recv_until(b.now_ns() + 50 * MS).unwrap().is_none());
}

#[test]
fn malformed_datagrams_are_reported_and_reading_continues() {
    let config = v4_config(1);
    let (mut a, mut b) = pair(&config);
    let raw = std::net::UdpSocket::bind("0.0.0.0:0").unwrap();
    let dest = (config.group, config.port);

    let good = CanFrame::new(0x321, &[1, 2, 3]).unwrap();
    let mut buf = [0u8; wire::MAX_ENCODED_LEN];
    let n = wire::encode(&good, 0.0, &mut buf);
    let enc = &buf[..n];
    let dlc_at = enc.windows(4).position(|w| w == b"dlc\x03").unwrap();

    let mut missing_dlc = enc.to_vec();
    missing_dlc[dlc_at + 2] = b'x'; // key "dlx": unknown (skipped), so "dlc" is missing
    let mut dlc_65 = enc.to_vec();
    dlc_65[dlc_at + 3] = 65;
    let mut dlc_4 = enc.to_vec();
    dlc_4[dlc_at + 3] = 4;
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (b"this is not msgpack".to_vec(), "not a msgpack map"),
        (missing_dlc, "field 'dlc' missing"),
        (dlc_65, "more than 64"),
        (dlc_4, "'data' has 3 bytes"),
        (enc[..n - 3].to_vec(), "truncated"),
    ];
    for (bytes, expect) in &cases {
        raw.send_to(bytes, dest).unwrap();
        match b.recv_until(b.now_ns() + 2 * SEC) {
            Err(e @ BusError::Malformed { .. }) => {
                let s = e.to_string();
                assert!(s.contains(expect) && s.contains(&b.describe()), "{s}");
            }
            other => panic!("expected Malformed ({expect}), got {other:?}"),
        }
    }
    a.send(&good).unwrap();
    assert_eq!(recv_one(&mut b).frame, good);
}

#[test]
fn recv_until_honours_its_deadline() {
    let (mut a, _b) = pair(&v4_config(2));
    let t0 = a.now_ns();
    assert!(a.recv_until(t0 + 20 * MS).unwrap().is_none());
    let waited = a.now_ns() - t0;
    assert!(waited >= 20 * MS, "returned early after {waited} ns");
    assert!(waited < 200 * MS, "overslept: {waited} ns");
    // A deadline in the past polls without waiting.
    let t1 = a.now_ns();
    assert!(a.recv_until(0).unwrap().is_none());
    assert!(a.now_ns() - t1 < 10 * MS);
}

#[test]
fn ipv6_group_works() {
    let pid = std::process::id();
    let group = Ipv6Addr::new(
        0xff15,
        0x7079,
        0x7468,
        0x6f6e,
        0x6465,
        0x6d6f,
        (pid & 0xffff) as u16,
        3,
    );
    let config = UdpConfig::default_ipv6()
        .with_group_port(IpAddr::V6(group), 30_000 + (pid % 20_000) as u16 + 3);
    let (mut a, mut b) = pair(&config);
    assert!(
        a.describe().starts_with("udp:[ff15:7079:"),
        "{}",
        a.describe()
    );
    let f = CanFrame::new_fd(0x55, false, &[0xA5; 64], true).unwrap();
    a.send(&f).unwrap();
    assert_eq!(recv_one(&mut b).frame, f);
    assert!(a.recv_until(a.now_ns() + 20 * MS).unwrap().is_none());
}

#[test]
fn default_configs_match_python_can() {
    let c4 = UdpConfig::default_ipv4();
    assert_eq!(
        (c4.group.to_string().as_str(), c4.port, c4.hop_limit),
        ("239.74.163.2", 43113, 1)
    );
    let c6 = UdpConfig::default_ipv6();
    assert_eq!(
        c6.group.to_string(),
        "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173"
    );
    // Opening the default group only joins it; nothing is read here.
    let bus = UdpBus::open(c4).unwrap();
    assert_eq!(bus.describe(), "udp:239.74.163.2:43113");
    let unknown = UdpConfig {
        interface: Some("nosuchif0".into()),
        ..v4_config(4)
    };
    assert!(matches!(
        UdpBus::open(unknown),
        Err(BusError::NoInterface { .. })
    ));
}

/// The bench's default: a host-only bus (TTL 0, local senders only) still
/// talks with a python-can-default peer (TTL 1) on the same host, both ways.
#[test]
fn host_only_bus_talks_with_a_ttl1_peer_on_this_host() {
    let cfg = v4_config(9);
    let mut a = UdpBus::open(cfg.clone().on_host_only()).expect("host-only port");
    let mut b = UdpBus::open(cfg).expect("TTL-1 port");
    let f = CanFrame::new(0x181, &[1, 2, 3]).unwrap();
    a.send(&f).unwrap();
    let got = b
        .recv_until(b.now_ns() + SEC)
        .unwrap()
        .expect("TTL 0 reaches a local peer");
    assert_eq!(got.frame, f);
    let g = CanFrame::new(0x201, &[9]).unwrap();
    b.send(&g).unwrap();
    let got = a
        .recv_until(a.now_ns() + SEC)
        .expect("a local sender is admitted")
        .expect("frame");
    assert_eq!(got.frame, g);
}
