//! Pass 10, seam stitching. Where one smooth surface is cut into two charts (or two places of
//! one chart), an engine's bilinear lookups on the two sides of the cut read different texels
//! and show a step. For every such edge, points y_k along it are looked up on both sides, and
//! the page texels x under the lookups solve the least-squares problem
//!
//!   min_x Σ_k |B_A(y_k; x) − B_B(y_k; x)|² + λ·Σ_i |x_i − x⁰_i|²,
//!
//! B_A, B_B the bilinear lookups on sides A and B and x⁰ the baked values, λ = `LAMBDA` keeping
//! the texels near what was baked (Liu, Ferguson & Jacobson 2017, "Seamless"). The normal
//! equations (Σ_k c_k c_kᵀ + λI)·x = λ·x⁰, c_k the sparse vector of side A's four bilinear
//! weights minus side B's, are solved per channel by conjugate gradients. Only smooth seams are
//! stitched: a crease (the two sides' shading normals differ) keeps its step, which is real.
//!
//! Irradiance is never negative, and an engine multiplies a lightmap into colour, so a negative
//! texel shows as a black or NaN spot. The solve is therefore bounded, x ≥ 0, by active sets:
//! where the free solution puts a channel below zero, that channel is held at zero and the rest
//! solved again, until none is (at most `ROUNDS` times; what is left below zero then is set to
//! zero). Each round is the least-squares problem over the free channels, so the seam agrees as
//! well as it can without them, and λ keeps every other texel near its baked light.
//! Edges are matched by world position within an instance, or across all meshes and instances
//! (`--stitch across`), the two sides then possibly on different pages: the solve spans them.

use std::collections::HashMap;

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::post::Page;
use crate::scene::Scene;
use crate::unwrap::Atlas;

/// λ: how strongly a texel holds its baked value against the seam.
pub const LAMBDA: f32 = 0.05;
/// Conjugate-gradient iterations.
const ITERATIONS: usize = 64;
/// Active-set rounds of the bounded solve.
const ROUNDS: usize = 8;
/// Shading normals of the two sides at least this close (cosine) make a smooth seam.
const SMOOTH: f32 = 0.99;

/// What bake.json records: the seams and how far their two sides differ before and after.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SeamReport {
    pub edges: usize,
    pub samples: usize,
    /// RMS of the two sides' lookups' luminance difference, relative to their mean luminance.
    pub error_before: f32,
    pub error_after: f32,
    /// Texel channels the free solution put below zero, held at zero (over every layer).
    #[serde(default)]
    pub clamped: usize,
}

/// The four page pixels and bilinear weights of one lookup.
pub type Taps = [(usize, f32); 4];
/// One side of a world edge: page UVs at its two ends (lower key first) and the normals there.
type Side = (Vec2, Vec2, Vec3, Vec3, u32);

/// One point on a seam: each side's page and page UV.
#[derive(Clone, Copy, Debug)]
pub struct SeamSample {
    pub page_a: u32,
    pub a: Vec2,
    pub page_b: u32,
    pub b: Vec2,
}

/// The points along every smooth seam edge, about two per texel of edge length; with `across`,
/// edges shared by different meshes and instances too.
pub fn seam_samples(scene: &Scene, atlas: &Atlas, across: bool) -> (usize, Vec<SeamSample>) {
    let quantum = scene.surface_epsilon().max(1e-9) * 4.0;
    let key = |p: Vec3| (p / quantum).round().as_ivec3().to_array();
    let size = Vec2::new(atlas.width as f32, atlas.height as f32);
    let (mut edges, mut samples) = (0, Vec::new());
    // World edge (its two ends' keys, ordered) → the first side seen.
    let mut open: HashMap<([i32; 3], [i32; 3]), Side> = HashMap::new();
    for (inst, ia) in scene.instances.iter().zip(&atlas.instances) {
        if !across {
            open.clear();
        }
        for (t, tri) in ia.triangles.iter().enumerate() {
            if ia.triangle_chart[t] == u32::MAX {
                continue;
            }
            for e in 0..3 {
                let (u, v) = (tri[e] as usize, tri[(e + 1) % 3] as usize);
                let (pu, pv) = (inst.positions[ia.xref[u] as usize], inst.positions[ia.xref[v] as usize]);
                let (nu, nv) = (inst.normals[ia.xref[u] as usize], inst.normals[ia.xref[v] as usize]);
                let (ku, kv) = (key(pu), key(pv));
                if ku == kv {
                    continue;
                }
                let (k, side) = if ku < kv {
                    ((ku, kv), (ia.uv[u], ia.uv[v], nu, nv, ia.page))
                } else {
                    ((kv, ku), (ia.uv[v], ia.uv[u], nv, nu, ia.page))
                };
                match open.remove(&k) {
                    None => {
                        open.insert(k, side);
                    }
                    Some(first) => {
                        let same_uv = first.4 == side.4
                            && first.0.distance(side.0) * size.max_element() < 1e-3
                            && first.1.distance(side.1) * size.max_element() < 1e-3;
                        let smooth = first.2.dot(side.2) >= SMOOTH && first.3.dot(side.3) >= SMOOTH;
                        if same_uv || !smooth {
                            continue;
                        }
                        edges += 1;
                        let texels = ((first.1 - first.0) * size)
                            .length()
                            .max(((side.1 - side.0) * size).length());
                        let n = (2.0 * texels).ceil().max(2.0) as usize;
                        for i in 0..n {
                            let t = (i as f32 + 0.5) / n as f32;
                            samples.push(SeamSample {
                                page_a: first.4,
                                a: first.0.lerp(first.1, t),
                                page_b: side.4,
                                b: side.0.lerp(side.1, t),
                            });
                        }
                    }
                }
            }
        }
    }
    (edges, samples)
}

