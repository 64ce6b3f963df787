//! Lightmap pages as OpenEXR: R,G,B (combined irradiance, lux), direct.R/G/B, indirect.R/G/B and
//! A (coverage). Row 0 is v = 0: texel (x, y) is uv ((x + ½)/W, (y + ½)/H).

use std::path::Path;

use exr::prelude::*;
use glam::Vec3;

use crate::error::{BakeError, Result};
use crate::post::Page;

fn channel(name: &str, values: Vec<f32>, float: bool) -> AnyChannel<FlatSamples> {
    let samples = if float {
        FlatSamples::F32(values)
    } else {
        FlatSamples::F16(values.into_iter().map(f16::from_f32).collect())
    };
    AnyChannel::new(name, samples)
}

/// Writes one page.
pub fn write_page(path: &Path, page: &Page, float: bool) -> Result<()> {
    let comp = |layer: &[Vec3], k: usize| layer.iter().map(|v| v[k]).collect::<Vec<f32>>();
    let combined: Vec<Vec3> = (0..page.direct.len()).map(|i| page.combined(i)).collect();
    let mut channels = Vec::new();
    for (prefix, layer) in [
        ("", &combined),
        ("direct.", &page.direct),
        ("indirect.", &page.indirect),
    ] {
        for (k, c) in ["R", "G", "B"].iter().enumerate() {
            channels.push(channel(&format!("{prefix}{c}"), comp(layer, k), float));
        }
    }
    channels.push(channel("A", page.coverage.clone(), float));
    let size = (page.width as usize, page.height as usize);
    let layer = Layer::new(
        size,
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_file(path)
        .map_err(|e| BakeError::output(path, format!("cannot write EXR: {e}")))
}

/// Reads a page written by `write_page` (or any EXR with those channels).
pub fn read_page(path: &Path) -> Result<Page> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| BakeError::input(path, format!("cannot read EXR: {e}")))?;
    let layer = &image.layer_data;
    let (w, h) = (layer.size.width() as u32, layer.size.height() as u32);
    let mut page = Page::new(w, h);
    let find = |name: &str| -> Option<Vec<f32>> {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .map(|c| c.sample_data.values_as_f32().collect())
    };
    for (prefix, is_direct) in [("direct.", true), ("indirect.", false)] {
        for (k, c) in ["R", "G", "B"].iter().enumerate() {
            let v = find(&format!("{prefix}{c}"))
                .ok_or_else(|| BakeError::input(path, format!("EXR has no channel {prefix}{c}")))?;
            let dst = if is_direct {
                &mut page.direct
            } else {
                &mut page.indirect
            };
            for (d, s) in dst.iter_mut().zip(v) {
                d[k] = s;
            }
        }
    }
    page.coverage = find("A").ok_or_else(|| BakeError::input(path, "EXR has no channel A"))?;
    Ok(page)
}
