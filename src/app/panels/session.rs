//! The record / replay panel: the session file, and a loaded session
//! scrubbed and replayed from any step.

use std::path::PathBuf;

use super::{Intent, PanelContext};
use crate::app::driver::Session;

/// The record / replay panel's state.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionPanel {
    /// The session file to save to and load from.
    pub path: String,
    /// The loaded session.
    pub replay: Option<Session>,
    /// The step a replay starts from.
    pub scrub_step: u64,
}

impl Default for SessionPanel {
    fn default() -> Self {
        Self {
            path: "session.toml".into(),
            replay: None,
            scrub_step: 0,
        }
    }
}

impl SessionPanel {
    /// Shows `session`, loaded from a file, scrubbed to its start.
    pub fn loaded(&mut self, session: Session) {
        self.scrub_step = 0;
        self.replay = Some(session);
    }

    pub fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext) -> Vec<Intent> {
        let mut out = Vec::new();
        if let Some(p) = &ctx.latest {
            ui.label(format!(
                "recording: {} commands over {} steps",
                p.recorded, p.step
            ));
        }
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.path);
        });
        ui.horizontal(|ui| {
            if ui.button("Save session").clicked() {
                out.push(Intent::SaveSession(PathBuf::from(&self.path)));
            }
            if ui.button("Load session").clicked() {
                out.push(Intent::LoadSession(PathBuf::from(&self.path)));
            }
        });
        if let Some(s) = self.replay.clone() {
            let dt = s.scenario.sim.integration.dt;
            ui.add(
                egui::Slider::new(&mut self.scrub_step, 0..=s.end_step)
                    .text("step")
                    .custom_formatter(move |v, _| format!("{:.3} s", v * dt)),
            );
            ui.horizontal(|ui| {
                if ui.button("Replay from here").clicked() {
                    out.push(Intent::Replay {
                        session: Box::new(s.clone()),
                        step: self.scrub_step,
                        with_params: false,
                    });
                }
                if ui
                    .button("Re-run from here with the panel's parameters")
                    .clicked()
                {
                    out.push(Intent::Replay {
                        session: Box::new(s.clone()),
                        step: self.scrub_step,
                        with_params: true,
                    });
                }
            });
        }
        out
    }
}
