//! Counter-based random numbers: every value is a hash of (seed, stream, index, dimension), so a
//! result never depends on thread count, tiling or evaluation order, and a GPU port can reproduce
//! it with the same integer hash.

use crate::lanes::Lanes;

/// PCG-style 32-bit output permutation (the "pcg_hash" of Jarzynski & Olano 2020).
#[inline]
fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Hash of a key made of four 32-bit words.
#[inline]
pub fn hash4(a: u32, b: u32, c: u32, d: u32) -> u32 {
    let mut h = pcg(a);
    h = pcg(h ^ b);
    h = pcg(h ^ c);
    pcg(h ^ d)
}

/// A uniform float in [0, 1) from the top 24 bits of a hash.
#[inline]
pub fn to_unit(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Folds a 64-bit seed into the 32-bit key space.
#[inline]
pub fn seed32(seed: u64) -> u32 {
    (seed as u32) ^ pcg((seed >> 32) as u32)
}

/// The random stream of one (purpose, light, item) triple: `get(i, dim)` is deterministic.
#[derive(Clone, Copy, Debug)]
pub struct Stream {
    key: u32,
}

impl Stream {
    /// The stream keyed hash4(seed, purpose, light, item).
    pub fn new(seed: u64, purpose: u32, light: u32, item: u32) -> Self {
        Stream::family(seed, purpose, light).item(item)
    }

    /// The streams of every item of one (seed, purpose, light): `hash4`'s first three steps,
    /// which they share, taken once.
    pub fn family(seed: u64, purpose: u32, light: u32) -> Streams {
        Streams {
            prefix: pcg(pcg(pcg(seed32(seed)) ^ purpose) ^ light),
        }
    }

    #[inline]
    pub fn get(&self, index: u32, dim: u32) -> f32 {
        to_unit(hash4(self.key, index, dim, 0x9e37_79b9))
    }
}

/// `Stream::new(seed, purpose, light, ·)` with the part of `hash4` before its last word done.
#[derive(Clone, Copy, Debug)]
pub struct Streams {
    prefix: u32,
}

impl Streams {
    #[inline(always)]
    pub fn item(&self, item: u32) -> Stream {
        Stream {
            key: pcg(self.prefix ^ item),
        }
    }
}

/// Purposes keep streams of different passes independent.
pub mod purpose {
    pub const GATHER_PATTERN: u32 = 1;
    pub const GATHER_ROTATION: u32 = 2;
    pub const VPL_SELECT: u32 = 3;
    pub const REFERENCE_DIRECTION: u32 = 4;
    pub const FACE_PROBE: u32 = 5;
    pub const AREA_DIRECT: u32 = 6;
    pub const EMITTER_VPL: u32 = 7;
    pub const LEAK_PROBE: u32 = 8;
    pub const LIGHTMAP_BOUNCE: u32 = 9;
    pub const BOUNCE_ROTATION: u32 = 10;
    pub const REFERENCE_PATH: u32 = 11;
    pub const FILTER_REACH: u32 = 12;
    pub const GRAZING_FOOTPRINT: u32 = 13;
    pub const LIGHT_SELECT: u32 = 14;
}

/// Cosine-weighted direction around unit `n` (pdf cosθ/π) for a unit-square point `u`:
/// Malley's method, a uniform disc point r = √u₁, φ = 2πu₂ lifted onto the hemisphere.
pub fn cosine_direction(n: glam::Vec3, u: glam::Vec2) -> glam::Vec3 {
    let (t, b) = n.any_orthonormal_pair();
    cosine_direction_in([t, b, n], u)
}

/// `cosine_direction` in a frame (tangent, bitangent, normal) computed once per receiver.
#[inline]
pub fn cosine_direction_in([t, b, n]: [glam::Vec3; 3], u: glam::Vec2) -> glam::Vec3 {
    let r = u.x.sqrt();
    let (s, c) = (std::f32::consts::TAU * u.y).sin_cos();
    (t * (r * c) + b * (r * s) + n * (1.0 - u.x).max(0.0).sqrt()).normalize()
}

/// The first `count` R2 points as a cosine-weighted pattern, to be shifted per receiver
/// (Cranley–Patterson: u = wrap(p + shift)) and mapped as `cosine_direction_in` maps them. The
/// azimuth 2π(p₂ + s₂) needs no sine or cosine per ray: by angle addition from the pattern's,
/// computed once, and the shift's, once per receiver.
pub struct CosinePattern {
    points: Vec<glam::Vec2>,
    /// (cos 2πp₂, sin 2πp₂) per point.
    azimuth: Vec<(f32, f32)>,
}

/// A receiver's Cranley–Patterson shift s of a pattern as its map reads it: s₁, cos 2πs₂ and
/// sin 2πs₂.
#[derive(Clone, Copy, Debug, Default)]
pub struct Rotation {
    pub x: f32,
    pub cos: f32,
    pub sin: f32,
}

impl Rotation {
    pub fn new(shift: glam::Vec2) -> Self {
        let (sin, cos) = (std::f32::consts::TAU * shift.y).sin_cos();
        Rotation { x: shift.x, cos, sin }
    }
}

/// Pattern points, each under its own rotation, one a lane: what `cosine_directions` maps.
#[derive(Clone, Copy, Debug, Default)]
pub struct LanePoints {
    /// p₁ per lane.
    pub x: [f32; 8],
    /// cos 2πp₂ and sin 2πp₂ per lane.
    pub cos: [f32; 8],
    pub sin: [f32; 8],
    pub rotation: [Rotation; 8],
}

impl LanePoints {
    /// Lane `l` holds point `i` of `pattern` under `rotation`.
    #[inline(always)]
    pub fn set(&mut self, l: usize, pattern: &CosinePattern, i: usize, rotation: Rotation) {
        self.x[l] = pattern.points[i].x;
        (self.cos[l], self.sin[l]) = pattern.azimuth[i];
        self.rotation[l] = rotation;
    }
}

impl CosinePattern {
    pub fn r2(count: u32) -> Self {
        let points: Vec<glam::Vec2> = (0..count).map(|i| r2(i).into()).collect();
        let azimuth = points
            .iter()
            .map(|p| {
                let (s, c) = (std::f32::consts::TAU * p.y).sin_cos();
                (c, s)
            })
            .collect();
        CosinePattern { points, azimuth }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The pattern's directions in frame [t, b, n] under `shift`, in pattern order.
    #[inline]
    pub fn directions(&self, [t, b, n]: [glam::Vec3; 3], shift: glam::Vec2) -> impl Iterator<Item = glam::Vec3> + '_ {
        let Rotation {
            x: sx,
            cos: cs,
            sin: ss,
        } = Rotation::new(shift);
        self.points.iter().zip(&self.azimuth).map(move |(p, &(cp, sp))| {
            let x = wrap_unit(p.x + sx);
            let r = x.sqrt();
            let (c, s) = (cp * cs - sp * ss, sp * cs + cp * ss);
            (t * (r * c) + b * (r * s) + n * (1.0 - x).max(0.0).sqrt()).normalize()
        })
    }
}

/// `CosinePattern::directions`' map on each lane of `points` in frame [t, b, n], per axis:
/// the same operations in the same order, so the same bits.
#[inline(always)]
pub fn cosine_directions<L: Lanes>([t, b, n]: [glam::Vec3; 3], points: &LanePoints) -> [L; 3] {
    // No closures over lanes here (see `bvh::wide`'s `Ray::new`).
    let sx = L::from_array(points.rotation.map(|r| r.x));
    let cs = L::from_array(points.rotation.map(|r| r.cos));
    let ss = L::from_array(points.rotation.map(|r| r.sin));
    let (cp, sp) = (L::from_array(points.cos), L::from_array(points.sin));
    let shifted = L::from_array(points.x) + sx;
    let one = L::splat(1.0);
    let x = shifted.ge(one).select(shifted - one, shifted);
    let r = x.sqrt();
    let (c, s) = (cp * cs - sp * ss, sp * cs + cp * ss);
    let (rc, rs, z) = (r * c, r * s, (one - x).max(L::splat(0.0)).sqrt());
    let v = [
        L::splat(t.x) * rc + L::splat(b.x) * rs + L::splat(n.x) * z,
        L::splat(t.y) * rc + L::splat(b.y) * rs + L::splat(n.y) * z,
        L::splat(t.z) * rc + L::splat(b.z) * rs + L::splat(n.z) * z,
    ];
    // glam's `normalize`: v·(1/|v|), |v| = √((x² + y²) + z²).
    let recip = one / (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] * recip, v[1] * recip, v[2] * recip]
}

