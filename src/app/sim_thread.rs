//! The sim thread: a [`Driver`] stepped at its fixed dt, paced to the wall
//! clock at a chosen speed. It never waits on the UI: commands arrive over a
//! channel and are applied at step boundaries; the latest state leaves
//! through a latest-value slot ([`Latest`]) and plot samples through a
//! bounded channel that drops samples rather than block.

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TryRecvError};
use std::time::{Duration, Instant};

use super::driver::{Command, Controls, Driver, DriverError, Session};
use crate::sim::{Inputs, Observation, RobotParams, Scenario};

/// How fast sim time runs against the wall clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Speed {
    /// Sim seconds per wall second (0.1 to 10).
    Factor(f64),
    /// No pacing: step as fast as the CPU allows.
    AsFastAsPossible,
}

impl Default for Speed {
    fn default() -> Self {
        Speed::Factor(1.0)
    }
}

/// Messages to the sim thread.
pub enum SimMessage {
    /// A trajectory-changing command, applied and recorded at the next step boundary.
    Command(Command),
    /// Pause or resume.
    Pause(bool),
    /// One step while paused.
    SingleStep,
    /// Pacing.
    Speed(Speed),
    /// Start over from a scenario, playing its schedules (a preset).
    LoadScenario(Box<Scenario>),
    /// Start over from a session: replay it from the start to `step` (as fast
    /// as possible), then optionally swap in new parameters, then keep
    /// replaying its later events in real time.
    Replay {
        session: Box<Session>,
        step: u64,
        params: Option<Box<RobotParams>>,
    },
    /// Do not step past this sim time (s) until the next `HoldAt`: the sim
    /// waits at the first step boundary at or after it, so the UI can act
    /// there (a script's action, `--exit-after`) at any speed. `None`
    /// releases.
    HoldAt(Option<f64>),
    /// Send the recorded session back on the given channel.
    TakeSession(SyncSender<Session>),
    /// Start logging to rerun with this logger (an `.rrd` file and/or a
    /// viewer), or stop (None: the recording is flushed and closed). Frames
    /// are taken from the state after each step at the logger's rate
    /// (default every 10 ms of sim time), never inside the integrator.
    Record(Option<Box<crate::rr::LoggerThread>>),
    /// Compare the run with a measured run from now on (None: stop). The
    /// comparator restarts with every restart of the run.
    Measured(Option<Box<super::comparator::Comparator>>),
    /// Jump to this sim time, s: the run's plan (every command so far and
    /// the schedule still to come) is re-simulated, as fast as possible and
    /// with plot samples and residuals, to the step nearest it: from the
    /// start, or from a cached state of the same plan (the same state bit
    /// for bit, see [`super::timeline`]).
    Seek(f64),
    /// Stop the thread.
    Shutdown,
}

/// Plot sample, taken every `sample_every` of sim time.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Sim time, s.
    pub t: f64,
    /// Bending angle θ of each segment, rad.
    pub theta: Vec<f64>,
    /// Tip position, m, world.
    pub tip_in_world: [f64; 3],
    /// Cable tensions at the top guider, N.
    pub tension: [f64; 3],
    /// Total energy, J.
    pub energy: f64,
}

/// What the sim thread publishes (a snapshot of its latest state).
#[derive(Clone, Debug)]
pub struct Published {
    /// The model's view of the state.
    pub observation: Observation,
    /// The inputs of the next step (controls plus evaluated drag springs).
    pub inputs: Inputs,
    /// Commanded controls.
    pub controls: Controls,
    /// Current robot parameters.
    pub robot: RobotParams,
    /// The model as it is being stepped (for scene building), shared with
    /// the sim thread: publishing does not copy it.
    pub model: std::sync::Arc<crate::sim::Model>,
    /// Steps taken.
    pub step: u64,
    /// Fixed step, s.
    pub dt: f64,
    /// Measured real-time factor over the last ~0.5 s (sim s per wall s).
    pub real_time_factor: f64,
    /// Mean wall time of one step over the last ~0.5 s, s.
    pub step_cost: f64,
    /// How far sim time lags the paced target, s (0 when keeping up).
    pub behind: f64,
    /// True when the sim could not keep up with the requested speed in the last window.
    pub falling_behind: bool,
    /// Paused.
    pub paused: bool,
    /// Requested speed.
    pub speed: Speed,
    /// Scheduled events left (replay / preset).
    pub pending: usize,
    /// Commands recorded.
    pub recorded: usize,
    /// The last error (a bad command, a failed step), in words.
    pub error: Option<String>,
    /// Logging to rerun.
    pub recording: bool,
    /// Why the last recording ended, if it did on its own.
    pub recording_note: Option<String>,
}

