//! Direct light from punctual lights on the GPU (shaders/direct.wgsl): the same formula and the
//! same shadow rays as the CPU half, traced through a BVH2 in WGSL rather than shadow maps, so
//! shadows match the CPU's ray by ray instead of up to a map's resolution and bias. The texel
//! samples are the bake's one upload; each light's values are read back once.

use glam::Vec3;

use super::DirectLighter;
use crate::error::{BakeError, Result};
use crate::gpu::contract::WORKGROUP;
use crate::gpu::contract::{DIRECT_WGSL, DirectUniform};
use crate::gpu::scene::GpuScene;
use crate::gpu::{
    GpuContext, GpuError, GpuResult, GpuTexels, bytes, groups, quantized, read_irradiance, tiles, window,
};
use crate::light::Light;
use crate::settings::Hardware;
use crate::texels::Texels;

pub struct GpuDirect<'a> {
    pub gpu: &'a GpuContext,
    pub scene: &'a GpuScene,
    pub samples: &'a GpuTexels,
    /// Texel samples per dispatch.
    pub tile: usize,
}

impl GpuDirect<'_> {
    fn run(&self, lights: &[Light], texels: &Texels, progress: &dyn Fn(u64)) -> GpuResult<Vec<Vec<Vec3>>> {
        let gpu = self.gpu;
        let pipeline = gpu.compute_pipeline("direct", DIRECT_WGSL, "main")?;
        let layout = pipeline.get_bind_group_layout(0);
        let n = texels.sample_count();
        let tile = quantized(self.tile.min(n.max(1))).min(crate::gpu::max_samples_per_binding(gpu));
        let out = gpu.output("direct irradiance", n.max(1) as u64 * 16)?;
        let mut per_light = Vec::with_capacity(lights.len());
        for light in lights {
            for (first, count) in tiles(n, tile) {
                let params = DirectUniform {
                    light: light.into(),
                    first: first as u32,
                    count: count as u32,
                    epsilon: texels.epsilon,
                    accumulate: 0,
                    footprint_points: self.samples.footprint_points,
                    _pad: [0; 3],
                };
                let uniform = gpu.uniform("direct params", bytes(&[params]));
                let bind = gpu.bind_resources(
                    &layout,
                    vec![
                        uniform.as_entire_binding(),
                        self.samples.window(first, count),
                        self.scene.bvh_nodes.as_entire_binding(),
                        self.scene.bvh_triangles.as_entire_binding(),
                        window::<[f32; 4]>(&out, first, count),
                        self.samples.footprint_window(first, count),
                    ],
                );
                gpu.submit("direct", |enc| {
                    let mut pass = enc.begin_compute_pass(&Default::default());
                    pass.set_pipeline(&pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(groups(count, WORKGROUP as usize), 1, 1);
                })?;
                progress(count as u64);
            }
            // A shadow ray longer than llvmpipe's loop limit would have been cut short.
            let values = read_irradiance(gpu, &out, n)?
                .ok_or_else(|| GpuError("a shadow ray exceeded the driver's loop limit".into()))?;
            per_light.push(values);
        }
        Ok(per_light)
    }
}

impl DirectLighter for GpuDirect<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Gpu
    }

    fn punctual(&self, lights: &[Light], texels: &Texels, progress: &dyn Fn(u64)) -> Result<Vec<Vec<Vec3>>> {
        self.run(lights, texels, progress).map_err(|e| BakeError::Gpu(e.0))
    }
}
