//! The GPU gatherer (shaders/gather.wgsl): `rsm`, `rsm-full` and `vpl` for every texel sample.
//! `reference` stays on the CPU.
//!
//! Data stays on the device: the texel samples are the bake's one upload (`GpuTexels`), the
//! RSM pixel lights are copied on the device from where the RSM pass left them (RSMs drawn on
//! the CPU are written from the host), and each batch adds its irradiance to one output buffer
//! that is read back once per gather.
//!
//! Work is bounded twice. Per submission: texel samples go in tiles sized so that no dispatch
//! runs long enough to trip a driver watchdog. Per invocation: the RSMs are cut into batches of
//! entries, each entry one face (or VPL set) and one range of its pattern, lit pixels or VPLs,
//! and every batch is a dispatch of its own. That second bound exists because llvmpipe
//! (lavapipe) silently ends every loop of an invocation after 65 535 iterations in all; the
//! shader keeps the most iterations any batch made in each output's w, and when that comes
//! close the whole gather is cut finer and run again, so a long loop can never cut a sum
//! short. Every receiver's value depends only on its own index, so neither cut changes the
//! result beyond float rounding of the partial sums.

use super::light::PixelLight;
use super::rsm::PreparedRsm;
use super::vpl::VplSet;
use super::{GatherOutput, GatherParams, Gatherer};
use crate::error::{BakeError, Result};
use crate::gpu::contract::WORKGROUP;
use crate::gpu::contract::{
    GATHER_WGSL, GatherUniform, GpuEntry, GpuFace, GpuPixelLight, method_code, projection_code, vec4,
};
use crate::gpu::scene::GpuScene;
use crate::gpu::{
    GpuContext, GpuError, GpuResult, GpuTexels, ITERATION_LIMIT, bytes, groups, quantized, read_irradiance, tiles,
    window,
};
use crate::rsm::Rsm;
use crate::sampling::seed32;
use crate::settings::{Hardware, Method};
use crate::texels::Texels;

/// RSM terms one submission may evaluate (about a second on lavapipe's two threads, a few
/// milliseconds on a discrete GPU).
pub const DEFAULT_TILE_WORK: u64 = 1 << 27;

/// Cost of one entry item in loop iterations, first guess: a term is one, a VPL (with its
/// shadow ray) is counted as 64 until the shader's own count says otherwise.
const VPL_COST: u64 = 64;

fn pixel_light(e: &PixelLight) -> GpuPixelLight {
    GpuPixelLight {
        position: e.position.to_array(),
        disc: e.disc,
        normal: vec4(e.normal, 0.0),
        flux_over_pi: vec4(e.flux_over_pi, 0.0),
    }
}

/// The pixel lights a source reads: on the device where the GPU drew its RSM, else from the
/// host.
enum Pixels {
    Host(Vec<GpuPixelLight>),
    /// Each face's buffer (`RsmImage::on_device`) with its pixel count, face after face.
    Device(Vec<(wgpu::Buffer, u32)>),
}

impl Pixels {
    fn len(&self) -> usize {
        match self {
            Pixels::Host(v) => v.len(),
            Pixels::Device(faces) => faces.iter().map(|(_, n)| *n as usize).sum(),
        }
    }

    /// The device buffers of `faces`, when the GPU drew every one; else the host's `pixels`.
    fn of<'f>(
        faces: impl Iterator<Item = &'f crate::rsm::RsmImage>,
        host: impl FnOnce() -> Vec<GpuPixelLight>,
    ) -> Self {
        let device: Option<Vec<(wgpu::Buffer, u32)>> = faces
            .map(|f| f.on_device.clone().map(|b| (b, f.pixels.len() as u32)))
            .collect();
        match device {
            Some(d) => Pixels::Device(d),
            None => Pixels::Host(host()),
        }
    }
}

/// Buffers of one dispatch batch.
#[derive(Default)]
struct Batch {
    entries: Vec<GpuEntry>,
    faces: Vec<GpuFace>,
    /// The sources whose pixel lights the batch's pixel buffer holds, and where each starts.
    pixel_parts: Vec<(usize, u32)>,
    pixel_count: usize,
    lit: Vec<u32>,
    /// Each VPL's pixel in the batch's pixel buffer.
    vpl_pixel: Vec<u32>,
    vpl_cdf: Vec<[f32; 2]>,
    /// Loop iterations one invocation spends on this batch, estimated.
    cost: u64,
    /// Terms evaluated per receiver.
    terms: u64,
    /// Which source (face or VPL set) is already uploaded, and where.
    uploaded: Vec<(usize, u32)>,
}

