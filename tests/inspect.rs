//! The commands after a bake: preview against the analytic radiance, locality and coverage;
//! diff metrics and exit codes; check's staleness detection and exit codes.

mod common;

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use lightbake::BakeSettings;
use lightbake::diff::{Tolerance, diff};
use lightbake::output::exr::{read_page, write_page};
use lightbake::preview::{CameraChoice, Exposure, PreviewOptions, View, render};
use serde_json::{Value, json};

fn unfiltered() -> BakeSettings {
    BakeSettings {
        // The estimators' own values, unfiltered.
        denoise: false,
        ..common::quick(128)
    }
}

/// Bakes the point-lit Cornell room (scenes/cornell_point) into `dir/out` through the library.
fn bake_default(dir: &Path) -> lightbake::bake::Baked {
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    let baked = common::bake_scene(scene, &unfiltered());
    lightbake::output::write(&baked, &unfiltered(), &dir.join("out")).unwrap();
    baked
}

fn srgb8(x: f32) -> i32 {
    let c = x.clamp(0.0, 1.0);
    let s = if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as i32
}

#[test]
fn preview_of_the_point_light_plane_matches_rho_e_over_pi() {
    // The KHR point-light plane scene with a camera 12 m above the plane, looking down.
    let dir = tempfile::tempdir().unwrap();
    let src = common::scene_path("lights_punctual_atteneder");
    std::fs::copy(src.join("LightsPoint.bin"), dir.path().join("LightsPoint.bin")).unwrap();
    let mut doc: Value = serde_json::from_slice(&std::fs::read(src.join("LightsPoint.gltf")).unwrap()).unwrap();
    let yfov = 0.7f32;
    doc["cameras"] = json!([{"type": "perspective", "perspective": {"yfov": yfov, "znear": 0.1}}]);
    let down = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    doc["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!({"name": "top", "camera": 0, "translation": [0.0, 12.0, 0.0], "rotation": down.to_array()}));
    let cam_node = doc["nodes"].as_array().unwrap().len() - 1;
    doc["scenes"][0]["nodes"].as_array_mut().unwrap().push(json!(cam_node));
    let input = dir.path().join("LightsPoint.gltf");
    std::fs::write(&input, serde_json::to_vec(&doc).unwrap()).unwrap();
    let out = dir.path().join("out");
    common::bake_cli(
        Some(&input),
        &out,
        &["--resolution", "256", "--samples", "4", "--rsm-size", "16"],
    );

    let lights = common::analytic_lights(&input);
    let (w, h) = (64u32, 48u32);
    let ev = -4.0;
    let opts = PreviewOptions {
        camera: CameraChoice::Index(0),
        width: w,
        height: h,
        exposure: Exposure::Ev(ev),
        view: View::Lit,
    };
    let p = render(&out.join("LightsPoint.gltf"), &opts).unwrap();
    let (t, aspect) = ((0.5 * yfov).tan(), w as f32 / h as f32);
    let mut checked = 0;
    for (px, py) in [(8u32, 8u32), (32, 24), (50, 10), (20, 40), (60, 30), (5, 44), (40, 20)] {
        // The camera ray through the pixel centre, intersected with the plane y = 0.
        let a = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
        let b = 1.0 - 2.0 * (py as f32 + 0.5) / h as f32;
        let d = down * Vec3::new(a * t * aspect, b * t, -1.0);
        let hit = Vec3::new(0.0, 12.0, 0.0) + d * (12.0 / -d.y);
        if hit.x.abs() > 4.8 || hit.z.abs() > 4.8 {
            continue;
        }
        let radiance = 0.8 * common::analytic_irradiance(&lights, hit, Vec3::Y) / std::f32::consts::PI;
        let got = p.image.get_pixel(px, py).0;
        for k in 0..3 {
            let want = srgb8(radiance[k] * 2f32.powf(ev));
            assert!(
                (got[k] as i32 - want).abs() <= 2,
                "pixel ({px},{py}) channel {k}: {} vs analytic {want}",
                got[k]
            );
        }
        checked += 1;
    }
    assert!(checked >= 5, "{checked} pixels checked");
}

#[test]
fn changing_one_chart_changes_the_preview_only_where_it_is_seen() {
    let dir = tempfile::tempdir().unwrap();
    let baked = bake_default(dir.path());
    let gltf = dir.path().join("out/CornellPoint.gltf");
    let opts = PreviewOptions {
        camera: CameraChoice::Auto,
        width: 96,
        height: 64,
        exposure: Exposure::Ev(-4.0),
        view: View::Lit,
    };
    let before = render(&gltf, &opts).unwrap();
    // Double the floor's lightmap texels (its padding keeps the dilated copies it had).
    let floor = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == "floor")
        .unwrap() as u32;
    let floor_node = baked.scene.instances[floor as usize].node as u32;
    let exr = dir.path().join("out/lightmaps/CornellPoint-0.exr");
    let mut page = read_page(&exr).unwrap();
    for i in 0..baked.texels.texel_count() {
        if baked.texels.instance[i] == floor {
            let px = baked.texels.pixel[i] as usize;
            page.direct[px] *= 2.0;
            page.indirect[px] *= 2.0;
        }
    }
    write_page(&exr, &page, false).unwrap();
    let after = render(&gltf, &opts).unwrap();
    let changed: Vec<usize> = (0..before.linear.len())
        .filter(|&i| before.linear[i] != after.linear[i])
        .collect();
    assert!(changed.len() > 100, "only {} pixels changed", changed.len());
    assert!(
        changed.iter().all(|&i| after.node[i] == floor_node),
        "a pixel off the floor changed"
    );
    let floor_pixels = after.node.iter().filter(|&&n| n == floor_node).count();
    assert!(
        changed.len() as f32 > 0.9 * floor_pixels as f32,
        "most floor pixels change ({} of {floor_pixels})",
        changed.len()
    );
}

