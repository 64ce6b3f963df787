//! Pass 8, bounces in lightmap space ([physics](crate::physics), "More bounces"). Under
//! `--method lightmap` (the presets' default) the first bounce is one of them, read from the
//! direct light's lightmap; under the RSM methods it comes from the gather. Every later one
//! reads the one before it from the lightmap: from each texel sample, N cosine-distributed
//! rays find surfaces y_i, and
//!
//!   E_{k+1}(x) ≈ (1/N)·Σ_i ρ(y_i)·E_k(y_i),
//!
//! with the radiosity ρ·E_k of each texel (its albedo times its irradiance, L = ρ·E_k/π being
//! its outgoing radiance) read bilinearly from the texels of y_i's own chart. Back faces of single-sided
//! surfaces and misses return nothing; emissive surfaces return only what they reflect (their
//! emission is direct light already).
//!
//! `--bounces auto` stops after bounce k ≥ 4 (`AUTO_MIN`) once q^k ≤ target/2, where bounce j carries about
//! q^(j−1) of the first, so the bounces after k add q^k/(1−q) of it, a share q^k of the whole
//! indirect light. Before the second bounce q is ρ̄, the flux-weighted albedo of the surfaces the
//! first bounce reached; from then on it is the largest measured decay per bounce of the
//! bounces' fluxes Φ_j: Φ_2/Φ_1, then √(Φ_j/Φ_(j−2)) (two surfaces that trade light, a panel
//! and the ceiling just above it, make successive ratios alternate between their albedos).
//! That decay is the flux-weighted ρ·h of the surfaces, h the share
//! of a texel's reflected light that lands on a surface again: h = 1 in a closed room (q = ρ̄),
//! and much less in an open scene, where most reflected light escapes and ρ̄ alone would ask
//! for bounces that carry nothing.
//!
//! Rays follow each bounce's share of the light. The preset's count R_k (`--quality`; halved for
//! each later bounce) is what a bounce needs where it is all of a texel's light; its noise at a
//! texel is then cv·E_k/√N, so against the texel's whole light the same noise takes
//!
//!   N_k = R_k·s_k²,  s_k = max over texels of q·E_(k−1) / (E_direct + Σ_(j<k) E_j + q·E_(k−1)),
//!
//! at least `MIN_RAYS`. Since s_k ≤ q/(1 + q), in a room (q ≈ 0.5) a bounce is at most a third
//! of any texel's light, and in an open scene (q ≈ 0.2) a sixth. An explicit `--bounce-rays` keeps its
//! count.
//!
//! `Bouncer` is the interface a backend implements; `cpu` traces through the scene BVH (`bvh`), `gpu`
//! (shaders/bounce.wgsl) through the BVH2 the direct pass uses.

pub mod cpu;
pub mod gpu;
pub mod lookup;
pub mod rsm;

use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::reach::ReachRays;
use crate::settings::{BakeSettings, Bounces, Hardware};
use crate::stats::luminance;
pub use crate::texels::lookup::{LightmapLookup, texel_areas};
pub use lookup::TexelIrradiance;
pub use rsm::RsmRadiosity;

/// Irradiance per texel sample, both faces together and the back face's part.
#[derive(Default)]
pub struct FaceIrradiance {
    pub irradiance: Vec<Vec3>,
    pub back: Vec<Vec3>,
}

/// Where the bounces start.
#[derive(Clone, Copy)]
pub enum First<'a> {
    /// The first bounce, gathered from the RSMs: bounces 2..N follow.
    Gathered(&'a FaceIrradiance),
    /// Traced here (`--method lightmap` and `rsm-rays`): bounces 1..N follow, the first's rays
    /// reading `reads`, but where `kept` marks a sample whose first bounce `gathered` holds
    /// already (emissive surfaces' own texels, `gather::emitter`).
    Traced {
        reads: FirstReads<'a>,
        /// Rays a texel sample face.
        rays: u32,
        gathered: &'a FaceIrradiance,
        kept: &'a [bool],
    },
}

