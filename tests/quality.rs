//! `--quality auto`: the leak probe's method choice, and the target error met at lower cost
//! than `high`.

mod common;

use glam::Vec3;
use lightbake::BakeSettings;
use lightbake::bake::Baked;
use lightbake::scene::Scene;
use lightbake::settings::{Method, Quality};
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};

/// `--quality` on 64² pages. At that size the built-in scenes have charts under the default
/// 4-texel minimum, and raising them lowers every other object's density; these figures are
/// measured on the plain layout.
fn with_quality(quality: Quality, target_error: f32) -> BakeSettings {
    BakeSettings {
        min_chart_texels: 0,
        ..common::with_quality(quality, target_error)
    }
}

fn open_plane() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.8), false);
    b.object(
        "plane",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 4.0), Vec3::new(4.0, 0.0, 0.0)),
        white,
    );
    b.object(
        "tilted",
        MeshData::quad(
            Vec3::new(0.0, 1.0, -2.5),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(4.0, 0.0, 0.0),
        ),
        white,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 1.5, 0.0),
        intensity: 10.0,
        color: Vec3::ONE,
        range: None,
    });
    common::load_builder(&b, "open_plane.glb")
}

#[test]
fn the_leak_probe_picks_vpl_behind_a_thin_wall_and_rsm_in_the_open() {
    let auto = with_quality(Quality::Auto, 0.1);
    let rooms = common::bake_scene(common::load_file("two_rooms/TwoRooms.glb"), &auto);
    let plan = &rooms.plans[0];
    eprintln!("two rooms: {plan:?}");
    assert_eq!(plan.method, Method::Vpl, "{:?}", plan.reasons);
    assert!(plan.leak_occlusion.unwrap() > 0.01);

    let open = common::bake_scene(open_plane(), &auto);
    let plan = &open.plans[0];
    eprintln!("open plane: {plan:?}");
    assert_eq!(plan.method, Method::Rsm, "{:?}", plan.reasons);
    assert!(plan.leak_occlusion.unwrap() <= 0.01);
}

/// The relative RMSE of `a` against the true indirect irradiance over every texel sample
/// (emissive panels' own included), estimated from two independent references r₁, r₂:
/// Σ|a − r̄|² overstates Σ|a − E|² by the mean's variance, estimated as Σ|r₁ − r₂|²/4, which
/// is subtracted.
fn error_against_truth(a: &Baked, r1: &Baked, r2: &Baked) -> f64 {
    let (mut num, mut noise, mut den) = (0.0f64, 0.0f64, 0.0f64);
    for ((x, y1), y2) in a.indirect.iter().zip(&r1.indirect).zip(&r2.indirect) {
        let mean = (*y1 + *y2) * 0.5;
        num += (*x - mean).length_squared() as f64;
        noise += (*y1 - *y2).length_squared() as f64 / 4.0;
        den += mean.length_squared() as f64;
    }
    ((num - noise).max(0.0) / den).sqrt()
}

#[test]
fn auto_meets_its_target_error_at_lower_cost_than_high() {
    let target = 0.1;
    for name in [
        "cornell_box_bevy/CornellBox.glb",
        "cornell_point/CornellPoint.glb",
        "two_rooms/TwoRooms.glb",
    ] {
        let scene = common::load_file(name);
        let reference = |seed| {
            common::bake_scene(
                scene.clone(),
                &BakeSettings {
                    method: Method::Reference,
                    samples: 8192,
                    seed,
                    ..with_quality(Quality::Medium, target)
                },
            )
        };
        let (r1, r2) = (reference(101), reference(102));
        let auto = common::bake_scene(scene.clone(), &with_quality(Quality::Auto, target));
        let high = common::bake_scene(scene.clone(), &with_quality(Quality::High, target));
        let (e_auto, e_high) = (
            error_against_truth(&auto, &r1, &r2),
            error_against_truth(&high, &r1, &r2),
        );
        let choice = auto.scene_plan.as_ref().map(|p| p.chosen);
        eprintln!(
            "{name}: auto {choice:?} error {e_auto:.4} at {} terms and rays; high error {e_high:.4} at {}",
            cost(&auto),
            cost(&high)
        );
        assert!(e_auto <= target as f64, "{name}: auto misses its target: {e_auto}");
        assert!(cost(&auto) <= cost(&high), "{name}: auto costs more than high");

        // The cheapest estimator that meets the target: `lightmap`, which no other estimator
        // undercuts at equal error (docs/BENCHMARKS.md), at the fewest rays of a doubling
        // ladder that meet it. Auto, planning from its pilot, spends at most twice that.
        if name.contains("two_rooms") {
            continue;
        }
        let mut cheapest = None;
        for rays in (4..=12).map(|k| 1u32 << k) {
            let settings = BakeSettings {
                method: Method::Lightmap,
                bounce_rays: Some(rays / 2),
                ..with_quality(Quality::Medium, target)
            };
            let baked = common::bake_scene(scene.clone(), &settings);
            let e = error_against_truth(&baked, &r1, &r2);
            eprintln!("{name}: lightmap at {rays} rays: error {e:.4} at {}", cost(&baked));
            if e <= target as f64 {
                cheapest = Some(cost(&baked));
                break;
            }
        }
        let cheapest = cheapest.expect("lightmap meets the target within 4096 rays");
        assert!(
            cost(&auto) <= 2 * cheapest,
            "{name}: auto spends {} where {cheapest} meets the target",
            cost(&auto)
        );
    }
}

