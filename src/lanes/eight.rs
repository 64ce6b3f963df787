//! The `Lanes` trait: eight f32 lanes and their masks, and `WithLanes`, a job generic over
//! them.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use super::records::Located;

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

/// Something to run on the best lanes this CPU has. `run`, and every function it calls with
/// `L`, must be `#[inline(always)]`, or its `Avx` operations are left outside the AVX code.
pub trait WithLanes {
    type Output;
    fn run<L: Lanes>(self) -> Self::Output;
}
