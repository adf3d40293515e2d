//! The simulated CAN bus: one wire shared by ports and hosted devices.
//!
//! # Model
//! - Each [`SimPort`] and each attached [`BusNode`] has a bounded transmit
//!   queue. Whenever the wire is idle, the pending frame with the highest
//!   priority over *all* queues wins arbitration (lowest arbitration field, as
//!   the bits would decide it: 11-bit base ID first, then a standard data frame
//!   before a standard remote frame before any extended frame with the same
//!   base ID, then the 18-bit extension, data before remote). This models
//!   controllers with priority-ordered transmit mailboxes; frames with equal
//!   arbitration fields go in the order they were queued.
//! - The winner occupies the wire for [`frame_duration_ns`] (classic frames:
//!   [`crate::timing::exact_bits`], so the real stuff bits of the payload count;
//!   the interframe space is included, so frames follow back to back). At its
//!   end it is delivered to every *other* port and attached node, with
//!   `mono_ns` = end of transmission and `source` = [`TimestampSource::Virtual`].
//! - Faults ([`SimFault`]) act at the end of transmission, in the order they
//!   are listed, deterministically under [`SimBusConfig::seed`]: a dropped frame
//!   still occupied the wire but reaches nobody; a corrupted frame has one
//!   payload bit flipped *after* the CAN CRC check (only an end-to-end CRC can
//!   catch it); a delayed frame reaches everybody `delay_ns` later. Every
//!   injection is logged ([`SimBus::fault_log`]).
//! - Babblers ([`SimBus::attach_babbler`]) are nodes that want the wire with
//!   one frame again as soon as their last copy ended: arbitration then starves
//!   every lower-priority ID. Fault confinement follows ISO 11898-1 per port
//!   and hosted node ([`ErrorCounters`]): [`SimPort::force_tx_errors`] makes a
//!   node's attempts fail until it goes bus-off, and it recovers after 128 × 11
//!   recessive bits. The general fault layer ([`crate::fault`]) uses both.
//!
//! # Clocks
//! - [`SimClock::Virtual`]: time starts at 0 and moves only when a port waits
//!   ([`CanBus::recv_until`], [`CanBus::sleep_until`]) or [`SimBus::run_until`]
//!   is called; the bus then jumps from event to event (end of transmission,
//!   delayed delivery, a hosted node's next `advance_to`), as fast as the CPU
//!   allows and reproducibly. Meant for one driving thread (the bench's runner
//!   or a test) with the devices attached to the bus. `wall_ns` is
//!   [`VIRTUAL_EPOCH_WALL_NS`] + virtual time.
//! - [`SimClock::WallClock`]: bus time is CLOCK_MONOTONIC; several threads may
//!   each own a port. Every call brings the bus up to the present; a waiting
//!   `recv_until`/`sleep_until` sleeps on a condition variable until the
//!   deadline or the next event on the wire, and senders wake it. Attached
//!   nodes then run on whichever thread advances the bus: for paced device
//!   emulation, host the emulators on their own thread with a port instead.
//!
//! # Cost
//! The simulated bus is the wire, not a node's own state: every port call locks
//! one mutex (uncontended in virtual mode). Sends, deliveries and
//! arbitration do not allocate: queues, the delayed-delivery list and the fault
//! log are allocated when the bus and its ports are created and are bounded
//! (overflows are counted in [`SimStats`]).

use crate::bus::{BusError, BusName, CanBus};
use crate::clock;
use crate::frame::{CanFrame, RxFrame, TimestampSource, MAX_STANDARD_ID};
use crate::node::{BusNode, Outbox};
use crate::timing::{exact_bits, frame_duration_ns, BitTiming, TimingError};
use parking_lot::{Condvar, Mutex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;
use thiserror::Error;

/// Wall time of virtual time 0 in [`SimClock::Virtual`] mode: 2024-01-01T00:00:00Z,
/// ns since the Unix epoch.
pub const VIRTUAL_EPOCH_WALL_NS: u64 = 1_704_067_200_000_000_000;

/// Frames each port's receive queue holds; more are counted in
/// [`SimStats::rx_overflow`] and lost (as a full socket buffer would).
pub const SIM_RX_QUEUE_LEN: usize = 1024;

/// Frames delayed by [`SimFaultKind::Delay`] that may be in flight at once;
/// more are counted in [`SimStats::delayed_overflow`] and lost.
pub const SIM_DELAYED_CAPACITY: usize = 4096;

/// Records the fault log holds between two [`SimBus::fault_log`] calls; more
/// are counted in [`SimStats::fault_log_overflow`].
pub const SIM_FAULT_LOG_CAPACITY: usize = 16_384;

/// Shortest interval between two `advance_to` calls of an attached node, ns: a
/// node's [`BusNode::max_step_ns`] below this is raised to it.
pub const SIM_MIN_NODE_STEP_NS: u64 = 1_000;

/// Longest single condition-variable wait in wall-clock mode, ns (waits are
/// re-armed, so far deadlines work; this only bounds each sleep).
const MAX_WAIT_NS: u64 = 1_000_000_000;

/// Which clock drives the simulated bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SimClock {
    /// Deterministic virtual time (ns from 0), advanced event by event as fast
    /// as the CPU allows.
    #[default]
    Virtual,
    /// Bus time is CLOCK_MONOTONIC; waits really wait (paced, several threads).
    WallClock,
}

/// What a fault does to a matching frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimFaultKind {
    /// Lose the frame for every receiver with this probability (0..=1). It still
    /// occupied the wire.
    Drop {
        /// Probability per matching frame, 0..=1.
        probability: f64,
    },
    /// Deliver the frame `delay_ns` after its end of transmission (as a slow
    /// gateway would); the wire is free at the normal time.
    Delay {
        /// Extra delivery delay, ns.
        delay_ns: u64,
    },
    /// With this probability, flip one uniformly chosen payload bit after the
    /// CAN CRC check (frames without payload are left alone).
    Corrupt {
        /// Probability per matching frame, 0..=1.
        probability: f64,
    },
}

/// A fault injected on frames matching an ID and a time window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimFault {
    /// What the fault does.
    pub kind: SimFaultKind,
    /// Only frames with this CAN ID (`None`: every frame).
    pub id_filter: Option<u32>,
    /// Active from this bus time on (end of transmission ≥ `start_ns`), ns.
    pub start_ns: u64,
    /// Active for this long after `start_ns`, ns (`None`: forever).
    pub duration_ns: Option<u64>,
}

impl SimFault {
    /// A fault on every frame, from time 0, forever.
    pub fn always(kind: SimFaultKind) -> Self {
        SimFault {
            kind,
            id_filter: None,
            start_ns: 0,
            duration_ns: None,
        }
    }

