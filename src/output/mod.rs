//! Everything the bake writes: EXR pages, PNG copies, the patched glTF and bake.json. The only
//! module that writes a bake's files (a shard's are `shard::file`'s, through the same
//! `staging`); all writes go through a staging directory (see `staging`).

pub mod exr;
pub mod gltf;
pub mod manifest;
pub mod png;
pub mod staging;

use std::path::Path;

use crate::bake::Baked;
use crate::error::{BakeError, Result};
use crate::scene::sha256_hex;
use crate::settings::BakeSettings;

/// Writes a finished bake into `out_dir`, replacing what was there only on success.
pub fn write(baked: &Baked, settings: &BakeSettings, out_dir: &Path) -> Result<()> {
    let staging = staging::Staging::new(out_dir)?;
    let stem = &baked.scene.stem;
    let lm_dir = staging.path("lightmaps");
    std::fs::create_dir_all(&lm_dir).map_err(|e| BakeError::output(&lm_dir, e))?;
    let mut outputs = Vec::new();
    let mut page_refs = Vec::new();
    for (p, page) in baked.pages.iter().enumerate() {
        let exr_rel = format!("lightmaps/{stem}-{p}.exr");
        let png_rel = format!("lightmaps/{stem}-{p}.png");
        exr::write_page(
            &staging.path(&exr_rel),
            page,
            baked.storage[p].format == exr::ExrFormat::Float,
        )?;
        let scale = png::page_scale(page);
        png::write_page(&staging.path(&png_rel), page, scale)?;
        page_refs.push(gltf::PageRef {
            png: png_rel.clone(),
            exr: exr_rel.clone(),
            intensity: scale,
        });
        outputs.push(exr_rel);
        outputs.push(png_rel);
    }
    let patched = gltf::patch(&baked.scene, &baked.atlas, &page_refs, stem)?;
    let gltf_rel = format!("{stem}.gltf");
    let bin_rel = format!("{stem}.bin");
    for (rel, bytes) in [(&gltf_rel, &patched.json), (&bin_rel, &patched.bin)] {
        let path = staging.path(rel);
        std::fs::write(&path, bytes).map_err(|e| BakeError::output(&path, e))?;
    }
    outputs.push(gltf_rel);
    outputs.push(bin_rel);
    for (src, rel) in &patched.copies {
        let dst = staging.path(rel);
        if let Some(parent) = dst.parent() {
            std::fs::create_dir_all(parent).map_err(|e| BakeError::output(parent, e))?;
        }
        std::fs::copy(src, &dst).map_err(|e| BakeError::input(src, format!("cannot copy image: {e}")))?;
        outputs.push(rel.clone());
    }
    let mut hashed = Vec::new();
    for rel in &outputs {
        let path = staging.path(rel);
        let bytes = std::fs::read(&path).map_err(|e| BakeError::output(&path, e))?;
        hashed.push((rel.clone(), sha256_hex(&bytes)));
    }
    let manifest = manifest::Manifest::build(baked, settings, &hashed, &page_refs);
    let path = staging.path("bake.json");
    let text = serde_json::to_vec_pretty(&manifest).map_err(|e| BakeError::Internal(e.to_string()))?;
    std::fs::write(&path, text).map_err(|e| BakeError::output(&path, e))?;
    staging.commit()
}
