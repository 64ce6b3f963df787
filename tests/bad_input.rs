//! Bad input never panics or hangs: every file of the hand-made invalid corpus
//! (tests/corpus/invalid) gives exit code 2 and one line naming the file, and randomly mutated
//! .gltf and .glb bytes either load (and then bake) or fail with an error.

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use proptest::prelude::*;

fn corpus() -> std::path::PathBuf {
    common::repo().join("tests/corpus")
}

/// Runs a bake of `file` with a deadline; returns (exit code, stderr).
fn bake_with_deadline(file: &Path, out: &Path) -> (i32, String) {
    let mut child = common::lightbake()
        .args([
            "bake",
            file.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
            "--resolution",
            "32",
            "--samples",
            "4",
            "--rsm-size",
            "8",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (status.code().unwrap_or(-1), err);
        }
        if start.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("{} hangs", file.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn every_invalid_corpus_file_exits_2_with_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut files: Vec<_> = std::fs::read_dir(corpus().join("invalid"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 30, "the corpus holds {} files", files.len());
    for f in &files {
        let (code, err) = bake_with_deadline(f, &dir.path().join("out"));
        let name = f.file_name().unwrap().to_str().unwrap();
        assert_eq!(code, 2, "{name}: exit {code}, stderr {err}");
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
        assert!(err.starts_with("error: ") && err.contains(name), "{name}: {err}");
        assert!(!dir.path().join("out").exists(), "{name} left an output directory");
    }
    // The corpus files are variations of one valid file, which bakes.
    let (code, err) = bake_with_deadline(&corpus().join("valid.gltf"), &dir.path().join("out"));
    assert_eq!(code, 0, "{err}");
}

/// A byte mutation: overwrite, insert, delete or truncate.
fn mutate(mut bytes: Vec<u8>, ops: &[(u8, usize, u8)]) -> Vec<u8> {
    for &(op, at, value) in ops {
        if bytes.is_empty() {
            break;
        }
        let at = at % bytes.len();
        match op % 4 {
            0 => bytes[at] = value,
            1 => bytes.insert(at, value),
            2 => {
                bytes.remove(at);
            }
            _ => bytes.truncate(at),
        }
    }
    bytes
}

fn check_no_panic(label: &str, bytes: &[u8]) {
    let loaded = std::panic::catch_unwind(|| lightbake::scene::load_slice(Path::new(label), bytes, None));
    let Ok(result) = loaded else { panic!("loading panicked") };
    if let Ok(scene) = result {
        let settings = lightbake::BakeSettings {
            resolution: 16,
            samples: 2,
            rsm_size: 4,
            padding: 1,
            ..Default::default()
        };
        // A scene that loads bakes, or fails with an error: never a panic.
        let baked = std::panic::catch_unwind(|| {
            lightbake::bake::bake(scene, &settings, lightbake::progress::Progress::hidden()).map(|_| ())
        });
        assert!(baked.is_ok(), "baking a mutated scene panicked");
    }
}

proptest! {
    // CI runs this bounded number; `PROPTEST_CASES=100000 cargo test --release --test bad_input`
    // is the long run (docs/GUIDE.md).
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn mutated_gltf_never_panics(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)) {
        let valid = std::fs::read(corpus().join("valid.gltf")).unwrap();
        check_no_panic("mutated.gltf", &mutate(valid, &ops));
    }

    #[test]
    fn mutated_glb_never_panics(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)) {
        let valid = lightbake::testing::point_lit_room().to_glb();
        check_no_panic("mutated.glb", &mutate(valid, &ops));
    }
}
