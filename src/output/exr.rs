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

/// The largest finite half float; a half channel turns anything above it into +∞.
pub const HALF_MAX: f32 = 65504.0;
/// The smallest positive normal half float; below it half keeps fewer than 11 significant bits.
pub const HALF_MIN_NORMAL: f32 = 6.103_515_6e-5;

/// How a page is stored, and why: half floats unless a value would overflow them.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Storage {
    /// `"half"` or `"float"`.
    pub format: &'static str,
    /// The page's largest channel value.
    pub max: f32,
    /// Covered texels with a non-zero channel below half's normal range (stored with less
    /// precision, or as zero), when the page is half.
    pub subnormal_texels: usize,
}

/// Chooses the representation that holds every value of `page`: half floats, unless
/// `force_float` or a value beyond `HALF_MAX` (direct sunlight reaches 120 000 lx) needs f32.
pub fn storage_for(page: &Page, force_float: bool) -> Storage {
    let max = (0..page.direct.len())
        .flat_map(|i| [page.combined(i), page.direct[i], page.indirect[i]])
        .map(|v| v.max_element())
        .fold(0.0f32, f32::max);
    let float = force_float || max > HALF_MAX;
    let subnormal_texels = if float {
        0
    } else {
        (0..page.direct.len())
            .filter(|&i| page.coverage[i] > 0.0)
            .filter(|&i| {
                [page.combined(i), page.direct[i], page.indirect[i]]
                    .iter()
                    .any(|v| (0..3).any(|k| v[k] > 0.0 && v[k] < HALF_MIN_NORMAL))
            })
            .count()
    };
    Storage {
        format: if float { "float" } else { "half" },
        max,
        subnormal_texels,
    }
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
