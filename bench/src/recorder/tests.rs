//! Recorder tests: producer → writer → file → read back.

use super::*;
use drivers::protocol;
use std::collections::HashMap;
use std::time::{Duration, Instant};

fn cfg(dir: &Path, name: &str) -> RecorderConfig {
    let mut c = RecorderConfig::new(dir.join(name));
    c.buses = vec!["sim".into(), "vcan0".into()];
    c.sources = vec!["runner".into(), "fin_servo".into()];
    c.reference_names = vec!["eta_ref_mps2".into()];
    c.state_names = vec!["eta_mps2".into(), "q_radps".into(), "fin_rad".into()];
    c.command_names = vec!["fin_cmd_rad".into()];
    let mut run = BTreeMap::new();
    run.insert("scenario".to_string(), "unit-test".to_string());
    run.insert("git_rev".to_string(), "deadbeef".to_string());
    c.metadata = vec![("run".into(), run)];
    c.attachments = vec![Attachment {
        name: "hilbench.dbc".into(),
        media_type: "text/plain".into(),
        data: protocol::DBC_TEXT.as_bytes().to_vec(),
    }];
    c
}

/// Deterministic pseudo-random bytes (xorshift).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn bytes<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        for x in b.iter_mut() {
            *x = self.next() as u8;
        }
        b
    }
}

/// The frame mix: every DBC message, an unknown ID, a wrong length, an
/// extended, an FD, a remote and an error frame.
fn frame_mix(i: u64, rng: &mut Rng) -> CanFrame {
    match i % 10 {
        0 => CanFrame::new(0x80, &rng.bytes::<1>()).unwrap(),
        1 => CanFrame::new(0x181, &rng.bytes::<8>()).unwrap(),
        2 => CanFrame::new(0x182, &rng.bytes::<8>()).unwrap(),
        3 => CanFrame::new(0x201, &rng.bytes::<8>()).unwrap(),
        4 => CanFrame::new(0x555, &rng.bytes::<3>()).unwrap(), // unknown ID
        5 => CanFrame::new(0x181, &rng.bytes::<4>()).unwrap(), // wrong length
        6 => CanFrame::new_extended(0x181, &rng.bytes::<8>()).unwrap(), // wrong ID kind
        7 => CanFrame::new_fd(0x300, false, &rng.bytes::<12>(), true).unwrap(),
        8 => CanFrame::new_remote(0x182, 8).unwrap(),
        _ => CanFrame::new_error(0x4, &rng.bytes::<8>()),
    }
}

const WALL0: u64 = 1_700_000_000_000_000_000;

fn frame_item(i: u64, bus: u8, rng: &mut Rng) -> RecordItem {
    RecordItem::Frame {
        bus,
        dir: if i.is_multiple_of(3) {
            Direction::Tx
        } else {
            Direction::Rx
        },
        frame: frame_mix(i, rng),
        mono_ns: 1_000 + i * 1_000 + bus as u64, // unique per (i, bus)
        wall_ns: WALL0 + i * 1_000 + bus as u64,
        source: TimestampSource::Kernel,
    }
}

fn mono_of(item: &RecordItem) -> u64 {
    match item {
        RecordItem::Frame { mono_ns, .. } => *mono_ns,
        _ => 0,
    }
}

#[derive(Default)]
struct Pushed {
    frames: HashMap<u64, (u8, Direction, CanFrame)>,
    cycles: u64,
    events: u64,
    /// Failed pushes (retried after a pause): each counts as a drop.
    retries: u64,
}

