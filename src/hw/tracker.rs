//! A measured position stream: guider positions from an external tracker
//! (camera, motion capture), read from a CSV file that grows while it is
//! written or from UDP datagrams.
//!
//! Line format (docs/hardware.md): a header line `t,g<i>_x,g<i>_y,g<i>_z,...`
//! (any guiders, each with all three coordinates, any order; it may be
//! repeated, e.g. by a UDP sender every second), then one line per sample:
//! the tracker's time in s, then the coordinates in m, comma-separated. Lines
//! starting with `#` and blank lines are skipped. Timestamps are kept as sent
//! (the tracker's clock); [`clock_offset`] estimates that clock against the
//! bridge's. A line that is out of order (time not after the previous
//! sample), a duplicate (same time), non-numeric, truncated (fewer fields
//! than the header), or a sample before any header is counted and skipped;
//! the first bad line gives one warning on stderr, later ones are only
//! counted. Nothing in a stream can make the reader fail.

use std::io::{Read, Seek, SeekFrom};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

/// One tracker sample.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionSample {
    /// Time as the tracker sent it, s (tracker clock).
    pub t: f64,
    /// (guider 1-based, position m) for each guider of the header.
    pub guiders: Vec<(usize, [f64; 3])>,
}

/// Lines skipped, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BadLines {
    /// Time earlier than the previous sample's.
    pub out_of_order: u64,
    /// Time equal to the previous sample's.
    pub duplicated: u64,
    /// A field that is not a finite number.
    pub non_numeric: u64,
    /// Fewer or more fields than the header names.
    pub truncated: u64,
    /// A sample before any header, or a header that cannot be read or
    /// names a guider the robot does not have.
    pub no_header: u64,
    /// A coordinate farther than [`MAX_POSITION_M`] from the origin, or a
    /// time beyond [`MAX_TIME_S`].
    pub out_of_range: u64,
}

/// Largest coordinate a sample may have, m: a tracker's working volume is
/// metres, so anything farther is a unit mistake or garbage.
pub const MAX_POSITION_M: f64 = 100.0;
/// Largest magnitude of a sample's time, s: about 317 years, so that a
/// Unix clock in s (1.7·10⁹) passes and one in ms or ns does not.
pub const MAX_TIME_S: f64 = 1e10;

impl BadLines {
    /// All skipped lines.
    pub fn total(&self) -> u64 {
        self.out_of_order
            + self.duplicated
            + self.non_numeric
            + self.truncated
            + self.no_header
            + self.out_of_range
    }
}

/// Incremental parser of the stream; feed it bytes as they come.
#[derive(Clone, Debug, Default)]
pub struct TrackerParser {
    /// Per header column after `t`: (guider, axis 0..3).
    columns: Option<Vec<(usize, usize)>>,
    guiders: Vec<usize>,
    partial: String,
    last_t: Option<f64>,
    bad: BadLines,
    warned: bool,
    source: String,
    samples: Vec<PositionSample>,
    /// The robot's guider count: a header naming a guider above it is
    /// refused (None: any guider).
    max_guider: Option<usize>,
}

/// Per header column after `t`: (guider, axis 0..3); and the guiders.
type Header = (Vec<(usize, usize)>, Vec<usize>);

/// What the tracker's header must look like, for its warning.
const HEADER_FORM: &str = "header not `t,g<i>_x,g<i>_y,g<i>_z,...`";

/// Why a tracker header line was refused ([`parse_header`]): the reason
/// of the warning for the lines skipped under it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum HeaderError {
    /// The first column is not `t`.
    #[error("{HEADER_FORM}")]
    NoTime,
    /// A column is no column name of the grammar.
    #[error("{HEADER_FORM}: {0}")]
    Column(crate::csvio::ColumnError),
    /// A column names something other than a guider's x, y or z.
    #[error("{HEADER_FORM}: column `{0}` is no position")]
    NotPosition(String),
    /// A column appears twice.
    #[error("{HEADER_FORM}: column `{0}` appears twice")]
    Twice(String),
    /// No guider is named, or a guider lacks one of x, y and z.
    #[error("{HEADER_FORM}: expected x, y and z of each guider named")]
    Incomplete,
}

