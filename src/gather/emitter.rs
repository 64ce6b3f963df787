//! Emissive surfaces' own texels. An emitter's virtual lights sit on the emitter, so their RSMs
//! hardly see the gap between a panel and the ceiling it nearly touches, and a lightmap lookup
//! at a ray's hit reads the ceiling texel's value at its centre, which at a few centimetres per
//! texel lies beside the panel, not over it. So these texels (about 1% of a scene's) take the
//! one-bounce reference instead ([physics](crate::physics), "Ground truth for one bounce"):
//! cosine-weighted rays, and at each hit the direct light from every source, emitters'
//! unoccluded part by Lambert's formula, so the millimetre gap costs no variance.

use glam::Vec3;
use rayon::prelude::*;

use super::{GatherParams, reference};
use crate::bvh::World;
use crate::direct::budget::Budget;
use crate::scene::Scene;
use crate::settings::{Bounces, Method, SampleRadius};
use crate::texels::Texels;

/// True for texel samples on an emissive material.
pub fn on_emitter(scene: &Scene, texels: &Texels, s: usize) -> bool {
    let texel = texels.sample_texel[s] as usize;
    let inst = &scene.instances[texels.instance[texel] as usize];
    let material = inst.triangle_material[texels.triangle[texel] as usize] as usize;
    scene.materials[material].emissive.max_element() > 0.0
}

/// Most paths per face of an emissive surface's own texels.
pub const EMITTER_TEXEL_PATHS: u32 = 512;

/// The pilot that measures a texel's share.
pub const EMITTER_TEXEL_PILOT: u32 = 32;

/// Paths for an emissive texel where the light it reflects is `share` of the radiance it
/// shows, s = ρE/π ÷ (L_e + ρE/π): the shown value's relative error is s·c/√N, so
/// N = 512·s² keeps it at what 512 paths give a texel that only reflects; and never fewer
/// than `EMITTER_TEXEL_FEWEST`, so that the irradiance the lightmap stores there, which the
/// denoiser leaves as traced, is no noisier than the medium preset's first bounce elsewhere.
pub fn paths_for_share(share: f32) -> u32 {
    let n = (EMITTER_TEXEL_PATHS as f32 * share * share).ceil() as u32;
    n.clamp(EMITTER_TEXEL_FEWEST, EMITTER_TEXEL_PATHS)
}

/// The fewest paths an emissive texel takes: the medium preset's first-bounce rays.
pub const EMITTER_TEXEL_FEWEST: u32 = 128;

/// What the emissive texels' pass traced: paths, and per direct source (punctual lights, then
/// emitters) the terms its direct light took at the paths' vertices.
#[derive(Clone, Debug, Default)]
pub struct Traced {
    pub paths: u64,
    pub terms: Vec<u64>,
}

/// The noise floor for the emitters at the vertices of a texel's `paths` paths. `light` is
/// (E, Ū): E what the texel shows, as received irradiance (E_received + π·L_e/ρ, from its
/// direct light and the pilot's bounce), and Ū the pilot's mean over its vertices of
/// Σ_e ρ·U_e (ρ the path's throughput there). A term is picked by ρ·U against τ_v, so the
/// roulette adds a variance of at most Σ_e ρ·U_e·τ_v per path, Ū·τ_v/N over the estimate;
/// held to the square of the texel's own noise floor, 0.1·target·E, that is
/// τ_v = N·(0.1·target·E)²/Ū. It is never below the scene's floor, nor above N·0.1·target·E,
/// where one picked term (at most τ_v/N of the estimate) would move the texel by more than
/// its own floor. A sunlit texel then skips the emitters' faint light at its vertices; a dark
/// one keeps the scene's floor.
pub fn vertex_floor(budget: &Budget, (light, bound): (f32, f32), paths: u32, target_error: f32) -> f32 {
    if budget.floor <= 0.0 {
        return 0.0;
    }
    let own = crate::quality::noise_floor(light, target_error);
    let n = paths as f32;
    (n * own * own / bound.max(f32::MIN_POSITIVE))
        .min(n * own)
        .max(budget.floor)
}

/// How one emissive texel sample is traced: its paths and the vertices' noise floor.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TexelPaths {
    /// The sample's index over the whole bake.
    pub sample: u32,
    pub paths: u32,
    /// τ_v (`vertex_floor`), in lux.
    pub vertex_floor: f32,
}

/// The noise floor the emitters at the paths' vertices are budgeted under: the scene's
/// (`quality::noise_floor` of the largest direct light), or 0 for every term.
pub fn scene_budget(scene: &Scene, settings: &crate::settings::BakeSettings, direct: &[Vec<Vec3>]) -> Budget {
    let largest = direct.iter().flatten().map(|e| e.max_element()).fold(0.0, f32::max);
    let floor = match settings.budgets_lights() {
        true => crate::quality::noise_floor(largest, settings.target_error),
        false => 0.0,
    };
    Budget::new(scene, floor, settings.seed)
}

