//! The bake as a visible sequence of passes (numbered as on the crate page): BVH → the shared
//! passes (unwrap → texels → direct → RSM → plan), which a cache may hold → each texel's own
//! light (the gather, emitters' texels), which a shard computes for its texels → bounces →
//! denoise → pages (dilate) → seams. `run` is that list; what to draw and gather is planned in
//! `quality`, the memory estimate is `memory`'s, and timings are recorded per pass.

use std::time::Instant;

use glam::Vec3;

use crate::backend::Probe;
pub use crate::backend::{BackendReport, Backends};
use crate::bvh::{SceneBvh, World};
use crate::direct;
use crate::error::{BakeError, Result};
use crate::gather::{GatherOutput, GatherParams, emitter};
use crate::post::{self, Page};
use crate::progress::Progress;
use crate::quality;
use crate::reach::ReachRays;
use crate::rsm::Rsm;
use crate::rsm::plan::RsmPlan;
use crate::scene::Scene;
use crate::settings::{Backend, BakeSettings, Hardware, Method, Quality};
use crate::shard::{DirectLight, Lit, Shared};
use crate::source::Numbering;
use crate::texels::{self, Texels};
use crate::timing::Timed;
use crate::unwrap::{self, Atlas};

/// A finished bake in memory.
pub struct Baked {
    pub scene: Scene,
    pub atlas: Atlas,
    pub texels: Texels,
    pub rsms: Vec<Rsm>,
    /// Per light, direct irradiance of every texel sample.
    pub direct_per_light: Vec<Vec<Vec3>>,
    /// Per texel sample.
    pub direct: Vec<Vec3>,
    pub indirect: Vec<Vec3>,
    pub pages: Vec<Page>,
    /// How each page's EXR is stored (half, or f32 where half would overflow).
    pub storage: Vec<crate::output::exr::Storage>,
    pub timings: Vec<(Timed, f64)>,
    pub gather_samples: u64,
    /// What each source cost (`direct::budget`).
    pub cost: SourceCost,
    /// The memory estimate `--max-memory` is held to.
    pub memory: crate::memory::Estimate,
    /// The adapter, and which backend ran each stage.
    pub backends: BackendReport,
    /// `--quality auto`'s choice for every light and emitter (empty otherwise).
    pub plans: Vec<crate::quality::LightPlan>,
    /// `--quality auto`'s scene-wide choice: per-light plans or the reference, with the cost
    /// model and predictions behind it.
    pub scene_plan: Option<crate::quality::ScenePlan>,
    /// Bounces 2..N: how many, and each one's flux (`None` with one bounce or the reference).
    pub bounces: Option<crate::bounce::BounceReport>,
    /// What the denoiser did (`None` with `--denoise off`).
    pub denoised: Option<crate::denoise::DenoiseReport>,
    /// The seams stitched and their error before and after (`None` with `--stitch off`).
    pub seams: Option<crate::seams::SeamReport>,
    /// Page texels set to zero for light that was negative or not finite (`post::clamp_to_valid`).
    pub clamped: usize,
    pub warnings: Vec<String>,
}

struct Timer(Vec<(Timed, f64)>, Instant);

impl Timer {
    fn lap(&mut self, pass: Timed) {
        let now = Instant::now();
        self.0.push((pass, (now - self.1).as_secs_f64()));
        self.1 = now;
    }

    /// Leaves `time` out of the current pass's lap (the repeats of a pass that count once).
    fn leave_out(&mut self, time: std::time::Duration) {
        self.1 += time;
    }
}

/// How a bake runs, as opposed to what it computes (`BakeSettings`): none of this changes the
/// result beyond the GPU's float tolerance, so none of it is compared by `check`.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    pub progress: Progress,
    /// Refuse bakes whose estimated peak exceeds this many bytes.
    pub max_memory: Option<u64>,
    pub backend: Backend,
    /// Texel samples per GPU dispatch; `None` bounds each dispatch's work instead.
    pub gpu_tile: Option<usize>,
    /// Runs of the bounce pass within the bake (`bench --bounce-repeat`), each giving the same
    /// result; its time is the fastest run's. At least 1.
    pub bounce_repeat: u32,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            progress: Progress::hidden(),
            max_memory: None,
            backend: Backend::Cpu,
            gpu_tile: None,
            bounce_repeat: 1,
        }
    }
}

