//! Running a scenario from start to end, and the trajectory CSV format.

use super::effects::InputShaper;
use super::model::{Inputs, Model, Observation, SimError, State, step};
use super::params::InitialCondition;
use super::scenario::Scenario;
use std::io::Write;
use std::time::{Duration, Instant};

/// A finished run.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// Observations at t = 0 and every `sample_every` steps after.
    pub observations: Vec<Observation>,
    /// The final state.
    pub final_state: State,
    /// Steps taken.
    pub steps: u64,
    /// Wall time of the stepping alone (observations excluded).
    pub step_wall: Duration,
    /// Wall time of the whole run.
    pub wall: Duration,
}

impl RunResult {
    /// Simulated seconds per wall-clock second of stepping.
    pub fn real_time_factor(&self, dt: f64) -> f64 {
        self.steps as f64 * dt / self.step_wall.as_secs_f64().max(1e-12)
    }
}

/// Number of fixed steps that cover `duration` at `dt`.
pub fn step_count(duration: f64, dt: f64) -> u64 {
    (duration / dt - 1e-9).ceil().max(0.0) as u64
}

/// Run `scenario` on `model` (which may differ from `scenario.model()`, e.g.
/// another dt or formulation) for its duration, observing every
/// `sample_every` steps (≥ 1).
pub fn run(model: &Model, scenario: &Scenario, sample_every: u64) -> Result<RunResult, SimError> {
    run_with(model, scenario, sample_every, |_, _| {})
}

/// The input-side effects of `model` (see [`InputShaper`]) for a run of
/// `scenario`, and the shaped first inputs its initial state is solved under.
pub fn shaper_for(model: &Model, scenario: &Scenario) -> (InputShaper, Inputs) {
    let first = scenario.inputs_at(0.0);
    let past = match scenario.sim.initial {
        InitialCondition::FirstInputs => first.motor_forces,
        InitialCondition::Gravity | InitialCondition::Straight => [0.0; 3],
    };
    let shaper = InputShaper::new(model.effects(), past);
    let mut shaped = first;
    if shaper.is_active() && scenario.sim.initial == InitialCondition::FirstInputs {
        shaped.motor_forces = shaper.past_output();
    }
    (shaper, shaped)
}

/// [`run`], calling `on_sample(state, observation)` for each observation.
/// The model's input-side effects (delay, lag, hysteresis, slack) act on the
/// scenario's motor forces before each step.
pub fn run_with(
    model: &Model,
    scenario: &Scenario,
    sample_every: u64,
    mut on_sample: impl FnMut(&State, &Observation),
) -> Result<RunResult, SimError> {
    let start = Instant::now();
    let mut ws = model.workspace();
    let (mut shaper, first) = shaper_for(model, scenario);
    let mut state = model.initial_state(scenario.sim.initial, &first)?;
    let dt = model.integration().dt;
    let steps = step_count(scenario.sim.duration, dt);
    let every = sample_every.max(1);
    let mut observations = Vec::with_capacity((steps / every + 2) as usize);
    let obs = model.observe(&state, &first, &mut ws)?;
    on_sample(&state, &obs);
    observations.push(obs);
    let mut step_wall = Duration::ZERO;
    let mut inputs: Inputs;
    for k in 1..=steps {
        inputs = scenario.inputs_at(state.t);
        inputs.motor_forces = shaper.apply(state.t, dt, inputs.motor_forces);
        let t0 = Instant::now();
        step(model, &mut state, &inputs, &mut ws)?;
        step_wall += t0.elapsed();
        if k % every == 0 || k == steps {
            // Shaped forces have memory: report those of the step just taken.
            let next = if shaper.is_active() {
                inputs.clone()
            } else {
                scenario.inputs_at(state.t)
            };
            let obs = model.observe(&state, &next, &mut ws)?;
            on_sample(&state, &obs);
            observations.push(obs);
        }
    }
    Ok(RunResult {
        observations,
        final_state: state,
        steps,
        step_wall,
        wall: start.elapsed(),
    })
}

/// The CSV header for n guiders: `t`, per guider `g<i>_x,y,z` (m, world),
/// `g<i>_theta`, `g<i>_phi`, `g<i>_psi` (rad), `g<i>_len` (m, arc length),
/// then `cable<k>_len` (m), `cable<k>_tension` (N, top span), `energy` (J).
pub fn csv_header(n: usize) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    for i in 1..=n {
        for c in ["x", "y", "z", "theta", "phi", "psi", "len"] {
            h.push(format!("g{i}_{c}"));
        }
    }
    for k in 1..=3 {
        h.push(format!("cable{k}_len"));
    }
    for k in 1..=3 {
        h.push(format!("cable{k}_tension"));
    }
    h.push("energy".into());
    h
}

/// One CSV row, in the order of [`csv_header`].
pub fn csv_row(o: &Observation) -> Vec<f64> {
    let mut r = vec![o.t];
    for (p, s) in o.world_from_guider.iter().zip(&o.segments) {
        r.extend([
            p.translation.x,
            p.translation.y,
            p.translation.z,
            s.theta,
            s.phi,
            s.psi,
            s.length,
        ]);
    }
    r.extend(o.cable_length);
    r.extend(o.cable_tension_top);
    r.push(o.energy.total());
    r
}

/// Write observations as CSV. Floats use Rust's shortest round-trip format,
/// so reading the file back gives the same f64 values bit for bit.
pub fn write_csv(w: &mut impl Write, n: usize, obs: &[Observation]) -> std::io::Result<()> {
    writeln!(w, "{}", csv_header(n).join(","))?;
    for o in obs {
        let row = csv_row(o);
        let mut line = String::with_capacity(row.len() * 22);
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            line.push_str(&format!("{v}"));
        }
        writeln!(w, "{line}")?;
    }
    Ok(())
}