/// What the first bounce's rays read where they land.
#[derive(Clone, Copy)]
pub enum FirstReads<'a> {
    /// `lightmap`: the direct light per texel sample, with its back faces' part.
    Lightmap(&'a FaceIrradiance),
    /// `rsm-rays`: the RSMs' pixels (`rsm`).
    Rsm(&'a RsmRadiosity),
}

/// What a bounce's rays read where they land: a lightmap's radiosity ρ·E per texel, or the
/// RSMs' pixels.
#[derive(Clone, Copy)]
pub enum Radiosity<'a> {
    Lightmap(TexelIrradiance<'a>),
    Rsm {
        rsm: &'a RsmRadiosity,
        atlas: &'a crate::unwrap::Atlas,
        texels: &'a crate::texels::Texels,
    },
}

impl<'a> Radiosity<'a> {
    pub fn atlas(&self) -> &'a crate::unwrap::Atlas {
        match self {
            Radiosity::Lightmap(l) => l.atlas,
            Radiosity::Rsm { atlas, .. } => atlas,
        }
    }

    pub fn texels(&self) -> &'a crate::texels::Texels {
        match self {
            Radiosity::Lightmap(l) => l.texels,
            Radiosity::Rsm { texels, .. } => texels,
        }
    }
}

impl<'a> From<TexelIrradiance<'a>> for Radiosity<'a> {
    fn from(l: TexelIrradiance<'a>) -> Self {
        Radiosity::Lightmap(l)
    }
}

/// A backend that computes one bounce from the previous one.
pub trait Bouncer {
    fn hardware(&self) -> Hardware;
    /// E_{k+1} per texel sample from `previous` (the radiosity ρ·E_k per texel, or the RSMs'
    /// for bounce 1), with `rays` rays per face, seeded by `bounce` (= k + 1).
    fn bounce(&self, previous: Radiosity, rays: u32, bounce: u32, seed: u64) -> Result<FaceIrradiance> {
        let mut runs = self.bounce_runs(previous, &[(rays, seed)], bounce)?;
        Ok(runs.remove(0))
    }
    /// `bounce` once per (rays, seed) of `runs`, all reading `previous` (the denoiser's two
    /// halves): a backend lays `previous` out once for them all.
    fn bounce_runs(&self, previous: Radiosity, runs: &[(u32, u64)], bounce: u32) -> Result<Vec<FaceIrradiance>>;
}

/// What bake.json records of the bounces.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct BounceReport {
    /// Bounces computed, the first included.
    pub count: u32,
    /// Rays per texel sample face of the first bounce where it was traced from the direct
    /// light's lightmap (`--method lightmap`); `None` where the RSM gather gave it.
    #[serde(default)]
    pub first_rays: Option<u32>,
    /// Under auto with the denoiser, the pilot that set `first_rays`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_pilot: Option<FirstBouncePilot>,
    /// Whether `auto` chose the count.
    pub auto: bool,
    /// ρ̄: the flux-weighted albedo of the surfaces the first bounce reached.
    pub mean_albedo: f32,
    /// q: ρ̄ before the second bounce, then the largest measured decay of the flux per bounce.
    #[serde(default)]
    pub decay: f32,
    /// q^count: the share of the whole indirect light the bounces left out could add.
    pub tail_bound: f32,
    /// Per bounce, the luminous flux it brings onto the lightmapped surfaces (lm).
    pub flux_lm: Vec<f32>,
    /// Per bounce from the second, rays per texel sample face.
    pub rays: Vec<u32>,
    /// Per bounce from the second, s_k: the largest share of a texel's light it was predicted
    /// to carry, which set its rays (`rays_for_share`).
    #[serde(default)]
    pub share: Vec<f32>,
}

/// Auto's pilots for `lightmap`'s first bounce (`quality::lightmap_rays`): its own rays as two
/// halves, which the one-bounce pilot of `quality::plan_methods` only bounds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FirstBouncePilot {
    /// Rays a face the pilots traced, both together.
    pub rays: u32,
    /// Whether the pilots' noise was measured after the denoiser.
    pub denoised: bool,
    /// Relative noise of the first pilot (16 rays), √(Σ Var/Σ l²) over the texels (emissive
    /// surfaces' own with their gathered value and no variance).
    pub relative_noise: f32,
    /// The second pilot's (64 rays), where the first asked for more than 64.
    pub relative_noise_4x: Option<f32>,
    /// α, the error's measured decay with the rays, N^(−α).
    pub decay_exponent: f32,
    /// The rays the plan made before the pilots, from the one-bounce pilot.
    pub planned_rays: u32,
    /// The rays chosen, at least 16 and at most `planned_rays`.
    pub chosen_rays: u32,
}

