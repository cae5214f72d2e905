//! The simulation sampled at the measured times: every guider's position and
//! bending angle, linearly interpolated between the two integration steps
//! around each sample time (an observation is computed only at those steps),
//! and each cable's length and motor-side tension.
//!
//! The observation-side effects of the model act here: `clock_offset` moves
//! the sample times onto the robot's clock, `measurement_frame` maps the guider
//! positions into the measurement's frame.

use super::measured::Channel;
use crate::sim::run::step_count;
use crate::sim::runner::{Interpolate, Sampler, ScenarioRun};
use crate::sim::{Model, Observation, Scenario, SimError};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A request to stop, shared by a caller (another thread, a Ctrl-C handler)
/// and the simulations it started: once set, they end with
/// [`SimError::Cancelled`] within [`CANCEL_EVERY`] steps. Clones share the
/// flag; two are equal when they share it.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// Asks every run that holds this flag to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    /// Whether [`Cancel::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

impl PartialEq for Cancel {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// Steps between two looks at a [`Cancel`] flag in a simulation.
pub const CANCEL_EVERY: u64 = 100;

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

/// The run at one instant, as the prediction keeps it.
#[derive(Clone)]
struct Sample {
    guiders: Vec<[f64; 4]>,
    lengths: Vec<f64>,
}

impl Interpolate for Sample {
    fn lerp(&self, b: &Sample, s: f64) -> Sample {
        Sample {
            guiders: self
                .guiders
                .iter()
                .zip(&b.guiders)
                .map(|(a, b)| [0, 1, 2, 3].map(|k| a[k] + s * (b[k] - a[k])))
                .collect(),
            lengths: self
                .lengths
                .iter()
                .zip(&b.lengths)
                .map(|(a, b)| a + s * (b - a))
                .collect(),
        }
    }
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

fn observe(run: &mut ScenarioRun) -> Result<Sample, SimError> {
    let inputs = run.scheduled();
    Ok(values(&run.runner.observe(run.model, &inputs)?))
}

/// Simulate `model` under the inputs of `scenario` (its input-side effects
/// included) from the scenario's initial condition up to the last of `times`
/// (s, increasing, on the measurement's clock), and sample it there by the
/// rule of [`Sampler`] (a sample on a step's end lies on the next step's
/// start). Times before 0 read the initial state.
pub fn predict(model: &Model, scenario: &Scenario, times: &[f64]) -> Result<Prediction, SimError> {
    predict_cancellable(model, scenario, times, None)
}

/// [`predict`], ended with [`SimError::Cancelled`] once `cancel` is set.
pub fn predict_cancellable(
    model: &Model,
    scenario: &Scenario,
    times: &[f64],
    cancel: Option<&Cancel>,
) -> Result<Prediction, SimError> {
    let mut p = Prediction {
        guiders: Vec::with_capacity(times.len()),
        cables: Vec::with_capacity(times.len()),
    };
    predict_each(model, scenario, times, cancel, |_, g, c| {
        p.guiders.push(g);
        p.cables.push(c);
    })?;
    Ok(p)
}

/// [`predict`], handing each sample to `sink` as it is made, in the order
/// of `times`: (index into `times`, per guider [x, y, z (m), θ (rad)], per
/// cable [length (m), tension (N)]), the values [`Prediction`] holds. A
/// caller that keeps only part of each sample holds no more than that.
/// Ended with [`SimError::Cancelled`] once `cancel` is set.
pub fn predict_each(
    model: &Model,
    scenario: &Scenario,
    times: &[f64],
    cancel: Option<&Cancel>,
    mut sink: impl FnMut(usize, Vec<[f64; 4]>, Vec<[f64; 2]>),
) -> Result<(), SimError> {
    let fx = model.effects();
    let robot_times: Vec<f64> = times.iter().map(|&t| fx.robot_time(t)).collect();
    let times = &robot_times[..];
    let mut run = ScenarioRun::new(model, scenario)?;
    let dt = model.integration().dt;
    let t_end = times.last().copied().unwrap_or(0.0).max(0.0);
    let steps = step_count(t_end, dt) + 1;
    let nc = model.cable_count();
    // Sample `j` in the measurement's frame, with the forces applied then.
    let mut emit = |j: usize, s: &Sample, f: &[f64]| {
        let mut g = s.guiders.clone();
        for v in g.iter_mut() {
            let m = fx.to_measurement_frame([v[0], v[1], v[2]]);
            v[..3].copy_from_slice(&m);
        }
        let c = (0..nc)
            .map(|k| {
                [
                    s.lengths.get(k).copied().unwrap_or(0.0),
                    f.get(k).copied().unwrap_or(0.0),
                ]
            })
            .collect();
        sink(j, g, c);
    };
    let mut sampler = Sampler::new();
    for k in 0..steps {
        if sampler.emitted() >= times.len() {
            break;
        }
        if k % CANCEL_EVERY == 0 && cancel.is_some_and(Cancel::is_cancelled) {
            return Err(SimError::Cancelled);
        }
        sampler.advance(&mut run, times, observe, |j, s, f| emit(j, s, f))?;
    }
    // Anything left lies at the very end.
    for j in sampler.emitted()..times.len() {
        let s = observe(&mut run)?;
        emit(j, &s, run.runner.applied());
    }
    Ok(())
}
