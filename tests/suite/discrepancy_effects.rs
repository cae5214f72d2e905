//! The `[effects]` model extensions: off means unchanged, each effect does
//! what its documentation says (references and tolerances named per test),
//! and bad values are clear errors with the file line.

use srcbot::sim::effects::InputShaper;
use srcbot::sim::run::run;
use srcbot::sim::scenario::builtin;
use srcbot::sim::{
    Effects, ExternalForce, Formulation, Inputs, Model, RobotParams, Scenario, SimSettings, step,
};

fn no_gravity() -> RobotParams {
    RobotParams {
        gravity: [0.0, 0.0, 0.0],
        ..RobotParams::default()
    }
}

fn model(p: RobotParams, fx: Effects) -> Model {
    Model::with_effects_and_settings(p, Formulation::Multibody, &SimSettings::default(), fx)
        .expect("valid model")
}

fn tip_force(f: [f64; 3]) -> Inputs {
    Inputs {
        external: vec![ExternalForce {
            guider: 5,
            force: f,
        }],
        ..Inputs::default()
    }
}

/// Reference: the model without the table. Every effect off must leave a run
/// bit for bit unchanged (tolerance 0), here Fig 6(b) for 3 s.
#[test]
fn effects_off_is_bit_identical() {
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 3.0;
    let plain = Model::new(sc.robot.clone(), sc.model.formulation, &sc.sim).unwrap();
    let with = plain.with_effects(Effects::default()).unwrap();
    assert_eq!(plain, with);
    let a = run(&plain, &sc, 100).unwrap();
    let b = run(&sc.model().unwrap(), &sc, 100).unwrap();
    assert_eq!(a.final_state, b.final_state);
    assert_eq!(a.observations, b.observations);
}

/// Delay: the dynamics see the command of t - delay, linearly interpolated
/// between the step commands, so a step at 0.1 s becomes a ramp over the step
/// [0.099 + d, 0.1 + d]. Reference: that definition; tolerance 1e-9 N.
#[test]
fn delay_shifts_a_step() {
    let fx = Effects {
        actuation_delay: 0.0105,
        ..Effects::default()
    };
    let mut s = InputShaper::new(&fx, [0.0; 3]);
    let dt = 1e-3;
    for k in 0..200 {
        let t = k as f64 * dt;
        let cmd = if t >= 0.1 - 1e-12 { 10.0 } else { 0.0 };
        let out = s.apply(t, dt, [cmd, 0.0, 0.0])[0];
        if t <= 0.099 + 0.0105 - 1e-9 {
            assert!(out.abs() < 1e-9, "t = {t}: {out}");
        }
        if t >= 0.1 + 0.0105 + 1e-9 {
            assert!((out - 10.0).abs() < 1e-9, "t = {t}: {out}");
        }
    }
}

/// Lag: the exact discretisation of τ Ḟ + F = u for held u gives
/// F_k = u (1 - e^{-k dt/τ}). Reference: that closed form; tolerance 1e-12 N.
#[test]
fn lag_follows_the_first_order_response() {
    let tau = 0.02;
    let fx = Effects {
        actuator_lag: tau,
        ..Effects::default()
    };
    let mut s = InputShaper::new(&fx, [0.0; 3]);
    let dt = 1e-3;
    for k in 1..=100 {
        let out = s.apply((k - 1) as f64 * dt, dt, [10.0, 0.0, 0.0])[0];
        let expect = 10.0 * (1.0 - (-(k as f64) * dt / tau).exp());
        assert!((out - expect).abs() < 1e-12, "k = {k}: {out} vs {expect}");
    }
}

