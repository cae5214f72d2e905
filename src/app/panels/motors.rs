//! The motors panel: one force slider per cable, the preset, and the lock
//! button (rigid ↔ continuum).

use super::{Intent, PanelContext};

/// The motors panel's state.
#[derive(Clone, Debug, PartialEq)]
pub struct MotorsPanel {
    /// Slider values, N: one per cable.
    pub forces: Vec<f64>,
    /// Upper end of the sliders, N.
    pub max_force: f64,
    /// The preset shown in the combo box.
    pub preset: String,
}

impl MotorsPanel {
    /// Three sliders at 0 N up to `max_force`, showing `preset`.
    pub fn new(max_force: f64, preset: &str) -> MotorsPanel {
        MotorsPanel {
            forces: vec![0.0; 3],
            max_force,
            preset: preset.to_string(),
        }
    }

    pub fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext) -> Vec<Intent> {
        let mut out = Vec::new();
        ui.heading("Motors");
        let max = self.max_force;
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
            out.push(Intent::SetForces {
                forces: self.forces.clone(),
                stop_teleop: true,
            });
        }
        ui.horizontal(|ui| {
            if ui.button("Zero forces").clicked() {
                self.forces.iter_mut().for_each(|f| *f = 0.0);
                out.push(Intent::SetForces {
                    forces: self.forces.clone(),
                    stop_teleop: false,
                });
            }
            ui.label("max");
            ui.add(
                egui::DragValue::new(&mut self.max_force)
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
                            out.push(Intent::LoadScenario(Box::new(sc)));
                        }
                    }
                }
            });

        ui.separator();
        let (commanded, engaged) = ctx
            .latest
            .as_ref()
            .map(|p| {
                (
                    p.controls.lock,
                    p.observation.locked.iter().filter(|l| **l).count(),
                )
            })
            .unwrap_or((false, 0));
        let n = ctx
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
            out.push(Intent::SetLock(!commanded));
        }
        ui.label(format!("locks engaged: {engaged} of {n} chambers"));
        if commanded && engaged < n {
            ui.small("a chamber locks once compressed to the lock gap: pull all three cables");
        }
        out
    }
}
