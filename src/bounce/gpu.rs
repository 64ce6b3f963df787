//! One bounce on the GPU (shaders/bounce.wgsl): the CPU half's rays, seeds and lookups, with a
//! closest-hit traversal of the BVH2 the direct pass uses. Per bake, the lightmap's layout (each
//! triangle's UVs, page and chart, the page-to-texel map) is uploaded once; per bounce, the
//! previous bounce's radiosity (or, for `rsm-rays`' first, the RSMs' surfels) goes up and the
//! new irradiance comes back once.

use std::cell::OnceCell;

use glam::Vec3;

use super::{Bouncer, FaceIrradiance, LightmapLookup, Radiosity};
use crate::error::{BakeError, Result};
use crate::gpu::contract::WORKGROUP;
use crate::gpu::contract::{
    BOUNCE_LIGHTMAP, BOUNCE_RSM, BOUNCE_WGSL, BounceUniform, GpuBounceTriangle, GpuSurfelFace, vec4,
};
use crate::gpu::scene::GpuScene;
use crate::gpu::{
    GpuContext, GpuError, GpuResult, GpuTexels, bytes, groups, quantized, read_irradiance, tiles, window,
};
use crate::sampling::{r2, seed32};
use crate::scene::Scene;
use crate::settings::Hardware;
use crate::texels::Texels;
use crate::unwrap::Atlas;

pub struct GpuBouncer<'a> {
    pub gpu: &'a GpuContext,
    pub gpu_scene: &'a GpuScene,
    pub samples: &'a GpuTexels,
    pub scene: &'a Scene,
    /// Texel samples per dispatch; `None`: sized by the rays.
    pub tile: Option<usize>,
    lightmap: OnceCell<DeviceLightmap>,
}

/// What a bounce's hits read, on the device: the previous bounce's radiosity per texel, or the
/// RSMs' surfels; the other source's bindings hold a zero.
struct Reads {
    front: wgpu::Buffer,
    back: wgpu::Buffer,
    faces: wgpu::Buffer,
    surfels: wgpu::Buffer,
    source: u32,
    face_count: u32,
}

/// The lightmap on the device: the bounce pipeline and the tables its hits read.
struct DeviceLightmap {
    pipeline: wgpu::ComputePipeline,
    triangles: wgpu::Buffer,
    texel_of: wgpu::Buffer,
    texel_chart: wgpu::Buffer,
}

impl<'a> GpuBouncer<'a> {
    pub fn new(
        gpu: &'a GpuContext,
        gpu_scene: &'a GpuScene,
        samples: &'a GpuTexels,
        scene: &'a Scene,
        tile: Option<usize>,
    ) -> Self {
        GpuBouncer {
            gpu,
            gpu_scene,
            samples,
            scene,
            tile,
            lightmap: OnceCell::new(),
        }
    }

    fn lightmap(&self, atlas: &Atlas, texels: &Texels) -> GpuResult<&DeviceLightmap> {
        if let Some(l) = self.lightmap.get() {
            return Ok(l);
        }
        let mut tris = Vec::new();
        for (inst, ia) in self.scene.instances.iter().zip(&atlas.instances) {
            for (t, corners) in ia.triangles.iter().enumerate() {
                let uv = |k: usize| ia.uv[corners[k] as usize].to_array();
                tris.push(GpuBounceTriangle {
                    uv0: uv(0),
                    uv1: uv(1),
                    uv2: uv(2),
                    page: ia.page,
                    chart: ia.triangle_chart[t],
                    double_sided: self.scene.materials[inst.triangle_material[t] as usize].double_sided as u32,
                    _pad: 0,
                });
            }
        }
        let lookup = LightmapLookup::new(texels);
        let lightmap = DeviceLightmap {
            pipeline: self.gpu.compute_pipeline("bounce", BOUNCE_WGSL, "main")?,
            triangles: self.gpu.storage("bounce triangles", bytes(&tris))?,
            texel_of: self.gpu.storage("page texels", bytes(lookup.texels()))?,
            texel_chart: self.gpu.storage("texel charts", bytes(&texels.chart))?,
        };
        Ok(self.lightmap.get_or_init(|| lightmap))
    }

