//! Physics checks of the multibody and paper formulations. Each test names its
//! reference and its tolerance.

use srcbot::sim::run::{run, step_count};
use srcbot::sim::{
    ExternalForce, Formulation, Inputs, IntegrationParameters, IntegratorKind, Model, Observation,
    RobotParams, Scenario, SimSettings, State, step,
};

fn no_gravity() -> RobotParams {
    RobotParams {
        gravity: [0.0; 3],
        ..RobotParams::default()
    }
}

fn model(p: RobotParams, f: Formulation) -> Model {
    Model::new(p, f, &SimSettings::default()).unwrap()
}

fn tip_force(n: usize, f: [f64; 3]) -> Inputs {
    Inputs {
        external: vec![ExternalForce {
            guider: n,
            force: f,
        }],
        ..Inputs::default()
    }
}

fn observe(m: &Model, s: &State) -> Observation {
    let mut ws = m.workspace();
    m.observe(s, &Inputs::default(), &mut ws).unwrap()
}

/// Discrete chain of n springs EI/L0 whose guiders sit at the chord ends:
/// δ = F L0³/EI · (n³/3 − n/12) (`docs/model.md`: 7.5936 mm for 0.1 N, n = 5).
fn discrete_chain(f: f64, l0: f64, ei: f64, n: usize) -> f64 {
    let n = n as f64;
    f * l0.powi(3) / ei * (n.powi(3) / 3.0 - n / 12.0)
}

/// Small tip force, gravity off: within 1% of the discrete-chain value (the
/// 1% covers the geometric nonlinearity of a 2.7% tip slope and the axial
/// coupling, both of order slope² ≈ 0.1%), equal along x and y, and tending
/// to the cantilever F ℓ³/(3EI) as n grows at fixed total length.
#[test]
fn tip_force_matches_discrete_chain_and_cantilever_limit() {
    let f = 0.1;
    let p = no_gravity();
    let m = model(p.clone(), Formulation::Multibody);
    let sx = m.equilibrium(&tip_force(5, [f, 0.0, 0.0])).unwrap();
    let sy = m.equilibrium(&tip_force(5, [0.0, f, 0.0])).unwrap();
    let dx = observe(&m, &sx).tip_in_world().x;
    let dy = observe(&m, &sy).tip_in_world().y;
    let reference = discrete_chain(f, p.segment_length, p.bending_stiffness, 5);
    assert!(
        (reference - 7.5936e-3).abs() < 1e-7,
        "the note's figure: {reference}"
    );
    assert!(
        (dx - reference).abs() < 0.01 * reference,
        "x: {dx} vs {reference}"
    );
    // x and y: the same physics rotated by 90°, so equal to rounding.
    assert!((dx - dy).abs() < 1e-9 * reference, "x {dx} vs y {dy}");

    let total = 5.0 * p.segment_length;
    let cantilever = f * total.powi(3) / (3.0 * p.bending_stiffness);
    assert!((cantilever - 7.670e-3).abs() < 1e-6);
    let mut gaps = Vec::new();
    for n in [5usize, 10, 20, 40] {
        let pn = RobotParams {
            guiders: n,
            segment_length: total / n as f64,
            ..no_gravity()
        };
        let mn = model(pn.clone(), Formulation::Multibody);
        let s = mn.equilibrium(&tip_force(n, [f, 0.0, 0.0])).unwrap();
        let d = observe(&mn, &s).tip_in_world().x;
        let chain = discrete_chain(f, pn.segment_length, pn.bending_stiffness, n);
        assert!(
            (d - chain).abs() < 0.01 * chain,
            "n={n}: {d} vs chain {chain}"
        );
        gaps.push((d - cantilever).abs());
        println!(
            "n = {n:>2}: tip deflection {:.4} mm (chain {:.4} mm, cantilever {:.4} mm)",
            d * 1e3,
            chain * 1e3,
            cantilever * 1e3
        );
    }
    for w in gaps.windows(2) {
        assert!(
            w[1] < w[0],
            "the gap to the cantilever must shrink as n grows: {gaps:?}"
        );
    }
    assert!(
        gaps[3] < 0.003 * cantilever,
        "n = 40 within 0.3% of the cantilever: {gaps:?}"
    );
}

/// Upright under gravity: chamber i shortens by (n − i + 1)·m·g/K, exactly
/// (a straight column; tolerance 1e-9 of the shortening, rounding only).
#[test]
fn gravity_compresses_chambers_linearly() {
    for f in [Formulation::Multibody, Formulation::Paper] {
        let p = RobotParams::default();
        let m = model(p.clone(), f);
        let s = m.equilibrium(&Inputs::default()).unwrap();
        let o = observe(&m, &s);
        let n = p.guiders;
        for i in 1..=n {
            let expected = (n - i + 1) as f64 * p.guider_mass * 9.81 / p.linear_stiffness;
            let got = p.segment_length - o.segments[i - 1].chord;
            assert!(
                (got - expected).abs() < 1e-9 * expected.max(1e-6) + 1e-14,
                "{f:?} segment {i}: {got} vs {expected}"
            );
        }
    }
}

