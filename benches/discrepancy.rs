//! `cargo bench --bench discrepancy`: wall time of the whole discrepancy
//! workflow on a 15 s run (Fig 6(b) at dt = 1 ms, a hidden 5 ms actuation
//! delay, the top guider at 100 Hz with 0.3 mm noise), every candidate of the
//! library, two worker threads. The target: under a minute on the
//! 2-core CI machine. Prints figures; asserts nothing (time is noisy here).

use srcbot::discrepancy::synth::{SynthOptions, synth};
use srcbot::discrepancy::{Options, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;
use std::time::Instant;

fn main() {
    let sc = builtin("fig6b").expect("fig6b");
    for (label, effects) in [
        (
            "hidden actuation_delay = 5 ms",
            Effects {
                actuation_delay: 0.005,
                ..Effects::default()
            },
        ),
        ("null data (noise only)", Effects::default()),
    ] {
        let opts = SynthOptions {
            effects,
            seed: 7,
            ..SynthOptions::default()
        };
        let t = Instant::now();
        let m = match synth(&sc, &opts) {
            Ok(m) => m,
            Err(e) => {
                println!("{label}: synthesis failed: {e}");
                continue;
            }
        };
        let synth_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        match run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}) {
            Ok(out) => println!(
                "fig6b 15 s, {label}: {} — held-out gap {:.2} -> {:.2} mm; {} simulations; workflow wall {:.1} s (synthesis {:.2} s)",
                out.verdict(),
                out.nominal_holdout.1,
                out.augmented_holdout.1,
                out.simulations,
                t.elapsed().as_secs_f64(),
                synth_s
            ),
            Err(e) => println!("{label}: workflow failed: {e}"),
        }
    }
}
