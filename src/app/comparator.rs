//! The comparison of the running sim with a measured run (the CSV `srcbot
//! discrepancy` reads, [`crate::discrepancy::Measured`]), played in step
//! with the sim clock.
//!
//! - [`MeasuredRun`]: the file, its observed guiders and cables, positions at
//!   any time.
//! - [`Comparator`]: runs in the sim thread and wraps each step: every
//!   measured sample is put onto a step by the rule of
//!   [`crate::sim::runner::Sampler`] (the rule of the discrepancy
//!   prediction), interpolated between the two steps around it and compared
//!   with the measurement. Its running sums give the RMSE so far; its points
//!   go to the UI through a bounded channel that drops.
//!
//! Times: a sample stamped τ by the measurement's clock lies at robot (sim)
//! time τ − `clock_offset`; positions are compared in the measurement frame
//! (`measurement_frame` of the model's `[effects]`) and drawn in the robot's
//! world frame. Both are identity unless the model says otherwise.

use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use super::driver::{Driver, DriverError};
use crate::discrepancy::{Measured, MeasuredError};
use crate::sim::Effects;
use crate::sim::runner::{Interpolate, Sampler};
use crate::slot::Latest;

/// One observed guider: the channels of its x, y and z.
#[derive(Clone, Debug, PartialEq)]
struct GuiderTrack {
    /// Guider, 1 = bottom .. n = top.
    guider: usize,
    /// Index into `Measured::channels` of x, y, z (None: axis not measured).
    axes: [Option<usize>; 3],
}

/// A measured run loaded for the app.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasuredRun {
    /// Where it came from (file name, for messages).
    pub name: String,
    /// The samples.
    pub data: Measured,
    tracks: Vec<GuiderTrack>,
    cables: Vec<CableTrack>,
}

/// One measured cable: the channels of its length and tension.
#[derive(Clone, Debug, PartialEq)]
struct CableTrack {
    /// Cable, 1-based.
    cable: usize,
    /// Index into `Measured::channels` of the length and the tension.
    len: Option<usize>,
    tension: Option<usize>,
}

impl MeasuredRun {
    /// Reads `path` and checks it against a robot of `guiders` guiders.
    pub fn load(path: &Path, guiders: usize) -> Result<MeasuredRun, MeasuredError> {
        let data = Measured::load(path)?;
        Self::new(data, &path.display().to_string(), guiders)
    }

    /// Wraps parsed data; `name` names it in errors.
    pub fn new(data: Measured, name: &str, guiders: usize) -> Result<MeasuredRun, MeasuredError> {
        data.check_guiders(guiders, name)?;
        let mut tracks: Vec<GuiderTrack> = Vec::new();
        let mut cables: Vec<CableTrack> = Vec::new();
        for (ci, c) in data.channels.iter().enumerate() {
            if c.quantity.is_cable() {
                let i = match cables.iter().position(|t| t.cable == c.guider) {
                    Some(i) => i,
                    None => {
                        cables.push(CableTrack {
                            cable: c.guider,
                            len: None,
                            tension: None,
                        });
                        cables.len() - 1
                    }
                };
                if c.quantity == crate::discrepancy::Quantity::CableLen {
                    cables[i].len = Some(ci);
                } else {
                    cables[i].tension = Some(ci);
                }
                continue;
            }
            if !c.quantity.is_position() {
                continue;
            }
            let i = match tracks.iter().position(|t| t.guider == c.guider) {
                Some(i) => i,
                None => {
                    tracks.push(GuiderTrack {
                        guider: c.guider,
                        axes: [None; 3],
                    });
                    tracks.len() - 1
                }
            };
            tracks[i].axes[c.quantity.index()] = Some(ci);
        }
        tracks.sort_by_key(|t| t.guider);
        cables.sort_by_key(|t| t.cable);
        Ok(MeasuredRun {
            name: name.to_string(),
            data,
            tracks,
            cables,
        })
    }

    /// The guiders whose position was measured, 1-based, bottom first.
    pub fn guiders(&self) -> Vec<usize> {
        self.tracks.iter().map(|t| t.guider).collect()
    }