/// Bend θ and chord C of one segment under cable tension T on the hole at 0°,
/// solving EI/L0 θ = −T ∂s/∂θ and K (C − L0) = −T ∂s/∂C for the exact span
/// length s(θ, C) of a chord-form segment (Newton, to 1e-15).
fn single_segment_cable(p: &RobotParams, t: f64) -> (f64, f64) {
    let r = p.cable_circle_diameter / 2.0;
    let span = |th: f64, c: f64| {
        let dx = r * th.cos() - r + c * (th / 2.0).sin();
        let dz = c * (th / 2.0).cos() - r * th.sin();
        (dx * dx + dz * dz).sqrt()
    };
    let kb = p.bending_stiffness / p.segment_length;
    let res = |th: f64, c: f64| {
        let h = 1e-7;
        let ds_th = (span(th + h, c) - span(th - h, c)) / (2.0 * h);
        let ds_c = (span(th, c + h) - span(th, c - h)) / (2.0 * h);
        [
            kb * th + t * ds_th,
            p.linear_stiffness * (c - p.segment_length) + t * ds_c,
        ]
    };
    let (mut th, mut c) = (0.0, p.segment_length);
    for _ in 0..50 {
        let r0 = res(th, c);
        let h = 1e-7;
        let a = [
            (res(th + h, c)[0] - r0[0]) / h,
            (res(th, c + h)[0] - r0[0]) / h,
        ];
        let b = [
            (res(th + h, c)[1] - r0[1]) / h,
            (res(th, c + h)[1] - r0[1]) / h,
        ];
        let det = a[0] * b[1] - a[1] * b[0];
        th -= (r0[0] * b[1] - a[1] * r0[1]) / det;
        c -= (a[0] * r0[1] - b[0] * r0[0]) / det;
    }
    (th, c)
}

/// Pure tension on cable 1, no gravity, no friction: every segment bends by
/// the same angle (constant curvature), equal to the single-segment closed
/// form (tolerance 1e-7 rad: the reference's finite-difference derivatives),
/// close to r F L0/EI = 4.54° (within 1%: chord shortening makes it less).
#[test]
fn cable_tension_gives_constant_curvature() {
    let p = no_gravity();
    let m = model(p.clone(), Formulation::Multibody);
    let fm = 7.0;
    let s = m
        .equilibrium(&Inputs {
            motor_forces: vec![fm, 0.0, 0.0],
            ..Inputs::default()
        })
        .unwrap();
    let o = observe(&m, &s);
    let (th_ref, c_ref) = single_segment_cable(&p, fm);
    let approx = p.cable_circle_diameter / 2.0 * fm * p.segment_length / p.bending_stiffness;
    assert!((approx.to_degrees() - 4.54).abs() < 0.01);
    for seg in &o.segments {
        assert!(
            (seg.theta - o.segments[0].theta).abs() < 1e-10,
            "constant curvature"
        );
        assert!(
            (seg.theta - th_ref).abs() < 1e-7,
            "{} vs closed form {th_ref}",
            seg.theta
        );
        assert!((seg.chord - c_ref).abs() < 1e-9);
        assert!(seg.theta < approx && seg.theta > 0.99 * approx);
        assert!(seg.phi.abs() < 1e-12, "bends toward cable 1 at 0°");
    }
    // The paper formulation: exactly r F L_i / EI per segment (its top-segment
    // torque r F against springs EI θ_i / L_i with equal curvature below).
    let mp = model(p.clone(), Formulation::Paper);
    let sp = mp
        .equilibrium(&Inputs {
            motor_forces: vec![fm, 0.0, 0.0],
            ..Inputs::default()
        })
        .unwrap();
    let op = observe(&mp, &sp);
    for seg in &op.segments {
        let expected = p.cable_circle_diameter / 2.0 * fm * seg.length / p.bending_stiffness;
        assert!(
            (seg.theta - expected).abs() < 1e-9,
            "paper: {} vs {expected}",
            seg.theta
        );
    }
}

fn rotate_z(v: [f64; 3], a: f64) -> [f64; 3] {
    [
        v[0] * a.cos() - v[1] * a.sin(),
        v[0] * a.sin() + v[1] * a.cos(),
        v[2],
    ]
}

