//! Generalised-force terms (`[[effects.term]]`): off means bit for bit
//! unchanged; each form does what `sim::terms` documents, checked against
//! the library effect it is equivalent to (an exact rewrite of the same
//! spring, damper or load, so the tolerance is round-off), or, for a
//! cable's tension, against the first-order expansion of rotated holes;
//! bad entries are file errors naming the file, the line and what was
//! expected.

use srcbot::sim::run::run;
use srcbot::sim::scenario::builtin;
use srcbot::sim::terms::{Dof, Term, TermKind};
use srcbot::sim::{
    Effects, Formulation, Inputs, Model, RobotParams, Scenario, SimSettings, scenario::External,
};

fn model(p: RobotParams, fx: Effects) -> Model {
    Model::with_effects_and_settings(p, Formulation::Multibody, &SimSettings::default(), fx)
        .expect("valid model")
}

fn terms(t: Vec<Term>) -> Effects {
    Effects {
        terms: t,
        ..Effects::default()
    }
}

/// Largest distance between the guider positions of two runs' samples, m.
fn max_gap(a: &srcbot::sim::run::RunResult, b: &srcbot::sim::run::RunResult) -> f64 {
    assert_eq!(a.observations.len(), b.observations.len());
    let mut worst = 0.0f64;
    for (x, y) in a.observations.iter().zip(&b.observations) {
        for (p, q) in x.world_from_guider.iter().zip(&y.world_from_guider) {
            worst = worst.max((p.translation - q.translation).norm());
        }
    }
    worst
}

fn fig6b(seconds: f64, fx: Effects) -> srcbot::sim::run::RunResult {
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = seconds;
    sc.effects = fx;
    run(&sc.model().unwrap(), &sc, 50).unwrap()
}

/// Reference: the run without terms. Terms at zero (every kind, a force of
/// zero) leave Fig 6(b) bit for bit unchanged over 2 s (tolerance 0).
#[test]
fn zero_terms_are_bit_identical() {
    let plain = fig6b(2.0, Effects::default());
    let mut zero = Vec::new();
    for kind in [
        TermKind::Constant,
        TermKind::Linear,
        TermKind::Cubic,
        TermKind::Velocity,
        TermKind::SignVelocity,
    ] {
        zero.push(Term::chamber(kind, 1, 5, Dof::BendX, 0.0));
    }
    zero.push(Term::tension(2, 3, 3, Dof::Axial, 0.0));
    zero.push(Term::force(5, [0.0; 3], 0.5));
    let with = fig6b(2.0, terms(zero));
    assert_eq!(with.final_state, plain.final_state);
    assert_eq!(with.observations, plain.observations);
}

/// A constant axial force F on chamber 3 is its chord spring -K (C - C0)
/// with the rest chord moved to C0 + F/K: the library's `natural_length`.
/// Reference: that run; tolerance 1e-12 m over 3 s of Fig 6(b) (the two
/// forms round differently, nothing more).
#[test]
fn a_constant_axial_term_is_a_natural_length() {
    let p = RobotParams::default();
    let k = p.linear_stiffness;
    let l0 = p.segment_length;
    let f = -0.004 * k;
    let mut nl = vec![l0; p.guiders];
    nl[2] = l0 + f / k;
    let a = fig6b(
        3.0,
        terms(vec![Term::chamber(TermKind::Constant, 3, 3, Dof::Axial, f)]),
    );
    let b = fig6b(
        3.0,
        Effects {
            natural_length: nl,
            ..Effects::default()
        },
    );
    let gap = max_gap(&a, &b);
    assert!(gap < 1e-12, "{gap} m");
    // And it moves the robot: 4 mm shorter.
    let plain = fig6b(3.0, Effects::default());
    assert!(max_gap(&a, &plain) > 3e-3);
}

