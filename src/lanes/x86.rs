//! The x86 lanes: `Avx`, eight lanes in one AVX register, and `Avx2`, which adds AVX2's
//! integer rows, in-register record transposes and FMA's `mul_add`.

use std::arch::x86_64::*;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use super::eight::{Lanes, SNORM16, WithLanes};
use super::records::Located;

/// Eight lanes in one AVX register. Only `dispatch` makes them, after checking that the CPU
/// has AVX, and only inside its AVX-enabled function, into which these `inline(always)`
/// methods are inlined; that check is what makes each intrinsic call below sound.
#[derive(Clone, Copy)]
pub struct Avx(__m256);

/// `Avx` on a CPU with AVX2 and FMA too (the same check, for both, makes their intrinsics
/// sound): the lanes' pixel rows are computed in one register, their records loaded by
/// one load a lane and transposed in registers, and `mul_add` is one `vfmadd`.
#[derive(Clone, Copy)]
pub struct Avx2(__m256);

macro_rules! avx {
    ($e:expr) => {
        // SAFETY: an `Avx` or `Avx2` exists only on a CPU with its features (see the types' doc).
        unsafe { $e }
    };
}

macro_rules! binary {
    ($t:ident, $trait:ident, $f:ident, $intrinsic:ident) => {
        impl $trait for $t {
            type Output = $t;
            #[inline(always)]
            fn $f(self, o: $t) -> $t {
                $t(avx!($intrinsic(self.0, o.0)))
            }
        }
    };
}

/// The float operations both AVX types share: one AVX instruction each.
macro_rules! float_ops {
    ($t:ident) => {
        binary!($t, Add, add, _mm256_add_ps);
        binary!($t, Sub, sub, _mm256_sub_ps);
        binary!($t, Mul, mul, _mm256_mul_ps);
        binary!($t, Div, div, _mm256_div_ps);
        binary!($t, BitAnd, bitand, _mm256_and_ps);
        binary!($t, BitOr, bitor, _mm256_or_ps);

        impl Neg for $t {
            type Output = $t;
            #[inline(always)]
            fn neg(self) -> $t {
                // Flips the sign bit, as −x does.
                $t(avx!(_mm256_xor_ps(self.0, _mm256_set1_ps(-0.0))))
            }
        }

        impl Not for $t {
            type Output = $t;
            #[inline(always)]
            fn not(self) -> $t {
                $t(avx!(_mm256_xor_ps(
                    self.0,
                    _mm256_castsi256_ps(_mm256_set1_epi32(-1))
                )))
            }
        }
    };
}
float_ops!(Avx);
float_ops!(Avx2);

