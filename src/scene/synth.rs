//! Synthetic scenes written as real glTF: the built-in default scene and the closed-form scenes
//! the tests bake. Going through glTF keeps the loader in every test's path.

use glam::{Mat4, Quat, Vec3};
use serde_json::{Value, json};

/// A mesh as triangles with flat or smooth normals.
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    pub positions: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    /// `None` writes a non-indexed primitive.
    pub indices: Option<Vec<u32>>,
    /// Optional TEXCOORD_1 (lightmap UVs to keep).
    pub uv1: Option<Vec<[f32; 2]>>,
}

impl MeshData {
    /// Axis-aligned quad in the plane through `center` spanned by `u` and `v`, facing u × v.
    pub fn quad(center: Vec3, u: Vec3, v: Vec3) -> Self {
        let n = u.cross(v).normalize();
        let p = [center - u - v, center + u - v, center + u + v, center - u + v];
        MeshData {
            positions: p.iter().map(|x| x.to_array()).collect(),
            normals: Some(vec![n.to_array(); 4]),
            indices: Some(vec![0, 1, 2, 0, 2, 3]),
            uv1: None,
        }
    }

    /// A quad split into `n × n` cells (finer triangles for the unwrapper and interpolation).
    pub fn grid(center: Vec3, u: Vec3, v: Vec3, n: u32) -> Self {
        let nrm = u.cross(v).normalize();
        let mut m = MeshData {
            normals: Some(Vec::new()),
            indices: Some(Vec::new()),
            ..Default::default()
        };
        for j in 0..=n {
            for i in 0..=n {
                let s = 2.0 * i as f32 / n as f32 - 1.0;
                let t = 2.0 * j as f32 / n as f32 - 1.0;
                m.positions.push((center + s * u + t * v).to_array());
                m.normals.as_mut().unwrap().push(nrm.to_array());
            }
        }
        let idx = m.indices.as_mut().unwrap();
        for j in 0..n {
            for i in 0..n {
                let a = j * (n + 1) + i;
                idx.extend([a, a + 1, a + n + 2, a, a + n + 2, a + n + 1]);
            }
        }
        m
    }

    /// A disc of `radius` in the plane y = `height`, facing `up` (+Y when true), as a fan of
    /// `segments` triangles.
    pub fn disc(radius: f32, height: f32, segments: u32, up: bool) -> Self {
        let mut m = MeshData {
            positions: vec![[0.0, height, 0.0]],
            normals: Some(vec![[0.0, if up { 1.0 } else { -1.0 }, 0.0]]),
            indices: Some(Vec::new()),
            uv1: None,
        };
        for k in 0..segments {
            let a = std::f32::consts::TAU * k as f32 / segments as f32;
            m.positions.push([radius * a.cos(), height, radius * a.sin()]);
            let n0 = m.normals.as_ref().unwrap()[0];
            m.normals.as_mut().unwrap().push(n0);
            let (b, c) = (1 + k, 1 + (k + 1) % segments);
            let idx = m.indices.as_mut().unwrap();
            if up {
                idx.extend([0, c, b])
            } else {
                idx.extend([0, b, c])
            }
        }
        m
    }

    /// Box with outward faces (or inward ones, for a room), each face its own 4 vertices.
    pub fn cuboid(min: Vec3, max: Vec3, inward: bool) -> Self {
        let c = 0.5 * (min + max);
        let h = 0.5 * (max - min);
        // (n, a, b) with a × b = n.
        let faces = [
            (Vec3::X, Vec3::Y, Vec3::Z),
            (Vec3::NEG_X, Vec3::Z, Vec3::Y),
            (Vec3::Y, Vec3::Z, Vec3::X),
            (Vec3::NEG_Y, Vec3::X, Vec3::Z),
            (Vec3::Z, Vec3::X, Vec3::Y),
            (Vec3::NEG_Z, Vec3::Y, Vec3::X),
        ];
        let mut m = MeshData {
            normals: Some(Vec::new()),
            indices: Some(Vec::new()),
            ..Default::default()
        };
        for (n, a, b) in faces {
            let (u, v) = if inward { (b * h, a * h) } else { (a * h, b * h) };
            let q = MeshData::quad(c + n * h, u, v);
            let base = m.positions.len() as u32;
            m.positions.extend(q.positions);
            m.normals.as_mut().unwrap().extend(q.normals.unwrap());
            m.indices
                .as_mut()
                .unwrap()
                .extend(q.indices.unwrap().iter().map(|i| i + base));
        }
        m
    }

