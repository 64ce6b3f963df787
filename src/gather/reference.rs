//! `reference`: the one-bounce ground truth ([physics](crate::physics), "Ground truth for one
//! bounce"). From receiver x, N cosine-weighted
//! directions (pdf cosθ/π) find the first surface y; E(x) ≈ (1/N)·Σ ρ(y)·E_direct(y), taken
//! where y is a front face or any face of a double-sided material, with E_direct from shadow
//! rays to every light. Plain Monte Carlo: every direction comes from a hash of (seed, receiver,
//! sample), so the error falls as 1/√N, as a ground truth's error bars assume.

use glam::{Vec2, Vec3};

use super::GatherParams;
use crate::bvh::World;
use crate::direct::{area, irradiance_one_side};
use crate::sampling::{Stream, cosine_direction, purpose};
use crate::source::{Numbering, SourceId};
use crate::texels::Receiver;

/// One-bounce indirect irradiance at receiver `r`, over all lights.
pub fn irradiance_at(world: World, params: &GatherParams, r: &Receiver, evaluated: &mut u64) -> Vec3 {
    let (scene, bvh) = (world.scene, world.bvh);
    let numbering = Numbering::of(scene);
    let (x, n, item) = (r.position, r.normal, r.key);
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
        let y = Receiver {
            position: x + hit.t * dir + eps * ngy,
            normal: ny,
            geometric_normal: ngy,
            key: crate::sampling::hash4(item, i, 0x0a5e, 0),
        };
        let mut direct: Vec3 = scene.lights.iter().map(|l| irradiance_one_side(l, bvh, &y)).sum();
        for (e, em) in scene.emitters.iter().enumerate() {
            // 2×2 stratified emitter samples per path: unbiased, and the paths average them.
            let light = numbering.key(SourceId::Emitter(e));
            let stream = Stream::new(params.seed, purpose::AREA_DIRECT, light, y.key);
            direct += area::irradiance_one_side(world, em, &y, stream, Some(2));
        }
        e += s.albedo * direct;
    }
    *evaluated += params.samples as u64;
    e / params.samples.max(1) as f32
}