/// A bake's counted work on its first bounce: gather terms and paths, and the rays of a first
/// bounce traced from the lightmap with auto's pilot for them.
fn cost(b: &Baked) -> u64 {
    let faces: u64 = b.texels.faces.iter().map(|f| f.count_ones() as u64).sum();
    let report = b.bounces.as_ref();
    let first_rays = report.and_then(|r| r.first_rays).unwrap_or(0) as u64;
    let pilot_rays = report.and_then(|r| r.first_pilot.as_ref()).map_or(0, |p| p.rays) as u64;
    b.gather_samples + faces * (first_rays + pilot_rays)
}

#[test]
fn the_cli_records_auto_choices_and_rejects_impossible_targets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("auto");
    let args = [
        "bake",
        "scenes/two_rooms/TwoRooms.glb",
        "-o",
        out.to_str().unwrap(),
        "--resolution",
        "48",
        "--quality",
        "auto",
        "--target-error",
        "0.2",
    ];
    let (code, _, err) = common::run(&args, Some(&common::repo()), &[]);
    assert_eq!(code, 0, "{err}");
    let m = lightbake::output::manifest::Manifest::read(&out).unwrap();
    assert_eq!(m.settings.quality, Quality::Auto);
    let auto = m.auto.expect("auto's plans");
    assert_eq!(Some((auto.target_error - 0.2).abs() < 1e-6), Some(true));
    let light = &auto.lights[0];
    assert_eq!(light.method, Method::Vpl);
    assert!((16..=4096).contains(&light.samples));
    assert!(light.reasons.len() >= 3, "{light:?}");
    // Every scene-wide estimator is weighed: `rsm-rays` takes `lightmap`'s rays (the same
    // variance) and tests every lit RSM face at each hit besides, so it costs more.
    let scene = auto.scene.expect("the scene-wide plan");
    let (lightmap, rsm_rays) = (scene.lightmap.expect("lightmap"), scene.rsm_rays.expect("rsm-rays"));
    assert!(scene.reference.is_some());
    assert_eq!(rsm_rays.method, Method::RsmRays);
    assert_eq!(rsm_rays.samples, lightmap.samples);
    assert!(
        rsm_rays.predicted_cost_s > lightmap.predicted_cost_s,
        "{rsm_rays:?} against {lightmap:?}"
    );
    assert_ne!(scene.chosen, lightbake::quality::Choice::RsmRays);

    let (code, _, err) = common::run(
        &[
            "bake",
            "-o",
            dir.path().join("bad").to_str().unwrap(),
            "--quality",
            "auto",
            "--target-error",
            "0",
        ],
        None,
        &[],
    );
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--target-error 0"), "{err}");
}

#[test]
fn auto_fits_a_directional_rsm_to_the_lit_geometry() {
    let mut b = SceneBuilder::new();
    let grey = b.material("grey", Vec3::splat(0.5), false);
    // A 2 m plane in the sun, and a 40 m one facing away from it, which receives nothing.
    b.object(
        "lit",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        grey,
    );
    b.object(
        "unlit",
        MeshData::quad(
            Vec3::new(0.0, -3.0, 0.0),
            Vec3::new(20.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 20.0),
        ),
        grey,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 100.0,
        color: Vec3::ONE,
    });
    let scene = common::load_builder(&b, "sun.glb");
    let half_extent = |baked: &Baked| match baked.rsms[0].faces[0].face.projection {
        lightbake::rsm::Projection::Orthographic { half_extent } => half_extent,
        p => panic!("{p:?}"),
    };
    let fixed = common::bake_scene(
        scene.clone(),
        &BakeSettings {
            method: Method::Rsm,
            ..with_quality(Quality::Medium, 0.1)
        },
    );
    let auto = common::bake_scene(scene, &with_quality(Quality::Auto, 0.1));
    let (h_fixed, h_auto) = (half_extent(&fixed), half_extent(&auto));
    eprintln!("half extent: scene-fitted {h_fixed}, lit-fitted {h_auto}");
    // The scene-fitted face spans the 40 m plane, the lit-fitted one the 2 m plane.
    assert!((h_fixed - 20.0).abs() < 0.01, "{h_fixed}");
    assert!((h_auto - 1.0).abs() < 0.01, "{h_auto}");
    // Σ Φ/ρ should be the lit plane's received flux, E⊥·A = 100 lx × 4 m². The lit-fitted
    // face resolves the plane with all its pixels; the scene-fitted one with 13 × 13, whose
    // centres miss part of it.
    let err = |b: &Baked| (b.rsms[0].landed_flux().x / 400.0 - 1.0).abs();
    eprintln!(
        "landed flux error: scene-fitted {:.4}, lit-fitted {:.4}",
        err(&fixed),
        err(&auto)
    );
    assert!(err(&auto) < 0.01, "lit-fitted: {}", err(&auto));
    assert!(err(&fixed) > err(&auto));
}
