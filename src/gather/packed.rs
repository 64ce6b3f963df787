//! An RSM pixel packed into 32 bytes for the polar gather's loads: one aligned load a
//! sample (a 40-byte record straddles two cache lines two times in five), the lanes' records
//! transposed in registers instead of ten `vgatherdps`, and a face of 256² pixels in 2 MB
//! instead of 2.6.
//!
//! The position, the flux and the disc stay exact (f32). The normal is octahedral, two signed
//! 16-bit values (within 1e-4 rad). Its decoded form is not of unit length; the flux is
//! stored divided by that length instead, so the term (Φ/π)·(n·d)·… comes out as with the
//! unit normal, without a square root in the loop.

use glam::Vec3;
use rayon::prelude::*;

use super::light::PixelLight;
use crate::lanes::{Lanes, SNORM16};

/// A pixel's position, its octahedral normal (u low, v high), its flux over π and over the
/// decoded normal's length, and its disc A_p/π.
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(32))]
pub(super) struct PackedPixel {
    position: [f32; 3],
    normal: u32,
    flux: [f32; 3],
    disc: f32,
}

/// A `PackedPixel`'s 32-bit words.
pub(super) const PACKED_FLOATS: usize = std::mem::size_of::<PackedPixel>() / 4;

/// A face's packed pixels, row by row.
pub(super) struct PackedFace {
    records: Vec<PackedPixel>,
    size: usize,
    /// Records from one row to the next: odd, so that rows a power of two of bytes apart do
    /// not all fall into the same cache sets (a 256² face's polar samples, 8 KiB apart, did,
    /// and ran at two thirds of the speed).
    pub(super) pitch: usize,
}

/// The octahedral code of unit vector `n`: (u, v) = (x, y)/‖n‖₁, folded over the diagonals
/// where z < 0, each rounded to a signed 16-bit value.
fn octahedral(n: Vec3) -> u32 {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    if l1 <= 0.0 || !l1.is_finite() {
        return 0;
    }
    let (mut u, mut v) = (n.x / l1, n.y / l1);
    if n.z < 0.0 {
        (u, v) = ((1.0 - v.abs()).copysign(u), (1.0 - u.abs()).copysign(v));
    }
    let q = |a: f32| ((a.clamp(-1.0, 1.0) * 32767.0).round() as i16) as u16 as u32;
    q(u) | (q(v) << 16)
}

/// The normal an octahedral code decodes to, as the lanes decode it (not of unit length):
/// (u, v, z = 1 − |u| − |v|), and where z < 0 the fold undone by moving u and v toward zero
/// by −z (u − sign(u)·(|u| + |v| − 1) = sign(u)·(1 − |v|)).
fn unfold(code: u32) -> Vec3 {
    let snorm = |b: u32| b as u16 as i16 as f32 * SNORM16;
    let (u, v) = (snorm(code), snorm(code >> 16));
    let z = 1.0 - u.abs() - v.abs();
    // maxps(−z, 0): 0 unless −z is above it.
    let t = if -z > 0.0 { -z } else { 0.0 };
    let toward_zero = |a: f32| a + if a >= 0.0 { -t } else { t };
    Vec3::new(toward_zero(u), toward_zero(v), z)
}

impl PackedFace {
    /// The pixels of a `size` × `size` face, row by row.
    pub(super) fn new(pixels: &[PixelLight], size: usize) -> Self {
        let pitch = size | 1;
        let mut records = vec![PackedPixel::default(); pitch * size];
        records
            .par_chunks_mut(pitch.max(1))
            .zip(pixels.par_chunks(size.max(1)))
            .for_each(|(row, from)| {
                for (r, p) in row.iter_mut().zip(from) {
                    let code = octahedral(p.normal);
                    let len = unfold(code).length();
                    *r = PackedPixel {
                        position: p.position.to_array(),
                        normal: code,
                        flux: if len > 0.0 { p.flux_over_pi / len } else { Vec3::ZERO }.to_array(),
                        disc: p.disc,
                    };
                }
            });
        PackedFace { records, size, pitch }
    }

    /// The face's pixel (row by row, without the pitch) that record `k` holds.
    pub(super) fn pixel(&self, k: usize) -> usize {
        k / self.pitch * self.size + k % self.pitch
    }

    /// The record that holds the face's pixel `i` (row by row).
    pub(super) fn record(&self, i: usize) -> usize {
        i / self.size.max(1) * self.pitch + i % self.size.max(1)
    }

    /// The records as the lanes load them.
    pub(super) fn words(&self) -> &[f32] {
        bytemuck::cast_slice(&self.records)
    }

    /// Record `k` as the lanes decode it: `PixelLight` with the unnormalised normal and the
    /// flux over its length.
    pub(super) fn unpack(&self, k: usize) -> PixelLight {
        let p = &self.records[k];
        PixelLight {
            position: Vec3::from_array(p.position),
            normal: unfold(p.normal),
            flux_over_pi: Vec3::from_array(p.flux),
            disc: p.disc,
        }
    }
}

