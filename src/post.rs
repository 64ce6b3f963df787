//! Post-processing passes on lightmap pages. Dilation spreads covered texels into the padding, so
//! bilinear filtering and mipmapping at chart borders never read empty texels.

use glam::Vec3;

use crate::texels::Texels;

/// A lightmap page: per-texel irradiance layers and coverage.
#[derive(Clone, Debug)]
pub struct Page {
    pub width: u32,
    pub height: u32,
    pub direct: Vec<Vec3>,
    pub indirect: Vec<Vec3>,
    /// 1 where a texel lies on geometry, 0 in padding or empty space.
    pub coverage: Vec<f32>,
    /// With `--bounce-layers`, each bounce's part of `indirect` (bounce 1 first); else empty.
    pub bounce_layers: Vec<Vec<Vec3>>,
    /// True where a value lies: covered texels and those dilation filled.
    pub filled: Vec<bool>,
}

impl Page {
    pub fn new(width: u32, height: u32) -> Self {
        let n = (width * height) as usize;
        Page {
            width,
            height,
            direct: vec![Vec3::ZERO; n],
            indirect: vec![Vec3::ZERO; n],
            coverage: vec![0.0; n],
            bounce_layers: Vec::new(),
            filled: vec![false; n],
        }
    }

    pub fn combined(&self, i: usize) -> Vec3 {
        self.direct[i] + self.indirect[i]
    }
}

/// Dilates covered texels outwards by `iterations` rings: each empty texel next to filled ones
/// (8-neighbourhood) takes their mean. Coverage stays 0 on dilated texels.
pub fn dilate(page: &mut Page, iterations: u32) {
    let (w, h) = (page.width as i64, page.height as i64);
    let layers = page.bounce_layers.len();
    let mut filled: Vec<bool> = page.coverage.iter().map(|&c| c > 0.0).collect();
    for _ in 0..iterations {
        let mut updates = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                if filled[i] {
                    continue;
                }
                let (mut d, mut ind, mut n) = (Vec3::ZERO, Vec3::ZERO, 0u32);
                let mut bounce = vec![Vec3::ZERO; layers];
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (x + dx, y + dy);
                        if (dx, dy) == (0, 0) || nx < 0 || ny < 0 || nx >= w || ny >= h {
                            continue;
                        }
                        let j = (ny * w + nx) as usize;
                        if filled[j] {
                            d += page.direct[j];
                            ind += page.indirect[j];
                            for (b, layer) in bounce.iter_mut().zip(&page.bounce_layers) {
                                *b += layer[j];
                            }
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    let k = n as f32;
                    updates.push((i, d / k, ind / k, bounce.into_iter().map(|b| b / k).collect::<Vec<_>>()));
                }
            }
        }
        if updates.is_empty() {
            break;
        }
        for (i, d, ind, bounce) in updates {
            page.direct[i] = d;
            page.indirect[i] = ind;
            for (layer, b) in page.bounce_layers.iter_mut().zip(bounce) {
                layer[i] = b;
            }
            filled[i] = true;
        }
    }
    page.filled = filled;
}

/// Lays per-texel values onto pages and dilates them `dilation` rings into the padding;
/// `layers` (per bounce, per texel) become each page's bounce layers.
pub fn build_pages(texels: &Texels, d: &[Vec3], ind: &[Vec3], layers: &[Vec<Vec3>], dilation: u32) -> Vec<Page> {
    let mut pages: Vec<Page> = (0..texels.page_count)
        .map(|_| {
            let mut p = Page::new(texels.width, texels.height);
            p.bounce_layers = vec![vec![Vec3::ZERO; p.direct.len()]; layers.len()];
            p
        })
        .collect();
    for i in 0..texels.texel_count() {
        let page = &mut pages[texels.page[i] as usize];
        let px = texels.pixel[i] as usize;
        page.direct[px] = d[i];
        page.indirect[px] = ind[i];
        page.coverage[px] = 1.0;
        for (layer, values) in page.bounce_layers.iter_mut().zip(layers) {
            layer[px] = values[i];
        }
    }
    for page in &mut pages {
        dilate(page, dilation);
    }
    pages
}

/// Sets every channel of every layer that is negative or not finite to zero (the unbiased
/// estimators' per-texel noise can dip below zero; a NaN would be a bug, and an engine shows
/// either as a black or NaN spot); returns the number of page texels changed.
pub fn clamp_to_valid(pages: &mut [Page]) -> usize {
    let mut changed = 0;
    for page in pages.iter_mut() {
        let mut hit = vec![false; page.direct.len()];
        let layers = [&mut page.direct, &mut page.indirect]
            .into_iter()
            .chain(page.bounce_layers.iter_mut());
        for layer in layers {
            for (v, h) in layer.iter_mut().zip(&mut hit) {
                let bad = v.cmplt(Vec3::ZERO) | !v.is_finite_mask();
                if bad.any() {
                    *v = Vec3::select(bad, Vec3::ZERO, *v);
                    *h = true;
                }
            }
        }
        changed += hit.iter().filter(|h| **h).count();
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dilation_fills_rings_and_keeps_coverage() {
        let mut p = Page::new(7, 7);
        p.coverage[3 * 7 + 3] = 1.0;
        p.direct[3 * 7 + 3] = Vec3::splat(2.0);
        dilate(&mut p, 2);
        assert_eq!(p.direct[3 * 7 + 5], Vec3::splat(2.0));
        assert_eq!(p.direct[7 + 1], Vec3::splat(2.0));
        assert_eq!(p.direct[0], Vec3::ZERO, "third ring stays empty");
        assert_eq!(p.coverage.iter().filter(|&&c| c > 0.0).count(), 1);
    }

    /// Negative and non-finite channels become zero, the rest stay, and the count is of texels.
    #[test]
    fn invalid_light_is_set_to_zero_and_counted() {
        let mut p = Page::new(2, 2);
        p.direct = vec![Vec3::new(-1.0, 2.0, 3.0), Vec3::ONE, Vec3::splat(f32::NAN), Vec3::ONE];
        p.indirect = vec![Vec3::ONE, Vec3::new(0.0, f32::INFINITY, 1.0), Vec3::ZERO, Vec3::ONE];
        let mut pages = [p];
        assert_eq!(clamp_to_valid(&mut pages), 3);
        assert_eq!(pages[0].direct[0], Vec3::new(0.0, 2.0, 3.0));
        assert_eq!(pages[0].indirect[1], Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(pages[0].direct[2], Vec3::ZERO);
        assert_eq!(pages[0].direct[3], Vec3::ONE);
        assert_eq!(clamp_to_valid(&mut pages), 0);
    }
}
