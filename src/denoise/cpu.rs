//! The à-trous filter on the CPU: texels in parallel, V(p, q) from BVH shadow rays between
//! the two texels' lifted positions.

use glam::Vec3;
use rayon::prelude::*;

use super::{Denoiser, EPSILON_L, Guide, H, LEVELS, Noisy, SIGMA_L, SIGMA_N, predicted_change};
use crate::bvh::World;
use crate::error::Result;
use crate::lanes::{self, Lanes, WithLanes};
use crate::settings::Hardware;
use crate::stats::luminance;

pub struct CpuDenoiser<'a> {
    pub world: World<'a>,
}

/// How far from the segment p → q, as a share of its length, the texel halfway may lie for the
/// two half-step walls to stand for the segment's (a surface would have to cross the sliver
/// between the three points to be missed).
const COLLINEAR: f32 = 1e-4;

/// True when texels p and q lie on one chart, facing the same way: a pair whose wall is traced.
fn same_side(guide: &Guide, p: usize, q: usize) -> bool {
    let (a, b) = (&guide.neighbour[p], &guide.neighbour[q]);
    a.chart == b.chart && a.instance == b.instance && a.normal.dot(b.normal) > 0.0
}

/// Texel p's column and row on its page.
fn page_xy(guide: &Guide, p: usize) -> (i64, i64) {
    let t = guide.texels;
    ((t.pixel[p] % t.width) as i64, (t.pixel[p] / t.width) as i64)
}

/// p's pairs whose walls `walls` holds: per forward offset k = 5..8 of the 3 × 3 neighbours
/// ((1, 0), (−1, 1), (0, 1), (1, 1)), its slot k − 5, the offset and the texel q at it times
/// `step`, where q pairs with p (`same_side`).
fn pairs<'g>(guide: &'g Guide, p: usize, step: i64) -> impl Iterator<Item = (usize, (i64, i64), usize)> + 'g {
    let (px, py) = page_xy(guide, p);
    (5..9i64).enumerate().filter_map(move |(slot, k)| {
        let (dx, dy) = (k % 3 - 1, k / 3 - 1);
        let q = guide.texel(guide.texels.page[p], px + dx * step, py + dy * step)?;
        same_side(guide, p, q).then_some((slot, (dx, dy), q))
    })
}

/// The texel m halfway from p to q (q at `offset` times `step` from p, `step` even) where it
/// lies on the segment between them within `COLLINEAR` of its length and pairs with both, so
/// that the walls p → m and m → q stand for the wall p → q.
fn midpoint(guide: &Guide, p: usize, q: usize, (dx, dy): (i64, i64), step: i64) -> Option<usize> {
    let t = guide.texels;
    // q lies on the page, so the pixel halfway does too: its index needs no division.
    let half = (dy * t.width as i64 + dx) * (step / 2);
    let m = guide
        .lookup
        .texel_of_pixel(t.page[p], (t.pixel[p] as i64 + half) as u32)?;
    if !(same_side(guide, p, m) && same_side(guide, m, q)) {
        return None;
    }
    let (a, b) = (guide.neighbour[p].position, guide.neighbour[q].position);
    let off = (guide.neighbour[m].position - 0.5 * (a + b)).length();
    (off <= COLLINEAR * (b - a).length()).then_some(m)
}

/// c^σ_n for σ_n = 32 by five squarings (a libm `powf` per neighbour cost a third of a level).
#[inline(always)]
fn pow_sigma_n<L: Lanes>(c: L) -> L {
    const _: () = assert!(SIGMA_N == 32.0);
    let c2 = c * c;
    let c4 = c2 * c2;
    let c8 = c4 * c4;
    let c16 = c8 * c8;
    c16 * c16
}

/// One texel's blend at one level: its neighbours and their weights, in the order they are
/// summed, the weights' sum and the variance the blend leaves.
#[derive(Clone, Copy, Default)]
struct Blend {
    count: usize,
    texel: [u32; 9],
    weight: [f32; 9],
    w_sum: f32,
    variance: f32,
}

