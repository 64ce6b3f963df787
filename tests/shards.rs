//! Sharded bakes: `bake --shard I/N` in separate processes, then `merge`, give the unsharded
//! CPU bake's bytes (EXRs, PNGs, glTF and its buffer; bake.json but for timings) on the
//! repository's scenes, under fixed and auto quality, every estimator, multi-bounce, the
//! denoiser and the seams. The cut is balanced, a shared cache spares the later shards the
//! shared passes, and merge refuses a set of shards that does not make one bake.

mod common;

use std::path::{Path, PathBuf};

use serde_json::Value;

/// Flags small enough for a test that still run every pass after the cut (bounces 2..N, the
/// denoiser, the seams).
const FAST: &[&str] = &[
    "--resolution",
    "64",
    "--samples",
    "16",
    "--rsm-size",
    "32",
    "--bounces",
    "3",
    "--bounce-rays",
    "8",
];

fn scene(rel: &str) -> PathBuf {
    common::scene_path(rel)
}

fn bake(scene: Option<&Path>, out: &Path, flags: &[&str]) {
    common::bake_cli(scene, out, flags);
}

/// `bake --shard I/N` for every I, each its own process, into `dir/shard-I`.
fn bake_shards(scene: Option<&Path>, dir: &Path, n: u32, flags: &[&str]) -> Vec<PathBuf> {
    (0..n)
        .map(|i| {
            let out = dir.join(format!("shard-{i}"));
            let spec = format!("{i}/{n}");
            let mut f: Vec<&str> = flags.to_vec();
            f.extend(["--shard", &spec]);
            bake(scene, &out, &f);
            out
        })
        .collect()
}

fn merge(shards: &[PathBuf], out: &Path, extra: &[&str]) -> (i32, String) {
    let mut args: Vec<String> = vec!["merge".into(), "-q".into()];
    args.extend(shards.iter().map(|s| s.display().to_string()));
    args.extend(["-o".into(), out.display().to_string()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, _, err) = common::run(&refs, None, &[]);
    (code, err)
}

/// Every file under `dir`, relative, sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

fn manifest(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("bake.json")).unwrap()).unwrap()
}

fn shard_manifest(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("shard.json")).unwrap()).unwrap()
}

/// `merged` holds the same files as `whole`, byte for byte, bake.json but for its timings and
/// measured memory peak.
fn assert_same_bake(whole: &Path, merged: &Path, what: &str) {
    assert_eq!(files(whole), files(merged), "{what}: the same files");
    for f in files(whole) {
        if f == Path::new("bake.json") {
            continue;
        }
        let (a, b) = (
            std::fs::read(whole.join(&f)).unwrap(),
            std::fs::read(merged.join(&f)).unwrap(),
        );
        assert!(a == b, "{what}: {} differs", f.display());
    }
    let (mut a, mut b) = (manifest(whole), manifest(merged));
    assert!(a["timings_ms"].as_object().is_some_and(|t| !t.is_empty()));
    // Timings and the measured memory peak belong to the process, not the bake.
    for m in [&mut a, &mut b] {
        m.as_object_mut().unwrap().remove("timings_ms");
        let memory = m["memory"].as_object_mut().unwrap();
        memory.remove("peak_bytes");
        memory.remove("peak_bytes_per_sample");
    }
    assert_eq!(a, b, "{what}: bake.json but for timings and the memory peak");
}

/// For N = 1, 2, 3 and 7: shards baked apart and merged are the unsharded bake.
fn sharded_equals_whole(name: &str, scene: Option<&Path>, flags: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    bake(scene, &whole, flags);
    for n in [1, 2, 3, 7] {
        let dir = tmp.path().join(format!("n{n}"));
        let shards = bake_shards(scene, &dir, n, flags);
        // Any order on the command line.
        let mut given = shards.clone();
        given.reverse();
        let merged = dir.join("merged");
        let (code, err) = merge(&given, &merged, &[]);
        assert_eq!(code, 0, "{name}, N = {n}: {err}");
        assert_same_bake(&whole, &merged, &format!("{name}, N = {n}"));
        // The shards' texels tile the whole bake's, each once.
        let total = manifest(&whole)["texels"]["covered"].as_u64().unwrap();
        let mut next = 0;
        for s in &shards {
            let t = &shard_manifest(s)["texels"];
            assert_eq!(t["start"].as_u64().unwrap(), next, "{name}, N = {n}");
            next = t["end"].as_u64().unwrap();
        }
        assert_eq!(next, total, "{name}, N = {n}");
    }
}