pub use crate::slot::Latest;

/// The UI's end of the sim thread.
pub struct SimHandle {
    tx: Sender<SimMessage>,
    latest: Arc<Latest<Published>>,
    samples: Receiver<Sample>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Options of the sim thread.
#[derive(Clone, Debug)]
pub struct SimOptions {
    /// Start paused.
    pub paused: bool,
    /// Initial speed.
    pub speed: Speed,
    /// Plot sample period, s of sim time.
    pub sample_every: f64,
    /// Publish period, s of wall time.
    pub publish_every: Duration,
    /// Initial hold time, s of sim time (see [`SimMessage::HoldAt`]): the
    /// first scripted action, so that the sim cannot pass it before the UI
    /// runs.
    pub hold: Option<f64>,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            paused: false,
            speed: Speed::default(),
            sample_every: 0.01,
            publish_every: Duration::from_millis(8),
            hold: None,
        }
    }
}

impl SimHandle {
    /// Starts the sim thread on `scenario` (its schedules play as a preset).
    pub fn spawn(scenario: &Scenario, options: SimOptions) -> Result<SimHandle, DriverError> {
        let driver = Driver::from_scenario(scenario)?;
        let (tx, rx) = mpsc::channel();
        let (stx, srx) = mpsc::sync_channel(65_536);
        let latest = Arc::new(Latest::default());
        let l2 = latest.clone();
        let thread = std::thread::Builder::new()
            .name("srcbot-sim".into())
            .spawn(move || {
                let mut sim = SimLoop::new(driver, rx, l2, stx, options);
                sim.run();
                sim.stop_recording("the app closed");
            })
            .map_err(|e| DriverError::Session(format!("cannot start the sim thread: {e}")))?;
        let h = SimHandle {
            tx,
            latest,
            samples: srx,
            thread: Some(thread),
        };
        Ok(h)
    }

    /// A handle with no thread behind it: what it is sent can be read from
    /// the returned receiver (for UI tests).
    pub fn detached() -> (SimHandle, Receiver<SimMessage>, Arc<Latest<Published>>) {
        let (tx, rx) = mpsc::channel();
        let (_stx, srx) = mpsc::sync_channel(1);
        let latest = Arc::new(Latest::default());
        (
            SimHandle {
                tx,
                latest: latest.clone(),
                samples: srx,
                thread: None,
            },
            rx,
            latest,
        )
    }

