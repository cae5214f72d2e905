//! Reading `.rrd` recordings back with the SDK's chunk store
//! ([`re_chunk_store::ChunkStore::from_rrd_reader`]), for `srcbot rrd …` and tests.
//!
//! A missing, truncated or corrupt file is an [`RrError::Read`] naming the
//! file and what is wrong with it; nothing here panics on file contents.

use std::collections::BTreeSet;
use std::io::Read;
use std::path::{Path, PathBuf};

use re_chunk_store::{ChunkStore, ChunkStoreConfig};
use re_sdk::StoreKind;
use re_sdk::external::arrow::array::{Array, ArrayRef, Float64Array};

use super::RrError;
use super::paths::{SIM_TIME, STEP};

/// The bytes every `.rrd` stream starts with.
const RRD_MAGIC: &[u8; 4] = b"RRF2";
/// A complete stream ends with rerun's `StreamFooter`: its entries, then the
/// magic, `FOOT` and a little-endian u32 entry count (12 bytes).
const FOOTER_TAIL: usize = 12;
const FOOTER_MAGIC: &[u8; 8] = b"RRF2FOOT";
/// The stream header: magic, version, encoding options.
const STREAM_HEADER: usize = 12;
/// A message header: kind (u64) and payload length (u64), little-endian.
const MESSAGE_HEADER: usize = 16;
/// Message kinds the format defines (0 = end of stream .. 3).
const LAST_MESSAGE_KIND: u64 = 3;
/// The message kind that carries Arrow data (rerun's `ArrowMsg`).
const ARROW_MSG_KIND: u64 = 2;
/// An LZ4 block expands at most about 255-fold.
const LZ4_MAX_RATIO: u64 = 255;
/// Largest uncompressed Arrow payload of one message accepted, bytes.
const MAX_ARROW_PAYLOAD: u64 = 4 << 30;
/// One entry of the stream footer, in bytes.
const FOOTER_ENTRY: usize = 20;
/// Largest recording read (from a pipe or device; a regular file is read at
/// its size up to this), bytes.
pub const MAX_RRD_BYTES: u64 = 16 << 30;

/// What a walk over the stream's framing (headers and lengths only, no
/// decoding) found.
#[derive(Debug, PartialEq)]
enum Framing {
    /// One or more complete streams, each ending with its footer, and
    /// nothing after.
    Complete,
    /// The data ends inside a message or before a stream's end marker.
    Truncated,
    /// A message header claims more bytes than the file has left.
    ClaimTooLong { at: usize, len: u64, left: usize },
    /// A message header of a kind the format does not have.
    BadKind { at: usize, kind: u64 },
    /// An end-of-stream marker followed by bytes that are neither its footer
    /// nor a new stream.
    NoFooter { at: usize },
    /// Bytes after the last complete stream that start no new stream.
    Trailing { at: usize, len: usize },
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    b.get(at..at + 8)
        .map(|x| u64::from_le_bytes(x.try_into().unwrap_or([0; 8])))
}

/// Walks the framing of `.rrd` bytes (which start with the magic): every
/// message length is checked against what is left before anything is
/// decoded, so a corrupt header can never make the decoder reserve more than
/// the file holds.
fn framing(b: &[u8], arrow_msgs: &mut Vec<(usize, std::ops::Range<usize>)>) -> Framing {
    let mut pos = 0usize;
    loop {
        // A stream header.
        if b.len() < pos + STREAM_HEADER {
            return Framing::Truncated;
        }
        pos += STREAM_HEADER;
        // Messages up to the end marker.
        loop {
            let (Some(kind), Some(len)) = (u64_at(b, pos), u64_at(b, pos + 8)) else {
                return Framing::Truncated;
            };
            if kind > LAST_MESSAGE_KIND {
                return Framing::BadKind { at: pos, kind };
            }
            let left = b.len() - pos - MESSAGE_HEADER;
            if len > left as u64 {
                return Framing::ClaimTooLong { at: pos, len, left };
            }
            if kind == ARROW_MSG_KIND {
                let start = pos + MESSAGE_HEADER;
                arrow_msgs.push((pos, start..start + len as usize));
            }
            pos += MESSAGE_HEADER + len as usize;
            if kind == 0 {
                break;
            }
        }
        // The stream footer: entries, then magic, `FOOT` and the entry count.
        let footer = (0..=4).find_map(|n: usize| {
            let tail = pos + n * FOOTER_ENTRY;
            let magic = b.get(tail..tail + FOOTER_MAGIC.len())?;
            let count = b.get(tail + 8..tail + FOOTER_TAIL)?;
            let count = u32::from_le_bytes(count.try_into().ok()?) as usize;
            (magic == FOOTER_MAGIC && count == n).then_some(tail + FOOTER_TAIL)
        });
        match footer {
            Some(end) => pos = end,
            // An end marker without its footer: not closed properly.
            None if pos == b.len() => return Framing::Truncated,
            None if b[pos..].starts_with(RRD_MAGIC) => continue,
            None => return Framing::NoFooter { at: pos },
        }
        if pos == b.len() {
            return Framing::Complete;
        }
        if !b[pos..].starts_with(RRD_MAGIC) {
            return Framing::Trailing {
                at: pos,
                len: b.len() - pos,
            };
        }
    }
}

