//! The RSM estimators, without visibility.
//!
//! `rsm`: the paper's polar pattern. Sample i sits at (s, t) + r_max·ξ₁·(sin 2πξ₂, cos 2πξ₂)
//! around the receiver's projection (s, t), weighted by the unbiased
//! E ≈ (2π·r_max²/(N·a_pix))·Σ ξ₁,i·g(p_i) ([physics](crate::physics), "The polar sampling pattern"). The N points (ξ₁, ξ₂) are a fixed R2
//! low-discrepancy pattern, shifted per receiver by a Cranley–Patterson rotation hashed from
//! (seed, light, texel), so every receiver's estimate is unbiased and thread-independent.
//!
//! Where the disc is centred: on a single-face RSM (spot, directional) at the receiver's
//! projection, or at the image centre when the receiver is behind a spot light. On a cube
//! (point light), a receiver samples all six faces: a face whose half-space contains the
//! receiver (d·forward > 0, d from the light to the receiver) centres the disc on the
//! receiver's projection onto that face, which may fall outside it near edges; the other faces,
//! which have no projection of the receiver, centre the disc on the face centre. Faces with no
//! flux are skipped, and so are faces whose lit pixels all lie behind the receiver's tangent
//! plane (every term there is zero).
//!
//! `rsm-full`: every pixel of every face, no sampling.

use std::f32::consts::{PI, TAU};

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::GatherParams;
use super::light::PixelLight;
use super::packed::{PACKED_FLOATS, PackedFace, unpack_lanes};
use crate::lanes::{self, Lanes, WithLanes};
use crate::rsm::{Rsm, RsmFace, RsmImage};
use crate::sampling::{Stream, purpose, r2};
use crate::settings::{Method, SampleRadius};
use crate::texels::Receiver;

/// A `PixelLight`'s floats, the record `rsm-full`'s lanes load.
const PIXEL_FLOATS: usize = std::mem::size_of::<PixelLight>() / 4;

/// One RSM face prepared for gathering.
pub struct PreparedFace {
    pub(super) face: crate::rsm::RsmFace,
    pub(super) size: u32,
    pub(super) pixels: Vec<PixelLight>,
    /// Indices of pixels with flux, for `rsm-full`.
    pub(super) lit: Vec<u32>,
    /// `pixels` packed for the polar pattern's loads; empty for `rsm-full`.
    packed: PackedFace,
    /// The lit pixels' records as structure of arrays (one `Vec` per float of `PixelLight`),
    /// padded with empty records to a multiple of 8: `rsm-full`'s lanes. Empty but for
    /// `rsm-full` on a face without a far field.
    lit_lanes: [Vec<f32>; PIXEL_FLOATS],
    /// Every pixel's record as structure of arrays in row-major order, with 8 empty records
    /// after the last: the rows `block_sum` reads 8 at a time. Empty but for `rsm-full` on a
    /// face with a far field.
    row_lanes: [Vec<f32>; PIXEL_FLOATS],
    /// Bounds of the lit pixels.
    pub(super) lo: Vec3,
    pub(super) hi: Vec3,
    /// Pixel rectangle [x0, x1) × [y0, y1) of the lit pixels, for `cover`.
    pub(super) lit_rect: [u32; 4],
    /// `rsm-full`'s far field, where the face has one (`RsmImage::far`).
    far: Option<Box<FarFace>>,
}

/// A face drawn at 1/f of the size, whose pixels `rsm-full` sums instead of the f × f pixels
/// each covers, but within `NEAR_BLOCK` of its pixels around the receiver's projection.
struct FarFace {
    face: PreparedFace,
    factor: u32,
    /// Column and row of each of `face.lit_lanes`' records (padding: −1).
    col: Vec<f32>,
    row: Vec<f32>,
}

/// Far pixels on each side of the one the receiver projects into whose fine pixels are summed
/// instead: at least √NEAR disc radii of a far pixel (3.2 pixel widths), so no far pixel is
/// in its own near field there.
pub const NEAR_BLOCK: i64 = 4;

/// Far levels a face's chain may have: each halves a u32 size at least once.
const MAX_LEVELS: usize = 32;

impl PreparedFace {
    /// True when no lit pixel lies in front of receiver (x, n), so every term would be zero.
    fn behind(&self, x: Vec3, n: Vec3) -> bool {
        // The corner of the bounds farthest along n.
        let c = Vec3::select(n.cmpgt(Vec3::ZERO), self.hi, self.lo);
        n.dot(c - x) <= 0.0
    }
}

pub struct PreparedRsm {
    /// The light's stream key (`Rsm::key`).
    pub(super) key: u32,
    pub(super) faces: Vec<PreparedFace>,
    pub(super) cube: bool,
    /// The polar pattern, with this RSM's share of the N samples (at least 1).
    pub(super) pattern: Pattern,
}

impl PreparedRsm {
    pub fn new(rsm: &Rsm, params: &GatherParams) -> Self {
        let full = params.method == Method::RsmFull;
        let faces = rsm
            .faces
            .iter()
            .filter(|f| f.has_flux())
            .map(|f| prepare_face(f, full))
            .collect();
        // The polar pattern has at most `samples` points, u32::MAX among them.
        let n = params.samples_for(rsm.share);
        PreparedRsm {
            key: rsm.key,
            faces,
            cube: rsm.faces.len() > 1,
            pattern: Pattern::new(n),
        }
    }
}

