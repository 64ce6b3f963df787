//! Three-vectors of lanes, a vector a lane: the BVH's ray and triangle arithmetic.

use super::eight::Lanes;

/// `v` in every lane.
#[inline(always)]
pub fn splat3<L: Lanes>(v: [f32; 3]) -> [L; 3] {
    [L::splat(v[0]), L::splat(v[1]), L::splat(v[2])]
}

/// Eight vectors stored per axis.
#[inline(always)]
pub fn load3<L: Lanes>(v: &[[f32; 8]; 3]) -> [L; 3] {
    [L::load(&v[0], 0), L::load(&v[1], 0), L::load(&v[2], 0)]
}

/// a × b, lane by lane.
#[inline(always)]
pub fn cross<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> [L; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// a · b, lane by lane, summed x + y + z in that order.
#[inline(always)]
pub fn dot<L: Lanes>(a: &[L; 3], b: &[L; 3]) -> L {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `cross` on one vector: the same operations in the same order, so the same bits.
#[inline(always)]
pub fn cross_one(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
