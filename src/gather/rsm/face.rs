//! One RSM face prepared for the gather: its pixel lights, packed for the polar pattern or laid
//! out as lanes for `rsm-full`, the lit pixels' bounds, and `rsm-full`'s chain of far fields.

use glam::Vec3;
use rayon::prelude::*;

use crate::gather::light::PixelLight;
use crate::gather::packed::PackedFace;
use crate::rsm::{RsmFace, RsmImage};

/// A `PixelLight`'s floats, the record `rsm-full`'s lanes load.
pub(super) const PIXEL_FLOATS: usize = std::mem::size_of::<PixelLight>() / 4;

/// One RSM face prepared for gathering.
pub struct PreparedFace {
    pub(in crate::gather) face: crate::rsm::RsmFace,
    pub(in crate::gather) size: u32,
    pub(in crate::gather) pixels: Vec<PixelLight>,
    /// Indices of pixels with flux, for `rsm-full`.
    pub(in crate::gather) lit: Vec<u32>,
    /// `pixels` packed for the polar pattern's loads; empty for `rsm-full`.
    pub(super) packed: PackedFace,
    /// The lit pixels' records as structure of arrays (one `Vec` per float of `PixelLight`),
    /// padded with empty records to a multiple of 8: `rsm-full`'s lanes. Empty but for
    /// `rsm-full` on a face without a far field.
    pub(super) lit_lanes: [Vec<f32>; PIXEL_FLOATS],
    /// Every pixel's record as structure of arrays in row-major order, with 8 empty records
    /// after the last: the rows `block_sum` reads 8 at a time. Empty but for `rsm-full` on a
    /// face with a far field.
    pub(super) row_lanes: [Vec<f32>; PIXEL_FLOATS],
    /// Bounds of the lit pixels.
    pub(in crate::gather) lo: Vec3,
    pub(in crate::gather) hi: Vec3,
    /// Pixel rectangle [x0, x1) × [y0, y1) of the lit pixels, for `cover`.
    pub(in crate::gather) lit_rect: [u32; 4],
    /// `rsm-full`'s far field, where the face has one (`RsmImage::far`).
    pub(super) far: Option<Box<FarFace>>,
}

/// A face drawn at 1/f of the size, whose pixels `rsm-full` sums instead of the f × f pixels
/// each covers, but within `NEAR_BLOCK` of its pixels around the receiver's projection.
pub(super) struct FarFace {
    pub(super) face: PreparedFace,
    pub(super) factor: u32,
    /// Column and row of each of `face.lit_lanes`' records (padding: −1).
    pub(super) col: Vec<f32>,
    pub(super) row: Vec<f32>,
}

/// Far pixels on each side of the one the receiver projects into whose fine pixels are summed
/// instead: at least √NEAR disc radii of a far pixel (3.2 pixel widths), so no far pixel is
/// in its own near field there.
pub const NEAR_BLOCK: i64 = 4;

/// Far levels a face's chain may have: each halves a u32 size at least once.
pub(super) const MAX_LEVELS: usize = 32;

impl PreparedFace {
    /// True when no lit pixel lies in front of receiver (x, n), so every term would be zero.
    pub(super) fn behind(&self, x: Vec3, n: Vec3) -> bool {
        // The corner of the bounds farthest along n.
        let c = Vec3::select(n.cmpgt(Vec3::ZERO), self.hi, self.lo);
        n.dot(c - x) <= 0.0
    }
}

/// Records `0..n` as structure of arrays, one `Vec` per float of `PixelLight`: each block of
/// records is written by one task into its block of every lane.
pub(super) fn lanes_of(n: usize, record: impl Fn(usize) -> PixelLight + Sync) -> [Vec<f32>; PIXEL_FLOATS] {
    const BLOCK: usize = 4096;
    let mut lanes: [Vec<f32>; PIXEL_FLOATS] = std::array::from_fn(|_| vec![0.0; n]);
    let blocks = crate::blocks::blocks_of(&mut lanes, n, BLOCK);
    blocks.into_par_iter().enumerate().for_each(|(b, mut block)| {
        for k in 0..block.first().map_or(0, |run| run.len()) {
            let floats: [f32; PIXEL_FLOATS] = bytemuck::cast(record(b * BLOCK + k));
            for (lane, v) in block.iter_mut().zip(floats) {
                lane[k] = v;
            }
        }
    });
    lanes
}