/// Forces rotated by one cable give the shape rotated by 120° about z, in
/// statics and over a dynamic run (gravity along z keeps the symmetry;
/// tolerance 1e-9 m: rounding in the rotated trigonometry).
#[test]
fn three_cables_are_symmetric() {
    let m = Model::default_robot();
    let a = [5.0, 2.0, 0.5];
    let b = [a[2], a[0], a[1]];
    let sa = m
        .equilibrium(&Inputs {
            motor_forces: a.to_vec(),
            ..Inputs::default()
        })
        .unwrap();
    let sb = m
        .equilibrium(&Inputs {
            motor_forces: b.to_vec(),
            ..Inputs::default()
        })
        .unwrap();
    let (oa, ob) = (observe(&m, &sa), observe(&m, &sb));
    let rot = 2.0 * std::f64::consts::PI / 3.0;
    for (pa, pb) in oa.world_from_guider.iter().zip(&ob.world_from_guider) {
        let ra = rotate_z([pa.translation.x, pa.translation.y, pa.translation.z], rot);
        for k in 0..3 {
            assert!(
                (ra[k] - pb.translation[k]).abs() < 1e-9,
                "{ra:?} vs {:?}",
                pb.translation
            );
        }
    }
    // Dynamics: 0.3 s after the step, from the gravity equilibrium.
    let mut runs = Vec::new();
    for f in [a, b] {
        let mut sc = Scenario::empty("sym");
        sc.sim.duration = 0.3;
        sc.actuation = vec![srcbot::sim::scenario::Actuation {
            t: 0.0,
            forces: f.to_vec(),
        }];
        runs.push(run(&m, &sc, 100).unwrap());
    }
    for (oa, ob) in runs[0].observations.iter().zip(&runs[1].observations) {
        let ta = oa.tip_in_world();
        let ra = rotate_z([ta.x, ta.y, ta.z], rot);
        let tb = ob.tip_in_world();
        for k in 0..3 {
            assert!(
                (ra[k] - tb[k]).abs() < 1e-9,
                "t = {}: {ra:?} vs {tb:?}",
                oa.t
            );
        }
    }
}

/// At the straight pose a force along y bends the robot as much as one along
/// x, statically and in a dynamic step: no parametrisation singularity
/// (`docs/model.md`: the paper's (θ, φ) gives zero deflection along y).
#[test]
fn straight_pose_bends_along_y() {
    let m = model(no_gravity(), Formulation::Multibody);
    let mut ws = m.workspace();
    let mut s = m.straight_state();
    let inp = tip_force(5, [0.0, 0.1, 0.0]);
    for _ in 0..300 {
        step(&m, &mut s, &inp, &mut ws).unwrap();
    }
    let y = observe(&m, &s).tip_in_world().y;
    let mut sx = m.straight_state();
    let inx = tip_force(5, [0.1, 0.0, 0.0]);
    for _ in 0..300 {
        step(&m, &mut sx, &inx, &mut ws).unwrap();
    }
    let x = observe(&m, &sx).tip_in_world().x;
    assert!(y > 1e-3, "bent along y by {y} m");
    assert!((x - y).abs() < 1e-9 * x, "x {x} vs y {y}");
}

fn bent_state(m: &Model) -> State {
    let mut s = m.straight_state();
    let bends = [
        [0.15, -0.05, 0.02, 0.056],
        [0.1, 0.08, -0.03, 0.0575],
        [-0.05, 0.12, 0.01, 0.057],
        [0.2, 0.0, 0.0, 0.0565],
        [0.0, -0.1, 0.04, 0.0572],
    ];
    for i in 0..m.guiders() {
        s.q[4 * i..4 * i + 4].copy_from_slice(&bends[i % 5]);
    }
    s
}

/// No damping, friction or actuation, released from a bent, twisted,
/// stretched pose: with the adaptive solver (rtol 1e-11) the total energy
/// drifts by less than 1e-6 of itself over 2 s. The reference is exact
/// conservation of the Lagrangian.
#[test]
fn energy_is_conserved_without_damping() {
    let p = RobotParams {
        damping_bending: 0.0,
        damping_rotation: 0.0,
        damping_linear: 0.0,
        ..RobotParams::default()
    };
    let settings = IntegrationParameters {
        dt: 1e-3,
        integrator: IntegratorKind::Dopri5,
        rtol: 1e-11,
        atol: 1e-13,
    }
    .settings();
    let m = Model::new(p, Formulation::Multibody, &settings).unwrap();
    let mut ws = m.workspace();
    let mut s = bent_state(&m);
    let e0 = m.observe(&s, &Inputs::default(), &mut ws).unwrap().energy;
    let mut worst: f64 = 0.0;
    let mut ke_max: f64 = 0.0;
    for _ in 0..2000 {
        step(&m, &mut s, &Inputs::default(), &mut ws).unwrap();
        let e = m.observe(&s, &Inputs::default(), &mut ws).unwrap().energy;
        worst = worst.max((e.total() - e0.total()).abs());
        ke_max = ke_max.max(e.kinetic);
    }
    let scale = e0.total().abs();
    println!("energy drift {worst:e} J of {scale} J; peak kinetic {ke_max} J");
    assert!(ke_max > 0.1 * e0.elastic, "the robot really moved");
    assert!(worst < 1e-6 * scale, "drift {worst} J vs energy {scale} J");
}

