//! `reference`: the one-bounce ground truth ([physics](crate::physics), "Ground truth for one
//! bounce"). From receiver x, N cosine-weighted
//! directions (pdf cosθ/π) find the first surface y; E(x) ≈ (1/N)·Σ ρ(y)·E_direct(y), taken
//! where y is a front face or any face of a double-sided material, with E_direct from shadow
//! rays to every light. Plain Monte Carlo: every direction comes from a hash of (seed, receiver,
//! sample), so the error falls as 1/√N, as a ground truth's error bars assume.

use glam::{Vec2, Vec3};

use super::GatherParams;
use crate::bvh::World;
use crate::direct::budget::Budget;
use crate::direct::{area, irradiance_one_side};
use crate::sampling::{Stream, cosine_direction, purpose};
use crate::settings::Bounces;
use crate::source::{Numbering, SourceId};
use crate::texels::Receiver;

/// The facing side of the surface a ray from `x` along `dir` hits first, lifted off it, with
/// its albedo; `None` for a miss or the back of a single-sided surface.
fn hit_receiver(world: World, x: Vec3, dir: Vec3, key: u32) -> Option<(Receiver, Vec3)> {
    let (scene, bvh) = (world.scene, world.bvh);
    let hit = bvh.closest(x, dir, f32::INFINITY)?;
    let inst = &scene.instances[hit.instance as usize];
    let s = inst.surface(&scene.materials, hit.triangle as usize, hit.barycentrics);
    let front = s.geometric_normal.dot(dir) < 0.0;
    let (ny, ngy) = match (front, s.double_sided) {
        (true, _) => (s.normal, s.geometric_normal),
        (false, true) => (-s.normal, -s.geometric_normal),
        (false, false) => return None,
    };
    let y = Receiver {
        position: x + hit.t * dir + scene.surface_epsilon() * ngy,
        normal: ny,
        geometric_normal: ngy,
        key,
        back: !front,
    };
    Some((y, s.albedo))
}

/// Direct irradiance at `y` from every light: per emissive surface the analytic unoccluded
/// irradiance less 2×2 stratified samples' estimate of what occluders remove (unbiased; the
/// paths average them), each emitter picked by the budget (`direct::budget`) by what it adds
/// through `throughput`; `lights` counts the evaluations per direct source (punctual
/// lights, then emitters).
fn direct_at(world: World, params: &GatherParams, lights: &mut Lights, y: &Receiver, throughput: Vec3) -> Vec3 {
    // What a term adds to the estimate is the throughput times its light: its bound is
    // held to the floor as ρ·U, so a dark surface skips more.
    let reflect = throughput.max_element().max(1e-6);
    let numbering = Numbering::of(world.scene);
    let punctual = world.scene.lights.len();
    let mut direct = Vec3::ZERO;
    for (l, light) in world.scene.lights.iter().enumerate() {
        direct += irradiance_one_side(light, world.bvh, y);
        lights.terms[l] += 1;
    }
    lights.vertices += 1;
    for (e, em) in world.scene.emitters.iter().enumerate() {
        let pick = lights.budget.pick_under(e, y, lights.floor / reflect);
        lights.bound_sum += (reflect * pick.bound()) as f64;
        let Some(weight) = pick.weight() else {
            continue;
        };
        lights.terms[punctual + e] += 1;
        let light = numbering.key(SourceId::Emitter(e));
        let stream = Stream::new(params.seed, purpose::AREA_DIRECT, light, y.key);
        direct += weight * area::irradiance_unbiased(world, em, y, stream, 2);
    }
    direct
}

/// What the reference reads at its path vertices: the emitters' budget, and per direct source
/// (punctual lights, then emitters) the terms it evaluated, counted so bake.json shows what a
/// source cost.
pub struct Lights<'a> {
    pub budget: &'a Budget,
    /// The noise floor the emitters are picked under at the vertices (the budget's unless a
    /// texel sets its own).
    pub floor: f32,
    pub terms: Vec<u64>,
    /// Vertices seen, and the sum over them of Σ_e U_e, the emitters' bounds there.
    pub vertices: u64,
    pub bound_sum: f64,
}

impl<'a> Lights<'a> {
    pub fn new(budget: &'a Budget, scene: &crate::scene::Scene) -> Self {
        Lights {
            budget,
            floor: budget.floor,
            vertices: 0,
            bound_sum: 0.0,
            terms: vec![0; scene.lights.len() + scene.emitters.len()],
        }
    }
}

/// Indirect irradiance at receiver `r`, over all lights: one bounce, or `params.bounces` (with
/// `auto`, until Russian roulette ends the path, at most `Bounces::AUTO_MAX`). Path i leaves
/// from `from[i mod M]`: the points of r's footprint (`Texels::footprint_positions`), or r.
pub fn irradiance_at(
    world: World,
    params: &GatherParams,
    lights: &mut Lights,
    (r, from): (&Receiver, &[Vec3]),
    evaluated: &mut u64,
) -> Vec3 {
    *evaluated += params.samples as u64;
    irradiance_sum(world, params, lights, (r, from), 0..params.samples) / params.samples.max(1) as f32
}

/// The sum of paths `paths` of `irradiance_at`'s estimate: path i is the same whatever range
/// holds it, so a pilot's paths and the rest's add up to one estimate.
pub fn irradiance_sum(
    world: World,
    params: &GatherParams,
    lights: &mut Lights,
    (r, from): (&Receiver, &[Vec3]),
    paths: std::ops::Range<u32>,
) -> Vec3 {
    let (n, item) = (r.normal, r.key);
    let depth = params.bounces.fixed().unwrap_or(Bounces::AUTO_MAX);
    let roulette = params.bounces.fixed().is_none();
    let stream = Stream::new(params.seed, purpose::REFERENCE_DIRECTION, 0, item);
    let mut e = Vec3::ZERO;
    for i in paths {
        let dir = cosine_direction(n, Vec2::new(stream.get(i, 0), stream.get(i, 1)));
        let key = crate::sampling::hash4(item, i, 0x0a5e, 0);
        let x = from.get(i as usize % from.len().max(1)).copied().unwrap_or(r.position);
        let Some((mut y, albedo)) = hit_receiver(world, x, dir, key) else {
            continue;
        };
        e += albedo * direct_at(world, params, lights, &y, albedo);
        // Later bounces: E_ind(y) = E[ρ(y')·(E_direct(y') + E_ind(y'))], one path per sample.
        let mut throughput = albedo;
        let path = Stream::new(params.seed, purpose::REFERENCE_PATH, item, i);
        for k in 2..=depth {
            if roulette {
                let survive = throughput.max_element().min(1.0);
                if survive <= 0.0 || path.get(k, 2) >= survive {
                    break;
                }
                throughput /= survive;
            }
            let d = cosine_direction(y.normal, Vec2::new(path.get(k, 0), path.get(k, 1)));
            let key = crate::sampling::hash4(item, i, 0x0a5e, k);
            let Some((next, albedo)) = hit_receiver(world, y.position, d, key) else {
                break;
            };
            throughput *= albedo;
            e += throughput * direct_at(world, params, lights, &next, throughput);
            y = next;
        }
    }
    e
}
