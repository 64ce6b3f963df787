//! Pass 8, bounces 2..N in lightmap space ([physics](crate::physics), "More bounces"). The
//! first bounce comes from the RSM gather; every later one reads the one before it from the
//! lightmap: from each texel sample, N cosine-distributed rays find surfaces y_i, and
//!
//!   E_{k+1}(x) ≈ (1/N)·Σ_i ρ(y_i)·E_k(y_i),
//!
//! with the radiosity ρ·E_k of each texel (its albedo times its irradiance, L = ρ·E_k/π being
//! its outgoing radiance) read bilinearly from the texels of y_i's own chart. Back faces of single-sided
//! surfaces and misses return nothing; emissive surfaces return only what they reflect (their
//! emission is direct light already).
//!
//! `--bounces auto` stops after bounce k once ρ̄^k ≤ target/2, ρ̄ the flux-weighted albedo of
//! the surfaces the first bounce reached: bounce k carries about ρ̄^(k−1) of the first, so the
//! bounces after k add ρ̄^k/(1−ρ̄) of it, a share ρ̄^k of the whole indirect light.
//!
//! `Bouncer` is the interface a backend implements; `cpu` traces through the obvhs BVH, `gpu`
//! (shaders/bounce.wgsl) through the BVH2 the direct pass uses.

pub mod cpu;
pub mod gpu;
pub mod lookup;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::settings::{BakeSettings, Bounces, Hardware};
use crate::texels::Texels;
pub use crate::texels::lookup::{LightmapLookup, texel_areas};
use crate::unwrap::Atlas;
pub use lookup::TexelIrradiance;

/// Irradiance per texel sample, both faces together and the back face's part.
pub struct FaceIrradiance {
    pub irradiance: Vec<Vec3>,
    pub back: Vec<Vec3>,
}

/// A backend that computes one bounce from the previous one.
pub trait Bouncer {
    fn hardware(&self) -> Hardware;
    /// E_{k+1} per texel sample from `previous` (the radiosity ρ·E_k per texel), with `rays`
    /// rays per face, seeded by `bounce` (= k + 1).
    fn bounce(&self, previous: TexelIrradiance, rays: u32, bounce: u32, seed: u64) -> Result<FaceIrradiance>;
}

/// What bake.json records of the bounces.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct BounceReport {
    /// Bounces computed, the first (the RSM gather) included.
    pub count: u32,
    /// Whether `auto` chose the count.
    pub auto: bool,
    /// ρ̄: the flux-weighted albedo of the surfaces the first bounce reached.
    pub mean_albedo: f32,
    /// ρ̄^count: the share of the whole indirect light the bounces left out could add, at most.
    pub tail_bound: f32,
    /// Per bounce, the luminous flux it brings onto the lightmapped surfaces (lm).
    pub flux_lm: Vec<f32>,
    /// Per bounce from the second, rays per texel sample face.
    pub rays: Vec<u32>,
}

fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Bounces 2..N on top of `first` (the first bounce, per texel sample, with its back faces'
/// part). Returns every bounce after the first, summed per sample, each bounce's own values
/// with `settings.bounce_layers`, and the report.
pub fn bounces(
    bouncer: &dyn Bouncer,
    atlas: &Atlas,
    texels: &Texels,
    first: &FaceIrradiance,
    settings: &BakeSettings,
    progress: &dyn Fn(u64),
) -> Result<Bounced> {
    let areas = texel_areas(atlas, texels);
    let flux = |e: &[Vec3]| -> f32 { e.iter().zip(&areas).map(|(v, a)| luminance(*v) * a).sum() };
    let mut previous = texels.resolve(&first.irradiance);
    let mut previous_back = texels.resolve(&first.back);
    let albedo = texels.resolve(&(0..texels.sample_count()).map(|s| texels.albedo[s]).collect::<Vec<_>>());
    let weight: f64 = previous
        .iter()
        .zip(&areas)
        .map(|(e, a)| (luminance(*e) * a) as f64)
        .sum();
    let weighted: f64 = previous
        .iter()
        .zip(&areas)
        .zip(&albedo)
        .map(|((e, a), r)| (luminance(*e) * a * luminance(*r)) as f64)
        .sum();
    let mean_albedo = if weight > 0.0 { (weighted / weight) as f32 } else { 0.0 };
    let limit = settings.bounces.fixed().unwrap_or(Bounces::AUTO_MAX);
    let goal = 0.5 * settings.target_error;
    let mut report = BounceReport {
        count: 1,
        auto: settings.bounces.fixed().is_none(),
        mean_albedo,
        tail_bound: mean_albedo,
        flux_lm: vec![flux(&previous)],
        rays: Vec::new(),
    };
    let mut later = vec![Vec3::ZERO; texels.sample_count()];
    let mut variance = vec![0.0f32; texels.sample_count()];
    let mut layers = Vec::new();
    let done =
        |r: &BounceReport| r.count >= limit || (r.auto && r.tail_bound <= goal) || r.flux_lm.last() == Some(&0.0);
    while !done(&report) {
        let k = report.count + 1;
        let rays = settings.rays_for_bounce(k);
        // What a hit reads: each texel's radiosity ρ·E_k, per face.
        let times_albedo = |e: &[Vec3]| -> Vec<Vec3> { e.iter().zip(&albedo).map(|(e, r)| *e * *r).collect() };
        let (radiosity, radiosity_back) = (times_albedo(&previous), times_albedo(&previous_back));
        let lit = TexelIrradiance {
            atlas,
            texels,
            irradiance: &radiosity,
            back: Some(&radiosity_back),
        };
        let e = if settings.denoise && rays >= 2 {
            // Two independent halves: their mean is the bounce, their difference its variance.
            let [(rays_a, seed_a), (rays_b, seed_b)] = crate::denoise::halves(rays, settings.seed);
            let a = bouncer.bounce(lit, rays_a, k, seed_a)?;
            let b = bouncer.bounce(lit, rays_b, k, seed_b)?;
            let (irradiance, var) = crate::denoise::from_halves(&a.irradiance, &b.irradiance);
            for (v, h) in variance.iter_mut().zip(&var) {
                *v += *h;
            }
            let back = crate::denoise::mean(&a.back, &b.back);
            FaceIrradiance { irradiance, back }
        } else {
            bouncer.bounce(lit, rays, k, settings.seed)?
        };
        for (l, v) in later.iter_mut().zip(&e.irradiance) {
            *l += *v;
        }
        previous = texels.resolve(&e.irradiance);
        if settings.bounce_layers {
            layers.push(e.irradiance);
        }
        previous_back = texels.resolve(&e.back);
        report.flux_lm.push(flux(&previous));
        report.rays.push(rays);
        report.count = k;
        report.tail_bound = mean_albedo.powi(k as i32);
        progress(texels.sample_count() as u64);
    }
    Ok(Bounced {
        later,
        variance,
        layers,
        report,
    })
}

/// What the bounce pass adds.
pub struct Bounced {
    /// Bounces 2..N summed, per texel sample.
    pub later: Vec<Vec3>,
    /// With the denoiser, the variance of `later`'s luminance per sample (else zeros).
    pub variance: Vec<f32>,
    /// With `--bounce-layers`, bounces 2..N one by one, per texel sample.
    pub layers: Vec<Vec<Vec3>>,
    pub report: BounceReport,
}
