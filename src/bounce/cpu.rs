//! One bounce on the CPU: for every texel sample face, `rays` cosine-distributed BVH rays whose
//! directions are an R2 low-discrepancy set under a Cranley–Patterson rotation hashed from
//! (seed, bounce, receiver), so every estimate is unbiased, stratified and thread-independent.

use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::{Bouncer, FaceIrradiance, LightmapLookup, TexelIrradiance};
use crate::bvh::World;
use crate::error::Result;
use crate::sampling::{CosinePattern, Stream, purpose};
use crate::settings::Hardware;
use crate::texels::Receiver;
use crate::texels::lookup::PageImage;
use crate::unwrap::Atlas;

pub struct CpuBouncer<'a> {
    pub world: World<'a>,
    /// The page-to-texel map and the hit table, built at the first bounce for every later one.
    lookup: OnceLock<(LightmapLookup, HitTable)>,
}

impl<'a> CpuBouncer<'a> {
    pub fn new(world: World<'a>) -> Self {
        CpuBouncer {
            world,
            lookup: OnceLock::new(),
        }
    }
}

/// What a bounce ray needs of the triangle it hits, in one place per triangle.
struct HitTriangle {
    /// Unit geometric normal: a hit from its side is a front-face hit.
    normal: Vec3,
    single_sided: bool,
    page: u32,
    chart: u32,
    uv: [Vec2; 3],
}

/// `HitTriangle`s of every instance, one after another.
struct HitTable {
    first: Vec<usize>,
    triangles: Vec<HitTriangle>,
}

impl HitTable {
    fn new(world: World, atlas: &Atlas) -> Self {
        let scene = world.scene;
        let mut first = Vec::with_capacity(scene.instances.len());
        let mut triangles = Vec::with_capacity(scene.triangle_count());
        for (inst, ia) in scene.instances.iter().zip(&atlas.instances) {
            first.push(triangles.len());
            for t in 0..inst.triangles.len() {
                let [a, b, c] = ia.triangles[t];
                triangles.push(HitTriangle {
                    normal: inst.geometric_normal(t),
                    single_sided: !scene.materials[inst.triangle_material[t] as usize].double_sided,
                    page: ia.page,
                    chart: ia.triangle_chart[t],
                    uv: [ia.uv[a as usize], ia.uv[b as usize], ia.uv[c as usize]],
                });
            }
        }
        HitTable { first, triangles }
    }

    fn get(&self, instance: u32, triangle: u32) -> &HitTriangle {
        &self.triangles[self.first[instance as usize] + triangle as usize]
    }
}

/// What the previous bounce left on each face of every texel, on the pages.
struct FaceImages {
    front: PageImage,
    /// `None` where the faces are not kept apart (a hit reads both faces' sum).
    back: Option<PageImage>,
}

impl CpuBouncer<'_> {
    /// (1/N)·Σ B(y_i) at one receiver face, B = ρ·E the radiosity `previous` holds.
    fn at(
        &self,
        table: &HitTable,
        images: &FaceImages,
        previous: &TexelIrradiance,
        r: &Receiver,
        pattern: &CosinePattern,
        stream: Stream,
    ) -> Vec3 {
        let bvh = self.world.bvh;
        let shift = Vec2::new(stream.get(0, 0), stream.get(0, 1));
        let (t, b) = r.normal.any_orthonormal_pair();
        let frame = [t, b, r.normal];
        let mut sum = Vec3::ZERO;
        for dir in pattern.directions(frame, shift) {
            // Rays below the geometric face would start inside the surface.
            if dir.dot(r.geometric_normal) <= 0.0 {
                continue;
            }
            // Hits nearer than the texel lift are a touching surface's, found or missed by the
            // sign of a rounding error; both halves skip them.
            let Some(hit) = bvh.closest_beyond(r.position, dir, previous.texels.epsilon, f32::INFINITY) else {
                continue;
            };
            let tri = table.get(hit.instance, hit.triangle);
            let back_face = tri.normal.dot(dir) >= 0.0;
            if back_face && tri.single_sided {
                continue;
            }
            let w = hit.barycentrics;
            let uv = w.x * tri.uv[0] + w.y * tri.uv[1] + w.z * tri.uv[2];
            let image = match (&images.back, back_face) {
                (Some(back), true) => back,
                _ => &images.front,
            };
            sum += image.bilinear(tri.page, uv, tri.chart);
        }
        sum / pattern.len().max(1) as f32
    }
}

impl Bouncer for CpuBouncer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    /// The runs over one set of page images, laid out once for all of them.
    fn bounce_runs(&self, previous: TexelIrradiance, runs: &[(u32, u64)], bounce: u32) -> Result<Vec<FaceIrradiance>> {
        let texels = previous.texels;
        let lookup = self
            .lookup
            .get_or_init(|| (LightmapLookup::new(texels), HitTable::new(self.world, previous.atlas)));
        let (lookup, table) = lookup;
        let images = FaceImages {
            front: lookup.image(texels, |t| previous.face(t, false)),
            back: previous.back.map(|_| lookup.image(texels, |t| previous.face(t, true))),
        };
        let run = |&(rays, seed): &(u32, u64)| {
            let pattern = CosinePattern::r2(rays);
            let per_sample: Vec<(Vec3, Vec3)> = (0..texels.sample_count())
                .into_par_iter()
                .with_min_len(64)
                .map(|s| {
                    texels.sum_faces(s, |r| {
                        let stream = Stream::new(seed, purpose::BOUNCE_ROTATION, bounce, r.key);
                        self.at(table, &images, &previous, r, &pattern, stream)
                    })
                })
                .collect();
            let (irradiance, back) = per_sample.into_iter().unzip();
            FaceIrradiance { irradiance, back }
        };
        Ok(runs.iter().map(run).collect())
    }
}
