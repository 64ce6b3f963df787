//! `reference`: the one-bounce ground truth of PHYSICS.md. From receiver x, N cosine-weighted
//! directions (pdf cosθ/π) find the first surface y; E(x) ≈ (1/N)·Σ ρ(y)·E_direct(y), taken
//! where y is a front face or any face of a double-sided material, with E_direct from shadow
//! rays to every light. Plain Monte Carlo: every direction comes from a hash of (seed, receiver,
//! sample), so the error falls as 1/√N, as a ground truth's error bars assume.

use glam::{Vec2, Vec3};

use super::GatherParams;
use crate::bvh::SceneBvh;
use crate::direct::{area, irradiance_one_side};
use crate::sampling::{Stream, purpose};
use crate::scene::Scene;

/// Cosine-weighted direction around `n` for a unit-square point.
pub fn cosine_direction(n: Vec3, u: Vec2) -> Vec3 {
    let r = u.x.sqrt();
    let (s, c) = (std::f32::consts::TAU * u.y).sin_cos();
    let (t, b) = n.any_orthonormal_pair();
    (t * (r * c) + b * (r * s) + n * (1.0 - u.x).max(0.0).sqrt()).normalize()
}

/// One-bounce indirect irradiance at receiver (x, n), over all lights.
#[allow(clippy::too_many_arguments)]
pub fn irradiance_at(
    scene: &Scene,
    bvh: &SceneBvh,
    params: &GatherParams,
    item: u32,
    x: Vec3,
    n: Vec3,
    evaluated: &mut u64,
) -> Vec3 {
    let eps = scene.surface_epsilon();
    let stream = Stream::new(params.seed, purpose::REFERENCE_DIRECTION, 0, item);
    let mut e = Vec3::ZERO;
    for i in 0..params.samples {
        let dir = cosine_direction(n, Vec2::new(stream.get(i, 0), stream.get(i, 1)));
        let Some(hit) = bvh.closest(x, dir, f32::INFINITY) else {
            continue;
        };
        let inst = &scene.instances[hit.instance as usize];
        let s = inst.surface(&scene.materials, hit.triangle as usize, hit.barycentrics);
        let front = s.geometric_normal.dot(dir) < 0.0;
        let (ny, ngy) = match (front, s.double_sided) {
            (true, _) => (s.normal, s.geometric_normal),
            (false, true) => (-s.normal, -s.geometric_normal),
            (false, false) => continue,
        };
        let y = x + hit.t * dir + eps * ngy;
        let mut direct: Vec3 = scene
            .lights
            .iter()
            .map(|l| irradiance_one_side(l, bvh, y, ny, ngy))
            .sum();
        for (e, em) in scene.emitters.iter().enumerate() {
            // 2×2 stratified emitter samples per path: unbiased, and the paths average them.
            let key = crate::sampling::hash4(item, i, 0x0a5e, 0);
            let light = (scene.lights.len() + e) as u32;
            direct += area::irradiance_one_side(scene, bvh, em, light, key, params.seed, y, ny, ngy, Some(2));
        }
        e += s.albedo * direct;
    }
    *evaluated += params.samples as u64;
    e / params.samples.max(1) as f32
}
