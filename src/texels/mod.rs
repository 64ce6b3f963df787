//! `Atlas` + `Scene` → `Texels`: the surface samples the light transport runs on.
//! Coverage is conservative: every texel a chart's triangles touch is covered, so the texels
//! bilinear filtering reads at chart borders hold real surface values. A texel whose centre lies
//! off its triangle is sampled at the closest point of that triangle. With a footprint, each
//! sample also carries its cell's 2×2 strata on the chart (`footprint`, [physics](crate::physics),
//! "Texel footprint").

pub mod lookup;
pub mod raster;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::scene::Scene;
use crate::unwrap::Atlas;

/// Bit of `Texels::faces` for the front face.
pub const FRONT: u8 = 1;
/// Bit of `Texels::faces` for the back face.
pub const BACK: u8 = 2;

/// Covered texels and their surface samples, as struct-of-arrays.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Texels {
    pub width: u32,
    pub height: u32,
    pub page_count: u32,
    /// Per covered texel: page, and pixel index y·width + x on that page.
    #[serde(with = "crate::encoding::pod_vec")]
    pub page: Vec<u32>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub pixel: Vec<u32>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub instance: Vec<u32>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub triangle: Vec<u32>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub chart: Vec<u32>,
    /// Per covered texel: its samples are `first_sample[i]..first_sample[i + 1]`.
    #[serde(with = "crate::encoding::pod_vec")]
    pub first_sample: Vec<u32>,
    /// Per sample: world position lifted off the surface by `epsilon` along the front face,
    /// shading normal, geometric normal, albedo and two-sidedness.
    #[serde(with = "crate::encoding::pod_vec")]
    pub position: Vec<Vec3>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub normal: Vec<Vec3>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub geometric_normal: Vec<Vec3>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub albedo: Vec<Vec3>,
    pub double_sided: Vec<bool>,
    /// Faces of each sample that receive light: bit 0 the front, bit 1 the back (double-sided
    /// materials only). `direct::seal_closed_faces` clears faces that cannot see any lit surface.
    #[serde(with = "crate::encoding::pod_vec")]
    pub faces: Vec<u8>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub sample_texel: Vec<u32>,
    /// Per sample, with `--footprint on`: its cell's 2×2 strata on the surface, lifted as
    /// `position` is (the sample's own position where a stratum's point misses its chart);
    /// empty where each sample is read at its centre alone.
    #[serde(default, with = "crate::encoding::pod_vec")]
    pub footprint: Vec<[Vec3; FOOTPRINT]>,
    /// Texels touched by more than one chart or instance (should be 0 with generated UVs).
    pub conflicts: u32,
    pub epsilon: f32,
    /// The whole bake's index of sample 0: non-zero in a shard's `subset`, so every sample
    /// keeps the random streams it has in the whole bake.
    #[serde(default)]
    pub sample_base: u32,
}

/// One receiving face of a texel sample, or any point a gather is asked about: where light
/// arrives (already lifted off the surface), the shading and geometric normals of the face, and
/// the key that seeds the receiver's random streams.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Receiver {
    pub position: Vec3,
    pub normal: Vec3,
    pub geometric_normal: Vec3,
    pub key: u32,
    /// The back face of its texel sample (or, at a ray hit, of the surface).
    pub back: bool,
}

impl Receiver {
    /// The same point seen from the other side of its surface, `offset` below it.
    pub fn flipped(self, offset: f32) -> Receiver {
        Receiver {
            position: self.position - offset * self.geometric_normal,
            normal: -self.normal,
            geometric_normal: -self.geometric_normal,
            key: self.key,
            back: !self.back,
        }
    }
}

/// Points of a sample's footprint: its cell's 2×2 strata.
pub const FOOTPRINT: usize = 4;

impl Texels {
    /// The points of sample `s`'s footprint (`footprint`), or its centre alone.
    pub fn footprint_of(&self, s: usize) -> &[Vec3] {
        match self.footprint.get(s) {
            Some(points) => points,
            None => std::slice::from_ref(&self.position[s]),
        }
    }

