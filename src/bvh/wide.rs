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

use glam::Vec3;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::triangle::Triangle;

use crate::lanes::{self, Lanes, WithLanes};

/// A child index with this bit set is a leaf.
const LEAF: u32 = 1 << 31;
/// Subtrees of at most this many triangles become one leaf.
const LEAF_MAX: u32 = 8;
/// Barycentric slack of the triangle test: a ray through the edge two triangles share hits both,
/// so rays never slip through the diagonal of a quad.
const EDGE: f32 = 1e-6;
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

impl WideBvh {
    /// Collapses `bvh2` (built over `tris`) top-down: each node opens its largest child until it
    /// has eight, and every subtree of at most `LEAF_MAX` triangles becomes a leaf.
    pub fn build(bvh2: &Bvh2, tris: &[Triangle]) -> Self {
        let mut out = WideBvh {
            nodes: Vec::new(),
            leaves: Vec::new(),
            stack: 1,
        };
        if tris.is_empty() || bvh2.nodes.is_empty() {
            return out;
        }
        let counts = subtree_counts(bvh2);
        let root = bvh2.nodes[0].aabb();
        let pad = 2e-6 * root.diagonal().max_element().max(f32::MIN_POSITIVE);
        let mut work = vec![(0usize, 0usize, 1usize)];
        out.nodes.push(empty_node());
        let mut depth = 1;
        while let Some((b, w, level)) = work.pop() {
            depth = depth.max(level);
            let kids = open(bvh2, &counts, b);
            for (slot, &k) in kids.iter().enumerate() {
                let node = &bvh2.nodes[k];
                let child = if counts[k] <= LEAF_MAX || node.is_leaf() {
                    let mut prims = Vec::with_capacity(counts[k] as usize);
                    collect(bvh2, k, &mut prims);
                    out.leaves_for(&prims, tris, pad, level + 1, &mut depth)
                } else {
                    out.nodes.push(empty_node());
                    work.push((k, out.nodes.len() - 1, level + 1));
                    (out.nodes.len() - 1) as u32
                };
                out.nodes[w].set(slot, node.aabb(), pad, child);
            }
        }
        out.stack = 7 * depth + 1;
        out
    }

    /// A leaf over `prims`, or over more than eight a node of leaves (nested as needed).
    fn leaves_for(&mut self, prims: &[u32], tris: &[Triangle], pad: f32, level: usize, depth: &mut usize) -> u32 {
        if prims.len() <= 8 {
            self.leaves.push(leaf(prims, tris));
            return LEAF | (self.leaves.len() - 1) as u32;
        }
        *depth = (*depth).max(level);
        self.nodes.push(empty_node());
        let w = self.nodes.len() - 1;
        let chunk = prims.len().div_ceil(8).next_power_of_two().max(8);
        for (slot, part) in prims.chunks(chunk).enumerate() {
            let mut aabb = Aabb::empty();
            for &p in part {
                let t = &tris[p as usize];
                aabb.extend(t.v0).extend(t.v1).extend(t.v2);
            }
            let child = self.leaves_for(part, tris, pad, level + 1, depth);
            self.nodes[w].set(slot, &aabb, pad, child);
        }
        w as u32
    }

    /// The closest triangle on `s`; of equal t, the lowest index.
    #[inline]
    pub fn closest(&self, s: Segment) -> Option<TriangleHit> {
        lanes::dispatch(Closest { bvh: self, s })
    }

    /// The closest triangle on each of up to eight segments from one origin (`fan`), as
    /// `closest` gives it for each alone, bit for bit.
    #[inline]
    pub fn closest_fan(&self, fan: &Fan) -> [Option<TriangleHit>; 8] {
        lanes::dispatch(ClosestFan { bvh: self, fan })
    }

    /// `closest_fan` on lanes `L`, for a caller already on them (inside `lanes::dispatch`).
    #[inline(always)]
    pub fn closest_fan_on<L: Lanes>(&self, fan: &Fan) -> [Option<TriangleHit>; 8] {
        ClosestFan { bvh: self, fan }.run::<L>()
    }

    /// True when any triangle lies on `s`.
    #[inline]
    pub fn occluded(&self, s: Segment) -> bool {
        lanes::dispatch(Occluded { bvh: self, s })
    }

