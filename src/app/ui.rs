//! The app's UI: one plain state struct, [`AppUi`], redrawn every frame by
//! [`AppUi::show`]. It reads the sim thread's latest published state, sends
//! commands, and describes the 3D view as a [`Scene`] for the window layer to
//! draw; it owns no GPU resources, so UI tests run it without a window.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::{Align2, Color32, FontId, PointerButton, Rect, Sense, Vec2 as EVec2, pos2};
use glam::{Vec2, Vec3};

use super::camera;
use super::driver::{Command, DRAG_MAX_FORCE, DRAG_STIFFNESS, Load, Session, Spring};
use super::hw_panel::HwPanel;
use super::measured::{MeasuredAction, MeasuredPanel};
use super::plots::PlotsPanel;
use super::report_view::{ModelChoice, ReportView};
use super::sim_thread::{Published, Sample, SimHandle, SimMessage, Speed};
use super::teleop::{TeleopRequest, TeleopSolution, TeleopWorker};
use crate::render::{OrbitCamera, Scene, TargetMarker};
use crate::sim::kinematics::{cable_lengths_eq8, jacobian_eq34};
use crate::sim::{Formulation, RobotParams, Scenario};
use crate::viz::{GUIDER_RADIUS, SceneOptions, build_scene};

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

/// A drag in progress on a guider.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuiderDrag {
    /// Guider, 1-based.
    pub guider: usize,
    /// The point the drag plane passes through (the guider at press), m.
    pub plane_point: Vec3,
    /// Current anchor under the cursor, m.
    pub anchor: Vec3,
}

/// What a viewport drag does.
#[derive(Clone, Copy, Debug, PartialEq)]
enum DragMode {
    Orbit,
    Pan,
    Guider(GuiderDrag),
    Target { plane_point: Vec3 },
}

/// The whole UI state (egui's "plain app-state struct").
pub struct AppUi {
    pub sim: SimHandle,
    pub options: UiOptions,
    /// The newest published sim state.
    pub latest: Option<Arc<Published>>,
    /// Slider values, N.
    pub forces: Vec<f64>,
    pub camera: OrbitCamera,
    /// Viewport size in physical pixels (the window layer renders at this size).
    pub viewport_px: [u32; 2],
    /// The viewport rectangle in points, last frame.
    pub viewport_rect: Option<Rect>,
    drag: Option<DragMode>,
    /// Pinned drag springs.
    pub pins: Vec<Spring>,
    /// External-force editor.
    pub loads: Vec<Load>,
    /// Parameter panel draft.
    pub params: RobotParams,
    params_loaded: bool,
    /// Formulation selected for the next reset.
    pub formulation: Formulation,
    pub params_path: String,
    /// Teleop.
    pub teleop_on: bool,
    pub teleop_target: [f64; 3],
    teleop: Option<TeleopWorker>,
    pub teleop_solution: Option<Arc<TeleopSolution>>,
    last_teleop_request: Option<[f64; 3]>,
    /// Plot history.
    pub history: VecDeque<Sample>,
    /// Plot window, s.
    pub plot_window: f64,
    /// Speed control.
    pub speed: Speed,
    pub paused: bool,
    /// Session record / replay.
    pub session_path: String,
    pub replay: Option<Session>,
    pub scrub_step: u64,
    /// Presets.
    pub preset: String,
    /// Status line (last message).
    pub status: String,
    /// Frame timing.
    last_frame: Option<Instant>,
    pub fps: f64,
    /// Hardware panel.
    pub hardware: HwPanel,
    /// Screenshot request for the window layer (path).
    pub screenshot_request: Option<PathBuf>,
    /// Rerun: recording file and viewer address.
    pub rrd_path: String,
    pub rerun_url: String,
    /// Log one frame per this much sim time, s.
    pub log_every: f64,
    /// The measured run played with the sim.
    pub measured: MeasuredPanel,
    /// The discrepancy report, when one is open.
    pub report: Option<ReportView>,
    /// Which plots the bottom panel shows.
    pub plots_panel: PlotsPanel,
}

