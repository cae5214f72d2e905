//! The simulation sampled at the measured times: every guider's position and
//! bending angle, linearly interpolated between the two integration steps
//! around each sample time (an observation is computed only at those steps),
//! and each cable's length and motor-side tension.
//!
//! The observation-side effects of the model act here: `clock_offset` moves
//! the sample times onto the robot's clock, `measurement_frame` maps the guider
//! positions into the measurement's frame.

use super::measured::{Channel, Measured};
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

/// Which guiders and cables a [`Prediction`] keeps: every one for a run
/// looked at as a whole, the measured ones for a run compared with a
/// measurement (the workflow's hundreds of runs hold nothing else).
#[derive(Clone, Debug, PartialEq)]
pub struct Keep {
    /// Per guider (index 0 = guider 1): kept.
    pub guiders: Vec<bool>,
    /// Per cable (index 0 = cable 1): kept.
    pub cables: Vec<bool>,
}

impl Keep {
    /// Every guider and cable of a robot of `guiders` guiders and `cables`
    /// cables.
    pub fn all(guiders: usize, cables: usize) -> Self {
        Self {
            guiders: vec![true; guiders],
            cables: vec![true; cables],
        }
    }

    /// The guiders and cables of `m`'s channels, on a robot of `guiders`
    /// guiders and `cables` cables (channels outside it are not kept).
    pub fn measured(m: &Measured, guiders: usize, cables: usize) -> Self {
        let mut keep = Self {
            guiders: vec![false; guiders],
            cables: vec![false; cables],
        };
        for c in &m.channels {
            let list = if c.quantity.is_cable() {
                &mut keep.cables
            } else {
                &mut keep.guiders
            };
            if let Some(k) = c.guider.checked_sub(1).and_then(|i| list.get_mut(i)) {
                *k = true;
            }
        }
        keep
    }
}

/// Slot of each kept entry among the kept ones (`None`: not kept).
fn slots(keep: &[bool]) -> (Vec<Option<usize>>, usize) {
    let mut n = 0;
    let slots = keep
        .iter()
        .map(|&k| {
            k.then(|| {
                n += 1;
                n - 1
            })
        })
        .collect();
    (slots, n)
}

/// A run sampled at the measured times: per sample, the kept guiders' [x,
/// y, z (m), θ (rad)] and the kept cables' [length from the base plate (m),
/// tension at the motor (N): the motor force after the input-side
/// effects]. Stored flat, sample after sample: 32 bytes per kept guider
/// and 16 per kept cable and sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prediction {
    guider_slot: Vec<Option<usize>>,
    cable_slot: Vec<Option<usize>>,
    kept_guiders: usize,
    kept_cables: usize,
    samples: usize,
    guiders: Vec<[f64; 4]>,
    cables: Vec<[f64; 2]>,
}

impl Prediction {
    /// An empty prediction keeping `keep`, with room for `samples`.
    pub fn new(keep: &Keep, samples: usize) -> Self {
        let (guider_slot, kept_guiders) = slots(&keep.guiders);
        let (cable_slot, kept_cables) = slots(&keep.cables);
        Self {
            guider_slot,
            cable_slot,
            kept_guiders,
            kept_cables,
            samples: 0,
            guiders: Vec::with_capacity(samples * kept_guiders),
            cables: Vec::with_capacity(samples * kept_cables),
        }
    }

    /// `samples` equal samples of every guider (`guiders`) and cable
    /// (`cables`): a prediction made by hand, for tests.
    pub fn constant(samples: usize, guiders: &[[f64; 4]], cables: &[[f64; 2]]) -> Self {
        let mut p = Self::new(&Keep::all(guiders.len(), cables.len()), samples);
        for _ in 0..samples {
            p.push(guiders, cables);
        }
        p
    }

