//! What a first-bounce ray reads under `--method rsm-rays` ([physics](crate::physics), "Gather
//! rays that read the RSM"): the RSMs' surfaces, as a shadow map with radiosity. A hit y is lit
//! by RSM pixel p of a face when it projects into p, the surface it lies on faces the way p's
//! does (n_y·n_p ≥ ½, n_y on the side the ray arrives at) and it lies on p's surface,
//! |n_p·(y − x_p)| ≤ τ_p = ½·√A_p + ε. It then sends out p's radiosity
//!
//!   B_p = Φ_p/A_p = Φ_p·cos θ_p/A⊥_p,
//!
//! A_p = A⊥_p/cos θ_p the pixel's area on its surface, θ_p between n_p and the light's ray.
//! Summed over every face of every RSM, B(y) = Σ_lights ρ(y)·E_l(y) at the RSMs' resolution,
//! with the receiver's visibility exact.

use glam::Vec3;

use crate::rsm::{Projection, Rsm, RsmFace};

/// One RSM pixel as a hit reads it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Surfel {
    /// x_p.
    pub position: Vec3,
    /// τ_p: how far from the pixel's plane a hit still lies on its surface.
    pub tolerance: f32,
    /// n_p, on the side facing the light.
    pub normal: Vec3,
    pub _pad: f32,
    /// B_p, lm/m²; zero where the pixel sends nothing.
    pub radiosity: Vec3,
    pub _pad2: f32,
}

/// One face, its surfels from `first` on, row-major.
#[derive(Clone, Copy, Debug)]
pub struct SurfelFace {
    pub face: RsmFace,
    pub first: u32,
}

/// Every face with flux of every RSM, and their surfels.
#[derive(Clone, Debug, Default)]
pub struct RsmRadiosity {
    pub faces: Vec<SurfelFace>,
    pub surfels: Vec<Surfel>,
}

/// n_y·n_p at least this: a hit on a surface turned away from the pixel's is not its surface.
const SAME_SURFACE_COS: f32 = 0.5;

impl RsmRadiosity {
    /// The surfels of `rsms`' faces that have flux; `epsilon` the scene's surface epsilon.
    pub fn new(rsms: &[Rsm], epsilon: f32) -> Self {
        let mut out = RsmRadiosity::default();
        for image in rsms.iter().flat_map(|r| &r.faces).filter(|f| f.has_flux()) {
            out.faces.push(SurfelFace {
                face: image.face,
                first: out.surfels.len() as u32,
            });
            out.surfels.extend(image.pixels.iter().map(|p| {
                if p.is_empty() || p.flux.max_element() <= 0.0 {
                    return Surfel::default();
                }
                let ray = match image.face.projection {
                    Projection::Perspective { .. } => (p.position - image.face.origin).normalize_or_zero(),
                    Projection::Orthographic { .. } => image.face.forward,
                };
                let cos = p.normal.dot(ray).abs();
                Surfel {
                    position: p.position,
                    tolerance: 0.5 * (std::f32::consts::PI * image.face.disc(p)).sqrt() + epsilon,
                    normal: p.normal,
                    radiosity: if p.footprint > 0.0 {
                        p.flux * (cos / p.footprint)
                    } else {
                        Vec3::ZERO
                    },
                    ..Surfel::default()
                }
            }));
        }
        out
    }

    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// B(y): the radiosity the RSMs give hit `y`, reached along `dir`, on a surface of unit
    /// normal `facing` on the side the ray arrives at.
    #[inline]
    pub fn at(&self, y: Vec3, dir: Vec3, facing: Vec3) -> Vec3 {
        let mut b = Vec3::ZERO;
        for f in &self.faces {
            let Some(p) = f.face.project(y) else { continue };
            let n = f.face.size as f32;
            if !(p.x >= 0.0 && p.y >= 0.0 && p.x < n && p.y < n) {
                continue;
            }
            let k = p.y as u32 * f.face.size + p.x as u32;
            let s = &self.surfels[(f.first + k) as usize];
            if s.normal.dot(facing) >= SAME_SURFACE_COS
                && s.normal.dot(dir) < 0.0
                && s.normal.dot(y - s.position).abs() <= s.tolerance
            {
                b += s.radiosity;
            }
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::SceneBvh;
    use crate::rsm::cpu::CpuRsmRenderer;
    use crate::rsm::{RsmRenderer, faces_for_light};

    /// Under a point light over a plane, a hit on the plane reads ρ·E of the direct light's
    /// closed form, E = I·cos θ/d² (to the pixel's quantisation); from below, or off the plane,
    /// it reads nothing.
    #[test]
    fn a_hit_on_a_lit_plane_reads_its_radiosity() {
        let scene = crate::testing::scenes::point_plane_scene();
        let bvh = SceneBvh::build(&scene);
        let faces = faces_for_light(&scene.lights[0], &scene.bounds, 256);
        let rsm = CpuRsmRenderer { bvh: &bvh }.render(&scene, 0, &faces).unwrap();
        let surfels = RsmRadiosity::new(std::slice::from_ref(&rsm), scene.surface_epsilon());
        let light = &scene.lights[0];
        let albedo = scene.materials[0].base_color;
        let mut checked = 0;
        for i in 0..9 {
            let y = Vec3::new(-1.0 + 0.23 * i as f32, 0.0, 0.3 - 0.1 * i as f32);
            let to = light.position - y;
            let e = light.intensity * light.color() * (to.normalize().y / to.length_squared());
            let b = surfels.at(y, Vec3::new(0.3, -1.0, 0.0).normalize(), Vec3::Y);
            let want = albedo * e;
            assert!(
                (b - want).abs().max_element() <= 0.02 * want.max_element(),
                "at {y}: {b} against {want}"
            );
            assert_eq!(surfels.at(y, Vec3::Y, Vec3::NEG_Y), Vec3::ZERO, "from below");
            assert_eq!(
                surfels.at(y + 0.05 * Vec3::Y, Vec3::NEG_Y, Vec3::Y),
                Vec3::ZERO,
                "above the plane"
            );
            checked += 1;
        }
        assert_eq!(checked, 9);
    }
}
