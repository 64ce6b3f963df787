//! The project's own scenes are exactly what their generators in `lightbake::testing` write,
//! so the files and their descriptions in code cannot drift apart.
//! `LIGHTBAKE_REGENERATE=1 cargo test --test default_scene` rewrites them.

mod common;

/// `scenes/<rel>` holds the bytes `builder` writes (rewritten first under LIGHTBAKE_REGENERATE).
fn committed_matches(builder: lightbake::testing::SceneBuilder, rel: &str) {
    let generated = builder.to_glb();
    let path = common::scene_path(rel);
    if std::env::var("LIGHTBAKE_REGENERATE").is_ok() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    assert!(
        std::fs::read(&path).unwrap() == generated,
        "scenes/{rel} is stale: regenerate it"
    );
}

#[test]
fn committed_point_lit_room_matches_its_generator() {
    committed_matches(lightbake::testing::point_lit_room(), "cornell_point/CornellPoint.glb");
}

#[test]
fn committed_leak_scene_matches_its_generator() {
    committed_matches(lightbake::testing::two_rooms(), "two_rooms/TwoRooms.glb");
}

#[test]
fn committed_two_quads_match_their_generator() {
    committed_matches(lightbake::testing::two_quads(), "two_quads/TwoQuads.glb");
}