/// A protobuf varint at `*pos`, advancing it.
fn varint(b: &[u8], pos: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*pos)?;
        *pos += 1;
        v |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

/// The size fields of an `ArrowMsg` protobuf (compression = field 2,
/// uncompressed size = 3, payload = 5), read with the protobuf wire format
/// alone; `None` when the bytes are not a protobuf message.
fn arrow_msg_fields(b: &[u8]) -> Option<(u64, u64, &[u8])> {
    let (mut compression, mut size, mut payload) = (0, 0, &b[..0]);
    let mut pos = 0;
    while pos < b.len() {
        let key = varint(b, &mut pos)?;
        let tag = key >> 3;
        match key & 7 {
            0 => {
                let v = varint(b, &mut pos)?;
                match tag {
                    2 => compression = v,
                    3 => size = v,
                    _ => {}
                }
            }
            1 => pos = pos.checked_add(8)?,
            2 => {
                let len = usize::try_from(varint(b, &mut pos)?).ok()?;
                let end = pos.checked_add(len)?;
                let field = b.get(pos..end)?;
                if tag == 5 {
                    payload = field;
                }
                pos = end;
            }
            5 => pos = pos.checked_add(4)?,
            _ => return None,
        }
    }
    (pos == b.len()).then_some((compression, size, payload))
}

/// Why an `ArrowMsg` of a recording was refused before decoding
/// ([`check_arrow_sizes`]). The message continues `the message at byte N `.
#[derive(Debug, thiserror::Error)]
pub enum ArrowSizeError {
    /// The bytes are not a protobuf `ArrowMsg`.
    #[error("is not a valid Arrow message")]
    NotArrow,
    /// The uncompressed size claimed is more than LZ4 can expand the
    /// payload to.
    #[error("claims {size} bytes uncompressed from {compressed} compressed (at most {most})")]
    Uncompressed {
        /// The uncompressed size claimed, bytes.
        size: u64,
        /// The compressed payload's size, bytes.
        compressed: usize,
        /// The most the payload can expand to, bytes.
        most: u64,
    },
    /// The LZ4 payload does not decompress.
    #[error("does not decompress: {0}")]
    Decompress(lz4_flex::block::DecompressError),
    /// An Arrow IPC message's header is longer than the bytes that follow.
    #[error("holds an Arrow message whose header claims {len} bytes, but only {left} follow")]
    Header {
        /// The header length claimed, bytes.
        len: usize,
        /// The bytes that follow, bytes.
        left: usize,
    },
    /// An Arrow IPC message's body is negative or longer than the bytes
    /// that follow.
    #[error("holds an Arrow message whose body claims {body} bytes, but only {left} follow")]
    Body {
        /// The body length claimed, bytes.
        body: i64,
        /// The bytes that follow, bytes.
        left: usize,
    },
}

