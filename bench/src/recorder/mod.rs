//! The MCAP recorder: every frame (both directions), one timing record per
//! cycle and every event go from the hot path into lock-free SPSC rings; a
//! writer thread of lower priority drains the rings and writes MCAP.
//!
//! - Hot path: [`RecordProducer::push`] copies a [`RecordItem`] into an `rtrb`
//!   ring. It never allocates, locks, logs or does I/O; a full ring drops the
//!   item and counts it.
//! - Writer thread ([`writer`]): JSON-encodes each item (serde_json into a
//!   reused buffer), decodes frames by the DBC ([`drivers::protocol`]) and
//!   writes chunked MCAP. It closes the current chunk and flushes the file at
//!   least every [`RecorderConfig::flush_interval_ms`], so a killed run loses
//!   at most that much (plus what was still in the rings).
//! - [`recover`] turns a file cut mid-write into a valid one;
//!   [`read_frames`] reads the raw frames back, tolerant of truncation.
//!
//! Topics and schemas are documented in `docs/record-format.md`.
//!
//! Conventions: times are ns; `wall_ns` is CLOCK_REALTIME (ns since the Unix
//! epoch), `mono_ns` the bus clock (CLOCK_MONOTONIC or the simulated bus's
//! virtual clock). MCAP `log_time` = `wall_ns`, `publish_time` = `mono_ns`.

mod read;
mod schema;
mod writer;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use drivers::frame::{CanFrame, TimestampSource};
use thiserror::Error;

pub use read::{ends_complete, for_each_frame, read_frames, recover, RecordedFrame, RecoverReport};

/// Number of reference slots in a [`CycleRecord`].
pub const REFERENCE_SLOTS: usize = 4;
/// Number of state slots in a [`CycleRecord`].
pub const STATE_SLOTS: usize = 16;
/// Number of command slots in a [`CycleRecord`].
pub const COMMAND_SLOTS: usize = 4;

/// Which way a frame went, seen from the bench.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Sent by the bench.
    Tx,
    /// Received by the bench.
    Rx,
}

impl Direction {
    /// `"tx"` or `"rx"`, as written in the record.
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Tx => "tx",
            Direction::Rx => "rx",
        }
    }
}

/// Timing and signals of one 1 ms cycle. Unused slots of the fixed arrays
/// are NaN (written as JSON `null`); slot names are given once in
/// [`RecorderConfig`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleRecord {
    /// Cycle number, from 0.
    pub cycle: u64,
    /// Wall time at the cycle's start (CLOCK_REALTIME), ns since the epoch.
    pub wall_ns: u64,
    /// Bus-clock time at the cycle's start, ns.
    pub mono_ns: u64,
    /// How late the cycle woke against its deadline, ns (negative: early).
    pub wake_late_ns: i64,
    /// Sensor frame in to actuator frame out, ns.
    pub latency_ns: u64,
    /// Task execution time of the cycle, ns.
    pub tet_ns: u64,
    /// The cycle overran its deadline.
    pub missed: bool,
    /// Frames received in this cycle.
    pub frames_rx: u16,
    /// Frames that arrived after their deadline.
    pub frames_late: u16,
    /// Frames expected but not received.
    pub frames_lost: u16,
    /// Reference signals (SI units), NaN when unused.
    pub reference: [f64; REFERENCE_SLOTS],
    /// Plant state as the bench sees it (SI units), NaN when unused.
    pub state: [f64; STATE_SLOTS],
    /// Commands sent (SI units), NaN when unused.
    pub command: [f64; COMMAND_SLOTS],
}

impl Default for CycleRecord {
    fn default() -> Self {
        CycleRecord {
            cycle: 0,
            wall_ns: 0,
            mono_ns: 0,
            wake_late_ns: 0,
            latency_ns: 0,
            tet_ns: 0,
            missed: false,
            frames_rx: 0,
            frames_late: 0,
            frames_lost: 0,
            reference: [f64::NAN; REFERENCE_SLOTS],
            state: [f64::NAN; STATE_SLOTS],
            command: [f64::NAN; COMMAND_SLOTS],
        }
    }
}

