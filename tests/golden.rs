//! The default bake's bytes are pinned, so a refactor that is meant to change nothing changes
//! nothing: the EXR page (`--exr-float`, 128² pages) must hash as tests/golden/default.txt
//! says. Its lines are `LANES UV_SHA256 EXR_SHA256`: the lanes the CPU ran (`lanes::kind`) and
//! the hash of the patched glTF's buffer (the unwrap, whose SIMD kernels uvunwrap picks per
//! CPU), then the EXR's. A machine whose lanes and unwrap match a line must give its EXR bit
//! for bit; on any other the test says so and checks nothing. `LIGHTBAKE_REGENERATE=1` adds
//! this machine's line. An intended change of the output rewrites the file.

mod common;

use lightbake::BakeSettings;
use sha2::{Digest, Sha256};

fn sha256(path: &std::path::Path) -> String {
    let bytes = std::fs::read(path).unwrap();
    Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn the_default_bake_is_the_same_bytes_as_before() {
    let settings = BakeSettings {
        resolution: 128,
        exr_float: true,
        ..BakeSettings::default()
    };
    let baked = common::bake_scene(common::load_file("cornell_box_bevy/CornellBox.glb"), &settings);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    lightbake::output::write(&baked, &settings, &out).unwrap();
    let (uv, exr) = (
        sha256(&out.join("CornellBox.bin")),
        sha256(&out.join("lightmaps/CornellBox-0.exr")),
    );
    let lanes = lightbake::lanes::kind();
    let path = common::repo().join("tests/golden/default.txt");
    let golden = std::fs::read_to_string(&path).unwrap_or_default();
    let line = golden.lines().find(|l| l.split(' ').take(2).eq([lanes, uv.as_str()]));
    match line {
        Some(line) => assert_eq!(
            line.split(' ').nth(2),
            Some(exr.as_str()),
            "the default bake's EXR changed ({lanes} lanes); if that is meant, rewrite tests/golden/default.txt"
        ),
        None if std::env::var("LIGHTBAKE_REGENERATE").is_ok() => {
            std::fs::write(&path, format!("{golden}{lanes} {uv} {exr}\n")).unwrap();
        }
        None => {
            eprintln!("skipped: no golden bake for {lanes} lanes and unwrap {uv} (LIGHTBAKE_REGENERATE=1 adds one)")
        }
    }
}
