//! `diff` sees drift in everything an engine reads: every EXR channel on its own (`R,G,B`
//! included, which are stored, not derived), a channel on one side only, the PNG pages, the
//! patched glTF's TEXCOORD_1 and its `MOZ_lightmap` intensities. And real sunlight survives the
//! trip out: no value is lost to half-float overflow.

mod common;

use std::path::Path;

use exr::prelude::*;
use glam::Vec3;
use lightbake::diff::{Tolerance, diff, read_channels};
use lightbake::output::exr::ExrFormat;
use lightbake::output::manifest::Manifest;
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};
use serde_json::Value;

/// Writes `channels` (every one as f32) as an EXR.
fn write_channels(path: &Path, w: u32, h: u32, channels: &std::collections::BTreeMap<String, Vec<f32>>) {
    let list: Vec<AnyChannel<FlatSamples>> = channels
        .iter()
        .map(|(n, v)| AnyChannel::new(n.as_str(), FlatSamples::F32(v.clone())))
        .collect();
    let layer = Layer::new(
        (w as usize, h as usize),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(list)),
    );
    Image::from_layer(layer).write().to_file(path).unwrap();
}

fn diff_cli(a: &Path, b: &Path) -> (i32, String) {
    let (code, out, err) = common::run(&["diff", a.to_str().unwrap(), b.to_str().unwrap()], None, &[]);
    (code, format!("{out}{err}"))
}

/// `lightbake preview GLTF -o PNG` at 64 × 48 with the defaults (auto camera and exposure).
fn preview_cli(gltf: &Path, png: &Path) -> image::RgbImage {
    let args = [
        "preview",
        gltf.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--size",
        "64x48",
    ];
    let (code, _, err) = common::run(&args, None, &[]);
    assert_eq!(code, 0, "{err}");
    image::open(png).unwrap().to_rgb8()
}

/// The first `n` covered texels of a page, in the "corner" the scan reaches first.
fn corner(covered: &[f32], n: usize) -> Vec<usize> {
    (0..covered.len()).filter(|&i| covered[i] > 0.0).take(n).collect()
}

#[test]
fn diff_names_every_channel_that_changed_alone() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let baked = common::bake_scene(common::load_file("cornell_point/CornellPoint.glb"), &common::quick(64));
    lightbake::output::write(&baked, &common::quick(64), &a).unwrap();
    let page = a.join("lightmaps/CornellPoint-0.exr");
    let original = read_channels(&page).unwrap();

    // An unchanged copy (rewritten as f32, the same values) is within tolerance.
    let same = dir.path().join("same");
    common::copy_dir(&a, &same);
    write_channels(
        &same.join("lightmaps/CornellPoint-0.exr"),
        original.width,
        original.height,
        &original.data,
    );
    let (code, out) = diff_cli(&a, &same);
    assert_eq!(code, 0, "{out}");

    let names: Vec<String> = original.data.keys().cloned().collect();
    assert!(names.len() >= 10, "{names:?}");
    for name in &names {
        let b = dir.path().join(format!("b-{name}"));
        common::copy_dir(&a, &b);
        let mut data = original.data.clone();
        let texels = corner(&original.data["A"], 8);
        for &i in &texels {
            let v = &mut data.get_mut(name).unwrap()[i];
            // 1% up, or a change of coverage for A.
            *v = if name == "A" { 0.0 } else { *v * 1.01 + 0.01 };
        }
        write_channels(
            &b.join("lightmaps/CornellPoint-0.exr"),
            original.width,
            original.height,
            &data,
        );
        let (code, out) = diff_cli(&a, &b);
        assert_eq!(code, 1, "{name}: {out}");
        if name != "A" {
            assert!(
                out.contains(&format!("channels over tolerance: {name}\n")),
                "{name} not named: {out}"
            );
        } else {
            assert!(out.contains("coverage mismatch 8"), "{out}");
        }
    }

    // A channel on one side only: drift, named.
    let b = dir.path().join("extra-layer");
    common::copy_dir(&a, &b);
    let mut data = original.data.clone();
    data.insert("bounce2.R".into(), vec![0.0; data["A"].len()]);
    write_channels(
        &b.join("lightmaps/CornellPoint-0.exr"),
        original.width,
        original.height,
        &data,
    );
    let (code, out) = diff_cli(&a, &b);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("bounce2.R (only in"), "{out}");
}

