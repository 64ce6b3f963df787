//! One bounce on the CPU: for every texel sample face, `rays` cosine-distributed BVH rays whose
//! directions are an R2 low-discrepancy set under a Cranley–Patterson rotation hashed from
//! (seed, bounce, receiver), so every estimate is unbiased, stratified and thread-independent.
//! The first bounce's rays leave from the sample's footprint strata in turn (`origins`).

use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::{Bouncer, FaceIrradiance, LightmapLookup, Radiosity, RsmRadiosity};
use crate::bvh::{Fan, World, barycentrics};
use crate::error::Result;
use crate::lanes::{self, Lanes, WithLanes};
use crate::sampling::{CosinePattern, LanePoints, Rotation, Stream, Streams, cosine_directions, purpose};
use crate::settings::Hardware;
use crate::texels::lookup::{PageImage, Taps};
use crate::texels::{FOOTPRINT, Receiver};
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

/// `HitTriangle`s of every instance, one after another: by the BVH's triangle index.
struct HitTable {
    triangles: Vec<HitTriangle>,
}

impl HitTable {
    fn new(world: World, atlas: &Atlas) -> Self {
        let scene = world.scene;
        let mut triangles = Vec::with_capacity(scene.triangle_count());
        for (inst, ia) in scene.instances.iter().zip(&atlas.instances) {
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
        HitTable { triangles }
    }

    fn get(&self, id: u32) -> &HitTriangle {
        &self.triangles[id as usize]
    }
}

/// What the previous bounce left on each face of every texel, on the pages.
struct FaceImages {
    front: PageImage,
    /// `None` where the faces are not kept apart (a hit reads both faces' sum).
    back: Option<PageImage>,
}

/// Runs traced together: each receiver's rays of up to this many runs share its fans.
const FAN_RUNS: usize = 2;

/// What a hit reads: the previous bounce on the pages, or the RSMs (`rsm-rays`' first bounce).
#[derive(Clone, Copy)]
enum Reads<'a> {
    Images(&'a FaceImages),
    Rsm(&'a RsmRadiosity),
}

/// What a bounce's rays read.
#[derive(Clone, Copy)]
struct BounceInput<'a> {
    table: &'a HitTable,
    reads: Reads<'a>,
    /// The texel lift (`Texels::epsilon`): nearer hits are a touching surface's.
    lift: f32,
}

/// One run's pattern and its receivers' streams, as `at` reads them.
struct Run {
    pattern: CosinePattern,
    /// `Stream::new(seed, BOUNCE_ROTATION, bounce, ·)`.
    streams: Streams,
}

/// `CpuBouncer::at` on the best lanes the CPU has: the fans' directions are computed in them.
struct FaceEstimate<'a, 'w> {
    bouncer: &'a CpuBouncer<'w>,
    source: &'a BounceInput<'a>,
    r: &'a Receiver,
    /// Where the rays leave from: the receiver, or its footprint's points (`origins`).
    origins: &'a [Vec3],
    runs: &'a [Run],
}

/// The first bounce's ray origins on a receiver's face: its footprint's points, ray i of N
/// from point ⌊i·M/N⌋ of M (consecutive runs of the pattern, each a low-discrepancy set of
/// its own); later bounces read smooth light and leave from the receiver alone.
fn origins(texels: &crate::texels::Texels, s: usize, r: &Receiver, first: bool) -> ([Vec3; FOOTPRINT], usize) {
    if !first {
        return ([r.position; FOOTPRINT], 1);
    }
    texels.footprint_positions(s, r)
}

impl WithLanes for FaceEstimate<'_, '_> {
    type Output = [Vec3; FAN_RUNS];
    #[inline(always)]
    fn run<L: Lanes>(self) -> [Vec3; FAN_RUNS] {
        self.bouncer.at::<L>(self.source, self.r, self.origins, self.runs)
    }
}

impl CpuBouncer<'_> {
    /// (1/N)·Σ B(y_i) at one receiver face for each of `runs`, B = ρ·E the radiosity of
    /// the previous bounce on the source's page images. Rays that leave from the same point
    /// (of `origins`) are traced in fans of up to eight, run after run and in pattern order;
    /// each run's sum keeps that order.
    #[inline(always)]
    fn at<L: Lanes>(&self, source: &BounceInput, r: &Receiver, origins: &[Vec3], runs: &[Run]) -> [Vec3; FAN_RUNS] {
        let BounceInput { table, reads, lift } = *source;
        let bvh = self.world.bvh;
        let (t, b) = r.normal.any_orthonormal_pair();
        let frame = [t, b, r.normal];
        // A loop, not `array::from_fn`: its closure would not inline into the lanes' code.
        let mut rotations = [Rotation::default(); FAN_RUNS];
        for (rotation, run) in rotations.iter_mut().zip(runs) {
            let stream = run.streams.item(r.key);
            *rotation = Rotation::new(Vec2::new(stream.get(0, 0), stream.get(0, 1)));
        }
        let g = r.geometric_normal;
        let mut sum = [Vec3::ZERO; FAN_RUNS];
        // The next ray: point `i` of run `k`.
        let (mut k, mut i) = (0, 0);
        loop {
            let mut points = LanePoints::default();
            let mut run_of = [0usize; 8];
            let mut lanes = 0;
            let mut from = None;
            while lanes < 8 && k < runs.len() {
                let n = runs[k].pattern.len();
                if i >= n {
                    (k, i) = (k + 1, 0);
                    continue;
                }
                let o = i * origins.len() / n;
                match from {
                    Some(f) if f != o => break,
                    _ => from = Some(o),
                }
                points.set(lanes, &runs[k].pattern, i, rotations[k]);
                run_of[lanes] = k;
                (lanes, i) = (lanes + 1, i + 1);
            }
            if lanes == 0 {
                break;
            }
            let d = cosine_directions::<L>(frame, &points);
            // Rays below the geometric face would start inside the surface.
            let above = (d[0] * L::splat(g.x) + d[1] * L::splat(g.y) + d[2] * L::splat(g.z)).gt(L::splat(0.0));
            let origin = origins[from.unwrap_or(0)];
            let fan = Fan {
                origin,
                dirs: [d[0].to_array(), d[1].to_array(), d[2].to_array()],
                active: above.bits() & ((1 << lanes) - 1),
                // Hits nearer than the texel lift are a touching surface's, found or missed by
                // the sign of a rounding error; both halves skip them.
                t_min: lift,
                t_max: f32::INFINITY,
            };
            // The hits' pixels first, all asked of the cache, then read.
            let mut taps: [Option<(&PageImage, Taps, u32)>; 8] = [None; 8];
            for (l, hit) in bvh.closest_fan_on::<L>(&fan).into_iter().enumerate().take(lanes) {
                let Some(hit) = hit else { continue };
                let tri = table.get(hit.triangle);
                let back_face = tri.normal.dot(fan.dir(l)) >= 0.0;
                if back_face && tri.single_sided {
                    continue;
                }
                let images = match reads {
                    Reads::Images(images) => images,
                    Reads::Rsm(rsm) => {
                        let dir = fan.dir(l);
                        let facing = if back_face { -tri.normal } else { tri.normal };
                        sum[run_of[l]] += rsm.at(origin + hit.t * dir, dir, facing);
                        continue;
                    }
                };
                let w = barycentrics(&hit);
                let uv = w.x * tri.uv[0] + w.y * tri.uv[1] + w.z * tri.uv[2];
                let image = match (&images.back, back_face) {
                    (Some(back), true) => back,
                    _ => &images.front,
                };
                let at = image.taps(tri.page, uv);
                image.prefetch(&at);
                taps[l] = Some((image, at, tri.chart));
            }
            for (l, tap) in taps.iter().enumerate().take(lanes) {
                if let Some((image, at, chart)) = tap {
                    sum[run_of[l]] += image.read(at, *chart);
                }
            }
        }
        std::array::from_fn(|k| match runs.get(k) {
            Some(run) => sum[k] / run.pattern.len().max(1) as f32,
            None => Vec3::ZERO,
        })
    }
}