fn push_run(rec_prod: &mut [RecordProducer], n: u64) -> Pushed {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut p = Pushed::default();
    for i in 0..n {
        for (b, prod) in rec_prod.iter_mut().enumerate() {
            let item = frame_item(i, b as u8, &mut rng);
            if let RecordItem::Frame {
                bus, dir, frame, ..
            } = item
            {
                p.frames.insert(mono_of(&item), (bus, dir, frame));
            }
            while !prod.push(item) {
                p.retries += 1;
                std::thread::sleep(Duration::from_micros(100));
            }
        }
        if i.is_multiple_of(4) {
            let mut c = CycleRecord {
                cycle: i / 4,
                wall_ns: WALL0 + i * 1_000,
                mono_ns: i * 1_000,
                latency_ns: 250_000,
                ..Default::default()
            };
            c.reference[0] = 1.5;
            c.state[0] = 0.25;
            c.state[1] = -0.5;
            c.command[0] = 0.01;
            while !rec_prod[0].push(RecordItem::Cycle(c)) {
                p.retries += 1;
                std::thread::sleep(Duration::from_micros(100));
            }
            p.cycles += 1;
        }
        if i.is_multiple_of(97) {
            let e = EventRecord {
                wall_ns: WALL0 + i * 1_000,
                mono_ns: i * 1_000,
                source: (i % 3) as u8, // 2 is out of range on purpose
                kind: EventKind::ALL[(i as usize / 97) % 8],
                code: i as u32,
                value: i as f64 * 0.5,
            };
            while !rec_prod[1].push(RecordItem::Event(e)) {
                p.retries += 1;
                std::thread::sleep(Duration::from_micros(100));
            }
            p.events += 1;
        }
    }
    p
}

#[test]
fn roundtrip_counts_decoding_metadata_attachments() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = cfg(dir.path(), "run.mcap");
    c.ring_capacity = 1024;
    let mut b = RecorderBuilder::new(c.clone()).unwrap();
    let mut prods = [b.producer(), b.producer()];
    let rec = b.start().unwrap();
    let n = 5_000;
    let pushed = push_run(&mut prods, n);
    let live = rec.stats_handle();
    let stats = rec.finish().unwrap();
    // The small ring overflows now and then; every failed push is counted.
    assert_eq!(stats.dropped, pushed.retries);
    assert_eq!(live.dropped(), pushed.retries);
    assert_eq!(
        prods.iter().map(|p| p.dropped()).sum::<u64>(),
        pushed.retries
    );
    assert_eq!(stats.frames_recorded, 2 * n);
    // per 10 frames: unknown ID, wrong length, wrong ID kind, FD with unknown ID → 4 undecodable.
    assert_eq!(stats.undecodable, 2 * n / 10 * 4);
    assert!(stats.bad_index > 0);

    let buf = std::fs::read(&c.path).unwrap();
    assert_eq!(stats.bytes, buf.len() as u64);
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut decoded_checked = 0;
    let mut cycles = 0;
    let mut events = 0;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
        assert_eq!(m.channel.message_encoding, "json");
        assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "jsonschema");
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let topic = m.channel.topic.as_str();
        if let Some(rest) = topic.strip_prefix("/can/") {
            let (bus_name, kind) = rest.split_once('/').unwrap();
            let (bus, dir, frame) = pushed.frames[&m.publish_time];
            assert_eq!(bus_name, c.buses[bus as usize]);
            assert_eq!(v["dir"], dir.as_str());
            if kind == "frames" {
                assert_eq!(v["id"], frame.id());
                assert_eq!(v["len"], frame.len());
                assert_eq!(v["rtr"], frame.is_remote());
                assert_eq!(v["error"], frame.is_error());
                assert_eq!(v["fd"], frame.is_fd());
                let hex: String = frame.data().iter().map(|b| format!("{b:02x}")).collect();
                assert_eq!(v["data"], hex);
                assert_eq!(v["mono_ns"], m.publish_time);
                assert_eq!(m.log_time, WALL0 + m.publish_time - 1_000);
            } else {
                let name = kind.strip_prefix("decoded/").unwrap();
                let spec = protocol::message_by_id(frame.id()).unwrap();
                assert_eq!(spec.name, name);
                for s in spec.signals {
                    // The file holds the shortest round-trip text of the value; serde_json's
                    // default parser (no `float_roundtrip`) may read it back 1 ulp off.
                    let got = v[s.name].as_f64().unwrap();
                    let want = s.decode(frame.data());
                    assert!(
                        (got - want).abs() <= want.abs() * 4.0 * f64::EPSILON,
                        "{name}.{}: {got} vs {want}",
                        s.name
                    );
                }
                decoded_checked += 1;
            }
        } else if topic == "/bench/cycle" {
            cycles += 1;
            assert_eq!(v["reference"]["eta_ref_mps2"], 1.5);
            assert_eq!(v["state"]["q_radps"], -0.5);
            assert!(
                v["state"]["fin_rad"].is_null(),
                "NaN slot must be null: {v}"
            );
            assert!(v["state"].get("unnamed").is_none());
            assert_eq!(v["command"]["fin_cmd_rad"], 0.01);
            assert_eq!(v["latency_ns"], 250_000);
        } else if topic == "/bench/events" {
            events += 1;
            assert!(v["kind"].is_string());
        } else {
            panic!("unexpected topic {topic}");
        }
    }
    assert_eq!(counts, stats.messages_per_channel);
    assert_eq!(cycles, pushed.cycles);
    assert_eq!(events, pushed.events);
    // 4 decodable DBC messages per 10 frames (SYNC, FIN_FB, ACCEL, FIN_CMD).
    assert_eq!(decoded_checked, 2 * n / 10 * 4);
    assert_eq!(counts["/can/vcan0/decoded/FIN_FB"], n / 10);
    assert_eq!(counts["/can/sim/frames"], n);

    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    let names: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|i| i.name.as_str())
        .collect();
    assert_eq!(names, ["recorder", "run"]);
    let run = mcap::read::metadata(&buf, &summary.metadata_indexes[1]).unwrap();
    assert_eq!(run.metadata["git_rev"], "deadbeef");
    assert_eq!(summary.attachment_indexes.len(), 1);
    let att = mcap::read::attachment(&buf, &summary.attachment_indexes[0]).unwrap();
    assert_eq!(att.name, "hilbench.dbc");
    assert_eq!(&att.data[..], protocol::DBC_TEXT.as_bytes());
    // Decoded schema documents units.
    let fin = summary
        .channels
        .values()
        .find(|c| c.topic == "/can/sim/decoded/FIN_FB")
        .unwrap();
    let schema: serde_json::Value =
        serde_json::from_slice(&fin.schema.as_ref().unwrap().data).unwrap();
    assert!(schema["properties"]["FinRate_radps"]["description"]
        .as_str()
        .unwrap()
        .contains("rad/s"));
}

