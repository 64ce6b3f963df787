//! The cut of a bake's texels into N shards: contiguous ranges in texel order (page by page,
//! row by row, so each shard is a band of page rows) of about equal estimated cost. A texel's
//! estimate counts, per receiving face, the evaluations its direct light and first bounce will
//! make: a shadow ray per light that can reach it (in range, inside a spot's cone, in front of
//! the face), one per emitter, and for every RSM face whose lit pixels are not all behind the
//! face the gather samples that RSM gets (its share of `--samples`, or auto's plan), as the
//! gather skips the rest; the path tracer's paths where there are no RSMs, and for emitters'
//! own texels the reference's paths that replace their gather. It is a function of
//! the scene, the settings, the shared passes and N, so every shard and the merge compute the
//! same cut.

use std::ops::Range;

use glam::Vec3;
use rayon::prelude::*;

use super::{ShardSpec, Shared};
use crate::light::LightKind;
use crate::scene::Scene;
use crate::settings::BakeSettings;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Partition {
    /// Texels of each shard.
    pub ranges: Vec<Range<usize>>,
    /// Estimated cost of each shard.
    pub costs: Vec<f64>,
}

impl Partition {
    /// The cut of `shared`'s texels into `count` shards.
    pub fn of(scene: &Scene, shared: &Shared, settings: &BakeSettings, count: u32) -> Partition {
        let cost = texel_costs(scene, shared, settings);
        let total: f64 = cost.iter().sum();
        let mut ranges = Vec::with_capacity(count as usize);
        let mut costs = Vec::with_capacity(count as usize);
        let (mut start, mut done) = (0usize, 0.0f64);
        for i in 1..=count as usize {
            // Shard i − 1 ends where the running cost first reaches i/N of the total.
            let goal = total * i as f64 / count as f64;
            let mut end = start;
            let mut sum = 0.0;
            while end < cost.len() && (i == count as usize || done + sum + cost[end] * 0.5 < goal) {
                sum += cost[end];
                end += 1;
            }
            ranges.push(start..end);
            costs.push(sum);
            done += sum;
            start = end;
        }
        Partition { ranges, costs }
    }

    /// Shard `spec`'s share of the estimated cost, and the smallest and largest share.
    pub fn shares(&self, spec: ShardSpec) -> (f64, f64, f64) {
        let total: f64 = self.costs.iter().sum::<f64>().max(f64::MIN_POSITIVE);
        let share = |c: f64| c / total;
        let min = self.costs.iter().copied().map(share).fold(f64::INFINITY, f64::min);
        let max = self.costs.iter().copied().map(share).fold(0.0, f64::max);
        (share(self.costs[spec.index as usize]), min, max)
    }

    /// The line a shard prints before it starts.
    pub fn describe(&self, spec: ShardSpec) -> String {
        let r = &self.ranges[spec.index as usize];
        let texels = self.ranges.last().map_or(0, |r| r.end);
        let (share, min, max) = self.shares(spec);
        format!(
            "shard {spec}: texels {}..{} of {texels}, {:.1}% of the estimated cost (the {} shards: {:.1}–{:.1}%)",
            r.start,
            r.end,
            100.0 * share,
            spec.count,
            100.0 * min,
            100.0 * max
        )
    }
}

/// The bounds of one RSM face's lit pixels, and the gather samples the face gets.
struct LitFace {
    lo: Vec3,
    hi: Vec3,
    samples: f64,
}

impl LitFace {
    /// As the gather's test: no lit pixel lies in front of the face (x, n).
    fn behind(&self, x: Vec3, n: Vec3) -> bool {
        let c = Vec3::select(n.cmpgt(Vec3::ZERO), self.hi, self.lo);
        n.dot(c - x) <= 0.0
    }
}

/// The estimated cost of every texel of `shared`.
pub fn texel_costs(scene: &Scene, shared: &Shared, settings: &BakeSettings) -> Vec<f64> {
    let texels = &shared.texels;
    let samples_of = |owner| {
        shared
            .plans
            .iter()
            .find(|p| p.source == owner)
            .map_or(settings.samples, |p| p.samples)
    };
    let faces: Vec<LitFace> = shared
        .rsms
        .iter()
        .flat_map(|r| {
            let samples = (samples_of(r.owner) as f64 * r.share as f64).max(1.0);
            r.faces.iter().filter_map(move |f| {
                let lit = f.pixels.iter().filter(|p| p.flux.max_element() > 0.0);
                let (lo, hi) = lit.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.position), hi.max(p.position))
                });
                (lo.x <= hi.x).then_some(LitFace { lo, hi, samples })
            })
        })
        .collect();
    // Without RSMs (the reference), every face traces its paths; with them, emitters' own
    // texels trace the reference's (`gather::emitter`).
    let path_traced = shared.rsms.is_empty();
    let paths = if path_traced { settings.samples as f64 } else { 0.0 };
    let emitters = scene.emitters.len() as f64;
    let emitter_paths: std::collections::HashMap<u32, u32> =
        shared.emitter_paths.iter().map(|p| (p.sample, p.paths)).collect();
    (0..texels.texel_count())
        .into_par_iter()
        .map(|t| {
            let samples = texels.first_sample[t] as usize..texels.first_sample[t + 1] as usize;
            samples
                .map(|s| {
                    // The gather runs on them too, before the reference replaces it.
                    let planned = emitter_paths.get(&(texels.sample_base + s as u32));
                    let mut cost = match planned {
                        Some(&paths) if !path_traced => texels.faces[s].count_ones() as f64 * paths as f64,
                        _ => 0.0,
                    };
                    for r in texels.receivers(s) {
                        let (x, n) = (r.position, r.normal);
                        let lights = scene.lights.iter().filter(|l| reaches(l, x, n)).count() as f64;
                        let gather: f64 = faces.iter().filter(|f| !f.behind(x, n)).map(|f| f.samples).sum();
                        cost += lights + emitters + gather + paths;
                    }
                    cost
                })
                .sum()
        })
        .collect()
}

/// Whether light `l` can light a face at `x` with normal `n`.
fn reaches(l: &crate::light::Light, x: Vec3, n: Vec3) -> bool {
    let to_light = match l.kind {
        LightKind::Directional => -l.direction,
        _ => (l.position - x).normalize_or_zero(),
    };
    let facing = n.dot(to_light) > 0.0;
    let in_range = l.kind == LightKind::Directional || l.range.is_none_or(|r| (l.position - x).length() < r);
    let in_cone = !matches!(l.kind, LightKind::Spot { .. }) || l.cone_factor(-to_light) > 0.0;
    facing && in_range && in_cone
}