/// A linear term v on both bends of every chamber is the bending spring
/// -(EI/L0 - v) u: the library's `stiffness_scale` of 1 - v L0/EI; a
/// velocity term c is the damper -(dθ - c) u̇: `viscous_damping` of -c. The
/// integrator treats a spring or damper implicitly (in its W matrix) and a
/// term explicitly; ROS2 is second order for any W, so the two runs differ
/// by the discretisation error alone. Reference: the library runs; the gap
/// over 3 s must be below 1 µm at dt = 1 ms and fall by at least 2.5 when
/// dt halves (second order: 4).
#[test]
fn linear_and_velocity_terms_are_stiffness_and_damping() {
    let p = RobotParams::default();
    let kb = p.bending_stiffness / p.segment_length;
    let v = 0.2 * kb;
    let c = -0.01;
    let cases = [
        (
            "linear",
            terms(vec![
                Term::chamber(TermKind::Linear, 1, 5, Dof::BendX, v),
                Term::chamber(TermKind::Linear, 1, 5, Dof::BendY, v),
            ]),
            Effects {
                stiffness_scale: [1.0 - v / kb, 1.0 - v / kb],
                ..Effects::default()
            },
        ),
        (
            "velocity",
            terms(vec![
                Term::chamber(TermKind::Velocity, 1, 5, Dof::BendX, c),
                Term::chamber(TermKind::Velocity, 1, 5, Dof::BendY, c),
            ]),
            Effects {
                viscous_damping: -c,
                ..Effects::default()
            },
        ),
    ];
    for (what, with_terms, library) in cases {
        let gap = |dt: f64| {
            let go = |fx: &Effects| {
                let mut sc = builtin("fig6b").unwrap();
                sc.sim.duration = 3.0;
                sc.sim.integration.dt = dt;
                sc.effects = fx.clone();
                run(&sc.model().unwrap(), &sc, (0.05 / dt).round() as u64).unwrap()
            };
            max_gap(&go(&with_terms), &go(&library))
        };
        let (g1, g2) = (gap(1e-3), gap(5e-4));
        assert!(g1 < 1e-6, "{what}: {g1} m at 1 ms");
        assert!(
            g2 < g1 / 2.5 || g1 < 1e-12,
            "{what}: {g1} m at 1 ms, {g2} m at 0.5 ms"
        );
    }
}

/// A force term is an external force from its switch-on time to the end:
/// the same run as the scenario's `[[external]]` from that time on (the
/// same addition into the same load), bit for bit.
#[test]
fn a_force_term_is_an_external_push_from_its_time_on() {
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 10.0;
    sc.external.clear();
    let mut pushed = sc.clone();
    pushed.external.push(External {
        t_start: 8.0,
        t_end: 100.0,
        guider: 5,
        force: [1.0, 0.5, 0.0],
        moment: [0.0; 3],
    });
    let mut term = sc.clone();
    term.effects = terms(vec![Term::force(5, [1.0, 0.5, 0.0], 8.0)]);
    let a = run(&pushed.model().unwrap(), &pushed, 50).unwrap();
    let b = run(&term.model().unwrap(), &term, 50).unwrap();
    assert_eq!(a.observations, b.observations);
    // Before 8 s the term does nothing.
    let plain = run(&sc.model().unwrap(), &sc, 50).unwrap();
    let before = (8.0 / sc.sim.integration.dt / 50.0) as usize;
    assert_eq!(a.observations[..before], plain.observations[..before]);
}