    /// True when `triangle` holds for a triangle in a box `boxes` accepts: a query by volume.
    /// `boxes` gets each child box's corners (lo, hi); `triangle` a triangle's index.
    pub fn any_triangle(
        &self,
        mut boxes: impl FnMut(Vec3, Vec3) -> bool,
        mut triangle: impl FnMut(u32) -> bool,
    ) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let mut storage = Stack::new();
        let stack = storage.slice(self.stack);
        stack[0] = 0u32;
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let mut valid = node.valid;
            while valid != 0 {
                let c = valid.trailing_zeros() as usize;
                valid &= valid - 1;
                let b = &node.bounds;
                let lo = Vec3::new(b[0][c], b[1][c], b[2][c]);
                let hi = Vec3::new(b[3][c], b[4][c], b[5][c]);
                if !boxes(lo, hi) {
                    continue;
                }
                let child = node.child[c];
                if child & LEAF == 0 {
                    stack[top] = child;
                    top += 1;
                    continue;
                }
                let leaf = &self.leaves[(child & !LEAF) as usize];
                if leaf.triangle.iter().any(|&t| t != u32::MAX && triangle(t)) {
                    return true;
                }
            }
        }
        false
    }

    /// `closest` on the given lanes (tests compare the kinds).
    #[cfg(test)]
    pub(crate) fn closest_on<L: Lanes>(&self, s: Segment) -> Option<TriangleHit> {
        Closest { bvh: self, s }.run::<L>()
    }

    /// `occluded` on the given lanes.
    #[cfg(test)]
    pub(crate) fn occluded_on<L: Lanes>(&self, s: Segment) -> bool {
        Occluded { bvh: self, s }.run::<L>()
    }

    /// Walks the tree for `s`. `leaf_hit` gets each leaf's hits and triangles and returns the
    /// new far end of the segment, or `None` to stop.
    #[inline(always)]
    fn traverse<L: Lanes, const SORTED: bool>(
        &self,
        s: &Segment,
        mut leaf_hit: impl FnMut(&LeafHits, &[u32; 8]) -> Option<f32>,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let mut storage = Stack::new();
        let stack = storage.slice(self.stack);
        let ray = Ray::<L>::new(s);
        let mut far = s.t_max;
        stack[0] = (0, s.t_min);
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (child, near) = stack[top];
            if near > far {
                continue;
            }
            if child & LEAF != 0 {
                let leaf = &self.leaves[(child & !LEAF) as usize];
                let hits = ray.leaf(leaf, far);
                if hits.bits != 0 {
                    match leaf_hit(&hits, &leaf.triangle) {
                        Some(f) => far = f,
                        None => return,
                    }
                }
                continue;
            }
            let node = &self.nodes[child as usize];
            let (mut bits, near) = ray.node(node, far);
            let first = top;
            while bits != 0 {
                let c = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                stack[top] = (node.child[c], near[c]);
                top += 1;
            }
            if SORTED {
                nearest_on_top(&mut stack[first..top]);
            }
        }
    }
}

/// Sorts a node's pushed (child, entry distance) pairs nearest last, so the nearest is popped
/// first: the closest hit is found early and prunes the rest (an insertion sort: at most 8).
#[inline(always)]
fn nearest_on_top(pushed: &mut [(u32, f32)]) {
    for i in 1..pushed.len() {
        let mut j = i;
        while j > 0 && pushed[j - 1].1 < pushed[j].1 {
            pushed.swap(j - 1, j);
            j -= 1;
        }
    }
}

/// A leaf's hits: bit l set where lane l's triangle is hit, at t, u and v.
struct LeafHits {
    bits: u32,
    t: [f32; 8],
    u: [f32; 8],
    v: [f32; 8],
}

/// What the lanes need of one ray, splatted once.
struct Ray<L> {
    origin: [L; 3],
    dir: [L; 3],
    /// 1/dir per axis (components under `TINY` taken as `TINY`).
    inv: [L; 3],
    /// Which of a node's bound rows is each axis's near side, and which its far side.
    near_row: [usize; 3],
    far_row: [usize; 3],
    t_min: L,
}