    fn matches(&self, id: u32, t_ns: u64) -> bool {
        if let Some(f) = self.id_filter {
            if f != id {
                return false;
            }
        }
        if t_ns < self.start_ns {
            return false;
        }
        match self.duration_ns {
            Some(d) => t_ns - self.start_ns < d,
            None => true,
        }
    }
}

/// Configuration of a [`SimBus`].
#[derive(Clone, Debug, PartialEq)]
pub struct SimBusConfig {
    /// Bit rates of the wire.
    pub timing: BitTiming,
    /// Virtual or wall-clock time.
    pub clock: SimClock,
    /// Seed of the fault injector's random numbers (ChaCha8).
    pub seed: u64,
    /// Faults, applied in this order to each frame at its end of transmission.
    pub faults: Vec<SimFault>,
    /// Frames each port's (and each attached node's) transmit queue holds.
    pub tx_queue_len: usize,
}

impl Default for SimBusConfig {
    /// 500 kbit/s classic CAN, virtual time, seed 0, no faults, 64-frame queues.
    fn default() -> Self {
        SimBusConfig {
            timing: BitTiming::default(),
            clock: SimClock::Virtual,
            seed: 0,
            faults: Vec::new(),
            tx_queue_len: 64,
        }
    }
}

/// Why a [`SimBusConfig`] cannot be used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimConfigError {
    /// A zero bit rate.
    #[error("simulated bus: {0}")]
    Timing(#[from] TimingError),
    /// `tx_queue_len` of zero: nothing could ever be sent.
    #[error("simulated bus: tx_queue_len must be at least 1")]
    ZeroTxQueue,
    /// A probability outside 0..=1 (or NaN).
    #[error("simulated bus: fault #{index} has probability {probability}, which is not in 0..=1")]
    BadProbability {
        /// Position of the fault in [`SimBusConfig::faults`].
        index: usize,
        /// The offending value.
        probability: f64,
    },
}

impl SimBusConfig {
    /// Check rates, queue length and fault probabilities.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        self.timing.validate()?;
        if self.tx_queue_len == 0 {
            return Err(SimConfigError::ZeroTxQueue);
        }
        for (index, f) in self.faults.iter().enumerate() {
            if let SimFaultKind::Drop { probability } | SimFaultKind::Corrupt { probability } =
                f.kind
            {
                if !(0.0..=1.0).contains(&probability) {
                    return Err(SimConfigError::BadProbability { index, probability });
                }
            }
        }
        Ok(())
    }
}

/// What an injected fault did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultAction {
    /// The frame reached nobody.
    Dropped,
    /// The frame was delivered `delay_ns` late.
    Delayed {
        /// Extra delay, ns.
        delay_ns: u64,
    },
    /// Payload bit `bit` (0 = least significant) of byte `byte` was flipped.
    Corrupted {
        /// Byte index in the payload.
        byte: u8,
        /// Bit index in that byte, 0 = LSB.
        bit: u8,
    },
}

/// One fault injection, for the record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultRecord {
    /// Bus time of the end of transmission of the frame hit, ns.
    pub time_ns: u64,
    /// Position of the fault in [`SimBusConfig::faults`].
    pub fault_index: usize,
    /// What it did.
    pub action: FaultAction,
    /// The frame's CAN ID.
    pub id: u32,
    /// Whether that ID is extended (29-bit).
    pub extended: bool,
}

/// Frames transmitted with one ID.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IdCount {
    /// CAN ID.
    pub id: u32,
    /// Extended (29-bit) ID?
    pub extended: bool,
    /// Completed transmissions.
    pub frames: u64,
}

/// Counters of a [`SimBus`] since creation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimStats {
    /// Bus time when the stats were taken, ns.
    pub now_ns: u64,
    /// Completed transmissions (dropped ones included: they used the wire).
    pub frames_transmitted: u64,
    /// Transmissions that reached their receivers (delayed ones once delivered).
    pub frames_delivered: u64,
    /// Receptions: (frame, receiving port or node) pairs.
    pub rx_deliveries: u64,
    /// Frames lost by a [`SimFaultKind::Drop`].
    pub dropped_by_fault: u64,
    /// Frames delayed by a [`SimFaultKind::Delay`].
    pub delayed_by_fault: u64,
    /// Frames corrupted by a [`SimFaultKind::Corrupt`].
    pub corrupted_by_fault: u64,
    /// Time the wire was busy, ns.
    pub busy_ns: u64,
    /// Bits sent, interframe spaces included.
    pub bits: u64,
    /// `send` calls refused with [`BusError::TxQueueFull`].
    pub tx_queue_full: u64,
    /// Frames an attached node emitted that found its queue or outbox full.
    pub node_tx_dropped: u64,
    /// Frames lost because a port's receive queue was full.
    pub rx_overflow: u64,
    /// Delayed frames lost because too many were in flight.
    pub delayed_overflow: u64,
    /// Fault records not kept because the log was full.
    pub fault_log_overflow: u64,
    /// Error frames attached nodes tried to send (ignored).
    pub node_error_frames: u64,
    /// Extended IDs not counted in `per_id` (more than 256 distinct ones).
    pub untracked_ids: u64,
    /// Transmission attempts destroyed by a forced transmit error
    /// ([`SimPort::force_tx_errors`]); each was followed by an error frame.
    pub error_frames: u64,
    /// Times a port or node went bus-off.
    pub bus_off_events: u64,
    /// Frames refused because their sender was bus-off (port `send` calls
    /// answered [`BusError::BusOff`], frames a bus-off hosted node emitted).
    pub bus_off_tx_refused: u64,
    /// Frames sent by babblers ([`SimBus::attach_babbler`]).
    pub babble_frames: u64,
    /// Completed transmissions per ID, standard IDs first, ascending.
    pub per_id: Vec<IdCount>,
}

impl SimStats {
    /// Fraction of bus time the wire was busy, 0..=1 (0 at time 0).
    pub fn bus_load(&self) -> f64 {
        if self.now_ns == 0 {
            0.0
        } else {
            self.busy_ns as f64 / self.now_ns as f64
        }
    }
    /// Transmissions of one ID.
    pub fn frames_with_id(&self, id: u32, extended: bool) -> u64 {
        self.per_id
            .iter()
            .find(|c| c.id == id && c.extended == extended)
            .map_or(0, |c| c.frames)
    }
}

// ---------------------------------------------------------------------------
// Core (behind the mutex)

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Source {
    Port(usize),
    Node(usize),
    Babbler(usize),
}

/// The arbitration field as a number: lower wins. Bit layout (MSB first):
/// base ID (11) | RTR or SRR | IDE | ID extension (18) | RTR of extended frames.
fn arbitration_key(f: &CanFrame) -> u64 {
    let rtr = u64::from(f.is_remote());
    if f.is_extended() {
        let id = u64::from(f.id());
        ((id >> 18) << 21) | (1 << 20) | (1 << 19) | ((id & 0x3_FFFF) << 1) | rtr
    } else {
        (u64::from(f.id() & MAX_STANDARD_ID) << 21) | (rtr << 20)
    }
}

