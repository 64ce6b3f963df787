//! `Scene` → `Atlas`: lightmap UVs for every mesh instance, on one or more pages.
//! `generate` unwraps with uvunwrap; `keep` takes TEXCOORD_1 as it is.

pub mod density;
pub mod generate;
mod keep;

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::scene::Scene;
use crate::settings::{BakeSettings, UvMode};

/// The lightmap layout of one mesh instance.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InstanceAtlas {
    /// Texel density relative to the atlas's `texels_per_metre` (the extras' lightmap scale
    /// times the minimum-chart boost).
    pub density_scale: f32,
    pub page: u32,
    /// For each output vertex, the instance vertex it was made from (uvunwrap's xref).
    pub xref: Vec<u32>,
    /// Page UV of each output vertex, in [0, 1]; (0, 0) is the corner of texel row 0, column 0.
    pub uv: Vec<Vec2>,
    /// Triangles over output vertices, in the glTF primitive's order and winding.
    pub triangles: Vec<[u32; 3]>,
    /// Chart of each triangle, unique over the whole atlas (`u32::MAX` for degenerate ones).
    pub triangle_chart: Vec<u32>,
    /// True when output vertices differ from the input ones (seams were split).
    pub remapped: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Atlas {
    pub width: u32,
    pub height: u32,
    pub page_count: u32,
    pub texels_per_metre: f32,
    pub padding: u32,
    pub chart_count: u32,
    pub utilization: f32,
    #[serde(skip)]
    pub instances: Vec<InstanceAtlas>,
    #[serde(skip)]
    pub warnings: Vec<String>,
}

impl InstanceAtlas {
    /// The page UV of triangle `t` at barycentrics `w` (over its corners in triangle order).
    pub fn uv_at(&self, t: usize, w: glam::Vec3) -> Vec2 {
        let [a, b, c] = self.triangles[t];
        w.x * self.uv[a as usize] + w.y * self.uv[b as usize] + w.z * self.uv[c as usize]
    }
}

impl Atlas {
    /// Triangle `t` of instance `i` in texel units on its page.
    pub fn texel_triangle(&self, i: usize, t: usize) -> [Vec2; 3] {
        let ia = &self.instances[i];
        let size = Vec2::new(self.width as f32, self.height as f32);
        let [a, b, c] = ia.triangles[t];
        [
            ia.uv[a as usize] * size,
            ia.uv[b as usize] * size,
            ia.uv[c as usize] * size,
        ]
    }
}

pub fn unwrap(scene: &Scene, settings: &BakeSettings) -> Result<Atlas> {
    let mut atlas = match settings.uv {
        UvMode::Generate => generate::generate(scene, settings, false)?,
        UvMode::Repack => generate::generate(scene, settings, true)?,
        UvMode::Keep => return keep::keep(scene, settings),
    };
    // BC6H codes 4×4 blocks, and WebGPU wants a block-compressed texture whole blocks wide.
    atlas.round_pages(settings.page_multiple());
    Ok(atlas)
}

impl Atlas {
    /// Pages grown to a multiple of `m` texels on each side, the UVs rescaled so that every
    /// chart keeps its texels.
    fn round_pages(&mut self, m: u32) {
        let (w, h) = (self.width.next_multiple_of(m), self.height.next_multiple_of(m));
        if (w, h) == (self.width, self.height) {
            return;
        }
        let s = Vec2::new(self.width as f32 / w as f32, self.height as f32 / h as f32);
        for uv in self.instances.iter_mut().flat_map(|ia| ia.uv.iter_mut()) {
            *uv *= s;
        }
        (self.width, self.height) = (w, h);
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::testing::{self, MeshData, SceneBuilder, SynthLight};

    /// A 1 m cube unwrapped at 20 texels per metre: every UV on the page, every chart's texel
    /// area its metric area × density², and the padding between charts kept.
    #[test]
    fn generated_charts_keep_density_and_padding() {
        let mut b = SceneBuilder::new();
        let m = b.material("grey", Vec3::splat(0.5), false);
        b.object("cube", MeshData::cuboid(Vec3::ZERO, Vec3::ONE, false), m);
        b.light(SynthLight::Directional {
            direction: Vec3::NEG_Y,
            illuminance: 1.0,
            color: Vec3::ONE,
        });
        let scene = testing::load_builder(&b, "cube.glb");
        let settings = BakeSettings {
            resolution: 128,
            texel_density: Some(20.0),
            padding: 2,
            ..BakeSettings::default()
        };
        let atlas = unwrap(&scene, &settings).unwrap();
        assert_eq!(atlas.page_count, 1);
        assert_eq!(atlas.texels_per_metre, 20.0);
        let ia = &atlas.instances[0];
        assert!(
            ia.uv
                .iter()
                .all(|uv| (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y))
        );
        let texel_area: f32 = (0..ia.triangles.len())
            .map(|t| {
                let [a, b, c] = atlas.texel_triangle(0, t);
                0.5 * (b - a).perp_dot(c - a).abs()
            })
            .sum();
        // Six 1 m² faces at 20 texels per metre.
        assert!((texel_area / (6.0 * 400.0) - 1.0).abs() < 0.02, "{texel_area} texels²");
        // Texels of different charts never touch: at least `padding` texels lie between them.
        let texels = crate::texels::rasterize(&scene, &atlas, 1);
        assert_eq!(texels.conflicts, 0);
        let w = atlas.width as usize;
        let mut chart = vec![u32::MAX; w * atlas.height as usize];
        for i in 0..texels.texel_count() {
            chart[texels.pixel[i] as usize] = texels.chart[i];
        }
        for (p, &c) in chart.iter().enumerate() {
            let (x, y) = (p % w, p / w);
            for (nx, ny) in [(x + 1, y), (x, y + 1)] {
                if let Some(&d) = chart.get(ny * w + nx).filter(|_| nx < w)
                    && c != u32::MAX
                    && d != u32::MAX
                {
                    assert_eq!(c, d, "charts {c} and {d} touch at ({x}, {y})");
                }
            }
        }
    }
}
