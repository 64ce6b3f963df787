//! glTF 2.0 → `Scene`. Buffers are imported with `gltf::import_buffers`; images are decoded here,
//! only those a base colour needs, so an unknown image format elsewhere does not stop a bake.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use base64::Engine;
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4Swizzles};
use gltf::Gltf;
use sha2::{Digest, Sha256};

use super::emitter::Emitter;
use super::texture::{Texture, Wrap};
use super::{Bounds, Instance, Material, MaterialTexture, PrimitiveRange, Scene, SourceFile};
use crate::error::{BakeError, Result};
use crate::light::{Light, LightKind};

pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Loads a .gltf or .glb file.
pub fn load(path: &Path, scene_index: Option<usize>) -> Result<Scene> {
    let bytes = std::fs::read(path).map_err(|e| BakeError::input(path, format!("cannot read: {e}")))?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    load_bytes(path, &bytes, Some(&base), scene_index)
}

/// Loads a glTF held in memory (a .glb, or a .gltf with data: URIs), e.g. the built-in scene.
pub fn load_slice(label: &Path, bytes: &[u8], scene_index: Option<usize>) -> Result<Scene> {
    load_bytes(label, bytes, None, scene_index)
}

fn load_bytes(path: &Path, bytes: &[u8], base: Option<&Path>, scene_index: Option<usize>) -> Result<Scene> {
    // The gltf crate panics on some malformed documents (an attribute naming a missing
    // accessor, a stride shorter than its element): those become input errors too.
    crate::error::guard(
        || load_document(path, bytes, base, scene_index),
        |msg| BakeError::input(path, format!("malformed glTF (the glTF reader failed: {msg})")),
    )
}

