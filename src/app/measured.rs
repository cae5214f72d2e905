//! A measured run in the app: the CSV `srcbot discrepancy` reads
//! ([`crate::discrepancy::Measured`]) played in step with the sim clock.
//!
//! - [`MeasuredRun`]: the file, its observed guiders, positions at any time.
//! - [`Tracker`]: runs in the sim thread and wraps each step: at every
//!   measured sample time it interpolates the simulated guiders between the
//!   two steps around it (as the discrepancy workflow's prediction does) and
//!   compares them with the measurement. Its running sums give the RMSE so
//!   far; its points go to the UI through a bounded channel that drops.
//! - [`MeasuredPanel`]: the UI side: open a file, show or hide the ghost,
//!   the RMSE, and the residual plot.
//!
//! Times: a sample stamped τ by the measurement's clock lies at robot (sim)
//! time τ − `clock_offset`; positions are compared in the measurement frame
//! (`measurement_frame` of the model's `[effects]`) and drawn in the robot's
//! world frame. Both are identity unless the model says otherwise.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use super::driver::{Driver, DriverError};
use super::sim_thread::{Latest, Published};
use crate::discrepancy::{Measured, MeasuredError};
use crate::sim::Effects;

/// One observed guider: the channels of its x, y and z.
#[derive(Clone, Debug, PartialEq)]
struct Track {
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
    tracks: Vec<Track>,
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
        let mut tracks: Vec<Track> = Vec::new();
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
                    tracks.push(Track {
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
        let inv = FrameInverse::new(effects);
        self.tracks
            .iter()
            .filter_map(|t| {
                let mut p = [0.0; 3];
                for (k, ax) in t.axes.iter().enumerate() {
                    p[k] = self.value_at((*ax)?, tau)?;
                }
                Some((t.guider, inv.apply(p)))
            })
            .collect()
    }
}

/// The inverse of `measurement_frame`: p = Rᵀ (p_measured − t), with R's
/// columns read off the forward map.
struct FrameInverse {
    r: [[f64; 3]; 3],
    t: [f64; 3],
    identity: bool,
}

impl FrameInverse {
    fn new(e: &Effects) -> Self {
        let t = e.to_measurement_frame([0.0; 3]);
        let mut r = [[0.0; 3]; 3];
        for (j, col) in r.iter_mut().enumerate() {
            let mut u = [0.0; 3];
            u[j] = 1.0;
            let v = e.to_measurement_frame(u);
            *col = [v[0] - t[0], v[1] - t[1], v[2] - t[2]];
        }
        FrameInverse {
            r,
            t,
            identity: e.measurement_frame == [0.0; 6],
        }
    }
    fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        if self.identity {
            return p;
        }
        let d = [p[0] - self.t[0], p[1] - self.t[1], p[2] - self.t[2]];
        // r[j] is column j of R, so (Rᵀ d)_j = r[j] · d.
        self.r.map(|c| c[0] * d[0] + c[1] * d[1] + c[2] * d[2])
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

/// What the tracker has compared so far.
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
pub struct Tracker {
    run: Arc<MeasuredRun>,
    /// Next measured sample to compare.
    next: usize,
    /// The sim at the start of the coming step and its step index.
    prev: Option<(u64, Snap)>,
    status: ResidualStatus,
    points: SyncSender<ResidualPoint>,
    slot: Arc<Latest<ResidualStatus>>,
}

/// Points kept in the channel before new ones are dropped.
const POINT_CAPACITY: usize = 1 << 16;

impl Tracker {
    /// A tracker of `run`, the receiver of its points and its status slot.
    pub fn new(
        run: Arc<MeasuredRun>,
    ) -> (
        Tracker,
        Receiver<ResidualPoint>,
        Arc<Latest<ResidualStatus>>,
    ) {
        let (tx, rx) = sync_channel(POINT_CAPACITY);
        let slot = Arc::new(Latest::default());
        let mut t = Tracker {
            status: ResidualStatus::default(),
            run,
            next: 0,
            prev: None,
            points: tx,
            slot: slot.clone(),
        };
        t.reset();
        (t, rx, slot)
    }

