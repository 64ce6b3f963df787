//! Direct irradiance from emissive surfaces (CPU only): E(x) = ∫_A L_e(y)·cosθ_x·cosθ_y·V(x, y)/r² dA.
//! The unoccluded part comes from Lambert's formula (`polygon`) where the emission is uniform;
//! k×k stratified area samples and BVH shadow rays, seeded by (light, receiver), estimate the
//! visible fraction, or the whole integral for textured emitters.
//! k grows with the emitter's solid angle Ω ≈ A/d² seen from the receiver:
//! k = clamp(⌈4·√(Ω/0.05)⌉, 4, 32), so a distant panel gets 16 samples and one filling the
//! hemisphere 1024.
//! Before the grid, `view` asks the BVH whether any triangle comes near the tetrahedra from the
//! receiver to a flat emitter's triangles. Where none does, no ray can be occluded: the grid
//! traces none, and where the whole emitter also faces the receiver it is skipped for E_u, the
//! value it would give. Either way the result is the same as with every ray traced.

use glam::{Vec2, Vec3};

use crate::bvh::{Tetrahedron, World};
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
fn sample(world: World, em: &Emitter, u: Vec2, r: &Receiver, trace: bool) -> (Vec3, f32, bool) {
    let (scene, bvh) = (world.scene, world.bvh);
    let eps = scene.surface_epsilon();
    let (x, n, ng) = (r.position, r.normal, r.geometric_normal);
    let inst = &scene.instances[em.instance as usize];
    let p = em.locate(inst, u);
    let d = p.position - x;
    let r2 = d.length_squared();
    // Below either horizon L·g is zero whatever L is, so the texture is not read.
    if r2 <= 0.0 {
        return (Vec3::ZERO, 0.0, false);
    }
    let r = r2.sqrt();
    let w = d / r;
    if ng.dot(w) <= 0.0 {
        return (Vec3::ZERO, 0.0, false);
    }
    let cos_x = n.dot(w);
    let cos_e = -p.normal.dot(w);
    let cos_e = if em.two_sided { cos_e.abs() } else { cos_e };
    if cos_x <= 0.0 || cos_e <= 0.0 {
        return (Vec3::ZERO, 0.0, false);
    }
    let visible = !trace || !bvh.occluded(x, w, r - 2.0 * eps);
    (p.radiance(em, inst, &scene.materials), cos_x * cos_e / r2, visible)
}

/// One emitter sample's contribution L·cosθ_x·cosθ_y/r² (with visibility) at receiver `r`.
#[inline]
fn contribution(world: World, em: &Emitter, u: Vec2, r: &Receiver) -> Vec3 {
    let (radiance, g, visible) = sample(world, em, u, r, true);
    if visible { radiance * g } else { Vec3::ZERO }
}

/// E_u, the irradiance at x (normal n) from `em` without occluders, by Lambert's formula over
/// its triangles (each clipped to r's hemisphere; a one-sided emitter's only where r lies in
/// front of it): π·L·F, F = `form_factor`. `None` unless `Emitter::is_analytic`.
pub fn unshadowed(scene: &Scene, em: &Emitter, x: Vec3, n: Vec3) -> Option<Vec3> {
    let f = form_factor(scene, em, x, n)?;
    Some(scene.materials[em.material as usize].emissive * (std::f32::consts::PI * f))
}

/// F, the form factor from x (normal n) to the emitting side(s) of `em` it faces: the share of
/// x's cosine-weighted hemisphere the emitter covers. `None` unless `Emitter::is_analytic`.
pub fn form_factor(scene: &Scene, em: &Emitter, x: Vec3, n: Vec3) -> Option<f32> {
    if !em.is_analytic(scene) {
        return None;
    }
    let inst = &scene.instances[em.instance as usize];
    let mut f = 0.0;
    for &t in &em.triangles {
        let [a, b, c] = inst.triangle_positions(t as usize);
        if !em.two_sided && (b - a).cross(c - a).dot(x - a) <= 0.0 {
            continue;
        }
        f += super::polygon::form_factor(&[a - x, b - x, c - x], n);
    }
    Some(f)
}