#[derive(Clone, Copy)]
struct TxEntry {
    frame: CanFrame,
    key: u64,
    seq: u64,
}

/// A bounded transmit queue; arbitration picks from anywhere in it.
struct TxQueue {
    entries: Vec<TxEntry>,
    cap: usize,
}

impl TxQueue {
    fn new(cap: usize) -> Self {
        TxQueue {
            entries: Vec::with_capacity(cap),
            cap,
        }
    }
    /// Queue a frame; `false` when full (nothing allocated either way).
    fn push(&mut self, frame: CanFrame, seq: u64) -> bool {
        if self.entries.len() >= self.cap {
            return false;
        }
        self.entries.push(TxEntry {
            frame,
            key: arbitration_key(&frame),
            seq,
        });
        true
    }
    /// Index and (key, seq) of the highest-priority entry.
    fn best(&self) -> Option<(usize, (u64, u64))> {
        self.entries
            .iter()
            .enumerate()
            .map(|(i, e)| (i, (e.key, e.seq)))
            .min_by_key(|&(_, k)| k)
    }
}

struct PortState {
    name: BusName,
    open: bool,
    tx: TxQueue,
    rx: VecDeque<RxFrame>,
    conf: Confinement,
}

struct NodeSlot {
    node: Box<dyn BusNode>,
    tx: TxQueue,
    next_due_ns: u64,
    step_ns: u64,
    conf: Confinement,
}

/// A node flooding the wire with one frame ([`SimBus::attach_babbler`]).
struct Babbler {
    frame: CanFrame,
    key: u64,
    start_ns: u64,
    end_ns: Option<u64>,
    gap_ns: u64,
    next_ready_ns: u64,
}

impl Babbler {
    fn active_at(&self, t: u64) -> bool {
        t >= self.start_ns && self.end_ns.is_none_or(|e| t < e)
    }
    /// When it next wants the wire, if it ever does again.
    fn next_want_ns(&self) -> Option<u64> {
        let t = self.next_ready_ns.max(self.start_ns);
        match self.end_ns {
            Some(e) if t >= e => None,
            _ => Some(t),
        }
    }
}

#[derive(Clone, Copy)]
struct InFlight {
    frame: CanFrame,
    src: Source,
    start_ns: u64,
    end_ns: u64,
    bits: u32,
    seq: u64,
    /// A forced transmit error destroys this attempt (error frame, retransmission).
    error: bool,
}

// ---------------------------------------------------------------------------
// ISO 11898-1 fault confinement

/// TEC or REC at which a node becomes error-passive (ISO 11898-1).
pub const ERROR_PASSIVE_LIMIT: u16 = 128;
/// TEC at which a node goes bus-off (ISO 11898-1: TEC > 255).
pub const BUS_OFF_LIMIT: u16 = 256;
/// TEC increment per transmit error.
pub const TEC_ERROR_INCREMENT: u16 = 8;
/// Occurrences of [`RECESSIVE_SEQUENCE_BITS`] consecutive recessive bits a
/// bus-off node must see before it becomes error-active again.
pub const BUS_OFF_RECOVERY_SEQUENCES: u32 = 128;
/// Length of one recessive sequence counted during bus-off recovery, bits.
pub const RECESSIVE_SEQUENCE_BITS: u64 = 11;
/// Error flag (6) and error delimiter (8) appended to a destroyed attempt, bits.
pub const ERROR_FRAME_BITS: u64 = 14;
/// Suspend transmission of an error-passive transmitter after an error, bits.
pub const SUSPEND_TRANSMISSION_BITS: u64 = 8;

/// Fault confinement state of one node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ErrorState {
    /// TEC and REC below 128.
    #[default]
    Active,
    /// TEC or REC at 128 or more.
    Passive,
    /// TEC reached 256: the node neither sends nor receives until it has seen
    /// 128 × 11 recessive bits.
    BusOff,
}

/// A node's error counters and state (ISO 11898-1 fault confinement).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ErrorCounters {
    /// Transmit error counter.
    pub tec: u16,
    /// Receive error counter.
    pub rec: u16,
    /// Derived state.
    pub state: ErrorState,
    /// Times this node went bus-off.
    pub bus_off_count: u32,
    /// Bus time of the last bus-off, ns.
    pub last_bus_off_ns: Option<u64>,
    /// Bus time of the last recovery from bus-off, ns.
    pub last_recovery_ns: Option<u64>,
}

#[derive(Clone, Copy, Default)]
struct Confinement {
    c: ErrorCounters,
    /// Forced transmit errors from this time until the node goes bus-off.
    force_from: Option<u64>,
    /// Bus-off recovery: 11-bit recessive sequences seen, and since when the wire is idle.
    seqs: u32,
    idle_since: u64,
}

impl Confinement {
    fn bus_off(&self) -> bool {
        self.c.state == ErrorState::BusOff
    }
    fn forced_at(&self, t: u64) -> bool {
        !self.bus_off() && self.force_from.is_some_and(|f| t >= f)
    }
    fn update_state(&mut self) {
        if !self.bus_off() {
            self.c.state = if self.c.tec >= ERROR_PASSIVE_LIMIT || self.c.rec >= ERROR_PASSIVE_LIMIT
            {
                ErrorState::Passive
            } else {
                ErrorState::Active
            };
        }
    }
    /// A transmit error; `true` when it made the node bus-off.
    fn tx_error(&mut self, t: u64) -> bool {
        self.c.tec = self.c.tec.saturating_add(TEC_ERROR_INCREMENT);
        if self.c.tec >= BUS_OFF_LIMIT {
            self.c.state = ErrorState::BusOff;
            self.c.bus_off_count += 1;
            self.c.last_bus_off_ns = Some(t);
            self.force_from = None;
            self.seqs = 0;
            self.idle_since = t;
            true
        } else {
            self.update_state();
            false
        }
    }
    fn rx_error(&mut self) {
        if !self.bus_off() {
            self.c.rec = self.c.rec.saturating_add(1).min(255);
            self.update_state();
        }
    }
    fn tx_ok(&mut self) {
        self.c.tec = self.c.tec.saturating_sub(1);
        self.update_state();
    }
    fn rx_ok(&mut self) {
        if self.c.rec > 127 {
            // ISO 11898-1: set to a value between 119 and 127.
            self.c.rec = 127;
        } else {
            self.c.rec = self.c.rec.saturating_sub(1);
        }
        self.update_state();
    }
    /// Bus-off: the wire was idle from `idle_since` until `t` (a frame starts).
    fn count_idle(&mut self, t: u64, seq_ns: u64) {
        if self.bus_off() {
            self.seqs = self
                .seqs
                .saturating_add((t.saturating_sub(self.idle_since) / seq_ns) as u32);
        }
    }
    /// Bus-off: a frame (or error frame) ended at `t`, with its 11 recessive bits.
    fn count_frame_end(&mut self, t: u64) {
        if self.bus_off() {
            self.seqs = self.seqs.saturating_add(1);
            self.idle_since = t;
        }
    }
    /// Bus-off with an idle wire: when the recovery completes.
    fn recovery_due(&self, seq_ns: u64) -> Option<u64> {
        if !self.bus_off() {
            return None;
        }
        let left = u64::from(BUS_OFF_RECOVERY_SEQUENCES.saturating_sub(self.seqs));
        Some(self.idle_since.saturating_add(left * seq_ns))
    }
    fn recover_if_due(&mut self, t: u64, seq_ns: u64) -> bool {
        if self.bus_off()
            && (self.seqs >= BUS_OFF_RECOVERY_SEQUENCES
                || self.recovery_due(seq_ns).is_some_and(|r| r <= t))
        {
            self.c.state = ErrorState::Active;
            self.c.tec = 0;
            self.c.rec = 0;
            self.c.last_recovery_ns = Some(t);
            true
        } else {
            false
        }
    }
}

