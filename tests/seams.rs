//! Seam stitching: where uvunwrap cuts a smooth surface into charts, bilinear lookups on the two
//! sides of each cut agree after stitching.

mod common;

use common::{MeshData, SceneBuilder, SynthLight};
use glam::Vec3;
use lightbake::settings::BakeSettings;

/// A lit sphere, cut into several charts: the two sides' relative RMS difference along its
/// seams falls below 2% and far below what it was unstitched; the page means stay put.
#[test]
fn stitching_makes_both_sides_of_a_seam_agree() {
    let mut b = SceneBuilder::new();
    let m = b.material("white", Vec3::splat(0.7), false);
    b.object("sphere", MeshData::sphere(Vec3::ZERO, 1.0, 32, 16, false), m);
    b.object(
        "floor",
        MeshData::quad(
            Vec3::new(0.0, -1.0, 0.0),
            Vec3::new(0.0, 0.0, 3.0),
            Vec3::new(3.0, 0.0, 0.0),
        ),
        m,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(1.5, 2.5, 1.0),
        intensity: 20.0,
        color: Vec3::ONE,
        range: None,
    });
    let scene = common::load_builder(&b, "sphere.glb");
    let settings = BakeSettings {
        stitch: true,
        ..common::quick_settings()
    };
    let stitched = common::bake_scene(scene.clone(), &settings);
    let plain = common::bake_scene(scene, &common::quick_settings());
    let report = stitched.seams.clone().expect("stitching ran");
    let (edges, samples) = lightbake::seams::seam_samples(&plain.scene, &plain.atlas, false);
    assert_eq!((edges, samples.len()), (report.edges, report.samples));
    assert!(report.edges >= 8, "the sphere has seams: {report:?}");
    let before = lightbake::seams::seam_error(&plain.pages, &samples);
    let after = lightbake::seams::seam_error(&stitched.pages, &samples);
    eprintln!(
        "seams: {} edges, relative difference {before:.4} → {after:.4}",
        report.edges
    );
    assert_eq!(before, report.error_before);
    assert!(after < 0.02, "the sides still differ by {after}");
    assert!(after < 0.25 * before, "stitching takes {before} only to {after}");
    let mean = |pages: &[lightbake::post::Page]| -> f64 {
        pages
            .iter()
            .flat_map(|p| {
                (0..p.direct.len())
                    .filter(|&i| p.coverage[i] > 0.0)
                    .map(|i| p.combined(i).x as f64)
            })
            .sum()
    };
    let (m0, m1) = (mean(&plain.pages), mean(&stitched.pages));
    assert!((m1 / m0 - 1.0).abs() < 0.01, "the page mean moves from {m0} to {m1}");
}

/// A floor made of two meshes meeting edge to edge: `--stitch on` leaves the seam between them,
/// `--stitch across` (the sides on different instances) makes its two sides agree.
#[test]
fn stitching_across_instances_joins_two_meshes() {
    let mut b = SceneBuilder::new();
    let m = b.material("white", Vec3::splat(0.7), false);
    for (name, x) in [("left", -1.0), ("right", 1.0)] {
        b.object(
            name,
            MeshData::grid(
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(0.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 0.0),
                4,
            ),
            m,
        );
    }
    b.light(SynthLight::Point {
        position: Vec3::new(0.3, 0.8, 0.2),
        intensity: 5.0,
        color: Vec3::ONE,
        range: None,
    });
    let scene = common::load_builder(&b, "two_floors.glb");
    let bake = |across: bool| {
        common::bake_scene(
            scene.clone(),
            &BakeSettings {
                stitch: true,
                stitch_across: across,
                ..common::quick_settings()
            },
        )
    };
    let within = bake(false);
    assert_eq!(within.seams.as_ref().unwrap().edges, 0, "no seam within either mesh");
    let across = bake(true);
    let report = across.seams.clone().unwrap();
    eprintln!("across: {report:?}");
    assert!(
        report.edges >= 4,
        "the meshes share an edge of 4 grid cells: {report:?}"
    );
    assert!(
        report.error_after < 0.02,
        "the sides still differ by {}",
        report.error_after
    );
    assert!(report.error_after < 0.25 * report.error_before, "{report:?}");
}

/// A sphere on a floor under a bright low sun, the case that made stitching write negative
/// texels (a real level's 6 830 lux sun over spheres): the terminator crosses the sphere's
/// seams, and to make a dark side's bilinear lookups match a bright side's, the free solution
/// pulls dark texels below zero. The bounded solve holds them at zero: the case must need it
/// (bake.json's `seams.clamped` counts them), every channel of every page stays ≥ 0 and
/// finite, and the seam still agrees: under 5% and under a tenth of before, where a hard
/// terminator crosses it (the free solution's agreement here is no better).
#[test]
fn stitching_never_writes_a_negative_texel() {
    let mut b = SceneBuilder::new();
    let m = b.material("white", Vec3::splat(0.8), false);
    b.object("sphere", MeshData::sphere(Vec3::ZERO, 1.0, 24, 12, false), m);
    b.object(
        "floor",
        MeshData::quad(
            Vec3::new(0.0, -1.0, 0.0),
            Vec3::new(0.0, 0.0, 4.0),
            Vec3::new(4.0, 0.0, 0.0),
        ),
        m,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.9, -0.35, 0.25).normalize(),
        illuminance: 6830.0,
        color: Vec3::ONE,
    });
    let scene = common::load_builder(&b, "sunlit_sphere.glb");
    let settings = BakeSettings {
        stitch: true,
        resolution: 64,
        ..common::quick_settings()
    };
    let baked = common::bake_scene(scene, &settings);
    let report = baked.seams.clone().expect("stitching ran");
    eprintln!("{report:?}");
    assert!(
        report.clamped > 0,
        "the case must drive stitching below zero: {report:?}"
    );
    for page in &baked.pages {
        for layer in [&page.direct, &page.indirect] {
            assert!(layer.iter().all(|v| v.is_finite() && v.min_element() >= 0.0));
        }
    }
    assert!(report.error_after < 0.05, "{report:?}");
    assert!(report.error_after < 0.1 * report.error_before, "{report:?}");
}
