//! One bounce on the CPU: for every texel sample face, `rays` cosine-distributed BVH rays whose
//! directions are an R2 low-discrepancy set under a Cranley–Patterson rotation hashed from
//! (seed, bounce, receiver), so every estimate is unbiased, stratified and thread-independent.

use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::{Bouncer, FaceIrradiance, LightmapLookup, TexelIrradiance};
use crate::bvh::World;
use crate::error::Result;
use crate::sampling::{Stream, cosine_direction, purpose, r2};
use crate::settings::Hardware;
use crate::texels::Receiver;

pub struct CpuBouncer<'a> {
    pub world: World<'a>,
    /// The page-to-texel map, built at the first bounce for every later one.
    lookup: OnceLock<LightmapLookup>,
}

impl<'a> CpuBouncer<'a> {
    pub fn new(world: World<'a>) -> Self {
        CpuBouncer {
            world,
            lookup: OnceLock::new(),
        }
    }
}

impl CpuBouncer<'_> {
    /// (1/N)·Σ B(y_i) at one receiver face, B = ρ·E the radiosity `previous` holds.
    fn at(&self, lookup: &LightmapLookup, previous: &TexelIrradiance, r: &Receiver, rays: u32, stream: Stream) -> Vec3 {
        let (scene, bvh) = (self.world.scene, self.world.bvh);
        let shift = Vec2::new(stream.get(0, 0), stream.get(0, 1));
        let mut sum = Vec3::ZERO;
        for i in 0..rays {
            let (a, b) = r2(i);
            let u = (Vec2::new(a, b) + shift).fract();
            let dir = cosine_direction(r.normal, u);
            // Rays below the geometric face would start inside the surface.
            if dir.dot(r.geometric_normal) <= 0.0 {
                continue;
            }
            // Hits nearer than the texel lift are a touching surface's, found or missed by the
            // sign of a rounding error; both halves skip them.
            let Some(hit) = bvh.closest_beyond(r.position, dir, previous.texels.epsilon, f32::INFINITY) else {
                continue;
            };
            let t = hit.triangle as usize;
            let inst = &scene.instances[hit.instance as usize];
            let back_face = inst.geometric_normal(t).dot(dir) >= 0.0;
            if back_face && !scene.materials[inst.triangle_material[t] as usize].double_sided {
                continue;
            }
            let ia = &previous.atlas.instances[hit.instance as usize];
            let uv = ia.uv_at(t, hit.barycentrics);
            sum += lookup.bilinear(
                previous.texels,
                |texel| previous.face(texel, back_face),
                ia.page,
                uv,
                ia.triangle_chart[t],
            );
        }
        sum / rays.max(1) as f32
    }
}

impl Bouncer for CpuBouncer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    fn bounce(&self, previous: TexelIrradiance, rays: u32, bounce: u32, seed: u64) -> Result<FaceIrradiance> {
        let texels = previous.texels;
        let lookup = self.lookup.get_or_init(|| LightmapLookup::new(texels));
        let per_sample: Vec<(Vec3, Vec3)> = (0..texels.sample_count())
            .into_par_iter()
            .with_min_len(64)
            .map(|s| {
                texels.sum_faces(s, |r| {
                    let stream = Stream::new(seed, purpose::BOUNCE_ROTATION, bounce, r.key);
                    self.at(lookup, &previous, r, rays, stream)
                })
            })
            .collect();
        let (irradiance, back) = per_sample.into_iter().unzip();
        Ok(FaceIrradiance { irradiance, back })
    }
}