/// What kind of event an [`EventRecord`] reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EventKind {
    /// A fault was injected or detected.
    Fault,
    /// A watchdog expired.
    WatchdogTrip,
    /// A watchdog recovered.
    WatchdogClear,
    /// A sensor stopped sending.
    SensorTimeout,
    /// A sensor is sending again.
    SensorRecovered,
    /// An end-to-end check (CRC, counter) failed.
    E2eError,
    /// A sensor frame missed its receive window (first cycle of a gap; the
    /// alarm follows after `sensor_timeout_cycles`).
    DeadlineMiss,
    /// A limit was crossed.
    Alarm,
    /// Anything else worth a line.
    Info,
}

impl EventKind {
    /// The snake_case name written in the record.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Fault => "fault",
            EventKind::WatchdogTrip => "watchdog_trip",
            EventKind::WatchdogClear => "watchdog_clear",
            EventKind::SensorTimeout => "sensor_timeout",
            EventKind::SensorRecovered => "sensor_recovered",
            EventKind::E2eError => "e2e_error",
            EventKind::DeadlineMiss => "deadline_miss",
            EventKind::Alarm => "alarm",
            EventKind::Info => "info",
        }
    }

    /// All kinds, in declaration order.
    pub const ALL: [EventKind; 9] = [
        EventKind::Fault,
        EventKind::WatchdogTrip,
        EventKind::WatchdogClear,
        EventKind::SensorTimeout,
        EventKind::SensorRecovered,
        EventKind::E2eError,
        EventKind::DeadlineMiss,
        EventKind::Alarm,
        EventKind::Info,
    ];
}

/// A fault, watchdog change, alarm or note.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventRecord {
    /// Wall time, ns since the epoch.
    pub wall_ns: u64,
    /// Bus-clock time, ns.
    pub mono_ns: u64,
    /// Index into [`RecorderConfig::sources`] (who reports it).
    pub source: u8,
    /// What happened.
    pub kind: EventKind,
    /// Kind-specific code (e.g. a CAN ID or fault number).
    pub code: u32,
    /// Kind-specific value (SI units).
    pub value: f64,
}

/// One injected fault (the fault layer's `FaultRecord`), on `/bench/faults`:
/// cause beside effect. Strings are static names, so the item stays `Copy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultEventRecord {
    /// Wall time, ns since the epoch.
    pub wall_ns: u64,
    /// Bus-clock time, ns.
    pub mono_ns: u64,
    /// Index into [`RecorderConfig::sources`]: whose port the fault sits on.
    pub source: u8,
    /// Position of the fault in the run's fault list (`u32::MAX`: an error
    /// frame the kernel reported, no configured fault).
    pub fault_index: u32,
    /// The fault's kind (`drop`, `bus-off`, …).
    pub kind: &'static str,
    /// What it did (`dropped`, `corrupted`, `window-begin`, …).
    pub action: &'static str,
    /// CAN ID of the frame hit (0 for window edges).
    pub id: u32,
    /// `tx`, `rx` or `both`.
    pub dir: &'static str,
    /// Action-specific number (delay s, flipped bit index, new length, …).
    pub value: f64,
}

/// One item of the record, as pushed by the hot path. `Copy`, fixed size.
#[derive(Clone, Copy, Debug)]
pub enum RecordItem {
    /// A frame sent or received.
    Frame {
        /// Index into [`RecorderConfig::buses`].
        bus: u8,
        /// Which way it went.
        dir: Direction,
        /// The frame.
        frame: CanFrame,
        /// Bus-clock time, ns.
        mono_ns: u64,
        /// Wall time, ns since the epoch (the kernel's stamp for Rx where there is one).
        wall_ns: u64,
        /// Where `wall_ns` came from.
        source: TimestampSource,
    },
    /// One per cycle.
    Cycle(CycleRecord),
    /// An event.
    Event(EventRecord),
    /// An injected fault (`/bench/faults`).
    Fault(FaultEventRecord),
}

/// A file attached to the record (the DBC, the scenario).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// File name, e.g. `"hilbench.dbc"`.
    pub name: String,
    /// Media type, e.g. `"text/plain"` or `"application/toml"`.
    pub media_type: String,
    /// The bytes.
    pub data: Vec<u8>,
}

