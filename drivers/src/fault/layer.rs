//! [`FaultLayer`]: a [`CanBus`] wrapper that injects [`FaultSpec`]s.

use super::record::{
    ErrorFrameSummary, FaultAction, FaultRecord, FaultStats, EXTERNAL_FAULT_INDEX,
};
use super::spec::{Direction, FaultKind, FaultSpec, FaultSpecError, Side};
use crate::bus::{BusError, CanBus};
use crate::frame::{CanFrame, RxFrame, TimestampSource};
use crate::timing::{frame_duration_ns, BitTiming};
use crate::transport::sim::{SimBus, SimPort, BUS_OFF_RECOVERY_SEQUENCES, RECESSIVE_SEQUENCE_BITS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Frames each direction may hold at once (delay, reorder, duplicate copies);
/// a frame that finds the queue full passes unchanged and is counted in
/// [`FaultStats::overflow`] (and logged as [`FaultAction::Overflow`]).
pub const HELD_CAPACITY: usize = 256;
/// Records [`FaultLayer::drain_log`] can be behind by; more are counted in
/// [`FaultLayer::log_overflow`].
pub const LOG_CAPACITY: usize = 4096;
/// Most babble frames one layer call injects (never blocks the caller).
pub const BABBLE_MAX_PER_CALL: u32 = 16;
/// Shortest interval between two babble bursts while a layer call waits, ns.
pub const BABBLE_MIN_WAKE_NS: u64 = 100_000;
/// Distinct IDs per direction whose last frame `stale` remembers.
pub const STALE_ID_CAPACITY: usize = 64;
/// Most frames one `recv_until` pulls from the transport and consumes
/// (dropped, held) before it returns `Ok(None)`, when its deadline has passed.
pub const MAX_CONSUMED_POLLS: usize = 256;

/// Where a [`FaultLayer`] sits and how it maps the run's time axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultLayerConfig {
    /// The side whose port this is: faults with this `side` apply here.
    pub side: Side,
    /// Seed of every random choice (ChaCha8, one stream per fault and side).
    pub seed: u64,
    /// Bus-clock time ([`CanBus::now_ns`]) of t = 0 on the run's axis, ns.
    pub t0_ns: u64,
    /// The cycle period, ns (`delay:cycles=N` holds N periods; `reorder`
    /// releases a held frame after two periods (at least 2 ms) without a successor).
    pub period_ns: u64,
    /// The bus's bit rates: babble paces itself by them; an emulated bus-off
    /// without a duration lasts 128 × 11 bit times.
    pub timing: BitTiming,
    /// The other side has no layer of its own (emulators hosted inside the
    /// simulated bus): apply its frame faults here too, mirrored (its tx is
    /// this port's rx and the reverse); its `silent`, `restart` and `bus-off`
    /// suppress what this port receives (a `restart` then raises
    /// [`FaultLayer::take_restart_request`] here).
    pub mirror_peer: bool,
}

