//! An eight-wide BVH for the CPU's rays, collapsed from obvhs's BVH2 build, with its builder and
//! its traversal.
//!
//! A node holds its eight children's boxes as structure-of-arrays, so one ray tests all eight
//! in one pass of eight lanes ([`crate::lanes`]); a leaf holds up to eight triangles the same
//! way (v₀, e₁ = v₁ − v₀, e₂ = v₂ − v₀), tested by one Möller–Trumbore in the lanes. obvhs's
//! compressed wide BVH decodes its quantized boxes byte by byte and tests a leaf's triangles
//! one call at a time; here a small scene is a node or two and a few leaf tests.
//!
//! A [`Fan`] of rays that share their origin (a texel's bounce rays) is traced the other way
//! round, a ray a lane: each box and each triangle is tested against all of them at once, and
//! the triangle test's terms that depend on the origin alone (o − v₀, q = (o − v₀) × e₁ and
//! e₂·q) are computed once for the fan.
//!
//! Every lane kind computes the same IEEE operations, and of two hits at the same distance the
//! lower triangle index wins, so a query's answer depends neither on the lanes nor on the
//! order the traversal visits nodes in.
//!
//! The files: `build` (the collapse from obvhs's BVH2) and `traverse` (the queries).

mod build;
mod traverse;

use glam::Vec3;

/// A child index with this bit set is a leaf.
const LEAF: u32 = 1 << 31;
/// Subtrees of at most this many triangles become one leaf.
const LEAF_MAX: u32 = 8;
/// Barycentric slack of the triangle test: a ray through the edge two triangles share hits both,
/// so rays never slip through the diagonal of a quad.
pub const EDGE: f32 = 1e-6;
/// Direction components smaller than this are this (positive) in the box test, so no box
/// distance is 0·∞.
const TINY: f32 = 1e-20;
/// Traversal stacks up to this many entries live on the call stack.
const INLINE_STACK: usize = 64;

#[repr(C, align(32))]
#[derive(Clone, Copy)]
struct Node {
    /// The children's boxes: lo x, y, z then hi x, y, z, a child a lane.
    bounds: [[f32; 8]; 6],
    child: [u32; 8],
    /// Bit c set where child c exists.
    valid: u32,
}

#[repr(C, align(32))]
#[derive(Clone, Copy)]
struct Leaf {
    /// v₀, e₁ and e₂ per axis, a triangle a lane; empty lanes are zero (det = 0, never hit).
    v0: [[f32; 8]; 3],
    e1: [[f32; 8]; 3],
    e2: [[f32; 8]; 3],
    /// e₂ × e₁: Möller–Trumbore's determinant e₁·(d × e₂) is d·(e₂ × e₁), one dot a ray.
    m: [[f32; 8]; 3],
    /// The triangle's index in the build's input.
    triangle: [u32; 8],
}

pub struct WideBvh {
    nodes: Vec<Node>,
    leaves: Vec<Leaf>,
    /// The most entries the traversal stack can hold: 7 per level below the root, plus one.
    stack: usize,
}

/// Up to eight segments origin + t·dir\[l\], t in [t_min, t_max], that share their origin (a
/// texel's bounce rays): traced together, a ray a lane, so the terms of the triangle test that
/// depend on the origin alone are computed once for all of them.
#[derive(Clone, Copy, Debug)]
pub struct Fan {
    pub origin: Vec3,
    /// Per axis, each segment's direction component (the lanes' layout).
    pub dirs: [[f32; 8]; 3],
    /// Bit l set where segment l is traced.
    pub active: u32,
    pub t_min: f32,
    pub t_max: f32,
}

impl Fan {
    /// Segment `l`'s direction.
    pub fn dir(&self, l: usize) -> Vec3 {
        Vec3::new(self.dirs[0][l], self.dirs[1][l], self.dirs[2][l])
    }
}

/// The closest triangle a segment meets: origin + t·dir = (1 − u − v)·v₀ + u·v₁ + v·v₂.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub triangle: u32,
    pub u: f32,
    pub v: f32,
}

/// A ray segment origin + t·dir, t in [t_min, t_max].
#[derive(Clone, Copy, Debug)]
pub struct Segment {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;
    use obvhs::bvh2::node::Bvh2Node;

    use obvhs::aabb::Aabb;
    use obvhs::bvh2::Bvh2;
    use obvhs::triangle::Triangle;

    use super::traverse::ClosestFan;
    use super::*;
    use crate::lanes;