impl AppUi {
    pub fn new(sim: SimHandle, options: UiOptions, preset: &str) -> AppUi {
        let hardware = HwPanel::new(options.hardware_config.clone());
        AppUi {
            sim,
            latest: None,
            forces: vec![0.0; 3],
            camera: OrbitCamera::default(),
            viewport_px: [800, 600],
            viewport_rect: None,
            drag: None,
            pins: Vec::new(),
            loads: Vec::new(),
            params: RobotParams::default(),
            params_loaded: false,
            formulation: Formulation::default(),
            params_path: "robot.toml".into(),
            teleop_on: false,
            teleop_target: [0.0, 0.0, 0.28],
            teleop: None,
            teleop_solution: None,
            last_teleop_request: None,
            history: VecDeque::new(),
            plot_window: 10.0,
            speed: Speed::default(),
            paused: false,
            session_path: "session.toml".into(),
            replay: None,
            scrub_step: 0,
            preset: preset.to_string(),
            status: String::new(),
            last_frame: None,
            fps: 0.0,
            hardware,
            screenshot_request: None,
            rrd_path: "srcbot.rrd".into(),
            rerun_url: crate::rr::DEFAULT_URL.into(),
            log_every: crate::rr::DEFAULT_LOG_EVERY,
            measured: MeasuredPanel::default(),
            report: None,
            plots_panel: PlotsPanel::default(),
            options,
        }
    }

    /// Guiders of the robot the sim runs now.
    fn guiders(&self) -> usize {
        self.latest
            .as_ref()
            .map_or(self.params.guiders, |p| p.model.guiders())
    }

    /// Loads a measured run and plays it with the sim from the start (the
    /// run's plan is re-simulated from t = 0). A bad file leaves everything
    /// as it was and says why in the panel and the status line.
    pub fn open_measured(&mut self, path: &std::path::Path) -> Result<(), String> {
        match self.measured.open(path, self.guiders()) {
            Ok(tracker) => {
                self.sim.send(SimMessage::Measured(Some(Box::new(tracker))));
                self.sim.send(SimMessage::Seek(0.0));
                self.status = format!("playing {} with the sim", path.display());
                Ok(())
            }
            Err(e) => {
                self.status = e.clone();
                Err(e)
            }
        }
    }

    /// Opens a discrepancy report: its nominal scenario runs from the start
    /// with its measured run; the report panel switches the model.
    pub fn open_report(&mut self, report: ReportView) {
        let tracker = self.measured.attach(report.run.clone());
        self.preset = report.nominal.name.clone();
        self.load_scenario(report.scenario(report.model).clone());
        self.sim.send(SimMessage::Measured(Some(Box::new(tracker))));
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
                let _ = self.open_measured(std::path::Path::new(&p));
            }
            MeasuredAction::Close => {
                self.measured.close();
                self.sim.send(SimMessage::Measured(None));
            }
            MeasuredAction::Seek(t) => self.sim.send(SimMessage::Seek(t)),
            MeasuredAction::OpenReport(dir) => match ReportView::load(std::path::Path::new(&dir)) {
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
            if !self.params_loaded {
                self.params = p.robot.clone();
                self.params_loaded = true;
            }
            // Controls changed by the sim side (presets, replays): follow them.
            if let Some(old) = &self.latest
                && old.controls.forces != p.controls.forces
            {
                self.forces = p.controls.forces.clone();
            }
            if self.latest.is_none() {
                self.forces = p.controls.forces.clone();
            }
            // One slider per cable of the robot.
            self.forces.resize(p.model.cable_count(), 0.0);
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
        if let Some(w) = &self.teleop
            && let Some(sol) = w.latest()
            && self.teleop_solution.as_ref().is_none_or(|o| **o != *sol)
        {
            if self.teleop_on {
                self.forces = sol.forces.clone();
                self.sim.command(Command::Forces {
                    forces: sol.forces.clone(),
                });
            }
            self.teleop_solution = Some(sol);
        }
    }

    fn send_forces(&mut self) {
        self.sim.command(Command::Forces {
            forces: self.forces.clone(),
        });
    }

