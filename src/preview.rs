//! `lightbake preview BAKED.gltf -o preview.png`: renders a baked scene the way an engine shows
//! it, from the files the bake wrote (the patched glTF and its EXR pages), never from bake
//! state. Primary rays go through the scene BVH (`bvh`); each hit looks its lightmap up bilinearly at
//! TEXCOORD_1 (clamped at the page edge).
//!
//! Views: `lit` shows diffuse radiance L = ρ·E/π; `irradiance`, `direct` and `indirect` show E
//! of that layer; `checker` shows the lightmap texel grid on the surfaces (texel density);
//! `atlas` shows the pages themselves, side by side, with chart outlines in magenta.
//! Tone mapping: display = sRGB(clamp(v · 2^EV, 0, 1)) per channel, v the view's value.
//! `--exposure auto` picks EV so that the 99th percentile of v (largest channel, over pixels
//! that hit geometry) maps to 1.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Mat4, Vec2, Vec3, Vec4Swizzles};
use serde_json::Value;

use crate::bvh::SceneBvh;
use crate::error::{BakeError, Result};
use crate::output::read_page;
use crate::post::Page;
use crate::scene::texture::linear_to_srgb;
use crate::scene::{self, Scene};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum View {
    Lit,
    Irradiance,
    Direct,
    Indirect,
    Atlas,
    Checker,
}

#[derive(Clone, Debug, PartialEq)]
pub enum CameraChoice {
    Auto,
    Index(usize),
    Name(String),
}

impl std::str::FromStr for CameraChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Ok(match s {
            "auto" => CameraChoice::Auto,
            _ => match s.parse::<usize>() {
                Ok(i) => CameraChoice::Index(i),
                Err(_) => CameraChoice::Name(s.to_string()),
            },
        })
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Exposure {
    Auto,
    Ev(f32),
}

impl std::str::FromStr for Exposure {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        if s == "auto" {
            return Ok(Exposure::Auto);
        }
        s.parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Exposure::Ev)
            .ok_or_else(|| format!("{s:?} is neither `auto` nor an EV number"))
    }
}

#[derive(Clone, Debug)]
pub struct PreviewOptions {
    pub camera: CameraChoice,
    pub width: u32,
    pub height: u32,
    pub exposure: Exposure,
    pub view: View,
}

/// A pinhole or orthographic camera in world space.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub world: Mat4,
    /// Vertical field of view for perspective cameras.
    pub yfov: Option<f32>,
    /// Half extents for orthographic cameras.
    pub mag: Vec2,
}

impl Camera {
    fn ray(&self, px: f32, py: f32, w: u32, h: u32) -> (Vec3, Vec3) {
        let a = 2.0 * px / w as f32 - 1.0;
        let b = 1.0 - 2.0 * py / h as f32;
        let aspect = w as f32 / h as f32;
        let origin = self.world.w_axis.xyz();
        let (right, up, back) = (
            self.world.x_axis.xyz().normalize(),
            self.world.y_axis.xyz().normalize(),
            self.world.z_axis.xyz().normalize(),
        );
        match self.yfov {
            Some(fov) => {
                let t = (0.5 * fov).tan();
                ((origin), (a * t * aspect * right + b * t * up - back).normalize())
            }
            None => (origin + a * self.mag.x * right + b * self.mag.y * up, -back),
        }
    }
}

/// The rendered image, its linear values and which instance each pixel shows.
pub struct Preview {
    pub width: u32,
    pub height: u32,
    pub linear: Vec<Vec3>,
    /// glTF node hit by each pixel (`u32::MAX` for none, and everywhere in the atlas view).
    pub node: Vec<u32>,
    pub ev: f32,
    pub image: image::RgbImage,
}

/// The lightmap page each material uses (its EXR, else its KTX2), from MOZ_lightmap and the
/// image's extras.
fn material_pages(doc: &Value, base: &Path) -> Vec<Option<PathBuf>> {
    let materials = doc["materials"].as_array().cloned().unwrap_or_default();
    materials
        .iter()
        .map(|m| {
            let tex = m["extensions"]["MOZ_lightmap"]["index"].as_u64()?;
            let img = doc["textures"][tex as usize]["source"].as_u64()?;
            let extras = &doc["images"][img as usize]["extras"]["lightbake"];
            let page = extras["exr"].as_str().or_else(|| extras["ktx2"].as_str())?;
            Some(base.join(page))
        })
        .collect()
}

