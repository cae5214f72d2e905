//! The bottom panel's plots: bending angles, tip position, cable tensions,
//! energy and (with a measured run) the residual, each with its time axis
//! (t in s) and its quantity's unit on the other. Each plot's legend is a row
//! of coloured names above it, never over the curves; a row of toggles
//! chooses which plots share the panel's width, so one plot can take all of
//! it.

use std::collections::VecDeque;

use egui_plot::{Line, Plot, PlotPoints};

use super::colors::series_color;
use super::measured::MeasuredPanel;
use super::sim_thread::Sample;

/// Which plots are shown.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotsPanel {
    /// Bending angles, tip, tensions, energy, residual.
    pub show: [bool; 5],
}

impl Default for PlotsPanel {
    fn default() -> Self {
        Self {
            show: [true, true, true, true, true],
        }
    }
}

const NAMES: [&str; 5] = ["bending θ", "tip", "tensions", "energy", "residual"];

/// A legend row: the series names in their colours.
fn legend(ui: &mut egui::Ui, title: &str, names: &[String]) {
    ui.horizontal(|ui| {
        ui.label(title);
        for (k, n) in names.iter().enumerate() {
            ui.colored_label(series_color(k), n);
        }
    });
}

impl PlotsPanel {
    /// Draws the plots of `history` over the last `window` seconds (editable).
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        history: &VecDeque<Sample>,
        window: &mut f64,
        measured: &MeasuredPanel,
    ) {
        let has_residual = measured.run.is_some();
        ui.horizontal(|ui| {
            ui.label("window");
            ui.add(egui::DragValue::new(window).range(0.5..=120.0).suffix(" s"));
            ui.separator();
            ui.label("show");
            for (k, name) in NAMES.iter().enumerate() {
                if k == 4 && !has_residual {
                    continue;
                }
                ui.toggle_value(&mut self.show[k], *name);
            }
            if has_residual {
                ui.separator();
                // Here rather than in the residual plot's legend row, which
                // has the width of one plot only.
                ui.label(match measured.rmse_mm() {
                    Some(r) => format!("residual RMSE so far {r:.2} mm"),
                    None => "residual RMSE so far: none yet".into(),
                });
            }
        });
        let t_end = history.back().map_or(0.0, |s| s.t);
        let t0 = t_end - *window;
        let h: Vec<&Sample> = history.iter().filter(|s| s.t >= t0).collect();
        let visible: Vec<usize> = (0..5)
            .filter(|&k| self.show[k] && (k < 4 || has_residual))
            .collect();
        if visible.is_empty() {
            ui.label("no plot chosen");
            return;
        }
        let legend_h = 22.0;
        let height = (ui.available_height() - 8.0 - legend_h).max(60.0);
        let width = (ui.available_width() / visible.len() as f32 - 8.0).max(80.0);
        let series = |f: &dyn Fn(&Sample) -> f64| -> PlotPoints<'static> {
            h.iter().map(|s| [s.t, f(s)]).collect::<Vec<_>>().into()
        };
        ui.horizontal(|ui| {
            for k in visible {
                match k {
                    0 => {
                        let n = h.first().map_or(0, |s| s.theta.len());
                        ui.vertical(|ui| {
                            let names: Vec<String> =
                                (0..n).map(|i| format!("θ{}", i + 1)).collect();
                            legend(ui, "θ (°):", &names);
                            Plot::new("bend")
                                .width(width)
                                .height(height)
                                .x_axis_label("t (s)")
                                .y_axis_label("θ (°)")
                                .show(ui, |pu| {
                                    for (i, name) in names.iter().enumerate() {
                                        pu.line(
                                            Line::new(
                                                name.clone(),
                                                series(&|s: &Sample| {
                                                    s.theta
                                                        .get(i)
                                                        .copied()
                                                        .unwrap_or(0.0)
                                                        .to_degrees()
                                                }),
                                            )
                                            .color(series_color(i)),
                                        );
                                    }
                                });
                        });
                    }
                    1 => {
                        ui.vertical(|ui| {
                            let names: Vec<String> =
                                ["x", "y", "z"].iter().map(|s| s.to_string()).collect();
                            legend(ui, "tip (mm):", &names);
                            Plot::new("tip")
                                .width(width)
                                .height(height)
                                .x_axis_label("t (s)")
                                .y_axis_label("tip (mm)")
                                .show(ui, |pu| {
                                    for (a, name) in names.iter().enumerate() {
                                        pu.line(
                                            Line::new(
                                                name.clone(),
                                                series(&|s: &Sample| s.tip_in_world[a] * 1e3),
                                            )
                                            .color(series_color(a)),
                                        );
                                    }
                                });
                        });
                    }
                    2 => {
                        let n = h.first().map_or(0, |s| s.tension.len());
                        ui.vertical(|ui| {
                            let names: Vec<String> =
                                (0..n).map(|c| format!("T{}", c + 1)).collect();
                            legend(ui, "tension (N):", &names);
                            Plot::new("tension")
                                .width(width)
                                .height(height)
                                .x_axis_label("t (s)")
                                .y_axis_label("tension (N)")
                                .show(ui, |pu| {
                                    for (c, name) in names.iter().enumerate() {
                                        pu.line(
                                            Line::new(
                                                name.clone(),
                                                series(&|s: &Sample| {
                                                    s.tension.get(c).copied().unwrap_or(0.0)
                                                }),
                                            )
                                            .color(series_color(c)),
                                        );
                                    }
                                });
                        });
                    }
                    3 => {
                        ui.vertical(|ui| {
                            legend(ui, "energy (J):", &["E".to_string()]);
                            Plot::new("energy")
                                .width(width)
                                .height(height)
                                .x_axis_label("t (s)")
                                .y_axis_label("energy (J)")
                                .show(ui, |pu| {
                                    pu.line(
                                        Line::new("E", series(&|s: &Sample| s.energy))
                                            .color(series_color(0)),
                                    );
                                });
                        });
                    }
                    _ => measured.plot(ui, width, height + legend_h, t0),
                }
            }
        });
    }
}
