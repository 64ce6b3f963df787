//! Helpers the integration tests share beyond `lightbake::testing` (re-exported here): the
//! binary and its output, the repository's scenes, glTF read back independently of the loader.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Vec2, Vec3};
use lightbake::scene::{Scene, load};
#[allow(unused_imports)]
pub use lightbake::testing::*;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scene_path(rel: &str) -> PathBuf {
    repo().join("scenes").join(rel)
}

pub fn load_file(rel: &str) -> Scene {
    load(&scene_path(rel), None).expect("scene loads")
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

/// A clean failure: exit code 2 and one line, `error: …`, that names `names`, and no panic.
pub fn assert_one_line_error(code: i32, err: &str, names: &str) {
    assert_eq!(code, 2, "exit code, stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line, got: {err}");
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains(names),
        "names {names}: {err}"
    );
    assert!(!err.contains("panicked"));
}

/// A smooth radiosity field over `texels` for the bounce pass's tests: each texel's value
/// from its first sample's position in the scene's bounds, and its back faces a quarter of it.
pub fn smooth_radiosity(scene: &Scene, texels: &lightbake::texels::Texels) -> (Vec<Vec3>, Vec<Vec3>) {
    let scale = scene.bounds.diagonal();
    let field: Vec<Vec3> = (0..texels.texel_count())
        .map(|t| {
            let p = texels.position[texels.first_sample[t] as usize] / scale;
            Vec3::new(1.0 + p.y, 1.0 + p.x.abs(), 1.0 + p.z.abs())
        })
        .collect();
    let back = field.iter().map(|v| 0.25 * *v).collect();
    (field, back)
}

/// What the bounce pass's tests start from: `rel`'s scene, its atlas at `quick_settings`, its
/// texels with the faces no light reaches closed (as a bake does), and its BVH (kept for the
/// GPU too).
pub fn sealed_texels(
    rel: &str,
) -> (
    Scene,
    lightbake::unwrap::Atlas,
    lightbake::texels::Texels,
    lightbake::bvh::SceneBvh,
) {
    let scene = load_file(rel);
    let atlas = lightbake::unwrap::unwrap(&scene, &quick_settings()).unwrap();
    let mut texels = lightbake::texels::rasterize(&scene, &atlas, 1);
    let bvh = lightbake::bvh::SceneBvh::build_for_gpu(&scene);
    let world = lightbake::bvh::World {
        scene: &scene,
        bvh: &bvh,
    };
    lightbake::direct::seal::seal_closed_faces(world, &mut texels, 0, 0.0);
    (scene, atlas, texels, bvh)
}

/// The first light's RSM at `size`² pixels a face, drawn on the CPU.
pub fn render_rsm(scene: &Scene, size: u32) -> lightbake::rsm::Rsm {
    use lightbake::rsm::RsmRenderer;
    let bvh = lightbake::bvh::SceneBvh::build(scene);
    let faces = lightbake::rsm::faces_for_light(&scene.lights[0], &scene.bounds, size);
    lightbake::rsm::cpu::CpuRsmRenderer { bvh: &bvh }
        .render(scene, 0, &faces)
        .unwrap()
}

/// Small library bakes at the defaults but for `resolution`² pages, 16 samples and 32² RSMs.
pub fn quick(resolution: u32) -> lightbake::BakeSettings {
    lightbake::BakeSettings {
        resolution,
        samples: 16,
        rsm_size: 32,
        ..lightbake::BakeSettings::default()
    }
}

/// Small CLI bakes at the defaults but for 96² pages, 16 samples and 32² RSMs, quietly.
pub const QUICK: &[&str] = &["--resolution", "96", "--samples", "16", "--rsm-size", "32", "-q"];
