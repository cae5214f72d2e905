//! The app's controller, [`AppUi`]. It owns the panels
//! ([`super::panels`]), lays them out each frame ([`AppUi::show`]) and
//! carries out what they ask for ([`AppUi::apply`]): it sends the sim thread
//! its messages, reads and writes files, starts rerun recorders and the
//! teleop solver. It reads the sim thread's latest published state and
//! describes the 3D view as a [`Scene`] for the window layer to draw; it owns
//! no GPU resources, so UI tests run it without a window.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use glam::Vec3;

use super::driver::{Command, Session};
use super::hw_panel::HwPanel;
use super::measured::{MeasuredAction, MeasuredPanel};
use super::panels::drags::DragsPanel;
use super::panels::loads::LoadsPanel;
use super::panels::motors::MotorsPanel;
use super::panels::params::ParamsPanel;
use super::panels::readouts;
use super::panels::rerun::RerunPanel;
use super::panels::session::SessionPanel;
use super::panels::teleop::TeleopPanel;
use super::panels::top_bar::TopBar;
use super::panels::viewport::{GuiderDrag, Viewport, drag_spring};
use super::panels::{Intent, PanelContext};
use super::plots::PlotsPanel;
use super::report_view::{ModelChoice, ReportView};
use super::sim_thread::{Published, Sample, SimHandle, SimMessage};
use super::teleop::{TeleopRequest, TeleopWorker};
use crate::render::{Scene, TargetMarker};
use crate::sim::Scenario;
use crate::viz::{SceneOptions, build_scene};

/// Options of the UI.
#[derive(Clone, Debug)]
pub struct UiOptions {
    /// Upper end of the force sliders, N.
    pub max_force: f64,
    /// Hardware config file for the hardware panel (None: built-in defaults).
    pub hardware_config: Option<PathBuf>,
}

impl Default for UiOptions {
    fn default() -> Self {
        Self {
            max_force: 30.0,
            hardware_config: None,
        }
    }
}

/// The app: the sim thread, its newest state, the panels.
pub struct AppUi {
    pub sim: SimHandle,
    /// The newest published sim state.
    pub latest: Option<Arc<Published>>,
    /// Force sliders, preset, lock.
    pub motors: MotorsPanel,
    /// The 3D view and its camera.
    pub viewport: Viewport,
    /// The measured run played with the sim.
    pub measured: MeasuredPanel,
    /// The hardware panel.
    pub hardware: HwPanel,
    /// Whether the sim is paused (as it last said, or as asked since).
    pub(crate) paused: bool,
    /// Plot history.
    pub(crate) history: VecDeque<Sample>,
    /// Screenshot request for the window layer (path).
    pub(crate) screenshot_request: Option<PathBuf>,
    /// Run control, speed, timing, status line.
    pub(crate) top_bar: TopBar,
    /// Logging to rerun.
    pub(crate) rerun: RerunPanel,
    loads: LoadsPanel,
    drags: DragsPanel,
    teleop: TeleopPanel,
    params: ParamsPanel,
    session: SessionPanel,
    /// The discrepancy report, when one is open.
    report: Option<ReportView>,
    /// Which plots the bottom panel shows.
    plots: PlotsPanel,
    /// Plot window, s.
    plot_window: f64,
    /// Status line (last message).
    status: String,
    /// The teleop solver, started when teleop is first switched on.
    teleop_solver: Option<TeleopWorker>,
    /// The target last sent to the teleop solver.
    last_teleop_request: Option<[f64; 3]>,
}

