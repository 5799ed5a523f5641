//! The wgpu side: a headless device on whatever adapter exists, the scene's pipelines, and a
//! ring of readback buffers so that frame n renders while frame n-2 is copied out.

use std::sync::mpsc;

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::RenderError;

pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const RING: usize = 3;

/// Per-view camera and lighting uniforms (matches `Camera` in shaders.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct CameraUniform {
    pub view_proj: [[f32; 4]; 4],
    pub eye: [f32; 4],
    pub light: [f32; 4],
    pub sky_top: [f32; 4],
    pub sky_horizon: [f32; 4],
    pub floor: [f32; 4],
}

/// One cylinder or sphere: a model matrix (columns) and a colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct BodyInstance {
    pub m: [[f32; 4]; 4],
    pub color: [f32; 4],
}

/// One blob shadow: two floor points (xz, xz) and radius, strength, blur.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ShadowInstance {
    pub ends: [f32; 4],
    pub params: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Vertex {
    pos: [f32; 3],
    normal: [f32; 3],
}

/// What to draw in one viewport.
#[derive(Clone, Debug, Default)]
pub struct ViewDraw {
    /// x, y, width, height in pixels.
    pub viewport: [u32; 4],
    pub camera: Option<CameraUniform>,
    pub cylinders: Vec<BodyInstance>,
    pub spheres: Vec<BodyInstance>,
    pub shadows: Vec<ShadowInstance>,
}

/// A headless device.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// "name (backend, device type)".
    pub adapter_name: String,
}

impl Gpu {
    /// Opens the best adapter available: a GPU where there is one, else a CPU rasterizer
    /// (Mesa's lavapipe/llvmpipe). `WGPU_BACKEND` (vulkan, gl) restricts the backends.
    pub fn new() -> Result<Gpu, RenderError> {
        let mut flags = wgpu::InstanceFlags::empty();
        if std::env::var_os("CHOREO_WGPU_VALIDATION").is_some() {
            flags |= wgpu::InstanceFlags::VALIDATION;
        }
        // Vulkan first (GPUs, lavapipe); GL (EGL, llvmpipe) only if Vulkan has nothing.
        let order = match wgpu::Backends::from_env() {
            Some(b) => vec![b],
            None => vec![wgpu::Backends::VULKAN, wgpu::Backends::GL],
        };
        let mut errors = Vec::new();
        let mut found = None;
        'outer: for backends in order {
            let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
                backends,
                flags,
                ..wgpu::InstanceDescriptor::new_without_display_handle()
            });
            for fallback in [false, true] {
                let r = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    force_fallback_adapter: fallback,
                    compatible_surface: None,
                    apply_limit_buckets: false,
                }));
                match r {
                    Ok(a) => {
                        found = Some(a);
                        break 'outer;
                    }
                    Err(e) => errors.push(format!("{backends:?}: {e}")),
                }
            }
        }
        let adapter = found.ok_or_else(|| RenderError::NoAdapter(errors.join("; ")))?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        tracing::info!("rendering on {adapter_name}");
        let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("choreo"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(format!("{adapter_name}: {e}")))?;
        device.on_uncaptured_error(std::sync::Arc::new(|e: wgpu::Error| tracing::error!("wgpu: {e}")));
        Ok(Gpu { device, queue, adapter_name })
    }
}

fn cylinder_mesh(segments: u32) -> (Vec<Vertex>, Vec<u32>) {
    // Unit cylinder along +Y from 0 to 1, radius 1, open ends (spheres cap them).
    let mut v = Vec::new();
    let mut idx = Vec::new();
    for i in 0..=segments {
        let a = i as f32 / segments as f32 * std::f32::consts::TAU;
        let (s, c) = a.sin_cos();
        v.push(Vertex { pos: [c, 0.0, s], normal: [c, 0.0, s] });
        v.push(Vertex { pos: [c, 1.0, s], normal: [c, 0.0, s] });
    }
    for i in 0..segments {
        let b = 2 * i;
        idx.extend_from_slice(&[b, b + 1, b + 2, b + 1, b + 3, b + 2]);
    }
    (v, idx)
}

