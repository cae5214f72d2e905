//! Encoders whose counts jitter: a run measured only by the cable-length
//! encoders (0.1 mm counts at 200 Hz, 30 µm of jitter before the counting),
//! on a robot 20% softer in bending, with spatial cable steps (the
//! `spatial_a` protocol, the paper's Fig 9(c): cables 1, 2, 3 act in turn,
//! each step held for 3 s). The channel noise is the jitter and the
//! quantiser's error together, √(σ² + q²/12) ≈ 41.7 µm, not the quantiser's
//! q/√12 = 28.9 µm alone; estimated so, the fitted stiffness explains the
//! run.

use srcbot::discrepancy::synth::{Guiders, Observe, SynthOptions, synth};
use srcbot::discrepancy::workflow::VerdictKind;
use srcbot::discrepancy::{Options, Quantity, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;

/// One count of the encoders, m.
const Q: f64 = 1e-4;
/// Jitter before the counting, m.
const SIGMA: f64 = 3e-5;

#[test]
fn jittering_encoders_name_a_softer_robot() {
    let mut sc = builtin("spatial_a").expect("spatial_a is built in");
    sc.sim.integration.dt = 0.002;
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
    let opts = SynthOptions {
        effects: Effects {
            stiffness_scale: [0.8, 0.8],
            ..Effects::default()
        },
        seed: 5,
        observe: Observe {
            guiders: Guiders::None,
            cables: true,
        },
        noise_cable_len: SIGMA,
        rate: 200.0,
        jitter: 0.0,
        dropout: 0.0,
        ..SynthOptions::default()
    };
    let mut m = synth(&sc, &opts).expect("synthesis");
    // Encoders only: the lengths, counted in whole steps (the synthesised
    // Gaussian noise is the jitter before the counting).
    m.channels.retain(|c| c.quantity == Quantity::CableLen);
    assert_eq!(m.channels.len(), 3);
    for c in &mut m.channels {
        for v in c.values.iter_mut().flatten() {
            *v = (*v / Q).round() * Q;
        }
        c.resolution = Some(Q);
    }
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    let want = (SIGMA * SIGMA + Q * Q / 12.0).sqrt();
    println!(
        "encoders: noise {:?} (want {want:.3e}), jitter {:?}, allowance {:.3}, verdict {}, named {:?} {:?}, gap {:.3} -> {:.3} mm, sims {}, wall {:.1} s",
        out.noise.channels,
        out.noise.jitter,
        out.noise.rms_allowance(),
        out.verdict(),
        out.chosen,
        out.effects.stiffness_scale,
        out.nominal_holdout.overall_mm,
        out.augmented_holdout.overall_mm,
        out.simulations,
        out.wall_s,
    );
    // Reference: √(σ² + q²/12) at the true σ; tolerance 10% (the holds'
    // positions within a step are a few dozen draws).
    for (i, n) in out.noise.channels.iter().enumerate() {
        assert!(
            (n / want - 1.0).abs() < 0.10,
            "cable {}: {n} vs {want}",
            i + 1
        );
        let j = out.noise.jitter[i].expect("a jitter estimate");
        assert!((j / SIGMA - 1.0).abs() < 0.25, "cable {}: σ {j}", i + 1);
    }
    assert_eq!(out.kind, VerdictKind::Explained, "{}", out.verdict());
    assert_eq!(
        out.chosen.first().map(String::as_str),
        Some("stiffness_scale")
    );
    for s in out.effects.stiffness_scale {
        assert!((s - 0.8).abs() < 0.02, "{:?}", out.effects.stiffness_scale);
    }
}
