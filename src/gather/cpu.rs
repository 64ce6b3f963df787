//! The CPU gatherer: every texel sample (both faces of double-sided ones) through the chosen
//! estimator, in parallel over fixed chunks of samples, so results do not depend on threads.

use glam::Vec3;
use rayon::prelude::*;

use super::{GatherOutput, GatherParams, Gatherer, reference, rsm, vpl};
use crate::bvh::World;
use crate::error::Result;
use crate::rsm::Rsm;
use crate::settings::{Hardware, Method};
use crate::texels::{Receiver, Texels};

pub struct CpuGatherer<'a> {
    pub world: World<'a>,
}

/// An estimator ready to evaluate receivers.
enum Prepared {
    Rsm(Vec<rsm::PreparedRsm>),
    Vpl(Vec<vpl::VplSet>),
    /// Every term of every emitter: the reference is the ground truth.
    Reference(crate::direct::budget::Budget),
}

impl CpuGatherer<'_> {
    fn prepare(&self, rsms: &[Rsm], params: &GatherParams) -> Prepared {
        match params.method {
            Method::Rsm | Method::RsmFull => {
                Prepared::Rsm(rsms.iter().map(|r| rsm::PreparedRsm::new(r, params)).collect())
            }
            Method::Vpl => Prepared::Vpl(rsms.iter().map(vpl::VplSet::new).collect()),
            Method::Reference => Prepared::Reference(crate::direct::budget::Budget::every_term(self.world.scene)),
            Method::Lightmap | Method::RsmRays => {
                unreachable!("the bounce pass traces `lightmap`'s and `rsm-rays`' first bounce; no gather runs them")
            }
        }
    }

    /// Indirect irradiance at one receiver; the reference's paths leave from `from` (the
    /// points of its footprint, or the receiver).
    fn receiver(
        &self,
        prep: &Prepared,
        params: &GatherParams,
        (r, from): (&Receiver, &[Vec3]),
        evaluated: &mut u64,
    ) -> Vec3 {
        let eps = self.world.scene.surface_epsilon();
        match prep {
            Prepared::Rsm(rsms) => rsms.iter().map(|p| rsm::irradiance_at(p, params, r, evaluated)).sum(),
            Prepared::Vpl(sets) => sets
                .iter()
                .map(|s| vpl::irradiance_at(s, self.world.bvh, params, r, eps, evaluated))
                .sum(),
            Prepared::Reference(budget) => {
                let mut lights = reference::Lights::new(budget, self.world.scene);
                reference::irradiance_at(self.world, params, &mut lights, (r, from), evaluated)
            }
        }
    }

    /// The RSM estimators over a block of samples, light by light (`rsm::add_irradiance`):
    /// each sample's (both faces, back face) as `Texels::sum_faces` adds them.
    fn rsm_block(
        rsms: &[rsm::PreparedRsm],
        params: &GatherParams,
        texels: &Texels,
        idx: &[usize],
        evaluated: &mut u64,
    ) -> Vec<(Vec3, Vec3)> {
        let (mut receivers, mut owner) = (Vec::with_capacity(idx.len()), Vec::with_capacity(idx.len()));
        for (k, &s) in idx.iter().enumerate() {
            for r in texels.receivers(s) {
                owner.push(k);
                receivers.push(r);
            }
        }
        let mut acc = vec![Vec3::ZERO; receivers.len()];
        for p in rsms {
            rsm::add_irradiance(p, params, &receivers, &mut acc, evaluated);
        }
        let mut out = vec![(Vec3::ZERO, Vec3::ZERO); idx.len()];
        for ((r, e), &k) in receivers.iter().zip(&acc).zip(&owner) {
            out[k].0 += *e;
            if r.back {
                out[k].1 = *e;
            }
        }
        out
    }

    /// Indirect irradiance at arbitrary points with normals (the i-th keyed i), e.g. for tests.
    pub fn at_points(&self, rsms: &[Rsm], params: &GatherParams, points: &[(Vec3, Vec3)]) -> Vec<Vec3> {
        self.points(&self.prepare(rsms, params), params, points)
    }

    /// `at_points` once per seed in `seeds`, the RSMs prepared once: the seed moves only the
    /// samples, not what is prepared.
    pub fn at_points_seeded(
        &self,
        rsms: &[Rsm],
        params: &GatherParams,
        seeds: &[u64],
        points: &[(Vec3, Vec3)],
    ) -> Vec<Vec<Vec3>> {
        let prep = self.prepare(rsms, params);
        seeds
            .iter()
            .map(|&seed| self.points(&prep, &GatherParams { seed, ..*params }, points))
            .collect()
    }

    fn points(&self, prep: &Prepared, params: &GatherParams, points: &[(Vec3, Vec3)]) -> Vec<Vec3> {
        points
            .par_iter()
            .enumerate()
            .map(|(i, (x, n))| {
                let r = Receiver {
                    position: *x,
                    normal: *n,
                    geometric_normal: *n,
                    key: i as u32,
                    back: false,
                };
                self.receiver(prep, params, (&r, &[r.position]), &mut 0)
            })
            .collect()
    }
}

