//! The paper's polar pattern: the disc each face is sampled in, and the polar sum at a
//! receiver, eight samples at a time.

use std::f32::consts::TAU;

use glam::{Vec2, Vec3};

use super::face::PreparedFace;
use super::kernels::{LaneReceiver, lane_terms};
use super::near::{NEAR, near_term};
use crate::gather::packed::{PACKED_FLOATS, unpack_lanes};
use crate::lanes::Lanes;
use crate::sampling::r2;
use crate::settings::SampleRadius;

/// The fixed polar pattern: ξ₁ and the direction (sin 2πξ₂, cos 2πξ₂) per sample, as
/// structure of arrays for the 8-wide loop.
pub struct Pattern {
    pub(in crate::gather) xi1: Vec<f32>,
    pub(in crate::gather) dx: Vec<f32>,
    pub(in crate::gather) dy: Vec<f32>,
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
pub(super) fn disc_centre(face: &PreparedFace, cube: bool, x: Vec3) -> Vec2 {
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
pub(in crate::gather) fn disc(face: &PreparedFace, cube: bool, radius: SampleRadius, x: Vec3) -> (Vec2, f32) {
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
pub(super) fn polar_face<L: Lanes>(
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

/// `term` of pixel `i` of `face` from its packed record, as the lanes take it (`lane_terms`):
/// the far field from the record, the near field from the exact pixel.
#[inline(always)]
pub(super) fn packed_term(face: &PreparedFace, i: usize, x: Vec3, n: Vec3) -> Vec3 {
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
pub(super) fn polar_wide<L: Lanes>(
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
pub(super) const CHUNK: usize = 16;
