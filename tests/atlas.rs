//! Atlas properties: no texel is claimed by two charts or instances, charts keep at least the
//! requested padding between them and from the page edges, and several pages are used when one
//! is not enough.

mod common;

use glam::{Mat4, Vec3};
use lightbake::BakeSettings;
use lightbake::scene::Scene;
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};
use lightbake::texels::{self, Texels};
use lightbake::unwrap;

/// Chart id of every texel of every page, failing if two claims meet on one texel.
fn chart_map(t: &Texels) -> Vec<Vec<u32>> {
    let mut pages = vec![vec![u32::MAX; (t.width * t.height) as usize]; t.page_count as usize];
    for i in 0..t.texel_count() {
        let slot = &mut pages[t.page[i] as usize][t.pixel[i] as usize];
        assert_eq!(
            *slot,
            u32::MAX,
            "texel {} on page {} claimed twice",
            t.pixel[i],
            t.page[i]
        );
        *slot = t.chart[i];
    }
    pages
}

fn check_padding(scene: &Scene, settings: &BakeSettings) -> (u32, u32) {
    let atlas = unwrap::unwrap(scene, settings).unwrap();
    let t = texels::rasterize(scene, &atlas, 1);
    assert_eq!(t.conflicts, 0, "texels shared by charts or instances");
    let p = settings.padding as i64;
    let (w, h) = (t.width as i64, t.height as i64);
    for page in chart_map(&t) {
        for y in 0..h {
            for x in 0..w {
                let c = page[(y * w + x) as usize];
                if c == u32::MAX {
                    continue;
                }
                // `padding` empty texels to each page edge.
                assert!(
                    x >= p && y >= p && x < w - p && y < h - p,
                    "chart {c} at ({x},{y}) is within {p} of the edge"
                );
                // uvunwrap's guarantee: charts at least 2·padding texels apart (Chebyshev), so a
                // dilation by `padding` from each side meets at most in the middle texel.
                for dy in 1 - 2 * p..2 * p {
                    for dx in 1 - 2 * p..2 * p {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx < 0 || ny < 0 || nx >= w || ny >= h {
                            continue;
                        }
                        let o = page[(ny * w + nx) as usize];
                        assert!(
                            o == u32::MAX || o == c,
                            "charts {c} and {o} are {} texels apart at ({x},{y})",
                            dx.abs().max(dy.abs())
                        );
                    }
                }
            }
        }
    }
    (atlas.page_count, atlas.chart_count)
}

#[test]
fn default_scene_charts_are_disjoint_and_padded() {
    let scene = lightbake::scene::load_scene(None, None).unwrap();
    for padding in [2, 4] {
        let settings = BakeSettings {
            resolution: 256,
            padding,
            ..BakeSettings::default()
        };
        let (_, charts) = check_padding(&scene, &settings);
        assert!(charts >= 7);
    }
}

#[test]
fn curved_chair_with_many_charts_is_padded() {
    let scene = common::load_file("mixed_lighting_chair_bevy/MixedLightingExample.gltf");
    let settings = BakeSettings {
        resolution: 512,
        padding: 2,
        ..BakeSettings::default()
    };
    let (_, charts) = check_padding(&scene, &settings);
    assert!(charts > 50, "{charts} charts");
}

/// The README's worked example at the defaults: the chair scene fits one page, and meeting the
/// minimum chart size keeps its density. Scaling every short object for its smallest chart (up
/// to 64×) and fitting the page again gave the floor 8 texels per metre, the 26 cm sphere two
/// texels across, and a warning naming five objects. Every chart that is kept spans the
/// minimum, and the floor keeps the density of a page fitted with no minimum within 2×.
#[test]
fn the_chair_scene_keeps_its_density_and_meets_the_minimum_chart() {
    let scene = common::load_file("mixed_lighting_chair_bevy/MixedLightingExample.gltf");
    let settings = BakeSettings::default();
    let atlas = lightbake::unwrap::unwrap(&scene, &settings).unwrap();
    assert!(atlas.warnings.is_empty(), "{:?}", atlas.warnings);
    for i in 0..scene.instances.len() {
        for (&chart, &size) in &lightbake::unwrap::generate::chart_sizes(&atlas, i) {
            assert!(
                size >= settings.min_chart_texels as f32,
                "{:?}: chart {chart} spans {size} texels",
                scene.instances[i].node_name
            );
        }
    }
    let plain = lightbake::unwrap::unwrap(
        &scene,
        &BakeSettings {
            min_chart_texels: 0,
            ..settings.clone()
        },
    )
    .unwrap();
    eprintln!(
        "chair: {} texels/m, {} with no minimum",
        atlas.texels_per_metre, plain.texels_per_metre
    );
    assert!(
        atlas.texels_per_metre >= 0.5 * plain.texels_per_metre,
        "{} texels/m against {} with no minimum",
        atlas.texels_per_metre,
        plain.texels_per_metre
    );
}

