//! Scene loading: transforms (mirroring included), generated normals, textured albedo with wrap
//! modes and sRGB decoding, light placement, scene selection, skipped primitives, and that back
//! faces of single-sided materials receive nothing.

mod common;

use std::path::Path;

use base64::Engine;
use glam::{Mat4, Vec2, Vec3};
use lightbake::scene::{load, load_slice};
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};
use serde_json::{Value, json};

fn floor_under_light(transform: Mat4, double_sided: bool, mesh: MeshData) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.5), double_sided);
    let id = b.mesh(mesh, m);
    b.node("floor", id, transform);
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 2.0, 0.0),
        intensity: 8.0,
        color: Vec3::ONE,
        range: None,
    });
    b
}

fn up_quad() -> MeshData {
    MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0))
}

/// Mean direct irradiance over the bake's texel samples, with the analytic E = I·h/d³ at each.
fn direct_vs_analytic(b: &SceneBuilder) -> (f32, f32) {
    let baked = common::bake_scene(common::load_builder(b, "t.glb"), &common::quick_settings());
    let n = baked.texels.sample_count();
    let got: f32 = baked.direct.iter().map(|e| e.x).sum::<f32>() / n as f32;
    let want: f32 = baked
        .texels
        .position
        .iter()
        .map(|p| {
            let d = Vec3::new(0.0, 2.0, 0.0) - *p;
            8.0 * d.y.max(0.0) / d.length().powi(3)
        })
        .sum::<f32>()
        / n as f32;
    (got, want)
}

#[test]
fn mirrored_node_keeps_its_front_face() {
    // Mirroring in x flips the triangle winding; the loader must flip it back or the single-sided
    // floor would face down and stay dark.
    let mirrored = floor_under_light(Mat4::from_scale(Vec3::new(-1.0, 1.0, 2.0)), false, up_quad());
    let (got, want) = direct_vs_analytic(&mirrored);
    assert!(want > 0.5 && common::rel_err(got, want) < 1e-3, "{got} vs {want}");
    let scene = common::load_builder(&mirrored, "m.glb");
    assert!(scene.instances[0].mirrored);
    assert!(scene.instances[0].geometric_normal(0).y > 0.99);
}

#[test]
fn missing_normals_are_generated_flat_and_unindexed_meshes_load() {
    let b = floor_under_light(Mat4::IDENTITY, false, up_quad().unindexed().without_normals());
    let scene = common::load_builder(&b, "n.glb");
    assert_eq!(scene.instances[0].triangles.len(), 2);
    let s = scene.instances[0].surface(&scene.materials, 1, Vec3::splat(1.0 / 3.0));
    assert!((s.normal - Vec3::Y).length() < 1e-6, "flat normal {}", s.normal);
    let (got, want) = direct_vs_analytic(&b);
    assert!(common::rel_err(got, want) < 1e-3, "{got} vs {want}");
}

#[test]
fn back_faces_of_single_sided_materials_receive_nothing() {
    // The quad faces down, away from the light above it.
    let down = MeshData::quad(Vec3::ZERO, Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0));
    let single = common::bake_scene(
        common::load_builder(&floor_under_light(Mat4::IDENTITY, false, down.clone()), "s.glb"),
        &common::quick_settings(),
    );
    assert!(single.direct.iter().all(|e| *e == Vec3::ZERO));
    let double = common::bake_scene(
        common::load_builder(&floor_under_light(Mat4::IDENTITY, true, down), "d.glb"),
        &common::quick_settings(),
    );
    let lit = double.direct.iter().filter(|e| e.x > 0.0).count();
    assert_eq!(lit, double.direct.len(), "a double-sided surface is lit from its back");
}

