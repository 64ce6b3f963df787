//! One bounce read from the lightmap: E(x) ≈ (1/N)·Σ ρ(y_i)·E_direct(y_i) over N
//! cosine-weighted rays (pdf cosθ/π) from x that reach a front face y_i (or either face of a
//! double-sided material), with E_direct(y_i) looked up in the baked direct light of y_i's own
//! lightmap texel ([physics](crate::physics), "More bounces", k = 0), instead of shadow rays as in
//! `reference`.
//!
//! It gives emissive surfaces their own texels' bounce. An emitter's virtual lights sit on
//! the emitter, so their RSMs hardly see the gap between a panel and the ceiling it nearly
//! touches, and the path tracer's emitter samples there are heavy-tailed (a ceiling point a
//! millimetre from the panel); the baked direct light of the ceiling, integrated with up to
//! 32 × 32 area samples per texel, is neither.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::bounce::lookup::TexelIrradiance;
use crate::bvh::World;
use crate::sampling::{Stream, cosine_direction, purpose};
use crate::scene::Scene;
use crate::texels::Texels;
use crate::texels::lookup::LightmapLookup;
use crate::unwrap::Atlas;

/// True for texel samples on an emissive material.
pub fn on_emitter(scene: &Scene, texels: &Texels, s: usize) -> bool {
    let texel = texels.sample_texel[s] as usize;
    let inst = &scene.instances[texels.instance[texel] as usize];
    let material = inst.triangle_material[texels.triangle[texel] as usize] as usize;
    scene.materials[material].emissive.max_element() > 0.0
}

/// The one-bounce irradiance of each sample in `samples` from the baked irradiance `lit` of the
/// surfaces its rays hit, with `paths` rays per receiving face: both faces together, and the
/// back face's part.
pub fn bounce(world: World, lit: TexelIrradiance, samples: &[usize], paths: u32, seed: u64) -> Vec<(Vec3, Vec3)> {
    let (scene, bvh, atlas, texels) = (world.scene, world.bvh, lit.atlas, lit.texels);
    let map = LightmapLookup::new(texels);
    samples
        .par_iter()
        .map(|&s| {
            texels.sum_faces(s, |r| {
                let (x, n) = (r.position, r.normal);
                let stream = Stream::new(seed, purpose::LIGHTMAP_BOUNCE, 0, r.key);
                let mut sum = Vec3::ZERO;
                for i in 0..paths {
                    let dir = cosine_direction(n, Vec2::new(stream.get(i, 0), stream.get(i, 1)));
                    let Some(hit) = bvh.closest(x, dir, f32::INFINITY) else {
                        continue;
                    };
                    let inst = &scene.instances[hit.instance as usize];
                    let t = hit.triangle as usize;
                    let s = inst.surface(&scene.materials, t, hit.barycentrics);
                    if s.geometric_normal.dot(dir) >= 0.0 && !s.double_sided {
                        continue;
                    }
                    let ia = &atlas.instances[hit.instance as usize];
                    if let Some(texel) = map.at(ia.page, ia.uv_at(t, hit.barycentrics)) {
                        sum += s.albedo * lit.irradiance[texel];
                    }
                }
                sum / paths.max(1) as f32
            })
        })
        .collect()
}

/// Rays per face of an emissive surface's own texels.
pub const EMITTER_TEXEL_PATHS: u32 = 512;

/// Replaces the indirect irradiance of every texel sample on an emissive surface with its
/// bounce from the baked direct light (`direct`, per sample), and its back face's part in
/// `back`. Returns the rays traced.
pub fn emitter_texels(
    world: World,
    atlas: &Atlas,
    texels: &Texels,
    direct: &[Vec3],
    seed: u64,
    indirect: &mut [Vec3],
    back: &mut [Vec3],
) -> u64 {
    let samples: Vec<usize> = (0..texels.sample_count())
        .filter(|&s| on_emitter(world.scene, texels, s))
        .collect();
    if samples.is_empty() {
        return 0;
    }
    let irradiance = texels.resolve(direct);
    let lit = TexelIrradiance {
        atlas,
        texels,
        irradiance: &irradiance,
        back: None,
    };
    let e = bounce(world, lit, &samples, EMITTER_TEXEL_PATHS, seed);
    for (&s, (v, b)) in samples.iter().zip(e) {
        indirect[s] = v;
        back[s] = b;
    }
    samples.len() as u64 * EMITTER_TEXEL_PATHS as u64
}
