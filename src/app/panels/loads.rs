//! The external-force editor: loads on guiders, each switched on or off.

use super::Intent;
use crate::app::driver::Load;

/// The loads the editor shows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadsPanel {
    pub list: Vec<Load>,
}

impl LoadsPanel {
    /// Draws the editor for a robot of `guiders` guiders.
    pub fn ui(&mut self, ui: &mut egui::Ui, guiders: usize) -> Vec<Intent> {
        let n = guiders;
        let mut changed = false;
        let mut remove = None;
        for (i, l) in self.list.iter_mut().enumerate() {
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
            self.list.remove(i);
            changed = true;
        }
        ui.horizontal(|ui| {
            if ui.button("Add load").clicked() {
                self.list.push(Load {
                    guider: n.max(1),
                    force: [1.0, 0.0, 0.0],
                    enabled: false,
                });
                changed = true;
            }
            if ui.button("1 N at top (+x)").clicked() {
                self.list.push(Load {
                    guider: n.max(1),
                    force: [1.0, 0.0, 0.0],
                    enabled: true,
                });
                changed = true;
            }
            if ui.button("2 N at top (+x)").clicked() {
                self.list.push(Load {
                    guider: n.max(1),
                    force: [2.0, 0.0, 0.0],
                    enabled: true,
                });
                changed = true;
            }
        });
        if changed {
            vec![Intent::SetLoads(self.list.clone())]
        } else {
            Vec::new()
        }
    }
}