impl<L: Lanes> Ray<L> {
    #[inline(always)]
    fn new(s: &Segment) -> Self {
        // No closures here or below: a closure's lane operations would not inline into the
        // AVX code `lanes::dispatch` compiles.
        let d = s.dir.to_array();
        let safe = [tiny_safe(d[0]), tiny_safe(d[1]), tiny_safe(d[2])];
        let neg = [
            usize::from(safe[0] < 0.0),
            usize::from(safe[1] < 0.0),
            usize::from(safe[2] < 0.0),
        ];
        Ray {
            origin: [L::splat(s.origin.x), L::splat(s.origin.y), L::splat(s.origin.z)],
            dir: [L::splat(d[0]), L::splat(d[1]), L::splat(d[2])],
            inv: [
                L::splat(1.0 / safe[0]),
                L::splat(1.0 / safe[1]),
                L::splat(1.0 / safe[2]),
            ],
            near_row: [3 * neg[0], 1 + 3 * neg[1], 2 + 3 * neg[2]],
            far_row: [3 - 3 * neg[0], 4 - 3 * neg[1], 5 - 3 * neg[2]],
            t_min: L::splat(s.t_min),
        }
    }

    /// Where the ray crosses the plane `row` of a node's bounds (axis `a`), a child a lane.
    #[inline(always)]
    fn slab(&self, node: &Node, row: usize, a: usize) -> L {
        (L::load(&node.bounds[row], 0) - self.origin[a]) * self.inv[a]
    }

    /// The children whose boxes the segment [t_min, far] crosses, and where it enters each.
    #[inline(always)]
    fn node(&self, node: &Node, far: f32) -> (u32, [f32; 8]) {
        let enter = self
            .slab(node, self.near_row[0], 0)
            .max(self.slab(node, self.near_row[1], 1))
            .max(self.slab(node, self.near_row[2], 2).max(self.t_min));
        let exit = self
            .slab(node, self.far_row[0], 0)
            .min(self.slab(node, self.far_row[1], 1))
            .min(self.slab(node, self.far_row[2], 2).min(L::splat(far)));
        (exit.ge(enter).bits() & node.valid, enter.to_array())
    }

    /// Möller–Trumbore on the leaf's eight triangles: the lanes hit within [t_min, far].
    #[inline(always)]
    fn leaf(&self, leaf: &Leaf, far: f32) -> LeafHits {
        let (v0, e1, e2, m) = (load3(&leaf.v0), load3(&leaf.e1), load3(&leaf.e2), load3(&leaf.m));
        let d = &self.dir;
        // The origin's terms (what `ClosestFan` computes once a fan), then the ray's dots:
        // det = d·(e₂ × e₁), u·det = d·(e₂ × tv), v·det = d·(tv × e₁), t·det = e₂·(tv × e₁).
        let tv = [self.origin[0] - v0[0], self.origin[1] - v0[1], self.origin[2] - v0[2]];
        let q = cross(&tv, &e1);
        let r = cross(&e2, &tv);
        let t_num = dot(&e2, &q);
        let det = dot(d, &m);
        let inv = L::splat(1.0) / det;
        let u = dot(d, &r) * inv;
        let v = dot(d, &q) * inv;
        let t = t_num * inv;
        let hit = accepted(det, u, v, t, self.t_min, L::splat(far));
        LeafHits {
            bits: hit.bits(),
            t: t.to_array(),
            u: u.to_array(),
            v: v.to_array(),
        }
    }
}

/// Möller–Trumbore's verdict in each lane: a determinant away from zero, (u, v) inside the
/// triangle give or take `EDGE`, and t within [t_min, far].
#[inline(always)]
fn accepted<L: Lanes>(det: L, u: L, v: L, t: L, t_min: L, far: L) -> L {
    let abs_det = det.lt(L::splat(0.0)).select(-det, det);
    let (lo, hi) = (L::splat(-EDGE), L::splat(1.0 + EDGE));
    abs_det.ge(L::splat(f32::MIN_POSITIVE)) & u.ge(lo) & hi.ge(u) & v.ge(lo) & hi.ge(u + v) & t.ge(t_min) & far.ge(t)
}