    /// Sends a message (a dead sim thread is reported by `latest().error`).
    pub fn send(&self, m: SimMessage) {
        let _ = self.tx.send(m);
    }
    /// Sends a command.
    pub fn command(&self, c: Command) {
        self.send(SimMessage::Command(c));
    }
    /// The newest published state.
    pub fn latest(&self) -> Option<Arc<Published>> {
        self.latest.get()
    }
    /// Plot samples produced since the last call.
    pub fn drain_samples(&self) -> Vec<Sample> {
        self.samples.try_iter().collect()
    }
    /// The recorded session (waits up to `timeout` for the sim thread).
    pub fn take_session(&self, timeout: Duration) -> Option<Session> {
        let (tx, rx) = mpsc::sync_channel(1);
        self.send(SimMessage::TakeSession(tx));
        rx.recv_timeout(timeout).ok()
    }
    /// True while the thread runs.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }
    /// Stops the thread and waits for it.
    pub fn shutdown(&mut self) {
        self.send(SimMessage::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for SimHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Sim time may lag the paced target by this much before the lag is
/// dropped (the sim says it is behind instead of spiralling), s of wall.
const MAX_LAG: f64 = 0.1;
/// Longest burst of stepping between looks at the channel, wall.
const BURST: Duration = Duration::from_millis(4);

struct SimLoop {
    driver: Driver,
    rx: Receiver<SimMessage>,
    latest: Arc<Latest<Published>>,
    samples: SyncSender<Sample>,
    options: SimOptions,
    paused: bool,
    speed: Speed,
    /// Pacing anchor: (wall instant, sim time at it).
    anchor: (Instant, f64),
    next_sample: f64,
    last_publish: Instant,
    /// The state last published (its step and time, s), so that a held
    /// state is published once, as soon as it is reached; None after a
    /// change that calls for a fresh publish.
    published: Option<(u64, f64)>,
    window: Window,
    error: Option<String>,
    falling_behind_until: Option<Instant>,
    behind: f64,
    logger: Option<crate::rr::LoggerThread>,
    recording_note: Option<String>,
    /// Sim time not to step past (see [`SimMessage::HoldAt`]).
    hold: Option<f64>,
    /// The measured run the steps are compared with.
    measured: Option<super::comparator::Comparator>,
    /// Cached states of the current plan, for [`SimMessage::Seek`].
    checkpoints: super::timeline::Checkpoints,
}

/// Sim time between cached states, s.
const CHECKPOINT_EVERY: f64 = 1.0;
/// Sim time a jump re-simulates before its target at least (the plots'
/// history), s.
const SEEK_CONTEXT: f64 = 10.0;

fn checkpoints_for(dt: f64) -> super::timeline::Checkpoints {
    let steps = |t: f64| (t / dt).round().max(1.0) as u64;
    super::timeline::Checkpoints::new(steps(CHECKPOINT_EVERY), steps(SEEK_CONTEXT))
}

/// Sliding measurement of real-time factor and step cost.
struct Window {
    start: Instant,
    sim_start: f64,
    steps: u64,
    step_time: Duration,
    rtf: f64,
    cost: f64,
}

impl SimLoop {
    fn new(
        driver: Driver,
        rx: Receiver<SimMessage>,
        latest: Arc<Latest<Published>>,
        samples: SyncSender<Sample>,
        options: SimOptions,
    ) -> Self {
        let now = Instant::now();
        let t = driver.state().t;
        let hold = options.hold;
        let driver_dt = driver.model().integration().dt;
        SimLoop {
            driver,
            rx,
            latest,
            samples,
            paused: options.paused,
            speed: options.speed,
            options,
            anchor: (now, t),
            next_sample: t,
            last_publish: now - Duration::from_secs(1),
            published: None,
            window: Window {
                start: now,
                sim_start: t,
                steps: 0,
                step_time: Duration::ZERO,
                rtf: 0.0,
                cost: 0.0,
            },
            error: None,
            falling_behind_until: None,
            behind: 0.0,
            logger: None,
            recording_note: None,
            hold,
            measured: None,
            checkpoints: checkpoints_for(driver_dt),
        }
    }

    /// Stops the rerun logger, if any, closing its recording.
    fn stop_recording(&mut self, why: &str) {
        if let Some(l) = self.logger.take() {
            self.recording_note = Some(match l.finish() {
                Ok(()) => format!("recording closed ({why})"),
                Err(e) => format!("recording failed: {e}"),
            });
        }
    }

    /// Offers the state after a step to the rerun logger.
    fn log_frame(&mut self) {
        let t = self.driver.state().t;
        let due = self.logger.as_ref().is_some_and(|l| l.is_due(t));
        if !due {
            return;
        }
        let rtf = self.window.rtf;
        let step = self.driver.state().step;
        if let Ok((o, i)) = self.driver.observe()
            && let Some(l) = &mut self.logger
            && let Err(e) = l.offer(&o, &i, step, Some(rtf))
        {
            self.error = Some(format!("rerun logging stopped: {e}"));
            self.stop_recording("logger error");
        }
    }

    fn reanchor(&mut self) {
        self.anchor = (Instant::now(), self.driver.state().t);
    }

    fn replace_driver(&mut self, d: Driver) {
        // Sim time restarts: a recording cannot go back in time, so it ends here.
        self.stop_recording("the run restarted");
        let dt = d.model().integration().dt;
        if dt != self.driver.model().integration().dt {
            self.checkpoints = checkpoints_for(dt);
        }
        self.driver = d;
        if let Some(m) = &mut self.measured {
            m.reset();
        }
        self.next_sample = self.driver.state().t;
        self.error = None;
        self.reanchor();
        self.last_publish = Instant::now() - Duration::from_secs(1);
        self.published = None;
    }

    /// Handles one message; false on shutdown.
    fn handle(&mut self, m: SimMessage) -> bool {
        match m {
            SimMessage::Command(c) => {
                // The plan changes: cached states no longer lie on it.
                self.checkpoints.clear();
                if let Err(e) = self.driver.apply(c) {
                    self.error = Some(e.to_string());
                }
            }
            SimMessage::Pause(p) => {
                self.paused = p;
                self.reanchor();
            }
            SimMessage::SingleStep => {
                if self.paused {
                    self.step_once();
                }
            }
            SimMessage::Speed(s) => {
                self.speed = s;
                self.reanchor();
            }
            SimMessage::LoadScenario(sc) => match Driver::from_scenario(&sc) {
                Ok(d) => {
                    self.checkpoints.clear();
                    self.replace_driver(d)
                }
                Err(e) => self.error = Some(format!("cannot load {}: {e}", sc.name)),
            },
            SimMessage::Replay {
                session,
                step,
                params,
            } => match Driver::rerun_from(&session, step, params.map(|p| *p)) {
                Ok(d) => {
                    self.checkpoints.clear();
                    self.replace_driver(d)
                }
                Err(e) => self.error = Some(format!("replay failed: {e}")),
            },
            SimMessage::HoldAt(h) => {
                if self.hold != h {
                    self.hold = h;
                    self.reanchor();
                }
            }
            SimMessage::TakeSession(tx) => {
                let _ = tx.try_send(self.driver.session());
            }
            SimMessage::Record(l) => {
                self.stop_recording("stopped");
                if let Some(l) = l {
                    self.logger = Some(*l);
                    self.recording_note = None;
                    self.log_frame();
                }
            }
            SimMessage::Measured(m) => {
                self.checkpoints.clear();
                self.measured = m.map(|m| *m);
            }
            SimMessage::Seek(t) => self.seek(t),
            SimMessage::Shutdown => return false,
        }
        self.last_publish = Instant::now() - Duration::from_secs(1);
        self.published = None;
        true
    }

    /// See [`SimMessage::Seek`]: from the latest cached state at least
    /// [`SEEK_CONTEXT`] before the target, else from the start.
    fn seek(&mut self, t: f64) {
        let dt = self.driver.model().integration().dt;
        let target = if t.is_finite() && t > 0.0 {
            (t / dt).round() as u64
        } else {
            0
        };
        if let Some((d, comparator)) = self.checkpoints.before(target).cloned() {
            self.replace_driver(d);
            if let (Some(m), Some(saved)) = (&mut self.measured, &comparator) {
                m.resume(saved);
            }
        } else {
            match Driver::from_session(&self.driver.plan()) {
                Ok(d) => self.replace_driver(d),
                Err(e) => {
                    self.error = Some(format!("cannot jump to {t} s: {e}"));
                    return;
                }
            }
        }
        while self.driver.state().step < target {
            if !self.step_once() {
                break;
            }
        }
        self.reanchor();
    }

    /// At or past the hold time: no further step until it moves.
    fn is_held(&self) -> bool {
        self.hold.is_some_and(|h| self.driver.state().t >= h)
    }

    fn step_once(&mut self) -> bool {
        let t0 = Instant::now();
        let r = match &mut self.measured {
            Some(m) => m.step(&mut self.driver),
            None => self.driver.step(),
        };
        self.window.step_time += t0.elapsed();
        self.window.steps += 1;
        match r {
            Ok(()) => {
                self.checkpoints.offer(&self.driver, self.measured.as_ref());
                if self.logger.is_some() {
                    self.log_frame();
                }
                let t = self.driver.state().t;
                if t + 1e-12 >= self.next_sample {
                    self.sample();
                    // On the grid k * sample_every, like the rerun logger's frames.
                    let every = self.options.sample_every.max(1e-6);
                    self.next_sample = ((t + 1e-9) / every).floor() * every + every;
                }
                true
            }
            Err(e) => {
                self.error = Some(format!("the simulation stopped: {e}"));
                self.paused = true;
                false
            }
        }
    }

    fn sample(&mut self) {
        if let Ok((o, _)) = self.driver.observe() {
            let tip = o.tip_in_world();
            let _ = self.samples.try_send(Sample {
                t: o.t,
                theta: o.segments.iter().map(|s| s.theta).collect(),
                tip_in_world: [tip.x, tip.y, tip.z],
                tension: crate::sim::model::first_three(&o.cable_tension_top),
                energy: o.energy.total(),
            });
        }
    }

    fn publish(&mut self) {
        let now = Instant::now();
        let el = now.duration_since(self.window.start).as_secs_f64();
        if el >= 0.5 {
            let t = self.driver.state().t;
            self.window.rtf = (t - self.window.sim_start) / el;
            self.window.cost = if self.window.steps > 0 {
                self.window.step_time.as_secs_f64() / self.window.steps as f64
            } else {
                self.window.cost
            };
            self.window = Window {
                start: now,
                sim_start: t,
                steps: 0,
                step_time: Duration::ZERO,
                ..self.window
            };
        }
        let (observation, inputs) = match self.driver.observe() {
            Ok(x) => x,
            Err(e) => {
                self.error = Some(e.to_string());
                return;
            }
        };
        let model = self.driver.shared_model();
        self.latest.publish(Published {
            observation,
            inputs,
            controls: self.driver.controls().clone(),
            robot: model.params().clone(),
            dt: model.integration().dt,
            model,
            step: self.driver.state().step,
            real_time_factor: self.window.rtf,
            step_cost: self.window.cost,
            behind: self.behind,
            falling_behind: self.falling_behind_until.is_some_and(|u| u > now),
            paused: self.paused,
            speed: self.speed,
            pending: self.driver.pending(),
            recorded: self.driver.log().len(),
            error: self.error.clone(),
            recording: self.logger.is_some(),
            recording_note: self.recording_note.clone(),
        });
        self.last_publish = now;
        self.published = Some((self.driver.state().step, self.driver.state().t));
    }

    fn run(&mut self) {
        loop {
            // Commands first, at this step boundary.
            loop {
                match self.rx.try_recv() {
                    Ok(m) => {
                        if !self.handle(m) {
                            return;
                        }
                    }
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return,
                }
            }
            if self.last_publish.elapsed() >= self.options.publish_every {
                self.publish();
            }
            let held = self.hold.is_some_and(|h| self.driver.state().t >= h);
            if held && !self.paused {
                // Publish the held state at once, and once: the UI acts on
                // it, and until it does the sim waits for its next command.
                let now = (self.driver.state().step, self.driver.state().t);
                if self.published != Some(now) {
                    self.publish();
                }
            }
            if self.paused || held {
                self.behind = 0.0;
                match self.rx.recv_timeout(Duration::from_millis(20)) {
                    Ok(m) => {
                        if !self.handle(m) {
                            return;
                        }
                    }
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                    Err(mpsc::RecvTimeoutError::Disconnected) => return,
                }
                continue;
            }
            let dt = self.driver.model().integration().dt;
            let burst_start = Instant::now();
            match self.speed {
                Speed::AsFastAsPossible => {
                    self.behind = 0.0;
                    while burst_start.elapsed() < BURST && !self.is_held() {
                        if !self.step_once() {
                            break;
                        }
                    }
                    self.reanchor();
                }
                Speed::Factor(f) => {
                    let f = if f.is_finite() {
                        f.clamp(0.01, 100.0)
                    } else {
                        1.0
                    };
                    let target =
                        self.anchor.1 + f * burst_start.duration_since(self.anchor.0).as_secs_f64();
                    let lag = target - self.driver.state().t;
                    if lag > MAX_LAG * f {
                        // Cannot keep up: drop the lag, say so.
                        self.behind = lag;
                        self.falling_behind_until = Some(burst_start + Duration::from_secs(1));
                        self.reanchor();
                    } else {
                        self.behind = lag.max(0.0);
                    }
                    let mut stepped = false;
                    while self.driver.state().t + dt <= target + 1e-12
                        && burst_start.elapsed() < BURST
                        && !self.is_held()
                    {
                        stepped = true;
                        if !self.step_once() {
                            break;
                        }
                    }
                    if !stepped {
                        // Sleep until the next step is due (or a command comes).
                        let due = (self.driver.state().t + dt - target) / f;
                        let wait = Duration::try_from_secs_f64(due.clamp(0.0, 0.005))
                            .unwrap_or(Duration::ZERO);
                        match self.rx.recv_timeout(wait) {
                            Ok(m) => {
                                if !self.handle(m) {
                                    return;
                                }
                            }
                            Err(mpsc::RecvTimeoutError::Timeout) => {}
                            Err(mpsc::RecvTimeoutError::Disconnected) => return,
                        }
                    }
                }
            }
        }
    }
}
