//! `rsm-full` with a far field, where it costs less than the estimator it replaces and is as
//! good (under every preset and auto, when the gather runs on the CPU).
//!
//! Where the leak probe finds nothing between a source's reflectors and its receivers,
//! `rsm-full` is exact for the RSM it sums, and noiseless. With a far field, each face is also
//! drawn at 1/f of its size (f = 2, 4, …, each far pixel covering f × f of the face's) and at
//! every size in between, a chain of levels: a receiver sums the coarsest level's pixels, but
//! within `NEAR_BLOCK` pixels of where it projects into that level, where it sums the next
//! finer level's instead, and so on down to the face's own pixels. So contacts and near
//! surfaces keep the planned resolution, every level's pixels are at least `NEAR_BLOCK` of
//! their own widths from the receiver, and the rest costs about f² times fewer terms (plus a
//! ring per level), for a bias the pilot
//! measures: the relative RMS difference, at the pilot receivers, from `rsm-full` over the
//! planned faces alone. The far field replaces the planned estimator when that bias is at most
//! the noise the estimator would leave at its N samples (its pilot error σ₆₄·√(64/N)) and at
//! most (√3/2)·E, the share of `--target-error` the noisy estimators leave to bias, and when it
//! is predicted cheaper. The error the user sees is then no larger, and has no noise for the
//! denoiser to remove.

use glam::Vec3;

use super::{Candidate, Choice as SceneChoice, CostModel, LightPlan, PILOT_SAMPLES, ScenePlan, pilot_receivers};
use crate::bvh::World;
use crate::error::Result;
use crate::gather::GatherParams;
use crate::gather::cpu::CpuGatherer;
use crate::gather::rsm::NEAR_BLOCK;
use crate::rsm::plan::{RsmPlan, owned_by, owned_range};
use crate::rsm::{Rsm, RsmImage};
use crate::settings::Method;
use crate::settings::{BakeSettings, Hardware};
use crate::source::{Numbering, SourceId};
use crate::texels::Texels;

/// Face sizes of the ladder under `size`: halving down to 16 pixels a side.
pub fn ladder(size: u32) -> Vec<u32> {
    std::iter::successors(Some(size / 2), |s| Some(s / 2))
        .take_while(|&s| s >= MIN_SIZE)
        .collect()
}

const MIN_SIZE: u32 = 16;

/// What a source gathers with now, for `choose` to beat.
pub struct Current {
    /// Relative error per texel of its estimate: its noise (0 for `rsm-full`).
    pub noise: f32,
    /// Core-seconds its gather is predicted to take.
    pub cost_s: f64,
}

/// The coarse `rsm-full` chosen for a source.
#[derive(Clone, Debug)]
pub struct Choice {
    pub size: u32,
    pub rsms: Vec<Rsm>,
    pub lit: u64,
    /// Measured relative RMS difference from `rsm-full` over the planned RSMs.
    pub bias: f32,
    pub cost_s: f64,
    pub reason: String,
}

/// Relative RMS difference of `b` from `a` (luminance by the largest channel).
fn relative_difference(a: &[Vec3], b: &[Vec3]) -> f32 {
    let (mut diff2, mut ref2) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (x.max_element() as f64, y.max_element() as f64);
        diff2 += (x - y).powi(2);
        ref2 += x * x;
    }
    if ref2 > 0.0 { (diff2 / ref2).sqrt() as f32 } else { 0.0 }
}

/// Terms `rsm-full` with far fields evaluates per receiver point, and the gather's predicted
/// cost: every pixel of the coarsest level in the lanes, and, at four lane terms each, each
/// finer level's pixels in the ring between its own block and the next coarser level's,
/// (2·NEAR_BLOCK + 1)² of that level's pixels, and the face's own pixels in the finest block.
/// A ring pixel costs four terms, about a polar sample, because a ring's short rows and each
/// level's setup cost what the terms do (docs/performance-notes.md). About half the faces face
/// any receiver, as the planner assumes.
pub fn full_cost(rsms: &[Rsm], texels: &Texels, cost: &CostModel) -> (u64, f64) {
    let chains = rsms.iter().flat_map(|r| &r.faces).map(|f| {
        let mut levels = vec![f];
        while let Some(c) = &levels[levels.len() - 1].far {
            levels.push(c);
        }
        levels
    });
    chains_cost(chains, texels, cost)
}