fn load_document(path: &Path, bytes: &[u8], base: Option<&Path>, scene_index: Option<usize>) -> Result<Scene> {
    let err = |m: String| BakeError::input(path, m);
    let gltf = Gltf::from_slice(bytes).map_err(|e| err(describe_gltf_error(&e)))?;
    let Gltf { document, blob } = gltf;
    let version = &document.as_json().asset.version;
    if !version.starts_with("2.") {
        return Err(err(format!("is glTF {version}; lightbake reads glTF 2.0")));
    }
    for ext in document.extensions_required() {
        if !SUPPORTED_REQUIRED.contains(&ext) {
            return Err(err(format!(
                "requires extension {ext}, which lightbake does not support"
            )));
        }
    }
    let buffers = gltf::import_buffers(&document, base, blob)
        .map_err(|e| err(format!("cannot load buffers: {}", describe_gltf_error(&e))))?;

    let mut sources = vec![SourceFile {
        role: "scene".into(),
        path: path.display().to_string(),
        sha256: sha256_hex(bytes),
    }];
    for b in document.buffers() {
        let name = match b.source() {
            gltf::buffer::Source::Bin => "GLB BIN chunk".to_string(),
            gltf::buffer::Source::Uri(u) if u.starts_with("data:") => "data URI".to_string(),
            gltf::buffer::Source::Uri(u) => u.to_string(),
        };
        sources.push(SourceFile {
            role: format!("buffer {}", b.index()),
            path: name,
            sha256: sha256_hex(&buffers[b.index()]),
        });
    }

    validate_accessors(path, &document, &buffers)?;

    let mut loader = Loader {
        path,
        base,
        buffers: &buffers,
        images: HashMap::new(),
        warnings: Vec::new(),
    };
    for image in document.images() {
        let data = loader.image_bytes(&image)?;
        sources.push(SourceFile {
            role: format!("image {}", image.index()),
            path: match image.source() {
                gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => uri.to_string(),
                _ => "embedded".to_string(),
            },
            sha256: sha256_hex(&data),
        });
    }

    let mut materials: Vec<Material> = Vec::new();
    for m in document.materials() {
        materials.push(loader.material(&m)?);
    }
    let default_material = materials.len();
    materials.push(Material {
        name: "glTF default".into(),
        base_color: Vec3::ONE,
        base_color_texture: None,
        double_sided: false,
        emissive: Vec3::ZERO,
        emissive_texture: None,
    });

    let scene = match scene_index {
        Some(i) => document
            .scenes()
            .nth(i)
            .ok_or_else(|| err(format!("has no scene {i} (it has {})", document.scenes().len())))?,
        None => document
            .default_scene()
            .or_else(|| document.scenes().next())
            .ok_or_else(|| err("contains no scene".into()))?,
    };

    let mut instances = Vec::new();
    let mut lights = Vec::new();
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    stack.reverse();
    let mut visited = 0usize;
    while let Some((node, parent)) = stack.pop() {
        visited += 1;
        if visited > 1_000_000 {
            return Err(err("node hierarchy is cyclic or absurdly deep".into()));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        let world = parent * local;
        if !world.is_finite() {
            return Err(err(format!("node {} has a non-finite transform", node.index())));
        }
        if let Some(mesh) = node.mesh()
            && let Some(inst) = loader.instance(&node, &mesh, world, default_material)?
        {
            instances.push(inst);
        }
        if let Some(light) = node.light() {
            lights.push(make_light(&light, world));
        }
        let children: Vec<_> = node.children().map(|c| (c, world)).collect();
        stack.extend(children.into_iter().rev());
    }

    let mut bounds = Bounds::EMPTY;
    for inst in &instances {
        for &p in &inst.positions {
            bounds.grow(p);
        }
    }
    // Beyond this, areas and squared distances overflow f32 and unwrapping breaks down.
    if let Some(inst) = instances
        .iter()
        .find(|i| i.positions.iter().any(|p| p.abs().max_element() > MAX_COORDINATE))
    {
        return Err(err(format!(
            "node {} {:?} has a vertex more than {MAX_COORDINATE:e} m from the origin; that is not a scene lightbake can bake",
            inst.node, inst.node_name
        )));
    }
    if instances.is_empty() || bounds.is_empty() {
        return Err(err("the scene has no triangle geometry to bake".into()));
    }
    let emitters: Vec<Emitter> = instances
        .iter()
        .enumerate()
        .flat_map(|(i, inst)| Emitter::of_instance(i as u32, inst, &materials))
        .collect();
    if lights.is_empty() && emitters.is_empty() {
        return Err(err(
            "the scene has no light: no KHR_lights_punctual light and no emissive surface".into(),
        ));
    }

    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "scene".into());
    let warnings = loader.warnings;
    // The output is patched from the input's own JSON, not from gltf-json's typed round trip:
    // that one rewrites some extensions (KHR_texture_transform gains `"texCoord": null`, which
    // glTF-Validator rejects).
    let json_bytes: Vec<u8> = if bytes.starts_with(b"glTF") {
        gltf::Glb::from_slice(bytes)
            .map_err(|e| err(format!("malformed GLB: {e}")))?
            .json
            .into_owned()
    } else {
        bytes.to_vec()
    };
    let document_json: serde_json::Value =
        serde_json::from_slice(&json_bytes).map_err(|e| err(format!("malformed glTF JSON: {e}")))?;
    Ok(Scene {
        document: document_json,
        buffers: buffers.into_iter().map(|b| b.0).collect(),
        base_dir: base.map(Path::to_path_buf),
        path: path.to_path_buf(),
        stem,
        instances,
        materials,
        lights,
        emitters,
        bounds,
        sources,
        warnings,
    })
}

/// Largest world coordinate accepted, in metres (a hundred thousand kilometres).
const MAX_COORDINATE: f32 = 1e8;

/// Extensions that may be required: ones we read, or ones that do not change diffuse transport.
const SUPPORTED_REQUIRED: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_texture_transform",
    "KHR_materials_emissive_strength",
    "KHR_materials_unlit",
    "KHR_mesh_quantization",
];

fn describe_gltf_error(e: &gltf::Error) -> String {
    match e {
        gltf::Error::Io(io) => format!("I/O error: {io}"),
        gltf::Error::Binary(b) => format!("malformed GLB: {b:?}"),
        gltf::Error::Deserialize(d) => format!("malformed glTF JSON: {d}"),
        gltf::Error::Validation(v) => {
            let first = v
                .first()
                .map(|(p, e)| format!("{}: {e}", p.as_str()))
                .unwrap_or_default();
            format!("invalid glTF ({} problem(s)), first: {first}", v.len())
        }
        gltf::Error::BufferLength {
            buffer,
            expected,
            actual,
        } => {
            format!("buffer {buffer} is {actual} bytes, shorter than its declared {expected}")
        }
        other => other.to_string(),
    }
}

