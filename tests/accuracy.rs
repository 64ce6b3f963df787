//! Accuracy of the indirect estimators against each other: leaks through a wall, agreement
//! without occluders, agreement with the path-traced reference, and the reference's 1/√N
//! convergence.

mod common;

use glam::Vec3;
use lightbake::BakeSettings;
use lightbake::bake::Baked;
use lightbake::gather::cpu::CpuGatherer;
use lightbake::gather::{GatherParams, Gatherer};
use lightbake::settings::{Method, Quality};
use lightbake::testing::{self as synth, MeshData, SceneBuilder, SynthLight};

fn bake_with(b: &SceneBuilder, method: Method, samples: u32, resolution: u32, rsm_size: u32, seed: u64) -> Baked {
    bake_at(b, (method, samples), (resolution, None), rsm_size, seed)
}

/// `bake_with` at a texel density of its own (`None`: the default).
fn bake_at(
    b: &SceneBuilder,
    (method, samples): (Method, u32),
    (resolution, texel_density): (u32, Option<f32>),
    rsm_size: u32,
    seed: u64,
) -> Baked {
    let settings = BakeSettings {
        resolution,
        texel_density,
        samples,
        rsm_size,
        method,
        seed,
        sample_radius: lightbake::settings::SampleRadius::Fraction(0.71),
        // The estimators are compared with the one-bounce reference.
        bounces: lightbake::settings::Bounces::Fixed(1),
        // The estimators' own values, unfiltered.
        denoise: false,
        ..BakeSettings::default()
    };
    common::bake_scene(common::load_builder(b, "scene.glb"), &settings)
}

/// sqrt(Σ|a − r|² / Σ|r|²) over texel samples.
fn relative_rmse(a: &[Vec3], r: &[Vec3]) -> f32 {
    let num: f64 = a.iter().zip(r).map(|(a, r)| (*a - *r).length_squared() as f64).sum();
    let den: f64 = r.iter().map(|r| r.length_squared() as f64).sum();
    (num / den).sqrt() as f32
}

/// Mean indirect irradiance (red channel) of the samples left and right of the dividing wall.
fn room_means(b: &Baked) -> (f32, f32) {
    let (mut l, mut nl, mut r, mut nr) = (0.0, 0, 0.0, 0);
    for (p, e) in b.texels.position.iter().zip(&b.indirect) {
        if p.x < -0.011 {
            l += e.x;
            nl += 1;
        } else if p.x > 0.011 {
            r += e.x;
            nr += 1;
        }
    }
    (l / nl as f32, r / nr as f32)
}

#[test]
fn rsm_leaks_through_a_thin_wall_and_visibility_methods_do_not() {
    let scene = synth::two_rooms();
    let (lit, dark) = room_means(&bake_with(&scene, Method::Rsm, 256, 96, 64, 0));
    assert!(
        lit > 0.0 && dark > 0.05 * lit,
        "rsm should leak: lit room {lit}, dark room {dark}"
    );
    for (method, samples) in [(Method::Vpl, 128), (Method::Reference, 256), (Method::Lightmap, 128)] {
        let (lit_m, dark_m) = room_means(&bake_with(&scene, method, samples, 96, 64, 0));
        assert!(lit_m > 0.0, "{method:?}: lit room {lit_m}");
        assert!(
            dark_m <= 0.01 * lit_m,
            "{method:?}: dark room {dark_m} vs lit room {lit_m}"
        );
    }
}

/// Every preset, at its own settings (the denoiser, seams, every bounce), keeps the dark room
/// dark: none leaks.
#[test]
fn no_preset_leaks_through_a_thin_wall() {
    let scene = common::load_builder(&synth::two_rooms(), "two_rooms.glb");
    for quality in [Quality::Draft, Quality::Medium, Quality::High] {
        let (method, samples, rsm_size) = quality.preset();
        let settings = BakeSettings {
            resolution: 96,
            quality,
            method,
            samples,
            rsm_size,
            ..BakeSettings::default()
        };
        let (lit, dark) = room_means(&common::bake_scene(scene.clone(), &settings));
        assert!(lit > 0.0, "{quality:?}: lit room {lit}");
        assert!(dark <= 0.01 * lit, "{quality:?}: dark room {dark} vs lit room {lit}");
    }
}

