//! The GPU backend against the CPU oracle, on lavapipe in CI (LIGHTBAKE_REQUIRE_GPU=1 makes a
//! missing adapter a failure; without it these tests skip with the reason).

mod common;

use glam::Vec3;
use lightbake::backend::Stage;
use lightbake::bake::{Baked, RunOptions, bake_with};
use lightbake::bvh::{SceneBvh, World};
use lightbake::gpu::GpuContext;
use lightbake::gpu::GpuTexels;
use lightbake::gpu::scene::GpuScene;
use lightbake::output::manifest::Manifest;
use lightbake::rsm::cpu::CpuRsmRenderer;
use lightbake::rsm::gpu::GpuRsmRenderer;
use lightbake::rsm::plan::render_rsms;
use lightbake::rsm::{Rsm, RsmImage};
use lightbake::scene::Scene;
use lightbake::settings::{Backend, BakeSettings, Hardware, Method};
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

/// Pixels that disagree, and those of them not on a silhouette or crease (a pixel whose CPU
/// neighbours differ in emptiness, by more than 2% in depth or in their normal, where
/// rasterization and ray casting may legitimately pick different triangles).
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
            // A⊥ = Δω·d² inherits the position tolerance through d, and so does the flux of an
            // emitter's view, Φ = ρ·E·A⊥/cos.
            let footprint_tol = 1e-4 * c.footprint + 2.0 * c.solid_angle * c.depth.abs() * 1e-4 * scale;
            let flux_tol = 1e-4 + footprint_tol / c.footprint.max(1e-30);
            let agree = c.is_empty() == g.is_empty()
                && (c.is_empty()
                    || ((c.position - g.position).length() <= 1e-4 * scale
                        && (c.normal - g.normal).length() <= 1e-4
                        && (rel(c.flux, g.flux) <= flux_tol || (c.flux - g.flux).abs().max_element() <= 1e-5 * peak)
                        && rel(c.albedo, g.albedo) <= 1e-4
                        && (c.depth - g.depth).abs() <= 1e-4 * scale
                        && (c.footprint - g.footprint).abs() <= footprint_tol));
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
                    o.is_empty() != c.is_empty()
                        || (o.depth - c.depth).abs() > 0.02 * c.depth.abs().max(1e-6)
                        || (o.normal - c.normal).length() > 1e-3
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
    eprintln!(
        "{name}: {bad} of {total} RSM pixels differ, {interior} off silhouettes; worst flux difference {worst:.2e}"
    );
    assert_eq!(interior, 0, "{name}: pixels off silhouettes disagree");
    assert!(
        bad as f64 <= 2e-3 * total as f64,
        "{name}: {bad} of {total} pixels disagree"
    );
}

#[test]
fn rsm_pixels_match_cpu_for_point_spot_directional_and_emitter_lights() {
    compare_rsms(
        "cornell_point",
        &common::load_file("cornell_point/CornellPoint.glb"),
        64,
    );
    compare_rsms(
        "spot",
        &common::load_file("lights_punctual_atteneder/LightsSpot.gltf"),
        64,
    );
    compare_rsms(
        "chair (textured, directional)",
        &common::load_file("mixed_lighting_chair_bevy/MixedLightingExample.gltf"),
        64,
    );
    compare_rsms(
        "default (emitter)",
        &common::load_file("cornell_box_bevy/CornellBox.glb"),
        32,
    );
}

fn bake_on(scene: Scene, settings: &BakeSettings, backend: Backend, tile: Option<usize>) -> Baked {
    bake_with(
        scene,
        settings,
        &RunOptions {
            backend,
            gpu_tile: tile,
            ..Default::default()
        },
    )
    .expect("bake succeeds")
}

/// Per-sample combined irradiance E = E_direct + E_indirect.
fn combined(b: &Baked) -> Vec<Vec3> {
    b.direct.iter().zip(&b.indirect).map(|(d, i)| *d + *i).collect()
}

/// Mean and 99th percentile of the per-sample relative difference, relative to the sample's
/// value or, for nearly black samples, to 10⁻³ of the mean.
fn relative_differences(cpu: &[Vec3], gpu: &[Vec3]) -> (f64, f64) {
    let mean = cpu.iter().map(|c| c.max_element() as f64).sum::<f64>() / cpu.len() as f64;
    let mut d: Vec<f64> = cpu
        .iter()
        .zip(gpu)
        .map(|(c, g)| (*c - *g).abs().max_element() as f64 / (c.max_element() as f64).max(1e-3 * mean))
        .collect();
    d.sort_by(f64::total_cmp);
    (
        d.iter().sum::<f64>() / d.len() as f64,
        d[(d.len() * 99 / 100).min(d.len() - 1)],
    )
}