#[inline(always)]
fn tiny_safe(c: f32) -> f32 {
    if c.abs() < TINY { TINY } else { c }
}

/// 1/`tiny_safe`(d) on each lane.
#[inline(always)]
fn recip_safe<L: Lanes>(d: L) -> L {
    let tiny = L::splat(TINY);
    L::splat(1.0) / d.abs().lt(tiny).select(tiny, d)
}

#[inline(always)]
fn splat3<L: Lanes>(v: [f32; 3]) -> [L; 3] {
    [L::splat(v[0]), L::splat(v[1]), L::splat(v[2])]
}

#[inline(always)]
fn load3<L: Lanes>(v: &[[f32; 8]; 3]) -> [L; 3] {
    [L::load(&v[0], 0), L::load(&v[1], 0), L::load(&v[2], 0)]
}

#[inline(always)]
fn cross<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> [L; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `cross` on one vector: the same operations in the same order, so the same bits.
#[inline(always)]
fn cross3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn dot<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> L {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A traversal stack: on the call stack where the tree is shallow enough for it, else on the
/// heap.
struct Stack<T> {
    inline: [T; INLINE_STACK],
    heap: Vec<T>,
}

impl<T: Copy + Default> Stack<T> {
    #[inline(always)]
    fn new() -> Self {
        Stack {
            inline: [T::default(); INLINE_STACK],
            heap: Vec::new(),
        }
    }

    /// Room for `entries`.
    #[inline(always)]
    fn slice(&mut self, entries: usize) -> &mut [T] {
        if entries <= INLINE_STACK {
            &mut self.inline
        } else {
            self.heap.resize(entries, T::default());
            &mut self.heap
        }
    }
}

struct Closest<'a> {
    bvh: &'a WideBvh,
    s: Segment,
}

impl WithLanes for Closest<'_> {
    type Output = Option<TriangleHit>;
    #[inline(always)]
    fn run<L: Lanes>(self) -> Option<TriangleHit> {
        let mut best: Option<TriangleHit> = None;
        self.bvh.traverse::<L, true>(&self.s, |hits, triangle| {
            let mut bits = hits.bits;
            while bits != 0 {
                let l = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let (t, i) = (hits.t[l], triangle[l]);
                if best.is_none_or(|b| t < b.t || (t == b.t && i < b.triangle)) {
                    best = Some(TriangleHit {
                        t,
                        triangle: i,
                        u: hits.u[l],
                        v: hits.v[l],
                    });
                }
            }
            best.map(|b| b.t)
        });
        best
    }
}

struct ClosestFan<'a> {
    bvh: &'a WideBvh,
    fan: &'a Fan,
}

/// `ClosestFan`'s "no hit yet" triangle: above every index as the bits of a positive float.
const NO_TRIANGLE: u32 = 0x7f7f_ffff;

