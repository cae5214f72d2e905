//! `cargo bench --bench discrepancy`: wall time of the whole discrepancy
//! workflow on 15 s runs at dt = 1 ms (the top guider at 100 Hz with 0.3 mm
//! noise, every candidate of the library, two worker threads): the `excite`
//! scenario stretched to 15 s with a hidden 5 ms actuation delay and with
//! noise only, and Fig 6(b) with the same delay (its held-out third is a
//! static hold, where a delay leaves no trace: the held-out safeguard must
//! then refuse it). The target: under a minute on the 2-core CI
//! machine. Prints figures; asserts nothing (time is noisy here).

use srcbot::discrepancy::synth::{SynthOptions, synth};
use srcbot::discrepancy::{Options, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;
use std::time::Instant;

fn main() {
    let mut stretched = builtin("excite").expect("excite");
    let k = 15.0 / stretched.sim.duration;
    stretched.sim.duration = 15.0;
    stretched.actuation.iter_mut().for_each(|a| a.t *= k);
    stretched.external.iter_mut().for_each(|e| {
        e.t_start *= k;
        e.t_end *= k;
    });
    let delay = Effects {
        actuation_delay: 0.005,
        ..Effects::default()
    };
    let fig6b = builtin("fig6b").expect("fig6b");
    for (sc, label, effects) in [
        (
            &stretched,
            "excite x15/9, hidden actuation_delay = 5 ms",
            delay.clone(),
        ),
        (
            &stretched,
            "excite x15/9, null data (noise only)",
            Effects::default(),
        ),
        (&fig6b, "fig6b, hidden actuation_delay = 5 ms", delay),
    ] {
        let opts = SynthOptions {
            effects,
            seed: 7,
            ..SynthOptions::default()
        };
        let t = Instant::now();
        let m = match synth(sc, &opts) {
            Ok(m) => m,
            Err(e) => {
                println!("{label}: synthesis failed: {e}");
                continue;
            }
        };
        let synth_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        match run_workflow(sc, &m, &Options::default(), &|_, _, _| {}) {
            Ok(out) => println!(
                "15 s, {label}: {} — held-out gap {:.2} -> {:.2} mm; {} simulations; workflow wall {:.1} s (synthesis {:.2} s)",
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
