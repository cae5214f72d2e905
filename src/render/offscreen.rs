//! Headless rendering: a [`Scene`] to an RGBA8 image, without a window.
//!
//! The adapter is picked deterministically (see [`Offscreen::new`]); on a
//! machine without a GPU the software Vulkan driver lavapipe ("llvmpipe")
//! does the work. On Debian/Ubuntu it comes with
//! `apt-get install mesa-vulkan-drivers libvulkan1`.

use super::renderer::Renderer;
use super::scene::{OrbitCamera, Scene};

/// The colour format rendered offscreen: sRGB-encoded RGBA8, so the bytes
/// read back are what a PNG viewer expects.
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// Environment variable that, when set, restricts the adapter choice to
/// adapters whose name contains its value (case-insensitive), e.g. `llvmpipe`.
pub const ADAPTER_ENV: &str = "SRCBOT_ADAPTER";

/// Errors of headless rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No graphics adapter at all.
    #[error(
        "no graphics adapter found (searched backends: {backends}). For headless rendering without a GPU \
         install the software Vulkan driver lavapipe: on Debian/Ubuntu \
         `apt-get install mesa-vulkan-drivers libvulkan1` (optionally `vulkan-tools` to check with \
         `vulkaninfo --summary`)"
    )]
    NoAdapter {
        /// The backends that were searched.
        backends: String,
    },
    /// Adapters exist but none matches `SRCBOT_ADAPTER`.
    #[error("no adapter name contains {wanted:?} (from {ADAPTER_ENV}); available: {available}")]
    NoMatchingAdapter {
        /// The requested substring.
        wanted: String,
        /// The adapters found.
        available: String,
    },
    /// The adapter refused to create a device.
    #[error("cannot create a device on adapter {adapter}: {err}")]
    RequestDevice {
        /// The adapter's description.
        adapter: String,
        /// The wgpu error (in the message, not a separate source).
        err: wgpu::RequestDeviceError,
    },
    /// The requested image size is zero or exceeds the device limits.
    #[error("invalid image size {width}x{height} (maximum {max} per side)")]
    InvalidSize {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// The device's maximum texture size.
        max: u32,
    },
    /// Reading the rendered image back failed.
    #[error("reading the rendered image back failed: {0}")]
    Readback(String),
    /// More guiders than the renderer draws.
    #[error(
        "a robot of {guiders} guiders: the renderer draws at most {max} guiders \
         (its meshes would not fit the GPU's buffers)"
    )]
    TooManyGuiders {
        /// Guiders in the scene.
        guiders: usize,
        /// The most it draws.
        max: usize,
    },
    /// The scene tessellates into a buffer larger than the device allows.
    #[error(
        "the scene of {guiders} guiders needs a {} MiB mesh buffer, above the device's {} MiB",
        bytes.div_ceil(1 << 20),
        max_bytes >> 20
    )]
    SceneTooLarge {
        /// Guiders in the scene.
        guiders: usize,
        /// Bytes of the largest buffer the scene needs.
        bytes: u64,
        /// The device's largest buffer, bytes.
        max_bytes: u64,
    },
}

/// Description of an adapter, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu, driver llvmpipe)`.
pub fn describe_adapter(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?}, driver {} {})",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    )
    .trim_end()
    .to_string()
}

/// Which kind of adapter [`Offscreen::with_preference`] tries first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AdapterPreference {
    /// A real GPU if present (fast), else a software rasteriser.
    #[default]
    Gpu,
    /// A software (CPU) rasteriser such as lavapipe if present, else a GPU.
    /// Snapshot tests use this: the reference images were made with lavapipe.
    Software,
}

/// Stable ordering key: the preferred kind first, then real GPUs, then virtual, then CPU (lavapipe);
/// Vulkan before Metal/DX12 before GL; then by name.
fn adapter_key(info: &wgpu::AdapterInfo, preference: AdapterPreference) -> (u8, u8, u8, String) {
    let software_rank = match (preference, info.device_type) {
        (AdapterPreference::Software, wgpu::DeviceType::Cpu) => 0,
        (AdapterPreference::Software, _) => 1,
        (AdapterPreference::Gpu, _) => 0,
    };
    let device = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Metal => 1,
        wgpu::Backend::Dx12 => 2,
        wgpu::Backend::Gl => 3,
        _ => 4,
    };
    (software_rank, device, backend, info.name.clone())
}

/// A device and renderer for drawing scenes into images, reused across frames.
pub struct Offscreen {
    adapter_description: String,
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: Option<Renderer>,
    target: Option<(u32, u32, wgpu::Texture, wgpu::TextureView, wgpu::Buffer)>,
    sample_count: u32,
}

impl Offscreen {
    /// Opens a device on the preferred adapter.
    ///
    /// All adapters of all backends are enumerated and sorted by a stable key:
    /// a real GPU (discrete, then integrated) if present, else a virtual GPU,
    /// else a CPU adapter such as lavapipe; within that Vulkan before GL, then
    /// by name. `SRCBOT_ADAPTER=<substring>` restricts the choice (use
    /// `SRCBOT_ADAPTER=llvmpipe` to render exactly like the references).
    pub fn new() -> Result<Self, RenderError> {
        Self::with_preference(AdapterPreference::Gpu)
    }

