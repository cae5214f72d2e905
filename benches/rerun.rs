//! `cargo bench --bench rerun`: the real-time factor of Fig 6(b) (15 s at
//! dt = 1 ms, the scenario's integrator) with rerun logging off and on,
//! measured in the same run, interleaved, best of 3 each. Both observe every
//! 10 steps (the logger's default 10 ms); "on" also logs each observation to
//! an `.rrd` file and includes closing it. Prints figures; asserts nothing.

use std::time::Instant;

use srcbot::rr::{Recorder, RecorderOptions};
use srcbot::sim::run::{run, run_with};
use srcbot::sim::scenario::builtin;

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
    let (mut off, mut on) = (f64::INFINITY, f64::INFINITY);
    let mut frames = 0;
    let mut size = 0;
    for _ in 0..3 {
        let t = Instant::now();
        if let Err(e) = run(&model, &sc, sample) {
            eprintln!("run failed: {e}");
            return;
        }
        off = off.min(t.elapsed().as_secs_f64());

        let t = Instant::now();
        let mut rec = match Recorder::save(&path, RecorderOptions::default()) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("{e}");
                return;
            }
        };
        let mut failed = None;
        let res = run_with(&model, &sc, sample, |state, obs| {
            let rtf = state.t / t.elapsed().as_secs_f64().max(1e-9);
            if let Err(e) =
                rec.log_observation(&model, obs, &sc.inputs_at(state.t), state.step, Some(rtf))
            {
                failed.get_or_insert(e);
            }
        });
        frames = rec.frames();
        let closed = rec.close();
        on = on.min(t.elapsed().as_secs_f64());
        if let Some(e) = failed.or(closed.err()) {
            eprintln!("logging failed: {e}");
            return;
        }
        if let Err(e) = res {
            eprintln!("run failed: {e}");
            return;
        }
        size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    }
    let sim_s = sc.sim.duration;
    println!(
        "Fig 6(b), {sim_s} s at dt = {dt} s ({}), best of 3:",
        model.integration().integrator.name()
    );
    println!(
        "  logging off: wall {off:.3} s, real-time factor {:.1}",
        sim_s / off
    );
    println!(
        "  logging on:  wall {on:.3} s, real-time factor {:.1} ({frames} frames every 10 ms, {:.1} MB .rrd)",
        sim_s / on,
        size as f64 / 1e6
    );
    std::fs::remove_dir_all(&dir).ok();
}