/// With damping the energy never increases (adaptive solver at rtol 1e-10,
/// sampled every ms; tolerance 1e-10 of the energy for the solver's error).
#[test]
fn damping_never_adds_energy() {
    let settings = IntegrationParameters {
        dt: 1e-3,
        integrator: IntegratorKind::Dopri5,
        rtol: 1e-10,
        atol: 1e-12,
    }
    .settings();
    let m = Model::new(RobotParams::default(), Formulation::Multibody, &settings).unwrap();
    let mut ws = m.workspace();
    let mut s = bent_state(&m);
    let mut e_prev = m
        .observe(&s, &Inputs::default(), &mut ws)
        .unwrap()
        .energy
        .total();
    let e0 = e_prev;
    for _ in 0..500 {
        step(&m, &mut s, &Inputs::default(), &mut ws).unwrap();
        let e = m
            .observe(&s, &Inputs::default(), &mut ws)
            .unwrap()
            .energy
            .total();
        assert!(
            e <= e_prev + 1e-10 * e0.abs(),
            "energy rose from {e_prev} to {e} at t = {}",
            s.t
        );
        e_prev = e;
    }
    assert!(
        e_prev < e0 - 1e-4,
        "damping dissipated energy: {e0} -> {e_prev}"
    );
}

/// η > 0 lowers the transmitted tension as eq 37 prescribes: the top span
/// carries F Π_j (1 − η sin(θ_j/2))² / (1 − η sin(θ_n/2)) (rounding
/// tolerance), and the bend falls along the robot (about 4.54° → 4.40° in the
/// note; we count eq 37's nine contact edges, so 4.52° → 4.38°, ±0.03°).
#[test]
fn friction_lowers_tension_as_eq37() {
    let p = RobotParams {
        friction: 0.1,
        ..no_gravity()
    };
    let m = model(p.clone(), Formulation::Multibody);
    let fm = 7.0;
    let inp = Inputs {
        motor_forces: vec![fm, 0.0, 0.0],
        ..Inputs::default()
    };
    let s = m.equilibrium(&inp).unwrap();
    let o = m.observe(&s, &inp, &mut m.workspace()).unwrap();
    let n = p.guiders;
    let mut fac = 1.0;
    for seg in &o.segments {
        fac *= (1.0 - 0.1 * (seg.theta / 2.0).sin()).powi(2);
    }
    fac /= 1.0 - 0.1 * (o.segments[n - 1].theta / 2.0).sin();
    let top = o.cable_tension_top[0];
    assert!(
        (top - fm * fac).abs() < 1e-12 * fm,
        "{top} vs eq 37 {}",
        fm * fac
    );
    assert!(top < fm);
    for w in o.segments.windows(2) {
        assert!(w[1].theta < w[0].theta, "bend falls along the robot");
    }
    let first = o.segments[0].theta.to_degrees();
    let last = o.segments[n - 1].theta.to_degrees();
    println!("bend {first:.3}° at the bottom, {last:.3}° at the top");
    assert!(
        (first - 4.52).abs() < 0.03 && (last - 4.38).abs() < 0.03,
        "{first} {last}"
    );
}

fn fig6b_reference() -> Vec<Observation> {
    let sc = srcbot::sim::scenario::builtin("fig6b").unwrap();
    let m = sc
        .model()
        .unwrap()
        .with_integration(1e-3, IntegratorKind::Dopri5)
        .unwrap()
        .with_tolerances(1e-9, 1e-11);
    run(&m, &sc, 1).unwrap().observations
}

fn max_tip_gap(a: &[Observation], b: &[Observation], stride_a: usize, stride_b: usize) -> f64 {
    let mut worst: f64 = 0.0;
    let mut i = 0;
    while i * stride_a < a.len() && i * stride_b < b.len() {
        let (oa, ob) = (&a[i * stride_a], &b[i * stride_b]);
        assert!((oa.t - ob.t).abs() < 1e-9);
        worst = worst.max((oa.tip_in_world() - ob.tip_in_world()).norm());
        i += 1;
    }
    worst
}

