//! The writer thread: drains the rings, encodes JSON, writes MCAP (chunked when compressed)
//! and flushes it every `flush_interval_ms`.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use drivers::frame::{CanFrame, TimestampSource};
use drivers::protocol::{self, MessageSpec};
use mcap::records::{MessageHeader, Metadata};
use serde::ser::{SerializeMap, SerializeStruct};
use serde::{Serialize, Serializer};

use super::schema::{self, MESSAGE_ENCODING, SCHEMA_ENCODING};
use super::{
    Compression, CycleRecord, Direction, EventRecord, FaultEventRecord, LiveStats, PendingRings,
    RecordItem, RecorderConfig, RecorderError, RecorderStats,
};

/// Most items taken from one ring before the writer looks at the clock again.
const BATCH: usize = 4096;

/// Drops real-time scheduling and core pinning inherited from the spawning
/// thread and lowers the priority to `nice`. Best effort: failures are ignored
/// (the recorder still works, only with the inherited priority).
pub(crate) fn demote_current_thread(nice: i32) {
    // SAFETY: plain syscalls on the calling thread with valid arguments.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, nice);
        let n = libc::sysconf(libc::_SC_NPROCESSORS_ONLN);
        if n > 0 {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for cpu in 0..(n as usize).min(libc::CPU_SETSIZE as usize) {
                libc::CPU_SET(cpu, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        }
    }
}

/// Wall clock now, ns since the Unix epoch.
fn wall_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// One channel's bookkeeping.
struct ChannelInfo {
    topic: String,
    sequence: u32,
    count: u64,
}

pub(crate) struct RecordWriter {
    cfg: RecorderConfig,
    path: PathBuf,
    live: Arc<LiveStats>,
    mcap: mcap::Writer<BufWriter<File>>,
    buf: Vec<u8>,
    /// Channel ID (index) → info; index 0 unused.
    channels: Vec<ChannelInfo>,
    raw: HashMap<u8, u16>,
    decoded: HashMap<(u8, u32, bool), u16>,
    cycle: Option<u16>,
    events: Option<u16>,
    faults: Option<u16>,
    frames_recorded: u64,
    undecodable: u64,
    bad_index: u64,
    items: u64,
}

impl RecordWriter {
    /// Creates the file and writes the header, metadata and attachments.
    pub(crate) fn create(cfg: RecorderConfig, live: Arc<LiveStats>) -> Result<Self, RecorderError> {
        let path = cfg.path.clone();
        let file = File::create(&path).map_err(|e| RecorderError::io(&path, e))?;
        let opts = mcap::WriteOptions::new()
            .compression(cfg.compression.map(|c| match c {
                Compression::Lz4 => mcap::Compression::Lz4,
                Compression::Zstd => mcap::Compression::Zstd,
            }))
            .library(format!(
                "hilbench-recorder/{} {}",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .chunk_size(Some(mcap::WriteOptions::DEFAULT_CHUNK_SIZE))
            // Uncompressed records are written unchunked: the `mcap` writer keeps one
            // chunk index (a few hundred bytes) in memory for every chunk until the
            // summary is written, and a flush every 50 ms closes a chunk, which made a
            // 1-hour soak grow by ≈ 20 MB (docs/soak.md). Unchunked messages go
            // straight to the file: memory stays flat and a killed run's file is
            // readable up to its last flush, as before. Compression needs chunks, so
            // a compressed record keeps them and its index grows with the run.
            .use_chunks(cfg.compression.is_some());
        let mut mcap = opts
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| RecorderError::mcap(&path, e))?;
        let mut recorder_meta = BTreeMap::new();
        recorder_meta.insert("buses".into(), cfg.buses.join(","));
        recorder_meta.insert("sources".into(), cfg.sources.join(","));
        recorder_meta.insert("reference_names".into(), cfg.reference_names.join(","));
        recorder_meta.insert("state_names".into(), cfg.state_names.join(","));
        recorder_meta.insert("command_names".into(), cfg.command_names.join(","));
        recorder_meta.insert("ring_capacity".into(), cfg.ring_capacity.to_string());
        recorder_meta.insert(
            "flush_interval_ms".into(),
            cfg.flush_interval_ms.to_string(),
        );
        recorder_meta.insert(
            "compression".into(),
            match cfg.compression {
                None => "none",
                Some(Compression::Lz4) => "lz4",
                Some(Compression::Zstd) => "zstd",
            }
            .into(),
        );
        recorder_meta.insert("dbc_file".into(), protocol::DBC_FILE.into());
        mcap.write_metadata(&Metadata {
            name: "recorder".into(),
            metadata: recorder_meta,
        })
        .map_err(|e| RecorderError::mcap(&path, e))?;
        for (name, map) in &cfg.metadata {
            mcap.write_metadata(&Metadata {
                name: name.clone(),
                metadata: map.clone(),
            })
            .map_err(|e| RecorderError::mcap(&path, e))?;
        }
        let now = wall_now_ns();
        for a in &cfg.attachments {
            mcap.attach(&mcap::Attachment {
                log_time: now,
                create_time: now,
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                data: Cow::Borrowed(&a.data),
            })
            .map_err(|e| RecorderError::mcap(&path, e))?;
        }
        mcap.flush().map_err(|e| RecorderError::mcap(&path, e))?;
        Ok(RecordWriter {
            cfg,
            path,
            live,
            mcap,
            buf: Vec::with_capacity(4096),
            channels: vec![ChannelInfo {
                topic: String::new(),
                sequence: 0,
                count: 0,
            }],
            raw: HashMap::new(),
            decoded: HashMap::new(),
            cycle: None,
            events: None,
            faults: None,
            frames_recorded: 0,
            undecodable: 0,
            bad_index: 0,
            items: 0,
        })
    }

    /// The writer loop: runs until `stop`, then drains every ring once more
    /// and finishes the file.
    pub(crate) fn run(
        mut self,
        mut rings: Vec<rtrb::Consumer<RecordItem>>,
        pending: &PendingRings,
        stop: &AtomicBool,
    ) -> Result<RecorderStats, RecorderError> {
        let flush_every = Duration::from_millis(self.cfg.flush_interval_ms);
        let mut last_flush = Instant::now();
        loop {
            if let Ok(mut p) = pending.try_lock() {
                rings.append(&mut p);
            }
            // Read `stop` before the drain: everything pushed before `finish`
            // was called is then taken by this or the final drain.
            let stopping = stop.load(Ordering::Acquire);
            let mut n = 0;
            for r in rings.iter_mut() {
                n += self.drain(r, BATCH)?;
            }
            if last_flush.elapsed() >= flush_every {
                self.flush()?;
                last_flush = Instant::now();
            }
            if stopping {
                match pending.lock() {
                    Ok(mut p) => rings.append(&mut p),
                    Err(mut p) => rings.append(p.get_mut()),
                }
                for r in rings.iter_mut() {
                    while self.drain(r, usize::MAX)? > 0 {}
                }
                break;
            }
            if n == 0 {
                let left = flush_every.saturating_sub(last_flush.elapsed());
                std::thread::sleep(left.min(Duration::from_millis(1)));
            }
            rings.retain(|r| !(r.is_abandoned() && r.is_empty()));
        }
        self.finish()
    }

    fn drain(
        &mut self,
        ring: &mut rtrb::Consumer<RecordItem>,
        max: usize,
    ) -> Result<usize, RecorderError> {
        let n = ring.slots().min(max);
        if n == 0 {
            return Ok(0);
        }
        let chunk = match ring.read_chunk(n) {
            Ok(c) => c,
            Err(_) => return Ok(0),
        };
        for item in chunk {
            self.write_item(&item)?;
        }
        self.items += n as u64;
        self.live.items_written.store(self.items, Ordering::Relaxed);
        self.live
            .frames_recorded
            .store(self.frames_recorded, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> Result<(), RecorderError> {
        self.mcap
            .flush()
            .map_err(|e| RecorderError::mcap(&self.path, e))?;
        self.live.flushes.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn finish(mut self) -> Result<RecorderStats, RecorderError> {
        self.mcap
            .finish()
            .map_err(|e| RecorderError::mcap(&self.path, e))?;
        let mut messages_per_channel = BTreeMap::new();
        for c in self.channels.iter().skip(1) {
            *messages_per_channel.entry(c.topic.clone()).or_insert(0) += c.count;
        }
        let mut inner = self.mcap.into_inner();
        let bytes = inner
            .stream_position()
            .map_err(|e| RecorderError::io(&self.path, e))?;
        let file = inner
            .into_inner()
            .map_err(|e| RecorderError::io(&self.path, e.into_error()))?;
        file.sync_all()
            .map_err(|e| RecorderError::io(&self.path, e))?;
        self.live.bytes_flushed.store(bytes, Ordering::Relaxed);
        Ok(RecorderStats {
            messages_per_channel,
            frames_recorded: self.frames_recorded,
            undecodable: self.undecodable,
            bad_index: self.bad_index,
            dropped: self.live.dropped(),
            bytes,
        })
    }

    fn add_channel(
        &mut self,
        schema_name: &str,
        schema_data: &[u8],
        topic: String,
        meta: BTreeMap<String, String>,
    ) -> Result<u16, RecorderError> {
        let sid = self
            .mcap
            .add_schema(schema_name, SCHEMA_ENCODING, schema_data)
            .map_err(|e| RecorderError::mcap(&self.path, e))?;
        let cid = self
            .mcap
            .add_channel(sid, &topic, MESSAGE_ENCODING, &meta)
            .map_err(|e| RecorderError::mcap(&self.path, e))?;
        let idx = cid as usize;
        if self.channels.len() <= idx {
            self.channels.resize_with(idx + 1, || ChannelInfo {
                topic: String::new(),
                sequence: 0,
                count: 0,
            });
        }
        self.channels[idx].topic = topic;
        Ok(cid)
    }

    fn bus_name(&mut self, bus: u8) -> String {
        match self.cfg.buses.get(bus as usize) {
            Some(b) => b.clone(),
            None => format!("bus{bus}"),
        }
    }

    fn raw_channel(&mut self, bus: u8) -> Result<u16, RecorderError> {
        if let Some(&c) = self.raw.get(&bus) {
            return Ok(c);
        }
        let name = self.bus_name(bus);
        let mut meta = BTreeMap::new();
        meta.insert("bus".to_string(), name.clone());
        let c = self.add_channel(
            schema::FRAME_SCHEMA_NAME,
            &schema::frame_schema(),
            format!("/can/{name}/frames"),
            meta,
        )?;
        self.raw.insert(bus, c);
        Ok(c)
    }

    fn decoded_channel(
        &mut self,
        bus: u8,
        spec: &'static MessageSpec,
    ) -> Result<u16, RecorderError> {
        if let Some(&c) = self.decoded.get(&(bus, spec.id, spec.extended)) {
            return Ok(c);
        }
        let name = self.bus_name(bus);
        let mut meta = BTreeMap::new();
        meta.insert("bus".to_string(), name.clone());
        meta.insert("message".to_string(), spec.name.to_string());
        meta.insert("can_id".to_string(), format!("0x{:X}", spec.id));
        meta.insert("extended".to_string(), spec.extended.to_string());
        let c = self.add_channel(
            &schema::decoded_schema_name(spec),
            &schema::decoded_schema(spec),
            format!("/can/{name}/decoded/{}", spec.name),
            meta,
        )?;
        self.decoded.insert((bus, spec.id, spec.extended), c);
        Ok(c)
    }

    /// Writes `self.buf` as one message on `channel`.
    fn emit(
        &mut self,
        channel: u16,
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), RecorderError> {
        let info = &mut self.channels[channel as usize];
        let header = MessageHeader {
            channel_id: channel,
            sequence: info.sequence,
            log_time,
            publish_time,
        };
        info.sequence = info.sequence.wrapping_add(1);
        info.count += 1;
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| RecorderError::mcap(&self.path, e))
    }

    fn encode<T: Serialize>(&mut self, v: &T) -> Result<(), RecorderError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, v).map_err(|e| RecorderError::json(&self.path, e))
    }

    fn write_item(&mut self, item: &RecordItem) -> Result<(), RecorderError> {
        match *item {
            RecordItem::Frame {
                bus,
                dir,
                frame,
                mono_ns,
                wall_ns,
                source,
            } => self.write_frame(bus, dir, &frame, mono_ns, wall_ns, source),
            RecordItem::Cycle(ref c) => self.write_cycle(c),
            RecordItem::Event(ref e) => self.write_event(e),
            RecordItem::Fault(ref f) => self.write_fault(f),
        }
    }

    fn write_frame(
        &mut self,
        bus: u8,
        dir: Direction,
        frame: &CanFrame,
        mono_ns: u64,
        wall_ns: u64,
        source: TimestampSource,
    ) -> Result<(), RecorderError> {
        if bus as usize >= self.cfg.buses.len() {
            self.bad_index += 1;
        }
        let ch = self.raw_channel(bus)?;
        self.encode(&RawFrameJson {
            dir,
            frame,
            mono_ns,
            wall_ns,
            source,
        })?;
        self.emit(ch, wall_ns, mono_ns)?;
        self.frames_recorded += 1;
        if frame.is_remote() || frame.is_error() {
            return Ok(());
        }
        match protocol::message_by_id(frame.id()) {
            Some(spec) if spec.extended == frame.is_extended() && spec.len == frame.len() => {
                let ch = self.decoded_channel(bus, spec)?;
                self.encode(&DecodedJson {
                    dir,
                    spec,
                    data: frame.data(),
                })?;
                self.emit(ch, wall_ns, mono_ns)
            }
            _ => {
                self.undecodable += 1;
                Ok(())
            }
        }
    }

    fn write_cycle(&mut self, c: &CycleRecord) -> Result<(), RecorderError> {
        let ch = match self.cycle {
            Some(c) => c,
            None => {
                let data = schema::cycle_schema(
                    &self.cfg.reference_names,
                    &self.cfg.state_names,
                    &self.cfg.command_names,
                );
                let c = self.add_channel(
                    schema::CYCLE_SCHEMA_NAME,
                    &data,
                    "/bench/cycle".into(),
                    BTreeMap::new(),
                )?;
                self.cycle = Some(c);
                c
            }
        };
        let cfg = &self.cfg;
        let json = CycleJson {
            c,
            reference: Named(&cfg.reference_names, &c.reference),
            state: Named(&cfg.state_names, &c.state),
            command: Named(&cfg.command_names, &c.command),
        };
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &json)
            .map_err(|e| RecorderError::json(&self.path, e))?;
        self.emit(ch, c.wall_ns, c.mono_ns)
    }

    fn write_event(&mut self, e: &EventRecord) -> Result<(), RecorderError> {
        let ch = match self.events {
            Some(c) => c,
            None => {
                let data = schema::event_schema(&self.cfg.sources);
                let c = self.add_channel(
                    schema::EVENT_SCHEMA_NAME,
                    &data,
                    "/bench/events".into(),
                    BTreeMap::new(),
                )?;
                self.events = Some(c);
                c
            }
        };
        if e.source as usize >= self.cfg.sources.len() {
            self.bad_index += 1;
        }
        let mut fallback = [0u8; 16];
        let source: &str = match self.cfg.sources.get(e.source as usize) {
            Some(s) => s.as_str(),
            None => {
                use std::io::Write;
                let mut cur = std::io::Cursor::new(&mut fallback[..]);
                let _ = write!(cur, "source{}", e.source);
                let n = cur.position() as usize;
                std::str::from_utf8(&fallback[..n]).unwrap_or("source?")
            }
        };
        let json = EventJson { e, source };
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &json)
            .map_err(|e| RecorderError::json(&self.path, e))?;
        self.emit(ch, e.wall_ns, e.mono_ns)
    }
}