/// N_k = R_k·s², at least min(`MIN_RAYS`, R_k) and at most R_k: the rays a bounce needs whose
/// largest share of a texel's light is `share`, where the preset's `preset_rays` R_k is for a
/// bounce that is all of it.
pub fn rays_for_share(preset_rays: u32, share: f32) -> u32 {
    let floor = MIN_RAYS.min(preset_rays);
    let n = (preset_rays as f32 * share * share).ceil();
    (n as u32).clamp(floor, preset_rays)
}

/// s_k: the largest share of a texel's light a bounce carrying `decay` times `previous` would
/// have, against `total`, what the texel has before it (direct light and every earlier bounce).
fn largest_share(previous: &[Vec3], total: &[Vec3], decay: f32) -> f32 {
    previous
        .par_iter()
        .zip(total)
        .map(|(e, t)| {
            let next = decay * luminance(*e);
            let all = luminance(*t) + next;
            if all > 0.0 { next / all } else { 0.0 }
        })
        // The largest of the same values in any order.
        .reduce(|| 0.0, f32::max)
}

/// The bounces after `first`: bounces 2..N on top of a gathered first bounce, or 1..N from
/// the direct light (each per texel sample, with its back faces' part), `direct` being each
/// sample's direct light (what sets the rays, with the bounces before). Returns every bounce
/// traced here, summed per sample, each one's own values with `settings.bounce_layers`, and
/// the report.
pub fn bounces(
    bouncer: &dyn Bouncer,
    first: First,
    direct: &[Vec3],
    reach: &ReachRays,
    settings: &BakeSettings,
    progress: &dyn Fn(u64),
) -> Result<Bounced> {
    let (atlas, texels) = (reach.atlas(), reach.texels());
    let mut later = vec![Vec3::ZERO; texels.sample_count()];
    let mut variance = vec![0.0f32; texels.sample_count()];
    let mut layers = Vec::new();
    let pass = Pass::new(bouncer, reach, settings);
    let albedo = &pass.albedo;
    let traced;
    let (first, first_rays) = match first {
        First::Gathered(first) => (first, None),
        First::Traced {
            reads,
            rays,
            gathered,
            kept,
        } => {
            let mut e = match reads {
                FirstReads::Lightmap(light) => {
                    let faces = (&texels.resolve(&light.irradiance)[..], &texels.resolve(&light.back)[..]);
                    pass.bounce(faces, rays, 1, &mut variance)?
                }
                FirstReads::Rsm(rsm) => pass.trace(Radiosity::Rsm { rsm, atlas, texels }, rays, 1, &mut variance)?,
            };
            for s in (0..texels.sample_count()).filter(|&s| kept[s]) {
                e.irradiance[s] = gathered.irradiance[s];
                e.back[s] = gathered.back[s];
                variance[s] = 0.0;
            }
            later.par_iter_mut().zip(&e.irradiance).for_each(|(l, v)| *l += *v);
            if settings.bounce_layers {
                layers.push(e.irradiance.clone());
            }
            progress(texels.sample_count() as u64);
            traced = e;
            (&traced, Some(rays))
        }
    };
    let areas = texel_areas(atlas, texels);
    let flux = |e: &[Vec3]| -> f32 { e.iter().zip(&areas).map(|(v, a)| luminance(*v) * a).sum() };
    let mut previous = texels.resolve(&first.irradiance);
    let mut previous_back = texels.resolve(&first.back);
    let weight: f64 = previous
        .iter()
        .zip(&areas)
        .map(|(e, a)| (luminance(*e) * a) as f64)
        .sum();
    let weighted: f64 = previous
        .iter()
        .zip(&areas)
        .zip(albedo)
        .map(|((e, a), r)| (luminance(*e) * a * luminance(*r)) as f64)
        .sum();
    let mean_albedo = if weight > 0.0 { (weighted / weight) as f32 } else { 0.0 };
    let limit = settings.bounces.fixed().unwrap_or(Bounces::AUTO_MAX);
    let goal = 0.5 * settings.target_error;
    let mut report = BounceReport {
        count: 1,
        first_rays,
        first_pilot: None,
        auto: settings.bounces.fixed().is_none(),
        mean_albedo,
        decay: mean_albedo,
        tail_bound: mean_albedo,
        flux_lm: vec![flux(&previous)],
        rays: Vec::new(),
        share: Vec::new(),
    };
    // Each texel's light so far: direct, then every bounce computed.
    let mut total: Vec<Vec3> = texels
        .resolve(direct)
        .iter()
        .zip(&previous)
        .map(|(d, e)| *d + *e)
        .collect();
    let done = |r: &BounceReport| {
        r.count >= limit || (r.auto && r.count >= AUTO_MIN && r.tail_bound <= goal) || r.flux_lm.last() == Some(&0.0)
    };
    while !done(&report) {
        let k = report.count + 1;
        let share = largest_share(&previous, &total, report.decay);
        let rays = if settings.bounce_rays.is_some() {
            settings.rays_for_bounce(k)
        } else {
            rays_for_share(settings.rays_for_bounce(k), share)
        };
        let faces = (&previous[..], &previous_back[..]);
        let e = pass.bounce(faces, rays, k, &mut variance)?;
        later.par_iter_mut().zip(&e.irradiance).for_each(|(l, v)| *l += *v);
        previous = texels.resolve(&e.irradiance);
        total.par_iter_mut().zip(&previous).for_each(|(t, e)| *t += *e);
        if settings.bounce_layers {
            layers.push(e.irradiance);
        }
        previous_back = texels.resolve(&e.back);
        let now = flux(&previous);
        // Per bounce, over the last two bounces from the third on: where two surfaces of
        // different albedo trade light (a panel and the ceiling just above it), the ratio of
        // successive fluxes alternates between their albedos.
        let steps = (k - 1).min(2) as usize;
        let before = report.flux_lm[report.flux_lm.len() - steps];
        let ratio = if before > 0.0 {
            (now / before).powf(1.0 / steps as f32).min(1.0)
        } else {
            0.0
        };
        report.decay = if k == 2 { ratio } else { report.decay.max(ratio) };
        report.flux_lm.push(now);
        report.rays.push(rays);
        report.share.push(share);
        report.count = k;
        report.tail_bound = report.decay.powi(k as i32);
        progress(texels.sample_count() as u64);
    }
    Ok(Bounced {
        later,
        variance,
        layers,
        report,
    })
}