#[test]
fn without_occluders_vpl_equals_rsm_full() {
    // An L of floor and wall under a slanted directional light: every reflector sees every
    // receiver directly.
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::new(0.8, 0.6, 0.4), false);
    b.object(
        "floor",
        MeshData::quad(
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 0.0),
        ),
        m,
    );
    b.object(
        "wall",
        MeshData::quad(
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ),
        m,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.2, -1.0, -0.6).normalize(),
        illuminance: 3.0,
        color: Vec3::ONE,
    });
    let full = bake_with(&b, Method::RsmFull, 1, 40, 48, 0);
    // The estimator itself, every pixel with its shadow ray, on the bake's own RSMs.
    let bvh = lightbake::bvh::SceneBvh::build(&full.scene);
    let gatherer = CpuGatherer {
        world: lightbake::bvh::World {
            scene: &full.scene,
            bvh: &bvh,
        },
    };
    let params = |method, samples| GatherParams {
        method,
        samples,
        radius: lightbake::settings::SampleRadius::COVER,
        seed: 0,
        bounces: lightbake::settings::Bounces::Fixed(1),
    };
    let gather = |method, samples| {
        gatherer
            .gather(&full.texels, &full.rsms, &params(method, samples), &|_| {})
            .unwrap()
    };
    let (vpl, every) = (gather(Method::Vpl, u32::MAX), gather(Method::RsmFull, 1));
    let e = relative_rmse(&vpl.irradiance, &every.irradiance);
    assert!(every.irradiance.iter().any(|e| e.x > 0.0));
    assert!(e < 0.01, "vpl (all pixels) vs rsm-full: relative RMSE {e}");
    // So a `vpl` bake spends no shadow ray here: it sums every pixel, as `rsm-full` does, and
    // says why.
    let baked = bake_with(&b, Method::Vpl, 4096, 40, 48, 0);
    assert_eq!(baked.gather_samples, full.gather_samples);
    assert_eq!(baked.indirect, full.indirect);
    assert!(
        baked
            .warnings
            .iter()
            .any(|w| w.contains("`rsm-full`") && w.contains("leak probe")),
        "{:?}",
        baked.warnings
    );
}

/// The default scene's room with the light in mid-air, away from the ceiling, so that the
/// reference's variance is not dominated by a hot spot a few centimetres from the light.
fn cornell() -> SceneBuilder {
    synth::cornell_box(Vec3::new(0.0, 1.2, 0.4), 10.0)
}

#[test]
fn vpl_matches_the_reference_in_a_cornell_box() {
    // VPL at its high-sample limit (every pixel of 6 × 64² faces, each with a shadow ray) against
    // 16 384 paths per texel. rsm-full, without visibility, is far off: the boxes occlude.
    // Half-metre texels, a quarter of the room across: the estimators' agreement, not the
    // lightmap's resolution, is what is measured.
    let scene = cornell();
    let coarse = (48, Some(4.0));
    let reference = bake_at(&scene, (Method::Reference, 16_384), coarse, 16, 1);
    let vpl = bake_at(&scene, (Method::Vpl, u32::MAX), coarse, 64, 2);
    let e = relative_rmse(&vpl.indirect, &reference.indirect);
    assert!(e < 0.03, "vpl vs reference: relative RMSE {e}");
    let full = bake_at(&scene, (Method::RsmFull, 1), coarse, 64, 2);
    let e_full = relative_rmse(&full.indirect, &reference.indirect);
    assert!(
        e_full > 0.1,
        "rsm-full ignores the boxes' occlusion, yet its error is only {e_full}"
    );
}

#[test]
fn reference_converges_as_one_over_sqrt_n() {
    // Against 16 384 paths, whose own noise is included: the expected ratio for N = 16 → 64 is
    // √((1/16 + 1/16384)/(1/64 + 1/16384)) = 1.996.
    let scene = cornell();
    let truth = bake_with(&scene, Method::Reference, 16_384, 32, 16, 7);
    let e16 = relative_rmse(
        &bake_with(&scene, Method::Reference, 16, 32, 16, 1).indirect,
        &truth.indirect,
    );
    let e64 = relative_rmse(
        &bake_with(&scene, Method::Reference, 64, 32, 16, 2).indirect,
        &truth.indirect,
    );
    let ratio = e16 / e64;
    assert!(
        (1.6..=2.4).contains(&ratio),
        "error ratio N=16 → 64: {e16} / {e64} = {ratio}"
    );
}