impl RecordWriter {
    fn write_fault(&mut self, f: &FaultEventRecord) -> Result<(), RecorderError> {
        let ch = match self.faults {
            Some(c) => c,
            None => {
                let data = schema::fault_schema(&self.cfg.sources);
                let c = self.add_channel(
                    schema::FAULT_SCHEMA_NAME,
                    &data,
                    "/bench/faults".into(),
                    BTreeMap::new(),
                )?;
                self.faults = Some(c);
                c
            }
        };
        let source: &str = match self.cfg.sources.get(f.source as usize) {
            Some(s) => s.as_str(),
            None => {
                self.bad_index += 1;
                "source?"
            }
        };
        let json = serde_json::json!({
            "wall_ns": f.wall_ns,
            "mono_ns": f.mono_ns,
            "source": source,
            "fault_index": if f.fault_index == u32::MAX { None } else { Some(f.fault_index) },
            "kind": f.kind,
            "action": f.action,
            "id": f.id,
            "dir": f.dir,
            "value": f.value,
        });
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &json)
            .map_err(|e| RecorderError::json(&self.path, e))?;
        self.emit(ch, f.wall_ns, f.mono_ns)
    }
}

/// Lowercase hex of up to 64 bytes, on the stack.
struct Hex<'a>(&'a [u8]);

