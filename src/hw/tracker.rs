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
    /// A sample before any header, or a header that cannot be read.
    pub no_header: u64,
}

impl BadLines {
    /// All skipped lines.
    pub fn total(&self) -> u64 {
        self.out_of_order + self.duplicated + self.non_numeric + self.truncated + self.no_header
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
}

/// Per header column after `t`: (guider, axis 0..3); and the guiders.
type Header = (Vec<(usize, usize)>, Vec<usize>);

fn parse_header(line: &str) -> Option<Header> {
    let mut cols = Vec::new();
    let mut fields = line.split(',').map(str::trim);
    if fields.next()? != "t" {
        return None;
    }
    for f in fields {
        let rest = f.strip_prefix('g')?;
        let (num, axis) = rest.split_once('_')?;
        let g: usize = num.parse().ok().filter(|g| *g >= 1)?;
        let a = match axis {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return None,
        };
        if cols.contains(&(g, a)) {
            return None;
        }
        cols.push((g, a));
    }
    let mut guiders: Vec<usize> = cols.iter().map(|c| c.0).collect();
    guiders.sort_unstable();
    guiders.dedup();
    // Every guider needs x, y and z.
    if guiders.is_empty() || cols.len() != 3 * guiders.len() {
        return None;
    }
    Some((cols, guiders))
}

impl TrackerParser {
    /// A parser; `source` names the stream in its warning.
    pub fn new(source: &str) -> Self {
        Self {
            source: source.to_owned(),
            ..Self::default()
        }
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
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            return;
        }
        if l.starts_with('t') {
            match parse_header(l) {
                Some((c, g)) => {
                    self.columns = Some(c);
                    self.guiders = g;
                }
                None => self.skip("header not `t,g<i>_x,g<i>_y,g<i>_z,...`", l, |b| {
                    &mut b.no_header
                }),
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

impl std::str::FromStr for TrackerSource {
    type Err = String;
    /// `udp://HOST:PORT` (listen there) or a file path.
    fn from_str(s: &str) -> Result<Self, String> {
        match s.strip_prefix("udp://") {
            Some(a) => a
                .parse()
                .map(TrackerSource::Udp)
                .map_err(|e| format!("`{s}`: expected udp://HOST:PORT ({e})")),
            None if s.is_empty() => Err("empty tracker source".into()),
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
        let name = match &source {
            TrackerSource::File(p) => p.display().to_string(),
            TrackerSource::Udp(a) => format!("udp://{a}"),
        };
        let parser = Arc::new(Mutex::new(TrackerParser::new(&name)));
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
                    let mut file = None;
                    let mut pos = 0u64;
                    let mut buf = vec![0u8; 65536];
                    loop {
                        let stopping = s.load(Ordering::Relaxed);
                        if file.is_none() {
                            file = std::fs::File::open(&path).ok();
                        }
                        if let Some(f) = file.as_mut() {
                            // Read everything there is now.
                            while f.seek(SeekFrom::Start(pos)).is_ok() {
                                match f.read(&mut buf) {
                                    Ok(0) | Err(_) => break,
                                    Ok(n) => {
                                        pos += n as u64;
                                        lock(&p).feed(&buf[..n]);
                                    }
                                }
                            }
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

/// Grid step of [`clock_offset`], s.
pub const OFFSET_GRID_S: f64 = 0.001;
/// Largest offset [`clock_offset`] looks for, s.
pub const MAX_OFFSET_S: f64 = 1.0;

/// Estimates the tracker clock against the bridge clock: `offset` such that
/// a tracker time `t` is bridge time `t - offset`, s. `tracker` is the
/// tracker's motion signal (e.g. the distance of a guider from where it
/// started) and `bridge` the bridge's (e.g. the summed cable displacement),
/// each as (time s on its own clock, value). Both are normalised by their
/// largest excursion, cut after their first motion (until the signal first
/// reaches 90% of its largest excursion, plus half that again), resampled on
/// a [`OFFSET_GRID_S`] grid; the offset within ±[`MAX_OFFSET_S`] of the
/// difference of the two start times that matches them best (least squares
/// over the shift: the peak of the cross-correlation of the normalised
/// signals) is returned, to the grid step. None when either signal never moves.
pub fn clock_offset(tracker: &[(f64, f64)], bridge: &[(f64, f64)]) -> Option<f64> {
    fn onset(sig: &[(f64, f64)]) -> Option<(f64, Vec<f64>)> {
        let (t0, v0) = *sig.first()?;
        let dev: Vec<(f64, f64)> = sig.iter().map(|(t, v)| (*t, (v - v0).abs())).collect();
        let peak = dev.iter().map(|d| d.1).fold(0.0, f64::max);
        if peak.is_nan() || peak <= 0.0 {
            return None;
        }
        // The first motion: up to the first time it reaches 90% of its peak.
        let end = dev.iter().find(|d| d.1 >= 0.9 * peak)?.0;
        let t_end = end + 0.5 * (end - t0).max(0.05);
        let n = ((t_end - t0) / OFFSET_GRID_S).ceil() as usize + 1;
        let mut out = Vec::with_capacity(n);
        let mut j = 0;
        for i in 0..n {
            let t = t0 + i as f64 * OFFSET_GRID_S;
            while j + 1 < dev.len() && dev[j + 1].0 <= t {
                j += 1;
            }
            let v = match dev.get(j + 1) {
                Some(b) if b.0 > dev[j].0 => {
                    let a = dev[j];
                    let s = ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0);
                    a.1 + s * (b.1 - a.1)
                }
                _ => dev[j].1,
            };
            out.push((v / peak).min(1.0));
        }
        Some((t0, out))
    }
    let (ta, a) = onset(tracker)?;
    let (tb, b) = onset(bridge)?;
    // A(ta + i·g) = B(ta + i·g - offset) = b[i + k] for offset = ta - tb - k·g.
    let at = |v: &[f64], i: i64| -> f64 {
        if i < 0 {
            0.0
        } else {
            v.get(i as usize)
                .copied()
                .unwrap_or_else(|| v.last().copied().unwrap_or(0.0))
        }
    };
    let g = OFFSET_GRID_S;
    let k_lo = ((ta - tb - MAX_OFFSET_S) / g).ceil() as i64;
    let k_hi = ((ta - tb + MAX_OFFSET_S) / g).floor() as i64;
    let span = (MAX_OFFSET_S / g) as i64;
    let len = a.len().max(b.len()) as i64;
    let mut best = (f64::INFINITY, 0i64);
    for k in k_lo..=k_hi {
        let mut sq = 0.0;
        for i in -span..len + span {
            let d = at(&a, i) - at(&b, i + k);
            sq += d * d;
        }
        if sq < best.0 {
            best = (sq, k);
        }
    }
    Some(ta - tb - best.1 as f64 * g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_need_three_coordinates_per_guider() {
        assert!(parse_header("t,g5_x,g5_y,g5_z").is_some());
        assert!(parse_header("t,g5_x,g5_y").is_none());
        assert!(parse_header("t,g5_x,g5_y,g5_z,g5_x").is_none());
        assert!(parse_header("t,g0_x,g0_y,g0_z").is_none());
        assert!(parse_header("time,g5_x,g5_y,g5_z").is_none());
    }
}
