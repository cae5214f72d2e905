//! The task-space teleop panel: the tip's target and the solver's answer
//! (the solver itself runs in [`crate::app::teleop`], started by the
//! controller).

use std::sync::Arc;

use egui::Color32;

use super::{Intent, PanelContext};
use crate::app::teleop::TeleopSolution;

/// The teleop panel's state.
#[derive(Clone, Debug, PartialEq)]
pub struct TeleopPanel {
    /// Drive the tip to the target.
    pub on: bool,
    /// The target, m, world.
    pub target: [f64; 3],
    /// The solver's newest answer.
    pub solution: Option<Arc<TeleopSolution>>,
}

impl Default for TeleopPanel {
    fn default() -> Self {
        Self {
            on: false,
            target: [0.0, 0.0, 0.28],
            solution: None,
        }
    }
}

impl TeleopPanel {
    pub fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext) -> Vec<Intent> {
        let mut out = Vec::new();
        let was = self.on;
        ui.checkbox(&mut self.on, "Drive the tip to the target");
        if self.on && !was {
            if let Some(p) = &ctx.latest {
                let tip = p.observation.tip_in_world();
                self.target = [tip.x, tip.y, tip.z];
            }
            out.push(Intent::StartTeleop);
        }
        ui.label("Target (m, world); or drag the green marker in the view");
        ui.horizontal(|ui| {
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                ui.add(
                    egui::DragValue::new(&mut self.target[k])
                        .speed(0.001)
                        .prefix(format!("{axis} "))
                        .fixed_decimals(4),
                );
            }
        });
        if let Some(s) = &self.solution {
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
                        ctx.max_force
                    ),
                );
            }
        }
        out.push(Intent::SolveTeleop);
        out
    }
}
