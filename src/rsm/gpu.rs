//! RSMs rasterized on the GPU (shaders/rsm.wgsl): one render pass per face into four
//! Rgba32Float targets and a Depth32Float buffer, with the CPU half's projection conventions so
//! the two agree pixel for pixel. Faces larger than the adapter's texture limit (or 2048²) are
//! drawn in square tiles. Each tile's targets are read back for the CPU (auto's planning, the
//! manifest, a CPU gather) and also turned, on the device, into the face's pixel lights
//! (`lights` in the shader), which the GPU gather reads where they are.

use glam::Vec3;

use super::solid_angle::pixel_solid_angle;
use super::{Projection, RsmFace, RsmImage, RsmPixel, RsmRenderer};
use crate::error::{BakeError, Result};
use crate::gpu::contract::RSM_WORKGROUP;
use crate::gpu::contract::{GpuPixelLight, PROJECTION_PERSPECTIVE, RSM_WGSL, RsmFaceUniform, projection_code};
use crate::gpu::scene::GpuScene;
use crate::gpu::{GpuContext, GpuError, GpuResult, bytes};
use crate::light::Light;
use crate::scene::Scene;
use crate::settings::Hardware;

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
const TARGETS: usize = 4;
/// Largest tile drawn at once: four targets of 2048² are 256 MiB.
const MAX_TILE: u32 = 2048;

/// Per-pixel solid angles of one face size and field of view, with their upload.
type SolidAngles = std::rc::Rc<(Vec<f32>, wgpu::Buffer)>;

pub struct GpuRsmRenderer<'a> {
    gpu: &'a GpuContext,
    scene: &'a GpuScene,
    pipeline: wgpu::RenderPipeline,
    /// Turns a drawn tile into the face's pixel lights (`lights` in shaders/rsm.wgsl).
    lights: wgpu::ComputePipeline,
    /// Largest square tile one pass draws.
    max_tile: u32,
    /// Solid-angle tables by (size, tan_half bits): every cube face of a size shares one.
    solid_angles: std::cell::RefCell<Vec<((u32, u32), SolidAngles)>>,
}