/// Runs every pass on `scene` on the CPU.
pub fn bake(scene: Scene, settings: &BakeSettings, progress: Progress) -> Result<Baked> {
    bake_with(
        scene,
        settings,
        &RunOptions {
            progress,
            ..Default::default()
        },
    )
}

/// `bake` with a backend, refusing to start the passes after unwrapping when the memory
/// estimate exceeds `options.max_memory`.
pub fn bake_with(scene: Scene, settings: &BakeSettings, options: &RunOptions) -> Result<Baked> {
    match run(scene, settings, options, Part::Whole, None)? {
        Outcome::Baked(baked) => Ok(*baked),
        Outcome::Shard(_) => unreachable!("a whole bake returns a bake"),
    }
}

/// The bake that checked `shards` make together: the passes after the cut over their joined
/// lighting.
pub fn merge(
    shards: crate::shard::merge::Shards,
    options: &RunOptions,
    cache: Option<&crate::shard::cache::Cache>,
) -> Result<(Baked, BakeSettings)> {
    let crate::shard::merge::Shards {
        scene,
        settings,
        partition,
        lit,
    } = shards;
    match run(scene, &settings, options, Part::Merge(partition, lit), cache)? {
        Outcome::Baked(baked) => Ok((*baked, settings)),
        Outcome::Shard(_) => unreachable!("a merge returns a bake"),
    }
}

/// Which part of a bake `run` computes. The cut lies after the passes each texel computes on
/// its own (direct light, the first bounce): a shard computes them for its texels, a merge
/// takes them from every shard and runs what needs every texel (bounces 2..N, denoising,
/// dilation, seams).
pub enum Part {
    Whole,
    /// `bake --shard I/N`.
    Shard(crate::shard::ShardSpec),
    /// `merge`: the shards' lighting in shard order, and the cut they were made with, which
    /// must be this scene's.
    Merge(crate::shard::partition::Partition, Vec<Lit>),
}

pub enum Outcome {
    Baked(Box<Baked>),
    Shard(Box<crate::shard::ShardOutput>),
}