/// A face or VPL set that entries read, before upload.
enum PixelSet {
    Face {
        light: u32,
        cube: bool,
        index: u32,
        face: GpuFace,
        pixels: Pixels,
        lit: Vec<u32>,
    },
    Vpls {
        light: u32,
        pixels: Pixels,
        /// Each VPL's pixel in `pixels`.
        vpl_pixel: Vec<u32>,
        cdf: Vec<[f32; 2]>,
    },
}

/// One entry before batching: its source, range, normalisation and cost per item.
struct Unit {
    source: usize,
    samples: u32,
    begin: u32,
    end: u32,
    item_cost: u64,
}

fn sources_and_units(rsms: &[Rsm], params: &GatherParams) -> (Vec<PixelSet>, Vec<Unit>, Vec<[f32; 4]>) {
    let mut sources = Vec::new();
    let mut units = Vec::new();
    let mut pattern: Vec<[f32; 4]> = Vec::new();
    for r in rsms {
        if params.method == Method::Vpl {
            let set = VplSet::new(r);
            let count = set.vpls.len() as u32;
            if count == 0 {
                continue;
            }
            let n = params.samples_for(set.share);
            // On the device the VPLs index the RSM's pixels; from the host only the VPLs travel.
            let pixels = Pixels::of(r.faces.iter(), || set.vpls.iter().map(pixel_light).collect());
            let vpl_pixel = match pixels {
                Pixels::Device(_) => set.pixel.clone(),
                Pixels::Host(_) => (0..count).collect(),
            };
            sources.push(PixelSet::Vpls {
                light: set.key,
                pixels,
                vpl_pixel,
                cdf: set.cdf.iter().zip(&set.pdf).map(|(c, p)| [*c, *p]).collect(),
            });
            // Every VPL once when the budget covers them all, as the CPU does.
            let (samples, end) = if n >= count { (0, count) } else { (n, n) };
            units.push(Unit {
                source: sources.len() - 1,
                samples,
                begin: 0,
                end,
                item_cost: VPL_COST,
            });
            continue;
        }
        let prep = PreparedRsm::new(r, params);
        let n = prep.pattern.xi1.len() as u32;
        if pattern.len() < n as usize {
            pattern = prep
                .pattern
                .xi1
                .iter()
                .zip(&prep.pattern.dx)
                .zip(&prep.pattern.dy)
                .map(|((x, dx), dy)| [*x, *dx, *dy, 0.0])
                .collect();
        }
        // `PreparedRsm` keeps the faces with flux, in order.
        let drawn = r.faces.iter().filter(|f| f.has_flux());
        for (k, (f, img)) in prep.faces.iter().zip(drawn).enumerate() {
            let (projection, scale) = projection_code(f.face.projection);
            sources.push(PixelSet::Face {
                light: prep.key,
                cube: prep.cube,
                index: k as u32,
                face: GpuFace {
                    origin: f.face.origin.to_array(),
                    projection,
                    forward: f.face.forward.to_array(),
                    scale,
                    right: f.face.right.to_array(),
                    size: f.size,
                    up: f.face.up.to_array(),
                    first_pixel: 0,
                    lo: f.lo.to_array(),
                    first_lit: 0,
                    hi: f.hi.to_array(),
                    lit_count: f.lit.len() as u32,
                    lit_rect: f.lit_rect,
                },
                pixels: Pixels::of(std::iter::once(img), || f.pixels.iter().map(pixel_light).collect()),
                lit: f.lit.clone(),
            });
            let end = if params.method == Method::RsmFull {
                f.lit.len() as u32
            } else {
                n
            };
            units.push(Unit {
                source: sources.len() - 1,
                samples: n,
                begin: 0,
                end,
                item_cost: 1,
            });
        }
    }
    (sources, units, pattern)
}