/// The four pixels and bilinear weights an engine reads at `uv` of page `page` (edge-clamped),
/// indexed over all pages one after another.
pub fn taps(width: u32, height: u32, page: u32, uv: Vec2) -> Taps {
    let (w, h) = (width as i64, height as i64);
    let base = page as usize * (width * height) as usize;
    let p = Vec2::new(uv.x * w as f32 - 0.5, uv.y * h as f32 - 0.5);
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let at = |x: i64, y: i64| base + (y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize;
    let (x0, y0) = (x0 as i64, y0 as i64);
    [
        (at(x0, y0), (1.0 - fx) * (1.0 - fy)),
        (at(x0 + 1, y0), fx * (1.0 - fy)),
        (at(x0, y0 + 1), (1.0 - fx) * fy),
        (at(x0 + 1, y0 + 1), fx * fy),
    ]
}

fn lookup(values: &[Vec3], taps: &Taps) -> Vec3 {
    taps.iter().map(|(i, w)| values[*i] * *w).sum()
}

/// RMS of the luminance difference of the two sides' lookups, relative to their mean.
pub fn seam_error(pages: &[Page], samples: &[SeamSample]) -> f32 {
    let Some(first) = pages.first() else { return 0.0 };
    let (w, h) = (first.width, first.height);
    let combined: Vec<Vec3> = pages
        .iter()
        .flat_map(|p| (0..p.direct.len()).map(|i| p.combined(i)))
        .collect();
    let (mut diff, mut mean) = (0.0f64, 0.0f64);
    for s in samples {
        let a = crate::stats::luminance(lookup(&combined, &taps(w, h, s.page_a, s.a)));
        let b = crate::stats::luminance(lookup(&combined, &taps(w, h, s.page_b, s.b)));
        diff += ((a - b) as f64).powi(2);
        mean += 0.5 * (a + b) as f64;
    }
    if samples.is_empty() || mean <= 0.0 {
        return 0.0;
    }
    let n = samples.len() as f64;
    ((diff / n).sqrt() / (mean / n)) as f32
}

/// Stitches every page's layers along `samples`, one solve over all pages; returns the report.
pub fn stitch(pages: &mut [Page], edges: usize, samples: &[SeamSample]) -> SeamReport {
    let before = seam_error(pages, samples);
    let mut clamped = 0;
    if let Some((w, h, layers)) = pages.first().map(|p| (p.width, p.height, p.bounce_layers.len()))
        && !samples.is_empty()
    {
        let rows: Vec<(Taps, Taps)> = samples
            .iter()
            .map(|s| (taps(w, h, s.page_a, s.a), taps(w, h, s.page_b, s.b)))
            .collect();
        let n = (w * h) as usize;
        let solve_layer = |pages: &mut [Page], get: &dyn Fn(&mut Page) -> &mut Vec<Vec3>| {
            let all: Vec<Vec3> = pages.iter_mut().flat_map(|p| get(p).clone()).collect();
            let (solved, held) = solve(&all, &rows);
            for (k, page) in pages.iter_mut().enumerate() {
                get(page).copy_from_slice(&solved[k * n..(k + 1) * n]);
            }
            held
        };
        clamped += solve_layer(pages, &|p| &mut p.direct);
        clamped += solve_layer(pages, &|p| &mut p.indirect);
        for layer in 0..layers {
            clamped += solve_layer(pages, &|p| &mut p.bounce_layers[layer]);
        }
    }
    SeamReport {
        edges,
        samples: samples.len(),
        error_before: before,
        error_after: seam_error(pages, samples),
        clamped,
    }
}

/// (Σ_k c_k c_kᵀ + λI)·x = λ·x⁰ by conjugate gradients over the texels the rows touch, bounded
/// below by zero (`bounded`), with the number of channels held at zero. Every other texel's
/// equation is λ·x = λ·x⁰, and its residual, search direction and update stay exactly zero, so
/// the solve runs on the touched texels alone (in index order, so every dot product adds the
/// same terms in the same order: the same bits as over the whole page).
fn solve(x0: &[Vec3], rows: &[(Taps, Taps)]) -> (Vec<Vec3>, usize) {
    solve_with(x0, rows, bounded)
}

/// `solve` with `inner` solving the touched texels' system.
fn solve_with(
    x0: &[Vec3],
    rows: &[(Taps, Taps)],
    inner: impl Fn(&[Vec3], &[(Taps, Taps)]) -> (Vec<Vec3>, usize),
) -> (Vec<Vec3>, usize) {
    let mut touched: Vec<usize> = rows.iter().flat_map(|(a, b)| a.iter().chain(b).map(|t| t.0)).collect();
    touched.sort_unstable();
    touched.dedup();
    let mut compact = vec![usize::MAX; x0.len()];
    for (k, &i) in touched.iter().enumerate() {
        compact[i] = k;
    }
    let remap = |t: &Taps| t.map(|(i, w)| (compact[i], w));
    let rows: Vec<(Taps, Taps)> = rows.iter().map(|(a, b)| (remap(a), remap(b))).collect();
    let local: Vec<Vec3> = touched.iter().map(|&i| x0[i]).collect();
    let (solved, held) = inner(&local, &rows);
    let mut x = x0.to_vec();
    for (&i, v) in touched.iter().zip(solved) {
        x[i] = v;
    }
    (x, held)
}

/// `solve_touched` with x ≥ 0 by active sets: the channels the free solution puts below zero
/// are held at zero and the rest solved again. Where no channel goes below zero this is
/// `solve_touched`, bit for bit.
fn bounded(x0: &[Vec3], rows: &[(Taps, Taps)]) -> (Vec<Vec3>, usize) {
    let mut x = solve_touched(x0, rows, None);
    // 1 where a channel is free, 0 where it is held at zero.
    let mut free = vec![Vec3::ONE; x0.len()];
    let mut held = 0;
    for _ in 0..ROUNDS {
        let mut more = 0;
        for (f, v) in free.iter_mut().zip(&x) {
            let below = v.cmplt(Vec3::ZERO) & f.cmpgt(Vec3::ZERO);
            more += below.bitmask().count_ones() as usize;
            *f = Vec3::select(below, Vec3::ZERO, *f);
        }
        if more == 0 {
            break;
        }
        held += more;
        x = solve_touched(x0, rows, Some(&free));
    }
    // What later rounds would still move below zero: zero, the bound.
    for v in x.iter_mut() {
        let below = v.cmplt(Vec3::ZERO);
        held += below.bitmask().count_ones() as usize;
        *v = Vec3::select(below, Vec3::ZERO, *v);
    }
    (x, held)
}

/// `solve` over the texels `x0` holds, which `rows` index. With `free`, the channels where it
/// is 0 are held at zero: the system is solved over the free channels alone (its operator and
/// right-hand side projected onto them), the held ones add nothing to any lookup.
fn solve_touched(x0: &[Vec3], rows: &[(Taps, Taps)], free: Option<&[Vec3]>) -> Vec<Vec3> {
    let project = |v: &mut [Vec3]| {
        if let Some(free) = free {
            for (v, f) in v.iter_mut().zip(free) {
                *v *= *f;
            }
        }
    };
    let apply = |x: &[Vec3]| -> Vec<Vec3> {
        let mut y: Vec<Vec3> = x.iter().map(|v| *v * LAMBDA).collect();
        for (a, b) in rows {
            let r = lookup(x, a) - lookup(x, b);
            for (i, w) in a {
                y[*i] += r * *w;
            }
            for (i, w) in b {
                y[*i] -= r * *w;
            }
        }
        project(&mut y);
        y
    };
    let dot = |a: &[Vec3], b: &[Vec3]| -> Vec3 { a.iter().zip(b).map(|(a, b)| *a * *b).sum() };
    // Start from x⁰ (the held channels at zero): the residual is −Σ c_k (c_k·x⁰), non-zero
    // only on seam texels.
    let mut x = x0.to_vec();
    project(&mut x);
    let ax = apply(&x);
    let mut r: Vec<Vec3> = x0.iter().zip(&ax).map(|(b, a)| *b * LAMBDA - *a).collect();
    project(&mut r);
    let mut d = r.clone();
    let mut rr = dot(&r, &r);
    for _ in 0..ITERATIONS {
        if rr.max_element() <= 1e-30 {
            break;
        }
        let ad = apply(&d);
        let dad = dot(&d, &ad);
        // Each channel is its own system.
        let alpha = Vec3::select(dad.cmpgt(Vec3::ZERO), rr / dad, Vec3::ZERO);
        for i in 0..x.len() {
            x[i] += alpha * d[i];
            r[i] -= alpha * ad[i];
        }
        let rr_next = dot(&r, &r);
        let beta = Vec3::select(rr.cmpgt(Vec3::ZERO), rr_next / rr, Vec3::ZERO);
        for i in 0..d.len() {
            d[i] = r[i] + beta * d[i];
        }
        rr = rr_next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The solve over the touched texels gives the bits of the same conjugate gradients over
    /// the whole page, and it moves only the touched texels.
    #[test]
    fn solving_on_the_touched_texels_alone_changes_no_bit() {
        let (w, h) = (64u32, 48u32);
        let mut rand = crate::testing::uniforms(11);
        let x0: Vec<Vec3> = (0..w * h).map(|_| Vec3::new(rand(), rand(), rand()) * 10.0).collect();
        let rows: Vec<(Taps, Taps)> = (0..300)
            .map(|_| {
                let a = Vec2::new(rand(), rand()) * 0.3;
                let b = Vec2::new(0.6, 0.5) + Vec2::new(rand(), rand()) * 0.3;
                (taps(w, h, 0, a), taps(w, h, 0, b))
            })
            .collect();
        let whole = solve_touched(&x0, &rows, None);
        let (compact, _) = solve_with(&x0, &rows, |x, r| (solve_touched(x, r, None), 0));
        assert!(
            whole
                .iter()
                .zip(&compact)
                .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits))
        );
        let moved = compact.iter().zip(&x0).filter(|(a, b)| a != b).count();
        assert!(moved > 100 && moved < 800, "{moved} texels moved");
    }

    /// Where a seam joins a dark side to a bright one, the free solution pulls dark texels
    /// below zero to match the bright side's bilinear lookups; the bounded one holds them at
    /// zero, every channel stays ≥ 0, and the seam still agrees to within a quarter of its
    /// difference before (as `tests/seams.rs` asks of a stitched sphere).
    #[test]
    fn the_bounded_solve_keeps_every_channel_non_negative() {
        let (w, h) = (32u32, 32u32);
        let mut rand = crate::testing::uniforms(5);
        // Side A: a dark strip (0.01) whose next column is bright (50); side B: mid grey.
        let mut x0 = vec![Vec3::splat(1.0); (w * h) as usize];
        for y in 0..h as usize {
            x0[y * w as usize + 4] = Vec3::splat(0.01);
            x0[y * w as usize + 5] = Vec3::splat(50.0);
        }
        let rows: Vec<(Taps, Taps)> = (0..200)
            .map(|_| {
                let v = rand();
                let a = Vec2::new((4.5 + 0.3 * rand()) / w as f32, v);
                let b = Vec2::new(20.5 / w as f32, v);
                (taps(w, h, 0, a), taps(w, h, 0, b))
            })
            .collect();
        let gap = |x: &[Vec3]| -> f32 { rows.iter().map(|(a, b)| (lookup(x, a) - lookup(x, b)).x.powi(2)).sum() };
        let free = solve_touched(&x0, &rows, None);
        let negative = free.iter().filter(|v| v.min_element() < 0.0).count();
        assert!(negative > 0, "the case must drive the free solution below zero");
        let (bounded, held) = solve(&x0, &rows);
        assert!(held >= negative, "{held} channels held for {negative} negative texels");
        assert!(bounded.iter().all(|v| v.min_element() >= 0.0 && v.is_finite()));
        assert!(
            gap(&bounded) < 0.25 * gap(&x0),
            "{} against {} before",
            gap(&bounded),
            gap(&x0)
        );
    }
}
