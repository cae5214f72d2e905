//! The discrepancy workflow on data with a hidden effect: for each
//! effect of the library, data synthesised from a truth model with that effect
//! at a realistic magnitude (a few mm at the tip), camera-like noise (0.3 mm
//! per axis at 100 Hz with timing jitter and 2% dropouts), three seeds each:
//! the workflow must name the effect, land its parameter within the stated
//! tolerance of the truth, and at least halve the held-out gap. Null data (no
//! effect, only noise) must give "the model agrees with the data".
//!
//! Then the paper's own step-hold-push-hold protocol (Fig 6(b)), where a run
//! ends in a static hold: a delay that only shows in transients, a stiffness
//! factor the run cannot inform, two effects at once, a robot that differs in
//! a way the library does not know (out of library: "unexplained"), null
//! data, cable channels without any camera, and the same report whatever the
//! thread count.
//!
//! Every line `CONFUSION truth=.. seed=.. named=..` printed here (run with
//! `--nocapture`) feeds the confusion matrix of the closing note.
//!
//! Both truth and fit run the `excite` scenario at dt = 2 ms instead of 1 ms:
//! the test checks identification, not integrator accuracy, and truth and fit
//! share the integrator, so the coarser step halves the run time without
//! changing what is tested (ROS2 is stable to about 3 ms).

use srcbot::discrepancy::synth::{Guiders, Observe, SynthOptions, synth};
use srcbot::discrepancy::workflow::VerdictKind;
use srcbot::discrepancy::{Options, library, run_workflow};
use srcbot::sim::Effects;
use srcbot::sim::scenario::builtin;

const SEEDS: [u64; 3] = [11, 12, 13];

fn scenario() -> srcbot::sim::Scenario {
    let mut sc = builtin("excite").expect("excite is built in");
    sc.sim.integration.dt = 0.002;
    // ROS2 (half the cost of the default ROS34PW2) on both sides.
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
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
            out.chosen,
            out.nominal_holdout.overall_mm,
            out.augmented_holdout.overall_mm,
            out.simulations,
            out.wall_s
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
        if out.augmented_holdout.overall_mm > 0.5 * out.nominal_holdout.overall_mm {
            failures.push(format!(
                "seed {seed}: held-out gap {:.3} -> {:.3} mm, not halved",
                out.nominal_holdout.overall_mm, out.augmented_holdout.overall_mm
            ));
        }
        if out.kind != VerdictKind::Explained {
            failures.push(format!("seed {seed}: verdict {:?}", out.kind));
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

/// Noise only: no effect may be named, for any seed, and the verdict is
/// "agrees".
#[test]
fn null_data_gives_agreement() {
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
            out.nominal_holdout.overall_mm,
            out.augmented_holdout.overall_mm
        );
        assert_eq!(
            out.kind,
            VerdictKind::Agrees,
            "seed {seed}: {}",
            out.verdict()
        );
        assert_eq!(
            out.verdict(),
            "the model agrees with the data",
            "seed {seed}"
        );
        named.extend(out.chosen);
    }
    assert!(named.is_empty(), "{named:?}");
}

