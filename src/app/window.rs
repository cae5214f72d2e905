//! The window layer: winit event loop, a wgpu surface through egui-wgpu's
//! painter, the 3D scene rendered by [`Renderer`] into a texture that the UI
//! shows as its viewport, and in-app screenshots of the composed frame.

use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::ViewportId;
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use super::script::Script;
use super::ui::AppUi;
use super::{AppError, Finish};
use crate::render::Renderer;

/// Colour format of the scene texture the viewport shows.
const SCENE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Frame period when idle (~60 Hz).
const FRAME: Duration = Duration::from_millis(16);

struct SceneTarget {
    size: [u32; 2],
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    id: egui::TextureId,
}

struct Gfx {
    window: Arc<Window>,
    egui_state: egui_winit::State,
    painter: egui_wgpu::winit::Painter,
    renderer: Option<Renderer>,
    target: Option<SceneTarget>,
    adapter: String,
}

struct WindowApp {
    ui: AppUi,
    ctx: egui::Context,
    gfx: Option<Gfx>,
    script: Script,
    finish: Finish,
    error: Option<AppError>,
    next_frame: Instant,
    size: [u32; 2],
    /// Screenshots that could not be saved (filled by egui's callbacks):
    /// the run then ends in an error.
    screenshot_errors: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

/// Opens the window and runs until it closes (or the script / exit time ends it).
pub fn run_window(
    ui: AppUi,
    script: Script,
    finish: Finish,
    size: [u32; 2],
) -> Result<AppUi, AppError> {
    let event_loop = EventLoop::new().map_err(|e| AppError::Display(e.to_string()))?;
    let mut app = WindowApp {
        ui,
        ctx: egui::Context::default(),
        gfx: None,
        script,
        finish,
        error: None,
        next_frame: Instant::now(),
        size,
        screenshot_errors: Default::default(),
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| AppError::Display(e.to_string()))?;
    if let Some(e) = app.error.take() {
        return Err(e);
    }
    let failed = std::mem::take(
        &mut *app
            .screenshot_errors
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner),
    );
    if !failed.is_empty() {
        return Err(AppError::Input(failed.join("\n")));
    }
    if let Some(mut g) = app.gfx.take() {
        g.painter.destroy();
    }
    Ok(app.ui)
}

impl WindowApp {
    fn init(&mut self, el: &ActiveEventLoop) -> Result<Gfx, AppError> {
        let attrs = Window::default_attributes()
            .with_title("srcbot — SRC-Bot simulator")
            .with_inner_size(winit::dpi::PhysicalSize::new(self.size[0], self.size[1]));
        let window = Arc::new(
            el.create_window(attrs)
                .map_err(|e| AppError::Display(format!("cannot create a window: {e}")))?,
        );
        let config = egui_wgpu::WgpuConfiguration {
            wgpu_setup: egui_wgpu::WgpuSetup::from_display_handle(el.owned_display_handle()),
            ..Default::default()
        };
        let mut painter = pollster::block_on(egui_wgpu::winit::Painter::new(
            self.ctx.clone(),
            config,
            false,
            egui_wgpu::RendererOptions::default(),
        ));
        pollster::block_on(painter.set_window(ViewportId::ROOT, Some(window.clone())))
            .map_err(|e| AppError::Gpu(e.to_string()))?;
        let rs = painter
            .render_state()
            .ok_or_else(|| AppError::Gpu("no render state after opening the surface".into()))?;
        let adapter = crate::render::offscreen::describe_adapter(&rs.adapter.get_info());
        eprintln!("srcbot: drawing with {adapter}");
        let egui_state = egui_winit::State::new(
            self.ctx.clone(),
            ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            painter.max_texture_side(),
        );
        Ok(Gfx {
            window,
            egui_state,
            painter,
            renderer: None,
            target: None,
            adapter,
        })
    }

