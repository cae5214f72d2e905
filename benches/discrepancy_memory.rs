//! `cargo bench --bench discrepancy_memory [-- ROWS [REPEATS]]`: the memory the
//! discrepancy workflow holds per sample and channel of a measured run.
//! Not run in CI (a 1e6-row run takes minutes). Prints figures; asserts
//! nothing.
//!
//! The measured run is `excite`'s schedule (9 s) repeated REPEATS times
//! (default 12: 108 s), synthesised with the top guider observed (3 channels: x, y, z) at
//! the rate that gives ROWS rows (default 1e6; the synthesiser's rates go
//! up to 10 kHz), a hidden 20 ms actuation delay, the default noise and
//! dropouts. A counting allocator gives the bytes live on the heap: the
//! measured run as read (`Measured`), and the workflow's peak above it;
//! per sample and channel, each divided by ROWS × channels. The goal is
//! at most 400 bytes per sample and channel for the workflow. The peak
//! resident set (VmHWM) is printed beside, for the allocator's overhead,
//! and a fingerprint of the outcome, to compare results across changes.

use srcbot::discrepancy::synth::{SynthOptions, synth};
use srcbot::discrepancy::{Options, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::Scenario;
use srcbot::sim::scenario::{Actuation, External, builtin};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The system allocator, counting the bytes live and their peak.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grew(by: usize) {
    let now = LIVE.fetch_add(by, Ordering::Relaxed) + by;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every call is forwarded to `System` with the same arguments; the
// counters only observe the sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as `System.alloc`, with the caller's layout.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as `System.alloc_zeroed`, with the caller's layout.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator with `layout`.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: `ptr` came from this allocator with `layout`.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            grew(new_size);
        }
        p
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// The process's peak resident set, bytes (VmHWM), if readable.
fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// `sc`'s schedules repeated `times` times, one after the other.
fn repeated(sc: &Scenario, times: usize) -> Scenario {
    let mut out = sc.clone();
    let period = sc.sim.duration;
    out.sim.duration = period * times as f64;
    out.actuation.clear();
    out.external.clear();
    for k in 0..times {
        let shift = period * k as f64;
        out.actuation.extend(sc.actuation.iter().map(|a| Actuation {
            t: a.t + shift,
            ..a.clone()
        }));
        out.external.extend(sc.external.iter().map(|e| External {
            t_start: e.t_start + shift,
            t_end: e.t_end + shift,
            ..e.clone()
        }));
    }
    out
}

/// The command line: two optional numbers, and the `--bench` that cargo
/// passes to a `harness = false` bench (ignored).
#[derive(clap::Parser)]
#[command(
    name = "discrepancy_memory",
    about = "The memory the discrepancy workflow holds per sample and channel"
)]
struct Args {
    /// Rows of the measured run.
    #[arg(default_value_t = 1e6, value_parser = positive)]
    rows: f64,
    /// Times `excite`'s 9 s schedule is repeated.
    #[arg(default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..))]
    repeats: u32,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// A finite number > 0.
fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("expected a number > 0".into()),
    }
}

fn main() {
    let Args { rows, repeats, .. } = clap::Parser::parse();
    let repeats = repeats as usize;
    let sc = repeated(&builtin("excite").expect("excite"), repeats);
    let t0 = Instant::now();
    let before = LIVE.load(Ordering::Relaxed);
    let m = synth(
        &sc,
        &SynthOptions {
            effects: Effects {
                actuation_delay: 0.02,
                ..Effects::default()
            },
            rate: rows / sc.sim.duration,
            seed: 3,
            ..SynthOptions::default()
        },
    )
    .expect("synth");
    let input = LIVE.load(Ordering::Relaxed) - before;
    let n = m.times.len();
    let channels = m.channels.len();
    let cells = (n * channels) as f64;
    println!(
        "measured: {n} rows, {channels} channels, synthesised in {:.1} s; held: {:.0} MB, {:.0} bytes per sample and channel",
        t0.elapsed().as_secs_f64(),
        input as f64 / 1e6,
        input as f64 / cells
    );
    let opts = Options {
        threads: 2,
        ..Options::default()
    };
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let t = Instant::now();
    let out = run_workflow(&sc, &m, &opts, &|_, _, _| {});
    let peak = PEAK.load(Ordering::Relaxed) - base;
    println!(
        "workflow: {:.1} s wall, {}; peak heap above the measured run: {:.0} MB, {:.0} bytes per sample and channel (goal ≤ 400); the whole heap at its peak: {:.0} bytes per sample and channel; peak resident set {:.0} MB",
        t.elapsed().as_secs_f64(),
        match &out {
            Ok(o) => o.verdict(),
            Err(e) => format!("refused: {e}"),
        },
        peak as f64 / 1e6,
        peak as f64 / cells,
        (peak + input) as f64 / cells,
        peak_rss().unwrap_or(0) as f64 / 1e6
    );
    let size = srcbot::discrepancy::memory::Size::of(
        &m,
        srcbot::discrepancy::workflow::screening_columns(&sc, &opts),
    );
    println!(
        "up-front estimate (memory::workflow_bytes, {} screening columns, allocator overhead included): {:.0} bytes per sample and channel",
        size.columns,
        srcbot::discrepancy::memory::workflow_bytes(&size) as f64 / cells
    );
    // A fingerprint of the whole outcome but its wall time, to show that a
    // change of representation changed no result (Debug prints every f64
    // in its shortest exact form).
    if let Ok(mut o) = out {
        use std::hash::{Hash, Hasher};
        o.wall_s = 0.0;
        let mut h = std::collections::hash_map::DefaultHasher::new();
        format!("{o:?}").hash(&mut h);
        println!("outcome fingerprint: {:016x}", h.finish());
    }
}
