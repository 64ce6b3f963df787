//! The patched glTF: the input document with everything preserved, one buffer `<stem>.bin`,
//! TEXCOORD_1 on every baked primitive and `MOZ_lightmap` on its material. Where unwrapping
//! split vertices, every vertex attribute (and morph target) is re-emitted through xref.
//! Meshes drawn by several nodes are duplicated so each instance has its own TEXCOORD_1, and
//! materials are duplicated per lightmap page.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::unwrap::Atlas;

/// A lightmap page as the glTF refers to it.
pub struct PageRef {
    pub png: String,
    /// Irradiance E in lux.
    pub exr: Option<String>,
    /// E/π, the radiance of a white Lambertian surface (Bevy's lightmap unit).
    pub ktx2: Option<String>,
    /// Texel value × intensity = combined irradiance (lux).
    pub intensity: f32,
}

/// The files the patched document consists of.
pub struct PatchedGltf {
    pub json: Vec<u8>,
    pub bin: Vec<u8>,
    /// External images to copy: (source path, destination relative to the output directory).
    pub copies: Vec<(PathBuf, String)>,
}

/// The top-level array `key`, created when missing (or null).
fn array_mut<'a>(doc: &'a mut Value, key: &str) -> &'a mut Vec<Value> {
    let obj = doc.as_object_mut().expect("a glTF document is a JSON object");
    let slot = obj.entry(key).or_insert_with(|| json!([]));
    if !slot.is_array() {
        *slot = json!([]);
    }
    slot.as_array_mut().expect("just made an array")
}

fn bad(scene: &Scene, m: impl Into<String>) -> BakeError {
    BakeError::input(&scene.path, m)
}

fn component_size(ct: u64) -> Option<usize> {
    match ct {
        5120 | 5121 => Some(1),
        5122 | 5123 => Some(2),
        5125 | 5126 => Some(4),
        _ => None,
    }
}

fn type_count(t: &str) -> Option<usize> {
    Some(match t {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT2" => 4,
        "MAT3" => 9,
        "MAT4" => 16,
        _ => return None,
    })
}

struct Reader<'a> {
    scene: &'a Scene,
    doc: &'a Value,
}

impl Reader<'_> {
    fn view_bytes(&self, view: u64) -> Result<(&[u8], usize)> {
        let v = &self.doc["bufferViews"][view as usize];
        let buffer = v["buffer"]
            .as_u64()
            .ok_or_else(|| bad(self.scene, format!("buffer view {view} has no buffer")))?;
        let data = self
            .scene
            .buffers
            .get(buffer as usize)
            .ok_or_else(|| bad(self.scene, format!("buffer view {view} names missing buffer {buffer}")))?;
        let off = v["byteOffset"].as_u64().unwrap_or(0) as usize;
        let len = v["byteLength"].as_u64().unwrap_or(0) as usize;
        let stride = v["byteStride"].as_u64().unwrap_or(0) as usize;
        let slice = data
            .get(off..off.saturating_add(len))
            .ok_or_else(|| bad(self.scene, format!("buffer view {view} exceeds its buffer")))?;
        Ok((slice, stride))
    }

    /// Every element of accessor `a`, tightly packed, and the element size in bytes.
    fn elements(&self, a: usize) -> Result<(Vec<u8>, usize)> {
        let acc = &self.doc["accessors"][a];
        let ct = acc["componentType"].as_u64().unwrap_or(0);
        let cs = component_size(ct).ok_or_else(|| bad(self.scene, format!("accessor {a}: bad componentType")))?;
        let tc = type_count(acc["type"].as_str().unwrap_or(""))
            .ok_or_else(|| bad(self.scene, format!("accessor {a}: bad type")))?;
        let elem = cs * tc;
        let count = acc["count"].as_u64().unwrap_or(0) as usize;
        let mut out = vec![0u8; count * elem];
        if let Some(view) = acc["bufferView"].as_u64() {
            let (bytes, stride) = self.view_bytes(view)?;
            let stride = if stride == 0 { elem } else { stride };
            let off = acc["byteOffset"].as_u64().unwrap_or(0) as usize;
            for i in 0..count {
                let s = off + i * stride;
                let src = bytes
                    .get(s..s + elem)
                    .ok_or_else(|| bad(self.scene, format!("accessor {a} exceeds its buffer view")))?;
                out[i * elem..(i + 1) * elem].copy_from_slice(src);
            }
        }
        if let Some(sp) = acc.get("sparse") {
            let n = sp["count"].as_u64().unwrap_or(0) as usize;
            let iv = &sp["indices"];
            let ics = component_size(iv["componentType"].as_u64().unwrap_or(0)).unwrap_or(4);
            let (ib, _) = self.view_bytes(iv["bufferView"].as_u64().unwrap_or(u64::MAX))?;
            let ioff = iv["byteOffset"].as_u64().unwrap_or(0) as usize;
            let vv = &sp["values"];
            let (vb, _) = self.view_bytes(vv["bufferView"].as_u64().unwrap_or(u64::MAX))?;
            let voff = vv["byteOffset"].as_u64().unwrap_or(0) as usize;
            for k in 0..n {
                let raw = ib
                    .get(ioff + k * ics..ioff + (k + 1) * ics)
                    .ok_or_else(|| bad(self.scene, format!("accessor {a}: sparse indices exceed their view")))?;
                let idx = match ics {
                    1 => raw[0] as usize,
                    2 => u16::from_le_bytes([raw[0], raw[1]]) as usize,
                    _ => u32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]) as usize,
                };
                let src = vb
                    .get(voff + k * elem..voff + (k + 1) * elem)
                    .ok_or_else(|| bad(self.scene, format!("accessor {a}: sparse values exceed their view")))?;
                if idx < count {
                    out[idx * elem..(idx + 1) * elem].copy_from_slice(src);
                }
            }
        }
        Ok((out, elem))
    }
}

