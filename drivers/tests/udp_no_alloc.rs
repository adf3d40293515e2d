//! House rule: `send` and `recv_until` on the UDP bus do not allocate.
//! `allocation_counter::measure` counts on the test's thread over 200 frames of every kind.

use drivers::bus::CanBus;
use drivers::frame::CanFrame;
use drivers::transport::udp::{UdpBus, UdpConfig};
use std::net::{IpAddr, Ipv4Addr};

#[test]
fn send_and_recv_do_not_allocate() {
    let pid = std::process::id();
    let group = Ipv4Addr::new(239, 74, (pid % 251) as u8, 150);
    let config = UdpConfig::default_ipv4()
        .with_group_port(IpAddr::V4(group), 30_000 + (pid % 20_000) as u16 + 30);
    let mut a = UdpBus::open(config.clone()).unwrap();
    let mut b = UdpBus::open(config).unwrap();
    let mut fd = CanFrame::new_fd(0x1234_5678, true, &[0x5A; 64], true).unwrap();
    fd.set_esi(true);
    let frames = [
        CanFrame::new(0x123, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
        CanFrame::new_remote(0x7FF, 8).unwrap(),
        fd,
        CanFrame::new_error(0x40, &[0; 8]),
    ];
    // Warm up (first-use initialisation in std and the kernel).
    a.send(&frames[0]).unwrap();
    b.recv_until(b.now_ns() + 1_000_000_000).unwrap().unwrap();

    let mut received = 0usize;
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let allocs = allocation_counter::measure(|| {
        for i in 0..200 {
            let f = &frames[i % frames.len()];
            a.send(f).unwrap();
            let rx = b.recv_until(b.now_ns() + 1_000_000_000).unwrap();
            if rx.is_some_and(|rx| rx.frame == *f) {
                received += 1;
            }
            // A deadline-bounded poll that finds nothing (own frames are dropped).
            assert!(a.recv_until(a.now_ns() + 100_000).unwrap().is_none());
        }
    })
    .count_total;
    assert_eq!(received, 200);
    assert_eq!(
        allocs, 0,
        "{allocs} allocations in 200 send/recv_until rounds"
    );
}

/// A flood of bad datagrams (anyone on the group can send them) is reported
/// without allocating: the error carries a shared bus name and a plain reason.
#[test]
fn malformed_datagrams_do_not_allocate() {
    let pid = std::process::id();
    let group = Ipv4Addr::new(239, 74, (pid % 251) as u8, 151);
    let port = 30_000 + (pid % 20_000) as u16 + 31;
    let config = UdpConfig::default_ipv4().with_group_port(IpAddr::V4(group), port);
    let mut b = UdpBus::open(config).unwrap();
    let raw = std::net::UdpSocket::bind("0.0.0.0:0").unwrap();
    let bad: [&[u8]; 3] = [
        b"not msgpack",
        &[0x81, 0xa3, b'd', b'l', b'c'],
        &[0x80, 0, 0],
    ];
    // Warm up.
    raw.send_to(bad[0], (group, port)).unwrap();
    assert!(b.recv_until(b.now_ns() + 1_000_000_000).is_err());

    let mut reported = 0usize;
    // The counter is live in this binary (a zero below is not vacuous).
    assert!(
        allocation_counter::measure(|| drop(std::hint::black_box(vec![0u8; 8]))).count_total > 0
    );
    let allocs = allocation_counter::measure(|| {
        for i in 0..200 {
            raw.send_to(bad[i % bad.len()], (group, port)).unwrap();
            if let Err(drivers::bus::BusError::Malformed { .. }) =
                b.recv_until(b.now_ns() + 1_000_000_000)
            {
                reported += 1;
            }
        }
    })
    .count_total;
    assert_eq!(reported, 200);
    assert_eq!(
        allocs, 0,
        "{allocs} allocations for 200 malformed datagrams"
    );
}