    /// Receiver `r` of sample `s` moved to each point of the sample's footprint, on `r`'s face.
    pub fn footprint_receivers<'a>(&'a self, s: usize, r: &Receiver) -> impl Iterator<Item = Receiver> + 'a {
        let (r, offset) = (*r, if r.back { 2.0 * self.epsilon } else { 0.0 });
        // A back face lies `offset` below the front, as `Receiver::flipped` puts it.
        self.footprint_of(s).iter().map(move |p| Receiver {
            position: *p + offset * r.geometric_normal,
            ..r
        })
    }

    /// `footprint_receivers` in an array, with how many of its first entries they fill.
    pub fn footprint_array(&self, s: usize, r: &Receiver) -> ([Receiver; FOOTPRINT], usize) {
        let (mut out, mut m) = ([*r; FOOTPRINT], 0);
        for (o, p) in out.iter_mut().zip(self.footprint_receivers(s, r)) {
            (*o, m) = (p, m + 1);
        }
        (out, m)
    }

    /// The positions of `footprint_array`.
    pub fn footprint_positions(&self, s: usize, r: &Receiver) -> ([Vec3; FOOTPRINT], usize) {
        let (points, m) = self.footprint_array(s, r);
        (points.map(|p| p.position), m)
    }

    /// `f` over the receiving faces of sample `s`, summed in face order, with the back face's
    /// part kept apart (zero for single-sided samples).
    pub fn sum_faces(&self, s: usize, mut f: impl FnMut(&Receiver) -> Vec3) -> (Vec3, Vec3) {
        let [sums] = self.sum_faces_each(s, |r| [f(r)]);
        sums
    }

    /// `sum_faces` for `N` estimates at once (`f` gives each face's `N` values): each summed
    /// over the faces on its own.
    pub fn sum_faces_each<const N: usize>(
        &self,
        s: usize,
        mut f: impl FnMut(&Receiver) -> [Vec3; N],
    ) -> [(Vec3, Vec3); N] {
        let mut sums = [(Vec3::ZERO, Vec3::ZERO); N];
        for r in self.receivers(s) {
            for ((sum, back), v) in sums.iter_mut().zip(f(&r)) {
                *sum += v;
                if r.back {
                    *back = v;
                }
            }
        }
        sums
    }

    /// Receiving faces over every sample (what one estimate per face costs).
    pub fn face_count(&self) -> u64 {
        self.faces.iter().map(|f| f.count_ones() as u64).sum()
    }

    /// The receiving faces of sample `s`: the front, and the back of double-sided materials
    /// (engines read one lightmap for both faces). The k-th present face is keyed 2·s + k, s
    /// counted over the whole bake (`sample_base` + s).
    pub fn receivers(&self, s: usize) -> impl Iterator<Item = Receiver> + use<> {
        let front = Receiver {
            position: self.position[s],
            normal: self.normal[s],
            geometric_normal: self.geometric_normal[s],
            key: 0,
            back: false,
        };
        let faces = self.faces[s];
        let back = (faces & BACK != 0).then(|| front.flipped(2.0 * self.epsilon));
        let front = (faces & FRONT != 0).then_some(front);
        let global = self.sample_base + s as u32;
        front.into_iter().chain(back).enumerate().map(move |(k, r)| Receiver {
            key: 2 * global + k as u32,
            ..r
        })
    }

    pub fn texel_count(&self) -> usize {
        self.page.len()
    }

    pub fn sample_count(&self) -> usize {
        self.position.len()
    }

    /// Texels `range` and their samples, as a `Texels` of their own whose samples keep their
    /// keys (`sample_base`): what one shard lights.
    pub fn subset(&self, range: std::ops::Range<usize>) -> Texels {
        let (s0, s1) = (
            self.first_sample[range.start] as usize,
            self.first_sample[range.end] as usize,
        );
        let per_texel = |v: &[u32]| v[range.clone()].to_vec();
        Texels {
            width: self.width,
            height: self.height,
            page_count: self.page_count,
            page: per_texel(&self.page),
            pixel: per_texel(&self.pixel),
            instance: per_texel(&self.instance),
            triangle: per_texel(&self.triangle),
            chart: per_texel(&self.chart),
            first_sample: self.first_sample[range.start..=range.end]
                .iter()
                .map(|f| f - s0 as u32)
                .collect(),
            position: self.position[s0..s1].to_vec(),
            normal: self.normal[s0..s1].to_vec(),
            geometric_normal: self.geometric_normal[s0..s1].to_vec(),
            albedo: self.albedo[s0..s1].to_vec(),
            double_sided: self.double_sided[s0..s1].to_vec(),
            faces: self.faces[s0..s1].to_vec(),
            sample_texel: self.sample_texel[s0..s1]
                .iter()
                .map(|t| t - range.start as u32)
                .collect(),
            footprint: self.footprint.get(s0..s1).map_or_else(Vec::new, <[_]>::to_vec),
            conflicts: 0,
            epsilon: self.epsilon,
            sample_base: self.sample_base + s0 as u32,
        }
    }

    /// Averages per-sample values into per-texel values.
    pub fn resolve(&self, samples: &[Vec3]) -> Vec<Vec3> {
        (0..self.texel_count())
            .into_par_iter()
            .map(|i| {
                let (a, b) = (self.first_sample[i] as usize, self.first_sample[i + 1] as usize);
                let sum: Vec3 = samples[a..b].iter().copied().sum();
                sum / (b - a).max(1) as f32
            })
            .collect()
    }
}

