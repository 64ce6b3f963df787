//! Ray queries against the whole scene: an eight-wide BVH over every world-space triangle
//! (`wide`), collapsed from obvhs's BVH2 build. Used for shadow rays, bounce rays, RSM
//! rendering on the CPU, texel visibility, and (`Tetrahedron`, `SceneBvh::any_in`) for
//! whether anything stands between a receiver and an emitter.
//!
//! obvhs builds both BVHs' start, one PLOC build refined by reinsertion: the CPU's wide BVH
//! collapses it, the GPU's BVH2 (shaders/bvh.wgsl) collapses its leaves and refines again. A
//! bake that may use the GPU keeps that shared build (`SceneBvh::build_for_gpu`), so the scene
//! is built once; the GPU's BVH2 is the same as obvhs's own builder gives.

use glam::Vec3;
use obvhs::BvhBuildParams;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::leaf_collapser::collapse;
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::ploc::PlocBuilder;
use obvhs::triangle::Triangle;

use crate::lanes::Lanes;
use crate::scene::Scene;

mod tetrahedron;
mod wide;
pub use tetrahedron::Tetrahedron;
pub use wide::{EDGE, Fan, Segment, TriangleHit, WideBvh};

/// The closest surface a ray hit.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub instance: u32,
    pub triangle: u32,
    pub t: f32,
    /// Barycentrics (w0, w1, w2) of the hit on the triangle as wound in `Instance::triangles`.
    pub barycentrics: Vec3,
}

/// The scene with its BVH: what every ray-traced estimator reads.
#[derive(Clone, Copy)]
pub struct World<'a> {
    pub scene: &'a Scene,
    pub bvh: &'a SceneBvh,
}

pub struct SceneBvh {
    bvh: WideBvh,
    /// Every triangle, in `scene_triangles` order (the wide BVH's triangle indices).
    triangles: Vec<Triangle>,
    /// (instance, triangle) of each entry of `triangles`.
    owners: Vec<(u32, u32)>,
    /// The shared build, kept for the GPU's BVH2 (`build_for_gpu`).
    shared: Option<Bvh2>,
}

/// The parameters of both BVHs (no spatial pre-splits, so the two builders share their start).
const PARAMS: BvhBuildParams = BvhBuildParams::medium_build();

/// Every triangle of the scene in world space, instance by instance.
pub fn scene_triangles(scene: &Scene) -> Vec<Triangle> {
    let mut tris = Vec::with_capacity(scene.triangle_count());
    for inst in &scene.instances {
        for t in 0..inst.triangles.len() {
            let [a, b, c] = inst.triangle_positions(t);
            tris.push(Triangle {
                v0: a.into(),
                v1: b.into(),
                v2: c.into(),
            });
        }
    }
    tris
}

/// The start both obvhs builders share: PLOC, then reinsertion.
fn shared_build(tris: &[Triangle]) -> Bvh2 {
    let mut bvh2 = PlocBuilder::with_capacity(tris.len()).build(
        PARAMS.ploc_search_distance,
        tris,
        (0..tris.len() as u32).collect::<Vec<_>>(),
        PARAMS.sort_precision,
        PARAMS.search_depth_threshold,
    );
    bvh2.uses_spatial_splits = PARAMS.pre_split;
    ReinsertionOptimizer::default().run(&mut bvh2, PARAMS.reinsertion_batch_ratio, None);
    bvh2
}

/// The GPU's BVH2 over `tris` from the shared build (obvhs `build_bvh2_from_tris`'s last
/// steps), or from scratch.
pub fn gpu_bvh2(shared: Option<&SceneBvh>, tris: &[Triangle]) -> Bvh2 {
    let mut bvh2 = match shared.and_then(|b| b.shared.clone()) {
        Some(b) => b,
        None => shared_build(tris),
    };
    collapse(
        &mut bvh2,
        PARAMS.max_prims_per_leaf.clamp(1, 255),
        PARAMS.collapse_traversal_cost,
    );
    ReinsertionOptimizer::default().run(
        &mut bvh2,
        PARAMS.reinsertion_batch_ratio * PARAMS.post_collapse_reinsertion_batch_ratio_multiplier,
        None,
    );
    bvh2
}

impl SceneBvh {
    pub fn build(scene: &Scene) -> Self {
        Self::build_with(scene, false)
    }

    /// `build`, keeping the shared start of both BVHs for `gpu_bvh2`.
    pub fn build_for_gpu(scene: &Scene) -> Self {
        Self::build_with(scene, true)
    }

    fn build_with(scene: &Scene, keep: bool) -> Self {
        let tris = scene_triangles(scene);
        let owners: Vec<(u32, u32)> = scene
            .instances
            .iter()
            .enumerate()
            .flat_map(|(i, inst)| (0..inst.triangles.len() as u32).map(move |t| (i as u32, t)))
            .collect();
        let shared = shared_build(&tris);
        let bvh = WideBvh::build(&shared, &tris);
        SceneBvh {
            bvh,
            triangles: tris,
            owners,
            shared: keep.then_some(shared),
        }
    }