/// Cable 1's holes (at β = 0) rotated by a small δ add T r δ (-sin β, cos β)
/// to each chamber's bend force, to first order in δ (docs/discrepancy.md,
/// "Discovery"): a tension term of gain δ on every chamber's bend toward y. Reference: the library's `hole_angle` at δ = 0.02 rad under a
/// 4 N pull of cable 1 (gravity off); the term must reproduce the tip's
/// sideways shift within 3% (the expansion's error is of order δ and the
/// bend's own curvature, a few per cent here).
#[test]
fn a_tension_term_is_rotated_holes_to_first_order() {
    let p = RobotParams {
        gravity: [0.0; 3],
        ..RobotParams::default()
    };
    let pull = Inputs {
        motor_forces: vec![4.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let tip = |m: &Model| {
        let s = m.equilibrium(&pull).unwrap();
        let mut ws = m.workspace();
        m.observe(&s, &pull, &mut ws).unwrap().tip_in_world()
    };
    let delta = 0.02;
    let nominal = tip(&model(p.clone(), Effects::default()));
    let holes = tip(&model(
        p.clone(),
        Effects {
            hole_angle: vec![delta, 0.0, 0.0],
            ..Effects::default()
        },
    ));
    let term = tip(&model(
        p.clone(),
        terms(vec![Term::tension(1, 1, 5, Dof::BendY, delta)]),
    ));
    let want = holes - nominal;
    let got = term - nominal;
    assert!(
        want.y.abs() > 1e-4,
        "the rotation moves the tip sideways: {want}"
    );
    let err = (got - want).norm() / want.y.abs();
    assert!(err < 0.03, "term {got} vs holes {want}: {err}");
}

/// Bad entries are errors on the entry's line naming the key and what was
/// expected: an unknown kind, chamber 9 of 5, cable 4 of 3, a NaN value, a
/// missing coordinate, a force on a guider the robot lacks, keys of another
/// kind; and any term with the paper formulation.
#[test]
fn bad_terms_are_file_errors() {
    let head = "[robot]\nguiders = 5\n\n[[effects.term]]\n";
    for (body, line, words) in [
        ("kind = \"spring\"\n", 5, "constant"),
        (
            "kind = \"constant\"\nchamber = 9\ndof = \"axial\"\nvalue = 1.0\n",
            6,
            "1 (bottom) to 5",
        ),
        (
            "kind = \"constant\"\nchambers = [2, 1]\ndof = \"axial\"\nvalue = 1.0\n",
            6,
            "first ≤ last",
        ),
        (
            "kind = \"tension\"\nchamber = 1\ndof = \"bend_x\"\ncable = 4\nvalue = 0.1\n",
            8,
            "1 to 3",
        ),
        (
            "kind = \"linear\"\nchamber = 1\ndof = \"bend_x\"\nvalue = nan\n",
            8,
            "finite",
        ),
        (
            "kind = \"linear\"\nchamber = 1\ndof = \"bend_z\"\nvalue = 1.0\n",
            7,
            "bend_x",
        ),
        (
            "kind = \"linear\"\nchamber = 1\nvalue = 1.0\n",
            4,
            "bend_x, bend_y, twist or axial",
        ),
        (
            "kind = \"force\"\nguider = 6\nforce = [1.0, 0.0, 0.0]\n",
            6,
            "1 (bottom) to 5",
        ),
        (
            "kind = \"force\"\nguider = 2\nforce = [1.0, 0.0, 0.0]\nchamber = 2\n",
            8,
            "no such key",
        ),
        ("kind = \"force\"\nguider = 2\nforce = [1.0, 0.0]\n", 7, "3"),
        (
            "kind = \"force\"\nguider = 2\nforce = [1.0, 0.0, 0.0]\nfrom = -1.0\n",
            8,
            "≥ 0",
        ),
    ] {
        let src = format!("{head}{body}");
        let e = Scenario::from_toml(&src, "terms.toml").unwrap_err();
        let text = e.to_string();
        assert_eq!(e.line, Some(line), "{src}: {text}");
        assert!(text.contains("terms.toml"), "{text}");
        assert!(text.contains(words), "{src}: {text}");
    }
    let e = Scenario::from_toml(
        "[model]\nformulation = \"paper\"\n\n[[effects.term]]\nkind = \"constant\"\nchamber = 1\ndof = \"axial\"\nvalue = 1.0\n",
        "p.toml",
    )
    .unwrap_err();
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.message.contains("multibody"), "{e}");
}

/// Terms written by the discovery read back equal, as `[[effects.term]]`
/// tables with only their own keys.
#[test]
fn terms_round_trip_through_toml() {
    let mut sc = builtin("excite").unwrap();
    sc.effects.terms = vec![
        Term::chamber(TermKind::Constant, 1, 1, Dof::Axial, -31.0),
        Term::tension(3, 1, 5, Dof::BendY, 0.17),
        Term::force(5, [1.0, 0.5, 0.0], 8.0),
    ];
    let text = sc.to_toml().unwrap();
    assert_eq!(text.matches("[[effects.term]]").count(), 3, "{text}");
    assert!(!text.contains("guider = 5\nchamber"), "{text}");
    let back = Scenario::from_toml(&text, "t.toml").unwrap();
    assert_eq!(back.effects.terms, sc.effects.terms);
}

/// `srcbot discrepancy` on a scenario with a bad term refuses it with the
/// file and line, and writes nothing: the output folder is not created.
#[test]
fn a_bad_term_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("srcbot-bad-term-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let sc = dir.join("bad.toml");
    std::fs::write(
        &sc,
        "[robot]\nguiders = 5\n\n[[effects.term]]\nkind = \"constant\"\nchamber = 9\ndof = \"axial\"\nvalue = 1.0\n",
    )
    .unwrap();
    let m = dir.join("m.csv");
    std::fs::write(&m, "t,g5_x,g5_y,g5_z\n0,0,0,0.28\n0.1,0,0,0.28\n").unwrap();
    let out = dir.join("report");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_srcbot"))
        .arg("discrepancy")
        .arg(&sc)
        .arg(&m)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("bad.toml:6"), "{err}");
    assert!(err.contains("effects.term[0].chamber"), "{err}");
    assert!(!out.exists(), "nothing written");
}