#[derive(Clone, Copy)]
struct Delayed {
    rx: RxFrame,
    src: Source,
    seq: u64,
}

struct Core {
    timing: BitTiming,
    clock: SimClock,
    tx_queue_len: usize,
    now_ns: u64,
    wall_minus_mono_ns: i64,
    ports: Vec<PortState>,
    nodes: Vec<NodeSlot>,
    outbox: Outbox,
    wire: Option<InFlight>,
    delayed: Vec<Delayed>,
    babblers: Vec<Babbler>,
    faults: Vec<SimFault>,
    rng: ChaCha8Rng,
    log: Vec<FaultRecord>,
    seq: u64,
    stats: SimStats,
    std_counts: Box<[u64]>,
    ext_counts: Vec<(u32, u64)>,
}

const EXT_COUNT_CAPACITY: usize = 256;

impl Core {
    fn new(cfg: SimBusConfig) -> Self {
        let (now_ns, offset) = match cfg.clock {
            SimClock::Virtual => (0, VIRTUAL_EPOCH_WALL_NS as i64),
            SimClock::WallClock => (clock::mono_ns(), clock::wall_minus_mono_ns()),
        };
        let has_faults = !cfg.faults.is_empty();
        Core {
            timing: cfg.timing,
            clock: cfg.clock,
            tx_queue_len: cfg.tx_queue_len,
            now_ns,
            wall_minus_mono_ns: offset,
            ports: Vec::new(),
            nodes: Vec::new(),
            outbox: Outbox::new(),
            wire: None,
            delayed: Vec::with_capacity(if has_faults { SIM_DELAYED_CAPACITY } else { 0 }),
            babblers: Vec::new(),
            faults: cfg.faults,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            log: Vec::with_capacity(if has_faults {
                SIM_FAULT_LOG_CAPACITY
            } else {
                0
            }),
            seq: 0,
            stats: SimStats::default(),
            std_counts: vec![0u64; MAX_STANDARD_ID as usize + 1].into_boxed_slice(),
            ext_counts: Vec::with_capacity(EXT_COUNT_CAPACITY),
        }
    }