/// Cuts units into batches of at most `budget` iterations per invocation, splitting ranges.
fn batches(sources: &[PixelSet], units: &[Unit], budget: u64, max_items: usize) -> GpuResult<Vec<Batch>> {
    let mut out = vec![Batch::default()];
    for u in units {
        let mut begin = u.begin;
        while begin < u.end {
            let room = budget.saturating_sub(out.last().map_or(0, |b| b.cost));
            let fits = (room / u.item_cost) as u32;
            let size = source_items(&sources[u.source]);
            if size > max_items {
                return Err(GpuError(format!(
                    "an RSM of {size} pixels is larger than one storage binding holds"
                )));
            }
            let last = out.last().expect("one batch");
            if fits == 0 || last.pixel_count + size > max_items {
                if last.entries.is_empty() {
                    return Err(GpuError("one RSM term exceeds the per-dispatch loop budget".into()));
                }
                out.push(Batch::default());
                continue;
            }
            let end = u.end.min(begin + fits);
            push_entry(out.last_mut().expect("one batch"), sources, u, begin, end);
            begin = end;
        }
    }
    out.retain(|b| !b.entries.is_empty());
    Ok(out)
}

fn source_items(s: &PixelSet) -> usize {
    match s {
        PixelSet::Face { pixels, .. } | PixelSet::Vpls { pixels, .. } => pixels.len(),
    }
}

fn push_entry(b: &mut Batch, sources: &[PixelSet], u: &Unit, begin: u32, end: u32) {
    let slot = match b.uploaded.iter().find(|(s, _)| *s == u.source) {
        Some((_, slot)) => *slot,
        None => {
            let first_pixel = b.pixel_count as u32;
            b.pixel_parts.push((u.source, first_pixel));
            let slot = match &sources[u.source] {
                PixelSet::Face { face, pixels, lit, .. } => {
                    let mut face = *face;
                    face.first_pixel = first_pixel;
                    face.first_lit = b.lit.len() as u32;
                    b.lit.extend(lit.iter().map(|i| first_pixel + i));
                    b.pixel_count += pixels.len();
                    b.faces.push(face);
                    b.faces.len() as u32 - 1
                }
                PixelSet::Vpls {
                    pixels, vpl_pixel, cdf, ..
                } => {
                    let first = b.vpl_pixel.len() as u32;
                    b.vpl_pixel.extend(vpl_pixel.iter().map(|i| first_pixel + i));
                    b.vpl_cdf.extend_from_slice(cdf);
                    b.pixel_count += pixels.len();
                    first
                }
            };
            b.uploaded.push((u.source, slot));
            slot
        }
    };
    let mut e = GpuEntry {
        samples: u.samples,
        begin,
        end,
        ..bytemuck::Zeroable::zeroed()
    };
    match &sources[u.source] {
        PixelSet::Face { light, cube, index, .. } => {
            e.light = *light;
            e.face = slot;
            e.face_index = *index;
            e.cube = *cube as u32;
        }
        PixelSet::Vpls { light, vpl_pixel, .. } => {
            e.light = *light;
            e.first_vpl = slot;
            e.vpl_count = vpl_pixel.len() as u32;
        }
    }
    b.entries.push(e);
    b.cost += (end - begin) as u64 * u.item_cost + 1;
    b.terms += (end - begin) as u64;
}

pub struct GpuGatherer<'a> {
    pub gpu: &'a GpuContext,
    pub scene: &'a GpuScene,
    /// The bake's texel samples, uploaded once.
    pub samples: &'a GpuTexels,
    /// Texel samples in one submission; `None` sizes tiles by `DEFAULT_TILE_WORK`.
    pub tile: Option<usize>,
    pub scene_epsilon: f32,
}

/// What stays the same for every batch of one gather.
struct Pass<'p> {
    sources: &'p [PixelSet],
    pipeline: wgpu::ComputePipeline,
    pattern: wgpu::Buffer,
    /// Indirect irradiance of every sample, summed on the device over batches, and its back
    /// faces' part.
    out: wgpu::Buffer,
    out_back: wgpu::Buffer,
    texels: &'p Texels,
    uniform: GatherUniform,
}

