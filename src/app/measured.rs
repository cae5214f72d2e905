//! The measured-run panel: open a file, show or hide the ghost, the RMSE and
//! the residual plot, fed by the sim thread's
//! [`super::comparator::Comparator`].

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::Receiver;

use super::colors::series_color;
use super::comparator::{Comparator, MeasuredRun, ResidualPoint, ResidualStatus};
use super::sim_thread::Published;
use crate::slot::Latest;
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
/// series received from the sim thread's [`Comparator`].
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
    /// What the comparator has compared so far.
    pub status: Option<ResidualStatus>,
    /// Residual series per measured guider: (t s, error mm).
    pub series: Vec<VecDeque<[f64; 2]>>,
    /// The time slider's value, s.
    pub seek_to: f64,
    points: Option<Receiver<ResidualPoint>>,
    slot: Option<Arc<Latest<ResidualStatus>>>,
    /// A run was just attached: the app opens the panel once.
    reveal: bool,
    /// From an open report: where the nominal model leaves the noise, s,
    /// marked in the residual plot.
    pub onset: Option<f64>,
    /// From an open report: the windows it leaves unexplained, s, shaded.
    pub unexplained: Vec<(f64, f64)>,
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
            onset: None,
            unexplained: Vec::new(),
        }
    }
}

/// Colour of the measured ghost (translucent orange).
pub const GHOST_COLOR: [f32; 4] = [0.95, 0.45, 0.1, 0.45];
/// Colour of the lines from measured to simulated guiders (opaque red).
pub const LINE_COLOR: [f32; 4] = [0.85, 0.1, 0.1, 1.0];

impl MeasuredPanel {
    /// Loads `path` for a robot of `guiders` guiders; on success the comparator
    /// to send to the sim thread. On failure the panel keeps its old run and
    /// shows the error.
    pub fn open(
        &mut self,
        path: &Path,
        guiders: usize,
    ) -> Result<Comparator, crate::discrepancy::MeasuredError> {
        match MeasuredRun::load(path, guiders) {
            Ok(run) => Ok(self.attach(Arc::new(run))),
            Err(e) => {
                self.error = Some(e.to_string());
                Err(e)
            }
        }
    }

    /// Shows `run` and returns the comparator for the sim thread.
    pub fn attach(&mut self, run: Arc<MeasuredRun>) -> Comparator {
        let (comparator, rx, slot) = Comparator::new(run.clone());
        self.path = run.name.clone();
        self.series = vec![VecDeque::new(); run.guiders().len()];
        self.run = Some(run);
        self.error = None;
        self.status = None;
        self.points = Some(rx);
        self.slot = Some(slot);
        self.reveal = true;
        // A plain measured run has no report's onset or windows; a report
        // sets them after attaching its run.
        self.onset = None;
        self.unexplained.clear();
        comparator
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

    /// Pulls the comparator's status and new points.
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
                    ui.colored_label(series_color(k), format!("g{g}"));
                }
            });
            egui_plot::Plot::new("residual")
                .width(width)
                .height((height - 20.0).max(40.0))
                .x_axis_label("t (s)")
                .y_axis_label("error (mm)")
                .include_y(0.0)
                .show(ui, |pu| {
                    for (a, b) in &self.unexplained {
                        pu.span(
                            egui_plot::Span::new("unexplained", *a..=*b)
                                .fill(egui::Color32::from_rgba_unmultiplied(220, 60, 60, 40)),
                        );
                    }
                    if let Some(t) = self.onset {
                        pu.vline(
                            egui_plot::VLine::new("onset", t)
                                .color(egui::Color32::from_rgb(140, 0, 0))
                                .width(2.0),
                        );
                    }
                    for (k, (g, s)) in guiders.iter().zip(&self.series).enumerate() {
                        let pts: Vec<[f64; 2]> =
                            s.iter().filter(|p| p[0] >= t_min).copied().collect();
                        pu.line(egui_plot::Line::new(format!("g{g}"), pts).color(series_color(k)));
                    }
                });
        });
    }
}
