//! The one run loop: the mutable side of a run, and the rule that puts
//! sample times onto steps.
//!
//! - [`Runner`] holds what a run changes as it goes (MuJoCo's `mjData` to the
//!   [`Model`]'s `mjModel`): the [`State`], the scratch [`Workspace`], the
//!   memory of the input-side effects ([`InputShaper`]: delay, lag, play,
//!   slack) and the motor forces the last step applied. Its [`Runner::step`]
//!   is the only place where commanded forces are shaped and clamped before
//!   [`step`] integrates them, so every caller (a scenario run, the
//!   discrepancy prediction, the app's driver, the emulated plant) sees the
//!   same forces.
//! - [`Sampler`] samples a run at given times (s, increasing): each sample is
//!   interpolated linearly between the two steps around it, with the forces
//!   of the step it falls in. A sample within [`ON_STEP`] of a step's end
//!   belongs to the next step (it lies on that step's start). The prediction
//!   of `srcbot discrepancy` and the app's comparison with a measured run
//!   both use it, so they agree on every sample.

use super::effects::{Effects, InputShaper};
use super::model::{Inputs, Model, Observation, SimError, State, Workspace};
use super::params::InitialCondition;
use super::scenario::Scenario;
use super::step::step;

/// How close to a step's end (s) a sample time counts as that instant: far
/// below any step, far above the rounding of a sum of steps.
pub const ON_STEP: f64 = 1e-9;

/// The mutable side of a run of a [`Model`]: state, scratch memory, the
/// input-side effects' memory and the forces the last step applied.
/// A clone steps on bit for bit as the original would.
#[derive(Clone)]
pub struct Runner {
    state: State,
    ws: Workspace,
    shaper: InputShaper,
    /// Motor forces the last step applied, N (after shaping, each ≥ 0).
    applied: Vec<f64>,
}

impl Runner {
    /// A run of `model` from the initial condition `initial`, whose first
    /// command is `first` (the inputs at t = 0). The input-side effects start
    /// from the robot's past: the first command's forces when the run starts
    /// in equilibrium under them, none otherwise; the initial state is solved
    /// under the forces that past gives.
    pub fn new(
        model: &Model,
        initial: InitialCondition,
        first: &Inputs,
    ) -> Result<Runner, SimError> {
        let past = match initial {
            InitialCondition::FirstInputs => first.motor_forces.clone(),
            InitialCondition::Gravity | InitialCondition::Straight => {
                vec![0.0; model.cable_count()]
            }
        };
        let shaper = InputShaper::new(model.effects(), past);
        let mut shaped = first.clone();
        if shaper.is_active() && initial == InitialCondition::FirstInputs {
            shaped.motor_forces = shaper.past_output();
        }
        let state = model.initial_state(initial, &shaped)?;
        Ok(Runner {
            applied: shaper.past_output(),
            state,
            ws: model.workspace(),
            shaper,
        })
    }

    /// [`Runner::new`] at `scenario`'s initial condition and first inputs.
    pub fn for_scenario(model: &Model, scenario: &Scenario) -> Result<Runner, SimError> {
        Self::new(model, scenario.sim.initial, &scenario.inputs_at(0.0))
    }

    /// A run of `model` from `state` whose motor forces reach the dynamics as
    /// given, only clamped at 0 (cables only pull): for a caller that
    /// shapes them itself, as the emulated plant's drives do.
    pub fn from_state(model: &Model, state: State) -> Runner {
        let shaper = InputShaper::new(&Effects::default(), vec![0.0; model.cable_count()]);
        Runner {
            applied: shaper.past_output(),
            state,
            ws: model.workspace(),
            shaper,
        }
    }

    /// The state now.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the state (a reset of the robot; the input-side effects keep
    /// their memory).
    pub fn set_state(&mut self, state: State) {
        self.state = state;
    }

    /// Takes a new model's scratch memory (after a parameter change).
    pub fn rebind(&mut self, model: &Model) {
        self.ws = model.workspace();
    }

    /// Whether the input-side effects change the commanded forces.
    pub fn shapes_inputs(&self) -> bool {
        self.shaper.is_active()
    }

    /// The motor forces the last step applied, N, one per cable (after the
    /// input-side effects, each ≥ 0); before the first step, those of the
    /// robot's past.
    pub fn applied(&self) -> &[f64] {
        &self.applied
    }