impl<'a> GpuRsmRenderer<'a> {
    pub fn new(gpu: &'a GpuContext, scene: &'a GpuScene) -> GpuResult<Self> {
        let need = (TARGETS * 16) as u32;
        if gpu.limits.max_color_attachment_bytes_per_sample < need
            || (gpu.limits.max_color_attachments as usize) < TARGETS
        {
            return Err(GpuError(format!(
                "the adapter allows {} colour-attachment bytes per sample; the RSM pass needs {need}",
                gpu.limits.max_color_attachment_bytes_per_sample
            )));
        }
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("rsm"),
            source: wgpu::ShaderSource::Wgsl(RSM_WGSL.into()),
        });
        let target = Some(wgpu::ColorTargetState {
            format: FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("rsm"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            // Both faces: back faces occlude too, and double-sided ones reflect.
            primitive: wgpu::PrimitiveState {
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[target.clone(), target.clone(), target.clone(), target],
            }),
            multiview_mask: None,
            cache: None,
        });
        let lights = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("rsm pixel lights"),
            layout: None,
            module: &module,
            entry_point: Some("lights"),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::new("rsm pipeline", e));
        }
        let max_tile = gpu.limits.max_texture_dimension_2d.min(MAX_TILE);
        Ok(GpuRsmRenderer {
            gpu,
            scene,
            pipeline,
            lights,
            max_tile,
            solid_angles: Default::default(),
        })
    }

    /// Draws faces in tiles of at most `tile`² pixels (the default is the adapter's texture
    /// limit or 2048², whichever is smaller).
    pub fn with_max_tile(mut self, tile: u32) -> Self {
        self.max_tile = tile.clamp(1, self.max_tile);
        self
    }

    fn render_face(&self, scene: &Scene, light: &Light, face: &RsmFace) -> GpuResult<RsmImage> {
        let n = face.size;
        let (projection, scale) = projection_code(face.projection);
        let (depth_range, tan_half) = match face.projection {
            Projection::Perspective { tan_half } => (scene.bounds.diagonal().max(1e-6) * 1e-6, tan_half),
            Projection::Orthographic { .. } => (2.02 * scene.bounds.diagonal().max(1e-6), 0.0),
        };
        let table = self.solid_angles(n, tan_half, projection == PROJECTION_PERSPECTIVE)?;
        let (omega, omega_buf) = (&table.0, &table.1);
        let mut pixels = vec![RsmPixel::default(); (n * n) as usize];
        // The pixel lights stay on the device for the gather when one binding holds them.
        let lights_size = (n * n) as u64 * std::mem::size_of::<GpuPixelLight>() as u64;
        let on_device = if lights_size <= self.gpu.max_binding() {
            Some(self.gpu.output("rsm pixel lights", lights_size)?)
        } else {
            None
        };
        let tile = n.min(self.max_tile);
        for ty in (0..n).step_by(tile as usize) {
            for tx in (0..n).step_by(tile as usize) {
                let uniform = RsmFaceUniform {
                    origin: face.origin.to_array(),
                    projection,
                    forward: face.forward.to_array(),
                    scale,
                    right: face.right.to_array(),
                    size: n as f32,
                    up: face.up.to_array(),
                    depth_range,
                    tile_origin: [tx as f32, ty as f32],
                    tile_size: tile as f32,
                    pixel_area: face.ortho_pixel_area(),
                    light: light.into(),
                };
                let targets = self.draw(&uniform, omega_buf, tile, on_device.as_ref())?;
                for y in 0..tile.min(n - ty) {
                    for x in 0..tile.min(n - tx) {
                        let k = (y * tile + x) as usize;
                        let (i, j) = (tx + x, ty + y);
                        pixels[(j * n + i) as usize] = pixel(
                            face,
                            omega,
                            i,
                            j,
                            [targets[0][k], targets[1][k], targets[2][k], targets[3][k]],
                        );
                    }
                }
            }
        }
        Ok(RsmImage {
            face: *face,
            pixels,
            on_device,
            far: None,
            escape: None,
        })
    }

    /// The solid-angle table of an `n`² perspective face (empty for orthographic ones).
    fn solid_angles(&self, n: u32, tan_half: f32, perspective: bool) -> GpuResult<SolidAngles> {
        let key = (n, if perspective { tan_half.to_bits() } else { u32::MAX });
        if let Some((_, t)) = self.solid_angles.borrow().iter().find(|(k, _)| *k == key) {
            return Ok(t.clone());
        }
        let omega: Vec<f32> = if perspective {
            (0..n * n)
                .map(|k| pixel_solid_angle(k % n, k / n, n, tan_half) as f32)
                .collect()
        } else {
            Vec::new()
        };
        let buf = self.gpu.storage("rsm solid angles", bytes(&omega))?;
        let table = std::rc::Rc::new((omega, buf));
        self.solid_angles.borrow_mut().push((key, table.clone()));
        Ok(table)
    }

    /// Draws one tile and reads its four targets back, row-major, `tile` × `tile`; with
    /// `lights`, also writes the tile's pixel lights into it on the device.
    fn draw(
        &self,
        uniform: &RsmFaceUniform,
        omega: &wgpu::Buffer,
        tile: u32,
        lights: Option<&wgpu::Buffer>,
    ) -> GpuResult<Vec<Vec<[f32; 4]>>> {
        let gpu = self.gpu;
        let device = &gpu.device;
        let extent = wgpu::Extent3d {
            width: tile,
            height: tile,
            depth_or_array_layers: 1,
        };
        let texture = |format, usage, label| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let row = (tile * 16).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let s = &self.scene;
        let ubuf = gpu.uniform("rsm face", bytes(&[*uniform]));
        let layout = self.pipeline.get_bind_group_layout(0);
        let bind = gpu.bind(
            &layout,
            &[
                &ubuf,
                &s.positions,
                &s.normals,
                &s.uvs,
                &s.triangles,
                &s.materials,
                &s.textures,
                &s.texels,
                omega,
            ],
        );
        let staging: Vec<wgpu::Buffer> = gpu.submit("rsm", |enc| {
            let colours: Vec<wgpu::Texture> = (0..TARGETS)
                .map(|_| {
                    texture(
                        FORMAT,
                        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                        "rsm target",
                    )
                })
                .collect();
            let depth = texture(
                wgpu::TextureFormat::Depth32Float,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
                "rsm depth",
            );
            let views: Vec<wgpu::TextureView> = colours.iter().map(|t| t.create_view(&Default::default())).collect();
            let depth_view = depth.create_view(&Default::default());
            // Empty pixels keep w = −1 in the position target.
            let clear = [
                wgpu::Color {
                    r: 0.0,
                    g: 0.0,
                    b: 0.0,
                    a: -1.0,
                },
                wgpu::Color::TRANSPARENT,
                wgpu::Color::TRANSPARENT,
                wgpu::Color::TRANSPARENT,
            ];
            let attachments: Vec<Option<wgpu::RenderPassColorAttachment>> = views
                .iter()
                .zip(clear)
                .map(|(view, c)| {
                    Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(c),
                            store: wgpu::StoreOp::Store,
                        },
                    })
                })
                .collect();
            {
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("rsm"),
                    color_attachments: &attachments,
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.draw(0..3 * s.triangle_count, 0..1);
            }
            let size = row as u64 * tile as u64;
            let buffer = |usage, label| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage,
                    mapped_at_creation: false,
                })
            };
            // Targets → buffers on the device, read by `lights`, then copied for read-back.
            let on_device: Vec<wgpu::Buffer> = colours
                .iter()
                .map(|t| {
                    let buf = buffer(
                        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                        "rsm target",
                    );
                    enc.copy_texture_to_buffer(
                        t.as_image_copy(),
                        wgpu::TexelCopyBufferInfo {
                            buffer: &buf,
                            layout: wgpu::TexelCopyBufferLayout {
                                offset: 0,
                                bytes_per_row: Some(row),
                                rows_per_image: Some(tile),
                            },
                        },
                        extent,
                    );
                    buf
                })
                .collect();
            if let Some(lights) = lights {
                let layout = self.lights.get_bind_group_layout(0);
                fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
                    wgpu::BindGroupEntry {
                        binding,
                        resource: buffer.as_entire_binding(),
                    }
                }
                let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("rsm pixel lights"),
                    layout: &layout,
                    entries: &[
                        entry(0, &ubuf),
                        entry(8, omega),
                        entry(9, &on_device[0]),
                        entry(10, &on_device[1]),
                        entry(11, &on_device[2]),
                        entry(12, lights),
                    ],
                });
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&self.lights);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(tile.div_ceil(RSM_WORKGROUP), tile.div_ceil(RSM_WORKGROUP), 1);
            }
            on_device
                .iter()
                .map(|src| {
                    let buf = buffer(
                        wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        "rsm read-back",
                    );
                    enc.copy_buffer_to_buffer(src, 0, &buf, 0, size);
                    buf
                })
                .collect()
        })?;
        staging
            .iter()
            .map(|buf| {
                let raw = gpu.map(buf, row as u64 * tile as u64)?;
                Ok(raw
                    .chunks_exact(row as usize)
                    .flat_map(|r| bytemuck::cast_slice::<u8, [f32; 4]>(&r[..tile as usize * 16]).to_vec())
                    .collect())
            })
            .collect()
    }
}