fn compare_bakes(name: &str, scene: Scene, settings: &BakeSettings) {
    if gpu().is_none() {
        return;
    }
    let cpu = bake_on(scene.clone(), settings, Backend::Cpu, None);
    let gpu = bake_on(scene, settings, Backend::Gpu, None);
    let stages: Vec<Hardware> = gpu.backends.stages.iter().map(|(_, b)| *b).collect();
    // Direct, RSM, gather and, after the first bounce, the bounce pass; the reference traces
    // its own bounces on the CPU; `lightmap` traces every bounce, the first too, in the
    // bounce pass, and draws no RSM; `rsm-rays` draws them for its first bounce's rays.
    let expected_gpu = match (settings.method, settings.bounces) {
        (Method::Reference | Method::Lightmap, _) => 2,
        (Method::RsmRays, _) => 3,
        (_, lightbake::settings::Bounces::Fixed(1)) => 3,
        _ => 4,
    };
    assert_eq!(
        stages.iter().filter(|b| **b == Hardware::Gpu).count(),
        expected_gpu,
        "{name}: {stages:?}"
    );
    assert!(gpu.backends.adapter.is_some());
    let (mean, p99) = relative_differences(&combined(&cpu), &combined(&gpu));
    eprintln!(
        "{name} ({:?}): mean relative difference {mean:.2e}, p99 {p99:.2e}",
        settings.method
    );
    assert!(mean <= 1e-3, "{name}: mean relative difference {mean}");
    assert!(p99 <= 1e-2, "{name}: 99th percentile {p99}");
}

fn small(method: Method) -> BakeSettings {
    BakeSettings {
        resolution: 96,
        samples: 64,
        rsm_size: 64,
        method,
        // The estimators' own values, unfiltered.
        denoise: false,
        ..BakeSettings::default()
    }
}

#[test]
fn gpu_bakes_match_cpu_on_the_built_in_scenes() {
    compare_bakes(
        "default",
        common::load_file("cornell_box_bevy/CornellBox.glb"),
        &small(Method::Rsm),
    );
    let point = common::load_file("cornell_point/CornellPoint.glb");
    for (method, rsm_size) in [(Method::Rsm, 256), (Method::RsmFull, 128)] {
        compare_bakes(
            "cornell_point",
            point.clone(),
            &BakeSettings {
                rsm_size,
                ..small(method)
            },
        );
    }
    compare_bakes(
        "two_rooms",
        common::load_file("two_rooms/TwoRooms.glb"),
        &small(Method::Vpl),
    );
    compare_bakes(
        "spot",
        common::load_file("lights_punctual_atteneder/LightsSpot.gltf"),
        &small(Method::Rsm),
    );
    compare_bakes(
        "chair",
        common::load_file("mixed_lighting_chair_bevy/MixedLightingExample.gltf"),
        &small(Method::Rsm),
    );
}

/// The default estimator, `lightmap`, whose first bounce is the bounce pass reading the direct
/// light: the same bake on the GPU as on the CPU, one bounce and every bounce.
#[test]
fn gpu_lightmap_bakes_match_cpu() {
    compare_traced(
        Method::Lightmap,
        &[
            ("default", "cornell_box_bevy/CornellBox.glb", 64),
            ("cornell_point", "cornell_point/CornellPoint.glb", 64),
            ("two_rooms", "two_rooms/TwoRooms.glb", 64),
        ],
    );
}

/// `compare_bakes` of `method` on each (name, file, RSM size), one bounce and every bounce.
fn compare_traced(method: Method, scenes: &[(&str, &str, u32)]) {
    for &(name, file, rsm_size) in scenes {
        for bounces in [
            lightbake::settings::Bounces::Fixed(1),
            lightbake::settings::Bounces::AUTO,
        ] {
            compare_bakes(
                name,
                common::load_file(file),
                &BakeSettings {
                    bounces,
                    rsm_size,
                    ..small(method)
                },
            );
        }
    }
}

/// `rsm-rays`, whose first bounce is the bounce pass reading the RSMs: the same bake on the GPU
/// as on the CPU (a point light's cube at the 256² the gather's check takes, a directional
/// light's orthographic face, the default scene's emitter views), one bounce and every bounce.
/// Where they differ it is the RSMs, rasterized on one and ray-cast on the other: the pass
/// itself matches ray for ray (`the_gpu_rsm_rays_pass_matches_the_cpu`).
#[test]
fn gpu_rsm_rays_bakes_match_cpu() {
    compare_traced(
        Method::RsmRays,
        &[
            ("default", "cornell_box_bevy/CornellBox.glb", 64),
            ("cornell_point", "cornell_point/CornellPoint.glb", 256),
            ("two_rooms", "two_rooms/TwoRooms.glb", 64),
            ("chair", "mixed_lighting_chair_bevy/MixedLightingExample.gltf", 64),
        ],
    );
}