impl CpuDenoiser<'_> {
    /// Per texel p, whether a surface lies between p and its chart neighbour at offset
    /// (1, 0), (−1, 1), (0, 1) and (1, 1) times `step` (`blocked`; false where there is none,
    /// or it faces away). The other four offsets are these seen from the neighbour, so each
    /// pair is traced once, and once for both passes at step 1. With `half`, the walls at
    /// step/2: where the texel m halfway lies on the segment from p to q (within
    /// `COLLINEAR` of its length, as on a flat chart), the segment is the two halves
    /// p → m → q, blocked where either is, and needs no ray.
    fn walls(&self, guide: &Guide, step: i64, half: Option<&[[bool; 4]]>) -> Vec<[bool; 4]> {
        (0..guide.texels.texel_count())
            .into_par_iter()
            .with_min_len(64)
            .map(|p| {
                let mut out = [false; 4];
                for (slot, offset, q) in pairs(guide, p, step) {
                    let halves = half.and_then(|h| {
                        let m = midpoint(guide, p, q, offset, step)?;
                        Some(h[p][slot] || h[m][slot])
                    });
                    out[slot] = halves.unwrap_or_else(|| self.blocked(guide, p, q));
                }
                out
            })
            .collect()
    }

    /// True when a surface lies between texels p and q.
    fn blocked(&self, guide: &Guide, p: usize, q: usize) -> bool {
        let (a, b) = (guide.neighbour[p].position, guide.neighbour[q].position);
        let d = b - a;
        let len = d.length();
        if len <= 0.0 {
            return false;
        }
        let eps = guide.texels.epsilon;
        self.world.bvh.occluded(a, d / len, len - eps)
    }
}

/// What one level reads: the guide, the level's input (its layers, their variance and their
/// sum's luminance per texel), the step, the walls at that step, and whether it is the
/// prefilter.
struct Level<'a> {
    guide: &'a Guide<'a>,
    layers: &'a [Vec<Vec3>],
    variance: &'a [f32],
    luminance: &'a [f32],
    step: i64,
    prefilter: bool,
    walls: &'a [[bool; 4]],
}

/// A level's output: the filtered layers, their variance and their sum's luminance, which
/// the next level reads; two of them take turns, so the levels allocate nothing after the
/// first two.
#[derive(Default)]
struct Filtered {
    layers: Vec<Vec<Vec3>>,
    variance: Vec<f32>,
    luminance: Vec<f32>,
}

/// Texels a task filters at a time.
const BLOCK: usize = 256;

/// A task's block of a level's output: its first texel, and its runs of the variance, the
/// luminance and each layer.
type OutputBlock<'a> = (usize, &'a mut [f32], &'a mut [f32], Vec<&'a mut [Vec3]>);