impl Serialize for Hex<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        let mut out = [0u8; 2 * drivers::frame::MAX_DATA_LEN];
        let n = self.0.len().min(drivers::frame::MAX_DATA_LEN);
        for (i, b) in self.0[..n].iter().enumerate() {
            out[2 * i] = DIGITS[(b >> 4) as usize];
            out[2 * i + 1] = DIGITS[(b & 15) as usize];
        }
        // Only ASCII hex digits were written.
        s.serialize_str(std::str::from_utf8(&out[..2 * n]).unwrap_or(""))
    }
}

struct RawFrameJson<'a> {
    dir: Direction,
    frame: &'a CanFrame,
    mono_ns: u64,
    wall_ns: u64,
    source: TimestampSource,
}

impl Serialize for RawFrameJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let f = self.frame;
        let mut st = s.serialize_struct("CanFrame", 14)?;
        st.serialize_field("dir", self.dir.as_str())?;
        st.serialize_field("id", &f.id())?;
        st.serialize_field("extended", &f.is_extended())?;
        st.serialize_field("fd", &f.is_fd())?;
        st.serialize_field("brs", &f.is_brs())?;
        st.serialize_field("esi", &f.is_esi())?;
        st.serialize_field("rtr", &f.is_remote())?;
        st.serialize_field("error", &f.is_error())?;
        st.serialize_field("dlc", &f.dlc())?;
        st.serialize_field("len", &f.len())?;
        st.serialize_field("data", &Hex(f.data()))?;
        st.serialize_field("mono_ns", &self.mono_ns)?;
        st.serialize_field("wall_ns", &self.wall_ns)?;
        st.serialize_field("ts_source", &self.source)?;
        st.end()
    }
}