/// Receivers at points in space, as a one-sample-per-point `Texels`.
fn point_receivers(points: &[(Vec3, Vec3)]) -> texels::Texels {
    texels::Texels {
        position: points.iter().map(|p| p.0).collect(),
        normal: points.iter().map(|p| p.1).collect(),
        geometric_normal: points.iter().map(|p| p.1).collect(),
        faces: vec![texels::FRONT; points.len()],
        epsilon: 1e-5,
        ..Default::default()
    }
}

/// The bounce pass's halves agree ray for ray: the same input (a smooth radiosity field, with
/// back faces of their own) gives the same next bounce on the GPU and the CPU.
#[test]
fn the_gpu_bounce_pass_matches_the_cpu() {
    use lightbake::bounce::{Bouncer, TexelIrradiance, cpu::CpuBouncer, gpu::GpuBouncer};
    let Some(gpu) = gpu() else { return };
    for file in ["cornell_point/CornellPoint.glb", "cornell_box_bevy/CornellBox.glb"] {
        let (scene, atlas, texels, bvh) = common::sealed_texels(file);
        let world = World {
            scene: &scene,
            bvh: &bvh,
        };
        let gscene = GpuScene::upload_with(&gpu, &scene, Some(&bvh)).unwrap();
        let samples = GpuTexels::upload(&gpu, &texels).unwrap();
        let (field, back) = common::smooth_radiosity(&scene, &texels);
        let lit = TexelIrradiance {
            atlas: &atlas,
            texels: &texels,
            irradiance: &field,
            back: Some(&back),
        };
        let c = CpuBouncer::new(world).bounce(lit.into(), 64, 2, 3).unwrap();
        let g = GpuBouncer::new(&gpu, &gscene, &samples, &scene, None)
            .bounce(lit.into(), 64, 2, 3)
            .unwrap();
        let (mean, p99) = relative_differences(&c.irradiance, &g.irradiance);
        eprintln!("{file}: bounce mean relative difference {mean:.2e}, p99 {p99:.2e}");
        assert!(mean <= 1e-3 && p99 <= 1e-2, "{file}: mean {mean}, p99 {p99}");
        // Back faces: only double-sided samples have any (the default scene's panel).
        if c.back.iter().any(|b| b.max_element() > 0.0) {
            let (back_mean, _) = relative_differences(&c.back, &g.back);
            assert!(back_mean <= 1e-3, "{file}: back faces {back_mean}");
        } else {
            assert!(
                g.back.iter().all(|b| *b == Vec3::ZERO),
                "{file}: back faces from nowhere"
            );
        }
    }
}

/// `rsm-rays`' first bounce, the bounce pass reading the RSMs: the same surfels (a point light's
/// cube, the chair's sun, the default scene's emitter views, drawn on the CPU) give the same
/// bounce on the GPU and the CPU, ray for ray.
#[test]
fn the_gpu_rsm_rays_pass_matches_the_cpu() {
    use lightbake::bounce::{Bouncer, Radiosity, RsmRadiosity, cpu::CpuBouncer, gpu::GpuBouncer};
    use lightbake::rsm::{cpu::CpuRsmRenderer, plan::render_rsms};
    let Some(gpu) = gpu() else { return };
    for file in [
        "cornell_point/CornellPoint.glb",
        "cornell_box_bevy/CornellBox.glb",
        "mixed_lighting_chair_bevy/MixedLightingExample.gltf",
    ] {
        let (scene, atlas, texels, bvh) = common::sealed_texels(file);
        let world = World {
            scene: &scene,
            bvh: &bvh,
        };
        let rsms = render_rsms(&CpuRsmRenderer { bvh: &bvh }, &scene, &texels, 128).unwrap();
        let rsm = RsmRadiosity::new(&rsms, scene.surface_epsilon());
        assert!(!rsm.is_empty(), "{file}: no lit face");
        let gscene = GpuScene::upload_with(&gpu, &scene, Some(&bvh)).unwrap();
        let samples = GpuTexels::upload(&gpu, &texels).unwrap();
        let reads = Radiosity::Rsm {
            rsm: &rsm,
            atlas: &atlas,
            texels: &texels,
        };
        let c = CpuBouncer::new(world).bounce(reads, 64, 1, 3).unwrap();
        let g = GpuBouncer::new(&gpu, &gscene, &samples, &scene, None)
            .bounce(reads, 64, 1, 3)
            .unwrap();
        assert!(c.irradiance.iter().any(|e| e.max_element() > 0.0), "{file}: no light");
        let (mean, p99) = relative_differences(&c.irradiance, &g.irradiance);
        eprintln!("{file}: rsm-rays mean relative difference {mean:.2e}, p99 {p99:.2e}");
        assert!(mean <= 1e-3 && p99 <= 1e-2, "{file}: mean {mean}, p99 {p99}");
    }
}