/// The real-time integrators over the whole Fig 6(b) scenario against the
/// adaptive reference (rtol 1e-9, converged to 1e-8 mm): ROS2x at dt = 1 ms
/// keeps the tip within 0.5 mm (measured 0.013 mm) and its error shrinks at
/// its stated third order as dt halves (observed order within 2.5-3.8); the
/// default ROS2 converges (its error is the phase of the lightly damped axial
/// ringing: about 1 mm at 1 ms, below 0.5 mm at 0.5 ms) and runs stably at
/// 5 ms.
#[test]
fn fixed_step_integrators_converge_on_fig6b() {
    let reference = fig6b_reference();
    // Largest gap over every 1 ms step, per integrator run at 1 ms.
    let every_step_1ms = std::cell::RefCell::new(Vec::new());
    let sc = srcbot::sim::scenario::builtin("fig6b").unwrap();
    let error = |dt: f64, integ: IntegratorKind| {
        let m = sc.model().unwrap().with_integration(dt, integ).unwrap();
        let obs = run(&m, &sc, 1).unwrap().observations;
        assert_eq!(obs.len() as u64, step_count(15.0, dt) + 1);
        // Compare on the 20 ms grid common to all step sizes.
        let per_20ms = (20e-3 / dt).round() as usize;
        let e = max_tip_gap(&reference, &obs, 20, per_20ms);
        println!(
            "{} dt = {:.1} ms: max tip error {:.4} mm",
            integ.name(),
            dt * 1e3,
            e * 1e3
        );
        if dt == 1e-3 {
            // The reference samples every 1 ms too: the largest gap over
            // every step, which the 0.5 mm is about.
            let every = max_tip_gap(&reference, &obs, 1, 1);
            println!(
                "{} dt = 1 ms, every step: {:.4} mm",
                integ.name(),
                every * 1e3
            );
            every_step_1ms.borrow_mut().push((integ, every));
        }
        e
    };
    let x: Vec<f64> = [2e-3, 1e-3, 5e-4]
        .iter()
        .map(|&dt| error(dt, IntegratorKind::Ros2x))
        .collect();
    assert!(x[1] < 0.5e-3, "ros2x at dt = 1 ms: {} mm", x[1] * 1e3);
    for w in x.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            (2.5..3.8).contains(&order),
            "ros2x observed order {order} ({x:?})"
        );
    }
    let r: Vec<f64> = [2e-3, 1e-3, 5e-4]
        .iter()
        .map(|&dt| error(dt, IntegratorKind::Ros2))
        .collect();
    assert!(
        r[1] < r[0] / 2.0 && r[2] < r[1] / 2.0,
        "ros2 converges: {r:?}"
    );
    assert!(r[1] < 2e-3, "ros2 at 1 ms: {} mm", r[1] * 1e3);
    assert!(r[2] < 0.5e-3, "ros2 at 0.5 ms: {} mm", r[2] * 1e3);
    let e5 = error(5e-3, IntegratorKind::Ros2);
    assert!(
        e5 < 20e-3,
        "ros2 at dt = 5 ms stays stable and close: {} mm",
        e5 * 1e3
    );
    // The default, ROS34PW2: the requirement is < 0.5 mm at 1 ms and
    // stable up to 5 ms. Reference: the dopri5 run above. Its classical order
    // is 3 (checked on a Duffing oscillator in the unit tests); on this stiff
    // chain the observed order is lower (1.6 from 2 to 1 ms, 2.5 from 1 to
    // 0.5 ms: the order reduction of Rosenbrock methods on stiff problems,
    // Hairer & Wanner IV.15), so each halving of dt must cut the error by at
    // least 2.5x (observed order > 1.3).
    let w: Vec<f64> = [5e-3, 2e-3, 1e-3, 5e-4]
        .iter()
        .map(|&dt| error(dt, IntegratorKind::Ros34pw2))
        .collect();
    assert!(w[2] < 0.5e-3, "ros34pw2 at 1 ms: {} mm", w[2] * 1e3);
    let every = every_step_1ms
        .borrow()
        .iter()
        .find(|(i, _)| *i == IntegratorKind::Ros34pw2)
        .map(|(_, e)| *e)
        .unwrap();
    assert!(
        every < 0.5e-3,
        "ros34pw2 at 1 ms over every step: {} mm",
        every * 1e3
    );
    assert!(
        w[0] < 5e-3,
        "ros34pw2 at 5 ms stays stable and close: {} mm",
        w[0] * 1e3
    );
    assert!(
        w[1] / w[2] > 2.5 && w[2] / w[3] > 2.5,
        "ros34pw2 converges: {w:?}"
    );
    // ROS23, the two-stage alternative: second order for this approximate
    // matrix (observed 1.7 from 2 to 1 ms and 1.9 from 1 to 0.5 ms; we
    // accept 1.5-2.5), 0.44 mm on the 20 ms grid at 1 ms (0.57 mm over every
    // step: it misses the 0.5 mm there, which is why it is not the default)
    // and stable at 5 ms (4.5 mm; 10 mm admits no diverged run).
    let g: Vec<f64> = [5e-3, 2e-3, 1e-3, 5e-4]
        .iter()
        .map(|&dt| error(dt, IntegratorKind::Ros23))
        .collect();
    assert!(g[2] < 0.5e-3, "ros23 at 1 ms: {} mm", g[2] * 1e3);
    assert!(g[0] < 10e-3, "ros23 at 5 ms: {} mm", g[0] * 1e3);
    for p in [(g[1] / g[2]).log2(), (g[2] / g[3]).log2()] {
        assert!((1.5..2.5).contains(&p), "ros23 observed order {p} ({g:?})");
    }
}

/// Two runs of the same scenario are bit-identical.
#[test]
fn runs_are_deterministic() {
    let sc = srcbot::sim::scenario::builtin("fig6b").unwrap();
    let m = sc.model().unwrap();
    let mut sc2 = sc.clone();
    sc2.sim.duration = 9.0;
    let a = run(&m, &sc2, 1000).unwrap();
    let b = run(&m, &sc2, 1000).unwrap();
    assert_eq!(a.final_state, b.final_state);
    let bits = |s: &State| {
        s.q.iter()
            .chain(&s.v)
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a.final_state), bits(&b.final_state));
}

