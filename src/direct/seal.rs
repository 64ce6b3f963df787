//! Closed faces: the inside of a closed double-sided object (the chair scene's sphere) can
//! receive no light, yet the RSM estimators, which have no visibility, would gather light
//! through the object's own shell. `seal_closed_faces` clears such faces before any light pass.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::{area, irradiance_one_side};
use crate::bvh::World;
use crate::sampling::{Stream, cosine_direction, purpose};
use crate::texels::{BACK, FRONT, Receiver, Texels};

/// Probe rays per face.
const PROBES: u32 = 16;

/// True when some light reaches receiver `r` directly.
fn lit(world: World, r: &Receiver) -> bool {
    world
        .scene
        .lights
        .iter()
        .any(|l| irradiance_one_side(l, world.bvh, r) != Vec3::ZERO)
        || world.scene.emitters.iter().any(|e| area::reaches(world, e, r))
}

/// True when `r` is lit, or one of 16 cosine probe rays from it reaches a directly lit side.
fn open(world: World, r: &Receiver, eps: f32, seed: u64) -> bool {
    if lit(world, r) {
        return true;
    }
    let stream = Stream::new(seed, purpose::FACE_PROBE, 0, r.key);
    (0..PROBES).any(|i| {
        let dir = cosine_direction(r.geometric_normal, Vec2::new(stream.get(i, 0), stream.get(i, 1)));
        let Some(hit) = world.bvh.closest(r.position, dir, f32::INFINITY) else {
            return false;
        };
        let inst = &world.scene.instances[hit.instance as usize];
        let y = inst.surface(&world.scene.materials, hit.triangle as usize, hit.barycentrics);
        let facing = if y.geometric_normal.dot(dir) < 0.0 {
            1.0
        } else if y.double_sided {
            -1.0
        } else {
            return false;
        };
        let ngy = facing * y.geometric_normal;
        let seen = Receiver {
            position: r.position + hit.t * dir + eps * ngy,
            normal: facing * y.normal,
            geometric_normal: ngy,
            key: 0,
            back: facing < 0.0,
        };
        lit(world, &seen)
    })
}

/// Clears the faces of double-sided samples that receive no direct light and whose 16 probe
/// rays all miss directly lit surfaces.
pub fn seal_closed_faces(world: World, texels: &mut Texels, seed: u64) {
    let eps = texels.epsilon;
    let sealed: Vec<u8> = (0..texels.sample_count())
        .into_par_iter()
        .map(|s| {
            if !texels.double_sided[s] {
                return texels.faces[s];
            }
            let front = Receiver {
                position: texels.position[s],
                normal: texels.normal[s],
                geometric_normal: texels.geometric_normal[s],
                key: 2 * (texels.sample_base + s as u32),
                back: false,
            };
            let back = Receiver {
                key: front.key + 1,
                ..front.flipped(2.0 * eps)
            };
            let mut faces = 0;
            if open(world, &front, eps, seed) {
                faces |= FRONT;
            }
            if open(world, &back, eps, seed) {
                faces |= BACK;
            }
            faces
        })
        .collect();
    texels.faces = sealed;
}
