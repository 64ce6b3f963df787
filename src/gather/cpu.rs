//! The CPU gatherer: every texel sample (both faces of double-sided ones) through the chosen
//! estimator, in parallel over fixed chunks of samples, so results do not depend on threads.

use glam::Vec3;
use rayon::prelude::*;

use super::{GatherOutput, GatherParams, Gatherer, reference, rsm, vpl};
use crate::bvh::SceneBvh;
use crate::error::Result;
use crate::rsm::Rsm;
use crate::scene::Scene;
use crate::settings::Method;
use crate::texels::Texels;

pub struct CpuGatherer<'a> {
    pub scene: &'a Scene,
    pub bvh: &'a SceneBvh,
}

/// An estimator ready to evaluate receivers.
enum Prepared {
    Rsm(Vec<(u32, rsm::PreparedRsm)>),
    Vpl(Vec<(u32, vpl::VplSet)>),
    Reference,
}

impl CpuGatherer<'_> {
    fn prepare(&self, rsms: &[Rsm], params: &GatherParams) -> Prepared {
        match params.method {
            Method::Rsm | Method::RsmFull => Prepared::Rsm(
                rsms.iter()
                    .map(|r| (r.light as u32, rsm::PreparedRsm::new(r, params.samples)))
                    .collect(),
            ),
            Method::Vpl => Prepared::Vpl(rsms.iter().map(|r| (r.light as u32, vpl::VplSet::new(r))).collect()),
            Method::Reference => Prepared::Reference,
        }
    }

    /// Indirect irradiance at one receiver; `item` keys its random numbers.
    fn receiver(
        &self,
        prep: &Prepared,
        params: &GatherParams,
        item: u32,
        x: Vec3,
        n: Vec3,
        evaluated: &mut u64,
    ) -> Vec3 {
        let eps = self.scene.surface_epsilon();
        match prep {
            Prepared::Rsm(rsms) => rsms
                .iter()
                .map(|(l, r)| rsm::irradiance_at(r, params, *l, item, x, n, evaluated))
                .sum(),
            Prepared::Vpl(sets) => sets
                .iter()
                .map(|(l, s)| vpl::irradiance_at(s, self.bvh, params, *l, item, x, n, eps, evaluated))
                .sum(),
            Prepared::Reference => reference::irradiance_at(self.scene, self.bvh, params, item, x, n, evaluated),
        }
    }

    /// Indirect irradiance at arbitrary receivers (points with normals), e.g. for tests.
    pub fn at_points(&self, rsms: &[Rsm], params: &GatherParams, receivers: &[(Vec3, Vec3)]) -> Vec<Vec3> {
        let prep = self.prepare(rsms, params);
        receivers
            .par_iter()
            .enumerate()
            .map(|(i, (x, n))| self.receiver(&prep, params, i as u32, *x, *n, &mut 0))
            .collect()
    }
}

impl Gatherer for CpuGatherer<'_> {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn gather(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        let prep = self.prepare(rsms, params);
        let eps = texels.epsilon;
        let all: Vec<usize> = (0..texels.sample_count()).collect();
        let per_chunk: Vec<(Vec<Vec3>, u64)> = all
            .par_chunks(256)
            .map(|idx| {
                let mut evaluated = 0u64;
                let res: Vec<Vec3> = idx
                    .iter()
                    .map(|&s| {
                        let mut e = Vec3::ZERO;
                        for (k, (x, n, _)) in crate::direct::face_points(texels, s, eps).enumerate() {
                            e += self.receiver(&prep, params, 2 * s as u32 + k as u32, x, n, &mut evaluated);
                        }
                        e
                    })
                    .collect();
                progress(idx.len() as u64);
                (res, evaluated)
            })
            .collect();
        let samples = per_chunk.iter().map(|(_, n)| n).sum();
        let irradiance = per_chunk.into_iter().flat_map(|(v, _)| v).collect();
        Ok(GatherOutput { irradiance, samples })
    }
}
