//! The loop between the hardware and the model: a simulated robot behind the
//! emulated motors, and hardware sessions exported as measured runs.
//!
//! - [`SimPlant`]: srcbot's own model as a [`CablePlant`] (see
//!   [`crate::hw::plant`]): the robot of a scenario file (its robot
//!   parameters and hidden `[effects]`; its `[[external]]` pushes and
//!   `[[lock]]` commands play on the plant's clock, its `[[actuation]]` is
//!   ignored: the motors pull), stepped at the file's dt in the emulator's
//!   clock. The file's input-side effects act in the drives
//!   ([`CablePlant::drive`]), its other effects in the robot. Optionally it writes a tracker stream of guider positions with
//!   noise, as a camera would ([`TrackerOut`]).
//! - [`measured_run`]: a hardware session's telemetry as the two files
//!   `srcbot discrepancy` takes: a scenario whose `[[actuation]]` entries are
//!   the forces the bridge sent (after clamps and slew, and rounded as the
//!   torque frame rounds the current: with the default 20 mm spool and
//!   Kt·η = 1.78 N·m/A a V1.62 frame resolves 1.43 N, a V3.5 frame 0.89 N;
//!   the unrounded commands are in `telemetry.csv`), and a measured
//!   CSV of cable lengths (`cable<k>_len`, m: the nominal model's initial
//!   length minus the displacement the encoder counted; the workflow compares
//!   lengths up to a constant) and tensions (`cable<k>_tension`, N, from the
//!   motor currents, each at the time of the frame that set its current:
//!   the cycle before the reply), plus guider positions when a position
//!   stream was attached.
//!
//! This module is where `hw` and `sim` meet; neither knows the other.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::hw::config::SensorResolution;
use crate::hw::plant::{CablePlant, PlantError, PlantLoadError};
use crate::hw::telemetry::TelemetryRow;
use crate::hw::tracker::PositionSample;
use crate::sim::scenario::Actuation;
use crate::sim::{InitialCondition, InputShaper, Inputs, Model, Runner, Scenario, State};

/// Noise of the cable lengths a [`SimPlant`] reports by default, m (standard
/// deviation, seeded): a spool's reading is not the cable's length to the
/// micrometre (winding, cable stretch); 50 µm, the default cable-length
/// noise of `srcbot synth` ([`crate::discrepancy::synth::SynthOptions`]).
pub const PLANT_LENGTH_NOISE_M: f64 = 5e-5;
/// Seed of that noise.
pub const PLANT_NOISE_SEED: u64 = 0x5eed_cab1e;

/// Guider positions written as a tracker stream: `t,g<i>_x,g<i>_y,g<i>_z`
/// lines (the format of [`crate::hw::tracker`]) every `every_s` of plant
/// time, each coordinate with Gaussian noise of `noise_m`.
pub struct TrackerOut {
    /// Where the lines go (a file, a UDP socket wrapper, a buffer).
    pub sink: Box<dyn std::io::Write + Send>,
    /// Guiders to report, 1 = bottom .. n = top.
    pub guiders: Vec<usize>,
    /// Sample interval, s (plant time).
    pub every_s: f64,
    /// Noise per coordinate, m (standard deviation).
    pub noise_m: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// The tracker's clock minus the plant's, s: the time written on each
    /// line is plant time plus this (a camera's clock is not the bridge's).
    pub clock_offset_s: f64,
}

/// srcbot's model as the robot behind the emulated motors.
pub struct SimPlant {
    file: String,
    scenario: Scenario,
    model: Model,
    /// The robot's run; the motor forces reach it as the drives deliver
    /// them (the drives apply the input-side effects, see `drive`).
    runner: Runner,
    shaper: InputShaper,
    dt: f64,
    steps: u64,
    pulls: Vec<f64>,
    rest_length: Vec<f64>,
    wound: Vec<f64>,
    rate: Vec<f64>,
    clean: Vec<f64>,
    length_noise_m: f64,
    noise: ChaCha8Rng,
    /// The time of the last `advance_to`, s (at or after the state's time).
    asked_t: f64,
    /// The time of the last `drive`, s.
    drive_t: f64,
    tracker: Option<TrackerState>,
}

