//! Reading records back: crash recovery of a file cut mid-write, and the raw
//! frames for export and checks. Both read record by record and stop at the
//! first record that is incomplete or damaged.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use drivers::frame::{CanFrame, TimestampSource};
use mcap::read::{ChunkFlattener, LinearReader, Options};
use mcap::records::Record;
use serde::Deserialize;

use super::{Direction, RecorderError};

/// What [`recover`] salvaged.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecoverReport {
    /// Size of the input, bytes.
    pub bytes_in: u64,
    /// Size of the recovered file, bytes.
    pub bytes_out: u64,
    /// The input ended properly (data end record reached): nothing was lost.
    pub input_complete: bool,
    /// Why reading stopped early (the first incomplete or damaged record), if it did.
    pub stopped_because: Option<String>,
    /// Messages copied, per topic.
    pub messages_per_channel: BTreeMap<String, u64>,
    /// Messages copied in all.
    pub messages: u64,
    /// Schemas, channels, metadata records and attachments copied.
    pub schemas: usize,
    pub channels: usize,
    pub metadata: usize,
    pub attachments: usize,
    /// Log time (wall ns) of the last message copied.
    pub last_log_time_ns: Option<u64>,
}

/// A raw frame read back from `/can/<bus>/frames`.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedFrame {
    /// Bus name (the `<bus>` of the topic).
    pub bus: String,
    pub dir: Direction,
    pub frame: CanFrame,
    /// MCAP log time: wall clock, ns since the epoch.
    pub wall_ns: u64,
    /// MCAP publish time: bus clock, ns.
    pub mono_ns: u64,
    pub source: TimestampSource,
}

/// Does the file end with the MCAP end magic (a finished record, footer
/// written)? False for a file cut mid-write, or one that cannot be read.
pub fn ends_complete(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let n = mcap::MAGIC.len() as i64;
    if f.seek(SeekFrom::End(-n)).is_err() {
        return false;
    }
    let mut tail = vec![0u8; mcap::MAGIC.len()];
    f.read_exact(&mut tail).is_ok() && tail == mcap::MAGIC
}

/// Reads a possibly truncated MCAP file (no footer, partial last chunk)
/// record by record up to the last complete one, and writes a valid MCAP to
/// `path_out`; see [`recover_inner`]. A malformed record stops the reading
/// with an error naming the file, never a panic.
pub fn recover(path_in: &Path, path_out: &Path) -> Result<RecoverReport, RecorderError> {
    guarded(path_in, || recover_inner(path_in, path_out))
}

/// Call `f` on every raw frame of the record in file order, without holding
/// the file or the frames in memory (the file is memory-mapped): an hour at
/// 1 kHz is several GB of record. Tolerant of truncation like [`read_frames`];
/// a malformed record is an error naming the file, never a panic.
pub fn for_each_frame(path: &Path, mut f: impl FnMut(RecordedFrame)) -> Result<(), RecorderError> {
    guarded(path, || for_each_frame_inner(path, &mut f))
}

/// MCAP opcode of a Chunk record.
const OP_CHUNK: u8 = 0x06;

/// Longest top-level record taken as real (the recorder's chunks are ~1 MiB).
const MAX_PLAUSIBLE_RECORD: u64 = 1 << 32;

/// The length of `buf` up to the first top-level record whose length field is
/// impossible (beyond [`MAX_PLAUSIBLE_RECORD`] or overflowing): the `mcap` crate
/// trusts those fields (a 17-byte file claiming 2⁶⁴ − 1 bytes made it panic:
/// `fuzz/regressions/mcap_read/`). A plausible record cut short is kept.
fn sane_len(buf: &[u8]) -> usize {
    let magic = mcap::MAGIC.len();
    if buf.len() < magic {
        return buf.len();
    }
    let mut at = magic;
    while at + 9 <= buf.len() {
        let mut len = [0u8; 8];
        len.copy_from_slice(&buf[at + 1..at + 9]);
        let len = u64::from_le_bytes(len);
        match (at as u64 + 9).checked_add(len) {
            Some(end) if end <= buf.len() as u64 => at = end as usize,
            // A plausible record cut short, or the chunk a killed run left open (the
            // writer fills in a chunk's length, u64::MAX until then, when it closes
            // it): the reader takes what is whole inside it.
            Some(_) if len <= MAX_PLAUSIBLE_RECORD || buf[at] == OP_CHUNK => return buf.len(),
            None if buf[at] == OP_CHUNK => return buf.len(),
            _ => return at,
        }
    }
    // The footer magic, or a record header cut short: truncation, not damage.
    buf.len()
}

/// The error for a top-level record whose length cannot be real.
fn impossible_record(path: &Path, buf: &[u8], at: usize) -> RecorderError {
    let mut len = [0u8; 8];
    if let Some(b) = buf.get(at + 1..at + 9) {
        len.copy_from_slice(b);
    }
    RecorderError::Unreadable {
        path: path.to_path_buf(),
        reason: format!(
            "the record at byte {at} (opcode 0x{:02x}) claims {} bytes, more than the file holds; \
             everything before it was read",
            buf.get(at).copied().unwrap_or(0),
            u64::from_le_bytes(len)
        ),
    }
}