/// `PackedFace::unpack` in lanes, from each lane's record: (position, normal, flux, disc),
/// bit for bit the scalar's.
#[inline(always)]
pub(super) fn unpack_lanes<L: Lanes>(words: [L; 8]) -> ([L; 3], [L; 3], [L; 3], L) {
    let [px, py, pz, code, r, g, b, disc] = words;
    let (zero, one, sign) = (L::splat(0.0), L::splat(1.0), L::splat(-0.0));
    let (u, v) = code.snorms();
    let z = one - u.abs() - v.abs();
    let t = (-z).max(zero);
    // u − sign(u)·t, as `unfold`'s u + (−t or t): t ≥ 0 takes u's sign bit by an `or`
    // (a 16-bit code's u is never −0).
    let nx = u - (t | (u & sign));
    let ny = v - (t | (v & sign));
    ([px, py, pz], [nx, ny, z], [r, g, b], disc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::{self, WithLanes};

    fn pixel(normal: Vec3, flux: Vec3, disc: f32, at: f32) -> PixelLight {
        PixelLight {
            position: Vec3::new(at, -2.0 * at, 0.5),
            normal: normal.normalize(),
            flux_over_pi: flux,
            disc,
        }
    }

    fn face() -> (Vec<PixelLight>, PackedFace) {
        let mut pixels = Vec::new();
        let mut uniform = crate::testing::uniforms(0x5eed);
        for k in 0..93 {
            let p: [f32; 5] = std::array::from_fn(|_| uniform());
            let n = Vec3::new(2.0 * p[0] - 1.0, 2.0 * p[1] - 1.0, 2.0 * p[2] - 1.0);
            let n = if n.length() < 1e-3 { Vec3::Z } else { n };
            pixels.push(pixel(
                n,
                Vec3::new(p[3], 0.3 * p[4], 40.0 * p[3] * p[4]),
                1e-3 * p[4],
                k as f32,
            ));
        }
        // The axes, both signs, and the unlit pixel.
        for n in [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_Z] {
            pixels.push(pixel(n, Vec3::splat(2.0), 1e-4, 1.0));
        }
        pixels.push(PixelLight::default());
        // A 10 × 10 face, whose rows lie 11 records apart.
        let packed = PackedFace::new(&pixels, 10);
        assert_eq!((pixels.len(), packed.pitch), (100, 11));
        (pixels, packed)
    }

    /// Each term's factors come back: the position and the disc exactly, the normal's
    /// direction within 1e-4 rad, and the flux along the unit normal within 2 ulps.
    #[test]
    fn packed_pixels_keep_the_term() {
        let (pixels, packed) = face();
        for (k, p) in pixels.iter().enumerate() {
            assert_eq!(packed.pixel(packed.record(k)), k);
            let q = packed.unpack(packed.record(k));
            assert_eq!((q.position, q.disc), (p.position, p.disc), "pixel {k}");
            if p.normal == Vec3::ZERO {
                assert_eq!(q.flux_over_pi, Vec3::ZERO);
                continue;
            }
            // sin of the angle (acos near 1 resolves only 3e-4 in f32).
            let angle = q.normal.normalize().cross(p.normal).length();
            assert!(angle < 1e-4, "pixel {k}: normal off by {angle} rad");
            // (Φ/π)·n·d with the decoded pair equals the unit normal's for any d.
            let along = q.flux_over_pi * q.normal.length();
            let off = (along - p.flux_over_pi).abs();
            assert!(
                off.cmple(p.flux_over_pi.abs() * 2.0 * f32::EPSILON).all(),
                "pixel {k}: flux {along} for {}",
                p.flux_over_pi
            );
        }
        // The axes decode exactly.
        let n = pixels.len();
        for (k, axis) in [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_Z]
            .iter()
            .enumerate()
        {
            assert_eq!(packed.unpack(packed.record(n - 7 + k)).normal, *axis);
        }
    }

    struct Unpack<'a>(&'a PackedFace, u32);
    impl WithLanes for Unpack<'_> {
        type Output = Vec<[f32; 10]>;
        #[inline(always)]
        fn run<L: Lanes>(self) -> Vec<[f32; 10]> {
            let (face, first) = (self.0, self.1);
            let rows = L::from_array(std::array::from_fn(|l| (first as usize + l) as f32));
            let n = face.records.len();
            let rows = L::rows(rows, L::splat(0.0), rows.ge(L::splat(0.0)), n, n);
            let at = L::locate::<PACKED_FLOATS>(face.words(), rows);
            let words = L::records(&at);
            let (p, n, f, d) = unpack_lanes(words);
            let lanes = [p[0], p[1], p[2], n[0], n[1], n[2], f[0], f[1], f[2], d].map(L::to_array);
            (0..8).map(|l| lanes.map(|v| v[l])).collect()
        }
    }

    /// Every lane kind unpacks each record to the scalar's bits.
    #[test]
    fn lanes_unpack_as_the_scalar_does() {
        let (pixels, packed) = face();
        let records = packed.records.len();
        assert!(records > pixels.len());
        for first in (0..records as u32).step_by(8) {
            let want: Vec<[f32; 10]> = (0..8)
                .map(|l| {
                    let k = (first as usize + l).min(records - 1);
                    let q = packed.unpack(k);
                    let [a, b, c] = q.position.to_array();
                    let [d, e, f] = q.normal.to_array();
                    let [g, h, i] = q.flux_over_pi.to_array();
                    [a, b, c, d, e, f, g, h, i, q.disc]
                })
                .collect();
            let bits = |v: &Vec<[f32; 10]>| v.iter().map(|r| r.map(f32::to_bits)).collect::<Vec<_>>();
            assert_eq!(
                bits(&lanes::dispatch(Unpack(&packed, first))),
                bits(&want),
                "records {first}.. on {}",
                lanes::kind()
            );
            assert_eq!(
                bits(&lanes::baseline(Unpack(&packed, first))),
                bits(&want),
                "records {first}.. on baseline"
            );
            if let Some(avx) = lanes::avx_only(Unpack(&packed, first)) {
                assert_eq!(bits(&avx), bits(&want), "records {first}.. on avx");
            }
        }
    }
}
