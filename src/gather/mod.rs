//! One-bounce indirect irradiance from RSMs ([physics](crate::physics), "One-bounce indirect
//! irradiance"):
//! every RSM pixel is a small diffuse emitter,
//!   E(x, n) = Σ_p (Φ_p/π)·[n_p·(x − x_p)]₊·[n·(x_p − x)]₊ / (d²·(d² + A_p/π)), d = ‖x − x_p‖,
//! with V = 1 for the RSM methods (`rsm`: the paper's polar pattern, `rsm-full`: every pixel),
//! V from shadow rays for `vpl`, and A_p the pixel's area on its surface (each pixel a disc
//! of that area, so the term stays bounded at a contact). `reference` is the path-traced
//! ground truth. `Gatherer` is the interface a backend implements;
//! `cpu` runs every method.

pub mod cpu;
pub mod emitter;
pub mod gpu;
mod light;
mod packed;
pub mod reference;
pub mod rsm;
pub mod vpl;

use glam::Vec3;

use crate::error::Result;
use crate::rsm::Rsm;
use crate::settings::Method;
use crate::texels::Texels;

#[derive(Clone, Copy, Debug)]
pub struct GatherParams {
    pub method: Method,
    /// N, samples per texel and RSM face.
    pub samples: u32,
    /// r_max: a fraction of the RSM width, or `cover` (every lit pixel of the face).
    pub radius: crate::settings::SampleRadius,
    pub seed: u64,
    /// Bounces `reference` traces (the RSM estimators compute the first only).
    pub bounces: crate::settings::Bounces,
}

/// Indirect irradiance per texel sample, and how many RSM samples were evaluated for it.
#[derive(Clone, Debug, Default)]
pub struct GatherOutput {
    /// Both faces together, as the lightmap stores it.
    pub irradiance: Vec<Vec3>,
    pub samples: u64,
    /// The back face's part of `irradiance` (zero for single-sided samples), which later
    /// bounces read at hits on back faces.
    pub back: Vec<Vec3>,
}

impl GatherParams {
    /// `rsm-full` for one bounce: the exact sum over every lit pixel, which takes no samples
    /// and no seed.
    pub fn rsm_full() -> Self {
        GatherParams {
            method: crate::settings::Method::RsmFull,
            samples: 1,
            radius: crate::settings::SampleRadius::COVER,
            seed: 0,
            bounces: crate::settings::Bounces::Fixed(1),
        }
    }

    /// N for a source with `share` of a light's budget (`Rsm::share`): N·share rounded, at
    /// least 1 and at most N. `u32::MAX` (every pixel) stays as it is.
    pub fn samples_for(&self, share: f32) -> u32 {
        if self.samples == u32::MAX {
            return u32::MAX;
        }
        ((self.samples as f32 * share).round() as u32).clamp(1, self.samples.max(1))
    }
}

/// A backend that gathers indirect irradiance for texel samples.
pub trait Gatherer {
    fn hardware(&self) -> crate::settings::Hardware;
    /// Indirect irradiance of every texel sample from every RSM, summed over lights.
    fn gather(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput>;
}
