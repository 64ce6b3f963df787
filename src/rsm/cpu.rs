//! RSMs on the CPU: one BVH ray per pixel through its centre.
//! Φ_p = ρ_p·I(ω_p)·W(d)·Δω_p for point and spot lights, Φ_p = ρ_p·E⊥·A⊥ for directional ones.

use glam::Vec3;
use rayon::prelude::*;

use super::solid_angle::pixel_solid_angle;
use super::{Projection, RsmFace, RsmImage, RsmPixel, RsmRenderer};
use crate::bvh::SceneBvh;
use crate::error::Result;
use crate::light::Light;
use crate::scene::Scene;
use crate::settings::Hardware;

pub struct CpuRsmRenderer<'a> {
    pub bvh: &'a SceneBvh,
}

impl RsmRenderer for CpuRsmRenderer<'_> {
    fn hardware(&self) -> Hardware {
        Hardware::Cpu
    }

    fn render_faces(&self, scene: &Scene, light: &Light, faces: &[RsmFace]) -> Result<Vec<RsmImage>> {
        Ok(faces.iter().map(|f| render_face(self.bvh, scene, light, f)).collect())
    }
}

fn render_face(bvh: &SceneBvh, scene: &Scene, light: &Light, face: &RsmFace) -> RsmImage {
    let n = face.size;
    let pixels = (0..n * n)
        .into_par_iter()
        .with_min_len(64)
        .map(|k| {
            let (i, j) = (k % n, k / n);
            let (origin, dir) = face.ray(i as f32 + 0.5, j as f32 + 0.5);
            let (solid_angle, footprint_of) = match face.projection {
                Projection::Perspective { tan_half } => {
                    let w = pixel_solid_angle(i, j, n, tan_half) as f32;
                    (w, w)
                }
                Projection::Orthographic { .. } => (0.0, face.ortho_pixel_area()),
            };
            let Some(hit) = bvh.closest(origin, dir, f32::INFINITY) else {
                return RsmPixel {
                    depth: f32::INFINITY,
                    solid_angle,
                    ..Default::default()
                };
            };
            let inst = &scene.instances[hit.instance as usize];
            let s = inst.surface(&scene.materials, hit.triangle as usize, hit.barycentrics);
            let position = origin + hit.t * dir;
            let front = s.geometric_normal.dot(-dir) > 0.0;
            let (normal, lit) = if front {
                (s.normal, true)
            } else if s.double_sided {
                (-s.normal, true)
            } else {
                (s.normal, false)
            };
            let (flux, footprint) = match face.projection {
                Projection::Perspective { .. } => {
                    let d = hit.t;
                    let i_toward = light.intensity_toward(dir) * light.range_window(d);
                    (s.albedo * i_toward * solid_angle, footprint_of * d * d)
                }
                Projection::Orthographic { .. } => (
                    s.albedo * light.color() * (light.intensity * footprint_of),
                    footprint_of,
                ),
            };
            RsmPixel {
                position,
                normal,
                flux: if lit { flux } else { Vec3::ZERO },
                albedo: s.albedo,
                depth: hit.t * dir.dot(face.forward),
                footprint,
                solid_angle,
            }
        })
        .collect();
    RsmImage::new(*face, pixels)
}