impl Gatherer for CpuGatherer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    fn gather(
        &self,
        texels: &Texels,
        rsms: &[Rsm],
        params: &GatherParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<GatherOutput> {
        let prep = self.prepare(rsms, params);
        let all: Vec<usize> = (0..texels.sample_count()).collect();
        let per_chunk: Vec<(Vec<(Vec3, Vec3)>, u64)> = all
            .par_chunks(4096)
            .map(|idx| {
                let mut evaluated = 0u64;
                let res: Vec<(Vec3, Vec3)> = match &prep {
                    Prepared::Rsm(rsms) => Self::rsm_block(rsms, params, texels, idx, &mut evaluated),
                    _ => idx
                        .iter()
                        .map(|&s| {
                            texels.sum_faces(s, |r| {
                                let (from, m) = texels.footprint_positions(s, r);
                                self.receiver(&prep, params, (r, &from[..m]), &mut evaluated)
                            })
                        })
                        .collect(),
                };
                progress(idx.len() as u64);
                (res, evaluated)
            })
            .collect();
        let samples = per_chunk.iter().map(|(_, n)| n).sum();
        let (irradiance, back) = per_chunk.into_iter().flat_map(|(v, _)| v).unzip();
        Ok(GatherOutput {
            irradiance,
            samples,
            back,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::SceneBvh;
    use crate::rsm::cpu::CpuRsmRenderer;
    use crate::rsm::{RsmRenderer, faces_for_light};
    use crate::settings::{Bounces, SampleRadius};

    /// Preparing once for several seeds gives what one `at_points` per seed gives, bit for bit,
    /// for each estimator (and the seeds do give different estimates where they sample).
    #[test]
    fn seeded_points_are_one_gather_per_seed() {
        let scene = crate::testing::scenes::point_plane_scene();
        let bvh = SceneBvh::build(&scene);
        let faces = faces_for_light(&scene.lights[0], &scene.bounds, 32);
        let rsm = CpuRsmRenderer { bvh: &bvh }.render(&scene, 0, &faces).unwrap();
        let gatherer = CpuGatherer {
            world: World {
                scene: &scene,
                bvh: &bvh,
            },
        };
        let points: Vec<(Vec3, Vec3)> = (0..16)
            .map(|i| (Vec3::new(i as f32 * 0.3 - 2.0, 0.5, 0.2 * i as f32 - 1.0), Vec3::NEG_Y))
            .collect();
        let seeds = [7, 11];
        for method in [Method::Rsm, Method::RsmFull, Method::Vpl] {
            let params = GatherParams {
                method,
                samples: 16,
                radius: SampleRadius::COVER,
                seed: 0,
                bounces: Bounces::Fixed(1),
            };
            let seeded = gatherer.at_points_seeded(std::slice::from_ref(&rsm), &params, &seeds, &points);
            assert_eq!(seeded.len(), seeds.len());
            for (run, &seed) in seeded.iter().zip(&seeds) {
                let one = gatherer.at_points(std::slice::from_ref(&rsm), &GatherParams { seed, ..params }, &points);
                assert_eq!(run, &one, "{method:?}, seed {seed}");
                assert!(one.iter().all(|e| e.x > 0.0), "{method:?}: no light gathered");
            }
            assert_eq!(seeded[0] != seeded[1], method != Method::RsmFull, "{method:?}");
        }
    }
}