/// Bounce 1 from `light`, the direct light per texel sample with its back faces' part, at
/// `rays` rays a face, as `--method lightmap` traces it: with `split`, as the denoiser's two
/// halves, with each sample's variance (else zeros). `chart`'s points and auto's pilot.
pub fn first_from_direct(
    bouncer: &dyn Bouncer,
    reach: &ReachRays,
    light: &FaceIrradiance,
    rays: u32,
    seed: u64,
    split: bool,
) -> Result<(FaceIrradiance, Vec<f32>)> {
    let texels = reach.texels();
    let settings = BakeSettings {
        denoise: split,
        seed,
        ..BakeSettings::default()
    };
    let faces = (&texels.resolve(&light.irradiance)[..], &texels.resolve(&light.back)[..]);
    let mut variance = vec![0.0; texels.sample_count()];
    let e = Pass::new(bouncer, reach, &settings).bounce(faces, rays, 1, &mut variance)?;
    Ok((e, variance))
}

/// What every bounce reads besides the bounce before: the texels' albedo, the texels read as
/// zero, and the settings that split a bounce into halves.
struct Pass<'a, 'r> {
    bouncer: &'a dyn Bouncer,
    reach: &'a ReachRays<'r>,
    /// Per texel.
    albedo: Vec<Vec3>,
    /// Per texel (`hidden_texels`).
    hidden: Vec<bool>,
    settings: &'a BakeSettings,
}

impl<'a, 'r> Pass<'a, 'r> {
    fn new(bouncer: &'a dyn Bouncer, reach: &'a ReachRays<'r>, settings: &'a BakeSettings) -> Self {
        let texels = reach.texels();
        Pass {
            bouncer,
            reach,
            albedo: texels.resolve(&texels.albedo[..texels.sample_count()]),
            hidden: hidden_texels(reach),
            settings,
        }
    }

