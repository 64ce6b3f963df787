//! Direct irradiance against E = I·c·cos/d² (× spot cone t², × range window) on the
//! KHR_lights_punctual test scenes, end to end: bake through the CLI, then read the written glTF
//! and EXR back, find each texel's world position from TEXCOORD_1 and compare.

mod common;

use std::path::Path;

use glam::{Vec2, Vec3};
use lightbake::output::exr::read_page;

struct AnalyticLight {
    position: Vec3,
    direction: Vec3,
    color: Vec3,
    intensity: f32,
    cone: Option<(f32, f32)>,
    range: Option<f32>,
}

/// Lights straight from the glTF JSON, independently of the baker's loader.
fn lights_of(path: &Path) -> Vec<AnalyticLight> {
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

/// PHYSICS.md, direct irradiance, for an unoccluded upward-facing plane.
fn analytic(lights: &[AnalyticLight], x: Vec3, n: Vec3) -> Vec3 {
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

fn check_scene(rel: &str) {
    let scene = common::scene_path(rel);
    let lights = lights_of(&scene);
    assert_eq!(lights.len(), 3);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let (code, _, err) = common::run(
        &[
            "bake",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "96",
            "--samples",
            "8",
            "--rsm-size",
            "32",
            "-q",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let stem = Path::new(rel).file_stem().unwrap().to_str().unwrap();
    let (_, tris) = common::read_baked_triangles(&out.join(format!("{stem}.gltf")));
    let page = read_page(&out.join(format!("lightmaps/{stem}-0.exr"))).unwrap();
    let (w, h) = (page.width as usize, page.height as usize);
    let peak = (0..w * h).map(|i| page.direct[i].max_element()).fold(0.0f32, f32::max);
    assert!(peak > 10.0, "the plane is lit (peak {peak} lux)");
    let (mut checked, mut worst) = (0, 0.0f32);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            // Interior texels: the texel and its 8 neighbours lie on geometry.
            let interior = (0..9).all(|k| page.coverage[(y + k / 3 - 1) * w + x + k % 3 - 1] > 0.0);
            if !interior {
                continue;
            }
            let uv = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
            let Some((p, n)) = tris.iter().find_map(|t| {
                let b = barycentric(uv, t.uv1)?;
                let p = b.x * t.positions[0] + b.y * t.positions[1] + b.z * t.positions[2];
                let n = (t.positions[1] - t.positions[0])
                    .cross(t.positions[2] - t.positions[0])
                    .normalize();
                Some((p, n))
            }) else {
                continue;
            };
            let want = analytic(&lights, p, n);
            let got = page.direct[y * w + x];
            for k in 0..3 {
                // Relative where the channel is lit, absolute (against the peak) where it is not.
                let err = if want[k] > 0.01 * peak {
                    (got[k] - want[k]).abs() / want[k]
                } else {
                    (got[k] - want[k]).abs() / peak
                };
                worst = worst.max(err);
                assert!(
                    err < 0.005,
                    "{rel}: texel ({x},{y}) at {p} channel {k}: {} vs analytic {}",
                    got[k],
                    want[k]
                );
            }
            checked += 1;
        }
    }
    assert!(checked > (w * h) / 4, "{rel}: only {checked} interior texels checked");
    eprintln!("{rel}: {checked} interior texels within {:.3}%", worst * 100.0);
}

fn barycentric(p: Vec2, t: [Vec2; 3]) -> Option<Vec3> {
    let area = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    if area.abs() < 1e-12 {
        return None;
    }
    let w0 = (t[1] - p).perp_dot(t[2] - p) / area;
    let w1 = (t[2] - p).perp_dot(t[0] - p) / area;
    let b = Vec3::new(w0, w1, 1.0 - w0 - w1);
    (b.min_element() >= -1e-5).then_some(b)
}

#[test]
fn point_lights_match_inverse_square_law() {
    check_scene("lights_punctual_atteneder/LightsPoint.gltf");
}

#[test]
fn spot_lights_match_inverse_square_law_with_cone() {
    check_scene("lights_punctual_atteneder/LightsSpot.gltf");
}