impl AppUi {
    pub fn new(sim: SimHandle, options: UiOptions, preset: &str) -> AppUi {
        AppUi {
            sim,
            latest: None,
            motors: MotorsPanel::new(options.max_force, preset),
            viewport: Viewport::default(),
            measured: MeasuredPanel::default(),
            hardware: HwPanel::new(options.hardware_config),
            paused: false,
            history: VecDeque::new(),
            screenshot_request: None,
            top_bar: TopBar::default(),
            rerun: RerunPanel::default(),
            loads: LoadsPanel::default(),
            drags: DragsPanel::default(),
            teleop: TeleopPanel::default(),
            params: ParamsPanel::default(),
            session: SessionPanel::default(),
            report: None,
            plots: PlotsPanel::default(),
            plot_window: 10.0,
            status: String::new(),
            teleop_solver: None,
            last_teleop_request: None,
        }
    }

    /// What the panels read this frame.
    fn context(&self) -> PanelContext {
        PanelContext {
            latest: self.latest.clone(),
            paused: self.paused,
            max_force: self.motors.max_force,
        }
    }

    /// Guiders of the robot the sim runs now.
    fn guiders(&self) -> usize {
        self.latest
            .as_ref()
            .map_or(self.params.draft.guiders, |p| p.model.guiders())
    }

    /// Loads a measured run and plays it with the sim from the start (the
    /// run's plan is re-simulated from t = 0). A bad file leaves everything
    /// as it was and says why in the panel and the status line.
    pub fn open_measured(&mut self, path: &Path) -> Result<(), crate::discrepancy::MeasuredError> {
        match self.measured.open(path, self.guiders()) {
            Ok(comparator) => {
                self.sim
                    .send(SimMessage::Measured(Some(Box::new(comparator))));
                self.sim.send(SimMessage::Seek(0.0));
                self.status = format!("playing {} with the sim", path.display());
                Ok(())
            }
            Err(e) => {
                self.status = e.to_string();
                Err(e)
            }
        }
    }

    /// Opens a discrepancy report: its nominal scenario runs from the start
    /// with its measured run; the report panel switches the model.
    pub fn open_report(&mut self, report: ReportView) {
        let comparator = self.measured.attach(report.run.clone());
        self.measured.onset = report.summary.onset_s;
        self.measured.unexplained = report.summary.unexplained();
        self.motors.preset = report.nominal.name.clone();
        self.load_scenario(report.scenario(report.model).clone());
        self.sim
            .send(SimMessage::Measured(Some(Box::new(comparator))));
        self.status = format!("report {}", report.dir.display());
        self.report = Some(report);
    }

    /// Runs the report's nominal or augmented model, re-simulated up to the
    /// current sim time.
    pub fn switch_model(&mut self, choice: ModelChoice) {
        let Some(r) = &mut self.report else { return };
        r.model = choice;
        let sc = r.scenario(choice).clone();
        let t = self.latest.as_ref().map_or(0.0, |p| p.observation.t);
        self.load_scenario(sc);
        self.sim.send(SimMessage::Seek(t));
    }

    fn measured_action(&mut self, a: MeasuredAction) {
        match a {
            MeasuredAction::Open(p) => {
                let _ = self.open_measured(Path::new(&p));
            }
            MeasuredAction::Close => {
                self.measured.close();
                self.sim.send(SimMessage::Measured(None));
            }
            MeasuredAction::Seek(t) => self.sim.send(SimMessage::Seek(t)),
            MeasuredAction::OpenReport(dir) => match ReportView::load(Path::new(&dir)) {
                Ok(r) => self.open_report(r),
                Err(e) => {
                    self.measured.error = Some(e.to_string());
                    self.status = e.to_string();
                }
            },
        }
    }

