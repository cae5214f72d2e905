//! `cargo bench --bench fuzz_parsers [-- SECONDS [TARGET..]]`: the fuzz
//! targets of `fuzz/targets.rs` (scenario TOML, measured CSV, session TOML,
//! `.rrd`, script TOML, tracker CSV, hardware config) run for a fixed time each (default 60 s) on inputs mutated from
//! the seeds in `fuzz/corpus/<target>/` by a seeded generator, without
//! coverage feedback (the libFuzzer build in `fuzz/` has it). Not run in CI.
//!
//! Each target runs in a child process, so its peak memory is its own.
//! A finding is a panic (caught, deduplicated by message), an input that
//! takes over 1 s, one that takes over 30 s or raises the resident memory
//! above 2 GB (the watchdog saves it and ends the child), one that asks for
//! a single allocation above 2 GB (the global allocator saves it before the
//! allocation fails and aborts), or a child that dies. Inputs of findings are
//! written to `<temp dir>/srcbot-fuzz/`. Prints executions and findings per
//! target; asserts nothing.

#[path = "../fuzz/targets.rs"]
mod targets;

use rand::{Rng as _, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

const TARGET_VAR: &str = "SRCBOT_FUZZ_TARGET";
const SECONDS_VAR: &str = "SRCBOT_FUZZ_SECONDS";

/// The global allocator: the system's, except that a request above
/// [`MAX_RSS`] first saves the input being run (a failed allocation aborts
/// the process, which no catch can stop) and then fails as it would.
struct Guard;

/// The input being run (pointer, length) and the target's name.
static CURRENT_PTR: AtomicPtr<u8> = AtomicPtr::new(std::ptr::null_mut());
static CURRENT_LEN: AtomicUsize = AtomicUsize::new(0);
static CURRENT_TARGET: OnceLock<String> = OnceLock::new();
static SAVING: AtomicBool = AtomicBool::new(false);

fn refuse(size: usize) -> *mut u8 {
    if !SAVING.swap(true, Ordering::SeqCst) {
        let (p, n) = (
            CURRENT_PTR.load(Ordering::SeqCst),
            CURRENT_LEN.load(Ordering::SeqCst),
        );
        if !p.is_null() {
            // SAFETY: the pointer and length are those of the input the
            // main thread is running, which lives until the run returns.
            let data = unsafe { std::slice::from_raw_parts(p, n) };
            let name = CURRENT_TARGET.get().map_or("target", |s| s.as_str());
            let path = save(name, "alloc", data);
            println!(
                "  {name}: FINDING an allocation of {size} bytes (unbounded); input saved to {}",
                path.display()
            );
        }
    }
    std::ptr::null_mut()
}

// SAFETY: every request is passed to `System` unchanged or refused with null,
// which `GlobalAlloc` allows.
unsafe impl GlobalAlloc for Guard {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if l.size() as u64 > MAX_RSS {
            return refuse(l.size());
        }
        // SAFETY: forwarded as given.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        if l.size() as u64 > MAX_RSS {
            return refuse(l.size());
        }
        // SAFETY: forwarded as given.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if new as u64 > MAX_RSS {
            return refuse(new);
        }
        // SAFETY: forwarded as given.
        unsafe { System.realloc(p, l, new) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded as given.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Guard = Guard;
/// Longest mutated input, bytes.
const MAX_LEN: usize = 1 << 20;
/// An input slower than this is reported.
const SLOW: Duration = Duration::from_secs(1);
/// An input slower than this is a hang: saved, and the child ends.
const HANG: Duration = Duration::from_secs(30);
/// Resident memory above this is an unbounded allocation: saved, and the child ends.
const MAX_RSS: u64 = 2 << 30;

/// A seeded generator (ChaCha8): the runs are reproducible from the seed,
/// apart from how many executions fit in the time.
struct Rng(ChaCha8Rng);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { self.0.random_range(0..n) }
    }
}

