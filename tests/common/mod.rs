//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Vec2, Vec3};
use lightbake::BakeSettings;
use lightbake::bake::{Baked, bake};
use lightbake::progress::Progress;
use lightbake::scene::synth::{MeshData, SceneBuilder, SynthLight};
use lightbake::scene::{Scene, load, load_slice};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scene_path(rel: &str) -> PathBuf {
    repo().join("scenes").join(rel)
}

pub fn load_builder(b: &SceneBuilder, name: &str) -> Scene {
    load_slice(Path::new(name), &b.to_glb(), None).expect("synthetic scene loads")
}

pub fn load_file(rel: &str) -> Scene {
    load(&scene_path(rel), None).expect("scene loads")
}

pub fn quick_settings() -> BakeSettings {
    BakeSettings {
        resolution: 128,
        samples: 32,
        rsm_size: 64,
        ..BakeSettings::default()
    }
}

pub fn bake_scene(scene: Scene, settings: &BakeSettings) -> Baked {
    bake(scene, settings, Progress::hidden()).expect("bake succeeds")
}

pub fn lightbake() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lightbake"));
    c.env("XDG_RUNTIME_DIR", "/tmp");
    // CLI tests bake on the CPU, the oracle (tests/gpu.rs passes --backend where it matters):
    // lavapipe compiles every shader anew in each process, seconds per bake on two cores.
    c.env("LIGHTBAKE_BACKEND", "cpu");
    c
}

/// Runs the CLI and returns (exit code, stdout, stderr).
pub fn run(args: &[&str], cwd: Option<&Path>, env: &[(&str, &str)]) -> (i32, String, String) {
    let mut c = lightbake();
    c.args(args);
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().expect("lightbake runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A triangle of a baked glTF read back through the gltf crate, in world space.
pub struct BakedTriangle {
    pub node: usize,
    pub has_uv1: bool,
    pub mesh: usize,
    pub positions: [Vec3; 3],
    pub uv1: [Vec2; 3],
    pub material: Option<usize>,
}

/// Every triangle of the default scene in world space, in traversal order. TEXCOORD_1 is zero
/// where a primitive has none.
pub fn read_baked_triangles(gltf_path: &Path) -> (gltf::Document, Vec<BakedTriangle>) {
    let (doc, buffers, _images) = gltf::import(gltf_path).expect("output glTF imports");
    let mut tris = Vec::new();
    let scene = doc.default_scene().or_else(|| doc.scenes().next()).unwrap();
    let mut stack: Vec<(gltf::Node, glam::Mat4)> = scene.nodes().map(|n| (n, glam::Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let r = prim.reader(|b| Some(&buffers[b.index()]));
                let pos: Vec<Vec3> = r
                    .read_positions()
                    .unwrap()
                    .map(|p| world.transform_point3(Vec3::from(p)))
                    .collect();
                let uv: Vec<Vec2> = match r.read_tex_coords(1) {
                    Some(t) => t.into_f32().map(Vec2::from).collect(),
                    None => vec![Vec2::ZERO; pos.len()],
                };
                let idx: Vec<u32> = match r.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..pos.len() as u32).collect(),
                };
                for t in idx.chunks_exact(3) {
                    let k = [t[0] as usize, t[1] as usize, t[2] as usize];
                    tris.push(BakedTriangle {
                        node: node.index(),
                        has_uv1: r.read_tex_coords(1).is_some(),
                        mesh: mesh.index(),
                        positions: k.map(|i| pos[i]),
                        uv1: k.map(|i| uv[i]),
                        material: prim.material().index(),
                    });
                }
            }
        }
        for c in node.children() {
            stack.push((c, world));
        }
    }
    (doc, tris)
}

pub fn rel_err(a: f32, b: f32) -> f32 {
    (a - b).abs() / b.abs().max(1e-30)
}

pub struct AnalyticLight {
    position: Vec3,
    direction: Vec3,
    color: Vec3,
    intensity: f32,
    cone: Option<(f32, f32)>,
    range: Option<f32>,
}

