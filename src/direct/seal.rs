//! Closed faces: the inside of a closed double-sided object (the chair scene's sphere) can
//! receive no light, yet the RSM estimators, which have no visibility, would gather light
//! through the object's own shell. `seal_closed_faces` clears such faces before any light pass.
//!
//! A sample's face finds an opening when light reaches it directly, or one of its 16 probe
//! rays reaches a directly lit point. A face is sealed chart by chart: where at least half
//! the samples of a chart find an opening on one side, that side of the whole chart
//! receives, else none of it. One sample's probes miss a narrow opening by chance (the
//! default scene's short box looks out of the room's open side and sees the lit floor in
//! only a few of them): sealed one by one, such samples came out as black specks on a face
//! lit by bounced light. And one probe slipping out through a crack where a closed box's
//! faces meet must not open the box's whole inside.

use std::collections::HashMap;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::budget::Bound;
use super::{area, irradiance_one_side};
use crate::bvh::World;
use crate::sampling::{Stream, cosine_direction, purpose};
use crate::texels::{BACK, FRONT, Receiver, Texels};

/// Probe rays per face.
const PROBES: u32 = 16;

/// The emitters that can light a receiver above the noise floor, and how far they reach.
struct Sources<'a> {
    world: World<'a>,
    bounds: Vec<Bound>,
    floor: f32,
}

impl Sources<'_> {
    /// True when some light reaches receiver `r` directly: a punctual light, or an emitter
    /// whose bound there (`budget::Bound`) is at least the floor. Light below it cannot open
    /// a face: it is under the noise every preset leaves.
    fn lit(&self, r: &Receiver) -> bool {
        let world = self.world;
        world
            .scene
            .lights
            .iter()
            .any(|l| irradiance_one_side(l, world.bvh, r) != Vec3::ZERO)
            || world.scene.emitters.iter().zip(&self.bounds).any(|(e, b)| {
                (self.floor <= 0.0 || b.irradiance(r.position, r.normal) >= self.floor) && area::reaches(world, e, r)
            })
    }
}

/// A footprint's stratum that a surface separates from its sample (the floor's strata under a
/// box resting on it: the segment between them crosses the box's side) lies where no light
/// the texel shows arrives, so it is replaced by the sample itself, as bakers drop a texel's
/// points that see back faces.
fn seal_footprints(world: World, texels: &mut Texels) {
    let position = &texels.position;
    texels.footprint.par_iter_mut().enumerate().for_each(|(s, points)| {
        let x = position[s];
        for p in points.iter_mut() {
            let d = *p - x;
            let len = d.length();
            if len > 0.0 && world.bvh.occluded(x, d / len, len) {
                *p = x;
            }
        }
    });
}

/// The noise floor the seal can know before any light is computed: that of the directional
/// lights' illuminance E⊥, the largest direct light they give (0 without one).
pub fn floor_before_light(scene: &crate::scene::Scene, target_error: f32) -> f32 {
    let sun = scene
        .lights
        .iter()
        .filter(|l| l.is_directional())
        .map(|l| l.intensity * l.color().max_element())
        .fold(0.0, f32::max);
    crate::quality::noise_floor(sun, target_error)
}

/// True when `r` is lit, or one of 16 cosine probe rays from it reaches a directly lit side.
fn open(sources: &Sources, r: &Receiver, eps: f32, seed: u64) -> bool {
    let world = sources.world;
    if sources.lit(r) {
        return true;
    }
    let stream = Stream::new(seed, purpose::FACE_PROBE, 0, r.key);
    (0..PROBES).any(|i| {
        let dir = cosine_direction(r.geometric_normal, Vec2::new(stream.get(i, 0), stream.get(i, 1)));
        let Some(hit) = world.bvh.closest(r.position, dir, f32::INFINITY) else {
            return false;
        };
        let inst = &world.scene.instances[hit.instance as usize];
        let (_, normal, geometric_normal) = inst.shape(hit.triangle as usize, hit.barycentrics);
        let double_sided = world.scene.materials[inst.triangle_material[hit.triangle as usize] as usize].double_sided;
        let facing = if geometric_normal.dot(dir) < 0.0 {
            1.0
        } else if double_sided {
            -1.0
        } else {
            return false;
        };
        let ngy = facing * geometric_normal;
        let seen = Receiver {
            position: r.position + hit.t * dir + eps * ngy,
            normal: facing * normal,
            geometric_normal: ngy,
            key: 0,
            back: facing < 0.0,
        };
        sources.lit(&seen)
    })
}

/// Clears the faces of double-sided charts where fewer than half the samples find an opening
/// (`open`), emitters counting where their bound reaches `floor` (0: everywhere). Each
/// chart's samples are probed in batches, in their order, until each side's vote is decided
/// (half of them open, or too few left to make half): the same faces as probing every sample,
/// for about half the rays.
pub fn seal_closed_faces(world: World, texels: &mut Texels, seed: u64, floor: f32) {
    seal_footprints(world, texels);
    let sources = Sources {
        world,
        bounds: world.scene.emitters.iter().map(|e| Bound::of(world.scene, e)).collect(),
        floor,
    };
    let eps = texels.epsilon;
    let chart_of = |s: usize| {
        let t = texels.sample_texel[s] as usize;
        (texels.instance[t], texels.chart[t])
    };
    // Per chart, its double-sided samples in order.
    let mut charts: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for s in (0..texels.sample_count()).filter(|&s| texels.double_sided[s]) {
        charts.entry(chart_of(s)).or_default().push(s);
    }
    let mut charts: Vec<((u32, u32), Vec<usize>)> = charts.into_iter().collect();
    charts.sort_unstable_by_key(|(k, _)| *k);
    let receiver = |s: usize, back: bool| {
        let front = Receiver {
            position: texels.position[s],
            normal: texels.normal[s],
            geometric_normal: texels.geometric_normal[s],
            key: 2 * (texels.sample_base + s as u32),
            back: false,
        };
        if back {
            Receiver {
                key: front.key + 1,
                ..front.flipped(2.0 * eps)
            }
        } else {
            front
        }
    };
    // Whether at least half of `samples` find an opening on one side.
    let vote = |samples: &[usize], back: bool| -> bool {
        const BATCH: usize = 256;
        let need = samples.len().div_ceil(2);
        let mut opened = 0;
        for (k, batch) in samples.chunks(BATCH).enumerate() {
            opened += batch
                .par_iter()
                .filter(|&&s| open(&sources, &receiver(s, back), eps, seed))
                .count();
            let left = samples.len() - (k * BATCH + batch.len());
            if opened >= need || opened + left < need {
                break;
            }
        }
        opened >= need
    };
    let faces: Vec<((u32, u32), u8)> = charts
        .par_iter()
        .map(|(chart, samples)| {
            let front = if vote(samples, false) { FRONT } else { 0 };
            let back = if vote(samples, true) { BACK } else { 0 };
            (*chart, front | back)
        })
        .collect();
    let faces: HashMap<(u32, u32), u8> = faces.into_iter().collect();
    for s in 0..texels.sample_count() {
        if texels.double_sided[s] {
            texels.faces[s] = faces[&chart_of(s)];
        }
    }
}
