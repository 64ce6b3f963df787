//! Everything the bake writes: EXR and KTX2 pages, PNG copies, the patched glTF and bake.json. The only
//! module that writes a bake's files (a shard's are `shard::file`'s, through the same
//! `staging`); all writes go through a staging directory (see `staging`).

pub mod exr;
pub mod gltf;
pub mod ktx2;
pub mod manifest;
pub mod png;
pub mod staging;

use std::path::Path;

use crate::bake::Baked;
use crate::error::{BakeError, Result};
use crate::scene::sha256_hex;
use crate::settings::BakeSettings;

/// Whether `path` names a KTX2 page (else an EXR).
fn is_ktx2(path: &Path) -> bool {
    path.extension().is_some_and(|x| x.eq_ignore_ascii_case("ktx2"))
}

/// Reads a lightmap page, EXR or KTX2 (its E/π as the direct channel, times π).
pub fn read_page(path: &Path) -> Result<crate::post::Page> {
    if is_ktx2(path) {
        ktx2::read_page(path)
    } else {
        exr::read_page(path)
    }
}

/// A lightmap page's channels: an EXR's as stored, a KTX2's as `read_page` gives them.
pub fn read_channels(path: &Path) -> Result<exr::Channels> {
    if is_ktx2(path) {
        Ok(exr::Channels::of_page(&ktx2::read_page(path)?))
    } else {
        exr::read_channels(path)
    }
}

/// Writes a finished bake into `out_dir`, replacing what was there only on success.
pub fn write(baked: &Baked, settings: &BakeSettings, out_dir: &Path) -> Result<()> {
    let staging = staging::Staging::new(out_dir)?;
    let stem = &baked.scene.stem;
    let lm_dir = staging.path("lightmaps");
    std::fs::create_dir_all(&lm_dir).map_err(|e| BakeError::output(&lm_dir, e))?;
    let mut outputs = Vec::new();
    let mut page_refs = Vec::new();
    for (p, page) in baked.pages.iter().enumerate() {
        let png_rel = format!("lightmaps/{stem}-{p}.png");
        let exr_rel = settings.formats.exr.then(|| format!("lightmaps/{stem}-{p}.exr"));
        let ktx2_rel = settings.formats.ktx2.then(|| format!("lightmaps/{stem}-{p}.ktx2"));
        if let Some(rel) = &exr_rel {
            let float = baked.storage[p].format == exr::ExrFormat::Float;
            exr::write_page(&staging.path(rel), page, float)?;
        }
        if let Some(rel) = &ktx2_rel {
            ktx2::write_page(&staging.path(rel), page, settings.ktx2_codec)?;
        }
        let scale = png::page_scale(page);
        png::write_page(&staging.path(&png_rel), page, scale)?;
        page_refs.push(gltf::PageRef {
            png: png_rel.clone(),
            exr: exr_rel.clone(),
            ktx2: ktx2_rel.clone(),
            intensity: scale,
        });
        outputs.extend(exr_rel.into_iter().chain(ktx2_rel).chain([png_rel]));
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