    fn wall_of(&self, mono_ns: u64) -> u64 {
        (mono_ns as i64).wrapping_add(self.wall_minus_mono_ns) as u64
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    /// Start the highest-priority pending frame at `now_ns` if the wire is idle.
    fn start_if_idle(&mut self) {
        if self.wire.is_some() {
            return;
        }
        let mut best: Option<(Source, usize, (u64, u64))> = None;
        for (p, port) in self.ports.iter().enumerate() {
            if let Some((i, k)) = port.tx.best() {
                let better = match best {
                    Some((_, _, bk)) => k < bk,
                    None => true,
                };
                if better {
                    best = Some((Source::Port(p), i, k));
                }
            }
        }
        for (n, slot) in self.nodes.iter().enumerate() {
            if let Some((i, k)) = slot.tx.best() {
                let better = match best {
                    Some((_, _, bk)) => k < bk,
                    None => true,
                };
                if better {
                    best = Some((Source::Node(n), i, k));
                }
            }
        }
        let now = self.now_ns;
        for (b, bab) in self.babblers.iter().enumerate() {
            if bab.active_at(now) && now >= bab.next_ready_ns {
                // A babbler's frame is always the newest: seq u64::MAX.
                let k = (bab.key, u64::MAX);
                let better = match best {
                    Some((_, _, bk)) => k < bk,
                    None => true,
                };
                if better {
                    best = Some((Source::Babbler(b), 0, k));
                }
            }
        }
        let Some((src, i, _)) = best else { return };
        let entry = match src {
            Source::Port(p) => self.ports[p].tx.entries.swap_remove(i),
            Source::Node(n) => self.nodes[n].tx.entries.swap_remove(i),
            Source::Babbler(b) => {
                let f = self.babblers[b].frame;
                TxEntry {
                    frame: f,
                    key: self.babblers[b].key,
                    seq: u64::MAX,
                }
            }
        };
        let seq_ns = self.recessive_seq_ns();
        for c in self.confinements_mut() {
            c.count_idle(now, seq_ns);
        }
        let frame = entry.frame;
        let mut dur = frame_duration_ns(&frame, &self.timing);
        let error = match self.confinement(src) {
            Some(c) if c.forced_at(now) => {
                let bit = self.timing.bit_time_ns();
                let mut extra = ERROR_FRAME_BITS;
                if c.c.state == ErrorState::Passive {
                    extra += SUSPEND_TRANSMISSION_BITS;
                }
                dur = dur.saturating_add(extra * bit);
                true
            }
            _ => false,
        };
        self.wire = Some(InFlight {
            frame,
            src,
            start_ns: now,
            end_ns: now.saturating_add(dur),
            bits: exact_bits(&frame),
            seq: entry.seq,
            error,
        });
    }

    /// Duration of 11 recessive bits at the nominal bit rate, ns.
    fn recessive_seq_ns(&self) -> u64 {
        (RECESSIVE_SEQUENCE_BITS * self.timing.bit_time_ns()).max(1)
    }

    fn confinement(&self, src: Source) -> Option<&Confinement> {
        match src {
            Source::Port(p) => self.ports.get(p).map(|x| &x.conf),
            Source::Node(n) => self.nodes.get(n).map(|x| &x.conf),
            Source::Babbler(_) => None,
        }
    }

    fn confinement_mut(&mut self, src: Source) -> Option<&mut Confinement> {
        match src {
            Source::Port(p) => self.ports.get_mut(p).map(|x| &mut x.conf),
            Source::Node(n) => self.nodes.get_mut(n).map(|x| &mut x.conf),
            Source::Babbler(_) => None,
        }
    }

    fn confinements_mut(&mut self) -> impl Iterator<Item = &mut Confinement> {
        self.ports
            .iter_mut()
            .map(|p| &mut p.conf)
            .chain(self.nodes.iter_mut().map(|n| &mut n.conf))
    }

    /// Bus-off nodes whose recovery is due by `t` become error-active.
    fn recover_due(&mut self, t: u64) {
        let seq_ns = self.recessive_seq_ns();
        for c in self.confinements_mut() {
            c.recover_if_due(t, seq_ns);
        }
    }

    /// Earliest pending event: end of transmission, delayed delivery, node step.
    fn next_event_ns(&self) -> Option<u64> {
        let mut t = self.wire.map(|w| w.end_ns);
        let mut take = |x: u64| t = Some(t.map_or(x, |y: u64| y.min(x)));
        for d in &self.delayed {
            take(d.rx.mono_ns);
        }
        for n in &self.nodes {
            take(n.next_due_ns);
        }
        if self.wire.is_none() {
            // Only while the wire is idle: a busy wire's end comes first, and
            // these may lie in the past of a transmission in progress.
            let seq_ns = self.recessive_seq_ns();
            for b in &self.babblers {
                if let Some(x) = b.next_want_ns() {
                    take(x.max(self.now_ns));
                }
            }
            for p in &self.ports {
                if let Some(x) = p.conf.recovery_due(seq_ns) {
                    take(x.max(self.now_ns));
                }
            }
            for n in &self.nodes {
                if let Some(x) = n.conf.recovery_due(seq_ns) {
                    take(x.max(self.now_ns));
                }
            }
        }
        t
    }

    /// Process events up to `target_ns`. With `stop = Some(port)`, return `true`
    /// as soon as that port has a frame queued (time is then its delivery time).
    fn advance(&mut self, target_ns: u64, stop: Option<usize>) -> bool {
        if self.clock == SimClock::WallClock {
            self.wall_minus_mono_ns = clock::wall_minus_mono_ns();
        }
        loop {
            if let Some(p) = stop {
                if !self.ports[p].rx.is_empty() {
                    return true;
                }
            }
            self.start_if_idle();
            match self.next_event_ns() {
                Some(t) if t <= target_ns => {
                    self.now_ns = self.now_ns.max(t);
                    self.process_events_at(self.now_ns);
                }
                _ => {
                    self.now_ns = self.now_ns.max(target_ns);
                    return false;
                }
            }
        }
    }

    fn process_events_at(&mut self, t: u64) {
        if let Some(w) = self.wire {
            if w.end_ns <= t {
                self.wire = None;
                self.complete(w);
            }
        }
        if self.wire.is_none() {
            self.recover_due(t);
        }
        // Delayed deliveries due now, in (time, queue order).
        while let Some(i) = self
            .delayed
            .iter()
            .enumerate()
            .filter(|(_, d)| d.rx.mono_ns <= t)
            .min_by_key(|(_, d)| (d.rx.mono_ns, d.seq))
            .map(|(i, _)| i)
        {
            let d = self.delayed.swap_remove(i);
            self.deliver(&d.rx, d.src);
        }
        for n in 0..self.nodes.len() {
            if self.nodes[n].next_due_ns <= t {
                self.run_node(n, t, None);
            }
        }
    }

    fn count_id(&mut self, f: &CanFrame) {
        if !f.is_extended() {
            self.std_counts[(f.id() & MAX_STANDARD_ID) as usize] += 1;
        } else if let Some(e) = self.ext_counts.iter_mut().find(|e| e.0 == f.id()) {
            e.1 += 1;
        } else if self.ext_counts.len() < EXT_COUNT_CAPACITY {
            self.ext_counts.push((f.id(), 1));
        } else {
            self.stats.untracked_ids += 1;
        }
    }

    fn log_fault(&mut self, rec: FaultRecord) {
        if self.log.len() < self.log.capacity() {
            self.log.push(rec);
        } else {
            self.stats.fault_log_overflow += 1;
        }
    }

    /// A forced transmit error ended: error counters, retransmission or bus-off.
    fn complete_error(&mut self, w: InFlight) {
        self.stats.error_frames += 1;
        self.stats.busy_ns += w.end_ns - w.start_ns;
        let bit = self.timing.bit_time_ns().max(1);
        self.stats.bits += (w.end_ns - w.start_ns) / bit;
        let src = w.src;
        for (p, port) in self.ports.iter_mut().enumerate() {
            if port.open && src != Source::Port(p) {
                port.conf.rx_error();
            }
        }
        for (n, node) in self.nodes.iter_mut().enumerate() {
            if src != Source::Node(n) {
                node.conf.rx_error();
            }
        }
        for c in self.confinements_mut() {
            c.count_frame_end(w.end_ns);
        }
        let went_off = match self.confinement_mut(src) {
            Some(c) => c.tx_error(w.end_ns),
            None => false,
        };
        if went_off {
            self.stats.bus_off_events += 1;
            match src {
                Source::Port(p) => self.ports[p].tx.entries.clear(),
                Source::Node(n) => self.nodes[n].tx.entries.clear(),
                Source::Babbler(_) => {}
            }
            return;
        }
        // Automatic retransmission: back in its queue with its place in line.
        let entry = TxEntry {
            frame: w.frame,
            key: arbitration_key(&w.frame),
            seq: w.seq,
        };
        let q = match src {
            Source::Port(p) => &mut self.ports[p].tx,
            Source::Node(n) => &mut self.nodes[n].tx,
            Source::Babbler(_) => return,
        };
        if q.entries.len() < q.cap {
            q.entries.push(entry);
        } else {
            self.stats.tx_queue_full += 1;
        }
    }

    /// End of transmission: statistics, faults, delivery.
    fn complete(&mut self, w: InFlight) {
        if w.error {
            self.complete_error(w);
            return;
        }
        if let Source::Babbler(b) = w.src {
            self.stats.babble_frames += 1;
            let bab = &mut self.babblers[b];
            bab.next_ready_ns = w.end_ns.saturating_add(bab.gap_ns);
        }
        let src = w.src;
        if let Some(c) = self.confinement_mut(src) {
            c.tx_ok();
        }
        for (p, port) in self.ports.iter_mut().enumerate() {
            if port.open && src != Source::Port(p) && !port.conf.bus_off() {
                port.conf.rx_ok();
            }
        }
        for (n, node) in self.nodes.iter_mut().enumerate() {
            if src != Source::Node(n) && !node.conf.bus_off() {
                node.conf.rx_ok();
            }
        }
        for c in self.confinements_mut() {
            c.count_frame_end(w.end_ns);
        }
        self.recover_due(w.end_ns);
        self.stats.frames_transmitted += 1;
        self.stats.busy_ns += w.end_ns - w.start_ns;
        self.stats.bits += u64::from(w.bits);
        self.count_id(&w.frame);

        let mut frame = w.frame;
        let mut extra_ns: u64 = 0;
        for index in 0..self.faults.len() {
            let fault = self.faults[index];
            if !fault.matches(frame.id(), w.end_ns) {
                continue;
            }
            let action = match fault.kind {
                SimFaultKind::Drop { probability } => {
                    if self.rng.gen::<f64>() < probability {
                        Some(FaultAction::Dropped)
                    } else {
                        None
                    }
                }
                SimFaultKind::Delay { delay_ns } => {
                    extra_ns = extra_ns.saturating_add(delay_ns);
                    Some(FaultAction::Delayed { delay_ns })
                }
                SimFaultKind::Corrupt { probability } => {
                    let nbits = frame.data().len() * 8;
                    if nbits > 0 && self.rng.gen::<f64>() < probability {
                        let k = self.rng.gen_range(0..nbits);
                        let (byte, bit) = (k / 8, k % 8);
                        frame.data_mut()[byte] ^= 1 << bit;
                        Some(FaultAction::Corrupted {
                            byte: byte as u8,
                            bit: bit as u8,
                        })
                    } else {
                        None
                    }
                }
            };
            let Some(action) = action else { continue };
            match action {
                FaultAction::Dropped => self.stats.dropped_by_fault += 1,
                FaultAction::Delayed { .. } => self.stats.delayed_by_fault += 1,
                FaultAction::Corrupted { .. } => self.stats.corrupted_by_fault += 1,
            }
            self.log_fault(FaultRecord {
                time_ns: w.end_ns,
                fault_index: index,
                action,
                id: frame.id(),
                extended: frame.is_extended(),
            });
            if action == FaultAction::Dropped {
                return;
            }
        }

        let at = w.end_ns.saturating_add(extra_ns);
        let rx = RxFrame {
            frame,
            mono_ns: at,
            wall_ns: self.wall_of(at),
            source: TimestampSource::Virtual,
        };
        if extra_ns == 0 {
            self.deliver(&rx, w.src);
        } else if self.delayed.len() < self.delayed.capacity() {
            let seq = self.next_seq();
            self.delayed.push(Delayed {
                rx,
                src: w.src,
                seq,
            });
        } else {
            self.stats.delayed_overflow += 1;
        }
    }

    /// Hand a frame to every port and node except its sender.
    fn deliver(&mut self, rx: &RxFrame, src: Source) {
        self.stats.frames_delivered += 1;
        for (p, port) in self.ports.iter_mut().enumerate() {
            if !port.open || src == Source::Port(p) || port.conf.bus_off() {
                continue;
            }
            if port.rx.len() < SIM_RX_QUEUE_LEN {
                port.rx.push_back(*rx);
                self.stats.rx_deliveries += 1;
            } else {
                self.stats.rx_overflow += 1;
            }
        }
        for n in 0..self.nodes.len() {
            if src != Source::Node(n) && !self.nodes[n].conf.bus_off() {
                self.stats.rx_deliveries += 1;
                self.run_node(n, rx.mono_ns, Some(rx));
            }
        }
    }

    /// Advance node `n` to `t` (and hand it `rx`), then queue what it sends.
    fn run_node(&mut self, n: usize, t: u64, rx: Option<&RxFrame>) {
        self.outbox.clear();
        let before = self.outbox.dropped();
        let slot = &mut self.nodes[n];
        slot.node.advance_to(t, &mut self.outbox);
        if let Some(rx) = rx {
            slot.node.on_frame(rx, &mut self.outbox);
        }
        slot.next_due_ns = t.saturating_add(slot.step_ns);
        self.stats.node_tx_dropped += self.outbox.dropped() - before;
        let bus_off = self.nodes[n].conf.bus_off();
        for &f in self.outbox.frames() {
            if f.is_error() {
                self.stats.node_error_frames += 1;
                continue;
            }
            if bus_off {
                self.stats.bus_off_tx_refused += 1;
                continue;
            }
            self.seq += 1;
            if !self.nodes[n].tx.push(f, self.seq) {
                self.stats.node_tx_dropped += 1;
            }
        }
        self.outbox.clear();
    }

    fn snapshot(&self) -> SimStats {
        let mut s = self.stats.clone();
        s.now_ns = self.now_ns;
        s.per_id = self
            .std_counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(id, &c)| IdCount {
                id: id as u32,
                extended: false,
                frames: c,
            })
            .collect();
        let mut ext: Vec<IdCount> = self
            .ext_counts
            .iter()
            .map(|&(id, c)| IdCount {
                id,
                extended: true,
                frames: c,
            })
            .collect();
        ext.sort_by_key(|c| c.id);
        s.per_id.extend(ext);
        s
    }
}