/// The columns of a header line ([`crate::csvio::Column`]): `t`, then
/// position columns, each guider with all three.
fn parse_header(line: &str) -> Result<Header, HeaderError> {
    use crate::csvio::{Column, GuiderField};
    let mut cols = Vec::new();
    let mut fields = line.split(',').map(str::trim);
    if fields.next() != Some("t") {
        return Err(HeaderError::NoTime);
    }
    for f in fields {
        let (g, a) = match Column::parse(f) {
            Ok(Column::Guider(g, GuiderField::X)) => (g, 0),
            Ok(Column::Guider(g, GuiderField::Y)) => (g, 1),
            Ok(Column::Guider(g, GuiderField::Z)) => (g, 2),
            Ok(_) => return Err(HeaderError::NotPosition(f.to_owned())),
            Err(e) => return Err(HeaderError::Column(e)),
        };
        if cols.contains(&(g, a)) {
            return Err(HeaderError::Twice(f.to_owned()));
        }
        cols.push((g, a));
    }
    let mut guiders: Vec<usize> = cols.iter().map(|c| c.0).collect();
    guiders.sort_unstable();
    guiders.dedup();
    // Every guider needs x, y and z.
    if guiders.is_empty() || cols.len() != 3 * guiders.len() {
        return Err(HeaderError::Incomplete);
    }
    Ok((cols, guiders))
}

impl TrackerParser {
    /// A parser; `source` names the stream in its warning.
    pub fn new(source: &str) -> Self {
        Self {
            source: source.to_owned(),
            ..Self::default()
        }
    }

    /// A parser for a robot of `guiders` guiders: a header that names a
    /// guider above that is skipped, and so are the samples under it.
    pub fn for_robot(source: &str, guiders: usize) -> Self {
        Self {
            max_guider: Some(guiders),
            ..Self::new(source)
        }
    }

    /// The stream starts again from its beginning (a file truncated and
    /// rewritten, or another file put at its path): the samples read so far
    /// belong to the old stream and are dropped, with the header and the
    /// partial line.
    pub fn restart(&mut self) {
        self.columns = None;
        self.guiders.clear();
        self.partial.clear();
        self.last_t = None;
        self.samples.clear();
        eprintln!(
            "srcbot: tracker {}: the file was rewritten: reading it again from its start",
            self.source
        );
    }

    /// Bytes as they arrived; complete lines are parsed, a trailing partial
    /// line waits for the rest.
    pub fn feed(&mut self, bytes: &[u8]) {
        self.partial.push_str(&String::from_utf8_lossy(bytes));
        while let Some(i) = self.partial.find('\n') {
            let line: String = self.partial.drain(..=i).collect();
            self.line(line.trim_end_matches(['\n', '\r']));
        }
    }

    /// One whole datagram (UDP): its lines, the last one complete even
    /// without a newline.
    pub fn feed_datagram(&mut self, bytes: &[u8]) {
        self.feed(bytes);
        self.finish();
    }

    /// The stream ended: a partial line left over is truncated.
    pub fn finish(&mut self) {
        if !self.partial.trim().is_empty() {
            let line = std::mem::take(&mut self.partial);
            self.line(line.trim_end_matches('\r'));
        }
        self.partial.clear();
    }

    fn skip(&mut self, why: &str, line: &str, count: fn(&mut BadLines) -> &mut u64) {
        *count(&mut self.bad) += 1;
        if !self.warned {
            self.warned = true;
            let shown: String = line.chars().take(80).collect();
            eprintln!(
                "srcbot: tracker {}: skipping a line ({why}): `{shown}`; further bad lines are counted, not shown",
                self.source
            );
        }
    }