    fn redraw(&mut self, el: &ActiveEventLoop) {
        let Some(g) = self.gfx.as_mut() else {
            return;
        };
        let Some(rs) = g.painter.render_state() else {
            return;
        };
        // 1. The 3D scene into its texture, at last frame's viewport size.
        let want = self.ui.viewport.px;
        if let Some(scene) = self.ui.scene() {
            let renderer = g.renderer.get_or_insert_with(|| {
                let samples = Renderer::best_sample_count(&rs.adapter, SCENE_FORMAT);
                Renderer::new(
                    &rs.device,
                    &rs.queue,
                    SCENE_FORMAT,
                    samples,
                    want[0],
                    want[1],
                )
            });
            if g.target.as_ref().is_none_or(|t| t.size != want) {
                let texture = rs.device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("srcbot viewport"),
                    size: wgpu::Extent3d {
                        width: want[0],
                        height: want[1],
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: SCENE_FORMAT,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                });
                let view = texture.create_view(&Default::default());
                let mut er = rs.renderer.write();
                let id = match &g.target {
                    Some(old) => {
                        er.update_egui_texture_from_wgpu_texture(
                            &rs.device,
                            &view,
                            wgpu::FilterMode::Linear,
                            old.id,
                        );
                        old.id
                    }
                    None => er.register_native_texture(&rs.device, &view, wgpu::FilterMode::Linear),
                };
                g.target = Some(SceneTarget {
                    size: want,
                    _texture: texture,
                    view,
                    id,
                });
                renderer.resize(&rs.device, want[0], want[1]);
            }
            if let Some(t) = &g.target
                && let Err(e) = renderer.render(
                    &rs.device,
                    &rs.queue,
                    &t.view,
                    &scene,
                    &self.ui.viewport.camera,
                )
            {
                self.error = Some(AppError::Input(e.to_string()));
                el.exit();
                return;
            }
        }

        // 2. Script actions due at the current sim time.
        let t = self.ui.latest.as_ref().map_or(0.0, |p| p.observation.t);
        let tick = self.script.tick(t, &mut self.ui);
        if tick.quit || self.finish.due(t) {
            self.ui.hardware.disconnect();
            el.exit();
        }
        self.script
            .sync_hold(&self.ui, self.finish.exit_after, None);

        // 3. The UI.
        let raw = g.egui_state.take_egui_input(&g.window);
        let tex = g.target.as_ref().map(|t| t.id);
        let ui = &mut self.ui;
        if let Some(path) = ui.screenshot_request.take() {
            let adapter = g.adapter.clone();
            let errors = self.screenshot_errors.clone();
            self.ctx
                .request_screenshot(move |img| match save_color_image(&img, &path) {
                    Ok(()) => eprintln!(
                        "srcbot: screenshot {} ({}x{}, drawn with {adapter})",
                        path.display(),
                        img.size[0],
                        img.size[1]
                    ),
                    Err(e) => errors
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)
                        .push(format!("cannot save screenshot {}: {e}", path.display())),
                });
        }
        let mut out = self.ctx.run_ui(raw, |eui| ui.show(eui, tex));
        g.egui_state
            .handle_platform_output(&g.window, std::mem::take(&mut out.platform_output));
        let mut captures = Vec::new();
        if let Some(vo) = out.viewport_output.get_mut(&ViewportId::ROOT) {
            for c in std::mem::take(&mut vo.commands) {
                if let egui::ViewportCommand::Screenshot(cb) = c {
                    captures.push(cb);
                }
            }
        }
        let prims = self.ctx.tessellate(out.shapes, out.pixels_per_point);
        g.painter.paint_and_update_textures(
            ViewportId::ROOT,
            out.pixels_per_point,
            [0.1, 0.1, 0.1, 1.0],
            &prims,
            &mut out.textures_delta,
            captures,
            &g.window,
        );
    }
}

