//! The simulation sampled at the measured times: every guider's position and
//! bending angle, linearly interpolated between the two integration steps
//! around each sample time (an observation is computed only at those steps),
//! and each cable's length and motor-side tension.
//!
//! The observation-side effects of the model act here: `clock_offset` moves
//! the sample times onto the robot's clock, `measurement_frame` maps the guider
//! positions into the measurement's frame.

use super::measured::Channel;
use crate::sim::run::{shaper_for, step_count};
use crate::sim::{Model, Observation, Scenario, SimError, State, Workspace, step};

/// A run sampled at the measured times.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prediction {
    /// Per sample time, per guider (index 0 = guider 1): [x, y, z (m), θ (rad)].
    pub guiders: Vec<Vec<[f64; 4]>>,
    /// Per sample time, per cable: [length from the base plate (m), tension
    /// at the motor (N): the motor force after the input-side effects].
    pub cables: Vec<Vec<[f64; 2]>>,
}

impl std::ops::Index<usize> for Prediction {
    type Output = Vec<[f64; 4]>;
    fn index(&self, k: usize) -> &Self::Output {
        &self.guiders[k]
    }
}

impl Prediction {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.guiders.len()
    }
    pub fn is_empty(&self) -> bool {
        self.guiders.is_empty()
    }
    /// The predicted value of channel `c` at sample `k` (its unit).
    pub fn value(&self, k: usize, c: &Channel) -> f64 {
        if c.quantity.is_cable() {
            self.cables[k][c.guider - 1][c.quantity.index()]
        } else {
            self.guiders[k][c.guider - 1][c.quantity.index()]
        }
    }
    /// Add `other` sample by sample (same times and robot).
    pub fn add(&mut self, other: &Prediction) {
        for (a, b) in self.guiders.iter_mut().zip(&other.guiders) {
            for (a, b) in a.iter_mut().zip(b) {
                for k in 0..4 {
                    a[k] += b[k];
                }
            }
        }
        for (a, b) in self.cables.iter_mut().zip(&other.cables) {
            for (a, b) in a.iter_mut().zip(b) {
                a[0] += b[0];
                a[1] += b[1];
            }
        }
    }

    /// `self - other`, sample by sample.
    pub fn minus(&self, other: &Prediction) -> Prediction {
        let mut d = self.clone();
        for (a, b) in d.guiders.iter_mut().zip(&other.guiders) {
            for (a, b) in a.iter_mut().zip(b) {
                for k in 0..4 {
                    a[k] -= b[k];
                }
            }
        }
        for (a, b) in d.cables.iter_mut().zip(&other.cables) {
            for (a, b) in a.iter_mut().zip(b) {
                a[0] -= b[0];
                a[1] -= b[1];
            }
        }
        d
    }

    /// The predicted position of guider `g` (1-based) at sample `k`, m.
    pub fn position(&self, k: usize, g: usize) -> [f64; 3] {
        let p = self.guiders[k][g - 1];
        [p[0], p[1], p[2]]
    }
}

struct Sample {
    guiders: Vec<[f64; 4]>,
    lengths: Vec<f64>,
}

fn values(o: &Observation) -> Sample {
    Sample {
        guiders: o
            .world_from_guider
            .iter()
            .zip(&o.segments)
            .map(|(p, s)| [p.translation.x, p.translation.y, p.translation.z, s.theta])
            .collect(),
        lengths: o.cable_length.clone(),
    }
}

fn observe(
    model: &Model,
    sc: &Scenario,
    state: &State,
    ws: &mut Workspace,
) -> Result<Sample, SimError> {
    Ok(values(&model.observe(state, &sc.inputs_at(state.t), ws)?))
}

fn lerp(a: &Sample, b: &Sample, s: f64) -> Sample {
    Sample {
        guiders: a
            .guiders
            .iter()
            .zip(&b.guiders)
            .map(|(a, b)| [0, 1, 2, 3].map(|k| a[k] + s * (b[k] - a[k])))
            .collect(),
        lengths: a
            .lengths
            .iter()
            .zip(&b.lengths)
            .map(|(a, b)| a + s * (b - a))
            .collect(),
    }
}