    fn line(&mut self, line: &str) {
        // A byte-order mark (an editor's, at the file's start) is not text.
        let l = line.trim().trim_start_matches('\u{feff}').trim_start();
        if l.is_empty() || l.starts_with('#') {
            return;
        }
        if l.starts_with('t') {
            match parse_header(l) {
                Ok((_, g))
                    if self
                        .max_guider
                        .is_some_and(|n| g.last().is_some_and(|&top| top > n)) =>
                {
                    // Its samples are skipped as samples without a header.
                    self.columns = None;
                    let n = self.max_guider.unwrap_or(0);
                    let top = g.last().copied().unwrap_or(0);
                    self.skip(
                        &format!("header names guider {top}, the robot has guiders 1 to {n}"),
                        l,
                        |b| &mut b.no_header,
                    );
                }
                Ok((c, g)) => {
                    self.columns = Some(c);
                    self.guiders = g;
                }
                Err(why) => self.skip(&why.to_string(), l, |b| &mut b.no_header),
            }
            return;
        }
        let Some(cols) = &self.columns else {
            self.skip("sample before any header", l, |b| &mut b.no_header);
            return;
        };
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() != cols.len() + 1 {
            self.skip("wrong number of fields", l, |b| &mut b.truncated);
            return;
        }
        let mut vals = Vec::with_capacity(fields.len());
        for f in &fields {
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => vals.push(v),
                _ => {
                    self.skip("not a number", l, |b| &mut b.non_numeric);
                    return;
                }
            }
        }
        let t = vals[0];
        if t.abs() > MAX_TIME_S || vals[1..].iter().any(|v| v.abs() > MAX_POSITION_M) {
            self.skip(
                "a time beyond 1e10 s or a coordinate beyond 100 m (expected s and m)",
                l,
                |b| &mut b.out_of_range,
            );
            return;
        }
        if let Some(last) = self.last_t {
            if t == last {
                self.skip("duplicate time", l, |b| &mut b.duplicated);
                return;
            }
            if t < last {
                self.skip("time before the previous sample's", l, |b| {
                    &mut b.out_of_order
                });
                return;
            }
        }
        let mut guiders: Vec<(usize, [f64; 3])> =
            self.guiders.iter().map(|&g| (g, [0.0; 3])).collect();
        for (&(g, a), v) in cols.iter().zip(&vals[1..]) {
            if let Some(e) = guiders.iter_mut().find(|e| e.0 == g) {
                e.1[a] = *v;
            }
        }
        self.last_t = Some(t);
        self.samples.push(PositionSample { t, guiders });
    }

    /// Lines skipped so far.
    pub fn bad_lines(&self) -> BadLines {
        self.bad
    }

    /// Samples read so far.
    pub fn samples(&self) -> &[PositionSample] {
        &self.samples
    }
}

/// Where a position stream comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum TrackerSource {
    /// A CSV file, followed as it grows (`tail -f`).
    File(PathBuf),
    /// UDP datagrams of lines, received at this local address.
    Udp(SocketAddr),
}

/// Why a tracker source was refused ([`TrackerSource`]'s `FromStr`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SourceError {
    /// The text is empty.
    #[error("empty tracker source")]
    Empty,
    /// The address after `udp://` is not `HOST:PORT`.
    #[error("`{text}`: expected udp://HOST:PORT ({err})")]
    BadUdp {
        /// The source as written.
        text: String,
        /// Why the address does not parse.
        err: std::net::AddrParseError,
    },
}

impl std::str::FromStr for TrackerSource {
    type Err = SourceError;
    /// `udp://HOST:PORT` (listen there) or a file path.
    fn from_str(s: &str) -> Result<Self, SourceError> {
        match s.strip_prefix("udp://") {
            Some(a) => a
                .parse()
                .map(TrackerSource::Udp)
                .map_err(|err| SourceError::BadUdp {
                    text: s.to_owned(),
                    err,
                }),
            None if s.is_empty() => Err(SourceError::Empty),
            None => Ok(TrackerSource::File(PathBuf::from(s))),
        }
    }
}

/// A background reader of a position stream.
pub struct TrackerReader {
    parser: Arc<Mutex<TrackerParser>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// How often a followed file is polled for new bytes.
pub const FILE_POLL: Duration = Duration::from_millis(10);

fn lock(p: &Mutex<TrackerParser>) -> MutexGuard<'_, TrackerParser> {
    p.lock().unwrap_or_else(|e| e.into_inner())
}

