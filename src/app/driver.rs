//! The deterministic core of the app's simulation: a [`Driver`] owns the
//! model and state, applies [`Command`]s at step boundaries, logs every one of
//! them with the step index it took effect at, and can replay such a log bit
//! for bit. It knows nothing of threads, clocks or the UI: the sim thread
//! ([`super::sim_thread`]) wraps it with pacing, the tests drive it directly.

use serde::{Deserialize, Serialize};

use crate::sim::runner::{Runner, Stepper};
use crate::sim::{
    ExternalForce, Inputs, Model, Observation, RobotParams, Scenario, SimError, State,
};

/// Default stiffness of the mouse-drag spring, N/m.
pub const DRAG_STIFFNESS: f64 = 40.0;
/// Default cap on the mouse-drag force, N.
pub const DRAG_MAX_FORCE: f64 = 5.0;

/// A spring that pulls one guider toward a fixed point in the world: the
/// force law of a mouse drag (live or pinned).
///
/// `F = k (anchor − p)` with `p` the guider's centre, clamped to
/// `|F| ≤ max_force`. It is evaluated from the state at the start of each
/// step and held over the step, like every other input.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spring {
    /// Guider, 1 = bottom .. n = top.
    pub guider: usize,
    /// The point the guider is pulled toward, m, world frame.
    pub anchor_in_world: [f64; 3],
    /// Spring stiffness k, N/m.
    pub stiffness: f64,
    /// Largest force magnitude, N.
    pub max_force: f64,
}

impl Spring {
    /// The force on the guider at `p` (m, world), N, world frame.
    pub fn force_at(&self, p: [f64; 3]) -> [f64; 3] {
        let mut f = [0.0; 3];
        for k in 0..3 {
            f[k] = self.stiffness * (self.anchor_in_world[k] - p[k]);
        }
        let mag = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        if mag > self.max_force && mag > 0.0 {
            let s = self.max_force / mag;
            for v in &mut f {
                *v *= s;
            }
        }
        f
    }
}

/// A repeatable external load from the force editor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Load {
    /// Guider, 1 = bottom .. n = top.
    pub guider: usize,
    /// Force, N, world frame.
    pub force: [f64; 3],
    /// Whether it acts.
    pub enabled: bool,
}

/// Everything that changes the simulated trajectory. Commands are applied at
/// step boundaries and recorded with the step index they took effect at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Command {
    /// Motor forces, N, one per cable in the robot's cable order (cables
    /// only pull: negative values act as 0; cables left out are slack).
    Forces { forces: Vec<f64> },
    /// Lock (rigid) or unlock (continuum).
    Lock { locked: bool },
    /// Replace the external-force editor's loads.
    Loads { loads: Vec<Load> },
    /// The live mouse-drag spring (None: released).
    Drag { spring: Option<Spring> },
    /// Replace the pinned drag springs.
    Pins { springs: Vec<Spring> },
    /// New robot parameters. Applied live when the coordinate layout is the
    /// same (same number of guiders); otherwise the state is reset.
    Params { robot: Box<RobotParams> },
    /// Back to the initial equilibrium of the current parameters; inputs keep
    /// their values.
    Reset,
}

impl Command {
    /// The command's `kind` in a session file.
    pub fn kind(&self) -> &'static str {
        match self {
            Command::Forces { .. } => "forces",
            Command::Lock { .. } => "lock",
            Command::Loads { .. } => "loads",
            Command::Drag { .. } => "drag",
            Command::Pins { .. } => "pins",
            Command::Params { .. } => "params",
            Command::Reset => "reset",
        }
    }
}