/// `full_cost` of `planned` with the far fields `with_far_field(planned, chain)` would give
/// them, read from where they lie (no face copied); `None` where they do not pair up.
fn chain_cost(planned: &[Rsm], chain: &[(u32, Vec<Rsm>)], texels: &Texels, cost: &CostModel) -> Option<(u64, f64)> {
    if !pairs_up(planned, chain) {
        return None;
    }
    let chains = planned.iter().enumerate().flat_map(|(r, p)| {
        (0..p.faces.len()).map(move |i| {
            let mut levels = vec![&p.faces[i]];
            levels.extend(chain.iter().map(|(_, c)| &c[r].faces[i]));
            levels
        })
    });
    Some(chains_cost(chains, texels, cost))
}

/// `full_cost` over each face's levels, finest (the face itself) first.
fn chains_cost<'a>(chains: impl Iterator<Item = Vec<&'a RsmImage>>, texels: &Texels, cost: &CostModel) -> (u64, f64) {
    let (mut far, mut block) = (0u64, 0.0f64);
    let side = (2 * NEAR_BLOCK + 1) as f64;
    for levels in chains {
        let mut inner = 0.0;
        for pair in levels.windows(2) {
            let (level, c) = (pair[0], pair[1]);
            let factor = (level.face.size / c.face.size.max(1)) as f64;
            let fill = level.lit_pixels() as f64 / level.pixels.len().max(1) as f64;
            let region = (side * factor).powi(2).min(level.pixels.len() as f64);
            block += (region - inner).max(0.0) * fill;
            inner = side * side;
        }
        if levels.len() > 1 {
            far += levels[levels.len() - 1].lit_pixels();
        }
    }
    (far, cost.full_s(texels, far as f64 + 4.0 * block))
}

/// The cheapest rung of `coarser` (each a face size and the source's RSMs at it) whose bias
/// against `planned` is within budget and which costs less than `current`; `None` where none
/// does. The rungs' biases are measured cheapest first, so only the rungs up to the choice are
/// prepared and gathered; of two rungs of equal cost the finer one is measured first.
pub fn choose(
    world: World,
    texels: &Texels,
    planned: &[Rsm],
    coarser: Vec<(u32, Vec<Rsm>)>,
    current: &Current,
    target_error: f32,
    cost: &CostModel,
) -> Option<Choice> {
    let allowed = current.noise.min(0.5 * 3f32.sqrt() * target_error);
    if allowed <= 0.0 {
        return None;
    }
    // Each rung's chain is built again where it is measured: one at a time in memory.
    let chain = |rung: usize| with_far_field(planned, &coarser[..=rung]);
    let mut rungs: Vec<(usize, u64, f64)> = (0..coarser.len())
        .filter_map(|rung| {
            let (lit, cost_s) = chain_cost(planned, &coarser[..=rung], texels, cost)?;
            (cost_s < current.cost_s && lit > 0).then_some((rung, lit, cost_s))
        })
        .collect();
    if rungs.is_empty() {
        return None;
    }
    // A stable sort: equal costs keep the ladder's order, finest first.
    rungs.sort_by(|a, b| a.2.total_cmp(&b.2));
    let receivers = pilot_receivers(texels);
    let gatherer = CpuGatherer { world };
    let params = GatherParams::rsm_full();
    let reference = gatherer.at_points(planned, &params, &receivers);
    rungs.into_iter().find_map(|(rung, lit, cost_s)| {
        let (size, rsms) = (coarser[rung].0, chain(rung)?);
        let bias = relative_difference(&reference, &gatherer.at_points(&rsms, &params, &receivers));
        (bias <= allowed).then(|| {
            let reason = format!(
                "`rsm-full` with far fields halving down to {size}² faces ({lit} lit pixels at the coarsest, each finer level's own within {NEAR_BLOCK} of its pixels of each receiver): measured {:.1}% from `rsm-full` over the planned faces, within {:.1}% (the noise the estimator it replaces would leave, at most (√3/2)·target error), for {cost_s:.2} instead of {:.2} predicted core-s",
                100.0 * bias,
                100.0 * allowed,
                current.cost_s
            );
            Choice {
                size,
                rsms,
                lit,
                bias,
                cost_s,
                reason,
            }
        })
    })
}

