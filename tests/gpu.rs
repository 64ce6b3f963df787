//! The GPU backend against the CPU oracle, on lavapipe in CI (LIGHTBAKE_REQUIRE_GPU=1 makes a
//! missing adapter a failure; without it these tests skip with the reason).

mod common;

use glam::Vec3;
use lightbake::bake::{Baked, RunOptions, bake_with, render_rsms};
use lightbake::bvh::SceneBvh;
use lightbake::gpu::GpuContext;
use lightbake::gpu::scene::GpuScene;
use lightbake::rsm::cpu::CpuRsmRenderer;
use lightbake::rsm::gpu::GpuRsmRenderer;
use lightbake::rsm::{Rsm, RsmImage};
use lightbake::scene::Scene;
use lightbake::settings::{Backend, BakeSettings, Method};
use lightbake::texels;

/// The GPU, or `None` (after saying why) when there is none and none is required.
fn gpu() -> Option<GpuContext> {
    // SAFETY: tests set this once, before wgpu starts any thread that reads the environment.
    unsafe { std::env::set_var("XDG_RUNTIME_DIR", "/tmp") };
    match GpuContext::new() {
        Ok(g) => Some(g),
        Err(e) if std::env::var("LIGHTBAKE_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("LIGHTBAKE_REQUIRE_GPU=1 but no GPU: {e}")
        }
        Err(e) => {
            eprintln!("skipped: no GPU adapter ({e})");
            None
        }
    }
}

/// Pixels that disagree, and those of them not on a silhouette (a pixel whose CPU neighbours
/// differ in emptiness or by more than 2% in depth, where rasterization and ray casting may
/// legitimately pick different surfaces).
fn rsm_mismatches(cpu: &RsmImage, gpu: &RsmImage, scale: f32) -> (usize, usize, f32) {
    let n = cpu.face.size as i32;
    let at = |i: i32, j: i32| &cpu.pixels[(j.clamp(0, n - 1) * n + i.clamp(0, n - 1)) as usize];
    // Flux is compared relative to the pixel, or to the face's brightest pixel where a steep
    // falloff (a spot's cone edge, t² near 0) amplifies float rounding.
    let peak = cpu.pixels.iter().map(|p| p.flux.max_element()).fold(0.0f32, f32::max);
    let mut bad = (0, 0);
    let mut worst = 0.0f32;
    for j in 0..n {
        for i in 0..n {
            let (c, g) = (at(i, j), &gpu.pixels[(j * n + i) as usize]);
            let rel = |a: Vec3, b: Vec3| (a - b).abs().max_element() / a.abs().max_element().max(1e-20);
            let agree = c.is_empty() == g.is_empty()
                && (c.is_empty()
                    || ((c.position - g.position).length() <= 1e-4 * scale
                        && (c.normal - g.normal).length() <= 1e-4
                        && (rel(c.flux, g.flux) <= 1e-4 || (c.flux - g.flux).abs().max_element() <= 1e-5 * peak)
                        && rel(c.albedo, g.albedo) <= 1e-4
                        && (c.depth - g.depth).abs() <= 1e-4 * scale
                        // A⊥ = Δω·d² inherits the position tolerance through d.
                        && (c.footprint - g.footprint).abs()
                            <= 1e-4 * c.footprint + 2.0 * c.solid_angle * c.depth.abs() * 1e-4 * scale));
            if !c.is_empty() && !g.is_empty() && agree {
                worst = worst.max(rel(c.flux, g.flux));
            }
            if agree {
                continue;
            }
            bad.0 += 1;

            let edge = (-1..=1).any(|dj| {
                (-1..=1).any(|di| {
                    let o = at(i + di, j + dj);
                    o.is_empty() != c.is_empty() || (o.depth - c.depth).abs() > 0.02 * c.depth.abs().max(1e-6)
                })
            });
            if !edge {
                bad.1 += 1;
            }
        }
    }
    (bad.0, bad.1, worst)
}

fn compare_rsms(name: &str, scene: &Scene, size: u32) {
    let Some(gpu) = gpu() else { return };
    let bvh = SceneBvh::build(scene);
    let atlas = lightbake::unwrap::unwrap(scene, &common::quick_settings()).unwrap();
    let texels = texels::rasterize(scene, &atlas, 1);
    let cpu: Vec<Rsm> = render_rsms(&CpuRsmRenderer { bvh: &bvh }, scene, &texels, size).unwrap();
    let gscene = GpuScene::upload(&gpu, scene).unwrap();
    let renderer = GpuRsmRenderer::new(&gpu, &gscene).unwrap();
    let on_gpu: Vec<Rsm> = render_rsms(&renderer, scene, &texels, size).unwrap();
    assert_eq!(cpu.len(), on_gpu.len());
    let scale = scene.bounds.diagonal();
    let (mut total, mut bad, mut interior, mut worst) = (0, 0, 0, 0.0f32);
    for (c, g) in cpu.iter().zip(&on_gpu) {
        assert_eq!(c.faces.len(), g.faces.len());
        for (fc, fg) in c.faces.iter().zip(&g.faces) {
            let (b, i, w) = rsm_mismatches(fc, fg, scale);
            total += fc.pixels.len();
            bad += b;
            interior += i;
            worst = worst.max(w);
        }
    }
    eprintln!("{name}: {bad} of {total} RSM pixels differ, {interior} off silhouettes; worst flux difference {worst:.2e}");
    assert_eq!(interior, 0, "{name}: pixels off silhouettes disagree");
    assert!(bad as f64 <= 2e-3 * total as f64, "{name}: {bad} of {total} pixels disagree");
}

#[test]
fn rsm_pixels_match_cpu_for_point_spot_directional_and_emitter_lights() {
    compare_rsms("cornell_point", &common::load_file("cornell_point/CornellPoint.glb"), 64);
    compare_rsms("spot", &common::load_file("lights_punctual_atteneder/LightsSpot.gltf"), 64);
    compare_rsms("chair (textured, directional)", &common::load_file("mixed_lighting_chair_bevy/MixedLightingExample.gltf"), 64);
    compare_rsms("default (emitter)", &common::load_file("cornell_box_bevy/CornellBox.glb"), 32);
}