/// Two effects that a run cannot tell apart must be reported as such: with
/// cable forces that only ever rise (0 → 2 → 5 N), a dead zone of s and a play
/// of half-width s give the same forces (F - s), so `cable_slack` and
/// `hysteresis` fit equally well (their ΔBIC agree to within the ambiguity
/// margin) and the verdict names the other one as equivalent on this run.
#[test]
fn indistinguishable_effects_are_reported_as_equivalent() {
    let mut sc = srcbot::sim::Scenario::empty("loading_only");
    sc.sim.duration = 3.0;
    sc.sim.integration.dt = 0.002;
    sc.actuation = vec![
        srcbot::sim::scenario::Actuation {
            t: 0.3,
            forces: vec![2.0, 0.0, 0.0],
        },
        srcbot::sim::scenario::Actuation {
            t: 1.2,
            forces: vec![5.0, 2.0, 0.0],
        },
        srcbot::sim::scenario::Actuation {
            t: 2.1,
            forces: vec![6.0, 3.0, 1.0],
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
    assert_eq!(out.chosen.len(), 1, "{}", out.verdict());
    let chosen = &out.chosen[0];
    assert!(
        chosen == "cable_slack" || chosen == "hysteresis",
        "{chosen}"
    );
    assert_eq!(out.equivalent.len(), 1, "{:?}", out.equivalent);
    assert_ne!(out.equivalent[0].effects[0], *chosen);
    assert!(
        out.verdict().contains("equivalent on this run"),
        "{}",
        out.verdict()
    );
}

/// The paper's Fig 6(b) protocol (step, hold, second step, hold, push, hold)
/// at dt = 2 ms with ROS2 on both sides (identification, not integrator
/// accuracy, is under test), top guider at 100 Hz with 0.5 mm noise.
fn fig6b() -> srcbot::sim::Scenario {
    let mut sc = builtin("fig6b").expect("fig6b is built in");
    sc.sim.integration.dt = 0.002;
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
    sc
}

fn synth_fig6b(
    truth: &srcbot::sim::Scenario,
    fx: Effects,
    seed: u64,
    observe: Observe,
) -> srcbot::discrepancy::Measured {
    let opts = SynthOptions {
        effects: fx,
        noise: 5e-4,
        seed,
        observe,
        ..SynthOptions::default()
    };
    synth(truth, &opts).expect("synthesis")
}

fn report(label: &str, out: &srcbot::discrepancy::Outcome) {
    println!(
        "FIG6B {label}: {} [{}] gap {:.3} -> {:.3} mm; params {:?}; not testable {:?}; {} sims, {:.1} s",
        out.verdict(),
        out.kind.as_str(),
        out.nominal_holdout.overall_mm,
        out.augmented_holdout.overall_mm,
        out.params
            .iter()
            .map(|p| format!(
                "{}={:.5}±{:.1e}{}",
                p.name,
                p.value,
                p.ci95,
                if p.informed { "" } else { " (uninformed)" }
            ))
            .collect::<Vec<_>>(),
        out.not_testable
            .iter()
            .map(|t| t.effect.as_str())
            .collect::<Vec<_>>(),
        out.simulations,
        out.wall_s
    );
}

/// A 30 ms motor delay on a run that ends in a static hold: judged on the
/// transients of the events (not on the final hold, where a delay leaves no
/// trace), it is named and fitted within 10%.
#[test]
fn fig6b_delay_is_found_on_a_step_and_hold_run() {
    let sc = fig6b();
    let fx = Effects {
        actuation_delay: 0.03,
        ..Effects::default()
    };
    let m = synth_fig6b(&sc, fx, 2, Observe::Top);
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("delay 30 ms", &out);
    assert_eq!(out.kind, VerdictKind::Explained, "{}", out.verdict());
    assert_eq!(
        out.chosen,
        vec!["actuation_delay".to_string()],
        "{}",
        out.verdict()
    );
    assert!(
        (out.effects.actuation_delay - 0.03).abs() < 0.003,
        "{}",
        out.effects.actuation_delay
    );
}

/// A 1.2x stiffness about u_x on an in-plane run (cable 1 and a push along
/// x): the u_y factor is not informed. It must stay at its nominal 1 in the
/// augmented model (never at a bound), and the report must say what would
/// identify it.
#[test]
fn fig6b_uninformed_parameter_stays_nominal() {
    let sc = fig6b();
    let fx = Effects {
        stiffness_scale: [1.2, 1.0],
        ..Effects::default()
    };
    let m = synth_fig6b(&sc, fx, 2, Observe::Top);
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("stiffness 1.2, 1", &out);
    assert_eq!(out.kind, VerdictKind::Explained, "{}", out.verdict());
    assert_eq!(
        out.chosen,
        vec!["stiffness_scale".to_string()],
        "{}",
        out.verdict()
    );
    let [sx, sy] = out.effects.stiffness_scale;
    assert!((sx - 1.2).abs() < 0.12, "u_x factor {sx}");
    assert_eq!(sy, 1.0, "u_y factor must stay nominal: {sy}");
    let p = out
        .params
        .iter()
        .find(|p| p.name == "stiffness_scale[1]")
        .expect("reported");
    assert!(!p.informed);
    assert!(
        p.note.as_deref().unwrap_or("").contains("push along y"),
        "{:?}",
        p.note
    );
}

/// Two effects at once on the paper's protocol: a 20 g payload and a 1.1x
/// stiffness about u_x (seed 3, 0.5 mm noise); both are named, the payload
/// within 10% and the stiffness within 0.05.
#[test]
fn fig6b_pair_of_effects_is_found() {
    let sc = fig6b();
    let fx = Effects {
        payload_mass: 0.02,
        stiffness_scale: [1.1, 1.0],
        ..Effects::default()
    };
    let m = synth_fig6b(&sc, fx, 3, Observe::Top);
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("payload 20 g + stiffness 1.1", &out);
    assert_eq!(out.kind, VerdictKind::Explained, "{}", out.verdict());
    let mut named = out.chosen.clone();
    named.sort();
    assert_eq!(
        named,
        vec!["payload_mass".to_string(), "stiffness_scale".to_string()]
    );
    assert!(
        (out.effects.payload_mass - 0.02).abs() < 0.002,
        "{}",
        out.effects.payload_mass
    );
    assert!((out.effects.stiffness_scale[0] - 1.1).abs() < 0.05);
}

/// Out of library: an input the scenario does not know, from 10 s a push
/// of 1 N along +y on the middle guider. No library effect acts from a time
/// on: the library alone (`discover: false`) must answer "unexplained", not
/// a confident wrong name, write nothing to the augmented model, and place
/// the onset at the push (reference: its 10 s; tolerance 0.1 s, the onset
/// accuracy the workflow promises). The discovery dictionary has a constant
/// force on each guider switched on at the onset: with it, on a run that
/// observes every guider, the run is "discovered", the force on guider 3
/// from within 0.1 s of 10 s, along +y (reference: the push, 1 N;
/// tolerance 10%).
#[test]
fn fig6b_out_of_library_gap_is_unexplained() {
    let sc = fig6b();
    let mut truth = sc.clone();
    truth.external.push(srcbot::sim::scenario::External {
        t_start: 10.0,
        t_end: 100.0,
        guider: 3,
        force: [0.0, 1.0, 0.0],
        moment: [0.0; 3],
    });
    let m = synth_fig6b(&truth, Effects::default(), 2, Observe::Top);
    let library_only = Options {
        discover: false,
        ..Options::default()
    };
    let out = run_workflow(&sc, &m, &library_only, &|_, _, _| {}).expect("workflow");
    report("unknown push at 10 s, library alone", &out);
    assert_eq!(out.kind, VerdictKind::Unexplained, "{}", out.verdict());
    assert!(out.chosen.is_empty());
    assert!(out.effects.is_off(), "{:?}", out.effects);
    assert!(out.verdict().starts_with("unexplained discrepancy"));
    let onset = out.onset.as_ref().expect("an onset");
    assert!((onset.t - 10.0).abs() <= 0.1, "{onset:?}");
    assert!(onset.channel.starts_with("g5_"), "{onset:?}");
    // Before the push every block is at the noise, after it none is.
    for b in &out.blocks {
        if b.t1 <= onset.t + 1e-9 {
            assert!(b.before <= 1.5, "{b:?}");
        } else if b.t0 >= onset.t - 1e-9 {
            assert!(!b.explained, "{b:?}");
        }
    }
    // The place of a force needs more than the top guider: from the top
    // alone a force on guider 2 of about twice the size moves the tip much
    // the same (found there: 1.9 N on guider 2), and the reading of a force
    // on a guider the run does not measure says so.
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("unknown push at 10 s, top guider, with the discovery", &out);
    let forces: Vec<_> = out.terms.iter().filter(|t| t.kind == "force").collect();
    assert!(!forces.is_empty(), "a force term: {}", out.verdict());
    for f in forces {
        if f.guider != Some(5) {
            assert!(f.reading.contains("is not measured"), "{f:?}");
        }
    }
    // Every guider observed:
    let m = synth_fig6b(
        &truth,
        Effects::default(),
        2,
        Observe::parse("all").unwrap(),
    );
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report(
        "unknown push at 10 s, every guider, with the discovery",
        &out,
    );
    assert_eq!(out.kind, VerdictKind::Discovered, "{}", out.verdict());
    let f = out
        .terms
        .iter()
        .find(|t| t.kind == "force")
        .unwrap_or_else(|| panic!("a force term: {}", out.verdict()));
    assert_eq!(f.guider, Some(3), "{f:?}");
    assert!((f.from.unwrap_or(f64::NAN) - 10.0).abs() <= 0.1, "{f:?}");
    assert!((f.value[1] - 1.0).abs() <= 0.1, "{f:?}");
}

/// Null data on the paper's protocol: "agrees".
#[test]
fn fig6b_null_data_agrees() {
    let sc = fig6b();
    let m = synth_fig6b(&sc, Effects::default(), 4, Observe::Top);
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("null", &out);
    assert_eq!(out.kind, VerdictKind::Agrees, "{}", out.verdict());
}

/// Cable channels only (encoders and motor currents, no camera): a play of
/// 0.5 N in the drive shows on the tensions and is named.
#[test]
fn cable_channels_alone_name_the_effect() {
    let sc = scenario();
    let fx = Effects {
        hysteresis: 0.5,
        ..Effects::default()
    };
    let opts = SynthOptions {
        effects: fx,
        seed: 6,
        observe: Observe {
            guiders: Guiders::None,
            cables: true,
        },
        ..SynthOptions::default()
    };
    let m = synth(&sc, &opts).expect("synthesis");
    assert!(!m.has_positions() && m.has_cables());
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("cables only, hysteresis 0.5 N", &out);
    assert_eq!(
        out.chosen,
        vec!["hysteresis".to_string()],
        "{}",
        out.verdict()
    );
    assert!(
        (out.effects.hysteresis - 0.5).abs() < 0.05,
        "{}",
        out.effects.hysteresis
    );
}

/// The same input gives the same report, bit for bit, on one thread and on
/// three: every parallel result is kept in input order and ties break by name.
#[test]
fn the_report_does_not_depend_on_threads() {
    let sc = scenario();
    let fx = Effects {
        cable_slack: 0.3,
        ..Effects::default()
    };
    let m = synth(
        &sc,
        &SynthOptions {
            effects: fx,
            seed: 9,
            ..SynthOptions::default()
        },
    )
    .expect("synthesis");
    let run = |threads| {
        let o = Options {
            threads,
            ..Options::default()
        };
        let out = run_workflow(&sc, &m, &o, &|_, _, _| {}).expect("workflow");
        let mut s = srcbot::discrepancy::report::summary(&m, &out);
        s.wall_s = 0.0;
        serde_json::to_string(&s).expect("json")
    };
    assert_eq!(run(1), run(3));
}

/// A motor delay on a run whose cable forces never change after t = 0 (the
/// §6.4 load run starts in the equilibrium of its cable force and only
/// pushes the tip) leaves no trace: the right answer is "agrees", with the
/// delay reported as not testable on this run.
#[test]
fn an_effect_without_trace_is_not_testable() {
    let mut sc = builtin("load_30deg_top").expect("built in");
    sc.sim.integration.dt = 0.002;
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
    let fx = Effects {
        actuation_delay: 0.03,
        ..Effects::default()
    };
    let m = synth_fig6b(&sc, fx, 5, Observe::Top);
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("load_30deg_top, delay 30 ms", &out);
    assert_eq!(out.kind, VerdictKind::Agrees, "{}", out.verdict());
    let t = out
        .not_testable
        .iter()
        .find(|t| t.effect == "actuation_delay")
        .expect("the delay is reported not testable");
    assert!(t.reason.contains("cable-force steps"), "{}", t.reason);
}

/// Holes drilled on a circle of 34 mm instead of the file's 40 mm: every
/// cable's moment arm is 0.85 of nominal, which `cable_moment_arm` names
/// (each factor within 0.03 of 0.85: cables 2 and 3 pull together in
/// Fig 6(b), so theirs are the less certain).
#[test]
fn fig6b_drilled_holes_are_a_moment_arm() {
    let sc = fig6b();
    let mut truth = sc.clone();
    truth.robot.cable_circle_diameter = 0.034;
    let m = synth_fig6b(&truth, Effects::default(), 2, Observe::Top);
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("cable circle 34 mm", &out);
    assert_eq!(out.kind, VerdictKind::Explained, "{}", out.verdict());
    assert!(
        out.chosen.contains(&"cable_moment_arm".to_string()),
        "{}",
        out.verdict()
    );
    for (k, f) in out.effects.cable_moment_arm.iter().enumerate() {
        if out
            .params
            .iter()
            .any(|p| p.name == format!("cable_moment_arm[{k}]") && p.informed)
        {
            assert!((f - 0.85).abs() < 0.03, "cable {}: {f}", k + 1);
        }
    }
}

/// `--register`: a camera frame 3 mm and 0.02 rad off the base, nothing else
/// hidden. The frame is fitted as a nuisance (within 0.5 mm and 2 mrad, a
/// sixth of the offsets), and the model then agrees; no effect is named.
#[test]
fn register_fits_the_camera_frame() {
    let sc = scenario();
    let fx = Effects {
        measurement_frame: [0.003, -0.002, 0.001, 0.0, 0.02, 0.0],
        ..Effects::default()
    };
    let m = synth(
        &sc,
        &SynthOptions {
            effects: fx.clone(),
            seed: 8,
            ..SynthOptions::default()
        },
    )
    .expect("synthesis");
    let opts = Options {
        register: true,
        ..Options::default()
    };
    let out = run_workflow(&sc, &m, &opts, &|_, _, _| {}).expect("workflow");
    report("register, frame only", &out);
    assert_eq!(out.kind, VerdictKind::Agrees, "{}", out.verdict());
    assert_eq!(out.frame.len(), 6);
    for (i, p) in out.frame.iter().enumerate() {
        let tol = if i < 3 { 5e-4 } else { 2e-3 };
        assert!(
            (p.value - fx.measurement_frame[i]).abs() < tol,
            "{}: {} vs {}",
            p.name,
            p.value,
            fx.measurement_frame[i]
        );
    }
}

/// §6.3's in-plane run pulls cables 2 and 3 only: with their holes on a
/// circle 10% too small, `cable_moment_arm` is named with factors 0.9
/// (within 0.01, ten times their 95% intervals here), and cable 1's factor,
/// which the run never moves, is reported not informed and kept at 1,
/// without hiding the two it does inform. On this run cables 2 and 3 turned
/// apart by δ with cos(60° + δ) = 0.9 cos 60° (about 3.2°) bend the robot
/// alike (`hole_angle`): the library search names one of the two and
/// reports the other as equivalent; the factors are then checked with
/// `hole_angle` left out.
#[test]
fn a_parameter_the_run_never_moves_hides_no_other() {
    let mut sc = builtin("inplane_a").expect("built in");
    sc.sim.integration.dt = 0.002;
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
    let fx = Effects {
        cable_moment_arm: [1.0, 0.9, 0.9],
        ..Effects::default()
    };
    let m = synth(
        &sc,
        &SynthOptions {
            effects: fx,
            seed: 1,
            ..SynthOptions::default()
        },
    )
    .expect("synthesis");
    let out = run_workflow(&sc, &m, &Options::default(), &|_, _, _| {}).expect("workflow");
    report("inplane_a, moment arms 1, 0.9, 0.9, whole library", &out);
    let v = out.verdict();
    assert!(
        (v.contains("cable_moment_arm") && v.contains("hole_angle") && v.contains("equivalent"))
            || out.chosen == vec!["cable_moment_arm".to_string()],
        "{v}"
    );
    let opts = Options {
        candidates: library::candidate_names()
            .into_iter()
            .filter(|n| *n != "hole_angle")
            .collect(),
        ..Options::default()
    };
    let out = run_workflow(&sc, &m, &opts, &|_, _, _| {}).expect("workflow");
    report("inplane_a, moment arms 1, 0.9, 0.9", &out);
    assert_eq!(
        out.chosen,
        vec!["cable_moment_arm".to_string()],
        "{}",
        out.verdict()
    );
    let [a1, a2, a3] = out.effects.cable_moment_arm;
    assert_eq!(a1, 1.0);
    assert!(
        (a2 - 0.9).abs() < 0.01 && (a3 - 0.9).abs() < 0.01,
        "{a2} {a3}"
    );
    assert!(!out.params[0].informed && out.params[1].informed && out.params[2].informed);
}
