//! `cargo bench --bench sim`: real-time factor of the Fig 6(b) scenario (15 s
//! at dt = 1 ms) for each fixed-step integrator, and the cost of one step as
//! the number of guiders grows. Prints figures; asserts nothing (time is noisy
//! here: targets live in the report, not in tests).

use srcbot::sim::scenario::builtin;
use srcbot::sim::{
    Inputs, IntegratorKind, Model, RobotParams, SimSettings, State, Workspace, step,
};
use std::time::Instant;

fn time_steps(
    m: &Model,
    s: &mut State,
    ws: &mut Workspace,
    inp: &Inputs,
    steps: usize,
) -> Result<f64, srcbot::sim::SimError> {
    let t = Instant::now();
    for _ in 0..steps {
        step(m, s, inp, ws)?;
    }
    Ok(t.elapsed().as_secs_f64())
}

/// Where the time of a step goes: the parts of the multibody formulation
/// timed alone at a Fig 6(b) state (t = 9 s: bent, all cables and the 5 N
/// load on), and their share of one ROS34PW2 step (the first stage's
/// generalised force by inverse dynamics, three forward-dynamics
/// evaluations, one factorisation, four solves).
fn breakdown(sc: &srcbot::sim::scenario::Scenario) {
    use srcbot::sim::multibody::{Loads, MbWorkspace};
    let m = sc.model().unwrap();
    let mut s = m.initial_state(sc.sim.initial, &sc.inputs_at(0.0)).unwrap();
    let mut ws = m.workspace();
    while s.t < 9.0 {
        let inp = sc.inputs_at(s.t);
        step(&m, &mut s, &inp, &mut ws).expect("step");
    }
    let c = m.multibody_consts().expect("fig6b is a multibody model");
    let n = c.n;
    let inp = sc.inputs_at(s.t);
    let mut external = vec![nalgebra::Vector3::zeros(); n];
    for e in &inp.external {
        external[e.guider - 1] += nalgebra::Vector3::from(e.force);
    }
    let loads = Loads {
        motor: inp.motor_forces.clone(),
        moments: vec![],
        external,
        locks: vec![None; n],
        creep: vec![],
    };
    let mut mb = MbWorkspace::new(n);
    let (mut tau, mut qdd) = (vec![0.0; 4 * n], vec![0.0; 4 * n]);
    let arm = vec![nalgebra::Matrix4::identity() * 1e-4; n];
    let reps = 200_000;
    let time = |f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t = Instant::now();
            for _ in 0..reps {
                f();
            }
            best = best.min(t.elapsed().as_secs_f64() / reps as f64);
        }
        best
    };
    let kin = time(&mut || mb.kinematics(std::hint::black_box(&s.q), &s.v));
    let acc = time(&mut || {
        mb.accel(
            c,
            std::hint::black_box(&s.q),
            &s.v,
            &loads,
            &mut tau,
            &mut qdd,
        )
    });
    let inv = time(&mut || {
        mb.generalised_force(
            c,
            std::hint::black_box(&s.q),
            &s.v,
            &loads,
            &mut tau,
            &mut qdd,
        )
    });
    let fac = time(&mut || mb.factor_w(c, std::hint::black_box(&arm)));
    let mut rhs = vec![1.0; 4 * n];
    let sol = time(&mut || mb.solve_w(std::hint::black_box(&mut rhs)));
    let total = inv + 3.0 * acc + fac + 4.0 * sol;
    println!("Where a ROS34PW2 step goes (n = {n}, Fig 6(b) state at 9 s):");
    println!(
        "  first stage: generalised force by inverse dynamics {:.2} µs: {:.0}%",
        inv * 1e6,
        100.0 * inv / total
    );
    println!(
        "  one forward-dynamics evaluation {:.2} µs (kinematics with Ṡq̇ {:.2} µs, cable and joint forces plus the ABA {:.2} µs), x3: {:.0}%",
        acc * 1e6,
        kin * 1e6,
        (acc - kin) * 1e6,
        300.0 * acc / total
    );
    println!(
        "  factorisation of W {:.2} µs: {:.0}%; one W solve {:.2} µs, x4: {:.0}%",
        fac * 1e6,
        100.0 * fac / total,
        sol * 1e6,
        400.0 * sol / total
    );
    println!(
        "  sum {:.2} µs (the rest of a measured step is the stage vector updates and the inputs)",
        total * 1e6
    );
}

fn main() {
    let sc = builtin("fig6b").expect("fig6b");
    println!("Fig 6(b), 15 s at dt = 1 ms (paper's SIMULINK: ~0.8 s, real-time factor ~19):");
    for integ in [
        IntegratorKind::Ros2,
        IntegratorKind::Ros23,
        IntegratorKind::Ros34pw2,
        IntegratorKind::Ros2x,
    ] {
        let m = sc.model().unwrap().with_integration(1e-3, integ).unwrap();
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let mut ws = m.workspace();
            let mut s = m.initial_state(sc.sim.initial, &sc.inputs_at(0.0)).unwrap();
            let t = Instant::now();
            for _ in 0..15_000 {
                let inp = sc.inputs_at(s.t);
                step(&m, &mut s, &inp, &mut ws).expect("step");
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "  {:<6} {:>8.2} ms wall (best of 5), real-time factor {:>7.0}, {:.2} µs per step",
            integ.name(),
            best * 1e3,
            15.0 / best,
            best / 15_000.0 * 1e6
        );
    }
    breakdown(&sc);
    println!(
        "Cost of one step of the default integrator (ROS34PW2) vs number of guiders (gravity off, released from a bend, cables pulling):"
    );
    let mut base = 0.0;
    for n in [5usize, 10, 20, 50, 100] {
        // Gravity off (a 5.7 m column would fall over), released from a gentle
        // bend with a light cable pull: the cost of a step does not depend on
        // the pose, and the motion stays moderate for every n.
        let p = RobotParams {
            guiders: n,
            gravity: [0.0; 3],
            ..RobotParams::default()
        };
        let settings = SimSettings::default();
        let m = Model::new(p, Default::default(), &settings).unwrap();
        let mut ws = m.workspace();
        let mut s = m.straight_state();
        for i in 0..n {
            s.q[4 * i] = 0.02;
            s.q[4 * i + 1] = -0.01;
        }
        let inp = Inputs {
            motor_forces: vec![0.5, 0.2, 0.1],
            external: Vec::new(),
            moments: Vec::new(),
            lock: false,
        };
        let steps = 20_000 / n * 5;
        let mut best = f64::INFINITY;
        let mut failed = None;
        for _ in 0..3 {
            match time_steps(&m, &mut s, &mut ws, &inp, steps) {
                Ok(t) => best = best.min(t / steps as f64),
                Err(e) => {
                    failed = Some(e);
                    break;
                }
            }
        }
        if let Some(e) = failed {
            println!("  n = {n:>3}: the run failed ({e}); no timing");
            continue;
        }
        if n == 5 {
            base = best;
        }
        println!(
            "  n = {n:>3}: {:>8.2} µs per step, {:.2} µs per guider, {:>5.1}x the n = 5 cost ({:.1}x the guiders)",
            best * 1e6,
            best * 1e6 / n as f64,
            best / base,
            n as f64 / 5.0
        );
    }
}