/// The GPU denoiser filters a bake's noisy indirect light as the CPU's does.
#[test]
fn the_gpu_denoiser_matches_the_cpu() {
    use lightbake::denoise::{Denoiser, Guide, Noisy, cpu::CpuDenoiser, gpu::GpuDenoiser};
    let Some(gpu) = gpu() else { return };
    for file in ["cornell_point/CornellPoint.glb", "cornell_box_bevy/CornellBox.glb"] {
        let scene = common::load_file(file);
        let baked = common::bake_scene(scene.clone(), &common::quick_settings());
        let bvh = SceneBvh::build_for_gpu(&scene);
        let world = World {
            scene: &scene,
            bvh: &bvh,
        };
        let gscene = GpuScene::upload_with(&gpu, &scene, Some(&bvh)).unwrap();
        let lookup = lightbake::texels::lookup::LightmapLookup::new(&baked.texels);
        let reach =
            lightbake::reach::ReachRays::new(world, &baked.texels, &baked.atlas, 7, lightbake::denoise::REACH_TEXELS);
        let guide = Guide::new(&baked.texels, &lookup, &reach);
        let indirect = baked.texels.resolve(&baked.indirect);
        // A noise level of a fifth of each texel's light, and a second layer filtered with it.
        let variance = indirect
            .iter()
            .map(|e| (0.2 * lightbake::stats::luminance(*e)).powi(2))
            .collect();
        let direct = baked.texels.resolve(&baked.direct);
        let input = Noisy {
            layers: vec![indirect.clone(), direct],
            variance,
        };
        let c = CpuDenoiser { world }.denoise(&guide, &input).unwrap();
        let g = GpuDenoiser {
            gpu: &gpu,
            gpu_scene: &gscene,
        }
        .denoise(&guide, &input)
        .unwrap();
        assert!(c.layers[0] != indirect, "{file}: the filter changed nothing");
        for k in 0..2 {
            let (mean, p99) = relative_differences(&c.layers[k], &g.layers[k]);
            eprintln!("{file}: denoised layer {k} mean relative difference {mean:.2e}, p99 {p99:.2e}");
            assert!(mean <= 1e-3 && p99 <= 1e-2, "{file} layer {k}: mean {mean}, p99 {p99}");
        }
    }
}

/// The GPU gather reads the pixel lights the RSM pass left on the device; RSMs drawn on the CPU
/// reach it from the host instead. Both give the same irradiance, for every method.
#[test]
fn the_gpu_gather_reads_device_and_host_rsms_alike() {
    use lightbake::gather::{GatherParams, Gatherer, gpu::GpuGatherer};
    let Some(gpu) = gpu() else { return };
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    let atlas = lightbake::unwrap::unwrap(&scene, &common::quick_settings()).unwrap();
    let texels = texels::rasterize(&scene, &atlas, 1);
    let gscene = GpuScene::upload(&gpu, &scene).unwrap();
    let renderer = GpuRsmRenderer::new(&gpu, &gscene).unwrap();
    let on_device = render_rsms(&renderer, &scene, &texels, 32).unwrap();
    assert!(on_device.iter().flat_map(|r| &r.faces).all(|f| f.on_device.is_some()));
    // The same pixels, without their device copies.
    let mut host = on_device.clone();
    for f in host.iter_mut().flat_map(|r| r.faces.iter_mut()) {
        f.on_device = None;
    }
    let samples = GpuTexels::upload(&gpu, &texels).unwrap();
    let gatherer = GpuGatherer {
        gpu: &gpu,
        scene: &gscene,
        samples: &samples,
        tile: None,
        scene_epsilon: scene.surface_epsilon(),
    };
    for method in [Method::Rsm, Method::RsmFull, Method::Vpl] {
        let params = GatherParams {
            method,
            samples: 64,
            radius: lightbake::settings::SampleRadius::COVER,
            seed: 5,
            bounces: lightbake::settings::Bounces::Fixed(1),
        };
        let a = gatherer
            .gather(&texels, &on_device, &params, &|_| {})
            .unwrap()
            .irradiance;
        let b = gatherer.gather(&texels, &host, &params, &|_| {}).unwrap().irradiance;
        let (mut diff, mut norm) = (0.0f64, 0.0f64);
        for (x, y) in a.iter().zip(&b) {
            diff += (*x - *y).length_squared() as f64;
            norm += x.length_squared() as f64;
        }
        let rel = (diff / norm.max(1e-30)).sqrt();
        assert!(norm > 0.0, "{method:?}: no indirect light");
        // The device converts flux/π and the footprint in WGSL, within an ULP or two of the CPU.
        assert!(rel < 1e-5, "{method:?}: device and host RSMs differ by {rel}");
    }
}

