//! Which hardware runs each stage. Under `--backend auto` the GPU runs what it can; when it has
//! no adapter, or fails mid-bake (device loss, out of memory, a validation error), the stage it
//! failed in and every later one run on the CPU, and the report says so. Under `--backend gpu`
//! the same failures stop the bake with an error. Every stage goes through one function,
//! `Backends::run`, with its GPU and CPU halves behind the pass's interface. Direct light from
//! emissive surfaces and the `reference` estimator run on the CPU under every backend.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::bounce::{self, cpu::CpuBouncer, gpu::GpuBouncer};
use crate::bvh::World;
use crate::denoise::{self, Denoiser, cpu::CpuDenoiser, gpu::GpuDenoiser};
use crate::direct::{DirectLighter, cpu::CpuDirect, gpu::GpuDirect};
use crate::error::{BakeError, Result};
use crate::gather::{GatherOutput, GatherParams, Gatherer, cpu::CpuGatherer, gpu::GpuGatherer};
use crate::gpu::scene::GpuScene;
use crate::gpu::{AdapterSummary, GpuContext, GpuTexels};
use crate::reach::ReachRays;
use crate::rsm::plan::{RsmPlan, render_planned};
use crate::rsm::{Rsm, cpu::CpuRsmRenderer, gpu::GpuRsmRenderer};
use crate::settings::{Backend, Hardware, Method};
use crate::texels::Texels;

/// A stage of the bake that has, or may have, a GPU half.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Punctual lights' direct light.
    Direct,
    /// Emissive surfaces' direct light (CPU only).
    DirectEmitters,
    Rsm,
    Gather,
    /// Bounces 2..N.
    Bounce,
    /// The lightmap denoiser.
    Denoise,
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = serde_json::to_value(self).ok();
        f.write_str(name.as_ref().and_then(|v| v.as_str()).unwrap_or("?"))
    }
}

/// What bake.json records: the adapter, and the hardware of every stage.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct BackendReport {
    pub adapter: Option<AdapterSummary>,
    pub stages: Vec<(Stage, Hardware)>,
    /// Why work moved from the GPU to the CPU, if it did.
    pub fallback: Option<String>,
    /// Why `--backend auto` baked on the CPU from the start (no GPU, or only a software one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub choice: Option<String>,
}

/// The GPU a bake holds: the device, the scene and, once texels exist, the texel samples.
pub struct Device {
    pub context: GpuContext,
    pub scene: GpuScene,
    /// The texel samples, with the address of the `Texels` they were uploaded from.
    samples: Option<(usize, GpuTexels)>,
}

/// The GPU probe on a thread of its own: creating the instance loads every installed driver
/// (30–60 ms with Mesa's), which the CPU-only passes before the first GPU-capable one
/// (unwrap, texels) hide.
pub struct Probe(Option<std::thread::JoinHandle<crate::gpu::GpuResult<GpuContext>>>);

impl Probe {
    /// Starts opening the GPU, unless `mode` is the CPU alone.
    pub fn start(mode: Backend) -> Probe {
        if mode == Backend::Cpu {
            return Probe(None);
        }
        Probe(
            std::thread::Builder::new()
                .name("gpu-probe".into())
                .spawn(GpuContext::new)
                .ok(),
        )
    }

    /// The opened device, or why there is none (probed here where no thread could start).
    fn join(self) -> crate::gpu::GpuResult<GpuContext> {
        match self.0 {
            Some(thread) => thread
                .join()
                .unwrap_or_else(|p| Err(crate::gpu::GpuError(crate::error::panic_message(&*p)))),
            None => GpuContext::new(),
        }
    }
}

pub struct Backends {
    mode: Backend,
    pub device: Option<Device>,
    tile: Option<usize>,
    pub stages: Vec<(Stage, Hardware)>,
    pub fallbacks: Vec<String>,
    unavailable: Option<String>,
    /// Why `auto` baked on the CPU, for bake.json.
    choice: Option<String>,
    error: Option<BakeError>,
}

