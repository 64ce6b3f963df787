//! Eight f32 lanes, compiled for the CPU the gather runs on: `wide::f32x8` (two SSE2 halves on
//! the baseline x86-64 target, `wide` picks its width when it is compiled) and, where the CPU
//! has AVX, one 256-bit register (`Avx`), whose AVX2 + FMA form (`Avx2`) also computes the
//! lanes' RSM pixel rows, transposes their records in registers and fuses `mul_add`. The
//! gather's loop and the BVH's traversal are generic over `Lanes` and are entered through
//! `dispatch`. Every other operation is one IEEE operation per lane (no reassociation, the
//! same ordered comparisons and the same reduction order), and loading a record or converting a
//! 16-bit integer is exact. So the baseline and `Avx` give the same bits, and `Avx2` the same
//! but for `mul_add`'s single rounding, which only the gather's terms use (a few ulps a term;
//! `kind` names the lanes a bake ran on, and bake.json records it). The BVH uses no
//! `mul_add`: its hits are the same on every kind.

//!
//! The files: `eight` (the trait), `portable` and `x86` (its kinds), `records` (where a lane's
//! record starts, for the gather's loads) and `vec3` (three-vectors of lanes).

mod eight;
mod portable;
mod records;
pub mod vec3;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use eight::{Lanes, SNORM16, WithLanes};
pub use records::Located;

use wide::f32x8;

/// Which lanes `dispatch` runs on this CPU: `wide::f32x8` is two SSE2 halves on x86-64 and
/// the target's own vectors (NEON on aarch64) elsewhere.
pub fn kind() -> &'static str {
    if has_avx2() {
        "avx2+fma"
    } else if has_avx() {
        "avx"
    } else if cfg!(target_arch = "x86_64") {
        "sse2"
    } else {
        "wide"
    }
}

/// True where `dispatch` runs lanes whose `mul_add` rounds once (AVX2 + FMA).
pub fn fuses_mul_add() -> bool {
    has_avx2()
}

