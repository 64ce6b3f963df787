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

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use wide::f32x8;

/// The step of a signed normalised 16-bit value (`Lanes::snorms`).
pub const SNORM16: f32 = 1.0 / 32767.0;

/// Eight lanes and their masks (a mask is a lane value with all bits set or clear).
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + Not<Output = Self>
{
    fn splat(v: f32) -> Self;
    /// Lanes `k..k + 8` of `v`.
    fn load(v: &[f32], k: usize) -> Self;
    fn from_array(v: [f32; 8]) -> Self;
    fn to_array(self) -> [f32; 8];
    fn ge(self, o: Self) -> Self;
    fn lt(self, o: Self) -> Self;
    fn gt(self, o: Self) -> Self;
    /// `a` where the mask `self` is set, `b` elsewhere.
    fn select(self, a: Self, b: Self) -> Self;
    /// The correctly rounded square root, the same on every kind as `f32::sqrt`.
    fn sqrt(self) -> Self;
    /// `self` where it is below `o`, else `o` (x86's `minps`: `o` where either is NaN).
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.lt(o).select(self, o)
    }
    /// `self` where it is above `o`, else `o` (x86's `maxps`).
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.gt(o).select(self, o)
    }
    /// The lanes with their sign bits cleared: one `and` with a constant.
    #[inline(always)]
    fn abs(self) -> Self {
        self & !Self::splat(-0.0)
    }
    /// self·b + c: rounded once on `Avx2` (FMA), twice (`*` then `+`) on the other kinds.
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        self * b + c
    }
    /// Bit l set where mask lane l is.
    fn bits(self) -> u32;
    /// Truncation toward zero (lanes must hold values in i32 range).
    fn trunc_int(self) -> [i32; 8];
    /// Record indices, one a lane, for `records`.
    type Rows: Copy;
    /// ⌊y⌋·pitch + ⌊x⌋ in each lane where `mask` is set (x and y in [0, size), each clamped
    /// below `size`), 0 elsewhere: the pixel under (x, y) of a size × size image whose rows
    /// lie `pitch` records apart.
    fn rows(x: Self, y: Self, mask: Self, size: usize, pitch: usize) -> Self::Rows;
    /// Lane `l` of `rows`.
    fn row(rows: Self::Rows, l: usize) -> usize;
    /// Where each lane's record `rows[l]` of `table` starts (records of STRIDE floats).
    #[inline(always)]
    fn locate<const STRIDE: usize>(table: &[f32], rows: Self::Rows) -> Located<'_, STRIDE> {
        Located::new(table, std::array::from_fn(|l| Self::row(rows, l) as u32))
    }
    /// Asks the cache for the start of each lane's record, where the CPU can; loads nothing.
    #[inline(always)]
    fn prefetch<const STRIDE: usize>(_at: &Located<STRIDE>) {}
    /// The eight floats from the start of each lane's record (zero for an empty `Located`).
    #[inline(always)]
    fn records<const STRIDE: usize>(at: &Located<STRIDE>) -> [Self; 8] {
        let mut g = [[0.0f32; 8]; 8];
        if at.table.len() >= 8 {
            for l in 0..8 {
                for (lane, &v) in g.iter_mut().zip(&at.table[at.at[l] as usize..][..8]) {
                    lane[l] = v;
                }
            }
        }
        let mut out = [Self::splat(0.0); 8];
        for (o, g) in out.iter_mut().zip(&g) {
            *o = Self::from_array(*g);
        }
        out
    }
    /// Each lane's bits as two i16 (low 16 bits, high 16 bits), each times 1/32767: a pair
    /// of signed normalised values.
    #[inline(always)]
    fn snorms(self) -> (Self, Self) {
        let bits = self.to_array().map(f32::to_bits);
        let snorm = |b: u32| b as u16 as i16 as f32 * SNORM16;
        (
            Self::from_array(bits.map(snorm)),
            Self::from_array(bits.map(|b| snorm(b >> 16))),
        )
    }
    /// The lanes' sum, in one fixed order.
    #[inline(always)]
    fn reduce_add(self) -> f32 {
        let v = self.to_array();
        ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]))
    }
}