/// A 2×1 PNG: a dark red texel then a light blue one (sRGB 8-bit).
fn png_data_uri() -> String {
    let img = image::RgbImage::from_raw(2, 1, vec![100, 0, 0, 0, 128, 255]).unwrap();
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .unwrap();
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

fn srgb(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[test]
fn base_colour_texture_is_sampled_with_wrap_modes_and_srgb_decoding() {
    for (wrap, outside) in [(10497, 0usize), (33071, 1usize)] {
        let dir = tempfile::tempdir().unwrap();
        let mut b = floor_under_light(Mat4::IDENTITY, false, up_quad());
        b.material_json(json!({"name": "unused"}));
        let path = b.write_gltf(dir.path(), "tex").unwrap();
        let mut doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        doc["images"] = json!([{"uri": png_data_uri()}]);
        doc["samplers"] = json!([{"magFilter": 9728, "wrapS": wrap, "wrapT": wrap}]);
        doc["textures"] = json!([{"source": 0, "sampler": 0}]);
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = json!([0.5, 1.0, 1.0, 1.0]);
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
        std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
        let scene = load(&path, None).unwrap();
        let m = &scene.materials[0];
        let texels = [
            Vec3::new(srgb(100.0 / 255.0), 0.0, 0.0),
            Vec3::new(0.0, srgb(128.0 / 255.0), 1.0),
        ];
        let factor = Vec3::new(0.5, 1.0, 1.0);
        // Texel centres: u = 0.25 and 0.75.
        assert!((m.albedo([Vec2::new(0.25, 0.5); 2]) - factor * texels[0]).length() < 1e-5);
        assert!((m.albedo([Vec2::new(0.75, 0.5); 2]) - factor * texels[1]).length() < 1e-5);
        // u = 1.25: texel 0 again under REPEAT, the last texel under CLAMP_TO_EDGE.
        let got = m.albedo([Vec2::new(1.25, 0.5); 2]);
        assert!((got - factor * texels[outside]).length() < 1e-5, "wrap {wrap}: {got}");
        // The image is hashed into the manifest's inputs.
        assert!(
            scene
                .sources
                .iter()
                .any(|s| s.role == "image 0" && s.sha256.len() == 64)
        );
    }
}

#[test]
fn lights_follow_their_nodes_and_scene_index_selects_a_scene() {
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::ONE, false);
    b.object("floor", up_quad(), m);
    b.light(SynthLight::Spot {
        position: Vec3::new(1.0, 3.0, -2.0),
        direction: Vec3::new(0.0, -1.0, 1.0).normalize(),
        intensity: 5.0,
        color: Vec3::new(1.0, 0.5, 0.25),
        inner: 0.1,
        outer: 0.4,
        range: Some(9.0),
    });
    let dir = tempfile::tempdir().unwrap();
    let path = b.write_gltf(dir.path(), "two").unwrap();
    let mut doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    // A second scene with the floor only: no light there.
    doc["scenes"].as_array_mut().unwrap().push(json!({"nodes": [0]}));
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load(&path, None).unwrap();
    let l = &scene.lights[0];
    assert!((l.position - Vec3::new(1.0, 3.0, -2.0)).length() < 1e-5);
    assert!((l.direction - Vec3::new(0.0, -1.0, 1.0).normalize()).length() < 1e-5);
    assert_eq!(l.color, [1.0, 0.5, 0.25]);
    assert_eq!(l.range, Some(9.0));
    let err = load(&path, Some(1)).unwrap_err().to_string();
    assert!(
        err.contains("two.gltf") && err.contains("no KHR_lights_punctual light"),
        "{err}"
    );
    let err = load(&path, Some(5)).unwrap_err().to_string();
    assert!(err.contains("has no scene 5"), "{err}");
}

#[test]
fn non_triangle_primitives_are_skipped_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let b = floor_under_light(Mat4::IDENTITY, false, up_quad());
    let path = b.write_gltf(dir.path(), "lines").unwrap();
    let mut doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let mut lines = doc["meshes"][0]["primitives"][0].clone();
    lines["mode"] = json!(1);
    doc["meshes"][0]["primitives"].as_array_mut().unwrap().push(lines);
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load(&path, None).unwrap();
    assert_eq!(scene.instances[0].triangles.len(), 2);
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("primitive 1") && w.contains("skipped")),
        "{:?}",
        scene.warnings
    );
    // The baked output keeps the skipped primitive untouched.
    let out = dir.path().join("out");
    let baked = common::bake_scene(scene, &common::tiny_settings());
    lightbake::output::write(&baked, &common::tiny_settings(), &out).unwrap();
    let written: Value = serde_json::from_slice(&std::fs::read(out.join("lines.gltf")).unwrap()).unwrap();
    assert_eq!(written["meshes"][0]["primitives"][1]["mode"], 1);
    assert!(written["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"].is_u64());
}

#[test]
fn built_in_scene_loads_from_memory() {
    let scene = load_slice(Path::new("CornellBox.glb"), lightbake::DEFAULT_SCENE, None).unwrap();
    // Bevy's Cornell box in millimetres: no punctual light, one emissive panel of 130 × 105 mm
    // with emissive strength 100.
    assert!(scene.lights.is_empty());
    assert_eq!(scene.emitters.len(), 1);
    assert!(
        (scene.emitters[0].area - 130.0 * 105.0).abs() < 1.0,
        "{}",
        scene.emitters[0].area
    );
    assert_eq!(
        scene.materials[scene.emitters[0].material as usize].emissive,
        Vec3::splat(100.0)
    );
    assert_eq!(scene.instances.len(), 4);
    assert!(scene.bounds.max.y > 500.0);
}