/// Chunk compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// LZ4 frames (≈ 2.2 M msg/s here).
    Lz4,
    /// Zstandard (≈ 1.3 M msg/s here).
    Zstd,
}

/// What to record and where.
#[derive(Clone, Debug)]
pub struct RecorderConfig {
    /// The MCAP file to write (created or truncated).
    pub path: PathBuf,
    /// Bus names, indexed by [`RecordItem::Frame::bus`]; topics are
    /// `/can/<bus>/...`. E.g. `"sim"`, `"vcan0"`.
    pub buses: Vec<String>,
    /// Event source names, indexed by [`EventRecord::source`].
    pub sources: Vec<String>,
    /// Names of the [`CycleRecord::reference`] slots (at most 4), with units, e.g. `"eta_mps2"`.
    pub reference_names: Vec<String>,
    /// Names of the [`CycleRecord::state`] slots (at most 8).
    pub state_names: Vec<String>,
    /// Names of the [`CycleRecord::command`] slots (at most 4).
    pub command_names: Vec<String>,
    /// MCAP Metadata records, e.g. `("run", {scenario, bus, git_rev, host, started_at})`.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Files to attach.
    pub attachments: Vec<Attachment>,
    /// Items per producer ring.
    pub ring_capacity: usize,
    /// Longest time between chunk closes and file flushes, ms (default 50).
    pub flush_interval_ms: u64,
    /// Chunk compression; `None` writes uncompressed chunks (fastest).
    pub compression: Option<Compression>,
    /// Nice value of the writer thread (default 10: below the runner). The
    /// writer also drops any real-time policy and core pinning it inherits.
    pub writer_nice: i32,
}

impl RecorderConfig {
    /// A configuration with defaults: no buses, 64 Ki items per ring, 50 ms
    /// flushes, uncompressed.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        RecorderConfig {
            path: path.into(),
            buses: Vec::new(),
            sources: Vec::new(),
            reference_names: Vec::new(),
            state_names: Vec::new(),
            command_names: Vec::new(),
            metadata: Vec::new(),
            attachments: Vec::new(),
            ring_capacity: 64 * 1024,
            flush_interval_ms: 50,
            compression: None,
            writer_nice: 10,
        }
    }
}

/// Why recording, recovery or reading failed. Every variant names the file.
#[derive(Debug, Error)]
pub enum RecorderError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: MCAP: {source}")]
    Mcap {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("{path}: JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: bad configuration: {reason}")]
    Config { path: PathBuf, reason: String },
    #[error("{path}: not an MCAP file or nothing recoverable: {reason}")]
    Unreadable { path: PathBuf, reason: String },
    #[error("{path}: bad record on {topic}: {reason}")]
    BadRecord {
        path: PathBuf,
        topic: String,
        reason: String,
    },
    #[error("{path}: the writer thread panicked")]
    WriterPanicked { path: PathBuf },
}