/// Locked, a 1 N tip load deflects the robot at least 20x less than unlocked;
/// engaging the lock moves no guider discontinuously (the position change over
/// the engaging step is no larger than over the steps around it).
#[test]
fn lock_makes_the_robot_rigid_without_jumps() {
    let sc = srcbot::sim::scenario::builtin("lock_demo").unwrap();
    let m = sc.model().unwrap();
    let res = run(&m, &sc, 1).unwrap();
    let obs = &res.observations;
    let at = |t: f64| {
        obs.iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .unwrap()
    };
    // Deflection by the 1 N tip load: locked (3-5 s) vs unlocked (7-9 s).
    let locked = (at(4.99).tip_in_world() - at(2.99).tip_in_world()).norm();
    let unlocked = (at(8.99).tip_in_world() - at(6.99).tip_in_world()).norm();
    println!(
        "1 N tip load: locked {:.4} mm, unlocked {:.3} mm",
        locked * 1e3,
        unlocked * 1e3
    );
    assert!(
        at(4.0).locked.iter().all(|&l| l),
        "all segments locked at 4 s"
    );
    assert!(at(7.5).locked.iter().all(|&l| !l), "released at 7.5 s");
    assert!(
        locked * 20.0 < unlocked,
        "locked {locked} vs unlocked {unlocked}"
    );
    // Continuity across the engaging step.
    let k = obs
        .iter()
        .position(|o| o.locked.iter().any(|&l| l))
        .unwrap();
    let jump = |i: usize| {
        obs[i]
            .world_from_guider
            .iter()
            .zip(&obs[i - 1].world_from_guider)
            .map(|(a, b)| (a.translation - b.translation).norm())
            .fold(0.0, f64::max)
    };
    let around = jump(k - 1).max(jump(k + 1)).max(1e-9);
    assert!(
        jump(k) <= 2.0 * around,
        "engaging step moved {} m vs {} m around it",
        jump(k),
        around
    );
}

