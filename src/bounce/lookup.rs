//! Reading a lightmap at a ray hit: what the texel's face a ray hit receives (the lookup itself
//! is `texels::lookup`).

use glam::Vec3;

use crate::texels::Texels;
use crate::unwrap::Atlas;

/// Irradiance per texel of a bake, with the atlas and texels that find the texel a ray hits.
#[derive(Clone, Copy)]
pub struct TexelIrradiance<'a> {
    pub atlas: &'a Atlas,
    pub texels: &'a Texels,
    /// Per texel (not per sample), both faces together.
    pub irradiance: &'a [Vec3],
    /// Per texel, the back face's part; `None`: not kept apart (a hit reads both faces').
    pub back: Option<&'a [Vec3]>,
}

impl TexelIrradiance<'_> {
    /// What the face of texel `t` a ray hit receives: its front, or its back.
    pub fn face(&self, t: usize, back_face: bool) -> Vec3 {
        match (self.back, back_face) {
            (None, _) => self.irradiance[t],
            (Some(b), true) => b[t],
            (Some(b), false) => self.irradiance[t] - b[t],
        }
    }
}