impl RecorderError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        RecorderError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn mcap(path: &Path, source: mcap::McapError) -> Self {
        RecorderError::Mcap {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn json(path: &Path, source: serde_json::Error) -> Self {
        RecorderError::Json {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// What a finished recording contains.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Messages written per topic.
    pub messages_per_channel: BTreeMap<String, u64>,
    /// Frames written to the raw `/can/<bus>/frames` channels.
    pub frames_recorded: u64,
    /// Frames not decodable by the DBC (unknown ID, wrong length, wrong ID
    /// kind); they are on the raw channel only. Remote and error frames are
    /// never decoded and not counted here.
    pub undecodable: u64,
    /// Items with a bus or source index outside the configuration (written
    /// under a made-up name `bus<N>` / `source<N>`).
    pub bad_index: u64,
    /// Items dropped on full rings, all producers.
    pub dropped: u64,
    /// Size of the file, bytes.
    pub bytes: u64,
}

/// Counters shared between the writer thread, the producers and a progress bar.
#[derive(Debug, Default)]
pub struct LiveStats {
    /// Items taken out of the rings so far.
    pub items_written: AtomicU64,
    /// Raw frames written so far.
    pub frames_recorded: AtomicU64,
    /// File position after the last flush, bytes.
    pub bytes_flushed: AtomicU64,
    /// Number of flushes so far.
    pub flushes: AtomicU64,
    /// The writer thread stopped on an error (disk full, file gone): nothing
    /// pushed since is recorded. The run watches this and stops safely.
    pub writer_failed: AtomicBool,
    drops: Mutex<Vec<Arc<AtomicU64>>>,
}

impl LiveStats {
    /// Items dropped on full rings so far, all producers.
    pub fn dropped(&self) -> u64 {
        match self.drops.lock() {
            Ok(d) => d.iter().map(|c| c.load(Ordering::Relaxed)).sum(),
            Err(p) => p.get_ref().iter().map(|c| c.load(Ordering::Relaxed)).sum(),
        }
    }
}

/// The hot-path end of one ring. One per producing thread; `Send`, not `Sync`.
pub struct RecordProducer {
    ring: rtrb::Producer<RecordItem>,
    dropped: u64,
    shared_dropped: Arc<AtomicU64>,
    /// Wait for the writer instead of dropping (virtual time only).
    lossless: bool,
}

impl RecordProducer {
    /// Queues an item for the writer. Never blocks, allocates or does I/O.
    /// Returns `false` (and counts a drop) when the ring is full.
    /// In [`lossless`](Self::set_lossless) mode it waits for the writer instead
    /// (up to 10 s, then it counts the drop).
    #[inline]
    pub fn push(&mut self, item: RecordItem) -> bool {
        match self.ring.push(item) {
            Ok(()) => true,
            Err(rtrb::PushError::Full(item)) if self.lossless => self.push_waiting(item),
            Err(_) => self.count_drop(),
        }
    }

    #[cold]
    fn push_waiting(&mut self, mut item: RecordItem) -> bool {
        let give_up = std::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            std::thread::yield_now();
            match self.ring.push(item) {
                Ok(()) => return true,
                Err(rtrb::PushError::Full(back)) => item = back,
            }
            if std::time::Instant::now() > give_up {
                return self.count_drop();
            }
        }
    }

    fn count_drop(&mut self) -> bool {
        self.dropped += 1;
        self.shared_dropped.store(self.dropped, Ordering::Relaxed);
        false
    }

    /// Virtual time: nothing is paced by the wall clock, so a full ring makes
    /// the producer wait for the writer rather than lose the record. Never on a
    /// real-time run (there the ring never blocks, drops are counted).
    pub fn set_lossless(&mut self, lossless: bool) {
        self.lossless = lossless;
    }

    /// Items this producer dropped on a full ring.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Free slots in the ring right now.
    pub fn free_slots(&self) -> usize {
        self.ring.slots()
    }
}

/// Rings handed over from producers created while the writer runs.
type PendingRings = Arc<Mutex<Vec<rtrb::Consumer<RecordItem>>>>;

/// Collects producers, then starts the writer.
pub struct RecorderBuilder {
    cfg: RecorderConfig,
    rings: Vec<rtrb::Consumer<RecordItem>>,
    live: Arc<LiveStats>,
}

fn make_producer(
    capacity: usize,
    live: &LiveStats,
) -> (RecordProducer, rtrb::Consumer<RecordItem>) {
    let (p, c) = rtrb::RingBuffer::new(capacity);
    let shared = Arc::new(AtomicU64::new(0));
    match live.drops.lock() {
        Ok(mut d) => d.push(shared.clone()),
        Err(mut p) => p.get_mut().push(shared.clone()),
    }
    (
        RecordProducer {
            ring: p,
            dropped: 0,
            shared_dropped: shared,
            lossless: false,
        },
        c,
    )
}

impl RecorderBuilder {
    /// Checks the configuration. The file is created by [`start`](Self::start).
    pub fn new(cfg: RecorderConfig) -> Result<Self, RecorderError> {
        let bad = |reason: String| RecorderError::Config {
            path: cfg.path.clone(),
            reason,
        };
        if cfg.ring_capacity == 0 {
            return Err(bad("ring_capacity must be at least 1".into()));
        }
        if cfg.flush_interval_ms == 0 {
            return Err(bad("flush_interval_ms must be at least 1".into()));
        }
        if cfg.buses.len() > 256 || cfg.sources.len() > 256 {
            return Err(bad("at most 256 buses and 256 sources".into()));
        }
        for (what, names, max) in [
            ("reference_names", &cfg.reference_names, REFERENCE_SLOTS),
            ("state_names", &cfg.state_names, STATE_SLOTS),
            ("command_names", &cfg.command_names, COMMAND_SLOTS),
        ] {
            if names.len() > max {
                return Err(bad(format!(
                    "{what}: {} names for {max} slots",
                    names.len()
                )));
            }
        }
        for b in &cfg.buses {
            if b.is_empty() || b.contains('/') {
                return Err(bad(format!(
                    "bus name {b:?} must be non-empty and without '/'"
                )));
            }
        }
        Ok(RecorderBuilder {
            cfg,
            rings: Vec::new(),
            live: Arc::new(LiveStats::default()),
        })
    }

    /// A new producer with its own ring of `ring_capacity` items.
    pub fn producer(&mut self) -> RecordProducer {
        let (p, c) = make_producer(self.cfg.ring_capacity, &self.live);
        self.rings.push(c);
        p
    }

    /// Creates the file, writes header, metadata and attachments, and spawns
    /// the writer thread.
    pub fn start(self) -> Result<Recorder, RecorderError> {
        let path = self.cfg.path.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let pending: PendingRings = Arc::new(Mutex::new(Vec::new()));
        let w = writer::RecordWriter::create(self.cfg.clone(), self.live.clone())?;
        let stop2 = stop.clone();
        let pending2 = pending.clone();
        let rings = self.rings;
        let nice = self.cfg.writer_nice;
        let live2 = self.live.clone();
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                writer::demote_current_thread(nice);
                let r = w.run(rings, &pending2, &stop2);
                if r.is_err() {
                    live2.writer_failed.store(true, Ordering::Release);
                }
                r
            })
            .map_err(|e| RecorderError::io(&path, e))?;
        Ok(Recorder {
            path,
            capacity: self.cfg.ring_capacity,
            stop,
            pending,
            live: self.live,
            handle: Some(handle),
        })
    }
}