/// `planned` with each face's chain of far fields from `chain` (the same lights' faces at each
/// smaller size, largest first): each level's far field is the next; `None` where they do
/// not pair up.
fn with_far_field(planned: &[Rsm], chain: &[(u32, Vec<Rsm>)]) -> Option<Vec<Rsm>> {
    if !pairs_up(planned, chain) {
        return None;
    }
    let built = planned.iter().enumerate().map(|(r, p)| {
        let mut p = p.clone();
        for (i, face) in p.faces.iter_mut().enumerate() {
            let mut far = None;
            for (_, coarse) in chain.iter().rev() {
                let mut level = coarse[r].faces[i].clone();
                level.on_device = None;
                level.far = far.map(Box::new);
                far = Some(level);
            }
            face.far = far.map(Box::new);
        }
        p
    });
    Some(built.collect())
}

/// True when every rung of `chain` holds the planned RSMs' lights in their order, each with
/// as many faces: the rule by which `with_far_field` builds a chain and `chain_cost` prices it.
fn pairs_up(planned: &[Rsm], chain: &[(u32, Vec<Rsm>)]) -> bool {
    chain.iter().all(|(_, c)| {
        c.len() == planned.len()
            && c.iter()
                .zip(planned)
                .all(|(c, p)| c.light == p.light && c.faces.len() == p.faces.len())
    })
}

/// The relative noise of a `samples`-sample estimate whose `PILOT_SAMPLES`-sample pilot had
/// relative error `pilot`.
pub fn noise_at(pilot: f32, samples: u32) -> f32 {
    pilot * (PILOT_SAMPLES as f32 / samples.max(1) as f32).sqrt()
}

/// The relative noise of `method` (with `samples` samples) over `own`, from two independent
/// pilots at the pilot receivers, as auto measures it.
pub fn noise(world: World, texels: &Texels, own: &[Rsm], method: Method, samples: u32, seed: u64) -> f32 {
    let gatherer = CpuGatherer { world };
    let pilot = super::pilot_relative_error(&gatherer, own, method, PILOT_SAMPLES, &pilot_receivers(texels), seed);
    noise_at(pilot, samples)
}

/// The sources whose estimator `rsm-full` with far fields replaces, at no more error and less
/// cost (their RSMs in `rsms` given the far fields).
pub struct FarFields<'a> {
    pub world: World<'a>,
    pub texels: &'a Texels,
    pub settings: &'a BakeSettings,
    pub rsm_plan: &'a RsmPlan,
    /// Auto's scene plan; `None` under a fixed preset.
    pub scene_plan: Option<&'a ScenePlan>,
    /// Under a fixed preset, the sources the leak probe found nothing in the way of.
    pub clear: &'a [SourceId],
    /// The gather runs on the GPU, whose `rsm-full` sums every pixel, far fields or not.
    pub on_gpu: bool,
}