    /// Pulls the sim's newest state and plot samples.
    pub fn poll(&mut self) {
        if let Some(p) = self.sim.latest() {
            self.params.seed(&p.robot);
            // Controls changed by the sim side (presets, replays): follow them.
            if let Some(old) = &self.latest
                && old.controls.forces != p.controls.forces
            {
                self.motors.forces = p.controls.forces.clone();
            }
            if self.latest.is_none() {
                self.motors.forces = p.controls.forces.clone();
            }
            // One slider per cable of the robot.
            self.motors.forces.resize(p.model.cable_count(), 0.0);
            self.paused = p.paused;
            self.latest = Some(p);
        }
        for s in self.sim.drain_samples() {
            if self.history.back().is_some_and(|b| s.t < b.t) {
                self.history.clear(); // a reset or replay restarted time
            }
            self.history.push_back(s);
        }
        self.measured.poll();
        let keep = self.plot_window.max(1.0) * 2.0;
        if let Some(t_end) = self.history.back().map(|s| s.t) {
            while self.history.front().is_some_and(|s| s.t < t_end - keep) {
                self.history.pop_front();
            }
        }
        if let Some(w) = &self.teleop_solver
            && let Some(sol) = w.latest()
            && self.teleop.solution.as_ref().is_none_or(|o| **o != *sol)
        {
            if self.teleop.on {
                self.motors.forces = sol.forces.clone();
                self.sim.command(Command::Forces {
                    forces: sol.forces.clone(),
                });
            }
            self.teleop.solution = Some(sol);
        }
    }