#[test]
fn gpu_gather_meets_the_point_over_plane_closed_form_and_the_cpu() {
    use lightbake::gather::{GatherParams, Gatherer, cpu::CpuGatherer, gpu::GpuGatherer};
    let Some(gpu) = gpu() else { return };
    let scene = common::point_plane_scene();
    let bvh = SceneBvh::build(&scene);
    let faces = lightbake::rsm::faces_for_light(&scene.lights[0], &scene.bounds, 256);
    let gscene = GpuScene::upload(&gpu, &scene).unwrap();
    let renderer = GpuRsmRenderer::new(&gpu, &gscene).unwrap();
    let rsm = lightbake::rsm::RsmRenderer::render(&renderer, &scene, 0, &faces).unwrap();
    let heights = [1.5f32, 2.0, 3.0];
    let receivers: Vec<(Vec3, Vec3)> = heights.iter().map(|h| (Vec3::new(0.0, *h, 0.0), Vec3::NEG_Y)).collect();
    let texels = point_receivers(&receivers);
    for (method, samples, tol) in [(Method::RsmFull, 1, 0.005), (Method::Vpl, u32::MAX, 0.005)] {
        let params = GatherParams {
            method,
            samples,
            radius: lightbake::settings::SampleRadius::COVER,
            seed: 1,
            bounces: lightbake::settings::Bounces::Fixed(1),
        };
        let samples = GpuTexels::upload(&gpu, &texels).unwrap();
        let g = GpuGatherer {
            gpu: &gpu,
            scene: &gscene,
            samples: &samples,
            tile: None,
            scene_epsilon: scene.surface_epsilon(),
        }
        .gather(&texels, std::slice::from_ref(&rsm), &params, &|_| {})
        .unwrap()
        .irradiance;
        let c = CpuGatherer {
            world: World {
                scene: &scene,
                bvh: &bvh,
            },
        }
        .gather(&texels, std::slice::from_ref(&rsm), &params, &|_| {})
        .unwrap()
        .irradiance;
        for (k, h) in heights.iter().enumerate() {
            let exact = common::point_over_plane(1.0, 1.0, 1.0, *h as f64) as f32;
            eprintln!("{method:?} H={h}: gpu {} cpu {} exact {exact}", g[k].x, c[k].x);
            assert!(
                common::rel_err(g[k].x, exact) < tol,
                "{method:?} H={h}: gpu {} vs {exact}",
                g[k].x
            );
            // The GPU sums 393 216 f32 terms in batches of 4096, the CPU in one run.
            assert!(
                common::rel_err(g[k].x, c[k].x) < 1e-4,
                "{method:?} H={h}: gpu {} vs cpu {}",
                g[k].x,
                c[k].x
            );
        }
    }
}

#[test]
fn tiling_does_not_change_a_gpu_bake() {
    if gpu().is_none() {
        return;
    }
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    for method in [Method::Rsm, Method::Vpl] {
        let settings = BakeSettings {
            resolution: 64,
            samples: 32,
            rsm_size: 32,
            method,
            // The estimators' own values, unfiltered.
            denoise: false,
            ..BakeSettings::default()
        };
        let whole = bake_on(scene.clone(), &settings, Backend::Gpu, None);
        let tiled = bake_on(scene.clone(), &settings, Backend::Gpu, Some(97));
        assert!(whole.texels.sample_count() > 97 * 10, "many tiles");
        assert_eq!(whole.direct, tiled.direct, "{method:?}: direct");
        assert_eq!(whole.indirect, tiled.indirect, "{method:?}: indirect");
    }
}

/// The default RSM size: at 32² a single silhouette pixel (where rasterization and ray casting
/// may pick different surfaces) is worth enough near-field irradiance to move a texel by 1%.
/// Small bakes with the RSM estimator, so that every GPU stage (RSMs and the gather too) runs.
const RSM_STAGES: &[&str] = &[
    "--resolution",
    "64",
    "--method",
    "rsm",
    "--samples",
    "16",
    "--rsm-size",
    "256",
];

fn cli_bake(out: &std::path::Path, backend: &str, env: &[(&str, &str)]) -> (i32, String) {
    let mut args = vec![
        "bake",
        "scenes/cornell_point/CornellPoint.glb",
        "-o",
        out.to_str().unwrap(),
        "--backend",
        backend,
    ];
    args.extend_from_slice(RSM_STAGES);
    let (code, _, err) = common::run(&args, Some(&common::repo()), env);
    (code, err)
}

fn manifest(out: &std::path::Path) -> Manifest {
    Manifest::read(out).unwrap()
}

fn lightmap(out: &std::path::Path) -> Vec<u8> {
    std::fs::read(out.join("lightmaps/CornellPoint-0.exr")).unwrap()
}

