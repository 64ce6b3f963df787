//! An RSM pixel as the light the gather sums.

use std::f32::consts::PI;

use glam::Vec3;

/// An RSM pixel as a light: a small diffuse emitter, laid out for the gather loops with its
/// flux pre-divided by π (`rsm-full`, `vpl` and the near field read it; the polar pattern
/// reads it packed, `packed::PackedFace`).
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(super) struct PixelLight {
    pub position: Vec3,
    pub normal: Vec3,
    pub flux_over_pi: Vec3,
    /// A_p/π: the pixel's area on its surface over π, the disc that bounds the near field.
    pub disc: f32,
}

impl PixelLight {
    pub fn from_pixel(face: &crate::rsm::RsmFace, p: &crate::rsm::RsmPixel) -> Self {
        PixelLight {
            position: p.position,
            normal: p.normal,
            flux_over_pi: p.flux / PI,
            disc: face.disc(p),
        }
    }

    /// The same light with its flux times `share`.
    pub fn escaping(self, share: f32) -> Self {
        PixelLight {
            flux_over_pi: self.flux_over_pi * share,
            ..self
        }
    }
}