    /// First and last sample time, s (measurement clock).
    pub fn span(&self) -> (f64, f64) {
        (
            self.data.times.first().copied().unwrap_or(0.0),
            self.data.times.last().copied().unwrap_or(0.0),
        )
    }

    /// Whether any cable channel was measured.
    pub fn has_cables(&self) -> bool {
        self.data.has_cables()
    }

    /// The measured value of channel `ci` at time `tau` (s, measurement
    /// clock): linear between the two samples around it when both are
    /// present, the nearer one when only that one is; None outside the run.
    fn value_at(&self, ci: usize, tau: f64) -> Option<f64> {
        let times = &self.data.times;
        let values = &self.data.channels[ci].values;
        let (first, last) = self.span();
        if !(tau >= first && tau <= last) {
            return None;
        }
        let k = times.partition_point(|&t| t <= tau);
        if k == 0 {
            return values[0];
        }
        let a = k - 1;
        if a + 1 >= times.len() {
            return values[a];
        }
        match (values[a], values[a + 1]) {
            (Some(va), Some(vb)) => {
                let s = (tau - times[a]) / (times[a + 1] - times[a]);
                Some(va + s * (vb - va))
            }
            (Some(va), None) => Some(va),
            (None, Some(vb)) => Some(vb),
            (None, None) => None,
        }
    }

    /// The measured guiders at measurement time `tau` (s), in the robot's
    /// world frame (m): `(guider, position)` for each guider whose three
    /// axes are known there. `effects` gives the measurement frame.
    pub fn positions_at(&self, tau: f64, effects: &Effects) -> Vec<(usize, [f64; 3])> {
        self.tracks
            .iter()
            .filter_map(|t| {
                let mut p = [0.0; 3];
                for (k, ax) in t.axes.iter().enumerate() {
                    p[k] = self.value_at((*ax)?, tau)?;
                }
                Some((t.guider, effects.from_measurement_frame(p)))
            })
            .collect()
    }
}

/// The residual at one measured sample.
#[derive(Clone, Debug, PartialEq)]
pub struct ResidualPoint {
    /// Which restart of the run it belongs to (see [`ResidualStatus::generation`]).
    pub generation: u64,
    /// Sample time, s (measurement clock).
    pub t: f64,
    /// Per measured guider (the order of [`MeasuredRun::guiders`]): the
    /// distance between measured and simulated position over the measured
    /// axes, m; None where that guider was not measured at this sample.
    pub error: Vec<Option<f64>>,
}

/// The residual so far of one measured guider.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GuiderResidual {
    /// Guider, 1-based.
    pub guider: usize,
    /// Per axis x, y, z: sum of squared errors (m²) and sample count.
    pub sum_sq: [f64; 3],
    pub count: [usize; 3],
    /// The last error, m.
    pub last: Option<f64>,
}

impl GuiderResidual {
    /// RMS position error so far, m: the root of the summed per-axis mean
    /// squares of the measured axes (the discrepancy report's definition).
    pub fn rmse(&self) -> Option<f64> {
        let mut any = false;
        let mut s = 0.0;
        for k in 0..3 {
            if self.count[k] > 0 {
                any = true;
                s += self.sum_sq[k] / self.count[k] as f64;
            }
        }
        any.then(|| s.sqrt())
    }
}

/// What the comparator has compared so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResidualStatus {
    /// Counts restarts of the run (a seek, a reload, a model switch): points
    /// of an older generation are stale.
    pub generation: u64,
    /// Measured samples compared.
    pub samples: usize,
    /// Measurement time of the last compared sample, s.
    pub t: f64,
    /// Per measured guider.
    pub guiders: Vec<GuiderResidual>,
    /// Per measured cable.
    pub cables: Vec<CableResidual>,
}

/// The residual so far of one measured cable.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CableResidual {
    /// Cable, 1-based.
    pub cable: usize,
    /// Length residuals measured − simulated: sum (m), sum of squares (m²),
    /// count.
    pub len_sum: f64,
    pub len_sum_sq: f64,
    pub len_count: usize,
    /// Tension residuals: sum of squares (N²), count.
    pub tension_sum_sq: f64,
    pub tension_count: usize,
}

