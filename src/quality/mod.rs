//! `--quality auto`: a plan per light (and per emissive surface) that spends no more than the
//! scene needs to meet `--target-error`, recorded in bake.json with the reason for each choice.
//!
//! 1. **Noise floor** (under every preset, `below_noise_floor`). A light whose largest direct
//!    irradiance is below 0.1·E of the scene's largest cannot bounce more than that (ρ ≤ 1),
//!    so its bounce is skipped.
//! 2. **RSM size** from the footprint of lightmap texels: the face is sized so that one RSM
//!    pixel covers about one texel at the median distance of the light's lit receivers.
//!    Directional faces are fitted to the lit geometry rather than the scene.
//! 3. **Method** from a leak probe: BVH rays between flux-sampled RSM pixels and receivers,
//!    weighted by their transfer term. Where more than 1% of the transfer is occluded, the
//!    RSM estimators (which assume V = 1) would leak, so `vpl` is chosen; otherwise `rsm`.
//! 4. **Samples** from a pilot: two independent 64-sample estimates at 256 receivers give the
//!    estimator's relative variance σ² (relative RMSE over the receivers, as `--target-error`
//!    is measured). Noise gets E/2, a quarter of the budget in quadrature, leaving (√3/2)·E for
//!    the estimator's bias and for what 256 receivers miss of the variance's tail:
//!    N = 64·4σ²/E² (clamped to 16..=4096).

pub mod coarse;
pub mod schedule;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::bvh::{SceneBvh, World};
use crate::gather::GatherParams;
use crate::gather::cpu::CpuGatherer;
use crate::light::LightKind;
use crate::rsm::Rsm;
use crate::rsm::plan::owned_by;
use crate::scene::{Bounds, Scene};
use crate::settings::{BakeSettings, Hardware, Method, SampleRadius};
use crate::source::{Numbering, SourceId};
use crate::texels::Texels;

/// Pilot samples per receiver, and pilot receivers.
const PILOT_SAMPLES: u32 = 64;
const PILOT_RECEIVERS: usize = 256;
/// Reflector–receiver pairs the leak probe traces, and the occluded share that means a leak.
const PROBE_PAIRS: usize = 4096;
const LEAK_THRESHOLD: f32 = 0.01;

/// What auto chose for one light or emitter, and why.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LightPlan {
    /// The punctual light or emissive surface planned.
    pub source: SourceId,
    pub name: String,
    pub skipped: bool,
    pub rsm_size: u32,
    pub method: Method,
    pub samples: u32,
    /// Transfer-weighted share of probe rays that were occluded.
    pub leak_occlusion: Option<f32>,
    /// Polar-pattern radius of `rsm`.
    pub radius: SampleRadius,
    /// Relative error of one pilot estimate (64 samples).
    pub pilot_relative_error: Option<f32>,
    /// Core-seconds the chosen estimator is predicted to take.
    pub predicted_cost_s: f64,
    /// Every estimator considered, with its sample count and predicted cost.
    pub candidates: Vec<Candidate>,
    pub reasons: Vec<String>,
}

/// The light below which nothing can show beside `max`: 0.1 × `target_error` × `max`, a tenth of
/// the noise the target allows. Sources below it get no bounce; half floats' lost precision
/// below it warns of nothing (`output::exr`).
pub fn noise_floor(max: f32, target_error: f32) -> f32 {
    0.1 * target_error * max
}

fn max_luminance(e: &[Vec3]) -> f32 {
    e.iter().map(|v| v.max_element()).fold(0.0, f32::max)
}

/// Step 1, under every preset: per source (light, then emitter), why its bounce is skipped, or
/// `None` where it is modelled. A source whose largest direct irradiance is at most
/// 0.1·target·(the scene's largest) reflects at most that (ρ ≤ 1), below the noise any preset
/// leaves.
pub fn below_noise_floor(direct_per_light: &[Vec<Vec3>], target_error: f32) -> Vec<Option<String>> {
    let scene_max = direct_per_light.iter().map(|e| max_luminance(e)).fold(0.0, f32::max);
    let floor = noise_floor(scene_max, target_error);
    direct_per_light
        .iter()
        .map(|e| {
            let peak = max_luminance(e);
            (peak <= floor).then(|| {
                format!(
                    "largest direct irradiance {peak:.3e} lx is below the noise floor {floor:.3e} lx (0.1 × target error × scene maximum): bounce skipped"
                )
            })
        })
        .collect()
}