    /// Draws the whole UI into `ui`; `viewport` is the texture holding the
    /// 3D view rendered at [`Viewport::px`] (None: a placeholder).
    pub fn show(&mut self, ui: &mut egui::Ui, viewport: Option<egui::TextureId>) {
        self.top_bar.frame();
        self.poll();
        self.hardware.update(&self.motors.forces);

        // Keyboard: Escape = emergency stop (hardware), Space = pause.
        let (esc, space) = ui.input(|i| {
            (
                i.key_pressed(egui::Key::Escape),
                i.key_pressed(egui::Key::Space),
            )
        });
        if esc {
            self.hardware.emergency_stop();
            self.status = "emergency stop (Esc)".into();
        }
        if space && !ui.memory(|m| m.focused().is_some()) {
            self.apply(Intent::SetPaused(!self.paused));
        }

        egui::Panel::top("top").show(ui, |ui| {
            let ctx = self.context();
            let intents = self.top_bar.ui(ui, &ctx, &self.status);
            self.apply_all(intents);
        });
        egui::Panel::left("controls")
            .resizable(true)
            .default_size(320.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        // The plots start with a third of the window's height and never get
        // less than a quarter of it; resizable in between and above.
        let window_h = ui.ctx().content_rect().height();
        egui::Panel::bottom("plots")
            .resizable(true)
            .default_size(window_h / 3.0)
            .min_size(window_h / 4.0)
            .show(ui, |ui| {
                self.plots
                    .ui(ui, &self.history, &mut self.plot_window, &self.measured)
            });
        egui::Panel::right("readouts")
            .resizable(true)
            .default_size(230.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    if let Some(p) = &self.latest {
                        readouts::ui(ui, p);
                    }
                });
            });
        egui::CentralPanel::default().show(ui, |ui| {
            let ctx = self.context();
            let target = self.teleop.on.then_some(self.teleop.target);
            let intents = self.viewport.ui(ui, &ctx, viewport, target);
            self.apply_all(intents);
        });
    }

    /// The left panel: the motors, then one collapsing section per panel.
    fn controls(&mut self, ui: &mut egui::Ui) {
        let ctx = self.context();
        let intents = self.motors.ui(ui, &ctx);
        self.apply_all(intents);

        ui.separator();
        if let Some(r) = &mut self.report {
            let choice = egui::CollapsingHeader::new("Discrepancy report")
                .default_open(true)
                .show(ui, |ui| r.ui(ui))
                .body_returned
                .flatten();
            if let Some(c) = choice {
                self.apply(Intent::SwitchModel(c));
            }
        }
        let t_now = self.latest.as_ref().map_or(0.0, |p| p.observation.t);
        let action = egui::CollapsingHeader::new("Measured run")
            .default_open(self.measured.run.is_some())
            .open(self.measured.take_reveal().then_some(true))
            .show(ui, |ui| self.measured.ui(ui, t_now))
            .body_returned
            .flatten();
        if let Some(a) = action {
            self.apply(Intent::Measured(a));
        }
        self.section(ui, "External forces", true, |a, ui, _| {
            a.loads.ui(ui, a.params.draft.guiders)
        });
        self.section(ui, "Mouse drags", false, |a, ui, _| a.drags.ui(ui));
        self.section(ui, "Task-space teleop", false, |a, ui, ctx| {
            a.teleop.ui(ui, ctx)
        });
        self.section(ui, "Parameters", false, |a, ui, ctx| a.params.ui(ui, ctx));
        self.section(ui, "Record / replay", false, |a, ui, ctx| {
            a.session.ui(ui, ctx)
        });
        self.section(ui, "Rerun", false, |a, ui, ctx| a.rerun.ui(ui, ctx));
        egui::CollapsingHeader::new("Hardware")
            .default_open(false)
            .show(ui, |ui| {
                let sim_lengths = self
                    .latest
                    .as_ref()
                    .map(|p| p.observation.cable_length.clone());
                self.hardware.ui(ui, sim_lengths, &mut self.status)
            });
    }

    /// A collapsing section titled `title` drawn by `panel`; what the panel
    /// asks for is carried out at once.
    fn section(
        &mut self,
        ui: &mut egui::Ui,
        title: &str,
        open: bool,
        panel: impl FnOnce(&mut AppUi, &mut egui::Ui, &PanelContext) -> Vec<Intent>,
    ) {
        let ctx = self.context();
        let intents = egui::CollapsingHeader::new(title)
            .default_open(open)
            .show(ui, |ui| panel(self, ui, &ctx))
            .body_returned
            .unwrap_or_default();
        self.apply_all(intents);
    }

    fn apply_all(&mut self, intents: Vec<Intent>) {
        for i in intents {
            self.apply(i);
        }
    }

    /// Carries out what the user asked for.
    pub fn apply(&mut self, intent: Intent) {
        match intent {
            Intent::SetPaused(paused) => {
                self.paused = paused;
                self.sim.send(SimMessage::Pause(paused));
            }
            Intent::SingleStep => self.sim.send(SimMessage::SingleStep),
            Intent::Reset => self.sim.command(Command::Reset),
            Intent::SetSpeed(speed) => {
                self.top_bar.speed = speed;
                self.sim.send(SimMessage::Speed(speed));
            }
            Intent::SetForces {
                forces,
                stop_teleop,
            } => {
                if stop_teleop {
                    self.teleop.on = false;
                }
                self.motors.forces = forces.clone();
                self.sim.command(Command::Forces { forces });
            }
            Intent::SetLock(locked) => self.sim.command(Command::Lock { locked }),
            Intent::LoadScenario(sc) => self.load_scenario(*sc),
            Intent::SetLoads(loads) => {
                self.loads.list = loads.clone();
                self.sim.command(Command::Loads { loads });
            }
            Intent::DragGuider(spring) => self.sim.command(Command::Drag {
                spring: Some(spring),
            }),
            Intent::PinDrag(spring) => {
                self.drags.pins.push(spring);
                self.sim.command(Command::Pins {
                    springs: self.drags.pins.clone(),
                });
            }
            Intent::ReleaseDrag => self.sim.command(Command::Drag { spring: None }),
            Intent::ClearPins => {
                self.drags.pins.clear();
                self.sim.command(Command::Pins {
                    springs: Vec::new(),
                });
            }
            Intent::StartTeleop => {
                if self.teleop_solver.is_none() {
                    match TeleopWorker::spawn() {
                        Ok(w) => self.teleop_solver = Some(w),
                        Err(e) => self.status = format!("cannot start the teleop solver: {e}"),
                    }
                }
                self.last_teleop_request = None;
            }
            Intent::SolveTeleop => self.request_teleop(),
            Intent::MoveTeleopTarget(target) => {
                self.teleop.target = target;
                self.request_teleop();
            }
            Intent::ApplyParams(robot) => self.sim.command(Command::Params { robot }),
            Intent::ResetWith(sc) => {
                self.loads.list.clear();
                self.drags.pins.clear();
                self.sim.send(SimMessage::LoadScenario(sc));
                self.sim.command(Command::Forces {
                    forces: self.motors.forces.clone(),
                });
            }
            Intent::SaveRobotFile { path, scenario } => {
                self.status = save_robot_file(&path, &scenario);
            }
            Intent::SaveSession(path) => self.status = self.save_session(&path),
            Intent::LoadSession(path) => match Session::load(&path) {
                Ok(s) => {
                    self.status = format!("loaded {} ({} steps)", path.display(), s.end_step);
                    self.session.loaded(s);
                }
                Err(e) => self.status = e.to_string(),
            },
            Intent::Replay {
                session,
                step,
                with_params,
            } => self.sim.send(SimMessage::Replay {
                session,
                step,
                params: with_params.then(|| Box::new(self.params.draft.clone())),
            }),
            Intent::StartRecording(target) => self.start_recording(target),
            Intent::StopRecording => self.sim.send(SimMessage::Record(None)),
            Intent::Measured(a) => self.measured_action(a),
            Intent::SwitchModel(choice) => self.switch_model(choice),
        }
    }

    /// Runs `sc` from its start; the parameter draft follows it, the loads
    /// and pins go, teleop stops.
    fn load_scenario(&mut self, sc: Scenario) {
        self.params.draft = sc.robot.clone();
        self.params.formulation = sc.model.formulation;
        self.loads.list.clear();
        self.drags.pins.clear();
        self.teleop.on = false;
        self.sim.send(SimMessage::LoadScenario(Box::new(sc)));
    }

    /// Asks the teleop solver for the forces that reach the target, unless
    /// teleop is off or it was asked for this target already.
    fn request_teleop(&mut self) {
        if !self.teleop.on || self.last_teleop_request == Some(self.teleop.target) {
            return;
        }
        let (Some(w), Some(p)) = (&self.teleop_solver, &self.latest) else {
            return;
        };
        let mut inputs = p.inputs.clone();
        inputs.motor_forces = Vec::new();
        w.request(TeleopRequest {
            target: self.teleop.target,
            model: (*p.model).clone(),
            inputs,
            max_force: self.motors.max_force,
            guess: self.motors.forces.clone(),
        });
        self.last_teleop_request = Some(self.teleop.target);
    }

    /// Writes the sim thread's recorded session to `path`; the status line.
    fn save_session(&self, path: &Path) -> String {
        match self.sim.take_session(Duration::from_secs(2)) {
            Some(s) => match s.to_toml().map(|t| std::fs::write(path, t)) {
                Ok(Ok(())) => format!("saved {} ({} commands)", path.display(), s.events.len()),
                Ok(Err(e)) => format!("cannot write {}: {e}", path.display()),
                Err(e) => format!("cannot save the session: {e}"),
            },
            None => "the sim thread did not answer".into(),
        }
    }

    /// Starts logging the run to rerun (file or viewer).
    pub fn start_recording(&mut self, target: crate::rr::Target) {
        let Some(p) = &self.latest else {
            return;
        };
        let options = crate::rr::RecorderOptions {
            log_every: self.rerun.log_every,
            ..Default::default()
        };
        let logger = crate::rr::Recorder::new(&[target], options)
            .and_then(|r| crate::rr::LoggerThread::spawn(r, (*p.model).clone()));
        match logger {
            Ok(l) => {
                self.hardware.rerun_tap = Some(l.hardware_tap());
                self.sim.send(SimMessage::Record(Some(Box::new(l))));
                self.status = "recording to rerun".into();
            }
            Err(e) => self.status = format!("cannot record: {e}"),
        }
    }

    /// The 3D scene to draw this frame.
    pub fn scene(&self) -> Option<Scene> {
        let p = self.latest.as_ref()?;
        let drag = self.viewport.guider_drag();
        let opts = SceneOptions {
            highlighted_guider: drag.map(|g| g.guider),
            ..SceneOptions::default()
        };
        let mut scene = build_scene(&p.model, &p.observation, &p.inputs, &opts);
        self.measured.add_to_scene(&mut scene, p);
        if let Some(g) = drag {
            scene.targets.push(TargetMarker {
                position: g.anchor,
                radius: 0.005,
                color: [0.95, 0.85, 0.2, 1.0],
            });
        }
        for s in &self.drags.pins {
            scene.targets.push(TargetMarker {
                position: Vec3::new(
                    s.anchor_in_world[0] as f32,
                    s.anchor_in_world[1] as f32,
                    s.anchor_in_world[2] as f32,
                ),
                radius: 0.004,
                color: [0.9, 0.4, 0.9, 1.0],
            });
        }
        if self.teleop.on {
            let t = self.teleop.target;
            scene.targets.push(TargetMarker {
                position: Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32),
                radius: 0.008,
                color: if self.teleop.solution.as_ref().is_none_or(|s| s.reachable) {
                    [0.2, 0.85, 0.3, 1.0]
                } else {
                    [0.9, 0.2, 0.2, 1.0]
                },
            });
        }
        Some(scene)
    }

    /// Starts or releases a drag on a guider toward `anchor` (m, world), as a
    /// mouse drag does: used by scripted runs.
    pub fn script_drag(&mut self, guider: usize, anchor: Option<Vec3>) {
        match anchor {
            Some(a) => {
                let g = GuiderDrag {
                    guider,
                    plane_point: a,
                    anchor: a,
                };
                self.viewport.set_guider_drag(Some(g));
                self.apply(Intent::DragGuider(drag_spring(&g)));
            }
            None => {
                self.viewport.set_guider_drag(None);
                self.apply(Intent::ReleaseDrag);
            }
        }
    }
}