impl Level<'_> {
    /// The prefilter's variance: p's neighbours' averaged, the values left alone.
    fn prefiltered_variance(&self) -> Vec<f32> {
        let mut out = vec![0.0; self.variance.len()];
        out.par_chunks_mut(BLOCK).enumerate().for_each(|(b, run)| {
            lanes::dispatch(Prefilter {
                level: self,
                start: b * BLOCK,
                run,
            })
        });
        out
    }

    /// Writes the level's output into `out` (its buffers reused): each layer blended with a
    /// texel's weights as soon as they are known, while its neighbours are in cache, and the
    /// luminance of the layers' sum beside them.
    fn filter_into(&self, out: &mut Filtered) {
        let n = self.variance.len();
        out.layers.resize_with(self.layers.len(), Vec::new);
        for v in &mut out.layers {
            v.resize(n, Vec3::ZERO);
        }
        out.variance.resize(n, 0.0);
        out.luminance.resize(n, 0.0);
        // Each block of texels with its runs of the variance, the luminance and every layer.
        let layer_runs = crate::blocks::blocks_of(&mut out.layers, n, BLOCK);
        let blocks: Vec<OutputBlock> = out
            .variance
            .chunks_mut(BLOCK)
            .zip(out.luminance.chunks_mut(BLOCK))
            .zip(layer_runs)
            .enumerate()
            .map(|(b, ((var, lum), runs))| (b * BLOCK, var, lum, runs))
            .collect();
        blocks
            .into_par_iter()
            .for_each(|block| lanes::dispatch(Filter { level: self, block }));
    }

    /// Texel p's blend. Its eight neighbours' weights are computed in the lanes, a neighbour
    /// a lane, each with the same operations in the same order as one at a time (so the same
    /// bits on every lane kind); their exponentials and the sums stay in neighbour order.
    #[inline(always)]
    fn blend<L: Lanes>(&self, p: usize) -> Blend {
        let (guide, lum_in, variance) = (self.guide, self.luminance, self.variance);
        let (step, prefilter, walls) = (self.step, self.prefilter, self.walls);
        let t = guide.texels;
        let (px, py) = page_xy(guide, p);
        let me = &guide.neighbour[p];
        let (page, chart, instance) = (t.page[p], me.chart, me.instance);
        let (lp, var_p) = (lum_in[p], variance[p]);
        let (np, xp, size) = (me.normal, me.position, guide.size[p].max(1e-12));

        // Per lane l (neighbour k = OFF_CENTRE[l]): the texel, its B-spline weight (0 across
        // a wall), its normal, its offset from p and its luminance.
        let mut texel = [u32::MAX; 8];
        let (mut h, mut lq, mut vq) = ([0.0f32; 8], [0.0f32; 8], [0.0f32; 8]);
        let (mut n, mut d) = ([[0.0f32; 8]; 3], [[0.0f32; 8]; 3]);
        let mut present = 0u32;
        for (l, &k) in OFF_CENTRE.iter().enumerate() {
            let (i, j) = (k % 3, k / 3);
            let (dx, dy) = (i as i64 - 1, j as i64 - 1);
            let Some(q) = guide.texel(page, px + dx * step, py + dy * step) else {
                continue;
            };
            let nb = &guide.neighbour[q];
            if nb.chart != chart || nb.instance != instance {
                continue;
            }
            present |= 1 << l;
            texel[l] = q as u32;
            // Neighbour k of p is neighbour 8 − k of q.
            let wall = if k > 4 { walls[p][k - 5] } else { walls[q][3 - k] };
            h[l] = if wall { 0.0 } else { H[i] * H[j] };
            let (nq, xq) = (nb.normal, nb.position - xp);
            for a in 0..3 {
                n[a][l] = nq[a];
                d[a][l] = xq[a];
            }
            lq[l] = lum_in[q];
            vq[l] = variance[q].max(0.0);
        }
        let zero = L::splat(0.0);
        let lanes3 = |v: &[[f32; 8]; 3]| [L::from_array(v[0]), L::from_array(v[1]), L::from_array(v[2])];
        let (n, d) = (lanes3(&n), lanes3(&d));
        let [npx, npy, npz] = np.to_array().map(L::splat);
        let cos = (npx * n[0] + npy * n[1] + npz * n[2]).max(zero);
        let plane = (npx * d[0] + npy * d[1] + npz * d[2]) / L::splat(size);
        // H_i·H_j·cos^σ_n, or H_i·H_j·0 across a wall.
        let h = L::from_array(h);
        let mut w = h * h.gt(zero).select(pow_sigma_n(cos), zero);
        let mut exponent = plane * plane;
        if !prefilter {
            let (lp_, lq) = (L::splat(lp), L::from_array(lq));
            // σ_l·√(Var_p + Var_q): the noise of the difference l_p − l_q, the same from either
            // side, so that a dark texel takes its noisy bright neighbour as that neighbour
            // takes it (with Var_p alone, sparse noise lost up to 38% of its light).
            let noise = L::splat(SIGMA_L) * (L::splat(var_p.max(0.0)) + L::from_array(vq)).sqrt();
            let scale = noise + L::splat(EPSILON_L) * lp_.max(lq);
            let positive = scale.gt(zero);
            exponent = positive.select(exponent + (lp_ - lq).abs() / scale, exponent);
            w = positive.select(w, zero);
            // The bias a neighbour brings near a contact: the curve of the light between p
            // and q, and its slope too where q's mirror image across p (lane 7 − l) is
            // missing (one side averaged alone), weighed against the noise
            // (`predicted_change`; no change where nothing stands around p).
            let distance_squared = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let mirrored = present.reverse_bits() >> 24;
            let one_sided = L::from_array(std::array::from_fn(|l| {
                if mirrored & (1 << l) == 0 {
                    f32::from_bits(u32::MAX)
                } else {
                    0.0
                }
            }));
            let change = predicted_change(lp, distance_squared, guide.reach[p], one_sided);
            // The reach exponent Δ_q/(σ_l·√(Var_p + Var_q) + ε·l_p), Δ_q the change Ward's
            // model predicts from p to q (`super::predicted_change`), weighed against the
            // noise as a luminance difference is (∞ where there is no noise and no light).
            let reach_scale = noise + L::splat(EPSILON_L * lp);
            let noisy = reach_scale.gt(zero);
            let never = exponent + L::splat(f32::INFINITY);
            exponent = match change {
                Some(change) => noisy.select(exponent + change / reach_scale, never),
                // No change adds +0 to an exponent that is at least +0: nothing.
                None => noisy.select(exponent, never),
            };
        }
        let (w, exponent) = (w.to_array(), exponent.to_array());
        let mut blend = Blend::default();
        let (mut var_sum, mut var_mean) = (0.0f32, 0.0f32);
        let mut add = |q: usize, w: f32| {
            blend.w_sum += w;
            blend.texel[blend.count] = q as u32;
            blend.weight[blend.count] = w;
            blend.count += 1;
            var_sum += w * w * variance[q];
            var_mean += w * variance[q];
        };
        for (l, &q) in texel.iter().enumerate() {
            if l == 4 {
                // p itself, between neighbours 3 and 5: H_1², and no exponent.
                add(p, H[1] * H[1]);
            }
            if q != u32::MAX {
                add(q as usize, if w[l] > 0.0 { w[l] * (-exponent[l]).exp() } else { 0.0 });
            }
        }
        blend.variance = if prefilter {
            var_mean / blend.w_sum
        } else {
            var_sum / (blend.w_sum * blend.w_sum)
        };
        blend
    }
}