#[test]
fn full_ring_drops_exactly_the_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = cfg(dir.path(), "full.mcap");
    c.ring_capacity = 8;
    let mut b = RecorderBuilder::new(c).unwrap();
    let mut p = b.producer();
    let mut rng = Rng(1);
    let results: Vec<bool> = (0..13)
        .map(|i| p.push(frame_item(i, 0, &mut rng)))
        .collect();
    assert_eq!(&results[..8], &[true; 8]);
    assert_eq!(&results[8..], &[false; 5]);
    assert_eq!(p.dropped(), 5);
    let rec = b.start().unwrap();
    let stats = rec.finish().unwrap();
    assert_eq!(stats.dropped, 5);
    assert_eq!(stats.frames_recorded, 8);
}

#[test]
fn producer_added_while_running_is_drained() {
    let dir = tempfile::tempdir().unwrap();
    let b = RecorderBuilder::new(cfg(dir.path(), "late.mcap")).unwrap();
    let rec = b.start().unwrap();
    let mut p = rec.producer();
    let h = std::thread::spawn(move || {
        let mut rng = Rng(3);
        for i in 0..1000 {
            assert!(p.push(frame_item(i, 1, &mut rng)));
        }
    });
    h.join().unwrap();
    let stats = rec.finish().unwrap();
    assert_eq!(stats.frames_recorded, 1000);
}

