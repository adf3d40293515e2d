//! Hosting bus nodes on a real-time bus port (the UDP host bus, SocketCAN)
//! for an outside master: the emulated drives alone, no bench around them.

use drivers::{BusError, BusNode, CanBus, Outbox, RxFrame};
use std::sync::atomic::{AtomicBool, Ordering};

/// Frames sent and received, and send errors, while hosting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HostStats {
    /// Frames received.
    pub received: u64,
    /// Frames sent.
    pub sent: u64,
    /// Frames the bus refused to send.
    pub send_errors: u64,
}

/// Run `nodes` on `bus` until `stop` is set or the bus time reaches `until_ns`.
/// Every node sees every frame from the bus.
pub fn host(
    bus: &mut dyn CanBus,
    nodes: &mut [&mut dyn BusNode],
    stop: &AtomicBool,
    until_ns: u64,
) -> Result<HostStats, BusError> {
    let mut out = Outbox::new();
    let mut stats = HostStats::default();
    let mut t = bus.now_ns();
    for n in nodes.iter_mut() {
        n.advance_to(t, &mut out);
    }
    while !stop.load(Ordering::Relaxed) && t < until_ns {
        let step = nodes
            .iter()
            .map(|n| n.max_step_ns())
            .min()
            .unwrap_or(1_000_000);
        let rx = bus.recv_until(t + step)?;
        t = t.max(bus.now_ns());
        for n in nodes.iter_mut() {
            n.advance_to(t, &mut out);
        }
        if let Some(r) = rx {
            stats.received += 1;
            let r = RxFrame { mono_ns: t, ..r };
            for n in nodes.iter_mut() {
                n.on_frame(&r, &mut out);
            }
        }
        // Frames between hosted nodes are not delivered locally: each node
        // talks to the master only, as the drives do.
        for f in out.frames() {
            match bus.send(f) {
                Ok(()) => stats.sent += 1,
                Err(_) => stats.send_errors += 1,
            }
        }
        out.clear();
    }
    Ok(stats)
}