    /// Append a sample of every guider and cable; the kept ones are
    /// stored.
    pub fn push(&mut self, guiders: &[[f64; 4]], cables: &[[f64; 2]]) {
        for (slot, g) in self.guider_slot.iter().zip(guiders) {
            if slot.is_some() {
                self.guiders.push(*g);
            }
        }
        for (slot, c) in self.cable_slot.iter().zip(cables) {
            if slot.is_some() {
                self.cables.push(*c);
            }
        }
        self.samples += 1;
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples
    }

    pub fn is_empty(&self) -> bool {
        self.samples == 0
    }

    /// Guiders of the robot (kept or not).
    pub fn guider_count(&self) -> usize {
        self.guider_slot.len()
    }

    /// Guider `g` (0-based) at sample `k`: [x, y, z (m), θ (rad)]; NaN for
    /// a guider the prediction does not keep.
    pub fn guider(&self, k: usize, g: usize) -> [f64; 4] {
        match self.guider_slot.get(g).copied().flatten() {
            Some(s) => self.guiders[k * self.kept_guiders + s],
            None => [f64::NAN; 4],
        }
    }

    /// Cable `c` (0-based) at sample `k`: [length (m), tension (N)]; NaN
    /// for a cable the prediction does not keep.
    pub fn cable(&self, k: usize, c: usize) -> [f64; 2] {
        match self.cable_slot.get(c).copied().flatten() {
            Some(s) => self.cables[k * self.kept_cables + s],
            None => [f64::NAN; 2],
        }
    }

    /// The predicted value of channel `c` at sample `k` (its unit).
    pub fn value(&self, k: usize, c: &Channel) -> f64 {
        if c.quantity.is_cable() {
            self.cable(k, c.guider - 1)[c.quantity.index()]
        } else {
            self.guider(k, c.guider - 1)[c.quantity.index()]
        }
    }

    /// Add `other` sample by sample (same times, robot and kept entries).
    pub fn add(&mut self, other: &Prediction) {
        for (a, b) in self.guiders.iter_mut().zip(&other.guiders) {
            for k in 0..4 {
                a[k] += b[k];
            }
        }
        for (a, b) in self.cables.iter_mut().zip(&other.cables) {
            a[0] += b[0];
            a[1] += b[1];
        }
    }

    /// `self - other`, sample by sample.
    pub fn minus(&self, other: &Prediction) -> Prediction {
        let mut d = self.clone();
        for (a, b) in d.guiders.iter_mut().zip(&other.guiders) {
            for k in 0..4 {
                a[k] -= b[k];
            }
        }
        for (a, b) in d.cables.iter_mut().zip(&other.cables) {
            a[0] -= b[0];
            a[1] -= b[1];
        }
        d
    }

    /// The predicted position of guider `g` (1-based) at sample `k`, m.
    pub fn position(&self, k: usize, g: usize) -> [f64; 3] {
        let p = self.guider(k, g - 1);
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
/// start), every guider and cable kept. Times before 0 read the initial
/// state.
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
    let keep = Keep::all(model.guiders(), model.cable_count());
    predict_keeping(model, scenario, times, &keep, cancel)
}

/// [`predict`] at the times of `m`, keeping the guiders and cables it
/// measures, ended with [`SimError::Cancelled`] once `cancel` is set.
pub fn predict_measured(
    model: &Model,
    scenario: &Scenario,
    m: &Measured,
    cancel: Option<&Cancel>,
) -> Result<Prediction, SimError> {
    let keep = Keep::measured(m, model.guiders(), model.cable_count());
    predict_keeping(model, scenario, &m.times, &keep, cancel)
}

/// [`predict`], keeping `keep`, ended with [`SimError::Cancelled`] once
/// `cancel` is set.
pub fn predict_keeping(
    model: &Model,
    scenario: &Scenario,
    times: &[f64],
    keep: &Keep,
    cancel: Option<&Cancel>,
) -> Result<Prediction, SimError> {
    let mut p = Prediction::new(keep, times.len());
    predict_each(model, scenario, times, cancel, |_, g, c| p.push(&g, &c))?;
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