/// Step 1 and 2: which lights to model, at which RSM size, and the lit bounds of directional
/// lights. `direct_per_light` is per light, then per emitter.
pub fn plan_sizes(
    scene: &Scene,
    texels: &Texels,
    direct_per_light: &[Vec<Vec3>],
    texels_per_metre: f32,
    settings: &BakeSettings,
) -> (Vec<LightPlan>, Vec<Option<Bounds>>) {
    let skipped = below_noise_floor(direct_per_light, settings.target_error);
    let texel = 1.0 / texels_per_metre.max(1e-12);
    let mut fits = vec![None; scene.lights.len()];
    let numbering = Numbering::of(scene);
    let plans = direct_per_light
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let source = numbering.direct_source(i);
            let (name, origin, light) = match source {
                SourceId::Punctual(l) => {
                    let l = &scene.lights[l];
                    (l.name.clone(), l.position, Some(l))
                }
                SourceId::Emitter(em) => {
                    let em = &scene.emitters[em];
                    (format!("emitter {}", em.name), em.centroid, None)
                }
                SourceId::Virtual(_) => unreachable!("direct sources are punctual lights and emitters"),
            };
            let mut plan = LightPlan {
                source,
                name,
                skipped: false,
                rsm_size: settings.rsm_size,
                method: Method::Rsm,
                samples: settings.samples,
                leak_occlusion: None,
                radius: settings.sample_radius,
                pilot_relative_error: None,
                predicted_cost_s: 0.0,
                candidates: Vec::new(),
                reasons: Vec::new(),
            };
            if let Some(why) = &skipped[i] {
                plan.skipped = true;
                plan.reasons.push(why.clone());
                return plan;
            }
            let lit: Vec<usize> = (0..e.len()).filter(|&s| e[s].max_element() > 0.0).collect();
            let (size, why) = match light.map(|l| l.kind) {
                Some(LightKind::Directional) => {
                    // The bounds of every triangle with a lit texel: texel centres alone sit up
                    // to half a texel inside the lit geometry.
                    let mut b = Bounds::EMPTY;
                    for &s in &lit {
                        let texel = texels.sample_texel[s] as usize;
                        let inst = &scene.instances[texels.instance[texel] as usize];
                        for p in inst.triangle_positions(texels.triangle[texel] as usize) {
                            b.grow(p);
                        }
                    }
                    fits[i] = Some(b);
                    let l = light.expect("directional light");
                    let extent = crate::rsm::view::fit_directional(l, &b, &scene.bounds, 2)
                        .first()
                        .map_or(1.0, |f| 2.0 * f.ortho_pixel_area().sqrt());
                    (
                        extent / texel,
                        "the fitted orthographic face's width over the texel size".to_string(),
                    )
                }
                _ => {
                    let mut d: Vec<f32> = lit
                        .iter()
                        .step_by((lit.len() / 4096).max(1))
                        .map(|&s| (texels.position[s] - origin).length())
                        .collect();
                    d.sort_by(f32::total_cmp);
                    let median = d.get(d.len() / 2).copied().unwrap_or(1.0);
                    let tan_half = match light.map(|l| l.kind) {
                        Some(LightKind::Spot { outer_cone_angle, .. })
                            if outer_cone_angle <= crate::rsm::view::MAX_PERSPECTIVE_HALF_ANGLE =>
                        {
                            outer_cone_angle.tan()
                        }
                        _ => 1.0,
                    };
                    (
                        2.0 * median * tan_half / texel,
                        format!("one pixel per texel ({texel:.3e} m) at the median receiver distance {median:.3e} m"),
                    )
                }
            };
            plan.rsm_size = (size.ceil() as u32).clamp(32, 1024).next_multiple_of(16);
            plan.reasons.push(format!("RSM {}²: {why}", plan.rsm_size));
            plan
        })
        .collect();
    (plans, fits)
}

