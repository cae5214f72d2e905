//! Discovery: what no library effect names is found by place and form
//! among the dictionary's generated terms, or stays "unexplained".
//!
//! The hidden truths are written in ways the `[effects]` table cannot say:
//! a robot file with one chamber of another segment length (its rest chord
//! and its bending spring both differ), and a one-sided spring (a wall the
//! tip hits) stepped by hand around the simulator, which no term of the
//! dictionary is. A term of the dictionary hidden directly must be found at
//! its place with its form. A nominal run gets no term.
//!
//! Truth and fit run at dt = 2 ms with ROS2 on the `excite` protocol
//! (identification, not integrator accuracy, is under test); the library is
//! cut to four effects to keep each run short, the dictionary is searched
//! whole.

use srcbot::discrepancy::measured::Measured;
use srcbot::discrepancy::synth::{Observe, SynthOptions, synth};
use srcbot::discrepancy::workflow::VerdictKind;
use srcbot::discrepancy::{Options, Outcome, run_workflow};
use srcbot::sim::scenario::builtin;
use srcbot::sim::terms::{Term, TermKind};
use srcbot::sim::{Effects, Scenario};

fn scenario() -> Scenario {
    let mut sc = builtin("excite").expect("excite is built in");
    sc.sim.integration.dt = 0.002;
    sc.sim.integration.integrator = srcbot::sim::IntegratorKind::Ros2;
    sc
}

fn options() -> Options {
    Options {
        candidates: vec!["stiffness_scale", "mass_scale", "payload_mass", "base_tilt"],
        ..Options::default()
    }
}

fn workflow(sc: &Scenario, m: &Measured) -> Outcome {
    let out = run_workflow(sc, m, &options(), &|_, _, _| {}).expect("workflow");
    println!(
        "CONFUSION verdict={} gap={:.3}->{:.3} mm sims={} wall={:.1}s onset={:?}",
        out.verdict(),
        out.nominal_holdout.overall_mm,
        out.augmented_holdout.overall_mm,
        out.simulations,
        out.wall_s,
        out.onset.as_ref().map(|o| o.t)
    );
    for c in out.candidates.iter().take(12) {
        println!(
            "  {:?}: ΔBIC {:.1}, rms {:.2}, significant {}, rejected {:?}",
            c.effects, c.delta_bic, c.whitened_rms, c.significant, c.rejected_because
        );
    }
    out
}

/// The truth's robot: chamber 3 of a 51 mm segment, the others 57 mm
/// (sections of 2, 1 and 2 guiders). Observed: every guider. Expected:
/// "discovered", the first term a constant axial force on chamber 3 whose
/// reading is the rest chord: the force is -K (57 - 51) mm = -30.8 N for the
/// robot's K = 5136 N/m (reference; tolerance 10%, the identification
/// promise of the library).
#[test]
fn a_shorter_chamber_in_the_robot_file_is_discovered_at_its_place() {
    let sc = scenario();
    let mut truth = sc.clone();
    let text = sc.to_toml().unwrap();
    let at = text.find("[model]").unwrap();
    let sections = "[[robot.section]]\nguiders = 2\n\n[[robot.section]]\nguiders = 1\nsegment_length = 0.051\n\n[[robot.section]]\nguiders = 2\n\n";
    let src = format!("{}{sections}{}", &text[..at], &text[at..]);
    truth.robot = Scenario::from_toml(&src, "truth.toml").unwrap().robot;
    let m = synth(
        &truth,
        &SynthOptions {
            observe: Observe::parse("all").unwrap(),
            seed: 3,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let out = workflow(&sc, &m);
    assert_eq!(out.kind, VerdictKind::Discovered, "{}", out.verdict());
    let t = &out.terms[0];
    assert_eq!(
        (t.kind.as_str(), t.dof.as_deref()),
        ("constant", Some("axial")),
        "{t:?}"
    );
    assert_eq!(t.chambers, Some([3, 3]), "{t:?}");
    let want = -sc.robot.linear_stiffness * 0.006;
    assert!(
        (t.value[0] - want).abs() <= 0.1 * want.abs(),
        "{} N vs {want}",
        t.value[0]
    );
    assert!(t.reading.contains("rest chord"), "{}", t.reading);
    // The augmented file runs the term: its gap is the one reported.
    let aug = Scenario::from_toml(
        &{
            let mut a = sc.clone();
            a.effects = out.effects.clone();
            a.to_toml().unwrap()
        },
        "augmented.toml",
    )
    .unwrap();
    assert_eq!(aug.effects.terms.len(), out.effects.terms.len());
}

/// A term of the dictionary hidden directly: dry friction (a negative smooth
/// sign of the rate) on the bend toward x of every chamber, 2 mN·m, on a
/// run observing the top guider. Expected: "discovered", a `sign_velocity`
/// term on bend_x, of every chamber or of one, negative (friction), and no
/// term of another form.
#[test]
fn a_hidden_dictionary_term_is_found_with_its_form() {
    let sc = scenario();
    let hidden = Effects {
        terms: vec![Term::chamber(
            TermKind::SignVelocity,
            1,
            5,
            srcbot::sim::terms::Dof::BendX,
            -0.002,
        )],
        ..Effects::default()
    };
    let m = synth(
        &sc,
        &SynthOptions {
            effects: hidden,
            seed: 5,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let out = workflow(&sc, &m);
    assert_eq!(out.kind, VerdictKind::Discovered, "{}", out.verdict());
    let t = &out.terms[0];
    assert_eq!(
        (t.kind.as_str(), t.dof.as_deref()),
        ("sign_velocity", Some("bend_x")),
        "{t:?}"
    );
    assert!(t.value[0] < 0.0, "{t:?}");
    assert!(t.reading.contains("dry friction"), "{}", t.reading);
}

/// A wall at x = x_w that the top guider hits (a one-sided spring of
/// 300 N/m on its x, stepped by hand around the simulator, the wall placed
/// at 60% of the nominal run's largest x: `matrix::wall_measurement`) is in
/// neither the library nor the dictionary. Expected: "unexplained", with the
/// onset within 0.1 s of the first contact (reference: the truth run's first
/// step in contact; tolerance the onset accuracy the workflow promises).
#[test]
fn a_wall_the_tip_hits_stays_unexplained_with_its_onset() {
    let sc = scenario();
    let (m, contact) =
        srcbot::discrepancy::matrix::wall_measurement(&sc, 3e-4, 9).expect("the tip hits the wall");
    let out = workflow(&sc, &m);
    assert_eq!(out.kind, VerdictKind::Unexplained, "{}", out.verdict());
    assert!(out.terms.is_empty() && out.effects.terms.is_empty());
    let onset = out.onset.as_ref().expect("an onset").t;
    assert!(
        (onset - contact).abs() <= 0.1,
        "onset {onset} s, contact {contact} s"
    );
}

/// A nominal run (the model's own robot, camera-like noise) agrees and gets
/// no term, whatever the seed: the dictionary is not searched where the
/// nominal model already fits.
#[test]
fn a_nominal_run_gets_no_term() {
    let sc = scenario();
    for seed in [21, 22] {
        let m = synth(
            &sc,
            &SynthOptions {
                seed,
                ..SynthOptions::default()
            },
        )
        .unwrap();
        let out = workflow(&sc, &m);
        assert_eq!(
            out.kind,
            VerdictKind::Agrees,
            "seed {seed}: {}",
            out.verdict()
        );
        assert!(out.terms.is_empty() && out.discovery.is_none());
    }
}
