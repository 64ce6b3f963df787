//! The bake as a visible sequence of passes: BVH → the shared passes (unwrap → texels →
//! (auto: direct → plan) → RSM), which a cache may hold → each texel's own light (direct →
//! gather → emitter texels), which a shard computes for its texels → bounces 2..N → denoise →
//! pages (dilate) → seams. `run` is that list and nothing else; each pass reads plain data from
//! the previous ones, and timings are recorded per pass.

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
use crate::rsm::Rsm;
use crate::rsm::plan::{RsmPlan, owned_by, owned_range};
use crate::scene::Scene;
use crate::settings::{Backend, BakeSettings, Hardware, Method, Quality, SampleRadius};
use crate::shard::{DirectLight, Lit, Shared};
use crate::source::{Numbering, SourceId};
use crate::texels::{self, Texels};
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
    pub timings: Vec<(String, f64)>,
    pub gather_samples: u64,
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
    pub warnings: Vec<String>,
}

struct Timer(Vec<(String, f64)>, Instant);

impl Timer {
    fn lap(&mut self, stage: &str) {
        let now = Instant::now();
        self.0.push((stage.to_string(), (now - self.1).as_secs_f64()));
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

/// Bytes a bake of `scene` will hold at its peak, estimated once the atlas is known: texel
/// samples (seven vectors each, plus the claims of the rasterizer), the pages, and every RSM
/// (a cube per point light; 5 faces per side of a flat emitter, or per virtual light of any
/// other, at most 2 × 64 of them).
pub fn estimate_memory(scene: &Scene, atlas: &Atlas, settings: &BakeSettings) -> u64 {
    let page = atlas.width as u64 * atlas.height as u64;
    let texels = (page as f64 * atlas.page_count as f64 * atlas.utilization.clamp(0.05, 1.0) as f64 * 1.3) as u64;
    let samples = texels * (settings.supersample as u64).pow(2);
    // Seven vectors of the sample itself and nine of the passes (the gather's halves and
    // variance, the bounces' layers, the denoiser's guide), measured: 420 B a texel in all.
    let per_sample = 16 * 12 + 16;
    let pages = atlas.page_count as u64 * page * 7 * 4 * 2;
    let rsm_pixel = std::mem::size_of::<crate::rsm::RsmPixel>() as u64 + 40;
    let faces: u64 = scene.lights.len() as u64 * 6
        + scene
            .emitters
            .iter()
            .map(|e| {
                let sides = if e.two_sided { 2 } else { 1 };
                // Eighths of a face: a flat panel's view per side is 5 whole faces; 64
                // virtual lights per side keep 1/8 of a face's pixels each.
                if e.is_analytic(scene) && e.is_flat(scene) {
                    40 * sides
                } else {
                    320 * sides
                }
            })
            .sum::<u64>()
            / 8;
    let rsm = faces * (settings.rsm_size as u64).pow(2) * rsm_pixel;
    // The process itself: code, the allocator's arenas, thread stacks.
    let process = 20 << 20;
    process + samples * per_sample + texels * 32 + pages + rsm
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
    timer.lap("bvh");
    let world = World {
        scene: &scene,
        bvh: &bvh,
    };
    let mut layout = match cache {
        None => Some(lay_out(world, settings, options.max_memory, &mut timer)?),
        Some(_) => None,
    };
    let mut backends = Backends::open(probe, options.backend, world, options.gpu_tile);
    warnings.extend(backends.unavailable());
    backends.error()?;
    if options.backend != Backend::Cpu {
        timer.lap("gpu-init");
    }

    let hardware = if backends.device.is_some() {
        Hardware::Gpu
    } else {
        Hardware::Cpu
    };
    let key = crate::shard::cache::key(&scene, settings, hardware);
    let (mut shared, from_cache) = match cache.map(|c| c.load(&key)).transpose()?.flatten() {
        Some(shared) => {
            timer.lap("cache-read");
            check_memory(&scene, &shared.atlas, settings, options.max_memory)?;
            (shared, true)
        }
        None => {
            let layout = match layout.take() {
                Some(layout) => layout,
                None => lay_out(world, settings, options.max_memory, &mut timer)?,
            };
            let shared = share(layout, &mut backends, world, settings, progress, &mut timer)?;
            if let Some(c) = cache {
                c.store(&key, &shared)?;
                timer.lap("cache-write");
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
        direct: DirectLight {
            per_light: direct_per_light,
            emitter_variance,
        },
        mut indirect,
        indirect_back,
        mut variance,
        gather_samples,
        path_traced,
        ..
    } = lit;
    let mut direct = direct::total(&direct_per_light, shared.texels.sample_count());
    let (atlas, texels) = (&shared.atlas, &shared.texels);

    // Each texel's reach rays, traced once for the bounces' gap test and the denoiser: out to
    // the denoiser's footprint when it runs, else the gap test's.
    let reach_texels = if settings.denoise {
        crate::denoise::REACH_TEXELS
    } else {
        crate::bounce::GAP_TEXELS
    };
    let reach = crate::denoise::reach::ReachRays::new(world, texels, atlas, settings.seed, reach_texels);
    if settings.denoise {
        reach.frames();
        timer.lap("reach");
    }

    // Under `lightmap` every bounce, the first too, reads the one before from the lightmap;
    // under the RSM methods bounces 2..N read the gathered first; the reference traced its own.
    let samples = texels.sample_count() as u64;
    let mut bounce_layers: Vec<Vec<Vec3>> = Vec::new();
    let from_direct = traces_first_bounce(settings, &shared);
    let bounces = if path_traced || (!from_direct && settings.bounces.fixed() == Some(1)) {
        None
    } else {
        let expected = settings.bounces.fixed().unwrap_or(8).saturating_sub(1) as u64;
        let bar = progress.bar("bounces", samples * (expected + from_direct as u64).max(1));
        let gathered = crate::bounce::FaceIrradiance {
            irradiance: indirect.clone(),
            back: indirect_back,
        };
        // Emissive surfaces' own texels keep their gathered first bounce (`gather::emitter`).
        let (lit, kept) = if from_direct {
            let lit = crate::bounce::FaceIrradiance {
                irradiance: direct.clone(),
                back: direct::back_faces(world, texels, settings.seed, settings.denoise),
            };
            let kept: Vec<bool> = (0..texels.sample_count())
                .map(|s| emitter::on_emitter(&scene, texels, s))
                .collect();
            (lit, kept)
        } else {
            (
                crate::bounce::FaceIrradiance {
                    irradiance: Vec::new(),
                    back: Vec::new(),
                },
                Vec::new(),
            )
        };
        // Auto sets the first bounce's rays from a pilot of its own.
        let mut rays = first_bounce_rays(settings, &shared);
        let pilot = if from_direct && shared.scene_plan.is_some() && settings.bounce_rays.is_none() {
            let pilot = quality::lightmap_rays(world, &reach, &lit, (&kept, &gathered.irradiance), rays, settings)?;
            rays = pilot.chosen_rays;
            timer.lap("plan-first-bounce");
            Some(pilot)
        } else {
            None
        };
        let start_from = || match from_direct {
            true => crate::bounce::First::Direct {
                light: &lit,
                rays,
                gathered: &gathered,
                kept: &kept,
            },
            false => crate::bounce::First::Gathered(&gathered),
        };
        let start = Instant::now();
        let mut bounced = backends.bounces(world, start_from(), &direct, &reach, settings, &|n| bar.inc(n))?;
        // `bench`'s repeats, each the same result: the pass counts at its fastest run.
        let once = start.elapsed();
        let (mut fastest, mut spent) = (once, once);
        for _ in 1..options.bounce_repeat {
            let start = Instant::now();
            bounced = backends.bounces(world, start_from(), &direct, &reach, settings, &|_| {})?;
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
            indirect = bounced.later;
            variance = bounced.variance;
        } else {
            for (e, l) in indirect.iter_mut().zip(&bounced.later) {
                *e += *l;
            }
            for (v, l) in variance.iter_mut().zip(&bounced.variance) {
                *v += *l;
            }
        }
        let mut report = bounced.report;
        report.first_pilot = pilot;
        timer.leave_out(spent - fastest);
        timer.lap("bounce");
        Some(report)
    };

    // The denoiser filters the indirect light and area lights' direct light per texel, with one
    // set of weights; each sample takes its texel's change.
    let emitted = emitter_direct(&scene, texels, &direct_per_light);
    let mut direct_texels = texels.resolve(&direct);
    let mut indirect_texels = texels.resolve(&indirect);
    let denoised = if settings.denoise {
        let lookup = crate::texels::lookup::LightmapLookup::new(texels);
        let guide = crate::denoise::Guide::new(texels, &lookup, &reach);
        let per_sample: Vec<f32> = variance.iter().zip(&emitter_variance).map(|(a, b)| a + b).collect();
        let emitted_texels = texels.resolve(&emitted);
        let noisy = crate::denoise::Noisy {
            layers: vec![indirect_texels.clone(), emitted_texels.clone()],
            variance: crate::denoise::resolve_variance(texels, &per_sample),
        };
        let (filtered, hardware) = backends.denoise(world, &guide, &noisy)?;
        let (ind, emi) = (&filtered.layers[0], &filtered.layers[1]);
        for s in 0..texels.sample_count() {
            let t = texels.sample_texel[s] as usize;
            indirect[s] += ind[t] - indirect_texels[t];
            direct[s] += emi[t] - emitted_texels[t];
        }
        for t in 0..texels.texel_count() {
            direct_texels[t] += emi[t] - emitted_texels[t];
        }
        indirect_texels = filtered.layers[0].clone();
        timer.lap("denoise");
        Some(crate::denoise::DenoiseReport {
            hardware,
            levels: crate::denoise::LEVELS,
            relative_noise_before: crate::denoise::relative_noise(&noisy),
            relative_noise_after: crate::denoise::relative_noise(&filtered),
        })
    } else {
        None
    };

    warnings.extend(backends.fallbacks.iter().cloned());
    let backends = backends.report();
    let layers: Vec<Vec<Vec3>> = bounce_layers.iter().map(|l| texels.resolve(l)).collect();
    let mut pages = build_pages(texels, &direct_texels, &indirect_texels, &layers, settings.dilation());
    let seams = settings.stitch.then(|| {
        let (edges, samples) = crate::seams::seam_samples(&scene, atlas, settings.stitch_across);
        let report = crate::seams::stitch(&mut pages, edges, &samples);
        timer.lap("seams");
        report
    });
    let (storage, storage_warnings) =
        crate::output::exr::plan_storage(&pages, settings.exr_float, texels.texel_count());
    warnings.extend(storage_warnings);
    timer.lap("post");

    let Shared {
        atlas,
        texels,
        rsms,
        plans,
        scene_plan,
        ..
    } = shared;
    drop(bvh);
    Ok(Outcome::Baked(Box::new(Baked {
        scene,
        atlas,
        texels,
        rsms,
        direct_per_light,
        direct,
        indirect,
        pages,
        storage,
        timings: timer.0,
        gather_samples,
        backends,
        plans,
        scene_plan,
        bounces,
        denoised,
        seams,
        warnings,
    })))
}

/// The atlas and its texels, with the warnings they gave: the passes every shard shares
/// that run on the CPU alone.
struct Layout {
    atlas: unwrap::Atlas,
    texels: Texels,
    warnings: Vec<String>,
}

/// Unwraps and rasterizes. Refuses, once the atlas is known and before the costly passes, a
/// bake whose estimate exceeds `max_memory`.
fn lay_out(world: World, settings: &BakeSettings, max_memory: Option<u64>, timer: &mut Timer) -> Result<Layout> {
    let scene = world.scene;
    let mut warnings = Vec::new();
    let atlas = unwrap::unwrap(scene, settings)?;
    warnings.extend(atlas.warnings.iter().cloned());
    check_memory(scene, &atlas, settings, max_memory)?;
    timer.lap("unwrap");

    let mut texels = texels::rasterize(scene, &atlas, settings.supersample);
    direct::seal::seal_closed_faces(world, &mut texels, settings.seed);
    if texels.conflicts > 0 {
        warnings.push(format!("{} texels are shared by more than one chart", texels.conflicts));
    }
    timer.lap("texels");
    Ok(Layout {
        atlas,
        texels,
        warnings,
    })
}

/// The rest of the passes every shard shares: direct light (but for `reference`), the noise
/// floor and auto's plans, RSMs.
fn share(
    layout: Layout,
    backends: &mut Backends,
    world: World,
    settings: &BakeSettings,
    progress: Progress,
    timer: &mut Timer,
) -> Result<Shared> {
    let scene = world.scene;
    let Layout {
        atlas,
        texels,
        mut warnings,
    } = layout;

    // Every preset skips the bounce of sources below the noise floor, and auto plans every
    // light, from the direct light of every texel.
    let auto = settings.quality == Quality::Auto && settings.method != Method::Reference;
    let direct = if settings.method != Method::Reference {
        let d = direct_light(backends, world, &texels, settings, progress)?;
        timer.lap("direct");
        Some(d)
    } else {
        None
    };
    // The reference path tracer and the lightmap's first bounce need no RSM.
    let rsm_free = settings.method == Method::Reference || (settings.method == Method::Lightmap && !auto);
    let (mut plans, rsm_plan) = match &direct {
        Some(d) if auto => plan_rsms(scene, &texels, &d.per_light, &atlas, settings),
        Some(d) if !rsm_free => (Vec::new(), fixed_rsms(scene, &d.per_light, settings, &mut warnings)),
        _ => (Vec::new(), RsmPlan::uniform(scene, settings.rsm_size)),
    };
    let rsms = if rsm_free {
        Vec::new()
    } else {
        let rsms = backends.rsms(world, &texels, &rsm_plan)?;
        timer.lap("rsm");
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
        timer.lap("plan");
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
    let coarse = Coarse {
        world,
        texels: &texels,
        settings,
        rsm_plan: &rsm_plan,
        scene_plan: scene_plan.as_ref(),
        clear: &clear,
    };
    if !rsm_free {
        coarse.apply(backends, &mut rsms, &mut plans, &mut methods, &mut warnings)?;
        timer.lap("coarse");
    }
    Ok(Shared {
        atlas,
        texels,
        rsms,
        plans,
        scene_plan,
        methods,
        direct,
        warnings,
        stages: backends.stages.clone(),
    })
}

/// `quality::coarse`: the sources whose estimator `rsm-full` with far fields replaces, at no
/// more error and less cost (their RSMs in `rsms` given the far fields).
struct Coarse<'a> {
    world: World<'a>,
    texels: &'a Texels,
    settings: &'a BakeSettings,
    rsm_plan: &'a RsmPlan,
    /// Auto's scene plan; `None` under a fixed preset.
    scene_plan: Option<&'a quality::ScenePlan>,
    /// Under a fixed preset, the sources the leak probe found nothing in the way of.
    clear: &'a [SourceId],
}

impl Coarse<'_> {
    /// Replaces in `rsms` the RSMs of every source whose estimator `rsm-full` with far fields
    /// replaces, recording why in its plan (auto) or in `methods` and `warnings` (presets).
    fn apply(
        &self,
        backends: &mut Backends,
        rsms: &mut Vec<Rsm>,
        plans: &mut [quality::LightPlan],
        methods: &mut Vec<(SourceId, Method)>,
        warnings: &mut Vec<String>,
    ) -> Result<()> {
        let (world, texels, settings) = (self.world, self.texels, self.settings);
        let (scene_plan, clear) = (self.scene_plan, self.clear);
        if settings.method == Method::Reference {
            return Ok(());
        }
        // The GPU's `rsm-full` sums every pixel, far fields or not.
        if backends.device.is_some() {
            return Ok(());
        }
        let cost = quality::CostModel::for_backend(Hardware::Cpu);
        // (source, planned size, what it gathers with now)
        let mut candidates: Vec<(SourceId, u32, quality::coarse::Current)> = Vec::new();
        match scene_plan {
            Some(p) if p.chosen != quality::Choice::PerLight => return Ok(()),
            Some(_) => {
                for plan in plans.iter().filter(|p| !p.skipped && p.method == Method::Rsm) {
                    let noise = quality::coarse::noise_at(plan.pilot_relative_error.unwrap_or(0.0), plan.samples);
                    let current = quality::coarse::Current {
                        noise,
                        cost_s: plan.predicted_cost_s,
                    };
                    candidates.push((plan.source, plan.rsm_size, current));
                }
            }
            None => {
                for &source in clear {
                    let method = methods
                        .iter()
                        .find(|(s, _)| *s == source)
                        .map_or(settings.method, |m| m.1);
                    if method != Method::Rsm {
                        continue;
                    }
                    let mine = owned_by(rsms, source);
                    let noise = quality::coarse::noise(world, texels, mine, method, settings.samples, settings.seed);
                    let current = quality::coarse::Current {
                        noise,
                        cost_s: cost.polar_s(texels, mine.iter().map(Rsm::weighted_faces).sum(), settings.samples),
                    };
                    candidates.push((source, settings.rsm_size, current));
                }
            }
        }
        if candidates.is_empty() {
            return Ok(());
        }
        // Every rung k of every candidate's ladder, drawn in one pass per rung.
        let numbering = Numbering::of(world.scene);
        let ladders: Vec<Vec<u32>> = candidates.iter().map(|c| quality::coarse::ladder(c.1)).collect();
        let rungs = ladders.iter().map(Vec::len).max().unwrap_or(0);
        let mut drawn: Vec<Vec<(u32, Vec<Rsm>)>> = vec![Vec::new(); candidates.len()];
        for k in 0..rungs {
            let mut plan = RsmPlan {
                sizes: vec![None; numbering.direct_count()],
                fits: self.rsm_plan.fits.clone(),
            };
            for ((source, _, _), ladder) in candidates.iter().zip(&ladders) {
                if let (Some(i), Some(&s)) = (numbering.direct_index(*source), ladder.get(k)) {
                    plan.sizes[i] = Some(s);
                }
            }
            let coarse = backends.rsms(world, texels, &plan)?;
            for (((source, _, _), ladder), d) in candidates.iter().zip(&ladders).zip(&mut drawn) {
                if let Some(&s) = ladder.get(k) {
                    d.push((s, owned_by(&coarse, *source).to_vec()));
                }
            }
        }
        for ((source, _, current), coarser) in candidates.iter().zip(drawn) {
            let planned = owned_by(rsms, *source);
            let Some(mut choice) =
                quality::coarse::choose(world, texels, planned, coarser, current, settings.target_error, &cost)
            else {
                continue;
            };
            // The coarse RSMs take the planned ones' place.
            rsms.splice(owned_range(rsms, *source), std::mem::take(&mut choice.rsms));
            if let Some(plan) = plans.iter_mut().find(|p| p.source == *source) {
                plan.candidates.push(quality::Candidate {
                    method: Method::RsmFull,
                    samples: choice.lit as u32,
                    pilot_relative_error: Some(choice.bias),
                    predicted_cost_s: choice.cost_s,
                    admissible: true,
                });
                plan.method = Method::RsmFull;
                plan.samples = choice.lit as u32;
                plan.pilot_relative_error = None;
                plan.predicted_cost_s = choice.cost_s;
                plan.reasons.push(choice.reason.clone());
            } else {
                methods.retain(|(s, _)| s != source);
                methods.push((*source, Method::RsmFull));
                warnings.push(format!("{}: {}", source.name(world.scene), choice.reason));
            }
        }
        Ok(())
    }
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
    let direct = backends.direct(world, texels, settings.seed, settings.denoise, &|n| bar.inc(n))?;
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
            DirectLight {
                per_light: all.per_light.iter().map(|l| l[s.clone()].to_vec()).collect(),
                emitter_variance: all.emitter_variance[s].to_vec(),
            }
        }
        None => {
            let d = direct_light(backends, world, texels, settings, progress)?;
            timer.lap("direct");
            d
        }
    };

    let samples = texels.sample_count() as u64;
    let groups = gather_groups(settings, shared);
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
        timer.lap("gather");
    }
    // Emissive surfaces' own texels take the one-bounce reference (`gather::emitter`).
    let path_traced = groups.iter().any(|(p, _)| p.method == Method::Reference);
    if !path_traced {
        let rays = emitter::emitter_texels(
            world,
            texels,
            settings.seed,
            &mut indirect,
            &mut indirect_back,
            &mut variance,
        );
        if rays > 0 {
            gather_samples += rays;
            timer.lap("emitter-texels");
        }
    }
    Ok(Lit {
        direct,
        indirect,
        indirect_back,
        variance,
        gather_samples,
        path_traced,
        stages: backends.stages.clone(),
        fallbacks: backends.fallbacks.clone(),
    })
}