#[test]
fn fixed_density_spills_onto_several_pages() {
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.5), false);
    let cube = b.mesh(MeshData::cuboid(Vec3::splat(-0.5), Vec3::splat(0.5), false), m);
    for k in 0..6 {
        b.node(
            &format!("cube{k}"),
            cube,
            Mat4::from_translation(Vec3::new(2.0 * k as f32, 0.5, 0.0)),
        );
    }
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.3, -1.0, 0.2),
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    let scene = common::load_builder(&b, "cubes.glb");
    // Each cube has 6 m² of surface: at 25 texels/m its layout takes ~4000 texels of a 128² page
    // with padding, so six cubes cannot share one page.
    let settings = BakeSettings {
        resolution: 128,
        texel_density: Some(25.0),
        padding: 2,
        ..BakeSettings::default()
    };
    let (pages, _) = check_padding(&scene, &settings);
    assert!(pages >= 2, "{pages} pages");
    // Each instance lies on one page (MOZ_lightmap references one texture per material).
    let atlas = unwrap::unwrap(&scene, &settings).unwrap();
    assert!(atlas.instances.iter().all(|i| i.page < atlas.page_count));
}

#[test]
fn supersampling_averages_samples_inside_the_texel() {
    let scene = lightbake::scene::load_scene(None, None).unwrap();
    let settings = BakeSettings {
        resolution: 128,
        ..BakeSettings::default()
    };
    let atlas = unwrap::unwrap(&scene, &settings).unwrap();
    let one = texels::rasterize(&scene, &atlas, 1);
    let four = texels::rasterize(&scene, &atlas, 4);
    assert_eq!(
        one.texel_count(),
        four.texel_count(),
        "supersampling does not change coverage"
    );
    let interior = (0..four.texel_count())
        .filter(|&i| four.first_sample[i + 1] - four.first_sample[i] == 16)
        .count();
    assert!(interior > four.texel_count() / 2, "most texels get all 16 samples");
    // Every sample lies within the texel's footprint: within √2 texels of world size of its centre.
    let texel_size = 1.0 / atlas.texels_per_metre;
    for i in 0..four.texel_count() {
        let c = one.position[one.first_sample[i] as usize];
        for s in four.first_sample[i]..four.first_sample[i + 1] {
            let d = (four.position[s as usize] - c).length();
            assert!(
                d <= 1.5 * texel_size,
                "sample {d} m from texel centre (texel {texel_size} m)"
            );
        }
    }
}

/// A 4 cm quad in a 50 m scene: one scene-wide density gives it less than a texel, so the
/// minimum chart size raises its density; each of its texels is covered and bakes the closed
/// form of a receiver under a point light. `extras.lightbake.lightmap_scale` doubles a mesh's
/// density.
#[test]
fn small_objects_get_the_minimum_chart_and_extras_scale_density() {
    use lightbake::testing::{MeshData, SceneBuilder, SynthLight};
    let mut b = SceneBuilder::new();
    let grey = b.material("grey", glam::Vec3::splat(0.5), false);
    b.object(
        "ground",
        MeshData::quad(
            glam::Vec3::ZERO,
            glam::Vec3::new(0.0, 0.0, 25.0),
            glam::Vec3::new(25.0, 0.0, 0.0),
        ),
        grey,
    );
    // The small quad faces up, 1 m above the ground, 2 m under the light.
    b.object(
        "chip",
        MeshData::quad(
            glam::Vec3::new(3.0, 1.0, 3.0),
            glam::Vec3::new(0.0, 0.0, 0.02),
            glam::Vec3::new(0.02, 0.0, 0.0),
        ),
        grey,
    );
    b.light(SynthLight::Point {
        position: glam::Vec3::new(3.0, 3.0, 3.0),
        intensity: 100.0,
        color: glam::Vec3::ONE,
        range: None,
    });
    let scene = common::load_builder(&b, "small_object.glb");
    let settings = lightbake::BakeSettings {
        resolution: 128,
        samples: 16,
        rsm_size: 32,
        ..lightbake::BakeSettings::default()
    };
    let baked = common::bake_scene(scene.clone(), &settings);
    let chip = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == "chip")
        .unwrap();
    let smallest = lightbake::unwrap::generate::smallest_chart_texels(&baked.atlas, chip);
    eprintln!("chip: smallest chart {smallest:.2} texels");
    assert!(smallest >= settings.min_chart_texels as f32, "{smallest}");
    let samples = common::samples_of(&baked, "chip");
    assert!(samples.len() >= 16, "{} texel samples on the chip", samples.len());
    // Direct light on the chip: E = I/d² straight down, d = 2 m, within 0.5% on every texel.
    for &s in &samples {
        let p = baked.texels.position[s];
        let d = glam::Vec3::new(3.0, 3.0, 3.0) - p;
        let exact = 100.0 * d.normalize().y / d.length_squared();
        assert!(
            (baked.direct[s].x / exact - 1.0).abs() < 0.005,
            "{} vs {exact}",
            baked.direct[s].x
        );
    }
    // Without the minimum, the chip's chart is under one texel.
    let off = lightbake::BakeSettings {
        min_chart_texels: 0,
        ..settings.clone()
    };
    let plain = common::bake_scene(scene, &off);
    let before = lightbake::unwrap::generate::smallest_chart_texels(&plain.atlas, chip);
    assert!(before < 1.0, "{before}");

    // The extras scale: 2 on the ground's node doubles its texel density.
    let mut b2 = SceneBuilder::new();
    let grey = b2.material("grey", glam::Vec3::splat(0.5), false);
    for (name, x) in [("left", -3.0f32), ("right", 3.0)] {
        b2.object(
            name,
            MeshData::quad(
                glam::Vec3::new(x, 0.0, 0.0),
                glam::Vec3::new(0.0, 0.0, 2.0),
                glam::Vec3::new(2.0, 0.0, 0.0),
            ),
            grey,
        );
    }
    b2.light(SynthLight::Directional {
        direction: glam::Vec3::NEG_Y,
        illuminance: 10.0,
        color: glam::Vec3::ONE,
    });
    let dir = tempfile::tempdir().unwrap();
    let path = b2.write_gltf(dir.path(), "scaled").unwrap();
    let mut doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let node = doc["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .position(|n| n["name"] == "right")
        .unwrap();
    doc["nodes"][node]["extras"] = serde_json::json!({"lightbake": {"lightmap_scale": 2.0}});
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = lightbake::scene::load(&path, None).unwrap();
    let baked = common::bake_scene(scene, &settings);
    let count = |name: &str| common::samples_of(&baked, name).len() as f32;
    let ratio = count("right") / count("left");
    eprintln!("texels right/left: {ratio:.2}");
    // Twice the density is four times the texels (up to the conservative borders).
    assert!((3.4..=4.6).contains(&ratio), "{ratio}");
    let r = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == "right")
        .unwrap();
    let l = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == "left")
        .unwrap();
    assert_eq!(baked.atlas.instances[r].density_scale, 2.0);
    assert_eq!(baked.atlas.instances[l].density_scale, 1.0);
}

