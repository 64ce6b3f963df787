//! 8-bit sRGB preview copies of lightmap pages for engines that want an LDR texture: the texel
//! value times `scale` is the combined irradiance in lux (MOZ_lightmap's `intensity`).

use std::path::Path;

use crate::error::{BakeError, Result};
use crate::post::Page;
use crate::scene::texture::linear_to_srgb;

/// The normalising scale of a page: its largest combined channel value over filled texels.
pub fn page_scale(page: &Page) -> f32 {
    let m = (0..page.direct.len())
        .map(|i| page.combined(i).max_element())
        .fold(0.0f32, f32::max);
    if m > 0.0 && m.is_finite() { m } else { 1.0 }
}

pub fn write_page(path: &Path, page: &Page, scale: f32) -> Result<()> {
    let mut img = image::RgbImage::new(page.width, page.height);
    for (i, px) in img.pixels_mut().enumerate() {
        let c = page.combined(i) / scale;
        for k in 0..3 {
            px[k] = (linear_to_srgb(c[k].clamp(0.0, 1.0)) * 255.0).round() as u8;
        }
    }
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| BakeError::output(path, format!("cannot write PNG: {e}")))
}