/// Checks every accessor's byte range against its buffer view and buffer, so that reading never
/// goes out of bounds on a truncated or lying file.
fn validate_accessors(path: &Path, doc: &gltf::Document, buffers: &[gltf::buffer::Data]) -> Result<()> {
    let check_view = |view: &gltf::buffer::View, what: &str| -> Result<()> {
        let len = buffers[view.buffer().index()].len();
        let end = view.offset().checked_add(view.length());
        if end.is_none_or(|e| e > len) {
            return Err(BakeError::input(
                path,
                format!(
                    "{what}: buffer view {} (bytes {}..+{}) exceeds buffer {} of {len} bytes",
                    view.index(),
                    view.offset(),
                    view.length(),
                    view.buffer().index()
                ),
            ));
        }
        Ok(())
    };
    for a in doc.accessors() {
        let what = format!("accessor {}", a.index());
        let elem = a.size();
        if let Some(view) = a.view() {
            check_view(&view, &what)?;
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return Err(BakeError::input(
                    path,
                    format!(
                        "{what}: byteStride {stride} of buffer view {} is shorter than its {elem}-byte elements",
                        view.index()
                    ),
                ));
            }
            if a.count() > 0 {
                let need = (a.count() as u128 - 1) * stride as u128 + elem as u128 + a.offset() as u128;
                if need > view.length() as u128 {
                    return Err(BakeError::input(
                        path,
                        format!(
                            "{what}: {} elements of {elem} bytes need {need} bytes, but buffer view {} has {}",
                            a.count(),
                            view.index(),
                            view.length()
                        ),
                    ));
                }
            }
        }
        if let Some(sparse) = a.sparse() {
            if sparse.count() > a.count() {
                return Err(BakeError::input(path, format!("{what}: sparse count exceeds count")));
            }
            for (view, off, size) in [
                (
                    sparse.indices().view(),
                    sparse.indices().offset(),
                    sparse.indices().index_type().size(),
                ),
                (sparse.values().view(), sparse.values().offset(), elem),
            ] {
                check_view(&view, &what)?;
                let need = sparse.count() as u128 * size as u128 + off as u128;
                if need > view.length() as u128 {
                    return Err(BakeError::input(
                        path,
                        format!("{what}: sparse data exceeds its buffer view"),
                    ));
                }
            }
        }
    }
    Ok(())
}

struct Loader<'a> {
    path: &'a Path,
    base: Option<&'a Path>,
    buffers: &'a [gltf::buffer::Data],
    images: HashMap<(usize, Wrap, Wrap), Arc<Texture>>,
    warnings: Vec<String>,
}

