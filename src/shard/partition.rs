//! The cut of a bake's texels into N shards: contiguous ranges in texel order (page by page,
//! row by row, so each shard is a band of page rows) of about equal estimated cost. The
//! estimate of a texel is what its direct light and gather cost grow with: its receiving faces
//! × (1 + the lights that can reach it: in range, inside a spot's cone, in front of the face;
//! every emitter). It is a function of the scene, the texels and N alone, so every shard and
//! the merge compute the same cut.

use std::ops::Range;

use glam::Vec3;
use rayon::prelude::*;

use super::ShardSpec;
use crate::light::LightKind;
use crate::scene::Scene;
use crate::texels::Texels;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Partition {
    /// Texels of each shard.
    pub ranges: Vec<Range<usize>>,
    /// Estimated cost of each shard.
    pub costs: Vec<f64>,
}

impl Partition {
    /// The cut of `texels` into `count` shards.
    pub fn of(scene: &Scene, texels: &Texels, count: u32) -> Partition {
        let cost = texel_costs(scene, texels);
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

/// The estimated cost of every texel.
pub fn texel_costs(scene: &Scene, texels: &Texels) -> Vec<f64> {
    let emitters = scene.emitters.len() as f64;
    (0..texels.texel_count())
        .into_par_iter()
        .map(|t| {
            let samples = texels.first_sample[t] as usize..texels.first_sample[t + 1] as usize;
            samples
                .map(|s| {
                    let faces = texels.faces[s].count_ones() as f64;
                    let reach = scene
                        .lights
                        .iter()
                        .filter(|l| reaches(l, texels.position[s], texels.normal[s], texels.double_sided[s]))
                        .count() as f64;
                    faces * (1.0 + reach + emitters)
                })
                .sum()
        })
        .collect()
}

/// Whether light `l` can light a face at `x` with normal `n`.
fn reaches(l: &crate::light::Light, x: Vec3, n: Vec3, double_sided: bool) -> bool {
    let to_light = match l.kind {
        LightKind::Directional => -l.direction,
        _ => (l.position - x).normalize_or_zero(),
    };
    let facing = double_sided || n.dot(to_light) > 0.0;
    let in_range = l.kind == LightKind::Directional || l.range.is_none_or(|r| (l.position - x).length() < r);
    let in_cone = !matches!(l.kind, LightKind::Spot { .. }) || l.cone_factor(-to_light) > 0.0;
    facing && in_range && in_cone
}