struct TrackerState {
    out: TrackerOut,
    next_t: f64,
    rng: ChaCha8Rng,
    failed: bool,
}

impl SimPlant {
    /// The robot of scenario `scenario` (named `file` in errors), at rest in
    /// its initial condition with the motors slack.
    pub fn new(scenario: Scenario, file: &str) -> Result<Self, PlantError> {
        let err = |e: String| PlantError(format!("{file}: {e}"));
        let model = scenario.model().map_err(|e| err(e.to_string()))?;
        let mut first = scenario.inputs_at(0.0);
        let cables = model.cable_count();
        first.motor_forces = vec![0.0; cables];
        let state = match scenario.sim.initial {
            InitialCondition::Straight => model.straight_state(),
            _ => model.equilibrium(&first).map_err(|e| err(e.to_string()))?,
        };
        let mut runner = Runner::from_state(&model, state);
        let obs = runner
            .observe(&model, &first)
            .map_err(|e| err(e.to_string()))?;
        let shaper = InputShaper::new(model.effects(), vec![0.0; cables]);
        let dt = model.integration().dt;
        Ok(Self {
            file: file.to_owned(),
            scenario,
            model,
            runner,
            shaper,
            dt,
            steps: 0,
            pulls: vec![0.0; cables],
            rest_length: obs.cable_length,
            wound: vec![0.0; cables],
            rate: vec![0.0; cables],
            clean: vec![0.0; cables],
            length_noise_m: PLANT_LENGTH_NOISE_M,
            noise: ChaCha8Rng::seed_from_u64(PLANT_NOISE_SEED),
            asked_t: 0.0,
            drive_t: 0.0,
            tracker: None,
        })
    }

    /// Sets the noise of the reported cable lengths, m (0: exact).
    pub fn with_length_noise(mut self, sigma_m: f64) -> Self {
        self.length_noise_m = sigma_m.max(0.0);
        self
    }

    /// Loads a plant from a scenario file.
    pub fn load(path: &Path) -> Result<Self, PlantError> {
        let sc = Scenario::load(path).map_err(|e| PlantError(e.to_string()))?;
        Self::new(sc, &path.display().to_string())
    }

    /// Writes a tracker stream (see [`TrackerOut`]) from now on.
    pub fn with_tracker(mut self, out: TrackerOut) -> Self {
        self.tracker = Some(TrackerState {
            rng: ChaCha8Rng::seed_from_u64(out.seed),
            next_t: self.runner.state().t,
            out,
            failed: false,
        });
        self
    }

    /// Number of guiders of the robot.
    pub fn guiders(&self) -> usize {
        self.model.guiders()
    }

    /// Plant time, s.
    pub fn time(&self) -> f64 {
        self.runner.state().t
    }

    /// The plant's state.
    pub fn state(&self) -> &State {
        self.runner.state()
    }

    fn emit_tracker(&mut self, obs: &crate::sim::Observation) {
        let Some(tr) = self.tracker.as_mut() else {
            return;
        };
        if tr.failed || obs.t + 1e-12 < tr.next_t {
            return;
        }
        tr.next_t += tr.out.every_s.max(1e-4);
        let mut cells = vec![Some(obs.t + tr.out.clock_offset_s)];
        for &g in &tr.out.guiders {
            let Some(p) = obs.world_from_guider.get(g.wrapping_sub(1)) else {
                continue;
            };
            for c in [p.translation.x, p.translation.y, p.translation.z] {
                cells.push(Some(
                    c + tr.out.noise_m * tr.rng.sample::<f64, _>(StandardNormal),
                ));
            }
        }
        let mut line = crate::csvio::values_line(cells);
        line.push('\n');
        if tr.out.sink.write_all(line.as_bytes()).is_err() || tr.out.sink.flush().is_err() {
            // A tracker that cannot write stops; the robot goes on.
            tr.failed = true;
        }
    }
}

/// The header of the tracker stream [`SimPlant`] writes for `guiders`.
pub fn tracker_header(guiders: &[usize]) -> String {
    crate::csvio::names_line(&crate::csvio::position_header(guiders))
}