/// Appends data to the output buffer as a new buffer view and returns its index.
struct BinWriter {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    view_base: usize,
    accessor_base: usize,
}

impl BinWriter {
    fn align(&mut self, a: usize) {
        while !self.bin.len().is_multiple_of(a) {
            self.bin.push(0);
        }
    }

    /// A vertex attribute view: elements padded to 4-byte multiples as glTF requires.
    fn vertex_view(&mut self, data: &[u8], elem: usize) -> usize {
        self.align(4);
        let padded = elem.div_ceil(4) * 4;
        let offset = self.bin.len();
        for e in data.chunks_exact(elem) {
            self.bin.extend_from_slice(e);
            self.bin.extend(std::iter::repeat_n(0u8, padded - elem));
        }
        let mut v = json!({"buffer": 0, "byteOffset": offset, "byteLength": self.bin.len() - offset, "target": 34962});
        if padded != elem {
            v["byteStride"] = json!(padded);
        }
        self.views.push(v);
        self.view_base + self.views.len() - 1
    }

    fn index_view(&mut self, indices: &[u32]) -> usize {
        self.align(4);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytemuck::cast_slice(indices));
        self.views
            .push(json!({"buffer": 0, "byteOffset": offset, "byteLength": indices.len() * 4, "target": 34963}));
        self.view_base + self.views.len() - 1
    }

    fn accessor(&mut self, v: Value) -> usize {
        self.accessors.push(v);
        self.accessor_base + self.accessors.len() - 1
    }
}

