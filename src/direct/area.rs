//! Direct irradiance from emissive surfaces (CPU only): E(x) = ∫_A L_e(y)·cosθ_x·cosθ_y·V(x, y)/r² dA.
//! The unoccluded part comes from Lambert's formula (`polygon`) where the emission is uniform;
//! k×k stratified area samples and BVH shadow rays, seeded by (light, receiver), estimate the
//! visible fraction, or the whole integral for textured emitters.
//! k grows with the emitter's solid angle Ω ≈ A/d² seen from the receiver:
//! k = clamp(⌈4·√(Ω/0.05)⌉, 4, 32), so a distant panel gets 16 samples and one filling the
//! hemisphere 1024.

use glam::{Vec2, Vec3};

use crate::bvh::World;
use crate::sampling::Stream;
use crate::scene::Scene;
use crate::scene::emitter::Emitter;
use crate::texels::Receiver;

/// Samples per side of the stratified grid for an emitter of `area` at distance² `d2`.
pub fn grid_size(area: f32, d2: f32) -> u32 {
    let omega = (area / d2.max(1e-30)).min(std::f32::consts::TAU);
    ((4.0 * (omega / 0.05).sqrt()).ceil() as u32).clamp(4, 32)
}

/// One emitter sample at receiver `r`: its radiance L, its geometric term cosθ_x·cosθ_y/r²
/// (zero below either horizon) and whether it is visible.
#[inline]
fn sample(world: World, em: &Emitter, u: Vec2, r: &Receiver) -> (Vec3, f32, bool) {
    let (scene, bvh) = (world.scene, world.bvh);
    let eps = scene.surface_epsilon();
    let (x, n, ng) = (r.position, r.normal, r.geometric_normal);
    let inst = &scene.instances[em.instance as usize];
    let p = em.point(inst, &scene.materials, u);
    let d = p.position - x;
    let r2 = d.length_squared();
    if r2 <= 0.0 {
        return (p.radiance, 0.0, false);
    }
    let r = r2.sqrt();
    let w = d / r;
    if ng.dot(w) <= 0.0 {
        return (p.radiance, 0.0, false);
    }
    let cos_x = n.dot(w);
    let cos_e = -p.normal.dot(w);
    let cos_e = if em.two_sided { cos_e.abs() } else { cos_e };
    if cos_x <= 0.0 || cos_e <= 0.0 {
        return (p.radiance, 0.0, false);
    }
    let visible = !bvh.occluded(x, w, r - 2.0 * eps);
    (p.radiance, cos_x * cos_e / r2, visible)
}

/// One emitter sample's contribution L·cosθ_x·cosθ_y/r² (with visibility) at receiver `r`.
#[inline]
fn contribution(world: World, em: &Emitter, u: Vec2, r: &Receiver) -> Vec3 {
    let (radiance, g, visible) = sample(world, em, u, r);
    if visible { radiance * g } else { Vec3::ZERO }
}

/// E_u, the irradiance at x (normal n) from `em` without occluders, by Lambert's formula over
/// its triangles (each clipped to r's hemisphere; a one-sided emitter's only where r lies in
/// front of it): π·L·Σ F. `None` unless `Emitter::is_analytic`.
pub fn unshadowed(scene: &Scene, em: &Emitter, x: Vec3, n: Vec3) -> Option<Vec3> {
    if !em.is_analytic(scene) {
        return None;
    }
    let material = &scene.materials[em.material as usize];
    let inst = &scene.instances[em.instance as usize];
    let mut f = 0.0;
    for &t in &em.triangles {
        let [a, b, c] = inst.triangle_positions(t as usize);
        if !em.two_sided && (b - a).cross(c - a).dot(x - a) <= 0.0 {
            continue;
        }
        f += super::polygon::form_factor(&[a - x, b - x, c - x], n);
    }
    Some(material.emissive * (std::f32::consts::PI * f))
}

/// The k×k jittered samples at receiver `r`, row by row: `each(parity, L, g, visible)` with
/// the cell's parity (i + j) mod 2.
fn grid(
    world: World,
    em: &Emitter,
    r: &Receiver,
    stream: Stream,
    k: u32,
    mut each: impl FnMut(usize, Vec3, f32, bool),
) {
    for j in 0..k {
        for i in 0..k {
            let c = j * k + i;
            let u = Vec2::new(
                (i as f32 + stream.get(c, 0)) / k as f32,
                (j as f32 + stream.get(c, 1)) / k as f32,
            );
            let (radiance, g, visible) = sample(world, em, u, r);
            each(((i + j) % 2) as usize, radiance, g, visible);
        }
    }
}

