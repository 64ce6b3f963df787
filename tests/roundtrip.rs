//! The patched glTF: it loads, every baked primitive has TEXCOORD_1 in [0, 1], triangles and
//! world positions match the input, and the input's extensions and extras survive. Khronos
//! glTF-Validator checks it when available (CI sets LIGHTBAKE_GLTF_VALIDATOR).

mod common;

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use lightbake::output::manifest::Manifest;
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};
use serde_json::{Value, json};

/// A scene with the awkward cases: an instanced mesh, a mirrored node, a non-indexed mesh
/// without normals, and extras and an unknown extension to preserve.
fn awkward_scene(dir: &Path) -> PathBuf {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.7), false);
    let red = b.material("red", Vec3::new(0.7, 0.1, 0.1), true);
    b.object(
        "floor",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 3.0), Vec3::new(3.0, 0.0, 0.0), 4),
        white,
    );
    let cube = b.mesh(MeshData::cuboid(Vec3::splat(-0.3), Vec3::splat(0.3), false), red);
    b.node("cube a", cube, Mat4::from_translation(Vec3::new(-1.0, 0.3, 0.0)));
    b.node(
        "cube b (mirrored)",
        cube,
        Mat4::from_scale_rotation_translation(
            Vec3::new(-1.0, 1.5, 1.0),
            Quat::from_rotation_y(0.4),
            Vec3::new(1.0, 0.45, 0.5),
        ),
    );
    let wedge = MeshData::quad(
        Vec3::new(0.0, 0.5, -1.5),
        Vec3::new(0.5, 0.0, 0.0),
        Vec3::new(0.0, 0.5, 0.0),
    )
    .unindexed()
    .without_normals();
    b.object("wedge", wedge, white);
    b.light(SynthLight::Spot {
        position: Vec3::new(0.0, 3.0, 0.0),
        direction: Vec3::NEG_Y,
        intensity: 50.0,
        color: Vec3::ONE,
        inner: 0.5,
        outer: 0.9,
        range: Some(20.0),
    });
    b.root_extras = Some(json!({"extras": {"pipeline": "lightbake-test"}}));
    let path = b.write_gltf(dir, "awkward").unwrap();
    let mut doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    doc["nodes"][0]["extras"] = json!({"tag": "floor-node"});
    doc["meshes"][1]["extras"] = json!({"tag": "cube-mesh"});
    doc["materials"][1]["extensions"] = json!({"EXT_lightbake_test": {"keep": [1, 2, 3]}});
    doc["materials"][1]["extras"] = json!({"tag": "red-material"});
    doc["extensionsUsed"]
        .as_array_mut()
        .unwrap()
        .push(json!("EXT_lightbake_test"));
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
    path
}

fn bake(scene: &Path, out: &Path, extra: &[&str]) {
    let mut flags = vec!["--resolution", "128", "--samples", "8", "--rsm-size", "32"];
    flags.extend_from_slice(extra);
    common::bake_cli(Some(scene), out, &flags);
}

/// Asserts the structural round-trip properties and returns the output document's JSON.
fn check_round_trip(input: &Path, out_gltf: &Path) -> Value {
    let (_, tris) = common::read_baked_triangles(out_gltf);
    let (_, before) = common::read_baked_triangles(input);
    assert_eq!(tris.len(), before.len(), "triangle count");
    for (t, b) in tris.iter().zip(&before) {
        let (node, p) = (b.node, &b.positions);
        assert!(t.has_uv1, "node {node} has no TEXCOORD_1");
        assert_eq!(t.node, node);
        for ((got, want), uv) in t.positions.iter().zip(p).zip(&t.uv1) {
            assert!(
                (*got - *want).length() <= 1e-5 * (1.0 + want.length()),
                "node {node}: {got} vs {want}"
            );
            assert!(
                uv.min_element() >= 0.0 && uv.max_element() <= 1.0,
                "TEXCOORD_1 {uv} out of [0,1]"
            );
        }
        assert!(
            t.material.is_some(),
            "every baked primitive references a lightmapped material"
        );
    }
    let out: Value = serde_json::from_slice(&std::fs::read(out_gltf).unwrap()).unwrap();
    let mut used: Vec<usize> = tris.iter().filter_map(|t| t.material).collect();
    used.sort_unstable();
    used.dedup();
    for &m in &used {
        let m = &out["materials"][m];
        let lm = &m["extensions"]["MOZ_lightmap"];
        assert!(
            lm["index"].is_u64() && lm["texCoord"] == 1 && lm["intensity"].as_f64().unwrap() > 0.0,
            "MOZ_lightmap on {m}"
        );
    }
    assert!(
        out["extensionsUsed"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e == "MOZ_lightmap")
    );
    // Every lightmap image names its EXR for HDR consumers, and both files exist.
    let dir = out_gltf.parent().unwrap();
    for img in out["images"].as_array().unwrap() {
        if let Some(exr) = img["extras"]["lightbake"]["exr"].as_str() {
            assert!(dir.join(exr).is_file());
            assert!(dir.join(img["uri"].as_str().unwrap()).is_file());
        }
    }
    out
}