    /// Bounce `k` from the irradiance of bounce k − 1 per texel, both faces' and the back's
    /// (k = 1: the direct light), read as its radiosity ρ·E on each face, zero on hidden
    /// texels. With the denoiser, as two independent halves whose mean is the bounce and whose
    /// difference adds to `variance`.
    fn bounce(
        &self,
        (irradiance, back): (&[Vec3], &[Vec3]),
        rays: u32,
        k: u32,
        variance: &mut [f32],
    ) -> Result<FaceIrradiance> {
        let Pass {
            reach,
            ref albedo,
            ref hidden,
            ..
        } = *self;
        // What a hit reads: each texel's radiosity ρ·E_(k−1), per face.
        let times_albedo = |e: &[Vec3]| -> Vec<Vec3> {
            e.par_iter()
                .zip(albedo)
                .zip(hidden)
                .map(|((e, r), h)| if *h { Vec3::ZERO } else { *e * *r })
                .collect()
        };
        let (radiosity, radiosity_back) = (times_albedo(irradiance), times_albedo(back));
        let lit = TexelIrradiance {
            atlas: reach.atlas(),
            texels: reach.texels(),
            irradiance: &radiosity,
            back: Some(&radiosity_back),
        };
        self.trace(lit.into(), rays, k, variance)
    }

    /// Bounce `k`'s rays reading `lit`: with the denoiser, as two independent halves whose mean
    /// is the bounce and whose difference adds to `variance`.
    fn trace(&self, lit: Radiosity, rays: u32, k: u32, variance: &mut [f32]) -> Result<FaceIrradiance> {
        let (bouncer, settings) = (self.bouncer, self.settings);
        Ok(if settings.denoise && rays >= 2 {
            // Two independent halves: their mean is the bounce, their difference its variance.
            let halves = bouncer.bounce_runs(lit, &crate::stats::halves(rays, settings.seed), k)?;
            let (a, b) = (&halves[0], &halves[1]);
            let (irradiance, var) = crate::stats::from_halves(&a.irradiance, &b.irradiance);
            variance.par_iter_mut().zip(&var).for_each(|(v, h)| *v += *h);
            let back = crate::stats::mean(&a.back, &b.back);
            FaceIrradiance { irradiance, back }
        } else {
            bouncer.bounce(lit, rays, k, settings.seed)?
        })
    }
}

/// Texels in a gap much thinner than themselves: Ward's harmonic mean distance
/// (`reach`, rays reaching two texels) below a quarter of a texel. Such a texel's
/// value (the ceiling above a panel hung millimetres under it, lit by the panel's top) is not
/// what the surface around its centre receives, and a hit beside the gap would read it through
/// the bilinear taps; so what the bounces read there is zero. A contact's first texels are not
/// hidden: half a texel from a wall, R ≈ 2.3 texels; only a centre within a twentieth of a
/// texel of one is.
fn hidden_texels(reach: &ReachRays) -> Vec<bool> {
    reach
        .harmonic(GAP_TEXELS)
        .into_iter()
        .zip(&reach.frames().size)
        .map(|(r, s)| r < 0.25 * s)
        .collect()
}

/// The fewest rays `rays_for_share` gives a bounce, against a share predicted too small: each of
/// the denoiser's halves keeps four. Below that the bounces' noise starts to show in the
/// combined error against a multi-bounce reference; above it the rays cost without a gain.
pub const MIN_RAYS: u32 = 8;

/// The fewest bounces `auto` computes, so that its decay has seen the two-step ratios
/// Φ_3/Φ_1 and Φ_4/Φ_2: the first bounce lands mostly where light escapes and the second
/// where it stays: on Bevy's chair scene Φ_2/Φ_1 = 0.07 (the sunlit floor's light leaves into
/// the sky) while Φ_3 ≈ Φ_2 (the cushions trade it), so a rule that stopped at Φ_2/Φ_1 would
/// leave the chair's red light short; √(Φ_4/Φ_2) = 0.46 takes it to seven bounces
/// (tests/bounces.rs).
pub const AUTO_MIN: u32 = 4;

/// How far the gap test's reach rays look, in texel sizes.
pub const GAP_TEXELS: f32 = 2.0;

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

#[cfg(test)]
mod tests {
    use super::*;

    /// N = ⌈R·s²⌉ between min(MIN_RAYS, R) and R: the default room's second bounce (s = 0.35
    /// of 64), a sun's (s = 0.19 of 256), a share too small for the floor, and presets at or
    /// under the floor.
    #[test]
    fn rays_follow_the_share_squared_down_to_the_floor() {
        assert_eq!(rays_for_share(64, 0.36), 9);
        assert_eq!(rays_for_share(256, 0.19), 10);
        assert_eq!(rays_for_share(128, 0.0175), MIN_RAYS);
        assert_eq!(rays_for_share(64, 1.0), 64);
        assert_eq!(rays_for_share(4, 0.0), 4);
    }
}
