//! The 3D viewport: the scene texture, the camera (orbit, pan, zoom), drags
//! of a guider (a spring toward the cursor, pinned with Shift) or of the
//! teleop target, and the overlay text (force magnitudes, the tip pose).

use egui::{Align2, Color32, FontId, PointerButton, Rect, Sense, Vec2 as EVec2, pos2};
use glam::{Vec2, Vec3};

use super::{Intent, PanelContext};
use crate::app::camera;
use crate::app::driver::{DRAG_MAX_FORCE, DRAG_STIFFNESS, Spring};
use crate::app::sim_thread::Published;
use crate::render::OrbitCamera;
use crate::viz::{GUIDER_RADIUS, SceneOptions};

/// A drag in progress on a guider.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuiderDrag {
    /// Guider, 1-based.
    pub guider: usize,
    /// The point the drag plane passes through (the guider at press), m.
    pub plane_point: Vec3,
    /// Current anchor under the cursor, m.
    pub anchor: Vec3,
}

/// What a viewport drag does.
#[derive(Clone, Copy, Debug, PartialEq)]
enum DragMode {
    Orbit,
    Pan,
    Guider(GuiderDrag),
    Target { plane_point: Vec3 },
}

/// The viewport's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Viewport {
    pub camera: OrbitCamera,
    /// Size in physical pixels (the window layer renders the scene at this
    /// size).
    pub px: [u32; 2],
    /// The rectangle in points, last frame.
    pub rect: Option<Rect>,
    drag: Option<DragMode>,
}

impl Default for Viewport {
    fn default() -> Self {
        Self {
            camera: OrbitCamera::default(),
            px: [800, 600],
            rect: None,
            drag: None,
        }
    }
}

/// Guider centres of `p`, m, world.
fn guider_centres(p: Option<&Published>) -> Vec<Vec3> {
    p.map(|p| {
        p.observation
            .world_from_guider
            .iter()
            .map(|g| {
                Vec3::new(
                    g.translation.x as f32,
                    g.translation.y as f32,
                    g.translation.z as f32,
                )
            })
            .collect()
    })
    .unwrap_or_default()
}

impl Viewport {
    /// The guider drag in progress, if any.
    pub fn guider_drag(&self) -> Option<GuiderDrag> {
        match self.drag {
            Some(DragMode::Guider(g)) => Some(g),
            _ => None,
        }
    }

    /// Starts (Some) or ends (None) a guider drag without the mouse.
    pub fn set_guider_drag(&mut self, g: Option<GuiderDrag>) {
        self.drag = g.map(DragMode::Guider);
    }