#[test]
fn chart_writes_four_consistent_files_with_a_zero_error_reference() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let scene = synth::two_rooms().write_gltf(&scene_dir, "rooms").unwrap();
    let out = dir.path().join("chart");
    let (code, _, err) = common::run(
        &[
            "chart",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "64",
            "--reference-samples",
            "256",
            "--samples-ladder",
            "8,32",
            "--rsm-ladder",
            "16,32",
            "-q",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    for f in ["chart.csv", "chart.json", "chart.svg", "chart.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 100, "{f} is empty");
    }
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("chart.json")).unwrap()).unwrap();
    let points = json["points"].as_array().unwrap();
    // Ladder: per RSM size 2 rsm + 1 rsm-full + 2 vpl + 2 rsm-rays, then 2 reference and 2
    // lightmap, each sampled one also denoised; plus the reference.
    assert_eq!(points.len(), 1 + 2 * (2 * 2 + 1 + 2 * 2 + 2 * 2) + 2 * 2 + 2 * 2);
    // Through the denoiser, the visibility-correct sampled methods come nearer the reference,
    // over their ladder as a whole. (On 32² pages a texel is a third of a room, farther than
    // the surfaces around it, and the filter rightly leaves most texels alone,
    // `denoise::predicted_change`: there the two half-sample estimates' weaker stratification
    // decided the comparison.)
    let (mut denoised, mut plain_sum) = (0.0f64, 0.0f64);
    for p in points.iter().filter(|p| p["denoised"] == true) {
        let plain = points
            .iter()
            .find(|q| {
                q["denoised"] == false
                    && q["method"] == p["method"]
                    && q["samples"] == p["samples"]
                    && q["rsm_size"] == p["rsm_size"]
            })
            .expect("each denoised point has its plain twin");
        let (a, b) = (
            p["rel_rmse_indirect"].as_f64().unwrap(),
            plain["rel_rmse_indirect"].as_f64().unwrap(),
        );
        eprintln!("{} {} {}: {b:.4} → {a:.4}", p["method"], p["samples"], p["rsm_size"]);
        if p["method"] == "vpl" || p["method"] == "reference" {
            denoised += a;
            plain_sum += b;
        }
    }
    assert!(
        denoised < plain_sum,
        "denoised errors sum to {denoised}, plain ones to {plain_sum}"
    );
    let csv = std::fs::read_to_string(out.join("chart.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), points.len());
    for (row, p) in rows.iter().zip(points) {
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols[0], p["method"].as_str().unwrap());
        assert_eq!(cols[1].parse::<u64>().unwrap(), p["samples"].as_u64().unwrap());
        for (k, key) in [
            (3, "seconds"),
            (4, "rel_rmse_indirect"),
            (5, "rel_rmse_combined"),
            (6, "max_abs_error_lux"),
        ] {
            let a: f64 = cols[k].parse().unwrap();
            let b = p[key].as_f64().unwrap();
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{key}: csv {a} vs json {b}");
        }
    }
    let reference = &points[0];
    assert_eq!(reference["method"], "reference");
    assert_eq!(reference["samples"], 256);
    assert_eq!(reference["rel_rmse_indirect"], 0.0);
    assert_eq!(reference["max_abs_error_lux"], 0.0);
    assert_eq!(json["reference_seconds"], reference["seconds"]);
    // Every other point has a real error, and rsm (which leaks) is worse than vpl here.
    let err_of = |m: &str| {
        points
            .iter()
            .filter(|p| p["method"] == m)
            .map(|p| p["rel_rmse_indirect"].as_f64().unwrap())
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        points[1..]
            .iter()
            .all(|p| p["rel_rmse_indirect"].as_f64().unwrap() > 0.0)
    );
    assert!(
        err_of("rsm") > err_of("vpl"),
        "rsm {} vs vpl {}",
        err_of("rsm"),
        err_of("vpl")
    );
    assert!(
        err_of("rsm") > err_of("lightmap"),
        "rsm {} vs lightmap {}",
        err_of("rsm"),
        err_of("lightmap")
    );
    let svg = std::fs::read_to_string(out.join("chart.svg")).unwrap();
    assert!(svg.contains("rsm-full") && svg.contains("reference") && svg.contains("lightmap"));
}