/// One (texel, triangle) overlap found by the rasterizer.
#[derive(Clone, Copy)]
struct Claim {
    key: u64,
    dist2: f32,
    instance: u32,
    triangle: u32,
}

/// Rasterizes every instance's charts into texels, with `k × k` samples per texel, each read
/// at its centre.
pub fn rasterize(scene: &Scene, atlas: &Atlas, supersample: u32) -> Texels {
    rasterize_with(scene, atlas, supersample, false)
}

/// `rasterize`, with each sample's footprint points where `footprint` is set.
pub fn rasterize_with(scene: &Scene, atlas: &Atlas, supersample: u32, footprint: bool) -> Texels {
    let (w, h) = (atlas.width, atlas.height);
    let page_texels = w as u64 * h as u64;
    let claims = claims(atlas);
    // Group boundaries: each texel's claims.
    let mut groups: Vec<(usize, usize)> = Vec::new();
    let mut start = 0;
    for k in 1..=claims.len() {
        if k == claims.len() || claims[k].key != claims[start].key {
            groups.push((start, k));
            start = k;
        }
    }
    let sampler = Sampler {
        scene,
        atlas,
        epsilon: scene.surface_epsilon(),
        k: supersample.max(1),
        footprint,
    };
    // Each block of texels is sampled into a `Texels` of its own; the blocks join in order.
    let blocks: Vec<Texels> = groups
        .par_chunks(2048)
        .map(|block| {
            let mut t = Texels::default();
            for &(a, b) in block {
                sampler.texel(&claims[a..b], page_texels, &mut t);
            }
            t
        })
        .collect();
    let mut t = Texels {
        width: w,
        height: h,
        page_count: atlas.page_count,
        epsilon: sampler.epsilon,
        ..Default::default()
    };
    t.reserve(
        blocks.iter().map(|b| b.page.len()).sum(),
        blocks.iter().map(|b| b.position.len()).sum(),
    );
    for b in blocks {
        t.append(b);
    }
    t.first_sample.push(t.position.len() as u32);
    t
}