impl Loader<'_> {
    fn err(&self, m: impl Into<String>) -> BakeError {
        BakeError::input(self.path, m)
    }

    fn image_bytes(&self, image: &gltf::Image) -> Result<Vec<u8>> {
        match image.source() {
            gltf::image::Source::View { view, .. } => {
                let data = &self.buffers[view.buffer().index()];
                let end = view.offset() + view.length();
                if end > data.len() {
                    return Err(self.err(format!("image {} lies outside its buffer", image.index())));
                }
                Ok(data[view.offset()..end].to_vec())
            }
            gltf::image::Source::Uri { uri, .. } => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let b64 = rest.split_once(";base64,").map(|(_, d)| d).ok_or_else(|| {
                        self.err(format!("image {} has a data URI that is not base64", image.index()))
                    })?;
                    base64::engine::general_purpose::STANDARD
                        .decode(b64)
                        .map_err(|e| self.err(format!("image {}: bad base64: {e}", image.index())))
                } else {
                    let base = self.base.ok_or_else(|| {
                        self.err(format!(
                            "image {} refers to external file {uri}, but the scene has no directory",
                            image.index()
                        ))
                    })?;
                    let file: PathBuf = base.join(percent_decode(uri));
                    std::fs::read(&file)
                        .map_err(|e| BakeError::input(&file, format!("cannot read image {}: {e}", image.index())))
                }
            }
        }
    }

    fn texture(&mut self, info: &gltf::texture::Info) -> Result<Arc<Texture>> {
        let tex = info.texture();
        let sampler = tex.sampler();
        let (ws, wt) = (Wrap::from(sampler.wrap_s()), Wrap::from(sampler.wrap_t()));
        let image = tex.source();
        let key = (image.index(), ws, wt);
        if let Some(t) = self.images.get(&key) {
            return Ok(t.clone());
        }
        let bytes = self.image_bytes(&image)?;
        let decoded = image::load_from_memory(&bytes)
            .map_err(|e| self.err(format!("cannot decode image {}: {e}", image.index())))?
            .to_rgb8();
        let (w, h) = decoded.dimensions();
        if w == 0 || h == 0 {
            return Err(self.err(format!("image {} is empty", image.index())));
        }
        let t = Arc::new(Texture::from_srgb8(w, h, decoded.as_raw(), ws, wt));
        self.images.insert(key, t.clone());
        Ok(t)
    }

    fn material(&mut self, m: &gltf::Material) -> Result<Material> {
        let pbr = m.pbr_metallic_roughness();
        let f = pbr.base_color_factor();
        let base_color_texture = match pbr.base_color_texture() {
            None => None,
            Some(info) => {
                let texture = self.texture(&info)?;
                let mut tex_coord = info.tex_coord();
                let mut transform = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
                if let Some(tt) = info.texture_transform() {
                    // KHR_texture_transform: uv' = T · R · S · uv.
                    let [ox, oy] = tt.offset();
                    let [sx, sy] = tt.scale();
                    let (s, c) = tt.rotation().sin_cos();
                    transform = [[c * sx, s * sy, ox], [-s * sx, c * sy, oy]];
                    if let Some(tc) = tt.tex_coord() {
                        tex_coord = tc;
                    }
                }
                if tex_coord > 1 {
                    self.warnings.push(format!(
                        "material {:?} reads its base colour from TEXCOORD_{tex_coord}; using TEXCOORD_0",
                        m.name().unwrap_or("")
                    ));
                    tex_coord = 0;
                }
                Some(MaterialTexture {
                    texture,
                    tex_coord,
                    transform,
                })
            }
        };
        let emissive_texture = match m.emissive_texture() {
            None => None,
            Some(info) => Some(MaterialTexture {
                texture: self.texture(&info)?,
                tex_coord: info.tex_coord().min(1),
                transform: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            }),
        };
        let strength = m.emissive_strength().unwrap_or(1.0);
        Ok(Material {
            name: m.name().unwrap_or("").to_string(),
            base_color: Vec3::new(f[0], f[1], f[2]),
            base_color_texture,
            double_sided: m.double_sided(),
            emissive: Vec3::from(m.emissive_factor()) * strength,
            emissive_texture,
        })
    }

    fn instance(
        &mut self,
        node: &gltf::Node,
        mesh: &gltf::Mesh,
        world: Mat4,
        default_material: usize,
    ) -> Result<Option<Instance>> {
        let linear = Mat3::from_mat4(world);
        let det = linear.determinant();
        if det.abs() < 1e-30 || !det.is_finite() {
            self.warnings
                .push(format!("node {} has a singular transform; skipped", node.index()));
            return Ok(None);
        }
        let normal_matrix = linear.inverse().transpose();
        let mirrored = det < 0.0;
        let mut inst = Instance {
            node: node.index(),
            node_name: node.name().unwrap_or("").to_string(),
            mesh: mesh.index(),
            primitives: Vec::new(),
            local_positions: Vec::new(),
            positions: Vec::new(),
            normals: Vec::new(),
            uv0: Vec::new(),
            uv1: Some(Vec::new()),
            triangles: Vec::new(),
            triangle_material: Vec::new(),
            scale: det.abs().cbrt(),
            lightmap_scale: lightmap_scale(node.extras(), mesh.extras()),
            mirrored,
        };
        let buffers = self.buffers;
        for prim in mesh.primitives() {
            let what = format!("mesh {} primitive {}", mesh.index(), prim.index());
            if prim.mode() != gltf::mesh::Mode::Triangles {
                self.warnings.push(format!(
                    "{what}: mode {:?} is not a triangle list; skipped",
                    prim.mode()
                ));
                continue;
            }
            let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
            let positions: Vec<[f32; 3]> = reader
                .read_positions()
                .ok_or_else(|| self.err(format!("{what} has no POSITION data")))?
                .collect();
            if let Some(v) = positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
                return Err(self.err(format!("{what}: POSITION {v} is not finite")));
            }
            let n = positions.len();
            let normals: Option<Vec<[f32; 3]>> = reader.read_normals().map(|r| r.collect());
            if normals.as_ref().is_some_and(|v| v.len() != n) {
                return Err(self.err(format!("{what}: NORMAL count differs from POSITION count")));
            }
            let uv0: Option<Vec<[f32; 2]>> = reader.read_tex_coords(0).map(|r| r.into_f32().collect());
            let uv1: Option<Vec<[f32; 2]>> = reader.read_tex_coords(1).map(|r| r.into_f32().collect());
            for (uv, name) in [(&uv0, "TEXCOORD_0"), (&uv1, "TEXCOORD_1")] {
                if let Some(u) = uv {
                    if u.len() != n {
                        return Err(self.err(format!("{what}: {name} count differs from POSITION count")));
                    }
                    if u.iter().any(|c| !c[0].is_finite() || !c[1].is_finite()) {
                        return Err(self.err(format!("{what}: {name} holds a non-finite value")));
                    }
                }
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(r) => r.into_u32().collect(),
                None => (0..n as u32).collect(),
            };
            if !indices.len().is_multiple_of(3) {
                return Err(self.err(format!("{what}: {} indices is not a multiple of 3", indices.len())));
            }
            if let Some(&bad) = indices.iter().find(|&&i| i as usize >= n) {
                return Err(self.err(format!("{what}: index {bad} is out of range for {n} vertices")));
            }
            let first_vertex = inst.positions.len() as u32;
            let first_triangle = inst.triangles.len() as u32;
            let material = prim.material().index().unwrap_or(default_material);
            for (k, p) in positions.iter().enumerate() {
                inst.local_positions.push(*p);
                inst.positions.push((world * Vec3::from(*p).extend(1.0)).xyz());
                let nrm = normals
                    .as_ref()
                    .map(|v| (normal_matrix * Vec3::from(v[k])).normalize_or_zero())
                    .unwrap_or(Vec3::ZERO);
                inst.normals.push(nrm);
                inst.uv0
                    .push(uv0.as_ref().map(|u| Vec2::from(u[k])).unwrap_or(Vec2::ZERO));
            }
            match (&mut inst.uv1, &uv1) {
                (Some(dst), Some(src)) => dst.extend(src.iter().map(|u| Vec2::from(*u))),
                (slot, _) => *slot = None,
            }
            for t in indices.chunks_exact(3) {
                let (a, b, c) = (t[0] + first_vertex, t[1] + first_vertex, t[2] + first_vertex);
                inst.triangles.push(if mirrored { [a, c, b] } else { [a, b, c] });
                inst.triangle_material.push(material as u32);
            }
            inst.primitives.push(PrimitiveRange {
                primitive: prim.index(),
                material,
                first_vertex,
                vertex_count: n as u32,
                first_triangle,
                triangle_count: inst.triangles.len() as u32 - first_triangle,
            });
        }
        if inst.triangles.is_empty() {
            return Ok(None);
        }
        Ok(Some(inst))
    }
}

