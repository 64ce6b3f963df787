//! Direct light on the CPU: one shadow ray per receiving face, punctual light and footprint
//! stratum (`Texels::footprint_of`), in parallel over texel samples; and the emissive surfaces'
//! area samples (`area`), seen from the strata in turn.

use glam::Vec3;
use rayon::prelude::*;

use super::budget::Budget;
use super::{DirectLighter, area, irradiance};
use crate::bvh::World;
use crate::error::Result;
use crate::light::Light;
use crate::sampling::{Stream, purpose};
use crate::settings::Hardware;
use crate::source::{Numbering, SourceId};
use crate::texels::{Receiver, Texels};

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
    pub fn emitter_halves(&self, texels: &Texels, budget: &Floor, progress: &dyn Fn(u64)) -> Vec<Emitted<2>> {
        self.per_emitter(texels, budget, progress, |em, r, footprint, stream| {
            let (a, b) = area::irradiance_halves(self.world, em, r, footprint, stream);
            [a, b]
        })
    }

    /// Per emissive surface, the direct irradiance of every texel sample.
    pub fn emitters(&self, texels: &Texels, budget: &Floor, progress: &dyn Fn(u64)) -> Vec<Emitted<1>> {
        self.per_emitter(texels, budget, progress, |em, r, footprint, stream| {
            [area::irradiance_one_side(self.world, em, r, footprint, stream, None)]
        })
    }

    /// `estimate` of every emissive surface at every texel sample, summed over its receiving
    /// faces (each with the points of its footprint), each seeded by (seed, emitter, face) and
    /// picked by the budget (`budget`). The
    /// emitters run brightest first (flux bound L_max·A), each under the noise floor of the
    /// light computed before it: the punctual lights' and the brighter emitters'.
    fn per_emitter<const N: usize>(
        &self,
        texels: &Texels,
        floor: &Floor,
        progress: &dyn Fn(u64),
        estimate: impl Fn(&crate::scene::emitter::Emitter, &Receiver, &[Receiver], Stream) -> [Vec3; N] + Sync,
    ) -> Vec<Emitted<N>> {
        let scene = self.world.scene;
        let numbering = Numbering::of(scene);
        let budget = Budget::new(scene, 0.0, floor.seed);
        let mut order: Vec<usize> = (0..scene.emitters.len()).collect();
        let flux = |e: usize| budget.bound(e).radiance * scene.emitters[e].area;
        order.sort_by(|&a, &b| flux(b).total_cmp(&flux(a)).then(a.cmp(&b)));
        let mut largest = floor.punctual_max;
        let mut out: Vec<Option<Emitted<N>>> = (0..scene.emitters.len()).map(|_| None).collect();
        for e in order {
            let em = &scene.emitters[e];
            let key = numbering.key(SourceId::Emitter(e));
            let tau = match floor.target_error {
                Some(target) => crate::quality::noise_floor(largest, target),
                None => 0.0,
            };
            let budget = budget.with_floor(tau);
            let per: Vec<Face<N>> = (0..texels.sample_count())
                .into_par_iter()
                .with_min_len(64)
                .map(|s| {
                    texels.receivers(s).fold(Face::default(), |mut face, r| {
                        let pick = budget.pick(e, &r);
                        face.variance += pick.variance();
                        let Some(weight) = pick.weight() else {
                            return face;
                        };
                        let stream = Stream::new(floor.seed, purpose::AREA_DIRECT, key, r.key);
                        let (footprint, m) = texels.footprint_array(s, &r);
                        for (k, v) in estimate(em, &r, &footprint[..m], stream).into_iter().enumerate() {
                            face.sum[k] += v * weight;
                            if r.back {
                                face.back[k] = v * weight;
                            }
                        }
                        face.terms += 1;
                        face
                    })
                })
                .collect();
            progress(texels.sample_count() as u64);
            let mean = |v: &[Vec3; N]| v.iter().sum::<Vec3>() / N as f32;
            largest = per.iter().map(|f| mean(&f.sum).max_element()).fold(largest, f32::max);
            out[e] = Some(Emitted {
                terms: per.iter().map(|f| f.terms as u64).sum(),
                roulette_variance: per.iter().map(|f| f.variance).collect(),
                back: per.iter().map(|f| mean(&f.back)).collect(),
                values: per.into_iter().map(|f| f.sum).collect(),
                floor: tau,
            });
        }
        out.into_iter().map(|e| e.expect("every emitter ran")).collect()
    }
}

/// What the budget of the emitters' direct light is measured against.
#[derive(Clone, Copy, Debug)]
pub struct Floor {
    pub seed: u64,
    /// `Some(target error)` budgets each emitter under `quality::noise_floor`; `None`
    /// (`--light-budget off`) evaluates every term.
    pub target_error: Option<f32>,
    /// The largest direct irradiance of any punctual light at any texel sample, in lux.
    pub punctual_max: f32,
}

/// One emitter at one texel sample, as `per_emitter` sums its faces.
struct Face<const N: usize> {
    sum: [Vec3; N],
    back: [Vec3; N],
    variance: f32,
    terms: u32,
}

impl<const N: usize> Default for Face<N> {
    fn default() -> Self {
        Face {
            sum: [Vec3::ZERO; N],
            back: [Vec3::ZERO; N],
            variance: 0.0,
            terms: 0,
        }
    }
}

/// One emitter's direct light at every texel sample.
pub struct Emitted<const N: usize> {
    /// Per sample, its N estimates (weighted by the budget's picks), summed over faces.
    pub values: Vec<[Vec3; N]>,
    /// Per sample, the back face's part (the mean of the N estimates).
    pub back: Vec<Vec3>,
    /// Per sample, the variance the budget's roulette adds (`budget::Pick::variance`).
    pub roulette_variance: Vec<f32>,
    /// Receiving faces at which it was evaluated.
    pub terms: u64,
    /// The noise floor it was budgeted under, in lux (0: every term).
    pub floor: f32,
}