    /// Starts over (the run restarted): a new generation, nothing compared.
    pub fn reset(&mut self) {
        self.next = 0;
        self.prev = None;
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

    /// Continues from `saved`, a copy of this tracker taken earlier in the
    /// same run (a cached state): its comparisons so far, under a new
    /// generation.
    pub fn resume(&mut self, saved: &Tracker) {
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
    fn snap(&self, driver: &mut Driver) -> Result<Snap, DriverError> {
        let len = if self.run.cables.is_empty() {
            Vec::new()
        } else {
            driver.observe()?.0.cable_length
        };
        Ok(Snap {
            pos: driver.positions()?,
            len,
        })
    }

    /// Takes one step of `driver`, comparing every measured sample whose
    /// robot time falls in it (samples at or before the current time are
    /// compared with the current state first). Cable tensions are compared
    /// with the motor forces the step applied (after the input-side
    /// effects), which is what the motors pull with; a sample at or before
    /// the current state sees the previous step's forces (0 before the first).
    pub fn step(&mut self, driver: &mut Driver) -> Result<(), DriverError> {
        let effects = driver.model().effects().clone();
        let run = self.run.clone();
        let times = &run.data.times;
        let robot = |k: usize| effects.robot_time(times[k]);
        let n = times.len();
        let t0 = driver.state().t;
        let mut changed = false;
        if self.next < n && robot(self.next) <= t0 {
            let now = self.snap(driver)?;
            let force = driver.applied_forces().to_vec();
            while self.next < n && robot(self.next) <= t0 {
                self.compare(self.next, &now, &force, &effects);
                self.next += 1;
                changed = true;
            }
        }
        let dt = driver.model().integration().dt;
        let needed = self.next < n && robot(self.next) < t0 + dt;
        let step0 = driver.state().step;
        if needed && self.prev.as_ref().is_none_or(|(s, _)| *s != step0) {
            self.prev = Some((step0, self.snap(driver)?));
        }
        driver.step()?;
        if needed {
            let next = self.snap(driver)?;
            let force = driver.applied_forces().to_vec();
            let t1 = driver.state().t;
            let prev = self
                .prev
                .take()
                .map(|p| p.1)
                .unwrap_or_else(|| next.clone());
            while self.next < n && robot(self.next) < t1 {
                let s = ((robot(self.next) - t0) / (t1 - t0)).clamp(0.0, 1.0);
                let lerp = |a: f64, b: f64| a + s * (b - a);
                let at = Snap {
                    pos: prev
                        .pos
                        .iter()
                        .zip(&next.pos)
                        .map(|(a, b)| [0, 1, 2].map(|k| lerp(a[k], b[k])))
                        .collect(),
                    len: prev
                        .len
                        .iter()
                        .zip(&next.len)
                        .map(|(&a, &b)| lerp(a, b))
                        .collect(),
                };
                self.compare(self.next, &at, &force, &effects);
                self.next += 1;
                changed = true;
            }
            self.prev = Some((driver.state().step, next));
        }
        if changed {
            self.slot.publish(self.status.clone());
        }
        Ok(())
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

/// What the measured-run panel asks the app to do.
#[derive(Clone, Debug, PartialEq)]
pub enum MeasuredAction {
    /// Load this file and play it from the start.
    Open(String),
    /// Stop comparing.
    Close,
    /// Jump the sim (and the measured run with it) to this time, s.
    Seek(f64),
    /// Open the discrepancy report in this folder.
    OpenReport(String),
}

/// The UI side of a measured run: the file, the ghost toggle, the residual
/// series received from the sim thread's [`Tracker`].
pub struct MeasuredPanel {
    /// File name in the text box.
    pub path: String,
    /// Report folder in the text box.
    pub report_dir: String,
    /// The loaded run.
    pub run: Option<Arc<MeasuredRun>>,
    /// Draw the measured ghost and its lines to the simulated guiders.
    pub show_ghost: bool,
    /// The last load error (file:line: what was expected).
    pub error: Option<String>,
    /// What the tracker has compared so far.
    pub status: Option<ResidualStatus>,
    /// Residual series per measured guider: (t s, error mm).
    pub series: Vec<VecDeque<[f64; 2]>>,
    /// The time slider's value, s.
    pub seek_to: f64,
    points: Option<Receiver<ResidualPoint>>,
    slot: Option<Arc<Latest<ResidualStatus>>>,
    /// A run was just attached: the app opens the panel once.
    reveal: bool,
}

/// Most residual points kept per guider for the plot.
const MAX_SERIES: usize = 200_000;

impl Default for MeasuredPanel {
    fn default() -> Self {
        Self {
            path: "measured.csv".into(),
            report_dir: "report".into(),
            run: None,
            show_ghost: true,
            error: None,
            status: None,
            series: Vec::new(),
            seek_to: 0.0,
            points: None,
            slot: None,
            reveal: false,
        }
    }
}

/// Colour of the measured ghost (translucent orange).
pub const GHOST_COLOR: [f32; 4] = [0.95, 0.45, 0.1, 0.45];
/// Colour of the lines from measured to simulated guiders (opaque red).
pub const LINE_COLOR: [f32; 4] = [0.85, 0.1, 0.1, 1.0];

impl MeasuredPanel {
    /// Loads `path` for a robot of `guiders` guiders; on success the tracker
    /// to send to the sim thread. On failure the panel keeps its old run and
    /// shows the error.
    pub fn open(&mut self, path: &Path, guiders: usize) -> Result<Tracker, String> {
        match MeasuredRun::load(path, guiders) {
            Ok(run) => Ok(self.attach(Arc::new(run))),
            Err(e) => {
                let msg = e.to_string();
                self.error = Some(msg.clone());
                Err(msg)
            }
        }
    }

    /// Shows `run` and returns the tracker for the sim thread.
    pub fn attach(&mut self, run: Arc<MeasuredRun>) -> Tracker {
        let (tracker, rx, slot) = Tracker::new(run.clone());
        self.path = run.name.clone();
        self.series = vec![VecDeque::new(); run.tracks.len()];
        self.run = Some(run);
        self.error = None;
        self.status = None;
        self.points = Some(rx);
        self.slot = Some(slot);
        self.reveal = true;
        tracker
    }

    /// True once after a run was attached (to open the panel).
    pub fn take_reveal(&mut self) -> bool {
        std::mem::take(&mut self.reveal)
    }

    /// Forgets the run.
    pub fn close(&mut self) {
        self.run = None;
        self.status = None;
        self.series.clear();
        self.points = None;
        self.slot = None;
    }

    /// Pulls the tracker's status and new points.
    pub fn poll(&mut self) {
        if let Some(s) = self.slot.as_ref().and_then(|s| s.get()) {
            self.status = Some((*s).clone());
        }
        let generation = self.status.as_ref().map_or(0, |s| s.generation);
        let Some(rx) = &self.points else { return };
        for p in rx.try_iter() {
            if p.generation < generation {
                continue;
            }
            for (k, e) in p.error.iter().enumerate() {
                let Some(s) = self.series.get_mut(k) else {
                    continue;
                };
                if s.back().is_some_and(|b| p.t < b[0]) {
                    s.clear();
                }
                if let Some(e) = e {
                    s.push_back([p.t, e * 1e3]);
                    if s.len() > MAX_SERIES {
                        s.pop_front();
                    }
                }
            }
        }
        // A new generation whose first points have not arrived: drop the old.
        if let Some(s) = &self.status
            && s.samples == 0
        {
            for v in &mut self.series {
                v.clear();
            }
        }
    }

    /// RMSE so far over every measured guider, mm.
    pub fn rmse_mm(&self) -> Option<f64> {
        self.status.as_ref()?.rmse().map(|r| r * 1e3)
    }

    /// Adds the measured ghost at the published state's time and a line from
    /// each measured guider to its simulated counterpart.
    pub fn add_to_scene(&self, scene: &mut crate::render::Scene, p: &Published) {
        if !self.show_ghost {
            return;
        }
        let Some(run) = &self.run else { return };
        let effects = p.model.effects();
        let tau = p.observation.t + effects.clock_offset;
        let points = run.positions_at(tau, effects);
        let (ghost, lines) =
            crate::viz::measured_ghost(&points, &p.observation, GHOST_COLOR, LINE_COLOR);
        scene.ghosts.push(ghost);
        scene.trajectories.extend(lines);
    }

    /// The panel: file box and buttons, the ghost toggle, the RMSE so far and
    /// the time slider. `t_now` is the sim time, s.
    pub fn ui(&mut self, ui: &mut egui::Ui, t_now: f64) -> Option<MeasuredAction> {
        let mut action = None;
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.path).desired_width(160.0));
            if ui.button("Open measured run").clicked() {
                action = Some(MeasuredAction::Open(self.path.trim().to_string()));
            }
        });
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.report_dir).desired_width(160.0));
            if ui.button("Open report").clicked() {
                action = Some(MeasuredAction::OpenReport(
                    self.report_dir.trim().to_string(),
                ));
            }
        });
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::RED, e);
        }
        let Some(run) = self.run.clone() else {
            ui.label("no measured run: open a CSV of guider positions and/or cable channels");
            return action;
        };
        let (first, last) = run.span();
        ui.label(format!(
            "{}: {} samples, {:.2} to {:.2} s",
            run.name,
            run.data.times.len(),
            first,
            last
        ));
        let guiders = run.guiders();
        if guiders.is_empty() {
            ui.label("no guider positions in this file: nothing to draw as a ghost");
        } else {
            ui.checkbox(
                &mut self.show_ghost,
                format!(
                    "show the measured ghost (guider{} {})",
                    if guiders.len() > 1 { "s" } else { "" },
                    guiders
                        .iter()
                        .map(|g| g.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            );
        }
        if let Some(st) = &self.status {
            for c in &st.cables {
                let mut parts = Vec::new();
                if let Some(r) = c.len_rmse() {
                    parts.push(format!("length RMSE {:.2} mm (up to a constant)", r * 1e3));
                }
                if let Some(r) = c.tension_rmse() {
                    parts.push(format!("tension RMSE {r:.3} N"));
                }
                if !parts.is_empty() {
                    ui.monospace(format!("cable {}: {}", c.cable, parts.join(", ")));
                }
            }
        }
        match self.rmse_mm() {
            Some(r) => {
                ui.label(format!("residual RMSE so far {r:.2} mm"));
                if let Some(s) = &self.status {
                    for g in &s.guiders {
                        if let (Some(r), Some(l)) = (g.rmse(), g.last) {
                            ui.monospace(format!(
                                "g{}: RMSE {:.2} mm, now {:.2} mm",
                                g.guider,
                                r * 1e3,
                                l * 1e3
                            ));
                        }
                    }
                }
            }
            None if guiders.is_empty() => {}
            None => {
                ui.label("residual RMSE so far: no sample compared yet");
            }
        }
        let end = last.max(t_now).max(0.0);
        let r = ui.add(
            egui::Slider::new(&mut self.seek_to, 0.0..=end)
                .text("jump to (s)")
                .fixed_decimals(2),
        );
        if r.drag_stopped() || (r.changed() && !r.dragged()) {
            action = Some(MeasuredAction::Seek(self.seek_to));
        }
        ui.horizontal(|ui| {
            if ui.button("Restart both").clicked() {
                self.seek_to = 0.0;
                action = Some(MeasuredAction::Seek(0.0));
            }
            if ui.button("Close measured run").clicked() {
                action = Some(MeasuredAction::Close);
            }
        });
        action
    }

    /// The residual plot: error of each measured guider, mm, over time, with
    /// its legend outside the plot.
    pub fn plot(&self, ui: &mut egui::Ui, width: f32, height: f32, t_min: f64) {
        ui.vertical(|ui| {
            let guiders = self.run.as_ref().map(|r| r.guiders()).unwrap_or_default();
            ui.horizontal(|ui| {
                ui.label("residual (mm):");
                for (k, g) in guiders.iter().enumerate() {
                    ui.colored_label(super::plots::series_color(k), format!("g{g}"));
                }
            });
            egui_plot::Plot::new("residual")
                .width(width)
                .height((height - 20.0).max(40.0))
                .y_axis_label("error (mm)")
                .include_y(0.0)
                .show(ui, |pu| {
                    for (k, (g, s)) in guiders.iter().zip(&self.series).enumerate() {
                        let pts: Vec<[f64; 2]> =
                            s.iter().filter(|p| p[0] >= t_min).copied().collect();
                        pu.line(
                            egui_plot::Line::new(format!("g{g}"), pts)
                                .color(super::plots::series_color(k)),
                        );
                    }
                });
        });
    }
}
