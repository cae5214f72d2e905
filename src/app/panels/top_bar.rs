//! The top bar: run / pause / step / reset, the speed control, sim time and
//! timing, and the status line.

use std::time::Instant;

use egui::Color32;

use super::{Intent, PanelContext};
use crate::app::sim_thread::Speed;

/// The top bar's state: the speed control and the frame timing it shows.
#[derive(Clone, Debug, Default)]
pub struct TopBar {
    /// Speed control.
    pub speed: Speed,
    /// Frames per second, smoothed.
    pub fps: f64,
    last_frame: Option<Instant>,
}

impl TopBar {
    /// Counts a frame (call once per frame) for the fps figure.
    pub fn frame(&mut self) {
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
    }

    /// Draws the bar; `status` is the app's last message.
    pub fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext, status: &str) -> Vec<Intent> {
        let mut out = Vec::new();
        ui.horizontal_wrapped(|ui| {
            let mut paused = ctx.paused;
            let label = if paused { "Run" } else { "Pause" };
            if ui.button(label).clicked() {
                paused = !paused;
                out.push(Intent::SetPaused(paused));
            }
            if ui.add_enabled(paused, egui::Button::new("Step")).clicked() {
                out.push(Intent::SingleStep);
            }
            if ui.button("Reset").clicked() {
                out.push(Intent::Reset);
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
                out.push(Intent::SetSpeed(self.speed));
            }
            ui.separator();
            if let Some(p) = &ctx.latest {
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
            if !status.is_empty() {
                ui.separator();
                ui.label(status);
            }
        });
        out
    }
}
