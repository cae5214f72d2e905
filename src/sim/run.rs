//! Running a scenario from start to end (on [`ScenarioRun`], the one run
//! loop), and the trajectory CSV format.

use super::model::{Model, Observation, SimError, State};
use super::params::InitialCondition;
use super::runner::ScenarioRun;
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

/// Number of fixed steps that cover `duration` at `dt` (saturating; see
/// [`checked_step_count`] for the bounded count every run uses).
pub fn step_count(duration: f64, dt: f64) -> u64 {
    (duration / dt - 1e-9).ceil().max(0.0) as u64
}

pub use super::params::MAX_STEPS;

/// A dt and a duration (or end time) that need more than [`MAX_STEPS`] steps.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "dt = {} s and {what} = {} s give {} steps: expected at most {} (a larger dt or a shorter {what})",
    crate::text::num(*dt),
    crate::text::num(*duration),
    crate::text::num(*steps),
    crate::text::num(MAX_STEPS as f64)
)]
pub struct StepCountError {
    /// The step, s.
    pub dt: f64,
    /// The time to cover, s.
    pub duration: f64,
    /// Which time it is, in words (`duration`, `time`).
    pub what: &'static str,
    /// Steps needed (as a float: it may exceed any integer type).
    pub steps: f64,
}

/// [`step_count`], rejecting counts above [`MAX_STEPS`] (and a dt or
/// duration that is not a positive finite number, which gives no count).
/// `what` names the time in the message (`duration`, `time`).
pub fn checked_step_count(
    duration: f64,
    dt: f64,
    what: &'static str,
) -> Result<u64, StepCountError> {
    let steps = duration / dt;
    if !(steps.is_finite() && steps >= 0.0 && dt > 0.0) || steps > MAX_STEPS as f64 {
        return Err(StepCountError {
            dt,
            duration,
            what,
            steps,
        });
    }
    Ok(step_count(duration, dt))
}

/// A finished run whose observations went to a callback ([`run_streaming`]).
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// The last observation (at the final state).
    pub last: Observation,
    /// The final state.
    pub final_state: State,
    /// Steps taken.
    pub steps: u64,
    /// Wall time of the stepping alone (observations excluded).
    pub step_wall: Duration,
    /// Wall time of the whole run.
    pub wall: Duration,
}

/// Run `scenario` on `model` (which may differ from `scenario.model()`, e.g.
/// another dt or formulation) for its duration, observing every
/// `sample_every` steps (≥ 1). Memory grows with the number of observations:
/// use [`run_streaming`] for long runs.
pub fn run(model: &Model, scenario: &Scenario, sample_every: u64) -> Result<RunResult, SimError> {
    run_with(model, scenario, sample_every, |_, _| {})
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
    let mut observations = Vec::new();
    let s = run_streaming(model, scenario, sample_every, |state, obs| {
        on_sample(state, obs);
        observations.push(obs.clone());
    })?;
    Ok(RunResult {
        observations,
        final_state: s.final_state,
        steps: s.steps,
        step_wall: s.step_wall,
        wall: s.wall,
    })
}

/// [`run_with`] without keeping the observations: each goes to
/// `on_sample(state, observation)` (at t = 0, every `sample_every` steps and
/// at the last step) and only the last is returned, so memory does not grow
/// with the run's length. The step count is checked first
/// ([`checked_step_count`]).
pub fn run_streaming(
    model: &Model,
    scenario: &Scenario,
    sample_every: u64,
    mut on_sample: impl FnMut(&State, &Observation),
) -> Result<RunSummary, SimError> {
    let start = Instant::now();
    let dt = model.integration().dt;
    let steps = checked_step_count(scenario.sim.duration, dt, "duration")
        .map_err(|e| SimError::Input(e.to_string()))?;
    let mut run = ScenarioRun::new(model, scenario)?;
    // The initial state was solved under the forces of the robot's past.
    let mut first = scenario.inputs_at(0.0);
    if run.runner.shapes_inputs() && scenario.sim.initial == InitialCondition::FirstInputs {
        first.motor_forces = run.runner.applied().to_vec();
    }
    let every = sample_every.max(1);
    let mut last = run.runner.observe(model, &first)?;
    on_sample(run.runner.state(), &last);
    let mut step_wall = Duration::ZERO;
    for k in 1..=steps {
        let t0 = Instant::now();
        let inputs = run.step()?;
        step_wall += t0.elapsed();
        if k % every == 0 || k == steps {
            // Shaped forces have memory: report those of the step just taken.
            let next = if run.runner.shapes_inputs() {
                inputs
            } else {
                run.scheduled()
            };
            last = run.runner.observe(model, &next)?;
            on_sample(run.runner.state(), &last);
        }
    }
    let state = run.runner.state().clone();
    Ok(RunSummary {
        last,
        final_state: state,
        steps,
        step_wall,
        wall: start.elapsed(),
    })
}

