//! The workflow names the TPU effects of the library (`viscoelastic`,
//! `natural_length`, `rest_bend`, `hole_angle`) when one is hidden in
//! synthetic data: one run each on the `excite` protocol (camera-like noise
//! 0.3 mm at 100 Hz with timing jitter and dropouts), the effect named
//! first, its value within 10% (of the truth, or of the truth's distance
//! from the nominal value for a length, which would otherwise be a loose
//! 5 mm) and the verdict "explained".
//!
//! As in `discrepancy_workflow.rs`, truth and fit run at dt = 2 ms with
//! ROS2: identification, not integrator accuracy, is under test.

use srcbot::discrepancy::synth::{Observe, SynthOptions, synth};
use srcbot::discrepancy::workflow::VerdictKind;
use srcbot::discrepancy::{Options, Outcome, library, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;

fn scenario() -> srcbot::sim::Scenario {
    let mut sc = builtin("excite").expect("excite is built in");
    sc.sim.integration.dt = 0.002;
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
    sc
}

/// The workflow's outcome on data from the truth `fx`, with `observe`,
/// searching the default effects and the opt-in `natural_length`.
fn outcome(fx: Effects, observe: Observe, seed: u64) -> (srcbot::sim::Scenario, Outcome) {
    let sc = scenario();
    let opts = SynthOptions {
        effects: fx,
        seed,
        observe,
        ..SynthOptions::default()
    };
    let m = synth(&sc, &opts).expect("synthesis");
    let opts = Options {
        candidates: library::searchable_names(),
        ..Options::default()
    };
    let out = run_workflow(&sc, &m, &opts, &|_, _, _| {}).expect("workflow");
    println!(
        "CONFUSION named={:?} verdict={} gap={:.3}->{:.3} mm sims={} wall={:.1}s",
        out.chosen,
        out.verdict(),
        out.nominal_holdout.overall_mm,
        out.augmented_holdout.overall_mm,
        out.simulations,
        out.wall_s
    );
    for c in &out.candidates {
        println!(
            "  candidate {:?}: ΔBIC {:.1}, rms {:.2}, significant {}, explains {}, rejected {:?}, params {:?}",
            c.effects,
            c.delta_bic,
            c.whitened_rms,
            c.significant,
            c.explains,
            c.rejected_because,
            c.params
                .iter()
                .map(|p| format!(
                    "{}={:.4}±{:.4}{}",
                    p.name,
                    p.value,
                    p.ci95,
                    if p.informed { "" } else { " (not informed)" }
                ))
                .collect::<Vec<_>>()
        );
    }
    (sc, out)
}

/// The effect `name` is named first and the verdict is "explained"; its
/// fitted parameters (in the library's order) are returned.
fn named(sc: &srcbot::sim::Scenario, out: &Outcome, name: &str) -> Vec<f64> {
    assert_eq!(
        out.chosen.first().map(String::as_str),
        Some(name),
        "{}",
        out.verdict()
    );
    assert_eq!(out.kind, VerdictKind::Explained, "{}", out.verdict());
    library::get_for(&out.effects, name, &sc.robot)
}

/// Chambers that relax to 75% of their stiffness with τ = 0.4 s (creep time
/// τ/r = 0.53 s, about the protocol's holds). Tolerances: 10% of the truth
/// on τ, and 10% of the Maxwell arm's share 1 − r = 0.25 on r (10% of r
/// itself, 0.075, would pass a fit that found a third of the arm).
#[test]
fn names_viscoelastic() {
    let mut fx = Effects::default();
    library::set(&mut fx, "viscoelastic", &[0.75, 0.4]);
    let (sc, out) = outcome(fx, Observe::Top, 11);
    let v = named(&sc, &out, "viscoelastic");
    assert!((v[0] - 0.75).abs() <= 0.025, "ratio {}", v[0]);
    assert!((v[1] - 0.4).abs() <= 0.04, "time constant {}", v[1]);
}

/// `natural_length` is searched only when asked for.
#[test]
fn natural_length_is_opt_in() {
    assert!(!library::candidate_names().contains(&"natural_length"));
    assert!(library::searchable_names().contains(&"natural_length"));
    for name in ["viscoelastic", "rest_bend", "hole_angle"] {
        assert!(library::candidate_names().contains(&name), "{name}");
    }
}

/// Chamber 2 six millimetres short (51 mm for 57), every guider observed
/// (the top guider alone tells only the sum of the lengths). Tolerance:
/// 10% of the 6 mm, 0.6 mm, on chamber 2; the others within 0.6 mm of L0.
#[test]
fn names_natural_length() {
    let mut fx = Effects::default();
    let mut rest = vec![0.057; 5];
    rest[1] = 0.051;
    library::set(&mut fx, "natural_length", &rest);
    let (sc, out) = outcome(fx, Observe::All, 12);
    let v = named(&sc, &out, "natural_length");
    for (i, (&got, &want)) in v.iter().zip(&rest).enumerate() {
        assert!((got - want).abs() <= 6e-4, "chamber {}: {got}", i + 1);
    }
}

/// The bottom chamber pre-curved by (0.04, −0.03) rad, every guider
/// observed. Tolerance: 10% of |u| = 0.05 rad on each component of
/// chamber 1, and the other chambers within that of straight.
#[test]
fn names_rest_bend() {
    let mut fx = Effects::default();
    let mut u = vec![0.0; 10];
    u[0] = 0.04;
    u[1] = -0.03;
    library::set(&mut fx, "rest_bend", &u);
    let (sc, out) = outcome(fx, Observe::All, 13);
    let v = named(&sc, &out, "rest_bend");
    for (i, (&got, &want)) in v.iter().zip(&u).enumerate() {
        assert!((got - want).abs() <= 0.005, "component {i}: {got}");
    }
}

/// Cable 1's holes 10° (0.1745 rad) off their angle, top guider observed.
/// Tolerance: 10% of the truth on cable 1, and the other cables within that
/// of 0.
#[test]
fn names_hole_angle() {
    let delta = 10f64.to_radians();
    let mut fx = Effects::default();
    library::set(&mut fx, "hole_angle", &[delta, 0.0, 0.0]);
    let (sc, out) = outcome(fx, Observe::Top, 14);
    let v = named(&sc, &out, "hole_angle");
    assert!((v[0] - delta).abs() <= 0.1 * delta, "cable 1: {}", v[0]);
    assert!(
        v[1].abs() <= 0.1 * delta && v[2].abs() <= 0.1 * delta,
        "{v:?}"
    );
}