/// Slack and play. Reference: F_eff = max(F - s, 0) and the play operator
/// clamp(y, u - h, u + h); tolerance 1e-12 N.
#[test]
fn slack_and_hysteresis() {
    let slack = Effects {
        cable_slack: 0.5,
        ..Effects::default()
    };
    let mut s = InputShaper::new(&slack, [0.0; 3]);
    assert_eq!(s.apply(0.0, 1e-3, [0.3, 2.0, 0.0]), [0.0, 1.5, 0.0]);
    let play = Effects {
        hysteresis: 1.0,
        ..Effects::default()
    };
    let mut p = InputShaper::new(&play, [0.0; 3]);
    let seq = [(10.0, 9.0), (9.5, 9.0), (5.0, 6.0), (5.5, 6.0), (0.0, 1.0)];
    for (k, (u, y)) in seq.iter().enumerate() {
        let out = p.apply(k as f64 * 1e-3, 1e-3, [*u, 0.0, 0.0])[0];
        assert!((out - y).abs() < 1e-12, "u = {u}: {out} vs {y}");
    }
    // Starting in the equilibrium of 4 N, reached by loading: 4 - h.
    let q = InputShaper::new(&play, [4.0, 0.0, 0.0]);
    assert_eq!(q.past_output(), [3.0, 0.0, 0.0]);
}

/// Stiffness per direction: a small tip force deflects the discrete chain by
/// F L0³/EI (n³/3 - n/12) (docs/model.md: 7.5936 mm for 0.1 N). With
/// `stiffness_scale = [1, 0.5]` the deflection along x (which bends u_x) keeps
/// that value and the one along y (which bends u_y) doubles. Tolerance 1%: the
/// formula is the small-force limit and 0.1 N deflects by 7.6 mm.
#[test]
fn stiffness_scale_per_direction() {
    let fx = Effects {
        stiffness_scale: [1.0, 0.5],
        ..Effects::default()
    };
    let m = model(no_gravity(), fx);
    let mut ws = m.workspace();
    let reference = 7.5936e-3;
    // A force along +x bends about the y axis: the u_x coordinate (rotation
    // axis (-sin φ, cos φ, 0) at φ = 0 is y).
    let sx = m.equilibrium(&tip_force([0.1, 0.0, 0.0])).unwrap();
    let dx = m
        .observe(&sx, &tip_force([0.1, 0.0, 0.0]), &mut ws)
        .unwrap()
        .tip_in_world()
        .x;
    let sy = m.equilibrium(&tip_force([0.0, 0.1, 0.0])).unwrap();
    let dy = m
        .observe(&sy, &tip_force([0.0, 0.1, 0.0]), &mut ws)
        .unwrap()
        .tip_in_world()
        .y;
    assert!((dx - reference).abs() < 0.01 * reference, "x: {dx}");
    assert!(
        (dy - 2.0 * reference).abs() < 0.01 * 2.0 * reference,
        "y: {dy}"
    );
}