impl FaultLayerConfig {
    /// A layer on `side`, 500 kbit/s, not mirroring its peer.
    pub fn new(side: Side, seed: u64, t0_ns: u64, period_ns: u64) -> Self {
        FaultLayerConfig {
            side,
            seed,
            t0_ns,
            period_ns,
            timing: BitTiming::default(),
            mirror_peer: false,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Window {
    Before,
    In,
    After,
}

struct Active {
    kind: FaultKind,
    id: Option<u32>,
    tx: bool,
    rx: bool,
    mirrored: bool,
    /// Applies on this port at all (own side, or the peer's mirrored).
    mine: bool,
    start_ns: u64,
    end_ns: Option<u64>,
    p: f64,
    burst: Option<u32>,
    burst_once: bool,
    burst_used: bool,
    burst_left: u32,
    delay_ns: u64,
    len: Option<u8>,
    babble_frame: CanFrame,
    babble_ns_per_frame: u64,
    babble_sent: u64,
    delegated: bool,
    window: Window,
    rng: ChaCha8Rng,
    stats: FaultStats,
}

impl Active {
    fn active_at(&self, t: u64) -> bool {
        t >= self.start_ns && self.end_ns.is_none_or(|e| t < e)
    }
    fn hits(&self, id: u32, t: u64, tx: bool) -> bool {
        (if tx { self.tx } else { self.rx })
            && self.id.is_none_or(|f| f == id)
            && self.active_at(t)
            && !self.delegated
    }
    fn is_window_kind(&self) -> bool {
        matches!(
            self.kind,
            FaultKind::Silent | FaultKind::Restart | FaultKind::BusOff | FaultKind::Babble
        )
    }
}

#[derive(Clone, Copy)]
struct Held {
    rx: RxFrame,
    due_ns: u64,
    since_ns: u64,
    fault: usize,
    reorder: bool,
    swapped: bool,
    seq: u64,
}

enum Verdict {
    Pass { dup: bool },
    Consumed,
    Refused,
}

/// A [`CanBus`] wrapper that injects faults between a node and any transport.
///
/// Build it with the faults of a scenario or command line ([`FaultSpec`]) and
/// where it sits ([`FaultLayerConfig`]); only faults whose side is this
/// layer's side apply (and the peer's, mirrored, with `mirror_peer`). It is
/// deterministic under the seed for a given sequence of calls.
///
/// Real-time contract (as [`CanBus`]): `send`, `recv_until` and `sleep_until`
/// do not allocate (held frames, the stale table and the log are fixed
/// capacity, overflow is counted), log nothing, and `recv_until` never waits
/// past its deadline: held frames are released at their due time from inside
/// `send`, `recv_until` and `sleep_until`, which wait on the transport only up
/// to the earlier of the caller's deadline and the next due time. Nothing
/// happens between calls: a node that never calls its port for a while
/// releases held frames late (logged with the true hold time).
///
/// Kernel error frames received through the layer are passed on and logged as
/// [`FaultAction::KernelError`] (`fault_index` [`EXTERNAL_FAULT_INDEX`]).
pub struct FaultLayer<B: CanBus> {
    inner: B,
    /// The inner bus's description, made once: errors on the send path share it.
    name: crate::bus::BusName,
    cfg: FaultLayerConfig,
    faults: Vec<Active>,
    held_tx: Vec<Held>,
    held_rx: Vec<Held>,
    seq: u64,
    stale_tx: Vec<(u32, CanFrame)>,
    stale_rx: Vec<(u32, CanFrame)>,
    track_stale: bool,
    log: VecDeque<FaultRecord>,
    log_overflow: u64,
    restart_request: bool,
    inner_bus_off: bool,
}

fn side_salt(side: Side) -> u64 {
    match side {
        Side::Controller => 0,
        Side::Emulators => 0x9E37_79B9_7F4A_7C15,
    }
}

fn s_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl<B: CanBus> FaultLayer<B> {
    /// Wrap `inner` with `specs` (each checked with [`FaultSpec::validate`]).
    /// Every kind is emulated by the layer itself: `babble` sends its frames
    /// through `inner`, `bus-off` refuses sends with [`BusError::BusOff`] and
    /// suppresses receptions for the window (default 128 × 11 bit times).
    /// On the simulated bus use [`FaultLayer::on_sim`] to get arbitration and
    /// fault confinement from the bus instead.
    pub fn new(
        inner: B,
        specs: &[FaultSpec],
        cfg: FaultLayerConfig,
    ) -> Result<Self, FaultSpecError> {
        let mut faults = Vec::with_capacity(specs.len());
        for (i, spec) in specs.iter().enumerate() {
            spec.validate()?;
            let own = spec.side() == cfg.side;
            let mirrored = !own;
            // A stall acts on the sleep, never on a frame (and only on its own side).
            let stall_here = own && spec.kind == FaultKind::Stall;
            let (tx, rx) = if spec.kind == FaultKind::Stall {
                (false, false)
            } else if own {
                (spec.dir().tx(), spec.dir().rx())
            } else if cfg.mirror_peer {
                match spec.kind {
                    FaultKind::Silent | FaultKind::Restart | FaultKind::BusOff => (false, true),
                    FaultKind::Babble => (true, false),
                    _ => (spec.dir().mirrored().tx(), spec.dir().mirrored().rx()),
                }
            } else {
                (false, false)
            };
            let bad = |part: &str, reason: &str| FaultSpecError {
                input: spec.to_string(),
                part: part.to_string(),
                reason: reason.to_string(),
            };
            let start_ns = cfg.t0_ns.saturating_add(s_to_ns(spec.start_s));
            let bit_ns = cfg.timing.bit_time_ns().max(1);
            let window_ns = match (spec.kind, spec.window_s()) {
                (_, Some(d)) => Some(s_to_ns(d)),
                (FaultKind::BusOff, None) => {
                    Some(u64::from(BUS_OFF_RECOVERY_SEQUENCES) * RECESSIVE_SEQUENCE_BITS * bit_ns)
                }
                (_, None) => None,
            };
            let delay_ns = match (spec.cycles, spec.us) {
                (Some(c), _) => {
                    if cfg.period_ns == 0 {
                        return Err(bad(
                            "cycles",
                            "the layer has no cycle period (period_ns = 0)",
                        ));
                    }
                    u64::from(c).saturating_mul(cfg.period_ns)
                }
                (None, Some(us)) => us.saturating_mul(1000),
                _ => 0,
            };
            let babble_len = usize::from(spec.len.unwrap_or(8));
            let babble_id = spec.id.unwrap_or(0);
            let babble_frame = if spec.kind == FaultKind::Babble {
                let data = [0u8; crate::frame::MAX_DATA_LEN];
                CanFrame::new(babble_id, &data[..babble_len])
                    .map_err(|e| bad("babble", &e.to_string()))?
            } else {
                CanFrame::new(0, &[]).map_err(|e| bad("frame", &e.to_string()))?
            };
            let load = spec.load.unwrap_or(1.0);
            let babble_ns_per_frame =
                ((frame_duration_ns(&babble_frame, &cfg.timing) as f64) / load).round() as u64;
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ side_salt(cfg.side));
            rng.set_stream(i as u64);
            faults.push(Active {
                kind: spec.kind,
                id: if spec.kind == FaultKind::Babble {
                    None
                } else {
                    spec.id
                },
                tx,
                rx,
                mirrored,
                mine: tx || rx || stall_here,
                start_ns,
                end_ns: window_ns.map(|d| start_ns.saturating_add(d)),
                p: spec.probability(),
                burst: spec.burst,
                burst_once: spec.burst.is_some() && spec.p.is_none(),
                burst_used: false,
                burst_left: 0,
                delay_ns,
                len: spec.len,
                babble_frame,
                babble_ns_per_frame: babble_ns_per_frame.max(1),
                babble_sent: 0,
                delegated: !tx && !rx && !stall_here,
                window: Window::Before,
                rng,
                stats: FaultStats {
                    kind: spec.kind,
                    matched: 0,
                    injected: 0,
                    overflow: 0,
                },
            });
        }
        let track_stale = faults
            .iter()
            .any(|f| f.kind == FaultKind::Stale && !f.delegated);
        let stale_cap = if track_stale { STALE_ID_CAPACITY } else { 0 };
        Ok(FaultLayer {
            name: inner.describe().into(),
            inner,
            cfg,
            faults,
            held_tx: Vec::with_capacity(HELD_CAPACITY),
            held_rx: Vec::with_capacity(HELD_CAPACITY),
            seq: 0,
            stale_tx: Vec::with_capacity(stale_cap),
            stale_rx: Vec::with_capacity(stale_cap),
            track_stale,
            log: VecDeque::with_capacity(LOG_CAPACITY),
            log_overflow: 0,
            restart_request: false,
            inner_bus_off: false,
        })
    }

    /// The wrapped transport.
    pub fn inner(&self) -> &B {
        &self.inner
    }
    /// The wrapped transport, mutable (bypassing the faults).
    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }
    /// Unwrap (held frames are lost).
    pub fn into_inner(self) -> B {
        self.inner
    }
    /// The configuration.
    pub fn config(&self) -> &FaultLayerConfig {
        &self.cfg
    }

    /// Move the run's t = 0 to `t0_ns` (bus clock), later than the one the
    /// layer was built with: the host's start-up outlasted its margin and the
    /// first cycle's deadline moved (bench runner). Every fault window not yet
    /// begun moves with it, so `@START_S` stays START_S after the first cycle's
    /// deadline (before, a start-up of seconds on a starved guest left a
    /// `drop@1+1` window entirely before the first cycle: nothing injected).
    /// A fault that already acted (injected, or its window began) stays where
    /// it is, and an earlier `t0_ns` changes nothing.
    pub fn move_t0(&mut self, t0_ns: u64) {
        let Some(shift) = t0_ns.checked_sub(self.cfg.t0_ns) else {
            return;
        };
        for f in self
            .faults
            .iter_mut()
            .filter(|f| f.window == Window::Before && f.stats.injected == 0)
        {
            f.start_ns = f.start_ns.saturating_add(shift);
            f.end_ns = f.end_ns.map(|e| e.saturating_add(shift));
        }
        self.cfg.t0_ns = t0_ns;
    }

    /// Hand every record since the last call to `f`, oldest first. Records are
    /// kept in a ring of [`LOG_CAPACITY`]; older ones are lost when it is full
    /// and counted in [`FaultLayer::log_overflow`]. Call it from the thread
    /// that owns the layer (the cycle, once per cycle: no allocation).
    pub fn drain_log(&mut self, mut f: impl FnMut(FaultRecord)) {
        while let Some(r) = self.log.pop_front() {
            f(r);
        }
    }

    /// Records lost because the log was full.
    pub fn log_overflow(&self) -> u64 {
        self.log_overflow
    }

    /// Counters of each fault, in the order of the specs.
    pub fn stats(&self) -> impl Iterator<Item = FaultStats> + '_ {
        self.faults.iter().map(|f| f.stats)
    }