/// Every (texel, triangle) overlap of every instance's charts, in a deterministic order: by
/// texel, then nearest triangle first, then instance and triangle (no two claims tie, so the
/// order does not depend on how the work was split).
fn claims(atlas: &Atlas) -> Vec<Claim> {
    let (w, h) = (atlas.width, atlas.height);
    let page_texels = w as u64 * h as u64;
    let triangles: Vec<(u32, u32)> = (0..atlas.instances.len() as u32)
        .flat_map(|i| (0..atlas.instances[i as usize].triangles.len() as u32).map(move |t| (i, t)))
        .collect();
    let mut claims = triangles
        .par_iter()
        .fold(Vec::new, |mut out: Vec<Claim>, &(i, t)| {
            let page = atlas.instances[i as usize].page as u64;
            let tri = atlas.texel_triangle(i as usize, t as usize);
            raster::for_each_texel(tri, w, h, |x, y| {
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                out.push(Claim {
                    key: page * page_texels + (y * w + x) as u64,
                    dist2: raster::distance_squared(centre, tri),
                    instance: i,
                    triangle: t,
                });
            });
            out
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    // A distance is never negative, so its bits order as `total_cmp` does.
    claims.par_sort_unstable_by_key(|c| (c.key, c.dist2.to_bits(), c.instance, c.triangle));
    claims
}

/// What sampling a texel needs from the scene and the atlas.
struct Sampler<'a> {
    scene: &'a Scene,
    atlas: &'a Atlas,
    epsilon: f32,
    /// k × k samples per texel.
    k: u32,
    /// Whether each sample gets its footprint's points.
    footprint: bool,
}

impl Sampler<'_> {
    fn chart_of(&self, c: &Claim) -> u32 {
        self.atlas.instances[c.instance as usize].triangle_chart[c.triangle as usize]
    }

    /// The texel of `cands` (its claims, nearest first) and its samples, appended to `t`.
    fn texel(&self, cands: &[Claim], page_texels: u64, t: &mut Texels) {
        let (atlas, k) = (self.atlas, self.k);
        let owner = cands[0];
        let owner_chart = self.chart_of(&owner);
        // Only candidates of the owning chart, so a texel never mixes surfaces.
        let own = || {
            cands
                .iter()
                .filter(move |c| c.instance == owner.instance && self.chart_of(c) == owner_chart)
        };
        let conflict = own().count() != cands.len();
        let pixel = (owner.key % page_texels) as u32;
        let (x, y) = ((pixel % atlas.width) as f32, (pixel / atlas.width) as f32);
        let texel = t.page.len() as u32;
        t.page.push((owner.key / page_texels) as u32);
        t.pixel.push(pixel);
        t.instance.push(owner.instance);
        t.triangle.push(owner.triangle);
        t.chart.push(owner_chart);
        t.conflicts += conflict as u32;
        t.first_sample.push(t.position.len() as u32);
        let first = t.position.len();
        // The surface point of the chart at page coordinates `p`, if any.
        let on_chart = |p: Vec2| {
            own().find_map(|c| {
                let tri = atlas.texel_triangle(c.instance as usize, c.triangle as usize);
                raster::barycentric(p, tri)
                    .filter(|w| raster::inside(*w))
                    .map(|w| (c, w.max(Vec3::ZERO) / w.max(Vec3::ZERO).element_sum()))
            })
        };
        let cell = 1.0 / k as f32;
        for sy in 0..k {
            for sx in 0..k {
                let p = Vec2::new(x + (sx as f32 + 0.5) * cell, y + (sy as f32 + 0.5) * cell);
                if let Some((c, w)) = on_chart(p) {
                    self.push_sample(c, w, texel, t);
                    if self.footprint {
                        let own = *t.position.last().expect("just pushed");
                        let points = std::array::from_fn(|j| {
                            let d = Vec2::new((j % 2) as f32 - 0.5, (j / 2) as f32 - 0.5) * (0.5 * cell);
                            on_chart(p + d).map_or(own, |(c, w)| self.surface_point(c, w))
                        });
                        t.footprint.push(points);
                    }
                }
            }
        }
        if t.position.len() > first {
            return;
        }
        // No sample point lies on the chart: the texel stands for the part of its square the
        // chart covers, so it is sampled at that part's centroid. The point nearest the centre,
        // on the chart's edge, would sit in the corner itself where that edge is a contact,
        // where the estimators' near field fails.
        let (mut area, mut moment) = (0.0f32, Vec2::ZERO);
        for c in own() {
            let tri = atlas.texel_triangle(c.instance as usize, c.triangle as usize);
            if let Some((a, centroid)) = raster::clip_to_square(x, y, tri) {
                area += a;
                moment += a * centroid;
            }
        }
        let target = if area > 0.0 {
            moment / area
        } else {
            Vec2::new(x + 0.5, y + 0.5)
        };
        // The centroid of a non-convex cover may miss it: the nearest point of the nearest
        // triangle then.
        let (c, w) = own()
            .map(|c| {
                let tri = atlas.texel_triangle(c.instance as usize, c.triangle as usize);
                (
                    c,
                    raster::closest_barycentric(target, tri),
                    raster::distance_squared(target, tri),
                )
            })
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .map(|(c, w, _)| (c, w))
            .unwrap_or((&owner, Vec3::new(1.0, 0.0, 0.0)));
        self.push_sample(c, w, texel, t);
        if self.footprint {
            // The point stands for the part of the square the chart covers: its footprint.
            t.footprint.push([*t.position.last().expect("just pushed"); FOOTPRINT]);
        }
    }

    /// The lifted surface point of claim `c` at barycentrics `bary_gltf`, as `push_sample`
    /// places a sample.
    fn surface_point(&self, c: &Claim, bary_gltf: Vec3) -> Vec3 {
        let inst = &self.scene.instances[c.instance as usize];
        let w = inst.bary_from_gltf_order(bary_gltf);
        let (position, _, geometric_normal) = inst.shape(c.triangle as usize, w);
        position + self.epsilon * geometric_normal
    }

    /// The surface sample of claim `c` at barycentrics `bary_gltf` (glTF vertex order), of
    /// texel `texel`, appended to `t`.
    fn push_sample(&self, c: &Claim, bary_gltf: Vec3, texel: u32, t: &mut Texels) {
        // Unwrapping keeps triangle order, and xref maps the output vertices of atlas triangle
        // t onto the glTF-order vertices of instance triangle t.
        let inst = &self.scene.instances[c.instance as usize];
        let w = inst.bary_from_gltf_order(bary_gltf);
        let s = inst.surface(&self.scene.materials, c.triangle as usize, w);
        t.position.push(s.position + self.epsilon * s.geometric_normal);
        t.normal.push(s.normal);
        t.geometric_normal.push(s.geometric_normal);
        t.albedo.push(s.albedo);
        t.double_sided.push(s.double_sided);
        t.faces.push(if s.double_sided { FRONT | BACK } else { FRONT });
        t.sample_texel.push(texel);
    }
}