/// The bake as its passes, in order; `part` says where it starts and stops. `cache` holds the
/// shared passes of earlier runs with the same inputs, settings and hardware.
pub fn run(
    scene: Scene,
    settings: &BakeSettings,
    options: &RunOptions,
    part: Part,
    cache: Option<&crate::shard::cache::Cache>,
) -> Result<Outcome> {
    settings.validate()?;
    let progress = options.progress;
    let mut timer = Timer(Vec::new(), Instant::now());
    let mut warnings = scene.warnings.clone();

    // The GPU opens on a thread of its own while the passes before the first that may use it
    // run; with a cache the hardware is part of the cache's key, so it is waited for first.
    let probe = Probe::start(options.backend);
    let bvh = build_bvh(&scene, options.backend != Backend::Cpu)?;
    timer.lap(Timed::Bvh);
    let world = World {
        scene: &scene,
        bvh: &bvh,
    };
    let mut layout = match cache {
        None => Some(lay_out(world, settings, options, &mut timer)?),
        Some(_) => None,
    };
    let mut backends = Backends::open(probe, options.backend, world, options.gpu_tile);
    warnings.extend(backends.unavailable());
    backends.error()?;
    if options.backend != Backend::Cpu {
        timer.lap(Timed::GpuInit);
    }

    let hardware = if backends.device.is_some() {
        Hardware::Gpu
    } else {
        Hardware::Cpu
    };
    let key = crate::shard::cache::key(&scene, settings, hardware);
    let (mut shared, from_cache) = match cache.map(|c| c.load(&key)).transpose()?.flatten() {
        Some(shared) => {
            timer.lap(Timed::CacheRead);
            crate::memory::check_memory(&scene, &shared.atlas, settings, (options.max_memory, options.backend))?;
            (shared, true)
        }
        None => {
            let layout = match layout.take() {
                Some(layout) => layout,
                None => lay_out(world, settings, options, &mut timer)?,
            };
            let shared = share(layout, &mut backends, world, settings, progress, &mut timer)?;
            if let Some(c) = cache {
                c.store(&key, &shared)?;
                timer.lap(Timed::CacheWrite);
            }
            (shared, false)
        }
    };
    backends.stages = shared.stages.clone();
    warnings.extend(shared.warnings.iter().cloned());

    let lit = match part {
        Part::Whole => light(
            &mut backends,
            world,
            &shared,
            &shared.texels,
            settings,
            progress,
            &mut timer,
        )?,
        Part::Shard(spec) => {
            let plan = crate::shard::partition::Partition::of(&scene, &shared, settings, spec.count);
            let range = plan.ranges[spec.index as usize].clone();
            if progress.enabled {
                eprintln!("{}", plan.describe(spec));
            }
            let texels = shared.texels.subset(range.clone());
            let lit = light(&mut backends, world, &shared, &texels, settings, progress, &mut timer)?;
            return Ok(Outcome::Shard(Box::new(crate::shard::ShardOutput {
                spec,
                scene: scene.path.display().to_string(),
                inputs: scene.sources.clone(),
                texels: range,
                samples: texels.sample_base as usize..texels.sample_base as usize + texels.sample_count(),
                partition: plan,
                lit,
                cache_key: key,
                from_cache,
                adapter: backends.adapter(),
                timings: timer.0,
                warnings,
            })));
        }
        Part::Merge(cut, parts) => {
            // The ranges are the cut; the costs are only estimates, read back from JSON.
            let ours = crate::shard::partition::Partition::of(&scene, &shared, settings, cut.ranges.len() as u32);
            if cut.ranges != ours.ranges {
                return Err(BakeError::input(
                    &scene.path,
                    "the shards were cut from other texels than this scene and settings give",
                ));
            }
            let lit = Lit::join(parts);
            if lit.sample_count() != shared.texels.sample_count() {
                return Err(BakeError::input(
                    &scene.path,
                    format!(
                        "the shards hold {} texel samples, the scene has {}",
                        lit.sample_count(),
                        shared.texels.sample_count()
                    ),
                ));
            }
            for &(stage, hardware) in &lit.stages {
                backends.record(stage, hardware);
            }
            backends.fallbacks.extend(lit.fallbacks.iter().cloned());
            lit
        }
    };
    // The RSMs' device copies have served the gather; the GPU memory goes back.
    for face in shared.rsms.iter_mut().flat_map(|r| r.faces.iter_mut()) {
        face.on_device = None;
    }

    let Lit {
        direct: direct_light,
        indirect,
        indirect_back,
        variance,
        gather_samples,
        path_traced,
        vertex_terms,
        ..
    } = lit;
    let cost = SourceCost {
        direct_terms: direct_light.terms.clone(),
        floors: direct_light.floors.clone(),
        vertex_terms,
    };
    let mut light = Light {
        direct: direct::total(&direct_light.per_light, shared.texels.sample_count()),
        indirect,
        indirect_back,
        variance,
        emitter_back: direct_light.emitter_back.clone(),
    };
    let (atlas, texels) = (&shared.atlas, &shared.texels);
    let after = After {
        world,
        shared: &shared,
        settings,
        options,
    };

    // Each texel's reach rays, traced once for the bounces' gap test and the denoiser: out to
    // the denoiser's footprint when it runs, else the gap test's.
    let reach_texels = if settings.denoise {
        crate::denoise::REACH_TEXELS
    } else {
        crate::bounce::GAP_TEXELS
    };
    let reach = ReachRays::new(world, texels, atlas, settings.seed, reach_texels);
    if settings.denoise {
        reach.frames();
        timer.lap(Timed::Reach);
    }

    let (bounces, bounce_layers) = bounce(after, &mut backends, &reach, &mut light, path_traced, &mut timer)?;
    let (denoised, direct_texels, indirect_texels) =
        denoise(after, &mut backends, &reach, &mut light, &direct_light, &mut timer)?;

    warnings.extend(backends.fallbacks.iter().cloned());
    let backends = backends.report();
    let layers: Vec<Vec<Vec3>> = bounce_layers.iter().map(|l| texels.resolve(l)).collect();
    let mut pages = post::build_pages(texels, &direct_texels, &indirect_texels, &layers, settings.dilation());
    let seams = settings.stitch.then(|| {
        let (edges, samples) = crate::seams::seam_samples(&scene, atlas, settings.stitch_across);
        let report = crate::seams::stitch(&mut pages, edges, &samples);
        timer.lap(Timed::Seams);
        report
    });
    // No output texel is negative or non-finite, whatever a pass left: an engine multiplies a
    // lightmap into colour.
    let clamped = post::clamp_to_valid(&mut pages);
    let (storage, storage_warnings) =
        crate::output::exr::plan_storage(&pages, settings.exr_float, texels.texel_count(), settings.target_error);
    warnings.extend(storage_warnings);
    timer.lap(Timed::Post);

    let Shared {
        atlas,
        texels,
        rsms,
        plans,
        scene_plan,
        ..
    } = shared;
    drop(bvh);
    let memory = crate::memory::estimate_memory(&scene, &atlas, settings, options.backend);
    Ok(Outcome::Baked(Box::new(Baked {
        scene,
        atlas,
        texels,
        rsms,
        direct_per_light: direct_light.per_light,
        direct: light.direct,
        indirect: light.indirect,
        pages,
        storage,
        timings: timer.0,
        gather_samples,
        cost,
        memory,
        backends,
        plans,
        scene_plan,
        bounces,
        denoised,
        seams,
        clamped,
        warnings,
    })))
}

