//! Direct irradiance at texel samples from punctual lights (here) and emissive surfaces
//! (`area`), with BVH shadow rays.
//! PHYSICS.md, "Direct irradiance": E = I·c·[n·l]₊·V·W(d)/d² (point, spot × cone t²) and
//! E = E⊥·c·[n·(−dir)]₊·V (directional).

use glam::Vec3;
use rayon::prelude::*;

pub mod area;
pub mod gpu;

use glam::Vec2;

use crate::bvh::SceneBvh;
use crate::gather::reference::cosine_direction;
use crate::light::Light;
use crate::sampling::{Stream, purpose};
use crate::scene::Scene;
use crate::texels::{BACK, FRONT, Texels};

/// Irradiance from `light` on the front side of a surface at `x` (already lifted off the
/// surface) with shading normal `n` and geometric normal `ng`.
pub fn irradiance_one_side(light: &Light, bvh: &SceneBvh, x: Vec3, n: Vec3, ng: Vec3) -> Vec3 {
    if light.is_directional() {
        let l = -light.direction;
        // Light arriving from behind the face is received by the back face, not this one.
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

/// Irradiance stored by a texel sample: the sum over its receiving faces (the front, and the
/// back for double-sided materials: engines read one lightmap for both faces).
pub fn irradiance(light: &Light, bvh: &SceneBvh, texels: &Texels, s: usize, epsilon: f32) -> Vec3 {
    face_points(texels, s, epsilon)
        .map(|(x, n, ng)| irradiance_one_side(light, bvh, x, n, ng))
        .sum()
}

/// The receiving faces of sample `s` as (lifted position, shading normal, geometric normal).
pub fn face_points(texels: &Texels, s: usize, epsilon: f32) -> impl Iterator<Item = (Vec3, Vec3, Vec3)> {
    let (x, n, ng) = (texels.position[s], texels.normal[s], texels.geometric_normal[s]);
    let faces = texels.faces[s];
    let front = (faces & FRONT != 0).then_some((x, n, ng));
    let back = (faces & BACK != 0).then_some((x - 2.0 * epsilon * ng, -n, -ng));
    front.into_iter().chain(back)
}

/// Probe rays per face in `seal_closed_faces`.
const PROBES: u32 = 16;

/// Clears the faces of double-sided samples that can receive no light: no direct light, and none
/// of 16 probe rays from the face reaches a surface side that is directly lit. The inside of a
/// closed double-sided object (the chair scene's sphere) is such a face; without this, the RSM
/// methods, which have no visibility, would gather light through the object's own shell.
pub fn seal_closed_faces(scene: &Scene, bvh: &SceneBvh, texels: &mut Texels, seed: u64) {
    let eps = texels.epsilon;
    let lit = |x: Vec3, n: Vec3, ng: Vec3| {
        scene
            .lights
            .iter()
            .any(|l| irradiance_one_side(l, bvh, x, n, ng) != Vec3::ZERO)
            || scene.emitters.iter().any(|e| area::reaches(scene, bvh, e, x, n, ng))
    };
    let open = |x: Vec3, n: Vec3, ng: Vec3, key: u32| -> bool {
        if lit(x, n, ng) {
            return true;
        }
        let stream = Stream::new(seed, purpose::FACE_PROBE, 0, key);
        (0..PROBES).any(|i| {
            let dir = cosine_direction(ng, Vec2::new(stream.get(i, 0), stream.get(i, 1)));
            let Some(hit) = bvh.closest(x, dir, f32::INFINITY) else {
                return false;
            };
            let inst = &scene.instances[hit.instance as usize];
            let y = inst.surface(&scene.materials, hit.triangle as usize, hit.barycentrics);
            let facing = if y.geometric_normal.dot(dir) < 0.0 {
                1.0
            } else if y.double_sided {
                -1.0
            } else {
                return false;
            };
            let (ny, ngy) = (facing * y.normal, facing * y.geometric_normal);
            lit(x + hit.t * dir + eps * ngy, ny, ngy)
        })
    };
    let sealed: Vec<u8> = (0..texels.sample_count())
        .into_par_iter()
        .map(|s| {
            if !texels.double_sided[s] {
                return texels.faces[s];
            }
            let (x, n, ng) = (texels.position[s], texels.normal[s], texels.geometric_normal[s]);
            let mut faces = 0;
            if open(x, n, ng, 2 * s as u32) {
                faces |= FRONT;
            }
            if open(x - 2.0 * eps * ng, -n, -ng, 2 * s as u32 + 1) {
                faces |= BACK;
            }
            faces
        })
        .collect();
    texels.faces = sealed;
}

/// The sum over lights of `bake_direct`'s per-light irradiance.
pub fn total(per_light: &[Vec<Vec3>], samples: usize) -> Vec<Vec3> {
    let mut total = vec![Vec3::ZERO; samples];
    for per in per_light {
        for (t, e) in total.iter_mut().zip(per) {
            *t += *e;
        }
    }
    total
}

/// Direct irradiance of every sample, per light: punctual lights first, then emitters.
pub fn bake_direct(
    scene: &Scene,
    bvh: &SceneBvh,
    texels: &Texels,
    seed: u64,
    progress: &dyn Fn(u64),
) -> Vec<Vec<Vec3>> {
    let mut out = punctual(scene, bvh, texels, progress);
    out.extend(emitters(scene, bvh, texels, seed, progress));
    out
}

/// Per punctual light, the direct irradiance of every sample.
pub fn punctual(scene: &Scene, bvh: &SceneBvh, texels: &Texels, progress: &dyn Fn(u64)) -> Vec<Vec<Vec3>> {
    scene
        .lights
        .iter()
        .map(|light| {
            let out: Vec<Vec3> = (0..texels.sample_count())
                .into_par_iter()
                .with_min_len(256)
                .map(|s| irradiance(light, bvh, texels, s, texels.epsilon))
                .collect();
            progress(texels.sample_count() as u64);
            out
        })
        .collect()
}

/// Per emissive surface, the direct irradiance of every sample.
pub fn emitters(scene: &Scene, bvh: &SceneBvh, texels: &Texels, seed: u64, progress: &dyn Fn(u64)) -> Vec<Vec<Vec3>> {
    scene
        .emitters
        .iter()
        .enumerate()
        .map(|(e, em)| {
            let light = (scene.lights.len() + e) as u32;
            let per: Vec<Vec3> = (0..texels.sample_count())
                .into_par_iter()
                .with_min_len(64)
                .map(|s| {
                    face_points(texels, s, texels.epsilon)
                        .enumerate()
                        .map(|(k, (x, n, ng))| {
                            area::irradiance_one_side(
                                scene,
                                bvh,
                                em,
                                light,
                                2 * s as u32 + k as u32,
                                seed,
                                x,
                                n,
                                ng,
                                None,
                            )
                        })
                        .sum()
                })
                .collect();
            progress(texels.sample_count() as u64);
            per
        })
        .collect()
}
