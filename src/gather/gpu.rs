//! The GPU gatherer (shaders/gather.wgsl): `rsm`, `rsm-full` and `vpl` for every texel sample,
//! dispatched in tiles of bounded work so that no single submission runs long enough to trip a
//! driver watchdog. Every receiver's value depends only on its own index, so the tile size does
//! not change the result. `reference` stays on the CPU.

use super::rsm::{Emitter, PreparedRsm};
use super::vpl::VplSet;
use super::{GatherOutput, GatherParams, Gatherer};
use crate::error::{BakeError, Result};
use crate::gpu::scene::GpuScene;
use crate::gpu::{GpuContext, GpuError, GpuResult, bytes, groups, read_vec3s, tiles, vec4};
use crate::rsm::{Projection, Rsm};
use crate::sampling::seed32;
use crate::settings::Method;
use crate::texels::Texels;

const SOURCE: &str = concat!(
    include_str!("../../shaders/bvh.wgsl"),
    include_str!("../../shaders/gather.wgsl")
);

/// RSM terms one submission may evaluate (about a second on lavapipe's two threads, a few
/// milliseconds on a discrete GPU).
pub const DEFAULT_TILE_WORK: u64 = 1 << 27;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    method: u32,
    first: u32,
    count: u32,
    rsm_count: u32,
    epsilon: f32,
    scene_epsilon: f32,
    seed: u32,
    radius: f32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuEmitter {
    position: [f32; 3],
    d_min2: f32,
    normal: [f32; 4],
    flux_over_pi: [f32; 4],
}