#[test]
fn diff_sees_png_pages_lightmap_uvs_and_intensities() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let baked = common::bake_scene(common::load_file("cornell_point/CornellPoint.glb"), &common::quick(64));
    lightbake::output::write(&baked, &common::quick(64), &a).unwrap();

    // One PNG pixel a few 8-bit levels (about 1%) brighter.
    let b = dir.path().join("png");
    common::copy_dir(&a, &b);
    let png = b.join("lightmaps/CornellPoint-0.png");
    let mut img = image::open(&png).unwrap().to_rgb8();
    let p = img.pixels_mut().find(|p| p[0] > 100 && p[0] < 250).unwrap();
    p[0] += 3;
    img.save(&png).unwrap();
    let (code, out) = diff_cli(&a, &b);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("PNG page CornellPoint-0.png: 1 pixels over tolerance"),
        "{out}"
    );

    // One TEXCOORD_1 value moved by a hundredth.
    let b = dir.path().join("uv");
    common::copy_dir(&a, &b);
    let gltf: Value = serde_json::from_slice(&std::fs::read(b.join("CornellPoint.gltf")).unwrap()).unwrap();
    let accessor = gltf["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"]
        .as_u64()
        .unwrap() as usize;
    let acc = &gltf["accessors"][accessor];
    let view = &gltf["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
    let offset = view["byteOffset"].as_u64().unwrap_or(0) as usize + acc["byteOffset"].as_u64().unwrap_or(0) as usize;
    let bin_path = b.join(
        gltf["buffers"][view["buffer"].as_u64().unwrap() as usize]["uri"]
            .as_str()
            .unwrap(),
    );
    let mut bin = std::fs::read(&bin_path).unwrap();
    let u = f32::from_le_bytes(bin[offset..offset + 4].try_into().unwrap()) + 0.01;
    bin[offset..offset + 4].copy_from_slice(&u.to_le_bytes());
    std::fs::write(&bin_path, bin).unwrap();
    let (code, out) = diff_cli(&a, &b);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("lightmap UVs: node") && out.contains("1 TEXCOORD_1 values differ"),
        "{out}"
    );

    // One material's MOZ_lightmap intensity 1% up.
    let b = dir.path().join("intensity");
    common::copy_dir(&a, &b);
    let path = b.join("CornellPoint.gltf");
    let mut gltf: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let lm = gltf["materials"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|m| m["extensions"]["MOZ_lightmap"].is_object())
        .unwrap();
    let i = lm["extensions"]["MOZ_lightmap"]["intensity"].as_f64().unwrap();
    lm["extensions"]["MOZ_lightmap"]["intensity"] = serde_json::json!(i * 1.01);
    std::fs::write(&path, serde_json::to_vec(&gltf).unwrap()).unwrap();
    let (code, out) = diff_cli(&a, &b);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("MOZ_lightmap intensity: material"), "{out}");

    // And the library agrees on an unchanged copy.
    let c = dir.path().join("copy");
    common::copy_dir(&a, &c);
    let (report, _) = diff(&a, &c, &Tolerance::default()).unwrap();
    assert!(!report.drift, "{report:?}");
}

/// A 4 m plane of albedo 0.3 under a 100 000 lx sun at 30° from the zenith.
#[test]
fn real_sunlight_is_stored_without_loss_previewed_and_diffed() {
    let dir = tempfile::tempdir().unwrap();
    // Bake through the CLI with the default (half-float) EXRs.
    let src = {
        let mut b = SceneBuilder::new();
        let grey = b.material("ground", Vec3::splat(0.3), false);
        b.object(
            "ground",
            MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), Vec3::new(2.0, 0.0, 0.0)),
            grey,
        );
        b.light(SynthLight::Directional {
            direction: Vec3::new(0.5, -(3f32.sqrt()) / 2.0, 0.0),
            illuminance: 100_000.0,
            color: Vec3::ONE,
        });
        b.write_gltf(dir.path(), "sunlit_plane").unwrap()
    };
    let out = dir.path().join("out");
    let (code, _, err) = common::run(
        &[
            "bake",
            src.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "32",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("beyond half float's 65504"), "no warning: {err}");
    let m = Manifest::read(&out).unwrap();
    assert_eq!(m.pages[0].exr_storage.format, ExrFormat::Float, "{:?}", m.pages);

    // Every covered texel finite and equal to E⊥·cos 30° within 0.5%.
    let page = read_channels(&out.join("lightmaps/sunlit_plane-0.exr")).unwrap();
    let exact = 100_000.0 * (3f64.sqrt() / 2.0);
    let covered = corner(&page.data["A"], usize::MAX);
    assert!(covered.len() > 100);
    for &i in &covered {
        for c in ["R", "G", "B", "direct.R"] {
            let v = page.data[c][i] as f64;
            assert!(v.is_finite(), "{c} at {i} is {v}");
            assert!((v / exact - 1.0).abs() < 0.005, "{c} at {i}: {v} against {exact}");
        }
    }

    // Preview: not black.
    let png = dir.path().join("preview.png");
    let img = preview_cli(&out.join("sunlit_plane.gltf"), &png);
    let bright = img.pixels().filter(|p| p.0.iter().any(|&c| c > 32)).count();
    assert!(bright > 100, "preview is black ({bright} bright pixels)");

    // Diff against a copy: within tolerance.
    let copy = dir.path().join("copy");
    common::copy_dir(&out, &copy);
    let (code, out_text) = diff_cli(&out, &copy);
    assert_eq!(code, 0, "{out_text}");
}

#[test]
fn preview_auto_exposure_ignores_non_finite_texels() {
    // A half EXR with +∞ where sunlight overflowed, as earlier bakes wrote.
    let dir = tempfile::tempdir().unwrap();
    let baked = common::bake_scene(common::load_file("cornell_point/CornellPoint.glb"), &common::quick(64));
    let out = dir.path().join("out");
    lightbake::output::write(&baked, &common::quick(64), &out).unwrap();
    let exr = out.join("lightmaps/CornellPoint-0.exr");
    let mut ch = read_channels(&exr).unwrap();
    let hot = corner(&ch.data["A"], 20);
    for c in ["R", "G", "B", "direct.R", "direct.G", "direct.B"] {
        for &i in &hot {
            ch.data.get_mut(c).unwrap()[i] = f32::INFINITY;
        }
    }
    write_channels(&exr, ch.width, ch.height, &ch.data);
    let png = dir.path().join("p.png");
    let img = preview_cli(&out.join("CornellPoint.gltf"), &png);
    let lit = img.pixels().filter(|p| p.0.iter().any(|&c| c > 16)).count();
    assert!(lit > 300, "only {lit} lit pixels: the exposure followed the +∞ texels");
}
