//! Reflective shadow maps: for each light, the first surface every pixel sees, with its
//! position, normal, depth and reflected flux Φ (PHYSICS.md, "Reflective shadow map").
//! `RsmRenderer` is the interface a backend implements; `cpu` ray-casts through the BVH.

pub mod cpu;
pub mod gpu;
pub mod solid_angle;
pub mod view;

use glam::Vec3;

use crate::error::Result;
use crate::light::Light;
use crate::scene::Scene;
pub use view::{Projection, RsmFace, faces_for_light};

/// One RSM pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RsmPixel {
    /// The surface seen (not lifted off it).
    pub position: Vec3,
    /// Unit normal on the side facing the light.
    pub normal: Vec3,
    /// Reflected flux Φ_p in lumens (RGB); zero on back faces of single-sided materials.
    pub flux: Vec3,
    pub albedo: Vec3,
    /// Distance from the light along the face's forward axis; +∞ where nothing is seen.
    pub depth: f32,
    /// Pixel footprint perpendicular to the light (Δω·r² or the orthographic pixel area), m².
    pub footprint: f32,
    /// Solid angle Δω of the pixel seen from the light (0 for orthographic faces).
    pub solid_angle: f32,
}

impl RsmPixel {
    pub fn is_empty(&self) -> bool {
        !self.depth.is_finite()
    }
}

/// One face of an RSM: its camera and pixels, row-major with row 0 at the top.
#[derive(Clone, Debug)]
pub struct RsmImage {
    pub face: RsmFace,
    pub pixels: Vec<RsmPixel>,
}

impl RsmImage {
    pub fn has_flux(&self) -> bool {
        self.pixels.iter().any(|p| p.flux.max_element() > 0.0)
    }
}

/// The RSM of one light: one face, or six for a cube.
#[derive(Clone, Debug)]
pub struct Rsm {
    pub light: usize,
    pub faces: Vec<RsmImage>,
    /// This RSM's share of the gather budget: 1 for a light, 1/M for each of an emitter's M
    /// virtual lights, so an emitter costs what one light costs.
    pub share: f32,
    /// The scene light (index into `Scene::lights`) or emitter (`lights.len()` + its index)
    /// this RSM belongs to.
    pub source: usize,
}

impl Rsm {
    /// Σ_p Φ_p/ρ_p: the light's flux that lands on visible surfaces (PHYSICS.md check).
    pub fn landed_flux(&self) -> Vec3 {
        self.faces
            .iter()
            .flat_map(|f| &f.pixels)
            .filter(|p| p.albedo.min_element() > 0.0)
            .map(|p| p.flux / p.albedo)
            .sum()
    }

    /// Σ Φ_p: the flux the first bounce sends out.
    pub fn reflected_flux(&self) -> Vec3 {
        self.faces.iter().flat_map(|f| &f.pixels).map(|p| p.flux).sum()
    }
}

/// A backend that renders RSMs.
pub trait RsmRenderer {
    fn name(&self) -> &'static str;
    /// Renders `light` (index `light_index` in the scene) into `faces`.
    fn render(&self, scene: &Scene, light_index: usize, light: &Light, faces: &[RsmFace]) -> Result<Rsm>;
}