/// A run that blows up is an error naming the guider and quantity, not a NaN
/// that silently continues.
#[test]
fn explosion_is_reported() {
    let m = Model::default_robot();
    let mut ws = m.workspace();
    let mut s = m.straight_state();
    let inp = tip_force(3, [0.0, 0.0, 1e7]);
    let mut err = None;
    for _ in 0..1000 {
        if let Err(e) = step(&m, &mut s, &inp, &mut ws) {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("a 10 MN load must end the run with an error");
    let text = e.to_string();
    assert!(text.contains("guider"), "{text}");
    assert!(matches!(
        e,
        srcbot::sim::SimError::Diverged { .. } | srcbot::sim::SimError::NonFinite { .. }
    ));
}

/// The paper formulation double counts loads (eqs 11, 15, 20): under a small
/// tip load it deflects about 1.8x the multibody one and never bends the top
/// segment (`docs/model.md`; tolerance ±0.15 on the ratio, the note's "about").
#[test]
fn paper_formulation_overdeforms_under_tip_load() {
    let p = no_gravity();
    let mb = model(p.clone(), Formulation::Multibody);
    let pp = model(p, Formulation::Paper);
    let inp = tip_force(5, [0.1, 0.0, 0.0]);
    let dm = observe(&mb, &mb.equilibrium(&inp).unwrap())
        .tip_in_world()
        .x;
    let op = observe(&pp, &pp.equilibrium(&inp).unwrap());
    let dp = op.tip_in_world().x;
    println!(
        "tip deflection: multibody {:.4} mm, paper {:.4} mm, ratio {:.3}",
        dm * 1e3,
        dp * 1e3,
        dp / dm
    );
    assert!((dp / dm - 1.8).abs() < 0.15, "ratio {}", dp / dm);
    assert!(op.segments[4].theta.abs() < 1e-12, "top segment unbent");
}

/// The paper formulation runs the Fig 6(b) scenario through both cable steps
/// and the first second of the 5 N load (with the d'Alembert inertia of the
/// guiders above). Known limit: at 9.24 s it collapses the bottom chamber
/// (also with the adaptive solver), see the README.
#[test]
fn paper_formulation_survives_fig6b_cable_steps() {
    let mut sc = srcbot::sim::scenario::builtin("fig6b").unwrap();
    sc.sim.duration = 9.0;
    sc.model.formulation = Formulation::Paper;
    let m = sc.model().unwrap();
    let res = run(&m, &sc, 1000).unwrap();
    let tip = res.observations.last().unwrap().tip_in_world();
    println!("paper fig6b tip at 15 s: {tip:?}");
    assert!(tip.norm() > 0.1 && tip.norm() < 0.4);
}

/// Any number of guiders from 1 works.
#[test]
fn any_number_of_guiders() {
    for n in [1usize, 2, 3, 8] {
        let p = RobotParams {
            guiders: n,
            ..RobotParams::default()
        };
        for f in [Formulation::Multibody, Formulation::Paper] {
            let m = model(p.clone(), f);
            let mut ws = m.workspace();
            let mut s = m.equilibrium(&Inputs::default()).unwrap();
            let inp = Inputs {
                motor_forces: vec![3.0, 1.0, 0.0],
                ..tip_force(n, [0.2, 0.1, 0.0])
            };
            for _ in 0..200 {
                step(&m, &mut s, &inp, &mut ws).unwrap();
            }
            let o = m.observe(&s, &inp, &mut ws).unwrap();
            assert_eq!(o.world_from_guider.len(), n);
            assert!(
                o.tip_in_world().x > 0.0,
                "n = {n} {f:?} bends toward the load and cable 1"
            );
        }
    }
}

/// The default fixed-step integrator is stable at dt = 5 ms on every built-in
/// scenario (locks included): its final tip lies within 5 mm of the dt = 1 ms
/// run's (the 5 ms error on Fig 6(b) is 3.2 mm; 5 mm leaves room for the
/// other scenarios without admitting a diverged run, which ends metres away
/// or stops with an error).
#[test]
fn the_default_integrator_is_stable_at_5_ms_on_every_builtin() {
    for name in srcbot::sim::scenario::builtin_names() {
        let sc = srcbot::sim::scenario::builtin(name).unwrap();
        let base = sc.model().unwrap();
        assert_eq!(base.integration().integrator, IntegratorKind::Ros34pw2);
        let tip = |dt: f64| {
            let m = base.with_integration(dt, IntegratorKind::Ros34pw2).unwrap();
            let r = run(&m, &sc, 1_000_000).unwrap_or_else(|e| panic!("{name} at {dt} s: {e}"));
            let mut ws = m.workspace();
            let inputs = sc.inputs_at(r.final_state.t);
            m.observe(&r.final_state, &inputs, &mut ws)
                .unwrap()
                .tip_in_world()
        };
        let gap = (tip(5e-3) - tip(1e-3)).norm();
        assert!(gap < 5e-3, "{name}: 5 ms ends {} mm from 1 ms", gap * 1e3);
    }
}

/// Lagrange's equations hold for a long chain: with springs, cables and
/// gravity off, the ABA's q̈ at a slightly bent, moving state of n = 30 satisfies
/// M q̈ + Ṁ q̇ − ∂T/∂q = 0, T the kinetic energy the model reports, M its
/// Hessian in q̇ (exact by polarisation, T is quadratic in q̇), Ṁ q̇ and ∂T/∂q
/// by central differences (step 1e-6; their error, ~1e-9 of the scale, sets
/// the tolerance 1e-6 of the largest term). The reference is exact: the ABA is
/// an O(n) solve of these equations. Before the articulated inertia was kept
/// symmetric, rounding grew by ~3-6x per body and the residual was 0.1 of
/// the largest term at n = 30 (2e-7 at n = 20).
#[test]
fn long_chain_accelerations_satisfy_lagrange() {
    use srcbot::sim::multibody::{JointConsts, Loads, MbConsts, MbWorkspace};
    let n = 30;
    let p = RobotParams::default();
    let c = MbConsts {
        n,
        mass: p.guider_mass,
        inertia: nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
            p.inertia_bending,
            p.inertia_bending,
            p.inertia_rotation,
        )),
        joint: JointConsts {
            k: [0.0; 4],
            d: [0.0; 4],
            q0: [0.0, 0.0, 0.0, p.segment_length],
        },
        hole_radius: p.cable_circle_diameter / 2.0,
        hole_scale: [1.0; 3],
        segment_bend: vec![],
        friction: 0.0,
        gravity: nalgebra::Vector3::zeros(),
        lock_factor: 0.0,
        extra_mass: vec![],
        cubic: 0.0,
        coulomb: 0.0,
        rest: vec![],
        creep: None,
        segments: vec![],
        cables: srcbot::sim::multibody::CableTable::srcbot(
            n,
            p.cable_circle_diameter / 2.0,
            &[1.0; 3],
        ),
        terms: Vec::new(),
    };
    let nq = 4 * n;
    let mut seed = 777u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
    };
    let (mut q, mut v) = (vec![0.0; nq], vec![0.0; nq]);
    for i in 0..n {
        q[4 * i] = 0.03 * rnd();
        q[4 * i + 1] = 0.03 * rnd();
        q[4 * i + 2] = 0.01 * rnd();
        q[4 * i + 3] = p.segment_length + 0.002 * rnd();
        for k in 0..3 {
            v[4 * i + k] = rnd();
        }
        v[4 * i + 3] = 0.02 * rnd();
    }
    let mut ws = MbWorkspace::new(n);
    let loads = Loads {
        motor: vec![0.0; 3],
        external: vec![nalgebra::Vector3::zeros(); n],
        moments: vec![],
        locks: vec![None; n],
        creep: vec![],
    };
    let (mut tau, mut qdd) = (vec![0.0; nq], vec![0.0; nq]);
    ws.accel(&c, &q, &v, &loads, &mut tau, &mut qdd);
    let mut ke = |q: &[f64], v: &[f64]| {
        ws.kinematics(q, v);
        ws.kinetic_energy(&c)
    };
    // M(q) w by polarisation: (M w)_k = T(e_k + w) - T(e_k) - T(w).
    let mut m_times = |q: &[f64], w: &[f64]| -> Vec<f64> {
        let tw = ke(q, w);
        (0..nq)
            .map(|k| {
                let mut e = vec![0.0; nq];
                e[k] = 1.0;
                let te = ke(q, &e);
                e.iter_mut().zip(w).for_each(|(a, b)| *a += b);
                ke(q, &e) - te - tw
            })
            .collect()
    };
    let h = 1e-6;
    let shifted = |s: f64| -> Vec<f64> { q.iter().zip(&v).map(|(a, b)| a + s * b).collect() };
    let m_qdd = m_times(&q, &qdd);
    let p_plus = m_times(&shifted(h), &v);
    let p_minus = m_times(&shifted(-h), &v);
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    for k in 0..nq {
        let (mut a, mut b) = (q.clone(), q.clone());
        a[k] += h;
        b[k] -= h;
        let dtdq = (ke(&a, &v) - ke(&b, &v)) / (2.0 * h);
        let mdot_v = (p_plus[k] - p_minus[k]) / (2.0 * h);
        worst = worst.max((m_qdd[k] + mdot_v - dtdq).abs());
        scale = scale.max(m_qdd[k].abs()).max(dtdq.abs()).max(mdot_v.abs());
    }
    println!("n = {n}: Lagrange residual {worst:e} of {scale:e}");
    assert!(scale > 1.0, "the state really moves ({scale})");
    assert!(worst < 1e-6 * scale, "residual {worst:e} vs {scale:e}");
}