/// Checks a command against a robot of `n` guiders; on error the session
/// key at fault and what was expected. `strict` (sessions, scripts) also
/// refuses negative motor forces, which the live controls treat as 0.
pub fn check_command(c: &Command, n: usize, strict: bool) -> Result<(), (&'static str, String)> {
    let guider = |g: usize| {
        if g >= 1 && g <= n {
            Ok(())
        } else {
            Err((
                "guider",
                format!("guider {g} does not exist: expected 1 (bottom) to {n} (top)"),
            ))
        }
    };
    let finite = |key: &'static str, v: &[f64], what: &str| match v.iter().find(|x| !x.is_finite())
    {
        Some(x) => Err((
            key,
            format!("{what} {}: expected a finite number", crate::text::num(*x)),
        )),
        None => Ok(()),
    };
    let spring = |s: &Spring| {
        guider(s.guider)?;
        finite("anchor_in_world", &s.anchor_in_world, "anchor (m)")?;
        for (key, v) in [("stiffness", s.stiffness), ("max_force", s.max_force)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((
                    key,
                    format!(
                        "{key} = {}: expected a finite number ≥ 0",
                        crate::text::num(v)
                    ),
                ));
            }
        }
        Ok(())
    };
    match c {
        Command::Forces { forces } => {
            finite("forces", forces, "motor force (N)")?;
            if strict && let Some(f) = forces.iter().find(|f| **f < 0.0) {
                return Err((
                    "forces",
                    format!(
                        "motor force {} N: expected forces ≥ 0 N (cables only pull)",
                        crate::text::num(*f)
                    ),
                ));
            }
            Ok(())
        }
        Command::Lock { .. } | Command::Reset => Ok(()),
        Command::Loads { loads } => {
            for l in loads {
                guider(l.guider)?;
                finite("force", &l.force, "load (N)")?;
            }
            Ok(())
        }
        Command::Drag { spring: s } => s.as_ref().map_or(Ok(()), spring),
        Command::Pins { springs } => springs.iter().try_for_each(spring),
        Command::Params { robot } => {
            crate::sim::model::validate_robot(robot).map_err(|e| ("robot", e.to_string()))
        }
    }
}

/// A command and the step index at which it took effect.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Steps taken before it was applied.
    pub step: u64,
    /// The sim time it was applied at, s (informative; `step` is exact).
    pub t: f64,
    /// What was commanded.
    #[serde(flatten)]
    pub command: Command,
}

/// A recorded session: the scenario it started from and every command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Session {
    /// File format version.
    pub version: u32,
    /// The starting point: robot, model, sim settings (its actuation, load
    /// and lock schedules are already expanded into `events`).
    pub scenario: Scenario,
    /// Steps the session ran for.
    pub end_step: u64,
    /// The commands, in order.
    #[serde(default)]
    pub events: Vec<Event>,
}

/// Errors of the driver and of session files.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("invalid parameters: {0}")]
    Params(String),
    #[error("guider {guider} does not exist (the robot has {n} guiders, numbered 1..={n})")]
    Guider { guider: usize, n: usize },
    #[error("{0}")]
    Session(String),
}

/// The session file format version written by this build.
pub const SESSION_VERSION: u32 = 1;

impl Session {
    /// The scenario's own schedules (actuation, external loads, locks) as
    /// commands at the steps where `srcbot simulate` would apply them.
    pub fn from_scenario(scenario: &Scenario) -> Result<Session, DriverError> {
        let model = scenario
            .model()
            .map_err(|e| DriverError::Params(e.to_string()))?;
        let dt = model.integration().dt;
        let end_step = crate::sim::run::step_count(scenario.sim.duration, dt);
        let mut base = scenario.clone();
        base.actuation.clear();
        base.external.clear();
        base.lock.clear();
        let mut events = Vec::new();
        let mut last = Inputs::default();
        let mut first = true;
        // Inputs are held over each step; `simulate` evaluates them at the
        // step's start time. They change only at the schedule's event times
        // (within inputs_at's 1e-9 s tolerance), so only the steps next to
        // those are compared with the step before: the cost is linear in the
        // number of events, not of steps.
        let mut candidates = vec![0u64];
        for te in scenario.event_times() {
            let lo = ((te - 2e-9) / dt).floor().max(1.0);
            let hi = ((te + 2e-9) / dt).ceil() + 1.0;
            if lo >= end_step as f64 {
                continue;
            }
            let hi = hi.min(end_step as f64 - 1.0);
            let mut k = lo as u64;
            while k as f64 <= hi {
                candidates.push(k);
                k += 1;
            }
        }
        candidates.sort_unstable();
        candidates.dedup();
        candidates.retain(|&k| k < end_step);
        for k in candidates {
            if k > 0 {
                last = scenario.inputs_at((k - 1) as f64 * dt);
            }
            let t = k as f64 * dt;
            let inputs = scenario.inputs_at(t);
            if first || inputs.motor_forces != last.motor_forces {
                events.push(Event {
                    step: k,
                    t,
                    command: Command::Forces {
                        forces: inputs.motor_forces.clone(),
                    },
                });
            }
            if first || inputs.lock != last.lock {
                events.push(Event {
                    step: k,
                    t,
                    command: Command::Lock {
                        locked: inputs.lock,
                    },
                });
            }
            if first || inputs.external != last.external {
                let loads = inputs
                    .external
                    .iter()
                    .map(|e| Load {
                        guider: e.guider,
                        force: e.force,
                        enabled: true,
                    })
                    .collect();
                events.push(Event {
                    step: k,
                    t,
                    command: Command::Loads { loads },
                });
            }
            first = false;
            last = inputs;
        }
        Ok(Session {
            version: SESSION_VERSION,
            scenario: base,
            end_step,
            events,
        })
    }