/// Plans every emissive texel sample of `texels` (the whole bake's: a shared pass, so the
/// shards' cut knows the cost): a 32-path pilot measures the light it receives and the
/// emitters' bounds at its vertices, which give its paths (`paths_for_share`, from its
/// direct light `direct` and the pilot) and their vertex floor (`vertex_floor`).
pub fn plan_texels(
    world: World,
    texels: &Texels,
    (settings, budget): (&crate::settings::BakeSettings, &Budget),
    direct: &[Vec3],
) -> Vec<TexelPaths> {
    let (seed, target_error) = (settings.seed, settings.target_error);
    let scene = world.scene;
    let params = reference_params(seed);
    let samples: Vec<usize> = (0..texels.sample_count())
        .filter(|&s| on_emitter(scene, texels, s))
        .collect();
    samples
        .par_iter()
        .map(|&s| {
            let mut lights = reference::Lights::new(budget, scene);
            let pilot = texels.sum_faces(s, |r| {
                let (from, m) = texels.footprint_positions(s, r);
                reference::irradiance_sum(world, &params, &mut lights, (r, &from[..m]), 0..EMITTER_TEXEL_PILOT)
            });
            let e = direct[s] + pilot.0 / EMITTER_TEXEL_PILOT as f32;
            let t = texels.sample_texel[s] as usize;
            let reflected = crate::stats::luminance(texels.albedo[t] * e) / std::f32::consts::PI;
            let emitted = crate::stats::luminance(emission(scene, texels, s));
            let paths = paths_for_share(reflected / (emitted + reflected).max(f32::MIN_POSITIVE));
            let bound = (lights.bound_sum / lights.vertices.max(1) as f64) as f32;
            // The received light whose error shows as the texel's: E + π·L_e/ρ.
            let rho = crate::stats::luminance(texels.albedo[t]).max(1e-3);
            let shown = std::f32::consts::PI * (emitted + reflected) / rho;
            TexelPaths {
                sample: texels.sample_base + s as u32,
                paths,
                vertex_floor: vertex_floor(budget, (shown, bound), paths, target_error),
            }
        })
        .collect()
}

fn reference_params(seed: u64) -> GatherParams {
    GatherParams {
        bounces: Bounces::Fixed(1),
        method: Method::Reference,
        samples: EMITTER_TEXEL_PATHS,
        radius: SampleRadius::COVER,
        seed,
    }
}

/// Replaces the first-bounce irradiance of every planned emissive texel sample of `texels`
/// (`plan`, from `plan_texels`) with the one-bounce reference's over its paths, and its back
/// face's part in `back`; their `variance` (the denoiser's, from the replaced estimate)
/// becomes zero, so the filter leaves them as traced. The emitters at the vertices are picked
/// by `budget` under each sample's vertex floor.
pub fn emitter_texels(
    world: World,
    texels: &Texels,
    (seed, budget): (u64, &Budget),
    plan: &[TexelPaths],
    lit: (&mut [Vec3], &mut [Vec3], &mut [f32]),
) -> Traced {
    let (indirect, back, variance) = lit;
    let scene = world.scene;
    let params = reference_params(seed);
    let range = texels.sample_base..texels.sample_base + texels.sample_count() as u32;
    let ours: Vec<&TexelPaths> = plan.iter().filter(|p| range.contains(&p.sample)).collect();
    let e: Vec<((Vec3, Vec3), Vec<u64>)> = ours
        .par_iter()
        .map(|p| {
            let s = (p.sample - texels.sample_base) as usize;
            let mut lights = reference::Lights::new(budget, scene);
            lights.floor = p.vertex_floor;
            let (v, b) = texels.sum_faces(s, |r| {
                let (from, m) = texels.footprint_positions(s, r);
                reference::irradiance_sum(world, &params, &mut lights, (r, &from[..m]), 0..p.paths)
            });
            ((v / p.paths as f32, b / p.paths as f32), lights.terms)
        })
        .collect();
    let mut traced = Traced {
        paths: 0,
        terms: vec![0; scene.lights.len() + scene.emitters.len()],
    };
    for (p, ((v, b), terms)) in ours.iter().zip(e) {
        let s = (p.sample - texels.sample_base) as usize;
        indirect[s] = v;
        back[s] = b;
        variance[s] = 0.0;
        traced.paths += texels.faces[s].count_ones() as u64 * p.paths as u64;
        for (a, t) in traced.terms.iter_mut().zip(terms) {
            *a += t;
        }
    }
    traced
}

/// The radiance a texel sample's surface emits at its centre.
fn emission(scene: &Scene, texels: &Texels, s: usize) -> Vec3 {
    let texel = texels.sample_texel[s] as usize;
    let inst = &scene.instances[texels.instance[texel] as usize];
    let t = texels.triangle[texel] as usize;
    let material = &scene.materials[inst.triangle_material[t] as usize];
    let [a, b, c] = inst.triangle_positions(t);
    material.emission_at(inst, t, barycentrics(texels.position[s], a, b, c))
}

/// Barycentrics of `p` projected onto triangle (a, b, c), clamped into it.
fn barycentrics(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (e1, e2, d) = (b - a, c - a, p - a);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (p1, p2) = (d.dot(e1), d.dot(e2));
    let det = (d11 * d22 - d12 * d12).max(f32::MIN_POSITIVE);
    let v = ((d22 * p1 - d12 * p2) / det).clamp(0.0, 1.0);
    let w = ((d11 * p2 - d12 * p1) / det).clamp(0.0, 1.0 - v);
    Vec3::new(1.0 - v - w, v, w)
}