impl From<&Emitter> for GpuEmitter {
    fn from(e: &Emitter) -> Self {
        GpuEmitter {
            position: e.position.to_array(),
            d_min2: e.d_min2,
            normal: vec4(e.normal, 0.0),
            flux_over_pi: vec4(e.flux_over_pi, 0.0),
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuFace {
    origin: [f32; 3],
    projection: u32,
    forward: [f32; 3],
    scale: f32,
    right: [f32; 3],
    size: u32,
    up: [f32; 3],
    first_pixel: u32,
    lo: [f32; 3],
    first_lit: u32,
    hi: [f32; 3],
    lit_count: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuRsm {
    light: u32,
    first_face: u32,
    face_count: u32,
    samples: u32,
    cube: u32,
    first_vpl: u32,
    vpl_count: u32,
    /// Index of this entry's first face within its RSM (the rotation stream is keyed by it).
    face_base: u32,
}

/// The RSMs flattened into the buffers the shader reads, and the terms one receiver costs.
#[derive(Default)]
struct Flat {
    rsms: Vec<GpuRsm>,
    faces: Vec<GpuFace>,
    pixels: Vec<GpuEmitter>,
    lit: Vec<u32>,
    pattern: Vec<[f32; 4]>,
    vpls: Vec<GpuEmitter>,
    vpl_cdf: Vec<[f32; 2]>,
    /// RSM terms one receiver evaluates at most in this batch, and that count weighted by cost
    /// (a shadow ray is worth about eight terms), for sizing tiles.
    terms: u64,
    cost: u64,
}

/// The RSMs flattened into batches whose buffers each fit `max_bytes`: a batch ends when the
/// next face (or, for `vpl`, the next light's VPL set) would not fit.
fn flatten(rsms: &[Rsm], params: &GatherParams, max_bytes: u64) -> std::result::Result<Vec<Flat>, GpuError> {
    let max_items = (max_bytes / std::mem::size_of::<GpuEmitter>() as u64) as usize;
    let mut batches = vec![Flat::default()];
    for r in rsms {
        if params.method == Method::Vpl {
            let set = VplSet::new(r);
            if set.vpls.len() > max_items {
                return Err(GpuError(format!(
                    "light {} has {} VPLs, more than one storage binding holds",
                    r.light,
                    set.vpls.len()
                )));
            }
            if batches.last().is_some_and(|b| b.vpls.len() + set.vpls.len() > max_items) {
                batches.push(Flat::default());
            }
            let flat = batches.last_mut().expect("one batch");
            let n = if params.samples == u32::MAX {
                u32::MAX
            } else {
                ((params.samples as f32 * set.share).round() as u32).clamp(1, params.samples.max(1))
            };
            let count = set.vpls.len() as u32;
            flat.rsms.push(GpuRsm {
                light: r.light as u32,
                samples: n,
                first_vpl: flat.vpls.len() as u32,
                vpl_count: count,
                ..bytemuck::Zeroable::zeroed()
            });
            flat.vpls.extend(set.vpls.iter().map(GpuEmitter::from));
            flat.vpl_cdf.extend(set.cdf.iter().zip(&set.pdf).map(|(c, p)| [*c, *p]));
            flat.terms += n.min(count) as u64;
            flat.cost += n.min(count) as u64 * 8;
            continue;
        }
        let prep = PreparedRsm::new(r, params.samples);
        let samples = prep.pattern.xi1.len() as u32;
        let pattern: Vec<[f32; 4]> = prep
            .pattern
            .xi1
            .iter()
            .zip(&prep.pattern.dir)
            .map(|(x, d)| [*x, d.x, d.y, 0.0])
            .collect();
        let mut open_rsm = false;
        for (k, f) in prep.faces.iter().enumerate() {
            let pixels = f.emitters.len();
            if pixels > max_items {
                return Err(GpuError(format!(
                    "an RSM face of {}² pixels is larger than one storage binding holds",
                    f.size
                )));
            }
            if batches.last().is_some_and(|b| b.pixels.len() + pixels > max_items) {
                batches.push(Flat::default());
                open_rsm = false;
            }
            let flat = batches.last_mut().expect("one batch");
            if !open_rsm {
                flat.rsms.push(GpuRsm {
                    light: r.light as u32,
                    first_face: flat.faces.len() as u32,
                    samples,
                    cube: prep.cube as u32,
                    face_base: k as u32,
                    ..bytemuck::Zeroable::zeroed()
                });
                open_rsm = true;
            }
            if flat.pattern.len() < pattern.len() {
                flat.pattern = pattern.clone();
            }
            let (projection, scale) = match f.face.projection {
                Projection::Perspective { tan_half } => (0, tan_half),
                Projection::Orthographic { half_extent } => (1, half_extent),
            };
            let first_pixel = flat.pixels.len() as u32;
            flat.faces.push(GpuFace {
                origin: f.face.origin.to_array(),
                projection,
                forward: f.face.forward.to_array(),
                scale,
                right: f.face.right.to_array(),
                size: f.size,
                up: f.face.up.to_array(),
                first_pixel,
                lo: f.lo.to_array(),
                first_lit: flat.lit.len() as u32,
                hi: f.hi.to_array(),
                lit_count: f.lit.len() as u32,
            });
            flat.rsms.last_mut().expect("open RSM").face_count += 1;
            flat.pixels.extend(f.emitters.iter().map(GpuEmitter::from));
            flat.lit.extend(f.lit.iter().map(|i| first_pixel + i));
            let terms = match params.method {
                Method::RsmFull => f.lit.len() as u64,
                _ => samples as u64,
            };
            flat.terms += terms;
            flat.cost += terms;
        }
    }
    Ok(batches)
}

pub struct GpuGatherer<'a> {
    pub gpu: &'a GpuContext,
    pub scene: &'a GpuScene,
    /// Texel samples in one submission; `None` sizes tiles by `DEFAULT_TILE_WORK`.
    pub tile: Option<usize>,
    pub scene_epsilon: f32,
}

impl GpuGatherer<'_> {
    /// Texel samples per submission: both faces of every sample can cost a full receiver.
    pub fn tile_size(&self, flat_cost: u64, samples: usize) -> usize {
        let by_work = (DEFAULT_TILE_WORK / (2 * flat_cost).max(1)).max(64) as usize;
        let by_groups = 64 * self.gpu.limits.max_compute_workgroups_per_dimension as usize;
        self.tile.unwrap_or(by_work).clamp(1, by_groups).min(samples.max(1))
    }

    fn run(&self, texels: &Texels, rsms: &[Rsm], params: &GatherParams, progress: &(dyn Fn(u64) + Sync)) -> GpuResult<GatherOutput> {
        if params.method == Method::Reference {
            return Err(GpuError("the reference estimator runs on the CPU only".into()));
        }
        let gpu = self.gpu;
        let max_bytes = (gpu.limits.max_storage_buffer_binding_size as u64).min(gpu.limits.max_buffer_size);
        let batches = flatten(rsms, params, max_bytes)?;
        let n = texels.sample_count();
        let pipeline = gpu.compute_pipeline("gather", SOURCE, "main")?;
        let samples = gpu.storage("texel samples", bytes(&crate::gpu::texel_samples(texels)))?;
        let mut irradiance = vec![glam::Vec3::ZERO; n];
        let cost: u64 = batches.iter().map(|b| b.cost).max().unwrap_or(0);
        let tile = self.tile_size(cost, n);
        let out = gpu.output("indirect irradiance", tile as u64 * 16)?;
        // Each batch advances the bar by its share of the samples.
        let batch_count = batches.len().max(1) as u64;
        for flat in &batches {
            self.batch(&pipeline, flat, texels, &samples, &out, tile, params, &mut irradiance, &mut |c| {
                progress(c / batch_count)
            })?;
        }
        // Terms evaluated, at most: the CPU also skips faces behind each receiver.
        let faces_present: u64 = texels.faces.iter().map(|f| f.count_ones() as u64).sum();
        let terms: u64 = batches.iter().map(|b| b.terms).sum();
        Ok(GatherOutput {
            irradiance,
            samples: faces_present * terms,
        })
    }

    /// Adds one batch's irradiance to every sample, tile by tile.
    #[allow(clippy::too_many_arguments)]
    fn batch(
        &self,
        pipeline: &wgpu::ComputePipeline,
        flat: &Flat,
        texels: &Texels,
        samples: &wgpu::Buffer,
        out: &wgpu::Buffer,
        tile: usize,
        params: &GatherParams,
        irradiance: &mut [glam::Vec3],
        progress: &mut dyn FnMut(u64),
    ) -> GpuResult<()> {
        let gpu = self.gpu;
        let layout = pipeline.get_bind_group_layout(0);
        let rsm_buf = gpu.storage("rsms", bytes(&flat.rsms))?;
        let faces = gpu.storage("rsm faces", bytes(&flat.faces))?;
        let pixels = gpu.storage("rsm pixels", bytes(&flat.pixels))?;
        let lit = gpu.storage("lit pixels", bytes(&flat.lit))?;
        let pattern = gpu.storage("pattern", bytes(&flat.pattern))?;
        let vpls = gpu.storage("vpls", bytes(&flat.vpls))?;
        let cdf = gpu.storage("vpl cdf", bytes(&flat.vpl_cdf))?;
        for (first, count) in tiles(texels.sample_count(), tile) {
            let p = Params {
                method: match params.method {
                    Method::Rsm => 0,
                    Method::RsmFull => 1,
                    _ => 2,
                },
                first: first as u32,
                count: count as u32,
                rsm_count: flat.rsms.len() as u32,
                epsilon: texels.epsilon,
                scene_epsilon: self.scene_epsilon,
                seed: seed32(params.seed),
                radius: params.radius,
            };
            let uniform = gpu.uniform("gather params", bytes(&[p]));
            let bind = gpu.bind(&layout, &[
                &uniform,
                samples,
                &rsm_buf,
                &faces,
                &pixels,
                &lit,
                &pattern,
                &vpls,
                &cdf,
                &self.scene.bvh_nodes,
                &self.scene.bvh_triangles,
                out,
            ]);
            gpu.submit("gather", |enc| {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups(count, 64), 1, 1);
            })?;
            for (e, v) in irradiance[first..first + count].iter_mut().zip(read_vec3s(gpu, out, count)?) {
                *e += v;
            }
            progress(count as u64);
        }
        Ok(())
    }
}

impl Gatherer for GpuGatherer<'_> {
    fn name(&self) -> &'static str {
        "gpu"
    }

    fn gather(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        self.run(texels, rsms, params, progress).map_err(|e| BakeError::Gpu(e.0))
    }
}
