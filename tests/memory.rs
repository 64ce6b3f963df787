//! The memory estimate `--max-memory` is held to against the peak the process measured, which
//! bake.json records: within 20% on the default scene and on Bevy's DepthOfFieldExample
//! (scenes/depth_of_field_bevy), each baked at the defaults by the CLI in a process of its own,
//! on the CPU so that no GPU driver's memory enters the peak.

mod common;

fn peak_and_estimate(scene: Option<&str>) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut args = vec!["bake", "-q", "--backend", "cpu", "-o", out.to_str().unwrap()];
    let path = scene.map(|s| common::scene_path(s).display().to_string());
    if let Some(p) = &path {
        args.push(p);
    }
    let (code, _, err) = common::run(&args, None, &[]);
    assert_eq!(code, 0, "{err}");
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("bake.json")).unwrap()).unwrap();
    let memory = &manifest["memory"];
    let peak = memory["peak_bytes"].as_f64().expect("the peak is measured on this OS");
    let estimate = memory["estimate_bytes"].as_f64().unwrap();
    // The parts add up to the total.
    let parts: f64 = memory["estimate"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_f64().unwrap())
        .sum();
    assert_eq!(parts, estimate);
    (peak, estimate)
}

#[test]
fn the_memory_estimate_is_within_a_fifth_of_the_peak() {
    for scene in [None, Some("depth_of_field_bevy/DepthOfFieldExample.glb")] {
        let (peak, estimate) = peak_and_estimate(scene);
        assert!(
            (estimate / peak - 1.0).abs() < 0.2,
            "{scene:?}: estimated {:.0} MiB, peak {:.0} MiB",
            estimate / 1048576.0,
            peak / 1048576.0
        );
    }
}
