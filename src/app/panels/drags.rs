//! The mouse-drags panel: how to drag, and the springs pinned so far (the
//! drags themselves happen in the [`super::viewport`]).

use super::Intent;
use crate::app::driver::Spring;

/// The pinned drag springs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DragsPanel {
    pub pins: Vec<Spring>,
}

impl DragsPanel {
    pub fn ui(&mut self, ui: &mut egui::Ui) -> Vec<Intent> {
        let mut out = Vec::new();
        ui.label("Drag a guider: a spring pulls it to the cursor. Hold Shift on release to pin it. Right/middle drag pans, wheel zooms.");
        ui.label(format!("{} pinned", self.pins.len()));
        if ui.button("Clear pins").clicked() {
            out.push(Intent::ClearPins);
        }
        out
    }
}
