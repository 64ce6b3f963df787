//! Direct irradiance against E = I·c·cos/d² (× spot cone t², × range window) on the
//! KHR_lights_punctual test scenes, end to end: bake through the CLI, then read the written glTF
//! and EXR back, find each texel's world position from TEXCOORD_1 and compare.

mod common;

use std::path::Path;

use glam::{Vec2, Vec3};
use lightbake::output::exr::read_page;

fn check_scene(rel: &str) {
    let scene = common::scene_path(rel);
    let lights = common::analytic_lights(&scene);
    assert_eq!(lights.len(), 3);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    common::bake_cli(
        Some(&scene),
        &out,
        &["--resolution", "96", "--samples", "8", "--rsm-size", "32"],
    );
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
            let want = common::analytic_irradiance(&lights, p, n);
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