/// Predicted seconds of one core per unit of work, per backend: an RSM term, a VPL sample (a
/// term and a shadow ray) and a reference path (a closest-hit ray, then shadow rays: one per
/// punctual light, four per emitter). Fixed numbers, measured once on the development machine
/// (docs/GUIDE.md, "Quality"), so that a plan never depends on timing and stays deterministic.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct CostModel {
    /// Where the RSM estimators gather.
    pub backend: Hardware,
    /// One polar sample of `rsm`: a pixel record fetched from anywhere on the face.
    pub term_s: f64,
    /// One term of `rsm-full`, read in order from the lit pixels' arrays: about a quarter of a
    /// polar sample (1 200 against 280 M/s on two cores, `lightbake bench`).
    pub full_term_s: f64,
    pub vpl_sample_s: f64,
    pub closest_ray_s: f64,
    pub shadow_ray_s: f64,
    /// One ray of the bounce pass: a fan lane and a bilinear read (14 M rays/s on two cores).
    #[serde(default)]
    pub bounce_ray_s: f64,
    /// One lit RSM face tested at a `rsm-rays` hit: a projection and a surfel read.
    #[serde(default)]
    pub face_test_s: f64,
}

impl CostModel {
    pub fn for_backend(gather: Hardware) -> Self {
        let cpu = CostModel {
            backend: Hardware::Cpu,
            term_s: 2.5e-8,
            full_term_s: 2.5e-8 / 4.0,
            vpl_sample_s: 2.0e-7,
            closest_ray_s: 3.0e-7,
            shadow_ray_s: 1.5e-7,
            bounce_ray_s: 1.5e-7,
            face_test_s: 1.0e-8,
        };
        if gather == Hardware::Gpu {
            // The RSM estimators run on the GPU; the reference runs on the CPU under every
            // backend. A discrete GPU evaluates terms and rays about 50 times faster than two
            // cores; lavapipe is a CPU and rated as one.
            CostModel {
                backend: Hardware::Gpu,
                term_s: cpu.term_s / 50.0,
                full_term_s: cpu.full_term_s / 50.0,
                vpl_sample_s: cpu.vpl_sample_s / 50.0,
                bounce_ray_s: cpu.bounce_ray_s / 50.0,
                face_test_s: cpu.face_test_s / 50.0,
                ..cpu
            }
        } else {
            cpu
        }
    }

    /// Core-seconds of the polar pattern at `samples` per face over `faces` (weighted, as
    /// `Rsm::weighted_faces`) at every texel point: about half the faces face any receiver.
    pub fn polar_s(&self, texels: &Texels, faces: f64, samples: u32) -> f64 {
        texels.sample_count() as f64 * 0.5 * faces.max(1.0) * samples as f64 * self.term_s
    }

    /// Core-seconds of `terms` `rsm-full` terms per texel point, on the same half of the faces.
    pub fn full_s(&self, texels: &Texels, terms: f64) -> f64 {
        texels.sample_count() as f64 * 0.5 * terms * self.full_term_s
    }

    /// Core-seconds of `rays` bounce rays from every face of every texel sample.
    pub fn rays_s(&self, texels: &Texels, rays: u32) -> f64 {
        self.rsm_rays_s(texels, rays, 0)
    }

    /// Core-seconds of `rsm-rays`' `rays` from every face of every texel sample, each hit
    /// testing `lit_faces` RSM faces.
    pub fn rsm_rays_s(&self, texels: &Texels, rays: u32, lit_faces: usize) -> f64 {
        let faces: u64 = texels.faces.iter().map(|f| f.count_ones() as u64).sum();
        faces as f64 * rays as f64 * (self.bounce_ray_s + lit_faces as f64 * self.face_test_s)
    }

    /// Seconds per reference path in `scene`.
    fn path_s(&self, scene: &Scene) -> f64 {
        self.closest_ray_s + self.shadow_ray_s * (scene.lights.len() + 4 * scene.emitters.len()) as f64
    }
}

