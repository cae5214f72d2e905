//! `cargo bench --bench discrepancy [-- OPTIONS]`: the hidden-effect matrix
//! of the discrepancy workflow, and its speed. Not run in CI (it takes from
//! minutes to hours, depending on the options). Prints figures; asserts
//! nothing.
//!
//! Speed: Fig 6(b) (15 s at its own dt = 1 ms, the default integrator), top
//! guider at 100 Hz with 0.3 mm noise, a hidden 30 ms delay, the whole library
//! on two threads: wall time of one workflow run.
//!
//! Matrix (`srcbot::discrepancy::matrix`, which the Python package's
//! `python -m srcbot.matrix` runs too): for each scenario, each library effect is hidden at two
//! magnitudes, scaled so that the top guider moves by about 3 mm and 1 mm RMS
//! over the run (a secant on one simulation at the effect's typical size);
//! each noise level and seed gives one synthetic measurement (top guider, 100
//! Hz, jitter, 2% dropouts). Pairs and triples are drawn at random (seeded)
//! from the effects that leave a trace. Out-of-library cases hide a wrong
//! segment length, a wrong hole circle that is not a scale of the nominal
//! one... (see `OUT_OF_LIBRARY`). Term cases hide a term of the discovery
//! dictionary directly (`matrix::dictionary_cases`); wall cases a wall the
//! top guider hits (`matrix::wall_measurement`), in neither the library nor
//! the dictionary. Null runs hide nothing.
//!
//! A single or combined case is right when the named set is the hidden one
//! and each hidden parameter is within 10% of its deviation from nominal (or
//! 10% of its typical size, when larger). An effect too weak to leave a trace
//! (the 3 mm secant needs a value outside its range) is right when the
//! verdict is "agrees" or the effect is reported not testable. A null run is
//! right when it "agrees"; an out-of-library run when it is "unexplained" or
//! "discovered" (the library must not claim it); a term case when it is
//! "discovered" with a term of the hidden one's form at its place; a wall
//! case when it is "unexplained" with the onset within 0.1 s of the first
//! contact.
//!
//! Options: `--scenarios a,b,..` (default: every built-in paper scenario and
//! excite), `--seeds N` (default 5), `--noise 0.0003,0.001` (m), `--pairs N`
//! and `--triples N` per scenario (default 6 and 3), `--only single,pair,
//! triple,null,out,term,wall,speed` (default all), `--dt S` (default: the scenario's),
//! `--threads N` (default 2); `-- --help` lists them. A value that does not
//! parse is an error that names its flag.

use srcbot::discrepancy::matrix::{self, MatrixOptions};
use srcbot::discrepancy::synth::{SynthOptions, synth};
use srcbot::discrepancy::{Options, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;
use std::time::Instant;

fn main() {
    let a = MatrixOptions::from_bench_args(std::env::args_os()).unwrap_or_else(|e| e.exit());
    if a.wants("speed") {
        let opts = Options {
            threads: a.threads,
            ..Options::default()
        };
        let sc = builtin("fig6b").expect("fig6b");
        let m = synth(
            &sc,
            &SynthOptions {
                effects: Effects {
                    actuation_delay: 0.03,
                    ..Effects::default()
                },
                seed: 2,
                ..SynthOptions::default()
            },
        )
        .expect("synth");
        let t = Instant::now();
        let out = run_workflow(&sc, &m, &opts, &|_, _, _| {}).expect("workflow");
        println!(
            "SPEED fig6b 15 s at dt = {} s, whole library, {} threads: {:.1} s wall, {} simulations ({}); target ≤ 10 s",
            sc.sim.integration.dt,
            a.threads,
            t.elapsed().as_secs_f64(),
            out.simulations,
            out.verdict()
        );
        // The library and the dictionary searched: a chamber 6 mm short,
        // which the default library leaves out (natural_length is opt-in).
        // Median of five runs (seeds 1-5).
        let mut walls = Vec::new();
        let mut last = String::new();
        for seed in 1..=5 {
            let m = synth(
                &sc,
                &SynthOptions {
                    effects: Effects {
                        natural_length: vec![0.057, 0.057, 0.051, 0.057, 0.057],
                        ..Effects::default()
                    },
                    seed,
                    ..SynthOptions::default()
                },
            )
            .expect("synth");
            let t = Instant::now();
            let cpu0 = cpu_seconds();
            let stages = std::sync::Mutex::new(Vec::<(usize, usize, f64, f64)>::new());
            let progress = |_done: usize, total: usize, stage: usize| {
                let now = t.elapsed().as_secs_f64();
                let mut s = stages.lock().unwrap_or_else(|e| e.into_inner());
                match s.last_mut() {
                    Some(l) if l.0 == stage && l.1 == total => l.3 = now,
                    _ => s.push((stage, total, now, now)),
                }
            };
            let out = run_workflow(&sc, &m, &opts, &progress).expect("workflow");
            let wall = t.elapsed().as_secs_f64();
            walls.push(wall);
            last = format!("{} simulations, {}", out.simulations, out.kind.as_str());
            let stages = stages.into_inner().unwrap_or_else(|e| e.into_inner());
            let list: Vec<String> = stages
                .iter()
                .map(|(s, n, a, b)| format!("{s}[{n}] {a:.1}-{b:.1}"))
                .collect();
            println!(
                "  seed {seed}: {wall:.1} s wall, {:.1} s CPU, {last}; stages (stage[items] from-to s): {}",
                cpu_seconds() - cpu0,
                list.join(", ")
            );
        }
        walls.sort_by(f64::total_cmp);
        println!(
            "SPEED fig6b 15 s at dt = {} s, library and dictionary, {} threads: median {:.1} s wall of 5 ({:?}; last: {last}); target ≤ 20 s",
            sc.sim.integration.dt, a.threads, walls[2], walls
        );
    }
    let started = Instant::now();
    let mut calibrations = Vec::new();
    for name in &a.scenarios {
        match matrix::calibrate(name, &a) {
            Some(c) => calibrations.push(c),
            None => println!("unknown scenario {name}"),
        }
    }
    let mut results = Vec::new();
    for case in matrix::cases(&calibrations, &a) {
        if let Some(r) = matrix::run_case(&case, &a) {
            println!("{}", r.line);
            results.push(r);
        }
    }
    print!(
        "{}",
        matrix::summary_text(&matrix::score(&results), started.elapsed().as_secs_f64())
    );
}

/// This process's CPU time (user and system), s, from /proc (0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // The fields after the command name, which is in parentheses.
    let after = stat.rsplit_once(')').map_or("", |(_, a)| a);
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of the line (11 and 12 after the
    // name), in clock ticks of 1/100 s on Linux.
    (ticks(11) + ticks(12)) / 100.0
}
