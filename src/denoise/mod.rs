//! Pass 9, the lightmap denoiser: an edge-aware à-trous wavelet filter over the texels (as in
//! SVGF, Schied et al. 2017), run on what is noisy, the indirect layer.
//!
//! Level i = 0..LEVELS blends each texel p with its 3×3 neighbours q at a step of 2^i texels on
//! its page, with the B-spline weights h = (¼, ½, ¼) per axis and edge-stopping factors
//!
//!   w(p, q) = h_x·h_y · [chart_q = chart_p] · V(p, q) · max(0, n_p·n_q)^σ_n
//!           · exp(−(n_p·(x_q − x_p) / t)²) · exp(−|l_p − l_q| / (σ_l·√(Var_p + Var_q) + ε·max(l_p, l_q)))
//!           · exp(−Δ_q / (σ_l·√(Var_p + Var_q) + ε·l_p)),
//!
//!   Δ_q = l_p·(min(κ·r², 1) + [q one-sided]·r),  r = ‖x_q − x_p‖/R_p,
//!
//!   v'_p = Σ_q w·v_q / Σ_q w,   Var'_p = Σ_q w²·Var_q / (Σ_q w)²,
//!
//! with x, n the texel's world position and normal, t its world size, l the luminance and Var
//! the variance of the texel's estimate. Var_p + Var_q is the variance of the difference
//! l_p − l_q, the same seen from p or q: a dark texel next to a noisy bright one takes it in as
//! the bright one takes the dark, where SVGF's Var_p alone let a dark texel refuse and sparse
//! noise lose its light (38% of the plane's bounce under a sphere at 32 rays). q is one-sided when its mirror image across p is not
//! on p's chart; R_p is p's harmonic mean distance to the surfaces around it (`reach`), so
//! Δ_q is the change Ward's model predicts from p to q (`predicted_change`): the curve of the
//! light that a symmetric pair averages in, and the slope that a one-sided neighbour adds, the
//! biases such neighbours bring. Near a contact they outweigh the noise and the first texels
//! keep their light. V(p, q) = 0 when a surface lies between the two
//! texels (a wall standing on a floor cuts the floor's chart in two rooms), so light never
//! crosses a wall; other charts are never read. The variance comes from the gather and the
//! bounces: each runs as two independent half-sample estimates A and B, whose mean is the
//! result and whose Var = ((l_A − l_B)/2)² is its variance, smoothed over the texel's 3×3 chart
//! neighbours before the first level (a single pair's estimate is itself noisy).
//!
//! `Denoiser` is the interface a backend implements; `cpu` traces V through the scene BVH (`bvh`),
//! `gpu` (shaders/denoise.wgsl) through the BVH2 the other passes use.

pub mod cpu;
pub mod gpu;

use glam::Vec3;
use rayon::prelude::*;

use crate::error::Result;
use crate::lanes::Lanes;
use crate::settings::Hardware;
use crate::texels::Texels;
use crate::texels::lookup::LightmapLookup;

/// À-trous levels: steps 1, 2, 4, 8, 16 texels, a footprint of 31 texels across.
pub const LEVELS: u32 = 5;

/// How far the reach rays look, in texel sizes: the coarsest level's corner neighbour, Σ 2^i
/// texels along both axes.
pub const REACH_TEXELS: f32 = ((1 << LEVELS) - 1) as f32 * 1.5;
/// σ_l: how many standard deviations of noise a luminance difference may span.
pub const SIGMA_L: f32 = 4.0;
/// σ_n: the normal weight's exponent.
pub const SIGMA_N: f32 = 32.0;
/// ε: the relative luminance difference allowed where the variance is zero.
pub const EPSILON_L: f32 = 1e-3;
/// κ: the curvature term's weight in `predicted_change`. Ward's model scales the second
/// derivative of the light as l/R²; κ = 4 keeps the lit corner of tests/contacts.rs within 2%
/// from one texel out while the filter still halves the noise-dominated error of
/// tests/denoise.rs.
pub const CURVATURE: f32 = 4.0;

/// Δ_q, the change of the light from texel p to a neighbour q at `distance` that Ward's model
/// predicts from p's harmonic mean distance R_p to the surfaces around it (`reach`), r =
/// ‖x_q − x_p‖/R_p:
///
///   Δ_q = l_p·(min(κ·r², 1) + [q one-sided]·r).
///
/// κ·r² is the curve a symmetric pair averages in; it is capped at 1 because beyond r ≈ 1 the
/// model no longer holds and a darker neighbour cannot take more than l_p away (light is not
/// negative), and uncapped it would leave every texel of a coarse lightmap unfiltered. r is the
/// slope that a one-sided neighbour (its mirror image across p is not on p's chart) adds, one
/// side averaged alone. Both are biases: far from any surface (R_p → ∞) they vanish, near a
/// contact they outweigh the noise and p keeps its light.
///
/// Here for eight neighbours q at a time, a lane each (`one_sided` a mask); `None` where
/// nothing stands around p (R_p = `f32::MAX`), so there is no change, and no subnormal r,
/// whose arithmetic is a hundred times slower on x86.
/// The distance comes squared, so that its root is taken only where there is a change.
#[inline(always)]
pub fn predicted_change<L: Lanes>(lp: f32, distance_squared: L, reach: f32, one_sided: L) -> Option<L> {
    if reach >= f32::MAX {
        return None;
    }
    let r = distance_squared.sqrt() / L::splat(reach);
    let curve = (L::splat(CURVATURE) * r * r).min(L::splat(1.0));
    Some(L::splat(lp) * (curve + (one_sided & r)))
}

