//! The parameters panel: a draft of the robot's parameters, applied live or
//! on a reset, and saved as a robot file.

use std::path::PathBuf;

use super::{Intent, PanelContext};
use crate::sim::{Formulation, RobotParams, Scenario};

/// The parameters panel's state.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamsPanel {
    /// The draft the fields edit.
    pub draft: RobotParams,
    /// Formulation for the next reset.
    pub formulation: Formulation,
    /// The robot file "Save robot file" writes.
    pub path: String,
    /// Whether the draft has taken the sim's robot yet.
    seeded: bool,
}

impl Default for ParamsPanel {
    fn default() -> Self {
        Self {
            draft: RobotParams::default(),
            formulation: Formulation::default(),
            path: "robot.toml".into(),
            seeded: false,
        }
    }
}

impl ParamsPanel {
    /// Takes `robot` as the draft, the first time only (the sim's robot at
    /// start).
    pub fn seed(&mut self, robot: &RobotParams) {
        if !self.seeded {
            self.draft = robot.clone();
            self.seeded = true;
        }
    }

    /// The scenario "Apply and reset" starts: the built-in default with the
    /// draft robot and formulation, nothing scheduled.
    pub fn reset_scenario(&self) -> Scenario {
        let mut sc =
            crate::sim::scenario::builtin("default").unwrap_or_else(|| Scenario::empty("app"));
        sc.name = "app".into();
        sc.robot = self.draft.clone();
        sc.model.formulation = self.formulation;
        sc.actuation.clear();
        sc.external.clear();
        sc.lock.clear();
        sc
    }

    /// The scenario a robot file holds: the draft robot and formulation.
    pub fn robot_file(&self) -> Scenario {
        let mut sc = Scenario::empty("saved from srcbot app");
        sc.robot = self.draft.clone();
        sc.model.formulation = self.formulation;
        sc
    }

    pub fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext) -> Vec<Intent> {
        let mut out = Vec::new();
        let p = &mut self.draft;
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
                out.push(Intent::ApplyParams(Box::new(self.draft.clone())));
            }
            if ui.button("Apply and reset").clicked() {
                out.push(Intent::ResetWith(Box::new(self.reset_scenario())));
            }
            if ui.button("Undo edits").clicked()
                && let Some(p) = &ctx.latest
            {
                self.draft = p.robot.clone();
            }
        });
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.path);
            if ui.button("Save robot file").clicked() {
                out.push(Intent::SaveRobotFile {
                    path: PathBuf::from(&self.path),
                    scenario: Box::new(self.robot_file()),
                });
            }
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;

    use super::*;

    #[test]
    fn save_robot_file_asks_for_the_draft_and_writes_nothing() {
        let dir = std::env::temp_dir().join(format!("srcbot-params-panel-{}", std::process::id()));
        let path = dir.join("robot.toml");
        let mut panel = ParamsPanel {
            path: path.display().to_string(),
            ..ParamsPanel::default()
        };
        panel.draft.guiders = 7;
        // The panel's fields have labels beside them, not accesskit names:
        // no accessibility check here.
        let mut h = Harness::builder()
            .with_accessibility_check(false)
            .build_ui_state(
                |ui, s: &mut (ParamsPanel, Vec<Intent>)| {
                    let asked = s.0.ui(ui, &PanelContext::default());
                    s.1.extend(asked);
                },
                (panel, Vec::new()),
            );
        h.get_by_label("Save robot file").click();
        h.run_steps(2);
        let asked = &h.state().1;
        assert!(
            matches!(
                asked.as_slice(),
                [Intent::SaveRobotFile { path: p, scenario }]
                    if *p == path && scenario.robot.guiders == 7
            ),
            "{asked:?}"
        );
        assert!(!dir.exists(), "the panel itself writes nothing");
    }
}