    /// True when anything lies on the segment origin + t·dir, t in [0, t_max].
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        if t_max <= 0.0 {
            return false;
        }
        self.bvh.occluded(Segment {
            origin,
            dir,
            t_min: 0.0,
            t_max,
        })
    }

    /// True when a triangle `skip` does not rule out lies within `margin` of one of `tets`.
    pub fn any_in(&self, tets: &[Tetrahedron], margin: f32, skip: impl Fn(u32, u32) -> bool) -> bool {
        self.bvh.any_triangle(
            |lo, hi| tets.iter().any(|t| !t.misses_box(lo, hi, margin)),
            |id| {
                let (instance, triangle) = self.owners[id as usize];
                if skip(instance, triangle) {
                    return false;
                }
                let tri = &self.triangles[id as usize];
                let corners = [tri.v0, tri.v1, tri.v2].map(Vec3::from);
                tets.iter().any(|t| !t.misses_triangle(corners, margin))
            },
        )
    }

    /// The closest hit along origin + t·dir, t in [0, t_max].
    pub fn closest(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        self.closest_beyond(origin, dir, 0.0, t_max)
    }

    /// `closest`, ignoring hits nearer than `t_min`: a surface that touches the origin's (at a
    /// contact) would otherwise be hit at t ≈ 0 or missed, by the sign of a rounding error.
    pub fn closest_beyond(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        let hit = self.bvh.closest(Segment {
            origin,
            dir,
            t_min,
            t_max,
        })?;
        Some(self.hit(hit))
    }

    /// The closest triangle of each segment of `fan` (its index over the scene, instance after
    /// instance, with t and the test's u and v: `barycentrics`), traced
    /// together on lanes `L`, for a caller already on them (inside `lanes::dispatch`). A loop,
    /// not an array map: a map's closure would not inline into the lanes' code.
    #[inline(always)]
    pub fn closest_fan_on<L: Lanes>(&self, fan: &Fan) -> [Option<TriangleHit>; 8] {
        self.bvh.closest_fan_on::<L>(fan)
    }

    /// The scene's side of a BVH hit: its instance's triangle and barycentrics.
    fn hit(&self, hit: TriangleHit) -> Hit {
        let (instance, triangle) = self.owners[hit.triangle as usize];
        Hit {
            instance,
            triangle,
            t: hit.t,
            barycentrics: barycentrics(&hit),
        }
    }
}

/// (w₀, w₁, w₂) of a triangle hit, clamped onto the triangle: the triangle test's slack lets u
/// and v stray 10⁻⁶ outside it.
#[inline(always)]
pub fn barycentrics(hit: &TriangleHit) -> Vec3 {
    let (u, v) = (hit.u.clamp(0.0, 1.0), hit.v.clamp(0.0, 1.0));
    let v = v.min(1.0 - u);
    Vec3::new(1.0 - u - v, u, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shared build gives exactly the BVH2 obvhs's own builder gives the GPU.
    #[test]
    fn the_shared_build_gives_obvhs_bvh2() {
        use std::time::Duration;
        let scene = crate::testing::load_builder(&crate::testing::point_lit_room(), "room.glb");
        let tris = scene_triangles(&scene);
        let ours = SceneBvh::build_for_gpu(&scene);
        let gpu = gpu_bvh2(Some(&ours), &tris);
        let theirs = obvhs::bvh2::builder::build_bvh2_from_tris(&tris, PARAMS, &mut Duration::default());
        assert_eq!(gpu.primitive_indices, theirs.primitive_indices);
        assert_eq!(
            bytemuck::cast_slice::<_, u8>(&gpu.nodes),
            bytemuck::cast_slice::<_, u8>(&theirs.nodes)
        );
        assert_eq!(gpu.max_depth, theirs.max_depth);
        // Without the shared build, the GPU's BVH2 is built from scratch, the same.
        let fresh = gpu_bvh2(None, &tris);
        assert_eq!(
            bytemuck::cast_slice::<_, u8>(&fresh.nodes),
            bytemuck::cast_slice::<_, u8>(&gpu.nodes)
        );
    }

    #[test]
    fn rays_with_negative_zero_components_hit() {
        use crate::testing::{MeshData, SceneBuilder, SynthLight};
        let mut b = SceneBuilder::new();
        b.light(SynthLight::Point {
            position: Vec3::new(-150.0, 300.0, -300.0),
            intensity: 1.0,
            color: Vec3::ONE,
            range: None,
        });
        let m = b.material("wall", Vec3::ONE, false);
        b.object(
            "box",
            MeshData::cuboid(Vec3::new(-300.0, 0.0, -560.0), Vec3::new(0.0, 548.0, 0.0), true),
            m,
        );
        let scene = crate::scene::load_slice(std::path::Path::new("box.glb"), &b.to_glb(), None).unwrap();
        let bvh = SceneBvh::build(&scene);
        let origin = Vec3::new(-219.5, 547.875, -241.7);
        for dir in [Vec3::new(0.7226, -0.6912, -0.0), Vec3::new(-0.0, -0.6912, 0.7226)] {
            let dir = dir.normalize();
            assert!(bvh.closest(origin, dir, f32::INFINITY).is_some(), "{dir:?} misses");
            assert!(bvh.occluded(origin, dir, f32::INFINITY), "{dir:?} unoccluded");
        }
    }
}