/// Flat emitters of at most this many triangles are checked for occluders (`unoccluded`).
const VIEW_TRIANGLES: usize = 8;

/// What the shadow rays from a receiver to an emitter can meet.
#[derive(Clone, Copy, PartialEq, Debug)]
enum View {
    /// Occluders may stand in between: every sample traces its ray.
    Traced,
    /// No ray can be occluded (`unoccluded`): a sample is visible where g > 0.
    Unoccluded,
    /// Unoccluded, and g > 0 all over the emitter (`in_front`): every sample is visible, so
    /// Σ V·g = Σ g in each half of the grid and the ratio estimator is E_u exactly.
    Full,
}

/// The view from `r` of `em` for a k×k grid: below 4×4 samples the occluder test costs more
/// than the rays it saves.
fn view(world: World, em: &Emitter, r: &Receiver, k: u32) -> View {
    if k < 4 || !unoccluded(world, em, r) {
        View::Traced
    } else if in_front(world, em, r) {
        View::Full
    } else {
        View::Unoccluded
    }
}

/// True when every corner of `em` lies in front of both of r's normals and r in front of a
/// one-sided emitter, each by at least 10⁻³ of the distance: the cosines are linear over a
/// triangle, so then g > 0 at every point of the emitter.
fn in_front(world: World, em: &Emitter, r: &Receiver) -> bool {
    let inst = &world.scene.instances[em.instance as usize];
    em.triangles.iter().all(|&t| {
        let normal = inst.geometric_normal(t as usize);
        inst.triangle_positions(t as usize).iter().all(|&v| {
            let d = v - r.position;
            let min = 1e-3 * d.length();
            let facing = if em.two_sided {
                normal.dot(d).abs()
            } else {
                -normal.dot(d)
            };
            r.geometric_normal.dot(d) > min && r.normal.dot(d) > min && facing > min
        })
    })
}

/// True when no shadow ray from receiver `r` to flat emitter `em` can be occluded: no triangle
/// but the emitter's own comes within a quarter of the texel lift of any tetrahedron from r to
/// the part of an emitter triangle in front of r's surface. Every traced ray (one with
/// g > 0 leaves the front of r's surface) lies in one of them, so where this holds the grid
/// needs no rays and gives the same sums as with them.
fn unoccluded(world: World, em: &Emitter, r: &Receiver) -> bool {
    let scene = world.scene;
    if em.triangles.len() > VIEW_TRIANGLES || !em.is_flat(scene) {
        return false;
    }
    let inst = &scene.instances[em.instance as usize];
    let (x, ng) = (r.position, r.geometric_normal);
    let mut tets = Vec::with_capacity(2 * em.triangles.len());
    for &t in &em.triangles {
        let part = clip_to_front(inst.triangle_positions(t as usize), x, ng);
        for i in 2..part.len() {
            match Tetrahedron::new([x, part[0], part[i - 1], part[i]]) {
                Some(tet) => tets.push(tet),
                // r lies in the emitter's plane: leave it to the rays.
                None => return false,
            }
        }
    }
    let own = |instance: u32, triangle: u32| instance == em.instance && em.triangles.contains(&triangle);
    !world.bvh.any_in(&tets, 0.25 * scene.surface_epsilon(), own)
}

/// The part of triangle `t` where n·(p − x) ≥ 0, as a convex polygon of up to four corners.
fn clip_to_front(t: [Vec3; 3], x: Vec3, n: Vec3) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (t[i], t[(i + 1) % 3]);
        let (da, db) = (n.dot(a - x), n.dot(b - x));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            out.push(a + (b - a) * (da / (da - db)));
        }
    }
    out
}

