//! The rerun panel: where to log the run (an `.rrd` file or a viewer) and
//! how often.

use super::{Intent, PanelContext};
use crate::rr::Target;

/// The rerun panel's state.
#[derive(Clone, Debug, PartialEq)]
pub struct RerunPanel {
    /// The recording file.
    pub rrd_path: String,
    /// The viewer's address.
    pub url: String,
    /// Log one frame per this much sim time, s.
    pub log_every: f64,
}

impl Default for RerunPanel {
    fn default() -> Self {
        Self {
            rrd_path: "srcbot.rrd".into(),
            url: crate::rr::DEFAULT_URL.into(),
            log_every: crate::rr::DEFAULT_LOG_EVERY,
        }
    }
}

impl RerunPanel {
    pub fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext) -> Vec<Intent> {
        let mut out = Vec::new();
        let recording = ctx.latest.as_ref().is_some_and(|p| p.recording);
        if let Some(n) = ctx.latest.as_ref().and_then(|p| p.recording_note.clone()) {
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
                out.push(Intent::StartRecording(Target::File(
                    self.rrd_path.clone().into(),
                )));
            }
        });
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.url).desired_width(150.0));
            if !recording && ui.button("Stream to viewer").clicked() {
                let url = (!self.url.trim().is_empty()).then(|| self.url.trim().to_string());
                out.push(Intent::StartRecording(Target::Viewer(url)));
            }
        });
        if recording && ui.button("Stop recording").clicked() {
            out.push(Intent::StopRecording);
        }
        ui.label(if recording {
            "recording…"
        } else {
            "not recording"
        });
        out
    }
}
