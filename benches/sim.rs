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

fn main() {
    let sc = builtin("fig6b").expect("fig6b");
    println!("Fig 6(b), 15 s at dt = 1 ms (paper's SIMULINK: ~0.8 s, real-time factor ~19):");
    for integ in [
        IntegratorKind::Ros2,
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
            motor_forces: [0.5, 0.2, 0.1],
            external: Vec::new(),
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