/// Lights straight from the glTF JSON, independently of the baker's loader.
pub fn analytic_lights(path: &Path) -> Vec<AnalyticLight> {
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let defs = doc["extensions"]["KHR_lights_punctual"]["lights"].as_array().unwrap();
    let mut out = Vec::new();
    for node in doc["nodes"].as_array().unwrap() {
        let Some(l) = node["extensions"]["KHR_lights_punctual"]["light"].as_u64() else {
            continue;
        };
        let def = &defs[l as usize];
        let t = node["translation"].as_array().map(|a| {
            Vec3::new(
                a[0].as_f64().unwrap() as f32,
                a[1].as_f64().unwrap() as f32,
                a[2].as_f64().unwrap() as f32,
            )
        });
        let r = node["rotation"].as_array().map(|a| {
            glam::Quat::from_xyzw(
                a[0].as_f64().unwrap() as f32,
                a[1].as_f64().unwrap() as f32,
                a[2].as_f64().unwrap() as f32,
                a[3].as_f64().unwrap() as f32,
            )
        });
        let c = def["color"].as_array().unwrap();
        out.push(AnalyticLight {
            position: t.unwrap_or(Vec3::ZERO),
            direction: r.unwrap_or(glam::Quat::IDENTITY) * Vec3::NEG_Z,
            color: Vec3::new(
                c[0].as_f64().unwrap() as f32,
                c[1].as_f64().unwrap() as f32,
                c[2].as_f64().unwrap() as f32,
            ),
            intensity: def["intensity"].as_f64().unwrap() as f32,
            cone: def.get("spot").map(|s| {
                (
                    s["innerConeAngle"].as_f64().unwrap_or(0.0) as f32,
                    s["outerConeAngle"].as_f64().unwrap() as f32,
                )
            }),
            range: def["range"].as_f64().map(|r| r as f32),
        });
    }
    out
}

/// src/physics.md, direct irradiance, for an unoccluded upward-facing plane.
pub fn analytic_irradiance(lights: &[AnalyticLight], x: Vec3, n: Vec3) -> Vec3 {
    let mut e = Vec3::ZERO;
    for l in lights {
        let to = l.position - x;
        let d = to.length();
        let w = to / d;
        let cos = n.dot(w).max(0.0);
        let mut f = l.intensity * cos / (d * d);
        if let Some((inner, outer)) = l.cone {
            let t = (((-w).dot(l.direction) - outer.cos()) / (inner.cos() - outer.cos())).clamp(0.0, 1.0);
            f *= t * t;
        }
        if let Some(r) = l.range {
            f *= (1.0 - (d / r).powi(4)).clamp(0.0, 1.0);
        }
        e += l.color * f;
    }
    e
}

/// The texel samples of the instance drawn by the node named `node_name`.
pub fn samples_of(baked: &Baked, node_name: &str) -> Vec<usize> {
    let inst = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == node_name)
        .expect("node exists") as u32;
    let t = &baked.texels;
    (0..t.sample_count())
        .filter(|&s| t.instance[t.sample_texel[s] as usize] == inst)
        .collect()
}

/// `lightbake bake [scene] -o out FLAGS -q` through the CLI; panics with stderr on failure.
pub fn bake_cli(scene: Option<&Path>, out: &Path, flags: &[&str]) {
    let mut args = vec!["bake".to_string()];
    if let Some(s) = scene {
        args.push(s.display().to_string());
    }
    args.extend(["-o".to_string(), out.display().to_string(), "-q".to_string()]);
    args.extend(flags.iter().map(|f| f.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, _, err) = run(&refs, None, &[]);
    assert_eq!(code, 0, "bake {args:?} failed: {err}");
}

/// src/physics.md: E₁ = ρI[(2H² + h²)√(H² − h²) − 3H²h·arccos(h/H)] / (H² − h²)^{5/2}.
pub fn point_over_plane(rho: f64, i: f64, h: f64, big_h: f64) -> f64 {
    let d = big_h * big_h - h * h;
    rho * i * ((2.0 * big_h * big_h + h * h) * d.sqrt() - 3.0 * big_h * big_h * h * (h / big_h).acos()) / d.powf(2.5)
}

pub fn point_plane_scene() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::ONE, false);
    b.object(
        "plane",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 10.0), Vec3::new(10.0, 0.0, 0.0)),
        white,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 1.0, 0.0),
        intensity: 1.0,
        color: Vec3::ONE,
        range: None,
    });
    load_builder(&b, "point_plane.glb")
}

