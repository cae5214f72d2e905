//! The discrepancy workflow on data with a hidden effect (issue #7): for each
//! effect of the library, data synthesised from a truth model with that effect
//! at a realistic magnitude (a few mm at the tip), camera-like noise (0.3 mm
//! per axis at 100 Hz with timing jitter and 2% dropouts), three seeds each:
//! the workflow must name the effect, land its parameter within the stated
//! tolerance of the truth, and at least halve the held-out gap. Null data (no
//! effect, only noise) must give "no missing effect found".
//!
//! Every line `CONFUSION truth=.. seed=.. named=..` printed here (run with
//! `--nocapture`) feeds the confusion matrix of the closing note.
//!
//! Both truth and fit run the `excite` scenario at dt = 2 ms instead of 1 ms:
//! the test checks identification, not integrator accuracy, and truth and fit
//! share the integrator, so the coarser step halves the run time without
//! changing what is tested (ROS2 is stable to about 3 ms).

use srcbot::discrepancy::synth::{Observe, SynthOptions, synth};
use srcbot::discrepancy::{Options, library, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;

const SEEDS: [u64; 3] = [11, 12, 13];

fn scenario() -> srcbot::sim::Scenario {
    let mut sc = builtin("excite").expect("excite is built in");
    sc.sim.dt = 0.002;
    // ROS2 (half the cost of the default ROS34PW2) on both sides.
    sc.sim.integrator = srcbot::sim::IntegratorKind::Ros2;
    sc
}

/// Run the workflow on data with `effect = truth` hidden; check the name, each
/// parameter within `tol` (absolute, same unit), and the gap halving.
fn identify(effect: &str, truth: &[f64], tol: &[f64]) {
    identify_with(effect, truth, tol, Observe::Top);
}

fn identify_with(effect: &str, truth: &[f64], tol: &[f64], observe: Observe) {
    let sc = scenario();
    let mut fx = Effects::default();
    library::set(&mut fx, effect, truth);
    let mut failures = Vec::new();
    for seed in SEEDS {
        let opts = SynthOptions {
            effects: fx.clone(),
            seed,
            observe,
            ..SynthOptions::default()
        };
        let m = synth(&sc, &opts).expect("synthesis");
        let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
        let named = out.chosen.first().cloned().unwrap_or_else(|| "none".into());
        let fitted = library::get(&out.effects, effect);
        println!(
            "CONFUSION truth={effect} seed={seed} named={named} all={:?} fitted={fitted:?} truth_value={truth:?} gap={:.3}->{:.3} mm sims={} wall={:.1}s",
            out.chosen, out.nominal_holdout.1, out.augmented_holdout.1, out.simulations, out.wall_s
        );
        if named != effect {
            failures.push(format!("seed {seed}: named {named} ({})", out.verdict()));
            continue;
        }
        for i in 0..truth.len() {
            if (fitted[i] - truth[i]).abs() > tol[i] {
                failures.push(format!(
                    "seed {seed}: parameter {i} = {} vs truth {} (tolerance {})",
                    fitted[i], truth[i], tol[i]
                ));
            }
        }
        if out.augmented_holdout.1 > 0.5 * out.nominal_holdout.1 {
            failures.push(format!(
                "seed {seed}: held-out gap {:.3} -> {:.3} mm, not halved",
                out.nominal_holdout.1, out.augmented_holdout.1
            ));
        }
    }
    assert!(failures.is_empty(), "{effect}: {failures:#?}");
}

// Tolerances: 10% of the truth (the fits' own 95% intervals are 1-3%, so 10%
// leaves room for seed-to-seed scatter while still failing on a wrong
// mechanism, which fits far off or not at all).

#[test]
fn names_coulomb_friction() {
    identify("coulomb_friction", &[0.3], &[0.03]);
}

#[test]
fn names_viscous_damping() {
    identify("viscous_damping", &[0.005], &[0.0005]);
}

/// 3% softer about u_x only: per direction, so u_y must stay at 1 (±0.005,
/// a sixth of the mismatch).
#[test]
fn names_stiffness_scale() {
    identify("stiffness_scale", &[0.97, 1.0], &[0.005, 0.005]);
}

#[test]
fn names_cubic_stiffness() {
    identify("cubic_stiffness", &[5.0], &[0.5]);
}

#[test]
fn names_actuation_delay() {
    identify("actuation_delay", &[0.005], &[0.0005]);
}

#[test]
fn names_actuator_lag() {
    identify("actuator_lag", &[0.006], &[0.0006]);
}

#[test]
fn names_cable_slack() {
    identify("cable_slack", &[0.3], &[0.03]);
}

#[test]
fn names_hysteresis() {
    identify("hysteresis", &[0.15], &[0.015]);
}

#[test]
fn names_payload_mass() {
    identify("payload_mass", &[0.003], &[0.0003]);
}

/// Tilt 0.03 and -0.02 rad: tolerance 0.003 rad (10% of the larger).
#[test]
fn names_base_tilt() {
    identify("base_tilt", &[0.03, -0.02], &[0.003, 0.003]);
}

/// Every guider observed (x, y, z and θ): the θ channels are weighted by
/// their own noise estimate; the payload must still be found.
#[test]
fn names_payload_mass_with_every_guider_observed() {
    identify_with("payload_mass", &[0.003], &[0.0003], Observe::All);
}

/// Noise only: no effect may be named, for any seed.
#[test]
fn null_data_gives_no_missing_effect() {
    let sc = scenario();
    let mut named = Vec::new();
    for seed in SEEDS {
        let opts = SynthOptions {
            seed,
            ..SynthOptions::default()
        };
        let m = synth(&sc, &opts).expect("synthesis");
        let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
        println!(
            "CONFUSION truth=none seed={seed} named={} verdict={:?} gap={:.3}->{:.3} mm",
            out.chosen.first().map(|s| s.as_str()).unwrap_or("none"),
            out.verdict(),
            out.nominal_holdout.1,
            out.augmented_holdout.1
        );
        assert_eq!(out.verdict(), "no missing effect found", "seed {seed}");
        named.extend(out.chosen);
    }
    assert!(named.is_empty(), "{named:?}");
}

/// Two effects that a run cannot tell apart must be reported as such: with
/// cable forces that only ever rise (0 → 2 → 5 N), a dead zone of s and a play
/// of half-width s give the same forces (F - s), so `cable_slack` and
/// `hysteresis` fit equally well (their ΔBIC agree to within the ambiguity
/// margin) and the verdict says so.
#[test]
fn indistinguishable_effects_are_reported_as_ambiguous() {
    let mut sc = srcbot::sim::Scenario::empty("loading_only");
    sc.sim.duration = 3.0;
    sc.sim.dt = 0.002;
    sc.actuation = vec![
        srcbot::sim::scenario::Actuation {
            t: 0.3,
            forces: [2.0, 0.0, 0.0],
        },
        srcbot::sim::scenario::Actuation {
            t: 1.2,
            forces: [5.0, 2.0, 0.0],
        },
        srcbot::sim::scenario::Actuation {
            t: 2.1,
            forces: [6.0, 3.0, 1.0],
        },
    ];
    let opts = SynthOptions {
        effects: Effects {
            cable_slack: 0.4,
            ..Effects::default()
        },
        seed: 5,
        ..SynthOptions::default()
    };
    let m = synth(&sc, &opts).expect("synthesis");
    let wf = Options {
        candidates: vec!["cable_slack", "hysteresis"],
        ..Options::default()
    };
    let out = run_workflow(&sc, &m, &wf, &|_, _, _| {}).expect("workflow");
    let r = &out.rounds[0];
    let chosen = &r.candidates[r.chosen.expect("an effect is found")];
    assert!(
        chosen.effect == "cable_slack" || chosen.effect == "hysteresis",
        "{}",
        chosen.effect
    );
    assert_eq!(r.ambiguous_with.len(), 1, "{:?}", r.ambiguous_with);
    assert!(
        out.verdict().contains("explain the data about equally"),
        "{}",
        out.verdict()
    );
}