    /// Reads a session file (TOML).
    pub fn load(path: &std::path::Path) -> Result<Session, DriverError> {
        let text = crate::files::read_input(path)
            .map_err(|e| DriverError::Session(format!("{}: {e}", path.display())))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Parses a session from TOML text; `file` names it in errors. The
    /// embedded scenario is validated as a scenario file is, and every event
    /// as the command line would check it: finite forces ≥ 0, guiders that
    /// exist, valid robot parameters, no unknown keys.
    pub fn from_toml(text: &str, file: &str) -> Result<Session, DriverError> {
        let text = &*crate::text::source_text(text);
        let s: Session = toml::from_str(text).map_err(|e| {
            let (line, col) = e
                .span()
                .map(|sp| line_col(text, sp.start))
                .unwrap_or((0, 0));
            DriverError::Session(format!(
                "{file}:{line}:{col}: {}",
                crate::text::plain_words(e.message().trim_end())
            ))
        })?;
        if s.version != SESSION_VERSION {
            return Err(DriverError::Session(format!(
                "{file}: session version {} is not supported (expected {SESSION_VERSION})",
                s.version
            )));
        }
        if s.end_step > crate::sim::params::MAX_STEPS {
            let line = crate::files::key_line(text, "", 0, "end_step");
            return Err(DriverError::Session(format!(
                "{file}{}: end_step = {}: expected at most {} steps",
                crate::files::location(line, None),
                s.end_step,
                crate::sim::params::MAX_STEPS
            )));
        }
        for (i, ev) in s.events.iter().enumerate() {
            let at = |key: &str, msg: String| {
                let line = crate::files::key_line(text, "events", i, key);
                DriverError::Session(format!(
                    "{file}{}: event {} ({} at step {}): {msg}",
                    crate::files::location(line, None),
                    i + 1,
                    ev.command.kind(),
                    ev.step
                ))
            };
            if ev.step > s.end_step {
                return Err(at(
                    "step",
                    format!(
                        "step {} is after the session's end_step = {}: expected 0..={}",
                        ev.step, s.end_step, s.end_step
                    ),
                ));
            }
            if !(ev.t.is_finite() && ev.t >= 0.0) {
                return Err(at(
                    "t",
                    format!(
                        "t = {}: expected a sim time ≥ 0 in s",
                        crate::text::num(ev.t)
                    ),
                ));
            }
        }
        if let Some(i) = s.events.windows(2).position(|w| w[1].step < w[0].step) {
            let line = crate::files::key_line(text, "events", i + 1, "step");
            return Err(DriverError::Session(format!(
                "{file}{}: event {}: step {} is before the previous event's {}: expected events in step order",
                crate::files::location(line, None),
                i + 2,
                s.events[i + 1].step,
                s.events[i].step
            )));
        }
        let bad = |e: crate::sim::ScenarioError| DriverError::Session(e.to_string());
        crate::sim::scenario::shape_error(text, file, &s, &["events"]).map_err(bad)?;
        s.scenario.check_in(text, file, "scenario").map_err(bad)?;
        if let Err(e) = s.scenario.model() {
            return Err(DriverError::Session(format!("{file}: [scenario]: {e}")));
        }
        let mut n = s.scenario.robot.guiders;
        let mut cables = s.scenario.robot.cable_count();
        for (i, ev) in s.events.iter().enumerate() {
            let at = |key: &str, msg: String| {
                let line = crate::files::key_line(text, "events", i, key);
                DriverError::Session(format!(
                    "{file}{}: event {} ({} at step {}): {msg}",
                    crate::files::location(line, None),
                    i + 1,
                    ev.command.kind(),
                    ev.step
                ))
            };
            if let Command::Forces { forces } = &ev.command
                && forces.len() > cables
            {
                return Err(at(
                    "forces",
                    format!(
                        "{} forces for a robot of {cables} cables: expected at most {cables}, in cable order",
                        forces.len()
                    ),
                ));
            }
            if let Err((key, msg)) = check_command(&ev.command, n, true) {
                let line = crate::files::key_line(text, "events", i, key);
                return Err(DriverError::Session(format!(
                    "{file}{}: event {} ({} at step {}): {msg}",
                    crate::files::location(line, None),
                    i + 1,
                    ev.command.kind(),
                    ev.step
                )));
            }
            if let Command::Params { robot } = &ev.command {
                n = robot.guiders;
                cables = robot.cable_count();
            }
        }
        Ok(s)
    }

    /// The session as TOML text (floats round-trip exactly), or why TOML
    /// cannot hold it.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

use crate::files::line_col;

/// The commanded inputs, as the controls set them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Controls {
    /// Motor forces, N, in cable order.
    pub forces: Vec<f64>,
    /// Lock commanded.
    pub lock: bool,
    /// Editor loads.
    pub loads: Vec<Load>,
    /// Live drag.
    pub drag: Option<Spring>,
    /// Pinned drags.
    pub pins: Vec<Spring>,
}

/// Owns a model and its state; applies commands and steps. A clone is an
/// independent copy that steps on bit for bit as the original would.
#[derive(Clone)]
pub struct Driver {
    /// The scenario the run started from (what a session replays from).
    start: Scenario,
    /// The current robot, model and sim settings (parameter edits change it).
    base: Scenario,
    /// Shared with every [`crate::app::sim_thread::Published`] snapshot, so
    /// publishing a frame does not copy the model.
    model: std::sync::Arc<Model>,
    /// The run's state, scratch memory and input-side effects (the model's
    /// delay, lag, play and slack on the motor forces).
    runner: Runner,
    controls: Controls,
    log: Vec<Event>,
    /// Scheduled events still to apply (a replay or a preset), in order.
    pending: std::collections::VecDeque<Event>,
    /// Guider positions at the current state, cached for the springs.
    positions: Option<Vec<[f64; 3]>>,
}

impl Driver {
    /// Starts from `scenario`'s robot, model and sim settings at its initial
    /// condition (by default the equilibrium under gravity alone). The
    /// scenario's schedules are ignored here: see [`Driver::from_session`].
    pub fn new(scenario: &Scenario) -> Result<Driver, DriverError> {
        let model = scenario
            .model()
            .map_err(|e| DriverError::Params(e.to_string()))?;
        let runner = Runner::for_scenario(&model, scenario)?;
        Ok(Driver {
            start: scenario.clone(),
            base: scenario.clone(),
            model: std::sync::Arc::new(model),
            runner,
            controls: Controls::default(),
            log: Vec::new(),
            pending: Default::default(),
            positions: None,
        })
    }

