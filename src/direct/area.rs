//! Direct irradiance from emissive surfaces (CPU only): E(x) = ∫_A L_e(y)·cosθ_x·cosθ_y·V(x, y)/r² dA,
//! estimated with k×k stratified area samples and BVH shadow rays, seeded by (light, receiver).
//! k grows with the emitter's solid angle Ω ≈ A/d² seen from the receiver:
//! k = clamp(⌈4·√(Ω/0.05)⌉, 4, 32), so a distant panel gets 16 samples and one filling the
//! hemisphere 1024.

use glam::{Vec2, Vec3};

use crate::bvh::World;
use crate::sampling::Stream;
use crate::scene::emitter::Emitter;
use crate::texels::Receiver;

/// Samples per side of the stratified grid for an emitter of `area` at distance² `d2`.
pub fn grid_size(area: f32, d2: f32) -> u32 {
    let omega = (area / d2.max(1e-30)).min(std::f32::consts::TAU);
    ((4.0 * (omega / 0.05).sqrt()).ceil() as u32).clamp(4, 32)
}

/// One emitter sample's contribution L·cosθ_x·cosθ_y/r² (with visibility) at receiver `r`.
#[inline]
fn contribution(world: World, em: &Emitter, u: Vec2, r: &Receiver) -> Vec3 {
    let (scene, bvh) = (world.scene, world.bvh);
    let eps = scene.surface_epsilon();
    let (x, n, ng) = (r.position, r.normal, r.geometric_normal);
    let inst = &scene.instances[em.instance as usize];
    let p = em.point(inst, &scene.materials, u);
    let d = p.position - x;
    let r2 = d.length_squared();
    if r2 <= 0.0 {
        return Vec3::ZERO;
    }
    let r = r2.sqrt();
    let w = d / r;
    if ng.dot(w) <= 0.0 {
        return Vec3::ZERO;
    }
    let cos_x = n.dot(w);
    let cos_e = -p.normal.dot(w);
    let cos_e = if em.two_sided { cos_e.abs() } else { cos_e };
    if cos_x <= 0.0 || cos_e <= 0.0 || bvh.occluded(x, w, r - 2.0 * eps) {
        return Vec3::ZERO;
    }
    p.radiance * (cos_x * cos_e / r2)
}

/// Direct irradiance on the face of receiver `r` from emissive surface `em`, with a k×k grid
/// (`grid`, or `grid_size`) jittered by `stream`.
pub fn irradiance_one_side(world: World, em: &Emitter, r: &Receiver, stream: Stream, grid: Option<u32>) -> Vec3 {
    let k = grid.unwrap_or_else(|| grid_size(em.area, (em.centroid - r.position).length_squared()));
    let mut sum = Vec3::ZERO;
    for j in 0..k {
        for i in 0..k {
            let c = j * k + i;
            let u = Vec2::new(
                (i as f32 + stream.get(c, 0)) / k as f32,
                (j as f32 + stream.get(c, 1)) / k as f32,
            );
            sum += contribution(world, em, u, r);
        }
    }
    sum * (em.area / (k * k) as f32)
}

/// True when any of four stratified emitter points reaches receiver `r`: a cheap "is this face
/// lit by the emitter at all" test.
pub fn reaches(world: World, em: &Emitter, r: &Receiver) -> bool {
    [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
        .iter()
        .any(|&(a, b)| contribution(world, em, Vec2::new(a, b), r) != Vec3::ZERO)
}