#[test]
fn sharded_default_scene_is_byte_identical() {
    // The built-in scene: an emissive panel (virtual lights, emitter texels, area direct light).
    sharded_equals_whole("default scene", None, FAST);
}

#[test]
fn sharded_point_room_under_auto_is_byte_identical() {
    // Auto plans from every texel's direct light, which each shard shares.
    let mut flags = FAST.to_vec();
    flags.extend(["--quality", "auto", "--target-error", "0.3"]);
    let s = scene("cornell_point/CornellPoint.glb");
    sharded_equals_whole("cornell_point, auto", Some(&s), &flags);
}

#[test]
fn sharded_vpl_and_reference_are_byte_identical() {
    let mut vpl = FAST.to_vec();
    vpl.extend(["--method", "vpl"]);
    let rooms = scene("two_rooms/TwoRooms.glb");
    sharded_equals_whole("two_rooms, vpl", Some(&rooms), &vpl);
    let reference = [
        "--resolution",
        "64",
        "--method",
        "reference",
        "--samples",
        "8",
        "--bounces",
        "3",
    ];
    let spot = scene("lights_punctual_atteneder/LightsSpot.gltf");
    sharded_equals_whole("LightsSpot, reference", Some(&spot), &reference);
}

#[test]
fn sharded_chair_is_byte_identical() {
    // 40k triangles, textured albedo, a sun; its charts need a 128² page.
    let mut flags = FAST.to_vec();
    flags[1] = "128";
    let chair = scene("mixed_lighting_chair_bevy/MixedLightingExample.gltf");
    sharded_equals_whole("chair", Some(&chair), &flags);
}

#[test]
fn shards_are_balanced_on_the_default_scene() {
    // The default page (512²) with an RSM gather that dominates the cost (the panel's own
    // texels' reference paths are the rest), on small RSMs.
    let tmp = tempfile::tempdir().unwrap();
    let flags = [
        "--method",
        "rsm",
        "--samples",
        "64",
        "--rsm-size",
        "16",
        "--bounces",
        "1",
        "--denoise",
        "off",
    ];
    let shards = bake_shards(None, tmp.path(), 4, &flags);
    let costs: Vec<f64> = shard_manifest(&shards[0])["partition"]["costs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    assert_eq!(costs.len(), 4);
    let mean = costs.iter().sum::<f64>() / 4.0;
    let max = costs.iter().copied().fold(0.0, f64::max);
    assert!(
        max <= 1.2 * mean,
        "largest estimated cost {max} against the mean {mean}"
    );
    // The work the shards did follows the estimate: the gather samples each evaluated are
    // within 2% of a quarter, and within 2% of what the estimate predicted for it.
    let done: Vec<f64> = shards
        .iter()
        .map(|s| shard_manifest(s)["gather_samples"].as_f64().unwrap())
        .collect();
    let total_done: f64 = done.iter().sum();
    for (i, d) in done.iter().enumerate() {
        assert!(
            (d / total_done - 0.25).abs() < 0.02 * 0.25,
            "shard {i} did {d} of {total_done} samples"
        );
        assert!(
            (d / costs[i] - 1.0).abs() < 0.02,
            "shard {i}: {d} samples, {} estimated",
            costs[i]
        );
    }
    for (i, s) in shards.iter().enumerate() {
        let share = shard_manifest(s)["share"].as_f64().unwrap();
        assert!((share - costs[i] / (4.0 * mean)).abs() < 1e-9);
    }
}

#[test]
fn a_shared_cache_spares_later_shards_the_shared_passes() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let cache_flag = cache.display().to_string();
    let mut flags = FAST.to_vec();
    flags.extend(["--cache", &cache_flag]);
    let shards = bake_shards(None, &tmp.path().join("shards"), 3, &flags);
    for (i, s) in shards.iter().enumerate() {
        let m = shard_manifest(s);
        let timings = m["timings_ms"].as_object().unwrap();
        let computed = ["unwrap", "texels", "direct"].map(|k| timings.contains_key(k));
        if i == 0 {
            assert_eq!(m["shared"]["source"], "computed");
            assert_eq!(computed, [true; 3], "shard 0 computes the shared passes: {timings:?}");
        } else {
            assert_eq!(m["shared"]["source"], "cache", "shard {i}");
            assert_eq!(computed, [false; 3], "shard {i} reads them: {timings:?}");
            assert!(timings.contains_key("cache-read"));
        }
        assert_eq!(m["shared"]["key"], shard_manifest(&shards[0])["shared"]["key"]);
    }
    // A merge through the same cache reads them too, and the bake is the uncached one.
    let merged = tmp.path().join("merged");
    let (code, err) = merge(&shards, &merged, &["--cache", &cache_flag]);
    assert_eq!(code, 0, "{err}");
    let timings = manifest(&merged)["timings_ms"].as_object().unwrap().clone();
    assert!(
        timings.contains_key("cache-read") && !timings.contains_key("direct"),
        "{timings:?}"
    );
    let whole = tmp.path().join("whole");
    bake(None, &whole, FAST);
    assert_same_bake(&whole, &merged, "merged through the cache");
    // Other settings are another entry.
    let other = tmp.path().join("other");
    let mut seeded = flags.clone();
    seeded.extend(["--seed", "5", "--shard", "0/2"]);
    bake(None, &other, &seeded);
    assert_eq!(shard_manifest(&other)["shared"]["source"], "computed");
}

