//! The portable lanes: `wide::f32x8`, two SSE2 halves on the baseline x86-64 target (`wide`
//! picks its width when it is compiled).

use wide::f32x8;

use super::eight::Lanes;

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
pub(super) fn scalar_rows<L: Lanes>(x: L, y: L, mask: L, size: usize, pitch: usize) -> [u32; 8] {
    let zero = L::splat(0.0);
    let (ix, iy) = (mask.select(x, zero).trunc_int(), mask.select(y, zero).trunc_int());
    let last = size.max(1) as u32 - 1;
    std::array::from_fn(|l| (iy[l] as u32).min(last) * pitch as u32 + (ix[l] as u32).min(last))
}