impl GpuGatherer<'_> {
    /// Texel samples per submission: both faces of a sample can cost a full receiver.
    fn tile_size(&self, cost: u64, samples: usize) -> usize {
        let by_work = (DEFAULT_TILE_WORK / (2 * cost).max(1)).max(64) as usize;
        let by_groups = WORKGROUP as usize * self.gpu.limits.max_compute_workgroups_per_dimension as usize;
        let by_binding = crate::gpu::max_samples_per_binding(self.gpu);
        let tile = self
            .tile
            .unwrap_or(by_work)
            .clamp(1, by_groups.min(by_binding))
            .min(samples.max(1));
        quantized(tile).min(by_binding)
    }

    fn run(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        let gpu = self.gpu;
        let gpu_err = |e: GpuError| BakeError::Gpu(e.0);
        let method = method_code(params.method)?;
        let max_items = (gpu.max_binding() / std::mem::size_of::<GpuPixelLight>() as u64) as usize;
        let (sources, units, pattern) = sources_and_units(rsms, params);
        let n = texels.sample_count();
        let pass = Pass {
            sources: &sources,
            pipeline: gpu.compute_pipeline("gather", GATHER_WGSL, "main").map_err(gpu_err)?,
            pattern: gpu.storage("pattern", bytes(&pattern)).map_err(gpu_err)?,
            out: gpu
                .output("indirect irradiance", n.max(1) as u64 * 16)
                .map_err(gpu_err)?,
            out_back: gpu
                .output("indirect irradiance, back faces", n.max(1) as u64 * 16)
                .map_err(gpu_err)?,
            texels,
            uniform: GatherUniform {
                method,
                first: 0,
                count: 0,
                entry_count: 0,
                epsilon: texels.epsilon,
                scene_epsilon: self.scene_epsilon,
                seed: seed32(params.seed),
                // 0 encodes `cover`.
                radius: params.radius.fraction().unwrap_or(0.0),
                accumulate: 0,
                _pad: [0; 3],
            },
        };
        let mut budget = (ITERATION_LIMIT as u64) / 4;
        loop {
            let plan = batches(&sources, &units, budget, max_items).map_err(gpu_err)?;
            for (k, batch) in plan.iter().enumerate() {
                // Each batch advances the bar by its share of the samples.
                let share =
                    |c: u64| progress(c * (k as u64 + 1) / plan.len() as u64 - c * k as u64 / plan.len() as u64);
                self.batch(&pass, batch, k > 0, &share).map_err(gpu_err)?;
            }
            // One read-back per gather; `None`: some invocation came within the loop limit.
            let summed = if plan.is_empty() {
                Some(vec![glam::Vec3::ZERO; n])
            } else {
                read_irradiance(gpu, &pass.out, n).map_err(gpu_err)?
            };
            if let Some(irradiance) = summed {
                // The back parts' w holds no iteration count, so they never read as cut short.
                let back = match plan.is_empty() {
                    true => None,
                    false => read_irradiance(gpu, &pass.out_back, n).map_err(gpu_err)?,
                }
                .unwrap_or_else(|| vec![glam::Vec3::ZERO; n]);
                // Terms evaluated, at most: the CPU also skips faces behind each receiver.
                let faces_present = texels.face_count();
                let terms: u64 = plan.iter().map(|b| b.terms).sum();
                return Ok(GatherOutput {
                    irradiance,
                    samples: faces_present * terms,
                    back,
                });
            }
            if budget <= 1 {
                return Err(BakeError::Gpu(
                    "a single RSM term exceeds the driver's loop limit".into(),
                ));
            }
            // The batches were cut too coarse: cut them finer and gather again.
            budget /= 8;
        }
    }

    /// The batch's pixel lights in one buffer: copied on the device from where the RSM pass
    /// left them, written from the host for RSMs drawn on the CPU.
    fn pixels(&self, sources: &[PixelSet], batch: &Batch) -> GpuResult<wgpu::Buffer> {
        let gpu = self.gpu;
        let element = std::mem::size_of::<GpuPixelLight>() as u64;
        let size = batch.pixel_count.max(8) as u64 * element;
        gpu.fits("rsm pixels", size)?;
        let buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("rsm pixels"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        gpu.submit("rsm pixels", |enc| {
            for &(source, first) in &batch.pixel_parts {
                let (PixelSet::Face { pixels, .. } | PixelSet::Vpls { pixels, .. }) = &sources[source];
                let mut offset = first as u64 * element;
                match pixels {
                    Pixels::Host(v) if !v.is_empty() => gpu.queue.write_buffer(&buffer, offset, bytes(v)),
                    Pixels::Host(_) => {}
                    Pixels::Device(faces) => {
                        for (face, count) in faces {
                            enc.copy_buffer_to_buffer(face, 0, &buffer, offset, *count as u64 * element);
                            offset += *count as u64 * element;
                        }
                    }
                }
            }
        })?;
        Ok(buffer)
    }

    /// Adds one batch's irradiance to every sample's slot of `pass.out`, tile by tile.
    fn batch(&self, pass: &Pass, batch: &Batch, accumulate: bool, progress: &dyn Fn(u64)) -> GpuResult<()> {
        let gpu = self.gpu;
        let layout = pass.pipeline.get_bind_group_layout(0);
        let entries = gpu.storage("rsm entries", bytes(&batch.entries))?;
        let faces = gpu.storage("rsm faces", bytes(&batch.faces))?;
        let pixels = self.pixels(pass.sources, batch)?;
        let lit = gpu.storage("lit pixels", bytes(&batch.lit))?;
        let vpls = gpu.storage("vpl pixels", bytes(&batch.vpl_pixel))?;
        let cdf = gpu.storage("vpl cdf", bytes(&batch.vpl_cdf))?;
        let n = pass.texels.sample_count();
        let tile = self.tile_size(batch.cost, n);
        for (first, count) in tiles(n, tile) {
            let p = GatherUniform {
                // Keys count samples over the whole bake (`Texels::sample_base`).
                first: pass.texels.sample_base + first as u32,
                count: count as u32,
                entry_count: batch.entries.len() as u32,
                accumulate: accumulate as u32,
                ..pass.uniform
            };
            let uniform = gpu.uniform("gather params", bytes(&[p]));
            let bind = gpu.bind_resources(
                &layout,
                vec![
                    uniform.as_entire_binding(),
                    self.samples.window(first, count),
                    entries.as_entire_binding(),
                    faces.as_entire_binding(),
                    pixels.as_entire_binding(),
                    lit.as_entire_binding(),
                    pass.pattern.as_entire_binding(),
                    vpls.as_entire_binding(),
                    cdf.as_entire_binding(),
                    self.scene.bvh_nodes.as_entire_binding(),
                    self.scene.bvh_triangles.as_entire_binding(),
                    window::<[f32; 4]>(&pass.out, first, count),
                    window::<[f32; 4]>(&pass.out_back, first, count),
                ],
            );
            gpu.submit("gather", |enc| {
                let mut pass_enc = enc.begin_compute_pass(&Default::default());
                pass_enc.set_pipeline(&pass.pipeline);
                pass_enc.set_bind_group(0, &bind, &[]);
                pass_enc.dispatch_workgroups(groups(count, WORKGROUP as usize), 1, 1);
            })?;
            progress(count as u64);
        }
        Ok(())
    }
}

