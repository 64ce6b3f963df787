//! The peak memory a bake will hold, estimated once the atlas is known, and `--max-memory`'s
//! refusal of a bake over its limit before the costly passes.

use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::settings::BakeSettings;
use crate::unwrap::Atlas;

/// Bytes a bake of `scene` will hold at its peak, estimated once the atlas is known: texel
/// samples (seven vectors each, plus the claims of the rasterizer), the pages, and every RSM
/// (a cube per point light; 5 faces per side of a flat emitter, or per virtual light of any
/// other, at most 2 × 64 of them).
pub fn estimate_memory(scene: &Scene, atlas: &Atlas, settings: &BakeSettings) -> u64 {
    let page = atlas.width as u64 * atlas.height as u64;
    let texels = (page as f64 * atlas.page_count as f64 * atlas.utilization.clamp(0.05, 1.0) as f64 * 1.3) as u64;
    let samples = texels * (settings.supersample as u64).pow(2);
    // Seven vectors of the sample itself and nine of the passes (the gather's halves and
    // variance, the bounces' layers, the denoiser's guide), measured: 420 B a texel in all.
    let per_sample = 16 * 12 + 16;
    let pages = atlas.page_count as u64 * page * 7 * 4 * 2;
    let rsm_pixel = std::mem::size_of::<crate::rsm::RsmPixel>() as u64 + 40;
    let faces: u64 = scene.lights.len() as u64 * 6
        + scene
            .emitters
            .iter()
            .map(|e| {
                let sides = if e.two_sided { 2 } else { 1 };
                // Eighths of a face: a flat panel's view per side is 5 whole faces; 64
                // virtual lights per side keep 1/8 of a face's pixels each.
                if e.is_analytic(scene) && e.is_flat(scene) {
                    40 * sides
                } else {
                    320 * sides
                }
            })
            .sum::<u64>()
            / 8;
    let rsm = faces * (settings.rsm_size as u64).pow(2) * rsm_pixel;
    // The process itself: code, the allocator's arenas, thread stacks.
    let process = 20 << 20;
    process + samples * per_sample + texels * 32 + pages + rsm
}

/// Refuses a bake whose estimate exceeds `limit` bytes, naming what to lower.
pub fn check_memory(scene: &Scene, atlas: &Atlas, settings: &BakeSettings, limit: Option<u64>) -> Result<()> {
    let Some(limit) = limit else { return Ok(()) };
    let need = estimate_memory(scene, atlas, settings);
    if need <= limit {
        return Ok(());
    }
    Err(BakeError::setting(format!(
        "the bake needs about {} MiB (atlas {}×{} × {} page(s), RSMs of {}²), more than --max-memory {} MiB; lower --resolution, --supersample or --rsm-size",
        need >> 20,
        atlas.width,
        atlas.height,
        atlas.page_count,
        settings.rsm_size,
        limit >> 20
    )))
}
