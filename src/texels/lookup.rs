//! Finding texels on a page: the texel under a page pixel or a lightmap point, and the
//! bilinear blend of the four nearest texels of one chart (texels of other charts, and empty
//! ones, are left out and the weights renormalised, so light never bleeds across a seam).

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::Texels;
use crate::unwrap::Atlas;

/// Texel of every page pixel (`u32::MAX` where no texel lies), for lookups at ray hits.
pub struct LightmapLookup {
    width: u32,
    height: u32,
    texel: Vec<u32>,
}

impl LightmapLookup {
    /// The texel of every page pixel, pages one after another (what the GPU half reads).
    pub fn texels(&self) -> &[u32] {
        &self.texel
    }
}

impl LightmapLookup {
    pub fn new(texels: &Texels) -> Self {
        let (w, h) = (texels.width, texels.height);
        let mut texel = vec![u32::MAX; (w * h * texels.page_count) as usize];
        for i in 0..texels.texel_count() {
            texel[(texels.page[i] * w * h + texels.pixel[i]) as usize] = i as u32;
        }
        LightmapLookup {
            width: w,
            height: h,
            texel,
        }
    }

    /// The texel at pixel (x, y) of `page`, `None` outside the page or where no texel lies.
    pub fn texel(&self, page: u32, x: i64, y: i64) -> Option<usize> {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return None;
        }
        let t =
            self.texel[(page * self.width * self.height) as usize + (y as usize) * self.width as usize + x as usize];
        (t != u32::MAX).then_some(t as usize)
    }

    /// The texel at pixel index `pixel` (y·width + x) of `page`, `None` where no texel lies.
    pub fn texel_of_pixel(&self, page: u32, pixel: u32) -> Option<usize> {
        let t = self.texel[(page * self.width * self.height + pixel) as usize];
        (t != u32::MAX).then_some(t as usize)
    }

    /// The texel under lightmap point `uv` of `page`.
    pub fn at(&self, page: u32, uv: Vec2) -> Option<usize> {
        let x = ((uv.x * self.width as f32) as i64).clamp(0, self.width as i64 - 1) as u32;
        let y = ((uv.y * self.height as f32) as i64).clamp(0, self.height as i64 - 1) as u32;
        let t = self.texel[(page * self.width * self.height + y * self.width + x) as usize];
        (t != u32::MAX).then_some(t as usize)
    }
}

/// One face's values laid out on the pages, each pixel with its texel's chart, so a bilinear
/// lookup's four taps read two neighbouring pairs of pixels instead of a texel index, a
/// chart and a value each (random reads that made up a fifth of a bounce).
pub struct PageImage {
    width: u32,
    height: u32,
    pixels: Vec<ImagePixel>,
}

/// A texel's value and chart (`u32::MAX`: no texel), 16 bytes.
#[derive(Clone, Copy)]
#[repr(C, align(16))]
struct ImagePixel {
    value: [f32; 3],
    chart: u32,
}

impl LightmapLookup {
    /// `value` of every texel on its page pixel.
    pub fn image(&self, texels: &Texels, value: impl Fn(usize) -> Vec3 + Sync) -> PageImage {
        let pixels = self
            .texel
            .par_iter()
            .with_min_len(4096)
            .map(|&t| match t {
                u32::MAX => ImagePixel {
                    value: [0.0; 3],
                    chart: u32::MAX,
                },
                t => ImagePixel {
                    value: value(t as usize).to_array(),
                    chart: texels.chart[t as usize],
                },
            })
            .collect();
        PageImage {
            width: self.width,
            height: self.height,
            pixels,
        }
    }
}

/// Where a bilinear read of a page image falls: its point, its first tap's pixel and the
/// weights' fractions.
#[derive(Clone, Copy, Debug)]
pub struct Taps {
    uv: Vec2,
    page: u32,
    /// The tap at (x0, y0) and its neighbours at +1 in x and y.
    x0: i64,
    y0: i64,
    fx: f32,
    fy: f32,
}