impl CablePlant for SimPlant {
    fn cables(&self) -> usize {
        self.pulls.len()
    }

    fn advance_to(&mut self, t: Duration, tensions_n: &[f64]) -> Result<(), PlantError> {
        let t = t.as_secs_f64();
        // Steps ending at or before t run under the pulls held so far.
        while (self.steps + 1) as f64 * self.dt <= t + 1e-12 {
            let mut inputs: Inputs = self.scenario.inputs_at(self.runner.state().t);
            inputs.motor_forces.clone_from(&self.pulls);
            let inputs = self
                .runner
                .step(&self.model, inputs)
                .map_err(|e| PlantError(format!("{}: {e}", self.file)))?;
            self.steps += 1;
            let obs = self
                .runner
                .observe(&self.model, &inputs)
                .map_err(|e| PlantError(format!("{}: {e}", self.file)))?;
            for k in 0..self.pulls.len() {
                let wound = self.rest_length[k] - obs.cable_length[k];
                self.rate[k] = (wound - self.clean[k]) / self.dt;
                self.clean[k] = wound;
                self.wound[k] =
                    wound + self.length_noise_m * self.noise.sample::<f64, _>(StandardNormal);
            }
            self.emit_tracker(&obs);
        }
        for (k, p) in self.pulls.iter_mut().enumerate() {
            *p = tensions_n.get(k).copied().unwrap_or(0.0).max(0.0);
        }
        self.asked_t = t.max(self.runner.state().t);
        Ok(())
    }

    /// The file's input-side effects (actuation delay and lag, cable play
    /// and slack) act in the drives: the motor current, and so the tension
    /// the bridge reads, shows them, as the discrepancy workflow's model of
    /// those effects has it (its `cable<k>_tension` is the force after
    /// them).
    fn drive(&mut self, t: Duration, pulls_n: &mut [f64]) {
        let t = t.as_secs_f64();
        let h = (t - self.drive_t).max(0.0);
        self.drive_t = t;
        if !self.shaper.is_active() {
            return;
        }
        let shaped = self.shaper.apply(t, h, pulls_n.to_vec());
        for (p, s) in pulls_n.iter_mut().zip(shaped) {
            *p = s;
        }
    }

    /// Between steps the length moves on at the last step's rate (so a
    /// reading within a step is not a step old).
    fn wound_in(&self, k: usize) -> (f64, f64) {
        match (self.wound.get(k), self.rate.get(k)) {
            (Some(&w), Some(&r)) => (w + r * (self.asked_t - self.runner.state().t), r),
            _ => (0.0, 0.0),
        }
    }
}

/// Interval of the tracker stream [`load_plant_with_tracker`] writes, s.
pub const PLANT_TRACKER_EVERY_S: f64 = 0.01;
/// Noise per coordinate of that stream, m (a stereo camera's 0.3 mm).
pub const PLANT_TRACKER_NOISE_M: f64 = 3e-4;
/// That stream's clock minus the plant's, s: the camera's clock reads a
/// quarter second ahead, so an export must estimate the offset (see
/// [`crate::hw::tracker::clock_offset_channels`]) to line the positions up.
pub const PLANT_TRACKER_CLOCK_OFFSET_S: f64 = 0.25;

/// [`load_plant`], the plant also writing its top guider's position to the
/// file `tracker` (created afresh, header first) every
/// [`PLANT_TRACKER_EVERY_S`] with [`PLANT_TRACKER_NOISE_M`] of noise, on a
/// clock [`PLANT_TRACKER_CLOCK_OFFSET_S`] ahead of the plant's: a camera
/// that watches the emulated robot.
pub fn load_plant_with_tracker(
    path: &Path,
    tracker: &Path,
) -> Result<Box<dyn CablePlant>, PlantLoadError> {
    let plant = SimPlant::load(path).map_err(PlantLoadError::Plant)?;
    let top = plant.guiders();
    let out = |err| PlantLoadError::TrackerOut {
        path: tracker.to_path_buf(),
        err,
    };
    let mut file = std::fs::File::create(tracker).map_err(out)?;
    writeln!(file, "{}", tracker_header(&[top])).map_err(out)?;
    Ok(Box::new(plant.with_tracker(TrackerOut {
        sink: Box::new(file),
        guiders: vec![top],
        every_s: PLANT_TRACKER_EVERY_S,
        noise_m: PLANT_TRACKER_NOISE_M,
        seed: PLANT_NOISE_SEED ^ 1,
        clock_offset_s: PLANT_TRACKER_CLOCK_OFFSET_S,
    })))
}

