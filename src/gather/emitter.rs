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

/// Paths per face of an emissive surface's own texels.
pub const EMITTER_TEXEL_PATHS: u32 = 512;

/// Replaces the first-bounce irradiance of every texel sample on an emissive surface with the
/// one-bounce reference's, and its back face's part in `back`; their `variance` (the
/// denoiser's, from the replaced estimate) becomes zero, so the filter leaves them as traced.
/// Returns the paths traced.
pub fn emitter_texels(
    world: World,
    texels: &Texels,
    seed: u64,
    indirect: &mut [Vec3],
    back: &mut [Vec3],
    variance: &mut [f32],
) -> u64 {
    let samples: Vec<usize> = (0..texels.sample_count())
        .filter(|&s| on_emitter(world.scene, texels, s))
        .collect();
    if samples.is_empty() {
        return 0;
    }
    let params = GatherParams {
        bounces: Bounces::Fixed(1),
        method: Method::Reference,
        samples: EMITTER_TEXEL_PATHS,
        radius: SampleRadius::COVER,
        seed,
    };
    let e: Vec<(Vec3, Vec3)> = samples
        .par_iter()
        .map(|&s| texels.sum_faces(s, |r| reference::irradiance_at(world, &params, r, &mut 0)))
        .collect();
    for (&s, (v, b)) in samples.iter().zip(e) {
        indirect[s] = v;
        back[s] = b;
        variance[s] = 0.0;
    }
    let faces: u64 = samples.iter().map(|&s| texels.faces[s].count_ones() as u64).sum();
    faces * EMITTER_TEXEL_PATHS as u64
}