    /// Draws the whole UI into `ui`; `viewport` is the texture holding the
    /// 3D view rendered at [`AppUi::viewport_px`] (None: a placeholder).
    pub fn show(&mut self, ui: &mut egui::Ui, viewport: Option<egui::TextureId>) {
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            let dt = now.duration_since(last).as_secs_f64().max(1e-6);
            self.fps = if self.fps == 0.0 {
                1.0 / dt
            } else {
                0.9 * self.fps + 0.1 / dt
            };
        }
        self.last_frame = Some(now);
        self.poll();
        self.hardware.update(&self.forces);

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
            self.paused = !self.paused;
            self.sim.send(SimMessage::Pause(self.paused));
        }

        egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        egui::Panel::left("controls")
            .resizable(true)
            .default_size(320.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::Panel::bottom("plots")
            .resizable(true)
            .default_size(260.0)
            .show(ui, |ui| self.plots(ui));
        egui::Panel::right("readouts")
            .resizable(true)
            .default_size(230.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.readouts(ui));
            });
        egui::CentralPanel::default().show(ui, |ui| self.viewport(ui, viewport));
    }

    fn top_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            let label = if self.paused { "Run" } else { "Pause" };
            if ui.button(label).clicked() {
                self.paused = !self.paused;
                self.sim.send(SimMessage::Pause(self.paused));
            }
            if ui
                .add_enabled(self.paused, egui::Button::new("Step"))
                .clicked()
            {
                self.sim.send(SimMessage::SingleStep);
            }
            if ui.button("Reset").clicked() {
                self.sim.command(Command::Reset);
            }
            ui.separator();
            let mut changed = false;
            let mut afap = matches!(self.speed, Speed::AsFastAsPossible);
            let mut factor = match self.speed {
                Speed::Factor(f) => f,
                Speed::AsFastAsPossible => 1.0,
            };
            changed |= ui
                .add_enabled(
                    !afap,
                    egui::Slider::new(&mut factor, 0.1..=10.0)
                        .logarithmic(true)
                        .suffix("x")
                        .text("speed"),
                )
                .changed();
            changed |= ui.checkbox(&mut afap, "as fast as possible").changed();
            if changed {
                self.speed = if afap {
                    Speed::AsFastAsPossible
                } else {
                    Speed::Factor(factor)
                };
                self.sim.send(SimMessage::Speed(self.speed));
            }
            ui.separator();
            if let Some(p) = &self.latest {
                ui.label(format!(
                    "t = {:.3} s   RTF {:.2}   step {:.1} µs   {:.0} fps",
                    p.observation.t,
                    p.real_time_factor,
                    p.step_cost * 1e6,
                    self.fps
                ));
                if p.falling_behind {
                    ui.colored_label(
                        Color32::from_rgb(230, 120, 0),
                        format!(
                            "cannot keep up: {:.0} ms ({} steps) behind, running slower than requested",
                            p.behind * 1e3,
                            (p.behind / p.dt).round()
                        ),
                    );
                }
                if let Some(e) = &p.error {
                    ui.colored_label(Color32::RED, e);
                }
            } else {
                ui.label("starting the simulation…");
            }
            if !self.status.is_empty() {
                ui.separator();
                ui.label(&self.status);
            }
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("Motors");
        let max = self.options.max_force;
        let mut changed = false;
        for k in 0..self.forces.len() {
            changed |= ui
                .add(
                    egui::Slider::new(&mut self.forces[k], 0.0..=max)
                        .text(format!("F{} (N)", k + 1))
                        .clamping(egui::SliderClamping::Always),
                )
                .changed();
        }
        if changed {
            self.teleop_on = false;
            self.send_forces();
        }
        ui.horizontal(|ui| {
            if ui.button("Zero forces").clicked() {
                self.forces.iter_mut().for_each(|f| *f = 0.0);
                self.send_forces();
            }
            ui.label("max");
            ui.add(
                egui::DragValue::new(&mut self.options.max_force)
                    .range(1.0..=200.0)
                    .suffix(" N"),
            );
        });
        egui::ComboBox::from_label("Preset")
            .selected_text(self.preset.clone())
            .show_ui(ui, |ui| {
                for name in crate::sim::scenario::builtin_names() {
                    if ui
                        .selectable_label(self.preset == name, name)
                        .on_hover_text(
                            crate::sim::scenario::builtin(name)
                                .map(|s| s.description)
                                .unwrap_or_default(),
                        )
                        .clicked()
                    {
                        self.preset = name.to_string();
                        if let Some(sc) = crate::sim::scenario::builtin(name) {
                            self.load_scenario(sc);
                        }
                    }
                }
            });

        ui.separator();
        let (commanded, engaged) = self
            .latest
            .as_ref()
            .map(|p| {
                (
                    p.controls.lock,
                    p.observation.locked.iter().filter(|l| **l).count(),
                )
            })
            .unwrap_or((false, 0));
        let n = self
            .latest
            .as_ref()
            .map_or(0, |p| p.observation.locked.len());
        let text = if commanded {
            "Rigid (locked) — click to unlock"
        } else {
            "Continuum — click to lock"
        };
        if ui
            .add(egui::Button::new(text).selected(commanded))
            .clicked()
        {
            self.sim.command(Command::Lock { locked: !commanded });
        }
        ui.label(format!("locks engaged: {engaged} of {n} chambers"));
        if commanded && engaged < n {
            ui.small("a chamber locks once compressed to the lock gap: pull all three cables");
        }

        ui.separator();
        let t_now = self.latest.as_ref().map_or(0.0, |p| p.observation.t);
        if let Some(r) = &mut self.report {
            let choice = egui::CollapsingHeader::new("Discrepancy report")
                .default_open(true)
                .show(ui, |ui| r.ui(ui))
                .body_returned
                .flatten();
            if let Some(c) = choice {
                self.switch_model(c);
            }
        }
        let action = egui::CollapsingHeader::new("Measured run")
            .default_open(self.measured.run.is_some())
            .open(self.measured.take_reveal().then_some(true))
            .show(ui, |ui| self.measured.ui(ui, t_now))
            .body_returned
            .flatten();
        if let Some(a) = action {
            self.measured_action(a);
        }
        egui::CollapsingHeader::new("External forces")
            .default_open(true)
            .show(ui, |ui| self.loads_editor(ui));
        egui::CollapsingHeader::new("Mouse drags")
            .default_open(false)
            .show(ui, |ui| {
                ui.label("Drag a guider: a spring pulls it to the cursor. Hold Shift on release to pin it. Right/middle drag pans, wheel zooms.");
                ui.label(format!("{} pinned", self.pins.len()));
                if ui.button("Clear pins").clicked() {
                    self.pins.clear();
                    self.sim.command(Command::Pins { springs: Vec::new() });
                }
            });
        egui::CollapsingHeader::new("Task-space teleop")
            .default_open(false)
            .show(ui, |ui| self.teleop_panel(ui));
        egui::CollapsingHeader::new("Parameters")
            .default_open(false)
            .show(ui, |ui| self.params_panel(ui));
        egui::CollapsingHeader::new("Record / replay")
            .default_open(false)
            .show(ui, |ui| self.session_panel(ui));
        egui::CollapsingHeader::new("Rerun")
            .default_open(false)
            .show(ui, |ui| self.rerun_panel(ui));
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

    fn load_scenario(&mut self, sc: Scenario) {
        self.params = sc.robot.clone();
        self.formulation = sc.model.formulation;
        self.loads.clear();
        self.pins.clear();
        self.teleop_on = false;
        self.sim.send(SimMessage::LoadScenario(Box::new(sc)));
    }

    fn loads_editor(&mut self, ui: &mut egui::Ui) {
        let n = self.params.guiders;
        let mut changed = false;
        let mut remove = None;
        for (i, l) in self.loads.iter_mut().enumerate() {
            ui.horizontal(|ui| {
                changed |= ui.checkbox(&mut l.enabled, "").changed();
                ui.label("guider");
                changed |= ui
                    .add(egui::DragValue::new(&mut l.guider).range(1..=n.max(1)))
                    .changed();
                for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                    changed |= ui
                        .add(
                            egui::DragValue::new(&mut l.force[k])
                                .speed(0.05)
                                .prefix(format!("{axis} "))
                                .suffix(" N"),
                        )
                        .changed();
                }
                if ui.small_button("x").clicked() {
                    remove = Some(i);
                }
            });
        }
        if let Some(i) = remove {
            self.loads.remove(i);
            changed = true;
        }
        ui.horizontal(|ui| {
            if ui.button("Add load").clicked() {
                self.loads.push(Load {
                    guider: n.max(1),
                    force: [1.0, 0.0, 0.0],
                    enabled: false,
                });
                changed = true;
            }
            if ui.button("1 N at top (+x)").clicked() {
                self.loads.push(Load {
                    guider: n.max(1),
                    force: [1.0, 0.0, 0.0],
                    enabled: true,
                });
                changed = true;
            }
            if ui.button("2 N at top (+x)").clicked() {
                self.loads.push(Load {
                    guider: n.max(1),
                    force: [2.0, 0.0, 0.0],
                    enabled: true,
                });
                changed = true;
            }
        });
        if changed {
            self.sim.command(Command::Loads {
                loads: self.loads.clone(),
            });
        }
    }

    fn teleop_panel(&mut self, ui: &mut egui::Ui) {
        let was = self.teleop_on;
        ui.checkbox(&mut self.teleop_on, "Drive the tip to the target");
        if self.teleop_on && !was {
            if let Some(p) = &self.latest {
                let tip = p.observation.tip_in_world();
                self.teleop_target = [tip.x, tip.y, tip.z];
            }
            if self.teleop.is_none() {
                match TeleopWorker::spawn() {
                    Ok(w) => self.teleop = Some(w),
                    Err(e) => self.status = format!("cannot start the teleop solver: {e}"),
                }
            }
            self.last_teleop_request = None;
        }
        ui.label("Target (m, world); or drag the green marker in the view");
        ui.horizontal(|ui| {
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                ui.add(
                    egui::DragValue::new(&mut self.teleop_target[k])
                        .speed(0.001)
                        .prefix(format!("{axis} "))
                        .fixed_decimals(4),
                );
            }
        });
        if let Some(s) = &self.teleop_solution {
            if s.reachable {
                ui.label(format!(
                    "reached within {:.2} mm: F = {} N",
                    s.error * 1e3,
                    s.forces
                        .iter()
                        .map(|f| format!("{f:.2}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            } else {
                ui.colored_label(
                    Color32::from_rgb(230, 120, 0),
                    format!(
                        "out of reach: closest rest pose is {:.1} mm away (forces limited to 0..{:.0} N)",
                        s.error * 1e3,
                        self.options.max_force
                    ),
                );
            }
        }
        self.request_teleop();
    }

    fn request_teleop(&mut self) {
        if !self.teleop_on || self.last_teleop_request == Some(self.teleop_target) {
            return;
        }
        let (Some(w), Some(p)) = (&self.teleop, &self.latest) else {
            return;
        };
        let mut inputs = p.inputs.clone();
        inputs.motor_forces = Vec::new();
        w.request(TeleopRequest {
            target: self.teleop_target,
            model: (*p.model).clone(),
            inputs,
            max_force: self.options.max_force,
            guess: self.forces.clone(),
        });
        self.last_teleop_request = Some(self.teleop_target);
    }

    fn params_panel(&mut self, ui: &mut egui::Ui) {
        let p = &mut self.params;
        egui::Grid::new("params").num_columns(2).show(ui, |ui| {
            let row = |ui: &mut egui::Ui, name: &str, v: &mut f64, unit: &str, speed: f64| {
                ui.label(name);
                ui.add(
                    egui::DragValue::new(v)
                        .speed(speed)
                        .range(0.0..=f64::MAX)
                        .suffix(format!(" {unit}")),
                );
                ui.end_row();
            };
            row(
                ui,
                "bending stiffness EI",
                &mut p.bending_stiffness,
                "N·m²",
                0.001,
            );
            row(
                ui,
                "torsional stiffness GA",
                &mut p.torsional_stiffness,
                "N·m²",
                0.001,
            );
            row(
                ui,
                "linear stiffness K",
                &mut p.linear_stiffness,
                "N/m",
                10.0,
            );
            row(ui, "damping bending", &mut p.damping_bending, "", 0.001);
            row(ui, "damping rotation", &mut p.damping_rotation, "", 0.001);
            row(ui, "damping linear", &mut p.damping_linear, "", 0.001);
            row(ui, "friction η", &mut p.friction, "", 0.005);
            row(ui, "guider mass", &mut p.guider_mass, "kg", 0.001);
            row(ui, "inertia bending", &mut p.inertia_bending, "kg·m²", 1e-7);
            row(
                ui,
                "inertia rotation",
                &mut p.inertia_rotation,
                "kg·m²",
                1e-7,
            );
            row(
                ui,
                "cable circle D_c",
                &mut p.cable_circle_diameter,
                "m",
                0.0005,
            );
            row(ui, "segment length L0", &mut p.segment_length, "m", 0.0005);
            ui.label("guiders (on reset)");
            ui.add(egui::DragValue::new(&mut p.guiders).range(1..=200));
            ui.end_row();
        });
        ui.horizontal(|ui| {
            ui.label("formulation (on reset)");
            ui.selectable_value(&mut self.formulation, Formulation::Multibody, "multibody");
            ui.selectable_value(&mut self.formulation, Formulation::Paper, "paper");
        });
        ui.horizontal(|ui| {
            if ui.button("Apply live").clicked() {
                self.sim.command(Command::Params {
                    robot: Box::new(self.params.clone()),
                });
            }
            if ui.button("Apply and reset").clicked() {
                let mut sc = crate::sim::scenario::builtin("default")
                    .unwrap_or_else(|| Scenario::empty("app"));
                sc.name = "app".into();
                sc.robot = self.params.clone();
                sc.model.formulation = self.formulation;
                sc.actuation.clear();
                sc.external.clear();
                sc.lock.clear();
                self.loads.clear();
                self.pins.clear();
                self.sim.send(SimMessage::LoadScenario(Box::new(sc)));
                self.sim.command(Command::Forces {
                    forces: self.forces.clone(),
                });
            }
            if ui.button("Undo edits").clicked()
                && let Some(p) = &self.latest
            {
                self.params = p.robot.clone();
            }
        });
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.params_path);
            if ui.button("Save robot file").clicked() {
                let mut sc = Scenario::empty("saved from srcbot app");
                sc.robot = self.params.clone();
                sc.model.formulation = self.formulation;
                self.status = match sc.to_toml() {
                    Ok(text) => match std::fs::write(&self.params_path, text) {
                        Ok(()) => format!("saved {}", self.params_path),
                        Err(e) => format!("cannot write {}: {e}", self.params_path),
                    },
                    Err(e) => format!("cannot save the robot file: {e}"),
                };
            }
        });
    }

    fn session_panel(&mut self, ui: &mut egui::Ui) {
        if let Some(p) = &self.latest {
            ui.label(format!(
                "recording: {} commands over {} steps",
                p.recorded, p.step
            ));
        }
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.session_path);
        });
        ui.horizontal(|ui| {
            if ui.button("Save session").clicked() {
                self.status = match self.sim.take_session(Duration::from_secs(2)) {
                    Some(s) => match s.to_toml().map(|t| std::fs::write(&self.session_path, t)) {
                        Ok(Ok(())) => {
                            format!("saved {} ({} commands)", self.session_path, s.events.len())
                        }
                        Ok(Err(e)) => format!("cannot write {}: {e}", self.session_path),
                        Err(e) => format!("cannot save the session: {e}"),
                    },
                    None => "the sim thread did not answer".into(),
                };
            }
            if ui.button("Load session").clicked() {
                match Session::load(std::path::Path::new(&self.session_path)) {
                    Ok(s) => {
                        self.status =
                            format!("loaded {} ({} steps)", self.session_path, s.end_step);
                        self.scrub_step = 0;
                        self.replay = Some(s);
                    }
                    Err(e) => self.status = e.to_string(),
                }
            }
        });
        if let Some(s) = self.replay.clone() {
            let dt = s.scenario.sim.dt;
            ui.add(
                egui::Slider::new(&mut self.scrub_step, 0..=s.end_step)
                    .text("step")
                    .custom_formatter(move |v, _| format!("{:.3} s", v * dt)),
            );
            ui.horizontal(|ui| {
                if ui.button("Replay from here").clicked() {
                    self.sim.send(SimMessage::Replay {
                        session: Box::new(s.clone()),
                        step: self.scrub_step,
                        params: None,
                    });
                }
                if ui
                    .button("Re-run from here with the panel's parameters")
                    .clicked()
                {
                    self.sim.send(SimMessage::Replay {
                        session: Box::new(s.clone()),
                        step: self.scrub_step,
                        params: Some(Box::new(self.params.clone())),
                    });
                }
            });
        }
    }

    fn rerun_panel(&mut self, ui: &mut egui::Ui) {
        let recording = self.latest.as_ref().is_some_and(|p| p.recording);
        if let Some(n) = self.latest.as_ref().and_then(|p| p.recording_note.clone()) {
            ui.label(n);
        }
        ui.horizontal(|ui| {
            ui.label("log every");
            ui.add(
                egui::DragValue::new(&mut self.log_every)
                    .range(0.0..=1.0)
                    .speed(0.001)
                    .suffix(" s"),
            );
        });
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.rrd_path).desired_width(150.0));
            if !recording && ui.button("Start recording").clicked() {
                self.start_recording(crate::rr::Target::File(self.rrd_path.clone().into()));
            }
        });
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.rerun_url).desired_width(150.0));
            if !recording && ui.button("Stream to viewer").clicked() {
                let url =
                    (!self.rerun_url.trim().is_empty()).then(|| self.rerun_url.trim().to_string());
                self.start_recording(crate::rr::Target::Viewer(url));
            }
        });
        if recording && ui.button("Stop recording").clicked() {
            self.sim.send(SimMessage::Record(None));
        }
        ui.label(if recording {
            "recording…"
        } else {
            "not recording"
        });
    }

    /// Starts logging the run to rerun (file or viewer).
    pub fn start_recording(&mut self, target: crate::rr::Target) {
        let Some(p) = &self.latest else {
            return;
        };
        let options = crate::rr::RecorderOptions {
            log_every: self.log_every,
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

    fn readouts(&mut self, ui: &mut egui::Ui) {
        let Some(p) = self.latest.clone() else {
            return;
        };
        let o = &p.observation;
        ui.heading("Tip");
        let tip = o.tip_in_world();
        ui.monospace(format!(
            "x {:8.2} mm\ny {:8.2} mm\nz {:8.2} mm",
            tip.x * 1e3,
            tip.y * 1e3,
            tip.z * 1e3
        ));
        // Virtual single segment base → tip (eqs 1-8, 34).
        let (theta_v, phi_v, length_v) = virtual_segment(o);
        ui.monospace(format!(
            "θv {:7.2}°  φv {:7.2}°\nLv {:7.2} mm",
            theta_v.to_degrees(),
            phi_v.to_degrees(),
            length_v * 1e3
        ));
        ui.separator();
        ui.heading("Cables");
        let dc = p.robot.cable_circle_diameter;
        let eq8 = cable_lengths_eq8(theta_v, phi_v, length_v, dc);
        egui::Grid::new("cables").striped(true).show(ui, |ui| {
            ui.label("");
            ui.label("tension N");
            ui.label("length mm");
            ui.label("eq 8 mm");
            ui.end_row();
            for (k, l8) in eq8.iter().enumerate() {
                ui.label(format!("{}", k + 1));
                let at = |v: &[f64]| v.get(k).copied().unwrap_or(0.0);
                ui.monospace(format!("{:.2}", at(&o.cable_tension_top)));
                ui.monospace(format!("{:.2}", at(&o.cable_length) * 1e3));
                ui.monospace(format!("{:.2}", l8 * 1e3));
                ui.end_row();
            }
        });
        let j = jacobian_eq34(theta_v, phi_v, dc);
        let f = nalgebra::Vector3::from(
            crate::sim::model::first_three(&p.inputs.motor_forces).map(|x| x.max(0.0)),
        );
        let g = -(j * f);
        ui.label("Generalised forces (eq 34)");
        ui.monospace(format!(
            "τθ {:8.4} N·m\nτφ {:8.4} N·m\nfL {:8.3} N",
            g[0], g[1], g[2]
        ));
        ui.separator();
        ui.heading("Segments");
        egui::Grid::new("segments").striped(true).show(ui, |ui| {
            ui.label("");
            ui.label("θ °");
            ui.label("φ °");
            ui.label("L mm");
            ui.end_row();
            for (i, s) in o.segments.iter().enumerate() {
                ui.label(format!("{}", i + 1));
                ui.monospace(format!("{:.2}", s.theta.to_degrees()));
                ui.monospace(format!("{:.1}", s.phi.to_degrees()));
                ui.monospace(format!("{:.2}", s.length * 1e3));
                ui.end_row();
            }
        });
        ui.label(format!("energy {:.5} J", o.energy.total()));
    }

    fn plots(&mut self, ui: &mut egui::Ui) {
        self.plots_panel
            .ui(ui, &self.history, &mut self.plot_window, &self.measured);
    }

    /// Guider centres of the latest state, m, world.
    fn guider_centres(&self) -> Vec<Vec3> {
        self.latest
            .as_ref()
            .map(|p| {
                p.observation
                    .world_from_guider
                    .iter()
                    .map(|g| {
                        Vec3::new(
                            g.translation.x as f32,
                            g.translation.y as f32,
                            g.translation.z as f32,
                        )
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    fn viewport(&mut self, ui: &mut egui::Ui, texture: Option<egui::TextureId>) {
        let size = ui.available_size().max(EVec2::new(64.0, 64.0));
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        self.viewport_rect = Some(rect);
        let ppp = ui.pixels_per_point();
        self.viewport_px = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        match texture {
            Some(t) => {
                ui.painter().image(
                    t,
                    rect,
                    Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
            None => {
                ui.painter()
                    .rect_filled(rect, 0.0, Color32::from_rgb(40, 44, 52));
            }
        }
        let vsize = Vec2::new(rect.width(), rect.height());
        let local = |p: egui::Pos2| Vec2::new(p.x - rect.min.x, p.y - rect.min.y);

        // Press: pick a guider (or the teleop target), else orbit / pan.
        // Pick where the button went down (a drag starts only after the
        // pointer has moved a few pixels).
        let press = ui
            .input(|i| i.pointer.press_origin())
            .or_else(|| response.interact_pointer_pos());
        if response.drag_started()
            && let Some(pos) = press
        {
            let ray = camera::ray_through(&self.camera, local(pos), vsize);
            let primary = ui.input(|i| i.pointer.button_down(PointerButton::Primary));
            let target = Vec3::new(
                self.teleop_target[0] as f32,
                self.teleop_target[1] as f32,
                self.teleop_target[2] as f32,
            );
            self.drag = Some(if !primary {
                DragMode::Pan
            } else if self.teleop_on && camera::hit_sphere(&ray, target, 0.012).is_some() {
                DragMode::Target {
                    plane_point: target,
                }
            } else if let Some(i) = camera::pick(&ray, &self.guider_centres(), GUIDER_RADIUS) {
                let c = self.guider_centres()[i];
                DragMode::Guider(GuiderDrag {
                    guider: i + 1,
                    plane_point: c,
                    anchor: c,
                })
            } else {
                DragMode::Orbit
            });
        }
        if response.dragged() {
            let delta = response.drag_delta();
            let pos = response.interact_pointer_pos();
            match &mut self.drag {
                Some(DragMode::Orbit) => {
                    camera::orbit(&mut self.camera, Vec2::new(delta.x, delta.y))
                }
                Some(DragMode::Pan) => {
                    camera::pan(&mut self.camera, Vec2::new(delta.x, delta.y), vsize.y)
                }
                Some(DragMode::Guider(g)) => {
                    if let Some(pos) = pos {
                        let ray = camera::ray_through(&self.camera, local(pos), vsize);
                        if let Some(a) = camera::on_drag_plane(&self.camera, &ray, g.plane_point) {
                            g.anchor = a;
                        }
                    }
                    let g = *g;
                    self.sim.command(Command::Drag {
                        spring: Some(drag_spring(&g)),
                    });
                }
                Some(DragMode::Target { plane_point }) => {
                    if let Some(pos) = pos {
                        let ray = camera::ray_through(&self.camera, local(pos), vsize);
                        if let Some(a) = camera::on_drag_plane(&self.camera, &ray, *plane_point) {
                            self.teleop_target = [a.x as f64, a.y as f64, a.z as f64];
                        }
                    }
                    self.request_teleop();
                }
                None => {}
            }
        }
        if response.drag_stopped() {
            if let Some(DragMode::Guider(g)) = self.drag {
                let pin = ui.input(|i| i.modifiers.shift);
                if pin {
                    self.pins.push(drag_spring(&g));
                    self.sim.command(Command::Pins {
                        springs: self.pins.clone(),
                    });
                }
                self.sim.command(Command::Drag { spring: None });
            }
            self.drag = None;
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                camera::zoom(&mut self.camera, scroll / 50.0);
            }
        }

        // Overlay: force magnitudes next to their arrows, the tip pose.
        if let Some(p) = &self.latest {
            let painter = ui.painter_at(rect);
            for e in &p.inputs.external {
                let Some(g) = p.observation.world_from_guider.get(e.guider - 1) else {
                    continue;
                };
                let origin = Vec3::new(
                    g.translation.x as f32,
                    g.translation.y as f32,
                    g.translation.z as f32,
                );
                let f = Vec3::new(e.force[0] as f32, e.force[1] as f32, e.force[2] as f32);
                let tip = origin + f * SceneOptions::default().force_scale;
                if let Some(px) = camera::project(&self.camera, tip, vsize) {
                    painter.text(
                        rect.min + EVec2::new(px.x + 6.0, px.y),
                        Align2::LEFT_CENTER,
                        format!("{:.2} N", f.length()),
                        FontId::proportional(14.0),
                        Color32::from_rgb(255, 200, 80),
                    );
                }
            }
            let tip = p.observation.tip_in_world();
            painter.text(
                rect.left_bottom() + EVec2::new(8.0, -8.0),
                Align2::LEFT_BOTTOM,
                format!(
                    "tip  x {:.1}  y {:.1}  z {:.1} mm{}",
                    tip.x * 1e3,
                    tip.y * 1e3,
                    tip.z * 1e3,
                    if p.controls.lock { "   RIGID" } else { "" }
                ),
                FontId::monospace(14.0),
                Color32::WHITE,
            );
        }
    }

    /// The 3D scene to draw this frame.
    pub fn scene(&self) -> Option<Scene> {
        let p = self.latest.as_ref()?;
        let highlighted = match self.drag {
            Some(DragMode::Guider(g)) => Some(g.guider),
            _ => None,
        };
        let opts = SceneOptions {
            highlighted_guider: highlighted,
            ..SceneOptions::default()
        };
        let mut scene = build_scene(&p.model, &p.observation, &p.inputs, &opts);
        self.measured.add_to_scene(&mut scene, p);
        if let Some(DragMode::Guider(g)) = self.drag {
            scene.targets.push(TargetMarker {
                position: g.anchor,
                radius: 0.005,
                color: [0.95, 0.85, 0.2, 1.0],
            });
        }
        for s in &self.pins {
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
        if self.teleop_on {
            scene.targets.push(TargetMarker {
                position: Vec3::new(
                    self.teleop_target[0] as f32,
                    self.teleop_target[1] as f32,
                    self.teleop_target[2] as f32,
                ),
                radius: 0.008,
                color: if self.teleop_solution.as_ref().is_none_or(|s| s.reachable) {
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
                self.drag = Some(DragMode::Guider(g));
                self.sim.command(Command::Drag {
                    spring: Some(drag_spring(&g)),
                });
            }
            None => {
                self.drag = None;
                self.sim.command(Command::Drag { spring: None });
            }
        }
    }
}

/// The spring of a guider drag (the drag force law, see [`Spring`]).
pub fn drag_spring(g: &GuiderDrag) -> Spring {
    Spring {
        guider: g.guider,
        anchor_in_world: [g.anchor.x as f64, g.anchor.y as f64, g.anchor.z as f64],
        stiffness: DRAG_STIFFNESS,
        max_force: DRAG_MAX_FORCE,
    }
}

/// The virtual single segment from the base to the tip (θv, φv, Lv): bending
/// angle and plane of the tip frame's z axis, and the total arc length.
pub fn virtual_segment(o: &crate::sim::Observation) -> (f64, f64, f64) {
    let Some(top) = o.world_from_guider.last() else {
        return (0.0, 0.0, 0.0);
    };
    let z = top.rotation.column(2);
    let theta = z[2].clamp(-1.0, 1.0).acos();
    let phi = if theta < 1e-12 { 0.0 } else { z[1].atan2(z[0]) };
    let length = o.segments.iter().map(|s| s.length).sum();
    (theta, phi, length)
}