    /// Every run of `runs` over one upload of what `previous`'s hits read.
    fn run(&self, previous: Radiosity, runs: &[(u32, u64)], bounce: u32) -> GpuResult<Vec<FaceIrradiance>> {
        let (gpu, texels) = (self.gpu, previous.texels());
        // The bindings the other source would take hold one zero each.
        let none = [[0.0f32; 4]; 3];
        let reads = match previous {
            Radiosity::Lightmap(previous) => {
                let face = |back: bool| -> Vec<[f32; 4]> {
                    (0..texels.texel_count())
                        .map(|t| vec4(previous.face(t, back), 0.0))
                        .collect()
                };
                Reads {
                    front: gpu.storage("radiosity, front faces", bytes(&face(false)))?,
                    back: gpu.storage("radiosity, back faces", bytes(&face(true)))?,
                    faces: gpu.storage("no surfel faces", bytes(&none))?,
                    surfels: gpu.storage("no surfels", bytes(&none))?,
                    source: BOUNCE_LIGHTMAP,
                    face_count: 0,
                }
            }
            Radiosity::Rsm { rsm, .. } => {
                let faces: Vec<GpuSurfelFace> = rsm.faces.iter().map(GpuSurfelFace::from).collect();
                Reads {
                    front: gpu.storage("no radiosity", bytes(&none))?,
                    back: gpu.storage("no radiosity, back faces", bytes(&none))?,
                    faces: match faces.is_empty() {
                        true => gpu.storage("no surfel faces", bytes(&none))?,
                        false => gpu.storage("surfel faces", bytes(&faces))?,
                    },
                    surfels: match rsm.surfels.is_empty() {
                        true => gpu.storage("no surfels", bytes(&none))?,
                        false => gpu.storage("surfels", bytes(&rsm.surfels))?,
                    },
                    source: BOUNCE_RSM,
                    face_count: faces.len() as u32,
                }
            }
        };
        runs.iter()
            .map(|&(rays, seed)| self.trace(previous, &reads, rays, bounce, seed))
            .collect()
    }

    /// One run's dispatches over the uploaded `reads`.
    fn trace(
        &self,
        previous: Radiosity,
        reads: &Reads,
        rays: u32,
        bounce: u32,
        seed: u64,
    ) -> GpuResult<FaceIrradiance> {
        let (gpu, texels) = (self.gpu, previous.texels());
        let lightmap = self.lightmap(previous.atlas(), texels)?;
        let pattern: Vec<[f32; 2]> = (0..rays).map(|i| r2(i).into()).collect();
        let pattern = gpu.storage("bounce pattern", bytes(&pattern))?;
        let n = texels.sample_count();
        let out = gpu.output("bounce irradiance", n.max(1) as u64 * 16)?;
        let out_back = gpu.output("bounce irradiance, back faces", n.max(1) as u64 * 16)?;
        // About a million rays per submission keeps each dispatch short.
        let by_work = (1usize << 20) / (2 * rays as usize).max(1);
        let tile =
            quantized(self.tile.unwrap_or(by_work).clamp(1, n.max(1))).min(crate::gpu::max_samples_per_binding(gpu));
        let bind_layout = lightmap.pipeline.get_bind_group_layout(0);
        for (first, count) in tiles(n, tile) {
            let params = BounceUniform {
                first: texels.sample_base + first as u32,
                count: count as u32,
                epsilon: texels.epsilon,
                rays,
                bounce,
                seed: seed32(seed),
                width: texels.width,
                height: texels.height,
                source: reads.source,
                face_count: reads.face_count,
                footprint_points: if bounce == 1 { self.samples.footprint_points } else { 0 },
                _pad: 0,
            };
            let uniform = gpu.uniform("bounce params", bytes(&[params]));
            let bind = gpu.bind_resources(
                &bind_layout,
                vec![
                    uniform.as_entire_binding(),
                    self.samples.window(first, count),
                    self.gpu_scene.bvh_nodes.as_entire_binding(),
                    self.gpu_scene.bvh_triangles.as_entire_binding(),
                    self.gpu_scene.bvh_primitives.as_entire_binding(),
                    lightmap.triangles.as_entire_binding(),
                    lightmap.texel_of.as_entire_binding(),
                    lightmap.texel_chart.as_entire_binding(),
                    reads.front.as_entire_binding(),
                    reads.back.as_entire_binding(),
                    pattern.as_entire_binding(),
                    window::<[f32; 4]>(&out, first, count),
                    window::<[f32; 4]>(&out_back, first, count),
                    reads.faces.as_entire_binding(),
                    reads.surfels.as_entire_binding(),
                    self.samples.footprint_window(first, count),
                ],
            );
            gpu.submit("bounce", |enc| {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&lightmap.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups(count, WORKGROUP as usize), 1, 1);
            })?;
        }
        let irradiance = read_irradiance(gpu, &out, n)?
            .ok_or_else(|| GpuError("a bounce ray exceeded the driver's loop limit".into()))?;
        let back = read_irradiance(gpu, &out_back, n)?.unwrap_or_else(|| vec![Vec3::ZERO; n]);
        Ok(FaceIrradiance { irradiance, back })
    }
}

impl Bouncer for GpuBouncer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Gpu
    }

    fn bounce_runs(&self, previous: Radiosity, runs: &[(u32, u64)], bounce: u32) -> Result<Vec<FaceIrradiance>> {
        self.run(previous, runs, bounce).map_err(|e| BakeError::Gpu(e.0))
    }
}