/// An `RsmPixel` from the four targets; footprint and Δω as the CPU half derives them.
fn pixel(face: &RsmFace, omega: &[f32], i: u32, j: u32, t: [[f32; 4]; 4]) -> RsmPixel {
    let [pos, normal, flux, albedo] = t;
    let solid_angle = match face.projection {
        Projection::Perspective { .. } => omega[(j * face.size + i) as usize],
        Projection::Orthographic { .. } => 0.0,
    };
    if pos[3] < 0.0 {
        return RsmPixel {
            depth: f32::INFINITY,
            solid_angle,
            ..Default::default()
        };
    }
    let position = Vec3::new(pos[0], pos[1], pos[2]);
    let footprint = match face.projection {
        Projection::Perspective { .. } => solid_angle * (position - face.origin).length_squared(),
        Projection::Orthographic { .. } => face.ortho_pixel_area(),
    };
    RsmPixel {
        position,
        normal: Vec3::new(normal[0], normal[1], normal[2]),
        flux: Vec3::new(flux[0], flux[1], flux[2]),
        albedo: Vec3::new(albedo[0], albedo[1], albedo[2]),
        depth: pos[3],
        footprint,
        solid_angle,
    }
}

impl RsmRenderer for GpuRsmRenderer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Gpu
    }

    fn render_faces(&self, scene: &Scene, light: &Light, faces: &[RsmFace]) -> Result<Vec<RsmImage>> {
        faces
            .iter()
            .map(|f| self.render_face(scene, light, f))
            .collect::<GpuResult<Vec<_>>>()
            .map_err(|e| BakeError::Gpu(e.0))
    }
}