impl WithLanes for ClosestFan<'_> {
    type Output = [Option<TriangleHit>; 8];
    #[inline(always)]
    fn run<L: Lanes>(self) -> [Option<TriangleHit>; 8] {
        let (bvh, fan) = (self.bvh, self.fan);
        let mut found = [None; 8];
        if bvh.nodes.is_empty() || fan.active & 0xff == 0 {
            return found;
        }
        let o = fan.origin.to_array();
        // No closures over lanes here (see `Ray::new`).
        let d = [
            L::from_array(fan.dirs[0]),
            L::from_array(fan.dirs[1]),
            L::from_array(fan.dirs[2]),
        ];
        let inv = [recip_safe(d[0]), recip_safe(d[1]), recip_safe(d[2])];
        let t_min = L::splat(fan.t_min);
        // Lanes not traced have a far end of −∞: no box or triangle test passes on them.
        let mut best_t = L::from_array(std::array::from_fn(|l| {
            if fan.active >> l & 1 != 0 {
                fan.t_max
            } else {
                f32::NEG_INFINITY
            }
        }));
        let (mut best_u, mut best_v) = (L::splat(0.0), L::splat(0.0));
        // Triangle indices as the bits of floats: positive floats order as their bits do.
        let mut best_id = L::splat(f32::from_bits(NO_TRIANGLE));
        // (child, its nearest entry over the fan's lanes).
        let mut storage = Stack::<(u32, f32)>::new();
        let stack = storage.slice(bvh.stack);
        stack[0] = (0, fan.t_min);
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (child, near) = stack[top];
            // Past every lane's closest hit so far.
            let farthest = best_t
                .to_array()
                .into_iter()
                .fold(f32::NEG_INFINITY, |a, b| if b > a { b } else { a });
            if near > farthest {
                continue;
            }
            if child & LEAF != 0 {
                let leaf = &bvh.leaves[(child & !LEAF) as usize];
                for j in 0..8 {
                    let id = leaf.triangle[j];
                    if id == u32::MAX {
                        break;
                    }
                    let corner = |m: &[[f32; 8]; 3]| [m[0][j], m[1][j], m[2][j]];
                    let (v0, e1, e2) = (corner(&leaf.v0), corner(&leaf.e1), corner(&leaf.e2));
                    // The origin's terms, once for the fan (the same operations as `Ray::leaf`).
                    let tv = [o[0] - v0[0], o[1] - v0[1], o[2] - v0[2]];
                    let q = cross3(tv, e1);
                    let r = cross3(e2, tv);
                    let t_num = e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2];
                    let (m, r, q) = (splat3::<L>(corner(&leaf.m)), splat3::<L>(r), splat3::<L>(q));
                    let det = dot(&d, &m);
                    let inv_det = L::splat(1.0) / det;
                    let u = dot(&d, &r) * inv_det;
                    let v = dot(&d, &q) * inv_det;
                    let t = L::splat(t_num) * inv_det;
                    let hit = accepted(det, u, v, t, t_min, best_t);
                    let id = L::splat(f32::from_bits(id));
                    // Of equal t, the lower index (as `Closest` keeps it).
                    let closer = t.lt(best_t) | id.lt(best_id);
                    let take = hit & closer;
                    best_t = take.select(t, best_t);
                    best_u = take.select(u, best_u);
                    best_v = take.select(v, best_v);
                    best_id = take.select(id, best_id);
                }
                continue;
            }
            let node = &bvh.nodes[child as usize];
            let first = top;
            let mut valid = node.valid;
            while valid != 0 {
                let c = valid.trailing_zeros() as usize;
                valid &= valid - 1;
                let b = &node.bounds;
                let (x0, x1) = (L::splat(b[0][c] - o[0]) * inv[0], L::splat(b[3][c] - o[0]) * inv[0]);
                let (y0, y1) = (L::splat(b[1][c] - o[1]) * inv[1], L::splat(b[4][c] - o[1]) * inv[1]);
                let (z0, z1) = (L::splat(b[2][c] - o[2]) * inv[2], L::splat(b[5][c] - o[2]) * inv[2]);
                // Each lane's near and far planes per axis: the lanes' directions differ in sign.
                let enter = x0.min(x1).max(y0.min(y1)).max(z0.min(z1).max(t_min));
                let exit = x0.max(x1).min(y0.max(y1)).min(z0.max(z1).min(best_t));
                let crosses = exit.ge(enter);
                if crosses.bits() == 0 {
                    continue;
                }
                let near = crosses.select(enter, L::splat(f32::INFINITY)).to_array();
                let nearest = near.iter().fold(f32::INFINITY, |a, &b| if b < a { b } else { a });
                stack[top] = (node.child[c], nearest);
                top += 1;
            }
            // By the fan's nearest entry.
            nearest_on_top(&mut stack[first..top]);
        }
        let (t, u, v, id) = (
            best_t.to_array(),
            best_u.to_array(),
            best_v.to_array(),
            best_id.to_array(),
        );
        for l in 0..8 {
            let triangle = id[l].to_bits();
            if triangle != NO_TRIANGLE {
                found[l] = Some(TriangleHit {
                    t: t[l],
                    triangle,
                    u: u[l],
                    v: v[l],
                });
            }
        }
        found
    }
}

struct Occluded<'a> {
    bvh: &'a WideBvh,
    s: Segment,
}

impl WithLanes for Occluded<'_> {
    type Output = bool;
    #[inline(always)]
    fn run<L: Lanes>(self) -> bool {
        let mut hit = false;
        self.bvh.traverse::<L, false>(&self.s, |_, _| {
            hit = true;
            None
        });
        hit
    }
}