impl PageImage {
    /// The four taps a bilinear read at lightmap point `uv` of `page` blends.
    #[inline(always)]
    pub fn taps(&self, page: u32, uv: Vec2) -> Taps {
        let p = Vec2::new(uv.x * self.width as f32 - 0.5, uv.y * self.height as f32 - 0.5);
        // floor(p) for p ≥ −1 without libm's floorf (uv lies in [0, 1], so p ≥ −0.5).
        let floor = |v: f32| if v < 0.0 { -1.0 } else { (v as i64) as f32 };
        let (x0, y0) = (floor(p.x), floor(p.y));
        Taps {
            uv,
            page,
            x0: x0 as i64,
            y0: y0 as i64,
            fx: p.x - x0,
            fy: p.y - y0,
        }
    }

    /// Asks the cache for the two pixel rows `taps` reads; loads nothing.
    #[inline(always)]
    pub fn prefetch(&self, taps: &Taps) {
        #[cfg(target_arch = "x86_64")]
        {
            let (w, h) = (self.width as i64, self.height as i64);
            let (x, y) = (taps.x0.clamp(0, w - 1) as usize, taps.y0.clamp(0, h - 1) as usize);
            let at = (taps.page * self.width * self.height) as usize + y * self.width as usize + x;
            let below = (at + self.width as usize).min(self.pixels.len() - 1);
            for a in [at, below] {
                // SAFETY: a prefetch loads nothing, and `a` lies inside the pixels.
                unsafe {
                    std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                        self.pixels.as_ptr().add(a).cast(),
                    )
                };
            }
        }
    }

    /// The value at `taps`' point, blended bilinearly over the texels of `chart` among the
    /// four nearest; the texel under the point when none of them is in the chart.
    #[inline(always)]
    pub fn read(&self, taps: &Taps, chart: u32) -> Vec3 {
        let Taps {
            uv,
            page,
            x0,
            y0,
            fx,
            fy,
        } = *taps;
        let base = (page * self.width * self.height) as usize;
        let (width, height) = (self.width as i64, self.height as i64);
        // All four taps on the page (nearly every read): no bounds to test per tap.
        let inside = x0 >= 0 && y0 >= 0 && x0 + 1 < width && y0 + 1 < height;
        let mut sum = Vec3::ZERO;
        let mut weight = 0.0;
        for (dx, dy, w) in [
            (0, 0, (1.0 - fx) * (1.0 - fy)),
            (1, 0, fx * (1.0 - fy)),
            (0, 1, (1.0 - fx) * fy),
            (1, 1, fx * fy),
        ] {
            let (x, y) = (x0 + dx, y0 + dy);
            if !inside && (x < 0 || y < 0 || x >= width || y >= height) {
                continue;
            }
            let px = &self.pixels[base + (y as usize) * self.width as usize + x as usize];
            // A texel outside the chart weighs nothing (a zero weight adds nothing).
            let w = if px.chart == chart { w } else { 0.0 };
            sum += w * Vec3::from_array(px.value);
            weight += w;
        }
        if weight > 0.0 {
            return sum / weight;
        }
        self.under(base, uv)
    }

    /// The value of the texel under `uv` on the page at `base`, where no tap is in the chart.
    #[cold]
    fn under(&self, base: usize, uv: Vec2) -> Vec3 {
        let x = ((uv.x * self.width as f32) as i64).clamp(0, self.width as i64 - 1) as usize;
        let y = ((uv.y * self.height as f32) as i64).clamp(0, self.height as i64 - 1) as usize;
        let px = &self.pixels[base + y * self.width as usize + x];
        if px.chart == u32::MAX {
            Vec3::ZERO
        } else {
            Vec3::from_array(px.value)
        }
    }
}

/// World area of each texel (1 / density² of its instance).
pub fn texel_areas(atlas: &Atlas, texels: &Texels) -> Vec<f32> {
    (0..texels.texel_count())
        .map(|t| {
            let ia = &atlas.instances[texels.instance[t] as usize];
            let d = atlas.texels_per_metre * ia.density_scale;
            1.0 / (d * d).max(1e-30)
        })
        .collect()
}