/// The B-spline weights of offsets −1, 0, 1.
pub const H: [f32; 3] = [0.25, 0.5, 0.25];

/// What the filter reads: each texel's place on its page and in the world.
pub struct Guide<'a> {
    pub texels: &'a Texels,
    pub lookup: &'a LightmapLookup,
    /// Per texel: its world size, 1/density.
    pub size: &'a [f32],
    /// Per texel: R_p, Ward's harmonic mean distance to the surfaces around it (`reach`;
    /// `f32::MAX` where nothing stands within the filter's footprint).
    pub reach: Vec<f32>,
    /// Per texel: its world position (lifted off the surface like its samples), unit normal,
    /// chart and instance, in one cache line's half, as a neighbour's weight reads them.
    pub neighbour: Vec<Neighbour>,
}

/// A texel's place as its neighbours' weights read it: position, normal, chart and instance.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
pub struct Neighbour {
    pub position: Vec3,
    pub chart: u32,
    pub normal: Vec3,
    pub instance: u32,
}

impl<'a> Guide<'a> {
    /// The guide of `texels`, with each texel's reach from `reach` (traced out to at least
    /// `REACH_TEXELS`).
    pub fn new(texels: &'a Texels, lookup: &'a LightmapLookup, reach: &'a crate::reach::ReachRays) -> Self {
        // Finite, so that a shader divides by it safely.
        let r = reach
            .harmonic(REACH_TEXELS)
            .into_iter()
            .map(|r| r.min(f32::MAX))
            .collect();
        let frames = reach.frames();
        let neighbour = (0..texels.texel_count())
            .into_par_iter()
            .with_min_len(4096)
            .map(|t| Neighbour {
                position: frames.position[t],
                chart: texels.chart[t],
                normal: frames.normal[t],
                instance: texels.instance[t],
            })
            .collect();
        Guide {
            neighbour,
            texels,
            lookup,
            size: &frames.size,
            reach: r,
        }
    }

    /// The texel at (x, y) of `page`, if any.
    pub fn texel(&self, page: u32, x: i64, y: i64) -> Option<usize> {
        self.lookup.texel(page, x, y)
    }
}

/// A noisy signal per texel, as layers filtered with one set of weights (the luminance
/// weight reads their sum), with the variance of the sum's luminance.
pub struct Noisy {
    pub layers: Vec<Vec<Vec3>>,
    pub variance: Vec<f32>,
}

impl Noisy {
    /// The layers' sum at texel `t`.
    pub fn value(&self, t: usize) -> Vec3 {
        self.layers.iter().map(|l| l[t]).sum()
    }
}

/// A backend that filters a noisy signal over the lightmap.
pub trait Denoiser {
    fn hardware(&self) -> Hardware;
    /// The filtered signal, with the variance the filter leaves.
    fn denoise(&self, guide: &Guide, input: &Noisy) -> Result<Noisy>;
}

/// What bake.json records of the denoiser.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DenoiseReport {
    pub hardware: Hardware,
    pub levels: u32,
    /// The estimated relative noise, √(mean Var)/(mean l), before and after.
    pub relative_noise_before: f32,
    pub relative_noise_after: f32,
}

/// √(mean Var)/(mean l): the noise of a typical texel relative to the mean light.
pub fn relative_noise(n: &Noisy) -> f32 {
    let count = n.variance.len().max(1) as f64;
    let var: f64 = n.variance.iter().map(|v| v.max(0.0) as f64).sum::<f64>() / count;
    let mean: f64 = (0..n.variance.len())
        .map(|t| crate::stats::luminance(n.value(t)) as f64)
        .sum::<f64>()
        / count;
    if mean > 0.0 { (var.sqrt() / mean) as f32 } else { 0.0 }
}

/// Per texel, the variance of the mean of its samples' estimates.
pub fn resolve_variance(texels: &Texels, variance: &[f32]) -> Vec<f32> {
    (0..texels.texel_count())
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| {
            let (a, b) = (texels.first_sample[i] as usize, texels.first_sample[i + 1] as usize);
            let n = (b - a).max(1) as f32;
            variance[a..b].iter().sum::<f32>() / (n * n)
        })
        .collect()
}