    /// One step of `model` under `inputs`: the input-side effects act on the
    /// commanded motor forces first. Returns the inputs as the dynamics saw
    /// them.
    pub fn step(&mut self, model: &Model, mut inputs: Inputs) -> Result<Inputs, SimError> {
        let dt = model.integration().dt;
        inputs.motor_forces =
            self.shaper
                .apply(self.state.t, dt, std::mem::take(&mut inputs.motor_forces));
        self.applied.clear();
        self.applied
            .extend(inputs.motor_forces.iter().map(|f| f.max(0.0)));
        step(model, &mut self.state, &inputs, &mut self.ws)?;
        Ok(inputs)
    }

    /// What `model` shows of the state now under `inputs`.
    pub fn observe(&mut self, model: &Model, inputs: &Inputs) -> Result<Observation, SimError> {
        model.observe(&self.state, inputs, &mut self.ws)
    }

    /// The state and the scratch memory, for a caller that evaluates the
    /// model at the state now.
    pub fn parts(&mut self) -> (&State, &mut Workspace) {
        (&self.state, &mut self.ws)
    }
}

/// A run that a [`Sampler`] can step and read: a scenario's run
/// ([`ScenarioRun`]) or the app's driver.
pub trait Stepper {
    /// What a step or a reading can fail with.
    type Error: From<SimError>;
    /// The model the next step integrates.
    fn model(&self) -> &Model;
    /// The runner.
    fn runner(&self) -> &Runner;
    /// Takes the next step.
    fn advance(&mut self) -> Result<(), Self::Error>;
}

/// A value sampled from a run that can be interpolated between two steps.
pub trait Interpolate: Clone {
    /// `self + s (other − self)`, s in [0, 1], component by component.
    fn lerp(&self, other: &Self, s: f64) -> Self;
}

/// Samples a run at given times (s, on the run's clock, increasing), each
/// interpolated between the steps around it.
///
/// The rule: a step from t0 to t1 covers the sample times τ with
/// t0 − [`ON_STEP`] ≤ τ < t1 − [`ON_STEP`]; a sample there is `snap` at t0
/// and t1 mixed linearly at s = (τ − t0)/(t1 − t0) (clamped to [0, 1]), and
/// it sees the forces that step applied. A sample more than `ON_STEP` before
/// the run's present (before the first step it takes here) reads the present
/// and the forces of the last step taken (the robot's past before any).
#[derive(Clone, Debug)]
pub struct Sampler<S> {
    next: usize,
    /// The snapshot at the start of the coming step, with that step's index.
    prev: Option<(u64, S)>,
}

impl<S> Default for Sampler<S> {
    fn default() -> Self {
        Self {
            next: 0,
            prev: None,
        }
    }
}

impl<S: Interpolate> Sampler<S> {
    /// A sampler that has emitted nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// How many samples were emitted (the index of the next one).
    pub fn emitted(&self) -> usize {
        self.next
    }

    /// Takes one step of `run`, calling `emit(k, value, forces)` for each
    /// sample `k` of `times` that the rule puts at or before it. `snap` reads
    /// the run at its present state; it is called only when a sample needs
    /// it.
    pub fn advance<R: Stepper>(
        &mut self,
        run: &mut R,
        times: &[f64],
        mut snap: impl FnMut(&mut R) -> Result<S, R::Error>,
        mut emit: impl FnMut(usize, &S, &[f64]),
    ) -> Result<(), R::Error> {
        let n = times.len();
        let t0 = run.runner().state().t;
        if self.next < n && times[self.next] < t0 - ON_STEP {
            let now = snap(run)?;
            while self.next < n && times[self.next] < t0 - ON_STEP {
                emit(self.next, &now, run.runner().applied());
                self.next += 1;
            }
        }
        let dt = run.model().integration().dt;
        let needed = self.next < n && times[self.next] < t0 + dt - ON_STEP;
        let k0 = run.runner().state().step;
        if needed && !matches!(&self.prev, Some((k, _)) if *k == k0) {
            self.prev = Some((k0, snap(run)?));
        }
        run.advance()?;
        if needed {
            let next = snap(run)?;
            let t1 = run.runner().state().t;
            let prev = self.prev.take().map_or_else(|| next.clone(), |p| p.1);
            while self.next < n && times[self.next] < t1 - ON_STEP {
                let s = ((times[self.next] - t0) / (t1 - t0)).clamp(0.0, 1.0);
                emit(self.next, &prev.lerp(&next, s), run.runner().applied());
                self.next += 1;
            }
            self.prev = Some((run.runner().state().step, next));
        }
        Ok(())
    }
}