/// AVX2 and FMA: every CPU with AVX2 so far has FMA too.
#[inline]
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline]
fn has_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `job` on `Avx2` lanes where the CPU has AVX2 and FMA, on `Avx` where it has AVX, else on
/// `wide::f32x8`.
#[inline]
pub fn dispatch<J: WithLanes>(job: J) -> J::Output {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has AVX, AVX2 and FMA, checked just above.
        return unsafe { x86::run_avx2(job) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx() {
        // SAFETY: the CPU has AVX, checked just above.
        return unsafe { x86::run_avx(job) };
    }
    job.run::<f32x8>()
}

/// `dispatch` pinned to the baseline lanes, for tests that compare the kinds.
#[cfg(test)]
pub fn baseline<J: WithLanes>(job: J) -> J::Output {
    job.run::<f32x8>()
}

/// `dispatch` pinned to the AVX lanes without AVX2's integer operations, where the CPU has AVX.
#[cfg(test)]
pub fn avx_only<J: WithLanes>(job: J) -> Option<J::Output> {
    #[cfg(target_arch = "x86_64")]
    if has_avx() {
        // SAFETY: the CPU has AVX, checked just above.
        return Some(unsafe { x86::run_avx(job) });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 16-bit pairs for `Lanes::snorms`: the extremes, zero and both signs in each half.
    const PAIRS: [u32; 8] = [
        0x7fff_8001,
        0x0001_ffff,
        0,
        0x8000_7fff,
        0x1234_4321,
        1,
        0x10000,
        0xffff_ffff,
    ];

    #[inline(always)]
    fn ops<L: Lanes>(a: [f32; 8], b: [f32; 8]) -> Vec<u32> {
        let (a, b) = (
            L::from_array(std::hint::black_box(a)),
            L::from_array(std::hint::black_box(b)),
        );
        let mut out = Vec::new();
        for v in [
            a + b,
            a - b,
            a * b,
            a / b,
            -a,
            a.ge(b).select(a, b),
            a.lt(b).select(a, b),
            (a.gt(b) & !a.lt(b)).select(b, a),
        ] {
            out.extend(v.to_array().map(bits));
        }
        out.push(a.ge(b).bits());
        out.push(a.lt(b).bits());
        out.push(a.gt(b).bits());
        out.push(bits(a.reduce_add()));
        out.extend(L::splat(7.9).trunc_int().map(|v| v as u32));
        // Rows of a 4 × 4 image at in-face points (lane 6 on its far edge), and their
        // records of 3 floats (8 read) where the mask is set; then 16-bit pairs.
        let x = L::from_array([0.0, 1.5, 3.99, 2.0, 0.5, 3.0, 4.0, 1.0]);
        let y = L::from_array([0.0, 0.5, 3.99, 1.0, 2.5, 3.0, 4.0, 0.2]);
        let mask = x.lt(L::splat(3.5)) & !L::splat(0.0).gt(L::splat(0.0));
        let rows = L::rows(x, y, x.ge(L::splat(0.0)), 4, 4);
        out.extend((0..8).map(|l| L::row(rows, l) as u32));
        let table: Vec<f32> = (0..48).map(|v| v as f32).collect();
        let masked = L::rows(x, y, mask, 4, 4);
        for v in L::records(&L::locate::<3>(&table, masked)) {
            out.extend(v.to_array().map(bits));
        }
        let (lo, hi) = L::from_array(PAIRS.map(f32::from_bits)).snorms();
        out.extend(lo.to_array().map(bits));
        out.extend(hi.to_array().map(bits));
        // Last: a·b + b, fused or not (`MUL_ADD`).
        out.extend(a.mul_add(b, b).to_array().map(bits));
        out.extend(a.abs().sqrt().to_array().map(bits));
        out
    }

    /// Where `ops` puts `mul_add`'s lanes, and then `sqrt`'s.
    const MUL_ADD: usize = 164;
    const SQRT: usize = MUL_ADD + 8;

    /// A float's bits, every NaN as one (which NaN an invalid operation gives is the
    /// hardware's or the constant folder's, and nothing reads it).
    fn bits(v: f32) -> u32 {
        if v.is_nan() { f32::NAN.to_bits() } else { v.to_bits() }
    }

    struct Ops([f32; 8], [f32; 8]);
    impl WithLanes for Ops {
        type Output = Vec<u32>;
        #[inline(always)]
        fn run<L: Lanes>(self) -> Vec<u32> {
            ops::<L>(self.0, self.1)
        }
    }

    /// Every lane kind gives the same bits, NaN and signed zeros included, and the scalar
    /// results per lane; rows and records read what was asked for, and 16-bit pairs widen.
    #[test]
    fn every_lane_kind_matches_scalar_arithmetic() {
        let a = [1.5, -0.0, 3.0, f32::NAN, 1e30, -2.0, 0.3, 7.0];
        let b = [0.5, 0.0, -3.0, 1.0, 1e-30, -2.0, 0.1, f32::INFINITY];
        let base = baseline(Ops(a, b));
        let best = dispatch(Ops(a, b));
        assert_eq!(best[..MUL_ADD], base[..MUL_ADD], "lanes {}", kind());
        if let Some(avx) = avx_only(Ops(a, b)) {
            assert_eq!(avx, base, "avx lanes");
        }
        // Rounded once on AVX2 + FMA, as f32::mul_add is; twice elsewhere. Lane 6's
        // 0.3·0.1 + 0.1 tells the two apart.
        let fused = fuses_mul_add();
        for l in 0..8 {
            let (x, y) = (a[l], b[l]);
            assert_eq!(base[MUL_ADD + l], bits(x * y + y), "unfused mul_add lane {l}");
            let want = if fused { x.mul_add(y, y) } else { x * y + y };
            assert_eq!(best[MUL_ADD + l], bits(want), "mul_add lane {l} on {}", kind());
        }
        assert_ne!(bits(a[6].mul_add(b[6], b[6])), bits(a[6] * b[6] + b[6]));
        assert_eq!(best[SQRT..], base[SQRT..], "sqrt on {}", kind());
        for l in 0..8 {
            assert_eq!(base[SQRT + l], bits(a[l].abs().sqrt()), "sqrt lane {l}");
        }
        for l in 0..8 {
            let (x, y) = (a[l], b[l]);
            for (k, want) in [x + y, x - y, x * y, x / y, -x].into_iter().enumerate() {
                assert_eq!(base[k * 8 + l], bits(want), "op {k} lane {l}");
            }
            assert_eq!(base[64] >> l & 1 == 1, x >= y, "ge lane {l}");
            assert_eq!(base[65] >> l & 1 == 1, x < y, "lt lane {l}");
            assert_eq!(base[66] >> l & 1 == 1, x > y, "gt lane {l}");
        }
        assert_eq!(&base[68..76], &[7; 8]);
        // ⌊y⌋·4 + ⌊x⌋, clamped into the image at (4, 4).
        assert_eq!(&base[76..84], &[0, 1, 15, 6, 8, 15, 15, 1]);
        // Lanes 2 (x = 3.99), 6 (x = 4) are masked off: row 0; others their own record's
        // floats, record 15 clamped to 13, the last one 8 floats follow.
        let gathered: Vec<f32> = base[84..148].iter().map(|&b| f32::from_bits(b)).collect();
        let want = |field: usize| [0, 1, 0, 6, 8, 13, 0, 1].iter().map(move |&r| (3 * r + field) as f32);
        assert_eq!(gathered, (0..8).flat_map(want).collect::<Vec<_>>());
        let snorms: Vec<f32> = base[148..MUL_ADD].iter().map(|&b| f32::from_bits(b)).collect();
        let want: Vec<f32> = [0u32, 16]
            .iter()
            .flat_map(|&s| PAIRS.map(|p| (p >> s) as u16 as i16 as f32 * SNORM16))
            .collect();
        assert_eq!(snorms, want);
    }
}
