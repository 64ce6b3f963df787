//! The à-trous filter on the CPU: texels in parallel, V(p, q) from obvhs shadow rays between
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

/// exp(−Δ_q/(σ_l·√Var_p + ε·l_p)), Δ_q the change Ward's model predicts from p to q
/// (`super::predicted_change`), weighed against the noise as a luminance difference is.
fn reach_factor(guide: &Guide, p: usize, q: usize, lp: f32, var_p: f32, one_sided: bool) -> f32 {
    let distance = (guide.position[q] - guide.position[p]).length();
    let change = predicted_change(lp, distance, guide.reach[p], one_sided);
    let scale = SIGMA_L * var_p.max(0.0).sqrt() + EPSILON_L * lp;
    if scale > 0.0 { (-change / scale).exp() } else { 0.0 }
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
        let layers = input.layers.len();
        let (value, variance): (Vec<Vec<Vec3>>, Vec<f32>) = (0..t.texel_count())
            .into_par_iter()
            .with_min_len(64)
            .map(|p| {
                let (px, py) = ((t.pixel[p] % t.width) as i64, (t.pixel[p] / t.width) as i64);
                let (lp, var_p) = (luminance(input.value(p)), input.variance[p]);
                let (np, xp) = (guide.normal[p], guide.position[p]);
                // Per neighbour k = 3j + i: the texel, its weight without the luminance factor,
                // and that factor.
                let mut near = [None; 9];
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
                    let mut lum = 1.0;
                    if q != p {
                        let cos = np.dot(guide.normal[q]).max(0.0);
                        let plane = np.dot(guide.position[q] - xp) / guide.size[p].max(1e-12);
                        w *= cos.powf(SIGMA_N) * (-plane * plane).exp();
                        if !prefilter {
                            let lq = luminance(input.value(q));
                            let scale = SIGMA_L * var_p.max(0.0).sqrt() + EPSILON_L * lp.max(lq);
                            lum = if scale > 0.0 {
                                (-(lp - lq).abs() / scale).exp()
                            } else {
                                0.0
                            };
                        }
                        // Neighbour k of p is neighbour 8 − k of q.
                        let wall = if k > 4 { walls[p][k - 5] } else { walls[q][3 - k] };
                        if w * lum > 0.0 && wall {
                            w = 0.0;
                        }
                    }
                    *slot = Some((q, w, lum));
                }
                let (mut w_sum, mut var_sum, mut var_mean) = (0.0f32, 0.0f32, 0.0f32);
                let mut v_sum = vec![Vec3::ZERO; layers];
                for k in 0..9 {
                    let Some((q, w, lum)) = near[k] else {
                        continue;
                    };
                    // The bias a neighbour brings near a contact: the curve of the light between
                    // p and q, and its slope too where q's mirror image across p is missing (one
                    // side averaged alone), weighed against the noise (`predicted_change`).
                    let w = if prefilter || q == p {
                        w * lum
                    } else {
                        w * lum * reach_factor(guide, p, q, lp, var_p, near[8 - k].is_none())
                    };
                    w_sum += w;
                    for (v, l) in v_sum.iter_mut().zip(&input.layers) {
                        *v += w * l[q];
                    }
                    var_sum += w * w * input.variance[q];
                    var_mean += w * input.variance[q];
                }
                if prefilter {
                    return (input.layers.iter().map(|l| l[p]).collect(), var_mean / w_sum);
                }
                (
                    v_sum.into_iter().map(|v| v / w_sum).collect(),
                    var_sum / (w_sum * w_sum),
                )
            })
            .unzip();
        // Per texel layers back to per layer texels.
        let layers = (0..layers).map(|k| value.iter().map(|v| v[k]).collect()).collect();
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
