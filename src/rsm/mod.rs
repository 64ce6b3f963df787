//! Pass 5, reflective shadow maps: for each light, the first surface every pixel sees, with its
//! position, normal, depth and reflected flux Φ ([physics](crate::physics), "Reflective shadow
//! map"). `RsmRenderer` is the interface a backend implements; `cpu` ray-casts through the
//! BVH, `gpu` rasterizes (shaders/rsm.wgsl). `plan` decides which lights get an RSM, at what
//! size, and splits emissive surfaces into virtual lights; `view` places the faces.

pub mod area_flux;
pub mod cpu;
pub mod gpu;
pub mod plan;
pub mod solid_angle;
pub mod view;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::light::Light;
use crate::scene::Scene;
use crate::settings::Hardware;
use crate::source::{Numbering, SourceId};
pub use view::{Projection, RsmFace, faces_for_light};

/// One RSM pixel.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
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
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RsmImage {
    pub face: RsmFace,
    #[serde(with = "crate::encoding::pod_vec")]
    pub pixels: Vec<RsmPixel>,
    /// Where the GPU drew the face, its pixels as the gather's pixel lights
    /// (`gpu::contract::GpuPixelLight`, row-major), left on the device so the GPU gather reads
    /// them without a round trip; `None` for faces drawn on the CPU.
    #[serde(skip)]
    pub on_device: Option<wgpu::Buffer>,
    /// The same face drawn at 1/f of its size (f a power of two, so each of its pixels covers
    /// f × f of this face's), for `rsm-full`'s far field (`quality::coarse`); `None` elsewhere.
    #[serde(default)]
    pub far: Option<Box<RsmImage>>,
    /// Per pixel, the share 1 − F of its reflected flux that does not fall back on the emitter
    /// whose view this is (`area_flux::relight`); `None` (all 1) for other lights' faces.
    #[serde(default)]
    pub escape: Option<Vec<f32>>,
}

impl RsmImage {
    /// A face with its pixels on the host only.
    pub fn new(face: RsmFace, pixels: Vec<RsmPixel>) -> Self {
        RsmImage {
            face,
            pixels,
            on_device: None,
            far: None,
            escape: None,
        }
    }
}

impl RsmImage {
    pub fn has_flux(&self) -> bool {
        self.pixels.iter().any(|p| p.flux.max_element() > 0.0)
    }

    /// The share of pixel `k`'s flux that can reach a receiver the gather serves (`escape`).
    pub fn escape(&self, k: usize) -> f32 {
        self.escape.as_ref().map_or(1.0, |e| e[k])
    }

    /// Pixels with flux.
    pub fn lit_pixels(&self) -> u64 {
        self.pixels.iter().filter(|p| p.flux.max_element() > 0.0).count() as u64
    }
}

/// The RSM of one light: one face, or six for a cube.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Rsm {
    /// The light drawn: a punctual light or a virtual light.
    pub light: SourceId,
    /// The source it belongs to: the punctual light itself, or the emissive surface.
    pub owner: SourceId,
    /// `light`'s stream key (`Numbering::key`).
    pub key: u32,
    pub faces: Vec<RsmImage>,
    /// This RSM's share of the gather budget: 1 for a light, 1/M for each of an emitter's M
    /// virtual lights, so an emitter costs what one light costs.
    pub share: f32,
}

impl Rsm {
    /// The RSM of a punctual light of `scene`.
    pub fn of_light(scene: &Scene, light: usize, faces: Vec<RsmImage>) -> Self {
        let id = SourceId::Punctual(light);
        Rsm {
            light: id,
            owner: id,
            key: Numbering::of(scene).key(id),
            faces,
            share: 1.0,
        }
    }

    /// Σ_p Φ_p/ρ_p: the light's flux that lands on visible surfaces (a check of the flux bookkeeping).
    pub fn landed_flux(&self) -> Vec3 {
        self.faces
            .iter()
            .flat_map(|f| &f.pixels)
            .filter(|p| p.albedo.min_element() > 0.0)
            .map(|p| p.flux / p.albedo)
            .sum()
    }

    /// Pixels with flux over every face: what `rsm-full` sums at each receiver.
    pub fn lit_pixels(&self) -> u64 {
        self.faces.iter().map(RsmImage::lit_pixels).sum()
    }

    /// Faces with flux, weighted by this RSM's share of the budget: the faces a gather samples
    /// for one receiver point, in units of one light's.
    pub fn weighted_faces(&self) -> f64 {
        self.faces.iter().filter(|f| f.has_flux()).count() as f64 * self.share as f64
    }

    /// Σ Φ_p: the flux the first bounce sends out.
    pub fn reflected_flux(&self) -> Vec3 {
        self.faces.iter().flat_map(|f| &f.pixels).map(|p| p.flux).sum()
    }
}

/// A backend that renders RSMs.
pub trait RsmRenderer {
    fn hardware(&self) -> Hardware;
    /// Renders `light` into `faces`.
    fn render_faces(&self, scene: &Scene, light: &Light, faces: &[RsmFace]) -> Result<Vec<RsmImage>>;
    /// The RSM of punctual light `index` of `scene`.
    fn render(&self, scene: &Scene, index: usize, faces: &[RsmFace]) -> Result<Rsm> {
        let images = self.render_faces(scene, &scene.lights[index], faces)?;
        Ok(Rsm::of_light(scene, index, images))
    }
}
