//! The bake as a visible sequence of passes: unwrap → texels → direct → RSM → gather → dilate.
//! Each pass reads plain data from the previous ones; timings are recorded per pass.

use std::time::Instant;

use glam::Vec3;

pub use crate::backend::{BackendReport, GpuStages};
use crate::bvh::SceneBvh;
use crate::direct;
use crate::error::{BakeError, Result};
use crate::gather::GatherParams;
use crate::post::{self, Page};
use crate::progress::Progress;
use crate::rsm::{Rsm, RsmRenderer, faces_for_light};
use crate::scene::Scene;
use crate::settings::{Backend, BakeSettings, Method, Quality};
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
    pub warnings: Vec<String>,
}

struct Timer(Vec<(String, f64)>, Instant);

impl Timer {
    fn lap(&mut self, stage: &str) {
        let now = Instant::now();
        self.0.push((stage.to_string(), (now - self.1).as_secs_f64()));
        self.1 = now;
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
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            progress: Progress::hidden(),
            max_memory: None,
            backend: Backend::Cpu,
            gpu_tile: None,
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
/// (a cube per point light, 5 faces per emitter virtual light, at most 2 × 64 of them).
pub fn estimate_memory(scene: &Scene, atlas: &Atlas, settings: &BakeSettings) -> u64 {
    let page = atlas.width as u64 * atlas.height as u64;
    let texels = (page as f64 * atlas.page_count as f64 * atlas.utilization.clamp(0.05, 1.0) as f64 * 1.3) as u64;
    let samples = texels * (settings.supersample as u64).pow(2);
    let per_sample = 7 * 12 + 16;
    let pages = atlas.page_count as u64 * page * 7 * 4 * 2;
    let rsm_pixel = std::mem::size_of::<crate::rsm::RsmPixel>() as u64 + 40;
    let faces: u64 = scene.lights.len() as u64 * 6
        + scene
            .emitters
            .iter()
            .map(|e| if e.two_sided { 640 } else { 320 })
            .sum::<u64>()
            / 8;
    let rsm = faces * (settings.rsm_size as u64).pow(2) * rsm_pixel;
    samples * per_sample + texels * 32 + pages + rsm
}

/// `bake` with a backend, refusing to start the passes after unwrapping when the memory
/// estimate exceeds `options.max_memory`.
pub fn bake_with(scene: Scene, settings: &BakeSettings, options: &RunOptions) -> Result<Baked> {
    settings.validate()?;
    let progress = options.progress;
    let max_memory = options.max_memory;
    let mut timer = Timer(Vec::new(), Instant::now());
    let mut warnings = scene.warnings.clone();

    let bvh = crate::error::guard(
        || Ok(SceneBvh::build(&scene)),
        |msg| {
            BakeError::input(
                &scene.path,
                format!("cannot build the ray-tracing BVH (obvhs failed: {msg})"),
            )
        },
    )?;
    timer.lap("bvh");
    let mut gpu = GpuStages::open(options.backend, &scene, options.gpu_tile);
    if let Some(reason) = gpu.unavailable() {
        warnings.push(reason);
    }
    gpu.error()?;
    if options.backend != Backend::Cpu {
        timer.lap("gpu-init");
    }

    let atlas = unwrap::unwrap(&scene, settings)?;
    warnings.extend(atlas.warnings.iter().cloned());
    timer.lap("unwrap");
    if let Some(limit) = max_memory {
        let need = estimate_memory(&scene, &atlas, settings);
        if need > limit {
            return Err(BakeError::setting(format!(
                "the bake needs about {} MiB (atlas {}×{} × {} page(s), RSMs of {}²), more than --max-memory {} MiB; lower --resolution, --supersample or --rsm-size",
                need >> 20,
                atlas.width,
                atlas.height,
                atlas.page_count,
                settings.rsm_size,
                limit >> 20
            )));
        }
    }

    let mut texels = texels::rasterize(&scene, &atlas, settings.supersample);
    direct::seal_closed_faces(&scene, &bvh, &mut texels, settings.seed);
    if texels.conflicts > 0 {
        warnings.push(format!("{} texels are shared by more than one chart", texels.conflicts));
    }
    timer.lap("texels");

    let samples = texels.sample_count() as u64;
    let bar = progress.bar("direct", samples * (scene.lights.len() + scene.emitters.len()) as u64);
    let direct_per_light = gpu.direct(&scene, &bvh, &texels, settings.seed, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    let direct = direct::total(&direct_per_light, texels.sample_count());
    timer.lap("direct");

    // `auto` plans every light; the reference path tracer needs no RSM.
    let auto = settings.quality == Quality::Auto && settings.method != Method::Reference;
    let sources = scene.lights.len() + scene.emitters.len();
    let (mut plans, fits) = if auto {
        crate::quality::plan_sizes(&scene, &texels, &direct_per_light, atlas.texels_per_metre, settings)
    } else {
        (Vec::new(), Vec::new())
    };
    let sizes: Vec<Option<u32>> = if auto {
        plans.iter().map(|p| (!p.skipped).then_some(p.rsm_size)).collect()
    } else {
        vec![Some(settings.rsm_size); sources]
    };
    let rsms = if settings.method == Method::Reference {
        Vec::new()
    } else {
        gpu.rsms(&scene, &bvh, &texels, &sizes, &fits)?
    };
    timer.lap("rsm");
    let scene_plan = auto.then(|| {
        let gpu_gather = gpu.ctx.is_some();
        crate::quality::plan_methods(&mut plans, &scene, &bvh, &texels, &rsms, settings, gpu_gather)
    });
    if auto {
        timer.lap("plan");
    }

    // One gather per (method, samples, radius) group: every light under fixed quality, or
    // auto's plans, or auto's one reference gather for every light.
    let base = gather_params(settings);
    let mut groups: Vec<(GatherParams, Vec<Rsm>)> = Vec::new();
    if let Some(reference) = scene_plan
        .as_ref()
        .filter(|p| p.chosen == crate::quality::Choice::Reference)
        .and_then(|p| p.reference.as_ref())
    {
        let params = GatherParams {
            method: Method::Reference,
            samples: reference.samples,
            ..base
        };
        groups.push((params, Vec::new()));
    } else if auto {
        for r in &rsms {
            let plan = &plans[r.source];
            let params = GatherParams {
                method: plan.method,
                samples: plan.samples,
                radius: plan.radius,
                ..base
            };
            match groups
                .iter_mut()
                .find(|(p, _)| p.method == params.method && p.samples == params.samples && p.radius == params.radius)
            {
                Some((_, g)) => g.push(r.clone()),
                None => groups.push((params, vec![r.clone()])),
            }
        }
    } else {
        groups.push((base, rsms.clone()));
    }
    let bar = progress.bar("indirect", samples * groups.len() as u64);
    let mut indirect = vec![Vec3::ZERO; texels.sample_count()];
    let mut gather_samples = 0;
    for (params, group) in &groups {
        let gathered = gpu.gather(&scene, &bvh, &texels, group, params, &|n| bar.inc(n))?;
        for (e, g) in indirect.iter_mut().zip(&gathered.irradiance) {
            *e += *g;
        }
        gather_samples += gathered.samples;
    }
    bar.finish_and_clear();
    timer.lap("gather");

    // Emissive surfaces' own texels take their bounce from the baked direct light around them.
    if groups.iter().all(|(p, _)| p.method != Method::Reference) {
        let rays = crate::gather::lightmap::emitter_texels(
            &scene,
            &bvh,
            &atlas,
            &texels,
            &direct,
            settings.seed,
            &mut indirect,
        );
        if rays > 0 {
            gather_samples += rays;
            timer.lap("emitter-texels");
        }
    }

    warnings.extend(gpu.fallbacks.iter().cloned());
    let backends = BackendReport {
        adapter: gpu.ctx.as_ref().map(|(c, _)| c.summary.clone()),
        stages: std::mem::take(&mut gpu.stages),
        fallback: gpu.fallbacks.first().cloned(),
    };
    let pages = build_pages(&texels, &direct, &indirect, atlas.padding);
    let (storage, storage_warnings) =
        crate::output::exr::plan_storage(&pages, settings.exr_float, texels.texel_count());
    warnings.extend(storage_warnings);
    timer.lap("post");

    Ok(Baked {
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
        warnings,
    })
}

/// One RSM per punctual light that emits anything, then one per virtual light on each emitter.
pub fn render_rsms(renderer: &dyn RsmRenderer, scene: &Scene, texels: &Texels, size: u32) -> Result<Vec<Rsm>> {
    let sizes = vec![Some(size); scene.lights.len() + scene.emitters.len()];
    render_planned(renderer, scene, texels, &sizes, &[])
}

/// `render_rsms` with a size per light and emitter (`None`: no RSM), and for directional lights
/// optionally the bounds to fit their orthographic face to (`fit[l]`, the lit geometry).
pub fn render_planned(
    renderer: &dyn RsmRenderer,
    scene: &Scene,
    texels: &Texels,
    sizes: &[Option<u32>],
    fit: &[Option<crate::scene::Bounds>],
) -> Result<Vec<Rsm>> {
    let mut rsms = Vec::new();
    for (l, light) in scene.lights.iter().enumerate() {
        let Some(size) = sizes[l] else { continue };
        if !light.is_black() {
            let faces = match fit.get(l).copied().flatten() {
                Some(b) => crate::rsm::view::fit_directional(light, &b, &scene.bounds, size),
                None => faces_for_light(light, &scene.bounds, size),
            };
            rsms.push(renderer.render(scene, l, light, &faces)?);
        }
    }
    let first_id = scene.lights.len() + scene.emitters.len();
    for (id, (light, share, emitter)) in (first_id..).zip(emitter_lights(scene, texels)) {
        let Some(size) = sizes[scene.lights.len() + emitter] else {
            continue;
        };
        // M virtual lights split the gather samples of one light; each RSM keeps size·M^(−1/4)
        // per side (√M times the pixels in all), since much coarser faces darken contacts
        // through the near-field clamp (measured: −9% on the floor of the panel test).
        let vpl_size = ((size as f32 * share.sqrt().sqrt()).round() as u32).max(16);
        let faces = faces_for_light(&light, &scene.bounds, vpl_size);
        let mut rsm = renderer.render(scene, id, &light, &faces)?;
        rsm.share = share;
        rsm.source = scene.lights.len() + emitter;
        rsms.push(rsm);
    }
    Ok(rsms)
}

/// Every emitter's virtual lights, counted from the emitter's size against the distance of its
/// nearer receivers (the 10th percentile of the distances to the texel samples).
/// Each comes with its share 1/M of its emitter's budget and its emitter's index.
pub fn emitter_lights(scene: &Scene, texels: &Texels) -> Vec<(crate::light::Light, f32, usize)> {
    let step = (texels.sample_count() / 4096).max(1);
    scene
        .emitters
        .iter()
        .enumerate()
        .flat_map(|(e, em)| {
            let mut d: Vec<f32> = texels
                .position
                .iter()
                .step_by(step)
                .map(|p| (*p - em.centroid).length())
                .collect();
            d.sort_by(f32::total_cmp);
            let near = d.get(d.len() / 10).copied().unwrap_or_else(|| scene.bounds.diagonal());
            let m = em.virtual_light_count(near);
            em.virtual_lights(scene, m, 2.0 * scene.surface_epsilon())
                .into_iter()
                .map(move |l| (l, 1.0 / m as f32, e))
        })
        .collect()
}

pub fn gather_params(settings: &BakeSettings) -> GatherParams {
    GatherParams {
        method: settings.method,
        samples: settings.samples,
        radius: settings.sample_radius,
        seed: settings.seed,
    }
}

/// Resolves samples into texels, lays them onto pages and dilates them into the padding.
pub fn build_pages(texels: &Texels, direct: &[Vec3], indirect: &[Vec3], padding: u32) -> Vec<Page> {
    let d = texels.resolve(direct);
    let ind = texels.resolve(indirect);
    let mut pages: Vec<Page> = (0..texels.page_count)
        .map(|_| Page::new(texels.width, texels.height))
        .collect();
    for i in 0..texels.texel_count() {
        let page = &mut pages[texels.page[i] as usize];
        let px = texels.pixel[i] as usize;
        page.direct[px] = d[i];
        page.indirect[px] = ind[i];
        page.coverage[px] = 1.0;
    }
    for page in &mut pages {
        post::dilate(page, padding);
    }
    pages
}