fn sphere_mesh(rings: u32, segments: u32) -> (Vec<Vertex>, Vec<u32>) {
    let mut v = Vec::new();
    let mut idx = Vec::new();
    for r in 0..=rings {
        let phi = r as f32 / rings as f32 * std::f32::consts::PI;
        for s in 0..=segments {
            let th = s as f32 / segments as f32 * std::f32::consts::TAU;
            let n = [phi.sin() * th.cos(), phi.cos(), phi.sin() * th.sin()];
            v.push(Vertex { pos: n, normal: n });
        }
    }
    let w = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * w + s;
            idx.extend_from_slice(&[a, a + 1, a + w, a + 1, a + w + 1, a + w]);
        }
    }
    (v, idx)
}

struct Mesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
}

struct Slot {
    buffer: wgpu::Buffer,
    pending: Option<(wgpu::SubmissionIndex, mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>)>,
}

/// Renders frames of views into an offscreen texture and reads them back.
pub struct SceneRenderer {
    gpu: Gpu,
    pub width: u32,
    pub height: u32,
    samples: u32,
    sky: wgpu::RenderPipeline,
    floor: wgpu::RenderPipeline,
    shadow: wgpu::RenderPipeline,
    body: wgpu::RenderPipeline,
    bind_layout: wgpu::BindGroupLayout,
    cylinder: Mesh,
    sphere: Mesh,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    msaa_view: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
    padded_row: u32,
    ring: Vec<Slot>,
    next: usize,
}

/// A frame in flight.
pub struct Ticket(usize);

