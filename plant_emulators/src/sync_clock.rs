//! The SYNC-clocked ("lockstep") plant clock: an emulator's physics advanced by
//! exactly one controller period per SYNC, never by wall time
//! (`[timing] plant_clock = "sync"`, docs/plant-clock.md).
//!
//! [`SyncClocked`] wraps any emulator [`BusNode`] whose physics runs on the
//! times it is handed (`advance_to(t)`, `rx.mono_ns`) and hands it *plant*
//! time instead of bus time:
//!
//! - before the first SYNC the plant clock stands still at the first time the
//!   node saw (the plant is at rest; the run starts at the first SYNC);
//! - SYNC *k* (k = 0, 1, …) is handed over at plant time t₀ + k·T (T the
//!   controller period), whenever it arrives: the physics integrates exactly
//!   one period per SYNC before the node samples and answers;
//! - any other frame, and `advance_to`, at the plant time of the last SYNC
//!   plus the bus time elapsed since it, capped at T − 1 ns: a command
//!   received on receipt takes effect as far into the period as it arrived,
//!   never in the next period. A node that applies its commands at SYNC
//!   (`command_timing = "next_sync"`) therefore sees exactly the same plant
//!   whatever the bus latency and the controller's lateness;
//! - the wall-clock backstop: after `timeout_ns` of bus time without any
//!   SYNC the plant clock is *released* and follows the bus clock again
//!   (continuously, from where it stood), so the node's own time backstop
//!   trips its watchdog as it would with a dead controller; the next SYNC
//!   locks it again. Releases are counted ([`SyncClocked::releases`]): a run
//!   with a release is no longer lockstep.
//!
//! The node's SYNC-counting watchdogs are untouched (they count SYNCs).
//! Nothing allocates.

use drivers::frame::RxFrame;
use drivers::protocol::Sync;
use drivers::{BusNode, Outbox};

/// A node on the SYNC-clocked plant clock; see the module doc.
pub struct SyncClocked<N: BusNode> {
    inner: N,
    period_ns: u64,
    timeout_ns: u64,
    /// First bus time seen (the plant clock's start), once seen.
    start_ns: Option<u64>,
    /// Plant time of the last SYNC, and the bus time it arrived.
    last_sync: Option<(u64, u64)>,
    /// Plant time last handed to the node (non-decreasing).
    plant_ns: u64,
    syncs: u64,
    releases: u64,
    released: bool,
}

impl<N: BusNode> SyncClocked<N> {
    /// Wrap `inner`: `period_ns` the controller period (> 0), `timeout_ns` the
    /// SYNC silence after which the clock is released (at least one period).
    pub fn new(inner: N, period_ns: u64, timeout_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        SyncClocked {
            inner,
            period_ns,
            timeout_ns: timeout_ns.max(period_ns),
            start_ns: None,
            last_sync: None,
            plant_ns: 0,
            syncs: 0,
            releases: 0,
            released: false,
        }
    }
    /// The wrapped node.
    pub fn inner(&self) -> &N {
        &self.inner
    }
    /// The wrapped node, mutable.
    pub fn inner_mut(&mut self) -> &mut N {
        &mut self.inner
    }
    /// SYNCs handed over.
    pub fn syncs(&self) -> u64 {
        self.syncs
    }
    /// Times the clock was released to the bus clock (SYNC silent > timeout).
    pub fn releases(&self) -> u64 {
        self.releases
    }
    /// The plant time last handed to the node, ns.
    pub fn plant_ns(&self) -> u64 {
        self.plant_ns
    }
    /// A plant time of the node (its events' times) on the bus clock, ns:
    /// shifted by the last SYNC's bus time minus its plant time.
    pub fn bus_time_of(&self, plant_ns: u64) -> u64 {
        (plant_ns as i128 + self.bus_minus_plant_ns()).max(0) as u64
    }
    /// Bus time minus plant time at the last SYNC, ns (0 before the first).
    pub fn bus_minus_plant_ns(&self) -> i128 {
        match self.last_sync {
            Some((p, b)) => b as i128 - p as i128,
            None => 0,
        }
    }

    /// The plant time for bus time `t_ns` between SYNCs.
    fn plant_at(&mut self, t_ns: u64) -> u64 {
        let start = *self.start_ns.get_or_insert(t_ns);
        let t = match self.last_sync {
            None => start,
            Some((p, b)) => {
                let since = t_ns.saturating_sub(b);
                if since > self.timeout_ns {
                    if !self.released {
                        self.released = true;
                        self.releases += 1;
                    }
                    p + (self.period_ns - 1) + (since - self.timeout_ns)
                } else {
                    p + since.min(self.period_ns - 1)
                }
            }
        };
        self.plant_ns = self.plant_ns.max(t);
        self.plant_ns
    }

    fn is_sync(rx: &RxFrame) -> bool {
        let f = &rx.frame;
        !f.is_error() && !f.is_extended() && !f.is_remote() && f.id() == Sync::ID
    }
}