/// What each direct source cost the bake, as `direct::budget` spent it.
#[derive(Clone, Debug, Default)]
pub struct SourceCost {
    /// Per direct source (punctual lights, then emitters), the receiving faces at which the
    /// direct pass evaluated it.
    pub direct_terms: Vec<u64>,
    /// Per direct source, the noise floor it was budgeted under in lux (0: every term).
    pub floors: Vec<f32>,
    /// Per direct source, the terms its direct light took at the emissive texels' path
    /// vertices.
    pub vertex_terms: Vec<u64>,
}

/// Each texel sample's light as the passes after the cut change it.
struct Light {
    /// Direct light, every source summed.
    direct: Vec<Vec3>,
    /// Every bounce computed so far.
    indirect: Vec<Vec3>,
    /// The back faces' part of the gathered first bounce, which the bounces read.
    indirect_back: Vec<Vec3>,
    /// With the denoiser, the variance of each sample's indirect estimate.
    variance: Vec<f32>,
    /// The back faces' part of the emitters' direct light (`DirectLight::emitter_back`).
    emitter_back: Vec<Vec3>,
}

/// What the passes after the cut read and never change.
#[derive(Clone, Copy)]
struct After<'a> {
    world: World<'a>,
    shared: &'a Shared,
    settings: &'a BakeSettings,
    options: &'a RunOptions,
}