/// One block of a level's output, on the lanes `lanes::dispatch` picks.
struct Filter<'l, 'o> {
    level: &'l Level<'l>,
    block: OutputBlock<'o>,
}

impl WithLanes for Filter<'_, '_> {
    type Output = ();
    #[inline(always)]
    fn run<L: Lanes>(self) {
        let (start, var, lum, mut runs) = self.block;
        for (i, (var, lum)) in var.iter_mut().zip(lum.iter_mut()).enumerate() {
            let b = self.level.blend::<L>(start + i);
            *var = b.variance;
            // The layers' sum as `Noisy::value` adds it.
            let mut value = Vec3::ZERO;
            for (run, layer) in runs.iter_mut().zip(self.level.layers) {
                let mut v = Vec3::ZERO;
                for (&q, &w) in b.texel[..b.count].iter().zip(&b.weight[..b.count]) {
                    v += w * layer[q as usize];
                }
                run[i] = v / b.w_sum;
                value += run[i];
            }
            *lum = luminance(value);
        }
    }
}

/// One block of the prefilter's variance, from texel `start` on.
struct Prefilter<'l, 'o> {
    level: &'l Level<'l>,
    start: usize,
    run: &'o mut [f32],
}

impl WithLanes for Prefilter<'_, '_> {
    type Output = ();
    #[inline(always)]
    fn run<L: Lanes>(self) {
        for (i, v) in self.run.iter_mut().enumerate() {
            *v = self.level.blend::<L>(self.start + i).variance;
        }
    }
}

/// The 3 × 3 neighbours k = 3j + i but the centre, a lane each: lane l's mirror image across
/// the centre, neighbour 8 − k, is lane 7 − l.
const OFF_CENTRE: [usize; 8] = [0, 1, 2, 3, 5, 6, 7, 8];

