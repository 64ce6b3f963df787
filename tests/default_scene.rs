//! The project's own scenes are exactly what their generators in `synth` write, so the files
//! and their descriptions in code cannot drift apart.
//! `LIGHTBAKE_REGENERATE=1 cargo test --test default_scene` rewrites them.

mod common;

#[test]
fn committed_point_lit_room_matches_its_generator() {
    let generated = lightbake::testing::point_lit_room().to_glb();
    let path = common::scene_path("cornell_point/CornellPoint.glb");
    if std::env::var("LIGHTBAKE_REGENERATE").is_ok() {
        std::fs::write(&path, &generated).unwrap();
    }
    assert!(
        std::fs::read(&path).unwrap() == generated,
        "scenes/cornell_point/CornellPoint.glb is stale: regenerate it"
    );
}

#[test]
fn committed_leak_scene_matches_its_generator() {
    let generated = lightbake::testing::two_rooms().to_glb();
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

#[test]
fn committed_two_quads_match_their_generator() {
    let generated = lightbake::testing::two_quads().to_glb();
    let path = common::scene_path("two_quads/TwoQuads.glb");
    if std::env::var("LIGHTBAKE_REGENERATE").is_ok() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    assert_eq!(
        std::fs::read(&path).unwrap(),
        generated,
        "scenes/two_quads/TwoQuads.glb is stale: regenerate it"
    );
}
