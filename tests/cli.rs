//! The command line: the default bake, --help, bad input (exit 2, one line naming the file, no
//! output left behind, previous output untouched) and determinism across thread counts.

mod common;

use std::path::Path;

use glam::Vec3;
use lightbake::output::manifest::Manifest;
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};

use common::QUICK;

fn lit_plane() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.5), false);
    b.object(
        "plane",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        m,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 1.0, 0.0),
        intensity: 1.0,
        color: Vec3::ONE,
        range: None,
    });
    b
}

#[test]
fn bake_without_arguments_bakes_the_default_scene_into_out() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec!["bake"];
    args.extend_from_slice(QUICK);
    let (code, _, err) = common::run(&args, Some(dir.path()), &[]);
    assert_eq!(code, 0, "{err}");
    let out = dir.path().join("out");
    for f in [
        "CornellBox.gltf",
        "CornellBox.bin",
        "bake.json",
        "lightmaps/CornellBox-0.exr",
        "lightmaps/CornellBox-0.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let manifest = Manifest::read(&out).unwrap();
    assert_eq!(manifest.tool.version, env!("CARGO_PKG_VERSION"));
    assert_eq!(manifest.settings.samples, 16);
    assert_eq!(manifest.inputs[0].sha256.len(), 64);
    let combined = manifest.channels.combined.unwrap();
    assert!(combined.max[0] as f64 > combined.mean[0]);
    assert!(
        manifest.channels.indirect.unwrap().mean[0] > 0.0,
        "the bounce adds light"
    );
    // Nothing but `out` is left in the working directory (no staging directories).
    let entries: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(entries, vec![std::ffi::OsString::from("out")]);
}

#[test]
fn help_documents_every_flag() {
    let (code, out, _) = common::run(&["bake", "--help"], None, &[]);
    assert_eq!(code, 0);
    for flag in [
        "--out",
        "--resolution",
        "--texel-density",
        "--padding",
        "--samples",
        "--rsm-size",
        "--seed",
        "--uv",
        "--exr-float",
        "--sample-radius",
        "--supersample",
        "--scene-index",
        "--method",
        "--threads",
        "--quiet",
    ] {
        let lines: Vec<&str> = out.lines().collect();
        let k = lines
            .iter()
            .position(|l| l.trim_start().starts_with(flag) || l.contains(&format!(", {flag}")))
            .unwrap_or_else(|| panic!("{flag} missing from --help"));
        // clap puts the description after the flag, or on the next line when it is long.
        let rest = lines[k].split_once(flag).map(|(_, r)| r.trim()).unwrap_or("");
        let described = rest
            .split_whitespace()
            .any(|w| w.chars().next().is_some_and(|c| c.is_uppercase()))
            || lines
                .get(k + 1)
                .is_some_and(|n| !n.trim().is_empty() && !n.trim_start().starts_with('-'));
        assert!(described, "{flag} has no description: {}", lines[k]);
    }
}

/// Bakes `bad` into a directory holding a previous good bake and checks it fails cleanly.
fn check_bad_input(bad: &Path, names: &str) {
    let dir = tempfile::tempdir().unwrap();
    let good = lit_plane().write_gltf(&dir.path().join("good"), "good").unwrap();
    let out = dir.path().join("out");
    let mut args = vec!["bake", good.to_str().unwrap(), "-o", out.to_str().unwrap()];
    args.extend_from_slice(QUICK);
    assert_eq!(common::run(&args, None, &[]).0, 0);
    let before = std::fs::read(out.join("bake.json")).unwrap();

    let mut args = vec!["bake", bad.to_str().unwrap(), "-o", out.to_str().unwrap()];
    args.extend_from_slice(QUICK);
    let (code, _, err) = common::run(&args, None, &[]);
    common::assert_one_line_error(code, &err, names);
    assert_eq!(
        std::fs::read(out.join("bake.json")).unwrap(),
        before,
        "previous output untouched"
    );
    assert!(out.join("good.gltf").is_file());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "staging directories left behind: {leftovers:?}");

    // Into a fresh directory, nothing is created at all.
    let fresh = dir.path().join("fresh");
    let mut args = vec!["bake", bad.to_str().unwrap(), "-o", fresh.to_str().unwrap()];
    args.extend_from_slice(QUICK);
    assert_eq!(common::run(&args, None, &[]).0, 2);
    assert!(!fresh.exists(), "no output directory after a failed bake");
}

#[test]
fn truncated_glb_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let glb = lit_plane().to_glb();
    let path = dir.path().join("truncated.glb");
    std::fs::write(&path, &glb[..glb.len() / 2]).unwrap();
    check_bad_input(&path, "truncated.glb");
}

#[test]
fn missing_bin_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = lit_plane().write_gltf(dir.path(), "nobin").unwrap();
    std::fs::remove_file(dir.path().join("nobin.bin")).unwrap();
    check_bad_input(&path, "nobin.gltf");
}

#[test]
fn nan_position_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::ONE, false);
    let mut q = MeshData::quad(Vec3::ZERO, Vec3::X, Vec3::Z);
    q.positions[2][1] = f32::NAN;
    b.object("nan", q, m);
    b.light(SynthLight::Point {
        position: Vec3::Y,
        intensity: 1.0,
        color: Vec3::ONE,
        range: None,
    });
    let path = b.write_gltf(dir.path(), "nan").unwrap();
    check_bad_input(&path, "nan.gltf");
}