/// Builds the plant of a `plant=FILE` interface spec (the loader the
/// hardware layer takes).
pub fn load_plant(path: &Path) -> Result<Box<dyn CablePlant>, PlantLoadError> {
    SimPlant::load(path)
        .map(|p| Box::new(p) as Box<dyn CablePlant>)
        .map_err(PlantLoadError::Plant)
}

/// Why a measured run could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Nothing was recorded.
    #[error("no hardware telemetry recorded yet: connect first")]
    Empty,
    /// More motors than the simulator has cables.
    #[error(
        "{0} motors but the robot has {1} cables: expected one motor per cable, in the robot's cable order"
    )]
    MotorCount(usize, usize),
    /// The nominal model does not build or start.
    #[error("the nominal model: {0}")]
    Model(String),
    /// The tracker's samples do not fit the session.
    #[error("tracker: {0}")]
    Tracker(String),
    /// Writing failed.
    #[error("{}: {err}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        err: std::io::Error,
    },
}

/// Largest coordinate of a tracked position in an export, m (as the
/// tracker reader's [`crate::hw::tracker::MAX_POSITION_M`]).
pub const MAX_TRACKED_M: f64 = crate::hw::tracker::MAX_POSITION_M;

/// A hardware session as files `srcbot discrepancy` reads.
#[derive(Clone, Debug)]
pub struct ExportedRun {
    /// The nominal scenario with the commanded forces as `[[actuation]]`.
    pub scenario: Scenario,
    /// The measured CSV.
    pub measured_csv: String,
    /// Every cycle's telemetry (see [`crate::hw::telemetry::telemetry_csv`]).
    pub telemetry_csv: String,
    /// Bridge time of t = 0 in both files.
    pub origin: Duration,
}

fn secs(d: Duration, origin: Duration) -> f64 {
    d.saturating_sub(origin).as_secs_f64()
}

/// The forces sent in a row (the force of the current each frame carried),
/// by cable (motor k winds cable k + 1).
pub fn forces_of(row: &TelemetryRow) -> Vec<f64> {
    row.motors.iter().map(|m| m.sent_force_n).collect()
}

/// The `[[actuation]]` schedule of `rows`: an entry at t = 0 and one at every
/// cycle whose commanded forces differ from the previous cycle's; times in s
/// from `origin`.
pub fn actuation_of(rows: &[TelemetryRow], origin: Duration) -> Vec<Actuation> {
    let mut out: Vec<Actuation> = Vec::new();
    for r in rows {
        let f = forces_of(r);
        if out.last().is_some_and(|a| a.forces == f) {
            continue;
        }
        let t = if out.is_empty() {
            0.0
        } else {
            secs(r.t, origin)
        };
        out.push(Actuation { t, forces: f });
    }
    out
}

/// The part of a session [`tracker_offset`] looks at, s of bridge time from
/// the first row: the offset is found from the first motions, and the
/// nominal simulation it needs stays short however long the session was.
pub const OFFSET_WINDOW_S: f64 = 30.0;