#[test]
fn auto_camera_sees_every_object() {
    let dir = tempfile::tempdir().unwrap();
    let baked = bake_default(dir.path());
    let opts = PreviewOptions {
        camera: CameraChoice::Auto,
        width: 160,
        height: 120,
        exposure: Exposure::Auto,
        view: View::Irradiance,
    };
    let p = render(&dir.path().join("out/CornellPoint.gltf"), &opts).unwrap();
    for inst in &baked.scene.instances {
        let n = p.node.iter().filter(|&&k| k == inst.node as u32).count();
        assert!(n > 0, "{} is not in the auto camera's view", inst.node_name);
    }
    // Auto exposure maps the 99th percentile to white: about 1% of the hit pixels clip.
    let hits: Vec<usize> = (0..p.node.len()).filter(|&i| p.node[i] != u32::MAX).collect();
    let clipped = hits
        .iter()
        .filter(|&&i| p.image.as_raw()[3 * i..3 * i + 3].contains(&255))
        .count();
    assert!(
        clipped <= hits.len() / 50 + 1,
        "{clipped} of {} pixels clip",
        hits.len()
    );
    // The atlas and checker views render too.
    for view in [View::Atlas, View::Checker] {
        let o = PreviewOptions { view, ..opts.clone() };
        let img = render(&dir.path().join("out/CornellPoint.gltf"), &o).unwrap();
        assert!(img.image.pixels().any(|p| p.0 != [0, 0, 0]));
    }
}