/// The `Lanes` methods both AVX types share.
macro_rules! lane_methods {
    ($t:ident) => {
        #[inline(always)]
        fn splat(v: f32) -> Self {
            $t(avx!(_mm256_set1_ps(v)))
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            $t(avx!(_mm256_sqrt_ps(self.0)))
        }
        #[inline(always)]
        fn load(v: &[f32], k: usize) -> Self {
            let s = &v[k..k + 8];
            // SAFETY (bounds): `s` holds 8 floats.
            $t(avx!(_mm256_loadu_ps(s.as_ptr())))
        }
        #[inline(always)]
        fn from_array(v: [f32; 8]) -> Self {
            $t(avx!(_mm256_loadu_ps(v.as_ptr())))
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut v = [0.0f32; 8];
            avx!(_mm256_storeu_ps(v.as_mut_ptr(), self.0));
            v
        }
        // Ordered, quiet predicates: false for NaN, as SSE2's cmpps.
        #[inline(always)]
        fn ge(self, o: Self) -> Self {
            $t(avx!(_mm256_cmp_ps::<_CMP_GE_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self {
            $t(avx!(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            $t(avx!(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        fn select(self, a: Self, b: Self) -> Self {
            $t(avx!(_mm256_blendv_ps(b.0, a.0, self.0)))
        }
        // `minps` and `maxps` are the trait's select forms: `o` where either is NaN.
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            $t(avx!(_mm256_min_ps(self.0, o.0)))
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            $t(avx!(_mm256_max_ps(self.0, o.0)))
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            avx!(_mm256_movemask_ps(self.0)) as u32
        }
        #[inline(always)]
        fn trunc_int(self) -> [i32; 8] {
            let mut v = [0i32; 8];
            avx!(_mm256_storeu_si256(
                v.as_mut_ptr().cast(),
                _mm256_cvttps_epi32(self.0)
            ));
            v
        }
    };
}

impl Lanes for Avx {
    lane_methods!(Avx);
    type Rows = [u32; 8];
    #[inline(always)]
    fn rows(x: Self, y: Self, mask: Self, size: usize, pitch: usize) -> [u32; 8] {
        super::portable::scalar_rows(x, y, mask, size, pitch)
    }
    #[inline(always)]
    fn row(rows: [u32; 8], l: usize) -> usize {
        rows[l] as usize
    }
}

impl Lanes for Avx2 {
    lane_methods!(Avx2);
    type Rows = __m256i;
    #[inline(always)]
    fn rows(x: Self, y: Self, mask: Self, size: usize, pitch: usize) -> __m256i {
        let last = avx!(_mm256_set1_epi32(size.clamp(1, i32::MAX as usize) as i32 - 1));
        // Lanes outside the mask truncate +0.0.
        let ix = avx!(_mm256_min_epi32(_mm256_cvttps_epi32(_mm256_and_ps(x.0, mask.0)), last));
        let iy = avx!(_mm256_min_epi32(_mm256_cvttps_epi32(_mm256_and_ps(y.0, mask.0)), last));
        avx!(_mm256_add_epi32(
            _mm256_mullo_epi32(iy, _mm256_set1_epi32(pitch as i32)),
            ix
        ))
    }
    #[inline(always)]
    fn row(rows: __m256i, l: usize) -> usize {
        let mut v = [0u32; 8];
        avx!(_mm256_storeu_si256(v.as_mut_ptr().cast(), rows));
        v[l] as usize
    }
    #[inline(always)]
    fn locate<const STRIDE: usize>(table: &[f32], rows: __m256i) -> Located<'_, STRIDE> {
        // Offsets past i32 (and tables too short for a record) take the scalar clamp.
        let Some(end) = table.len().checked_sub(8).filter(|_| table.len() <= i32::MAX as usize) else {
            return Located::new(table, std::array::from_fn(|l| Self::row(rows, l) as u32));
        };
        let rows = avx!(_mm256_max_epi32(
            _mm256_min_epi32(rows, _mm256_set1_epi32((end / STRIDE) as i32)),
            _mm256_setzero_si256()
        ));
        // A stride of 8 (the gather's) is a shift, 10 cycles shorter than `vpmulld`.
        let offsets = if STRIDE == 8 {
            avx!(_mm256_slli_epi32::<3>(rows))
        } else {
            avx!(_mm256_mullo_epi32(rows, _mm256_set1_epi32(STRIDE as i32)))
        };
        let mut at = [0u32; 8];
        avx!(_mm256_storeu_si256(at.as_mut_ptr().cast(), offsets));
        Located { table, at }
    }
    #[inline(always)]
    fn prefetch<const STRIDE: usize>(at: &Located<STRIDE>) {
        for &a in &at.at {
            // SAFETY: a prefetch loads nothing, and `a` is inside the table or 0.
            avx!(_mm_prefetch::<_MM_HINT_T0>(
                at.table.as_ptr().wrapping_add(a as usize).cast()
            ));
        }
    }
    #[inline(always)]
    fn records<const STRIDE: usize>(at: &Located<STRIDE>) -> [Self; 8] {
        if at.table.len() < 8 {
            return [Self::splat(0.0); 8];
        }
        let (p, at) = (at.table.as_ptr(), &at.at);
        // One load a lane and an 8 × 8 transpose cost less than eight `vgatherdps`. Written
        // out: a closure's intrinsics would not inline into AVX2 code.
        // SAFETY: at[l] + 8 ≤ table.len() for every lane (`Located`'s clamp).
        let r = avx!([
            _mm256_loadu_ps(p.add(at[0] as usize)),
            _mm256_loadu_ps(p.add(at[1] as usize)),
            _mm256_loadu_ps(p.add(at[2] as usize)),
            _mm256_loadu_ps(p.add(at[3] as usize)),
            _mm256_loadu_ps(p.add(at[4] as usize)),
            _mm256_loadu_ps(p.add(at[5] as usize)),
            _mm256_loadu_ps(p.add(at[6] as usize)),
            _mm256_loadu_ps(p.add(at[7] as usize)),
        ]);
        let t = avx!([
            _mm256_unpacklo_ps(r[0], r[1]),
            _mm256_unpackhi_ps(r[0], r[1]),
            _mm256_unpacklo_ps(r[2], r[3]),
            _mm256_unpackhi_ps(r[2], r[3]),
            _mm256_unpacklo_ps(r[4], r[5]),
            _mm256_unpackhi_ps(r[4], r[5]),
            _mm256_unpacklo_ps(r[6], r[7]),
            _mm256_unpackhi_ps(r[6], r[7]),
        ]);
        let u = avx!([
            _mm256_shuffle_ps::<0x44>(t[0], t[2]),
            _mm256_shuffle_ps::<0xEE>(t[0], t[2]),
            _mm256_shuffle_ps::<0x44>(t[1], t[3]),
            _mm256_shuffle_ps::<0xEE>(t[1], t[3]),
            _mm256_shuffle_ps::<0x44>(t[4], t[6]),
            _mm256_shuffle_ps::<0xEE>(t[4], t[6]),
            _mm256_shuffle_ps::<0x44>(t[5], t[7]),
            _mm256_shuffle_ps::<0xEE>(t[5], t[7]),
        ]);
        avx!([
            Avx2(_mm256_permute2f128_ps::<0x20>(u[0], u[4])),
            Avx2(_mm256_permute2f128_ps::<0x20>(u[1], u[5])),
            Avx2(_mm256_permute2f128_ps::<0x20>(u[2], u[6])),
            Avx2(_mm256_permute2f128_ps::<0x20>(u[3], u[7])),
            Avx2(_mm256_permute2f128_ps::<0x31>(u[0], u[4])),
            Avx2(_mm256_permute2f128_ps::<0x31>(u[1], u[5])),
            Avx2(_mm256_permute2f128_ps::<0x31>(u[2], u[6])),
            Avx2(_mm256_permute2f128_ps::<0x31>(u[3], u[7])),
        ])
    }
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        // One rounding: 5% of the point-lit room's gather, against a multiply and an add.
        Avx2(avx!(_mm256_fmadd_ps(self.0, b.0, c.0)))
    }
    #[inline(always)]
    fn snorms(self) -> (Self, Self) {
        let w = avx!(_mm256_castps_si256(self.0));
        let step = avx!(_mm256_set1_ps(SNORM16));
        let lo = avx!(_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(w)));
        let hi = avx!(_mm256_srai_epi32::<16>(w));
        (
            Avx2(avx!(_mm256_mul_ps(_mm256_cvtepi32_ps(lo), step))),
            Avx2(avx!(_mm256_mul_ps(_mm256_cvtepi32_ps(hi), step))),
        )
    }
}

/// `job` on `Avx` lanes, compiled with AVX enabled: `job.run` and everything it calls
/// are `inline(always)`, so the intrinsics land in this function and inline.
#[target_feature(enable = "avx")]
pub(super) fn run_avx<J: WithLanes>(job: J) -> J::Output {
    job.run::<Avx>()
}

/// `run_avx` on `Avx2` lanes, compiled with AVX2 and FMA enabled.
#[target_feature(enable = "avx,avx2,fma")]
pub(super) fn run_avx2<J: WithLanes>(job: J) -> J::Output {
    job.run::<Avx2>()
}