impl Lanes for f32x8 {
    #[inline(always)]
    fn splat(v: f32) -> Self {
        f32x8::splat(v)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32x8::sqrt(self)
    }
    #[inline(always)]
    fn load(v: &[f32], k: usize) -> Self {
        f32x8::from(<[f32; 8]>::try_from(&v[k..k + 8]).expect("8 lanes"))
    }
    #[inline(always)]
    fn from_array(v: [f32; 8]) -> Self {
        f32x8::from(v)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        f32x8::to_array(self)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> Self {
        self.simd_ge(o)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self {
        self.simd_lt(o)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        self.simd_gt(o)
    }
    #[inline(always)]
    fn select(self, a: Self, b: Self) -> Self {
        f32x8::select(self, a, b)
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.to_bitmask()
    }
    #[inline(always)]
    fn trunc_int(self) -> [i32; 8] {
        f32x8::trunc_int(self).to_array()
    }
    type Rows = [u32; 8];
    #[inline(always)]
    fn rows(x: Self, y: Self, mask: Self, size: usize, pitch: usize) -> [u32; 8] {
        scalar_rows(x, y, mask, size, pitch)
    }
    #[inline(always)]
    fn row(rows: [u32; 8], l: usize) -> usize {
        rows[l] as usize
    }
}

/// `Lanes::rows` one lane at a time.
#[inline(always)]
fn scalar_rows<L: Lanes>(x: L, y: L, mask: L, size: usize, pitch: usize) -> [u32; 8] {
    let zero = L::splat(0.0);
    let (ix, iy) = (mask.select(x, zero).trunc_int(), mask.select(y, zero).trunc_int());
    let last = size.max(1) as u32 - 1;
    std::array::from_fn(|l| (iy[l] as u32).min(last) * pitch as u32 + (ix[l] as u32).min(last))
}

/// The float each lane's record starts at in `table` (records of STRIDE floats), each row
/// clamped to the last record that 8 floats follow, so that 8 floats from any of them lie in
/// the table; for a table of fewer than 8 floats, or of more than u32::MAX (beyond any RSM
/// face `--rsm-size` allows), none (`records` loads nothing).
#[derive(Clone, Copy)]
pub struct Located<'t, const STRIDE: usize> {
    table: &'t [f32],
    at: [u32; 8],
}

impl<'t, const STRIDE: usize> Located<'t, STRIDE> {
    #[inline(always)]
    fn new(table: &'t [f32], rows: [u32; 8]) -> Self {
        const { assert!(STRIDE > 0) };
        match table.len().checked_sub(8).filter(|_| table.len() <= u32::MAX as usize) {
            Some(end) => {
                let last = (end / STRIDE) as u32;
                Located {
                    table,
                    at: rows.map(|r| r.min(last) * STRIDE as u32),
                }
            }
            None => Located { table: &[], at: [0; 8] },
        }
    }

    /// The record lane `l` reads.
    #[inline(always)]
    pub fn row(&self, l: usize) -> usize {
        self.at[l] as usize / STRIDE
    }
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

    use super::{Lanes, Located};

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
            super::scalar_rows(x, y, mask, size, pitch)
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
            let step = avx!(_mm256_set1_ps(super::SNORM16));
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
    pub(super) fn run_avx<J: super::WithLanes>(job: J) -> J::Output {
        job.run::<Avx>()
    }

    /// `run_avx` on `Avx2` lanes, compiled with AVX2 and FMA enabled.
    #[target_feature(enable = "avx,avx2,fma")]
    pub(super) fn run_avx2<J: super::WithLanes>(job: J) -> J::Output {
        job.run::<Avx2>()
    }
}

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

/// Something to run on the best lanes this CPU has. `run`, and every function it calls with
/// `L`, must be `#[inline(always)]`, or its `Avx` operations are left outside the AVX code.
pub trait WithLanes {
    type Output;
    fn run<L: Lanes>(self) -> Self::Output;
}

/// Runs `job` on `Avx2` lanes where the CPU has AVX2 and FMA, on `Avx` where it has AVX, else on
/// `wide::f32x8`.
#[inline]
pub fn dispatch<J: WithLanes>(job: J) -> J::Output {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has AVX, AVX2 and FMA, checked just above.
        return unsafe { avx::run_avx2(job) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx() {
        // SAFETY: the CPU has AVX, checked just above.
        return unsafe { avx::run_avx(job) };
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
        return Some(unsafe { avx::run_avx(job) });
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