    /// Counters of fault `index`.
    pub fn fault_stats(&self, index: usize) -> Option<FaultStats> {
        self.faults.get(index).map(|f| f.stats)
    }

    /// Frames held now (sent, received).
    pub fn held(&self) -> (usize, usize) {
        (self.held_tx.len(), self.held_rx.len())
    }

    /// `true` once after a `restart` fault's down time ended: the host
    /// (the emulator loop, or the bench for emulators hosted in the
    /// simulated bus with `mirror_peer`) should now drop the node and create
    /// it afresh (new state, counters from zero), as a power cycle would.
    /// Polled, not signalled: call it once per cycle or loop iteration.
    pub fn take_restart_request(&mut self) -> bool {
        std::mem::take(&mut self.restart_request)
    }

    fn push_log(&mut self, r: FaultRecord) {
        if self.log.len() >= LOG_CAPACITY {
            self.log.pop_front();
            self.log_overflow += 1;
        }
        self.log.push_back(r);
    }

    fn record(&mut self, t_ns: u64, i: usize, action: FaultAction, id: u32, dir: Direction) {
        let kind = self.faults.get(i).map_or(FaultKind::BusOff, |f| f.kind);
        self.push_log(FaultRecord {
            t_ns,
            fault_index: i,
            kind,
            action,
            id,
            dir,
        });
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    /// Window edges, restart requests, babble and due held frames at `now`.
    fn tick(&mut self, now: u64) {
        for i in 0..self.faults.len() {
            let f = &self.faults[i];
            if !f.mine || !f.is_window_kind() {
                continue;
            }
            if f.window == Window::Before && now >= f.start_ns {
                let t = f.start_ns;
                self.faults[i].window = Window::In;
                self.record(t, i, FaultAction::WindowBegin, 0, Direction::Both);
            }
            let f = &self.faults[i];
            if f.window == Window::In {
                if let Some(end) = f.end_ns.filter(|&e| now >= e) {
                    self.faults[i].window = Window::After;
                    if self.faults[i].kind == FaultKind::Babble && !self.faults[i].delegated {
                        self.babble(i, end);
                    }
                    self.record(end, i, FaultAction::WindowEnd, 0, Direction::Both);
                    if self.faults[i].kind == FaultKind::Restart {
                        self.restart_request = true;
                        self.record(end, i, FaultAction::RestartRequested, 0, Direction::Both);
                    }
                }
            }
            if self.faults[i].kind == FaultKind::Babble
                && !self.faults[i].delegated
                && self.faults[i].window == Window::In
            {
                self.babble(i, now);
            }
        }
        self.release_tx(now);
    }

    /// How late a sleep to `deadline` returns: the longest `stall` that is
    /// active at the deadline and draws a hit (one draw per fault and sleep).
    fn stall(&mut self, deadline: u64) -> u64 {
        let mut late = 0;
        for i in 0..self.faults.len() {
            let f = &mut self.faults[i];
            if f.kind != FaultKind::Stall || !f.mine || f.delegated || !f.active_at(deadline) {
                continue;
            }
            f.stats.matched += 1;
            if f.rng.gen::<f64>() < f.p {
                f.stats.injected += 1;
                let d = f.delay_ns;
                late = late.max(d);
                self.record(
                    deadline,
                    i,
                    FaultAction::Stalled { late_ns: d },
                    0,
                    Direction::Both,
                );
            }
        }
        late
    }

    /// Babble frames due by `now`, at most [`BABBLE_MAX_PER_CALL`].
    fn babble(&mut self, i: usize, now: u64) {
        let f = &self.faults[i];
        let until = f.end_ns.map_or(now, |e| now.min(e.saturating_sub(1)));
        if until < f.start_ns {
            return;
        }
        let due_total = (until - f.start_ns) / f.babble_ns_per_frame + 1;
        let want = due_total.saturating_sub(f.babble_sent);
        let n = want.min(u64::from(BABBLE_MAX_PER_CALL)) as u32;
        if n == 0 {
            return;
        }
        let frame = f.babble_frame;
        let (mut sent, mut refused) = (0u32, 0u32);
        for _ in 0..n {
            match self.inner.send(&frame) {
                Ok(()) => sent += 1,
                Err(_) => {
                    refused += 1;
                    break;
                }
            }
        }
        let f = &mut self.faults[i];
        // Refused frames are not owed later: the flood goes on at its rate.
        f.babble_sent += u64::from(sent + refused);
        if want > u64::from(n) {
            // Behind by more than one call's worth: do not owe the backlog.
            f.babble_sent = due_total;
        }
        f.stats.matched += u64::from(n);
        f.stats.injected += u64::from(sent);
        self.record(
            now,
            i,
            FaultAction::Babbled {
                frames: sent,
                refused,
            },
            frame.id(),
            Direction::Tx,
        );
    }

    /// Send every held frame due by `now`, in due order.
    fn release_tx(&mut self, now: u64) {
        while let Some(k) = pop_due(&self.held_tx, now) {
            let h = self.held_tx.swap_remove(k);
            let held_ns = now.saturating_sub(h.since_ns);
            let action = if h.reorder {
                FaultAction::Reordered { swapped: h.swapped }
            } else {
                FaultAction::Released { held_ns }
            };
            let ok = self.inner.send(&h.rx.frame).is_ok();
            self.record(now, h.fault, action, h.rx.frame.id(), Direction::Tx);
            if ok {
                self.note_stale(h.rx.frame, true);
            } else {
                self.record(
                    now,
                    h.fault,
                    FaultAction::Dropped,
                    h.rx.frame.id(),
                    Direction::Tx,
                );
            }
        }
    }

    fn pop_rx(&mut self, now: u64) -> Option<RxFrame> {
        let k = pop_due(&self.held_rx, now)?;
        let h = self.held_rx.swap_remove(k);
        let action = if h.reorder {
            FaultAction::Reordered { swapped: h.swapped }
        } else {
            FaultAction::Released {
                held_ns: now.saturating_sub(h.since_ns),
            }
        };
        if h.fault != EXTERNAL_FAULT_INDEX {
            self.record(now, h.fault, action, h.rx.frame.id(), Direction::Rx);
        }
        let mut rx = h.rx;
        if h.reorder {
            // Delivered after its successor: stamp it no earlier than now.
            let shift = now.saturating_sub(rx.mono_ns);
            rx.mono_ns += shift;
            rx.wall_ns += shift;
        }
        self.note_stale(rx.frame, false);
        Some(rx)
    }

    fn next_wake(&self, now: u64) -> u64 {
        let mut t = u64::MAX;
        for h in self.held_tx.iter().chain(self.held_rx.iter()) {
            t = t.min(h.due_ns);
        }
        for f in &self.faults {
            if f.kind == FaultKind::Babble && !f.delegated {
                if f.window == Window::In || (f.window == Window::Before) {
                    let next = f
                        .start_ns
                        .saturating_add(f.babble_sent.saturating_mul(f.babble_ns_per_frame));
                    let next = next
                        .max(now.saturating_add(BABBLE_MIN_WAKE_NS))
                        .max(f.start_ns);
                    t = t.min(next);
                }
            } else if f.mine && f.kind == FaultKind::Restart && f.window != Window::After {
                // Raise the restart request on time even while waiting.
                if let Some(e) = f.end_ns {
                    t = t.min(if f.window == Window::Before {
                        f.start_ns
                    } else {
                        e
                    });
                }
            }
        }
        t.max(now)
    }

    fn note_stale(&mut self, frame: CanFrame, tx: bool) {
        if !self.track_stale {
            return;
        }
        let table = if tx {
            &mut self.stale_tx
        } else {
            &mut self.stale_rx
        };
        if let Some(e) = table.iter_mut().find(|e| e.0 == frame.id()) {
            e.1 = frame;
        } else if table.len() < STALE_ID_CAPACITY {
            table.push((frame.id(), frame));
        }
    }

    fn hold(
        &mut self,
        tx: bool,
        rx: RxFrame,
        due_ns: u64,
        now: u64,
        i: usize,
        reorder: bool,
    ) -> bool {
        let seq = self.next_seq();
        let q = if tx {
            &mut self.held_tx
        } else {
            &mut self.held_rx
        };
        if q.len() >= HELD_CAPACITY {
            self.faults[i].stats.overflow += 1;
            self.record(now, i, FaultAction::Overflow, rx.frame.id(), dir_of(tx));
            return false;
        }
        q.push(Held {
            rx,
            due_ns,
            since_ns: now,
            fault: i,
            reorder,
            swapped: false,
            seq,
        });
        true
    }

    /// Run the faults over one frame (sent if `tx`, else received) at `now`.
    fn apply(&mut self, rx: &mut RxFrame, now: u64, tx: bool) -> Verdict {
        let mut dup = false;
        let dir = dir_of(tx);
        for i in 0..self.faults.len() {
            let id = rx.frame.id();
            if !self.faults[i].hits(id, now, tx) {
                continue;
            }
            let f = &mut self.faults[i];
            f.stats.matched += 1;
            let p = f.p;
            match f.kind {
                FaultKind::Drop => {
                    let drop = match f.burst {
                        Some(n) => {
                            if f.burst_left > 0 {
                                f.burst_left -= 1;
                                true
                            } else if f.burst_once {
                                if f.burst_used {
                                    false
                                } else {
                                    f.burst_used = true;
                                    f.burst_left = n - 1;
                                    true
                                }
                            } else if f.rng.gen::<f64>() < p {
                                f.burst_left = n - 1;
                                true
                            } else {
                                false
                            }
                        }
                        None => f.rng.gen::<f64>() < p,
                    };
                    if drop {
                        f.stats.injected += 1;
                        self.record(now, i, FaultAction::Dropped, id, dir);
                        return Verdict::Consumed;
                    }
                }
                FaultKind::Delay => {
                    let d = f.delay_ns;
                    let due = now.saturating_add(d);
                    let mut held = *rx;
                    if !tx {
                        held.mono_ns = rx.mono_ns.saturating_add(d);
                        held.wall_ns = rx.wall_ns.saturating_add(d);
                    }
                    if self.hold(tx, held, due, now, i, false) {
                        self.faults[i].stats.injected += 1;
                        self.record(now, i, FaultAction::Delayed { delay_ns: d }, id, dir);
                        return Verdict::Consumed;
                    }
                }
                FaultKind::Duplicate => {
                    if f.rng.gen::<f64>() < p {
                        f.stats.injected += 1;
                        dup = true;
                        self.record(now, i, FaultAction::Duplicated, id, dir);
                    }
                }
                FaultKind::Reorder => {
                    let q = if tx {
                        &mut self.held_tx
                    } else {
                        &mut self.held_rx
                    };
                    if let Some(h) = q
                        .iter_mut()
                        .find(|h| h.fault == i && h.reorder && !h.swapped)
                    {
                        // This frame goes first; the held one right after it.
                        h.swapped = true;
                        h.due_ns = now;
                    } else if f.rng.gen::<f64>() < p {
                        let timeout = now.saturating_add(2 * self.cfg.period_ns.max(1_000_000));
                        if self.hold(tx, *rx, timeout, now, i, true) {
                            self.faults[i].stats.injected += 1;
                            self.record(now, i, FaultAction::ReorderHeld, id, dir);
                            return Verdict::Consumed;
                        }
                    }
                }
                FaultKind::Corrupt => {
                    let nbits = rx.frame.data().len() * 8;
                    if nbits > 0 && f.rng.gen::<f64>() < p {
                        let k = f.rng.gen_range(0..nbits);
                        let (byte, bit) = (k / 8, k % 8);
                        rx.frame.data_mut()[byte] ^= 1 << bit;
                        f.stats.injected += 1;
                        let a = FaultAction::Corrupted {
                            byte: byte as u8,
                            bit: bit as u8,
                        };
                        self.record(now, i, a, id, dir);
                    }
                }
                FaultKind::WrongDlc => {
                    if f.rng.gen::<f64>() < p {
                        let from = rx.frame.len();
                        let to = match f.len {
                            Some(l) => usize::from(l),
                            None if from > 0 => from - 1,
                            None => 1,
                        };
                        rx.frame.set_len(to);
                        let to = rx.frame.len();
                        if to != from {
                            f.stats.injected += 1;
                            let a = FaultAction::DlcChanged {
                                from: from as u8,
                                to: to as u8,
                            };
                            self.record(now, i, a, id, dir);
                        }
                    }
                }
                FaultKind::Stale => {
                    if f.rng.gen::<f64>() < p {
                        let table = if tx { &self.stale_tx } else { &self.stale_rx };
                        if let Some(prev) = table.iter().find(|e| e.0 == id).map(|e| e.1) {
                            rx.frame = prev;
                            self.faults[i].stats.injected += 1;
                            self.record(now, i, FaultAction::StaleRepeated, id, dir);
                        }
                    }
                }
                FaultKind::Silent | FaultKind::Restart => {
                    f.stats.injected += 1;
                    self.record(now, i, FaultAction::Suppressed, id, dir);
                    return Verdict::Consumed;
                }
                FaultKind::BusOff => {
                    f.stats.injected += 1;
                    if tx {
                        return Verdict::Refused;
                    }
                    self.record(now, i, FaultAction::Suppressed, id, dir);
                    return Verdict::Consumed;
                }
                FaultKind::Babble | FaultKind::Stall => {}
            }
        }
        Verdict::Pass { dup }
    }

    fn handle_rx(&mut self, mut rx: RxFrame) -> Option<RxFrame> {
        if rx.frame.is_error() {
            if let Some(s) = ErrorFrameSummary::of(&rx.frame) {
                self.record(
                    rx.mono_ns,
                    EXTERNAL_FAULT_INDEX,
                    s.action(),
                    s.class,
                    Direction::Rx,
                );
            }
            return Some(rx);
        }
        let now = rx.mono_ns;
        match self.apply(&mut rx, now, false) {
            Verdict::Pass { dup } => {
                if dup {
                    // The copy comes out of the next call, with the same stamps.
                    if !self.hold(false, rx, 0, now, self.dup_index(), false) {
                        // Overflow already counted and logged.
                    }
                }
                self.note_stale(rx.frame, false);
                Some(rx)
            }
            Verdict::Consumed | Verdict::Refused => None,
        }
    }

    fn dup_index(&self) -> usize {
        self.faults
            .iter()
            .position(|f| f.kind == FaultKind::Duplicate)
            .unwrap_or(EXTERNAL_FAULT_INDEX)
    }

    fn send_inner(&mut self, frame: &CanFrame, now: u64) -> Result<(), BusError> {
        match self.inner.send(frame) {
            Ok(()) => {
                if self.inner_bus_off {
                    self.inner_bus_off = false;
                    let i = self.bus_off_index();
                    self.record(
                        now,
                        i,
                        FaultAction::BusOffRecovered,
                        frame.id(),
                        Direction::Tx,
                    );
                }
                Ok(())
            }
            Err(e) => {
                if matches!(e, BusError::BusOff { .. }) && !self.inner_bus_off {
                    self.inner_bus_off = true;
                    let i = self.bus_off_index();
                    self.record(
                        now,
                        i,
                        FaultAction::BusOffRefused,
                        frame.id(),
                        Direction::Tx,
                    );
                }
                Err(e)
            }
        }
    }

    fn bus_off_index(&self) -> usize {
        self.faults
            .iter()
            .position(|f| f.kind == FaultKind::BusOff)
            .unwrap_or(EXTERNAL_FAULT_INDEX)
    }
}

fn dir_of(tx: bool) -> Direction {
    if tx {
        Direction::Tx
    } else {
        Direction::Rx
    }
}

/// Index of the held frame due first by `now` (ties: held first).
fn pop_due(q: &[Held], now: u64) -> Option<usize> {
    q.iter()
        .enumerate()
        .filter(|(_, h)| h.due_ns <= now)
        .min_by_key(|(_, h)| (h.due_ns, h.seq))
        .map(|(k, _)| k)
}

impl FaultLayer<SimPort> {
    /// Wrap a simulated-bus port, letting the bus itself do what a real bus
    /// would: `babble` becomes a babbler node on the bus
    /// ([`SimBus::attach_babbler`], so arbitration starves every lower
    /// priority ID), and `bus-off` forces transmit errors on this port
    /// ([`SimPort::force_tx_errors`]: TEC/REC, error-passive, bus-off,
    /// recovery after 128 × 11 recessive bits). With `mirror_peer`, the
    /// peer's `bus-off` forces transmit errors on every node hosted by the
    /// bus. Each babble or bus-off fault is attached once, by the layer whose
    /// side it names (or the mirroring one). All other kinds act as in
    /// [`FaultLayer::new`].
    pub fn on_sim(
        port: SimPort,
        bus: &SimBus,
        specs: &[FaultSpec],
        cfg: FaultLayerConfig,
    ) -> Result<Self, FaultSpecError> {
        let mut layer = FaultLayer::new(port, specs, cfg)?;
        let hosted = bus.node_names().len();
        for f in layer.faults.iter_mut() {
            if !f.mine {
                continue;
            }
            match f.kind {
                FaultKind::Babble => {
                    let load = (frame_duration_ns(&f.babble_frame, &cfg.timing) as f64)
                        / f.babble_ns_per_frame as f64;
                    bus.attach_babbler(
                        f.babble_frame,
                        f.start_ns,
                        f.end_ns.map(|e| e - f.start_ns),
                        load,
                    );
                    f.delegated = true;
                }
                FaultKind::BusOff => {
                    if f.mirrored {
                        for n in 0..hosted {
                            bus.force_node_tx_errors(n, f.start_ns);
                        }
                    } else {
                        layer.inner.force_tx_errors(f.start_ns);
                    }
                    // Forced until bus-off; recovery is the bus's.
                    f.end_ns = None;
                    f.delegated = true;
                }
                _ => {}
            }
        }
        Ok(layer)
    }
}

impl<B: CanBus> CanBus for FaultLayer<B> {
    /// Apply the tx faults and send (or hold, drop, duplicate). Frames a fault
    /// swallows (drop, silent, restart) report `Ok(())`, as the node's
    /// controller would; an emulated bus-off reports [`BusError::BusOff`].
    /// Held frames due by now and babble go out first.
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let now = self.inner.now_ns();
        self.tick(now);
        if frame.is_error() {
            return self.inner.send(frame);
        }
        let mut rx = RxFrame {
            frame: *frame,
            mono_ns: now,
            wall_ns: 0,
            source: TimestampSource::Host,
        };
        match self.apply(&mut rx, now, true) {
            Verdict::Consumed => Ok(()),
            Verdict::Refused => Err(BusError::BusOff {
                bus: self.name.clone(),
            }),
            Verdict::Pass { dup } => {
                self.send_inner(&rx.frame, now)?;
                self.note_stale(rx.frame, true);
                if dup {
                    self.send_inner(&rx.frame, now)?;
                }
                // A reorder partner released by this frame goes right after it.
                self.release_tx(now);
                Ok(())
            }
        }
    }