impl TrackerReader {
    /// Starts reading `source` in a thread (`srcbot-tracker`). A file that
    /// does not exist yet is waited for; a UDP address that cannot be bound
    /// is an error.
    pub fn start(source: TrackerSource) -> std::io::Result<Self> {
        Self::start_with(source, None)
    }

    /// [`TrackerReader::start`] for a robot of `guiders` guiders (see
    /// [`TrackerParser::for_robot`]).
    pub fn start_for_robot(source: TrackerSource, guiders: usize) -> std::io::Result<Self> {
        Self::start_with(source, Some(guiders))
    }

    fn start_with(source: TrackerSource, guiders: Option<usize>) -> std::io::Result<Self> {
        let name = match &source {
            TrackerSource::File(p) => p.display().to_string(),
            TrackerSource::Udp(a) => format!("udp://{a}"),
        };
        let parser = Arc::new(Mutex::new(match guiders {
            Some(n) => TrackerParser::for_robot(&name, n),
            None => TrackerParser::new(&name),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (p, s) = (parser.clone(), stop.clone());
        let thread = match source {
            TrackerSource::Udp(addr) => {
                let sock = UdpSocket::bind(addr)?;
                sock.set_read_timeout(Some(Duration::from_millis(20)))?;
                std::thread::Builder::new()
                    .name("srcbot-tracker".into())
                    .spawn(move || {
                        let mut buf = vec![0u8; 65536];
                        while !s.load(Ordering::Relaxed) {
                            if let Ok(n) = sock.recv(&mut buf) {
                                lock(&p).feed_datagram(&buf[..n]);
                            }
                        }
                    })?
            }
            TrackerSource::File(path) => std::thread::Builder::new()
                .name("srcbot-tracker".into())
                .spawn(move || {
                    let mut file: Option<Followed> = None;
                    let mut buf = vec![0u8; 65536];
                    loop {
                        let stopping = s.load(Ordering::Relaxed);
                        if file.is_none() {
                            file = Followed::open(&path);
                        }
                        if let Some(f) = file.as_mut()
                            && !f.still_the_same(&path)
                        {
                            // Rewritten or replaced: its samples start
                            // again, from the file now at the path.
                            lock(&p).restart();
                            file = Followed::open(&path);
                        }
                        if let Some(f) = file.as_mut() {
                            f.read_new(&mut buf, |bytes| lock(&p).feed(bytes));
                        }
                        if stopping {
                            lock(&p).finish();
                            return;
                        }
                        std::thread::sleep(FILE_POLL);
                    }
                })?,
        };
        Ok(Self {
            parser,
            stop,
            thread: Some(thread),
        })
    }

    /// Samples read so far (copies).
    pub fn samples(&self) -> Vec<PositionSample> {
        lock(&self.parser).samples().to_vec()
    }

    /// Lines skipped so far.
    pub fn bad_lines(&self) -> BadLines {
        lock(&self.parser).bad_lines()
    }

    /// Reads what is left (a file: to its end now) and stops the thread;
    /// the samples stay readable.
    pub fn stop(&mut self) {
        self.stop_thread();
    }

    /// Reads what is left, stops the thread and returns the parser.
    pub fn finish(mut self) -> TrackerParser {
        self.stop_thread();
        lock(&self.parser).clone()
    }

    fn stop_thread(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for TrackerReader {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

/// Bytes kept of a followed file's start and of the end of what was read,
/// to tell a file that grew from one rewritten in place.
const FOLLOW_CHECK: usize = 4096;

/// A file followed as it grows, with what it takes to notice that it was
/// rewritten rather than appended to.
struct Followed {
    file: std::fs::File,
    /// The file's (device, inode) when opened (Unix), to notice another
    /// file put at the path (renamed over it, or deleted and created).
    id: Option<(u64, u64)>,
    /// Bytes read so far.
    pos: u64,
    /// The first [`FOLLOW_CHECK`] bytes read (fewer while the file is shorter).
    head: Vec<u8>,
    /// The last [`FOLLOW_CHECK`] bytes read, ending at `pos`.
    tail: Vec<u8>,
}

#[cfg(unix)]
fn file_id(m: &std::fs::Metadata) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    Some((m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn file_id(_: &std::fs::Metadata) -> Option<(u64, u64)> {
    None
}

impl Followed {
    /// The file at `path`, from its start; None while there is none.
    fn open(path: &std::path::Path) -> Option<Self> {
        let file = std::fs::File::open(path).ok()?;
        let id = file.metadata().ok().as_ref().and_then(file_id);
        Some(Self {
            file,
            id,
            pos: 0,
            head: Vec::new(),
            tail: Vec::new(),
        })
    }

    /// Whether the bytes at `at` in the file are `want`.
    fn holds(&mut self, at: u64, want: &[u8]) -> bool {
        let mut got = vec![0u8; want.len()];
        self.file.seek(SeekFrom::Start(at)).is_ok()
            && self.file.read_exact(&mut got).is_ok()
            && got == want
    }

    /// Whether the file at `path` is still the one read so far, with what
    /// was read still in it: the same file (not another one put at the
    /// path), not shorter than what was read, and the same bytes at its
    /// start and just before the read position. A file truncated and
    /// rewritten differs in one of these, whatever its new size (a new
    /// header, or new times in the first or the last lines read). While
    /// the path is gone, the open file is kept.
    fn still_the_same(&mut self, path: &std::path::Path) -> bool {
        if let (Some(id), Ok(m)) = (self.id, std::fs::metadata(path))
            && file_id(&m) != Some(id)
        {
            return false;
        }
        if self.file.metadata().is_ok_and(|m| m.len() < self.pos) {
            return false;
        }
        let head = std::mem::take(&mut self.head);
        let tail = std::mem::take(&mut self.tail);
        let same = self.holds(0, &head) && self.holds(self.pos - tail.len() as u64, &tail);
        self.head = head;
        self.tail = tail;
        same
    }

    /// Reads everything there is now, passing it to `feed` in pieces.
    fn read_new(&mut self, buf: &mut [u8], mut feed: impl FnMut(&[u8])) {
        while self.file.seek(SeekFrom::Start(self.pos)).is_ok() {
            match self.file.read(buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    let bytes = &buf[..n];
                    self.pos += n as u64;
                    if self.head.len() < FOLLOW_CHECK {
                        let room = FOLLOW_CHECK - self.head.len();
                        self.head.extend_from_slice(&bytes[..n.min(room)]);
                    }
                    self.tail.extend_from_slice(bytes);
                    if self.tail.len() > FOLLOW_CHECK {
                        self.tail.drain(..self.tail.len() - FOLLOW_CHECK);
                    }
                    feed(bytes);
                }
            }
        }
    }
}

/// Grid step of [`clock_offset`], s.
pub const OFFSET_GRID_S: f64 = 0.001;
/// Largest offset [`clock_offset`] looks for, s, either side of the
/// difference of the two streams' start times.
pub const MAX_OFFSET_S: f64 = 1.0;

/// Estimates the tracker clock against the bridge clock: `offset` such that
/// a tracker time `t` is bridge time `t - offset`, s. `tracker` is the
/// tracker's motion signal (e.g. the guiders' coordinates) and `bridge` the
/// bridge's (e.g. each cable's displacement), each as (time s on its own
/// clock, one value per channel). See [`clock_offset_channels`].
pub fn clock_offset(tracker: &[(f64, f64)], bridge: &[(f64, f64)]) -> Option<f64> {
    let one = |s: &[(f64, f64)]| s.iter().map(|(t, v)| (*t, vec![*v])).collect::<Vec<_>>();
    clock_offset_channels(&one(tracker), &one(bridge))
}

/// [`clock_offset`] for signals of several channels.
///
/// For each candidate offset on a [`OFFSET_GRID_S`] grid within
/// ±[`MAX_OFFSET_S`] of the difference of the two start times, the bridge
/// channels are read (linearly interpolated, held at their first and last
/// values outside their span: before the bridge starts the robot rests) at
/// the tracker's sample times shifted onto the bridge clock, and every
/// tracker channel is fitted by least squares as a constant plus a linear
/// combination of them. The offset with the smallest total squared residual
/// is returned, to the grid step. This is the cross-correlation of the
/// motion generalised to many channels: near rest, a guider's displacement
/// is a linear function of the cable displacements (the kinematics'
/// Jacobian), so the fit needs no model of the robot, and it uses every
/// motion of the run, not only the first. None when either signal never
/// moves, or the channels are not the same in every sample.
pub fn clock_offset_channels(
    tracker: &[(f64, Vec<f64>)],
    bridge: &[(f64, Vec<f64>)],
) -> Option<f64> {
    let ny = tracker.first()?.1.len();
    let nx = bridge.first()?.1.len();
    let finite = |s: &[(f64, Vec<f64>)], n: usize| {
        s.iter()
            .all(|(t, v)| t.is_finite() && v.len() == n && v.iter().all(|x| x.is_finite()))
    };
    if ny == 0 || nx == 0 || !finite(tracker, ny) || !finite(bridge, nx) {
        return None;
    }
    let moves =
        |s: &[(f64, Vec<f64>)], n: usize| (0..n).any(|c| s.iter().any(|(_, v)| v[c] != s[0].1[c]));
    if !moves(tracker, ny) || !moves(bridge, nx) {
        return None;
    }
    // Centre the tracker channels: the constant of each fit.
    let n = tracker.len() as f64;
    let y_mean: Vec<f64> = (0..ny)
        .map(|c| tracker.iter().map(|(_, v)| v[c]).sum::<f64>() / n)
        .collect();
    let y_ss: f64 = tracker
        .iter()
        .map(|(_, v)| (0..ny).map(|c| (v[c] - y_mean[c]).powi(2)).sum::<f64>())
        .sum();
    let read = |t: f64, out: &mut [f64]| {
        let j = bridge.partition_point(|(tb, _)| *tb <= t);
        match (j.checked_sub(1).map(|i| &bridge[i]), bridge.get(j)) {
            (Some(a), Some(b)) if b.0 > a.0 => {
                let s = (t - a.0) / (b.0 - a.0);
                for (c, o) in out.iter_mut().enumerate() {
                    *o = a.1[c] + s * (b.1[c] - a.1[c]);
                }
            }
            (Some(a), _) => out.copy_from_slice(&a.1),
            (None, Some(b)) => out.copy_from_slice(&b.1),
            (None, None) => out.fill(0.0),
        }
    };
    let (ta, tb) = (tracker[0].0, bridge[0].0);
    let g = OFFSET_GRID_S;
    let k_lo = ((ta - tb - MAX_OFFSET_S) / g).ceil() as i64;
    let k_hi = ((ta - tb + MAX_OFFSET_S) / g).floor() as i64;
    // The bridge channels at the shifted tracker times, row by row.
    let mut rows = vec![0.0; tracker.len() * nx];
    let mut x_mean = vec![0.0; nx];
    let mut best: Option<(f64, f64)> = None;
    for k in k_lo..=k_hi {
        let offset = k as f64 * g;
        // Normal equations of the centred fit: Sxx b = Sxy per channel.
        for ((t, _), r) in tracker.iter().zip(rows.chunks_exact_mut(nx)) {
            read(t - offset, r);
        }
        x_mean.fill(0.0);
        for r in rows.chunks_exact(nx) {
            for (m, v) in x_mean.iter_mut().zip(r) {
                *m += v / n;
            }
        }
        let mut sxx = nalgebra::DMatrix::<f64>::zeros(nx, nx);
        let mut sxy = nalgebra::DMatrix::<f64>::zeros(nx, ny);
        for (r, (_, y)) in rows.chunks_exact(nx).zip(tracker) {
            for a in 0..nx {
                let xa = r[a] - x_mean[a];
                for b in 0..nx {
                    sxx[(a, b)] += xa * (r[b] - x_mean[b]);
                }
                for c in 0..ny {
                    sxy[(a, c)] += xa * (y[c] - y_mean[c]);
                }
            }
        }
        // In correlation form, so that channels of different units (m, N)
        // weigh alike: a channel that does not move over the tracker's span
        // carries nothing, and a small ridge keeps the solve defined.
        let scale: Vec<f64> = (0..nx).map(|a| sxx[(a, a)].sqrt()).collect();
        if !scale.iter().any(|d| *d > 0.0) {
            continue;
        }
        for a in 0..nx {
            for b in 0..nx {
                sxx[(a, b)] = if scale[a] > 0.0 && scale[b] > 0.0 {
                    sxx[(a, b)] / (scale[a] * scale[b])
                } else {
                    0.0
                };
            }
            sxx[(a, a)] = if scale[a] > 0.0 { 1.0 + 1e-9 } else { 1.0 };
            for c in 0..ny {
                sxy[(a, c)] = if scale[a] > 0.0 {
                    sxy[(a, c)] / scale[a]
                } else {
                    0.0
                };
            }
        }
        let Some(chol) = sxx.clone().cholesky() else {
            continue;
        };
        let beta = chol.solve(&sxy);
        // Residual SS = Syy - tr(betaᵀ Sxy).
        let explained: f64 = (0..ny)
            .map(|c| (0..nx).map(|a| beta[(a, c)] * sxy[(a, c)]).sum::<f64>())
            .sum();
        let sse = y_ss - explained;
        if best.is_none_or(|(b, _)| sse < b) {
            best = Some((sse, offset));
        }
    }
    best.map(|(_, o)| o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_need_three_coordinates_per_guider() {
        assert!(parse_header("t,g5_x,g5_y,g5_z").is_ok());
        let e = parse_header("t,g5_x,g5_y").unwrap_err();
        assert_eq!(e, HeaderError::Incomplete);
        assert_eq!(
            e.to_string(),
            "header not `t,g<i>_x,g<i>_y,g<i>_z,...`: expected x, y and z of each guider named"
        );
        let e = parse_header("t,g5_x,g5_y,g5_z,g5_x").unwrap_err();
        assert_eq!(e, HeaderError::Twice("g5_x".into()));
        assert_eq!(
            e.to_string(),
            "header not `t,g<i>_x,g<i>_y,g<i>_z,...`: column `g5_x` appears twice"
        );
        assert!(matches!(
            parse_header("t,g0_x,g0_y,g0_z"),
            Err(HeaderError::Column(_))
        ));
        let e = parse_header("time,g5_x,g5_y,g5_z").unwrap_err();
        assert_eq!(e, HeaderError::NoTime);
        assert_eq!(e.to_string(), "header not `t,g<i>_x,g<i>_y,g<i>_z,...`");
    }

    #[test]
    fn a_udp_source_needs_host_and_port() {
        let e = "udp://localhost".parse::<TrackerSource>().unwrap_err();
        assert!(
            matches!(&e, SourceError::BadUdp { text, .. } if text == "udp://localhost"),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "`udp://localhost`: expected udp://HOST:PORT (invalid socket address syntax)"
        );
        assert_eq!("".parse::<TrackerSource>(), Err(SourceError::Empty));
        assert_eq!(SourceError::Empty.to_string(), "empty tracker source");
        assert_eq!(
            "udp://127.0.0.1:9000".parse::<TrackerSource>(),
            Ok(TrackerSource::Udp("127.0.0.1:9000".parse().unwrap()))
        );
    }

    #[test]
    fn a_guider_number_is_digits_only() {
        // `+5` parses as an integer, but a column's number is digits.
        let e = parse_header("t,g+5_x,g+5_y,g+5_z").unwrap_err().to_string();
        assert!(e.contains("column `g+5_x`"), "{e}");
        assert!(
            e.contains("the guider number `+5` is not decimal digits"),
            "{e}"
        );
        let mut p = TrackerParser::new("test");
        p.feed(b"t,g+5_x,g+5_y,g+5_z\n0.0,1,2,3\n");
        assert!(p.samples().is_empty(), "no sample under a refused header");
        assert_eq!(p.bad_lines().no_header, 2);
        let e = parse_header("t,g5_x,g5_y,g5_theta").unwrap_err();
        assert_eq!(e, HeaderError::NotPosition("g5_theta".into()));
        assert!(e.to_string().contains("`g5_theta` is no position"), "{e}");
    }
}
