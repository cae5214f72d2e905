//! The wgpu renderer: draws a [`Scene`] seen by an [`OrbitCamera`] into any
//! `wgpu::TextureView` (a window surface's or an offscreen texture's).
//!
//! Shape follows the wgpu examples: [`Renderer::new`] once for a device and a
//! colour format, [`Renderer::resize`] when the target size changes,
//! [`Renderer::render`] every frame. The renderer owns its depth buffer and,
//! when multisampling, its multisampled colour buffer, which it resolves into
//! the caller's view.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};

use super::mesh::{Mesh, SceneMeshes, Vertex, to_linear};
use super::offscreen::RenderError;
use super::scene::{OrbitCamera, Scene};

/// Depth buffer format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Uniforms, mirrored by `Globals` in `shader.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Globals {
    clip_from_world: [[f32; 4]; 4],
    eye: [f32; 4],
    key_dir: [f32; 4],
    misc: [f32; 4],
}

/// A GPU vertex + index buffer pair that grows as needed.
/// Largest vertex or index buffer the renderer uploads, bytes: wgpu's
/// downlevel default `max_buffer_size` (256 MiB), which is what
/// [`crate::render::Offscreen`] asks its device for.
pub const MAX_BUFFER_BYTES: u64 = 256 << 20;

/// Most guiders a scene may have for the renderer to draw it within
/// [`MAX_BUFFER_BYTES`], with the largest cable count and every part shown
/// (a unit test builds that scene and checks that its buffers fit).
pub const MAX_DRAWN_GUIDERS: usize = 1000;

/// Bytes of the largest vertex or index buffer `meshes` needs.
fn largest_buffer(meshes: &SceneMeshes) -> u64 {
    [&meshes.opaque, &meshes.translucent, &meshes.lines]
        .iter()
        .flat_map(|m| {
            [
                (m.vertices.len() * std::mem::size_of::<Vertex>()) as u64,
                (m.indices.len() * std::mem::size_of::<u32>()) as u64,
            ]
        })
        .max()
        .unwrap_or(0)
}

/// Bytes of the largest vertex or index buffer the renderer needs for
/// `scene` (it tessellates the scene on the CPU to count them).
pub fn largest_buffer_bytes(scene: &Scene) -> u64 {
    let mut meshes = SceneMeshes::default();
    meshes.build(scene);
    largest_buffer(&meshes)
}

/// Refuses a scene the renderer cannot draw before anything is built: more
/// than [`MAX_DRAWN_GUIDERS`] guiders.
pub fn check_drawable(guiders: usize) -> Result<(), RenderError> {
    if guiders > MAX_DRAWN_GUIDERS {
        return Err(RenderError::TooManyGuiders {
            guiders,
            max: MAX_DRAWN_GUIDERS,
        });
    }
    Ok(())
}

struct GpuMesh {
    label: &'static str,
    vertex: wgpu::Buffer,
    index: wgpu::Buffer,
    index_count: u32,
}

impl GpuMesh {
    fn new(device: &wgpu::Device, label: &'static str) -> Self {
        Self {
            label,
            vertex: Self::buffer(device, label, wgpu::BufferUsages::VERTEX, 1 << 16),
            index: Self::buffer(device, label, wgpu::BufferUsages::INDEX, 1 << 14),
            index_count: 0,
        }
    }

    fn buffer(
        device: &wgpu::Device,
        label: &str,
        usage: wgpu::BufferUsages,
        size: u64,
    ) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, mesh: &Mesh) {
        let vbytes: &[u8] = bytemuck::cast_slice(&mesh.vertices);
        let ibytes: &[u8] = bytemuck::cast_slice(&mesh.indices);
        // Grown to a power of two, but never past the device's largest
        // buffer (the caller has checked that the bytes fit).
        let max = device.limits().max_buffer_size;
        if vbytes.len() as u64 > self.vertex.size() {
            let size = (vbytes.len() as u64).next_power_of_two().min(max);
            self.vertex = Self::buffer(device, self.label, wgpu::BufferUsages::VERTEX, size);
        }
        if ibytes.len() as u64 > self.index.size() {
            let size = (ibytes.len() as u64).next_power_of_two().min(max);
            self.index = Self::buffer(device, self.label, wgpu::BufferUsages::INDEX, size);
        }
        if !vbytes.is_empty() {
            queue.write_buffer(&self.vertex, 0, vbytes);
        }
        if !ibytes.is_empty() {
            queue.write_buffer(&self.index, 0, ibytes);
        }
        self.index_count = mesh.indices.len() as u32;
    }

    fn draw<'a>(&'a self, pass: &mut wgpu::RenderPass<'a>) {
        if self.index_count == 0 {
            return;
        }
        pass.set_vertex_buffer(0, self.vertex.slice(..));
        pass.set_index_buffer(self.index.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.index_count, 0, 0..1);
    }
}

