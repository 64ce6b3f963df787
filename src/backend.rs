//! Which backend runs each stage. Under `--backend auto` the GPU runs what it can; when it has
//! no adapter, or fails mid-bake (device loss, out of memory, a validation error), the stage it
//! failed in and every later one run on the CPU, and the report says so. Under `--backend gpu`
//! the same failures stop the bake with an error. Direct light from emissive surfaces and the
//! `reference` estimator run on the CPU under every backend.

use glam::Vec3;
use serde::Serialize;

use crate::bvh::SceneBvh;
use crate::error::{BakeError, Result};
use crate::gather::{GatherOutput, GatherParams, Gatherer, cpu::CpuGatherer, gpu::GpuGatherer};
use crate::gpu::scene::GpuScene;
use crate::gpu::{AdapterSummary, GpuContext};
use crate::rsm::{Rsm, cpu::CpuRsmRenderer, gpu::GpuRsmRenderer};
use crate::scene::{Bounds, Scene};
use crate::settings::{Backend, Method};
use crate::texels::Texels;

/// What bake.json records: the adapter, and the backend of every stage.
#[derive(Clone, Debug, Default, Serialize)]
pub struct BackendReport {
    pub adapter: Option<AdapterSummary>,
    pub stages: Vec<(String, String)>,
    /// Why work moved from the GPU to the CPU, if it did.
    pub fallback: Option<String>,
}

pub struct GpuStages {
    mode: Backend,
    pub ctx: Option<(GpuContext, GpuScene)>,
    tile: Option<usize>,
    pub stages: Vec<(String, String)>,
    pub fallbacks: Vec<String>,
    unavailable: Option<String>,
    error: Option<BakeError>,
}

impl GpuStages {
    pub fn open(mode: Backend, scene: &Scene, tile: Option<usize>) -> Self {
        let mut s = GpuStages {
            mode,
            ctx: None,
            tile,
            stages: Vec::new(),
            fallbacks: Vec::new(),
            unavailable: None,
            error: None,
        };
        if mode == Backend::Cpu {
            return s;
        }
        let opened = GpuContext::new().and_then(|c| GpuScene::upload(&c, scene).map(|g| (c, g)));
        match opened {
            Ok(ctx) => s.ctx = Some(ctx),
            Err(e) if mode == Backend::Auto => s.unavailable = Some(format!("no usable GPU ({e}); baking on the CPU")),
            Err(e) => s.error = Some(BakeError::Gpu(format!("--backend gpu: {e}"))),
        }
        s
    }

    /// The one line `auto` prints when it bakes on the CPU for want of a GPU.
    pub fn unavailable(&mut self) -> Option<String> {
        self.unavailable.take()
    }

    /// The error `--backend gpu` stops with when there is no GPU.
    pub fn error(&mut self) -> Result<()> {
        self.error.take().map_or(Ok(()), Err)
    }

    fn record(&mut self, stage: &str, backend: &str) {
        if !self.stages.iter().any(|(s, b)| s == stage && b == backend) {
            self.stages.push((stage.into(), backend.into()));
        }
    }

    /// Handles a GPU failure in `stage`: an error under `gpu`, a move to the CPU under `auto`.
    fn failed(&mut self, stage: &str, e: BakeError) -> Result<()> {
        let msg = match e {
            BakeError::Gpu(m) => m,
            other => return Err(other),
        };
        if self.mode == Backend::Gpu {
            return Err(BakeError::Gpu(format!("{stage} failed on the GPU: {msg}")));
        }
        self.fallbacks.push(format!(
            "the GPU failed in the {stage} stage ({msg}); it and later stages ran on the CPU"
        ));
        self.ctx = None;
        Ok(())
    }

    pub fn direct(
        &mut self,
        scene: &Scene,
        bvh: &SceneBvh,
        texels: &Texels,
        seed: u64,
        progress: &dyn Fn(u64),
    ) -> Result<Vec<Vec<Vec3>>> {
        let mut per_light = None;
        if let Some((gpu, gscene)) = &self.ctx {
            let tile = self.tile.unwrap_or(1 << 18);
            let run = crate::direct::gpu::punctual(gpu, gscene, &scene.lights, texels, tile, progress);
            match run {
                Ok(v) => per_light = Some(v),
                Err(e) => self.failed("direct", BakeError::Gpu(e.0))?,
            }
        }
        let backend = if per_light.is_some() { "gpu" } else { "cpu" };
        self.record("direct", backend);
        let mut out = per_light.unwrap_or_else(|| crate::direct::punctual(scene, bvh, texels, progress));
        if !scene.emitters.is_empty() {
            self.record("direct_emitters", "cpu");
            out.extend(crate::direct::emitters(scene, bvh, texels, seed, progress));
        }
        Ok(out)
    }

    /// RSMs at a size per light and emitter, directional faces optionally fitted to `fits`.
    pub fn rsms(
        &mut self,
        scene: &Scene,
        bvh: &SceneBvh,
        texels: &Texels,
        sizes: &[Option<u32>],
        fits: &[Option<Bounds>],
    ) -> Result<Vec<Rsm>> {
        if let Some((gpu, gscene)) = &self.ctx {
            let run = GpuRsmRenderer::new(gpu, gscene)
                .map_err(|e| BakeError::Gpu(e.0))
                .and_then(|r| crate::bake::render_planned(&r, scene, texels, sizes, fits));
            match run {
                Ok(rsms) => {
                    self.record("rsm", "gpu");
                    return Ok(rsms);
                }
                Err(e) => self.failed("rsm", e)?,
            }
        }
        self.record("rsm", "cpu");
        crate::bake::render_planned(&CpuRsmRenderer { bvh }, scene, texels, sizes, fits)
    }

    pub fn gather(
        &mut self,
        scene: &Scene,
        bvh: &SceneBvh,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        if let Some((gpu, gscene)) = &self.ctx
            && params.method != Method::Reference
        {
            let g = GpuGatherer {
                gpu,
                scene: gscene,
                tile: self.tile,
                scene_epsilon: scene.surface_epsilon(),
            };
            match g.gather(texels, rsms, params, progress) {
                Ok(out) => {
                    self.record("gather", "gpu");
                    return Ok(out);
                }
                Err(e) => self.failed("gather", e)?,
            }
        }
        self.record("gather", "cpu");
        CpuGatherer { scene, bvh }.gather(texels, rsms, params, progress)
    }
}