pub(super) fn prepare_face(img: &RsmImage, full: bool) -> PreparedFace {
    let far = img.far.as_deref().filter(|_| full).and_then(|far| {
        let factor = img.face.size / far.face.size.max(1);
        let same_view = RsmFace {
            size: img.face.size,
            ..far.face
        } == img.face;
        (same_view && factor >= 2 && far.face.size * factor == img.face.size).then(|| {
            let face = prepare_face(far, true);
            let n = face.lit_lanes[0].len();
            let at = |k: usize, f: fn(u32, u32) -> u32| face.lit.get(k).map_or(-1.0, |&i| f(i, far.face.size) as f32);
            let col = (0..n).map(|k| at(k, |i, s| i % s)).collect();
            let row = (0..n).map(|k| at(k, |i, s| i / s)).collect();
            Box::new(FarFace { face, factor, col, row })
        })
    });
    // Without visibility, only the flux that escapes the emitter (`RsmImage::escape`) is summed.
    let pixels: Vec<PixelLight> = img
        .pixels
        .par_iter()
        .enumerate()
        .map(|(k, p)| PixelLight::from_pixel(&img.face, p).escaping(img.escape(k)))
        .collect();
    let lit: Vec<u32> = (0..pixels.len() as u32)
        .into_par_iter()
        .filter(|&i| pixels[i as usize].flux_over_pi.max_element() > 0.0)
        .collect();
    let size = img.face.size;
    let bounds = |i: u32| {
        let (p, x, y) = (pixels[i as usize].position, i % size, i / size);
        (p, p, [x, y, x + 1, y + 1])
    };
    // Min and max are exact, so the reduction's order does not matter.
    let empty = || (Vec3::INFINITY, Vec3::NEG_INFINITY, [u32::MAX, u32::MAX, 0, 0]);
    let (lo, hi, lit_rect) = lit.par_iter().map(|&i| bounds(i)).reduce(empty, |a, b| {
        let rect = [
            a.2[0].min(b.2[0]),
            a.2[1].min(b.2[1]),
            a.2[2].max(b.2[2]),
            a.2[3].max(b.2[3]),
        ];
        (a.0.min(b.0), a.1.max(b.1), rect)
    });
    // A face with a far field sums its own pixels only in the near block, one by one.
    let none = || Default::default();
    let lit_lanes = if full && far.is_none() {
        let padded = lit.len().div_ceil(8) * 8;
        lanes_of(padded, |k| {
            lit.get(k).map_or(PixelLight::default(), |&i| pixels[i as usize])
        })
    } else {
        none()
    };
    let row_lanes = if full && far.is_some() {
        lanes_of(pixels.len() + 8, |k| pixels.get(k).copied().unwrap_or_default())
    } else {
        none()
    };
    let packed = if full {
        PackedFace::new(&[], 0)
    } else {
        PackedFace::new(&pixels, img.face.size as usize)
    };
    PreparedFace {
        face: img.face,
        size: img.face.size,
        pixels,
        lit,
        packed,
        lit_lanes,
        row_lanes,
        lo,
        hi,
        lit_rect,
        far,
    }
}

impl PreparedFace {
    /// The pixel under continuous pixel coordinates (px, py), `None` outside the face (or for
    /// NaN). Inside, truncation is the floor, without libm's `floorf` (baseline x86-64 has no
    /// rounding instruction).
    #[inline(always)]
    pub(super) fn pixel_at(&self, px: f32, py: f32) -> Option<usize> {
        let n = self.size as f32;
        if !(px >= 0.0 && py >= 0.0 && px < n && py < n) {
            return None;
        }
        let size = self.size as usize;
        let (i, j) = ((px as usize).min(size - 1), (py as usize).min(size - 1));
        Some(j * size + i)
    }
}

impl FarFace {
    /// Block `b` of this level's pixels as the finer level's pixels it covers.
    pub(super) fn fine_rect(&self, [c0, r0, c1, r1]: [i64; 4]) -> [i64; 4] {
        let f = self.factor as i64;
        [c0 * f, r0 * f, (c1 + 1) * f - 1, (r1 + 1) * f - 1]
    }

    /// The far pixels [c0, c1] × [r0, r1] within `NEAR_BLOCK` of the one `x` projects into on
    /// `fine` (the face this one is far field of), `None` where it projects nowhere on it.
    pub(super) fn block(&self, fine: &RsmFace, x: Vec3) -> Option<[i64; 4]> {
        let c = fine.project(x)? / self.factor as f32;
        let last = self.face.size as i64 - 1;
        let (ci, ri) = (c.x.floor() as i64, c.y.floor() as i64);
        let b = [
            (ci - NEAR_BLOCK).max(0),
            (ri - NEAR_BLOCK).max(0),
            (ci + NEAR_BLOCK).min(last),
            (ri + NEAR_BLOCK).min(last),
        ];
        (c.is_finite() && b[0] <= b[2] && b[1] <= b[3]).then_some(b)
    }
}