struct Shared {
    core: Mutex<Core>,
    cv: Condvar,
}

/// The simulated CAN bus. Cheap to clone (all clones are the same bus).
///
/// ```
/// use drivers::transport::sim::{SimBus, SimBusConfig};
/// use drivers::{CanBus, CanFrame};
/// let bus = SimBus::new(SimBusConfig::default());
/// let mut a = bus.port("a");
/// let mut b = bus.port("b");
/// a.send(&CanFrame::new(0x100, &[1, 2]).unwrap()).unwrap();
/// let rx = b.recv_until(1_000_000).unwrap().unwrap();
/// assert_eq!(rx.frame.data(), &[1, 2]);
/// ```
#[derive(Clone)]
pub struct SimBus {
    shared: Arc<Shared>,
}

impl SimBus {
    /// A bus with this configuration.
    ///
    /// # Panics
    /// If the configuration is invalid ([`SimBusConfig::validate`]); use
    /// [`SimBus::try_new`] for configurations read from a user.
    pub fn new(cfg: SimBusConfig) -> Self {
        match Self::try_new(cfg) {
            Ok(b) => b,
            Err(e) => panic!("{e}"),
        }
    }

    /// A bus with this configuration, or why it is invalid.
    pub fn try_new(cfg: SimBusConfig) -> Result<Self, SimConfigError> {
        cfg.validate()?;
        Ok(SimBus {
            shared: Arc::new(Shared {
                core: Mutex::new(Core::new(cfg)),
                cv: Condvar::new(),
            }),
        })
    }

    /// A new port on this bus. It receives every frame whose transmission ends
    /// from now on, except its own.
    pub fn port(&self, name: &str) -> SimPort {
        let mut core = self.shared.core.lock();
        let cap = core.tx_queue_len;
        core.ports.push(PortState {
            name: name.into(),
            open: true,
            tx: TxQueue::new(cap),
            rx: VecDeque::with_capacity(SIM_RX_QUEUE_LEN),
            conf: Confinement::default(),
        });
        let index = core.ports.len() - 1;
        let describe = format!(
            "sim:{name} ({} bit/s, {})",
            core.timing.bitrate_bps,
            match core.clock {
                SimClock::Virtual => "virtual time",
                SimClock::WallClock => "wall clock",
            }
        );
        SimPort {
            shared: self.shared.clone(),
            index,
            clock: core.clock,
            label: format!("sim:{name}").into(),
            describe,
        }
    }

