//! Pass 4, direct light: the irradiance every texel sample receives straight from each light,
//! with shadow rays for visibility. `DirectLighter` is the interface; `cpu` traces through the
//! scene BVH (`bvh`), `gpu` (shaders/direct.wgsl) traces the same rays through a BVH2 in WGSL.
//! Emissive surfaces (`area`) and the probe that seals closed faces (`seal`) run on the CPU.
//!
//! Formulas (the crate's [physics](crate::physics) page, "Direct irradiance"), for a receiver at
//! x with shading normal n, l the unit direction to the light, d its distance, V visibility:
//! - point and spot light of intensity I (cd) and colour c: E = I·c·t²·[n·l]₊·V·W(d)/d², with
//!   the spot cone factor t² (1 for a point light) and the range window W (`crate::light`);
//! - directional light of illuminance E⊥ (lux): E = E⊥·c·[n·(−dir)]₊·V.
//!
//! Light arriving from behind the receiver's geometric face is left to the back face, so a
//! shading normal bent towards the light never lets it through a surface.

pub mod area;
pub mod budget;
pub mod cpu;
pub mod gpu;
pub mod polygon;
pub mod seal;

use glam::Vec3;

use crate::bvh::{SceneBvh, World};
use crate::error::Result;
use crate::light::Light;
use crate::settings::Hardware;
use crate::texels::{Receiver, Texels};

/// A backend that computes the direct light of punctual lights.
pub trait DirectLighter {
    fn hardware(&self) -> Hardware;
    /// Per light, the direct irradiance of every texel sample, summed over its faces.
    fn punctual(&self, lights: &[Light], texels: &Texels, progress: &dyn Fn(u64)) -> Result<Vec<Vec<Vec3>>>;
}

/// Irradiance from a punctual `light` on the face of receiver `r`.
pub fn irradiance_one_side(light: &Light, bvh: &SceneBvh, r: &Receiver) -> Vec3 {
    let (x, n, ng) = (r.position, r.normal, r.geometric_normal);
    if light.is_directional() {
        let l = -light.direction;
        if ng.dot(l) <= 0.0 {
            return Vec3::ZERO;
        }
        let cos = n.dot(l);
        if cos <= 0.0 || bvh.occluded(x, l, f32::INFINITY) {
            return Vec3::ZERO;
        }
        return light.color() * (light.intensity * cos);
    }
    let to_light = light.position - x;
    let d2 = to_light.length_squared();
    if d2 <= 0.0 {
        return Vec3::ZERO;
    }
    let d = d2.sqrt();
    let l = to_light / d;
    if ng.dot(l) <= 0.0 {
        return Vec3::ZERO;
    }
    let cos = n.dot(l);
    let window = light.range_window(d);
    if cos <= 0.0 || window <= 0.0 {
        return Vec3::ZERO;
    }
    let intensity = light.intensity_toward(-l);
    if intensity == Vec3::ZERO || bvh.occluded(x, l, d * (1.0 - 1e-5)) {
        return Vec3::ZERO;
    }
    intensity * (cos * window / d2)
}

/// Irradiance a texel sample stores from `light`: the sum over its receiving faces.
pub fn irradiance(light: &Light, bvh: &SceneBvh, texels: &Texels, s: usize) -> Vec3 {
    texels
        .receivers(s)
        .map(|r| irradiance_face(light, bvh, texels, s, &r))
        .sum()
}

/// Irradiance from `light` on face `r` of sample `s`: the mean over the sample's footprint
/// points (`Texels::footprint_of`), one shadow ray each.
pub fn irradiance_face(light: &Light, bvh: &SceneBvh, texels: &Texels, s: usize, r: &Receiver) -> Vec3 {
    let points = texels.footprint_of(s).len() as f32;
    texels
        .footprint_receivers(s, r)
        .map(|p| irradiance_one_side(light, bvh, &p))
        .sum::<Vec3>()
        / points
}

/// The back faces' part of every texel sample's direct light (zero where a sample has no back
/// face): what `--method lightmap`'s first bounce reads at a back-face hit, where the sum of
/// both faces would carry one side's light through the surface. The punctual lights' part is
/// traced here on the CPU as the direct pass traces each face; the emitters' part,
/// `emitter_back`, is what the direct pass kept of its own estimate.
pub fn back_faces(world: World, texels: &Texels, emitter_back: &[Vec3]) -> Vec<Vec3> {
    use rayon::prelude::*;
    let scene = world.scene;
    (0..texels.sample_count())
        .into_par_iter()
        .with_min_len(256)
        .map(|s| {
            if texels.faces[s] & crate::texels::BACK == 0 {
                return Vec3::ZERO;
            }
            let mut e = emitter_back.get(s).copied().unwrap_or(Vec3::ZERO);
            for r in texels.receivers(s).filter(|r| r.back) {
                for light in &scene.lights {
                    e += irradiance_face(light, world.bvh, texels, s, &r);
                }
            }
            e
        })
        .collect()
}

/// The sum over sources of per-source irradiance, per texel sample.
pub fn total(per_source: &[Vec<Vec3>], samples: usize) -> Vec<Vec3> {
    let mut total = vec![Vec3::ZERO; samples];
    for per in per_source {
        for (t, e) in total.iter_mut().zip(per) {
            *t += *e;
        }
    }
    total
}