impl Bouncer for CpuBouncer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    /// The runs over one set of page images, laid out once for all of them.
    fn bounce_runs(&self, previous: Radiosity, runs: &[(u32, u64)], bounce: u32) -> Result<Vec<FaceIrradiance>> {
        let texels = previous.texels();
        let lookup = self
            .lookup
            .get_or_init(|| (LightmapLookup::new(texels), HitTable::new(self.world, previous.atlas())));
        let (lookup, table) = lookup;
        let images;
        let reads = match previous {
            Radiosity::Lightmap(previous) => {
                images = FaceImages {
                    front: lookup.image(texels, |t| previous.face(t, false)),
                    back: previous.back.map(|_| lookup.image(texels, |t| previous.face(t, true))),
                };
                Reads::Images(&images)
            }
            Radiosity::Rsm { rsm, .. } => Reads::Rsm(rsm),
        };
        let source = BounceInput {
            table,
            reads,
            lift: texels.epsilon,
        };
        // Up to `FAN_RUNS` runs at a time, each texel's rays of all of them in shared fans.
        let traced = |runs: &[Run]| {
            // Each face sum straight into its run's two vectors, in parallel and in order.
            type Sums = (Vec<Vec3>, Vec<Vec3>);
            let (first, second): (Sums, Sums) = (0..texels.sample_count())
                .into_par_iter()
                .with_min_len(64)
                .map(|s| {
                    let [a, b] = texels.sum_faces_each(s, |r| {
                        let (origins, m) = origins(texels, s, r, bounce == 1);
                        lanes::dispatch(FaceEstimate {
                            bouncer: self,
                            source: &source,
                            r,
                            origins: &origins[..m],
                            runs,
                        })
                    });
                    (a, b)
                })
                .unzip();
            [first, second]
                .into_iter()
                .take(runs.len())
                .map(|(irradiance, back)| FaceIrradiance { irradiance, back })
                .collect::<Vec<_>>()
        };
        let runs: Vec<Run> = runs
            .iter()
            .map(|&(rays, seed)| Run {
                pattern: CosinePattern::r2(rays),
                streams: Stream::family(seed, purpose::BOUNCE_ROTATION, bounce),
            })
            .collect();
        Ok(runs.chunks(FAN_RUNS).flat_map(traced).collect())
    }
}
