//! One-bounce indirect irradiance from RSMs (PHYSICS.md, "One-bounce indirect irradiance"):
//! every RSM pixel is a small diffuse emitter,
//!   E(x, n) = Σ_p (Φ_p/π)·[n_p·(x − x_p)]₊·[n·(x_p − x)]₊ / max(‖x − x_p‖², d_min²)²,
//! with V = 1 for the RSM methods (`rsm`: the paper's polar pattern, `rsm-full`: every pixel),
//! V from shadow rays for `vpl`, and d_min² the pixel's footprint A⊥. `reference` is the
//! path-traced one-bounce ground truth. `Gatherer` is the interface a backend implements;
//! `cpu` runs every method.

pub mod cpu;
pub mod gpu;
pub mod lightmap;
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
}

/// Indirect irradiance per texel sample, and how many RSM samples were evaluated for it.
#[derive(Clone, Debug, Default)]
pub struct GatherOutput {
    pub irradiance: Vec<Vec3>,
    pub samples: u64,
}

/// A backend that gathers indirect irradiance for texel samples.
pub trait Gatherer {
    fn name(&self) -> &'static str;
    /// Indirect irradiance of every texel sample from every RSM, summed over lights.
    fn gather(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput>;
}