/// `merge` exits 2 with one line naming `names`, and writes nothing.
fn refuses(shards: &[PathBuf], names: &str) {
    let out = shards[0].parent().unwrap().join("refused");
    let (code, err) = merge(shards, &out, &[]);
    common::assert_one_line_error(code, &err, names);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn merge_refuses_shards_that_do_not_make_one_bake() {
    let tmp = tempfile::tempdir().unwrap();
    let flags = [
        "--resolution",
        "64",
        "--samples",
        "8",
        "--rsm-size",
        "16",
        "--bounces",
        "1",
    ];
    // A copy of the scene, so another version of it can be made.
    let gltf = tmp.path().join("LightsSpot.gltf");
    let src = scene("lights_punctual_atteneder");
    for f in ["LightsSpot.gltf", "LightsSpot.bin"] {
        std::fs::copy(src.join(f), tmp.path().join(f)).unwrap();
    }
    let shards = bake_shards(Some(&gltf), &tmp.path().join("a"), 3, &flags);

    let missing = [shards[0].clone(), shards[2].clone()];
    refuses(&missing, "shard 1/3 is missing");
    let twice = [
        shards[0].clone(),
        shards[1].clone(),
        shards[1].clone(),
        shards[2].clone(),
    ];
    refuses(&twice, &format!("{}: shard 1/3 is given twice", shards[1].display()));

    let mut seeded = flags.to_vec();
    seeded.extend(["--seed", "1"]);
    let other_seed = bake_shards(Some(&gltf), &tmp.path().join("b"), 3, &seeded);
    let mixed = [shards[0].clone(), other_seed[1].clone(), shards[2].clone()];
    refuses(
        &mixed,
        &format!("{}: baked with other settings", other_seed[1].display()),
    );

    let not_a_shard = tmp.path().join("empty");
    std::fs::create_dir_all(&not_a_shard).unwrap();
    refuses(&[shards[0].clone(), not_a_shard.clone()], "not a shard directory");

    // Another version of the scene: one shard baked after the edit, then the merge itself.
    let text = std::fs::read_to_string(&gltf).unwrap();
    std::fs::write(&gltf, format!("{text}\n")).unwrap();
    let newer = bake_shards(Some(&gltf), &tmp.path().join("c"), 3, &flags);
    let mixed = [shards[0].clone(), shards[1].clone(), newer[2].clone()];
    refuses(&mixed, &format!("{}: baked from another scene", newer[2].display()));
    refuses(&shards, "is not the scene the shards were baked from");

    // A damaged shard.
    let lighting = newer[1].join("lighting.bin");
    let mut bytes = std::fs::read(&lighting).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&lighting, bytes).unwrap();
    refuses(&newer, "lighting.bin: damaged");
}

#[test]
fn bad_shard_specs_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    for spec in ["3/3", "0/0", "a/2", "1"] {
        let out = tmp.path().join("out");
        let (code, _, err) = common::run(
            &[
                "bake",
                "-q",
                "--resolution",
                "64",
                "--shard",
                spec,
                "-o",
                out.to_str().unwrap(),
            ],
            None,
            &[],
        );
        assert_eq!(code, 2, "--shard {spec}: {err}");
        assert!(err.contains("--shard"), "--shard {spec}: {err}");
        assert!(!out.exists());
    }
}