/// Records `0..n` as structure of arrays, one `Vec` per float of `PixelLight`: each block of
/// records is written by one task into its block of every lane.
fn lanes_of(n: usize, record: impl Fn(usize) -> PixelLight + Sync) -> [Vec<f32>; PIXEL_FLOATS] {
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

fn prepare_face(img: &RsmImage, full: bool) -> PreparedFace {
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

/// One pixel's term g(p) at receiver (x, n), the pixel taken as a disc of its own area A_p:
/// (Φ_p/π)·[n_p·(x − x_p)]₊·[n·(x_p − x)]₊ / (d²·(d² + A_p/π)), d = ‖x − x_p‖. Within
/// d² < NEAR·A_p/π, where the disc's A_p/(π·d²) would darken it, the pixel's area is integrated
/// exactly instead (`near_term`).
#[inline(always)]
pub(super) fn term(e: &PixelLight, x: Vec3, n: Vec3) -> Vec3 {
    let d = x - e.position;
    let d2 = d.length_squared();
    if d2 < NEAR * e.disc {
        return near_term(e, x, n);
    }
    let cos_r = -n.dot(d);
    if cos_r <= 0.0 {
        return Vec3::ZERO;
    }
    let cos_p = e.normal.dot(d);
    if cos_p <= 0.0 {
        return Vec3::ZERO;
    }
    e.flux_over_pi * (cos_p * cos_r / (d2 * (d2 + e.disc)))
}

/// Below √NEAR disc radii the disc form's bias A_p/(π·d²) exceeds 3%.
const NEAR: f32 = 32.0;

/// A receiver nearer the pixel's plane than 8 ulps of the coordinates lies on it as far as
/// f32 can tell (a texel clamped onto the edge two walls share): it counts as in the plane,
/// the edge-on limit (zero), so the result does not flip with a position's last bit between
/// backends. Just in front of the plane the square's form factor is ½ or more.
const ROUNDING: f32 = 8.0 * f32::EPSILON;

/// The pixel as a square of area A_p in its surface's plane, of radiosity B = Φ_p/A_p, by
/// Lambert's polygon formula ([physics](crate::physics), "Near field"): E = B·(1/2π)·Σ_i
/// θ_i·(n·ĝ_i), over the square's edges clipped to the receiver's hemisphere, θ_i the angle an
/// edge subtends at x and ĝ_i the unit normal of the plane through x and the edge.
#[cold]
fn near_term(e: &PixelLight, x: Vec3, n: Vec3) -> Vec3 {
    let rounding = ROUNDING * x.abs().max(e.position.abs()).max_element();
    if e.normal.dot(x - e.position) <= rounding || e.disc <= 0.0 {
        return Vec3::ZERO;
    }
    // Half the side of a square of area A_p = π·disc.
    let h = 0.5 * (PI * e.disc).sqrt();
    // A square wholly behind the receiver's plane (a receiver just above its own surface's
    // pixels) has nothing left after the clip: its corners reach at most
    // h·(|n·t| + |n·b|) ≤ √2·h·√(1 − (n·n_p)²) in front of its centre, 1.5 for the rounding.
    let tilt = (1.0 - n.dot(e.normal).powi(2)).max(0.0).sqrt();
    if n.dot(e.position - x) + 1.5 * h * tilt < -2.0 * rounding {
        return Vec3::ZERO;
    }
    near_square(e, x, n, h)
}

/// `near_term`'s square of half side `h` by Lambert's polygon formula.
fn near_square(e: &PixelLight, x: Vec3, n: Vec3, h: f32) -> Vec3 {
    let (t, b) = e.normal.any_orthonormal_pair();
    let square = [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(u, v)| e.position + u * t + v * b - x);
    // B = (Φ/π)/disc over the square's form factor.
    e.flux_over_pi * (crate::direct::polygon::form_factor(&square, n) / e.disc)
}

/// The fixed polar pattern: ξ₁ and the direction (sin 2πξ₂, cos 2πξ₂) per sample, as
/// structure of arrays for the 8-wide loop.
pub struct Pattern {
    pub(super) xi1: Vec<f32>,
    pub(super) dx: Vec<f32>,
    pub(super) dy: Vec<f32>,
}

impl Pattern {
    pub fn new(n: u32) -> Self {
        let mut p = Pattern {
            xi1: Vec::with_capacity(n as usize),
            dx: Vec::with_capacity(n as usize),
            dy: Vec::with_capacity(n as usize),
        };
        for i in 0..n {
            let (a, b) = r2(i);
            let (s, c) = (TAU * b).sin_cos();
            p.xi1.push(a);
            p.dx.push(s);
            p.dy.push(c);
        }
        p
    }
}

/// Where the polar disc of `face` is centred for receiver `x`, in pixels.
fn disc_centre(face: &PreparedFace, cube: bool, x: Vec3) -> Vec2 {
    let centre = Vec2::splat(face.size as f32 * 0.5);
    let f = &face.face;
    if cube && (x - f.origin).dot(f.forward) <= 0.0 {
        return centre;
    }
    f.project(x).unwrap_or(centre)
}

/// The disc (centre, radius in pixels) of `face` for receiver `x`. A fraction r_max gives the
/// paper's disc; `cover` clamps the centre into the face and reaches the farthest corner of
/// the lit pixels' rectangle, so no lit pixel lies outside it.
pub(super) fn disc(face: &PreparedFace, cube: bool, radius: SampleRadius, x: Vec3) -> (Vec2, f32) {
    let c = disc_centre(face, cube, x);
    match radius.fraction() {
        Some(r) => (c, r * face.size as f32),
        None => {
            let c = c.clamp(Vec2::ZERO, Vec2::splat(face.size as f32));
            let [x0, y0, x1, y1] = face.lit_rect.map(|v| v as f32);
            let far = Vec2::new(
                (c.x - x0).abs().max((x1 - c.x).abs()),
                (c.y - y0).abs().max((y1 - c.y).abs()),
            );
            (c, far.length())
        }
    }
}

/// Polar-sampled irradiance at one receiver from one face: Σ ξ₁·g(p) over the pattern, eight
/// samples at a time (`Lanes`), the last N mod 8 one by one.
#[inline(always)]
fn polar_face<L: Lanes>(
    face: &PreparedFace,
    cube: bool,
    pattern: &Pattern,
    rot: (f32, Vec2),
    radius: SampleRadius,
    x: Vec3,
    n: Vec3,
) -> Vec3 {
    let (c, r_pix) = disc(face, cube, radius, x);
    let (shift, rotation) = rot;
    let wide_end = pattern.xi1.len() / 8 * 8;
    let mut sum = polar_wide::<L>(face, pattern, wide_end, (c, r_pix), rot, x, n);
    for k in wide_end..pattern.xi1.len() {
        let mut xi1 = pattern.xi1[k] + shift;
        if xi1 >= 1.0 {
            xi1 -= 1.0;
        }
        let (dx, dy) = (pattern.dx[k], pattern.dy[k]);
        // Rotate the pattern direction by the receiver's angle shift.
        let dir = Vec2::new(dx * rotation.y + dy * rotation.x, dy * rotation.y - dx * rotation.x);
        let p = c + (r_pix * xi1) * dir;
        if let Some(i) = face.pixel_at(p.x, p.y) {
            sum += xi1 * packed_term(face, i, x, n);
        }
    }
    // a_pix = 1 in pixel units.
    sum * (TAU * r_pix * r_pix / pattern.xi1.len() as f32)
}

impl PreparedFace {
    /// The pixel under continuous pixel coordinates (px, py), `None` outside the face (or for
    /// NaN). Inside, truncation is the floor, without libm's `floorf` (baseline x86-64 has no
    /// rounding instruction).
    #[inline(always)]
    fn pixel_at(&self, px: f32, py: f32) -> Option<usize> {
        let n = self.size as f32;
        if !(px >= 0.0 && py >= 0.0 && px < n && py < n) {
            return None;
        }
        let size = self.size as usize;
        let (i, j) = ((px as usize).min(size - 1), (py as usize).min(size - 1));
        Some(j * size + i)
    }
}

/// `term` of pixel `i` of `face` from its packed record, as the lanes take it (`lane_terms`):
/// the far field from the record, the near field from the exact pixel.
#[inline(always)]
fn packed_term(face: &PreparedFace, i: usize, x: Vec3, n: Vec3) -> Vec3 {
    let e = face.packed.unpack(face.packed.record(i));
    let d = x - e.position;
    let d2 = d.length_squared();
    let (cos_r, cos_p) = (-n.dot(d), e.normal.dot(d));
    if cos_p <= 0.0 {
        return Vec3::ZERO;
    }
    if d2 < NEAR * e.disc {
        return near_term(&face.pixels[i], x, n);
    }
    if cos_r <= 0.0 {
        return Vec3::ZERO;
    }
    e.flux_over_pi * (cos_p * cos_r / (d2 * (d2 + e.disc)))
}

/// Σ ξ₁·g(p) over the first `end` (a multiple of 8) pattern samples, 8 lanes at a time: the
/// lanes' packed records (`packed`) are prefetched a chunk ahead and loaded together, the
/// far-field term runs in the lanes, and the rare lanes within the near field take
/// `near_term` on the exact pixel.
#[inline(always)]
fn polar_wide<L: Lanes>(
    face: &PreparedFace,
    pattern: &Pattern,
    end: usize,
    (c, r_pix): (Vec2, f32),
    (shift, rotation): (f32, Vec2),
    x: Vec3,
    n: Vec3,
) -> Vec3 {
    let splat = L::splat;
    let (zero, one) = (splat(0.0), splat(1.0));
    let size = face.size as usize;
    let table = face.packed.words();
    let size_f = splat(face.size as f32);
    let (cx, cy, r, sh) = (splat(c.x), splat(c.y), splat(r_pix), splat(shift));
    let (rs, rc) = (splat(rotation.x), splat(rotation.y));
    let receiver = LaneReceiver::new(x, n);
    let mut acc = [zero; 3];
    let mut near = Vec3::ZERO;
    // Each chunk first finds its samples' records and prefetches them, then loads them: the
    // loop with the loads holds too few iterations in flight to overlap their cache misses.
    let nowhere = L::locate::<PACKED_FLOATS>(table, L::rows(zero, zero, zero, 1, 1));
    let (mut xis, mut masks, mut records) = ([zero; CHUNK], [zero; CHUNK], [nowhere; CHUNK]);
    for start in (0..end).step_by(8 * CHUNK) {
        let count = (end - start).min(8 * CHUNK) / 8;
        for j in 0..count {
            let k = start + 8 * j;
            let mut xi1 = L::load(&pattern.xi1, k) + sh;
            xi1 = xi1.ge(one).select(xi1 - one, xi1);
            let (dx, dy) = (L::load(&pattern.dx, k), L::load(&pattern.dy, k));
            let t = r * xi1;
            let px = t.mul_add(dx.mul_add(rc, dy * rs), cx);
            let py = t.mul_add(dy.mul_add(rc, -(dx * rs)), cy);
            let inside = px.ge(zero) & py.ge(zero) & px.lt(size_f) & py.lt(size_f);
            let at = L::locate::<PACKED_FLOATS>(table, L::rows(px, py, inside, size, face.packed.pitch));
            if inside.bits() != 0 {
                L::prefetch(&at);
            }
            (xis[j], masks[j], records[j]) = (xi1, inside, at);
        }
        for j in 0..count {
            let (xi1, inside, at) = (xis[j], masks[j], &records[j]);
            if inside.bits() == 0 {
                continue;
            }
            // Lanes outside the face read row 0 (`Lanes::rows`); the mask zeroes their term.
            let words = L::records(at);
            let ([ppx, ppy, ppz], [pnx, pny, pnz], [fr, fg, fb], disc) = unpack_lanes(words);
            let (q, near_lanes) = lane_terms([ppx, ppy, ppz, pnx, pny, pnz, disc], &receiver, inside);
            let w = xi1 * q;
            acc[0] = fr.mul_add(w, acc[0]);
            acc[1] = fg.mul_add(w, acc[1]);
            acc[2] = fb.mul_add(w, acc[2]);
            let near_mask = near_lanes.bits();
            if near_mask != 0 {
                for (l, xi) in xi1.to_array().into_iter().enumerate() {
                    if near_mask & (1 << l) != 0 {
                        near += xi * near_term(&face.pixels[face.packed.pixel(at.row(l))], x, n);
                    }
                }
            }
        }
    }
    Vec3::new(acc[0].reduce_add(), acc[1].reduce_add(), acc[2].reduce_add()) + near
}

/// Groups of 8 polar samples whose records `polar_wide` prefetches before it loads them.
const CHUNK: usize = 16;

/// A receiver (x, n) splatted into lanes.
struct LaneReceiver<L> {
    x: [L; 3],
    /// −n.
    minus_n: [L; 3],
    /// x's largest coordinate in magnitude, for `ROUNDING`.
    extent: L,
}

impl<L: Lanes> LaneReceiver<L> {
    #[inline(always)]
    fn new(x: Vec3, n: Vec3) -> Self {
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
fn near_behind<L: Lanes>(pixel: [L; 7], r: &LaneReceiver<L>) -> L {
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
fn add_near_lanes<L: Lanes>(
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
fn records<L: Lanes>(table: &[Vec<f32>; PIXEL_FLOATS], k: usize) -> ([L; 7], [L; 3]) {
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
fn accumulate<L: Lanes>(acc: &mut [L; 3], flux: [L; 3], q: L) {
    for (a, f) in acc.iter_mut().zip(flux) {
        *a = f.mul_add(q, *a);
    }
}

/// `term`'s far field in lanes, without the flux: q = [n_p·(x − x_p)]₊·[n·(x_p − x)]₊ /
/// (d²·(d² + A_p/π)) from each lane's pixel (position, normal, disc), zero outside `mask` and
/// in the lanes within the near field, which the second value flags (within `mask`, and in
/// front of the pixel) for `near_term`.
#[inline(always)]
fn lane_terms<L: Lanes>(pixel: [L; 7], r: &LaneReceiver<L>, mask: L) -> (L, L) {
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

/// `rsm-full` at one receiver from one face: Σ g(p) over every lit pixel; with a far field,
/// over its pixels but for the block around the receiver, and over the face's own pixels in
/// that block; with a chain of far fields (each half the size of the one before), each level
/// sums the ring between its block and the next coarser level's. Adds the terms it evaluated
/// to `evaluated`.
#[inline(always)]
fn full_face<L: Lanes>(face: &PreparedFace, x: Vec3, n: Vec3, evaluated: &mut u64) -> Vec3 {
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
fn block_sum<L: Lanes>(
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

impl FarFace {
    /// Block `b` of this level's pixels as the finer level's pixels it covers.
    fn fine_rect(&self, [c0, r0, c1, r1]: [i64; 4]) -> [i64; 4] {
        let f = self.factor as i64;
        [c0 * f, r0 * f, (c1 + 1) * f - 1, (r1 + 1) * f - 1]
    }

    /// The far pixels [c0, c1] × [r0, r1] within `NEAR_BLOCK` of the one `x` projects into on
    /// `fine` (the face this one is far field of), `None` where it projects nowhere on it.
    fn block(&self, fine: &RsmFace, x: Vec3) -> Option<[i64; 4]> {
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

/// Σ g(p) over the lit pixels of `face`, eight at a time from its `lit_lanes`, whose padding
/// records (zero normal and disc) add nothing; but for the pixels inside `skip` (a block of
/// columns and rows, with each record's column and row).
#[inline(always)]
fn lit_sum<L: Lanes>(face: &PreparedFace, x: Vec3, n: Vec3, skip: Option<([i64; 4], &[f32], &[f32])>) -> Vec3 {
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

/// `rsm-full` over every face of `rsm` at a block of receivers, on the CPU's best lanes.
struct FullBlock<'a> {
    rsm: &'a PreparedRsm,
    receivers: &'a [Receiver],
    e: &'a mut [Vec3],
    evaluated: &'a mut u64,
}

impl WithLanes for FullBlock<'_> {
    type Output = ();
    #[inline(always)]
    fn run<L: Lanes>(self) {
        for f in &self.rsm.faces {
            for (r, e) in self.receivers.iter().zip(&mut *self.e) {
                let (x, n) = (r.position, r.normal);
                if f.behind(x, n) {
                    continue;
                }
                *e += full_face::<L>(f, x, n, self.evaluated);
            }
        }
    }
}

/// The polar pattern of every face of `rsm` at a block of receivers, on the CPU's best lanes.
struct PolarBlock<'a> {
    rsm: &'a PreparedRsm,
    radius: SampleRadius,
    receivers: &'a [Receiver],
    streams: &'a [Stream],
    e: &'a mut [Vec3],
    evaluated: &'a mut u64,
}

impl WithLanes for PolarBlock<'_> {
    type Output = ();
    #[inline(always)]
    fn run<L: Lanes>(self) {
        let rsm = self.rsm;
        for (k, f) in rsm.faces.iter().enumerate() {
            for ((r, e), stream) in self.receivers.iter().zip(&mut *self.e).zip(self.streams) {
                let (x, n) = (r.position, r.normal);
                if f.behind(x, n) {
                    continue;
                }
                let shift = stream.get(k as u32, 0);
                let angle = TAU * stream.get(k as u32, 1);
                let rot = (shift, Vec2::new(angle.sin(), angle.cos()));
                *e += polar_face::<L>(f, rsm.cube, &rsm.pattern, rot, self.radius, x, n);
                *self.evaluated += rsm.pattern.xi1.len() as u64;
            }
        }
    }
}

/// Indirect irradiance at receiver `r` from one light's RSM. The receiver's key seeds the
/// random rotation, so that every receiver has its own. Adds the RSM samples it evaluated to
/// `evaluated`.
pub fn irradiance_at(rsm: &PreparedRsm, params: &GatherParams, r: &Receiver, evaluated: &mut u64) -> Vec3 {
    let mut e = [Vec3::ZERO];
    add_irradiance(rsm, params, std::slice::from_ref(r), &mut e, evaluated);
    e[0]
}

/// `irradiance_at` for a block of receivers, added to `acc` (one entry each). It runs face by
/// face over the whole block, so one face's pixels stay in cache while the block's receivers,
/// neighbours on a chart, sample the same part of it; each receiver's sum keeps the order of
/// a receiver-by-receiver loop, so the result is bit for bit the same.
pub fn add_irradiance(
    rsm: &PreparedRsm,
    params: &GatherParams,
    receivers: &[Receiver],
    acc: &mut [Vec3],
    evaluated: &mut u64,
) {
    let mut e = vec![Vec3::ZERO; receivers.len()];
    match params.method {
        Method::RsmFull => lanes::dispatch(FullBlock {
            rsm,
            receivers,
            e: &mut e,
            evaluated,
        }),
        _ => {
            let streams: Vec<Stream> = receivers
                .iter()
                .map(|r| Stream::new(params.seed, purpose::GATHER_ROTATION, rsm.key, r.key))
                .collect();
            lanes::dispatch(PolarBlock {
                rsm,
                radius: params.radius,
                receivers,
                streams: &streams,
                e: &mut e,
                evaluated,
            });
        }
    }
    for (a, e) in acc.iter_mut().zip(e) {
        *a += e;
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::rsm::{Projection, RsmFace, RsmPixel};
    use crate::source::SourceId;

    /// An orthographic RSM looking straight down at a uniform disc of radius 2 in y = 0 with
    /// radiosity 1 (ρ = E⊥ = 1): each lit pixel reflects its own area in lumens.
    fn disc_rsm(size: u32) -> Rsm {
        let face = RsmFace {
            origin: Vec3::new(0.0, 10.0, 0.0),
            forward: Vec3::NEG_Y,
            right: Vec3::X,
            up: Vec3::NEG_Z,
            projection: Projection::Orthographic { half_extent: 2.0 },
            size,
        };
        let area = face.ortho_pixel_area();
        let pixels = (0..size * size)
            .map(|k| {
                let (o, _) = face.ray((k % size) as f32 + 0.5, (k / size) as f32 + 0.5);
                let p = Vec3::new(o.x, 0.0, o.z);
                if p.length() > 2.0 {
                    return RsmPixel {
                        depth: f32::INFINITY,
                        ..Default::default()
                    };
                }
                RsmPixel {
                    position: p,
                    normal: Vec3::Y,
                    flux: Vec3::splat(area),
                    albedo: Vec3::ONE,
                    depth: 10.0,
                    footprint: area,
                    solid_angle: 0.0,
                }
            })
            .collect();
        Rsm {
            light: SourceId::Punctual(0),
            owner: SourceId::Punctual(0),
            key: 0,
            faces: vec![crate::rsm::RsmImage::new(face, pixels)],
            share: 1.0,
        }
    }

    /// The lanes hold record k's floats at k in every lane, across the tasks' block boundaries
    /// (records 0..n for n just past two blocks, and none).
    #[test]
    fn the_lanes_hold_each_record_where_it_lies() {
        let record = |k: usize| {
            let f = k as f32;
            PixelLight {
                position: Vec3::new(f, f + 0.25, f + 0.5),
                normal: Vec3::new(-f, 1.0, 2.0 * f),
                flux_over_pi: Vec3::new(3.0 * f, 0.125, f * f),
                disc: 1.0 / (f + 1.0),
            }
        };
        let n = 2 * 4096 + 37;
        let lanes = lanes_of(n, record);
        for (j, lane) in lanes.iter().enumerate() {
            assert_eq!(lane.len(), n);
            for (k, v) in lane.iter().enumerate() {
                let floats: [f32; PIXEL_FLOATS] = bytemuck::cast(record(k));
                assert_eq!(v.to_bits(), floats[j].to_bits(), "lane {j}, record {k}");
            }
        }
        assert!(lanes_of(0, record).iter().all(Vec::is_empty));
    }

    fn at_height_one(rsm: &Rsm, method: Method, samples: u32, radius: SampleRadius) -> f32 {
        let params = GatherParams {
            method,
            samples,
            radius,
            seed: 3,
            bounces: crate::settings::Bounces::Fixed(1),
        };
        let prep = PreparedRsm::new(rsm, &params);
        let r = Receiver {
            position: Vec3::Y,
            normal: Vec3::NEG_Y,
            geometric_normal: Vec3::NEG_Y,
            key: 0,
            back: false,
        };
        irradiance_at(&prep, &params, &r, &mut 0).x
    }

    /// A block of receivers over `disc_rsm`, some within the near field (almost on the disc).
    fn block_receivers() -> Vec<Receiver> {
        (0..64)
            .map(|k| {
                let (u, v) = ((k % 8) as f32 * 0.6 - 2.1, (k / 8) as f32 * 0.6 - 2.1);
                let n = Vec3::new(0.3 * u, -1.0, 0.2 * v).normalize();
                Receiver {
                    position: Vec3::new(u, if k % 5 == 0 { 0.002 } else { 0.5 + 0.1 * v }, v),
                    normal: n,
                    geometric_normal: n,
                    key: k,
                    back: false,
                }
            })
            .collect()
    }

    /// The block's sums on each lane kind this CPU has: baseline, AVX, and `dispatch`'s (AVX2
    /// with its gathers, where the CPU has it).
    fn on_every_kind(
        prep: &PreparedRsm,
        params: &GatherParams,
        receivers: &[Receiver],
    ) -> Vec<(&'static str, Vec<Vec3>)> {
        let streams: Vec<Stream> = receivers
            .iter()
            .map(|r| Stream::new(params.seed, purpose::GATHER_ROTATION, prep.key, r.key))
            .collect();
        let run = |kind: usize| {
            let (mut e, mut evaluated) = (vec![Vec3::ZERO; receivers.len()], 0);
            // The job, run on lane kind `kind`: `None` where the CPU lacks it.
            macro_rules! on_kind {
                ($job:expr) => {
                    match kind {
                        0 => Some(lanes::baseline($job)),
                        1 => lanes::avx_only($job),
                        _ => Some(lanes::dispatch($job)),
                    }
                };
            }
            let ran = if params.method == Method::RsmFull {
                on_kind!(FullBlock {
                    rsm: prep,
                    receivers,
                    e: &mut e,
                    evaluated: &mut evaluated,
                })
            } else {
                on_kind!(PolarBlock {
                    rsm: prep,
                    radius: params.radius,
                    receivers,
                    streams: &streams,
                    e: &mut e,
                    evaluated: &mut evaluated,
                })
            };
            ran.map(|_| e)
        };
        [(0, "baseline"), (1, "avx"), (2, lanes::kind())]
            .into_iter()
            .filter_map(|(k, name)| run(k).map(|e| (name, e)))
            .collect()
    }

    /// Every lane kind gives the same bits for the polar sums and the `rsm-full` sums of a
    /// block of receivers, near-field lanes (a receiver almost on the disc) included, but
    /// AVX2 + FMA, whose fused multiply-adds keep them within 1e-5; and
    /// `rsm-full`'s lanes give what the pixel-by-pixel sum of `term` does, up to rounding.
    #[test]
    fn every_lane_kind_gathers_the_same_sums() {
        let rsm = disc_rsm(64);
        let receivers = block_receivers();
        for method in [Method::Rsm, Method::RsmFull] {
            let params = GatherParams {
                method,
                samples: 403,
                radius: SampleRadius::COVER,
                seed: 5,
                bounces: crate::settings::Bounces::Fixed(1),
            };
            let prep = PreparedRsm::new(&rsm, &params);
            let kinds = on_every_kind(&prep, &params, &receivers);
            let (_, base) = &kinds[0];
            let lit = base.iter().filter(|e| e.x > 0.0).count();
            assert!(lit >= 48, "{method}: {lit} of 64 receivers see the disc");
            for (name, e) in &kinds[1..] {
                for (k, (f, b)) in e.iter().zip(base).enumerate() {
                    if *name == lanes::kind() && lanes::fuses_mul_add() {
                        // Its fused multiply-adds round once where the others round twice.
                        assert!(
                            (*f - *b).abs().max_element() <= 1e-5 * b.max_element(),
                            "{method}: receiver {k} on {name}: {f} against {b}"
                        );
                    } else {
                        assert_eq!(
                            f.to_array().map(f32::to_bits),
                            b.to_array().map(f32::to_bits),
                            "{method}: receiver {k} on {name}"
                        );
                    }
                }
            }
            if method == Method::RsmFull {
                let face = &prep.faces[0];
                for (r, b) in receivers.iter().zip(base) {
                    let scalar: Vec3 = face
                        .lit
                        .iter()
                        .map(|&i| term(&face.pixels[i as usize], r.position, r.normal))
                        .sum();
                    assert!(
                        (b.x - scalar.x).abs() <= 1e-5 * scalar.x.max(1e-3),
                        "rsm-full lanes {} vs pixel by pixel {}",
                        b.x,
                        scalar.x
                    );
                }
            }
        }
    }

    /// The polar estimate from the packed records (every lane kind, the tail of N mod 8
    /// samples and chunks of prefetched samples included) is the estimate from the exact
    /// pixels at the same samples, to within the octahedral normal's 1e-4 rad: pixels with
    /// tilted normals, pixel by pixel with `term`.
    #[test]
    fn the_packed_polar_gather_keeps_the_exact_pixels_estimate() {
        let mut rsm = disc_rsm(64);
        let mut uniform = crate::testing::uniforms(0x71);
        for p in &mut rsm.faces[0].pixels {
            p.normal = Vec3::new(0.6 * uniform() - 0.3, 1.0, 0.6 * uniform() - 0.3).normalize();
        }
        let params = GatherParams {
            method: Method::Rsm,
            samples: 403,
            radius: SampleRadius::COVER,
            seed: 9,
            bounces: crate::settings::Bounces::Fixed(1),
        };
        let prep = PreparedRsm::new(&rsm, &params);
        let receivers = block_receivers();
        let (_, packed) = &on_every_kind(&prep, &params, &receivers)[0];
        let (face, pattern, n) = (&prep.faces[0], &prep.pattern, prep.pattern.xi1.len());
        let mut compared = 0;
        for (r, got) in receivers.iter().zip(packed) {
            if face.behind(r.position, r.normal) {
                continue;
            }
            let stream = Stream::new(params.seed, purpose::GATHER_ROTATION, prep.key, r.key);
            let (shift, angle) = (stream.get(0, 0), TAU * stream.get(0, 1));
            let (sin, cos) = angle.sin_cos();
            let (c, r_pix) = disc(face, prep.cube, params.radius, r.position);
            let mut exact = Vec3::ZERO;
            for k in 0..n {
                let xi1 = (pattern.xi1[k] + shift).fract();
                let (dx, dy) = (pattern.dx[k], pattern.dy[k]);
                let dir = Vec2::new(dx * cos + dy * sin, dy * cos - dx * sin);
                let p = c + (r_pix * xi1) * dir;
                if let Some(i) = face.pixel_at(p.x, p.y) {
                    exact += xi1 * term(&face.pixels[i], r.position, r.normal);
                }
            }
            exact *= TAU * r_pix * r_pix / n as f32;
            assert!(
                (got.x - exact.x).abs() <= 3e-4 * exact.x + 1e-9,
                "receiver {}: packed {} against exact {}",
                r.key,
                got.x,
                exact.x
            );
            compared += (exact.x > 0.0) as usize;
        }
        assert!(compared >= 48, "{compared} receivers compared");
    }

    /// `rsm-full`'s irradiance (red) at `position`, facing down, and the terms it evaluated.
    fn full_at(rsm: &Rsm, position: Vec3) -> (f32, u64) {
        let params = GatherParams {
            seed: 3,
            ..GatherParams::rsm_full()
        };
        let prep = PreparedRsm::new(rsm, &params);
        assert_eq!(prep.faces[0].far.is_some(), rsm.faces[0].far.is_some());
        let r = Receiver {
            position,
            normal: Vec3::NEG_Y,
            geometric_normal: Vec3::NEG_Y,
            key: 0,
            back: false,
        };
        let mut evaluated = 0;
        (irradiance_at(&prep, &params, &r, &mut evaluated).x, evaluated)
    }

    /// With a far field (the same disc drawn at 32²), `rsm-full` keeps the coaxial disc's
    /// closed form E = B·R²/(R² + H²) = 0.8 at H = 1, and what every pixel gives 2 cm above the
    /// disc, off its axis, where the near block's own pixels take over, for far fewer terms.
    #[test]
    fn a_far_field_keeps_the_coaxial_disc() {
        let fine = disc_rsm(256);
        let mut rsm = fine.clone();
        rsm.faces[0].far = Some(Box::new(disc_rsm(32).faces[0].clone()));
        let at = full_at;
        let near = Vec3::new(0.3, 0.02, -0.2);
        let (all, all_terms) = at(&fine, near);
        let (with_far, far_terms) = at(&rsm, near);
        assert!(far_terms * 4 < all_terms, "{far_terms} of {all_terms} terms");
        assert!(
            (with_far / all - 1.0).abs() < 0.005,
            "far field {with_far}, every pixel {all}"
        );
        let (axis, _) = at(&rsm, Vec3::Y);
        assert!((axis / 0.8 - 1.0).abs() < 0.005, "far field at H = 1: {axis}");
    }

    /// `near_term`'s early zero for a square wholly behind the receiver's plane gives what the
    /// clipped polygon gives, bit for bit: over receivers lifted a little above pixels of their
    /// own plane (where it fires) and tilted ones whose plane cuts the square (where it must
    /// not), in a scene 100 units across. Fails with the bound's 1.5 taken as 0.5.
    #[test]
    fn the_near_terms_early_zero_is_the_clipped_squares() {
        let mut random = crate::testing::uniforms(11);
        let (mut zeros, mut lit, mut skips, mut bound) = (0, 0, 0, 0);
        for k in 0..4000 {
            let centre = Vec3::new(random(), random(), random()) * 100.0 - 50.0;
            let normal = Vec3::new(random() - 0.5, random() - 0.5, random() - 0.5).normalize();
            let e = PixelLight {
                position: centre,
                normal,
                flux_over_pi: Vec3::ONE,
                disc: 1e-4 * (0.5 + random()),
            };
            let h = 0.5 * (PI * e.disc).sqrt();
            let (t, b) = normal.any_orthonormal_pair();
            let lift = h * 10f32.powf(-3.0 * random());
            let x =
                centre + (2.0 * random() - 1.0) * 3.0 * h * t + (2.0 * random() - 1.0) * 3.0 * h * b + lift * normal;
            // Every other receiver faces away from its own plane, tilted by up to 0.3 rad.
            let tilt = if k % 2 == 0 { 0.0 } else { 0.3 * random() };
            let n = (-normal * tilt.cos() + t * tilt.sin()).normalize();
            let n = if k % 4 == 1 { -n } else { n };
            let got = near_term(&e, x, n);
            let want = if e.normal.dot(x - e.position) <= ROUNDING * x.abs().max(e.position.abs()).max_element() {
                Vec3::ZERO
            } else {
                near_square(&e, x, n, h)
            };
            assert_eq!(
                got.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits),
                "case {k}"
            );
            zeros += usize::from(want == Vec3::ZERO);
            lit += usize::from(want.max_element() > 0.0);
            // The lanes' form of the bound, on every lane kind: where it skips the call, the
            // clipped square gives nothing.
            let floats: [f32; PIXEL_FLOATS] = bytemuck::cast(e);
            let pixel = [0, 1, 2, 3, 4, 5, 9].map(|j| floats[j]);
            for (kind, skipped) in [
                ("best", lanes::dispatch(Behind { pixel, x, n })),
                ("baseline", lanes::baseline(Behind { pixel, x, n })),
            ] {
                if skipped {
                    assert_eq!(want, Vec3::ZERO, "case {k} on {kind}: skipped a lit square");
                }
                skips += usize::from(skipped);
            }
            let rounding = ROUNDING * x.abs().max(e.position.abs()).max_element();
            let tilt = (1.0 - n.dot(e.normal).powi(2)).max(0.0).sqrt();
            bound += usize::from(n.dot(e.position - x) + 1.5 * h * tilt < -2.0 * rounding);
        }
        assert!(zeros > 1000 && lit > 1000, "{zeros} zero, {lit} lit");
        // The lanes skip what `near_term`'s bound zeroes, on both kinds, but for rounding.
        assert!(bound > 500, "{bound} zeroed by the bound");
        assert!(
            skips.abs_diff(2 * bound) <= 4,
            "{skips} skipped on two kinds, {bound} by the bound"
        );
    }

    /// `near_behind` on one pixel in every lane.
    struct Behind {
        pixel: [f32; 7],
        x: Vec3,
        n: Vec3,
    }

    impl WithLanes for Behind {
        type Output = bool;
        fn run<L: Lanes>(self) -> bool {
            let behind = near_behind(self.pixel.map(L::splat), &LaneReceiver::new(self.x, self.n));
            behind.bits() == 0xff
        }
    }

    /// `block_sum` on the best lanes and the baseline's for one rectangle, with the lit pixels
    /// it counted.
    struct Rows<'a> {
        face: &'a PreparedFace,
        rect: [i64; 4],
        skip: Option<[i64; 4]>,
        x: Vec3,
        n: Vec3,
    }

    impl WithLanes for Rows<'_> {
        type Output = (Vec3, u64);
        fn run<L: Lanes>(self) -> (Vec3, u64) {
            let mut count = 0;
            let e = block_sum::<L>(self.face, self.rect, self.skip, self.x, self.n, &mut count);
            (e, count)
        }
    }

    /// The rows in lanes sum what summing the lit pixels one by one with `term` sums (the loop
    /// they replaced, here in f64): within 10⁻⁵ on every lane kind and with the same count, over
    /// rectangles that run off the face, beside and around a skipped block, at receivers above
    /// the disc and within its pixels' near field. Fails when a run beside the block is left out.
    #[test]
    fn block_rows_in_lanes_sum_what_the_pixels_sum() {
        let mut rsm = disc_rsm(64);
        for (k, p) in rsm.faces[0].pixels.iter_mut().enumerate() {
            p.normal = Vec3::new(0.2 * ((k % 7) as f32 - 3.0) / 3.0, 1.0, 0.1 * ((k % 5) as f32 - 2.0)).normalize();
        }
        rsm.faces[0].far = Some(Box::new(disc_rsm(32).faces[0].clone()));
        let prep = PreparedRsm::new(&rsm, &GatherParams::rsm_full());
        let face = &prep.faces[0];
        let size = face.size as i64;
        let pixels = |[c0, r0, c1, r1]: [i64; 4], skip: Option<[i64; 4]>, x: Vec3, n: Vec3| {
            let (mut e, mut count) = (glam::DVec3::ZERO, 0u64);
            for j in r0.max(0)..=r1.min(size - 1) {
                for i in c0.max(0)..=c1.min(size - 1) {
                    let skipped = skip.is_some_and(|[s0, t0, s1, t1]| (s0..=s1).contains(&i) && (t0..=t1).contains(&j));
                    let p = &face.pixels[(j * size + i) as usize];
                    if !skipped && p.flux_over_pi.max_element() > 0.0 {
                        e += term(p, x, n).as_dvec3();
                        count += 1;
                    }
                }
            }
            (e.as_vec3(), count)
        };
        let mut cases = 0;
        for x in [
            Vec3::new(0.3, 0.5, -0.2),
            Vec3::new(-0.7, 0.01, 0.4),
            Vec3::new(1.9, 0.002, 0.1),
        ] {
            let n = Vec3::new(0.1, -1.0, 0.2).normalize();
            for (rect, skip) in [
                ([-3, -3, 20, 20], None),
                ([-3, -3, 20, 20], Some([5, 4, 9, 11])),
                ([10, 12, 47, 30], Some([22, 15, 30, 21])),
                ([40, 20, 70, 70], Some([50, 30, 60, 40])),
                ([0, 0, 63, 63], Some([30, 30, 33, 33])),
            ] {
                let (want, count) = pixels(rect, skip, x, n);
                let row = || Rows { face, rect, skip, x, n };
                for (kind, (got, got_count)) in [("best", lanes::dispatch(row())), ("baseline", lanes::baseline(row()))]
                {
                    assert_eq!(got_count, count, "{kind} at {x}, {rect:?} but {skip:?}");
                    let scale = want.max_element().max(1e-12);
                    assert!(
                        (got - want).abs().max_element() <= 1e-5 * scale,
                        "{kind} at {x}, {rect:?} but {skip:?}: {got} against {want}"
                    );
                }
                cases += usize::from(want.max_element() > 0.0);
            }
        }
        assert!(cases >= 10, "{cases} cases with light");
    }

    /// A chain of far fields (the disc at 128², 64², 32² and 16², each the next's fine level)
    /// keeps the closed form and the all-pixel sum near the disc as one level of 16² does, and
    /// evaluates far fewer terms than the one level of 32² of the test above: the finest
    /// block covers 9 × 2 of the face's pixels a side instead of 9 × 8.
    #[test]
    fn a_chain_of_far_fields_keeps_the_coaxial_disc() {
        let fine = disc_rsm(256);
        let mut chain = fine.clone();
        let mut far = None;
        for size in [16, 32, 64, 128] {
            let mut level = disc_rsm(size).faces[0].clone();
            level.far = far.map(Box::new);
            far = Some(level);
        }
        chain.faces[0].far = far.map(Box::new);
        let mut single = fine.clone();
        single.faces[0].far = Some(Box::new(disc_rsm(32).faces[0].clone()));
        let at = full_at;
        for near in [
            Vec3::new(0.3, 0.02, -0.2),
            Vec3::new(-1.1, 0.05, 0.9),
            Vec3::new(1.7, 0.01, 0.0),
        ] {
            let (all, _) = at(&fine, near);
            let (with_chain, chain_terms) = at(&chain, near);
            let (_, single_terms) = at(&single, near);
            assert!(
                chain_terms * 3 < single_terms,
                "{chain_terms} against {single_terms} terms"
            );
            assert!(
                (with_chain / all - 1.0).abs() < 0.01,
                "at {near}: chain {with_chain}, every pixel {all}"
            );
        }
        let (axis, _) = at(&chain, Vec3::Y);
        assert!((axis / 0.8 - 1.0).abs() < 0.005, "chain at H = 1: {axis}");
    }

    /// Coaxial disc: E₁ = B·R²/(R² + H²) = 0.8 for R = 2, H = 1, B = 1.
    #[test]
    fn every_pixel_and_the_polar_pattern_meet_the_coaxial_disc() {
        let rsm = disc_rsm(256);
        let full = at_height_one(&rsm, Method::RsmFull, 1, SampleRadius::COVER);
        assert!((full / 0.8 - 1.0).abs() < 0.005, "rsm-full {full}");
        // The ξ₁-weighted polar pattern is unbiased: 4096 points land within 2%, whether the
        // disc is the paper's half width (exactly the reflector here) or covers the lit pixels.
        for radius in [SampleRadius::Fraction(0.5), SampleRadius::COVER] {
            let polar = at_height_one(&rsm, Method::Rsm, 4096, radius);
            assert!((polar / 0.8 - 1.0).abs() < 0.02, "rsm {radius}: {polar}");
        }
    }

    #[test]
    fn a_receiver_facing_away_gets_nothing() {
        let rsm = disc_rsm(64);
        let params = GatherParams::rsm_full();
        let prep = PreparedRsm::new(&rsm, &params);
        let up = Receiver {
            position: Vec3::Y,
            normal: Vec3::Y,
            geometric_normal: Vec3::Y,
            key: 0,
            back: false,
        };
        assert_eq!(irradiance_at(&prep, &params, &up, &mut 0), Vec3::ZERO);
    }

    #[test]
    fn a_share_of_the_budget_rounds_and_stays_within_one_and_n() {
        let params = |samples| GatherParams {
            method: Method::Rsm,
            samples,
            radius: SampleRadius::COVER,
            seed: 0,
            bounces: crate::settings::Bounces::Fixed(1),
        };
        assert_eq!(params(400).samples_for(1.0), 400);
        assert_eq!(params(400).samples_for(0.25), 100);
        assert_eq!(params(400).samples_for(1e-6), 1);
        assert_eq!(params(u32::MAX).samples_for(0.5), u32::MAX);
    }
}