#[test]
fn diff_reports_a_one_percent_chart_change_with_its_texel_count() {
    let dir = tempfile::tempdir().unwrap();
    let baked = bake_default(dir.path());
    let a = dir.path().join("out");
    // The bake may store the page as halves, each channel rounded on its own (R,G,B is then not
    // exactly direct + indirect read back); both sides go through the f32 rewrite below, so
    // they differ by the change alone.
    for p in 0..baked.atlas.page_count {
        let original = a.join(format!("lightmaps/CornellPoint-{p}.exr"));
        write_page(&original, &read_page(&original).unwrap(), true).unwrap();
    }
    let b = dir.path().join("b");
    common::copy_dir(&a, &b);
    let t = Tolerance { rel: 0.005, abs: 0.0 };
    let (same, _) = diff(&a, &b, &t).unwrap();
    assert!(!same.drift && same.pages[0].texels_over == 0 && same.pages[0].combined.rmse == 0.0);

    // +1% on the chart of the first texel of the back wall.
    let back = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == "back")
        .unwrap() as u32;
    let (chart, on) = (0..baked.texels.texel_count())
        .find(|&i| baked.texels.instance[i] == back)
        .map(|i| (baked.texels.chart[i], baked.texels.page[i] as usize))
        .unwrap();
    let exr = b.join(format!("lightmaps/CornellPoint-{on}.exr"));
    let mut page = read_page(&exr).unwrap();
    let mut expected = 0;
    for i in 0..baked.texels.texel_count() {
        if baked.texels.chart[i] == chart {
            let px = baked.texels.pixel[i] as usize;
            page.direct[px] *= 1.01;
            page.indirect[px] *= 1.01;
            expected += (page.direct[px].max_element() > 0.0 || page.indirect[px].max_element() > 0.0) as usize;
        }
    }
    // Also change an uncovered padding texel: metrics ignore it.
    let empty = (0..page.coverage.len()).find(|&i| page.coverage[i] == 0.0).unwrap();
    page.direct[empty] += Vec3::splat(1000.0);
    write_page(&exr, &page, true).unwrap();
    let (report, _) = diff(&a, &b, &t).unwrap();
    assert!(report.drift);
    assert!(expected > 100);
    assert_eq!(report.pages[on].texels_over, expected, "texels over tolerance");
    assert!(
        (report.pages[on].combined.max_abs
            - 0.01
                * max_of_chart(
                    &read_page(&a.join(format!("lightmaps/CornellPoint-{on}.exr"))).unwrap(),
                    &baked,
                    chart
                ))
        .abs()
            < 0.02
    );
    // Within a 2% tolerance the same change passes.
    let (loose, _) = diff(&a, &b, &Tolerance { rel: 0.02, abs: 0.0 }).unwrap();
    assert!(!loose.drift);

    // Flipping one texel's coverage is drift even within tolerance.
    page.coverage[empty] = 1.0;
    page.direct[empty] = Vec3::ZERO;
    write_page(&exr, &page, true).unwrap();
    let (cov, _) = diff(&a, &b, &Tolerance { rel: 0.02, abs: 0.0 }).unwrap();
    assert_eq!(cov.pages[on].coverage_mismatch, 1);
    assert!(cov.drift);

    // The CLI: exit codes 0 / 1 / 2, --json and --heatmap.
    let (code, out, _) = common::run(&["diff", a.to_str().unwrap(), a.to_str().unwrap(), "--json"], None, &[]);
    assert_eq!(code, 0);
    let parsed: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(parsed["drift"], false);
    let heat = dir.path().join("heat.png");
    let (code, _, _) = common::run(
        &[
            "diff",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--heatmap",
            heat.to_str().unwrap(),
        ],
        None,
        &[],
    );
    assert_eq!(code, 1);
    // One heatmap per page, `heat-<page>.png` when there are several.
    let pages = baked.atlas.page_count;
    for p in 0..pages {
        let file = if pages == 1 {
            heat.clone()
        } else {
            dir.path().join(format!("heat-{p}.png"))
        };
        assert!(file.is_file(), "{}", file.display());
    }
    let (code, _, err) = common::run(
        &["diff", a.to_str().unwrap(), dir.path().join("nope").to_str().unwrap()],
        None,
        &[],
    );
    assert_eq!(code, 2);
    assert!(err.contains("nope") && err.contains("does not exist"), "{err}");
    let (code, _, _) = common::run(
        &["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--tolerance", "rel=x"],
        None,
        &[],
    );
    assert_eq!(code, 2);
}

fn max_of_chart(page: &lightbake::post::Page, baked: &lightbake::bake::Baked, chart: u32) -> f64 {
    (0..baked.texels.texel_count())
        .filter(|&i| baked.texels.chart[i] == chart)
        .map(|i| page.combined(baked.texels.pixel[i] as usize).max_element() as f64)
        .fold(0.0, f64::max)
}

/// A scene in its own directory (.gltf + .bin) and a bake of it.
fn baked_scene_dir(dir: &Path) -> (PathBuf, PathBuf) {
    let mut b = lightbake::testing::SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.6), false);
    b.object(
        "floor",
        lightbake::testing::MeshData::quad(Vec3::ZERO, Vec3::Z, Vec3::X),
        m,
    );
    let cube = b.mesh(
        lightbake::testing::MeshData::cuboid(Vec3::splat(-0.2), Vec3::splat(0.2), false),
        m,
    );
    b.node("cube", cube, Mat4::from_translation(Vec3::new(0.0, 0.2, 0.0)));
    b.light(lightbake::testing::SynthLight::Point {
        position: Vec3::new(0.3, 1.0, 0.2),
        intensity: 3.0,
        color: Vec3::ONE,
        range: None,
    });
    let scene = b.write_gltf(&dir.join("scene"), "scene").unwrap();
    let out = dir.join("out");
    let (code, _, err) = common::run(
        &[
            "bake",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "64",
            "--samples",
            "8",
            "-q",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    (scene, out)
}

#[test]
fn check_detects_changed_buffers_settings_and_tool_versions() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, out) = baked_scene_dir(dir.path());
    let check = |extra: &[&str]| {
        let mut args = vec!["check", out.to_str().unwrap(), "--resolution", "64", "--samples", "8"];
        args.extend_from_slice(extra);
        common::run(&args, None, &[])
    };
    let (code, stdout, err) = check(&[]);
    assert_eq!((code, stdout.trim()), (0, "up-to-date"), "{err}");

    // A changed setting.
    let (code, stdout, _) = common::run(
        &["check", out.to_str().unwrap(), "--resolution", "64", "--samples", "9"],
        None,
        &[],
    );
    assert_eq!(code, 1);
    assert!(
        stdout.starts_with("stale") && stdout.contains("setting samples"),
        "{stdout}"
    );

    // --rebake with the same settings reproduces the bake exactly.
    let (code, stdout, err) = check(&["--rebake"]);
    assert_eq!(code, 0, "{stdout} {err}");
    assert!(stdout.contains("within tolerance"));

    // A changed buffer: nudge one position in the .bin.
    let bin = scene.with_extension("bin");
    let mut bytes = std::fs::read(&bin).unwrap();
    bytes[0] ^= 1;
    std::fs::write(&bin, &bytes).unwrap();
    let (code, stdout, _) = check(&[]);
    assert_eq!(code, 1);
    assert!(stdout.contains("buffer 0 scene.bin changed"), "{stdout}");
    bytes[0] ^= 1;
    std::fs::write(&bin, &bytes).unwrap();
    assert_eq!(check(&[]).0, 0);

    // A changed tool version.
    let manifest_path = out.join("bake.json");
    let mut manifest: Value = serde_json::from_slice(&std::fs::read(&manifest_path).unwrap()).unwrap();
    manifest["tool"]["version"] = json!("0.0.1-old");
    std::fs::write(&manifest_path, serde_json::to_vec(&manifest).unwrap()).unwrap();
    let (code, stdout, _) = check(&[]);
    assert_eq!(code, 1);
    assert!(stdout.contains("tool version: baked with 0.0.1-old"), "{stdout}");

    // Errors exit 2: no manifest.
    let (code, _, err) = common::run(&["check", dir.path().to_str().unwrap()], None, &[]);
    assert_eq!(code, 2);
    assert!(err.contains("bake.json"), "{err}");
}

