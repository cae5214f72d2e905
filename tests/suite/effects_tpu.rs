//! The effects a TPU robot shows, as `[effects]` keys: `viscoelastic`
//! (creep and relaxation of the chambers), `natural_length` (a chamber's
//! rest chord), `rest_bend` (a pre-curved chamber) and `hole_angle` (a
//! cable's holes drilled off their angle). Off means bit for bit unchanged;
//! each does what its documentation says, against a closed form or an
//! independent computation (named per test with its tolerance); bad values
//! are file errors naming the key, the value and the line.

use srcbot::sim::effects::Viscoelastic;
use srcbot::sim::run::run;
use srcbot::sim::scenario::builtin;
use srcbot::sim::{
    Effects, ExternalForce, ExternalMoment, Formulation, Inputs, Model, RobotParams, Scenario,
    SimSettings, step,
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

/// Reference: the run without the `[effects]` table. Each new key at its
/// off value (a ratio of 1 with any time constant, every chamber's rest
/// chord at L0, straight rest bends, zero hole errors) must leave Fig 6(b)
/// bit for bit unchanged over 3 s (tolerance 0), states included: the
/// viscoelastic state stays empty.
#[test]
fn off_values_are_bit_identical() {
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 3.0;
    let plain = run(&sc.model().unwrap(), &sc, 100).unwrap();
    assert!(plain.final_state.creep.is_empty());
    let l0 = sc.robot.segment_length;
    let n = sc.robot.guiders;
    let offs: Vec<(&str, Effects)> = vec![
        (
            "viscoelastic",
            Effects {
                viscoelastic: Viscoelastic {
                    ratio: 1.0,
                    time_constant: 7.0,
                },
                ..Effects::default()
            },
        ),
        (
            "natural_length",
            Effects {
                natural_length: vec![l0; n],
                ..Effects::default()
            },
        ),
        (
            "rest_bend",
            Effects {
                rest_bend: vec![[0.0, 0.0]; n],
                ..Effects::default()
            },
        ),
        (
            "hole_angle",
            Effects {
                hole_angle: vec![0.0; 3],
                ..Effects::default()
            },
        ),
    ];
    for (key, fx) in offs {
        let mut s = sc.clone();
        s.effects = fx;
        let r = run(&s.model().unwrap(), &s, 100).unwrap();
        assert_eq!(r.final_state, plain.final_state, "{key}");
        assert_eq!(r.observations, plain.observations, "{key}");
    }
}

/// A one-chamber robot (gravity off) under a constant moment M about y,
/// which loads u_x alone (the generalised force of a moment along the fixed
/// bending axis is M). Standard linear solid with instantaneous rate k0 =
/// EI/L0, relaxed rate r k0, relaxation time τ; with the damping d the
/// chamber obeys d ẋ + k0 x − (1 − r) k0 z = M, τ ż = x − z.
///
/// Reference 1: that pair of linear ODEs integrated independently (RK4,
/// 0.1 ms), from the simulator's own state at 0.1 s; tolerance 0.5% of the
/// final bend: the guider's inertia (a lag of about (Jθ + m (L0/2)²)/d ≈
/// 1.4 ms) and the Maxwell arm held over each 1 ms step (about h/2τ = 0.05%)
/// stay below it.
///
/// Reference 2: the quasi-static creep x(t) = M/k_r − (M/k_r − M/k0)
/// e^(−t/τ_c), τ_c = τ k0/k_r (docs/model.md); tolerance 1% of the final
/// bend after 0.5 s: the damping delays the creep by about d/k0 relative to
/// τ_c (0.85% in the exponent here).
#[test]
fn viscoelastic_chamber_creeps_under_a_held_moment() {
    let p = RobotParams {
        guiders: 1,
        ..no_gravity()
    };
    let (r, tau) = (0.5, 1.0);
    let fx = Effects {
        viscoelastic: Viscoelastic {
            ratio: r,
            time_constant: tau,
        },
        ..Effects::default()
    };
    let m = model(p.clone(), fx);
    let k0 = p.bending_stiffness / p.segment_length;
    let d = p.damping_bending;
    let moment = 0.005;
    let inputs = Inputs {
        moments: vec![ExternalMoment {
            guider: 1,
            moment: [0.0, moment, 0.0],
        }],
        ..Inputs::default()
    };
    let mut s = m.straight_state();
    assert_eq!(s.creep, vec![0.0; 4], "relaxed at rest");
    let mut ws = m.workspace();
    let dt = m.integration().dt;
    let total = 6.0;
    let steps = (total / dt).round() as usize;
    let mut xs = Vec::with_capacity(steps + 1);
    let mut zs = Vec::with_capacity(steps + 1);
    xs.push(s.q[0]);
    zs.push(s.creep[0]);
    for _ in 0..steps {
        step(&m, &mut s, &inputs, &mut ws).unwrap();
        xs.push(s.q[0]);
        zs.push(s.creep[0]);
    }
    assert!(s.q[1].abs() < 1e-12, "u_y stays 0: {}", s.q[1]);
    let kr = r * k0;
    let x_final = moment / kr;
    // It creeps: the bend at 6 s is far beyond the instantaneous M/k0.
    let i0 = (0.1 / dt).round() as usize;
    assert!(
        xs[steps] > 1.8 * moment / k0,
        "{} vs {}",
        xs[steps],
        moment / k0
    );
    // Reference 1.
    let f = |y: [f64; 2]| {
        [
            (moment - k0 * y[0] + (1.0 - r) * k0 * y[1]) / d,
            (y[0] - y[1]) / tau,
        ]
    };
    let mut y = [xs[i0], zs[i0]];
    let h = 1e-4;
    let sub = (dt / h).round() as usize;
    for (k, &x_sim) in xs.iter().enumerate().skip(i0) {
        if k > i0 {
            for _ in 0..sub {
                let a = f(y);
                let b = f([y[0] + 0.5 * h * a[0], y[1] + 0.5 * h * a[1]]);
                let c = f([y[0] + 0.5 * h * b[0], y[1] + 0.5 * h * b[1]]);
                let e = f([y[0] + h * c[0], y[1] + h * c[1]]);
                for j in 0..2 {
                    y[j] += h / 6.0 * (a[j] + 2.0 * b[j] + 2.0 * c[j] + e[j]);
                }
            }
        }
        assert!(
            (x_sim - y[0]).abs() < 5e-3 * x_final,
            "t = {:.3} s: simulated {x_sim} vs ODE {}",
            k as f64 * dt,
            y[0]
        );
    }
    // Reference 2.
    let tau_c = tau * k0 / kr;
    for (k, &x_sim) in xs.iter().enumerate().skip((0.5 / dt) as usize) {
        let t = k as f64 * dt;
        let want = x_final - (x_final - moment / k0) * (-t / tau_c).exp();
        assert!(
            (x_sim - want).abs() < 1e-2 * x_final,
            "t = {t:.3} s: simulated {x_sim} vs closed form {want}"
        );
    }
}

/// The static equilibrium is the relaxed one (a load held for long): the
/// bend under the moment is M / (r k0), and the Maxwell arms' dashpots sit
/// at the displacement from rest. Reference: that closed form; tolerance
/// 1e-9 relative (the equilibrium solver's).
#[test]
fn viscoelastic_equilibrium_is_relaxed() {
    let p = RobotParams {
        guiders: 1,
        ..no_gravity()
    };
    let r = 0.6;
    let m = model(
        p.clone(),
        Effects {
            viscoelastic: Viscoelastic {
                ratio: r,
                time_constant: 0.5,
            },
            ..Effects::default()
        },
    );
    let moment = 0.004;
    let inputs = Inputs {
        moments: vec![ExternalMoment {
            guider: 1,
            moment: [0.0, moment, 0.0],
        }],
        ..Inputs::default()
    };
    let s = m.equilibrium(&inputs).unwrap();
    let want = moment / (r * p.bending_stiffness / p.segment_length);
    assert!((s.q[0] / want - 1.0).abs() < 1e-9, "{} vs {want}", s.q[0]);
    assert_eq!(s.creep.len(), 4);
    assert_eq!(s.creep[0], s.q[0]);
    assert_eq!(s.creep[3], s.q[3] - p.segment_length);
    // Held there, nothing moves (the equilibrium of the dynamics too):
    // tolerance 1e-9 of the bend over 0.2 s.
    let mut s2 = s.clone();
    let mut ws = m.workspace();
    for _ in 0..200 {
        step(&m, &mut s2, &inputs, &mut ws).unwrap();
    }
    assert!(
        (s2.q[0] - s.q[0]).abs() < 1e-9 * want,
        "{} vs {}",
        s2.q[0],
        s.q[0]
    );
}

/// Natural length: with gravity off and nothing pulled, each chamber rests
/// at its listed chord (reference: the list; tolerance 1e-12 m, the
/// equilibrium solver's). Under a compressive tip force F along −z every
/// chamber carries F, so its chord is C_rest − F/K: the axial spring's force
/// is K (C − C_rest). Reference: that formula; tolerance 1e-9 m.
#[test]
fn natural_length_is_each_chambers_rest_chord() {
    let p = no_gravity();
    let rest = vec![0.057, 0.051, 0.060, 0.057, 0.055];
    let m = model(
        p.clone(),
        Effects {
            natural_length: rest.clone(),
            ..Effects::default()
        },
    );
    let s = m.equilibrium(&Inputs::default()).unwrap();
    for (i, r) in rest.iter().enumerate() {
        assert!((m.chord(&s.q, i) - r).abs() < 1e-12, "chamber {}", i + 1);
    }
    assert_eq!(m.straight_state().q[7], rest[1]);
    let f = 20.0;
    let push = Inputs {
        external: vec![ExternalForce {
            guider: 5,
            force: [0.0, 0.0, -f],
        }],
        ..Inputs::default()
    };
    let s = m.equilibrium(&push).unwrap();
    for (i, r) in rest.iter().enumerate() {
        let want = r - f / p.linear_stiffness;
        assert!(
            (m.chord(&s.q, i) - want).abs() < 1e-9,
            "chamber {}: {} vs {want}",
            i + 1,
            m.chord(&s.q, i)
        );
    }
}

/// Tip of `m` at its unloaded equilibrium (gravity off), m.
fn unloaded_tip(m: &Model) -> (srcbot::sim::State, nalgebra::Vector3<f64>) {
    let s = m.equilibrium(&Inputs::default()).unwrap();
    let mut ws = m.workspace();
    let tip = m
        .observe(&s, &Inputs::default(), &mut ws)
        .unwrap()
        .tip_in_world();
    (s, tip)
}

/// Rest bend: with gravity off and nothing pulled every chamber rests at its
/// listed bend, so chambers that all have the same rest bend u make one
/// circular arc. Each chamber's arc length is L = C (θ/2) / sin(θ/2) at
/// θ = |u|, the curvature κ = θ / L; after n chambers the tip is at
/// (1 − cos nθ)/κ along the bending plane's direction φ = atan2(u_y, u_x)
/// and sin(nθ)/κ up. Reference: that closed form; tolerance 1e-12 m.
#[test]
fn rest_bend_gives_the_constant_curvature_arc() {
    let p = no_gravity();
    let n = p.guiders;
    for u in [[0.1, 0.0], [0.06, -0.08]] {
        let m = model(
            p.clone(),
            Effects {
                rest_bend: vec![u; n],
                ..Effects::default()
            },
        );
        let (s, tip) = unloaded_tip(&m);
        for i in 0..n {
            assert!((s.q[4 * i] - u[0]).abs() < 1e-12 && (s.q[4 * i + 1] - u[1]).abs() < 1e-12);
        }
        let th = (u[0] * u[0] + u[1] * u[1]).sqrt();
        let phi = u[1].atan2(u[0]);
        let c = p.segment_length;
        let l = c * (th / 2.0) / (th / 2.0).sin();
        let kappa = th / l;
        let big = n as f64 * th;
        let radial = (1.0 - big.cos()) / kappa;
        let want = [radial * phi.cos(), radial * phi.sin(), big.sin() / kappa];
        for a in 0..3 {
            assert!(
                (tip[a] - want[a]).abs() < 1e-12,
                "u {u:?} axis {a}: {} vs {}",
                tip[a],
                want[a]
            );
        }
    }
    // One pre-curved chamber leaves the others straight.
    let mut rb = vec![[0.0, 0.0]; n];
    rb[1] = [0.0, 0.05];
    let m = model(
        p,
        Effects {
            rest_bend: rb,
            ..Effects::default()
        },
    );
    let (s, tip) = unloaded_tip(&m);
    assert!((s.q[5] - 0.05).abs() < 1e-12 && s.q[1].abs() < 1e-12 && s.q[9].abs() < 1e-12);
    assert!(tip[1] > 0.0 && tip[0].abs() < 1e-12, "{tip}");
}

/// A cable's holes rotated by δ: the robot file that places cable 1's
/// holes at 0° + δ (and the others at 120°, 240°) is the same robot.
/// Reference: that file; tolerance 1e-15 m on every hole (both compute
/// r (cos a, sin a) of the same angle) and 1e-12 m on every guider over
/// 2 s of Fig 6(b) (the rounding of 120° in radians is all that differs).
#[test]
fn hole_angle_equals_the_robot_file_with_those_holes() {
    let delta: f64 = 10f64.to_radians();
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 2.0;
    // As a file, the schedule lies within the shorter run.
    sc.actuation.retain(|a| a.t <= sc.sim.duration);
    sc.external.retain(|e| e.t_start <= sc.sim.duration);
    let mut with_effect = sc.clone();
    with_effect.effects.hole_angle = vec![delta, 0.0, 0.0];
    let file = format!(
        "{}\n[[robot.cable]]\nangle_deg = 10.0\n[[robot.cable]]\nangle_deg = 120.0\n[[robot.cable]]\nangle_deg = 240.0\n",
        sc.to_toml().unwrap()
    );
    let routed = Scenario::from_toml(&file, "routed.toml").expect("a valid robot file");
    let (ma, mb) = (with_effect.model().unwrap(), routed.model().unwrap());
    let (ta, tb) = (ma.cables(), mb.cables());
    assert_eq!((ta.count, &ta.ends), (tb.count, &tb.ends));
    for (a, b) in ta.holes.iter().zip(&tb.holes) {
        assert!((a - b).norm() < 1e-15, "{a} vs {b}");
    }
    let ra = run(&ma, &with_effect, 100).unwrap();
    let rb = run(&mb, &routed, 100).unwrap();
    for (oa, ob) in ra.observations.iter().zip(&rb.observations) {
        for (ga, gb) in oa.world_from_guider.iter().zip(&ob.world_from_guider) {
            assert!(
                (ga.translation - gb.translation).norm() < 1e-12,
                "t = {}",
                oa.t
            );
        }
    }
    // And the same key on the robot file's cables adds to their angles.
    let mut both = routed.clone();
    both.effects.hole_angle = vec![0.0, delta, 0.0];
    let t = both.model().unwrap();
    let h = t.cables().hole(3, 1);
    let a = h.y.atan2(h.x);
    assert!((a - (120f64.to_radians() + delta)).abs() < 1e-12, "{a}");
}

/// One cable pulled alone (gravity off): rotating its holes by δ rotates
/// the whole pose by δ about z, since the chambers bend alike in every
/// direction. Reference: the nominal tip rotated by δ; tolerance 1e-12 m.
#[test]
fn hole_angle_rotates_a_single_cables_bend() {
    let p = no_gravity();
    let pull = Inputs {
        motor_forces: vec![0.0, 4.0, 0.0],
        ..Inputs::default()
    };
    let tip = |m: &Model| {
        let s = m.equilibrium(&pull).unwrap();
        let mut ws = m.workspace();
        m.observe(&s, &pull, &mut ws).unwrap().tip_in_world()
    };
    let nominal = tip(&model(p.clone(), Effects::default()));
    for delta in [0.2f64, -0.5] {
        let got = tip(&model(
            p.clone(),
            Effects {
                hole_angle: vec![0.0, delta, 0.0],
                ..Effects::default()
            },
        ));
        let (s, c) = delta.sin_cos();
        let want = [
            c * nominal.x - s * nominal.y,
            s * nominal.x + c * nominal.y,
            nominal.z,
        ];
        for a in 0..3 {
            assert!(
                (got[a] - want[a]).abs() < 1e-12,
                "δ {delta} axis {a}: {} vs {}",
                got[a],
                want[a]
            );
        }
    }
}

/// Bad values are errors on the key's line that name the key and the value
/// (and what was expected); unknown sub-keys are refused.
#[test]
fn bad_tpu_effects_are_file_errors() {
    for (src, key, value) in [
        (
            "[robot]\nguiders = 5\n\n[effects]\nviscoelastic = { ratio = 0.0, time_constant = 1.0 }\n",
            "effects.viscoelastic.ratio",
            "0",
        ),
        (
            "[robot]\nguiders = 5\n\n[effects]\nviscoelastic = { ratio = 0.8, time_constant = -1.0 }\n",
            "effects.viscoelastic.time_constant",
            "-1",
        ),
        (
            "[robot]\nguiders = 5\n\n[effects]\nnatural_length = [0.057, 0.057]\n",
            "effects.natural_length",
            "2 values",
        ),
        (
            "[robot]\nguiders = 5\n\n[effects]\nnatural_length = [0.057, 0.057, 0.2, 0.057, 0.057]\n",
            "effects.natural_length",
            "0.2",
        ),
        (
            "[robot]\nguiders = 2\n\n[effects]\nrest_bend = [[0.1, 0.0], [2.0, 0.0]]\n",
            "effects.rest_bend",
            "[2, 0]",
        ),
        (
            "[robot]\nguiders = 5\n\n[effects]\nhole_angle = [0.0, 1.2, 0.0]\n",
            "effects.hole_angle",
            "1.2",
        ),
        (
            "[robot]\nguiders = 5\n\n[effects]\nhole_angle = [0.1]\n",
            "effects.hole_angle",
            "1 values",
        ),
    ] {
        let e = Scenario::from_toml(src, "bad.toml").unwrap_err();
        assert_eq!(e.line, Some(5), "{src}: {e}");
        let text = e.to_string();
        assert!(
            text.contains(key) && text.contains(value) && text.contains("expected"),
            "{src}: {text}"
        );
        assert!(text.contains("bad.toml"), "{text}");
    }
    // A pair of the wrong length, and an unknown sub-key, on their lines.
    let e =
        Scenario::from_toml("[effects]\nrest_bend = [[0.1, 0.0, 0.3]]\n", "p.toml").unwrap_err();
    assert_eq!(e.line, Some(2), "{e}");
    assert!(e.to_string().contains("expected exactly 2"), "{e}");
    let e = Scenario::from_toml(
        "[effects]\nviscoelastic = { ratio = 0.8, tau = 1 }\n",
        "v.toml",
    )
    .unwrap_err();
    assert_eq!(e.line, Some(2), "{e}");
    // They change the dynamics: the paper formulation refuses them.
    let e = Scenario::from_toml(
        "[model]\nformulation = \"paper\"\n[effects]\nhole_angle = [0.1, 0.0, 0.0]\n",
        "f.toml",
    )
    .unwrap_err();
    assert!(e.message.contains("multibody"), "{e}");
}

/// A scenario with the four keys writes them and reads back equal; off
/// values of `viscoelastic` are not written.
#[test]
fn tpu_effects_round_trip_through_toml() {
    let mut sc = builtin("excite").unwrap();
    sc.effects.viscoelastic = Viscoelastic {
        ratio: 0.8,
        time_constant: 0.3,
    };
    sc.effects.natural_length = vec![0.057, 0.051, 0.057, 0.057, 0.057];
    sc.effects.rest_bend = vec![[0.0, 0.0], [0.02, -0.01], [0.0; 2], [0.0; 2], [0.0; 2]];
    sc.effects.hole_angle = vec![0.17, 0.0, 0.0];
    let text = sc.to_toml().unwrap();
    for key in ["viscoelastic", "natural_length", "rest_bend", "hole_angle"] {
        assert!(text.contains(key), "{key}: {text}");
    }
    assert_eq!(Scenario::from_toml(&text, "rt").unwrap(), sc);
    let plain = builtin("excite").unwrap().to_toml().unwrap();
    assert!(!plain.contains("viscoelastic"), "{plain}");
}