#[test]
fn without_an_adapter_auto_bakes_on_the_cpu_and_gpu_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let no_driver = [("VK_ICD_FILENAMES", "/nonexistent/icd.json")];
    let (code, err) = cli_bake(&dir.path().join("auto"), "auto", &no_driver);
    assert_eq!(code, 0, "{err}");
    let notes: Vec<&str> = err.lines().filter(|l| l.contains("no usable GPU")).collect();
    assert_eq!(notes.len(), 1, "one line says why: {err}");
    assert!(notes[0].contains("baking on the CPU"), "{err}");
    let (code, err) = cli_bake(&dir.path().join("cpu"), "cpu", &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        lightmap(&dir.path().join("auto")),
        lightmap(&dir.path().join("cpu")),
        "identical output"
    );
    let m = manifest(&dir.path().join("auto"));
    assert!(m.adapter.is_none());
    assert_eq!(m.backend[&Stage::Gather], Hardware::Cpu);

    let (code, err) = cli_bake(&dir.path().join("gpu"), "gpu", &no_driver);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("error: GPU backend") && err.contains("no Vulkan, Metal or DX12 adapter"),
        "{err}"
    );
    assert!(!dir.path().join("gpu").exists());
}

/// With only a software adapter (lavapipe, `DeviceType::Cpu`), `auto` bakes on the CPU, says
/// why in one line and in bake.json; `gpu` still bakes on it.
#[test]
fn auto_skips_a_software_adapter_and_gpu_takes_it() {
    let Some(g) = gpu() else { return };
    if g.summary.device_type != "Cpu" {
        eprintln!("skipped: {} is a hardware adapter, which auto takes", g.summary.name);
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = cli_bake(&dir.path().join("auto"), "auto", &[]);
    assert_eq!(code, 0, "{err}");
    let notes: Vec<&str> = err.lines().filter(|l| l.contains("software")).collect();
    assert_eq!(notes.len(), 1, "one line says why: {err}");
    let m = manifest(&dir.path().join("auto"));
    assert!(m.backend.values().all(|h| *h == Hardware::Cpu), "{:?}", m.backend);
    // Which CPU lanes the gather ran on (their last bits differ).
    assert_eq!(m.cpu_lanes, lightbake::lanes::kind());
    assert!(
        m.backend_choice.as_deref().is_some_and(|c| c.contains("software")),
        "{:?}",
        m.backend_choice
    );
    let (code, err) = cli_bake(&dir.path().join("gpu"), "gpu", &[]);
    assert_eq!(code, 0, "{err}");
    let m = manifest(&dir.path().join("gpu"));
    assert_eq!(m.backend[&Stage::Gather], Hardware::Gpu);
    assert!(m.backend_choice.is_none());
}

/// On a machine with Mesa but no session (XDG_RUNTIME_DIR unset), probing the GPU writes nothing
/// to stderr: every line there is one of lightbake's own (its warnings and its summary).
#[test]
fn probing_the_gpu_adds_no_driver_lines_to_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut c = common::lightbake();
    c.env_remove("XDG_RUNTIME_DIR").env_remove("LIGHTBAKE_BACKEND");
    c.current_dir(common::repo());
    c.args([
        "bake",
        "scenes/cornell_point/CornellPoint.glb",
        "-o",
        out.to_str().unwrap(),
    ]);
    c.args(RSM_STAGES);
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for line in err.lines() {
        assert!(
            line.starts_with("warning: ") || line.starts_with("baked "),
            "a line lightbake did not write: {line:?}"
        );
    }
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}

#[test]
fn a_gpu_bake_names_its_adapter_and_the_backend_of_every_stage() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = cli_bake(dir.path(), "gpu", &[]);
    assert_eq!(code, 0, "{err}");
    let m = manifest(dir.path());
    let adapter = m.adapter.clone().expect("an adapter");
    for (key, value) in [
        ("name", &adapter.name),
        ("backend", &adapter.backend),
        ("device_type", &adapter.device_type),
    ] {
        assert!(!value.is_empty(), "adapter {key}: {adapter:?}");
    }
    assert_eq!(adapter.backend, "vulkan");
    for stage in [Stage::Direct, Stage::Rsm, Stage::Gather] {
        assert_eq!(m.backend[&stage], Hardware::Gpu, "{stage}");
    }
    assert!(m.gpu_fallback.is_none());
}

