//! Direct light on the CPU: one shadow ray per receiving face and punctual light, in parallel
//! over texel samples; and the emissive surfaces' area samples (`area`).

use glam::Vec3;
use rayon::prelude::*;

use super::{DirectLighter, area, irradiance};
use crate::bvh::World;
use crate::error::Result;
use crate::light::Light;
use crate::sampling::{Stream, purpose};
use crate::settings::Hardware;
use crate::source::{Numbering, SourceId};
use crate::texels::Texels;

pub struct CpuDirect<'a> {
    pub world: World<'a>,
}

impl DirectLighter for CpuDirect<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    fn punctual(&self, lights: &[Light], texels: &Texels, progress: &dyn Fn(u64)) -> Result<Vec<Vec<Vec3>>> {
        Ok(lights
            .iter()
            .map(|light| {
                let out: Vec<Vec3> = (0..texels.sample_count())
                    .into_par_iter()
                    .with_min_len(256)
                    .map(|s| irradiance(light, self.world.bvh, texels, s))
                    .collect();
                progress(texels.sample_count() as u64);
                out
            })
            .collect())
    }
}

impl CpuDirect<'_> {
    /// Per emissive surface and texel sample, two half-grid estimates of its direct irradiance
    /// (`area::irradiance_halves`), for the denoiser's variance.
    pub fn emitter_halves(&self, texels: &Texels, seed: u64, progress: &dyn Fn(u64)) -> Vec<(Vec<Vec3>, Vec<Vec3>)> {
        self.per_emitter(texels, seed, progress, |em, r, stream| {
            let (a, b) = area::irradiance_halves(self.world, em, r, stream);
            [a, b]
        })
        .into_iter()
        .map(|per| per.into_iter().map(|[a, b]| (a, b)).unzip())
        .collect()
    }

    /// Per emissive surface, the direct irradiance of every texel sample.
    pub fn emitters(&self, texels: &Texels, seed: u64, progress: &dyn Fn(u64)) -> Vec<Vec<Vec3>> {
        self.per_emitter(texels, seed, progress, |em, r, stream| {
            [area::irradiance_one_side(self.world, em, r, stream, None)]
        })
        .into_iter()
        .map(|per| per.into_iter().map(|[e]| e).collect())
        .collect()
    }

    /// `estimate` of every emissive surface at every texel sample, summed over its receiving
    /// faces, each seeded by (seed, emitter, face).
    fn per_emitter<const N: usize>(
        &self,
        texels: &Texels,
        seed: u64,
        progress: &dyn Fn(u64),
        estimate: impl Fn(&crate::scene::emitter::Emitter, &crate::texels::Receiver, Stream) -> [Vec3; N] + Sync,
    ) -> Vec<Vec<[Vec3; N]>> {
        let scene = self.world.scene;
        let numbering = Numbering::of(scene);
        scene
            .emitters
            .iter()
            .enumerate()
            .map(|(e, em)| {
                let key = numbering.key(SourceId::Emitter(e));
                let per = (0..texels.sample_count())
                    .into_par_iter()
                    .with_min_len(64)
                    .map(|s| {
                        texels.receivers(s).fold([Vec3::ZERO; N], |mut sum, r| {
                            let stream = Stream::new(seed, purpose::AREA_DIRECT, key, r.key);
                            for (s, v) in sum.iter_mut().zip(estimate(em, &r, stream)) {
                                *s += v;
                            }
                            sum
                        })
                    })
                    .collect();
                progress(texels.sample_count() as u64);
                per
            })
            .collect()
    }
}