    /// A driver that will replay `session` as it steps.
    pub fn from_session(session: &Session) -> Result<Driver, DriverError> {
        let mut d = Driver::new(&session.scenario)?;
        d.pending = session.events.iter().cloned().collect();
        Ok(d)
    }

    /// A driver that plays a scenario's schedules (a preset).
    pub fn from_scenario(scenario: &Scenario) -> Result<Driver, DriverError> {
        Self::from_session(&Session::from_scenario(scenario)?)
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The model, shared (a reference count, not a copy).
    pub fn shared_model(&self) -> std::sync::Arc<Model> {
        self.model.clone()
    }
    pub fn state(&self) -> &State {
        self.runner.state()
    }
    pub fn controls(&self) -> &Controls {
        &self.controls
    }
    /// Every command applied so far, with its step.
    pub fn log(&self) -> &[Event] {
        &self.log
    }
    /// The motor forces the last step applied (after the input-side
    /// effects, clamped at 0), N; before the first step, those of the
    /// robot's past (0 when it starts under gravity alone).
    pub fn applied_forces(&self) -> &[f64] {
        self.runner.applied()
    }
    /// Scheduled events not applied yet.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
    /// The scenario this driver started from.
    pub fn base(&self) -> &Scenario {
        &self.base
    }

    /// The session recorded so far (replaying it reproduces this run).
    pub fn session(&self) -> Session {
        let mut scenario = self.start.clone();
        scenario.actuation.clear();
        scenario.external.clear();
        scenario.lock.clear();
        Session {
            version: SESSION_VERSION,
            scenario,
            end_step: self.state().step,
            events: self.log.clone(),
        }
    }

    /// The whole plan of this run: the commands applied so far and the
    /// scheduled ones still to come, as a session; replaying it to any step
    /// gives the state this run has (or will have) there.
    pub fn plan(&self) -> Session {
        let mut s = self.session();
        s.events.extend(self.pending.iter().cloned());
        s.end_step = s
            .events
            .last()
            .map_or(s.end_step, |e| e.step.max(s.end_step));
        s
    }

    /// Applies `command` now (at the current step boundary) and logs it.
    pub fn apply(&mut self, command: Command) -> Result<(), DriverError> {
        let n = self.model.guiders();
        let check = |g: usize| {
            if g >= 1 && g <= n {
                Ok(())
            } else {
                Err(DriverError::Guider { guider: g, n })
            }
        };
        // Guider numbers first (their own error), then finite values.
        let guiders: Vec<usize> = match &command {
            Command::Loads { loads } => loads.iter().map(|l| l.guider).collect(),
            Command::Drag { spring } => spring.iter().map(|s| s.guider).collect(),
            Command::Pins { springs } => springs.iter().map(|s| s.guider).collect(),
            _ => Vec::new(),
        };
        guiders.into_iter().try_for_each(check)?;
        if !matches!(command, Command::Params { .. })
            && let Err((_, msg)) = check_command(&command, n, false)
        {
            return Err(DriverError::Params(msg));
        }
        match &command {
            Command::Forces { forces } => {
                self.controls.forces = forces.clone();
            }
            Command::Lock { locked } => self.controls.lock = *locked,
            Command::Loads { loads } => {
                for l in loads {
                    check(l.guider)?;
                }
                self.controls.loads = loads.clone();
            }
            Command::Drag { spring } => {
                if let Some(s) = spring {
                    check(s.guider)?;
                }
                self.controls.drag = *spring;
            }
            Command::Pins { springs } => {
                for s in springs {
                    check(s.guider)?;
                }
                self.controls.pins = springs.clone();
            }
            Command::Params { robot } => {
                let mut sc = self.base.clone();
                sc.robot = (**robot).clone();
                let model = sc.model().map_err(|e| DriverError::Params(e.to_string()))?;
                let same_layout = model.nq() == self.model.nq();
                self.model = std::sync::Arc::new(model);
                self.base = sc;
                self.runner.rebind(&self.model);
                if !same_layout {
                    self.reset_state()?;
                    self.controls.loads.retain(|l| l.guider <= robot.guiders);
                    self.controls.pins.retain(|s| s.guider <= robot.guiders);
                    self.controls.drag = None;
                }
                self.positions = None;
            }
            Command::Reset => self.reset_state()?,
        }
        self.log.push(Event {
            step: self.state().step,
            t: self.state().t,
            command,
        });
        Ok(())
    }

    fn reset_state(&mut self) -> Result<(), DriverError> {
        let mut s = self
            .model
            .initial_state(self.base.sim.initial, &self.inputs_without_springs())?;
        // Keep the step counter and clock running: the log stays in order.
        s.t = self.state().t;
        s.step = self.state().step;
        self.runner.set_state(s);
        self.positions = None;
        Ok(())
    }

    fn inputs_without_springs(&self) -> Inputs {
        Inputs {
            motor_forces: self
                .controls
                .forces
                .iter()
                .copied()
                .take(self.model.cable_count())
                .collect(),
            external: self
                .controls
                .loads
                .iter()
                .filter(|l| l.enabled)
                .map(|l| ExternalForce {
                    guider: l.guider,
                    force: l.force,
                })
                .collect(),
            moments: Vec::new(),
            lock: self.controls.lock,
        }
    }

    /// The inputs the next step uses: controls plus the springs evaluated at
    /// the current guider positions.
    pub fn inputs(&mut self) -> Result<Inputs, DriverError> {
        let mut inputs = self.inputs_without_springs();
        let springs: Vec<Spring> = self
            .controls
            .drag
            .iter()
            .chain(self.controls.pins.iter())
            .copied()
            .collect();
        if !springs.is_empty() {
            let pos = self.positions()?;
            for s in springs {
                inputs.external.push(ExternalForce {
                    guider: s.guider,
                    force: s.force_at(pos[s.guider - 1]),
                });
            }
        }
        Ok(inputs)
    }

    /// Guider centres at the current state, m, world.
    pub fn positions(&mut self) -> Result<Vec<[f64; 3]>, DriverError> {
        if self.positions.is_none() {
            let o = self.runner.observe(&self.model, &Inputs::default())?;
            self.positions = Some(
                o.world_from_guider
                    .iter()
                    .map(|p| [p.translation.x, p.translation.y, p.translation.z])
                    .collect(),
            );
        }
        Ok(self.positions.clone().unwrap_or_default())
    }

    /// Applies the scheduled events due at the current step, then takes one
    /// step.
    pub fn step(&mut self) -> Result<(), DriverError> {
        while self
            .pending
            .front()
            .is_some_and(|e| e.step <= self.state().step)
        {
            if let Some(e) = self.pending.pop_front() {
                self.apply(e.command)?;
            }
        }
        let inputs = self.inputs()?;
        self.runner.step(&self.model, inputs)?;
        self.positions = None;
        Ok(())
    }

    /// Runs until `state.step == target` (no-op when already there).
    pub fn run_to(&mut self, target: u64) -> Result<(), DriverError> {
        while self.state().step < target {
            self.step()?;
        }
        Ok(())
    }

    /// What the UI shows of the current state.
    pub fn observe(&mut self) -> Result<(Observation, Inputs), DriverError> {
        let inputs = self.inputs()?;
        let o = self.runner.observe(&self.model, &inputs)?;
        Ok((o, inputs))
    }

    /// Drops the scheduled events (the user takes over a replay).
    pub fn cancel_schedule(&mut self) {
        self.pending.clear();
    }

    /// Restarts from `session` and fast-forwards to `step`, then replaces the
    /// robot parameters with `params` (if given) and keeps the session's later
    /// events scheduled: "re-run from here with changed parameters".
    pub fn rerun_from(
        session: &Session,
        step: u64,
        params: Option<RobotParams>,
    ) -> Result<Driver, DriverError> {
        let mut d = Driver::from_session(session)?;
        d.run_to(step.min(session.end_step))?;
        if let Some(p) = params
            && p != d.base.robot
        {
            d.apply(Command::Params { robot: Box::new(p) })?;
        }
        Ok(d)
    }
}

/// The driver as a run that [`crate::sim::runner::Sampler`] samples (the
/// app's comparison with a measured run).
impl Stepper for Driver {
    type Error = DriverError;
    fn model(&self) -> &Model {
        &self.model
    }
    fn runner(&self) -> &Runner {
        &self.runner
    }
    fn advance(&mut self) -> Result<(), DriverError> {
        self.step()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_force_is_linear_then_clamped() {
        // Reference: F = k (anchor - p), |F| <= max. Exact arithmetic.
        let s = Spring {
            guider: 5,
            anchor_in_world: [0.1, 0.0, 0.3],
            stiffness: 40.0,
            max_force: 5.0,
        };
        let f = s.force_at([0.0, 0.0, 0.3]);
        assert!((f[0] - 4.0).abs() < 1e-12 && f[1] == 0.0 && f[2] == 0.0);
        let f = s.force_at([-0.1, 0.0, 0.3]);
        assert!((f[0] - 5.0).abs() < 1e-12, "clamped to 5 N, got {f:?}");
        assert_eq!(s.force_at([0.1, 0.0, 0.3]), [0.0; 3]);
    }

    #[test]
    fn bad_guider_is_an_error_not_a_panic() {
        let mut d = Driver::new(&crate::sim::scenario::builtin("default").unwrap()).unwrap();
        let e = d
            .apply(Command::Loads {
                loads: vec![Load {
                    guider: 9,
                    force: [1.0, 0.0, 0.0],
                    enabled: true,
                }],
            })
            .unwrap_err();
        assert!(e.to_string().contains("guider 9"), "{e}");
    }
}