impl<N: BusNode> BusNode for SyncClocked<N> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn advance_to(&mut self, t_ns: u64, out: &mut Outbox) {
        let p = self.plant_at(t_ns);
        self.inner.advance_to(p, out);
    }

    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        let p = if Self::is_sync(rx) {
            let start = *self.start_ns.get_or_insert(rx.mono_ns);
            let p = match self.last_sync {
                None => start,
                // After a release the clock goes on from where it stood.
                Some((last, _)) => (last + self.period_ns).max(self.plant_ns),
            };
            self.last_sync = Some((p, rx.mono_ns));
            self.released = false;
            self.syncs += 1;
            self.plant_ns = self.plant_ns.max(p);
            p
        } else {
            self.plant_at(rx.mono_ns)
        };
        self.inner.advance_to(p, out);
        self.inner.on_frame(&RxFrame { mono_ns: p, ..*rx }, out);
    }

    fn max_step_ns(&self) -> u64 {
        self.inner.max_step_ns()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use drivers::frame::{CanFrame, TimestampSource};

    /// Records the times it is handed.
    struct Probe {
        advances: Vec<u64>,
        frames: Vec<(u32, u64)>,
    }
    impl BusNode for Probe {
        fn name(&self) -> &str {
            "probe"
        }
        fn advance_to(&mut self, t_ns: u64, _out: &mut Outbox) {
            self.advances.push(t_ns);
        }
        fn on_frame(&mut self, rx: &RxFrame, _out: &mut Outbox) {
            self.frames.push((rx.frame.id(), rx.mono_ns));
        }
    }

    fn rx(id: u32, t: u64) -> RxFrame {
        RxFrame {
            frame: CanFrame::new(id, &[1]).unwrap_or_else(|_| unreachable!()),
            mono_ns: t,
            wall_ns: t,
            source: TimestampSource::Host,
        }
    }

    fn probe() -> SyncClocked<Probe> {
        SyncClocked::new(
            Probe {
                advances: Vec::new(),
                frames: Vec::new(),
            },
            1_000_000,
            50_000_000,
        )
    }

    #[test]
    fn one_period_per_sync_whatever_the_arrival_times() {
        let mut n = probe();
        let mut out = Outbox::new();
        n.advance_to(5_000, &mut out); // start: plant clock stands here
        n.advance_to(3_000_000, &mut out); // no SYNC yet: still at rest
                                           // SYNCs late, early, bunched: plant times 5 µs + k ms.
        let arrivals = [7_000_000u64, 8_900_000, 8_950_000, 12_000_000];
        for (k, &t) in arrivals.iter().enumerate() {
            n.on_frame(&rx(0x080, t), &mut out);
            assert_eq!(
                n.inner().frames.last(),
                Some(&(0x080, 5_000 + k as u64 * 1_000_000))
            );
        }
        // A command 300 µs after the last SYNC: 300 µs into its period …
        n.on_frame(&rx(0x221, 12_300_000), &mut out);
        assert_eq!(n.inner().frames.last(), Some(&(0x221, 3_005_000 + 300_000)));
        // … one 1.3 ms after it: capped inside the period.
        n.on_frame(&rx(0x224, 13_300_000), &mut out);
        assert_eq!(n.inner().frames.last(), Some(&(0x224, 3_005_000 + 999_999)));
        assert_eq!(n.inner().advances[..2], [5_000, 5_000]);
        assert!(n.inner().advances.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!((n.syncs(), n.releases()), (4, 0));
        // Events of the node map back onto the bus clock by the last SYNC.
        assert_eq!(n.bus_time_of(3_005_000), 12_000_000);
    }

    #[test]
    fn silence_past_the_timeout_releases_the_clock_to_bus_time_then_relocks() {
        let mut n = probe();
        let mut out = Outbox::new();
        n.on_frame(&rx(0x080, 1_000_000), &mut out); // plant 1 ms
        n.advance_to(40_000_000, &mut out);
        assert_eq!(n.plant_ns(), 1_000_000 + 999_999);
        n.advance_to(51_000_000, &mut out); // 50 ms of silence: not yet
        assert_eq!(n.releases(), 0);
        n.advance_to(52_000_000, &mut out); // 51 ms: released, 1 ms on
        assert_eq!(n.releases(), 1);
        assert_eq!(n.plant_ns(), 1_000_000 + 999_999 + 1_000_000);
        n.advance_to(61_000_000, &mut out); // follows the bus clock
        assert_eq!(n.plant_ns(), 1_000_000 + 999_999 + 10_000_000);
        n.on_frame(&rx(0x080, 62_000_000), &mut out); // relocked, from where it stood
        assert_eq!(n.plant_ns(), 1_000_000 + 999_999 + 10_000_000);
        n.on_frame(&rx(0x080, 62_500_000), &mut out);
        assert_eq!(n.plant_ns(), 1_000_000 + 999_999 + 11_000_000);
        assert_eq!(n.releases(), 1);
    }

    #[test]
    fn remote_and_other_frames_do_not_advance_the_clock() {
        let mut n = probe();
        let mut out = Outbox::new();
        n.on_frame(&rx(0x080, 0), &mut out);
        let remote = RxFrame {
            frame: CanFrame::new_remote(0x080, 0).unwrap_or_else(|_| unreachable!()),
            mono_ns: 5_000_000,
            wall_ns: 5_000_000,
            source: TimestampSource::Host,
        };
        n.on_frame(&remote, &mut out);
        assert_eq!(n.syncs(), 1);
        assert_eq!(n.plant_ns(), 999_999);
    }
}