/// Tokens worth inserting into text formats: numbers at the edges, syntax,
/// section names and keys of the formats.
const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-308",
    "1e-300",
    "0",
    "-0",
    "-1",
    "0.5",
    "4294967296",
    "18446744073709551616",
    "9223372036854775807",
    "10000",
    "10001",
    "1e9",
    "1e20",
    "\"",
    "'",
    "'''",
    "\"\"\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\n",
    "\r",
    "\r\n",
    "\u{feff}",
    "#",
    ".",
    "+",
    "e",
    "_",
    "\0",
    "[[actuation]]\n",
    "[[external]]\n",
    "[[lock]]\n",
    "[[events]]\n",
    "[robot]\n",
    "[sim]\n",
    "[model]\n",
    "[effects]\n",
    "[scenario]\n",
    "guiders = ",
    "dt = ",
    "duration = ",
    "t = ",
    "forces = [",
    "force = [",
    "guider = ",
    "step = ",
    "version = ",
    "end_step = ",
    "t,",
    "g5_x",
    "g1_theta",
    "cable1_len",
    "cable2_tension",
    ",,",
    "RRF2",
    "RRF2FOOT",
];

/// Little-endian numbers worth writing over binary lengths and kinds.
const WORDS: &[u64] = &[
    0,
    1,
    2,
    3,
    4,
    16,
    255,
    0x7fff_ffff,
    0xffff_ffff,
    1 << 32,
    1 << 40,
    u64::MAX,
    u64::MAX / 2,
];

fn mutate(rng: &mut Rng, base: &[u8], seeds: &[Vec<u8>], binary: bool) -> Vec<u8> {
    let mut d = base.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = d.len();
        match rng.below(if binary { 10 } else { 9 }) {
            0 if len > 0 => {
                let i = rng.below(len);
                d[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                d[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                let k = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..k).map(|_| rng.next() as u8).collect();
                d.splice(i..i, bytes);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let k = 1 + rng.below((len - i).min(64));
                d.drain(i..i + k);
            }
            4 if len > 0 => {
                let i = rng.below(len);
                let k = 1 + rng.below((len - i).min(256));
                let piece = d[i..i + k].to_vec();
                let at = rng.below(len + 1);
                for _ in 0..1 + rng.below(4) {
                    d.splice(at..at, piece.iter().copied());
                }
            }
            5 => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                let i = rng.below(len + 1);
                if rng.below(2) == 0 && i < len {
                    // Replace the rest of a token (up to a separator) by it.
                    let end = d[i..]
                        .iter()
                        .position(|c| b" ,=]\n\r".contains(c))
                        .map_or(len, |p| i + p);
                    d.splice(i..end, t.iter().copied());
                } else {
                    d.splice(i..i, t.iter().copied());
                }
            }
            6 if !seeds.is_empty() => {
                // Splice: a head of this input and a tail of a seed.
                let other = &seeds[rng.below(seeds.len())];
                let i = rng.below(len + 1);
                let j = rng.below(other.len() + 1);
                d.truncate(i);
                d.extend_from_slice(&other[j..]);
            }
            7 if len > 0 => {
                d.truncate(rng.below(len));
            }
            8 if len > 0 => {
                // Swap two lines (text) or two 8-byte words (binary).
                let i = rng.below(len);
                let j = rng.below(len);
                let k = (1 + rng.below(8)).min(len - i.max(j));
                for o in 0..k {
                    d.swap(i + o, j + o);
                }
            }
            9 if len >= 8 => {
                let i = rng.below(len - 7);
                let w = if rng.below(3) == 0 {
                    rng.next()
                } else {
                    WORDS[rng.below(WORDS.len())]
                };
                d[i..i + 8].copy_from_slice(&w.to_le_bytes());
            }
            _ => {}
        }
    }
    d.truncate(MAX_LEN);
    d
}

fn corpus_dir(target: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz")
        .join("corpus")
        .join(target)
}

fn findings_dir() -> PathBuf {
    std::env::temp_dir().join("srcbot-fuzz")
}