impl CableResidual {
    /// RMS length error so far up to a constant, m: an encoder counts from
    /// wherever it started, so the mean residual is taken out (the report's
    /// definition).
    pub fn len_rmse(&self) -> Option<f64> {
        (self.len_count > 0).then(|| {
            let n = self.len_count as f64;
            let mean = self.len_sum / n;
            (self.len_sum_sq / n - mean * mean).max(0.0).sqrt()
        })
    }
    /// RMS tension error so far, N.
    pub fn tension_rmse(&self) -> Option<f64> {
        (self.tension_count > 0).then(|| (self.tension_sum_sq / self.tension_count as f64).sqrt())
    }
}

impl ResidualStatus {
    /// RMS over the measured guiders of their RMSE so far, m (the report's
    /// overall gap); None before the first sample.
    pub fn rmse(&self) -> Option<f64> {
        let v: Vec<f64> = self.guiders.iter().filter_map(|g| g.rmse()).collect();
        (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
    }
}

/// Compares the running sim with a measured run, sample by sample. Lives in
/// the sim thread; see the module docs.
#[derive(Clone)]
pub struct Comparator {
    run: Arc<MeasuredRun>,
    /// The samples' times on the robot's clock, s, for the clock offset of
    /// the model they were computed for.
    robot_times: Arc<[f64]>,
    offset: f64,
    /// Puts the samples onto steps (the rule of the discrepancy prediction).
    sampler: Sampler<Snap>,
    status: ResidualStatus,
    points: SyncSender<ResidualPoint>,
    slot: Arc<Latest<ResidualStatus>>,
}

/// Points kept in the channel before new ones are dropped.
const POINT_CAPACITY: usize = 1 << 16;

impl Comparator {
    /// A comparator of `run`, the receiver of its points and its status slot.
    pub fn new(
        run: Arc<MeasuredRun>,
    ) -> (
        Comparator,
        Receiver<ResidualPoint>,
        Arc<Latest<ResidualStatus>>,
    ) {
        let (tx, rx) = sync_channel(POINT_CAPACITY);
        let slot = Arc::new(Latest::default());
        let mut t = Comparator {
            status: ResidualStatus::default(),
            robot_times: run.data.times.clone().into(),
            offset: 0.0,
            run,
            sampler: Sampler::new(),
            points: tx,
            slot: slot.clone(),
        };
        t.reset();
        (t, rx, slot)
    }

    /// Starts over (the run restarted): a new generation, nothing compared.
    pub fn reset(&mut self) {
        self.sampler = Sampler::new();
        self.status = ResidualStatus {
            generation: self.status.generation + 1,
            guiders: self
                .run
                .tracks
                .iter()
                .map(|t| GuiderResidual {
                    guider: t.guider,
                    ..GuiderResidual::default()
                })
                .collect(),
            cables: self
                .run
                .cables
                .iter()
                .map(|c| CableResidual {
                    cable: c.cable,
                    ..CableResidual::default()
                })
                .collect(),
            ..ResidualStatus::default()
        };
        self.slot.publish(self.status.clone());
    }

    /// Continues from `saved`, a copy of this comparator taken earlier in the
    /// same run (a cached state): its comparisons so far, under a new
    /// generation.
    pub fn resume(&mut self, saved: &Comparator) {
        let generation = self.status.generation + 1;
        *self = saved.clone();
        self.status.generation = generation;
        self.slot.publish(self.status.clone());
    }

    /// What was compared so far.
    pub fn status(&self) -> &ResidualStatus {
        &self.status
    }

    /// What the comparison needs of the sim now: guider centres (m, world)
    /// and, when cables were measured, cable lengths (m).
    fn snap(cables: bool, driver: &mut Driver) -> Result<Snap, DriverError> {
        let len = if cables {
            driver.observe()?.0.cable_length
        } else {
            Vec::new()
        };
        Ok(Snap {
            pos: driver.positions()?,
            len,
        })
    }