/// Pass 8, the bounces: under `lightmap` every bounce, the first too, reads the one before from
/// the lightmap; under the RSM methods bounces 2..N read the gathered first; the reference
/// traced its own. Adds them to `light`; returns the report and, with `--bounce-layers`, each
/// bounce's own light.
fn bounce(
    after: After,
    backends: &mut Backends,
    reach: &ReachRays,
    light: &mut Light,
    path_traced: bool,
    timer: &mut Timer,
) -> Result<(Option<crate::bounce::BounceReport>, Vec<Vec<Vec3>>)> {
    // Under `lightmap` every bounce, the first too, reads the one before from the lightmap (under
    // `rsm-rays` the first reads the RSMs); under the gathering RSM methods bounces 2..N read
    // the gathered first; the reference traced its own.
    let After {
        world,
        shared,
        settings,
        options,
    } = after;
    let (scene, texels) = (world.scene, &shared.texels);
    let progress = options.progress;
    let samples = texels.sample_count() as u64;
    let mut bounce_layers: Vec<Vec<Vec3>> = Vec::new();
    let from_direct = quality::schedule::traces_first_bounce(settings, shared.scene_plan.as_ref());
    let report = if path_traced || (!from_direct && settings.bounces.fixed() == Some(1)) {
        None
    } else {
        let expected = settings.bounces.fixed().unwrap_or(8).saturating_sub(1) as u64;
        let bar = progress.bar("bounces", samples * (expected + from_direct as u64).max(1));
        let gathered = crate::bounce::FaceIrradiance {
            irradiance: light.indirect.clone(),
            back: std::mem::take(&mut light.indirect_back),
        };
        // The first bounce's rays read the RSMs (`rsm-rays`) or the direct light.
        let reads_rsms = quality::schedule::reads_rsms(settings, shared.scene_plan.as_ref());
        let lit = match from_direct && !reads_rsms {
            true => crate::bounce::FaceIrradiance {
                irradiance: light.direct.clone(),
                back: direct::back_faces(world, texels, &light.emitter_back),
            },
            false => crate::bounce::FaceIrradiance::default(),
        };
        // Emissive surfaces' own texels keep their gathered first bounce (`gather::emitter`).
        let kept: Vec<bool> = match from_direct {
            true => (0..texels.sample_count())
                .map(|s| emitter::on_emitter(scene, texels, s))
                .collect(),
            false => Vec::new(),
        };
        // Auto sets the first bounce's rays from a pilot of its own.
        let mut rays = quality::schedule::first_bounce_rays(settings, shared.scene_plan.as_ref());
        let pilot = if from_direct && !reads_rsms && shared.scene_plan.is_some() && settings.bounce_rays.is_none() {
            let pilot = quality::lightmap_rays(world, reach, &lit, (&kept, &gathered.irradiance), rays, settings)?;
            rays = pilot.chosen_rays;
            timer.lap(Timed::PlanFirstBounce);
            Some(pilot)
        } else {
            None
        };
        // `rsm-rays`' first bounce reads the RSMs where `lightmap`'s reads the direct light.
        let surfels = reads_rsms.then(|| crate::bounce::RsmRadiosity::new(&shared.rsms, scene.surface_epsilon()));
        let start_from = || match from_direct {
            true => crate::bounce::First::Traced {
                reads: match &surfels {
                    Some(rsm) => crate::bounce::FirstReads::Rsm(rsm),
                    None => crate::bounce::FirstReads::Lightmap(&lit),
                },
                rays,
                gathered: &gathered,
                kept: &kept,
            },
            false => crate::bounce::First::Gathered(&gathered),
        };
        let start = Instant::now();
        let mut bounced = backends.bounces(world, start_from(), &light.direct, reach, settings, &|n| bar.inc(n))?;
        // `bench`'s repeats, each the same result: the pass counts at its fastest run.
        let once = start.elapsed();
        let (mut fastest, mut spent) = (once, once);
        for _ in 1..options.bounce_repeat {
            let start = Instant::now();
            bounced = backends.bounces(world, start_from(), &light.direct, reach, settings, &|_| {})?;
            let took = start.elapsed();
            (fastest, spent) = (fastest.min(took), spent + took);
        }
        bar.finish_and_clear();
        // A single bounce has no layers to split.
        if settings.bounce_layers && bounced.report.count > 1 {
            if !from_direct {
                bounce_layers.push(gathered.irradiance);
            }
            bounce_layers.extend(bounced.layers);
        }
        if from_direct {
            // Every bounce was traced here, emitters' own gathered first bounce kept in it.
            light.indirect = bounced.later;
            light.variance = bounced.variance;
        } else {
            for (e, l) in light.indirect.iter_mut().zip(&bounced.later) {
                *e += *l;
            }
            for (v, l) in light.variance.iter_mut().zip(&bounced.variance) {
                *v += *l;
            }
        }
        let mut report = bounced.report;
        report.first_pilot = pilot;
        timer.leave_out(spent - fastest);
        timer.lap(Timed::Bounce);
        Some(report)
    };
    Ok((report, bounce_layers))
}