/// Writes `scenario` as a robot file to `path`; the status line.
fn save_robot_file(path: &Path, scenario: &Scenario) -> String {
    match scenario.to_toml() {
        Ok(text) => match std::fs::write(path, text) {
            Ok(()) => format!("saved {}", path.display()),
            Err(e) => format!("cannot write {}: {e}", path.display()),
        },
        Err(e) => format!("cannot save the robot file: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controller_writes_the_robot_file_a_panel_asks_for() {
        let (sim, _rx, _slot) = SimHandle::detached();
        let mut app = AppUi::new(sim, UiOptions::default(), "default");
        let dir = std::env::temp_dir().join(format!("srcbot-controller-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("robot.toml");
        let mut sc = Scenario::empty("saved from srcbot app");
        sc.robot.guiders = 7;
        app.apply(Intent::SaveRobotFile {
            path: path.clone(),
            scenario: Box::new(sc),
        });
        assert_eq!(app.status, format!("saved {}", path.display()));
        let text = std::fs::read_to_string(&path).unwrap();
        let back = Scenario::from_toml(&text, "robot.toml").unwrap();
        assert_eq!(back.robot.guiders, 7);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn moved_sliders_take_the_forces_back_from_teleop() {
        let (sim, rx, _slot) = SimHandle::detached();
        let mut app = AppUi::new(sim, UiOptions::default(), "default");
        app.teleop.on = true;
        app.apply(Intent::SetForces {
            forces: vec![1.0, 2.0, 3.0],
            stop_teleop: true,
        });
        assert!(!app.teleop.on);
        assert_eq!(app.motors.forces, [1.0, 2.0, 3.0]);
        assert!(matches!(
            rx.try_recv(),
            Ok(SimMessage::Command(Command::Forces { forces })) if forces == [1.0, 2.0, 3.0]
        ));
    }
}