impl Backends {
    pub fn open(probe: Probe, mode: Backend, world: World, tile: Option<usize>) -> Self {
        let mut s = Backends {
            mode,
            device: None,
            tile,
            stages: Vec::new(),
            fallbacks: Vec::new(),
            unavailable: None,
            choice: None,
            error: None,
        };
        if mode == Backend::Cpu {
            return s;
        }
        let context = match probe.join() {
            // lavapipe and other software rasterisers: the CPU backend is faster on the same cores.
            Ok(c) if mode == Backend::Auto && c.summary.device_type == "Cpu" && !software_gpu_allowed() => {
                Err(format!(
                    "the only GPU adapter is a software one ({}); baking on the CPU, which is faster here (--backend gpu uses it)",
                    c.summary.name
                ))
            }
            Ok(c) => Ok(c),
            Err(e) => Err(format!("no usable GPU ({e}); baking on the CPU")),
        };
        let opened = context.and_then(|c| {
            GpuScene::upload_with(&c, world.scene, Some(world.bvh))
                .map(|g| (c, g))
                .map_err(|e| format!("no usable GPU ({e}); baking on the CPU"))
        });
        match opened {
            Ok((context, scene)) => {
                s.device = Some(Device {
                    context,
                    scene,
                    samples: None,
                })
            }
            Err(why) if mode == Backend::Auto => {
                s.choice = Some(why.clone());
                s.unavailable = Some(why);
            }
            Err(why) => {
                let why = why.trim_end_matches("; baking on the CPU");
                s.error = Some(BakeError::Gpu(format!("--backend gpu: {why}")))
            }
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

    pub fn adapter(&self) -> Option<AdapterSummary> {
        self.device.as_ref().map(|d| d.context.summary.clone())
    }

    /// The report for bake.json, taking the stages recorded so far.
    pub fn report(&mut self) -> BackendReport {
        BackendReport {
            adapter: self.adapter(),
            stages: std::mem::take(&mut self.stages),
            fallback: self.fallbacks.first().cloned(),
            choice: self.choice.clone(),
        }
    }

    /// Notes that `stage` ran on `hardware` (a merge adds what its shards ran).
    pub fn record(&mut self, stage: Stage, hardware: Hardware) {
        if !self.stages.contains(&(stage, hardware)) {
            self.stages.push((stage, hardware));
        }
    }

    /// Handles a GPU failure in `stage`: an error under `gpu`, a move to the CPU under `auto`.
    fn failed(&mut self, stage: Stage, e: BakeError) -> Result<()> {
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
        self.device = None;
        Ok(())
    }

    /// Runs `stage`: on the GPU when there is one and `on_gpu` allows it, falling back (or
    /// failing) as the mode says; otherwise on the CPU.
    fn run<T>(
        &mut self,
        stage: Stage,
        texels: &Texels,
        on_gpu: bool,
        gpu: impl FnOnce(&Device, &GpuTexels) -> Result<T>,
        cpu: impl FnOnce() -> Result<T>,
    ) -> Result<T> {
        if on_gpu && let Some(device) = &mut self.device {
            let id = texels as *const Texels as usize;
            let uploaded = match device.samples.take() {
                Some((of, s)) if of == id => Ok(s),
                _ => GpuTexels::upload(&device.context, texels).map_err(|e| BakeError::Gpu(e.0)),
            };
            let ran = uploaded.and_then(|samples| {
                let out = gpu(device, &samples);
                device.samples = Some((id, samples));
                out
            });
            match ran {
                Ok(v) => {
                    self.record(stage, Hardware::Gpu);
                    return Ok(v);
                }
                Err(e) => self.failed(stage, e)?,
            }
        }
        self.record(stage, Hardware::Cpu);
        cpu()
    }

    /// Per direct source (punctual lights, then emissive surfaces), the direct irradiance of
    /// every texel sample; with `halves`, each emitter's as the mean of two half-grid estimates,
    /// with those estimates' variance (summed over emitters; zero without).
    pub fn direct(
        &mut self,
        world: World,
        texels: &Texels,
        settings: &crate::settings::BakeSettings,
        progress: &dyn Fn(u64),
    ) -> Result<crate::shard::DirectLight> {
        let lights = &world.scene.lights;
        let tile = self.tile.unwrap_or(1 << 18);
        let cpu = CpuDirect { world };
        let mut out = self.run(
            Stage::Direct,
            texels,
            true,
            |d, samples| {
                let lighter = GpuDirect {
                    gpu: &d.context,
                    scene: &d.scene,
                    samples,
                    tile,
                };
                lighter.punctual(lights, texels, progress)
            },
            || cpu.punctual(lights, texels, progress),
        )?;
        let n = texels.sample_count();
        // A punctual light is one term per receiving face.
        let faces: u64 = texels.faces.iter().map(|f| f.count_ones() as u64).sum();
        let mut direct = crate::shard::DirectLight {
            terms: vec![faces; out.len()],
            floors: vec![0.0; out.len()],
            per_light: Vec::new(),
            emitter_variance: vec![0.0; n],
            emitter_back: vec![Vec3::ZERO; n],
        };
        if world.scene.emitters.is_empty() {
            direct.per_light = out;
            return Ok(direct);
        }
        self.record(Stage::DirectEmitters, Hardware::Cpu);
        let floor = crate::direct::cpu::Floor {
            seed: settings.seed,
            target_error: settings.budgets_lights().then_some(settings.target_error),
            punctual_max: out.iter().flatten().map(|e| e.max_element()).fold(0.0, f32::max),
        };
        let mut push = |direct: &mut crate::shard::DirectLight, values: Vec<Vec3>, back: &[Vec3], terms, tau| {
            out.push(values);
            direct.terms.push(terms);
            direct.floors.push(tau);
            for (v, b) in direct.emitter_back.iter_mut().zip(back) {
                *v += *b;
            }
        };
        if !settings.denoise {
            for e in cpu.emitters(texels, &floor, progress) {
                let values = e.values.iter().map(|[v]| *v).collect();
                push(&mut direct, values, &e.back, e.terms, e.floor);
            }
            direct.per_light = out;
            return Ok(direct);
        }
        let (mut a_sum, mut b_sum) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
        let mut roulette = vec![0.0f32; n];
        for e in cpu.emitter_halves(texels, &floor, progress) {
            let (a, b): (Vec<Vec3>, Vec<Vec3>) = e.values.iter().map(|[a, b]| (*a, *b)).unzip();
            for s in 0..n {
                a_sum[s] += a[s];
                b_sum[s] += b[s];
                roulette[s] += e.roulette_variance[s];
            }
            push(&mut direct, crate::stats::mean(&a, &b), &e.back, e.terms, e.floor);
        }
        direct.emitter_variance = crate::stats::from_halves(&a_sum, &b_sum).1;
        for (v, r) in direct.emitter_variance.iter_mut().zip(&roulette) {
            *v += *r;
        }
        direct.per_light = out;
        Ok(direct)
    }

    /// The RSMs of `plan`.
    pub fn rsms(&mut self, world: World, texels: &Texels, plan: &RsmPlan) -> Result<Vec<Rsm>> {
        let scene = world.scene;
        self.run(
            Stage::Rsm,
            texels,
            true,
            |d, _| {
                let renderer = GpuRsmRenderer::new(&d.context, &d.scene).map_err(|e| BakeError::Gpu(e.0))?;
                render_planned(&renderer, scene, texels, plan)
            },
            || render_planned(&CpuRsmRenderer { bvh: world.bvh }, scene, texels, plan),
        )
    }

    /// The bounces after `first` (per texel sample of `reach`'s texels: a gathered first
    /// bounce, or the direct light): their sum per sample, and what bake.json records.
    pub fn bounces(
        &mut self,
        world: World,
        first: bounce::First,
        direct: &[Vec3],
        reach: &ReachRays,
        settings: &crate::settings::BakeSettings,
        progress: &dyn Fn(u64),
    ) -> Result<bounce::Bounced> {
        let tile = self.tile;
        self.run(
            Stage::Bounce,
            reach.texels(),
            true,
            |d, samples| {
                let bouncer = GpuBouncer::new(&d.context, &d.scene, samples, world.scene, tile);
                bounce::bounces(&bouncer, first, direct, reach, settings, progress)
            },
            || bounce::bounces(&CpuBouncer::new(world), first, direct, reach, settings, progress),
        )
    }

    /// The noisy signal `input` (per texel), filtered over the lightmap, and where it ran.
    pub fn denoise(
        &mut self,
        world: World,
        guide: &denoise::Guide,
        input: &denoise::Noisy,
    ) -> Result<(denoise::Noisy, Hardware)> {
        self.run(
            Stage::Denoise,
            guide.texels,
            true,
            |d, _| {
                let denoiser = GpuDenoiser {
                    gpu: &d.context,
                    gpu_scene: &d.scene,
                };
                Ok((denoiser.denoise(guide, input)?, Hardware::Gpu))
            },
            || Ok((CpuDenoiser { world }.denoise(guide, input)?, Hardware::Cpu)),
        )
    }

    /// Indirect irradiance of every texel sample from `rsms` (or the reference path tracer).
    pub fn gather(
        &mut self,
        world: World,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        let tile = self.tile;
        self.run(
            Stage::Gather,
            texels,
            params.method != Method::Reference,
            |d, samples| {
                let g = GpuGatherer {
                    gpu: &d.context,
                    scene: &d.scene,
                    samples,
                    tile,
                    scene_epsilon: world.scene.surface_epsilon(),
                };
                g.gather(texels, rsms, params, progress)
            },
            || CpuGatherer { world }.gather(texels, rsms, params, progress),
        )
    }
}

/// Whether `auto` may take a software adapter: only where a test asks (`testing::hooks`).
fn software_gpu_allowed() -> bool {
    #[cfg(feature = "testing")]
    return crate::testing::hooks::software_gpu_allowed();
    #[cfg(not(feature = "testing"))]
    false
}