/// The tracker clock against the bridge clock: `offset` such that tracker
/// time t is bridge time t − offset, s; None when the stream or the cables
/// never move, or the nominal model cannot run.
///
/// The tracked guiders are matched against the measured cable displacements
/// and tensions ([`crate::hw::tracker::clock_offset_channels`], a lagged
/// regression on a 1 ms grid, model-free). A camera sees guiders and the
/// bridge sees cables, two different quantities: during a transient the
/// chambers shorten at once under the tension while the bending follows
/// with the robot's inertia, so against the displacements alone the guiders
/// lag, and the match would read that lag as clock offset (about 6 ms on
/// the default robot); with the tensions beside them the regression
/// separates the axial part from the bending, and about 1 ms is left. The
/// nominal model, driven by the forces the bridge sent, gives what is left:
/// the same regression of its guiders against its cables, on one clock. The
/// offset is the first minus the second. Only the first [`OFFSET_WINDOW_S`]
/// of the session are used.
pub fn tracker_offset(
    nominal: &Scenario,
    rows: &[TelemetryRow],
    positions: &[PositionSample],
) -> Option<f64> {
    let origin = rows.first()?.t;
    let window = Duration::from_secs_f64(OFFSET_WINDOW_S);
    let rows: Vec<TelemetryRow> = rows
        .iter()
        .take_while(|r| r.t <= origin + window)
        .cloned()
        .collect();
    let guiders: Vec<usize> = positions.first()?.guiders.iter().map(|g| g.0).collect();
    let mut sc = export_scenario(nominal, &rows, origin).ok()?;
    sc.sim.duration = sc.sim.duration.min(OFFSET_WINDOW_S);
    let model = sc.model().ok()?;
    if guiders.iter().any(|&g| g == 0 || g > model.guiders()) {
        return None;
    }
    let every = (0.002 / model.integration().dt).round().max(1.0) as u64;
    let sim = crate::sim::run::run(&model, &sc, every).ok()?;
    let o0 = origin.as_secs_f64();
    let rest = &sim.observations.first()?.cable_length;
    let sim_cables: Vec<(f64, Vec<f64>)> = sim
        .observations
        .iter()
        .map(|o| {
            let wound = rest.iter().zip(&o.cable_length).map(|(r, l)| r - l);
            (
                o0 + o.t,
                wound.chain(o.cable_tension_top.iter().copied()).collect(),
            )
        })
        .collect();
    let sim_guiders: Vec<(f64, Vec<f64>)> = sim
        .observations
        .iter()
        .map(|o| {
            let mut v = Vec::with_capacity(3 * guiders.len());
            for &g in &guiders {
                let p = o.world_from_guider[g - 1].translation;
                v.extend([p.x, p.y, p.z]);
            }
            (o0 + o.t, v)
        })
        .collect();
    let measured_cables: Vec<(f64, Vec<f64>)> = rows
        .iter()
        .filter_map(|r| {
            let mut v = vec![0.0; 2 * r.motors.len()];
            let mut at = None;
            for (k, m) in r.motors.iter().enumerate() {
                let s = m.sample.as_ref()?;
                v[k] = s.cable_displacement_m;
                v[r.motors.len() + k] = s.cable_tension_n;
                at = Some(s.sampled_at.as_secs_f64());
            }
            Some((at?, v))
        })
        .collect();
    // The tracker's own start plus the window (its clock is not the bridge's).
    let end = positions[0].t + OFFSET_WINDOW_S + crate::hw::tracker::MAX_OFFSET_S;
    let tracked: Vec<(f64, Vec<f64>)> = positions
        .iter()
        .filter_map(|p| {
            let mut v = Vec::with_capacity(3 * guiders.len());
            for g in &guiders {
                v.extend(p.guiders.iter().find(|x| x.0 == *g)?.1);
            }
            Some((p.t, v))
        })
        .take_while(|(t, _)| *t <= end)
        .collect();
    let seen = crate::hw::tracker::clock_offset_channels(&tracked, &measured_cables)?;
    let robot_lag = crate::hw::tracker::clock_offset_channels(&sim_guiders, &sim_cables)?;
    Some(seen - robot_lag)
}

/// The nominal scenario driven by the forces of `rows` (see
/// [`measured_run`]), t = 0 at bridge time `origin`.
fn export_scenario(
    nominal: &Scenario,
    rows: &[TelemetryRow],
    origin: Duration,
) -> Result<Scenario, ExportError> {
    let first = rows.first().ok_or(ExportError::Empty)?;
    let last = rows.last().ok_or(ExportError::Empty)?;
    let motors = first.motors.len();
    let cables = nominal.robot.cable_count();
    if motors != cables {
        return Err(ExportError::MotorCount(motors, cables));
    }
    let mut sc = nominal.clone();
    sc.name = format!("{} (measured run)", nominal.name);
    sc.description = "forces commanded by the hardware bridge, cycle by cycle".into();
    sc.sim.duration = secs(last.t, origin);
    sc.actuation = on_step_grid(
        actuation_of(rows, origin),
        sc.sim.integration.dt,
        sc.sim.duration,
    );
    sc.external.clear();
    sc.lock.clear();
    sc.sim.initial = InitialCondition::Gravity;
    Ok(sc)
}