/// The default density holds as a scene grows: 1, 4 and 16 copies of a warehouse bay
/// (`testing::scenes::warehouse_bay`, 36 crates on a floor, each copy instancing the same
/// meshes) give every object the texels per metre it has in one bay, within 10%, on more
/// pages as the copies grow; every chart spans the minimum chart size, and none more than a
/// page. The density fitted to one page would fall by 4× from one bay to sixteen.
#[test]
fn the_default_density_holds_as_the_scene_is_tiled() {
    let settings = lightbake::BakeSettings {
        resolution: 256,
        ..lightbake::BakeSettings::default()
    };
    // Per object, √(texel area / world area) of its charted triangles; and the page count.
    let measure = |side: u32| -> (Vec<f32>, u32) {
        let b = lightbake::testing::scenes::warehouse_bay().tiled(side, 7.0);
        let scene = common::load_builder(&b, "bays.glb");
        let atlas = lightbake::unwrap::unwrap(&scene, &settings).unwrap();
        assert!(atlas.warnings.is_empty(), "{side}²: {:?}", atlas.warnings);
        let density = (0..scene.instances.len())
            .map(|i| {
                let inst = &scene.instances[i];
                let (mut texel, mut world) = (0.0f64, 0.0f64);
                for t in 0..inst.triangles.len() {
                    if atlas.instances[i].triangle_chart[t] == u32::MAX {
                        continue;
                    }
                    let [a, b, c] = atlas.texel_triangle(i, t);
                    texel += 0.5 * ((b - a).perp_dot(c - a)).abs() as f64;
                    let [p, q, r] = inst.triangle_positions(t);
                    world += 0.5 * (q - p).cross(r - p).length() as f64;
                }
                let charts = lightbake::unwrap::generate::chart_sizes(&atlas, i);
                for (&chart, &size) in &charts {
                    assert!(
                        size >= settings.min_chart_texels as f32,
                        "{side}²: chart {chart} spans {size} texels"
                    );
                    assert!(
                        size <= settings.resolution as f32,
                        "{side}²: chart {chart} spans {size} texels"
                    );
                }
                (texel / world).sqrt() as f32
            })
            .collect();
        (density, atlas.page_count)
    };
    let (one, pages_one) = measure(1);
    let mut pages = pages_one;
    for side in [2, 4] {
        let (many, p) = measure(side);
        for (k, d) in many.iter().enumerate() {
            let d1 = one[k % one.len()];
            assert!(
                (d / d1 - 1.0).abs() < 0.1,
                "{}² bays: object {k} at {d} texels/m, {d1} in one bay",
                side
            );
        }
        assert!(p > pages, "{side}² bays on {p} pages, fewer copies on {pages}");
        pages = p;
    }
}