/// Pass 9, the denoiser: filters the indirect light and area lights' direct light per texel,
/// with one set of weights, and each sample of `light` takes its texel's change. Returns the
/// report and the per-texel direct and indirect light, filtered.
fn denoise(
    after: After,
    backends: &mut Backends,
    reach: &ReachRays,
    light: &mut Light,
    direct_light: &DirectLight,
    timer: &mut Timer,
) -> Result<(Option<crate::denoise::DenoiseReport>, Vec<Vec3>, Vec<Vec3>)> {
    let (world, texels) = (after.world, &after.shared.texels);
    let emitted = emitter_direct(world.scene, texels, &direct_light.per_light);
    let mut direct_texels = texels.resolve(&light.direct);
    let mut indirect_texels = texels.resolve(&light.indirect);
    let denoised = if after.settings.denoise {
        let lookup = crate::texels::lookup::LightmapLookup::new(texels);
        let guide = crate::denoise::Guide::new(texels, &lookup, reach);
        let per_sample: Vec<f32> = light
            .variance
            .iter()
            .zip(&direct_light.emitter_variance)
            .map(|(a, b)| a + b)
            .collect();
        let emitted_texels = texels.resolve(&emitted);
        let noisy = crate::denoise::Noisy {
            layers: vec![indirect_texels.clone(), emitted_texels.clone()],
            variance: crate::denoise::resolve_variance(texels, &per_sample),
        };
        let (filtered, hardware) = backends.denoise(world, &guide, &noisy)?;
        let (ind, emi) = (&filtered.layers[0], &filtered.layers[1]);
        for s in 0..texels.sample_count() {
            let t = texels.sample_texel[s] as usize;
            light.indirect[s] += ind[t] - indirect_texels[t];
            light.direct[s] += emi[t] - emitted_texels[t];
        }
        for t in 0..texels.texel_count() {
            direct_texels[t] += emi[t] - emitted_texels[t];
        }
        indirect_texels = filtered.layers[0].clone();
        timer.lap(Timed::Denoise);
        Some(crate::denoise::DenoiseReport {
            hardware,
            levels: crate::denoise::LEVELS,
            relative_noise_before: crate::denoise::relative_noise(&noisy),
            relative_noise_after: crate::denoise::relative_noise(&filtered),
        })
    } else {
        None
    };
    Ok((denoised, direct_texels, indirect_texels))
}

/// The atlas and its texels, with the warnings they gave: the passes every shard shares
/// that run on the CPU alone.
struct AtlasTexels {
    atlas: unwrap::Atlas,
    texels: Texels,
    warnings: Vec<String>,
}

/// Unwraps and rasterizes. Refuses, once the atlas is known and before the costly passes, a
/// bake whose estimate exceeds `max_memory`.
fn lay_out(world: World, settings: &BakeSettings, options: &RunOptions, timer: &mut Timer) -> Result<AtlasTexels> {
    let scene = world.scene;
    let mut warnings = Vec::new();
    let atlas = unwrap::unwrap(scene, settings)?;
    warnings.extend(atlas.warnings.iter().cloned());
    crate::memory::check_memory(scene, &atlas, settings, (options.max_memory, options.backend))?;
    timer.lap(Timed::Unwrap);

    let mut texels = texels::rasterize_with(scene, &atlas, settings.supersample, settings.footprint);
    let floor = match settings.budgets_lights() {
        true => direct::seal::floor_before_light(scene, settings.target_error),
        false => 0.0,
    };
    direct::seal::seal_closed_faces(world, &mut texels, settings.seed, floor);
    if texels.conflicts > 0 {
        warnings.push(format!("{} texels are shared by more than one chart", texels.conflicts));
    }
    timer.lap(Timed::Texels);
    Ok(AtlasTexels {
        atlas,
        texels,
        warnings,
    })
}

