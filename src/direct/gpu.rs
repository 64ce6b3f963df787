//! Direct light from punctual lights on the GPU (shaders/direct.wgsl): the same formula and the
//! same shadow rays as the CPU half, traced through a BVH2 in WGSL rather than shadow maps, so
//! shadows match the CPU's ray by ray instead of up to a map's resolution and bias.

use glam::Vec3;

use crate::gpu::scene::GpuScene;
use crate::gpu::{GpuContext, GpuError, GpuLight, GpuResult, bytes, groups, read_irradiance, texel_samples, tiles};
use crate::light::Light;
use crate::texels::Texels;

const SOURCE: &str = concat!(
    include_str!("../../shaders/light.wgsl"),
    include_str!("../../shaders/bvh.wgsl"),
    include_str!("../../shaders/direct.wgsl")
);

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    light: GpuLight,
    first: u32,
    count: u32,
    epsilon: f32,
    _pad: u32,
}

/// Per light, the direct irradiance of every texel sample; `tile` samples per dispatch.
pub fn punctual(
    gpu: &GpuContext,
    scene: &GpuScene,
    lights: &[Light],
    texels: &Texels,
    tile: usize,
    progress: &dyn Fn(u64),
) -> GpuResult<Vec<Vec<Vec3>>> {
    let pipeline = gpu.compute_pipeline("direct", SOURCE, "main")?;
    let layout = pipeline.get_bind_group_layout(0);
    let n = texels.sample_count();
    let tile = tile.min(n.max(1)).min(crate::gpu::max_samples_per_binding(gpu));
    let out = gpu.output("direct irradiance", tile as u64 * 16)?;
    let mut per_light = Vec::with_capacity(lights.len());
    for light in lights {
        let mut e = Vec::with_capacity(n);
        for (first, count) in tiles(n, tile) {
            let params = Params {
                light: light.into(),
                first: first as u32,
                count: count as u32,
                epsilon: texels.epsilon,
                _pad: 0,
            };
            let uniform = gpu.uniform("direct params", bytes(&[params]));
            let samples = gpu.storage("texel samples", bytes(&texel_samples(texels, first..first + count)))?;
            let bind = gpu.bind(
                &layout,
                &[&uniform, &samples, &scene.bvh_nodes, &scene.bvh_triangles, &out],
            );
            gpu.submit("direct", |enc| {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups(count, 64), 1, 1);
            })?;
            // A shadow ray longer than llvmpipe's loop limit would have been cut short.
            let values = read_irradiance(gpu, &out, count)?
                .ok_or_else(|| GpuError("a shadow ray exceeded the driver's loop limit".into()))?;
            e.extend(values);
            progress(count as u64);
        }
        per_light.push(e);
    }
    Ok(per_light)
}