/// Re-emits accessor `a` gathered at `picks` (indices into its elements).
fn remap_accessor(r: &Reader, w: &mut BinWriter, a: usize, picks: &[u32]) -> Result<usize> {
    let (data, elem) = r.elements(a)?;
    let count = data.len() / elem.max(1);
    let mut out = Vec::with_capacity(picks.len() * elem);
    for &p in picks {
        let p = p as usize;
        if p >= count {
            return Err(bad(r.scene, format!("accessor {a}: vertex {p} out of range")));
        }
        out.extend_from_slice(&data[p * elem..(p + 1) * elem]);
    }
    let view = w.vertex_view(&out, elem);
    let src = &r.doc["accessors"][a];
    let mut acc = json!({
        "bufferView": view,
        "componentType": src["componentType"],
        "count": picks.len(),
        "type": src["type"],
    });
    if src["normalized"].as_bool() == Some(true) {
        acc["normalized"] = json!(true);
    }
    // min/max are required on POSITION; recompute them for float data.
    if src.get("min").is_some() && src["componentType"].as_u64() == Some(5126) {
        let n = elem / 4;
        let mut lo = vec![f32::INFINITY; n];
        let mut hi = vec![f32::NEG_INFINITY; n];
        for e in out.chunks_exact(elem) {
            for k in 0..n {
                let v = f32::from_le_bytes([e[4 * k], e[4 * k + 1], e[4 * k + 2], e[4 * k + 3]]);
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
        if !picks.is_empty() {
            acc["min"] = json!(lo);
            acc["max"] = json!(hi);
        }
    }
    Ok(w.accessor(acc))
}

fn float_accessor(w: &mut BinWriter, uv: &[[f32; 2]]) -> usize {
    let view = w.vertex_view(bytemuck::cast_slice(uv), 8);
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for u in uv {
        for k in 0..2 {
            lo[k] = lo[k].min(u[k]);
            hi[k] = hi[k].max(u[k]);
        }
    }
    w.accessor(
        json!({"bufferView": view, "componentType": 5126, "count": uv.len(), "type": "VEC2", "min": lo, "max": hi}),
    )
}

/// TEXCOORD_n → TEXCOORD_{n+1} for n ≥ 1, freeing TEXCOORD_1 for the lightmap.
fn shifted_semantic(sem: &str) -> String {
    match sem.strip_prefix("TEXCOORD_").and_then(|n| n.parse::<u32>().ok()) {
        Some(n) if n >= 1 => format!("TEXCOORD_{}", n + 1),
        _ => sem.to_string(),
    }
}

/// Renumbers every `texCoord` ≥ 1 in a material (texture infos and KHR_texture_transform).
fn shift_tex_coords(v: &mut Value) {
    match v {
        Value::Object(map) => {
            for (k, x) in map.iter_mut() {
                if k == "texCoord" {
                    if let Some(n) = x.as_u64().filter(|&n| n >= 1) {
                        *x = json!(n + 1);
                    }
                } else {
                    shift_tex_coords(x);
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(shift_tex_coords),
        _ => {}
    }
}

/// Builds the patched document. `pages` describes each lightmap page; `stem` names the .bin.
pub fn patch(scene: &Scene, atlas: &Atlas, pages: &[PageRef], stem: &str) -> Result<PatchedGltf> {
    let mut doc = scene.document.clone();
    let r = Reader {
        scene,
        doc: &scene.document,
    };
    let mut w = merge_buffers(&mut doc, scene);
    let copies = carry_images(&mut doc, scene);
    let page_texture = lightmap_textures(&mut doc, pages);
    let mut materials = Materials::new(&doc, atlas, pages, page_texture);
    patch_meshes(&mut doc, &r, &mut w, atlas, &mut materials)?;
    mark_baked_lights(&mut doc, scene);
    finish(&mut doc, &mut w, stem);
    let json = serde_json::to_vec_pretty(&doc).map_err(|e| BakeError::Internal(format!("glTF serialisation: {e}")))?;
    Ok(PatchedGltf {
        json,
        bin: w.bin,
        copies,
    })
}

/// Marks each `KHR_lights_punctual` light the lightmaps hold (`extras.lightbake.baked`), so an
/// engine can keep it from lighting the lightmapped meshes a second time, and lists them, with
/// the lightmaps' units, in `asset.extras.lightbake`.
fn mark_baked_lights(doc: &mut Value, scene: &Scene) {
    let mut baked: Vec<usize> = scene.lights.iter().filter_map(|l| l.gltf_light).collect();
    baked.sort_unstable();
    baked.dedup();
    for &i in &baked {
        let light = &mut doc["extensions"]["KHR_lights_punctual"]["lights"][i];
        if light.is_object() {
            if !light["extras"].is_object() {
                light["extras"] = json!({});
            }
            light["extras"]["lightbake"] = json!({"baked": true});
        }
    }
    if !doc["asset"]["extras"].is_object() {
        doc["asset"]["extras"] = json!({});
    }
    doc["asset"]["extras"]["lightbake"] = json!({
        "baked_lights": baked,
        "emitters_baked": !scene.emitters.is_empty(),
        "png_unit": "lux ÷ MOZ_lightmap intensity",
        "exr_unit": "lux (irradiance E)",
        "ktx2_unit": "E/π (white Lambertian radiance, cd/m²)",
    });
}

/// One buffer: the input buffers back to back, 16-byte aligned, views re-pointed.
fn merge_buffers(doc: &mut Value, scene: &Scene) -> BinWriter {
    let mut w = BinWriter {
        bin: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
        view_base: doc.get("bufferViews").and_then(Value::as_array).map_or(0, |a| a.len()),
        accessor_base: doc.get("accessors").and_then(Value::as_array).map_or(0, |a| a.len()),
    };
    let mut buffer_base = Vec::new();
    for (i, data) in scene.buffers.iter().enumerate() {
        w.align(16);
        buffer_base.push(w.bin.len());
        let declared = doc["buffers"][i]["byteLength"].as_u64().unwrap_or(data.len() as u64) as usize;
        w.bin.extend_from_slice(&data[..declared.min(data.len())]);
    }
    if let Some(views) = doc.get_mut("bufferViews").and_then(Value::as_array_mut) {
        for v in views {
            let b = v["buffer"].as_u64().unwrap_or(0) as usize;
            let off = v["byteOffset"].as_u64().unwrap_or(0) as usize + buffer_base.get(b).copied().unwrap_or(0);
            v["buffer"] = json!(0);
            v["byteOffset"] = json!(off);
        }
    }
    w
}

/// External images travel with the output: (source file, path in the output) of each, with
/// unsafe paths (absolute, or leaving the directory) renamed under images/.
fn carry_images(doc: &mut Value, scene: &Scene) -> Vec<(std::path::PathBuf, String)> {
    let mut copies = Vec::new();
    let (Some(images), Some(base)) = (
        doc.get_mut("images").and_then(Value::as_array_mut),
        scene.base_dir.as_ref(),
    ) else {
        return copies;
    };
    for (i, img) in images.iter_mut().enumerate() {
        let Some(uri) = img["uri"].as_str().map(str::to_string) else {
            continue;
        };
        if uri.starts_with("data:") {
            continue;
        }
        let decoded = urlencoding::decode(&uri).map(|c| c.into_owned()).unwrap_or(uri.clone());
        let rel = Path::new(&decoded);
        let safe = rel.is_relative() && rel.components().all(|c| matches!(c, std::path::Component::Normal(_)));
        let dest = if safe {
            decoded.clone()
        } else {
            let name = rel
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("image{i}"));
            let dest = format!("images/{i}-{name}");
            img["uri"] = json!(urlencoding::encode(&dest).replace("%2F", "/"));
            dest
        };
        copies.push((base.join(&decoded), dest));
    }
    copies
}

/// Lightmap textures, one per page, with one clamped bilinear sampler; returns their indices.
fn lightmap_textures(doc: &mut Value, pages: &[PageRef]) -> Vec<usize> {
    let samplers = array_mut(doc, "samplers");
    let sampler = samplers.len();
    samplers.push(json!({"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}));
    let mut page_texture = Vec::new();
    for p in pages {
        let mut extras = json!({"intensity": p.intensity, "unit": "lux", "quantity": "irradiance"});
        if let Some(exr) = &p.exr {
            extras["exr"] = json!(exr);
        }
        if let Some(ktx2) = &p.ktx2 {
            extras["ktx2"] = json!(ktx2);
            extras["ktx2_quantity"] = json!("irradiance / π: white Lambertian radiance, cd/m²");
        }
        let images = array_mut(doc, "images");
        let image = images.len();
        images.push(json!({
            "uri": p.png, "mimeType": "image/png", "name": format!("lightmap {}", p.png),
            "extras": {"lightbake": extras},
        }));
        let textures = array_mut(doc, "textures");
        page_texture.push(textures.len());
        textures.push(json!({"source": image, "sampler": sampler}));
    }
    page_texture
}

/// Materials per (material, page): the first page a material meets patches it in place, later
/// pages get copies. New lightmap UVs take TEXCOORD_1, so existing TEXCOORD_n (n ≥ 1) move up
/// one slot, and the materials' texture references follow them.
struct Materials<'p> {
    shift_texcoords: bool,
    pages: &'p [PageRef],
    page_texture: Vec<usize>,
    made: HashMap<(Option<usize>, u32), usize>,
    patched_once: Vec<bool>,
}

impl<'p> Materials<'p> {
    fn new(doc: &Value, atlas: &Atlas, pages: &'p [PageRef], page_texture: Vec<usize>) -> Self {
        Materials {
            shift_texcoords: atlas.instances.iter().any(|i| i.remapped),
            pages,
            page_texture,
            made: HashMap::new(),
            patched_once: vec![false; doc.get("materials").and_then(Value::as_array).map_or(0, |a| a.len())],
        }
    }

    /// The material to draw input material `src` (or the default) on lightmap `page` with.
    fn for_page(&mut self, doc: &mut Value, src: Option<usize>, page: u32) -> usize {
        if let Some(&m) = self.made.get(&(src, page)) {
            return m;
        }
        let mut mat = match src {
            Some(m) => doc["materials"][m].clone(),
            None => json!({"name": "lightbake default"}),
        };
        if self.shift_texcoords {
            shift_tex_coords(&mut mat);
        }
        let lm = json!({"index": self.page_texture[page as usize], "texCoord": 1, "intensity": self.pages[page as usize].intensity});
        if !mat["extensions"].is_object() {
            mat["extensions"] = json!({});
        }
        mat["extensions"]["MOZ_lightmap"] = lm;
        let materials = array_mut(doc, "materials");
        let idx = match src {
            Some(m) if !self.patched_once[m] => {
                self.patched_once[m] = true;
                materials[m] = mat;
                m
            }
            _ => {
                if let Some(name) = mat["name"].as_str() {
                    mat["name"] = json!(format!("{name} (lightmap page {page})"));
                }
                materials.push(mat);
                materials.len() - 1
            }
        };
        self.made.insert((src, page), idx);
        idx
    }
}

/// Meshes: the first instance of a mesh patches it in place, later ones get copies.
fn patch_meshes(
    doc: &mut Value,
    r: &Reader,
    w: &mut BinWriter,
    atlas: &Atlas,
    materials: &mut Materials,
) -> Result<()> {
    let scene = r.scene;
    let original_meshes = doc["meshes"].clone();
    let mut mesh_used: HashMap<usize, bool> = HashMap::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        let ia = &atlas.instances[i];
        let mut mesh = original_meshes[inst.mesh].clone();
        for pr in &inst.primitives {
            let prim = &mut mesh["primitives"][pr.primitive];
            let src_prim = &original_meshes[inst.mesh]["primitives"][pr.primitive];
            if ia.remapped {
                remap_primitive(r, w, ia, pr, inst.mesh, src_prim, prim)?;
            }
            let src_material = src_prim["material"].as_u64().map(|m| m as usize);
            prim["material"] = json!(materials.for_page(doc, src_material, ia.page));
        }
        let first = !mesh_used.contains_key(&inst.mesh);
        mesh_used.insert(inst.mesh, true);
        let target = if first {
            doc["meshes"][inst.mesh] = mesh;
            inst.mesh
        } else {
            if let Some(name) = mesh["name"].as_str() {
                mesh["name"] = json!(format!("{name} (node {})", inst.node));
            }
            let meshes = array_mut(doc, "meshes");
            meshes.push(mesh);
            meshes.len() - 1
        };
        doc["nodes"][inst.node]["mesh"] = json!(target);
    }
    Ok(())
}

/// Re-emits one primitive whose vertices unwrapping split: every attribute and morph target
/// gathered through uvunwrap's xref, the lightmap UVs as TEXCOORD_1, and a new index buffer.
fn remap_primitive(
    r: &Reader,
    w: &mut BinWriter,
    ia: &crate::unwrap::InstanceAtlas,
    pr: &crate::scene::PrimitiveRange,
    mesh: usize,
    src_prim: &Value,
    prim: &mut Value,
) -> Result<()> {
    let scene = r.scene;
    let tris = pr.first_triangle as usize..(pr.first_triangle + pr.triangle_count) as usize;
    // Output vertices this primitive uses, in first-use order.
    let mut local: HashMap<u32, u32> = HashMap::new();
    let mut order: Vec<u32> = Vec::new();
    let mut indices = Vec::with_capacity(tris.len() * 3);
    for t in tris {
        for &o in &ia.triangles[t] {
            let l = *local.entry(o).or_insert_with(|| {
                order.push(o);
                order.len() as u32 - 1
            });
            indices.push(l);
        }
    }
    let picks: Vec<u32> = order.iter().map(|&o| ia.xref[o as usize] - pr.first_vertex).collect();
    let mut attrs = serde_json::Map::new();
    if let Some(src_attrs) = src_prim["attributes"].as_object() {
        for (sem, acc) in src_attrs {
            let a = acc
                .as_u64()
                .ok_or_else(|| bad(scene, format!("mesh {mesh} has a bad {sem} accessor")))?;
            attrs.insert(shifted_semantic(sem), json!(remap_accessor(r, w, a as usize, &picks)?));
        }
    }
    let uv1: Vec<[f32; 2]> = order.iter().map(|&o| ia.uv[o as usize].to_array()).collect();
    let uv1_accessor = float_accessor(w, &uv1);
    attrs.insert("TEXCOORD_1".into(), json!(uv1_accessor));
    // TEXCOORD_n must be contiguous from 0; with no TEXCOORD_0, the lightmap UVs serve for both.
    attrs.entry("TEXCOORD_0").or_insert(json!(uv1_accessor));
    prim["attributes"] = Value::Object(attrs);
    if let Some(targets) = src_prim["targets"].as_array() {
        let mut new_targets = Vec::new();
        for t in targets {
            let mut nt = serde_json::Map::new();
            for (sem, acc) in t.as_object().into_iter().flatten() {
                let a = acc.as_u64().ok_or_else(|| bad(scene, "bad morph target accessor"))?;
                nt.insert(sem.clone(), json!(remap_accessor(r, w, a as usize, &picks)?));
            }
            new_targets.push(Value::Object(nt));
        }
        prim["targets"] = json!(new_targets);
    }
    let iv = w.index_view(&indices);
    let index_accessor =
        w.accessor(json!({"bufferView": iv, "componentType": 5125, "count": indices.len(), "type": "SCALAR"}));
    prim["indices"] = json!(index_accessor);
    Ok(())
}

/// Appends the new views and accessors and the single buffer, and declares the extension.
fn finish(doc: &mut Value, w: &mut BinWriter, stem: &str) {
    w.align(4);
    array_mut(doc, "bufferViews").append(&mut w.views);
    array_mut(doc, "accessors").append(&mut w.accessors);
    let obj = doc.as_object_mut().expect("a glTF document is a JSON object");
    obj.insert(
        "buffers".into(),
        json!([{"byteLength": w.bin.len(), "uri": format!("{stem}.bin")}]),
    );
    let used = obj.entry("extensionsUsed").or_insert_with(|| json!([]));
    if let Some(arr) = used.as_array_mut()
        && !arr.iter().any(|e| e == "MOZ_lightmap")
    {
        arr.push(json!("MOZ_lightmap"));
    }
    let mut asset = obj.get("asset").cloned().unwrap_or(json!({"version": "2.0"}));
    let generator = asset["generator"]
        .as_str()
        .map(|g| format!("{g}; baked by lightbake {}", env!("CARGO_PKG_VERSION")));
    asset["generator"] = json!(generator.unwrap_or_else(|| format!("lightbake {}", env!("CARGO_PKG_VERSION"))));
    obj.insert("asset".into(), asset);
}