impl SceneRenderer {
    pub fn new(gpu: Gpu, width: u32, height: u32, msaa: u32) -> Result<SceneRenderer, RenderError> {
        let device = &gpu.device;
        let samples = if msaa > 1 { 4 } else { 1 };
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shaders.wgsl").into()),
        });
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<CameraUniform>() as u64),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let depth = |write: bool| {
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(write),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            })
        };
        let ms = wgpu::MultisampleState { count: samples, mask: !0, alpha_to_coverage_enabled: false };
        let target = |blend: Option<wgpu::BlendState>| {
            [Some(wgpu::ColorTargetState { format: COLOR_FORMAT, blend, write_mask: wgpu::ColorWrites::ALL })]
        };
        let opaque = target(Some(wgpu::BlendState::REPLACE));
        // Shadows darken the floor's colour and leave its alpha (the geometry mask) alone.
        let darken = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: Some(wgpu::BlendState {
                color: wgpu::BlendComponent {
                    src_factor: wgpu::BlendFactor::Zero,
                    dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                    operation: wgpu::BlendOperation::Add,
                },
                alpha: wgpu::BlendComponent::OVER,
            }),
            write_mask: wgpu::ColorWrites::COLOR,
        })];
        let pipeline = |label: &str,
                        vs: &str,
                        fs: &str,
                        buffers: &[Option<wgpu::VertexBufferLayout>],
                        depth_state: Option<wgpu::DepthStencilState>,
                        targets: &[Option<wgpu::ColorTargetState>],
                        cull: Option<wgpu::Face>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState { cull_mode: cull, ..Default::default() },
                depth_stencil: depth_state,
                multisample: ms,
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let sky = pipeline("sky", "vs_sky", "fs_sky", &[], depth(false), &opaque, None);
        let floor = pipeline("floor", "vs_floor", "fs_floor", &[], depth(true), &opaque, None);
        let shadow_attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4];
        let shadow = pipeline(
            "shadow",
            "vs_shadow",
            "fs_shadow",
            &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<ShadowInstance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &shadow_attrs,
            })],
            depth(false),
            &darken,
            None,
        );
        let v_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let i_attrs =
            wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4];
        let body = pipeline(
            "body",
            "vs_body",
            "fs_body",
            &[
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &v_attrs,
                }),
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<BodyInstance>() as u64,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &i_attrs,
                }),
            ],
            depth(true),
            &opaque,
            Some(wgpu::Face::Back),
        );
        let mesh = |(v, i): (Vec<Vertex>, Vec<u32>)| Mesh {
            vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh"),
                contents: bytemuck::cast_slice(&v),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh"),
                contents: bytemuck::cast_slice(&i),
                usage: wgpu::BufferUsages::INDEX,
            }),
            count: i.len() as u32,
        };
        let cylinder = mesh(cylinder_mesh(16));
        let sphere = mesh(sphere_mesh(7, 12));
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let tex = |label: &str, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color =
            tex("color", COLOR_FORMAT, 1, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let color_view = color.create_view(&Default::default());
        let msaa_view = (samples > 1).then(|| {
            tex("msaa", COLOR_FORMAT, samples, wgpu::TextureUsages::RENDER_ATTACHMENT).create_view(&Default::default())
        });
        let depth_view = tex("depth", DEPTH_FORMAT, samples, wgpu::TextureUsages::RENDER_ATTACHMENT)
            .create_view(&Default::default());
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let ring = (0..RING)
            .map(|_| Slot {
                buffer: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("readback"),
                    size: (padded_row * height) as u64,
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                    mapped_at_creation: false,
                }),
                pending: None,
            })
            .collect();
        Ok(SceneRenderer {
            gpu,
            width,
            height,
            samples,
            sky,
            floor,
            shadow,
            body,
            bind_layout,
            cylinder,
            sphere,
            color,
            color_view,
            msaa_view,
            depth_view,
            padded_row,
            ring,
            next: 0,
        })
    }

    pub fn adapter_name(&self) -> &str {
        &self.gpu.adapter_name
    }

    /// Slots in the readback ring (how many frames may be in flight).
    pub fn ring_len(&self) -> usize {
        RING
    }

    /// Encodes and submits one frame; its pixels are read with [`SceneRenderer::read`]. At most
    /// `ring_len()` frames may be in flight: read the oldest before submitting more.
    pub fn submit(&mut self, views: &[ViewDraw]) -> Result<Ticket, RenderError> {
        let slot = self.next;
        self.next = (self.next + 1) % RING;
        if self.ring[slot].pending.is_some() {
            return Err(RenderError::Device("internal: a readback slot was reused before it was read".into()));
        }
        let device = &self.gpu.device;
        let align = device.limits().min_uniform_buffer_offset_alignment.max(256) as usize;
        let cam_size = std::mem::size_of::<CameraUniform>();
        let stride = cam_size.div_ceil(align) * align;
        let mut uniform_bytes = vec![0u8; stride * views.len().max(1)];
        for (i, v) in views.iter().enumerate() {
            if let Some(c) = &v.camera {
                uniform_bytes[i * stride..i * stride + cam_size].copy_from_slice(bytemuck::bytes_of(c));
            }
        }
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cameras"),
            contents: &uniform_bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cameras"),
            layout: &self.bind_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &uniforms,
                    offset: 0,
                    size: wgpu::BufferSize::new(cam_size as u64),
                }),
            }],
        });
        // All instances of all views in three buffers.
        let cyl: Vec<BodyInstance> = views.iter().flat_map(|v| v.cylinders.iter().copied()).collect();
        let sph: Vec<BodyInstance> = views.iter().flat_map(|v| v.spheres.iter().copied()).collect();
        let sha: Vec<ShadowInstance> = views.iter().flat_map(|v| v.shadows.iter().copied()).collect();
        let buf = |bytes: &[u8]| {
            (!bytes.is_empty()).then(|| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("instances"),
                    contents: bytes,
                    usage: wgpu::BufferUsages::VERTEX,
                })
            })
        };
        let cyl_buf = buf(bytemuck::cast_slice(&cyl));
        let sph_buf = buf(bytemuck::cast_slice(&sph));
        let sha_buf = buf(bytemuck::cast_slice(&sha));

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let target = &self.color_view;
            let (view, resolve) = match &self.msaa_view {
                Some(m) => (m, Some(target)),
                None => (target, None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: resolve,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r: 0.9, g: 0.9, b: 0.9, a: 0.0 }),
                        store: if self.samples > 1 { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store },
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let (mut c0, mut s0, mut h0) = (0u32, 0u32, 0u32);
            for (i, v) in views.iter().enumerate() {
                let [x, y, w, h] = v.viewport;
                pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
                pass.set_scissor_rect(x, y, w, h);
                pass.set_bind_group(0, &bind, &[(i * stride) as u32]);
                // Front to back, so that depth testing skips hidden fragments: the dancers, then
                // the floor, the shadows on it, and the sky only where nothing else is.
                pass.set_pipeline(&self.body);
                if let Some(b) = &cyl_buf {
                    if !v.cylinders.is_empty() {
                        pass.set_vertex_buffer(0, self.cylinder.vertices.slice(..));
                        pass.set_vertex_buffer(1, b.slice(..));
                        pass.set_index_buffer(self.cylinder.indices.slice(..), wgpu::IndexFormat::Uint32);
                        pass.draw_indexed(0..self.cylinder.count, 0, c0..c0 + v.cylinders.len() as u32);
                    }
                }
                if let Some(b) = &sph_buf {
                    if !v.spheres.is_empty() {
                        pass.set_vertex_buffer(0, self.sphere.vertices.slice(..));
                        pass.set_vertex_buffer(1, b.slice(..));
                        pass.set_index_buffer(self.sphere.indices.slice(..), wgpu::IndexFormat::Uint32);
                        pass.draw_indexed(0..self.sphere.count, 0, s0..s0 + v.spheres.len() as u32);
                    }
                }
                pass.set_pipeline(&self.floor);
                pass.draw(0..6, 0..1);
                if let Some(b) = &sha_buf {
                    if !v.shadows.is_empty() {
                        pass.set_pipeline(&self.shadow);
                        pass.set_vertex_buffer(0, b.slice(..));
                        pass.draw(0..6, h0..h0 + v.shadows.len() as u32);
                    }
                }
                pass.set_pipeline(&self.sky);
                pass.draw(0..6, 0..1);
                c0 += v.cylinders.len() as u32;
                s0 += v.spheres.len() as u32;
                h0 += v.shadows.len() as u32;
            }
        }
        encoder.copy_texture_to_buffer(
            self.color.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &self.ring[slot].buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        let index = self.gpu.queue.submit(std::iter::once(encoder.finish()));
        let (tx, rx) = mpsc::channel();
        self.ring[slot].buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ring[slot].pending = Some((index, rx));
        Ok(Ticket(slot))
    }

    /// Waits for a submitted frame and copies its RGBA pixels (rows top to bottom) into `out`.
    /// Alpha is a mask, not opacity: 255 where the dancers are, 0 on the sky and floor
    /// ([`super::post`] uses it, then makes the frame opaque).
    pub fn read(&mut self, ticket: Ticket, out: &mut Vec<u8>) -> Result<(), RenderError> {
        let slot = &mut self.ring[ticket.0];
        let (index, rx) =
            slot.pending.take().ok_or_else(|| RenderError::Device("internal: no frame in this slot".into()))?;
        self.gpu
            .device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
            .map_err(|e| RenderError::Device(format!("waiting for the frame: {e}")))?;
        rx.recv()
            .map_err(|_| RenderError::Device("the readback never finished".into()))?
            .map_err(|e| RenderError::Device(format!("readback: {e}")))?;
        {
            let data =
                slot.buffer.slice(..).get_mapped_range().map_err(|e| RenderError::Device(format!("readback: {e}")))?;
            let row = (self.width * 4) as usize;
            out.clear();
            out.reserve(row * self.height as usize);
            for r in data.chunks(self.padded_row as usize).take(self.height as usize) {
                out.extend_from_slice(&r[..row]);
            }
        }
        slot.buffer.unmap();
        Ok(())
    }
}