/// Checks the sizes that rerun's decoder and Arrow's IPC reader allocate
/// without checking: the uncompressed size an `ArrowMsg` claims (at most what
/// LZ4 can expand its payload to) and the header and body lengths of every
/// Arrow IPC message in the payload (at most the bytes that follow). A
/// corrupt size would otherwise make them allocate it (and abort the process
/// when that fails).
fn check_arrow_sizes(msg: &[u8]) -> Result<(), ArrowSizeError> {
    let (compression, size, payload) = arrow_msg_fields(msg).ok_or(ArrowSizeError::NotArrow)?;
    let decompressed;
    let ipc: &[u8] = match compression {
        // Lz4 in rerun's `Compression`; 0 and 1 are unspecified and none.
        2 => {
            let most = (payload.len() as u64 * LZ4_MAX_RATIO + 64).min(MAX_ARROW_PAYLOAD);
            if size > most {
                return Err(ArrowSizeError::Uncompressed {
                    size,
                    compressed: payload.len(),
                    most,
                });
            }
            let mut out = vec![0u8; size as usize];
            lz4_flex::block::decompress_into(payload, &mut out)
                .map_err(ArrowSizeError::Decompress)?;
            decompressed = out;
            &decompressed
        }
        _ => payload,
    };
    // Arrow IPC stream: [0xFFFFFFFF] metadata length (u32), the flatbuffer
    // `Message`, then its body of `bodyLength` bytes; length 0 ends it.
    let u32_at = |at: usize| {
        ipc.get(at..at + 4)
            .map(|x| u32::from_le_bytes([x[0], x[1], x[2], x[3]]) as usize)
    };
    let mut pos = 0;
    while let Some(mut len) = u32_at(pos) {
        pos += 4;
        if len == 0xffff_ffff {
            let Some(l) = u32_at(pos) else { break };
            len = l;
            pos += 4;
        }
        if len == 0 {
            break;
        }
        let Some(meta) = ipc.get(pos..pos.saturating_add(len)) else {
            return Err(ArrowSizeError::Header {
                len,
                left: ipc.len() - pos.min(ipc.len()),
            });
        };
        pos += len;
        // A header that is not a valid flatbuffer is left to the decoder,
        // which rejects it.
        let Ok(m) = re_sdk::external::arrow::ipc::root_as_message(meta) else {
            break;
        };
        let body = m.bodyLength();
        let left = ipc.len() - pos;
        if body < 0 || body as u64 > left as u64 {
            return Err(ArrowSizeError::Body { body, left });
        }
        pos += body as usize;
    }
    Ok(())
}

/// One logged row of one component: where, when and what.
#[derive(Clone, Debug)]
pub struct Row {
    /// Entity path without the leading `/`, e.g. `world/robot/tip`.
    pub entity: String,
    /// Component, e.g. `Scalars:scalars`.
    pub component: String,
    /// Step index, if logged on the `step` timeline.
    pub step: Option<i64>,
    /// Simulated time in ns, if logged on the `sim_time` timeline; `None` for
    /// static data.
    pub sim_time_ns: Option<i64>,
    /// The logged batch (an Arrow array of the component's type).
    pub value: ArrayRef,
}

/// A scalar sample read back.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarSample {
    /// Simulated time, s (rerun keeps whole ns).
    pub t: f64,
    /// Simulated time as stored, ns.
    pub t_ns: i64,
    /// Step index, if logged.
    pub step: Option<i64>,
    /// The scalars of that row (e.g. `[x, y, z]`).
    pub values: Vec<f64>,
}

/// A recording loaded in memory.
pub struct Recording {
    path: PathBuf,
    stores: Vec<ChunkStore>,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("path", &self.path)
            .field("stores", &self.stores.len())
            .finish()
    }
}