/// The integrating sphere of src/physics.md: a closed sphere of radius 1 m, uniform albedo `rho`,
/// facing inward, with a point light of `intensity` cd at its centre. Returns the scene and the
/// tessellated mesh's area A, so that E₁ = ρ·4πI/A.
pub fn integrating_sphere(rho: f32, intensity: f32) -> (Scene, f64) {
    let mesh = MeshData::sphere(Vec3::ZERO, 1.0, 48, 24, true);
    let p = |i: u32| Vec3::from(mesh.positions[i as usize]).as_dvec3();
    let area: f64 = mesh
        .indices
        .as_ref()
        .unwrap()
        .chunks(3)
        .map(|t| 0.5 * (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])).length())
        .sum();
    let mut b = SceneBuilder::new();
    let m = b.material("wall", Vec3::splat(rho), false);
    b.object("sphere", mesh, m);
    b.light(SynthLight::Point {
        position: Vec3::ZERO,
        intensity,
        color: Vec3::ONE,
        range: None,
    });
    (load_builder(&b, "integrating_sphere.glb"), area)
}

/// src/physics.md's integrating sphere: E₁ = ρ·Φ/A with Φ = 4πI.
pub fn integrating_sphere_e1(rho: f64, intensity: f64, area: f64) -> f64 {
    rho * 4.0 * std::f64::consts::PI * intensity / area
}

/// View factor from a receiver at height `h`, parallel to a rectangle [x0, x1] × [y0, y1] in
/// the receiver's own frame (origin under the receiver), by inclusion–exclusion of
/// src/physics.md's corner rectangles F(X, Y): signed corners make any offset exact.
pub fn rectangle_factor(x0: f64, x1: f64, y0: f64, y1: f64, h: f64) -> f64 {
    let corner = |a: f64, b: f64| {
        let (x, y) = (a.abs() / h, b.abs() / h);
        let f = (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
            + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan())
            / (2.0 * std::f64::consts::PI);
        f * a.signum() * b.signum()
    };
    corner(x1, y1) - corner(x0, y1) - corner(x1, y0) + corner(x0, y0)
}

/// A 2 m square reflector of albedo 0.5 in the plane y = 0 under a 1 lx sun straight down, and
/// a `side` m receiver quad at height 1 m over its centre facing down: src/physics.md's square,
/// E₁ = 4·B·F(1, 1, 1) = 0.277063 at the centre. The receiver's own shadow on the reflector is
/// a `side` square under it.
pub fn sun_over_square(side: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let grey = b.material("reflector", Vec3::splat(0.5), false);
    let white = b.material("receiver", Vec3::splat(0.5), false);
    b.object(
        "reflector",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0), 8),
        grey,
    );
    let h = 0.5 * side;
    b.object(
        "receiver",
        MeshData::quad(Vec3::new(0.0, 1.0, 0.0), Vec3::new(h, 0.0, 0.0), Vec3::new(0.0, 0.0, h)),
        white,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    load_builder(&b, "sun_over_square.glb")
}

/// The closed form at a receiver point (x, z) of `sun_over_square(side)`: the square's
/// radiosity B = 0.5 lx over its area, less the receiver's shadow.
pub fn sun_over_square_e1(side: f64, x: f64, z: f64) -> f64 {
    let b = 0.5;
    let h = 0.5 * side;
    b * (rectangle_factor(-1.0 - x, 1.0 - x, -1.0 - z, 1.0 - z, 1.0)
        - rectangle_factor(-h - x, h - x, -h - z, h - z, 1.0))
}

/// A preset's settings on 64-texel pages with `target_error` (what `--quality` implies).
pub fn with_quality(quality: lightbake::settings::Quality, target_error: f32) -> BakeSettings {
    let (method, samples, rsm_size) = quality.preset();
    BakeSettings {
        resolution: 64,
        quality,
        target_error,
        method,
        samples,
        rsm_size,
        ..BakeSettings::default()
    }
}

/// A copy of a whole directory tree (a bake directory, for diff).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}