/// A schedule whose entries are at least a step (`dt`, s) apart, as a
/// scenario file must be, ending by `end` (s). A schedule that already is
/// comes back as it was. Otherwise (a bridge cycling faster than the sim
/// steps, or a jittering clock) each entry moves to the first step time at
/// or after it, where the simulation first sees it, and of the entries on
/// one step the last one is kept, as the simulation would.
fn on_step_grid(acts: Vec<Actuation>, dt: f64, end: f64) -> Vec<Actuation> {
    if acts.windows(2).all(|w| w[1].t - w[0].t >= dt) {
        return acts;
    }
    let mut out: Vec<Actuation> = Vec::with_capacity(acts.len());
    for a in acts {
        // A time a rounding error past a step belongs to that step.
        let t = ((a.t / dt - 1e-9).ceil().max(0.0) * dt).min(end);
        match out.last_mut() {
            Some(prev) if t - prev.t < dt * (1.0 - 1e-9) => prev.forces = a.forces,
            _ => out.push(Actuation {
                t,
                forces: a.forces,
            }),
        }
    }
    out
}

/// A hardware session's telemetry `rows` (and tracker `positions`, on the
/// tracker's clock: tracker time t is bridge time t - `tracker_offset_s`) as
/// a measured run against the `nominal` scenario's robot. t = 0 is the first
/// row. With the motors' `resolution`, the measured CSV declares it for
/// every cable channel (a `# resolution:` line), so that the workflow knows
/// each channel's quantisation without guessing it from the data.
pub fn measured_run(
    nominal: &Scenario,
    rows: &[TelemetryRow],
    positions: &[PositionSample],
    tracker_offset_s: f64,
    resolution: Option<SensorResolution>,
) -> Result<ExportedRun, ExportError> {
    let first = rows.first().ok_or(ExportError::Empty)?;
    let last = rows.last().ok_or(ExportError::Empty)?;
    let motors = first.motors.len();
    let origin = first.t;
    let sc = export_scenario(nominal, rows, origin)?;
    let model = sc.model().map_err(|e| ExportError::Model(e.to_string()))?;
    let rest = model
        .equilibrium(&Inputs::default())
        .and_then(|s| model.observe(&s, &Inputs::default(), &mut model.workspace()))
        .map_err(|e| ExportError::Model(e.to_string()))?
        .cable_length;

    // One CSV row per sample time: cable cells, then guider cells.
    let guiders: Vec<usize> = {
        let mut g: Vec<usize> = positions
            .iter()
            .flat_map(|p| p.guiders.iter().map(|(i, _)| *i))
            .collect();
        g.sort_unstable();
        g.dedup();
        g
    };
    if let Some(&g) = guiders.iter().find(|&&g| g == 0 || g > model.guiders()) {
        return Err(ExportError::Tracker(format!(
            "positions of guider {g}, but the robot has guiders 1 to {}: expected the tracker's \
             header to name the robot's guiders",
            model.guiders()
        )));
    }
    let width = 2 * motors + 3 * guiders.len();
    let mut table: BTreeMap<Duration, Vec<Option<f64>>> = BTreeMap::new();
    // A motor's reply carries the current from before the frame of its own
    // cycle acts: the current the previous cycle's frame set, which flowed
    // since that cycle. A simulation places a force at the time it starts
    // to act (a step's observation shows the force of the step it begins),
    // so each tension goes to the time of the same motor's previous sample;
    // the first sample's time takes the second's, the last has none.
    let mut previous: Vec<Option<Duration>> = vec![None; motors];
    for r in rows {
        for (k, m) in r.motors.iter().enumerate() {
            if let Some(s) = &m.sample {
                let at = s.sampled_at.max(origin);
                table.entry(at).or_insert_with(|| vec![None; width])[k] =
                    Some(rest[k] - s.cable_displacement_m);
                if let Some(before) = previous[k].replace(at) {
                    table.entry(before).or_insert_with(|| vec![None; width])[motors + k] =
                        Some(s.cable_tension_n);
                }
            }
        }
    }
    let end = last.t;
    let mut inside = 0usize;
    for p in positions {
        let tb = p.t - tracker_offset_s;
        if !(tb.is_finite() && tb >= 0.0) {
            continue;
        }
        if p.guiders
            .iter()
            .any(|(_, xyz)| xyz.iter().any(|v| v.abs() > MAX_TRACKED_M))
        {
            return Err(ExportError::Tracker(format!(
                "a position beyond {MAX_TRACKED_M} m at t = {} s: expected coordinates in m",
                crate::text::num(p.t)
            )));
        }
        // A time past the session (2e19 s does not fit a Duration) is
        // outside it like any other late sample.
        let Ok(t) = Duration::try_from_secs_f64(tb) else {
            continue;
        };
        if t < origin || t > end {
            continue;
        }
        inside += 1;
        let row = table.entry(t).or_insert_with(|| vec![None; width]);
        for (g, xyz) in &p.guiders {
            if let Some(j) = guiders.iter().position(|x| x == g) {
                for c in 0..3 {
                    row[2 * motors + 3 * j + c] = Some(xyz[c]);
                }
            }
        }
    }
    // A tracker whose clock counts in ms (or whose samples mostly miss the
    // session) would leave a run of a few samples that looks valid.
    if positions.len() >= 10 && 2 * inside < positions.len() {
        let (t0, t1) = (positions[0].t, positions[positions.len() - 1].t);
        let span = secs(end, origin);
        let hint = if (t1 - t0) > 100.0 * span.max(1e-3) {
            " (they span over 100 times the session: are they in ms?)"
        } else {
            ""
        };
        return Err(ExportError::Tracker(format!(
            "only {inside} of {} samples fall within the session's {} s (tracker times {} .. {} s){hint}: \
             expected times in s, on a clock within {} s of the bridge's",
            positions.len(),
            crate::text::num(span),
            crate::text::num(t0),
            crate::text::num(t1),
            crate::hw::tracker::MAX_OFFSET_S
        )));
    }
    use crate::csvio::{CableField, Column, GuiderField};
    let mut head = String::from("# measured run exported from a hardware session\n");
    if let Some(r) = resolution {
        head.push_str("# resolution:");
        for k in 1..=motors {
            let _ = write!(
                head,
                " {}={}",
                Column::Cable(k, CableField::Len),
                r.cable_len_m
            );
        }
        for k in 1..=motors {
            let _ = write!(
                head,
                " {}={}",
                Column::Cable(k, CableField::Tension),
                r.tension_n
            );
        }
        head.push('\n');
    }
    let cable = |f| (1..=motors).map(move |k| Column::Cable(k, f));
    let names: Vec<String> = std::iter::once(Column::Time)
        .chain(cable(CableField::Len))
        .chain(cable(CableField::Tension))
        .chain(guiders.iter().flat_map(|&g| {
            [GuiderField::X, GuiderField::Y, GuiderField::Z].map(|f| Column::Guider(g, f))
        }))
        .map(|c| c.to_string())
        .collect();
    // The comment lines first, then the rows through the `csv` writer.
    let mut w = crate::csvio::Text::new(&head);
    w.names(&names);
    let mut last_t = None;
    for (t, cells) in &table {
        let ts = secs(*t, origin);
        // Strictly increasing times (two stamps within a rounding of each
        // other are one sample).
        if last_t.is_some_and(|l| ts <= l) || cells.iter().all(Option::is_none) {
            continue;
        }
        last_t = Some(ts);
        w.values(std::iter::once(Some(ts)).chain(cells.iter().copied()));
    }
    let csv = w.finish();
    Ok(ExportedRun {
        scenario: sc,
        measured_csv: csv,
        telemetry_csv: crate::hw::telemetry::telemetry_csv(rows, origin),
        origin,
    })
}