/// Run a reader over the `mcap` crate, turning a panic inside it (a malformed
/// record deep inside a chunk) into an error naming the file.
fn guarded<T>(
    path: &Path,
    f: impl FnOnce() -> Result<T, RecorderError>,
) -> Result<T, RecorderError> {
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    std::panic::set_hook(prev);
    r.unwrap_or_else(|_| {
        Err(RecorderError::Unreadable {
            path: path.to_path_buf(),
            reason: "a malformed record (its length or contents are impossible)".into(),
        })
    })
}

fn read_file(path: &Path) -> Result<Vec<u8>, RecorderError> {
    let buf = std::fs::read(path).map_err(|e| RecorderError::io(path, e))?;
    if buf.len() < mcap::MAGIC.len() || &buf[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(RecorderError::Unreadable {
            path: path.to_path_buf(),
            reason: "no MCAP magic at the start".into(),
        });
    }
    Ok(buf)
}

/// The compression of the first chunk ("" for none), if a whole chunk header is there.
fn first_chunk_compression(buf: &[u8]) -> Option<mcap::Compression> {
    let reader = LinearReader::new_with_options(buf, Options::IgnoreEndMagic.into()).ok()?;
    for rec in reader {
        match rec {
            Ok(Record::Chunk { header, .. }) => {
                return match header.compression.as_str() {
                    "lz4" => Some(mcap::Compression::Lz4),
                    "zstd" => Some(mcap::Compression::Zstd),
                    _ => None,
                }
            }
            Ok(Record::DataEnd(_)) | Err(_) => return None,
            Ok(_) => {}
        }
    }
    None
}

/// Reads a possibly truncated MCAP file (no footer, partial last chunk)
/// record by record up to the last complete one, and writes a valid MCAP to
/// `path_out` with the same schemas, channels (same IDs), messages, metadata
/// and attachments, and the first chunk's compression. A complete input is
/// copied whole.
fn recover_inner(path_in: &Path, path_out: &Path) -> Result<RecoverReport, RecorderError> {
    let whole = read_file(path_in)?;
    let cut = sane_len(&whole);
    let buf = &whole[..cut];
    let mut report = RecoverReport {
        bytes_in: buf.len() as u64,
        ..Default::default()
    };
    let out_err = |e: mcap::McapError| RecorderError::mcap(path_out, e);
    let file = File::create(path_out).map_err(|e| RecorderError::io(path_out, e))?;
    let mut profile = String::new();
    let mut library = String::from("hilbench-recover");
    let mut topics: HashMap<u16, String> = HashMap::new();

    // The header comes first; peek at it for the profile.
    if let Ok(mut r) = LinearReader::new_with_options(buf, Options::IgnoreEndMagic.into()) {
        if let Some(Ok(Record::Header(h))) = r.next() {
            profile = h.profile;
            library = format!("{} (recovered by hilbench)", h.library);
        }
    }
    let opts = mcap::WriteOptions::new()
        .compression(first_chunk_compression(buf))
        .profile(profile)
        .library(library);
    let mut out = opts.create(BufWriter::new(file)).map_err(out_err)?;

    let reader = ChunkFlattener::new_with_options(buf, Options::IgnoreEndMagic.into())
        .map_err(|e| RecorderError::mcap(path_in, e))?;
    for rec in reader {
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                report.stopped_because = Some(e.to_string());
                break;
            }
        };
        match rec {
            Record::Header(_) => {}
            Record::Schema { header, data } => {
                out.add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(out_err)?;
                report.schemas += 1;
            }
            Record::Channel(ch) => {
                out.add_channel_with_id(
                    ch.id,
                    ch.schema_id,
                    &ch.topic,
                    &ch.message_encoding,
                    &ch.metadata,
                )
                .map_err(out_err)?;
                topics.insert(ch.id, ch.topic);
                report.channels += 1;
            }
            Record::Message { header, data } => {
                out.write_to_known_channel(&header, &data)
                    .map_err(out_err)?;
                report.messages += 1;
                report.last_log_time_ns = Some(header.log_time);
                let topic = topics.get(&header.channel_id).cloned().unwrap_or_default();
                *report.messages_per_channel.entry(topic).or_insert(0) += 1;
            }
            Record::Metadata(m) => {
                out.write_metadata(&m).map_err(out_err)?;
                report.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                out.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: Cow::Borrowed(&data),
                })
                .map_err(out_err)?;
                report.attachments += 1;
            }
            Record::DataEnd(_) => {
                report.input_complete = true;
                break;
            }
            // Message indexes, chunk indexes, statistics etc. are rebuilt by the writer.
            _ => {}
        }
    }
    if !report.input_complete && report.stopped_because.is_none() {
        report.stopped_because = Some("end of file before the data end record".into());
    }
    out.finish().map_err(out_err)?;
    drop(out);
    report.bytes_out = std::fs::metadata(path_out)
        .map_err(|e| RecorderError::io(path_out, e))?
        .len();
    if cut < whole.len() {
        // What came before the damage is in `path_out`; say where it stopped.
        return Err(impossible_record(path_in, &whole, cut));
    }
    Ok(report)
}