    /// Like [`Offscreen::new`] but with the given preference ranked first.
    pub fn with_preference(preference: AdapterPreference) -> Result<Self, RenderError> {
        pollster::block_on(Self::new_async(preference))
    }

    async fn new_async(preference: AdapterPreference) -> Result<Self, RenderError> {
        // Native APIs first; GL only when none has an adapter (an EGL instance
        // without a display is slow to probe and noisy on stderr).
        let mut adapters = Vec::new();
        for backends in [wgpu::Backends::PRIMARY, wgpu::Backends::GL] {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = backends;
            let instance = wgpu::Instance::new(desc);
            adapters = instance.enumerate_adapters(backends).await;
            // The noop backend is never a real renderer.
            adapters.retain(|a| a.get_info().backend != wgpu::Backend::Noop);
            if !adapters.is_empty() {
                break;
            }
        }
        if adapters.is_empty() {
            return Err(RenderError::NoAdapter {
                backends: format!("{:?}", wgpu::Instance::enabled_backend_features()),
            });
        }
        adapters.sort_by_key(|a| adapter_key(&a.get_info(), preference));
        if let Ok(wanted) = std::env::var(ADAPTER_ENV)
            && !wanted.is_empty()
        {
            let available = adapters
                .iter()
                .map(|a| describe_adapter(&a.get_info()))
                .collect::<Vec<_>>()
                .join("; ");
            let w = wanted.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&w));
            if adapters.is_empty() {
                return Err(RenderError::NoMatchingAdapter { wanted, available });
            }
        }
        let adapter = adapters.swap_remove(0);
        let adapter_description = describe_adapter(&adapter.get_info());
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("srcbot offscreen"),
                required_features: wgpu::Features::empty(),
                required_limits: wgpu::Limits::downlevel_defaults()
                    .using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|err| RenderError::RequestDevice {
                adapter: adapter_description.clone(),
                err,
            })?;
        let sample_count = Renderer::best_sample_count(&adapter, OFFSCREEN_FORMAT);
        Ok(Self {
            adapter_description,
            device,
            queue,
            renderer: None,
            target: None,
            sample_count,
        })
    }

    /// Which adapter renders, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu, driver llvmpipe ...)`.
    pub fn adapter_description(&self) -> &str {
        &self.adapter_description
    }

    /// Samples per pixel used (4 where the adapter supports it).
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// The device, e.g. to build a second renderer.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// Renders `scene` seen by `camera` into a `width` x `height` RGBA8 image
    /// (sRGB-encoded, straight alpha, always opaque).
    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &OrbitCamera,
        width: u32,
        height: u32,
    ) -> Result<image::RgbaImage, RenderError> {
        let max = self.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::InvalidSize { width, height, max });
        }
        let renderer = match &mut self.renderer {
            Some(r) => {
                r.resize(&self.device, width, height);
                r
            }
            None => self.renderer.insert(Renderer::new(
                &self.device,
                &self.queue,
                OFFSCREEN_FORMAT,
                self.sample_count,
                width,
                height,
            )),
        };
        // Rows of a texture-to-buffer copy must be padded to 256 bytes.
        let unpadded = width * 4;
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded = unpadded.div_ceil(align) * align;
        if !matches!(&self.target, Some((w, h, ..)) if *w == width && *h == height) {
            let texture = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("srcbot offscreen target"),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: OFFSCREEN_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("srcbot readback"),
                size: padded as u64 * height as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            self.target = Some((width, height, texture, view, buffer));
        }
        let Some((_, _, texture, view, buffer)) = &self.target else {
            unreachable!("target created above");
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("srcbot offscreen frame"),
            });
        renderer.encode(&self.device, &self.queue, &mut encoder, view, scene, camera)?;
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit(Some(encoder.finish()));

        let (tx, rx) = std::sync::mpsc::channel();
        buffer.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut pixels = Vec::with_capacity(unpadded as usize * height as usize);
        {
            let mapped = buffer
                .get_mapped_range(..)
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for row in mapped.chunks_exact(padded as usize) {
                pixels.extend_from_slice(&row[..unpadded as usize]);
            }
        }
        buffer.unmap();
        image::RgbaImage::from_raw(width, height, pixels)
            .ok_or_else(|| RenderError::Readback("image buffer has the wrong size".into()))
    }
}

/// Renders one image on a fresh [`Offscreen`] context. For many frames keep
/// an [`Offscreen`] instead (adapter and pipeline setup dominate one frame).
pub fn render_to_image(
    scene: &Scene,
    camera: &OrbitCamera,
    width: u32,
    height: u32,
) -> Result<image::RgbaImage, RenderError> {
    Offscreen::new()?.render(scene, camera, width, height)
}