struct DecodedJson<'a> {
    dir: Direction,
    spec: &'static MessageSpec,
    data: &'a [u8],
}

impl Serialize for DecodedJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(1 + self.spec.signals.len()))?;
        m.serialize_entry("dir", self.dir.as_str())?;
        for sig in self.spec.signals {
            m.serialize_entry(sig.name, &sig.decode(self.data))?;
        }
        m.end()
    }
}

/// Named slots: serialises the first `names.len()` values as a map.
struct Named<'a>(&'a [String], &'a [f64]);

impl Serialize for Named<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (name, v) in self.0.iter().zip(self.1.iter()) {
            // serde_json writes NaN and infinities as null.
            m.serialize_entry(name, v)?;
        }
        m.end()
    }
}

struct CycleJson<'a> {
    c: &'a CycleRecord,
    reference: Named<'a>,
    state: Named<'a>,
    command: Named<'a>,
}

impl Serialize for CycleJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let c = self.c;
        let mut st = s.serialize_struct("Cycle", 13)?;
        st.serialize_field("cycle", &c.cycle)?;
        st.serialize_field("wall_ns", &c.wall_ns)?;
        st.serialize_field("mono_ns", &c.mono_ns)?;
        st.serialize_field("wake_late_ns", &c.wake_late_ns)?;
        st.serialize_field("latency_ns", &c.latency_ns)?;
        st.serialize_field("tet_ns", &c.tet_ns)?;
        st.serialize_field("missed", &c.missed)?;
        st.serialize_field("frames_rx", &c.frames_rx)?;
        st.serialize_field("frames_late", &c.frames_late)?;
        st.serialize_field("frames_lost", &c.frames_lost)?;
        st.serialize_field("reference", &self.reference)?;
        st.serialize_field("state", &self.state)?;
        st.serialize_field("command", &self.command)?;
        st.end()
    }
}

struct EventJson<'a> {
    e: &'a EventRecord,
    source: &'a str,
}

impl Serialize for EventJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let e = self.e;
        let mut st = s.serialize_struct("Event", 6)?;
        st.serialize_field("wall_ns", &e.wall_ns)?;
        st.serialize_field("mono_ns", &e.mono_ns)?;
        st.serialize_field("source", self.source)?;
        st.serialize_field("kind", e.kind.as_str())?;
        st.serialize_field("code", &e.code)?;
        st.serialize_field("value", &e.value)?;
        st.end()
    }
}