#[test]
fn preview_rejects_unbaked_gltf_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, out) = baked_scene_dir(dir.path());
    let png = dir.path().join("p.png");
    let (code, _, err) = common::run(
        &["preview", scene.to_str().unwrap(), "-o", png.to_str().unwrap()],
        None,
        &[],
    );
    assert_eq!(code, 2);
    assert!(err.contains("scene.gltf") && err.lines().count() == 1, "{err}");
    let (code, _, err) = common::run(
        &[
            "preview",
            out.join("scene.gltf").to_str().unwrap(),
            "-o",
            png.to_str().unwrap(),
            "--size",
            "64x48",
            "-q",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(image::open(&png).unwrap().to_rgb8().dimensions(), (64, 48));
    let (code, _, _) = common::run(
        &["preview", out.join("scene.gltf").to_str().unwrap(), "--camera", "7"],
        None,
        &[],
    );
    assert_eq!(code, 2);
}

/// A closed room of single-sided walls facing inward: engines cull the walls' back faces, so
/// the auto preview must show the room's inside, not the outside of its walls.
#[test]
fn a_closed_rooms_auto_preview_shows_its_interior() {
    use lightbake::testing::{MeshData, SceneBuilder, SynthLight};
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.7), false);
    b.object(
        "room",
        MeshData::cuboid(Vec3::splat(-2.0), Vec3::splat(2.0), true),
        white,
    );
    b.object(
        "box",
        MeshData::cuboid(Vec3::new(-0.5, -2.0, -0.5), Vec3::new(0.5, -1.0, 0.5), false),
        white,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 1.5, 0.0),
        intensity: 50.0,
        color: Vec3::ONE,
        range: None,
    });
    let dir = tempfile::tempdir().unwrap();
    let scene = common::load_builder(&b, "closed_room.glb");
    let baked = common::bake_scene(scene, &unfiltered());
    lightbake::output::write(&baked, &unfiltered(), &dir.path().join("out")).unwrap();
    let gltf = dir.path().join("out/closed_room.gltf");
    let opts = PreviewOptions {
        camera: CameraChoice::Auto,
        width: 96,
        height: 64,
        exposure: Exposure::Auto,
        view: View::Lit,
    };
    let p = render(&gltf, &opts).unwrap();
    let scene = lightbake::scene::load(&gltf, None).unwrap();
    let room_node = scene.instances.iter().find(|i| i.node_name == "room").unwrap().node as u32;
    let hits = p.node.iter().filter(|&&n| n != u32::MAX).count();
    let walls = p.node.iter().filter(|&&n| n == room_node).count();
    eprintln!("{hits} hit pixels, {walls} on the walls");
    assert!(hits > p.node.len() / 2, "{hits} of {}", p.node.len());
    // Every pixel on the walls is an inward face (culling), and lit: the interior.
    assert!(walls > hits / 2, "{walls} of {hits}");
    let lit = (0..p.node.len())
        .filter(|&i| p.node[i] == room_node && p.linear[i].max_element() > 0.0)
        .count();
    assert!(lit as f32 > 0.95 * walls as f32, "{lit} of {walls} wall pixels lit");
}
