//! Ray queries against the whole scene: an obvhs compressed wide BVH over every world-space
//! triangle. Used for shadow rays, RSM rendering on the CPU and texel visibility.

use std::time::Duration;

use glam::{Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;

use crate::scene::Scene;

/// The closest surface a ray hit.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub instance: u32,
    pub triangle: u32,
    pub t: f32,
    /// Barycentrics (w0, w1, w2) of the hit on the triangle as wound in `Instance::triangles`.
    pub barycentrics: Vec3,
}

pub struct SceneBvh {
    bvh: CwBvh,
    /// Triangles in BVH primitive order, so the leaf index is the triangle.
    triangles: Vec<Triangle>,
    /// (instance, triangle) of each entry of `triangles`.
    owners: Vec<(u32, u32)>,
}

impl SceneBvh {
    pub fn build(scene: &Scene) -> Self {
        let mut tris = Vec::with_capacity(scene.triangle_count());
        let mut owners = Vec::with_capacity(scene.triangle_count());
        for (i, inst) in scene.instances.iter().enumerate() {
            for t in 0..inst.triangles.len() {
                let [a, b, c] = inst.triangle_positions(t);
                tris.push(Triangle {
                    v0: a.into(),
                    v1: b.into(),
                    v2: c.into(),
                });
                owners.push((i as u32, t as u32));
            }
        }
        let bvh = build_cwbvh_from_tris(
            &tris,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        // Reorder once so leaves index triangles directly.
        let triangles: Vec<Triangle> = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let owners = bvh
            .primitive_indices
            .iter()
            .map(|&i| owners[i as usize])
            .collect();
        SceneBvh {
            bvh,
            triangles,
            owners,
        }
    }

    /// True when anything lies on the segment origin + t·dir, t in (0, t_max).
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        if t_max <= 0.0 {
            return false;
        }
        let ray = Ray::new(origin.into(), dir.into(), 0.0, t_max);
        !self
            .bvh
            .ray_traverse_miss(ray, |r, id| self.triangles[id].intersect(r))
    }

    /// The closest hit along origin + t·dir, t in [0, t_max].
    pub fn closest(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        let ray = Ray::new(origin.into(), dir.into(), 0.0, t_max);
        let mut hit = RayHit::none();
        if !self
            .bvh
            .ray_traverse(ray, &mut hit, |r, id| self.triangles[id].intersect(r))
        {
            return None;
        }
        let id = hit.primitive_id as usize;
        let tri = &self.triangles[id];
        let p: Vec3A = Vec3A::from(origin) + hit.t * Vec3A::from(dir);
        let barycentrics = barycentric(p, tri.v0, tri.v1, tri.v2);
        let (instance, triangle) = self.owners[id];
        Some(Hit {
            instance,
            triangle,
            t: hit.t,
            barycentrics,
        })
    }
}

/// Barycentrics of `p` projected onto triangle (a, b, c), clamped into the triangle.
fn barycentric(p: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> Vec3 {
    let (e0, e1, ep) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (ep.dot(e0), ep.dot(e1));
    let denom = d00 * d11 - d01 * d01;
    if denom.abs() < f32::MIN_POSITIVE {
        return Vec3::new(1.0, 0.0, 0.0);
    }
    let v = ((d11 * d20 - d01 * d21) / denom).clamp(0.0, 1.0);
    let w = ((d00 * d21 - d01 * d20) / denom).clamp(0.0, 1.0 - v);
    Vec3::new(1.0 - v - w, v, w)
}