/// One estimator auto considered, with the sample count the pilot asks for and its predicted
/// cost for the whole bake.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Candidate {
    pub method: Method,
    pub samples: u32,
    /// Relative error of one pilot estimate; `None` for a noiseless estimator.
    pub pilot_relative_error: Option<f32>,
    /// Core-seconds the gather is predicted to take with this candidate.
    pub predicted_cost_s: f64,
    /// Whether its bias is within budget (`rsm` and `rsm-full` leak where the probe finds
    /// occluders).
    pub admissible: bool,
}

/// What auto gathers with: each light's own plan, the reference for every light, or the
/// lightmap's first bounce for every light: the cheapest admissible one, as predicted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Choice {
    PerLight,
    Reference,
    /// Every source's first bounce traced from the direct light's lightmap.
    Lightmap,
    /// Every source's first bounce traced, its hits read from the RSMs (`rsm-rays`).
    RsmRays,
}

/// The scene-wide choice between the per-light RSM plans and the reference path tracer.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScenePlan {
    pub cost_model: CostModel,
    /// The reference path tracer for every light at once.
    pub reference: Option<Candidate>,
    /// The lightmap's first bounce for every light at once (`samples`: its rays).
    #[serde(default)]
    pub lightmap: Option<Candidate>,
    /// `rsm-rays`' first bounce for every light at once (`samples`: its rays).
    #[serde(default)]
    pub rsm_rays: Option<Candidate>,
    /// Sum of the per-light plans' predicted costs.
    pub per_light_cost_s: f64,
    pub chosen: Choice,
}

/// Relative RMSE of one `PILOT_SAMPLES` estimate, from two independent ones at the same
/// receivers (their difference has twice one estimate's variance).
fn pilot_error(a: &[Vec3], b: &[Vec3]) -> f32 {
    let (mut diff2, mut mean2) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (x.max_element() as f64, y.max_element() as f64);
        diff2 += (x - y).powi(2) / 2.0;
        mean2 += ((x + y) / 2.0).powi(2);
    }
    if mean2 > 0.0 {
        (diff2 / mean2).sqrt() as f32
    } else {
        0.0
    }
}

/// The relative error of one `samples`-sample estimate of `method` over `own` at `receivers`,
/// from two independent ones (seeded from `seed`; a different `seed` keeps a second pilot of
/// the same method independent of the first).
fn pilot_relative_error(
    gatherer: &CpuGatherer,
    own: &[Rsm],
    method: Method,
    samples: u32,
    receivers: &[(Vec3, Vec3)],
    seed: u64,
) -> f32 {
    let params = GatherParams {
        method,
        samples,
        radius: SampleRadius::COVER,
        seed,
        bounces: crate::settings::Bounces::Fixed(1),
    };
    let runs = gatherer.at_points_seeded(own, &params, &[seed ^ 0x5eed_0001, seed ^ 0x5eed_0002], receivers);
    pilot_error(&runs[0], &runs[1])
}

/// Samples for noise `target/2`: the pilot's error falls as 1/√N (clamped to 16..=4096).
fn samples_for(rel: f32, target: f32) -> u32 {
    ((PILOT_SAMPLES as f32 * 4.0 * (rel / target).powi(2)).ceil() as u32).clamp(16, MAX_SAMPLES)
}

const MAX_SAMPLES: u32 = 4096;

