//! The simulation sampled at the measured times: every guider's position and
//! bending angle, linearly interpolated between the two integration steps
//! around each sample time (an observation is computed only at those steps).

use crate::sim::run::{shaper_for, step_count};
use crate::sim::{Model, Observation, Scenario, SimError, State, Workspace, step};

/// Per sample time, per guider (index 0 = guider 1): [x, y, z (m), θ (rad)].
pub type Prediction = Vec<Vec<[f64; 4]>>;

fn values(o: &Observation) -> Vec<[f64; 4]> {
    o.world_from_guider
        .iter()
        .zip(&o.segments)
        .map(|(p, s)| [p.translation.x, p.translation.y, p.translation.z, s.theta])
        .collect()
}

fn observe(
    model: &Model,
    sc: &Scenario,
    state: &State,
    ws: &mut Workspace,
) -> Result<Vec<[f64; 4]>, SimError> {
    Ok(values(&model.observe(state, &sc.inputs_at(state.t), ws)?))
}

/// Simulate `model` under the inputs of `scenario` (its input-side effects
/// included) from the scenario's initial condition up to the last of `times`
/// (s, increasing), and sample it there. Times before 0 read the initial state.
pub fn predict(model: &Model, scenario: &Scenario, times: &[f64]) -> Result<Prediction, SimError> {
    let mut ws = model.workspace();
    let (mut shaper, first) = shaper_for(model, scenario);
    let mut state = model.initial_state(scenario.sim.initial, &first)?;
    let dt = model.integration().dt;
    let t_end = times.last().copied().unwrap_or(0.0).max(0.0);
    let steps = step_count(t_end, dt) + 1;
    let mut out: Prediction = Vec::with_capacity(times.len());
    let mut idx = 0;
    // Samples at or before the start.
    let mut prev = observe(model, scenario, &state, &mut ws)?;
    while idx < times.len() && times[idx] <= state.t {
        out.push(prev.clone());
        idx += 1;
    }
    let mut prev_fresh = true;
    for _ in 0..steps {
        if idx >= times.len() {
            break;
        }
        let t0 = state.t;
        let t1 = t0 + dt;
        let needed = times[idx] < t1;
        if needed && !prev_fresh {
            prev = observe(model, scenario, &state, &mut ws)?;
        }
        let mut inputs = scenario.inputs_at(state.t);
        inputs.motor_forces = shaper.apply(state.t, dt, inputs.motor_forces);
        step(model, &mut state, &inputs, &mut ws)?;
        if needed {
            let next = observe(model, scenario, &state, &mut ws)?;
            let t1 = state.t;
            while idx < times.len() && times[idx] < t1 {
                let s = ((times[idx] - t0) / (t1 - t0)).clamp(0.0, 1.0);
                out.push(
                    prev.iter()
                        .zip(&next)
                        .map(|(a, b)| [0, 1, 2, 3].map(|k| a[k] + s * (b[k] - a[k])))
                        .collect(),
                );
                idx += 1;
            }
            prev = next;
            prev_fresh = true;
        } else {
            prev_fresh = false;
        }
    }
    // Anything left lies at the very end.
    while out.len() < times.len() {
        out.push(observe(model, scenario, &state, &mut ws)?);
    }
    Ok(out)
}