/// A trajectory CSV being written: the header of [`csv_header`] first, then
/// one row of [`csv_row`] per call.
pub struct CsvSink<W: Write> {
    w: crate::csvio::Writer<W>,
}

impl<W: Write> CsvSink<W> {
    /// Start the file for a robot of `n` guiders and `cables` cables (writes
    /// the header).
    pub fn new(w: W, n: usize, cables: usize) -> std::io::Result<Self> {
        let mut w = crate::csvio::Writer::new(w);
        w.names(&csv_header_cables(n, cables))?;
        Ok(Self { w })
    }

    /// One observation as a row.
    pub fn row(&mut self, o: &Observation) -> std::io::Result<()> {
        self.w.values(csv_row(o).into_iter().map(Some))
    }

    /// Flush and give back the underlying writer.
    pub fn into_inner(self) -> std::io::Result<W> {
        self.w.into_inner()
    }
}

/// The CSV header for n guiders: `t`, per guider `g<i>_x,y,z` (m, world),
/// `g<i>_theta`, `g<i>_phi`, `g<i>_psi` (rad), `g<i>_len` (m, arc length),
/// then `cable<k>_len` (m), `cable<k>_tension` (N, top span), `energy` (J).
pub fn csv_header(n: usize) -> Vec<String> {
    csv_header_cables(n, 3)
}

/// [`csv_header`] for a robot with `cables` cables (`cable<k>` for k = 1..cables).
pub fn csv_header_cables(n: usize, cables: usize) -> Vec<String> {
    use crate::csvio::{CableField, Column, GuiderField};
    let guiders = (1..=n).flat_map(|i| GuiderField::ALL.map(|f| Column::Guider(i, f)));
    let cable = |f| (1..=cables).map(move |k| Column::Cable(k, f));
    std::iter::once(Column::Time)
        .chain(guiders)
        .chain(cable(CableField::Len))
        .chain(cable(CableField::Tension))
        .chain([Column::Energy])
        .map(|c| c.to_string())
        .collect()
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
    r.extend(&o.cable_length);
    r.extend(&o.cable_tension_top);
    r.push(o.energy.total());
    r
}

/// Every guider's pose as CSV: `guider` (0 = base plate), `x,y,z` (m,
/// world frame), `r11..r33` (the rotation from guider to world, row by row).
/// Shortest round-trip floats.
pub fn write_pose_csv(w: &mut impl Write, o: &Observation) -> std::io::Result<()> {
    let mut csv = crate::csvio::Writer::new(w);
    csv.names(&[
        "guider", "x", "y", "z", "r11", "r12", "r13", "r21", "r22", "r23", "r31", "r32", "r33",
    ])?;
    let base = [
        0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ];
    csv.values(base.map(Some))?;
    for (i, p) in o.world_from_guider.iter().enumerate() {
        let (t, r) = (p.translation, p.rotation);
        let mut row = vec![(i + 1) as f64, t.x, t.y, t.z];
        for a in 0..3 {
            for b in 0..3 {
                row.push(r[(a, b)]);
            }
        }
        csv.values(row.into_iter().map(Some))?;
    }
    csv.into_inner().map(|_| ())
}

/// Write observations as CSV. Floats use Rust's shortest round-trip format,
/// so reading the file back gives the same f64 values bit for bit.
pub fn write_csv(w: &mut impl Write, n: usize, obs: &[Observation]) -> std::io::Result<()> {
    let cables = obs.first().map_or(3, |o| o.cable_length.len());
    let mut sink = CsvSink::new(w, n, cables)?;
    for o in obs {
        sink.row(o)?;
    }
    sink.into_inner().map(|_| ())
}
