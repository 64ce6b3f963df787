//! The flux of a flat emitter's view ([physics](crate::physics), "Emissive surfaces"): one RSM
//! per emitting side, drawn from its centroid, whose pixels carry the whole surface's light
//! instead of a point's:
//!
//!   Φ_p = ρ_p · E_u(x_p) · A_p,  A_p = Δω_p·d²/|n_p·ω_p|,
//!
//! E_u the unoccluded irradiance by Lambert's formula (`direct::area::unshadowed`), exact at
//! any distance, so a surface a millimetre from the panel gets its πL and not a point light's
//! 1/d². Visibility is the centroid's: a surface the view sees is lit from the whole panel, one
//! it does not see gets nothing; in a penumbra the two errors have opposite signs. A point
//! light's view (`Point`) would over-light every surface nearer than a few panel widths, which
//! is why emitters used to be split into up to 64 virtual lights of their own RSMs.

use rayon::prelude::*;

use super::RsmImage;
use crate::direct::area::unshadowed;
use crate::scene::Scene;
use crate::scene::emitter::Emitter;

/// Rewrites the flux of `images`, drawn for a view of `em`, as Φ_p = ρ_p·E_u(x_p)·A_p.
/// The pixels change on the host, so any device copy is dropped.
pub fn relight(scene: &Scene, em: &Emitter, images: &mut [RsmImage]) {
    for img in images {
        img.on_device = None;
        let face = img.face;
        img.pixels
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(k, p)| {
                // Empty pixels, back faces of single-sided surfaces and black surfaces stay dark.
                if p.is_empty() || p.flux == glam::Vec3::ZERO {
                    return;
                }
                // The footprint is perpendicular to the ray; the surface's area is larger by 1/cos.
                // The pixel's exact ray, not the direction to its hit point: at grazing incidence
                // a rasterizer's depth error would move cos by percents.
                let (i, j) = (k as u32 % face.size, k as u32 / face.size);
                let (_, ray) = face.ray(i as f32 + 0.5, j as f32 + 0.5);
                let cos = p.normal.dot(ray).abs().max(1e-4);
                let Some(e) = unshadowed(scene, em, p.position, p.normal) else {
                    return;
                };
                p.flux = p.albedo * e * (p.footprint / cos);
            });
    }
}
