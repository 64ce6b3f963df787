//! Lightmap pages as OpenEXR: R,G,B (combined irradiance, lux), direct.R/G/B, indirect.R/G/B and
//! A (coverage). Row 0 is v = 0: texel (x, y) is uv ((x + ½)/W, (y + ½)/H).

use std::collections::BTreeMap;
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

/// The sample type of a page's channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExrFormat {
    Half,
    Float,
}

/// How a page is stored, and why: half floats unless a value would overflow them.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Storage {
    pub format: ExrFormat,
    /// The page's largest channel value.
    pub max: f32,
    /// Covered texels with a non-zero channel below half's normal range (stored with less
    /// precision, or as zero), when the page is half.
    pub subnormal_texels: usize,
    /// Of those, the texels with such a channel above the page's noise floor (`quality::noise_floor`),
    /// where half's lost precision could show.
    #[serde(default)]
    pub subnormal_above_floor: usize,
}

/// Chooses the representation that holds every value of `page`: half floats, unless
/// `force_float` or a value beyond `HALF_MAX` (direct sunlight reaches 120 000 lx) needs f32.
pub fn storage_for(page: &Page, force_float: bool, target_error: f32) -> Storage {
    let max = (0..page.direct.len())
        .flat_map(|i| [page.combined(i), page.direct[i], page.indirect[i]])
        .map(|v| v.max_element())
        .fold(0.0f32, f32::max);
    let float = force_float || max > HALF_MAX;
    // Texels with a channel in (low, HALF_MIN_NORMAL), on a half page.
    let count_above = |low: f32| {
        if float {
            return 0;
        }
        (0..page.direct.len())
            .filter(|&i| page.coverage[i] > 0.0)
            .filter(|&i| {
                [page.combined(i), page.direct[i], page.indirect[i]]
                    .iter()
                    .any(|v| (0..3).any(|k| v[k] > low && v[k] < HALF_MIN_NORMAL))
            })
            .count()
    };
    Storage {
        format: if float { ExrFormat::Float } else { ExrFormat::Half },
        max,
        subnormal_texels: count_above(0.0),
        subnormal_above_floor: count_above(crate::quality::noise_floor(max, target_error)),
    }
}

/// Every page's storage, and the warnings a user should see: a page written as f32 because
/// half would overflow, and half pages where over 1% of the `texels` lose precision below
/// half's normal range above the page's noise floor. Texels near black beside bright light are
/// no loss (an engine shows them black either way); a dim page in the wrong units is.
pub fn plan_storage(
    pages: &[Page],
    force_float: bool,
    texels: usize,
    target_error: f32,
) -> (Vec<Storage>, Vec<String>) {
    let storage: Vec<Storage> = pages
        .iter()
        .map(|p| storage_for(p, force_float, target_error))
        .collect();
    let mut warnings = Vec::new();
    for (p, s) in storage.iter().enumerate() {
        if s.format == ExrFormat::Float && !force_float {
            warnings.push(format!(
                "page {p} holds values up to {:.0} lx, beyond half float's {HALF_MAX}; its EXR is written as 32-bit float",
                s.max
            ));
        }
        if s.subnormal_above_floor * 100 > texels {
            warnings.push(format!(
                "page {p}: {} covered texels have values below {HALF_MIN_NORMAL:.1e} lx that show beside the page's brightest ({:.2e} lx), which half floats keep with reduced precision; pass --exr-float, or check the scene's light units",
                s.subnormal_above_floor, s.max
            ));
        }
    }
    (storage, warnings)
}

/// An EXR's channels by name, each as stored (half or float, read as f32).
pub struct Channels {
    pub width: u32,
    pub height: u32,
    pub data: BTreeMap<String, Vec<f32>>,
}

impl Channels {
    /// A page's channels as lightbake writes them: R,G,B (combined), direct.R/G/B,
    /// indirect.R/G/B and A (coverage).
    pub fn of_page(page: &Page) -> Self {
        let combined: Vec<Vec3> = (0..page.direct.len()).map(|i| page.combined(i)).collect();
        let mut data = BTreeMap::new();
        for (prefix, layer) in [
            ("", &combined),
            ("direct.", &page.direct),
            ("indirect.", &page.indirect),
        ] {
            for (k, c) in ["R", "G", "B"].iter().enumerate() {
                data.insert(format!("{prefix}{c}"), layer.iter().map(|v| v[k]).collect());
            }
        }
        for (k, layer) in page.bounce_layers.iter().enumerate() {
            for (c, name) in ["R", "G", "B"].iter().enumerate() {
                data.insert(format!("bounce{}.{name}", k + 1), layer.iter().map(|v| v[c]).collect());
            }
        }
        data.insert("A".to_string(), page.coverage.clone());
        Channels {
            width: page.width,
            height: page.height,
            data,
        }
    }

    /// The page these channels hold (the direct and indirect layers and coverage; R,G,B is
    /// their sum). `path` names the file in errors.
    pub fn to_page(&self, path: &Path) -> Result<Page> {
        let get = |name: &str| {
            self.data
                .get(name)
                .ok_or_else(|| BakeError::input(path, format!("EXR has no channel {name}")))
        };
        let mut page = Page::new(self.width, self.height);
        for (prefix, layer) in [("direct.", &mut page.direct), ("indirect.", &mut page.indirect)] {
            for (k, c) in ["R", "G", "B"].iter().enumerate() {
                for (d, s) in layer.iter_mut().zip(get(&format!("{prefix}{c}"))?) {
                    d[k] = *s;
                }
            }
        }
        page.coverage = get("A")?.clone();
        Ok(page)
    }
}

/// Writes one page.
pub fn write_page(path: &Path, page: &Page, float: bool) -> Result<()> {
    let channels: Vec<AnyChannel<FlatSamples>> = Channels::of_page(page)
        .data
        .into_iter()
        .map(|(name, values)| channel(&name, values, float))
        .collect();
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

/// Reads every channel of the first layer of an EXR.
pub fn read_channels(path: &Path) -> Result<Channels> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| BakeError::input(path, format!("cannot read EXR: {e}")))?;
    let layer = &image.layer_data;
    let data = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    Ok(Channels {
        width: layer.size.width() as u32,
        height: layer.size.height() as u32,
        data,
    })
}

/// Reads a page written by `write_page` (or any EXR with those channels).
pub fn read_page(path: &Path) -> Result<Page> {
    read_channels(path)?.to_page(path)
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;

    /// A page whose covered texels are `dim` but for one at `bright`.
    fn page(dim: f32, bright: f32) -> Page {
        let mut p = Page::new(16, 16);
        p.coverage.fill(1.0);
        p.direct.fill(Vec3::splat(dim));
        p.direct[0] = Vec3::splat(bright);
        p
    }

    /// Texels below half's normal range beside bright light cannot show, and warn of nothing;
    /// on a page whose light is all that dim they are the page, and the warning names the fix.
    #[test]
    fn the_half_precision_warning_is_raised_only_where_it_can_show() {
        let (_, quiet) = plan_storage(&[page(1e-5, 1000.0)], false, 256, 0.05);
        assert!(quiet.is_empty(), "{quiet:?}");
        let (storage, loud) = plan_storage(&[page(3e-5, 2e-3)], false, 256, 0.05);
        assert_eq!(storage[0].subnormal_above_floor, 255);
        assert!(loud.len() == 1 && loud[0].contains("--exr-float"), "{loud:?}");
        // Both count every such texel for bake.json.
        assert_eq!(
            plan_storage(&[page(1e-5, 1000.0)], false, 256, 0.05).0[0].subnormal_texels,
            255
        );
    }
}
