//! The bake's texel samples on the device, uploaded once and bound tile by tile.

use wgpu::util::DeviceExt;

use super::contract::{GpuSample, vec4};
use super::{GpuContext, GpuError, GpuResult, bytes};
use crate::texels::FOOTPRINT;

/// The texel samples, uploaded once per bake and read by every compute pass, tile by tile:
/// each tile binds its window of the buffer (tiles are whole multiples of `TILE_QUANTUM`
/// samples, so every window starts at an aligned offset).
pub struct GpuTexels {
    pub buffer: wgpu::Buffer,
    pub count: usize,
    /// Per sample, its footprint's points (`Texels::footprint`, as `[x, y, z, 0]`); one zero
    /// where the samples have none.
    footprint: wgpu::Buffer,
    /// Points per sample in `footprint`: `texels::FOOTPRINT`, or 0 (read the sample itself).
    pub footprint_points: u32,
}

/// Samples per tile are a multiple of this: 16 samples are 768 bytes of `GpuSample`, 1024 of
/// footprints and 256 of output, whole multiples of every adapter's storage offset alignment
/// (at most 256).
pub const TILE_QUANTUM: usize = 16;

impl GpuTexels {
    pub fn upload(gpu: &GpuContext, texels: &crate::texels::Texels) -> GpuResult<Self> {
        let samples: Vec<GpuSample> = (0..texels.sample_count())
            .map(|s| GpuSample {
                position: texels.position[s].to_array(),
                faces: texels.faces[s] as u32,
                normal: vec4(texels.normal[s], 0.0),
                geometric_normal: vec4(texels.geometric_normal[s], 0.0),
            })
            .collect();
        let footprint: Vec<[[f32; 4]; FOOTPRINT]> = texels
            .footprint
            .iter()
            .map(|points| points.map(|p| vec4(p, 0.0)))
            .collect();
        let size = std::mem::size_of_val(&samples[..]).max(std::mem::size_of_val(&footprint[..])) as u64;
        if size > gpu.limits.max_buffer_size {
            return Err(GpuError(format!(
                "{} texel samples need {} MiB, more than the adapter's {} MiB buffer limit",
                samples.len(),
                size >> 20,
                gpu.limits.max_buffer_size >> 20
            )));
        }
        let storage = |label: &str, contents: &[u8]| {
            gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: if contents.is_empty() { &[0; 256] } else { contents },
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        Ok(GpuTexels {
            buffer: storage("texel samples", bytes(&samples)),
            count: samples.len(),
            footprint: storage("texel footprints", bytes(&footprint)),
            footprint_points: if footprint.is_empty() { 0 } else { FOOTPRINT as u32 },
        })
    }

    /// The samples `first..first + count` as a binding.
    pub fn window(&self, first: usize, count: usize) -> wgpu::BindingResource<'_> {
        window::<GpuSample>(&self.buffer, first, count)
    }

    /// Their footprints' points as a binding (the one zero where there are none).
    pub fn footprint_window(&self, first: usize, count: usize) -> wgpu::BindingResource<'_> {
        match self.footprint_points {
            0 => self.footprint.as_entire_binding(),
            _ => window::<[[f32; 4]; FOOTPRINT]>(&self.footprint, first, count),
        }
    }
}

/// Elements `first..first + count` of a buffer of `T` as a binding.
pub fn window<T>(buffer: &wgpu::Buffer, first: usize, count: usize) -> wgpu::BindingResource<'_> {
    let size = std::mem::size_of::<T>() as u64;
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer,
        offset: first as u64 * size,
        size: std::num::NonZeroU64::new(count.max(1) as u64 * size),
    })
}

/// Bytes a sample takes in the larger of its two bindings: its `GpuSample`, or its footprint.
const SAMPLE_STRIDE: usize = {
    let (sample, footprint) = (
        std::mem::size_of::<GpuSample>(),
        std::mem::size_of::<[[f32; 4]; FOOTPRINT]>(),
    );
    if sample > footprint { sample } else { footprint }
};

/// The most texel samples one tile may hold: what one binding of samples (or of their
/// footprints) takes, in whole quanta.
pub fn max_samples_per_binding(gpu: &GpuContext) -> usize {
    let n = (gpu.max_binding() / SAMPLE_STRIDE as u64) as usize;
    (n / TILE_QUANTUM * TILE_QUANTUM).max(TILE_QUANTUM)
}

/// A tile size rounded up to whole quanta.
pub fn quantized(tile: usize) -> usize {
    tile.max(1).next_multiple_of(TILE_QUANTUM)
}