    /// Host a device inside the bus. It is advanced to the current bus time
    /// now (frames it pushes then enter arbitration), then at least every
    /// `max_step_ns()` (no less than [`SIM_MIN_NODE_STEP_NS`]) and before each
    /// frame it receives. In wall-clock mode it runs on whichever thread
    /// advances the bus.
    pub fn attach(&self, node: Box<dyn BusNode>) {
        let mut core = self.shared.core.lock();
        let step_ns = node.max_step_ns().max(SIM_MIN_NODE_STEP_NS);
        let cap = core.tx_queue_len;
        let now = core.now_ns;
        core.nodes.push(NodeSlot {
            node,
            tx: TxQueue::new(cap),
            next_due_ns: now,
            step_ns,
            conf: Confinement::default(),
        });
        let n = core.nodes.len() - 1;
        core.run_node(n, now, None);
        drop(core);
        self.shared.cv.notify_all();
    }

    /// Advance the bus to `t_ns` with no port waiting (virtual mode; in
    /// wall-clock mode this processes what is due up to now and `t_ns` is ignored).
    pub fn run_until(&self, t_ns: u64) {
        let mut core = self.shared.core.lock();
        let target = match core.clock {
            SimClock::Virtual => t_ns,
            SimClock::WallClock => clock::mono_ns(),
        };
        core.advance(target, None);
        drop(core);
        self.shared.cv.notify_all();
    }

    /// Bus time, ns (virtual time, or CLOCK_MONOTONIC in wall-clock mode).
    pub fn now_ns(&self) -> u64 {
        let core = self.shared.core.lock();
        match core.clock {
            SimClock::Virtual => core.now_ns,
            SimClock::WallClock => clock::mono_ns(),
        }
    }

    /// Counters since creation.
    pub fn stats(&self) -> SimStats {
        self.shared.core.lock().snapshot()
    }

    /// The fault injections since the last call (drained), oldest first.
    pub fn fault_log(&self) -> Vec<FaultRecord> {
        self.shared.core.lock().log.drain(..).collect()
    }

    /// Attach a babbling node: from `start_ns` (bus time) for `duration_ns`
    /// (`None`: forever) it wants the wire with `frame` again as soon as its
    /// previous copy ended, plus a gap that keeps its share of the wire at
    /// `load` (0 < load ≤ 1; 1 = back to back). It takes part in arbitration
    /// like any node, so a low ID starves every higher ID (lower priority)
    /// while it is active, as on a real bus. Returns the babbler's index.
    /// Its frames are delivered to every port and node and counted in
    /// [`SimStats::babble_frames`].
    pub fn attach_babbler(
        &self,
        frame: CanFrame,
        start_ns: u64,
        duration_ns: Option<u64>,
        load: f64,
    ) -> usize {
        let mut core = self.shared.core.lock();
        let load = if load.is_finite() {
            load.clamp(1e-6, 1.0)
        } else {
            1.0
        };
        let dur = frame_duration_ns(&frame, &core.timing);
        let gap_ns = ((dur as f64) * (1.0 / load - 1.0)).round() as u64;
        core.babblers.push(Babbler {
            frame,
            key: arbitration_key(&frame),
            start_ns,
            end_ns: duration_ns.map(|d| start_ns.saturating_add(d)),
            gap_ns,
            next_ready_ns: start_ns,
        });
        let index = core.babblers.len() - 1;
        if core.clock == SimClock::WallClock {
            core.advance(clock::mono_ns(), None);
        }
        drop(core);
        self.shared.cv.notify_all();
        index
    }

    /// Force transmit errors on hosted node `node` (attachment order) from
    /// `start_ns` until it goes bus-off: see [`SimPort::force_tx_errors`].
    /// `false` if there is no such node.
    pub fn force_node_tx_errors(&self, node: usize, start_ns: u64) -> bool {
        let mut core = self.shared.core.lock();
        match core.nodes.get_mut(node) {
            Some(n) => {
                n.conf.force_from = Some(start_ns);
                true
            }
            None => false,
        }
    }

    /// Error counters of hosted node `node` (attachment order).
    pub fn node_error_counters(&self, node: usize) -> Option<ErrorCounters> {
        self.shared.core.lock().nodes.get(node).map(|n| n.conf.c)
    }

    /// Names of the hosted nodes, in attachment order.
    pub fn node_names(&self) -> Vec<String> {
        self.shared
            .core
            .lock()
            .nodes
            .iter()
            .map(|n| n.node.name().to_string())
            .collect()
    }
}

/// One port on a [`SimBus`]: implements [`CanBus`]. `Send`, not `Clone`: one
/// owner (thread) per port. Dropping it detaches it from the bus.
pub struct SimPort {
    shared: Arc<Shared>,
    index: usize,
    clock: SimClock,
    /// `sim:<name>`, for error messages.
    label: BusName,
    describe: String,
}

impl SimPort {
    /// The port's name on the bus.
    pub fn name(&self) -> String {
        self.shared.core.lock().ports[self.index].name.to_string()
    }

    /// This port's error counters and state (ISO 11898-1 fault confinement).
    pub fn error_counters(&self) -> ErrorCounters {
        self.shared.core.lock().ports[self.index].conf.c
    }

    /// Force transmit errors on this port from bus time `start_ns` until it
    /// goes bus-off (the fault `bus-off`). Each attempt it wins arbitration
    /// with is destroyed by a bit error: it occupies the wire for the frame's
    /// time plus an error flag and delimiter ([`ERROR_FRAME_BITS`]), and
    /// [`SUSPEND_TRANSMISSION_BITS`] more when error-passive; TEC += 8, every
    /// other node's REC += 1, and the frame is retransmitted. At TEC 128 the
    /// port is error-passive; at 256 bus-off: its queue is flushed, `send`
    /// answers [`BusError::BusOff`] and it receives nothing until it has seen
    /// [`BUS_OFF_RECOVERY_SEQUENCES`] × [`RECESSIVE_SEQUENCE_BITS`] recessive
    /// bits (each idle 11-bit time, and each frame's ACK delimiter, EOF and
    /// intermission, counts one); then TEC = REC = 0, error-active. A
    /// successful transmission takes 1 off TEC, a reception 1 off REC.
    pub fn force_tx_errors(&self, start_ns: u64) {
        let mut core = self.shared.core.lock();
        core.ports[self.index].conf.force_from = Some(start_ns);
    }

    /// Frames waiting in this port's receive queue.
    pub fn rx_pending(&self) -> usize {
        self.shared.core.lock().ports[self.index].rx.len()
    }

    fn bus_name(&self) -> BusName {
        self.label.clone()
    }