/// Why a screenshot was not saved ([`save_color_image`]); the caller puts
/// the path before the message.
#[derive(Debug, thiserror::Error)]
pub enum ScreenshotError {
    /// The pixels do not fill the image's width × height.
    #[error("screenshot has the wrong size")]
    WrongSize,
    /// The file name has no image extension (`.png`).
    #[error("expected a file name ending in .png")]
    NoImageName,
    /// Encoding the image failed.
    #[error("{0}")]
    Encode(image::ImageError),
    /// Writing the file failed.
    #[error("{0}")]
    Write(std::io::Error),
    /// The file was refused as an output.
    #[error("{0}")]
    Output(crate::files::OutputError),
}

/// Writes an egui screenshot as PNG.
pub fn save_color_image(
    img: &egui::ColorImage,
    path: &std::path::Path,
) -> Result<(), ScreenshotError> {
    let [w, h] = img.size;
    let mut buf = Vec::with_capacity(w * h * 4);
    for c in &img.pixels {
        buf.extend_from_slice(&c.to_srgba_unmultiplied());
    }
    let im =
        image::RgbaImage::from_raw(w as u32, h as u32, buf).ok_or(ScreenshotError::WrongSize)?;
    let format = image::ImageFormat::from_path(path).map_err(|_| ScreenshotError::NoImageName)?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    im.write_to(&mut bytes, format)
        .map_err(ScreenshotError::Encode)?;
    // Through a temporary file renamed into place: no half-written image.
    crate::files::write_atomic(path, &[], |w| w.write_all(bytes.get_ref())).map_err(|e| match e {
        crate::files::OutputError::Io { err, .. } => ScreenshotError::Write(err),
        other => ScreenshotError::Output(other),
    })
}

impl ApplicationHandler for WindowApp {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match self.init(el) {
            Ok(g) => {
                g.window.request_redraw();
                self.gfx = Some(g);
            }
            Err(e) => {
                self.error = Some(e);
                el.exit();
            }
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(g) = self.gfx.as_mut() else {
            return;
        };
        let response = g.egui_state.on_window_event(&g.window, &event);
        match event {
            WindowEvent::CloseRequested => {
                self.ui.hardware.disconnect();
                el.exit();
            }
            WindowEvent::Resized(size) => {
                if let (Some(w), Some(h)) = (
                    std::num::NonZeroU32::new(size.width),
                    std::num::NonZeroU32::new(size.height),
                ) {
                    g.painter.on_window_resized(ViewportId::ROOT, w, h);
                }
            }
            WindowEvent::RedrawRequested => {
                self.next_frame = Instant::now() + FRAME;
                self.redraw(el);
            }
            _ => {}
        }
        if response.repaint
            && let Some(g) = &self.gfx
        {
            g.window.request_redraw();
        }
    }

    fn about_to_wait(&mut self, el: &ActiveEventLoop) {
        // The sim runs on its own: redraw at ~60 Hz to show it.
        let now = Instant::now();
        if now >= self.next_frame {
            if let Some(g) = &self.gfx {
                g.window.request_redraw();
            }
            self.next_frame = now + FRAME;
        }
        el.set_control_flow(ControlFlow::WaitUntil(self.next_frame));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels that do not fill the size, and a name that is no image file,
    /// are refused before anything is written.
    #[test]
    fn a_bad_screenshot_is_refused() {
        let short = egui::ColorImage {
            size: [3, 3],
            source_size: egui::Vec2::splat(3.0),
            pixels: vec![egui::Color32::BLACK; 4],
        };
        let e = save_color_image(&short, std::path::Path::new("never.png")).unwrap_err();
        assert!(matches!(e, ScreenshotError::WrongSize), "{e:?}");
        assert_eq!(e.to_string(), "screenshot has the wrong size");
        let img = egui::ColorImage::filled([2, 2], egui::Color32::BLACK);
        let e = save_color_image(&img, std::path::Path::new("never.txt")).unwrap_err();
        assert!(matches!(e, ScreenshotError::NoImageName), "{e:?}");
        assert_eq!(e.to_string(), "expected a file name ending in .png");
        assert!(!std::path::Path::new("never.png").exists());
    }
}
