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
//!
//! Two corrections: at grazing incidence A_p is capped at the length r_e (the distance to the
//! emitter) over which E_u stays what the sample says, and Φ_p is multiplied by 1 − F, F the
//! share of the reflected light that falls back on the emitter (F = E_u/(π·L)).

use rayon::prelude::*;

use super::RsmImage;
use crate::direct::area::form_factor;
use crate::scene::Scene;
use crate::scene::emitter::Emitter;

/// Rewrites the flux of `images`, drawn for a view of `em`, as Φ_p = ρ_p·E_u(x_p)·A_p, and
/// records each pixel's escape 1 − F (`RsmImage::escape`). The pixels change on the host, so
/// any device copy is dropped.
pub fn relight(scene: &Scene, em: &Emitter, images: &mut [RsmImage]) {
    let inst = &scene.instances[em.instance as usize];
    let emissive = scene.materials[em.material as usize].emissive;
    for img in images {
        img.on_device = None;
        let face = img.face;
        let mut escape = vec![1.0f32; img.pixels.len()];
        img.pixels
            .par_iter_mut()
            .zip(escape.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(k, (p, escape))| {
                // Empty pixels, back faces of single-sided surfaces and black surfaces stay dark.
                if p.is_empty() || p.flux == glam::Vec3::ZERO {
                    return;
                }
                // The footprint is perpendicular to the ray; the surface's area is larger by 1/cos.
                // The pixel's exact ray, not the direction to its hit point: at grazing incidence
                // a rasterizer's depth error would move cos by percents.
                let (i, j) = (k as u32 % face.size, k as u32 / face.size);
                let (_, ray) = face.ray(i as f32 + 0.5, j as f32 + 0.5);
                let cos = p.normal.dot(ray).abs();
                let Some(f) = form_factor(scene, em, p.position, p.normal) else {
                    return;
                };
                let e = emissive * (std::f32::consts::PI * f);
                // Seen at grazing, the footprint stretches to √footprint/cos along the ray, but
                // E_u changes by its own size within the distance r_e to the emitter: the
                // sample stands for at most r_e of that length (a ceiling point just outside a
                // panel's rim, lit through the slit above it, must not speak for the metres of
                // dark ceiling the same pixel spans).
                let r_e = em.distance(inst, p.position);
                let stretch = cos.max(p.footprint.sqrt() / r_e.max(f32::MIN_POSITIVE)).max(1e-4);
                p.flux = p.albedo * e * (p.footprint / stretch);
                // F of what the surface reflects falls back on the emitter, which is opaque: it
                // reaches none of the receivers the gather serves (the emitter's own texels are
                // the reference's). In the gap between a panel and the ceiling F ≈ 1.
                *escape = (1.0 - f).clamp(0.0, 1.0);
            });
        img.escape = Some(escape);
    }
}

/// Σ luminance(Φ_p)·(1 − F_p) over `images`: the light a view sends to the receivers the
/// gather serves.
pub fn escaping_flux(images: &[RsmImage]) -> f64 {
    images
        .iter()
        .map(|img| {
            img.pixels
                .iter()
                .enumerate()
                .map(|(k, p)| crate::denoise::luminance(p.flux) as f64 * img.escape(k) as f64)
                .sum::<f64>()
        })
        .sum()
}
