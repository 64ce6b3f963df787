//! The scene as the baker sees it: mesh instances with world-space triangles, materials, lights
//! and the hashes of every input file. `gltf_load` is the only code that reads glTF.

pub mod emitter;
mod gltf_load;
pub mod texture;

use std::path::PathBuf;

use glam::{Vec2, Vec3};
use serde::Serialize;

pub use gltf_load::{load, load_slice, sha256_hex};
pub use texture::{Texture, Wrap};

/// The scene at `path`, or the built-in default scene (`crate::DEFAULT_SCENE`) when there is
/// none; `scene_index` picks a glTF scene other than the document's default.
pub fn load_scene(path: Option<&std::path::Path>, scene_index: Option<usize>) -> crate::error::Result<Scene> {
    match path {
        Some(p) => load(p, scene_index),
        None => load_slice(
            std::path::Path::new(crate::DEFAULT_SCENE_NAME),
            crate::DEFAULT_SCENE,
            scene_index,
        ),
    }
}

use crate::light::Light;

/// Axis-aligned bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    pub const EMPTY: Bounds = Bounds {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    pub fn diagonal(&self) -> f32 {
        (self.max - self.min).length()
    }

    pub fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            Vec3::new(a.x, a.y, a.z),
            Vec3::new(b.x, a.y, a.z),
            Vec3::new(a.x, b.y, a.z),
            Vec3::new(b.x, b.y, a.z),
            Vec3::new(a.x, a.y, b.z),
            Vec3::new(b.x, a.y, b.z),
            Vec3::new(a.x, b.y, b.z),
            Vec3::new(b.x, b.y, b.z),
        ]
    }
}

/// A material as far as diffuse light transport is concerned.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    /// Linear base colour factor (RGB).
    pub base_color: Vec3,
    /// Base colour texture (linear, decoded from sRGB) and which TEXCOORD it reads.
    pub base_color_texture: Option<MaterialTexture>,
    pub double_sided: bool,
    /// emissiveFactor × emissive strength (before any emissive texture).
    pub emissive: Vec3,
    /// Emissive texture (linear, decoded from sRGB).
    pub emissive_texture: Option<MaterialTexture>,
}

#[derive(Clone, Debug)]
pub struct MaterialTexture {
    pub texture: std::sync::Arc<Texture>,
    pub tex_coord: u32,
    /// KHR_texture_transform as a 2×3 affine matrix (rows), identity when absent.
    pub transform: [[f32; 3]; 2],
}

impl MaterialTexture {
    /// The texture at a point with texture coordinates `uv` (TEXCOORD_0, TEXCOORD_1).
    pub fn sample(&self, uv: [Vec2; 2]) -> Vec3 {
        let src = uv[self.tex_coord.min(1) as usize];
        let m = &self.transform;
        let u = m[0][0] * src.x + m[0][1] * src.y + m[0][2];
        let v = m[1][0] * src.x + m[1][1] * src.y + m[1][2];
        self.texture.sample(Vec2::new(u, v))
    }
}

impl Material {
    /// Albedo ρ at a surface point with texture coordinates `uv` (TEXCOORD_0, TEXCOORD_1).
    pub fn albedo(&self, uv: [Vec2; 2]) -> Vec3 {
        match &self.base_color_texture {
            None => self.base_color,
            Some(t) => self.base_color * t.sample(uv),
        }
    }
}

/// One primitive of an instance: a contiguous range of its vertices and triangles.
#[derive(Clone, Debug, Serialize)]
pub struct PrimitiveRange {
    /// Index of the primitive in its glTF mesh.
    pub primitive: usize,
    pub material: usize,
    pub first_vertex: u32,
    pub vertex_count: u32,
    pub first_triangle: u32,
    pub triangle_count: u32,
}

/// A mesh drawn by one node: the unit that owns lightmap texels.
#[derive(Clone, Debug)]
pub struct Instance {
    pub node: usize,
    pub node_name: String,
    pub mesh: usize,
    pub primitives: Vec<PrimitiveRange>,
    /// Mesh-space positions (shared by every instance of the mesh), for unwrapping.
    pub local_positions: Vec<[f32; 3]>,
    /// World-space positions.
    pub positions: Vec<Vec3>,
    /// World-space unit normals; zero where the primitive has none (flat shading is used there).
    pub normals: Vec<Vec3>,
    pub uv0: Vec<Vec2>,
    /// TEXCOORD_1 when every primitive has it.
    pub uv1: Option<Vec<Vec2>>,
    /// Triangles in glTF order, wound so that (b−a)×(c−a) is the front-face normal in world
    /// space (a mirroring node transform flips the winding).
    pub triangles: Vec<[u32; 3]>,
    /// Per-triangle material index.
    pub triangle_material: Vec<u32>,
    /// Geometric-mean scale of the node transform: mesh units to metres.
    pub scale: f32,
    /// Lightmap texel density relative to the scene's, from `extras.lightbake.lightmap_scale`
    /// on the node (or else on the mesh); 1 without one.
    pub lightmap_scale: f32,
    /// The node transform mirrors (negative determinant), so `triangles` are wound opposite to
    /// the glTF indices.
    pub mirrored: bool,
}

