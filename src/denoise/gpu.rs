//! The à-trous filter on the GPU (shaders/denoise.wgsl): one dispatch per level over every
//! texel, V(p, q) from a shadow ray through the BVH2 the other passes trace, the values
//! ping-ponging between two device buffers and read back once.

use glam::Vec3;

use super::{Denoiser, Guide, LEVELS, Noisy};
use crate::error::{BakeError, Result};
use crate::gpu::contract::WORKGROUP;
use crate::gpu::contract::{DENOISE_WGSL, DenoiseUniform, GpuDenoiseTexel, vec4};
use crate::gpu::scene::GpuScene;
use crate::gpu::{GpuContext, GpuError, GpuResult, ITERATION_LIMIT, bytes, groups};
use crate::settings::Hardware;

/// Layers the shader filters together at most.
const MAX_LAYERS: usize = 4;

pub struct GpuDenoiser<'a> {
    pub gpu: &'a GpuContext,
    pub gpu_scene: &'a GpuScene,
}

impl GpuDenoiser<'_> {
    fn run(&self, guide: &Guide, input: &Noisy) -> GpuResult<Noisy> {
        let (gpu, t) = (self.gpu, guide.texels);
        let (n, layers) = (t.texel_count(), input.layers.len());
        if layers > MAX_LAYERS {
            return Err(GpuError(format!(
                "the denoiser filters at most {MAX_LAYERS} layers, not {layers}"
            )));
        }
        let texels: Vec<GpuDenoiseTexel> = (0..n)
            .map(|i| GpuDenoiseTexel {
                position: guide.neighbour[i].position.to_array(),
                size: guide.size[i],
                normal: guide.neighbour[i].normal.to_array(),
                chart: t.chart[i],
                page: t.page[i],
                pixel: t.pixel[i],
                instance: t.instance[i],
                reach: guide.reach[i],
            })
            .collect();
        let values: Vec<[f32; 4]> = input
            .layers
            .iter()
            .flat_map(|l| l.iter().map(|v| vec4(*v, 0.0)))
            .collect();
        let pipeline = gpu.compute_pipeline("denoise", DENOISE_WGSL, "main")?;
        let texels_buf = gpu.storage("denoise texels", bytes(&texels))?;
        let texel_of = gpu.storage("page texels", bytes(guide.lookup.texels()))?;
        let size_values = (n * layers).max(1) as u64 * 16;
        let size_variance = n.max(1) as u64 * 4;
        let mut values_in = gpu.storage("denoise values", bytes(&values))?;
        let mut variance_in = gpu.storage("denoise variance", bytes(&input.variance))?;
        let bind_layout = pipeline.get_bind_group_layout(0);
        // The variance prefilter at steps 1, then the levels.
        let passes = std::iter::once((1, 1u32)).chain((0..LEVELS).map(|l| (1 << l, 0u32)));
        for (step, prefilter) in passes {
            let values_out = gpu.output("denoised values", size_values)?;
            let variance_out = gpu.output("denoised variance", size_variance)?;
            let params = DenoiseUniform {
                step,
                prefilter,
                layers: layers as u32,
                texel_count: n as u32,
                width: t.width,
                height: t.height,
                epsilon: t.epsilon,
                _pad: 0,
            };
            let uniform = gpu.uniform("denoise params", bytes(&[params]));
            let bind = gpu.bind_resources(
                &bind_layout,
                vec![
                    uniform.as_entire_binding(),
                    texels_buf.as_entire_binding(),
                    self.gpu_scene.bvh_nodes.as_entire_binding(),
                    self.gpu_scene.bvh_triangles.as_entire_binding(),
                    texel_of.as_entire_binding(),
                    values_in.as_entire_binding(),
                    variance_in.as_entire_binding(),
                    values_out.as_entire_binding(),
                    variance_out.as_entire_binding(),
                ],
            );
            gpu.submit("denoise", |enc| {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups(n, WORKGROUP as usize), 1, 1);
            })?;
            values_in = values_out;
            variance_in = variance_out;
        }
        let raw = gpu.read(&values_in, size_values)?;
        let v: &[[f32; 4]] = bytemuck::cast_slice(&raw);
        if v.iter().any(|p| p[3] >= ITERATION_LIMIT) {
            return Err(GpuError(
                "a denoiser visibility ray exceeded the driver's loop limit".into(),
            ));
        }
        let layers = v
            .chunks(n.max(1))
            .take(layers)
            .map(|c| c.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect())
            .collect();
        let variance = bytemuck::cast_slice::<u8, f32>(&gpu.read(&variance_in, size_variance)?)[..n].to_vec();
        Ok(Noisy { layers, variance })
    }
}

impl Denoiser for GpuDenoiser<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Gpu
    }

    fn denoise(&self, guide: &Guide, input: &Noisy) -> Result<Noisy> {
        self.run(guide, input).map_err(|e| BakeError::Gpu(e.0))
    }
}