fn read_err(path: &Path, reason: impl Into<String>) -> RrError {
    RrError::Read {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

impl Recording {
    /// Loads the `.rrd` file at `path`. The first bytes are checked before
    /// the rest is read, and at most [`MAX_RRD_BYTES`] are read, so a device
    /// or pipe (`/dev/zero`) is rejected at once instead of read without end.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RrError> {
        let path = path.as_ref();
        let cannot = |e: std::io::Error| read_err(path, format!("cannot read: {e}"));
        let mut f = std::fs::File::open(path).map_err(cannot)?;
        let mut bytes = Vec::new();
        (&mut f)
            .take(RRD_MAGIC.len() as u64)
            .read_to_end(&mut bytes)
            .map_err(cannot)?;
        if bytes.as_slice() != RRD_MAGIC {
            return Err(read_err(
                path,
                "not a rerun recording (.rrd): the file does not start with the RRD header",
            ));
        }
        f.take(MAX_RRD_BYTES)
            .read_to_end(&mut bytes)
            .map_err(cannot)?;
        if bytes.len() as u64 > MAX_RRD_BYTES {
            return Err(read_err(
                path,
                format!("larger than {} GiB: not read", MAX_RRD_BYTES >> 30),
            ));
        }
        Self::from_bytes(&bytes, path)
    }

    /// Loads a recording from its bytes; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, RrError> {
        if bytes.len() < RRD_MAGIC.len() || &bytes[..RRD_MAGIC.len()] != RRD_MAGIC {
            return Err(read_err(
                path,
                "not a rerun recording (.rrd): the file does not start with the RRD header",
            ));
        }
        // The SDK's decoder stops quietly at a message cut short, so a
        // truncated file would read as a shorter run: require the footer that
        // a closed recording ends with, and check every message length
        // against the bytes left before decoding.
        let tail = &bytes[bytes.len().saturating_sub(FOOTER_TAIL)..];
        let ends_with_footer =
            tail.len() == FOOTER_TAIL && &tail[..FOOTER_MAGIC.len()] == FOOTER_MAGIC;
        let truncated = || {
            read_err(
                path,
                "truncated recording: it does not end with the RRD stream footer \
                 (cut short, or still being written by a recorder that was not closed)",
            )
        };
        let mut arrow_msgs = Vec::new();
        match framing(bytes, &mut arrow_msgs) {
            Framing::Complete if ends_with_footer => {}
            Framing::Complete | Framing::Truncated => return Err(truncated()),
            Framing::ClaimTooLong { .. } | Framing::NoFooter { .. } if !ends_with_footer => {
                return Err(truncated());
            }
            Framing::ClaimTooLong { at, len, left } => {
                return Err(read_err(
                    path,
                    format!(
                        "corrupt recording: the message header at byte {at} claims {len} bytes, but only {left} follow"
                    ),
                ));
            }
            Framing::BadKind { at, kind } => {
                return Err(read_err(
                    path,
                    format!(
                        "corrupt recording: the message header at byte {at} has kind {kind}, expected 0..={LAST_MESSAGE_KIND}"
                    ),
                ));
            }
            Framing::NoFooter { at } => {
                return Err(read_err(
                    path,
                    format!(
                        "corrupt recording: the end-of-stream marker before byte {at} is not followed by the stream footer"
                    ),
                ));
            }
            Framing::Trailing { at, len } => {
                return Err(read_err(
                    path,
                    format!(
                        "{len} bytes of trailing data after the recording's end at byte {at} (something was appended to a complete recording); remove them or re-record"
                    ),
                ));
            }
        }
        for (at, range) in arrow_msgs {
            check_arrow_sizes(&bytes[range]).map_err(|why| {
                read_err(
                    path,
                    format!("corrupt recording: the message at byte {at} {why}"),
                )
            })?;
        }
        let config = ChunkStoreConfig::ALL_DISABLED;
        // The decoder reports bad input as errors; the catch is a last line of
        // defence so that a malformed file can never abort a srcbot command.
        let decoded = std::panic::catch_unwind(|| {
            let mut reader: &[u8] = bytes;
            ChunkStore::from_rrd_reader(&config, &mut reader as &mut dyn Read)
        });
        let stores = match decoded {
            Ok(Ok(stores)) => stores,
            Ok(Err(e)) => {
                return Err(read_err(
                    path,
                    format!("corrupt recording: {}", error_chain(&e)),
                ));
            }
            Err(_) => return Err(read_err(path, "corrupt recording: the decoder gave up")),
        };
        let stores: Vec<ChunkStore> = stores
            .into_iter()
            .filter(|(id, _)| id.kind() == StoreKind::Recording)
            .map(|(_, s)| s)
            .collect();
        if stores.is_empty() {
            return Err(read_err(
                path,
                "corrupt recording: no readable recording data in it",
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            stores,
        })
    }

    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of recordings (stores) in the file.
    pub fn num_recordings(&self) -> usize {
        self.stores.len()
    }

    /// Every entity path with data, without the leading `/`, sorted.
    /// Entities starting with `__` (rerun's own, e.g. the recording
    /// properties) are left out.
    pub fn entity_paths(&self) -> BTreeSet<String> {
        let mut set = BTreeSet::new();
        for s in &self.stores {
            for chunk in s.iter_physical_chunks() {
                let p = entity_string(chunk.entity_path());
                if !p.starts_with("__") {
                    set.insert(p);
                }
            }
        }
        set
    }

    /// Every row of every component, in the order chunks are stored.
    pub fn rows(&self) -> Vec<Row> {
        let mut out = Vec::new();
        for s in &self.stores {
            for chunk in s.iter_physical_chunks() {
                let entity = entity_string(chunk.entity_path());
                let mut step = None;
                let mut time = None;
                for (name, col) in chunk.timelines() {
                    match name.as_str() {
                        STEP => step = Some(col.times_raw().to_vec()),
                        SIM_TIME => time = Some(col.times_raw().to_vec()),
                        _ => {}
                    }
                }
                for (component, column) in chunk.components().iter() {
                    let list = &column.list_array;
                    for i in 0..list.len() {
                        if list.is_null(i) {
                            continue;
                        }
                        out.push(Row {
                            entity: entity.clone(),
                            component: component.to_string(),
                            step: step.as_ref().and_then(|v| v.get(i).copied()),
                            sim_time_ns: time.as_ref().and_then(|v| v.get(i).copied()),
                            value: list.value(i),
                        });
                    }
                }
            }
        }
        out
    }

    /// The scalars logged at `entity` (e.g. `world/robot/tip`), sorted by
    /// time then step.
    pub fn scalars(&self, entity: &str) -> Vec<ScalarSample> {
        let entity = entity.trim_matches('/');
        let mut out: Vec<ScalarSample> = self
            .rows()
            .into_iter()
            .filter(|r| r.entity == entity && r.component.ends_with(":scalars"))
            .filter_map(|r| {
                let t_ns = r.sim_time_ns?;
                let a = r.value.as_any().downcast_ref::<Float64Array>()?;
                Some(ScalarSample {
                    t: t_ns as f64 / 1e9,
                    t_ns,
                    step: r.step,
                    values: a.values().to_vec(),
                })
            })
            .collect();
        out.sort_by_key(|s| (s.t_ns, s.step));
        out
    }

    /// First and last time logged on `timeline` (raw: ns for `sim_time`,
    /// the index for `step`), over all entities.
    pub fn time_range(&self, timeline: &str) -> Option<(i64, i64)> {
        let mut range: Option<(i64, i64)> = None;
        for s in &self.stores {
            for chunk in s.iter_physical_chunks() {
                for (name, col) in chunk.timelines() {
                    if name.as_str() != timeline {
                        continue;
                    }
                    for &t in col.times_raw() {
                        range = Some(match range {
                            None => (t, t),
                            Some((a, b)) => (a.min(t), b.max(t)),
                        });
                    }
                }
            }
        }
        range
    }
}

fn entity_string(p: &re_sdk::EntityPath) -> String {
    p.to_string().trim_start_matches('/').to_string()
}

/// An error and its causes on one line, leaving out causes that the message
/// before already quotes (the SDK's errors often embed their source).
fn error_chain(e: &anyhow::Error) -> String {
    let mut out: Vec<String> = Vec::new();
    for cause in e.chain() {
        let msg = cause.to_string();
        if !out.last().is_some_and(|prev| prev.contains(&msg)) {
            out.push(msg);
        }
    }
    out.join(": ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use re_sdk::external::arrow::ipc::writer::StreamWriter;
    use re_sdk::external::arrow::record_batch::RecordBatch;
    use std::sync::Arc;

    fn push_varint(out: &mut Vec<u8>, mut v: u64) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }

    /// An `ArrowMsg` protobuf: compression (field 2), uncompressed size (3),
    /// payload (5).
    fn arrow_msg(compression: u64, size: u64, payload: &[u8]) -> Vec<u8> {
        let mut m = vec![0x10];
        push_varint(&mut m, compression);
        m.push(0x18);
        push_varint(&mut m, size);
        m.push(0x2a);
        push_varint(&mut m, payload.len() as u64);
        m.extend_from_slice(payload);
        m
    }

    /// An Arrow IPC stream of one batch of four f64 (a schema message with
    /// an empty body, then a batch with a 32-byte body).
    fn ipc_stream() -> Vec<u8> {
        let col: ArrayRef = Arc::new(Float64Array::from(vec![1.0, 2.0, 3.0, 4.0]));
        let batch = RecordBatch::try_from_iter(vec![("x", col)]).unwrap();
        let mut out = Vec::new();
        let mut w = StreamWriter::try_new(&mut out, &batch.schema()).unwrap();
        w.write(&batch).unwrap();
        w.finish().unwrap();
        drop(w);
        out
    }

    /// An LZ4 payload that claims 2⁶⁰ bytes uncompressed from 4 is refused
    /// before anything is allocated (reference: LZ4's 255-fold bound).
    #[test]
    fn an_impossible_uncompressed_size_is_refused() {
        let e = check_arrow_sizes(&arrow_msg(2, 1 << 60, &[0; 4])).unwrap_err();
        assert!(
            matches!(
                e,
                ArrowSizeError::Uncompressed {
                    size: 1152921504606846976,
                    compressed: 4,
                    most: 1084
                }
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "claims 1152921504606846976 bytes uncompressed from 4 compressed (at most 1084)"
        );
    }

    /// A real IPC stream passes; the same stream with its batch's
    /// `bodyLength` raised to 2⁵⁰ is refused, naming the claim (reference:
    /// the bytes that follow the header).
    #[test]
    fn an_arrow_body_longer_than_the_message_is_refused() {
        let ipc = ipc_stream();
        check_arrow_sizes(&arrow_msg(1, 0, &ipc)).expect("a real stream passes");
        // The batch header: the second message; its bodyLength is an i64
        // in the flatbuffer, found by value and patched.
        let meta_len = |at: usize| u32::from_le_bytes(ipc[at..at + 4].try_into().unwrap()) as usize;
        let first = 8 + meta_len(4);
        let batch_meta = first + 8..first + 8 + meta_len(first + 4);
        let body = re_sdk::external::arrow::ipc::root_as_message(&ipc[batch_meta.clone()])
            .unwrap()
            .bodyLength();
        assert!(body > 0, "the batch has a body");
        // The value may also be a buffer length: patch the occurrence that
        // changes bodyLength.
        let huge = 1i64 << 50;
        let bad = (batch_meta.start..batch_meta.end - 8)
            .filter(|&at| ipc[at..at + 8] == body.to_le_bytes())
            .map(|at| {
                let mut b = ipc.clone();
                b[at..at + 8].copy_from_slice(&huge.to_le_bytes());
                b
            })
            .find(|b| {
                re_sdk::external::arrow::ipc::root_as_message(&b[batch_meta.clone()])
                    .is_ok_and(|m| m.bodyLength() == huge)
            })
            .expect("bodyLength found");
        let e = check_arrow_sizes(&arrow_msg(1, 0, &bad)).unwrap_err();
        assert!(
            matches!(
                e,
                ArrowSizeError::Body {
                    body: 1125899906842624,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(
            e.to_string().contains("body claims 1125899906842624 bytes"),
            "{e}"
        );
    }

    /// A header length beyond the payload is refused (reference: the bytes
    /// that follow it).
    #[test]
    fn an_arrow_header_longer_than_the_message_is_refused() {
        let mut ipc = ipc_stream();
        ipc[4..8].copy_from_slice(&0x7000_0000u32.to_le_bytes());
        let e = check_arrow_sizes(&arrow_msg(1, 0, &ipc)).unwrap_err();
        assert!(
            matches!(
                e,
                ArrowSizeError::Header {
                    len: 1879048192,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(
            e.to_string().contains("header claims 1879048192 bytes"),
            "{e}"
        );
    }

    /// Bytes that are not a protobuf message are refused as such.
    #[test]
    fn a_payload_that_is_not_protobuf_is_refused() {
        let e = check_arrow_sizes(&[0x0f, 0xff]).unwrap_err();
        assert!(matches!(e, ArrowSizeError::NotArrow), "{e:?}");
        assert_eq!(e.to_string(), "is not a valid Arrow message");
    }
}