#[derive(Deserialize)]
struct RawFrameIn<'a> {
    dir: &'a str,
    id: u32,
    extended: bool,
    fd: bool,
    brs: bool,
    esi: bool,
    rtr: bool,
    error: bool,
    len: usize,
    data: &'a str,
    ts_source: TimestampSource,
}

fn parse_hex(s: &str, out: &mut [u8]) -> Option<usize> {
    let b = s.as_bytes();
    if b.len() & 1 != 0 || b.len() / 2 > out.len() {
        return None;
    }
    let nib = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
    for (i, pair) in b.chunks_exact(2).enumerate() {
        out[i] = (nib(pair[0])? << 4) | nib(pair[1])?;
    }
    Some(b.len() / 2)
}

fn frame_from_json(r: &RawFrameIn<'_>) -> Result<(Direction, CanFrame), String> {
    let dir = match r.dir {
        "tx" => Direction::Tx,
        "rx" => Direction::Rx,
        other => return Err(format!("dir {other:?}")),
    };
    let mut data = [0u8; drivers::frame::MAX_DATA_LEN];
    let n = parse_hex(r.data, &mut data).ok_or_else(|| format!("data {:?} is not hex", r.data))?;
    let data = &data[..n];
    let frame = if r.error {
        let mut d = [0u8; 8];
        d[..n.min(8)].copy_from_slice(&data[..n.min(8)]);
        CanFrame::new_error(r.id, &d)
    } else if r.rtr {
        // Note: a remote frame's ID kind follows its value (> 0x7FF: extended).
        CanFrame::new_remote(r.id, r.len as u8).map_err(|e| e.to_string())?
    } else if r.fd {
        let mut f = CanFrame::new_fd(r.id, r.extended, data, r.brs).map_err(|e| e.to_string())?;
        f.set_esi(r.esi);
        f
    } else if r.extended {
        CanFrame::new_extended(r.id, data).map_err(|e| e.to_string())?
    } else {
        CanFrame::new(r.id, data).map_err(|e| e.to_string())?
    };
    Ok((dir, frame))
}

/// Reads every raw frame (`/can/<bus>/frames`) back, in file order. A file
/// cut mid-write is read up to its last complete record.
pub fn read_frames(path: &Path) -> Result<Vec<RecordedFrame>, RecorderError> {
    let mut out = Vec::new();
    for_each_frame(path, |f| out.push(f))?;
    Ok(out)
}

/// Call `f` on every raw frame of the record in file order, without holding
/// the file or the frames in memory (the file is memory-mapped): an hour at
/// 1 kHz is several GB of record. Tolerant of truncation like [`read_frames`].
fn for_each_frame_inner(
    path: &Path,
    f: &mut dyn FnMut(RecordedFrame),
) -> Result<(), RecorderError> {
    let file = std::fs::File::open(path).map_err(|e| RecorderError::io(path, e))?;
    // SAFETY: the record is not modified while it is read (the recorder has finished it).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| RecorderError::io(path, e))?;
    let whole: &[u8] = &map;
    let cut = sane_len(whole);
    let buf = &whole[..cut];
    if buf.len() < mcap::MAGIC.len() || &buf[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(RecorderError::Unreadable {
            path: path.to_path_buf(),
            reason: "no MCAP magic at the start".into(),
        });
    }
    // channel id → bus name (raw frame channels only)
    let mut raw: HashMap<u16, String> = HashMap::new();
    let reader = ChunkFlattener::new_with_options(buf, Options::IgnoreEndMagic.into())
        .map_err(|e| RecorderError::mcap(path, e))?;
    for rec in reader {
        let Ok(rec) = rec else { break };
        match rec {
            Record::Channel(ch) => {
                if let Some(bus) = ch
                    .topic
                    .strip_prefix("/can/")
                    .and_then(|t| t.strip_suffix("/frames"))
                {
                    raw.insert(ch.id, bus.to_string());
                }
            }
            Record::Message { header, data } => {
                let Some(bus) = raw.get(&header.channel_id) else {
                    continue;
                };
                let bad = |reason: String| RecorderError::BadRecord {
                    path: PathBuf::from(path),
                    topic: format!("/can/{bus}/frames"),
                    reason,
                };
                let r: RawFrameIn =
                    serde_json::from_slice(&data).map_err(|e| bad(e.to_string()))?;
                let (dir, frame) = frame_from_json(&r).map_err(bad)?;
                f(RecordedFrame {
                    bus: bus.clone(),
                    dir,
                    frame,
                    wall_ns: header.log_time,
                    mono_ns: header.publish_time,
                    source: r.ts_source,
                });
            }
            Record::DataEnd(_) => break,
            _ => {}
        }
    }
    if cut < whole.len() {
        return Err(impossible_record(path, whole, cut));
    }
    Ok(())
}