/// The rest of the passes every shard shares: direct light (but for `reference`), the noise
/// floor and auto's plans, RSMs.
fn share(
    layout: AtlasTexels,
    backends: &mut Backends,
    world: World,
    settings: &BakeSettings,
    progress: Progress,
    timer: &mut Timer,
) -> Result<Shared> {
    let scene = world.scene;
    let AtlasTexels {
        atlas,
        texels,
        mut warnings,
    } = layout;

    // Every preset skips the bounce of sources below the noise floor, and auto plans every
    // light, from the direct light of every texel.
    let auto = settings.quality == Quality::Auto && settings.method != Method::Reference;
    let direct = if settings.method != Method::Reference {
        let d = direct_light(backends, world, &texels, settings, progress)?;
        timer.lap(Timed::Direct);
        Some(d)
    } else {
        None
    };
    // The reference path tracer and the lightmap's first bounce need no RSM.
    let rsm_free = settings.method == Method::Reference || (settings.method == Method::Lightmap && !auto);
    let (mut plans, rsm_plan) = match &direct {
        Some(d) if auto => quality::schedule::plan_rsms(scene, &texels, &d.per_light, &atlas, settings),
        Some(d) if !rsm_free => (
            Vec::new(),
            quality::schedule::fixed_rsms(scene, &d.per_light, settings, &mut warnings),
        ),
        _ => (Vec::new(), RsmPlan::uniform(scene, settings.rsm_size)),
    };
    let rsms = if rsm_free {
        Vec::new()
    } else {
        let rsms = backends.rsms(world, &texels, &rsm_plan)?;
        timer.lap(Timed::Rsm);
        rsms
    };
    let scene_plan = auto.then(|| {
        let gather = if backends.device.is_some() {
            Hardware::Gpu
        } else {
            Hardware::Cpu
        };
        quality::plan_methods(&mut plans, world, &texels, &rsms, settings, gather)
    });
    if auto {
        timer.lap(Timed::Plan);
    }
    let (mut methods, clear) = if auto {
        (Vec::new(), Vec::new())
    } else {
        let (methods, clear) = quality::fixed_methods(world, &texels, &rsms, settings);
        for (source, _, why) in &methods {
            warnings.push(format!("{}: {why}", source.name(scene)));
        }
        let methods = methods
            .into_iter()
            .map(|(source, method, _)| (source, method))
            .collect();
        (methods, clear)
    };
    let mut rsms = rsms;
    let far_fields = quality::coarse::FarFields {
        world,
        texels: &texels,
        settings,
        rsm_plan: &rsm_plan,
        scene_plan: scene_plan.as_ref(),
        clear: &clear,
        on_gpu: backends.device.is_some(),
    };
    if !rsm_free {
        let mut draw = |plan: &RsmPlan| backends.rsms(world, &texels, plan);
        far_fields.apply(&mut draw, &mut rsms, &mut plans, &mut methods, &mut warnings)?;
        timer.lap(Timed::Coarse);
    }
    // Emissive texels' paths, planned here so that the shards' cut knows their cost.
    let emitter_paths = match &direct {
        Some(d) if !scene.emitters.is_empty() => {
            let budget = emitter::scene_budget(scene, settings, &d.per_light);
            let total = direct::total(&d.per_light, texels.sample_count());
            let plan = emitter::plan_texels(world, &texels, (settings, &budget), &total);
            timer.lap(Timed::EmitterPilot);
            plan
        }
        _ => Vec::new(),
    };
    Ok(Shared {
        atlas,
        texels,
        rsms,
        plans,
        scene_plan,
        methods,
        direct,
        emitter_paths,
        warnings,
        stages: backends.stages.clone(),
    })
}

