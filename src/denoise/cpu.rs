//! The à-trous filter on the CPU: texels in parallel, V(p, q) from BVH shadow rays between
//! the two texels' lifted positions.

use glam::Vec3;
use rayon::prelude::*;

use super::{Denoiser, EPSILON_L, Guide, H, LEVELS, Noisy, SIGMA_L, SIGMA_N, luminance, predicted_change};
use crate::bvh::World;
use crate::error::Result;
use crate::settings::Hardware;

pub struct CpuDenoiser<'a> {
    pub world: World<'a>,
}

/// Δ_q/(σ_l·√Var_p + ε·l_p), Δ_q the change Ward's model predicts from p to q
/// (`super::predicted_change`), weighed against the noise as a luminance difference is (∞
/// where there is no noise and no light).
fn reach_exponent(guide: &Guide, p: usize, q: usize, lp: f32, var_p: f32, one_sided: bool) -> f32 {
    let distance = (guide.position[q] - guide.position[p]).length();
    let change = predicted_change(lp, distance, guide.reach[p], one_sided);
    let scale = SIGMA_L * var_p.max(0.0).sqrt() + EPSILON_L * lp;
    if scale > 0.0 { change / scale } else { f32::INFINITY }
}

/// c^σ_n for σ_n = 32 by five squarings (a libm `powf` per neighbour cost a third of a level).
#[inline]
fn pow_sigma_n(c: f32) -> f32 {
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
    /// One level: the weighted blend of p's 3×3 chart neighbours at `step`. `prefilter` leaves
    /// the values and averages the variance alone (no luminance weight).
    /// Per texel p, whether a surface lies between p and its chart neighbour at offset
    /// (1, 0), (−1, 1), (0, 1) and (1, 1) times `step` (`blocked`; false where there is none,
    /// or it faces away). The other four offsets are these seen from the neighbour, so each
    /// pair is traced once, and once for both passes at step 1.
    fn walls(&self, guide: &Guide, step: i64) -> Vec<[bool; 4]> {
        let t = guide.texels;
        (0..t.texel_count())
            .into_par_iter()
            .with_min_len(64)
            .map(|p| {
                let (px, py) = ((t.pixel[p] % t.width) as i64, (t.pixel[p] / t.width) as i64);
                let mut out = [false; 4];
                for (slot, k) in out.iter_mut().zip(5..9) {
                    let (dx, dy) = (k % 3 - 1, k / 3 - 1);
                    let Some(q) = guide.texel(t.page[p], px + dx * step, py + dy * step) else {
                        continue;
                    };
                    if t.chart[q] == t.chart[p]
                        && t.instance[q] == t.instance[p]
                        && guide.normal[p].dot(guide.normal[q]) > 0.0
                    {
                        *slot = self.blocked(guide, p, q);
                    }
                }
                out
            })
            .collect()
    }

    fn level(&self, guide: &Guide, input: &Noisy, step: i64, prefilter: bool, walls: &[[bool; 4]]) -> Noisy {
        let t = guide.texels;
        // Each texel's luminance, read by every neighbour that weighs it.
        let lum_in: Vec<f32> = (0..t.texel_count())
            .into_par_iter()
            .with_min_len(1024)
            .map(|p| luminance(input.value(p)))
            .collect();
        // Per texel: its neighbours' weights (in the order they are summed), their sum and the
        // variance left; then each layer is blended with the same weights.
        let blends: Vec<Blend> = (0..t.texel_count())
            .into_par_iter()
            .with_min_len(64)
            .map(|p| {
                let (px, py) = ((t.pixel[p] % t.width) as i64, (t.pixel[p] / t.width) as i64);
                let (lp, var_p) = (lum_in[p], input.variance[p]);
                let (np, xp) = (guide.normal[p], guide.position[p]);
                // Per neighbour k = 3j + i: the texel, its weight's product part and the
                // exponent of its exponential factors, so each weight takes one exp.
                let mut near: [Option<(usize, f32, f32)>; 9] = [None; 9];
                for (k, slot) in near.iter_mut().enumerate() {
                    let (i, j) = (k % 3, k / 3);
                    let (dx, dy) = (i as i64 - 1, j as i64 - 1);
                    let Some(q) = guide.texel(t.page[p], px + dx * step, py + dy * step) else {
                        continue;
                    };
                    if t.chart[q] != t.chart[p] || t.instance[q] != t.instance[p] {
                        continue;
                    }
                    let mut w = H[i] * H[j];
                    let mut exponent = 0.0;
                    if q != p {
                        // Neighbour k of p is neighbour 8 − k of q.
                        let wall = if k > 4 { walls[p][k - 5] } else { walls[q][3 - k] };
                        let cos = np.dot(guide.normal[q]).max(0.0);
                        let plane = np.dot(guide.position[q] - xp) / guide.size[p].max(1e-12);
                        w *= if wall { 0.0 } else { pow_sigma_n(cos) };
                        exponent = plane * plane;
                        if !prefilter {
                            let lq = lum_in[q];
                            let scale = SIGMA_L * var_p.max(0.0).sqrt() + EPSILON_L * lp.max(lq);
                            if scale > 0.0 {
                                exponent += (lp - lq).abs() / scale;
                            } else {
                                w = 0.0;
                            }
                        }
                    }
                    *slot = Some((q, w, exponent));
                }
                let mut blend = Blend::default();
                let (mut var_sum, mut var_mean) = (0.0f32, 0.0f32);
                for k in 0..9 {
                    let Some((q, w, mut exponent)) = near[k] else {
                        continue;
                    };
                    // The bias a neighbour brings near a contact: the curve of the light between
                    // p and q, and its slope too where q's mirror image across p is missing (one
                    // side averaged alone), weighed against the noise (`predicted_change`).
                    if !prefilter && q != p && w > 0.0 {
                        exponent += reach_exponent(guide, p, q, lp, var_p, near[8 - k].is_none());
                    }
                    let w = if w > 0.0 { w * (-exponent).exp() } else { 0.0 };
                    blend.w_sum += w;
                    blend.texel[blend.count] = q as u32;
                    blend.weight[blend.count] = w;
                    blend.count += 1;
                    var_sum += w * w * input.variance[q];
                    var_mean += w * input.variance[q];
                }
                blend.variance = if prefilter {
                    var_mean / blend.w_sum
                } else {
                    var_sum / (blend.w_sum * blend.w_sum)
                };
                blend
            })
            .collect();
        let variance = blends.iter().map(|b| b.variance).collect();
        if prefilter {
            return Noisy {
                layers: input.layers.clone(),
                variance,
            };
        }
        let layers = input
            .layers
            .iter()
            .map(|l| {
                blends
                    .par_iter()
                    .with_min_len(1024)
                    .map(|b| {
                        let mut v = Vec3::ZERO;
                        for (&q, &w) in b.texel[..b.count].iter().zip(&b.weight[..b.count]) {
                            v += w * l[q as usize];
                        }
                        v / b.w_sum
                    })
                    .collect()
            })
            .collect();
        Noisy { layers, variance }
    }

    /// True when a surface lies between texels p and q.
    fn blocked(&self, guide: &Guide, p: usize, q: usize) -> bool {
        let (a, b) = (guide.position[p], guide.position[q]);
        let d = b - a;
        let len = d.length();
        if len <= 0.0 {
            return false;
        }
        let eps = guide.texels.epsilon;
        self.world.bvh.occluded(a, d / len, len - eps)
    }
}

impl Denoiser for CpuDenoiser<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    fn denoise(&self, guide: &Guide, input: &Noisy) -> Result<Noisy> {
        let walls_1 = self.walls(guide, 1);
        let prefiltered = self.level(guide, input, 1, true, &walls_1);
        let mut current = Noisy {
            layers: input.layers.clone(),
            variance: prefiltered.variance,
        };
        for level in 0..LEVELS {
            let step = 1 << level;
            let walls = if step == 1 { None } else { Some(self.walls(guide, step)) };
            current = self.level(guide, &current, step, false, walls.as_deref().unwrap_or(&walls_1));
        }
        Ok(current)
    }
}
