//! A glTF writer for synthetic scenes: meshes, materials, nodes and `KHR_lights_punctual`
//! lights into one .glb, or a .gltf with its .bin. Going through glTF keeps the loader in every
//! test's path.

use glam::{Mat4, Quat, Vec3};
use serde_json::{Value, json};

use super::mesh::MeshData;

#[derive(Clone, Debug)]
pub enum SynthLight {
    Point {
        position: Vec3,
        intensity: f32,
        color: Vec3,
        range: Option<f32>,
    },
    Spot {
        position: Vec3,
        direction: Vec3,
        intensity: f32,
        color: Vec3,
        inner: f32,
        outer: f32,
        range: Option<f32>,
    },
    Directional {
        direction: Vec3,
        illuminance: f32,
        color: Vec3,
    },
}

#[derive(Clone, Debug)]
struct SynthNode {
    mesh: usize,
    transform: Mat4,
    name: String,
}

/// Builder for a glTF document with one buffer.
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    meshes: Vec<(MeshData, usize)>,
    materials: Vec<Value>,
    nodes: Vec<SynthNode>,
    lights: Vec<SynthLight>,
    /// Extra JSON merged into the root (extras, extensions) to test their preservation.
    pub root_extras: Option<Value>,
}

impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a diffuse material, returning its index.
    pub fn material(&mut self, name: &str, albedo: Vec3, double_sided: bool) -> usize {
        self.materials.push(json!({
            "name": name,
            "pbrMetallicRoughness": {"baseColorFactor": [albedo.x, albedo.y, albedo.z, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "doubleSided": double_sided,
        }));
        self.materials.len() - 1
    }

    /// Adds a material from raw JSON.
    pub fn material_json(&mut self, v: Value) -> usize {
        self.materials.push(v);
        self.materials.len() - 1
    }

    pub fn mesh(&mut self, data: MeshData, material: usize) -> usize {
        self.meshes.push((data, material));
        self.meshes.len() - 1
    }

    pub fn node(&mut self, name: &str, mesh: usize, transform: Mat4) -> &mut Self {
        self.nodes.push(SynthNode {
            mesh,
            transform,
            name: name.into(),
        });
        self
    }

    /// Adds a mesh drawn once with an identity transform.
    pub fn object(&mut self, name: &str, data: MeshData, material: usize) -> &mut Self {
        let m = self.mesh(data, material);
        self.node(name, m, Mat4::IDENTITY)
    }

    pub fn light(&mut self, l: SynthLight) -> &mut Self {
        self.lights.push(l);
        self
    }

    /// A `side` × `side` grid of copies of the scene's objects, `step` apart along x and z, each
    /// copy's nodes instancing the same meshes (a level made of one room); lights stay once.
    pub fn tiled(mut self, side: u32, step: f32) -> Self {
        let nodes = std::mem::take(&mut self.nodes);
        for i in 0..side {
            for j in 0..side {
                let shift = Mat4::from_translation(Vec3::new(i as f32 * step, 0.0, j as f32 * step));
                for n in &nodes {
                    self.nodes.push(SynthNode {
                        mesh: n.mesh,
                        transform: shift * n.transform,
                        name: format!("{} {i},{j}", n.name),
                    });
                }
            }
        }
        self
    }

    /// The same scene with every length multiplied by `s` (mesh coordinates and node
    /// translations; light positions are the caller's, as they come with their intensities).
    pub fn scaled(mut self, s: f32) -> Self {
        for (mesh, _) in &mut self.meshes {
            for p in &mut mesh.positions {
                *p = (Vec3::from(*p) * s).to_array();
            }
        }
        let (up, down) = (Mat4::from_scale(Vec3::splat(s)), Mat4::from_scale(Vec3::splat(1.0 / s)));
        for n in &mut self.nodes {
            n.transform = up * n.transform * down;
        }
        self
    }

    /// Builds the JSON document and its binary buffer (no buffer URI set yet).
    fn build(&self) -> (Value, Vec<u8>) {
        let mut bin: Vec<u8> = Vec::new();
        let mut views = Vec::new();
        let mut accessors = Vec::new();
        let mut meshes = Vec::new();
        let mut push_view = |bin: &mut Vec<u8>, bytes: &[u8], target: u32| -> usize {
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target}));
            bin.extend_from_slice(bytes);
            views.len() - 1
        };
        for (data, material) in &self.meshes {
            let mut min = [f32::INFINITY; 3];
            let mut max = [f32::NEG_INFINITY; 3];
            for p in &data.positions {
                for k in 0..3 {
                    min[k] = min[k].min(p[k]);
                    max[k] = max[k].max(p[k]);
                }
            }
            let pv = push_view(&mut bin, bytemuck::cast_slice(&data.positions), 34962);
            let mut acc =
                json!({"bufferView": pv, "componentType": 5126, "count": data.positions.len(), "type": "VEC3"});
            // Bad-input tests write NaN positions; JSON cannot hold NaN bounds.
            if min.iter().chain(&max).all(|v| v.is_finite()) {
                acc["min"] = json!(min);
                acc["max"] = json!(max);
            }
            accessors.push(acc);
            let mut attributes = json!({"POSITION": accessors.len() - 1});
            if let Some(n) = &data.normals {
                let nv = push_view(&mut bin, bytemuck::cast_slice(n), 34962);
                accessors.push(json!({"bufferView": nv, "componentType": 5126, "count": n.len(), "type": "VEC3"}));
                attributes["NORMAL"] = json!(accessors.len() - 1);
            }
            if let Some(uv) = &data.uv1 {
                // TEXCOORD_1 needs a TEXCOORD_0; the same UVs serve.
                let uv_view = push_view(&mut bin, bytemuck::cast_slice(uv), 34962);
                accessors
                    .push(json!({"bufferView": uv_view, "componentType": 5126, "count": uv.len(), "type": "VEC2"}));
                attributes["TEXCOORD_0"] = json!(accessors.len() - 1);
                attributes["TEXCOORD_1"] = json!(accessors.len() - 1);
            }
            let mut prim = json!({"attributes": attributes, "material": material, "mode": 4});
            if let Some(idx) = &data.indices {
                let iv = push_view(&mut bin, bytemuck::cast_slice(idx), 34963);
                accessors.push(json!({"bufferView": iv, "componentType": 5125, "count": idx.len(), "type": "SCALAR"}));
                prim["indices"] = json!(accessors.len() - 1);
            }
            meshes.push(json!({"primitives": [prim]}));
        }
        let mut nodes: Vec<Value> = self
            .nodes
            .iter()
            .map(|n| {
                let mut v = json!({"name": n.name, "mesh": n.mesh});
                if n.transform != Mat4::IDENTITY {
                    v["matrix"] = json!(n.transform.to_cols_array());
                }
                v
            })
            .collect();
        let mut lights = Vec::new();
        for (k, l) in self.lights.iter().enumerate() {
            let (light, position, direction) = match l {
                SynthLight::Point {
                    position,
                    intensity,
                    color,
                    range,
                } => {
                    let mut v = json!({"type": "point", "intensity": intensity, "color": color.to_array()});
                    if let Some(r) = range {
                        v["range"] = json!(r);
                    }
                    (v, *position, Vec3::NEG_Z)
                }
                SynthLight::Spot {
                    position,
                    direction,
                    intensity,
                    color,
                    inner,
                    outer,
                    range,
                } => {
                    let mut v = json!({"type": "spot", "intensity": intensity, "color": color.to_array(),
                        "spot": {"innerConeAngle": inner, "outerConeAngle": outer}});
                    if let Some(r) = range {
                        v["range"] = json!(r);
                    }
                    (v, *position, *direction)
                }
                SynthLight::Directional {
                    direction,
                    illuminance,
                    color,
                } => (
                    json!({"type": "directional", "intensity": illuminance, "color": color.to_array()}),
                    Vec3::ZERO,
                    *direction,
                ),
            };
            lights.push(light);
            let rotation = Quat::from_rotation_arc(Vec3::NEG_Z, direction.normalize());
            nodes.push(json!({
                "name": format!("light{k}"),
                "translation": position.to_array(),
                "rotation": rotation.to_array(),
                "extensions": {"KHR_lights_punctual": {"light": k}},
            }));
        }
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut doc = json!({
            "asset": {"version": "2.0", "generator": "lightbake synth"},
            "scene": 0,
            "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
            "nodes": nodes,
            "meshes": meshes,
            "materials": self.materials,
            "accessors": accessors,
            "bufferViews": views,
            "buffers": [{"byteLength": bin.len()}],
        });
        if !lights.is_empty() {
            doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
            doc["extensions"] = json!({"KHR_lights_punctual": {"lights": lights}});
        }
        if let Some(Value::Object(extra)) = &self.root_extras {
            for (k, v) in extra {
                doc[k] = v.clone();
            }
        }
        (doc, bin)
    }

    /// A binary glTF (.glb) container.
    pub fn to_glb(&self) -> Vec<u8> {
        let (doc, bin) = self.build();
        let mut json = serde_json::to_vec(&doc).expect("JSON of plain values");
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let total = 12 + 8 + json.len() + 8 + bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        out
    }

    /// A .gltf with its buffer in `<stem>.bin` beside it; returns the .gltf path.
    pub fn write_gltf(&self, dir: &std::path::Path, stem: &str) -> std::io::Result<std::path::PathBuf> {
        let (mut doc, bin) = self.build();
        doc["buffers"][0]["uri"] = json!(format!("{stem}.bin"));
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join(format!("{stem}.bin")), bin)?;
        let path = dir.join(format!("{stem}.gltf"));
        std::fs::write(&path, serde_json::to_vec_pretty(&doc).expect("JSON of plain values"))?;
        Ok(path)
    }
}
