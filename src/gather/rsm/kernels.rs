//! The lane kernels the polar pattern and `rsm-full` share: a receiver in lanes, eight
//! pixels' far-field terms, their flux's accumulation and the near-field lanes' calls.

use std::f32::consts::PI;

use glam::Vec3;

use super::face::PIXEL_FLOATS;
use super::near::{NEAR, ROUNDING, near_term};
use crate::gather::light::PixelLight;
use crate::lanes::Lanes;

/// A receiver (x, n) splatted into lanes.
pub(super) struct LaneReceiver<L> {
    pub(super) x: [L; 3],
    /// −n.
    pub(super) minus_n: [L; 3],
    /// x's largest coordinate in magnitude, for `ROUNDING`.
    pub(super) extent: L,
}

impl<L: Lanes> LaneReceiver<L> {
    #[inline(always)]
    pub(super) fn new(x: Vec3, n: Vec3) -> Self {
        LaneReceiver {
            x: [L::splat(x.x), L::splat(x.y), L::splat(x.z)],
            minus_n: [L::splat(-n.x), L::splat(-n.y), L::splat(-n.z)],
            extent: L::splat(x.abs().max_element()),
        }
    }
}

/// The lanes whose pixel square lies wholly behind the receiver's plane, which `near_term`
/// returns zero for at once: its bound n·(x_p − x) + 1.5·h·√(1 − (n·n_p)²) < −2·rounding,
/// with h² = π·(A_p/π)/4, taken in squares (m > 0 and 2.25·h²·(1 − (n·n_p)²) < m², m =
/// −2·rounding − n·(x_p − x)) so there are no roots. Where rounding parts the two forms, the
/// 1.5's margin over √2 still leaves the square behind the plane, and the clip gives zero too.
#[inline(always)]
pub(super) fn near_behind<L: Lanes>(pixel: [L; 7], r: &LaneReceiver<L>) -> L {
    let [ppx, ppy, ppz, pnx, pny, pnz, disc] = pixel;
    let extent = r.extent.max(ppx.abs().max(ppy.abs()).max(ppz.abs()));
    let rounding = L::splat(ROUNDING) * extent;
    let (dx, dy, dz) = (ppx - r.x[0], ppy - r.x[1], ppz - r.x[2]);
    // −n·(x_p − x) and (−n)·n_p, whose square is (n·n_p)².
    let ahead = r.minus_n[0].mul_add(dx, r.minus_n[1].mul_add(dy, r.minus_n[2] * dz));
    let c = r.minus_n[0].mul_add(pnx, r.minus_n[1].mul_add(pny, r.minus_n[2] * pnz));
    let m = ahead - L::splat(2.0) * rounding;
    let one = L::splat(1.0);
    let reach2 = L::splat(2.25 * 0.25 * PI) * disc * (one - c * c).max(L::splat(0.0));
    m.gt(L::splat(0.0)) & reach2.lt(m * m)
}

/// Adds to `sum`, lane by lane in order, `near_term` of the `near` lanes of records k..k + 8
/// (`lane_terms`' second value), but for those wholly behind the receiver (`near_behind`),
/// which give zero: record k + l is pixel `lit[k + l]` of `pixels` (pixel k + l where there
/// is no `lit`).
#[inline(always)]
pub(super) fn add_near_lanes<L: Lanes>(
    sum: &mut Vec3,
    near: L,
    pixel: [L; 7],
    r: &LaneReceiver<L>,
    (pixels, lit, k): (&[PixelLight], Option<&[u32]>, usize),
    (x, n): (Vec3, Vec3),
) {
    if near.bits() == 0 {
        return;
    }
    let calls = (near & !near_behind(pixel, r)).bits();
    for l in (0..8).filter(|l| calls & (1 << l) != 0) {
        let i = lit.map_or(k + l, |lit| lit[k + l] as usize);
        *sum += near_term(&pixels[i], x, n);
    }
}

/// Records k..k + 8 of a structure-of-arrays table of `PixelLight`s (`lit_lanes`,
/// `row_lanes`): the pixel as `lane_terms` takes it (position, normal, disc), and the flux.
#[inline(always)]
pub(super) fn records<L: Lanes>(table: &[Vec<f32>; PIXEL_FLOATS], k: usize) -> ([L; 7], [L; 3]) {
    // Loads written out: a closure's would not inline into the lanes' target features.
    let [ppx, ppy, ppz, pnx, pny, pnz, fr, fg, fb, disc] = table;
    let pixel = [
        L::load(ppx, k),
        L::load(ppy, k),
        L::load(ppz, k),
        L::load(pnx, k),
        L::load(pny, k),
        L::load(pnz, k),
        L::load(disc, k),
    ];
    (pixel, [L::load(fr, k), L::load(fg, k), L::load(fb, k)])
}

/// acc += flux·q, per channel.
#[inline(always)]
pub(super) fn accumulate<L: Lanes>(acc: &mut [L; 3], flux: [L; 3], q: L) {
    for (a, f) in acc.iter_mut().zip(flux) {
        *a = f.mul_add(q, *a);
    }
}

/// `term`'s far field in lanes, without the flux: q = [n_p·(x − x_p)]₊·[n·(x_p − x)]₊ /
/// (d²·(d² + A_p/π)) from each lane's pixel (position, normal, disc), zero outside `mask` and
/// in the lanes within the near field, which the second value flags (within `mask`, and in
/// front of the pixel) for `near_term`.
#[inline(always)]
pub(super) fn lane_terms<L: Lanes>(pixel: [L; 7], r: &LaneReceiver<L>, mask: L) -> (L, L) {
    let [ppx, ppy, ppz, pnx, pny, pnz, disc] = pixel;
    let zero = L::splat(0.0);
    let (dx, dy, dz) = (r.x[0] - ppx, r.x[1] - ppy, r.x[2] - ppz);
    let d2 = dx.mul_add(dx, dy.mul_add(dy, dz * dz));
    // −(n·d) as (−n)·d: the same value (a zero's sign aside, which `far` drops), one
    // operation fewer.
    let cos_r = r.minus_n[0].mul_add(dx, r.minus_n[1].mul_add(dy, r.minus_n[2] * dz));
    let cos_p = pnx.mul_add(dx, pny.mul_add(dy, pnz * dz));
    let front = cos_p.gt(zero) & mask;
    // `near_term` gives nothing behind the pixel's plane: those lanes need no call.
    let near_lanes = d2.lt(L::splat(NEAR) * disc) & front;
    let far = cos_r.gt(zero) & front & !near_lanes;
    // A mask's bits zero the lanes outside it, as a select of +0 would.
    ((cos_p * cos_r / (d2 * (d2 + disc))) & far, near_lanes)
}