/// A validation error injected into one stage: `auto` finishes that stage and the rest on the
/// CPU, within the GPU's tolerance of a CPU bake, and says so; `gpu` stops with exit 2.
#[test]
fn a_gpu_failure_mid_bake_falls_back_under_auto_and_stops_under_gpu() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let cpu_out = dir.path().join("cpu");
    assert_eq!(cli_bake(&cpu_out, "cpu", &[]).0, 0);
    // The passes' order: direct light (which the noise floor reads), RSMs, then the gather.
    for (stage, later) in [
        (Stage::Direct, &[Stage::Rsm, Stage::Gather][..]),
        (Stage::Rsm, &[Stage::Gather][..]),
        (Stage::Gather, &[][..]),
    ] {
        let id = stage;
        let stage_name = id.to_string();
        let stage = stage_name.as_str();
        // `auto` would bake on the CPU from the start on lavapipe.
        let fault = [("LIGHTBAKE_GPU_FAULT", stage), ("LIGHTBAKE_SOFTWARE_GPU", "1")];
        let out = dir.path().join(stage);
        let (code, err) = cli_bake(&out, "auto", &fault);
        assert_eq!(code, 0, "{stage}: {err}");
        assert!(
            err.contains(&format!("the GPU failed in the {stage} stage")),
            "{stage}: {err}"
        );
        let m = manifest(&out);
        assert_eq!(m.backend[&id], Hardware::Cpu, "{stage}");
        for l in later {
            assert_eq!(m.backend[l], Hardware::Cpu, "{stage}: later stage {l}");
        }
        assert!(
            m.gpu_fallback.as_deref().is_some_and(|s| s.contains(stage)),
            "{:?}",
            m.gpu_fallback
        );
        // The bounds: at most 1% of texels beyond 1%, and a 0.1% relative RMS.
        let tolerance = lightbake::diff::Tolerance { rel: 0.01, abs: 1e-3 };
        let (report, _) = lightbake::diff::diff(&cpu_out, &out, &tolerance).unwrap();
        for page in &report.pages {
            assert!(
                page.percent_over <= 1.0,
                "{stage}: {}% of texels beyond 1%",
                page.percent_over
            );
            assert!(
                page.combined.rel_rmse <= 1e-3,
                "{stage}: relative RMSE {}",
                page.combined.rel_rmse
            );
        }

        let (code, err) = cli_bake(&dir.path().join(format!("{stage}-gpu")), "gpu", &fault);
        assert_eq!(code, 2, "{stage}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(&format!("{stage} failed on the GPU")), "{err}");
    }
}

#[test]
fn an_rsm_face_drawn_in_tiles_equals_one_drawn_whole() {
    let Some(gpu) = gpu() else { return };
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    let gscene = GpuScene::upload(&gpu, &scene).unwrap();
    let light = &scene.lights[0];
    // 100² faces in 48² tiles: full, partial and edge tiles.
    let faces = lightbake::rsm::faces_for_light(light, &scene.bounds, 100);
    let whole = GpuRsmRenderer::new(&gpu, &gscene).unwrap();
    let tiled = GpuRsmRenderer::new(&gpu, &gscene).unwrap().with_max_tile(48);
    let a = lightbake::rsm::RsmRenderer::render(&whole, &scene, 0, &faces).unwrap();
    let b = lightbake::rsm::RsmRenderer::render(&tiled, &scene, 0, &faces).unwrap();
    let lit = a.faces.iter().flat_map(|f| &f.pixels).filter(|p| !p.is_empty()).count();
    assert!(lit > 50_000, "{lit} pixels on geometry");
    for (fa, fb) in a.faces.iter().zip(&b.faces) {
        for (k, (pa, pb)) in fa.pixels.iter().zip(&fb.pixels).enumerate() {
            assert_eq!(pa.is_empty(), pb.is_empty(), "pixel {k}");
            if !pa.is_empty() {
                // The tile's clip transform rounds differently: float tolerance, not bits.
                assert!(
                    (pa.position - pb.position).length() < 1e-5 * scene.bounds.diagonal(),
                    "pixel {k}"
                );
                assert!(
                    (pa.flux - pb.flux).abs().max_element() <= 1e-5 * pa.flux.max_element().max(1e-12),
                    "pixel {k}"
                );
            }
        }
    }
}