impl FarFields<'_> {
    /// Replaces in `rsms` the RSMs of every source whose estimator `rsm-full` with far fields
    /// replaces, recording why in its plan (auto) or in `methods` and `warnings` (presets).
    /// `draw` renders the RSMs a plan asks for.
    pub fn apply(
        &self,
        draw: &mut dyn FnMut(&RsmPlan) -> Result<Vec<Rsm>>,
        rsms: &mut Vec<Rsm>,
        plans: &mut [LightPlan],
        methods: &mut Vec<(SourceId, Method)>,
        warnings: &mut Vec<String>,
    ) -> Result<()> {
        let (world, texels, settings) = (self.world, self.texels, self.settings);
        let (scene_plan, clear) = (self.scene_plan, self.clear);
        if settings.method == Method::Reference {
            return Ok(());
        }
        if self.on_gpu {
            return Ok(());
        }
        let cost = CostModel::for_backend(Hardware::Cpu);
        // (source, planned size, what it gathers with now)
        let mut candidates: Vec<(SourceId, u32, Current)> = Vec::new();
        match scene_plan {
            Some(p) if p.chosen != SceneChoice::PerLight => return Ok(()),
            Some(_) => {
                for plan in plans.iter().filter(|p| !p.skipped && p.method == Method::Rsm) {
                    let noise = noise_at(plan.pilot_relative_error.unwrap_or(0.0), plan.samples);
                    let current = Current {
                        noise,
                        cost_s: plan.predicted_cost_s,
                    };
                    candidates.push((plan.source, plan.rsm_size, current));
                }
            }
            None => {
                for &source in clear {
                    let method = methods
                        .iter()
                        .find(|(s, _)| *s == source)
                        .map_or(settings.method, |m| m.1);
                    if method != Method::Rsm {
                        continue;
                    }
                    let mine = owned_by(rsms, source);
                    let noise = noise(world, texels, mine, method, settings.samples, settings.seed);
                    let current = Current {
                        noise,
                        cost_s: cost.polar_s(texels, mine.iter().map(Rsm::weighted_faces).sum(), settings.samples),
                    };
                    candidates.push((source, settings.rsm_size, current));
                }
            }
        }
        if candidates.is_empty() {
            return Ok(());
        }
        // Every rung k of every candidate's ladder, drawn in one pass per rung.
        let numbering = Numbering::of(world.scene);
        let ladders: Vec<Vec<u32>> = candidates.iter().map(|c| ladder(c.1)).collect();
        let rungs = ladders.iter().map(Vec::len).max().unwrap_or(0);
        let mut drawn: Vec<Vec<(u32, Vec<Rsm>)>> = vec![Vec::new(); candidates.len()];
        for k in 0..rungs {
            let mut plan = RsmPlan {
                sizes: vec![None; numbering.direct_count()],
                fits: self.rsm_plan.fits.clone(),
            };
            for ((source, _, _), ladder) in candidates.iter().zip(&ladders) {
                if let (Some(i), Some(&s)) = (numbering.direct_index(*source), ladder.get(k)) {
                    plan.sizes[i] = Some(s);
                }
            }
            let coarse = draw(&plan)?;
            for (((source, _, _), ladder), d) in candidates.iter().zip(&ladders).zip(&mut drawn) {
                if let Some(&s) = ladder.get(k) {
                    d.push((s, owned_by(&coarse, *source).to_vec()));
                }
            }
        }
        for ((source, _, current), coarser) in candidates.iter().zip(drawn) {
            let planned = owned_by(rsms, *source);
            let Some(mut choice) = choose(world, texels, planned, coarser, current, settings.target_error, &cost)
            else {
                continue;
            };
            // The coarse RSMs take the planned ones' place.
            rsms.splice(owned_range(rsms, *source), std::mem::take(&mut choice.rsms));
            if let Some(plan) = plans.iter_mut().find(|p| p.source == *source) {
                plan.candidates.push(Candidate {
                    method: Method::RsmFull,
                    samples: choice.lit as u32,
                    pilot_relative_error: Some(choice.bias),
                    predicted_cost_s: choice.cost_s,
                    admissible: true,
                });
                plan.method = Method::RsmFull;
                plan.samples = choice.lit as u32;
                plan.pilot_relative_error = None;
                plan.predicted_cost_s = choice.cost_s;
                plan.reasons.push(choice.reason.clone());
            } else {
                methods.retain(|(s, _)| s != source);
                methods.push((*source, Method::RsmFull));
                warnings.push(format!("{}: {}", source.name(world.scene), choice.reason));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::SourceId;

    /// A light's RSM of `faces` faces at `size`², pixel k lit where `lit(face, k)` holds.
    fn rsm(light: usize, faces: usize, size: u32, lit: impl Fn(usize, usize) -> bool) -> Rsm {
        use crate::rsm::{Projection, RsmFace, RsmImage, RsmPixel};
        let face = RsmFace {
            origin: Vec3::Y,
            forward: Vec3::NEG_Y,
            right: Vec3::X,
            up: Vec3::NEG_Z,
            projection: Projection::Orthographic { half_extent: 1.0 },
            size,
        };
        let image = |f: usize| {
            let pixels = (0..(size * size) as usize)
                .map(|k| RsmPixel {
                    flux: Vec3::splat(if lit(f, k) { 1.0 } else { 0.0 }),
                    ..Default::default()
                })
                .collect();
            RsmImage::new(face, pixels)
        };
        Rsm {
            light: SourceId::Punctual(light),
            owner: SourceId::Punctual(light),
            key: light as u32,
            faces: (0..faces).map(image).collect(),
            share: 1.0,
        }
    }

    /// A rung is priced from the faces where they lie as from the chain `with_far_field` builds
    /// (the copies the planner no longer makes): the same terms and seconds at every rung, and
    /// no price where the rungs' lights do not pair with the planned ones.
    #[test]
    fn a_rung_costs_what_its_built_chain_costs() {
        let lit = |seed: usize| move |f: usize, k: usize| (k * 7 + f * 3 + seed) % 5 < 2;
        let planned = vec![rsm(0, 1, 64, lit(0)), rsm(1, 2, 64, lit(1))];
        let coarser: Vec<(u32, Vec<Rsm>)> = [32, 16, 8]
            .into_iter()
            .map(|size| (size, vec![rsm(0, 1, size, lit(2)), rsm(1, 2, size, lit(size as usize))]))
            .collect();
        let texels = Texels {
            position: vec![Vec3::ZERO; 1000],
            ..Default::default()
        };
        let cost = CostModel::for_backend(crate::settings::Hardware::Cpu);
        for rung in 0..coarser.len() {
            let built = with_far_field(&planned, &coarser[..=rung]).unwrap();
            let priced = chain_cost(&planned, &coarser[..=rung], &texels, &cost).unwrap();
            assert_eq!(priced, full_cost(&built, &texels, &cost), "rung {rung}");
            assert!(priced.0 > 0 && priced.1 > 0.0);
        }
        let mut other = coarser.clone();
        other[1].1[1].light = SourceId::Punctual(5);
        assert!(with_far_field(&planned, &other).is_none());
        assert_eq!(chain_cost(&planned, &other, &texels, &cost), None);
    }

    #[test]
    fn the_ladder_halves_down_to_sixteen_pixels() {
        assert_eq!(ladder(496), vec![248, 124, 62, 31]);
        assert_eq!(ladder(256), vec![128, 64, 32, 16]);
        assert!(ladder(31).is_empty());
    }

    #[test]
    fn the_difference_is_relative_to_the_first() {
        let a = [Vec3::splat(2.0), Vec3::splat(2.0)];
        let b = [Vec3::splat(2.2), Vec3::splat(1.8)];
        assert!((relative_difference(&a, &b) - 0.1).abs() < 1e-6);
        assert_eq!(relative_difference(&[Vec3::ZERO], &[Vec3::ONE]), 0.0);
    }
}