/// Draws [`Scene`]s with lit shading, a depth buffer and optional MSAA.
pub struct Renderer {
    color_format: wgpu::TextureFormat,
    sample_count: u32,
    size: (u32, u32),
    opaque_pipeline: wgpu::RenderPipeline,
    translucent_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    depth_view: wgpu::TextureView,
    msaa_view: Option<wgpu::TextureView>,
    meshes: SceneMeshes,
    gpu_opaque: GpuMesh,
    gpu_translucent: GpuMesh,
    gpu_lines: GpuMesh,
}

impl Renderer {
    /// Creates a renderer for targets of `color_format`, `width` x `height`
    /// pixels, drawn with `sample_count` samples per pixel (1 = no MSAA; the
    /// caller checks the adapter supports the count for `color_format`, see
    /// [`Renderer::best_sample_count`]).
    pub fn new(
        device: &wgpu::Device,
        _queue: &wgpu::Queue,
        color_format: wgpu::TextureFormat,
        sample_count: u32,
        width: u32,
        height: u32,
    ) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("srcbot shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("srcbot globals layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("srcbot globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("srcbot globals"),
            layout: &bind_group_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("srcbot pipeline layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2
        ];
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        };
        let make = |label: &str,
                    topology: wgpu::PrimitiveTopology,
                    blend: Option<wgpu::BlendState>,
                    depth_write: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout.clone())],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth_write),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: sample_count,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: color_format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let opaque_pipeline = make(
            "srcbot opaque",
            wgpu::PrimitiveTopology::TriangleList,
            None,
            true,
        );
        let translucent_pipeline = make(
            "srcbot translucent",
            wgpu::PrimitiveTopology::TriangleList,
            Some(wgpu::BlendState::ALPHA_BLENDING),
            false,
        );
        let line_pipeline = make(
            "srcbot lines",
            wgpu::PrimitiveTopology::LineList,
            Some(wgpu::BlendState::ALPHA_BLENDING),
            true,
        );
        let (depth_view, msaa_view) =
            Self::targets(device, color_format, sample_count, width, height);
        Self {
            color_format,
            sample_count,
            size: (width.max(1), height.max(1)),
            opaque_pipeline,
            translucent_pipeline,
            line_pipeline,
            globals,
            bind_group,
            depth_view,
            msaa_view,
            meshes: SceneMeshes::default(),
            gpu_opaque: GpuMesh::new(device, "srcbot opaque mesh"),
            gpu_translucent: GpuMesh::new(device, "srcbot translucent mesh"),
            gpu_lines: GpuMesh::new(device, "srcbot line mesh"),
        }
    }

    /// The largest of 4, 2, 1 samples per pixel that `adapter` supports for
    /// both `color_format` and the depth format.
    pub fn best_sample_count(adapter: &wgpu::Adapter, color_format: wgpu::TextureFormat) -> u32 {
        let color = adapter.get_texture_format_features(color_format).flags;
        let depth = adapter.get_texture_format_features(DEPTH_FORMAT).flags;
        [4, 2]
            .into_iter()
            .find(|&n| color.sample_count_supported(n) && depth.sample_count_supported(n))
            .unwrap_or(1)
    }

    fn targets(
        device: &wgpu::Device,
        color_format: wgpu::TextureFormat,
        sample_count: u32,
        width: u32,
        height: u32,
    ) -> (wgpu::TextureView, Option<wgpu::TextureView>) {
        let size = wgpu::Extent3d {
            width: width.max(1),
            height: height.max(1),
            depth_or_array_layers: 1,
        };
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("srcbot depth"),
            size,
            mip_level_count: 1,
            sample_count,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let msaa = (sample_count > 1).then(|| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("srcbot msaa colour"),
                    size,
                    mip_level_count: 1,
                    sample_count,
                    dimension: wgpu::TextureDimension::D2,
                    format: color_format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        });
        (depth.create_view(&Default::default()), msaa)
    }

    /// Recreates the size-dependent buffers for a `width` x `height` target.
    pub fn resize(&mut self, device: &wgpu::Device, width: u32, height: u32) {
        let size = (width.max(1), height.max(1));
        if size == self.size {
            return;
        }
        let (depth_view, msaa_view) =
            Self::targets(device, self.color_format, self.sample_count, size.0, size.1);
        self.depth_view = depth_view;
        self.msaa_view = msaa_view;
        self.size = size;
    }

    /// The target size this renderer is set up for (pixels).
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// Samples per pixel.
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// The colour format of the targets.
    pub fn color_format(&self) -> wgpu::TextureFormat {
        self.color_format
    }

    /// Draws `scene` from `camera` into `view` (which must have this
    /// renderer's colour format and size) and submits the work to `queue`.
    /// A scene whose meshes exceed the device's largest buffer is refused
    /// ([`RenderError::SceneTooLarge`]) and nothing is drawn.
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        view: &wgpu::TextureView,
        scene: &Scene,
        camera: &OrbitCamera,
    ) -> Result<(), RenderError> {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("srcbot frame"),
        });
        self.encode(device, queue, &mut encoder, view, scene, camera)?;
        queue.submit(Some(encoder.finish()));
        Ok(())
    }

    /// Like [`Renderer::render`] but records into the caller's `encoder`
    /// (buffer uploads still go through `queue`); the caller submits.
    pub fn encode(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        scene: &Scene,
        camera: &OrbitCamera,
    ) -> Result<(), RenderError> {
        check_drawable(scene.guiders.len())?;
        self.meshes.build(scene);
        let max_bytes = device.limits().max_buffer_size;
        let bytes = largest_buffer(&self.meshes);
        if bytes > max_bytes {
            return Err(RenderError::SceneTooLarge {
                guiders: scene.guiders.len(),
                bytes,
                max_bytes,
            });
        }
        self.gpu_opaque.upload(device, queue, &self.meshes.opaque);
        self.gpu_translucent
            .upload(device, queue, &self.meshes.translucent);
        self.gpu_lines.upload(device, queue, &self.meshes.lines);

        let aspect = self.size.0 as f32 / self.size.1 as f32;
        let clip_from_world: Mat4 = camera.view_projection(aspect);
        let eye = camera.eye();
        // Key light from above, over the camera's right shoulder.
        let forward = (camera.target - eye).normalize_or(Vec3::X);
        let right = forward.cross(Vec3::Z).normalize_or(Vec3::Y);
        let key_dir = (Vec3::Z * 1.2 + right * 0.6 - forward * 0.5).normalize();
        let globals = Globals {
            clip_from_world: clip_from_world.to_cols_array_2d(),
            eye: eye.extend(1.0).to_array(),
            key_dir: key_dir.extend(0.0).to_array(),
            misc: [
                if self.color_format.is_srgb() {
                    0.0
                } else {
                    1.0
                },
                0.0,
                0.0,
                0.0,
            ],
        };
        queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));

        // The clear colour is given in linear light for an sRGB target.
        let bg = to_linear(scene.style.background);
        let bg = if self.color_format.is_srgb() {
            bg
        } else {
            scene.style.background
        };
        let (attachment, resolve) = match &self.msaa_view {
            Some(msaa) => (msaa, Some(view)),
            None => (view, None),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("srcbot scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: attachment,
                depth_slice: None,
                resolve_target: resolve,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0] as f64,
                        g: bg[1] as f64,
                        b: bg[2] as f64,
                        a: 1.0,
                    }),
                    store: if resolve.is_some() {
                        wgpu::StoreOp::Discard
                    } else {
                        wgpu::StoreOp::Store
                    },
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_pipeline(&self.line_pipeline);
        self.gpu_lines.draw(&mut pass);
        pass.set_pipeline(&self.opaque_pipeline);
        self.gpu_opaque.draw(&mut pass);
        pass.set_pipeline(&self.translucent_pipeline);
        self.gpu_translucent.draw(&mut pass);
        Ok(())
    }
}
