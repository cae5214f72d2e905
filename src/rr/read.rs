//! Reading `.rrd` recordings back with the SDK's chunk store
//! ([`rerun::ChunkStore::from_rrd_reader`]), for `srcbot rrd …` and tests.
//!
//! A missing, truncated or corrupt file is an [`RrError::Read`] naming the
//! file and what is wrong with it; nothing here panics on file contents.

use std::collections::BTreeSet;
use std::io::Read;
use std::path::{Path, PathBuf};

use rerun::external::arrow::array::{Array, ArrayRef, Float64Array};
use rerun::{ChunkStore, ChunkStoreConfig, StoreKind};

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
fn framing(b: &[u8]) -> Framing {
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
        match framing(bytes) {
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

fn entity_string(p: &rerun::EntityPath) -> String {
    p.to_string().trim_start_matches('/').to_string()
}

/// An error and its causes on one line, leaving out causes that the message
/// before already quotes (the SDK's errors often embed their source).
fn error_chain(e: &rerun::external::anyhow::Error) -> String {
    let mut out: Vec<String> = Vec::new();
    for cause in e.chain() {
        let msg = cause.to_string();
        if !out.last().is_some_and(|prev| prev.contains(&msg)) {
            out.push(msg);
        }
    }
    out.join(": ")
}