    /// Möller–Trumbore one triangle at a time, with the lanes' operation order: the oracle.
    fn brute_force(tris: &[Triangle], s: &Segment) -> Option<TriangleHit> {
        let (o, d) = (Vec3A::from(s.origin), Vec3A::from(s.dir));
        let dot = |a: Vec3A, b: Vec3A| a.x * b.x + a.y * b.y + a.z * b.z;
        let cross =
            |a: Vec3A, b: Vec3A| Vec3A::new(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
        let mut best: Option<TriangleHit> = None;
        for (i, tri) in tris.iter().enumerate() {
            let (e1, e2) = (tri.v1 - tri.v0, tri.v2 - tri.v0);
            let tv = o - tri.v0;
            let (q, r) = (cross(tv, e1), cross(e2, tv));
            let det = dot(d, cross(e2, e1));
            let inv = 1.0 / det;
            let u = dot(d, r) * inv;
            let v = dot(d, q) * inv;
            let t = dot(e2, q) * inv;
            let hit = det.abs() >= f32::MIN_POSITIVE
                && (-EDGE..=1.0 + EDGE).contains(&u)
                && v >= -EDGE
                && u + v <= 1.0 + EDGE
                && t >= s.t_min
                && t <= s.t_max;
            if hit && best.is_none_or(|b| t < b.t) {
                best = Some(TriangleHit {
                    t,
                    triangle: i as u32,
                    u,
                    v,
                });
            }
        }
        best
    }

    /// A room (the point-lit test room) plus a soup of small random triangles inside it.
    fn scene_triangles_with_soup() -> Vec<Triangle> {
        let scene = crate::testing::load_builder(&crate::testing::point_lit_room(), "room.glb");
        let mut tris = super::super::scene_triangles(&scene);
        let mut random = crate::testing::uniforms(7);
        for _ in 0..3000 {
            let c = Vec3A::new(random(), random(), random()) * 4.0 - Vec3A::splat(2.0);
            let mut corner = || c + Vec3A::new(random(), random(), random()) * 0.3;
            tris.push(Triangle {
                v0: corner(),
                v1: corner(),
                v2: corner(),
            });
        }
        tris
    }

    fn segments(tris: &[Triangle], n: usize) -> Vec<Segment> {
        let mut aabb = Aabb::empty();
        for t in tris {
            aabb.extend(t.v0).extend(t.v1).extend(t.v2);
        }
        let mut random = crate::testing::uniforms(99);
        (0..n)
            .map(|i| {
                let f = Vec3A::new(random(), random(), random());
                let origin = Vec3::from(aabb.min + f * aabb.diagonal());
                let mut dir = Vec3::new(random(), random(), random()) - 0.5;
                // Every eighth ray runs along an axis plane, with a zero (or −0.0) component.
                if i % 8 == 0 {
                    dir[i % 3] = if i % 16 == 0 { 0.0 } else { -0.0 };
                }
                Segment {
                    origin,
                    dir: dir.normalize(),
                    t_min: if i % 2 == 0 { 0.0 } else { 0.01 },
                    t_max: if i % 3 == 0 { 1.5 } else { f32::INFINITY },
                }
            })
            .collect()
    }

    fn built(tris: &[Triangle]) -> WideBvh {
        WideBvh::build(&super::super::shared_build(tris), tris)
    }

    /// The closest hit and the any-hit answer are the brute force's, bit for bit: the same
    /// triangle (the lowest index of equal t) at the same t, u and v.
    #[test]
    fn the_wide_bvh_finds_what_testing_every_triangle_finds() {
        let tris = scene_triangles_with_soup();
        let bvh = built(&tris);
        assert!(
            bvh.nodes.len() > 50,
            "{} nodes: the soup should make a deep tree",
            bvh.nodes.len()
        );
        let (mut hits, mut misses) = (0, 0);
        for s in segments(&tris, 20_000) {
            let expected = brute_force(&tris, &s);
            assert_eq!(bvh.closest(s), expected, "{s:?}");
            assert_eq!(bvh.occluded(s), expected.is_some(), "{s:?}");
            if expected.is_some() { hits += 1 } else { misses += 1 }
        }
        assert!(hits > 5_000 && misses > 1_000, "{hits} hits, {misses} misses");
    }

    /// Fans of up to eight rays from one origin, from the segments' origins and directions,
    /// with some lanes left out.
    fn fans(tris: &[Triangle], n: usize) -> Vec<Fan> {
        let segments = segments(tris, 8 * n);
        segments
            .chunks(8)
            .enumerate()
            .map(|(i, chunk)| Fan {
                origin: chunk[0].origin,
                dirs: std::array::from_fn(|a| std::array::from_fn(|l| chunk[l].dir[a])),
                // Every lane, then every other, then the first three, then none.
                active: [0xff, 0x55, 0x07, 0x00][i % 4],
                t_min: chunk[0].t_min,
                t_max: chunk[0].t_max,
            })
            .collect()
    }

    /// A fan's hits are `closest`'s for each of its rays alone, bit for bit, on every lane
    /// kind, and its left-out lanes hit nothing.
    #[test]
    fn a_fan_of_rays_finds_what_each_ray_finds_alone() {
        let tris = scene_triangles_with_soup();
        let bvh = built(&tris);
        let mut hits = 0;
        for fan in fans(&tris, 4_000) {
            let found = bvh.closest_fan(&fan);
            let on_baseline = lanes::baseline(ClosestFan { bvh: &bvh, fan: &fan });
            for l in 0..8 {
                let alone = (fan.active >> l & 1 != 0)
                    .then(|| {
                        bvh.closest(Segment {
                            origin: fan.origin,
                            dir: fan.dir(l),
                            t_min: fan.t_min,
                            t_max: fan.t_max,
                        })
                    })
                    .flatten();
                assert_eq!(found[l], alone, "lane {l} of {fan:?}");
                assert_eq!(on_baseline[l], alone, "lane {l} of {fan:?} on the baseline lanes");
                hits += usize::from(alone.is_some());
            }
        }
        assert!(hits > 5_000, "{hits} hits");
    }

    /// A BVH2 leaf of many triangles becomes nested leaves of eight.
    #[test]
    fn a_large_leaf_is_split_into_leaves_of_eight() {
        let tris = scene_triangles_with_soup()[..100].to_vec();
        let mut aabb = Aabb::empty();
        for t in &tris {
            aabb.extend(t.v0).extend(t.v1).extend(t.v2);
        }
        let bvh2 = Bvh2 {
            nodes: vec![Bvh2Node::new(aabb, tris.len() as u32, 0)],
            primitive_indices: (0..tris.len() as u32).collect(),
            ..Default::default()
        };
        let bvh = WideBvh::build(&bvh2, &tris);
        assert_eq!(bvh.leaves.len(), 100usize.div_ceil(8), "leaves of 8, the last of 4");
        for s in segments(&tris, 5_000) {
            assert_eq!(bvh.closest(s), brute_force(&tris, &s), "{s:?}");
        }
    }

    /// Every lane kind gives the same answers (the bake does not depend on the CPU's).
    #[test]
    fn every_lane_kind_traces_the_same_hits() {
        let tris = scene_triangles_with_soup();
        let bvh = built(&tris);
        for s in segments(&tris, 5_000) {
            let base = bvh.closest_on::<wide::f32x8>(s);
            assert_eq!(bvh.closest(s), base, "{s:?} on {}", lanes::kind());
            assert_eq!(bvh.occluded(s), bvh.occluded_on::<wide::f32x8>(s));
        }
    }

    /// Rays through the edge two triangles share hit one of them: the triangle test's slack
    /// and the boxes' padding let no ray slip between them.
    #[test]
    fn rays_through_a_shared_edge_hit() {
        let tris = [
            Triangle {
                v0: Vec3A::new(-1.0, 0.0, -1.0),
                v1: Vec3A::new(1.0, 0.0, -1.0),
                v2: Vec3A::new(1.0, 0.0, 1.0),
            },
            Triangle {
                v0: Vec3A::new(-1.0, 0.0, -1.0),
                v1: Vec3A::new(1.0, 0.0, 1.0),
                v2: Vec3A::new(-1.0, 0.0, 1.0),
            },
        ];
        let bvh = built(&tris);
        for k in 0..32 {
            let c = -1.0 + (k as f32 + 0.5) / 16.0;
            let s = Segment {
                origin: Vec3::new(c, 2.0, c),
                dir: Vec3::new(0.0, -1.0, -5.96e-8),
                t_min: 0.0,
                t_max: f32::INFINITY,
            };
            assert!(bvh.closest(s).is_some(), "ray {k} misses both triangles");
            assert!(bvh.occluded(s), "ray {k} is unoccluded");
        }
    }
}