/// The k×k jittered samples at receiver `r`: (Σ L·g over visible samples, Σ L·g over all,
/// Σ g over visible, Σ g over all), each times the area per sample.
fn sums(world: World, em: &Emitter, r: &Receiver, stream: Stream, k: u32) -> (Vec3, Vec3, f32, f32) {
    let (mut lit, mut all, mut g_lit, mut g_all) = (Vec3::ZERO, Vec3::ZERO, 0.0, 0.0);
    grid(world, em, r, stream, k, |_, radiance, g, visible| {
        all += radiance * g;
        g_all += g;
        if visible {
            lit += radiance * g;
            g_lit += g;
        }
    });
    let a = em.area / (k * k) as f32;
    (lit * a, all * a, g_lit * a, g_all * a)
}

/// Direct irradiance on the face of receiver `r` from emissive surface `em`, with a k×k grid
/// (`grid`, or `grid_size`) jittered by `stream`. Where `unshadowed` gives E_u, the samples
/// only estimate the visible fraction: E = E_u·Σ V·g / Σ g (the ratio estimator of Heitz et
/// al. 2018), exact where every sample is visible or every one shadowed, so a receiver a
/// millimetre from a panel gets E_u instead of a few heavy-tailed 1/r² samples; consistent,
/// with a bias of order 1/k² in penumbrae. Otherwise plain area sampling, Σ V·L·g·A/k².
pub fn irradiance_one_side(world: World, em: &Emitter, r: &Receiver, stream: Stream, grid: Option<u32>) -> Vec3 {
    let k = grid.unwrap_or_else(|| grid_size(em.area, (em.centroid - r.position).length_squared()));
    let (lit, _, g_lit, g_all) = sums(world, em, r, stream, k);
    match unshadowed(world.scene, em, r.position, r.normal) {
        Some(eu) if g_all > 0.0 => eu * (g_lit / g_all),
        _ => lit,
    }
}

/// `irradiance_one_side` as two estimates from the two halves of its k×k grid (cells with i + j
/// even and odd), for the denoiser's variance at the cost of one: each half is the same
/// estimator with half the samples, and their mean stands for the whole.
pub fn irradiance_halves(world: World, em: &Emitter, r: &Receiver, stream: Stream) -> (Vec3, Vec3) {
    let k = grid_size(em.area, (em.centroid - r.position).length_squared());
    // (Σ L·g visible, Σ g visible, Σ g, samples) per half.
    let mut half = [(Vec3::ZERO, 0.0f32, 0.0f32, 0u32); 2];
    grid(world, em, r, stream, k, |parity, radiance, g, visible| {
        let h = &mut half[parity];
        h.2 += g;
        h.3 += 1;
        if visible {
            h.0 += radiance * g;
            h.1 += g;
        }
    });
    let eu = unshadowed(world.scene, em, r.position, r.normal);
    let estimate = |(lit, g_lit, g_all, n): (Vec3, f32, f32, u32)| match eu {
        Some(eu) if g_all > 0.0 => eu * (g_lit / g_all),
        _ => lit * (em.area / n.max(1) as f32),
    };
    (estimate(half[0]), estimate(half[1]))
}

/// An unbiased estimate of what `irradiance_one_side` estimates, for the reference path
/// tracer: E_u less the samples' estimate of the light occluders take away,
/// E = E_u − Σ (1 − V)·L·g·A/k² (a control variate with the analytic E_u), exact where nothing
/// is occluded; plain area sampling where there is no E_u.
pub fn irradiance_unbiased(world: World, em: &Emitter, r: &Receiver, stream: Stream, k: u32) -> Vec3 {
    let (lit, all, _, _) = sums(world, em, r, stream, k);
    match unshadowed(world.scene, em, r.position, r.normal) {
        Some(eu) => eu - (all - lit),
        None => lit,
    }
}

/// True when any of four stratified emitter points reaches receiver `r`: a cheap "is this face
/// lit by the emitter at all" test.
pub fn reaches(world: World, em: &Emitter, r: &Receiver) -> bool {
    [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
        .iter()
        .any(|&(a, b)| contribution(world, em, Vec2::new(a, b), r) != Vec3::ZERO)
}
