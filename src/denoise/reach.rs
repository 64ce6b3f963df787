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

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::bvh::World;
use crate::sampling::{Stream, cosine_direction_in, purpose, r2, wrap_unit};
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

    /// R_p per texel, from rays that reach `texels_out` texel sizes.
    pub fn reach(&self, world: World, texels_out: f32, epsilon: f32, seed: u64) -> Vec<f32> {
        let footprint: Vec<f32> = self.size.iter().map(|s| texels_out * s).collect();
        harmonic_distances(world, &self.position, &self.normal, &footprint, epsilon, seed)
    }
}

/// R_p per texel at `position` facing `normal`, for a filter that reaches at most `footprint`
/// (world units, per texel); `f32::INFINITY` where no ray hits within it.
pub fn harmonic_distances(
    world: World,
    position: &[Vec3],
    normal: &[Vec3],
    footprint: &[f32],
    epsilon: f32,
    seed: u64,
) -> Vec<f32> {
    let pattern: Vec<Vec2> = (0..RAYS).map(|i| r2(i).into()).collect();
    (0..position.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|t| {
            let n = normal[t];
            if n == Vec3::ZERO {
                return f32::INFINITY;
            }
            let stream = Stream::new(seed, purpose::FILTER_REACH, 0, t as u32);
            let shift = Vec2::new(stream.get(0, 0), stream.get(0, 1));
            let (a, b) = n.any_orthonormal_pair();
            let mut inverse = 0.0f32;
            for p in &pattern {
                let u = Vec2::new(wrap_unit(p.x + shift.x), wrap_unit(p.y + shift.y));
                let dir = cosine_direction_in([a, b, n], u);
                if let Some(hit) = world.bvh.closest_beyond(position[t], dir, epsilon, footprint[t]) {
                    inverse += 1.0 / hit.t.max(epsilon);
                }
            }
            if inverse > 0.0 {
                RAYS as f32 / inverse
            } else {
                f32::INFINITY
            }
        })
        .collect()
}
