//! Eight f32 lanes, compiled for the CPU the gather runs on: `wide::f32x8` (two SSE2 halves on
//! the baseline x86-64 target, `wide` picks its width when it is compiled) and, where the CPU
//! has AVX, one 256-bit register (`Avx`). The gather's loop is generic over `Lanes` and is
//! entered through `dispatch`. Every operation is one IEEE operation per lane (no fused
//! multiply-add, no reassociation, the same ordered comparisons and the same reduction order),
//! so both give the same bits: a bake does not depend on which one ran.

use std::ops::{Add, BitAnd, Div, Mul, Neg, Not, Sub};

use wide::f32x8;

/// Eight lanes and their masks (a mask is a lane value with all bits set or clear).
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + BitAnd<Output = Self>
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
    /// Bit l set where mask lane l is.
    fn bits(self) -> u32;
    /// Truncation toward zero (lanes must hold values in i32 range).
    fn trunc_int(self) -> [i32; 8];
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
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, Div, Mul, Neg, Not, Sub};

    use super::Lanes;

    /// Eight lanes in one AVX register. Only `dispatch` makes them, after checking that the CPU
    /// has AVX, and only inside its AVX-enabled function, into which these `inline(always)`
    /// methods are inlined; that check is what makes each intrinsic call below sound.
    #[derive(Clone, Copy)]
    pub struct Avx(__m256);

    macro_rules! avx {
        ($e:expr) => {
            // SAFETY: an `Avx` exists only on a CPU with AVX (see the type's doc).
            unsafe { $e }
        };
    }

    macro_rules! binary {
        ($trait:ident, $f:ident, $intrinsic:ident) => {
            impl $trait for Avx {
                type Output = Avx;
                #[inline(always)]
                fn $f(self, o: Avx) -> Avx {
                    Avx(avx!($intrinsic(self.0, o.0)))
                }
            }
        };
    }
    binary!(Add, add, _mm256_add_ps);
    binary!(Sub, sub, _mm256_sub_ps);
    binary!(Mul, mul, _mm256_mul_ps);
    binary!(Div, div, _mm256_div_ps);
    binary!(BitAnd, bitand, _mm256_and_ps);

    impl Neg for Avx {
        type Output = Avx;
        #[inline(always)]
        fn neg(self) -> Avx {
            // Flips the sign bit, as −x does.
            Avx(avx!(_mm256_xor_ps(self.0, _mm256_set1_ps(-0.0))))
        }
    }

    impl Not for Avx {
        type Output = Avx;
        #[inline(always)]
        fn not(self) -> Avx {
            Avx(avx!(_mm256_xor_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(-1)))))
        }
    }

    impl Lanes for Avx {
        #[inline(always)]
        fn splat(v: f32) -> Self {
            Avx(avx!(_mm256_set1_ps(v)))
        }
        #[inline(always)]
        fn load(v: &[f32], k: usize) -> Self {
            let s = &v[k..k + 8];
            // SAFETY (bounds): `s` holds 8 floats.
            Avx(avx!(_mm256_loadu_ps(s.as_ptr())))
        }
        #[inline(always)]
        fn from_array(v: [f32; 8]) -> Self {
            Avx(avx!(_mm256_loadu_ps(v.as_ptr())))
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
            Avx(avx!(_mm256_cmp_ps::<_CMP_GE_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self {
            Avx(avx!(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Avx(avx!(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        fn select(self, a: Self, b: Self) -> Self {
            Avx(avx!(_mm256_blendv_ps(b.0, a.0, self.0)))
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            avx!(_mm256_movemask_ps(self.0)) as u32
        }
        #[inline(always)]
        fn trunc_int(self) -> [i32; 8] {
            let mut v = [0i32; 8];
            avx!(_mm256_storeu_si256(v.as_mut_ptr().cast(), _mm256_cvttps_epi32(self.0)));
            v
        }
    }

    /// `job` on `Avx` lanes, compiled with AVX enabled: `job.run` and everything it calls
    /// are `inline(always)`, so the intrinsics land in this function and inline.
    #[target_feature(enable = "avx")]
    pub(super) fn run_avx<J: super::WithLanes>(job: J) -> J::Output {
        job.run::<Avx>()
    }
}

/// Which lanes `dispatch` runs on this CPU: `wide::f32x8` is two SSE2 halves on x86-64 and
/// the target's own vectors (NEON on aarch64) elsewhere.
pub fn kind() -> &'static str {
    if has_avx() {
        "avx"
    } else if cfg!(target_arch = "x86_64") {
        "sse2"
    } else {
        "wide"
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

/// Runs `job` on `Avx` lanes where the CPU has AVX, else on `wide::f32x8`.
#[inline]
pub fn dispatch<J: WithLanes>(job: J) -> J::Output {
    #[cfg(target_arch = "x86_64")]
    if has_avx() {
        // SAFETY: the CPU has AVX, checked just above.
        return unsafe { avx::run_avx(job) };
    }
    job.run::<f32x8>()
}

/// `dispatch` pinned to the baseline lanes, for tests that compare the two.
#[cfg(test)]
pub fn baseline<J: WithLanes>(job: J) -> J::Output {
    job.run::<f32x8>()
}

#[cfg(test)]
mod tests {
    use super::*;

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
        out
    }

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

    /// Both lane kinds give the same bits, NaN and signed zeros included, and the scalar
    /// results per lane.
    #[test]
    fn both_lane_kinds_match_scalar_arithmetic() {
        let a = [1.5, -0.0, 3.0, f32::NAN, 1e30, -2.0, 0.1, 7.0];
        let b = [0.5, 0.0, -3.0, 1.0, 1e-30, -2.0, 0.3, f32::INFINITY];
        let fast = dispatch(Ops(a, b));
        let base = baseline(Ops(a, b));
        assert_eq!(fast, base, "lanes {}", kind());
        for l in 0..8 {
            let (x, y) = (a[l], b[l]);
            for (k, want) in [x + y, x - y, x * y, x / y, -x].into_iter().enumerate() {
                assert_eq!(base[k * 8 + l], bits(want), "op {k} lane {l}");
            }
            assert_eq!(base[64] >> l & 1 == 1, x >= y, "ge lane {l}");
            assert_eq!(base[65] >> l & 1 == 1, x < y, "lt lane {l}");
            assert_eq!(base[66] >> l & 1 == 1, x > y, "gt lane {l}");
        }
        assert_eq!(&base[68..], &[7; 8]);
    }
}