/// Direct light of every sample of `texels`: punctual lights and emitters, with (denoiser on)
/// a second estimate of the emitters' for its variance.
fn direct_light(
    backends: &mut Backends,
    world: World,
    texels: &Texels,
    settings: &BakeSettings,
    progress: Progress,
) -> Result<DirectLight> {
    let scene = world.scene;
    let bar = progress.bar(
        "direct",
        texels.sample_count() as u64 * Numbering::of(scene).direct_count() as u64,
    );
    // Area lights' direct light is noisy: the denoiser takes the variance of two half-grid
    // estimates.
    let direct = backends.direct(world, texels, settings, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    Ok(direct)
}

/// The passes each texel sample of `texels` computes on its own: direct light (or, under
/// auto, its part of what `share` computed) and the first bounce (emitters' own texels by the
/// reference).
fn light(
    backends: &mut Backends,
    world: World,
    shared: &Shared,
    texels: &Texels,
    settings: &BakeSettings,
    progress: Progress,
    timer: &mut Timer,
) -> Result<Lit> {
    let direct = match &shared.direct {
        Some(all) => {
            let s = texels.sample_base as usize..texels.sample_base as usize + texels.sample_count();
            // The shared pass's counts travel with the first texels, so shards sum to them.
            let first = s.start == 0;
            DirectLight {
                per_light: all.per_light.iter().map(|l| l[s.clone()].to_vec()).collect(),
                emitter_variance: all.emitter_variance[s.clone()].to_vec(),
                emitter_back: all.emitter_back.get(s.clone()).map_or_else(Vec::new, <[Vec3]>::to_vec),
                terms: all.terms.iter().map(|&t| if first { t } else { 0 }).collect(),
                floors: all.floors.clone(),
            }
        }
        None => {
            let d = direct_light(backends, world, texels, settings, progress)?;
            timer.lap(Timed::Direct);
            d
        }
    };

    let samples = texels.sample_count() as u64;
    let groups = quality::schedule::gather_groups(settings, &shared.planned());
    let bar = progress.bar("indirect", samples * 2 * groups.len() as u64);
    let mut indirect = vec![Vec3::ZERO; texels.sample_count()];
    let mut indirect_back = vec![Vec3::ZERO; texels.sample_count()];
    let mut variance = vec![0.0f32; texels.sample_count()];
    let mut gather_samples = 0;
    for (params, group) in &groups {
        let (gathered, var) = gather_halves(backends, world, texels, group, params, settings.denoise, &|n| {
            bar.inc(n)
        })?;
        for (e, g) in indirect.iter_mut().zip(&gathered.irradiance) {
            *e += *g;
        }
        for (e, g) in indirect_back.iter_mut().zip(&gathered.back) {
            *e += *g;
        }
        for (v, g) in variance.iter_mut().zip(&var) {
            *v += *g;
        }
        gather_samples += gathered.samples;
    }
    bar.finish_and_clear();
    if !groups.is_empty() {
        timer.lap(Timed::Gather);
    }
    // Emissive surfaces' own texels take the one-bounce reference (`gather::emitter`).
    let path_traced = groups.iter().any(|(p, _)| p.method == Method::Reference);
    let mut vertex_terms = vec![0; world.scene.lights.len() + world.scene.emitters.len()];
    if !path_traced && !shared.emitter_paths.is_empty() {
        let all = shared.direct.as_ref().map_or(&direct, |d| d);
        let budget = emitter::scene_budget(world.scene, settings, &all.per_light);
        let traced = emitter::emitter_texels(
            world,
            texels,
            (settings.seed, &budget),
            &shared.emitter_paths,
            (&mut indirect, &mut indirect_back, &mut variance),
        );
        gather_samples += traced.paths;
        vertex_terms = traced.terms;
        timer.lap(Timed::EmitterTexels);
    }
    Ok(Lit {
        direct,
        indirect,
        indirect_back,
        variance,
        gather_samples,
        vertex_terms,
        path_traced,
        stages: backends.stages.clone(),
        fallbacks: backends.fallbacks.clone(),
    })
}

/// The gather of one group, with the variance of each sample's estimate; with `split`, as two
/// independent half-sample estimates (`stats::halves`) whose mean is the result and whose
/// difference the variance. `rsm-full` sums every pixel and has no noise to split.
fn gather_halves(
    backends: &mut Backends,
    world: World,
    texels: &Texels,
    rsms: &[Rsm],
    params: &GatherParams,
    split: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(GatherOutput, Vec<f32>)> {
    if !split || params.method == Method::RsmFull || params.samples < 2 {
        let output = backends.gather(world, texels, rsms, params, &|n| progress(2 * n))?;
        return Ok((output, vec![0.0; texels.sample_count()]));
    }
    let mut outputs = Vec::with_capacity(2);
    for (samples, seed) in crate::stats::halves(params.samples, params.seed) {
        let half = GatherParams {
            samples,
            seed,
            ..*params
        };
        outputs.push(backends.gather(world, texels, rsms, &half, progress)?);
    }
    let (a, b) = (&outputs[0], &outputs[1]);
    let (irradiance, variance) = crate::stats::from_halves(&a.irradiance, &b.irradiance);
    let output = GatherOutput {
        irradiance,
        back: crate::stats::mean(&a.back, &b.back),
        samples: a.samples + b.samples,
    };
    Ok((output, variance))
}

/// Emissive surfaces' direct light per sample, all emitters summed.
fn emitter_direct(scene: &Scene, texels: &Texels, direct_per_light: &[Vec<Vec3>]) -> Vec<Vec3> {
    let numbering = Numbering::of(scene);
    let mut sum = vec![Vec3::ZERO; texels.sample_count()];
    for e in 0..scene.emitters.len() {
        if let Some(i) = numbering.direct_index(crate::source::SourceId::Emitter(e)) {
            for (s, v) in sum.iter_mut().zip(&direct_per_light[i]) {
                *s += *v;
            }
        }
    }
    sum
}

/// The scene's BVH; `for_gpu` keeps the build the GPU's BVH2 shares.
fn build_bvh(scene: &Scene, for_gpu: bool) -> Result<SceneBvh> {
    crate::error::guard(
        || {
            Ok(if for_gpu {
                SceneBvh::build_for_gpu(scene)
            } else {
                SceneBvh::build(scene)
            })
        },
        |msg| {
            BakeError::input(
                &scene.path,
                format!("cannot build the ray-tracing BVH (obvhs failed: {msg})"),
            )
        },
    )
}
