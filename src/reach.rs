//! How far the filter may reach from each texel: Ward's harmonic mean distance (Ward, Rubinstein
//! and Clear 1988, "A ray tracing solution for diffuse interreflection"),
//!
//!   R_p = K / Σ_i 1/d_i,
//!
//! over K cosine-distributed rays from the texel, d_i the distance to what ray i hits (a miss,
//! or a hit beyond the filter's footprint, adds nothing). By Ward's split-sphere model the
//! irradiance changes by about ‖x_q − x_p‖/R_p of itself between two texels. A neighbour q
//! whose mirror image across p is on p's chart averages with it to p's value plus a
//! second-order term; one without (p next to its chart's edge) tilts p's value by the slope,
//! which is steep where a surface stands near: at a contact, the first texels' light would be
//! averaged with the darker light further out (in a right-angled corner R_p is about 4.7 times
//! the distance to the wall). So the filter weighs that predicted change, l_p·‖x_q − x_p‖/R_p,
//! against the texel's noise the way it weighs a luminance difference: where the noise is
//! larger the neighbour still helps, where it is smaller it is dropped. At a chart edge in the
//! open, R_p is infinite and the filter is unchanged.

use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::bvh::World;
use crate::sampling::{CosinePattern, Stream, purpose};
use crate::texels::Texels;
use crate::texels::lookup::texel_areas;
use crate::unwrap::Atlas;

/// Rays per texel.
pub const RAYS: u32 = 8;

/// Each texel's world position (lifted like its samples) and unit normal, and its world size
/// 1/density: where the reach rays start.
pub struct TexelFrames {
    pub position: Vec<Vec3>,
    pub normal: Vec<Vec3>,
    pub size: Vec<f32>,
}

impl TexelFrames {
    pub fn new(texels: &Texels, atlas: &Atlas) -> Self {
        TexelFrames {
            position: texels.resolve(&texels.position),
            normal: texels
                .resolve(&texels.normal)
                .into_iter()
                .map(|n| n.normalize_or_zero())
                .collect(),
            size: texel_areas(atlas, texels).into_iter().map(f32::sqrt).collect(),
        }
    }
}

/// Every texel's reach rays, traced once (on first use) out to the farthest footprint a bake
/// needs, for every pass that reads R_p: the bounces' gap test (2 texels) and the denoiser's
/// guide (its whole footprint). A hit beyond a nearer footprint is what a ray that stopped
/// there would have missed, so each gets the R_p its own rays would give, bit for bit.
pub struct ReachRays<'a> {
    world: World<'a>,
    texels: &'a Texels,
    atlas: &'a Atlas,
    seed: u64,
    /// The farthest footprint, in texel sizes.
    texels_out: f32,
    traced: OnceLock<(TexelFrames, Vec<[f32; RAYS as usize]>)>,
}

impl<'a> ReachRays<'a> {
    pub fn new(world: World<'a>, texels: &'a Texels, atlas: &'a Atlas, seed: u64, texels_out: f32) -> Self {
        ReachRays {
            world,
            texels,
            atlas,
            seed,
            texels_out,
            traced: OnceLock::new(),
        }
    }

    fn traced(&self) -> &(TexelFrames, Vec<[f32; RAYS as usize]>) {
        self.traced.get_or_init(|| {
            let frames = TexelFrames::new(self.texels, self.atlas);
            let footprint: Vec<f32> = frames.size.iter().map(|s| self.texels_out * s).collect();
            let hits = hit_distances(
                self.world,
                &frames.position,
                &frames.normal,
                &footprint,
                self.texels.epsilon,
                self.seed,
            );
            (frames, hits)
        })
    }

    /// The texels whose rays these are, and their atlas.
    pub fn texels(&self) -> &'a Texels {
        self.texels
    }

    pub fn atlas(&self) -> &'a Atlas {
        self.atlas
    }

    /// Where the rays start (tracing them if no pass has yet).
    pub fn frames(&self) -> &TexelFrames {
        &self.traced().0
    }

    /// R_p per texel from the hits within `texels_out` texel sizes (at most the traced
    /// footprint); `f32::INFINITY` where none is.
    pub fn harmonic(&self, texels_out: f32) -> Vec<f32> {
        assert!(
            texels_out <= self.texels_out,
            "reach rays stop at {} texels",
            self.texels_out
        );
        let (frames, hits) = self.traced();
        let epsilon = self.texels.epsilon;
        hits.par_iter()
            .zip(&frames.size)
            .with_min_len(4096)
            .map(|(d, s)| {
                let footprint = texels_out * s;
                // A closest-hit query stops short of t_max: a hit counts below it.
                let inverse: f32 = d.iter().filter(|&&t| t < footprint).map(|t| 1.0 / t.max(epsilon)).sum();
                if inverse > 0.0 {
                    RAYS as f32 / inverse
                } else {
                    f32::INFINITY
                }
            })
            .collect()
    }
}

/// Per texel at `position` facing `normal`, each reach ray's distance to the nearest surface
/// within `footprint` (world units, per texel): `f32::INFINITY` for a miss.
fn hit_distances(
    world: World,
    position: &[Vec3],
    normal: &[Vec3],
    footprint: &[f32],
    epsilon: f32,
    seed: u64,
) -> Vec<[f32; RAYS as usize]> {
    let pattern = CosinePattern::r2(RAYS);
    (0..position.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|t| {
            let mut d = [f32::INFINITY; RAYS as usize];
            let n = normal[t];
            if n == Vec3::ZERO {
                return d;
            }
            let stream = Stream::new(seed, purpose::FILTER_REACH, 0, t as u32);
            let shift = Vec2::new(stream.get(0, 0), stream.get(0, 1));
            let (a, b) = n.any_orthonormal_pair();
            for (d, dir) in d.iter_mut().zip(pattern.directions([a, b, n], shift)) {
                if let Some(hit) = world.bvh.closest_beyond(position[t], dir, epsilon, footprint[t]) {
                    *d = hit.t;
                }
            }
            d
        })
        .collect()
}