fn make_light(light: &gltf::khr_lights_punctual::Light, world: Mat4) -> Light {
    use gltf::khr_lights_punctual::Kind;
    let kind = match light.kind() {
        Kind::Point => LightKind::Point,
        Kind::Directional => LightKind::Directional,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => LightKind::Spot {
            inner_cone_angle,
            outer_cone_angle: outer_cone_angle.clamp(1e-4, std::f32::consts::FRAC_PI_2),
        },
    };
    let direction = (world * glam::Vec4::new(0.0, 0.0, -1.0, 0.0))
        .xyz()
        .normalize_or(Vec3::NEG_Z);
    Light {
        name: light.name().unwrap_or("").to_string(),
        kind,
        position: world.w_axis.xyz(),
        direction,
        color: light.color(),
        intensity: light.intensity().max(0.0),
        range: light.range().filter(|r| *r > 0.0),
        gltf_light: Some(light.index()),
    }
}

fn percent_decode(uri: &str) -> String {
    urlencoding::decode(uri)
        .map(|c| c.into_owned())
        .unwrap_or_else(|_| uri.to_string())
}

/// `extras.lightbake.lightmap_scale` of the node, else of the mesh, else 1; non-positive or
/// non-finite values are ignored.
fn lightmap_scale(node: &gltf::json::Extras, mesh: &gltf::json::Extras) -> f32 {
    let read = |e: &gltf::json::Extras| -> Option<f32> {
        let raw = e.as_ref()?;
        let v: serde_json::Value = serde_json::from_str(raw.get()).ok()?;
        let s = v["lightbake"]["lightmap_scale"].as_f64()? as f32;
        (s.is_finite() && s > 0.0).then_some(s)
    };
    read(node).or_else(|| read(mesh)).unwrap_or(1.0)
}