/// `vpl` on a room of many small surfaces (two boxes in the point-lit room). Given the same
/// RSMs, the GPU and CPU gathers give the same numbers. Whole bakes differ by the estimator's
/// noise, no more: the two renderers disagree on a few silhouette pixels, and one lit pixel
/// more or less shifts the flux CDF by about one pixel's width, so every later pick lands on a
/// neighbouring VPL. Both bakes are unbiased draws, as far apart as two CPU seeds.
#[test]
fn gpu_and_cpu_vpl_agree_on_the_same_rsms_and_differ_by_noise_otherwise() {
    use lightbake::gather::{GatherParams, Gatherer, cpu::CpuGatherer, gpu::GpuGatherer};
    let Some(gpu) = gpu() else { return };
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    let bvh = SceneBvh::build(&scene);
    let texels = {
        let settings = BakeSettings {
            resolution: 128,
            // The estimators' own values, unfiltered.
            denoise: false,
            ..BakeSettings::default()
        };
        let atlas = lightbake::unwrap::unwrap(&scene, &settings).unwrap();
        texels::rasterize(&scene, &atlas, 1)
    };
    let gscene = GpuScene::upload(&gpu, &scene).unwrap();
    let renderer = GpuRsmRenderer::new(&gpu, &gscene).unwrap();
    let gpu_rsms = render_rsms(&renderer, &scene, &texels, 64).unwrap();
    let cpu_rsms = render_rsms(&CpuRsmRenderer { bvh: &bvh }, &scene, &texels, 64).unwrap();
    let params = |seed| GatherParams {
        method: Method::Vpl,
        samples: 400,
        radius: lightbake::settings::SampleRadius::COVER,
        seed,
        bounces: lightbake::settings::Bounces::Fixed(1),
    };
    let cpu = CpuGatherer {
        world: World {
            scene: &scene,
            bvh: &bvh,
        },
    };
    let on_cpu = |rsms: &[Rsm], seed| cpu.gather(&texels, rsms, &params(seed), &|_| {}).unwrap().irradiance;
    let samples = GpuTexels::upload(&gpu, &texels).unwrap();
    let on_gpu = GpuGatherer {
        gpu: &gpu,
        scene: &gscene,
        samples: &samples,
        tile: None,
        scene_epsilon: scene.surface_epsilon(),
    }
    .gather(&texels, &gpu_rsms, &params(0), &|_| {})
    .unwrap()
    .irradiance;
    let rel = |a: &[Vec3], b: &[Vec3]| {
        let (n, d) = a.iter().zip(b).fold((0.0f64, 0.0f64), |(n, d), (x, y)| {
            (n + (*x - *y).length_squared() as f64, d + x.length_squared() as f64)
        });
        (n / d).sqrt()
    };
    let same_rsms = rel(&on_cpu(&gpu_rsms, 0), &on_gpu);
    let across = rel(&on_cpu(&cpu_rsms, 0), &on_gpu);
    let seeds = rel(&on_cpu(&cpu_rsms, 0), &on_cpu(&cpu_rsms, 1));
    eprintln!("vpl: same RSMs {same_rsms:.2e}; CPU vs GPU bakes {across:.4}; two CPU seeds {seeds:.4}");
    assert!(
        same_rsms <= 1e-5,
        "the gather halves differ on the same RSMs: {same_rsms}"
    );
    assert!(
        across <= 1.25 * seeds,
        "CPU vs GPU {across} is more than noise ({seeds})"
    );
}

/// Shards lit on the GPU and merged there agree with the whole GPU bake: each shard's samples
/// keep their random streams (`Texels::sample_base` reaches the shaders' keys).
#[test]
fn gpu_shards_merge_into_the_whole_gpu_bake() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bake = |out: &std::path::Path, shard: Option<&str>| {
        let mut args = vec![
            "bake",
            "scenes/cornell_point/CornellPoint.glb",
            "-q",
            "-o",
            out.to_str().unwrap(),
            "--backend",
            "gpu",
            "--bounces",
            "2",
            "--bounce-rays",
            "8",
        ];
        args.extend_from_slice(RSM_STAGES);
        if let Some(spec) = shard {
            args.extend(["--shard", spec]);
        }
        let (code, _, err) = common::run(&args, Some(&common::repo()), &[]);
        assert_eq!(code, 0, "{err}");
    };
    let whole = dir.path().join("whole");
    bake(&whole, None);
    let shards: Vec<_> = (0..2)
        .map(|i| {
            let out = dir.path().join(format!("shard-{i}"));
            bake(&out, Some(&format!("{i}/2")));
            out
        })
        .collect();
    let merged = dir.path().join("merged");
    let args = [
        "merge",
        "-q",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        "-o",
        merged.to_str().unwrap(),
        "--backend",
        "gpu",
    ];
    let (code, _, err) = common::run(&args, Some(&common::repo()), &[]);
    assert_eq!(code, 0, "{err}");
    let m = manifest(&merged);
    for stage in [Stage::Direct, Stage::Rsm, Stage::Gather, Stage::Bounce] {
        assert_eq!(m.backend[&stage], Hardware::Gpu, "{stage}");
    }
    let tolerance = lightbake::diff::Tolerance { rel: 0.01, abs: 1e-3 };
    let (report, _) = lightbake::diff::diff(&whole, &merged, &tolerance).unwrap();
    for page in &report.pages {
        assert!(page.percent_over <= 1.0, "{}% of texels beyond 1%", page.percent_over);
        assert!(
            page.combined.rel_rmse <= 1e-3,
            "relative RMSE {}",
            page.combined.rel_rmse
        );
    }
}