impl Gatherer for GpuGatherer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Gpu
    }

    fn gather(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        self.run(texels, rsms, params, progress)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn face(light: u32, pixels: usize) -> PixelSet {
        PixelSet::Face {
            light,
            cube: false,
            index: 0,
            face: bytemuck::Zeroable::zeroed(),
            pixels: Pixels::Host(vec![bytemuck::Zeroable::zeroed(); pixels]),
            lit: (0..pixels as u32).collect(),
        }
    }

    fn unit(source: usize, end: u32, item_cost: u64) -> Unit {
        Unit {
            source,
            samples: end,
            begin: 0,
            end,
            item_cost,
        }
    }

    /// Every range is covered once, no batch exceeds its loop budget or its binding.
    #[test]
    fn batches_cover_every_range_once_within_budget_and_binding() {
        let sources = vec![face(0, 100), face(1, 300), face(2, 50)];
        let units = vec![unit(0, 100, 1), unit(1, 300, 1), unit(2, 50, 7)];
        let (budget, max_items) = (120, 400);
        let plan = batches(&sources, &units, budget, max_items).unwrap();
        assert!(plan.len() > 1, "the budget forces several batches");
        let mut covered = vec![vec![0u32; 300]; 3];
        for b in &plan {
            assert!(
                b.cost <= budget + b.entries.len() as u64,
                "cost {} over {budget}",
                b.cost
            );
            assert!(b.pixel_count <= max_items);
            for e in &b.entries {
                // The entry's face was uploaded into this batch.
                let light = e.light as usize;
                assert!((e.face as usize) < b.faces.len());
                for i in e.begin..e.end {
                    covered[light][i as usize] += 1;
                }
            }
        }
        for (l, u) in units.iter().enumerate() {
            assert!(covered[l][..u.end as usize].iter().all(|&c| c == 1), "light {l}");
        }
    }

    #[test]
    fn a_source_larger_than_a_binding_is_an_error() {
        let sources = vec![face(0, 100)];
        let units = vec![unit(0, 100, 1)];
        assert!(batches(&sources, &units, 1000, 99).is_err());
        assert!(batches(&sources, &units, 1000, 100).is_ok());
    }
}