fn save(target: &str, tag: &str, data: &[u8]) -> PathBuf {
    let dir = findings_dir();
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{target}-{tag}.bin"));
    let _ = std::fs::write(&path, data);
    path
}

fn status_kb(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The fuzzing loop of one target, in this (child) process.
fn run_target(name: &str, f: targets::Target, seconds: f64) {
    let mut seeds: Vec<Vec<u8>> = std::fs::read_dir(corpus_dir(name))
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| std::fs::read(e.path()).ok())
                .collect()
        })
        .unwrap_or_default();
    seeds.sort();
    if seeds.is_empty() {
        seeds.push(Vec::new());
    }
    let binary = name == "rrd";
    // The current input and its start, for the watchdog.
    let current: Arc<Mutex<Vec<u8>>> = Arc::new(Mutex::new(Vec::new()));
    let started = Arc::new(AtomicU64::new(0));
    let clock = Instant::now();
    {
        let (current, started, name) = (current.clone(), started.clone(), name.to_string());
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(200));
                let s = started.load(Ordering::Relaxed);
                let busy = (clock.elapsed().as_millis() as u64).saturating_sub(s);
                let rss = status_kb("VmRSS:").unwrap_or(0) * 1024;
                let why = if s > 0 && busy > HANG.as_millis() as u64 {
                    Some(format!("hang: one input ran over {} s", HANG.as_secs()))
                } else if rss > MAX_RSS {
                    Some(format!(
                        "unbounded allocation: resident memory {} MB",
                        rss >> 20
                    ))
                } else {
                    None
                };
                if let Some(why) = why {
                    let data = current.lock().map(|d| d.clone()).unwrap_or_default();
                    let p = save(&name, "watchdog", &data);
                    println!("  {name}: FINDING {why}; input saved to {}", p.display());
                    std::process::exit(3);
                }
            }
        });
    }
    let panics: Arc<Mutex<Vec<String>>> = Arc::new(Mutex::new(Vec::new()));
    {
        let panics = panics.clone();
        std::panic::set_hook(Box::new(move |info| {
            let loc = info
                .location()
                .map(|l| format!("{}:{}", l.file(), l.line()))
                .unwrap_or_default();
            let msg = info
                .payload()
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| info.payload().downcast_ref::<String>().cloned())
                .unwrap_or_default();
            if let Ok(mut p) = panics.lock() {
                p.push(format!("{loc}: {msg}"));
            }
        }));
    }
    let mut rng = Rng::new(0x5eed_0000_0000_0001 ^ name.len() as u64);
    let mut pool: Vec<Vec<u8>> = seeds.clone();
    let deadline = Duration::from_secs_f64(seconds);
    let mut execs = 0u64;
    let mut accepted = 0u64;
    let mut unique_panics: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut slow: Vec<(f64, PathBuf)> = Vec::new();
    let mut slowest = 0.0f64;
    // The seeds themselves first, then mutants of seeds and earlier mutants.
    let mut queue: Vec<Vec<u8>> = seeds.clone();
    let _ = CURRENT_TARGET.set(name.to_string());
    while clock.elapsed() < deadline {
        let data = if let Some(s) = queue.pop() {
            s
        } else {
            let base = &pool[rng.below(pool.len())];
            mutate(&mut rng, base, &seeds, binary)
        };
        if let Ok(mut c) = current.lock() {
            c.clone_from(&data);
        }
        CURRENT_PTR.store(data.as_ptr().cast_mut(), Ordering::SeqCst);
        CURRENT_LEN.store(data.len(), Ordering::SeqCst);
        let t0 = Instant::now();
        started.store(clock.elapsed().as_millis().max(1) as u64, Ordering::Relaxed);
        let r = std::panic::catch_unwind(|| f(&data));
        started.store(0, Ordering::Relaxed);
        CURRENT_PTR.store(std::ptr::null_mut(), Ordering::SeqCst);
        let dt = t0.elapsed();
        slowest = slowest.max(dt.as_secs_f64());
        execs += 1;
        if matches!(r, Ok(true)) {
            accepted += 1;
        }
        if r.is_err() {
            let msg = panics
                .lock()
                .ok()
                .and_then(|mut p| p.pop())
                .unwrap_or_else(|| "panic".into());
            let key: String = msg.chars().take(300).collect();
            if !unique_panics.contains_key(&key) {
                let p = save(name, &format!("panic-{}", unique_panics.len()), &data);
                unique_panics.insert(key, p);
            }
        } else if dt > SLOW && slow.len() < 5 {
            let p = save(name, &format!("slow-{}", slow.len()), &data);
            slow.push((dt.as_secs_f64(), p));
        }
        // Keep some mutants to mutate further (stacked mutations go deeper),
        // preferring those the parser accepted.
        if matches!(r, Ok(true)) || rng.below(16) == 0 {
            if pool.len() < 256 {
                pool.push(data);
            } else {
                let i = seeds.len() + rng.below(256 - seeds.len().min(255));
                if i < pool.len() {
                    pool[i] = data;
                }
            }
        }
    }
    let wall = clock.elapsed().as_secs_f64();
    let peak = status_kb("VmHWM:").map_or(f64::NAN, |kb| kb as f64 / 1024.0);
    println!(
        "  {name:<14} {execs:>9} executions in {wall:.0} s ({:.0}/s, {accepted} accepted) from {} seeds, slowest {:.3} s, peak RSS {peak:.0} MB: {} panics, {} inputs over {} s",
        execs as f64 / wall,
        seeds.len(),
        slowest,
        unique_panics.len(),
        slow.len(),
        SLOW.as_secs()
    );
    for (msg, p) in &unique_panics {
        println!("    FINDING panic {msg} (input {})", p.display());
    }
    for (t, p) in &slow {
        println!("    FINDING slow {t:.2} s (input {})", p.display());
    }
}