#[test]
fn awkward_scene_round_trips_with_extras_and_extensions() {
    let dir = tempfile::tempdir().unwrap();
    let input = awkward_scene(&dir.path().join("in"));
    let out_dir = dir.path().join("out");
    bake(&input, &out_dir, &[]);
    let out = check_round_trip(&input, &out_dir.join("awkward.gltf"));
    assert_eq!(out["extras"]["pipeline"], "lightbake-test");
    assert_eq!(out["nodes"][0]["extras"]["tag"], "floor-node");
    assert_eq!(out["meshes"][1]["extras"]["tag"], "cube-mesh");
    assert_eq!(
        out["materials"][1]["extensions"]["EXT_lightbake_test"]["keep"],
        json!([1, 2, 3])
    );
    assert_eq!(out["materials"][1]["extras"]["tag"], "red-material");
    assert!(
        out["extensionsUsed"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e == "EXT_lightbake_test")
    );
    assert!(out["extensions"]["KHR_lights_punctual"]["lights"].is_array());
    // The two instances of the cube draw different meshes, so each has its own TEXCOORD_1.
    assert_ne!(out["nodes"][1]["mesh"], out["nodes"][2]["mesh"]);
    validate(&out_dir.join("awkward.gltf"));
}

#[test]
fn real_scenes_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let chair = common::scene_path("mixed_lighting_chair_bevy/MixedLightingExample.gltf");
    let out_dir = dir.path().join("chair");
    bake(&chair, &out_dir, &[]);
    let out = check_round_trip(&chair, &out_dir.join("MixedLightingExample.gltf"));
    let input: Value = serde_json::from_slice(&std::fs::read(&chair).unwrap()).unwrap();
    assert_eq!(out["extensionsRequired"], input["extensionsRequired"]);
    for (i, m) in input["materials"].as_array().unwrap().iter().enumerate() {
        for (k, v) in m["extensions"].as_object().into_iter().flatten() {
            assert_eq!(&out["materials"][i]["extensions"][k], v, "material {i} extension {k}");
        }
        assert_eq!(out["materials"][i]["pbrMetallicRoughness"], m["pbrMetallicRoughness"]);
    }
    // The chair's own TEXCOORD_1 (read by its occlusion textures) moved to TEXCOORD_2, and the
    // texture references followed it.
    let fabric = out["meshes"][2]["primitives"][0]["attributes"].as_object().unwrap();
    assert!(fabric.contains_key("TEXCOORD_2"));
    assert_eq!(out["materials"][2]["occlusionTexture"]["texCoord"], 2);
    // The sun, the chair's one KHR_lights_punctual light, is marked as baked, so an engine can
    // keep it off the lightmapped meshes; asset.extras lists it with the units.
    let lights = input["extensions"]["KHR_lights_punctual"]["lights"].as_array().unwrap();
    assert_eq!(lights.len(), 1);
    assert_eq!(
        out["extensions"]["KHR_lights_punctual"]["lights"][0]["extras"]["lightbake"]["baked"],
        true
    );
    assert_eq!(
        out["asset"]["extras"]["lightbake"]["baked_lights"],
        serde_json::json!([0])
    );
    assert_eq!(out["asset"]["extras"]["lightbake"]["emitters_baked"], false);
    // External textures travel with the output.
    for img in input["images"].as_array().unwrap() {
        assert!(out_dir.join(img["uri"].as_str().unwrap()).is_file());
    }
    validate(&out_dir.join("MixedLightingExample.gltf"));

    let default_out = dir.path().join("default");
    common::bake_cli(None, &default_out, &["--resolution", "128", "--samples", "8"]);
    let glb_dir = dir.path().join("default_in");
    std::fs::create_dir_all(&glb_dir).unwrap();
    std::fs::write(glb_dir.join("CornellBox.glb"), lightbake::DEFAULT_SCENE).unwrap();
    let out = check_round_trip(&glb_dir.join("CornellBox.glb"), &default_out.join("CornellBox.gltf"));
    // Lit by its emissive panel alone: no punctual light baked, the emitter is.
    assert_eq!(
        out["asset"]["extras"]["lightbake"]["baked_lights"],
        serde_json::json!([])
    );
    assert_eq!(out["asset"]["extras"]["lightbake"]["emitters_baked"], true);
    validate(&default_out.join("CornellBox.gltf"));
}