/// A running recording. [`finish`](Self::finish) it to get a complete file;
/// dropping it also stops the writer and finishes the file, ignoring errors.
pub struct Recorder {
    path: PathBuf,
    capacity: usize,
    stop: Arc<AtomicBool>,
    pending: PendingRings,
    live: Arc<LiveStats>,
    handle: Option<JoinHandle<Result<RecorderStats, RecorderError>>>,
}

impl Recorder {
    /// A further producer while the recording runs (not on the hot path: it
    /// allocates a ring).
    pub fn producer(&self) -> RecordProducer {
        let (p, c) = make_producer(self.capacity, &self.live);
        match self.pending.lock() {
            Ok(mut v) => v.push(c),
            Err(mut poisoned) => poisoned.get_mut().push(c),
        }
        p
    }

    /// Live counters, for a progress bar.
    pub fn stats_handle(&self) -> Arc<LiveStats> {
        self.live.clone()
    }

    /// True once the writer thread has stopped on an error: the record is no
    /// longer being written (finish returns the error).
    pub fn failed(&self) -> bool {
        self.live.writer_failed.load(Ordering::Acquire)
            || self.handle.as_ref().is_some_and(|h| h.is_finished())
                && !self.stop.load(Ordering::Acquire)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Stops the writer after it has drained every ring, writes the summary
    /// and footer, and returns the totals. Stop the producers first: items
    /// pushed after the final drain are lost.
    pub fn finish(mut self) -> Result<RecorderStats, RecorderError> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Result<RecorderStats, RecorderError> {
        self.stop.store(true, Ordering::Release);
        match self.handle.take() {
            Some(h) => match h.join() {
                Ok(r) => r,
                Err(_) => Err(RecorderError::WriterPanicked {
                    path: self.path.clone(),
                }),
            },
            None => Err(RecorderError::Config {
                path: self.path.clone(),
                reason: "recorder already finished".into(),
            }),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.handle.is_some() {
            let _ = self.stop_and_join();
        }
    }
}
