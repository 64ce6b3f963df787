//! The built-in default scene file is exactly what `synth::default_scene()` writes, so the
//! embedded glb and its description in code cannot drift apart.
//! `LIGHTBAKE_REGENERATE=1 cargo test --test default_scene` rewrites it.

mod common;

#[test]
fn embedded_default_scene_matches_its_generator() {
    let generated = lightbake::scene::synth::default_scene().to_glb();
    let path = common::scene_path("cornell_point/CornellPoint.glb");
    if std::env::var("LIGHTBAKE_REGENERATE").is_ok() {
        std::fs::write(&path, &generated).unwrap();
    }
    assert!(
        generated == lightbake::DEFAULT_SCENE,
        "scenes/cornell_point/CornellPoint.glb is stale: regenerate it"
    );
    assert_eq!(std::fs::read(&path).unwrap(), generated);
}

#[test]
fn committed_leak_scene_matches_its_generator() {
    let generated = lightbake::scene::synth::two_rooms().to_glb();
    let path = common::scene_path("two_rooms/TwoRooms.glb");
    if std::env::var("LIGHTBAKE_REGENERATE").is_ok() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    assert_eq!(
        std::fs::read(&path).unwrap(),
        generated,
        "scenes/two_rooms/TwoRooms.glb is stale: regenerate it"
    );
}