/// A long chain under cables, the case most sensitive to an articulated
/// inertia that is not exactly symmetric (n = 30, gravity off, straight
/// start, constant cable forces 0.5, 0.2, 0.1 N, default damping, ROS2 at
/// 1 ms): it runs 1.5 s, and H = E + Σ F_k L_k (the potential of constant
/// cable forces, L_k the cable lengths) never rises between samples 25 ms
/// apart (tolerance 1e-8 J for the integrator; an asymmetric inertia makes
/// it rise by about 6e-4 J and the run diverge at 1.3 s). The mean bend is near the static
/// r |Σ F_k e^{iβ_k}| L0/EI = 0.234° per segment (within 50%: the slow
/// bending modes of a 1.7 m chain are still ringing; 0.179° at 1.5 s) and no
/// segment bends more than twice that.
#[test]
fn long_chain_under_cables_does_not_gain_energy() {
    let p = RobotParams {
        guiders: 30,
        ..no_gravity()
    };
    let m = model(p.clone(), Formulation::Multibody);
    let mut ws = m.workspace();
    let mut s = m.straight_state();
    let f = [0.5, 0.2, 0.1];
    let inp = Inputs {
        motor_forces: f.to_vec(),
        ..Inputs::default()
    };
    let h_of =
        |o: &Observation| o.energy.total() + (0..3).map(|k| f[k] * o.cable_length[k]).sum::<f64>();
    let mut h_prev = h_of(&m.observe(&s, &inp, &mut ws).unwrap());
    for k in 0..1500 {
        step(&m, &mut s, &inp, &mut ws).unwrap();
        if k % 25 == 24 {
            let o = m.observe(&s, &inp, &mut ws).unwrap();
            let h = h_of(&o);
            assert!(h <= h_prev + 1e-8, "H rose {h_prev} -> {h} at t = {}", s.t);
            h_prev = h;
        }
    }
    let o = m.observe(&s, &inp, &mut ws).unwrap();
    let r = p.cable_circle_diameter / 2.0;
    let (mx, my) = (0..3).fold((0.0, 0.0), |(x, y), k| {
        let b = 2.0 * std::f64::consts::PI * k as f64 / 3.0;
        (x + f[k] * b.cos(), y + f[k] * b.sin())
    });
    let th_static = r * f64::sqrt(mx * mx + my * my) * p.segment_length / p.bending_stiffness;
    let mean = o.segments.iter().map(|g| g.theta).sum::<f64>() / 30.0;
    let max = o.segments.iter().map(|g| g.theta).fold(0.0, f64::max);
    println!("mean bend {mean} rad, max {max} rad, static {th_static} rad");
    assert!((mean / th_static - 1.0).abs() < 0.5, "mean bend {mean} rad");
    assert!(max < 2.0 * th_static, "max bend {max} rad");
}

/// Long chains run: n = 50 and 100 guiders (gravity off: a 2.85 m or 5.7 m
/// column of this stiffness would fall over), unequal cable pulls, 1 s at the
/// default dt = 1 ms. Before the articulated inertia was kept symmetric these
/// diverged within 0.2 s. Reference for the direction: cable 1 (the largest
/// pull, at 0°) bends the robot toward +x, cable 2 (120°) adds +y.
#[test]
fn chains_of_50_and_100_guiders_run() {
    for n in [50usize, 100] {
        let p = RobotParams {
            guiders: n,
            gravity: [0.0; 3],
            ..RobotParams::default()
        };
        let m = model(p, Formulation::Multibody);
        let mut ws = m.workspace();
        let mut s = m.straight_state();
        let inp = Inputs {
            motor_forces: vec![0.5, 0.2, 0.1],
            ..Inputs::default()
        };
        for _ in 0..1000 {
            step(&m, &mut s, &inp, &mut ws).unwrap_or_else(|e| panic!("n = {n}: {e}"));
        }
        let tip = m.observe(&s, &inp, &mut ws).unwrap().tip_in_world();
        assert!(tip.x > 0.0 && tip.y > 0.0, "n = {n}: tip {tip:?}");
    }
}