    /// Wall-clock mode: wait (the bus lock is released while sleeping)
    /// until `deadline`, returning early with a frame if `pop` and one arrives.
    fn wait_wall(&self, deadline: u64, pop: bool) -> Option<RxFrame> {
        let mut core = self.shared.core.lock();
        loop {
            let now = clock::mono_ns();
            let before = core.stats.rx_deliveries;
            core.advance(now, None);
            let delivered = core.stats.rx_deliveries != before;
            if delivered {
                self.shared.cv.notify_all();
            }
            if pop {
                if let Some(rx) = core.ports[self.index].rx.pop_front() {
                    return Some(rx);
                }
            }
            if now >= deadline {
                return None;
            }
            let wake = core.next_event_ns().map_or(deadline, |t| t.min(deadline));
            let wait_ns = wake.saturating_sub(now).clamp(1, MAX_WAIT_NS);
            self.shared
                .cv
                .wait_for(&mut core, Duration::from_nanos(wait_ns));
        }
    }
}

impl Drop for SimPort {
    fn drop(&mut self) {
        let mut core = self.shared.core.lock();
        let port = &mut core.ports[self.index];
        port.open = false;
        port.tx.entries.clear();
        port.rx.clear();
    }
}

impl CanBus for SimPort {
    /// Queue a frame for arbitration at the current bus time. Error frames are
    /// rejected (a node cannot send one on purpose); a full queue gives
    /// [`BusError::TxQueueFull`].
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if frame.is_error() {
            return Err(BusError::Rejected {
                bus: self.bus_name(),
                id: frame.id(),
                reason: "error frames cannot be sent on the simulated bus".into(),
            });
        }
        let mut core = self.shared.core.lock();
        if self.clock == SimClock::WallClock {
            core.advance(clock::mono_ns(), None);
        }
        if core.ports[self.index].conf.bus_off() {
            core.stats.bus_off_tx_refused += 1;
            drop(core);
            return Err(BusError::BusOff {
                bus: self.bus_name(),
            });
        }
        let seq = core.next_seq();
        let ok = core.ports[self.index].tx.push(*frame, seq);
        if !ok {
            core.stats.tx_queue_full += 1;
            drop(core);
            return Err(BusError::TxQueueFull {
                bus: self.bus_name(),
                id: frame.id(),
            });
        }
        if self.clock == SimClock::WallClock {
            core.start_if_idle();
            drop(core);
            self.shared.cv.notify_all();
        }
        Ok(())
    }

    /// Virtual mode: a queued frame at once, else advance virtual time until a
    /// frame for this port is delivered (returned at its delivery time) or the
    /// deadline. Wall-clock mode: wait on the bus's condition variable.
    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, BusError> {
        match self.clock {
            SimClock::Virtual => {
                let mut core = self.shared.core.lock();
                if let Some(rx) = core.ports[self.index].rx.pop_front() {
                    return Ok(Some(rx));
                }
                core.advance(deadline_mono_ns, Some(self.index));
                Ok(core.ports[self.index].rx.pop_front())
            }
            SimClock::WallClock => Ok(self.wait_wall(deadline_mono_ns, true)),
        }
    }

    fn now_ns(&self) -> u64 {
        match self.clock {
            SimClock::Virtual => self.shared.core.lock().now_ns,
            SimClock::WallClock => clock::mono_ns(),
        }
    }

    fn wall_ns(&self) -> u64 {
        match self.clock {
            SimClock::Virtual => {
                let core = self.shared.core.lock();
                core.wall_of(core.now_ns)
            }
            SimClock::WallClock => clock::wall_ns(),
        }
    }

    /// Advance (virtual) or wait (wall clock) until the deadline; frames for
    /// this port stay queued for [`CanBus::recv_until`].
    fn sleep_until(&mut self, deadline_mono_ns: u64) {
        match self.clock {
            SimClock::Virtual => {
                self.shared.core.lock().advance(deadline_mono_ns, None);
            }
            SimClock::WallClock => {
                self.wait_wall(deadline_mono_ns, false);
            }
        }
    }

    fn describe(&self) -> String {
        self.describe.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arbitration_key_order() {
        let sd = CanFrame::new(0x100, &[]).unwrap();
        let sr = CanFrame::new_remote(0x100, 0).unwrap();
        let e = CanFrame::new_extended(0x100 << 18, &[]).unwrap();
        let er = CanFrame::new_remote((0x100 << 18) | 1, 0).unwrap();
        let lower = CanFrame::new(0x0FF, &[]).unwrap();
        let ext_lower = CanFrame::new_extended(0x0FF << 18 | 0x3_FFFF, &[]).unwrap();
        assert!(arbitration_key(&sd) < arbitration_key(&sr));
        assert!(arbitration_key(&sr) < arbitration_key(&e));
        assert!(arbitration_key(&e) < arbitration_key(&er));
        assert!(arbitration_key(&lower) < arbitration_key(&sd));
        // The base ID decides before the IDE bit.
        assert!(arbitration_key(&ext_lower) < arbitration_key(&sd));
    }

    #[test]
    fn config_validation() {
        let mut c = SimBusConfig::default();
        assert!(c.validate().is_ok());
        c.tx_queue_len = 0;
        assert_eq!(c.validate(), Err(SimConfigError::ZeroTxQueue));
        c.tx_queue_len = 4;
        c.faults
            .push(SimFault::always(SimFaultKind::Drop { probability: 1.5 }));
        assert!(matches!(
            c.validate(),
            Err(SimConfigError::BadProbability { index: 0, .. })
        ));
        c.faults[0] = SimFault::always(SimFaultKind::Corrupt {
            probability: f64::NAN,
        });
        assert!(SimBus::try_new(c).is_err());
        let z = SimBusConfig {
            timing: BitTiming::classic(0),
            ..Default::default()
        };
        assert!(matches!(SimBus::try_new(z), Err(SimConfigError::Timing(_))));
    }

    #[test]
    fn fault_window() {
        let f = SimFault {
            kind: SimFaultKind::Drop { probability: 1.0 },
            id_filter: Some(0x10),
            start_ns: 100,
            duration_ns: Some(50),
        };
        assert!(!f.matches(0x10, 99));
        assert!(f.matches(0x10, 100));
        assert!(f.matches(0x10, 149));
        assert!(!f.matches(0x10, 150));
        assert!(!f.matches(0x11, 120));
    }

    #[test]
    fn tx_queue_full_is_reported() {
        let bus = SimBus::new(SimBusConfig {
            tx_queue_len: 2,
            ..Default::default()
        });
        let mut a = bus.port("a");
        let f = CanFrame::new(0x1, &[]).unwrap();
        assert!(a.send(&f).is_ok());
        assert!(a.send(&f).is_ok());
        assert!(matches!(
            a.send(&f),
            Err(BusError::TxQueueFull { id: 1, .. })
        ));
        assert_eq!(bus.stats().tx_queue_full, 1);
        let err = CanFrame::new_error(0x4, &[0; 8]);
        assert!(matches!(a.send(&err), Err(BusError::Rejected { .. })));
    }
}