    /// A UV sphere of `segments` around and `rings` from pole to pole, facing outward, or
    /// inward (the integrating sphere) when `inward`; smooth normals.
    pub fn sphere(center: Vec3, radius: f32, segments: u32, rings: u32, inward: bool) -> Self {
        let mut m = MeshData {
            normals: Some(Vec::new()),
            indices: Some(Vec::new()),
            ..Default::default()
        };
        for j in 0..=rings {
            let theta = std::f32::consts::PI * j as f32 / rings as f32;
            for i in 0..=segments {
                let phi = std::f32::consts::TAU * i as f32 / segments as f32;
                let d = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
                m.positions.push((center + radius * d).to_array());
                let n = if inward { -d } else { d };
                m.normals.as_mut().unwrap().push(n.to_array());
            }
        }
        let idx = m.indices.as_mut().unwrap();
        let row = segments + 1;
        for j in 0..rings {
            for i in 0..segments {
                let (a, b, c, d) = (j * row + i, j * row + i + 1, (j + 1) * row + i + 1, (j + 1) * row + i);
                // Outward: (a, b, c) runs counter-clockwise seen from outside. Pole rows have
                // one degenerate triangle each, which is skipped.
                let tris: [[u32; 3]; 2] = if inward {
                    [[a, c, b], [a, d, c]]
                } else {
                    [[a, b, c], [a, c, d]]
                };
                for (k, t) in tris.iter().enumerate() {
                    let degenerate = (j == 0 && k == 0) || (j == rings - 1 && k == 1);
                    if !degenerate {
                        idx.extend(t);
                    }
                }
            }
        }
        m
    }

    /// Drops normals, so the loader has to generate them.
    pub fn without_normals(mut self) -> Self {
        self.normals = None;
        self
    }

    /// Expands to a non-indexed primitive.
    pub fn unindexed(mut self) -> Self {
        if let Some(idx) = self.indices.take() {
            self.positions = idx.iter().map(|&i| self.positions[i as usize]).collect();
            self.normals = self.normals.map(|n| idx.iter().map(|&i| n[i as usize]).collect());
            self.uv1 = self.uv1.map(|u| idx.iter().map(|&i| u[i as usize]).collect());
        }
        self
    }

    /// Sets TEXCOORD_1.
    pub fn with_uv1(mut self, uv1: Vec<[f32; 2]>) -> Self {
        self.uv1 = Some(uv1);
        self
    }
}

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

/// The point-lit room of scenes/cornell_point: a 2 m Cornell-box-like room (white floor, ceiling and back wall,
/// red left and green right wall, open front) with two white boxes, lit by a point light under
/// the ceiling.
pub fn point_lit_room() -> SceneBuilder {
    cornell_box(Vec3::new(0.0, 1.8, 0.0), 40.0)
}

/// The default scene's room with a point light of `intensity` candela at `light`.
pub fn cornell_box(light: Vec3, intensity: f32) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.73), false);
    let red = b.material("red", Vec3::new(0.63, 0.065, 0.05), false);
    let green = b.material("green", Vec3::new(0.14, 0.45, 0.091), false);
    let s = 1.0;
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, s), Vec3::new(s, 0.0, 0.0)),
        white,
    );
    b.object(
        "ceiling",
        MeshData::quad(
            Vec3::new(0.0, 2.0 * s, 0.0),
            Vec3::new(s, 0.0, 0.0),
            Vec3::new(0.0, 0.0, s),
        ),
        white,
    );
    b.object(
        "back",
        MeshData::quad(Vec3::new(0.0, s, -s), Vec3::new(s, 0.0, 0.0), Vec3::new(0.0, s, 0.0)),
        white,
    );
    b.object(
        "left",
        MeshData::quad(Vec3::new(-s, s, 0.0), Vec3::new(0.0, s, 0.0), Vec3::new(0.0, 0.0, s)),
        red,
    );
    b.object(
        "right",
        MeshData::quad(Vec3::new(s, s, 0.0), Vec3::new(0.0, 0.0, s), Vec3::new(0.0, s, 0.0)),
        green,
    );
    let tall = b.mesh(
        MeshData::cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 1.2, 0.3), false),
        white,
    );
    b.node(
        "tall box",
        tall,
        Mat4::from_rotation_translation(Quat::from_rotation_y(0.3), Vec3::new(-0.35, 0.0, -0.35)),
    );
    let short = b.mesh(
        MeshData::cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 0.6, 0.3), false),
        white,
    );
    b.node(
        "short box",
        short,
        Mat4::from_rotation_translation(Quat::from_rotation_y(-0.3), Vec3::new(0.35, 0.0, 0.35)),
    );
    b.light(SynthLight::Point {
        position: light,
        intensity,
        color: Vec3::ONE,
        range: None,
    });
    b
}

/// The leak scene: two closed 2 m rooms side by side that share a 2 cm wall, with a point light
/// in the left room only. Without visibility, light bounced in the left room leaks into the
/// right one; with it, the right room stays dark.
pub fn two_rooms() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.7), false);
    let wall = b.material("wall", Vec3::splat(0.7), false);
    // One room box spanning both rooms, faces inward; the floor and ceiling are shared.
    b.object(
        "rooms",
        MeshData::cuboid(Vec3::new(-2.0, 0.0, -1.0), Vec3::new(2.0, 2.0, 1.0), true),
        white,
    );
    b.object(
        "dividing wall",
        MeshData::cuboid(Vec3::new(-0.01, 0.0, -1.0), Vec3::new(0.01, 2.0, 1.0), false),
        wall,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(-1.0, 1.2, 0.0),
        intensity: 10.0,
        color: Vec3::ONE,
        range: None,
    });
    b
}