fn empty_node() -> Node {
    Node {
        bounds: [[0.0; 8]; 6],
        child: [0; 8],
        valid: 0,
    }
}

impl Node {
    /// Child `slot` is `child`, inside `aabb` grown by `pad` (and a few ulps), so rays the
    /// triangle test's slack lets hit a triangle's edge are not culled by its box.
    fn set(&mut self, slot: usize, aabb: &Aabb, pad: f32, child: u32) {
        let grow = |v: f32| pad + v.abs() * 4.0 * f32::EPSILON;
        for a in 0..3 {
            self.bounds[a][slot] = aabb.min[a] - grow(aabb.min[a]);
            self.bounds[a + 3][slot] = aabb.max[a] + grow(aabb.max[a]);
        }
        self.child[slot] = child;
        self.valid |= 1 << slot;
    }
}

fn leaf(prims: &[u32], tris: &[Triangle]) -> Leaf {
    let mut l = Leaf {
        v0: [[0.0; 8]; 3],
        e1: [[0.0; 8]; 3],
        e2: [[0.0; 8]; 3],
        m: [[0.0; 8]; 3],
        triangle: [u32::MAX; 8],
    };
    for (lane, &p) in prims.iter().enumerate() {
        let t = &tris[p as usize];
        let (e1, e2) = (t.v1 - t.v0, t.v2 - t.v0);
        let m = cross3(e2.into(), e1.into());
        for a in 0..3 {
            l.v0[a][lane] = t.v0[a];
            l.e1[a][lane] = e1[a];
            l.e2[a][lane] = e2[a];
            l.m[a][lane] = m[a];
        }
        l.triangle[lane] = p;
    }
    l
}

/// Triangles under each node of `bvh2`, computed children first without recursion.
fn subtree_counts(bvh2: &Bvh2) -> Vec<u32> {
    let mut order = Vec::with_capacity(bvh2.nodes.len());
    let mut stack = vec![0usize];
    while let Some(n) = stack.pop() {
        order.push(n);
        let node = &bvh2.nodes[n];
        if !node.is_leaf() {
            stack.extend([node.first_index as usize, node.first_index as usize + 1]);
        }
    }
    let mut counts = vec![0u32; bvh2.nodes.len()];
    for &n in order.iter().rev() {
        let node = &bvh2.nodes[n];
        counts[n] = if node.is_leaf() {
            node.prim_count
        } else {
            counts[node.first_index as usize] + counts[node.first_index as usize + 1]
        };
    }
    counts
}

/// The up-to-eight subtrees a wide node over bvh2 node `b` holds: `b`'s children, each opened
/// in turn (largest surface first) while it is an inner node with more than `LEAF_MAX`.
fn open(bvh2: &Bvh2, counts: &[u32], b: usize) -> Vec<usize> {
    let mut kids = vec![b];
    while kids.len() < 8 {
        let openable = kids
            .iter()
            .enumerate()
            .filter(|&(_, &k)| !bvh2.nodes[k].is_leaf() && counts[k] > LEAF_MAX)
            .max_by(|a, b| {
                let area = |k: usize| bvh2.nodes[k].aabb().half_area();
                area(*a.1).total_cmp(&area(*b.1)).then(b.0.cmp(&a.0))
            })
            .map(|(i, _)| i);
        let Some(i) = openable else { break };
        let first = bvh2.nodes[kids[i]].first_index as usize;
        kids[i] = first;
        kids.push(first + 1);
    }
    kids
}

/// Every input triangle under bvh2 node `n`.
fn collect(bvh2: &Bvh2, n: usize, out: &mut Vec<u32>) {
    let mut stack = vec![n];
    while let Some(n) = stack.pop() {
        let node = &bvh2.nodes[n];
        if node.is_leaf() {
            let first = node.first_index as usize;
            out.extend(&bvh2.primitive_indices[first..first + node.prim_count as usize]);
        } else {
            stack.extend([node.first_index as usize + 1, node.first_index as usize]);
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;
    use obvhs::bvh2::node::Bvh2Node;

    use super::*;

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