impl Denoiser for CpuDenoiser<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    fn denoise(&self, guide: &Guide, input: &Noisy) -> Result<Noisy> {
        let walls_1 = self.walls(guide, 1, None);
        let luminance: Vec<f32> = (0..input.variance.len())
            .into_par_iter()
            .with_min_len(1024)
            .map(|p| luminance(input.value(p)))
            .collect();
        // The prefilter keeps the values and averages the variance.
        let variance = Level {
            guide,
            layers: &input.layers,
            variance: &input.variance,
            luminance: &luminance,
            step: 1,
            prefilter: true,
            walls: &walls_1,
        }
        .prefiltered_variance();
        let (mut current, mut next) = (Filtered::default(), Filtered::default());
        let mut walls = walls_1;
        for k in 0..LEVELS {
            let step = 1 << k;
            if step > 1 {
                walls = self.walls(guide, step, Some(&walls));
            }
            let (layers, variance, luminance) = if k == 0 {
                (&input.layers[..], &variance[..], &luminance[..])
            } else {
                (&current.layers[..], &current.variance[..], &current.luminance[..])
            };
            let this = Level {
                guide,
                layers,
                variance,
                luminance,
                step,
                prefilter: false,
                walls: &walls,
            };
            this.filter_into(&mut next);
            std::mem::swap(&mut current, &mut next);
        }
        if LEVELS == 0 {
            return Ok(Noisy {
                layers: input.layers.clone(),
                variance,
            });
        }
        Ok(Noisy {
            layers: current.layers,
            variance: current.variance,
        })
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::bvh::SceneBvh;
    use crate::denoise::CURVATURE;
    use crate::reach::ReachRays;
    use crate::testing::{bake_scene, cornell_box, load_builder, quick_settings, two_rooms};
    use crate::texels::lookup::LightmapLookup;

    /// Bakes `builder`'s scene and calls `f` with its world and the denoiser's guide.
    fn with_guide(builder: &crate::testing::SceneBuilder, f: impl FnOnce(World, &Guide)) {
        let scene = load_builder(builder, "guide.glb");
        let baked = bake_scene(scene.clone(), &quick_settings());
        let bvh = SceneBvh::build(&scene);
        let world = World {
            scene: &scene,
            bvh: &bvh,
        };
        let lookup = LightmapLookup::new(&baked.texels);
        let reach = ReachRays::new(world, &baked.texels, &baked.atlas, 7, crate::denoise::REACH_TEXELS);
        f(world, &Guide::new(&baked.texels, &lookup, &reach));
    }

    /// Texel p's blend one neighbour at a time, in plain f32 arithmetic: the formulas of
    /// `Level::blend` (and of `predicted_change`) as the module documents them.
    fn scalar_blend(level: &Level, p: usize) -> Blend {
        let guide = level.guide;
        let t = guide.texels;
        let (px, py) = page_xy(guide, p);
        let (lp, var_p) = (level.luminance[p], level.variance[p]);
        let (np, xp, size) = (
            guide.neighbour[p].normal,
            guide.neighbour[p].position,
            guide.size[p].max(1e-12),
        );
        // σ_l·√(Var_p + Var_q), the noise of l_p − l_q.
        let noise = |q: usize| SIGMA_L * (var_p.max(0.0) + level.variance[q].max(0.0)).sqrt();
        let mut near: [Option<(usize, f32, f32, f32)>; 9] = [None; 9];
        for (k, slot) in near.iter_mut().enumerate() {
            let (i, j) = (k % 3, k / 3);
            let (x, y) = (px + (i as i64 - 1) * level.step, py + (j as i64 - 1) * level.step);
            let Some(q) = guide.texel(t.page[p], x, y) else {
                continue;
            };
            if t.chart[q] != t.chart[p] || t.instance[q] != t.instance[p] {
                continue;
            }
            let (mut w, mut exponent, mut distance) = (H[i] * H[j], 0.0, 0.0);
            if q != p {
                let wall = if k > 4 {
                    level.walls[p][k - 5]
                } else {
                    level.walls[q][3 - k]
                };
                let d = guide.neighbour[q].position - xp;
                let plane = np.dot(d) / size;
                distance = d.length();
                w *= if wall {
                    0.0
                } else {
                    np.dot(guide.neighbour[q].normal).max(0.0).powi(32)
                };
                exponent = plane * plane;
                if !level.prefilter {
                    let lq = level.luminance[q];
                    let scale = noise(q) + EPSILON_L * lp.max(lq);
                    if scale > 0.0 {
                        exponent += (lp - lq).abs() / scale;
                    } else {
                        w = 0.0;
                    }
                }
            }
            *slot = Some((q, w, exponent, distance));
        }
        let mut blend = Blend::default();
        let (mut var_sum, mut var_mean) = (0.0f32, 0.0f32);
        for k in 0..9 {
            let Some((q, w, mut exponent, distance)) = near[k] else {
                continue;
            };
            let reach = guide.reach[p];
            if !level.prefilter && q != p && w > 0.0 {
                let mut change = 0.0;
                if reach < f32::MAX {
                    let r = distance / reach;
                    let one_sided = if near[8 - k].is_none() { r } else { 0.0 };
                    change = lp * ((CURVATURE * r * r).min(1.0) + one_sided);
                }
                let reach_scale = noise(q) + EPSILON_L * lp;
                exponent += if reach_scale > 0.0 {
                    change / reach_scale
                } else {
                    f32::INFINITY
                };
            }
            let w = if w > 0.0 { w * (-exponent).exp() } else { 0.0 };
            blend.w_sum += w;
            blend.texel[blend.count] = q as u32;
            blend.weight[blend.count] = w;
            blend.count += 1;
            var_sum += w * w * level.variance[q];
            var_mean += w * level.variance[q];
        }
        blend.variance = if level.prefilter {
            var_mean / blend.w_sum
        } else {
            var_sum / (blend.w_sum * blend.w_sum)
        };
        blend
    }