/// Writes a file with many chunks (a flush every few ms while frames trickle in).
fn chunked_file(dir: &Path, compression: Option<Compression>) -> (PathBuf, RecorderStats) {
    let mut c = cfg(dir, "chunked.mcap");
    c.flush_interval_ms = 2;
    c.compression = compression;
    let mut b = RecorderBuilder::new(c.clone()).unwrap();
    let mut prods = [b.producer(), b.producer()];
    let rec = b.start().unwrap();
    for k in 0..20 {
        let mut rng = Rng(k + 1);
        for i in 0..100 {
            let i = k * 100 + i;
            for (bus, p) in prods.iter_mut().enumerate() {
                assert!(p.push(frame_item(i, bus as u8, &mut rng)));
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let stats = rec.finish().unwrap();
    (c.path, stats)
}

fn count_all(path: &Path) -> u64 {
    let buf = std::fs::read(path).unwrap();
    // A valid file: summary present and every message readable.
    assert!(mcap::Summary::read(&buf).unwrap().is_some());
    let mut n = 0;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        m.unwrap();
        n += 1;
    }
    n
}

fn check_truncation_recovery(compression: Option<Compression>) {
    let dir = tempfile::tempdir().unwrap();
    let (path, stats) = chunked_file(dir.path(), compression);
    let full = std::fs::read(&path).unwrap();
    let total: u64 = stats.messages_per_channel.values().sum();
    let all_frames = read_frames(&path).unwrap();
    assert_eq!(all_frames.len() as u64, stats.frames_recorded);

    // A complete file is copied whole.
    let out = dir.path().join("copy.mcap");
    let r = recover(&path, &out).unwrap();
    assert!(r.input_complete);
    assert_eq!(r.messages, total);
    assert_eq!(count_all(&out), total);

    let mut last = 0;
    let n_cuts = 23;
    for k in 1..=n_cuts {
        let cut = full.len() * k / (n_cuts + 1) + k * 7; // odd offsets, mid-record
        let cut_path = dir.path().join(format!("cut{k}.mcap"));
        std::fs::write(&cut_path, &full[..cut]).unwrap();
        let out = dir.path().join(format!("rec{k}.mcap"));
        let r = recover(&cut_path, &out).unwrap();
        assert!(!r.input_complete, "cut at {cut}");
        let n = count_all(&out);
        assert_eq!(n, r.messages);
        assert!(n >= last, "cut {cut}: {n} < {last}");
        assert!(n <= total);
        last = n;
        assert_eq!(r.metadata, 2, "cut {cut}");
        assert_eq!(r.attachments, 1, "cut {cut}");
        // The frames read straight from the cut file are a prefix of all frames,
        // and the recovered file holds the same ones.
        let cut_frames = read_frames(&cut_path).unwrap();
        assert_eq!(&all_frames[..cut_frames.len()], &cut_frames[..]);
        assert_eq!(read_frames(&out).unwrap(), cut_frames);
    }
    // Late cuts lose at most the last chunk or so, not the file.
    assert!(last > total / 2, "{last} of {total}");
}

#[test]
fn recover_truncated_uncompressed() {
    check_truncation_recovery(None);
}

#[test]
fn recover_truncated_lz4() {
    check_truncation_recovery(Some(Compression::Lz4));
}

#[test]
fn recover_rejects_non_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.mcap");
    std::fs::write(&p, b"not an mcap file").unwrap();
    let e = recover(&p, &dir.path().join("out.mcap")).unwrap_err();
    assert!(e.to_string().contains("junk.mcap"), "{e}");
}

/// A snapshot of the file taken while the recorder runs (what a SIGKILL
/// leaves behind) recovers everything older than the flush interval plus
/// slack.
#[test]
fn killed_run_loses_at_most_100_ms() {
    let dir = tempfile::tempdir().unwrap();
    let c = cfg(dir.path(), "live.mcap");
    let path = c.path.clone();
    let mut b = RecorderBuilder::new(c).unwrap();
    let mut p = b.producer();
    let rec = b.start().unwrap();
    let t0 = Instant::now();
    let mut rng = Rng(7);
    let mut i = 0u64;
    let mut snapshot = None;
    while t0.elapsed() < Duration::from_millis(600) {
        // ≈ 5 frames per ms, wall time = elapsed ns since t0.
        for _ in 0..5 {
            let mut item = frame_item(i, 0, &mut rng);
            if let RecordItem::Frame {
                ref mut wall_ns, ..
            } = item
            {
                *wall_ns = t0.elapsed().as_nanos() as u64;
            }
            assert!(p.push(item));
            i += 1;
        }
        if snapshot.is_none() && t0.elapsed() > Duration::from_millis(400) {
            let at = t0.elapsed().as_nanos() as u64;
            snapshot = Some((std::fs::read(&path).unwrap(), at));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    rec.finish().unwrap();
    let (bytes, at_ns) = snapshot.unwrap();
    let cut = dir.path().join("killed.mcap");
    std::fs::write(&cut, &bytes).unwrap();
    let r = recover(&cut, &dir.path().join("recovered.mcap")).unwrap();
    let last = r.last_log_time_ns.unwrap();
    assert!(
        at_ns - last <= 100_000_000,
        "lost {} ms",
        (at_ns - last) as f64 / 1e6
    );
}

#[test]
fn candump_export_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let c = cfg(dir.path(), "export.mcap");
    let mut b = RecorderBuilder::new(c.clone()).unwrap();
    let mut tx = b.producer();
    let mut rx = b.producer();
    let rec = b.start().unwrap();
    let mut rng = Rng(11);
    // Tx and Rx interleaved in time but pushed through separate rings, out of order.
    for i in 0..500u64 {
        let mut t = frame_item(2 * i, 1, &mut rng);
        let mut r = frame_item(2 * i + 1, 1, &mut rng);
        if let RecordItem::Frame { ref mut dir, .. } = t {
            *dir = Direction::Tx;
        }
        if let RecordItem::Frame { ref mut dir, .. } = r {
            *dir = Direction::Rx;
        }
        assert!(tx.push(t));
        assert!(rx.push(r));
        assert!(tx.push(frame_item(10_000 + i, 0, &mut rng))); // other bus
    }
    rec.finish().unwrap();
    let mut out = Vec::new();
    let n = crate::export::export_candump(&c.path, &mut out, Some("vcan0")).unwrap();
    assert_eq!(n, 1000);
    let text = String::from_utf8(out).unwrap();
    let parsed: Vec<_> = text
        .lines()
        .map(|l| crate::export::parse_line(l).unwrap())
        .collect();
    assert_eq!(parsed.len(), n);
    let mut want: Vec<RecordedFrame> = read_frames(&c.path)
        .unwrap()
        .into_iter()
        .filter(|f| f.bus == "vcan0")
        .collect();
    want.sort_by_key(|f| f.wall_ns);
    for (p, w) in parsed.iter().zip(&want) {
        assert_eq!(p.bus, "vcan0");
        assert_eq!(p.time_us, w.wall_ns / 1_000);
        assert_eq!(p.frame, w.frame);
    }
    assert!(parsed.windows(2).all(|w| w[0].time_us <= w[1].time_us));
    assert!(
        text.starts_with("(1700000000.000000) vcan0 "),
        "{}",
        &text[..40]
    );
    assert!(text.contains("#R8\n"));
    assert!(text.contains("20000004#"));
    assert!(text.contains("300##1"));
}

/// An uncompressed record is unchunked (the writer's memory then stays flat over
/// a long run: no chunk index per flush), a compressed one chunked.
#[test]
fn uncompressed_records_are_unchunked() {
    for (compression, chunked) in [(None, false), (Some(Compression::Lz4), true)] {
        let dir = tempfile::tempdir().unwrap();
        let (path, stats) = chunked_file(dir.path(), compression);
        let buf = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&buf).unwrap().unwrap();
        assert_eq!(
            !summary.chunk_indexes.is_empty(),
            chunked,
            "{compression:?}"
        );
        let total: u64 = stats.messages_per_channel.values().sum();
        assert_eq!(count_all(&path), total);
    }
}
