//! The scene uploaded once per bake: vertices and triangles for the RSM rasterizer, materials
//! with their base-colour textures, and an obvhs BVH2 with its triangles for shadow rays
//! (shaders/bvh.wgsl traverses it).

use glam::Vec3;

use super::contract::{BVH_STACK, GpuMaterial, GpuTexture, GpuTriangle, vec4, wrap_code};
use super::{GpuContext, GpuResult, bytes};
use crate::scene::Scene;

pub struct GpuScene {
    pub triangle_count: u32,
    /// Per vertex: position, normal, (uv0, uv1).
    pub positions: wgpu::Buffer,
    pub normals: wgpu::Buffer,
    pub uvs: wgpu::Buffer,
    /// Per triangle: three global vertex indices and the material.
    pub triangles: wgpu::Buffer,
    pub materials: wgpu::Buffer,
    pub textures: wgpu::Buffer,
    pub texels: wgpu::Buffer,
    /// BVH2 nodes (obvhs layout, 48 bytes) and, in leaf order, each triangle's three corners.
    pub bvh_nodes: wgpu::Buffer,
    pub bvh_triangles: wgpu::Buffer,
    /// The scene triangle (instance by instance) of each BVH leaf triangle.
    pub bvh_primitives: wgpu::Buffer,
}

impl GpuScene {
    pub fn upload(gpu: &GpuContext, scene: &Scene) -> GpuResult<Self> {
        Self::upload_with(gpu, scene, None)
    }

    /// `upload`, deriving the BVH2 from the CPU BVH's shared build when it kept one.
    pub fn upload_with(gpu: &GpuContext, scene: &Scene, bvh: Option<&crate::bvh::SceneBvh>) -> GpuResult<Self> {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        let mut uvs = Vec::new();
        let mut triangles: Vec<[u32; 4]> = Vec::new();
        for inst in &scene.instances {
            let base = positions.len() as u32;
            for v in 0..inst.positions.len() {
                positions.push(vec4(inst.positions[v], 1.0));
                normals.push(vec4(inst.normals[v], 0.0));
                let uv0 = inst.uv0[v];
                let uv1 = inst.uv1.as_ref().map(|u| u[v]).unwrap_or(uv0);
                uvs.push([uv0.x, uv0.y, uv1.x, uv1.y]);
            }
            for (t, tri) in inst.triangles.iter().enumerate() {
                triangles.push([base + tri[0], base + tri[1], base + tri[2], inst.triangle_material[t]]);
            }
        }

        let mut texture_ids: Vec<*const crate::scene::Texture> = Vec::new();
        let mut table = Vec::new();
        let mut texels: Vec<f32> = Vec::new();
        let materials: Vec<GpuMaterial> = scene
            .materials
            .iter()
            .map(|m| {
                let (texture, row0, row1, tex_coord) = match &m.base_color_texture {
                    None => (-1, [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], 0),
                    Some(t) => {
                        let ptr = std::sync::Arc::as_ptr(&t.texture);
                        let id = texture_ids.iter().position(|&p| p == ptr).unwrap_or_else(|| {
                            texture_ids.push(ptr);
                            table.push(GpuTexture {
                                offset: (texels.len() / 3) as u32,
                                width: t.texture.width,
                                height: t.texture.height,
                                wrap: wrap_code(t.texture.wrap_s) | wrap_code(t.texture.wrap_t) << 8,
                            });
                            texels.extend(t.texture.texels.iter().flat_map(|c| c.to_array()));
                            texture_ids.len() - 1
                        });
                        let m = t.transform;
                        (
                            id as i32,
                            [m[0][0], m[0][1], m[0][2], 0.0],
                            [m[1][0], m[1][1], m[1][2], 0.0],
                            t.tex_coord.min(1),
                        )
                    }
                };
                GpuMaterial {
                    base_color: m.base_color.to_array(),
                    texture,
                    row0,
                    row1,
                    tex_coord,
                    double_sided: m.double_sided as u32,
                    _pad: [0; 2],
                }
            })
            .collect();

        // shaders/bvh.wgsl reads nodes with this layout.
        const _: () = assert!(std::mem::size_of::<obvhs::bvh2::node::Bvh2Node>() == 48);
        let tris = crate::bvh::scene_triangles(scene);
        let bvh = crate::bvh::gpu_bvh2(bvh, &tris);
        if bvh.max_depth >= BVH_STACK {
            return Err(super::GpuError(format!(
                "the BVH is {} levels deep, more than the GPU traversal stack of {BVH_STACK}",
                bvh.max_depth
            )));
        }
        let leaf_tris: Vec<GpuTriangle> = bvh
            .primitive_indices
            .iter()
            .map(|&i| {
                let t = &tris[i as usize];
                GpuTriangle {
                    v0: vec4(Vec3::from(t.v0), 0.0),
                    v1: vec4(Vec3::from(t.v1), 0.0),
                    v2: vec4(Vec3::from(t.v2), 0.0),
                }
            })
            .collect();

        Ok(GpuScene {
            triangle_count: triangles.len() as u32,
            positions: gpu.storage("vertex positions", bytes(&positions))?,
            normals: gpu.storage("vertex normals", bytes(&normals))?,
            uvs: gpu.storage("vertex uvs", bytes(&uvs))?,
            triangles: gpu.storage("triangles", bytes(&triangles))?,
            materials: gpu.storage("materials", bytes(&materials))?,
            textures: gpu.storage("texture table", bytes(&table))?,
            texels: gpu.storage("texture texels", bytes(&texels))?,
            bvh_nodes: gpu.storage("BVH nodes", bytes(&bvh.nodes))?,
            bvh_triangles: gpu.storage("BVH triangles", bytes(&leaf_tris))?,
            bvh_primitives: gpu.storage("BVH primitives", bytes(&bvh.primitive_indices))?,
        })
    }
}
