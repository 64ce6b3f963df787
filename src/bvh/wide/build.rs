//! Building the wide BVH: obvhs's BVH2 collapsed top-down into nodes of eight children and
//! leaves of up to eight triangles.

use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::triangle::Triangle;

use crate::lanes::vec3::cross_one;

use super::{LEAF, LEAF_MAX, Leaf, Node, WideBvh};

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
}

pub(super) fn empty_node() -> Node {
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

pub(super) fn leaf(prims: &[u32], tris: &[Triangle]) -> Leaf {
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
        let m = cross_one(e2.into(), e1.into());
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
pub(super) fn subtree_counts(bvh2: &Bvh2) -> Vec<u32> {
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
pub(super) fn open(bvh2: &Bvh2, counts: &[u32], b: usize) -> Vec<usize> {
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
pub(super) fn collect(bvh2: &Bvh2, n: usize, out: &mut Vec<u32>) {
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