/// The k×k jittered samples at a receiver, row by row: `each(parity, L, g, visible)` with
/// the cell's parity (i + j) mod 2. Cell c is seen from `from[c mod M]`: the receiver, or the
/// points of its footprint (`Texels::footprint_receivers`), so the samples average it.
/// Rays are traced only under `View::Traced`.
fn grid(
    world: World,
    em: &Emitter,
    from: &[Receiver],
    stream: Stream,
    (k, view): (u32, View),
    mut each: impl FnMut(usize, Vec3, f32, bool),
) {
    let trace = view == View::Traced;
    for j in 0..k {
        for i in 0..k {
            let c = j * k + i;
            let u = Vec2::new(
                (i as f32 + stream.get(c, 0)) / k as f32,
                (j as f32 + stream.get(c, 1)) / k as f32,
            );
            let (radiance, g, visible) = sample(world, em, u, &from[c as usize % from.len()], trace);
            each(((i + j) % 2) as usize, radiance, g, visible);
        }
    }
}

/// The k×k jittered samples seen from `from` (`grid`): (Σ L·g over visible samples, Σ L·g
/// over all, Σ g over visible, Σ g over all), each times the area per sample.
fn sums(
    world: World,
    em: &Emitter,
    from: &[Receiver],
    stream: Stream,
    (k, view): (u32, View),
) -> (Vec3, Vec3, f32, f32) {
    let (mut lit, mut all, mut g_lit, mut g_all) = (Vec3::ZERO, Vec3::ZERO, 0.0, 0.0);
    grid(world, em, from, stream, (k, view), |_, radiance, g, visible| {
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
/// The samples are seen from `footprint` (the points of r's footprint, or r alone), so the
/// visible fraction is the footprint's; E_u is r's.
pub fn irradiance_one_side(
    world: World,
    em: &Emitter,
    r: &Receiver,
    footprint: &[Receiver],
    stream: Stream,
    grid: Option<u32>,
) -> Vec3 {
    let k = grid.unwrap_or_else(|| grid_size(em.area, (em.centroid - r.position).length_squared()));
    let view = view(world, em, r, k);
    let eu = unshadowed(world.scene, em, r.position, r.normal);
    if let (View::Full, Some(eu)) = (view, eu) {
        return eu;
    }
    let (lit, _, g_lit, g_all) = sums(world, em, footprint, stream, (k, view));
    match eu {
        Some(eu) if g_all > 0.0 => eu * (g_lit / g_all),
        _ => lit,
    }
}

/// `irradiance_one_side` as two estimates from the two halves of its k×k grid (cells with i + j
/// even and odd), for the denoiser's variance at the cost of one: each half is the same
/// estimator with half the samples, and their mean stands for the whole.
pub fn irradiance_halves(
    world: World,
    em: &Emitter,
    r: &Receiver,
    footprint: &[Receiver],
    stream: Stream,
) -> (Vec3, Vec3) {
    let k = grid_size(em.area, (em.centroid - r.position).length_squared());
    halves(world, em, (r, footprint), stream, (k, view(world, em, r, k)))
}

/// `irradiance_halves` with a k×k grid under `view`, its samples seen from `footprint`.
fn halves(
    world: World,
    em: &Emitter,
    (r, footprint): (&Receiver, &[Receiver]),
    stream: Stream,
    (k, view): (u32, View),
) -> (Vec3, Vec3) {
    let eu = unshadowed(world.scene, em, r.position, r.normal);
    if let (View::Full, Some(eu)) = (view, eu) {
        return (eu, eu);
    }
    // (Σ L·g visible, Σ g visible, Σ g, samples) per half.
    let mut half = [(Vec3::ZERO, 0.0f32, 0.0f32, 0u32); 2];
    grid(
        world,
        em,
        footprint,
        stream,
        (k, view),
        |parity, radiance, g, visible| {
            let h = &mut half[parity];
            h.2 += g;
            h.3 += 1;
            if visible {
                h.0 += radiance * g;
                h.1 += g;
            }
        },
    );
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
    let view = view(world, em, r, k);
    let eu = unshadowed(world.scene, em, r.position, r.normal);
    // Unoccluded, Σ (1 − V)·L·g is zero.
    if let (View::Unoccluded | View::Full, Some(eu)) = (view, eu) {
        return eu;
    }
    let (lit, all, _, _) = sums(world, em, std::slice::from_ref(r), stream, (k, view));
    match eu {
        Some(eu) => eu - (all - lit),
        None => lit,
    }
}

/// True when any of four stratified emitter points reaches receiver `r`: a cheap "is this face
/// lit by the emitter at all" test.
pub fn reaches(world: World, em: &Emitter, r: &Receiver) -> bool {
    if em.below(r.position, r.geometric_normal) {
        return false;
    }
    [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
        .iter()
        .any(|&(a, b)| contribution(world, em, Vec2::new(a, b), r) != Vec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::SceneBvh;
    use crate::sampling::purpose;

    /// Where the occluder test says nothing stands between a receiver and the default scene's
    /// panel, every shadow ray of a 12×12 grid agrees (so the grid's sums are the same with
    /// and without rays); and it says so for most lit receivers (36 on every triangle), but
    /// for none that a ray finds shadowed. Where it sees all of the panel, the traced grid gives
    /// E_u exactly, which is what the bake then takes without the grid.
    #[test]
    fn no_shadow_ray_contradicts_the_occluder_test() {
        let scene = crate::scene::load_slice(
            std::path::Path::new(crate::DEFAULT_SCENE_NAME),
            crate::DEFAULT_SCENE,
            None,
        )
        .unwrap();
        let bvh = SceneBvh::build(&scene);
        let world = World {
            scene: &scene,
            bvh: &bvh,
        };
        let eps = scene.surface_epsilon();
        let (mut clear, mut shadowed, mut lit, mut full) = (0, 0, 0, 0);
        for em in &scene.emitters {
            for inst in &scene.instances {
                for t in 0..inst.triangles.len() {
                    for k in 0..64 {
                        let (a, b) = (k % 8, k / 8);
                        if a + b > 7 {
                            continue;
                        }
                        let (u, v) = ((a as f32 + 0.5) / 8.0, (b as f32 + 0.5) / 8.0);
                        let s = inst.surface(&scene.materials, t, Vec3::new(1.0 - u - v, u, v));
                        let r = Receiver {
                            position: s.position + eps * s.geometric_normal,
                            normal: s.geometric_normal,
                            geometric_normal: s.geometric_normal,
                            key: 0,
                            back: false,
                        };
                        let unoccluded = unoccluded(world, em, &r);
                        if unoccluded && in_front(world, em, &r) {
                            // The traced grid's halves are E_u, bit for bit.
                            let k = grid_size(em.area, (em.centroid - r.position).length_squared());
                            let stream = Stream::new(1, purpose::AREA_DIRECT, 0, t as u32);
                            let at = (&r, std::slice::from_ref(&r));
                            let traced = halves(world, em, at, stream, (k, View::Traced));
                            assert_eq!(traced, halves(world, em, at, stream, (k, View::Full)));
                            full += 1;
                        }
                        let (mut any_lit, mut any_shadowed) = (false, false);
                        for c in 0..144 {
                            let u = Vec2::new((c % 12) as f32 + 0.5, (c / 12) as f32 + 0.5) / 12.0;
                            let traced = sample(world, em, u, &r, true);
                            any_lit |= traced.1 > 0.0;
                            any_shadowed |= traced.1 > 0.0 && !traced.2;
                            if unoccluded {
                                assert_eq!(
                                    traced.2,
                                    sample(world, em, u, &r, false).2,
                                    "{} at {}",
                                    inst.node_name,
                                    r.position
                                );
                            }
                        }
                        lit += usize::from(any_lit);
                        shadowed += usize::from(any_shadowed);
                        clear += usize::from(unoccluded && any_lit);
                    }
                }
            }
        }
        assert!(shadowed > 100, "{shadowed} of {lit} lit receivers are partly shadowed");
        assert!(
            clear * 10 > (lit - shadowed) * 9,
            "{clear} of {} unshadowed receivers found clear",
            lit - shadowed
        );
        assert!(full * 2 > clear, "{full} of {clear} see all of the panel");
    }
}