/// A scenario's run: its model, its schedule (`Scenario::inputs_at`) and a
/// [`Runner`].
pub struct ScenarioRun<'a> {
    /// The model stepped (it may differ from `scenario.model()`: another dt,
    /// formulation or set of effects).
    pub model: &'a Model,
    /// Where the inputs come from.
    pub scenario: &'a Scenario,
    /// The run's state.
    pub runner: Runner,
}

impl<'a> ScenarioRun<'a> {
    /// `scenario`'s inputs on `model`, from the scenario's initial condition.
    pub fn new(model: &'a Model, scenario: &'a Scenario) -> Result<Self, SimError> {
        Ok(Self {
            model,
            scenario,
            runner: Runner::for_scenario(model, scenario)?,
        })
    }

    /// The inputs the schedule gives at the state now, unshaped.
    pub fn scheduled(&self) -> Inputs {
        self.scenario.inputs_at(self.runner.state().t)
    }

    /// Takes one step under the schedule; returns the inputs the dynamics saw.
    pub fn step(&mut self) -> Result<Inputs, SimError> {
        let inputs = self.scheduled();
        self.runner.step(self.model, inputs)
    }
}

impl Stepper for ScenarioRun<'_> {
    type Error = SimError;
    fn model(&self) -> &Model {
        self.model
    }
    fn runner(&self) -> &Runner {
        &self.runner
    }
    fn advance(&mut self) -> Result<(), SimError> {
        self.step().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The time of the run, as a sampled value: its interpolation is exact.
    #[derive(Clone, Debug, PartialEq)]
    struct Clock(f64);
    impl Interpolate for Clock {
        fn lerp(&self, o: &Self, s: f64) -> Self {
            Clock(self.0 + s * (o.0 - self.0))
        }
    }

    /// A run whose command at step k pulls cable 1 with k N, so the forces
    /// a sample sees name the step the rule put it in.
    struct Counting<'a> {
        run: ScenarioRun<'a>,
    }
    impl Stepper for Counting<'_> {
        type Error = SimError;
        fn model(&self) -> &Model {
            self.run.model
        }
        fn runner(&self) -> &Runner {
            &self.run.runner
        }
        fn advance(&mut self) -> Result<(), SimError> {
            let mut inputs = self.run.scheduled();
            inputs.motor_forces = vec![self.run.runner.state().step as f64, 0.0, 0.0];
            self.run.runner.step(self.run.model, inputs).map(|_| ())
        }
    }

    #[test]
    fn a_sample_on_a_step_end_belongs_to_the_next_step() {
        // Reference: the rule of `Sampler` (t0 - ON_STEP <= tau < t1 -
        // ON_STEP), and interpolating the clock, which gives the sample's
        // own time exactly at mid-step (a dyadic fraction) and on step ends.
        let sc = crate::sim::scenario::builtin("default").unwrap();
        let model = sc.model().unwrap();
        let dt = model.integration().dt;
        let times = [0.0, 0.5 * dt, dt, 3.0 * dt - 1e-12, 3.5 * dt];
        let mut run = Counting {
            run: ScenarioRun::new(&model, &sc).unwrap(),
        };
        let mut sampler = Sampler::new();
        let mut out = Vec::new();
        for _ in 0..6 {
            sampler
                .advance(
                    &mut run,
                    &times,
                    |r| Ok(Clock(r.run.runner.state().t)),
                    |k, c, f| out.push((k, c.0, f[0])),
                )
                .unwrap();
        }
        let steps: Vec<f64> = out.iter().map(|o| o.2).collect();
        assert_eq!(steps, vec![0.0, 0.0, 1.0, 3.0, 3.0]);
        assert_eq!(
            out.iter().map(|o| o.0).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        for (k, t, _) in &out {
            assert!(
                (t - times[*k]).abs() < 1e-11,
                "sample {k}: {t} vs {}",
                times[*k]
            );
        }
        assert_eq!(sampler.emitted(), times.len());
    }

    #[test]
    fn runner_forces_are_the_shaped_command_clamped_at_zero() {
        // Reference: with every effect off the shaper is the identity, so
        // the applied forces are max(command, 0).
        let sc = crate::sim::scenario::builtin("default").unwrap();
        let model = sc.model().unwrap();
        let mut r = Runner::for_scenario(&model, &sc).unwrap();
        let mut inputs = sc.inputs_at(0.0);
        inputs.motor_forces = vec![2.0, -1.0, 0.5];
        r.step(&model, inputs).unwrap();
        assert_eq!(r.applied(), &[2.0, 0.0, 0.5]);
    }
}