    /// Takes one step of `driver`, comparing every measured sample that the
    /// step covers by the rule of [`Sampler`], the rule of
    /// `discrepancy::predict` (samples before the current time are compared
    /// with the current state first). Cable tensions are compared with the
    /// motor forces the step applied (after the input-side effects), which
    /// is what the motors pull with.
    pub fn step(&mut self, driver: &mut Driver) -> Result<(), DriverError> {
        let effects = driver.model().effects().clone();
        let offset = effects.robot_time(0.0);
        if offset != self.offset {
            self.robot_times = self
                .run
                .data
                .times
                .iter()
                .map(|&t| effects.robot_time(t))
                .collect();
            self.offset = offset;
        }
        let times = self.robot_times.clone();
        let before = self.sampler.emitted();
        let mut sampler = std::mem::take(&mut self.sampler);
        let cables = !self.run.cables.is_empty();
        let mut due = Vec::new();
        let result = sampler.advance(
            driver,
            &times,
            |d| Self::snap(cables, d),
            |k, at, force| due.push((k, at.clone(), force.to_vec())),
        );
        self.sampler = sampler;
        for (k, at, force) in &due {
            self.compare(*k, at, force, &effects);
        }
        if self.sampler.emitted() != before {
            self.slot.publish(self.status.clone());
        }
        result
    }

    /// Compares sample `k` with the sim at that time: `sim` (guider centres
    /// in m, world; cable lengths in m) and the motor forces `force` (N).
    fn compare(&mut self, k: usize, sim: &Snap, force: &[f64], effects: &Effects) {
        let data = &self.run.data;
        let mut errors = Vec::with_capacity(self.run.tracks.len());
        for (t, acc) in self.run.tracks.iter().zip(&mut self.status.guiders) {
            let Some(p) = sim.pos.get(t.guider - 1) else {
                errors.push(None);
                continue;
            };
            let p = effects.to_measurement_frame(*p);
            let mut ss = 0.0;
            let mut any = false;
            for (a, ci) in t.axes.iter().enumerate() {
                if let Some(ci) = ci
                    && let Some(v) = data.channels[*ci].values[k]
                {
                    let e = v - p[a];
                    acc.sum_sq[a] += e * e;
                    acc.count[a] += 1;
                    ss += e * e;
                    any = true;
                }
            }
            let e = any.then(|| ss.sqrt());
            if e.is_some() {
                acc.last = e;
            }
            errors.push(e);
        }
        for (c, acc) in self.run.cables.iter().zip(&mut self.status.cables) {
            let j = c.cable - 1;
            if let Some(ci) = c.len
                && let Some(v) = data.channels[ci].values[k]
                && let Some(&l) = sim.len.get(j)
            {
                let e = v - l;
                acc.len_sum += e;
                acc.len_sum_sq += e * e;
                acc.len_count += 1;
            }
            if let Some(ci) = c.tension
                && let Some(v) = data.channels[ci].values[k]
            {
                let e = v - force.get(j).copied().unwrap_or(0.0);
                acc.tension_sum_sq += e * e;
                acc.tension_count += 1;
            }
        }
        self.status.samples += 1;
        self.status.t = data.times[k];
        let _ = self.points.try_send(ResidualPoint {
            generation: self.status.generation,
            t: data.times[k],
            error: errors,
        });
    }
}

/// The sim at one instant, as the comparison needs it.
#[derive(Clone, Debug, PartialEq)]
struct Snap {
    /// Guider centres, m, world.
    pos: Vec<[f64; 3]>,
    /// Cable lengths from the base plate, m.
    len: Vec<f64>,
}

impl Interpolate for Snap {
    fn lerp(&self, next: &Snap, s: f64) -> Snap {
        let lerp = |a: f64, b: f64| a + s * (b - a);
        Snap {
            pos: self
                .pos
                .iter()
                .zip(&next.pos)
                .map(|(a, b)| [0, 1, 2].map(|k| lerp(a[k], b[k])))
                .collect(),
            len: self
                .len
                .iter()
                .zip(&next.len)
                .map(|(&a, &b)| lerp(a, b))
                .collect(),
        }
    }
}