/// The gather of one group, with the variance of each sample's estimate; with `split`, as two
/// independent half-sample estimates (`denoise::halves`) whose mean is the result and whose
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
    for (samples, seed) in crate::denoise::halves(params.samples, params.seed) {
        let half = GatherParams {
            samples,
            seed,
            ..*params
        };
        outputs.push(backends.gather(world, texels, rsms, &half, progress)?);
    }
    let (a, b) = (&outputs[0], &outputs[1]);
    let (irradiance, variance) = crate::denoise::from_halves(&a.irradiance, &b.irradiance);
    let output = GatherOutput {
        irradiance,
        back: crate::denoise::mean(&a.back, &b.back),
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

fn check_memory(scene: &Scene, atlas: &Atlas, settings: &BakeSettings, limit: Option<u64>) -> Result<()> {
    let Some(limit) = limit else { return Ok(()) };
    let need = estimate_memory(scene, atlas, settings);
    if need <= limit {
        return Ok(());
    }
    Err(BakeError::setting(format!(
        "the bake needs about {} MiB (atlas {}×{} × {} page(s), RSMs of {}²), more than --max-memory {} MiB; lower --resolution, --supersample or --rsm-size",
        need >> 20,
        atlas.width,
        atlas.height,
        atlas.page_count,
        settings.rsm_size,
        limit >> 20
    )))
}

/// `auto`'s per-source plans and the RSMs they ask for.
fn plan_rsms(
    scene: &Scene,
    texels: &Texels,
    direct_per_light: &[Vec<Vec3>],
    atlas: &Atlas,
    settings: &BakeSettings,
) -> (Vec<quality::LightPlan>, RsmPlan) {
    let (plans, fits) = quality::plan_sizes(scene, texels, direct_per_light, atlas.texels_per_metre, settings);
    let sizes = plans.iter().map(|p| (!p.skipped).then_some(p.rsm_size)).collect();
    (plans, RsmPlan { sizes, fits })
}

/// A fixed preset's RSMs: every source at the preset's size, but those below the noise floor,
/// each named in a warning.
fn fixed_rsms(
    scene: &Scene,
    direct_per_light: &[Vec<Vec3>],
    settings: &BakeSettings,
    warnings: &mut Vec<String>,
) -> RsmPlan {
    let skipped = quality::below_noise_floor(direct_per_light, settings.target_error);
    let numbering = Numbering::of(scene);
    for (i, why) in skipped.iter().enumerate() {
        if let Some(why) = why {
            warnings.push(format!("{}: {why}", numbering.direct_source(i).name(scene)));
        }
    }
    RsmPlan {
        sizes: skipped
            .iter()
            .map(|s| s.is_none().then_some(settings.rsm_size))
            .collect(),
        fits: Vec::new(),
    }
}

/// One gather per (method, samples, radius) group: every light under fixed quality, or auto's
/// plans, or auto's one reference gather for every light.
fn gather_groups(settings: &BakeSettings, shared: &Shared) -> Vec<(GatherParams, Vec<Rsm>)> {
    let (rsms, plans, scene_plan) = (&shared.rsms, &shared.plans, shared.scene_plan.as_ref());
    let base = gather_params(settings);
    if traces_first_bounce(settings, shared) {
        return Vec::new();
    }
    if let Some(reference) = scene_plan
        .filter(|p| p.chosen == quality::Choice::Reference)
        .and_then(|p| p.reference.as_ref())
    {
        let params = GatherParams {
            method: Method::Reference,
            samples: reference.samples,
            ..base
        };
        return vec![(params, Vec::new())];
    }
    if scene_plan.is_none() && base.method == Method::Reference {
        return vec![(base, Vec::new())];
    }
    let mut groups: Vec<(GatherParams, Vec<Rsm>)> = Vec::new();
    for r in rsms {
        let params = if scene_plan.is_none() {
            match shared.methods.iter().find(|(s, _)| *s == r.owner) {
                // `fixed_methods`: `rsm` over the lit pixels' whole spread, as `vpl` samples it.
                Some((_, method)) => GatherParams {
                    method: *method,
                    radius: SampleRadius::COVER,
                    ..base
                },
                None => base,
            }
        } else {
            let Some(plan) = plans.iter().find(|p| p.source == r.owner) else {
                continue;
            };
            GatherParams {
                method: plan.method,
                samples: plan.samples,
                radius: plan.radius,
                ..base
            }
        };
        match groups
            .iter_mut()
            .find(|(p, _)| p.method == params.method && p.samples == params.samples && p.radius == params.radius)
        {
            Some((_, g)) => g.push(r.clone()),
            None => groups.push((params, vec![r.clone()])),
        }
    }
    groups
}

/// Whether the first bounce is traced from the direct light's lightmap (`--method lightmap`,
/// or auto's choice of it) rather than gathered.
fn traces_first_bounce(settings: &BakeSettings, shared: &Shared) -> bool {
    match &shared.scene_plan {
        Some(plan) => plan.chosen == quality::Choice::Lightmap,
        None => settings.method == Method::Lightmap,
    }
}

/// The first bounce's rays a texel sample face where the lightmap traces it: auto's plan, or
/// the preset's.
fn first_bounce_rays(settings: &BakeSettings, shared: &Shared) -> u32 {
    match shared.scene_plan.as_ref().and_then(|p| p.lightmap.as_ref()) {
        Some(plan) if settings.bounce_rays.is_none() => plan.samples,
        _ => settings.rays_for_bounce(1),
    }
}

pub fn gather_params(settings: &BakeSettings) -> GatherParams {
    GatherParams {
        bounces: settings.bounces,
        method: settings.method,
        samples: settings.samples,
        radius: settings.sample_radius,
        seed: settings.seed,
    }
}

/// Lays per-texel values onto pages and dilates them `dilation` rings into the padding;
/// `layers` (per bounce, per texel) become each page's bounce layers.
pub fn build_pages(texels: &Texels, d: &[Vec3], ind: &[Vec3], layers: &[Vec<Vec3>], dilation: u32) -> Vec<Page> {
    let mut pages: Vec<Page> = (0..texels.page_count)
        .map(|_| {
            let mut p = Page::new(texels.width, texels.height);
            p.bounce_layers = vec![vec![Vec3::ZERO; p.direct.len()]; layers.len()];
            p
        })
        .collect();
    for i in 0..texels.texel_count() {
        let page = &mut pages[texels.page[i] as usize];
        let px = texels.pixel[i] as usize;
        page.direct[px] = d[i];
        page.indirect[px] = ind[i];
        page.coverage[px] = 1.0;
        for (layer, values) in page.bounce_layers.iter_mut().zip(layers) {
            layer[px] = values[i];
        }
    }
    for page in &mut pages {
        post::dilate(page, dilation);
    }
    pages
}
