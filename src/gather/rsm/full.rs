//! `rsm-full`: every lit pixel of a face, or with far fields a chain of levels, coarse far
//! from the receiver and the face's own pixels near it.

use glam::Vec3;

use super::face::{MAX_LEVELS, PreparedFace};
use super::kernels::{LaneReceiver, accumulate, add_near_lanes, lane_terms, records};
use crate::lanes::Lanes;

/// `rsm-full` at one receiver from one face: Σ g(p) over every lit pixel; with a far field,
/// over its pixels but for the block around the receiver, and over the face's own pixels in
/// that block; with a chain of far fields (each half the size of the one before), each level
/// sums the ring between its block and the next coarser level's. Adds the terms it evaluated
/// to `evaluated`.
#[inline(always)]
pub(super) fn full_face<L: Lanes>(face: &PreparedFace, x: Vec3, n: Vec3, evaluated: &mut u64) -> Vec3 {
    let Some(first) = &face.far else {
        *evaluated += face.lit.len() as u64;
        return lit_sum::<L>(face, x, n, None);
    };
    // The levels finest first, each with its block on the one before: a loop, not recursion,
    // which would leave the lanes' operations outside the AVX code.
    let mut levels = [(face, &**first, None); MAX_LEVELS];
    let (mut fine, mut far, mut count) = (face, &**first, 0);
    loop {
        levels[count] = (fine, far, far.block(&fine.face, x));
        count += 1;
        match &far.face.far {
            Some(next) if count < MAX_LEVELS => (fine, far) = (&far.face, next),
            _ => break,
        }
    }
    let levels = &levels[..count];
    let (_, coarsest, block) = levels[count - 1];
    *evaluated += coarsest.face.lit.len() as u64;
    let mut e = lit_sum::<L>(
        &coarsest.face,
        x,
        n,
        block.map(|b| (b, &coarsest.col[..], &coarsest.row[..])),
    );
    // Each finer level: the pixels the coarser level's block covers, but its own block's.
    for (k, &(fine, far, block)) in levels.iter().enumerate().rev() {
        let Some(b) = block else { continue };
        let skip = k.checked_sub(1).and_then(|j| levels[j].2);
        e += block_sum::<L>(fine, far.fine_rect(b), skip, x, n, evaluated);
    }
    e
}

/// Σ g(p) over the lit pixels of `face` in the rectangle [c0, c1] × [r0, r1] but for those in
/// `skip`, eight neighbours of a row at a time from `row_lanes`: each row is one run of
/// columns, or two beside `skip`. Unlit pixels (zero flux) and lanes past a run's end add
/// nothing and are not counted in `evaluated`.
#[inline(always)]
pub(super) fn block_sum<L: Lanes>(
    face: &PreparedFace,
    [c0, r0, c1, r1]: [i64; 4],
    skip: Option<[i64; 4]>,
    x: Vec3,
    n: Vec3,
    evaluated: &mut u64,
) -> Vec3 {
    let size = face.size as i64;
    let (c0, r0, c1, r1) = (c0.max(0), r0.max(0), c1.min(size - 1), r1.min(size - 1));
    let receiver = LaneReceiver::new(x, n);
    let lane = L::from_array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    let zero = L::splat(0.0);
    let mut acc = [zero; 3];
    let mut near = Vec3::ZERO;
    for j in r0..=r1 {
        let runs = match skip {
            Some([s0, t0, s1, t1]) if (t0..=t1).contains(&j) => [(c0, c1.min(s0 - 1)), (c0.max(s1 + 1), c1)],
            _ => [(c0, c1), (1, 0)],
        };
        for (a, b) in runs {
            let mut i = a;
            while i <= b {
                let k = (j * size + i) as usize;
                let inside = lane.lt(L::splat((b - i + 1) as f32));
                let (pixel, flux) = records::<L>(&face.row_lanes, k);
                let lit = (flux[0].gt(zero) | flux[1].gt(zero) | flux[2].gt(zero)) & inside;
                let (q, near_lanes) = lane_terms(pixel, &receiver, lit);
                accumulate(&mut acc, flux, q);
                add_near_lanes(&mut near, near_lanes, pixel, &receiver, (&face.pixels, None, k), (x, n));
                *evaluated += lit.bits().count_ones() as u64;
                i += 8;
            }
        }
    }
    Vec3::new(acc[0].reduce_add(), acc[1].reduce_add(), acc[2].reduce_add()) + near
}

/// Σ g(p) over the lit pixels of `face`, eight at a time from its `lit_lanes`, whose padding
/// records (zero normal and disc) add nothing; but for the pixels inside `skip` (a block of
/// columns and rows, with each record's column and row).
#[inline(always)]
pub(super) fn lit_sum<L: Lanes>(
    face: &PreparedFace,
    x: Vec3,
    n: Vec3,
    skip: Option<([i64; 4], &[f32], &[f32])>,
) -> Vec3 {
    let receiver = LaneReceiver::new(x, n);
    let all = !L::splat(0.0).lt(L::splat(0.0));
    let (block, cols, rows) = match skip {
        Some((b, c, r)) => (b.map(|v| v as f32), c, r),
        None => (
            [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY],
            &[][..],
            &[][..],
        ),
    };
    let [c0, r0, c1, r1] = [
        L::splat(block[0]),
        L::splat(block[1]),
        L::splat(block[2]),
        L::splat(block[3]),
    ];
    let mut acc = [L::splat(0.0); 3];
    let mut near = Vec3::ZERO;
    for k in (0..face.lit_lanes[0].len()).step_by(8) {
        let (pixel, flux) = records::<L>(&face.lit_lanes, k);
        let keep = if skip.is_some() {
            let (c, r) = (L::load(cols, k), L::load(rows, k));
            !(c.ge(c0) & !c.gt(c1) & r.ge(r0) & !r.gt(r1))
        } else {
            all
        };
        let (q, near_lanes) = lane_terms(pixel, &receiver, keep);
        accumulate(&mut acc, flux, q);
        add_near_lanes(
            &mut near,
            near_lanes,
            pixel,
            &receiver,
            (&face.pixels, Some(&face.lit), k),
            (x, n),
        );
    }
    Vec3::new(acc[0].reduce_add(), acc[1].reduce_add(), acc[2].reduce_add()) + near
}
