//! The peak memory a bake will hold, estimated once the atlas is known, and `--max-memory`'s
//! refusal of a bake over its limit before the costly passes.

use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::settings::{Backend, BakeSettings, Method, Quality};
use crate::unwrap::Atlas;

/// What a bake holds at its peak, part by part, in bytes (`estimate_memory`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Estimate {
    /// Code, the allocator's arenas, thread stacks.
    pub process: u64,
    /// Meshes, decoded textures and the BVH.
    pub scene: u64,
    /// Texel samples and what the passes keep per sample.
    pub texels: u64,
    /// The output pages.
    pub pages: u64,
    /// RSMs, where the estimator draws any.
    pub rsms: u64,
    /// The GPU driver's host memory, where a device may open.
    pub device: u64,
}

impl Estimate {
    pub fn total(&self) -> u64 {
        self.process + self.scene + self.texels + self.pages + self.rsms + self.device
    }
}

/// Bytes per texel sample at the peak, every pass's vectors together (the sample's seven,
/// the indirect light with its halves and variance, the bounces' lightmap and rays, the
/// denoiser's guide and layers), and `SOURCE_BYTES` more per direct source (its direct light,
/// kept by the shared passes, the lit texels and the bake, and its estimates while the pass
/// runs). Measured: on the default scene (one source) RSS grows by 506 B a sample from 168 k
/// to 701 k samples, on DepthOfFieldExample (five) by 610 B, the pages' 56 B a pixel set apart.
pub const SAMPLE_BYTES: u64 = 470;

/// Bytes per texel sample and direct source (`SAMPLE_BYTES`).
pub const SOURCE_BYTES: u64 = 36;

/// Bytes per texel sample of its footprint's points (`--footprint on`).
pub const FOOTPRINT_BYTES: u64 = (crate::texels::FOOTPRINT * 12) as u64;

/// Bytes per page pixel: seven f32 channels, held twice (the pages and their dilated copy).
pub const PAGE_PIXEL_BYTES: u64 = 7 * 4 * 2;

/// Host memory a GPU device takes when it opens: lavapipe's, measured (the default scene's
/// peak with `--backend auto` less `--backend cpu`: 57 MiB). Real drivers differ.
pub const DEVICE_BYTES: u64 = 57 << 20;

/// Bytes a bake of `scene` will hold at its peak, estimated once the atlas is known: the
/// process, the scene, the texel samples (`SAMPLE_BYTES` each), the pages, the RSMs the
/// estimator draws (a cube per point light; 5 faces per side of a flat emitter, or per
/// virtual light of any other, at most 2 × 64 of them) and a GPU device where one may open.
pub fn estimate_memory(scene: &Scene, atlas: &Atlas, settings: &BakeSettings, backend: Backend) -> Estimate {
    let page = atlas.width as u64 * atlas.height as u64;
    // Covered texels: the charts' share of the pages, which the atlas measured.
    let texels = (page as f64 * atlas.page_count as f64 * atlas.utilization.clamp(0.0, 1.0) as f64) as u64;
    let samples = texels * (settings.supersample as u64).pow(2);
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
    // `lightmap` under a fixed preset and the reference draw no RSM (`rsm-rays` draws them).
    let draws_rsms = !(settings.method == Method::Reference
        || (settings.method == Method::Lightmap && settings.quality != Quality::Auto));
    Estimate {
        process: 6 << 20,
        scene: scene_bytes(scene),
        texels: samples
            * (SAMPLE_BYTES
                + SOURCE_BYTES * (scene.lights.len() + scene.emitters.len()) as u64
                + if settings.footprint { FOOTPRINT_BYTES } else { 0 }),
        pages: atlas.page_count as u64 * page * PAGE_PIXEL_BYTES,
        rsms: if draws_rsms {
            faces * (settings.rsm_size as u64).pow(2) * rsm_pixel
        } else {
            0
        },
        device: if backend == Backend::Cpu { 0 } else { DEVICE_BYTES },
    }
}

/// Meshes (52 B a vertex: world and mesh positions, normal, two UVs; 16 B a triangle), the
/// BVH (about 100 B a triangle) and every texture once (12 B a texel decoded to linear
/// RGB, and the 4 B of the 8-bit image it was decoded from, which loading holds as well).
fn scene_bytes(scene: &Scene) -> u64 {
    let meshes: u64 = scene
        .instances
        .iter()
        .map(|i| i.positions.len() as u64 * 52 + i.triangles.len() as u64 * (16 + 100))
        .sum();
    let mut seen = std::collections::HashSet::new();
    let textures: u64 = scene
        .materials
        .iter()
        .flat_map(|m| [&m.base_color_texture, &m.emissive_texture])
        .flatten()
        .filter(|t| seen.insert(std::sync::Arc::as_ptr(&t.texture)))
        .map(|t| t.texture.texels.len() as u64 * 16)
        .sum();
    meshes + textures
}

/// The process's peak resident memory so far, in bytes (`None` where the OS does not say).
pub fn peak_resident() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: getrusage writes the struct it is given, which lives for the call.
        let ok = unsafe { libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()) } == 0;
        // SAFETY: zeroed is a valid rusage, and getrusage filled it on success.
        let usage = unsafe { usage.assume_init() };
        // ru_maxrss is in KiB on Linux, in bytes on macOS.
        let unit = if cfg!(target_os = "macos") { 1 } else { 1024 };
        ok.then(|| usage.ru_maxrss as u64 * unit)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Refuses a bake whose estimate exceeds `limit` bytes, naming what to lower.
pub fn check_memory(
    scene: &Scene,
    atlas: &Atlas,
    settings: &BakeSettings,
    options: (Option<u64>, Backend),
) -> Result<()> {
    let (limit, backend) = options;
    let Some(limit) = limit else { return Ok(()) };
    let need = estimate_memory(scene, atlas, settings, backend).total();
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
