//! `Scene` → `Atlas`: lightmap UVs for every mesh instance, on one or more pages.
//! `generate` unwraps with uvunwrap; `keep` takes TEXCOORD_1 as it is.

pub mod generate;
mod keep;

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::scene::Scene;
use crate::settings::{BakeSettings, UvMode};

/// The lightmap layout of one mesh instance.
#[derive(Clone, Debug)]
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
    match settings.uv {
        UvMode::Generate => generate::generate(scene, settings, false),
        UvMode::Repack => generate::generate(scene, settings, true),
        UvMode::Keep => keep::keep(scene, settings),
    }
}