impl Texels {
    /// Room for `texels` more texels and `samples` more samples.
    fn reserve(&mut self, texels: usize, samples: usize) {
        for v in [
            &mut self.page,
            &mut self.pixel,
            &mut self.instance,
            &mut self.triangle,
            &mut self.chart,
        ] {
            v.reserve(texels);
        }
        self.first_sample.reserve(texels + 1);
        for v in [
            &mut self.position,
            &mut self.normal,
            &mut self.geometric_normal,
            &mut self.albedo,
        ] {
            v.reserve(samples);
        }
        self.double_sided.reserve(samples);
        self.faces.reserve(samples);
        self.sample_texel.reserve(samples);
    }

    /// `other`'s texels and samples after these (its sample and texel indices moved past
    /// ours); both without the closing `first_sample`.
    fn append(&mut self, other: Texels) {
        let (texels, samples) = (self.page.len() as u32, self.position.len() as u32);
        self.page.extend_from_slice(&other.page);
        self.pixel.extend_from_slice(&other.pixel);
        self.instance.extend_from_slice(&other.instance);
        self.triangle.extend_from_slice(&other.triangle);
        self.chart.extend_from_slice(&other.chart);
        self.first_sample.extend(other.first_sample.iter().map(|f| f + samples));
        self.position.extend_from_slice(&other.position);
        self.normal.extend_from_slice(&other.normal);
        self.geometric_normal.extend_from_slice(&other.geometric_normal);
        self.albedo.extend_from_slice(&other.albedo);
        self.double_sided.extend_from_slice(&other.double_sided);
        self.faces.extend_from_slice(&other.faces);
        self.sample_texel.extend(other.sample_texel.iter().map(|s| s + texels));
        self.footprint.extend_from_slice(&other.footprint);
        self.conflicts += other.conflicts;
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::testing::{self, MeshData, SceneBuilder, SynthLight};

    /// A 1 m square at y = 0, facing up, double-sided or not, baked at 32 texels per metre.
    fn square(double_sided: bool) -> (Scene, Atlas) {
        square_at(double_sided, 32.0)
    }

    fn square_at(double_sided: bool, density: f32) -> (Scene, Atlas) {
        let mut b = SceneBuilder::new();
        let m = b.material("grey", Vec3::splat(0.5), double_sided);
        b.object(
            "square",
            MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.5, 0.0, 0.0)),
            m,
        );
        b.light(SynthLight::Directional {
            direction: Vec3::NEG_Y,
            illuminance: 1.0,
            color: Vec3::ONE,
        });
        let scene = testing::load_builder(&b, "square.glb");
        let settings = crate::BakeSettings {
            resolution: 64,
            texel_density: Some(density),
            ..crate::BakeSettings::default()
        };
        let atlas = crate::unwrap::unwrap(&scene, &settings).unwrap();
        (scene, atlas)
    }

    #[test]
    fn texels_cover_the_surface_and_lie_on_it() {
        let (scene, atlas) = square(false);
        let t = rasterize(&scene, &atlas, 1);
        // 32² texels inside, at most one ring more from conservative coverage.
        let n = t.texel_count();
        assert!((32 * 32..=34 * 34).contains(&n), "{n} texels");
        for s in 0..t.sample_count() {
            let p = t.position[s];
            assert!(p.x.abs() <= 0.5 + 1e-4 && p.z.abs() <= 0.5 + 1e-4, "{p} off the square");
            assert!((p.y - t.epsilon).abs() < 1e-6, "lifted by epsilon: {p}");
            assert_eq!(t.normal[s], Vec3::Y);
            assert_eq!(t.faces[s], FRONT);
        }
    }

    /// A texel whose centre lies off its chart stands for the part of its square the chart
    /// covers, and is sampled at that part's centroid, not on the chart's edge (where a contact
    /// would put it in the corner itself). Oracle: the mean world position of a 64×64 grid of
    /// points over the texel square that fall on the chart.
    #[test]
    fn texels_off_their_chart_are_sampled_at_the_centroid_of_what_it_covers() {
        // 31.3 texels per metre: the square's edges cut texels.
        let (scene, atlas) = square_at(false, 31.3);
        let t = rasterize(&scene, &atlas, 1);
        let inst = &scene.instances[0];
        let tris: Vec<[Vec2; 3]> = (0..inst.triangles.len()).map(|k| atlas.texel_triangle(0, k)).collect();
        let world = |p: Vec2| -> Option<Vec3> {
            tris.iter().enumerate().find_map(|(k, tri)| {
                raster::barycentric(p, *tri)
                    .filter(|w| raster::inside(*w))
                    .map(|w| inst.surface(&scene.materials, k, inst.bary_from_gltf_order(w)).position)
            })
        };
        let mut checked = 0;
        for i in 0..t.texel_count() {
            let (x, y) = ((t.pixel[i] % t.width) as f32, (t.pixel[i] / t.width) as f32);
            if world(Vec2::new(x + 0.5, y + 0.5)).is_some() {
                continue;
            }
            let (mut sum, mut n) = (Vec3::ZERO, 0);
            for j in 0..64 {
                for k in 0..64 {
                    let p = Vec2::new(x + (k as f32 + 0.5) / 64.0, y + (j as f32 + 0.5) / 64.0);
                    if let Some(w) = world(p) {
                        sum += w;
                        n += 1;
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let sample = t.position[t.first_sample[i] as usize] - t.epsilon * Vec3::Y;
            // Within a fiftieth of a texel (the grid's resolution), and off the edge.
            let texel = 1.0 / 31.3;
            assert!(
                (sample - sum / n as f32).length() < texel / 50.0,
                "texel {i}: {sample} vs {}",
                sum / n as f32
            );
            assert!(
                0.5 - sample.x.abs().max(sample.z.abs()) > texel / 200.0,
                "texel {i}: {sample} on the edge"
            );
            checked += 1;
        }
        // The chart starts on a texel boundary, so its two far sides cut 31 texels each.
        assert!(checked >= 2 * 31, "{checked} texels off the chart");
    }

    #[test]
    fn double_sided_samples_receive_on_both_faces_with_their_own_keys() {
        let (scene, atlas) = square(true);
        let t = rasterize(&scene, &atlas, 1);
        let s = t.sample_count() / 2;
        let r: Vec<Receiver> = t.receivers(s).collect();
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].key, r[1].key), (2 * s as u32, 2 * s as u32 + 1));
        assert_eq!(r[1].normal, -r[0].normal);
        assert!((r[0].position.y - r[1].position.y - 2.0 * t.epsilon).abs() < 1e-6);
        // A sample with only its back face keeps key 2s: faces are keyed as they are present.
        let mut back_only = t.clone();
        back_only.faces[s] = BACK;
        let r: Vec<Receiver> = back_only.receivers(s).collect();
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].key, r[0].normal), (2 * s as u32, -Vec3::Y));
    }
}