#[test]
fn closed_double_sided_objects_do_not_receive_on_their_inside() {
    let mut b = SceneBuilder::new();
    let floor = b.material("floor", Vec3::splat(0.8), false);
    let shell = b.material("shell", Vec3::splat(0.5), true);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 3.0), Vec3::new(3.0, 0.0, 0.0)),
        floor,
    );
    b.object(
        "closed box",
        MeshData::cuboid(Vec3::new(-1.5, 0.2, -0.3), Vec3::new(-0.9, 0.8, 0.3), false),
        shell,
    );
    // A thin double-sided panel: light reaches its top, and its underside sees the lit floor.
    b.object(
        "panel",
        MeshData::quad(
            Vec3::new(1.0, 0.5, 0.0),
            Vec3::new(0.0, 0.0, 0.3),
            Vec3::new(0.3, 0.0, 0.0),
        ),
        shell,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.3, -1.0, 0.1).normalize(),
        illuminance: 100.0,
        color: Vec3::ONE,
    });
    let baked = common::bake_scene(common::load_builder(&b, "closed.glb"), &common::quick_settings());
    let t = &baked.texels;
    let of = |name: &str| common::samples_of(&baked, name).into_iter();
    use lightbake::texels::{BACK, FRONT};
    assert!(of("floor").all(|s| t.faces[s] == FRONT), "single-sided: front only");
    assert!(
        of("closed box").all(|s| t.faces[s] & BACK == 0),
        "the inside of the closed box is sealed"
    );
    // Every outside face receives, those the sun misses too: the bottom, over the floor's
    // shadow, and the side facing away, which sees the lit floor and the open sky.
    assert!(
        of("closed box").all(|s| t.faces[s] & FRONT != 0),
        "{} of the closed box's outside faces are sealed",
        of("closed box").filter(|&s| t.faces[s] & FRONT == 0).count()
    );
    let panel = common::samples_of(&baked, "panel");
    assert!(
        panel.iter().all(|&s| t.faces[s] == FRONT | BACK),
        "both faces of the open panel receive"
    );
}

/// The default scene's boxes are lit everywhere the bounce reaches: no texel of either box
/// whose centre lies on its chart is a speck, darker than each of its chart neighbours and below
/// 60% of their median, on the written pages (the short box's front, which looks out of the
/// room's open side, showed black specks where single samples were sealed: 42 of its 2 140
/// such texels at 256², and 3 on the tall box). Within a texel of the floor the light itself
/// can fall that fast, so those texels are left out: at the short box's foot, 3.6 mm over the
/// floor on its shadowed side, a 2048-path reference has a texel at 0.081 against its
/// neighbours' median 0.118, with a neighbour darker still (0.059), and the default bake
/// 0.073 against 0.124 and 0.075.
#[test]
fn the_default_scenes_boxes_have_no_dark_specks() {
    let scene = lightbake::scene::load_scene(None, None).unwrap();
    let settings = lightbake::settings::BakeSettings {
        resolution: 256,
        ..Default::default()
    };
    let b = common::bake_scene(scene, &settings);
    let t = &b.texels;
    let lum = |v: Vec3| 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;
    let at: std::collections::HashMap<(u32, u32), usize> =
        (0..t.texel_count()).map(|i| ((t.page[i], t.pixel[i]), i)).collect();
    let (w, h) = (t.width as i64, t.height as i64);
    // A texel's size in scene units (the density is per unit, here millimetres); the floor
    // lies at y = 0.
    let texel_size = 1.0 / b.atlas.texels_per_metre;
    for name in ["large.box", "small.box"] {
        let inst = b.scene.instances.iter().position(|i| i.node_name == name).unwrap() as u32;
        let (mut dark, mut count) = (0, 0);
        for i in (0..t.texel_count()).filter(|&i| t.instance[i] == inst) {
            let page = &b.pages[t.page[i] as usize];
            let value = |p: usize| lum(page.direct[p] + page.indirect[p]);
            let (x, y) = ((t.pixel[i] as i64) % w, (t.pixel[i] as i64) / w);
            let mut near: Vec<f32> = (0..9)
                .map(|k| (x + k % 3 - 1, y + k / 3 - 1))
                .filter(|&(nx, ny)| (nx, ny) != (x, y) && nx >= 0 && ny >= 0 && nx < w && ny < h)
                .filter_map(|(nx, ny)| at.get(&(t.page[i], (ny * w + nx) as u32)))
                .filter(|&&j| t.chart[j] == t.chart[i])
                .map(|&j| value(t.pixel[j] as usize))
                .collect();
            // Texels whose centre lies off the chart sample its edge, at the floor's contact,
            // and within a texel of the floor the light itself falls off that fast (above);
            // this counts the others.
            let tri = b.atlas.texel_triangle(inst as usize, t.triangle[i] as usize);
            let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let height = t.position[t.first_sample[i] as usize].y;
            if near.len() < 5 || lightbake::texels::raster::distance_squared(centre, tri) > 0.0 || height < texel_size {
                continue;
            }
            near.sort_by(f32::total_cmp);
            count += 1;
            let v = value(t.pixel[i] as usize);
            dark += (v < near[0] && v < 0.6 * near[near.len() / 2]) as u32;
        }
        assert!(count > 1000, "{name}: {count} inner texels");
        assert_eq!(
            dark, 0,
            "{name}: {dark} of {count} texels below 60% of their neighbours"
        );
    }
}