#[test]
fn kept_uvs_round_trip_and_per_object_layouts_get_their_own_pages() {
    // The chair scene's TEXCOORD_1 gives each object its own 0..1 layout, as Bevy bakes them.
    let dir = tempfile::tempdir().unwrap();
    let chair = common::scene_path("mixed_lighting_chair_bevy/MixedLightingExample.gltf");
    let out_dir = dir.path().join("keep");
    bake(&chair, &out_dir, &["--uv", "keep"]);
    let out = check_round_trip(&chair, &out_dir.join("MixedLightingExample.gltf"));
    let manifest = Manifest::read(&out_dir).unwrap();
    let pages = manifest.atlas.page_count as u64;
    assert!(
        pages >= 2,
        "overlapping per-object layouts were split over pages ({pages})"
    );
    assert_eq!(
        out["images"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|i| i["extras"]["lightbake"].is_object())
            .count() as u64,
        pages
    );
    validate(&out_dir.join("MixedLightingExample.gltf"));
}

/// Runs Khronos glTF-Validator when LIGHTBAKE_GLTF_VALIDATOR names a directory with the npm
/// package installed. CI sets LIGHTBAKE_REQUIRE_VALIDATOR=1, so there a missing validator fails.
fn validate(gltf: &Path) {
    let Ok(root) = std::env::var("LIGHTBAKE_GLTF_VALIDATOR") else {
        assert!(
            std::env::var("LIGHTBAKE_REQUIRE_VALIDATOR").is_err(),
            "LIGHTBAKE_REQUIRE_VALIDATOR is set but LIGHTBAKE_GLTF_VALIDATOR is not"
        );
        eprintln!(
            "skipping glTF-Validator: set LIGHTBAKE_GLTF_VALIDATOR to a directory with `npm install gltf-validator`"
        );
        return;
    };
    let script = common::repo().join("tests/support/validate_gltf.mjs");
    let out = std::process::Command::new("node")
        .arg(script)
        .arg(gltf)
        .env("LIGHTBAKE_GLTF_VALIDATOR", root)
        .output()
        .expect("node runs");
    let report = String::from_utf8_lossy(&out.stdout);
    let parsed: Value = serde_json::from_str(report.trim())
        .unwrap_or_else(|_| panic!("validator output: {report} {}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(
        parsed["errors"],
        0,
        "glTF-Validator errors for {}: {report}",
        gltf.display()
    );
}

#[test]
fn default_cornell_box_bakes_with_kept_and_generated_uvs() {
    // Bevy's Cornell box: millimetres, emissive strength 100, one 0..1 TEXCOORD_1 layout per
    // object, so keeping them needs one page per object.
    let dir = tempfile::tempdir().unwrap();
    let glb_dir = dir.path().join("in");
    std::fs::create_dir_all(&glb_dir).unwrap();
    let input = glb_dir.join("CornellBox.glb");
    std::fs::write(&input, lightbake::DEFAULT_SCENE).unwrap();
    for (uv, pages) in [("keep", 4u64), ("generate", 1)] {
        let out = dir.path().join(uv);
        let (code, _, err) = common::run(
            &[
                "bake",
                "-o",
                out.to_str().unwrap(),
                "--uv",
                uv,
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
        assert_eq!(code, 0, "{uv}: {err}");
        check_round_trip(&input, &out.join("CornellBox.gltf"));
        let manifest = Manifest::read(&out).unwrap();
        assert_eq!(manifest.atlas.page_count as u64, pages, "{uv}");
        // The manifest reports the emitter: a two-sided 130 × 105 mm panel of 100 nits sends
        // out 2π·L·A.
        let em = &manifest.emitters[0];
        let flux = em.flux_lm[0] as f64;
        assert!(
            (flux / (2.0 * std::f64::consts::PI * 100.0 * 130.0 * 105.0) - 1.0).abs() < 1e-4,
            "{uv}: flux {flux}"
        );
        // The default estimator, `lightmap`, draws no emitter views (RSMs).
        assert_eq!(manifest.emitter_virtual_lights, 0);
        let mean = manifest.channels.combined.unwrap().mean[0];
        assert!(mean > 1.0, "{uv}: the emissive panel lights the box (mean {mean})");
        validate(&out.join("CornellBox.gltf"));
    }
}