impl ExportedRun {
    /// Writes `dir/scenario.toml`, `dir/measured.csv` and `dir/telemetry.csv`
    /// (creating `dir`).
    pub fn write(&self, dir: &Path) -> Result<(), ExportError> {
        let io = |path: PathBuf| move |err| ExportError::Io { path, err };
        std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
        let scenario = self
            .scenario
            .to_toml()
            .map_err(|e| ExportError::Model(format!("cannot write it as TOML: {e}")))?;
        for (name, text) in [
            ("scenario.toml", scenario),
            ("measured.csv", self.measured_csv.clone()),
            ("telemetry.csv", self.telemetry_csv.clone()),
        ] {
            // Each file through a temporary file renamed into place: a
            // failed export leaves no half-written file.
            let path = dir.join(name);
            crate::files::write_atomic(&path, &[], |w| w.write_all(text.as_bytes())).map_err(
                |e| match e {
                    crate::files::OutputError::Io { err, .. } => io(path.clone())(err),
                    other => io(path.clone())(std::io::Error::other(other.to_string())),
                },
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn act(t: f64, f: f64) -> Actuation {
        Actuation {
            t,
            forces: vec![f, 0.0, 0.0],
        }
    }

    /// A schedule one step apart or more is kept as it was; one with
    /// entries closer than a step is moved onto the step times (the first
    /// at or after each entry, at most `end`), the last entry of a step
    /// kept, and it then passes the scenario's check of at least one step
    /// between entries (reference: hand-worked times, dt = 0.01 s).
    #[test]
    fn on_step_grid_keeps_a_valid_schedule_and_grids_a_dense_one() {
        let ok = vec![act(0.0, 1.0), act(0.01, 2.0), act(0.5, 3.0)];
        assert_eq!(on_step_grid(ok.clone(), 0.01, 1.0), ok);
        let dense = vec![
            act(0.0, 1.0),
            act(0.004, 2.0),
            act(0.0099, 3.0),
            act(0.0201, 4.0),
            act(0.995, 5.0),
        ];
        let g = on_step_grid(dense, 0.01, 0.995);
        let times: Vec<f64> = g.iter().map(|a| a.t).collect();
        let forces: Vec<f64> = g.iter().map(|a| a.forces[0]).collect();
        assert_eq!(forces, [1.0, 3.0, 4.0, 5.0], "{times:?}");
        for (t, want) in times.iter().zip([0.0, 0.01, 0.03, 0.995]) {
            assert!((t - want).abs() < 1e-12, "{times:?}");
        }
        let mut sc = crate::sim::Scenario::empty("grid");
        sc.sim.integration.dt = 0.01;
        sc.sim.duration = 0.995;
        sc.actuation = g;
        let text = sc.to_toml().expect("toml");
        crate::sim::Scenario::from_toml(&text, "grid.toml").expect("a valid schedule");
    }

    /// A camera stream that cannot be created fails the plant's load,
    /// naming the stream's file; a plant file that is not there fails as
    /// the plant's own error.
    #[test]
    fn plant_load_errors_name_the_file() {
        let plant = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/loop/plant_soft.toml");
        let tracker = std::env::temp_dir()
            .join(format!("srcbot_no_such_dir_{}", std::process::id()))
            .join("camera.csv");
        let e = load_plant_with_tracker(&plant, &tracker).unwrap_err();
        assert!(
            matches!(&e, PlantLoadError::TrackerOut { path, err }
                if *path == tracker && err.kind() == std::io::ErrorKind::NotFound),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .starts_with(&format!("{}: ", tracker.display())),
            "{e}"
        );
        let missing = plant.with_file_name("no_such_plant.toml");
        let e = load_plant(&missing).unwrap_err();
        assert!(matches!(e, PlantLoadError::Plant(_)), "{e:?}");
        assert!(
            e.to_string().starts_with(&format!(
                "the emulated robot stopped: {}: cannot read the file: ",
                missing.display()
            )),
            "{e}"
        );
    }
}