    /// Draws the view: `texture` holds the scene rendered at [`Viewport::px`]
    /// (None: a placeholder); `teleop_target` is the teleop target while
    /// teleop is on (m, world), which a drag can move.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        ctx: &PanelContext,
        texture: Option<egui::TextureId>,
        teleop_target: Option<[f64; 3]>,
    ) -> Vec<Intent> {
        let mut out = Vec::new();
        let size = ui.available_size().max(EVec2::new(64.0, 64.0));
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        self.rect = Some(rect);
        let ppp = ui.pixels_per_point();
        self.px = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        match texture {
            Some(t) => {
                ui.painter().image(
                    t,
                    rect,
                    Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
            None => {
                ui.painter()
                    .rect_filled(rect, 0.0, Color32::from_rgb(40, 44, 52));
            }
        }
        let vsize = Vec2::new(rect.width(), rect.height());
        let local = |p: egui::Pos2| Vec2::new(p.x - rect.min.x, p.y - rect.min.y);

        // Press: pick a guider (or the teleop target), else orbit / pan.
        // Pick where the button went down (a drag starts only after the
        // pointer has moved a few pixels).
        let press = ui
            .input(|i| i.pointer.press_origin())
            .or_else(|| response.interact_pointer_pos());
        if response.drag_started()
            && let Some(pos) = press
        {
            let ray = camera::ray_through(&self.camera, local(pos), vsize);
            let primary = ui.input(|i| i.pointer.button_down(PointerButton::Primary));
            let centres = guider_centres(ctx.latest.as_deref());
            let target = teleop_target
                .map(|t| Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32))
                .filter(|t| camera::hit_sphere(&ray, *t, 0.012).is_some());
            self.drag = Some(if !primary {
                DragMode::Pan
            } else if let Some(target) = target {
                DragMode::Target {
                    plane_point: target,
                }
            } else if let Some(i) = camera::pick(&ray, &centres, GUIDER_RADIUS) {
                let c = centres[i];
                DragMode::Guider(GuiderDrag {
                    guider: i + 1,
                    plane_point: c,
                    anchor: c,
                })
            } else {
                DragMode::Orbit
            });
        }
        if response.dragged() {
            let delta = response.drag_delta();
            let pos = response.interact_pointer_pos();
            match &mut self.drag {
                Some(DragMode::Orbit) => {
                    camera::orbit(&mut self.camera, Vec2::new(delta.x, delta.y))
                }
                Some(DragMode::Pan) => {
                    camera::pan(&mut self.camera, Vec2::new(delta.x, delta.y), vsize.y)
                }
                Some(DragMode::Guider(g)) => {
                    if let Some(pos) = pos {
                        let ray = camera::ray_through(&self.camera, local(pos), vsize);
                        if let Some(a) = camera::on_drag_plane(&self.camera, &ray, g.plane_point) {
                            g.anchor = a;
                        }
                    }
                    out.push(Intent::DragGuider(drag_spring(g)));
                }
                Some(DragMode::Target { plane_point }) => {
                    let moved = pos.and_then(|pos| {
                        let ray = camera::ray_through(&self.camera, local(pos), vsize);
                        camera::on_drag_plane(&self.camera, &ray, *plane_point)
                    });
                    out.push(match moved {
                        Some(a) => Intent::MoveTeleopTarget([a.x as f64, a.y as f64, a.z as f64]),
                        None => Intent::SolveTeleop,
                    });
                }
                None => {}
            }
        }
        if response.drag_stopped() {
            if let Some(DragMode::Guider(g)) = self.drag {
                let pin = ui.input(|i| i.modifiers.shift);
                if pin {
                    out.push(Intent::PinDrag(drag_spring(&g)));
                }
                out.push(Intent::ReleaseDrag);
            }
            self.drag = None;
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                camera::zoom(&mut self.camera, scroll / 50.0);
            }
        }

        // Overlay: force magnitudes next to their arrows, the tip pose.
        if let Some(p) = &ctx.latest {
            let painter = ui.painter_at(rect);
            for e in &p.inputs.external {
                let Some(g) = p.observation.world_from_guider.get(e.guider - 1) else {
                    continue;
                };
                let origin = Vec3::new(
                    g.translation.x as f32,
                    g.translation.y as f32,
                    g.translation.z as f32,
                );
                let f = Vec3::new(e.force[0] as f32, e.force[1] as f32, e.force[2] as f32);
                let tip = origin + f * SceneOptions::default().force_scale;
                if let Some(px) = camera::project(&self.camera, tip, vsize) {
                    painter.text(
                        rect.min + EVec2::new(px.x + 6.0, px.y),
                        Align2::LEFT_CENTER,
                        format!("{:.2} N", f.length()),
                        FontId::proportional(14.0),
                        Color32::from_rgb(255, 200, 80),
                    );
                }
            }
            let tip = p.observation.tip_in_world();
            painter.text(
                rect.left_bottom() + EVec2::new(8.0, -8.0),
                Align2::LEFT_BOTTOM,
                format!(
                    "tip  x {:.1}  y {:.1}  z {:.1} mm{}",
                    tip.x * 1e3,
                    tip.y * 1e3,
                    tip.z * 1e3,
                    if p.controls.lock { "   RIGID" } else { "" }
                ),
                FontId::monospace(14.0),
                Color32::WHITE,
            );
        }
        out
    }
}

/// The spring of a guider drag (the drag force law, see [`Spring`]).
pub fn drag_spring(g: &GuiderDrag) -> Spring {
    Spring {
        guider: g.guider,
        anchor_in_world: [g.anchor.x as f64, g.anchor.y as f64, g.anchor.z as f64],
        stiffness: DRAG_STIFFNESS,
        max_force: DRAG_MAX_FORCE,
    }
}