#[test]
fn scene_without_any_light_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = SceneBuilder::new();
    let m = b.material_json(serde_json::json!({"name": "panel", "emissiveFactor": [0.0, 0.0, 0.0]}));
    b.object("panel", MeshData::quad(Vec3::ZERO, Vec3::X, Vec3::Z), m);
    let path = b.write_gltf(dir.path(), "dark").unwrap();
    check_bad_input(&path, "dark.gltf");
    let (_, _, err) = common::run(
        &[
            "bake",
            path.to_str().unwrap(),
            "-o",
            dir.path().join("o").to_str().unwrap(),
        ],
        None,
        &[],
    );
    assert!(
        err.contains("no KHR_lights_punctual light and no emissive surface"),
        "{err}"
    );
}

#[test]
fn impossible_settings_exit_2() {
    for args in [
        vec!["bake", "--resolution", "0"],
        vec!["bake", "--padding", "0"],
        vec!["bake", "--samples", "0"],
        vec!["bake", "--sample-radius=-1"],
        vec!["bench", "--bounce-repeat", "0"],
    ] {
        let (code, _, err) = common::run(&args, None, &[]);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
    let (code, _, _) = common::run(&["bake", "--no-such-flag"], None, &[]);
    assert_eq!(code, 2);
}

#[test]
fn output_is_bit_identical_across_thread_counts() {
    let dir = tempfile::tempdir().unwrap();
    let mut exrs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("t{threads}"));
        let mut args = vec!["bake", "-o", out.to_str().unwrap(), "--supersample", "2"];
        args.extend_from_slice(QUICK);
        let (code, _, err) = common::run(&args, None, &[("RAYON_NUM_THREADS", threads)]);
        assert_eq!(code, 0, "{err}");
        exrs.push((
            std::fs::read(out.join("lightmaps/CornellBox-0.exr")).unwrap(),
            std::fs::read(out.join("CornellBox.bin")).unwrap(),
        ));
    }
    assert!(exrs[0].0 == exrs[1].0, "EXR differs between 1 and 2 threads");
    assert!(exrs[0].1 == exrs[1].1, "glTF buffer differs between 1 and 2 threads");
}

#[test]
fn kept_uvs_warn_about_overlap_and_spread_instances_over_pages() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.5), false);
    // Both triangles of the quad map onto the same UV triangle.
    let folded = MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)).with_uv1(vec![
        [0.1, 0.1],
        [0.9, 0.1],
        [0.9, 0.9],
        [0.9, 0.1],
    ]);
    b.object("folded", folded, m);
    let tidy = MeshData::quad(
        Vec3::new(0.0, 0.5, -1.0),
        Vec3::new(0.5, 0.0, 0.0),
        Vec3::new(0.0, 0.5, 0.0),
    )
    .with_uv1(vec![[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]);
    let tidy = b.mesh(tidy, m);
    b.node("tidy a", tidy, glam::Mat4::IDENTITY);
    b.node("tidy b", tidy, glam::Mat4::from_translation(Vec3::new(0.0, 0.0, 0.3)));
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 2.0, 0.0),
        intensity: 5.0,
        color: Vec3::ONE,
        range: None,
    });
    let path = b.write_gltf(dir.path(), "kept").unwrap();
    let out = dir.path().join("out");
    let args = [
        "bake",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--uv",
        "keep",
        "--resolution",
        "64",
        "--samples",
        "8",
    ];
    let (code, _, err) = common::run(&args, None, &[]);
    assert_eq!(code, 0, "{err}");
    let overlap = err
        .lines()
        .find(|l| l.starts_with("warning:") && l.contains("\"folded\"") && l.contains("overlap"));
    assert!(overlap.is_some(), "no overlap warning in: {err}");
    // Texel centres strictly inside the shared UV triangle (6.4, 6.4)–(57.6, 6.4)–(57.6, 57.6) on
    // a 64² page: column x = 6.5 + k holds k centres below the diagonal, k = 1..=51, 1326 in all.
    let count: u32 = overlap
        .unwrap()
        .split("overlap on ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(count, 1326, "overlapping texels");
    assert!(
        !err.contains("\"tidy a\"") || !err.contains("overlap on"),
        "the tidy instance does not overlap itself"
    );
    let manifest = Manifest::read(&out).unwrap();
    assert_eq!(
        manifest.atlas.page_count, 3,
        "instances sharing TEXCOORD_1 go onto separate pages"
    );
}

#[test]
fn an_interrupted_bake_leaves_the_previous_output_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut args = vec!["bake", "-o", out.to_str().unwrap()];
    args.extend_from_slice(QUICK);
    assert_eq!(common::run(&args, None, &[]).0, 0);
    let before = std::fs::read(out.join("bake.json")).unwrap();
    // A slow bake into the same directory, interrupted as Ctrl-C would.
    let mut child = common::lightbake()
        .args([
            "bake",
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "512",
            "--samples",
            "4000",
            "-q",
        ])
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(!status.success(), "the bake was interrupted");
    assert_eq!(
        std::fs::read(out.join("bake.json")).unwrap(),
        before,
        "previous output untouched"
    );
    // The next bake clears the interrupted one's staging directory.
    assert_eq!(common::run(&args, None, &[]).0, 0);
    let hidden: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "stale staging left: {hidden:?}");
}

#[test]
fn max_memory_refuses_a_bake_that_would_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let (code, _, err) = common::run(&["bake", "-o", out.to_str().unwrap(), "--max-memory", "10"], None, &[]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("--max-memory 10 MiB") && err.contains("needs about"),
        "{err}"
    );
    assert!(!out.exists());
    // The estimate scales with the work: a small bake fits a small limit.
    let mut args = vec!["bake", "-o", out.to_str().unwrap(), "--max-memory", "200"];
    args.extend_from_slice(QUICK);
    let (code, _, err) = common::run(&args, None, &[]);
    assert_eq!(code, 0, "{err}");
}