    /// Every texel's blend of a level, on the lanes the job runs on.
    struct Blends<'l>(&'l Level<'l>);
    impl WithLanes for Blends<'_> {
        type Output = Vec<Blend>;
        fn run<L: Lanes>(self) -> Vec<Blend> {
            (0..self.0.variance.len()).map(|p| self.0.blend::<L>(p)).collect()
        }
    }

    /// A blend's neighbours, and its weights, sum and variance as bits.
    fn blend_bits(b: &Blend) -> (Vec<u32>, Vec<u32>, u32, u32) {
        let weights = b.weight[..b.count].iter().map(|w| w.to_bits()).collect();
        (
            b.texel[..b.count].to_vec(),
            weights,
            b.w_sum.to_bits(),
            b.variance.to_bits(),
        )
    }

    /// The blend's eight neighbours a lane each give, on every lane kind, the bits of the
    /// weights computed one neighbour at a time: in the Cornell box (walls where the boxes
    /// stand on the floor, one-sided neighbours at chart edges, reach terms at contacts),
    /// with light that differs from texel to texel and noise that is zero in places, at the
    /// prefilter, the first level and a coarser one.
    #[test]
    fn lane_blends_are_the_weights_one_neighbour_at_a_time() {
        with_guide(&cornell_box(Vec3::new(0.0, 1.9, 0.0), 10.0), |world, guide| {
            blends_match(world, guide)
        });
    }

    /// The check of `lane_blends_are_the_weights_one_neighbour_at_a_time` on one guide.
    fn blends_match(world: World, guide: &Guide) {
        let n = guide.texels.texel_count();
        let luminance: Vec<f32> = (0..n).map(|p| 1.0 + 0.3 * (p * 7919 % 101) as f32 / 101.0).collect();
        let variance: Vec<f32> = (0..n)
            .map(|p| {
                if p % 5 == 0 {
                    0.0
                } else {
                    0.01 * (p * 104_729 % 37) as f32 / 37.0
                }
            })
            .collect();
        let layers = vec![luminance.iter().map(|&l| Vec3::splat(l)).collect::<Vec<_>>()];
        let denoiser = CpuDenoiser { world };
        let (mut walled, mut one_sided, mut reached) = (0, 0, 0);
        for (step, prefilter) in [(1, true), (1, false), (4, false)] {
            let walls = denoiser.walls(guide, step, None);
            let level = Level {
                guide,
                layers: &layers,
                variance: &variance,
                luminance: &luminance,
                step,
                prefilter,
                walls: &walls,
            };
            let lanes = lanes::dispatch(Blends(&level));
            let base = lanes::baseline(Blends(&level));
            let avx = lanes::avx_only(Blends(&level));
            for p in 0..n {
                let want = blend_bits(&scalar_blend(&level, p));
                assert_eq!(blend_bits(&lanes[p]), want, "step {step}, texel {p}, {}", lanes::kind());
                assert_eq!(blend_bits(&base[p]), want, "step {step}, texel {p}, baseline");
                if let Some(avx) = &avx {
                    assert_eq!(blend_bits(&avx[p]), want, "step {step}, texel {p}, avx");
                }
                if !prefilter && guide.reach[p] < f32::MAX {
                    reached += 1;
                    one_sided += usize::from(lanes[p].count < 9);
                }
            }
            walled += walls.iter().flatten().filter(|&&w| w).count();
        }
        // What the weights' terms are tested on: walls, reach and missing neighbours.
        assert!(
            walled > 0 && reached > 100 && one_sided > 100,
            "{walled} {reached} {one_sided}"
        );
    }

    /// The walls at steps 2 to 16 from the half steps' are the walls traced pair by pair: in
    /// the two rooms (a wall standing across one floor chart) and the Cornell box (boxes on
    /// the floor), where most pairs (all in the box) have a flat midpoint and some are blocked.
    #[test]
    fn walls_from_half_steps_are_the_traced_walls() {
        for (name, builder) in [
            ("rooms", two_rooms()),
            ("box", cornell_box(Vec3::new(0.0, 1.9, 0.0), 10.0)),
        ] {
            with_guide(&builder, |world, guide| walls_match(name, world, guide));
        }
    }

    /// The check of `walls_from_half_steps_are_the_traced_walls` on one guide.
    fn walls_match(name: &str, world: World, guide: &Guide) {
        let denoiser = CpuDenoiser { world };
        let mut half = denoiser.walls(guide, 1, None);
        let (mut blocked, mut flat, mut paired) = (0, 0, 0);
        for step in [2, 4, 8, 16] {
            let traced = denoiser.walls(guide, step, None);
            let from_half = denoiser.walls(guide, step, Some(&half));
            assert!(traced == from_half, "{name}: the walls at step {step} differ");
            blocked += traced.iter().flatten().filter(|&&b| b).count();
            for p in 0..guide.texels.texel_count() {
                for (_, offset, q) in pairs(guide, p, step) {
                    paired += 1;
                    flat += usize::from(midpoint(guide, p, q, offset, step).is_some());
                }
            }
            half = from_half;
        }
        assert!(blocked > 0, "{name}: no pair is blocked");
        assert!(flat * 2 > paired, "{name}: {flat} of {paired} pairs flat");
    }

    /// Every weight is a B-spline weight times edge-stopping factors in [0, 1], so each output
    /// texel is a weighted mean of non-negative inputs: light that is ≥ 0 and finite, however
    /// noisy and spiky (zeros beside 10⁴), stays ≥ 0 and finite through every level.
    #[test]
    fn filtered_light_stays_non_negative_and_finite() {
        with_guide(&cornell_box(Vec3::new(0.0, 1.9, 0.0), 10.0), |world, guide| {
            let n = guide.texels.texel_count();
            let mut rand = crate::testing::uniforms(3);
            let value = |r: f32| {
                if r < 0.3 {
                    0.0
                } else if r > 0.97 {
                    1.0e4
                } else {
                    r
                }
            };
            let layers: Vec<Vec<Vec3>> = vec![
                (0..n)
                    .map(|_| Vec3::new(value(rand()), value(rand()), value(rand())))
                    .collect(),
                (0..n).map(|_| Vec3::splat(value(rand()))).collect(),
            ];
            let variance = (0..n).map(|_| value(rand())).collect();
            let input = Noisy {
                layers: layers.clone(),
                variance,
            };
            let out = CpuDenoiser { world }.denoise(guide, &input).unwrap();
            assert!(
                out.layers
                    .iter()
                    .flatten()
                    .all(|v| v.is_finite() && v.min_element() >= 0.0)
            );
            assert!(out.variance.iter().all(|v| v.is_finite() && *v >= 0.0));
            // The filter ran: most texels moved.
            let moved = out.layers[0].iter().zip(&layers[0]).filter(|(a, b)| a != b).count();
            assert!(moved > n / 2, "{moved} of {n} texels moved");
        });
    }
}