/// The fractional part of x ∈ [0, 2): a Cranley–Patterson shift of a unit point. The same
/// value as `fract`, without its libm call on targets that lack a rounding instruction.
#[inline]
pub fn wrap_unit(x: f32) -> f32 {
    if x >= 1.0 { x - 1.0 } else { x }
}

/// The R2 low-discrepancy sequence (Roberts 2018): well-stratified 2D points for sample patterns.
#[inline]
pub fn r2(i: u32) -> (f32, f32) {
    const A1: f64 = 0.754_877_666_246_692_8;
    const A2: f64 = 0.569_840_290_998_053_3;
    // x − trunc(x) for positive x, which `fract` computes through a libm call on baseline x86-64.
    let frac = |x: f64| x - (x as u64) as f64;
    let i = i as f64;
    (frac(0.5 + A1 * i) as f32, frac(0.5 + A2 * i) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A family's streams are keyed by `hash4` of all four words, value for value; other
    /// (seed, purpose, light) triples give other values.
    #[test]
    fn a_familys_streams_are_keyed_by_the_whole_hash() {
        for (seed, purpose, light) in [(0u64, 0, 0), (3, purpose::BOUNCE_ROTATION, 7), (u64::MAX, 13, u32::MAX)] {
            let family = Stream::family(seed, purpose, light);
            for item in [0, 1, 2, 1000, u32::MAX] {
                let (a, key) = (family.item(item), hash4(seed32(seed), purpose, light, item));
                for (i, dim) in [(0, 0), (0, 1), (5, 3)] {
                    let want = to_unit(hash4(key, i, dim, 0x9e37_79b9));
                    assert_eq!(a.get(i, dim).to_bits(), want.to_bits());
                }
                let other = Stream::new(seed, purpose, light.wrapping_add(1), item);
                assert_ne!(a.get(0, 0).to_bits(), other.get(0, 0).to_bits());
            }
        }
    }

    /// `cosine_directions` on lanes mixing two patterns' points, each under its own rotation.
    struct Directions<'a> {
        frame: [glam::Vec3; 3],
        points: &'a LanePoints,
    }

    impl crate::lanes::WithLanes for Directions<'_> {
        type Output = [[f32; 8]; 3];
        #[inline(always)]
        fn run<L: Lanes>(self) -> [[f32; 8]; 3] {
            cosine_directions::<L>(self.frame, self.points).map(|d| d.to_array())
        }
    }

    /// Each lane's direction is the one `directions` gives its point under its rotation, bit
    /// for bit, on the CPU's lanes and on the baseline's, over many frames and shifts.
    #[test]
    fn lane_directions_are_the_pattern_directions() {
        let patterns = [CosinePattern::r2(5), CosinePattern::r2(13)];
        let s = Stream::new(3, 9, 1, 7);
        for case in 0..500u32 {
            let n = glam::Vec3::new(s.get(case, 0) - 0.5, s.get(case, 1) - 0.5, s.get(case, 2) - 0.5).normalize();
            let (t, b) = n.any_orthonormal_pair();
            let shifts = [0, 1].map(|k| glam::Vec2::new(s.get(case, 3 + 2 * k), s.get(case, 4 + 2 * k)));
            let mut points = LanePoints::default();
            let mut expected = [glam::Vec3::ZERO; 8];
            for l in 0..8 {
                let (k, i) = (l % 2, (case as usize + 3 * l) % patterns[l % 2].len());
                points.set(l, &patterns[k], i, Rotation::new(shifts[k]));
                expected[l] = patterns[k].directions([t, b, n], shifts[k]).nth(i).unwrap();
            }
            let job = || Directions {
                frame: [t, b, n],
                points: &points,
            };
            for d in [crate::lanes::dispatch(job()), crate::lanes::baseline(job())] {
                for (l, e) in expected.iter().enumerate() {
                    let got = glam::Vec3::new(d[0][l], d[1][l], d[2][l]);
                    assert_eq!(
                        got.to_array().map(f32::to_bits),
                        e.to_array().map(f32::to_bits),
                        "case {case}, lane {l}"
                    );
                }
            }
        }
    }

    #[test]
    fn unit_values_are_uniform_in_bins() {
        let s = Stream::new(7, 1, 0, 42);
        let mut bins = [0u32; 16];
        let n = 160_000;
        for i in 0..n {
            let x = s.get(i, 0);
            assert!((0.0..1.0).contains(&x));
            bins[(x * 16.0) as usize] += 1;
        }
        // Each bin expects 10000 with σ ≈ 97; 5σ bounds.
        for b in bins {
            assert!((b as i32 - 10_000).abs() < 500, "bin count {b}");
        }
    }

    #[test]
    fn streams_differ_by_key() {
        let a = Stream::new(0, 1, 0, 0).get(0, 0);
        let b = Stream::new(0, 1, 0, 1).get(0, 0);
        let c = Stream::new(1, 1, 0, 0).get(0, 0);
        assert_ne!(a, b);
        assert_ne!(a, c);
    }

    /// The pattern's directions are the shifted points' cosine directions (to rounding: the
    /// azimuth comes by angle addition), unit, and cosine-distributed: E[cosθ] = 2/3.
    #[test]
    fn a_cosine_pattern_maps_its_shifted_points() {
        let pattern = CosinePattern::r2(4096);
        let n = glam::Vec3::new(0.3, -0.5, 0.8).normalize();
        let (t, b) = n.any_orthonormal_pair();
        let shift = glam::Vec2::new(0.71, 0.93);
        let mut mean_cos = 0.0;
        for (i, d) in pattern.directions([t, b, n], shift).enumerate() {
            let (x, y) = r2(i as u32);
            let u = glam::Vec2::new(wrap_unit(x + shift.x), wrap_unit(y + shift.y));
            let expected = cosine_direction_in([t, b, n], u);
            assert!((d - expected).length() < 2e-6, "{i}: {d} against {expected}");
            assert!((d.length() - 1.0).abs() < 1e-6);
            mean_cos += d.dot(n) as f64 / 4096.0;
        }
        assert!((mean_cos - 2.0 / 3.0).abs() < 2e-3, "{mean_cos}");
    }
}