impl Instance {
    /// Triangle `t` with the glTF primitive's own index order.
    pub fn gltf_triangle(&self, t: usize) -> [u32; 3] {
        let [a, b, c] = self.triangles[t];
        if self.mirrored { [a, c, b] } else { [a, b, c] }
    }

    /// Converts barycentrics given in glTF index order into `triangles` order.
    pub fn bary_from_gltf_order(&self, w: Vec3) -> Vec3 {
        if self.mirrored { Vec3::new(w.x, w.z, w.y) } else { w }
    }

    pub fn triangle_positions(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Unit geometric (front-face) normal of triangle `t`, zero for degenerate triangles.
    pub fn geometric_normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.triangle_positions(t);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Surface attributes of triangle `t` at barycentrics (w0, w1, w2).
    pub fn surface(&self, materials: &[Material], t: usize, w: Vec3) -> SurfacePoint {
        let [a, b, c] = self.triangles[t];
        let (a, b, c) = (a as usize, b as usize, c as usize);
        let (position, normal, geometric_normal) = self.shape(t, w);
        let uv0 = w.x * self.uv0[a] + w.y * self.uv0[b] + w.z * self.uv0[c];
        let uv1 = self
            .uv1
            .as_ref()
            .map(|u| w.x * u[a] + w.y * u[b] + w.z * u[c])
            .unwrap_or(uv0);
        let material = &materials[self.triangle_material[t] as usize];
        SurfacePoint {
            position,
            normal,
            geometric_normal,
            albedo: material.albedo([uv0, uv1]),
            double_sided: material.double_sided,
        }
    }

    /// `surface`'s position, shading normal and geometric normal, without the material (whose
    /// texture lookups cost more than the rest where only the shape is wanted).
    pub fn shape(&self, t: usize, w: Vec3) -> (Vec3, Vec3, Vec3) {
        let [a, b, c] = self.triangles[t];
        let (a, b, c) = (a as usize, b as usize, c as usize);
        let position = w.x * self.positions[a] + w.y * self.positions[b] + w.z * self.positions[c];
        let geometric_normal = self.geometric_normal(t);
        let interp = w.x * self.normals[a] + w.y * self.normals[b] + w.z * self.normals[c];
        let mut normal = interp.normalize_or_zero();
        if normal == Vec3::ZERO {
            normal = geometric_normal;
        } else if normal.dot(geometric_normal) < 0.0 {
            // Shading normals that point through the back face are unusable for a lightmap that
            // stores front-side irradiance.
            normal = geometric_normal;
        }
        (position, normal, geometric_normal)
    }
}

/// Everything the light transport needs to know about one point on a surface.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    pub position: Vec3,
    pub normal: Vec3,
    pub geometric_normal: Vec3,
    pub albedo: Vec3,
    pub double_sided: bool,
}

/// A file the bake read, with its SHA-256.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct SourceFile {
    pub role: String,
    pub path: String,
    pub sha256: String,
}

#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file (a label such as `<built-in>` for in-memory scenes).
    pub path: PathBuf,
    /// File stem used for output names.
    pub stem: String,
    pub instances: Vec<Instance>,
    pub materials: Vec<Material>,
    pub lights: Vec<Light>,
    /// Emissive surfaces.
    pub emitters: Vec<emitter::Emitter>,
    pub bounds: Bounds,
    pub sources: Vec<SourceFile>,
    pub warnings: Vec<String>,
    /// The input document's JSON, untouched, and its buffers, for writing the patched copy.
    pub document: serde_json::Value,
    pub buffers: Vec<Vec<u8>>,
    /// Directory external URIs are relative to (`None` for in-memory scenes).
    pub base_dir: Option<PathBuf>,
}

impl Scene {
    pub fn triangle_count(&self) -> usize {
        self.instances.iter().map(|i| i.triangles.len()).sum()
    }

    /// Offset used to lift texel positions off their surface, scaled to the scene's extent so a
    /// millimetre scene and a kilometre scene both avoid self-intersection.
    pub fn surface_epsilon(&self) -> f32 {
        (self.bounds.diagonal() * 2e-5).max(1e-6)
    }
}