/// The command line, and the `--bench` that cargo passes to a
/// `harness = false` bench (ignored).
#[derive(clap::Parser)]
#[command(
    name = "fuzz_parsers",
    about = "Fixed-time fuzzing of the parsers, without coverage feedback"
)]
struct Args {
    /// Time per target, s.
    #[arg(default_value_t = 60.0, value_parser = positive)]
    seconds: f64,
    /// The targets to run (default: all).
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(targets::TARGETS.iter().map(|(n, _)| *n)))]
    targets: Vec<String>,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// A finite number > 0.
fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("expected a number of seconds > 0".into()),
    }
}

fn main() {
    if let (Ok(name), Ok(secs)) = (std::env::var(TARGET_VAR), std::env::var(SECONDS_VAR)) {
        let secs: f64 = secs.parse().unwrap_or(60.0);
        if let Some((_, f)) = targets::TARGETS.iter().find(|(n, _)| *n == name) {
            run_target(&name, *f, secs);
        }
        return;
    }
    let Args {
        seconds, targets, ..
    } = clap::Parser::parse();
    let names: Vec<&str> = targets.iter().map(String::as_str).collect();
    let exe = std::env::current_exe().expect("own path");
    println!(
        "Fuzzing the parsers for {seconds} s each (mutations of fuzz/corpus, findings in {}):",
        findings_dir().display()
    );
    for (name, _) in targets::TARGETS {
        if !names.is_empty() && !names.contains(&name) {
            continue;
        }
        let out = Command::new(&exe)
            .env(TARGET_VAR, name)
            .env(SECONDS_VAR, seconds.to_string())
            .output()
            .expect("run a target");
        print!("{}", String::from_utf8_lossy(&out.stdout));
        if !out.status.success() && out.status.code() != Some(3) {
            let err = String::from_utf8_lossy(&out.stderr);
            let first = err.lines().next().unwrap_or("");
            println!(
                "  {name}: FINDING the process died ({}): {first}; the executions before it are not counted",
                out.status
            );
        }
    }
}