/// Hardening: under cable 1 every segment bends by about the same angle; with
/// k3 the torque balance k θ + k3 θ³ = k θ_lin (θ_lin from the linear model)
/// predicts the smaller angle. Tolerance 2%: the cable's torque changes a
/// little with the angle (chord shortening), which the balance ignores.
#[test]
fn cubic_stiffness_hardens_the_bend() {
    let pull = Inputs {
        motor_forces: vec![7.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let theta = |m: &Model| {
        let s = m.equilibrium(&pull).unwrap();
        let mut ws = m.workspace();
        m.observe(&s, &pull, &mut ws).unwrap().segments[0].theta
    };
    let lin = theta(&model(no_gravity(), Effects::default()));
    let k3 = 50.0;
    let hard = theta(&model(
        no_gravity(),
        Effects {
            cubic_stiffness: k3,
            ..Effects::default()
        },
    ));
    let k = RobotParams::default().bending_stiffness / RobotParams::default().segment_length;
    let mut th = lin;
    for _ in 0..50 {
        th -= (k * th + k3 * th.powi(3) - k * lin) / (k + 3.0 * k3 * th * th);
    }
    assert!(
        hard < lin * 0.95,
        "hardening must reduce the bend: {hard} vs {lin}"
    );
    assert!((hard - th).abs() < 0.02 * th, "{hard} vs predicted {th}");
}

/// Payload: upright under gravity chamber i shortens by (n - i + 1) m g / K
/// (docs/model.md); a payload M on the top guider adds M g / K to every
/// chamber. Tolerance 1e-6 relative (the axial spring is linear; the residual
/// is the equilibrium solver's).
#[test]
fn payload_mass_compresses_every_chamber() {
    let big = 0.2;
    let m = model(
        RobotParams::default(),
        Effects {
            payload_mass: big,
            ..Effects::default()
        },
    );
    let s = m.equilibrium(&Inputs::default()).unwrap();
    let p = RobotParams::default();
    for i in 1..=5 {
        let expect = ((5 - i + 1) as f64 * p.guider_mass + big) * 9.81 / p.linear_stiffness;
        let short = p.segment_length - m.chord(&s.q, i - 1);
        assert!(
            (short - expect).abs() < 1e-6 * expect.max(1e-9) + 1e-12,
            "chamber {i}: {short} vs {expect}"
        );
    }
}

/// Tilt: `base_tilt = [α, 0]` is documented as gravity Rᵀ g with R = Rx(α),
/// i.e. (0, -g sin α, -g cos α). Reference: the same robot with that gravity
/// vector written out; tolerance 1e-12 m.
#[test]
fn base_tilt_rotates_gravity() {
    let a: f64 = 0.1;
    let tilted = model(
        RobotParams::default(),
        Effects {
            base_tilt: [a, 0.0],
            ..Effects::default()
        },
    );
    let explicit = model(
        RobotParams {
            gravity: [0.0, -9.81 * a.sin(), -9.81 * a.cos()],
            ..RobotParams::default()
        },
        Effects::default(),
    );
    let i = Inputs::default();
    let (s1, s2) = (
        tilted.equilibrium(&i).unwrap(),
        explicit.equilibrium(&i).unwrap(),
    );
    let mut ws = tilted.workspace();
    let t1 = tilted.observe(&s1, &i, &mut ws).unwrap().tip_in_world();
    let t2 = explicit.observe(&s2, &i, &mut ws).unwrap().tip_in_world();
    assert!((t1 - t2).norm() < 1e-12, "{t1:?} vs {t2:?}");
    assert!(t1.y < -1e-4, "the tip leans toward -y: {t1:?}");
}

/// Extra damping: the overshoot of the tip after a 3 N step falls as the
/// bending damping grows (the nominal robot rings at about 2.5 Hz).
#[test]
fn viscous_damping_reduces_the_overshoot() {
    let overshoot = |d: f64| {
        let m = model(
            RobotParams::default(),
            Effects {
                viscous_damping: d,
                ..Effects::default()
            },
        );
        let pull = Inputs {
            motor_forces: vec![3.0, 0.0, 0.0],
            ..Inputs::default()
        };
        let fin = {
            let s = m.equilibrium(&pull).unwrap();
            let mut ws = m.workspace();
            m.observe(&s, &pull, &mut ws).unwrap().tip_in_world().x
        };
        let mut s = m.equilibrium(&Inputs::default()).unwrap();
        let mut ws = m.workspace();
        let mut peak: f64 = 0.0;
        for _ in 0..1000 {
            step(&m, &mut s, &pull, &mut ws).unwrap();
            peak = peak.max(m.observe(&s, &pull, &mut ws).unwrap().tip_in_world().x);
        }
        (peak - fin) / fin
    };
    let (a, b, c) = (overshoot(0.0), overshoot(0.02), overshoot(0.1));
    assert!(a > b && b > c, "overshoot {a} {b} {c}");
    assert!(a > 0.1, "the nominal robot overshoots: {a}");
}

/// Direction-dependent friction: while cable 1 is pulled in its top-span
/// tension is below the motor force; while the robot straightens and pays it
/// out, above. At rest it vanishes (the equilibrium equals the frictionless
/// one to 1e-12 rad).
#[test]
fn coulomb_friction_depends_on_sliding_direction() {
    let fx = Effects {
        coulomb_friction: 0.5,
        ..Effects::default()
    };
    let m = model(no_gravity(), fx);
    let free = model(no_gravity(), Effects::default());
    let f7 = Inputs {
        motor_forces: vec![7.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let (e1, e2) = (m.equilibrium(&f7).unwrap(), free.equilibrium(&f7).unwrap());
    for (a, b) in e1.q.iter().zip(&e2.q) {
        assert!((a - b).abs() < 1e-12);
    }
    // Pull in from straight.
    let mut s = m.equilibrium(&Inputs::default()).unwrap();
    let mut ws = m.workspace();
    for _ in 0..30 {
        step(&m, &mut s, &f7, &mut ws).unwrap();
    }
    let t_in = m.observe(&s, &f7, &mut ws).unwrap().cable_tension_top[0];
    assert!(t_in < 7.0 - 0.05, "pulled in: {t_in}");
    // Release from the 7 N pose to 3 N: the cable pays out.
    let f3 = Inputs {
        motor_forces: vec![3.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let mut s = e1;
    for _ in 0..30 {
        step(&m, &mut s, &f3, &mut ws).unwrap();
    }
    let t_out = m.observe(&s, &f3, &mut ws).unwrap().cable_tension_top[0];
    assert!(t_out > 3.0 + 0.02, "paid out: {t_out}");
}

/// The input-side effects run in `sim::run` too: with a delay the tip stays
/// put until the delayed step arrives.
#[test]
fn run_applies_the_input_effects() {
    let mut sc = Scenario::empty("delay");
    sc.sim.duration = 0.1;
    sc.actuation = vec![srcbot::sim::scenario::Actuation {
        t: 0.0,
        forces: vec![5.0, 0.0, 0.0],
    }];
    sc.effects.actuation_delay = 0.05;
    let m = sc.model().unwrap();
    let r = run(&m, &sc, 1).unwrap();
    let x_at = |t: f64| {
        r.observations
            .iter()
            .find(|o| (o.t - t).abs() < 1e-9)
            .unwrap()
            .tip_in_world()
            .x
    };
    assert!(x_at(0.04).abs() < 1e-9, "{}", x_at(0.04));
    assert!(x_at(0.09) > 1e-4, "{}", x_at(0.09));
}

#[test]
fn bad_effect_values_are_file_errors() {
    let src = "[robot]\nguiders = 5\n\n[effects]\ncable_slack = 0.1\nactuation_delay = -0.01\n";
    let e = Scenario::from_toml(src, "x.toml").unwrap_err();
    assert_eq!(e.line, Some(6), "{e}");
    assert!(e.message.contains("effects.actuation_delay"), "{e}");
    assert!(e.message.contains("expected"), "{e}");
    let e = Scenario::from_toml("[effects]\nfriction_typo = 1\n", "y.toml").unwrap_err();
    assert_eq!((e.line, e.column.is_some()), (Some(2), true), "{e}");
    let e = Scenario::from_toml("[effects]\npayload_guider = 9\n", "z.toml").unwrap_err();
    assert_eq!(e.line, Some(2), "{e}");
    let e = Scenario::from_toml(
        "[model]\nformulation = \"paper\"\n[effects]\ncubic_stiffness = 1.0\n",
        "p.toml",
    )
    .unwrap_err();
    assert!(e.message.contains("multibody"), "{e}");
    // A list of the wrong length, even one whose first elements are the
    // defaults, is an error on its line (never silently cut).
    for (src, want) in [
        (
            "[effects]\nstiffness_scale = [1, 1, 7]\n",
            "expected exactly 2",
        ),
        (
            "[effects]\ncable_moment_arm = [1, 0.9]\n",
            "expected exactly 3",
        ),
        (
            "[effects]\nmeasurement_frame = [0, 0, 0, 0, 0, 0, 1]\n",
            "expected exactly 6",
        ),
    ] {
        let e = Scenario::from_toml(src, "l.toml").unwrap_err();
        assert_eq!(e.line, Some(2), "{e}");
        assert!(e.to_string().contains(want), "{e}");
    }
    // Input-side effects work with the paper formulation.
    Scenario::from_toml(
        "[model]\nformulation = \"paper\"\n[effects]\nactuator_lag = 0.01\n",
        "q.toml",
    )
    .unwrap()
    .model()
    .unwrap();
}

/// A scenario with effects writes only the keys that are on and reads back equal.
#[test]
fn effects_round_trip_through_toml() {
    let mut sc = builtin("excite").unwrap();
    sc.effects.actuation_delay = 0.03;
    sc.effects.stiffness_scale = [0.9, 1.1];
    let text = sc.to_toml().unwrap();
    assert!(
        text.contains("[effects]") && text.contains("actuation_delay = 0.03"),
        "{text}"
    );
    assert!(!text.contains("cable_slack"), "{text}");
    assert_eq!(Scenario::from_toml(&text, "rt").unwrap(), sc);
    assert!(
        !builtin("fig6b")
            .unwrap()
            .to_toml()
            .unwrap()
            .contains("[effects]")
    );
}

/// Tip deflection (m) of `m` under a tip force `f` (N), at equilibrium.
fn tip_under(m: &Model, inputs: &Inputs) -> nalgebra::Vector3<f64> {
    let mut ws = m.workspace();
    let s = m.equilibrium(inputs).unwrap();
    m.observe(&s, inputs, &mut ws).unwrap().tip_in_world()
}

/// Cable moment arm: under cable 1 alone every segment bends by about
/// r F L0 / EI (notes in docs/model.md), linear in the hole radius r; a
/// factor 0.85 on cable 1's radius must bend the robot 0.85 times as much
/// (tolerance 2%: the chord shortening makes the bend slightly nonlinear),
/// and a factor on cable 2's radius must change nothing under cable 1.
#[test]
fn cable_moment_arm_scales_each_cables_bend() {
    let pull = Inputs {
        motor_forces: vec![7.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let nominal = tip_under(&model(no_gravity(), Effects::default()), &pull).x;
    let short = tip_under(
        &model(
            no_gravity(),
            Effects {
                cable_moment_arm: [0.85, 1.0, 1.0],
                ..Effects::default()
            },
        ),
        &pull,
    )
    .x;
    let other = tip_under(
        &model(
            no_gravity(),
            Effects {
                cable_moment_arm: [1.0, 0.7, 1.0],
                ..Effects::default()
            },
        ),
        &pull,
    )
    .x;
    assert!(nominal.abs() > 0.01, "cable 1 bends the robot: {nominal}");
    assert!(
        (short / nominal - 0.85).abs() < 0.02,
        "{short} vs {nominal}"
    );
    assert!((other - nominal).abs() < 1e-12, "{other} vs {nominal}");
}

/// Per-chamber stiffness: a chamber twice as stiff takes half the bend of
/// its neighbours under pure cable tension (constant curvature per chamber:
/// θ_i = r F L0 / (f_i EI)); tolerance 2% (chord shortening).
#[test]
fn segment_stiffness_changes_one_chamber() {
    let pull = Inputs {
        motor_forces: vec![7.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let m = model(
        no_gravity(),
        Effects {
            segment_stiffness: vec![1.0, 2.0, 1.0, 1.0, 1.0],
            ..Effects::default()
        },
    );
    let mut ws = m.workspace();
    let s = m.equilibrium(&pull).unwrap();
    let o = m.observe(&s, &pull, &mut ws).unwrap();
    let th: Vec<f64> = o.segments.iter().map(|g| g.theta).collect();
    assert!((th[1] / th[0] - 0.5).abs() < 0.02, "{th:?}");
    assert!((th[2] / th[0] - 1.0).abs() < 0.02, "{th:?}");
    // A list of the wrong length names the key and what was expected.
    let bad = Effects {
        segment_stiffness: vec![1.0, 2.0],
        ..Effects::default()
    };
    let e = Model::with_effects_and_settings(
        no_gravity(),
        Formulation::Multibody,
        &SimSettings::default(),
        bad,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("segment_stiffness") && e.contains("5 values"),
        "{e}"
    );
}

/// Axial stiffness and guider mass: upright under gravity, chamber i
/// shortens by (n - i + 1) m g / K (docs/model.md). With K scaled by 2 the
/// bottom chamber shortens half as much; with the mass scaled by 2, twice as
/// much. Tolerance 1e-3 relative (the chain is exactly linear axially up to
/// the geometry's second order).
#[test]
fn axial_stiffness_and_mass_scale_the_sag() {
    let sag = |fx: Effects| {
        let m = model(RobotParams::default(), fx);
        let s = m.equilibrium(&Inputs::default()).unwrap();
        RobotParams::default().segment_length - m.chord(&s.q, 0)
    };
    let nominal = sag(Effects::default());
    let p = RobotParams::default();
    let expect = 5.0 * p.guider_mass * 9.81 / p.linear_stiffness;
    assert!(
        (nominal / expect - 1.0).abs() < 1e-2,
        "{nominal} vs {expect}"
    );
    let stiff = sag(Effects {
        axial_stiffness_scale: 2.0,
        ..Effects::default()
    });
    let heavy = sag(Effects {
        mass_scale: 2.0,
        ..Effects::default()
    });
    assert!((stiff / nominal - 0.5).abs() < 1e-3, "{stiff} vs {nominal}");
    assert!((heavy / nominal - 2.0).abs() < 1e-3, "{heavy} vs {nominal}");
}

/// Eq 37 friction as an effect is `robot.friction` by another name: a model
/// with η = 0.1 in the robot and one with η = 0.1 as `eq37_friction` give the
/// same equilibrium (tolerance 0: the same sum enters the same code).
#[test]
fn eq37_friction_adds_to_the_robots() {
    let pull = Inputs {
        motor_forces: vec![7.0, 0.0, 0.0],
        ..Inputs::default()
    };
    let a = tip_under(
        &model(
            RobotParams {
                friction: 0.1,
                ..no_gravity()
            },
            Effects::default(),
        ),
        &pull,
    );
    let b = tip_under(
        &model(
            no_gravity(),
            Effects {
                eq37_friction: 0.1,
                ..Effects::default()
            },
        ),
        &pull,
    );
    assert_eq!(a, b);
}

/// Clock offset and camera frame act on the sampled observation only: a
/// clock running 20 ms ahead samples the robot at t - 0.02 (reference: the
/// same run sampled at shifted times, tolerance 1e-12 m), and a frame offset
/// by (1, 2, 3) mm and rotated 0.1 rad about z maps every position by
/// p' = Rz p + t (reference: that formula, tolerance 1e-12 m).
#[test]
fn clock_offset_and_measurement_frame_act_on_the_observation() {
    use srcbot::discrepancy::predict::predict;
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 1.0;
    let times: Vec<f64> = (0..50).map(|k| 0.3 + 0.01 * k as f64).collect();
    let plain = sc.model().unwrap();
    let p0 = predict(
        &plain,
        &sc,
        &times.iter().map(|t| t - 0.02).collect::<Vec<_>>(),
    )
    .unwrap();
    let clock = plain
        .with_effects(Effects {
            clock_offset: 0.02,
            ..Effects::default()
        })
        .unwrap();
    let p1 = predict(&clock, &sc, &times).unwrap();
    for k in 0..times.len() {
        for q in 0..4 {
            assert!(
                (p1.guider(k, 4)[q] - p0.guider(k, 4)[q]).abs() < 1e-12,
                "k {k} q {q}"
            );
        }
    }
    let frame = plain
        .with_effects(Effects {
            measurement_frame: [0.001, 0.002, 0.003, 0.0, 0.0, 0.1],
            ..Effects::default()
        })
        .unwrap();
    let pf = predict(&frame, &sc, &times).unwrap();
    let pn = predict(&plain, &sc, &times).unwrap();
    let (s, c) = 0.1f64.sin_cos();
    for k in 0..times.len() {
        let [x, y, z, th] = pn.guider(k, 4);
        let want = [c * x - s * y + 0.001, s * x + c * y + 0.002, z + 0.003, th];
        let got = pf.guider(k, 4);
        for (q, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g - w).abs() < 1e-12, "k {k} q {q}");
        }
    }
    // Neither changes the robot: `simulate` of such a file is the plain run.
    assert!(!clock.effects().changes_dynamics());
    assert!(!frame.effects().changes_dynamics());
}
