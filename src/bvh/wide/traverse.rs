//! Traversing the wide BVH: closest hits, occlusion and fans of rays from one origin, each in
//! the lanes `lanes::dispatch` picks.

use glam::Vec3;

use crate::lanes::vec3::{cross, cross_one, dot, load3, splat3};
use crate::lanes::{self, Lanes, WithLanes};

use super::{EDGE, Fan, INLINE_STACK, LEAF, Leaf, Node, Segment, TINY, TriangleHit, WideBvh};

impl WideBvh {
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
pub(super) fn nearest_on_top(pushed: &mut [(u32, f32)]) {
    for i in 1..pushed.len() {
        let mut j = i;
        while j > 0 && pushed[j - 1].1 < pushed[j].1 {
            pushed.swap(j - 1, j);
            j -= 1;
        }
    }
}

/// A leaf's hits: bit l set where lane l's triangle is hit, at t, u and v.
pub(super) struct LeafHits {
    bits: u32,
    t: [f32; 8],
    u: [f32; 8],
    v: [f32; 8],
}

/// What the lanes need of one ray, splatted once.
pub(super) struct Ray<L> {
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
pub(super) fn accepted<L: Lanes>(det: L, u: L, v: L, t: L, t_min: L, far: L) -> L {
    let abs_det = det.lt(L::splat(0.0)).select(-det, det);
    let (lo, hi) = (L::splat(-EDGE), L::splat(1.0 + EDGE));
    abs_det.ge(L::splat(f32::MIN_POSITIVE)) & u.ge(lo) & hi.ge(u) & v.ge(lo) & hi.ge(u + v) & t.ge(t_min) & far.ge(t)
}

#[inline(always)]
pub(super) fn tiny_safe(c: f32) -> f32 {
    if c.abs() < TINY { TINY } else { c }
}

/// 1/`tiny_safe`(d) on each lane.
#[inline(always)]
pub(super) fn recip_safe<L: Lanes>(d: L) -> L {
    let tiny = L::splat(TINY);
    L::splat(1.0) / d.abs().lt(tiny).select(tiny, d)
}

/// A traversal stack: on the call stack where the tree is shallow enough for it, else on the
/// heap.
pub(super) struct Stack<T> {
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

pub(super) struct Closest<'a> {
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

pub(super) struct ClosestFan<'a> {
    pub(super) bvh: &'a WideBvh,
    pub(super) fan: &'a Fan,
}

/// `ClosestFan`'s "no hit yet" triangle: above every index as the bits of a positive float.
pub(super) const NO_TRIANGLE: u32 = 0x7f7f_ffff;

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
                    let q = cross_one(tv, e1);
                    let r = cross_one(e2, tv);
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

pub(super) struct Occluded<'a> {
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