    /// The next frame after the rx faults, or `Ok(None)` at the deadline.
    /// Waits on the transport only until the earlier of the deadline and the
    /// next held frame's due time (or babble burst), so it never returns
    /// after its deadline because of held frames.
    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, BusError> {
        let mut consumed = 0usize;
        loop {
            let now = self.inner.now_ns();
            self.tick(now);
            if let Some(rx) = self.pop_rx(now) {
                return Ok(Some(rx));
            }
            let wake = self.next_wake(now).min(deadline_mono_ns);
            if let Some(rx) = self.inner.recv_until(wake)? {
                if let Some(out) = self.handle_rx(rx) {
                    return Ok(Some(out));
                }
                consumed += 1;
            }
            let now = self.inner.now_ns();
            if now >= deadline_mono_ns {
                if consumed < MAX_CONSUMED_POLLS && wake >= deadline_mono_ns {
                    // Past the deadline: keep polling what is already queued.
                    if let Some(rx) = self.inner.recv_until(deadline_mono_ns)? {
                        if let Some(out) = self.handle_rx(rx) {
                            return Ok(Some(out));
                        }
                        consumed += 1;
                        continue;
                    }
                }
                self.tick(now);
                return Ok(self.pop_rx(now));
            }
        }
    }

    fn now_ns(&self) -> u64 {
        self.inner.now_ns()
    }

    fn wall_ns(&self) -> u64 {
        self.inner.wall_ns()
    }

    /// Sleep until the deadline, waking to release held frames and babble on
    /// time; a `stall` fault active at the deadline makes it return late.
    fn sleep_until(&mut self, deadline_mono_ns: u64) {
        let deadline_mono_ns = deadline_mono_ns.saturating_add(self.stall(deadline_mono_ns));
        loop {
            let now = self.inner.now_ns();
            self.tick(now);
            if now >= deadline_mono_ns {
                return;
            }
            let mut wake = deadline_mono_ns;
            for h in &self.held_tx {
                wake = wake.min(h.due_ns);
            }
            wake = wake.min(self.next_wake(now));
            self.inner
                .sleep_until(wake.max(now.saturating_add(1)).min(deadline_mono_ns));
        }
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }
}
