//! Per-sample statistics several passes share: the Rec. 709 luminance, and the two
//! half-sample estimates whose difference gives each sample's variance (the gather, the
//! bounces and the emitters' direct light split their samples this way for the denoiser).

use glam::Vec3;
use rayon::prelude::*;

/// How n samples split into the two half-sample estimates: (count, seed) of each.
pub fn halves(n: u32, seed: u64) -> [(u32, u64); 2] {
    [
        (n / 2, seed),
        (n - n / 2, crate::settings::BakeSettings::half_seed(seed)),
    ]
}

/// (a + b)/2, value by value (in parallel: each value on its own).
pub fn mean(a: &[Vec3], b: &[Vec3]) -> Vec<Vec3> {
    a.par_iter().zip(b).map(|(a, b)| 0.5 * (*a + *b)).collect()
}

/// The two half-sample estimates' mean and variance, per sample: ((l_A − l_B)/2)².
pub fn from_halves(a: &[Vec3], b: &[Vec3]) -> (Vec<Vec3>, Vec<f32>) {
    let value = mean(a, b);
    let variance = a
        .par_iter()
        .zip(b)
        .map(|(a, b)| {
            let d = 0.5 * (luminance(*a) - luminance(*b));
            d * d
        })
        .collect();
    (value, variance)
}

/// Rec. 709 luminance of a linear RGB value.
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}
