//! `cargo bench --bench rerun`: the real-time factor of Fig 6(b) (15 s at
//! dt = 1 ms, the scenario's integrator) with rerun logging off and on,
//! measured in the same run, interleaved, best of 3 each. Every variant
//! observes every 10 steps (the logger's default 10 ms); "on" logs each
//! observation to an `.rrd` file:
//! - on, logger thread (what `srcbot simulate --rrd` does): the sim thread
//!   offers frames to a [`LoggerThread`]; reported for the sim thread alone
//!   and end to end (until the recording is closed);
//! - on, same thread: [`Recorder::log_observation`] between steps.
//!
//! Prints figures; asserts nothing (time is noisy on shared machines).

use std::time::Instant;

use srcbot::rr::{LoggerThread, Recorder, RecorderOptions, RrError};
use srcbot::sim::run::{run, run_with};
use srcbot::sim::scenario::builtin;
use srcbot::sim::{Model, Scenario};

/// (sim thread wall, end-to-end wall), s.
fn threaded(
    model: &Model,
    sc: &Scenario,
    sample: u64,
    path: &std::path::Path,
) -> Result<(f64, f64), String> {
    let t = Instant::now();
    let rec = Recorder::save(path, RecorderOptions::default()).map_err(|e| e.to_string())?;
    let mut lg = LoggerThread::spawn(rec, model.clone()).map_err(|e| e.to_string())?;
    let mut failed: Option<RrError> = None;
    run_with(model, sc, sample, |state, obs| {
        let rtf = state.t / t.elapsed().as_secs_f64().max(1e-9);
        if let Err(e) = lg.offer(obs, &sc.inputs_at(state.t), state.step, Some(rtf)) {
            failed.get_or_insert(e);
        }
    })
    .map_err(|e| e.to_string())?;
    let sim = t.elapsed().as_secs_f64();
    lg.finish().map_err(|e| e.to_string())?;
    match failed {
        Some(e) => Err(e.to_string()),
        None => Ok((sim, t.elapsed().as_secs_f64())),
    }
}

/// End-to-end wall, s, and frames logged.
fn same_thread(
    model: &Model,
    sc: &Scenario,
    sample: u64,
    path: &std::path::Path,
) -> Result<(f64, u64), String> {
    let t = Instant::now();
    let mut rec = Recorder::save(path, RecorderOptions::default()).map_err(|e| e.to_string())?;
    let mut failed: Option<RrError> = None;
    run_with(model, sc, sample, |state, obs| {
        let rtf = state.t / t.elapsed().as_secs_f64().max(1e-9);
        if let Err(e) =
            rec.log_observation(model, obs, &sc.inputs_at(state.t), state.step, Some(rtf))
        {
            failed.get_or_insert(e);
        }
    })
    .map_err(|e| e.to_string())?;
    let frames = rec.frames();
    rec.close().map_err(|e| e.to_string())?;
    match failed {
        Some(e) => Err(e.to_string()),
        None => Ok((t.elapsed().as_secs_f64(), frames)),
    }
}

fn main() {
    let sc = builtin("fig6b").expect("fig6b");
    let model = sc.model().expect("fig6b model");
    let dt = model.integration().dt;
    let dir = std::env::temp_dir().join(format!("srcbot-bench-rr-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("cannot create {}: {e}", dir.display());
        return;
    }
    let path = dir.join("fig6b.rrd");
    let sample = ((0.01 / dt).round() as u64).max(1);
    let (mut off, mut th_sim, mut th_all, mut same) = (f64::MAX, f64::MAX, f64::MAX, f64::MAX);
    let mut frames = 0;
    for _ in 0..3 {
        let t = Instant::now();
        if let Err(e) = run(&model, &sc, sample) {
            eprintln!("run failed: {e}");
            return;
        }
        off = off.min(t.elapsed().as_secs_f64());
        match threaded(&model, &sc, sample, &path) {
            Ok((s, a)) => {
                th_sim = th_sim.min(s);
                th_all = th_all.min(a);
            }
            Err(e) => {
                eprintln!("logging failed: {e}");
                return;
            }
        }
        match same_thread(&model, &sc, sample, &path) {
            Ok((w, f)) => {
                same = same.min(w);
                frames = f;
            }
            Err(e) => {
                eprintln!("logging failed: {e}");
                return;
            }
        }
    }
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let d = sc.sim.duration;
    println!(
        "Fig 6(b), {d} s at dt = {dt} s ({}), best of 3; {frames} frames (every 10 ms), {:.1} MB .rrd:",
        model.integration().integrator.name(),
        size as f64 / 1e6
    );
    println!(
        "  logging off:                 wall {off:.3} s, real-time factor {:.1}",
        d / off
    );
    println!(
        "  logging on, logger thread:   sim thread {th_sim:.3} s, real-time factor {:.1}; end to end {th_all:.3} s, {:.1}",
        d / th_sim,
        d / th_all
    );
    println!(
        "  logging on, same thread:     wall {same:.3} s, real-time factor {:.1}",
        d / same
    );
    std::fs::remove_dir_all(&dir).ok();
}