/// The cameras of the document's default scene, with world transforms and names.
fn cameras(path: &Path) -> Result<Vec<(String, Camera)>> {
    let gltf = gltf::Gltf::open(path).map_err(|e| BakeError::input(path, format!("cannot read cameras: {e}")))?;
    let mut out: Vec<(String, (Camera, usize))> = Vec::new();
    let Some(scene) = gltf.document.default_scene().or_else(|| gltf.document.scenes().next()) else {
        return Ok(Vec::new());
    };
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(c) = node.camera() {
            let cam = match c.projection() {
                gltf::camera::Projection::Perspective(p) => Camera {
                    world,
                    yfov: Some(p.yfov()),
                    mag: Vec2::ZERO,
                },
                gltf::camera::Projection::Orthographic(o) => Camera {
                    world,
                    yfov: None,
                    mag: Vec2::new(o.xmag(), o.ymag()),
                },
            };
            out.push((c.name().or(node.name()).unwrap_or("").to_string(), (cam, c.index())));
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    out.sort_by_key(|(_, (_, i))| *i);
    Ok(out.into_iter().map(|(n, (c, _))| (n, c)).collect())
}

/// The first surface an engine would draw along a ray: back faces of single-sided materials
/// are culled (glTF's `doubleSided: false`), so the ray goes on through them.
fn visible_hit(scene: &Scene, bvh: &SceneBvh, origin: Vec3, dir: Vec3) -> Option<crate::bvh::Hit> {
    let eps = scene.surface_epsilon();
    let mut from = origin;
    let mut travelled = 0.0;
    for _ in 0..64 {
        let mut hit = bvh.closest(from, dir, f32::INFINITY)?;
        let inst = &scene.instances[hit.instance as usize];
        let t = hit.triangle as usize;
        let double_sided = scene.materials[inst.triangle_material[t] as usize].double_sided;
        if double_sided || inst.geometric_normal(t).dot(dir) < 0.0 {
            hit.t += travelled;
            return Some(hit);
        }
        from += (hit.t + eps) * dir;
        travelled += hit.t + eps;
    }
    None
}

/// A camera at `eye` looking along `dir`.
fn look(eye: Vec3, dir: Vec3, yfov: f32) -> Camera {
    // Camera-to-world: right, up, back (the camera looks down −Z), position.
    let right = dir.cross(Vec3::Y).normalize();
    let up = right.cross(dir);
    let world = Mat4::from_cols(right.extend(0.0), up.extend(0.0), (-dir).extend(0.0), eye.extend(1.0));
    Camera {
        world,
        yfov: Some(yfov),
        mag: Vec2::ZERO,
    }
}

/// The auto camera: of a view framing the scene bounds from the front, above and to the right
/// (+Z, +Y, +X), views from each side at mid-height, and views from inside the bounds (near
/// each upper corner, looking at the centre). A scene that an inside view sees with no
/// background in its 32 × 24 probe rays is closed, and is shown from the inside view that sees
/// the most front faces; otherwise the first view that sees every object, at least 60% of
/// its hits on front faces, frames it from outside.
pub fn auto_camera(scene: &Scene, bvh: &SceneBvh, aspect: f32) -> Camera {
    let c = scene.bounds.center();
    let r = (0.5 * scene.bounds.diagonal()).max(1e-3);
    let yfov = 50f32.to_radians();
    let half = (0.5 * yfov).min((aspect * (0.5 * yfov).tan()).atan());
    let back = r / half.sin();
    let dir = Vec3::new(-0.35, -0.3, -1.0).normalize();
    let mut candidates = vec![look(c - dir * back, dir, yfov)];
    for d in [Vec3::NEG_Z, Vec3::Z, Vec3::NEG_X, Vec3::X] {
        let d = (d + Vec3::new(0.0, -0.15, 0.0)).normalize();
        candidates.push(look(c - d * back, d, yfov));
    }
    let h = 0.5 * (scene.bounds.max - scene.bounds.min);
    for (sx, sz) in [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
        let eye = c + 0.8 * Vec3::new(sx * h.x, h.y, sz * h.z);
        let d = (c - eye).normalize_or(Vec3::NEG_Z);
        candidates.push(look(eye, d, 70f32.to_radians()));
    }
    // (objects seen, front-face hits, hits) on a 32 × 24 probe.
    let score = |cam: &Camera| {
        let (w, hgt) = (32, 24);
        let mut seen = std::collections::BTreeSet::new();
        let (mut front, mut hits) = (0usize, 0usize);
        for k in 0..w * hgt {
            let (o, d) = cam.ray((k % w) as f32 + 0.5, (k / w) as f32 + 0.5, w, hgt);
            if let Some(hit) = visible_hit(scene, bvh, o, d) {
                seen.insert(hit.instance);
                hits += 1;
                let inst = &scene.instances[hit.instance as usize];
                front += (inst.geometric_normal(hit.triangle as usize).dot(d) < 0.0) as usize;
            }
        }
        (seen.len(), front, hits)
    };
    let scores: Vec<(usize, usize, usize)> = candidates.iter().map(score).collect();
    let most_objects = scores.iter().map(|s| s.0).max().unwrap_or(0);
    // A closed scene: some inside view (the last four) sees every object and no background.
    // Then the inside view that sees the most front faces; else the first view (outside ones
    // come first: they frame the whole scene) that sees every object, mostly from the side
    // their surfaces face.
    let full = |s: &(usize, usize, usize)| s.0 == most_objects;
    let inside = candidates.len() - 4;
    let closed = (inside..candidates.len())
        .filter(|&i| full(&scores[i]) && scores[i].2 == 32 * 24)
        .max_by_key(|&i| (scores[i].1, std::cmp::Reverse(i)));
    let k = closed
        .or_else(|| scores.iter().position(|s| full(s) && 10 * s.1 >= 6 * s.2))
        .unwrap_or(0);
    candidates[k]
}

fn bilinear(page: &Page, layer: impl Fn(&Page, usize) -> Vec3, uv: Vec2) -> Vec3 {
    let (w, h) = (page.width as i64, page.height as i64);
    let x = uv.x * w as f32 - 0.5;
    let y = uv.y * h as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let at = |xi: i64, yi: i64| layer(page, (yi.clamp(0, h - 1) * w + xi.clamp(0, w - 1)) as usize);
    let (x0, y0) = (x0 as i64, y0 as i64);
    at(x0, y0)
        .lerp(at(x0 + 1, y0), fx)
        .lerp(at(x0, y0 + 1).lerp(at(x0 + 1, y0 + 1), fx), fy)
}

fn tone_map(linear: &[Vec3], hits: &[bool], exposure: Exposure) -> (f32, Vec<[u8; 3]>) {
    let ev = match exposure {
        Exposure::Ev(ev) => ev,
        Exposure::Auto => {
            let mut v: Vec<f32> = linear
                .iter()
                .zip(hits)
                .filter(|(_, h)| **h)
                .map(|(c, _)| c.max_element())
                // An EXR's +∞ (half overflow) or NaN must not set the exposure.
                .filter(|v| v.is_finite())
                .collect();
            v.sort_by(f32::total_cmp);
            let p99 = v
                .get(((v.len() as f32 * 0.99) as usize).min(v.len().saturating_sub(1)))
                .copied()
                .unwrap_or(1.0);
            if p99 > 0.0 { -p99.log2() } else { 0.0 }
        }
    };
    let k = 2f32.powf(ev);
    let px = linear
        .iter()
        .map(|c| {
            let q = |x: f32| (linear_to_srgb((x * k).clamp(0.0, 1.0)) * 255.0).round() as u8;
            [q(c.x), q(c.y), q(c.z)]
        })
        .collect();
    (ev, px)
}

fn atlas_view(pages: &[&Page], exposure: Exposure) -> Preview {
    let width: u32 = pages.iter().map(|p| p.width).sum();
    let height = pages.iter().map(|p| p.height).max().unwrap_or(1);
    let mut linear = vec![Vec3::ZERO; (width * height) as usize];
    let mut hits = vec![false; linear.len()];
    let mut outline = vec![false; linear.len()];
    let mut x0 = 0;
    for p in pages {
        for y in 0..p.height {
            for x in 0..p.width {
                let i = (y * p.width + x) as usize;
                let o = (y * width + x0 + x) as usize;
                linear[o] = p.combined(i);
                hits[o] = p.coverage[i] > 0.0;
                let cov = |dx: i64, dy: i64| {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    nx >= 0
                        && ny >= 0
                        && nx < p.width as i64
                        && ny < p.height as i64
                        && p.coverage[(ny * p.width as i64 + nx) as usize] > 0.0
                };
                outline[o] = hits[o] && !(cov(1, 0) && cov(-1, 0) && cov(0, 1) && cov(0, -1));
            }
        }
        x0 += p.width;
    }
    let (ev, px) = tone_map(&linear, &hits, exposure);
    let mut image = image::RgbImage::new(width, height);
    for (i, p) in image.pixels_mut().enumerate() {
        *p = image::Rgb(if outline[i] { [255, 0, 255] } else { px[i] });
    }
    Preview {
        width,
        height,
        node: vec![u32::MAX; linear.len()],
        linear,
        ev,
        image,
    }
}

/// Renders `gltf_path` (a glTF written by `lightbake bake`).
pub fn render(gltf_path: &Path, opts: &PreviewOptions) -> Result<Preview> {
    if opts.width == 0 || opts.height == 0 || opts.width > 16384 || opts.height > 16384 {
        return Err(BakeError::setting(format!(
            "--size {}x{} is not a usable image size",
            opts.width, opts.height
        )));
    }
    let scene = scene::load(gltf_path, None)?;
    let base = gltf_path.parent().map(Path::to_path_buf).unwrap_or_default();
    let pages_of = material_pages(&scene.document, &base);
    let mut pages: HashMap<PathBuf, Page> = HashMap::new();
    for p in pages_of.iter().flatten() {
        if !pages.contains_key(p) {
            pages.insert(p.clone(), read_page(p)?);
        }
    }
    if opts.view == View::Atlas {
        let mut names: Vec<&PathBuf> = pages.keys().collect();
        names.sort();
        return Ok(atlas_view(
            &names.iter().map(|n| &pages[*n]).collect::<Vec<_>>(),
            opts.exposure,
        ));
    }
    for inst in &scene.instances {
        if inst.uv1.is_none() {
            return Err(BakeError::input(
                gltf_path,
                format!(
                    "node {} {:?} has no TEXCOORD_1: is this a baked glTF?",
                    inst.node, inst.node_name
                ),
            ));
        }
        for pr in &inst.primitives {
            if pages_of.get(pr.material).is_none_or(|p| p.is_none()) {
                return Err(BakeError::input(
                    gltf_path,
                    format!("material {} has no MOZ_lightmap with an EXR page", pr.material),
                ));
            }
        }
    }
    let bvh = SceneBvh::build(&scene);
    let camera = match &opts.camera {
        CameraChoice::Auto => auto_camera(&scene, &bvh, opts.width as f32 / opts.height as f32),
        CameraChoice::Index(i) => cameras(gltf_path)?
            .get(*i)
            .map(|c| c.1)
            .ok_or_else(|| BakeError::input(gltf_path, format!("has no camera {i}")))?,
        CameraChoice::Name(n) => cameras(gltf_path)?
            .into_iter()
            .find(|c| &c.0 == n)
            .map(|c| c.1)
            .ok_or_else(|| BakeError::input(gltf_path, format!("has no camera named {n:?}")))?,
    };
    let (w, h) = (opts.width, opts.height);
    use rayon::prelude::*;
    let shaded: Vec<(Vec3, u32)> = (0..w * h)
        .into_par_iter()
        .map(|k| {
            let (origin, dir) = camera.ray((k % w) as f32 + 0.5, (k / w) as f32 + 0.5, w, h);
            let Some(hit) = visible_hit(&scene, &bvh, origin, dir) else {
                return (Vec3::ZERO, u32::MAX);
            };
            let inst = &scene.instances[hit.instance as usize];
            let t = hit.triangle as usize;
            let s = inst.surface(&scene.materials, t, hit.barycentrics);
            let [a, b, c] = inst.triangles[t];
            let uv1 = inst.uv1.as_ref().expect("checked above");
            let w3 = hit.barycentrics;
            let uv = w3.x * uv1[a as usize] + w3.y * uv1[b as usize] + w3.z * uv1[c as usize];
            let material = inst.triangle_material[t] as usize;
            let page = &pages[pages_of[material].as_ref().expect("checked above")];
            let v = match opts.view {
                View::Lit => s.albedo * bilinear(page, |p, i| p.combined(i), uv) / std::f32::consts::PI,
                View::Irradiance => bilinear(page, |p, i| p.combined(i), uv),
                View::Direct => bilinear(page, |p, i| p.direct[i], uv),
                View::Indirect => bilinear(page, |p, i| p.indirect[i], uv),
                View::Checker => {
                    let cell = (uv.x * page.width as f32).floor() as i64 + (uv.y * page.height as f32).floor() as i64;
                    Vec3::splat(if cell.rem_euclid(2) == 0 { 0.25 } else { 0.8 })
                }
                View::Atlas => unreachable!("handled above"),
            };
            (v, inst.node as u32)
        })
        .collect();
    let linear: Vec<Vec3> = shaded.iter().map(|s| s.0).collect();
    let node: Vec<u32> = shaded.iter().map(|s| s.1).collect();
    let hits: Vec<bool> = node.iter().map(|&i| i != u32::MAX).collect();
    let exposure = if opts.view == View::Checker {
        Exposure::Ev(0.0)
    } else {
        opts.exposure
    };
    let (ev, px) = tone_map(&linear, &hits, exposure);
    let mut image = image::RgbImage::new(w, h);
    for (p, c) in image.pixels_mut().zip(&px) {
        *p = image::Rgb(*c);
    }
    Ok(Preview {
        width: w,
        height: h,
        linear,
        node,
        ev,
        image,
    })
}

pub fn write(preview: &Preview, path: &Path) -> Result<()> {
    let tmp = path.with_extension("png.tmp");
    preview
        .image
        .save_with_format(&tmp, image::ImageFormat::Png)
        .and_then(|_| std::fs::rename(&tmp, path).map_err(image::ImageError::IoError))
        .map_err(|e| BakeError::output(path, format!("cannot write preview: {e}")))
}