/// How close to a step's end (s) a sample time counts as that instant: far
/// below any step, far above the rounding of a sum of steps.
const ON_STEP: f64 = 1e-9;

/// Simulate `model` under the inputs of `scenario` (its input-side effects
/// included) from the scenario's initial condition up to the last of `times`
/// (s, increasing, on the measurement's clock), and sample it there. Times
/// before 0 read the initial state.
pub fn predict(model: &Model, scenario: &Scenario, times: &[f64]) -> Result<Prediction, SimError> {
    let fx = model.effects();
    let robot_times: Vec<f64> = times.iter().map(|&t| fx.robot_time(t)).collect();
    let times = &robot_times[..];
    let mut ws = model.workspace();
    let (mut shaper, first) = shaper_for(model, scenario);
    let mut state = model.initial_state(scenario.sim.initial, &first)?;
    let dt = model.integration().dt;
    let t_end = times.last().copied().unwrap_or(0.0).max(0.0);
    let steps = step_count(t_end, dt) + 1;
    let mut out: Vec<(Sample, Vec<f64>)> = Vec::with_capacity(times.len());
    let mut idx = 0;
    // Samples before the start see the forces of the robot's past; one at the
    // start sees the first step's (a command at t = 0 acts from t = 0).
    let past = shaper.past_output();
    let at_start = {
        let mut peek = shaper.clone();
        let f = peek.apply(state.t, dt, scenario.inputs_at(state.t).motor_forces);
        f.into_iter().map(|f| f.max(0.0)).collect::<Vec<_>>()
    };
    let mut prev = observe(model, scenario, &state, &mut ws)?;
    while idx < times.len() && times[idx] <= state.t {
        out.push((
            Sample {
                guiders: prev.guiders.clone(),
                lengths: prev.lengths.clone(),
            },
            if times[idx] < state.t {
                past.clone()
            } else {
                at_start.clone()
            },
        ));
        idx += 1;
    }
    let mut prev_fresh = true;
    let mut force = past;
    let nc = model.cable_count();
    for _ in 0..steps {
        if idx >= times.len() {
            break;
        }
        let t0 = state.t;
        let t1 = t0 + dt;
        // A sample within `ON_STEP` of the step's end lies on the next
        // step's start (the times are sums of steps, rounded): it sees that
        // step's force, as the observation of a run at that time does.
        let needed = times[idx] < t1 - ON_STEP;
        if needed && !prev_fresh {
            prev = observe(model, scenario, &state, &mut ws)?;
        }
        let mut inputs = scenario.inputs_at(state.t);
        inputs.motor_forces = shaper.apply(state.t, dt, std::mem::take(&mut inputs.motor_forces));
        force = inputs.motor_forces.iter().map(|f| f.max(0.0)).collect();
        step(model, &mut state, &inputs, &mut ws)?;
        if needed {
            let next = observe(model, scenario, &state, &mut ws)?;
            let t1 = state.t;
            while idx < times.len() && times[idx] < t1 - ON_STEP {
                let s = ((times[idx] - t0) / (t1 - t0)).clamp(0.0, 1.0);
                out.push((lerp(&prev, &next, s), force.clone()));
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
        out.push((observe(model, scenario, &state, &mut ws)?, force.clone()));
    }
    let mut p = Prediction {
        guiders: Vec::with_capacity(out.len()),
        cables: Vec::with_capacity(out.len()),
    };
    for (s, f) in out {
        let mut g = s.guiders;
        for v in g.iter_mut() {
            let m = fx.to_measurement_frame([v[0], v[1], v[2]]);
            v[..3].copy_from_slice(&m);
        }
        p.guiders.push(g);
        p.cables.push(
            (0..nc)
                .map(|k| {
                    [
                        s.lengths.get(k).copied().unwrap_or(0.0),
                        f.get(k).copied().unwrap_or(0.0),
                    ]
                })
                .collect(),
        );
    }
    Ok(p)
}