/// Step 3 and 4: every planned light's candidates (`rsm` over covering discs, `rsm-full`,
/// `vpl`), each with its pilot sample count and predicted cost; the cheapest admissible one
/// wins. Then the scene-wide reference candidate against the sum of the per-light plans.
pub fn plan_methods(
    plans: &mut [LightPlan],
    world: World,
    texels: &Texels,
    rsms: &[Rsm],
    settings: &BakeSettings,
    gather: Hardware,
) -> ScenePlan {
    let (scene, bvh) = (world.scene, world.bvh);
    let receivers = pilot_receivers(texels);
    let eps = scene.surface_epsilon();
    let cost = CostModel::for_backend(gather);
    let texel_points = texels.sample_count() as f64;
    let target = settings.target_error;
    let gatherer = CpuGatherer { world };
    let pilot = |own: &[Rsm], method: Method, samples: u32, salt: u64| {
        pilot_relative_error(&gatherer, own, method, samples, &receivers, settings.seed ^ salt)
    };
    let mut per_light_cost = 0.0;
    for plan in plans.iter_mut().filter(|p| !p.skipped) {
        let own = owned_by(rsms, plan.source);
        let occluded = leak_probe(bvh, own, texels, eps, settings.seed);
        plan.leak_occlusion = Some(occluded);
        let leaks = occluded > LEAK_THRESHOLD;
        plan.reasons.push(if leaks {
            format!(
                "{:.1}% of the probed light transfer is occluded (over {:.0}%): the RSM estimators, which assume nothing is in the way, would leak",
                100.0 * occluded,
                100.0 * LEAK_THRESHOLD
            )
        } else {
            format!(
                "{:.2}% of the probed light transfer is occluded (at most {:.0}%): no leak to fix",
                100.0 * occluded,
                100.0 * LEAK_THRESHOLD
            )
        });
        // Faces in front of a receiver, and lit pixels, per texel point (from the pilot's view:
        // about half the faces of a cube face any receiver).
        let faces: f64 = own.iter().map(Rsm::weighted_faces).sum();
        let lit: f64 = own.iter().map(|r| r.lit_pixels() as f64).sum();
        // A sampled estimator: its pilot's error, the samples that meet the target, their cost.
        let sampled = |method, cost_of: &dyn Fn(u32) -> f64, admissible| {
            let rel = pilot(own, method, PILOT_SAMPLES, 0);
            let n = samples_for(rel, target);
            Candidate {
                method,
                samples: n,
                pilot_relative_error: Some(rel),
                predicted_cost_s: cost_of(n),
                admissible,
            }
        };
        let mut candidates = vec![sampled(Method::Rsm, &|n| cost.polar_s(texels, faces, n), !leaks)];
        candidates.push(Candidate {
            method: Method::RsmFull,
            samples: lit as u32,
            pilot_relative_error: None,
            predicted_cost_s: cost.full_s(texels, lit),
            admissible: !leaks,
        });
        candidates.push(sampled(
            Method::Vpl,
            &|n| texel_points * (n as f64).min(lit) * cost.vpl_sample_s,
            true,
        ));
        let best = candidates
            .iter()
            .filter(|c| c.admissible)
            .min_by(|a, b| a.predicted_cost_s.total_cmp(&b.predicted_cost_s))
            .expect("vpl is always admissible")
            .clone();
        plan.method = best.method;
        plan.samples = best.samples;
        plan.radius = SampleRadius::COVER;
        plan.pilot_relative_error = best.pilot_relative_error;
        plan.predicted_cost_s = best.predicted_cost_s;
        per_light_cost += best.predicted_cost_s;
        plan.reasons.push(format!(
            "{:?} with {} samples: the cheapest estimator predicted to meet the target ({:.2} core-s on the {} backend; noise may take target/2 = {:.3}, and the disc covers every lit pixel, so no locality bias)",
            best.method, best.samples, best.predicted_cost_s, cost.backend, target / 2.0
        ));
        plan.candidates = candidates;
    }

    // The reference traces every light at once, on the CPU under every backend. Its paths
    // can be heavy-tailed (a path that lands next to an emitter's contact carries a huge
    // value), which a 64-path pilot at a few hundred receivers does not see: a second pair at
    // 4× the paths must show the error halving, as plain Monte Carlo's does, or the reference
    // is not trusted to meet the target from the pilot.
    let one_bounce = (!plans.iter().all(|p| p.skipped)).then(|| pilot(&[], Method::Reference, PILOT_SAMPLES, 0));
    let reference = one_bounce.map(|rel| {
        let rel4 = pilot(&[], Method::Reference, 4 * PILOT_SAMPLES, 0x4);
        let converges = rel4 <= rel / 1.6 || rel4 <= 0.25 * target;
        let n = samples_for(rel.max(2.0 * rel4), target);
        let cpu = CostModel::for_backend(Hardware::Cpu);
        Candidate {
            method: Method::Reference,
            samples: n,
            pilot_relative_error: Some(rel.max(2.0 * rel4)),
            predicted_cost_s: texel_points * n as f64 * cpu.path_s(scene),
            admissible: converges,
        }
    });
    // The lightmap's first bounce traces the one-bounce reference's cosine rays, but each hit
    // reads its direct light from the lightmap instead of tracing to every source: the same
    // variance at one ray a sample, and no heavy tail (the lightmap is smooth at a contact).
    // Its rays run where the bounces run (the GPU when there is one).
    let lightmap = one_bounce.map(|rel| {
        let n = samples_for(rel, target);
        Candidate {
            method: Method::Lightmap,
            samples: n,
            pilot_relative_error: Some(rel),
            predicted_cost_s: cost.rays_s(texels, n),
            admissible: true,
        }
    });
    // `rsm-rays` traces the same rays with the same variance, each hit testing every lit RSM
    // face; the RSMs are drawn for the per-light plans already. It reads the direct light at
    // the RSMs' resolution rather than the lightmap's, a bias the pilots do not measure, so on
    // a tie of cost the lightmap, listed first, wins.
    let lit_faces = rsms.iter().flat_map(|r| &r.faces).filter(|f| f.has_flux()).count();
    let rsm_rays = lightmap.as_ref().map(|l| Candidate {
        method: Method::RsmRays,
        predicted_cost_s: cost.rsm_rays_s(texels, l.samples, lit_faces),
        ..l.clone()
    });
    let options = [
        (Choice::PerLight, Some(per_light_cost)),
        (
            Choice::Reference,
            reference.as_ref().filter(|r| r.admissible).map(|r| r.predicted_cost_s),
        ),
        (Choice::Lightmap, lightmap.as_ref().map(|c| c.predicted_cost_s)),
        (Choice::RsmRays, rsm_rays.as_ref().map(|c| c.predicted_cost_s)),
    ];
    let chosen = options
        .iter()
        .filter_map(|(c, s)| s.map(|s| (*c, s)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(Choice::PerLight, |(c, _)| c);
    ScenePlan {
        cost_model: cost,
        reference,
        lightmap,
        rsm_rays,
        per_light_cost_s: per_light_cost,
        chosen,
    }
}

/// Under a fixed preset (`rsm` or `vpl`): the sources whose RSMs need no visibility, with the
/// cheaper estimator that is then as good, and why. Where the leak probe finds nothing between
/// a source's reflectors and the receivers, `vpl`'s shadow rays change nothing, so it becomes
/// `rsm` at the same N; and where every lit pixel costs no more terms than the N samples of
/// each face would, `rsm-full` sums them all, exactly. So a preset never spends more than
/// `rsm-full` where `rsm-full` is exact.
/// Also returns every source the leak probe found nothing in the way of (whose RSMs
/// `coarse` may sum instead).
pub fn fixed_methods(
    world: World,
    texels: &Texels,
    rsms: &[Rsm],
    settings: &BakeSettings,
) -> (Vec<(SourceId, Method, String)>, Vec<SourceId>) {
    let mut clear = Vec::new();
    if !matches!(settings.method, Method::Rsm | Method::Vpl) {
        return (Vec::new(), clear);
    }
    let eps = world.scene.surface_epsilon();
    let mut owners: Vec<SourceId> = rsms.iter().map(|r| r.owner).collect();
    owners.dedup();
    let mut out = Vec::new();
    for owner in owners {
        let own = owned_by(rsms, owner);
        if leak_probe(world.bvh, own, texels, eps, settings.seed) > 0.0 {
            continue;
        }
        clear.push(owner);
        let lit: u64 = own.iter().map(|r| r.lit_pixels()).sum();
        let params = GatherParams {
            method: settings.method,
            samples: settings.samples,
            radius: settings.sample_radius,
            seed: settings.seed,
            bounces: settings.bounces,
        };
        let budget: u64 = own
            .iter()
            .map(|r| r.faces.iter().filter(|f| f.has_flux()).count() as u64 * params.samples_for(r.share) as u64)
            .sum();
        let method = if lit <= budget {
            Method::RsmFull
        } else if settings.method == Method::Vpl {
            Method::Rsm
        } else {
            continue;
        };
        out.push((
            owner,
            method,
            format!(
                "nothing the leak probe traced stands between its reflectors and receivers, so `{method}` ({lit} lit pixels, {budget} samples a receiver) gives what `{}` would",
                settings.method
            ),
        ));
    }
    (out, clear)
}

/// Transfer-weighted share of occluded reflector→receiver rays, over pairs of flux-sampled RSM
/// pixels and texel samples.
fn leak_probe(bvh: &SceneBvh, rsms: &[Rsm], texels: &Texels, eps: f32, seed: u64) -> f32 {
    // Pixels weighed by the flux the RSM estimators sum: what escapes an emitter's view.
    let pixels: Vec<(&crate::rsm::RsmFace, &crate::rsm::RsmPixel, f32)> = rsms
        .iter()
        .flat_map(|r| {
            r.faces.iter().flat_map(|f| {
                f.pixels
                    .iter()
                    .enumerate()
                    .map(move |(k, p)| (&f.face, p, p.flux.max_element() * f.escape(k)))
            })
        })
        .filter(|(_, _, w)| *w > 0.0)
        .collect();
    if pixels.is_empty() || texels.sample_count() == 0 {
        return 0.0;
    }
    let total: f64 = pixels.iter().map(|(_, _, w)| *w as f64).sum();
    let mut cdf = Vec::with_capacity(pixels.len());
    let mut acc = 0.0;
    for (_, _, w) in &pixels {
        acc += *w as f64 / total;
        cdf.push(acc);
    }
    let stream = crate::sampling::Stream::new(seed, crate::sampling::purpose::LEAK_PROBE, 0, 0);
    let (mut all, mut blocked) = (0.0f64, 0.0f64);
    for i in 0..PROBE_PAIRS as u32 {
        let u = stream.get(i, 0) as f64;
        let (face, p, _) = pixels[cdf.partition_point(|&c| c <= u).min(pixels.len() - 1)];
        let s = ((stream.get(i, 1) * texels.sample_count() as f32) as usize).min(texels.sample_count() - 1);
        let (x, n) = (texels.position[s], texels.normal[s]);
        let d = x - p.position;
        let (cos_p, cos_r) = (p.normal.dot(d), -n.dot(d));
        if cos_p <= 0.0 || cos_r <= 0.0 {
            continue;
        }
        let d2 = d.length_squared();
        let g = (cos_p * cos_r / (d2 * (d2 + face.disc(p)))) as f64;
        let len = d.length();
        all += g;
        if bvh.occluded(x, -d / len, len - 2.0 * eps) {
            blocked += g;
        }
    }
    if all > 0.0 { (blocked / all) as f32 } else { 0.0 }
}

fn pilot_receivers(texels: &Texels) -> Vec<(Vec3, Vec3)> {
    let step = (texels.sample_count() / PILOT_RECEIVERS).max(1);
    (0..texels.sample_count())
        .step_by(step)
        .filter(|&s| texels.faces[s] & crate::texels::FRONT != 0)
        .map(|s| (texels.position[s], texels.normal[s]))
        .collect()
}

/// Rays a face of `lightmap_rays`' first pilot, and of its second, 4× as many.
pub const FIRST_PILOT_RAYS: u32 = 16;

/// The share of the target `lightmap`'s noise may take: its bias is the lightmap's resolution
/// (1–3% of an object's light at the default pages, tests/occluders.rs), which 0.6·E in
/// quadrature leaves room for.
const LIGHTMAP_NOISE_SHARE: f32 = 0.8;

/// `lightmap`'s first-bounce rays under auto, from pilots over every texel (on the CPU, so the
/// plan is the same on every backend), each as two halves and filtered by the denoiser when
/// the bake runs it, measuring σ = √(Σ Var/Σ l²) over the texels (the relative RMSE the target
/// is). Noise may take 0.8·E (`LIGHTMAP_NOISE_SHARE`). The R2 pattern's error falls as
/// N^(−α) with α between ½ (plain Monte Carlo) and 1 (a smooth integrand): a first pilot at
/// 16 rays that asks for no more than 64 under α = ½ is trusted; otherwise a second at 64 rays
/// measures α = log₄(σ₁₆/σ₆₄) (clamped to ½..1), and N = 64·(σ₆₄/(0.8·E))^(1/α). At least
/// 16, and at most `planned_rays`, what the one-bounce pilot asked for. `kept` marks the
/// emissive surfaces' own texels, which keep their `gathered` first bounce: it counts in Σ l²,
/// with no variance.
pub fn lightmap_rays(
    world: World,
    reach: &crate::reach::ReachRays,
    light: &crate::bounce::FaceIrradiance,
    (kept, gathered): (&[bool], &[Vec3]),
    planned_rays: u32,
    settings: &BakeSettings,
) -> crate::error::Result<crate::bounce::FirstBouncePilot> {
    use crate::denoise::{Denoiser, Guide, Noisy};
    let texels = reach.texels();
    let bouncer = crate::bounce::cpu::CpuBouncer::new(world);
    let lookup = settings
        .denoise
        .then(|| crate::texels::lookup::LightmapLookup::new(texels));
    let guide = lookup.as_ref().map(|lookup| Guide::new(texels, lookup, reach));
    let sigma_at = |rays: u32, salt: u64| -> crate::error::Result<f32> {
        // Seeds of their own: the bake's first bounce does not reuse the pilots' rays.
        let seed = settings.seed ^ 0x9170_7f17 ^ salt;
        let (e, mut variance) = crate::bounce::first_from_direct(&bouncer, reach, light, rays, seed, true)?;
        let mut value = e.irradiance;
        for s in (0..texels.sample_count()).filter(|&s| kept[s]) {
            value[s] = gathered[s];
            variance[s] = 0.0;
        }
        let mut noisy = Noisy {
            layers: vec![texels.resolve(&value)],
            variance: crate::denoise::resolve_variance(texels, &variance),
        };
        if let Some(guide) = &guide {
            noisy = crate::denoise::cpu::CpuDenoiser { world }.denoise(guide, &noisy)?;
        }
        let (var, lum2) = (0..noisy.variance.len()).fold((0.0f64, 0.0f64), |(v, l), t| {
            let lum = crate::stats::luminance(noisy.value(t)) as f64;
            (v + noisy.variance[t].max(0.0) as f64, l + lum * lum)
        });
        Ok(if lum2 > 0.0 { (var / lum2).sqrt() as f32 } else { 0.0 })
    };
    let budget = LIGHTMAP_NOISE_SHARE * settings.target_error;
    let first = sigma_at(FIRST_PILOT_RAYS, 0)?;
    let monte_carlo = FIRST_PILOT_RAYS as f32 * (first / budget).powi(2);
    let (rays, second, alpha, n) = if monte_carlo <= (4 * FIRST_PILOT_RAYS) as f32 {
        (FIRST_PILOT_RAYS, None, 0.5, monte_carlo)
    } else {
        let at = 4 * FIRST_PILOT_RAYS;
        let second = sigma_at(at, 0x4)?;
        let alpha = if second > 0.0 {
            ((first / second).ln() / 4f32.ln()).clamp(0.5, 1.0)
        } else {
            1.0
        };
        let n = at as f32 * (second / budget).powf(1.0 / alpha);
        (FIRST_PILOT_RAYS + at, Some(second), alpha, n)
    };
    Ok(crate::bounce::FirstBouncePilot {
        rays,
        denoised: settings.denoise,
        relative_noise: first,
        relative_noise_4x: second,
        decay_exponent: alpha,
        planned_rays,
        chosen_rays: (n.ceil() as u32).clamp(16, planned_rays.max(16)),
    })
}
